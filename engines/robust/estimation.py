"""Steps 2-5: data filter (8), filtered least squares (9), a-priori validation, uncertainty ellipsoid (10)-(11)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any
import numpy as np
from scipy import linalg, signal, stats
from .. import display as dsp
from ..checks import MAX_ORDER, as_choice, as_float, as_int, as_real_array
from ..data import DataError
from ..lti import tf_q
from ..poly import roots as _roots, trim as _trimb
from .rst import PlantStructure, RST, SKIP, as_rst, _as_structure, _numbers, _poly, _reference, _siso_data, _stable, closed_loop_poly
from ..types import ArrayLike, BoolArray, FloatArray, JSONDict, LTIModel, Seed, StructureSpec
from .tables import poles_row, poly_text, rst_rows
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotations only
    from ..data import TimeData


# --------------------------------------------------------------------------------------------
# step 2: data filter
# --------------------------------------------------------------------------------------------
@dataclass
class DataFilter:
    """Result of :func:`data_filter`: ``F* = (1 - q^-1)/A_c*`` ([HVB] eq. 8).

    Attributes
    ----------
    Ac : ndarray
        Estimated closed-loop denominator A_c*(theta_c, eta_i), ascending q^-1, monic.
    num, den : ndarray
        The filter ``F* = num/den`` (``num = [1, -1]``, ``den = Ac``).
    poles : ndarray
        lambda(A_c*).
    estimate : Estimate
        The closed-loop r -> y estimate (ARX or ARMAX).
    structure : str
    """

    Ac: np.ndarray
    num: np.ndarray
    den: np.ndarray
    poles: np.ndarray
    estimate: Any
    structure: str
    order: int

    def apply(self, x: ArrayLike) -> FloatArray:
        """F* x with zero initial state."""
        return signal.lfilter(self.num, self.den, np.asarray(x, float))

    def model(self, Ts: float = 1.0) -> LTIModel:
        return tf_q(self.num, self.den, Ts)

    def _repr_html_(self) -> str:
        fit = getattr(self.estimate, "fit", None)
        rows = [("filter", "F* = (1 - q^-1) / A_c*"), ("estimated by", f"{self.structure} of order {self.order}, r -> y"),
                ("A_c*", poly_text(self.Ac)), poles_row("poles of A_c*", self.poles),
                ("fit of r -> y", "—" if fit is None else f"{dsp.num(fit)} %")]
        return dsp.block("Data filter (step 2)", dsp.kv_table(rows))


def data_filter(data: TimeData, controller: RST | LTIModel, structure: str = "armax", order: int = 2,
                reference: ArrayLike | None = None) -> DataFilter:
    """Step 2: estimate A_c* from r -> y and form the data filter ``F* = (1 - q^-1)/A_c*``.

    Parameters
    ----------
    data : TimeData
        Closed-loop data of the experiment with the controller ``eta_i`` (deviation signals).
        The reference is rebuilt from ``r1``/``r2`` (``T r = R r1 + S r2``) unless given.
    controller : RST or control.LTI
        The controller in the loop during the experiment.
    structure : {"armax", "arx"}
        Closed-loop model of r -> y ([HVB] §2.2 suggests ARMAX in view of (4)).
    order : int
        ``deg A_c*`` (also the numerator and noise orders; ALGORITHMS §5.11: na = nb = nc, nk = 1).
    reference : array_like, optional
        Holmberg's reference r, overriding the one rebuilt from the data.

    Returns
    -------
    DataFilter

    Examples
    --------
    >>> from engines.scenarios import maglev_experiment
    >>> data, info = maglev_experiment(seed=1)
    >>> F = data_filter(data, info["controller"], "armax", 2)
    >>> F.Ac.size
    3
    """
    u, y = _siso_data(data)
    rst = as_rst("controller", controller, data.Ts)
    structure = as_choice("structure", structure, ("armax", "arx"))
    order = as_int("order", order, 1, 20)
    r = _reference(data, rst, reference)
    if np.allclose(r, r[0]):
        raise DataError("the reference is constant: r -> y cannot be estimated (the paper excites r with a square wave)")
    from ..estimate import structures as est

    if structure == "arx":
        fit = est.ARX(order, order, 1).fit(r, y, data.Ts)
        Ac = np.concatenate([[1.0], np.asarray(fit.parameters)[:order]])
    else:
        fit = est.ARMAX(order, order, order, 1).fit(r, y, data.Ts)
        Ac = np.asarray(fit.details["A"], float)
    Ac = _trimb(np.asarray(Ac, float) / Ac[0])
    if not _stable(Ac):
        raise DataError(f"the estimated closed-loop denominator A_c* ({structure}, order {order}) is unstable, "
                        "so F* cannot be used as a filter; try the other structure or another order (step 2)")
    return DataFilter(Ac=Ac, num=np.array([1.0, -1.0]), den=Ac, poles=_roots(Ac), estimate=fit,
                      structure=structure, order=order)


# --------------------------------------------------------------------------------------------
# step 3: filtered least squares
# --------------------------------------------------------------------------------------------
@dataclass
class FilteredLS:
    """Result of :func:`filtered_ls` ([HVB] eq. 9 / §5.3).

    Attributes
    ----------
    theta : ndarray
        The estimate theta-hat (order of ``structure.names``).
    V : float
        Residual mean square ``V(theta-hat) = 1/N sum (z - phi' theta)^2`` (eq. 7).
    information : ndarray
        ``sum phi phi'`` (n x n), needed by the ellipsoid (11).
    N : int
        Number of samples in the sums (after the start-up samples were dropped).
    phi, z : ndarray
        Regressors (N x n) and regressand (N,).
    structure : PlantStructure
    controller : RST
        The controller eta_i of the experiment.
    Ac : ndarray
        A_c(theta-hat, eta_i).
    poles : ndarray
        lambda(A_c(theta-hat, eta_i)).
    """

    theta: np.ndarray
    V: float
    information: np.ndarray
    N: int
    phi: np.ndarray
    z: np.ndarray
    structure: PlantStructure
    controller: RST
    Ac: np.ndarray
    poles: np.ndarray
    data_name: str = ""

    @property
    def n(self) -> int:
        return self.theta.size

    @property
    def covariance(self) -> np.ndarray:
        """The least-squares parameter covariance ``N/(N-n) V [sum phi phi']^-1``: the ellipsoid's
        matrix of eq. (11) without the chi-square quantile (what :func:`ellipsoid_from_covariance`
        takes; a pseudo-inverse where the regressors are rank-deficient)."""
        return self.V * self.N / max(self.N - self.n, 1) * np.linalg.pinv(np.asarray(self.information, float))

    def model(self, Ts: float = 1.0) -> LTIModel:
        return self.structure.model(self.theta, Ts)

    def _repr_html_(self) -> str:
        std = np.sqrt(np.clip(np.diag(self.covariance), 0, None))
        rows = [("structure", self.structure.name), ("V (residual mean square)", dsp.num(self.V)),
                ("samples N", self.N), ("data", self.data_name or "—"),
                poles_row("closed-loop poles", self.poles)]
        return dsp.block("Filtered least squares (step 3)", dsp.parameter_table(self.structure.names, self.theta, std),
                         dsp.kv_table(rows), dsp.details("controller of the experiment", dsp.kv_table(rst_rows(self.controller))))


def _filter_polys(filt):
    if isinstance(filt, DataFilter):
        return filt.num, filt.den
    if isinstance(filt, tuple) and len(filt) == 2:
        return _poly("filter numerator", filt[0]), _poly("filter denominator", filt[1], monic=True)
    den = _poly("filter", filt, monic=True)
    return np.array([1.0, -1.0]), den


def filtered_ls(data: TimeData, controller: RST | LTIModel,
                filter: DataFilter | ArrayLike | tuple[ArrayLike, ArrayLike], parametrization: StructureSpec = "maglev",
                skip: int = SKIP) -> FilteredLS:
    """Step 3: filtered least-squares estimate of the plant ([HVB] eq. 6-9, tailor-made §5.3).

    ``W e_u(t, theta) = A(theta) y_F - B_d(theta) u_F = z(t) - phi(t)' theta`` with
    ``y_F = F* y``, ``u_F = F* u``; for the general structure ``z = y_F`` and
    ``phi = [-y_F(t-1) .. -y_F(t-na), u_F(t-d) ..]`` (eq. 6); for the maglev structure
    ``z = (1 + q^-2) y_F`` and ``phi = [q^-1 y_F, (q^-1 + q^-2) u_F]`` (§5.3).

    Parameters
    ----------
    data : TimeData
        The closed-loop experiment (u, y).
    controller : RST or control.LTI
        eta_i (used for A_c(theta-hat, eta_i) and step 4).
    filter : DataFilter, array_like or (num, den)
        ``F*`` from :func:`data_filter`, or A_c* (then ``F* = (1 - q^-1)/A_c*``), or (num, den).
    parametrization : "maglev", (na, nb, d) or PlantStructure
    skip : int
        Start-up samples dropped from the sums (zero initial filter states).

    Returns
    -------
    FilteredLS
    """
    u, y = _siso_data(data)
    rst = as_rst("controller", controller, data.Ts)
    structure = _as_structure("parametrization", parametrization)
    num, den = _filter_polys(filter)
    if not _stable(den):
        raise DataError("the data filter's denominator is unstable; never filter with it (step 2)")
    skip = as_int("skip", skip, 0, max(data.N - 1, 0))
    yF = signal.lfilter(num, den, y)
    uF = signal.lfilter(num, den, u)
    # A y_F - B_d u_F = (A0 y_F - B0 u_F) + sum_k theta_k (dA_k y_F - dB_k u_F) = z - phi' theta
    z = signal.lfilter(structure.A0, [1.0], yF) - signal.lfilter(structure.B0, [1.0], uF)
    phi = np.column_stack([-(signal.lfilter(structure.dA[k], [1.0], yF) - signal.lfilter(structure.dB[k], [1.0], uF))
                           for k in range(structure.n)])
    start = max(skip, structure.dA.shape[1] - 1, structure.dB.shape[1] - 1)
    phi, z = phi[start:], z[start:]
    N, n = phi.shape
    if N <= n + 1:
        raise DataError(f"filtered_ls: {n} parameters need more than {n + 1 + start} samples, got {data.N}")
    scale = np.sqrt(np.sum(phi * phi, axis=0))
    if np.any(scale == 0):
        raise DataError("filtered_ls: a regressor is identically zero (no excitation in u or y)")
    Q, Rm = linalg.qr(phi / scale, mode="economic")
    dg = np.abs(np.diag(Rm))
    if dg.min() < 1e-10 * dg.max():
        raise DataError("filtered_ls: the regression is singular; the data are not exciting enough for this structure")
    theta = linalg.solve_triangular(Rm, Q.T @ z) / scale
    res = z - phi @ theta
    V = float(res @ res / N)
    Ac = closed_loop_poly(theta, rst, structure)
    return FilteredLS(theta=theta, V=V, information=phi.T @ phi, N=N, phi=phi, z=z, structure=structure,
                      controller=rst, Ac=Ac, poles=_roots(Ac), data_name=data.name)


# --------------------------------------------------------------------------------------------
# step 4: a-priori validation
# --------------------------------------------------------------------------------------------
@dataclass
class Validation:
    """Result of :func:`validate` / :func:`compare_poles` ([HVB] §2.3, closeness of ALGORITHMS §5.3).

    Attributes
    ----------
    pairs : list of (complex, complex)
        Each dominant root of A_c* with its nearest root of A_c(theta-hat, eta_i).
    delta : float
        ``max |log z1 - log z2|`` over the pairs (distance in the s = log z plane, rad/sample).
    close : bool
        ``delta < tol``.
    """

    poles_model: np.ndarray
    poles_filter: np.ndarray
    pairs: list
    delta: float
    tol: float
    close: bool

    @property
    def message(self) -> str:
        if self.close:
            return f"dominant poles agree (delta = {self.delta:.3g} < {self.tol:g}): continue with step 5"
        return (f"dominant poles differ (delta = {self.delta:.3g} >= {self.tol:g}): repeat step 2 with "
                "another model structure or order")

    def _repr_html_(self) -> str:
        pairs = dsp.table([(dsp.num(a), dsp.num(b)) for a, b in self.pairs], ("root of A_c*", "root of A_c(theta-hat)"))
        rows = [("verdict", "close" if self.close else "not close"), ("delta", dsp.num(self.delta)),
                ("tolerance", dsp.num(self.tol)), ("next", self.message)]
        return dsp.block("A-priori validation (step 4)", dsp.kv_table(rows), pairs)


def _slog(z):
    z = np.asarray(z, complex)
    return np.log(np.abs(z) + 1e-300) + 1j * np.angle(z)


def compare_poles(poles_model: ArrayLike, poles_filter: ArrayLike, n_dominant: int | None = None,
                  tol: float = 0.05) -> Validation:
    """Compare the dominant (|z| closest to 1) roots of two pole sets ([HVB] step 4).

    Each of the ``n_dominant`` dominant roots of ``poles_filter`` (default: all of them) is
    matched to the nearest root of ``poles_model`` in the s = log z plane.

    Examples
    --------
    >>> v = compare_poles([0.89 + 0.26j, 0.89 - 0.26j, 0.23], [0.8821 + 0.2554j, 0.8821 - 0.2554j])
    >>> v.close, round(v.delta, 4)
    (True, 0.0099)
    """
    pm = np.atleast_1d(_numbers("poles_model", poles_model, "biufc")).astype(complex).ravel()
    pf = np.atleast_1d(_numbers("poles_filter", poles_filter, "biufc")).astype(complex).ravel()
    if max(pm.size, pf.size) > 10 * MAX_ORDER:
        raise DataError(f"compare_poles takes at most {10 * MAX_ORDER} poles per set, got {pm.size} and {pf.size}")
    if pm.size == 0 or pf.size == 0 or not (np.all(np.isfinite(pm)) and np.all(np.isfinite(pf))):
        raise DataError("compare_poles needs two non-empty sets of finite poles")
    tol = as_float("tol", tol, 0.0, strict_min=True)
    k = pf.size if n_dominant is None else as_int("n_dominant", n_dominant, 1, pf.size)
    dom = pf[np.argsort(-np.abs(pf), kind="stable")][:k]
    sm = _slog(pm)
    pairs, ds = [], []
    for p in dom:
        d = sm - _slog(p)
        d = d.real + 1j * ((d.imag + np.pi) % (2 * np.pi) - np.pi)  # wrap the angle difference
        j = int(np.argmin(np.abs(d)))
        pairs.append((complex(p), complex(pm[j])))
        ds.append(float(np.abs(d[j])))
    delta = max(ds)
    return Validation(poles_model=pm, poles_filter=pf, pairs=pairs, delta=delta, tol=tol, close=delta < tol)


def validate(ls: FilteredLS, filt: DataFilter, n_dominant: int | None = None, tol: float = 0.05) -> Validation:
    """Step 4: compare lambda(A_c(theta-hat, eta_i)) with lambda(A_c*) near the unit circle.

    Parameters
    ----------
    ls : FilteredLS
    filt : DataFilter
    n_dominant : int, optional
        Number of dominant roots of A_c* to compare (default all, i.e. ``deg A_c*``).
    tol : float
        Closeness threshold on delta (rad/sample in the s = log z plane).
    """
    if not isinstance(ls, FilteredLS):
        raise DataError(f"ls must be the FilteredLS of step 3, got {type(ls).__name__}")
    if not isinstance(filt, DataFilter):
        raise DataError(f"filt must be the DataFilter of step 2, got {type(filt).__name__}")
    return compare_poles(ls.poles, filt.poles, n_dominant, tol)


# --------------------------------------------------------------------------------------------
# step 5: ellipsoid
# --------------------------------------------------------------------------------------------
@dataclass
class Ellipsoid:
    """``(theta - center)' P^-1 (theta - center) <= 1`` ([HVB] eq. 10).

    Attributes
    ----------
    center : ndarray
    P : ndarray
    confidence : float or None
    chi2 : float or None
        The quantile chi^2_{n, confidence} used in (11).
    structure : PlantStructure
    """

    center: np.ndarray
    P: np.ndarray
    confidence: float | None = None
    chi2: float | None = None
    structure: PlantStructure | None = None

    @property
    def sqrtP(self) -> FloatArray:
        w, V = np.linalg.eigh(self.P)
        return (V * np.sqrt(np.clip(w, 0, None))) @ V.T

    def contains(self, theta: ArrayLike) -> bool | BoolArray:
        """Boolean (array) of membership of theta (shape (n,) or (K, n))."""
        t = np.asarray(theta, float)
        d = np.atleast_2d(t) - self.center
        q = np.einsum("ki,ij,kj->k", d, np.linalg.inv(self.P), d)
        out = q <= 1.0 + 1e-12
        return bool(out[0]) if t.ndim == 1 else out

    def boundary(self, n: int = 200) -> FloatArray:
        """n points on the boundary (2-D ellipses only), shape (n, 2)."""
        if self.center.size != 2:
            raise DataError("boundary() draws 2-D ellipses; use sample(..., surface=True) for higher dimensions")
        n = as_int("n", n, 3, 10_000_000)
        phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
        return self.center + np.column_stack([np.cos(phi), np.sin(phi)]) @ self.sqrtP.T

    def project(self, i: int = 0, j: int = 1) -> Ellipsoid:
        """The shadow of the ellipsoid on the parameters ``(i, j)``: the 2-D ellipse whose shape
        matrix is P's 2 x 2 block (the projection of ``{theta: (theta-c)' P^-1 (theta-c) <= 1}``).

        Examples
        --------
        >>> e = Ellipsoid(np.zeros(3), np.diag([1.0, 4.0, 9.0]))
        >>> e.project(2, 0).P.tolist()
        [[9.0, 0.0], [0.0, 1.0]]
        """
        k = self.center.size
        i, j = as_int("i", i, 0, k - 1), as_int("j", j, 0, k - 1)
        if i == j:
            raise DataError(f"project needs two different parameters, got i = j = {i}")
        idx = [i, j]
        return Ellipsoid(center=np.asarray(self.center, float)[idx], P=np.asarray(self.P, float)[np.ix_(idx, idx)],
                         confidence=self.confidence, chi2=self.chi2)

    def sample(self, n: int, seed: Seed = 0, surface: bool = False) -> FloatArray:
        """n parameter vectors uniformly distributed in (or on the surface of) the ellipsoid."""
        from ..checks import as_rng

        n = as_int("n", n, 1, 10_000_000)
        rng = as_rng(seed)
        k = self.center.size
        g = rng.standard_normal((n, k))
        g /= np.linalg.norm(g, axis=1, keepdims=True)
        if not surface:
            g *= rng.random((n, 1)) ** (1.0 / k)
        return self.center + g @ self.sqrtP.T

    def _repr_html_(self) -> str:
        names = None if self.structure is None else self.structure.names
        half = np.sqrt(np.clip(np.diag(self.P), 0, None))   # the ellipsoid's extent along each parameter
        rows = [("confidence", dsp.num(self.confidence)), ("chi2 quantile", dsp.num(self.chi2)),
                ("structure", "—" if self.structure is None else self.structure.name)]
        return dsp.block("Uncertainty ellipsoid (step 5)", dsp.kv_table(rows),
                         dsp.parameter_table(names, self.center, half, ("center", "half-width")))

    def to_dict(self) -> JSONDict:
        return {"center": self.center.tolist(), "P": self.P.tolist(), "confidence": self.confidence,
                "chi2": self.chi2, "structure": None if self.structure is None else self.structure.to_dict()}


def ellipsoid(ls: FilteredLS, confidence: float = 0.99) -> Ellipsoid:
    """Step 5: ``P = chi2_{n,alpha} N/(N-n) V [sum phi phi']^-1`` ([HVB] eq. 11).

    Parameters
    ----------
    ls : FilteredLS
        Step 3 result.
    confidence : float
        alpha in (0, 1) (the paper's examples: 0.99 and 0.90). The paper's "100 % confidence"
        wording is a misprint for the alpha-level ellipsoid (ALGORITHMS §7, 34).

    Returns
    -------
    Ellipsoid
    """
    if not isinstance(ls, FilteredLS):
        raise DataError(f"ls must be the FilteredLS of step 3, got {type(ls).__name__}")
    confidence = as_float("confidence", confidence, 0.0, 1.0, strict_min=True)
    if confidence >= 1.0:
        raise DataError("confidence must be below 1 (a 100 % ellipsoid is unbounded); e.g. 0.99 or 0.90")
    n, N = ls.n, ls.N
    chi2 = float(stats.chi2.ppf(confidence, n))
    P = chi2 * N / (N - n) * ls.V * np.linalg.inv(ls.information)
    P = 0.5 * (P + P.T)
    return Ellipsoid(center=ls.theta.copy(), P=P, confidence=confidence, chi2=chi2, structure=ls.structure)


def ellipsoid_from_covariance(theta: ArrayLike, covariance: ArrayLike, confidence: float = 0.99,
                              structure: StructureSpec = "maglev") -> Ellipsoid:
    """Step 5 from a stored estimate: ``P = chi2_{n,alpha} cov`` with ``cov = N/(N-n) V [sum phi phi']^-1``.

    The same ellipsoid as :func:`ellipsoid` when ``covariance`` is the least-squares covariance of
    step 3 (what a plant model on the board keeps), so steps 5-7 can start from a model item.

    Examples
    --------
    >>> e = ellipsoid_from_covariance([2.0, 0.9], [[1e-4, 0.0], [0.0, 4e-4]], 0.99)
    >>> bool(np.isclose(e.P[0, 0] / 1e-4, e.chi2)), round(e.chi2, 4)
    (True, 9.2103)
    """
    structure = _as_structure("structure", structure)
    theta = as_real_array("theta", theta, ndim=1)
    if theta.size != structure.n:
        raise DataError(f"theta has {theta.size} parameters but the parametrisation has {structure.n} "
                        f"({', '.join(structure.names)})")
    cov = _as_P(covariance, theta.size)
    confidence = as_float("confidence", confidence, 0.0, 1.0, strict_min=True)
    if confidence >= 1.0:
        raise DataError("confidence must be below 1 (a 100 % ellipsoid is unbounded); e.g. 0.99 or 0.90")
    chi2 = float(stats.chi2.ppf(confidence, theta.size))
    return Ellipsoid(center=theta.copy(), P=chi2 * cov, confidence=confidence, chi2=chi2, structure=structure)


def _as_P(P, n):
    if isinstance(P, Ellipsoid):
        P = P.P
    P = as_real_array("P", P, ndim=2)
    if P.shape != (n, n):
        raise DataError(f"P must be {n} x {n} (the size of theta), got {P.shape}")
    if not np.allclose(P, P.T, rtol=1e-8, atol=1e-14 * max(1.0, np.abs(P).max())):
        raise DataError("P must be symmetric")
    if np.linalg.eigvalsh(0.5 * (P + P.T)).min() < -1e-12 * max(1.0, np.abs(P).max()):
        raise DataError("P must be positive semidefinite")
    return 0.5 * (P + P.T)
