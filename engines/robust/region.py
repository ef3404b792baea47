"""Step 6 and the robust test: the performance region D ([HVB] §2.5.1), the zero-exclusion robust margin
(ALGORITHMS §5.6), the brute-force sample check and the closed-loop poles for the ellipse boundary (Fig. 3b)."""
from __future__ import annotations

from dataclasses import dataclass
import numpy as np
from ..checks import as_float, as_int
from ..data import DataError
from ..poly import roots as _roots
from .rst import SAMPLE_CHECK_MAX, _affine_ac, as_rst, _as_structure, _numbers
from .estimation import Ellipsoid, _as_P
from .. import display as dsp
from ..types import (ArrayLike, BoolArray, ComplexArray, ExecutorLike, FloatArray, JSONDict, LTIModel, Seed,
                     StructureSpec)
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotations only
    from .rst import RST


# --------------------------------------------------------------------------------------------
# step 6: performance region
# --------------------------------------------------------------------------------------------
class DRegion:
    """Generalised stability region D of [HVB] §2.5.1: speed omega_min and damping zeta_min.

    ``z = e^s`` with ``s = -zeta w0 + i w0 sqrt(1 - zeta^2)`` (w0 in rad/sample) is in D iff
    ``w0 > omega_min`` and ``zeta > zeta_min``; the boundary is ``kappa(w) e^{iw}``, w in [0, pi].

    Parameters
    ----------
    omega_min : float
        Minimum natural frequency in rad/sample, in (0, pi).
    zeta_min : float
        Minimum relative damping, in [0, 1).

    Examples
    --------
    >>> D = DRegion(0.05, 0.7)
    >>> round(float(D.kappa(0.0)), 6), bool(D.contains(0.9465)), bool(D.contains(0.9515))
    (0.951229, True, False)
    """

    __slots__ = ("omega_min", "zeta_min")
    omega_min: float
    zeta_min: float

    def __init__(self, omega_min: float, zeta_min: float) -> None:
        object.__setattr__(self, "omega_min", as_float("omega_min", omega_min, 0.0, np.pi, strict_min=True))
        zeta = as_float("zeta_min", zeta_min, 0.0, 1.0)
        if zeta >= 1.0:
            raise DataError("zeta_min must be below 1 (zeta_min = 1 leaves only the real axis), got 1.0")
        object.__setattr__(self, "zeta_min", zeta)

    def __setattr__(self, k, v):
        raise AttributeError("DRegion is immutable")

    def __reduce__(self):
        # pickling (a process pool's worker): __init__ refuses nothing it made
        return (type(self), (self.omega_min, self.zeta_min))

    def __repr__(self):
        return f"DRegion(omega_min={self.omega_min:g}, zeta_min={self.zeta_min:g})"

    def __eq__(self, other):
        return isinstance(other, DRegion) and (self.omega_min, self.zeta_min) == (other.omega_min, other.zeta_min)

    __hash__ = None  # type: ignore[assignment]  # compared by value: unhashable on purpose

    @property
    def omega_break(self) -> float:
        """``omega_min sqrt(1 - zeta_min^2)``: where the circle branch meets the damping branch."""
        return self.omega_min * np.sqrt(1.0 - self.zeta_min ** 2)

    def kappa(self, omega: ArrayLike) -> FloatArray:
        """Boundary radius kappa(omega) for omega in [0, pi] (vectorised)."""
        w = np.abs(_numbers("omega", omega, "biuf").astype(float))
        k1 = np.exp(-np.sqrt(np.clip(self.omega_min ** 2 - w ** 2, 0.0, None)))
        k2 = np.exp(-self.zeta_min / np.sqrt(1.0 - self.zeta_min ** 2) * w)
        return np.minimum(k1, k2)

    def depth(self, z: ArrayLike) -> FloatArray:
        """``log kappa(|arg z|) - log |z|``: positive inside D, zero on the boundary."""
        z = _numbers("z", z, "biufc").astype(complex)
        return np.log(self.kappa(np.abs(np.angle(z)))) - np.log(np.abs(z) + 1e-300)

    def contains(self, z: ArrayLike) -> BoolArray:
        """True where ``|z| < kappa(|arg z|)`` (vectorised)."""
        return self.depth(z) > 0

    def boundary(self, n: int = 2000, full: bool = False) -> ComplexArray:
        """About n points of the boundary ``kappa(w) e^{iw}``, w in [0, pi] (``full``: both halves).

        Half of the points are spread uniformly over [0, pi], half over [0, 4 omega_min] where
        the dominant poles are; the break point and both ends w = 0 and w = pi (exactly real
        points) are included.
        """
        n = as_int("n", n, 4, 10_000_000)
        w = self._grid(n)
        z = self.kappa(w) * np.exp(1j * w)
        z[w == 0.0] = self.kappa(0.0)
        z[w == np.pi] = -self.kappa(np.pi)
        if full:
            z = np.concatenate([z, np.conj(z[::-1][1:-1])])
        return z

    def _grid(self, n):
        n1 = n // 2
        w_hi = min(4.0 * self.omega_min, np.pi)
        w = np.concatenate([np.linspace(0.0, np.pi, n - n1), np.linspace(0.0, w_hi, n1 + 2)[1:-1],
                            [self.omega_break]])
        return np.unique(w)

    def to_dict(self) -> JSONDict:
        return {"omega_min": self.omega_min, "zeta_min": self.zeta_min}

    @classmethod
    def from_dict(cls, d: JSONDict) -> DRegion:
        return cls(d["omega_min"], d["zeta_min"])


def _as_region(region):
    if not isinstance(region, DRegion):
        raise DataError(f"region must be a DRegion(omega_min, zeta_min), got {type(region).__name__}")
    return region


# --------------------------------------------------------------------------------------------
# robust performance: the zero-exclusion margin and the brute-force check
# --------------------------------------------------------------------------------------------
def _rho(c0, G, P, z):
    """Smallest ellipsoid radius bringing A_c(theta, z) to zero at each boundary point z (vectorised).

    Element-wise numpy only (Horner over the few coefficients, explicit quadratic forms): no BLAS
    calls, which thrash when the machine is loaded.
    """
    z = np.asarray(z, complex)
    # boundary points on the real axis must be exactly real (rank-1 test below)
    z = np.where(np.abs(z.imag) <= 1e-12 * np.abs(z), z.real + 0j, z)
    zi = 1.0 / z
    L = c0.size
    n = G.shape[0]
    c = np.full(z.shape, c0[L - 1], complex)
    for l in range(L - 2, -1, -1):
        c = c * zi + c0[l]
    g = []
    for k in range(n):
        gk = np.full(z.shape, G[k, L - 1], complex)
        for l in range(L - 2, -1, -1):
            gk = gk * zi + G[k, l]
        g.append(gk)
    cr, ci = c.real, c.imag
    a = np.zeros(z.shape)
    b = np.zeros(z.shape)
    d = np.zeros(z.shape)
    for i in range(n):
        for j in range(n):
            if P[i, j] != 0:
                a += P[i, j] * g[i].real * g[j].real
                b += P[i, j] * g[i].real * g[j].imag
                d += P[i, j] * g[i].imag * g[j].imag
    det = a * d - b * b
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rho2 = (d * cr * cr - 2 * b * cr * ci + a * ci * ci) / det
        full = det > 1e-13 * (a * d) + 1e-300
        # rank <= 1 (real boundary points, or theta moves A_c along one direction only):
        # M M' = lam e e', solvable iff c is parallel to e; rho = |e.c| / sqrt(lam)
        lam = a + d
        lam_s = np.where(lam > 0, lam, 1.0)
        ex = np.sqrt(np.where(lam > 0, a / lam_s, 1.0))
        ey = np.where(b < 0, -1.0, 1.0) * np.sqrt(np.where(lam > 0, d / lam_s, 0.0))
        along = ex * cr + ey * ci
        across = np.abs(-ey * cr + ex * ci)
        cn = np.hypot(cr, ci)
        ok1 = (lam > 0) & (across <= 1e-9 * (cn + 1e-300) + 1e-14)
        rho1 = np.where(ok1, np.abs(along) / np.sqrt(lam_s), np.inf)
        rho = np.where(full, np.sqrt(np.clip(rho2, 0, None)), rho1)
    return np.where(cn == 0, 0.0, rho)


def _nominal_ok(c0, region):
    r = _roots(c0)
    return r.size == 0 or bool(np.all(region.contains(r)))


def _margin_core(c0, G, P, region, w, refine, n_refine=6, zooms=3, nominal=True):
    """(mu, omega at the minimum) on the grid w, refining the n_refine smallest local minima.

    Refinement: each local minimum of the grid is re-gridded on its two neighbouring intervals
    (33 points), ``zooms`` times, which locates it to about 1e-7 rad with few vectorised calls.
    """
    if nominal and not _nominal_ok(c0, region):
        return 0.0, None
    z = region.kappa(w) * np.exp(1j * w)
    rho = _rho(c0, G, P, z)
    j = int(np.argmin(rho))
    mu, w_at = float(rho[j]), float(w[j])
    if not refine or not np.isfinite(mu) or w.size < 3:
        return mu, w_at
    inner = np.flatnonzero((rho[1:-1] <= rho[:-2]) & (rho[1:-1] <= rho[2:])) + 1
    inner = inner[np.argsort(rho[inner])][:n_refine]
    for j in inner.tolist():
        lo, hi = w[j - 1], w[j + 1]
        for _ in range(zooms):
            ww = np.linspace(lo, hi, 33)
            rr = _rho(c0, G, P, region.kappa(ww) * np.exp(1j * ww))
            k = int(np.argmin(rr))
            if rr[k] < mu:
                mu, w_at = float(rr[k]), float(ww[k])
            lo, hi = ww[max(k - 1, 0)], ww[min(k + 1, 32)]
    return mu, w_at


def robust_margin(controller: RST | LTIModel, theta: ArrayLike, P: ArrayLike | Ellipsoid, region: DRegion,
                  structure: StructureSpec = "maglev", n: int = 2000, refine: bool = True) -> float:
    """Exact robust-performance margin of a controller for the ellipsoid (zero exclusion, ALGORITHMS §5.6).

    ``A_c(theta', eta)(z)`` is affine in theta' with constant term 1, so its roots can leave D
    only through the boundary of D. The margin is
    ``mu = min over boundary points z0 of min{ sqrt((theta'-theta)' P^-1 (theta'-theta)) :
    A_c(theta', z0) = 0 }`` when the nominal poles are in D, and 0 otherwise. ``mu > 1`` means every
    plant of the ellipsoid ``(theta'-theta)' P^-1 (theta'-theta) <= 1`` has all its closed-loop
    poles in D (robust performance); ``mu`` is also the factor by which the ellipsoid can be
    scaled before the first plant leaves D.

    Parameters
    ----------
    controller : RST or control.LTI
    theta : array_like
        Nominal plant parameters (ellipsoid center).
    P : array_like or Ellipsoid
        Ellipsoid matrix of (10).
    region : DRegion
    structure : "maglev", (na, nb, d) or PlantStructure
    n : int
        Boundary grid points; the grid minimum is then refined by a bounded scalar search.
    refine : bool

    Returns
    -------
    float
    """
    structure = _as_structure("structure", structure)
    theta = structure.check_theta("theta", theta)
    P = _as_P(P, structure.n)
    region = _as_region(region)
    rst = as_rst("controller", controller)
    n = as_int("n", n, 4, 10_000_000)
    c0, G = _affine_ac(structure, rst, theta)
    return _margin_core(c0, G, P, region, region._grid(n), refine)[0]


def margin_profile(controller: RST | LTIModel, theta: ArrayLike, P: ArrayLike | Ellipsoid, region: DRegion,
                   structure: StructureSpec = "maglev", n: int = 2000) -> tuple[FloatArray, ComplexArray, FloatArray]:
    """``(w, z, rho)`` along the boundary of D (for plots of the zero-exclusion test)."""
    structure = _as_structure("structure", structure)
    theta = structure.check_theta("theta", theta)
    P = _as_P(P, structure.n)
    region = _as_region(region)
    rst = as_rst("controller", controller)
    w = region._grid(as_int("n", n, 4, 10_000_000))
    z = region.kappa(w) * np.exp(1j * w)
    c0, G = _affine_ac(structure, rst, theta)
    return w, z, _rho(c0, G, P, z)


@dataclass
class SampleCheck:
    """Result of :func:`sample_check` (brute-force confirmation of robust performance)."""

    n: int
    n_outside: int
    worst_depth: float
    poles: np.ndarray
    thetas: np.ndarray

    @property
    def all_inside(self) -> bool:
        return self.n_outside == 0

    def _repr_html_(self) -> str:
        rows = [("samples", self.n), ("outside D", self.n_outside),
                ("verdict", "every sampled plant inside D" if self.all_inside else "some plants outside D"),
                ("worst depth", dsp.num(self.worst_depth))]
        return dsp.block("Sample check", dsp.kv_table(rows))


def _batch_roots(C):
    """Roots of z^L c(z^-1) for each row of C (K, L+1), c[:, 0] = 1; batched companion eigenvalues."""
    K, L1 = C.shape
    L = L1 - 1
    if L == 0:
        return np.zeros((K, 0), complex)
    comp = np.zeros((K, L, L))
    comp[:, 0, :] = -C[:, 1:] / C[:, :1]
    if L > 1:
        comp[:, np.arange(1, L), np.arange(L - 1)] = 1.0
    return np.linalg.eigvals(comp)


def _roots_and_depth(C, region):
    """Closed-loop poles of the rows of C and their depth in the region (one chunk of sample_check);
    ``region`` a DRegion or its ``(omega_min, zeta_min)`` (DRegion does not pickle)."""
    if not isinstance(region, DRegion):
        region = DRegion(*region)
    poles = _batch_roots(C)
    return poles, region.depth(poles) if poles.size else np.full((C.shape[0], 1), np.inf)


def sample_check(controller: RST | LTIModel, ell: Ellipsoid, region: DRegion, n: int = 10_000, seed: Seed = 0,
                 surface_fraction: float = 0.5, structure: StructureSpec | None = None,
                 executor: ExecutorLike = None) -> SampleCheck:
    """Brute-force check: sample plants of the ellipsoid, report how many have poles outside D.

    Parameters
    ----------
    controller : RST or control.LTI
    ell : Ellipsoid
    region : DRegion
    n : int
        Number of sampled plants (``surface_fraction`` of them on the surface, where the worst
        plants are, the rest uniformly inside).
    seed : int
    structure : optional
        Defaults to the ellipsoid's structure.
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Where the pole computations run (one chunk of samples per worker); the samples are drawn
        here, so the result is identical to the in-process one.
    """
    if not isinstance(ell, Ellipsoid):
        raise DataError(f"ell must be an Ellipsoid, got {type(ell).__name__}")
    structure = _as_structure("structure", structure if structure is not None else (ell.structure or "maglev"))
    region = _as_region(region)
    rst = as_rst("controller", controller)
    n = as_int("n", n, 1, SAMPLE_CHECK_MAX)
    seed = as_int("seed", seed, 0, 2 ** 32 - 2)   # seed and seed + 1 are used
    frac = as_float("surface_fraction", surface_fraction, 0.0, 1.0)
    ns = int(round(n * frac))
    parts = ([ell.sample(ns, seed, surface=True)] if ns else []) + ([ell.sample(n - ns, seed + 1)] if ns < n else [])
    th = np.vstack(parts)
    c0, G = _affine_ac(structure, rst, ell.center)
    C = c0[None, :] + (th - ell.center) @ G
    if executor is None:
        poles, dep = _roots_and_depth(C, region)
    else:
        from ..estimate.select import map_chunks

        parts = map_chunks(_roots_and_depth, C, executor, (region.omega_min, region.zeta_min))
        poles, dep = np.vstack([p for p, _ in parts]), np.vstack([d for _, d in parts])
    worst = dep.min(axis=1)
    return SampleCheck(n=n, n_outside=int(np.sum(worst <= 0)), worst_depth=float(worst.min()), poles=poles, thetas=th)


def boundary_poles(ell: Ellipsoid, controller: RST | LTIModel, n: int = 120,
                   structure: StructureSpec | None = None) -> ComplexArray:
    """Closed-loop poles ``lambda(A_c(theta, eta))`` for ``n`` plants theta on the boundary of a 2-D
    ellipse ([HVB] Fig. 3b), shape (n, deg A_c); batched companion eigenvalues.

    Examples
    --------
    >>> from engines.robust import RST
    >>> K = RST([1, -0.11], [0.1344, -0.091], 0.0499)
    >>> e = Ellipsoid(center=np.array([2.0203, 0.9217]), P=1e-4 * np.eye(2))
    >>> boundary_poles(e, K, n=8).shape
    (8, 3)
    """
    if not isinstance(ell, Ellipsoid):
        raise DataError(f"ell must be an Ellipsoid (step 5), got {type(ell).__name__}")
    structure = _as_structure("structure", structure if structure is not None else (ell.structure or "maglev"))
    if structure.n != ell.center.size:
        raise DataError(f"the parametrisation has {structure.n} parameters ({', '.join(structure.names)}) but the "
                        f"ellipse has {ell.center.size}")
    rst = as_rst("controller", controller)
    th = ell.boundary(as_int("n", n, 3, 100_000))
    c0, G = _affine_ac(structure, rst, ell.center)
    C = c0 + (th - ell.center) @ G
    return _batch_roots(C)
