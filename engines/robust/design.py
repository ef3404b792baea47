"""Step 7: pole placement with fixed factors ([HVB] §2.5.2) and the robust synthesis (§2.5.3)."""
from __future__ import annotations

from dataclasses import dataclass, field
import numpy as np
from scipy import optimize
from ..checks import MAX_ORDER, as_callable, as_choice, as_float, as_int
from ..data import DataError
from ..poly import padd as _padd, pmul as _pmul
from ..poly import roots as _roots, trim as _trimb
from .rst import DESIGN_MAX_CHECK, DESIGN_MAX_EVALUATIONS, DESIGN_MAX_WORK, RST, _affine_ac, _affine_ac_rs, _as_structure, _numbers, _poly
from .estimation import _as_P
from .region import _as_region, _margin_core
from ..types import ArrayLike, FloatArray, Progress, StructureSpec
from .. import display as dsp
from .tables import poles_row, rst_rows
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # annotations only
    from .estimation import Ellipsoid
    from .region import DRegion


# --------------------------------------------------------------------------------------------
# step 7: pole placement and robust synthesis
# --------------------------------------------------------------------------------------------
def diophantine(A: ArrayLike, B: ArrayLike, Ac: ArrayLike, Rfix: ArrayLike = 1.0,
                Sfix: ArrayLike = 1.0) -> tuple[FloatArray, FloatArray]:
    """Minimal-degree solution of ``(A R_fix) R' + (B S_fix) S' = A_c`` ([HVB] §2.5.2, ALGORITHMS §5.6).

    ``deg R' = deg(B S_fix) - 1`` (R' monic), ``deg S' = deg(A R_fix) - 1``; ``A_c`` may have at
    most ``deg(A R_fix) + deg(B S_fix) - 1`` degree (missing poles are put at the origin).

    Returns
    -------
    R, S : ndarray
        ``R = R' R_fix`` and ``S = S' S_fix`` (ascending q^-1).

    Examples
    --------
    >>> R, S = diophantine([1, -2.0203, 1], [0, 0.9217, 0.9217], [1, -2.006424, 1.262235, -0.193875])
    >>> R.round(4).tolist(), S.round(4).tolist()
    ([1.0, -0.11], [0.1344, -0.091])
    """
    A = _poly("A", A, monic=True)
    B = _poly("B", B)
    Ac = _poly("Ac", Ac, monic=True)
    Rfix = _poly("Rfix", Rfix, monic=True)
    Sfix = _poly("Sfix", Sfix)
    if B[0] != 0:
        raise DataError("B must be strictly causal (B[0] = 0, delay d >= 1)")
    a = _trimb(_pmul(A, Rfix) / (A[0] * Rfix[0]))
    b = _trimb(_pmul(B, Sfix))
    na_, nb_ = a.size - 1, b.size - 1
    if nb_ < 1 or not np.any(b):
        raise DataError("B S_fix is zero: the plant cannot be controlled")
    nr, ns = nb_ - 1, na_ - 1            # degrees of R', S'
    L = na_ + nb_                        # number of coefficients of A_c (degree L - 1)
    Ac = _trimb(Ac / Ac[0])
    if Ac.size > L:
        raise DataError(f"A_c has degree {Ac.size - 1} but the fixed factors allow at most {L - 1} closed-loop poles "
                        f"(deg(A R_fix) + deg(B S_fix) - 1)")
    if ns < 0:
        raise DataError("deg(A R_fix) must be at least 1")
    rhs = np.pad(Ac, (0, L - Ac.size))
    M = _sylvester(a, b)
    if np.linalg.cond(M) > 1e12:
        raise DataError("the Sylvester matrix is singular: A R_fix and B S_fix have a common factor "
                        "(e.g. a fixed factor cancels a plant pole or zero)")
    x = np.linalg.solve(M, rhs)
    Rp, Sp = x[:nr + 1], x[nr + 1:]
    return _trimb(_pmul(Rp, Rfix) / Rfix[0]), _trimb(_pmul(Sp, Sfix))


def _sylvester(a, b):
    """Matrix of (R', S') -> a R' + b S' for deg R' = deg b - 1, deg S' = deg a - 1 (square)."""
    nr, ns = b.size - 2, a.size - 2
    L = a.size + b.size - 2
    M = np.zeros((L, L))
    for j in range(nr + 1):
        M[j:j + a.size, j] = a
    for j in range(ns + 1):
        M[j:j + b.size, nr + 1 + j] = b
    return M


def _unit_gain_T(A, B, R, S):
    Bs = B.sum()
    if abs(Bs) < 1e-12 * max(1.0, np.abs(B).max()):
        raise DataError("B_d(1) = 0: the plant has a zero at z = 1, unit static gain T is impossible; give T")
    return np.atleast_1d(_padd(_pmul(A, R), _pmul(B, S)).sum() / Bs)


def place(theta: ArrayLike, poles: ArrayLike, structure: StructureSpec = "maglev", Rfix: ArrayLike = 1.0,
          Sfix: ArrayLike = 1.0, T: str | ArrayLike = "unit") -> RST:
    """Pole placement with fixed factors: the RST controller giving lambda(A_c(theta, eta)) = poles.

    Parameters
    ----------
    theta : array_like
        Plant parameters.
    poles : array_like
        Desired closed-loop poles (conjugate pairs complete); fewer than the number of
        closed-loop poles allowed by the degrees puts the rest at the origin.
    structure : "maglev", (na, nb, d) or PlantStructure
    Rfix, Sfix : array_like
        Fixed factors of R and S (ascending q^-1).
    T : "unit" or array_like
        ``"unit"``: ``t0 = A_c(1)/B_d(1)``, unit nominal static gain (ALGORITHMS §5.6).

    Returns
    -------
    RST

    Examples
    --------
    >>> K = place([2.0203, 0.9217], [0.9465, 0.5884, 0.4220, 0.1528], Rfix=[1, -1])
    >>> K.R.round(6).tolist()
    [1.0, -0.630347, -0.369653]
    """
    structure = _as_structure("structure", structure)
    A, B = structure.polys(theta)
    p = np.atleast_1d(_numbers("poles", poles, "biufc")).astype(complex).ravel()
    if p.size > MAX_ORDER:
        raise DataError(f"poles: at most {MAX_ORDER} closed-loop poles are accepted, got {p.size}")
    if not np.all(np.isfinite(p)):
        raise DataError("poles must be finite")
    Ac = np.poly(p) if p.size else np.ones(1)
    if np.abs(Ac.imag).max(initial=0.0) > 1e-9:
        raise DataError("poles must come in complex-conjugate pairs")
    R, S = diophantine(A, B, Ac.real, Rfix, Sfix)
    if isinstance(T, str):
        as_choice("T", T, ("unit",))
        T = _unit_gain_T(A, B, R, S)
    return RST(R, S, T)


@dataclass
class Design:
    """Result of :func:`design` (step 7).

    Attributes
    ----------
    controller : RST or None
        The best design found (also when not robust; check ``feasible``).
    poles : ndarray
        Its nominal closed-loop poles.
    margin : float
        :func:`robust_margin` of the controller (fine grid, refined).
    feasible : bool
        ``margin > 1``.
    message : str
        What was found; when infeasible, what to relax (the paper's step 7 advice).
    evaluations : int
    """

    controller: RST | None
    poles: np.ndarray
    margin: float
    feasible: bool
    message: str
    evaluations: int = 0
    settings: dict = field(default_factory=dict)

    def _repr_html_(self) -> str:
        rows = [("robust margin", dsp.num(self.margin)),
                ("robust performance", "yes (margin > 1)" if self.feasible else "no (margin <= 1)"),
                poles_row("nominal closed-loop poles", self.poles), *rst_rows(self.controller),
                ("evaluations", self.evaluations), ("message", self.message)]
        parts: list[Any] = [dsp.kv_table(rows)]
        if self.settings:
            parts.append(dsp.details("settings", dsp.kv_table((k, v) for k, v in self.settings.items())))
        return dsp.block("Robust design (step 7)", *parts)


def _pole_map(x, npairs, nreal, region):
    """Free variables -> nominal poles strictly inside D (pairs first, then real poles)."""
    sig = lambda v: 0.5 * (1.0 + np.tanh(0.5 * v))  # noqa: E731  (overflow-free logistic)
    p = []
    for k in range(npairs):
        phi = np.pi * sig(x[2 * k])
        r = region.kappa(phi) * sig(x[2 * k + 1])
        p += [r * np.exp(1j * phi), r * np.exp(-1j * phi)]
    lo, hi = -region.kappa(np.pi), region.kappa(0.0)
    for k in range(nreal):
        p.append(lo + (hi - lo) * sig(x[2 * npairs + k]))
    return np.array(p, complex)


def _pole_unmap(p_pairs, p_real, region):
    logit = lambda s: np.log(np.clip(s, 1e-9, 1 - 1e-9) / (1 - np.clip(s, 1e-9, 1 - 1e-9)))  # noqa: E731
    x = []
    for z in p_pairs:
        phi = np.angle(z)
        x += [logit(phi / np.pi), logit(np.abs(z) / region.kappa(phi))]
    lo, hi = -region.kappa(np.pi), region.kappa(0.0)
    for z in p_real:
        x.append(logit((z - lo) / (hi - lo)))
    return np.array(x, float)


def design(theta: ArrayLike, P: ArrayLike | Ellipsoid, region: DRegion, Rfix: ArrayLike = 1.0, Sfix: ArrayLike = 1.0,
           structure: StructureSpec = "maglev", target: float = 1.05, n_grid: int = 1000, n_check: int = 20000,
           starts: int = 3, maxfev: int = 600, seed: int = 0, T: str | ArrayLike = "unit",
           progress: Progress = None) -> Design:
    """Step 7: robust pole placement with fixed factors ([HVB] §2.5, ALGORITHMS §5.6).

    Searches the nominal closed-loop poles p (real poles and conjugate pairs, parametrised so that
    they stay in D), computes eta(p) from the Diophantine equation with theta-hat and the fixed
    factors, and maximises the exact zero-exclusion margin :func:`robust_margin` (Nelder-Mead
    from several starts, for the splits of the poles into conjugate pairs and real poles, all
    real first). During the search the margin is evaluated on ``n_grid`` boundary points (plus
    refinement of the two lowest dips); the best point of every start is re-checked on
    ``n_check`` points with refinement of eight dips. The search stops as soon as a checked
    design reaches ``target``, or after a pole split in which a design with margin > 1 was
    found; the run time is bounded by ``splits x starts x maxfev`` evaluations (about 1-2 ms
    each on the maglev case).

    Parameters
    ----------
    theta : array_like
        theta-hat.
    P : array_like or Ellipsoid
        Ellipsoid matrix (11).
    region : DRegion
    Rfix, Sfix : array_like
        Fixed factors (e.g. ``[1, -1]`` integral action, ``[1, 1]`` zero gain at Nyquist).
    structure : "maglev", (na, nb, d) or PlantStructure
    target : float
        Margin at which the search stops (> 1).
    n_grid, n_check : int
        Boundary grid sizes during the search and for the final check.
    starts : int
        Starting points per pole configuration (deterministic ones plus seeded random ones).
    maxfev : int
        Objective evaluations per start (bounds the run time).
    seed : int
    T : "unit" or array_like
    progress : callable, optional
        ``progress(fraction, message)``.

    Returns
    -------
    Design
        With ``feasible`` False and a message suggesting a lower confidence level or a relaxed
        region when no design reaches margin 1.

    Notes
    -----
    The paper's "pole projection" algorithm (Holmberg & Valentinotti 1997) is not published;
    this search with the exact margin as objective replaces it (ALGORITHMS §5.6 proposal).

    Examples
    --------
    >>> from engines.robust import DRegion
    >>> P = [[4e-5, 1e-4], [1e-4, 2e-3]]
    >>> res = design([2.0203, 0.9217], P, DRegion(0.05, 0.7), Rfix=[1, -1])
    >>> res.feasible, res.poles.size
    (True, 4)
    """
    structure = _as_structure("structure", structure)
    theta = structure.check_theta("theta", theta)
    P = _as_P(P, structure.n)
    region = _as_region(region)
    target = as_float("target", target, 1.0, strict_min=True)
    n_grid = as_int("n_grid", n_grid, 8, 1_000_000)
    n_check = as_int("n_check", n_check, 8, 10_000_000)
    starts = as_int("starts", starts, 1, 100)
    maxfev = as_int("maxfev", maxfev, 10, 1_000_000)
    _check_design_work(starts, maxfev, n_grid, n_check)
    seed = as_int("seed", seed, 0, 2 ** 31)
    progress = as_callable("progress", progress)
    A, B = structure.polys(theta)
    Rfix = _poly("Rfix", Rfix, monic=True)
    Rfix = _trimb(Rfix / Rfix[0])
    Sfix = _trimb(_poly("Sfix", Sfix))
    a = _trimb(_pmul(A, Rfix))
    b = _trimb(_pmul(B, Sfix))
    npoles = a.size + b.size - 3
    if npoles < 1:
        raise DataError("the fixed factors and the plant leave no closed-loop pole to place")
    # degeneracy check (raises for common factors)
    diophantine(A, B, np.ones(1), Rfix, Sfix)
    w = region._grid(n_grid)
    w_check = region._grid(n_check)
    loop = (structure, theta, A, B, Rfix, Sfix)
    best_p, evals = _search_poles(loop, P, region, w, w_check, target, starts, maxfev, seed, progress)
    if best_p is None:
        return Design(None, np.zeros(0, complex), 0.0, False,
                      "no admissible pole placement was found; relax the fixed factors", evals)
    if isinstance(T, str):
        as_choice("T", T, ("unit",))
        rst = _controller_of(A, B, Rfix, Sfix, best_p, "unit")
    else:
        rst = _controller_of(A, B, Rfix, Sfix, best_p, _poly("T", T))
    c0, G = _affine_ac(structure, rst, theta)
    mu = _margin_core(c0, G, P, region, w_check, refine=True, n_refine=8)[0]
    settings = {"region": region.to_dict(), "Rfix": Rfix.tolist(), "Sfix": Sfix.tolist(),
                "structure": structure.to_dict(), "target": target, "seed": seed}
    if mu > 1.0:
        msg = f"robust design found: margin {mu:.3f} > 1 (every plant of the ellipsoid has its poles in D)"
    else:
        msg = (f"no robust design found (best margin {mu:.3f} <= 1): lower the confidence level (smaller "
               "ellipsoid, step 5) or relax omega_min / zeta_min (larger region D, step 6)")
    return Design(rst, _roots(c0), mu, mu > 1.0, msg, evals, settings)


def _check_design_work(starts, maxfev, n_grid, n_check):
    """Bound design()'s run time up front (about 1 ms per evaluation at n_grid = 1000 on the
    maglev case): DataError beyond the evaluation, work and check budgets."""
    if starts * maxfev > DESIGN_MAX_EVALUATIONS:
        raise DataError(f"starts x maxfev = {starts * maxfev} objective evaluations; at most "
                        f"{DESIGN_MAX_EVALUATIONS} are allowed (lower starts or maxfev)")
    if starts * maxfev * max(n_grid, 1000) > DESIGN_MAX_WORK:
        raise DataError(f"starts x maxfev x n_grid = {starts * maxfev * n_grid:.3g}; at most {DESIGN_MAX_WORK:.3g} "
                        "are allowed (lower n_grid, starts or maxfev)")
    if starts * n_check > DESIGN_MAX_CHECK:
        raise DataError(f"starts x n_check = {starts * n_check:.3g} boundary points; at most {DESIGN_MAX_CHECK:.3g} "
                        "are allowed (lower n_check or starts)")


def _controller_of(A, B, Rfix, Sfix, p, Tp=None):
    """The RST controller that places the closed-loop poles ``p`` (Diophantine equation with the
    fixed factors); ``T = 1``, the unit-gain ``T`` (``Tp = "unit"``) or ``Tp``."""
    R, S = diophantine(A, B, np.real(np.poly(p)), Rfix, Sfix)
    if Tp is None:
        return RST(R, S, np.ones(1))
    if isinstance(Tp, str):
        Tp = _unit_gain_T(A, B, R, S)
    return RST(R, S, Tp)


def _search_poles(loop, P, region, w, w_check, target, starts, maxfev, seed, progress):
    """design()'s search: Nelder-Mead on the margin over the poles of every split into pairs and
    real poles (all real first), ``starts`` starts each (:func:`_start_poles`), the best point of a
    start confirmed on ``w_check``. Returns the best poles (None if none) and the evaluations."""
    structure, theta, A, B, Rfix, Sfix = loop
    a = _trimb(_pmul(A, Rfix))
    b = _trimb(_pmul(B, Sfix))
    npoles = a.size + b.size - 3
    rng = np.random.default_rng(seed)
    evals = 0
    run_best: list[Any] = [-np.inf, None]

    # the Sylvester matrix depends only on A R_fix and B S_fix: invert it once for the search
    Minv = np.linalg.inv(_sylvester(a, b))
    nr1 = b.size - 1

    def objective(x, npairs, nreal):
        nonlocal evals
        evals += 1
        p = _pole_map(x, npairs, nreal, region)
        sol = Minv @ np.pad(np.real(np.poly(p)), (0, a.size + b.size - 3 - p.size))
        R, S = _pmul(sol[:nr1], Rfix), _pmul(sol[nr1:], Sfix)
        c0, G = _affine_ac_rs(structure, R, S, theta)
        # the nominal poles are p, inside D by construction: go straight to the boundary test
        mu = _margin_core(c0, G, P, region, w, refine=True, n_refine=2, zooms=2, nominal=False)[0]
        if mu > run_best[0]:
            run_best[:] = [mu, p]
        return -mu

    def cb(intermediate_result):
        if run_best[0] >= target:
            raise StopIteration

    configs = [(k, npoles - 2 * k) for k in range(npoles // 2 + 1)]
    total = len(configs) * starts
    done = 0
    best_mu, best_p = -np.inf, None
    for npairs, nreal in configs:
        for s in range(starts):
            pp, pr = _start_poles(s, npairs, nreal, region, rng)
            run_best[:] = [-np.inf, None]
            optimize.minimize(objective, _pole_unmap(pp, pr, region), args=(npairs, nreal), method="Nelder-Mead",
                              callback=cb, options={"maxfev": maxfev, "xatol": 1e-6, "fatol": 1e-7, "adaptive": True})
            if run_best[1] is not None:
                # the search grid may miss a narrow dip: confirm on the fine grid
                rst = _controller_of(A, B, Rfix, Sfix, run_best[1])
                c0, G = _affine_ac(structure, rst, theta)
                mu = _margin_core(c0, G, P, region, w_check, refine=True, n_refine=8)[0]
                if mu > best_mu:
                    best_mu, best_p = mu, run_best[1]
            done += 1
            if progress is not None:
                progress(done / total, f"pole configuration {npairs} pair(s) + {nreal} real, start {s + 1}: "
                                       f"best margin {best_mu:.3f}")
            if best_mu >= target:
                break
        if best_mu > 1.0:   # feasible in this pole configuration: good enough, stop searching
            break
    return best_p, evals


def _start_poles(s, npairs, nreal, region, rng):
    """Start ``s`` of a pole split: the pairs ``pp`` and the real poles ``pr`` (two deterministic
    starts, then random ones from ``rng``)."""
    k0, kpi = region.kappa(0.0), region.kappa(np.pi)
    if s == 0:    # real poles spread from 0.9 kappa(0) towards the origin, pairs damped
        pr = 0.9 * k0 * 0.6 ** np.arange(nreal)
        pp = [0.8 * k0 * np.exp(1j * 0.5 * region.omega_min * (k + 1)) for k in range(npairs)]
    elif s == 1:  # fast: everything near the origin
        pr = np.linspace(0.5, 0.05, nreal) * k0
        pp = [0.3 * np.exp(1j * 0.3 * (k + 1)) for k in range(npairs)]
    else:
        pr = rng.uniform(-0.5 * kpi, 0.97 * k0, nreal)
        pp = []
        for _ in range(npairs):
            phi = rng.uniform(0.01, 1.2)
            pp.append(region.kappa(phi) * rng.uniform(0.2, 0.97) * np.exp(1j * phi))
    return pp, pr
