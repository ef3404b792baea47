"""The linear least-squares structures ARX (``A z = B x + e``, MISO and the MIMO left MFD) and FIR
(``z = B x + e``), their normal equations from lagged sums (:mod:`engines.estimate.lagged`) solved
by Cholesky or, when ill-conditioned, a chunked QR; and the argument checks and polynomial helpers
shared with the PEM structures.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from scipy import linalg, signal

from ..checks import MAX_SAMPLES, as_callable, as_float, as_int, as_real_array
from ..data import DataError, TimeData
from ..poly import is_stable_poly
from ..lti import is_stable_discrete, lsim, tf_q
from ..types import ArrayLike, FloatArray, JSONDict, Progress
from .lagged import _dots, _gram, _tsqr_arx
from .result import Estimate, nrmse_fit

__all__ = ["ARX", "FIR"]


# --------------------------------------------------------------------------------------------
# argument handling shared by the structures
# --------------------------------------------------------------------------------------------
def _signals(x: ArrayLike | TimeData, z: ArrayLike | None, Ts: float, multi_input: bool = False,
             multi_output: bool = False) -> tuple[FloatArray, FloatArray, float, str]:
    """Accept (x, z) arrays or a TimeData as x; return x (N,) or (N, m), z (N,), Ts and the data name."""
    name = ""
    if isinstance(x, TimeData):
        if z is not None:
            raise DataError("give either a TimeData as x, or the arrays x and z, not both")
        data = x
        x, z, Ts, name = data.u, data.y, data.Ts, data.name
    x = _real_signal("x", x)
    z = _real_signal("z", z)
    if x.ndim == 2 and x.shape[1] == 1:
        x = x[:, 0]
    if z.ndim == 2 and z.shape[1] == 1:
        z = z[:, 0]
    if z.ndim != 1 and not multi_output:
        raise DataError(f"z must be a single output signal here, got shape {z.shape}")
    if z.ndim == 2 and z.shape[1] == 0:
        raise DataError(f"z has no channels (shape {z.shape})")
    if x.ndim != 1 and not multi_input:
        raise DataError(f"x must be a single input signal (SISO) for this structure, got shape {x.shape}")
    if x.ndim == 2 and x.shape[1] == 0:
        raise DataError(f"x has no channels (shape {x.shape})")
    if x.shape[0] != z.shape[0]:
        raise DataError(f"x has {x.shape[0]} samples but z has {z.shape[0]}; they must have equal length")
    if z.shape[0] < 2:
        raise DataError(f"at least 2 samples are needed, got {z.shape[0]}")
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    return x, z, Ts, name


def _real_signal(name: str, v: ArrayLike | None) -> FloatArray:
    """``as_real_array(name, v, ndim=(1, 2))`` without its copy for the common valid case.

    A float64 array whose sum is finite contains no NaN/inf (they propagate into the sum), so it
    is used as it is (the engines never write into their inputs); anything else, including a sum
    that overflows, goes through the full check and its message.
    """
    # the size test comes first: summing (or copying) an absurdly large array is work before the check
    if (isinstance(v, np.ndarray) and v.dtype == np.float64 and v.ndim in (1, 2) and 0 < v.size <= MAX_SAMPLES
            and np.isfinite(np.add.reduce(v, axis=None))):
        return v
    return as_real_array(name, v, ndim=(1, 2))


def _check_orders_vs_N(N, n_par, start, what):
    if N - start <= n_par:
        raise DataError(f"{what}: {n_par} parameters need more than {n_par + start} samples, got N = {N}; "
                        "lower the orders or give more data")


def _order_seq(name, value, minimum):
    """An order given as an int or as a sequence of ints (one per input)."""
    if isinstance(value, np.ndarray) and value.ndim == 0:  # np.array(2) is one order, not a sequence
        return as_int(name, value.item(), minimum)
    if isinstance(value, (list, tuple, np.ndarray)):
        vals = tuple(as_int(f"{name}[{i}]", v, minimum) for i, v in enumerate(value))
        if not vals:
            raise DataError(f"{name} must be an integer or a non-empty sequence of integers (one per input)")
        return vals
    return as_int(name, value, minimum)


def _per_input(name, value, m):
    if isinstance(value, tuple):
        if len(value) != m:
            raise DataError(f"{name} has {len(value)} entries but the data have {m} input(s); give one per input")
        return list(value)
    return [value] * m


def _jsonable(v):
    return list(v) if isinstance(v, tuple) else v


# --------------------------------------------------------------------------------------------
# linear least squares: ARX / FIR core
# --------------------------------------------------------------------------------------------
#: condition number of the scaled normal equations up to which Cholesky is trusted
_COND_CHOL = 1e8
#: condition number of the scaled regressor above which the regression is called singular
_COND_MAX = 1e10


def _arx_blocks(zs, xs, na, nbs, nks):
    """Blocks of every output (lags 0..na) and input (lags nk..nk+nb-1) and the first equation."""
    blocks = [(z, 0, na + 1) for z in zs] + [(x, k, n) for x, n, k in zip(xs, nbs, nks) if n > 0]
    start = max([na] + [k + n - 1 for n, k in zip(nbs, nks) if n > 0])
    return blocks, start


def _ls_solve(G, r, what, tsqr=None):
    """Solve the normal equations ``G theta = r`` (r: d x p); returns theta, G^-1, E^T E or None.

    Scaled to unit diagonal; Cholesky when well conditioned, otherwise ``tsqr()`` (a callable
    returning the R factor of the scaled regressor with the p output columns last and the scales)
    when given; then the residual cross-products ``E^T E`` come with it.
    """
    d = G.shape[0]
    if not (np.all(np.isfinite(G)) and np.all(np.isfinite(r))):
        raise DataError(f"{what}: the sums of products overflow; the data are too large, scale them")
    dg = np.diag(G)
    if np.any(dg <= 0):
        raise DataError(f"{what}: the regression is singular (a regressor is identically zero; "
                        "the input may be zero or the orders too high)")
    s = np.sqrt(dg)
    Gs = G / np.outer(s, s)
    w = linalg.eigvalsh(Gs)
    if w[0] > 0 and w[-1] / w[0] <= _COND_CHOL:
        cf = linalg.cho_factor(Gs)
        theta = linalg.cho_solve(cf, r / s[:, None]) / s[:, None]
        Ginv = linalg.cho_solve(cf, np.eye(d)) / np.outer(s, s)
        return theta, Ginv, None
    if tsqr is None:
        raise DataError(f"{what}: the regression is singular or nearly so (condition of the normal "
                        f"equations {w[-1] / max(w[0], 1e-300):.3g}); the data are not exciting enough "
                        "for these orders: lower them or use a richer input")
    R, scale = tsqr()
    R11 = R[:d, :d]
    sv = linalg.svdvals(R11)
    if sv[-1] <= sv[0] / _COND_MAX:
        raise DataError(f"{what}: the regression is singular (condition > {_COND_MAX:.0e}); the data are not "
                        "exciting enough for these orders: lower them or use a richer input")
    theta_s = linalg.solve_triangular(R11, R[:d, d:])
    Ri = linalg.solve_triangular(R11, np.eye(d))
    sc, so = scale[:d], scale[d:]
    R22 = R[d:, d:] * so
    return theta_s * so / sc[:, None], (Ri @ Ri.T) / np.outer(sc, sc), R22.T @ R22


def _arx_core(z, xs, na, nbs, nks, what="ARX"):
    """Least-squares ARX ``A z = B x + e`` with several inputs and (for 2-D z) several outputs.

    Common regressor ``phi = [-z_1(t-1..na), ..., -z_p(t-1..na), x_1(t-nk_1..), ...]`` for every
    output. Returns theta (d,) or (d, p), G^-1 = (Phi^T Phi)^-1, the residual sum of squares (float)
    or the p x p cross-products E^T E, the number of equations and the solver used.
    """
    zs = [z] if z.ndim == 1 else [z[:, i] for i in range(z.shape[1])]
    p = len(zs)
    N = zs[0].shape[0]
    blocks, start = _arx_blocks(zs, xs, na, nbs, nks)
    d = p * na + sum(nbs)
    _check_orders_vs_N(N, d, start, what)
    M = _gram(blocks, start, N)
    # indices in M: output i has its lag 0 at i (na + 1); regressors are everything else
    out_idx = np.arange(p) * (na + 1)
    reg_idx = np.concatenate([i * (na + 1) + np.arange(1, na + 1) for i in range(p)] +
                             [p * (na + 1) + np.arange(sum(nbs))]).astype(int)
    sign = np.concatenate([-np.ones(p * na), np.ones(sum(nbs))])
    G = M[np.ix_(reg_idx, reg_idx)] * np.outer(sign, sign)
    r = M[np.ix_(reg_idx, out_idx)] * sign[:, None]
    ZZ = M[np.ix_(out_idx, out_idx)]
    colnorm = np.sqrt(np.clip(np.diag(G), 1e-300, None))
    theta, Ginv, EE = _ls_solve(G, r, what, lambda: _tsqr_arx(zs, xs, na, nbs, nks, start, colnorm))
    solver = "tsqr" if EE is not None else "cholesky"
    if EE is None:
        # E^T E = Z^T Z - theta^T r at the LS solution has absolute error ~ eps z^T z: recompute it
        # from the residuals (FIR filtering) when that error would matter
        EE = ZZ - theta.T @ r
        EE = (EE + EE.T) / 2
        if np.any(np.diag(EE) < 1e-6 * np.diag(ZZ)):
            res = []
            for i in range(p):
                e = zs[i].copy()
                for j in range(p):
                    e += np.convolve(zs[j], np.r_[0.0, theta[j * na:(j + 1) * na, i]])[:N]
                o = p * na
                for x, n, k in zip(xs, nbs, nks):
                    if n:
                        e -= np.convolve(x, np.r_[np.zeros(k), theta[o:o + n, i]])[:N]
                    o += n
                res.append(e[start:])
            EE = np.array([[float(_dots(a, b, [0], [0], N - start)[0]) for b in res] for a in res])
    if z.ndim == 1:
        return theta[:, 0], Ginv, float(max(EE[0, 0], 0.0)), N - start, solver
    return theta, Ginv, EE, N - start, solver


def _stable_poly(a):
    return is_stable_poly(np.asarray(a, float))


def _reflect(p, rmax=0.999):
    """Monic polynomial with roots outside (or near) the unit circle reflected to radius <= rmax."""
    p = np.asarray(p, float)
    if p.size <= 1 or _stable_poly(p) and np.all(np.abs(np.roots(p)) <= rmax):
        return p
    r = np.roots(p)
    r = np.where(np.abs(r) > 1, 1 / np.conj(r), r)
    big = np.abs(r) > rmax
    r[big] = rmax * r[big] / np.abs(r[big])
    return np.real(np.poly(r))


def _simulate(Bs, A, xs):
    """Noise-free output sum_i B_i/A x_i (None when A is unstable)."""
    if not _stable_poly(A):
        return None
    out = signal.lfilter(Bs[0], A, xs[0])
    for B, x in zip(Bs[1:], xs[1:]):
        out += signal.lfilter(B, A, x)
    return out


def _tf_miso(Bs, den, Ts):
    """1 x m transfer function B_i / den from ascending q^-1 arrays (padded to equal length)."""
    if len(Bs) == 1:
        return tf_q(Bs[0], den, Ts)
    nums, dens = [], []
    for B in Bs:
        n = max(len(B), len(den))
        nums.append(np.pad(np.asarray(B, float), (0, n - len(B))))
        dens.append(np.pad(np.asarray(den, float), (0, n - len(den))))
    return control.tf([nums], [dens], Ts)


def _progress(progress):
    cb = as_callable("progress", progress)
    return cb if cb is not None else (lambda f, msg: None)


# --------------------------------------------------------------------------------------------
# ARX and FIR
# --------------------------------------------------------------------------------------------
def _trivial():
    return {"C": np.ones(1), "D": np.ones(1), "F": np.ones(1)}


@dataclass(frozen=True)
class ARX:
    """ARX structure ``A(q) z = B(q) x + e`` estimated by linear least squares.

    Parameters
    ----------
    na : int
        Number of poles (degree of A).
    nb : int or sequence of int
        Number of B coefficients (one entry per input for several inputs; an int is used for
        every input).
    nk : int or sequence of int
        Input delay in samples (one entry per input for several inputs).

    Notes
    -----
    The equations run over ``t = max(na, nk + nb - 1) .. N-1`` (no assumption on the data before
    the record). Normal equations from lagged-product sums (module docstring); covariance
    ``lambda (Phi^T Phi)^-1`` with ``lambda = SSR / (N_eq - d)``. With several inputs ``x`` is
    ``(N, m)``; ``parameters`` are ``a, b_1, ..., b_m`` and ``details["B"]`` has one row per input.

    With several outputs (``z`` of shape ``(N, p)``) the model is the left matrix fraction
    ``A(q) z = B(q) x + e`` with ``A = I + A_1 q^-1 + ... + A_na q^-na`` (full p x p matrices,
    degree ``na`` for every entry) and ``B_ij`` of ``nb_j`` coefficients from delay ``nk_j``. All
    outputs share one regressor, so one factorisation solves all rows. ``parameters`` are stacked
    per output row ``i``: ``A_i1(1..na), ..., A_ip(1..na), B_i1, ..., B_im``; ``covariance`` is
    ``Lambda kron (Phi^T Phi)^-1`` with ``Lambda`` (``details["lambda"]``) the p x p innovation
    covariance; ``model`` and ``noise_model`` (``A^-1``) are state-space (observer form);
    ``details["A"]`` is (p, p, na+1), ``details["B"]`` (p, m, max nk+nb); ``fit`` is the mean of
    ``details["fit_per_output"]``.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> u = np.random.default_rng(0).standard_normal(500)
    >>> y = lfilter([0, 0.5], [1, -0.8], u)
    >>> est = ARX(1, 1, 1).fit(u, y)
    >>> np.round(est.parameters, 6)
    array([-0.8,  0.5])
    """

    na: int
    nb: Any
    nk: Any = 1

    def __post_init__(self):
        object.__setattr__(self, "na", as_int("na", self.na, 0))
        object.__setattr__(self, "nb", _order_seq("nb", self.nb, 0))
        object.__setattr__(self, "nk", _order_seq("nk", self.nk, 0))
        nbs = self.nb if isinstance(self.nb, tuple) else (self.nb,)
        if isinstance(self.nb, tuple) and isinstance(self.nk, tuple) and len(self.nb) != len(self.nk):
            raise DataError(f"nb has {len(self.nb)} entries but nk has {len(self.nk)}; give one per input")
        if self.na + sum(nbs) == 0:
            raise DataError("ARX needs na + nb >= 1")

    @property
    def n_params(self) -> int:
        return self.na + (sum(self.nb) if isinstance(self.nb, tuple) else self.nb)

    def settings(self) -> JSONDict:
        return {"structure": "ARX", "na": self.na, "nb": _jsonable(self.nb), "nk": _jsonable(self.nk)}

    def fit(self, x: ArrayLike | TimeData, z: ArrayLike | None = None, Ts: float = 1.0,
            progress: Progress = None) -> Estimate:
        """Estimate the model from input ``x`` (N,) or (N, m) and output ``z`` (N,) or (N, p).

        Parameters
        ----------
        x : array_like or TimeData
            Input samples, or a TimeData (then ``z`` must be None and Ts is taken from it).
        z : array_like
            Output samples.
        Ts : float
            Sampling period (> 0).
        progress : callable, optional
            ``progress(fraction, message)``.

        Returns
        -------
        Estimate
        """
        report = _progress(progress)
        x, z, Ts, name = _signals(x, z, Ts, multi_input=True, multi_output=True)
        xs = [x] if x.ndim == 1 else [x[:, i] for i in range(x.shape[1])]
        m = len(xs)
        nbs = _per_input("nb", self.nb, m)
        nks = _per_input("nk", self.nk, m)
        na = self.na
        report(0.0, "ARX: normal equations")
        if z.ndim == 2:
            est = self._fit_mimo(xs, z, Ts, name, nbs, nks)
            report(1.0, "ARX: done")
            return est
        theta, Ginv, ssr, neq, solver = _arx_core(z, xs, na, nbs, nks, "ARX")
        d = theta.size
        lam = ssr / max(neq - d, 1)
        A = np.concatenate([[1.0], theta[:na]])
        Bs, o = [], na
        for n, k in zip(nbs, nks):
            Bs.append(np.concatenate([np.zeros(k if n else max(k, 1)), theta[o:o + n]]))
            o += n
        model = _tf_miso(Bs, A, Ts)
        zsim = _simulate(Bs, A, xs)
        if m == 1:
            Bd = Bs[0]
        else:
            L = max(len(B) for B in Bs)
            Bd = np.array([np.pad(B, (0, L - len(B))) for B in Bs])
        report(1.0, "ARX: done")
        return Estimate(
            model=model, method="ARX", settings=self.settings(), parameters=theta, covariance=lam * Ginv,
            loss=ssr / neq, fit=None if zsim is None else nrmse_fit(z, zsim),
            details={"A": A, "B": Bd, **_trivial(), "noise_model": tf_q([1.0], A, Ts), "lambda": lam,
                     "solver": solver},
            data_name=name,
        )


    def _fit_mimo(self, xs, Z, Ts, name, nbs, nks):
        """p outputs: one least-squares problem with a common regressor, solved for all outputs."""
        na, p, m = self.na, Z.shape[1], len(xs)
        theta, Ginv, EE, neq, solver = _arx_core(Z, xs, na, nbs, nks, "ARX")
        d = theta.shape[0]
        Lam = EE / max(neq - d, 1)
        Apm = np.zeros((p, p, na + 1))
        Apm[:, :, 0] = np.eye(p)
        for j in range(p):
            Apm[:, j, 1:] = theta[j * na:(j + 1) * na].T
        Lb = max([1] + [k + n for n, k in zip(nbs, nks) if n])
        Bpm = np.zeros((p, m, Lb))
        o = p * na
        for i, (n, k) in enumerate(zip(nbs, nks)):
            Bpm[:, i, k:k + n] = theta[o:o + n].T
            o += n
        model = left_mfd_ss(Apm, Bpm, Ts)
        noise = left_mfd_ss(Apm, np.eye(p)[:, :, None], Ts)
        fits = None
        if model.nstates == 0 or is_stable_discrete(np.linalg.eigvals(model.A)):
            Zs = lsim(model, np.column_stack(xs))
            fits = [nrmse_fit(Z[:, i], Zs[:, i]) for i in range(p)]
        return Estimate(
            model=model, method="ARX", settings=self.settings(), parameters=theta.T.ravel(),
            covariance=np.kron(Lam, Ginv), loss=float(np.trace(EE)) / (neq * p),
            fit=None if fits is None else float(np.mean(fits)),
            details={"A": Apm, "B": Bpm, **_trivial(), "noise_model": noise, "lambda": Lam,
                     "solver": solver, "fit_per_output": fits},
            data_name=name,
        )


def left_mfd_ss(Apm: FloatArray, Bpm: FloatArray, Ts: float) -> control.StateSpace:
    """State space (observer form) of ``A(q)^-1 B(q)`` for polynomial matrices in q^-1.

    ``Apm`` (p, p, na+1) with ``A_0 = I``, ``Bpm`` (p, m, nb+1); states ``p * n``, ``n`` the
    largest degree; ``y = x_1 + B_0 u``, ``x_i(t+1) = x_{i+1}(t) - A_i y(t) + B_i u(t)``.
    """
    p, m = Apm.shape[0], Bpm.shape[1]
    n = max(Apm.shape[2], Bpm.shape[2]) - 1
    Ak = np.zeros((n + 1, p, p))
    Bk = np.zeros((n + 1, p, m))
    Ak[:Apm.shape[2]] = np.moveaxis(Apm, 2, 0)
    Bk[:Bpm.shape[2]] = np.moveaxis(Bpm, 2, 0)
    D = Bk[0]
    if n == 0:
        return control.ss(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)), D, Ts)
    A = np.zeros((p * n, p * n))
    B = np.zeros((p * n, m))
    for i in range(n):  # loop over degrees
        A[i * p:(i + 1) * p, :p] = -Ak[i + 1]
        if i + 1 < n:
            A[i * p:(i + 1) * p, (i + 1) * p:(i + 2) * p] = np.eye(p)
        B[i * p:(i + 1) * p] = Bk[i + 1] - Ak[i + 1] @ D
    C = np.zeros((p, p * n))
    C[:, :p] = np.eye(p)
    return control.ss(A, B, C, D, Ts)


@dataclass(frozen=True)
class FIR:
    """FIR structure ``z = B(q) x + e`` (``B = b0 q^-nk + ... + b_{nb-1} q^-(nk+nb-1)``).

    Least squares as :class:`ARX` with ``na = 0``; ``nb`` and ``nk`` may be sequences (several inputs).

    Examples
    --------
    >>> import numpy as np
    >>> u = np.random.default_rng(1).standard_normal(300)
    >>> y = np.convolve(u, [0.0, 1.0, 0.5])[:300]
    >>> np.round(FIR(3, 0).fit(u, y).parameters, 8)
    array([0. , 1. , 0.5])
    """

    nb: Any
    nk: Any = 0

    def __post_init__(self):
        object.__setattr__(self, "nb", _order_seq("nb", self.nb, 1))
        object.__setattr__(self, "nk", _order_seq("nk", self.nk, 0))

    @property
    def n_params(self) -> int:
        return sum(self.nb) if isinstance(self.nb, tuple) else self.nb

    def settings(self) -> JSONDict:
        return {"structure": "FIR", "nb": _jsonable(self.nb), "nk": _jsonable(self.nk)}

    def fit(self, x: ArrayLike | TimeData, z: ArrayLike | None = None, Ts: float = 1.0,
            progress: Progress = None) -> Estimate:
        """Estimate the FIR model; arguments as :meth:`ARX.fit`."""
        est = ARX(0, self.nb, self.nk).fit(x, z, Ts, progress)
        est.method = "FIR"
        est.settings = self.settings()
        p = est.model.noutputs
        est.details["noise_model"] = (tf_q([1.0], [1.0], est.model.dt) if p == 1 else
                                      control.ss(np.zeros((0, 0)), np.zeros((0, p)), np.zeros((p, 0)),
                                                 np.eye(p), est.model.dt))
        return est
