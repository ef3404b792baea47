"""One guarded Levenberg–Marquardt for the nonlinear least-squares fits of the engines.

Used by CLOSID's tailor-made PEM (:mod:`engines.closid`), FREQID's Gauss–Newton refinement in the
polynomial basis (:mod:`engines.freqid`) and its variable-projection refinement of the poles in
the partial-fraction basis (:mod:`engines.freqid.vf`). Where no feasibility guard is needed
``scipy.optimize.least_squares`` would do; the engines need one (stable predictors, stable poles,
bounded poles), and a step that leaves the feasible set must be rejected *before* the residual is
evaluated there (an unstable filter's residual may overflow).

The method (Levenberg 1944; Marquardt 1963; Moré, "The Levenberg–Marquardt algorithm:
implementation and theory", 1978): at ``x`` with residual ``e`` and ``J = -de/dx`` (the
derivative of the *prediction*, so the Gauss–Newton step solves ``J dx ~= e``), the columns of
``J`` are scaled to unit norm (Moré's diagonal scaling) and the damped step solves
``min ||J_s dx_s - e||^2 + mu ||dx_s||^2`` through one singular value decomposition of ``J_s``
per iteration (the step of every trial ``mu`` follows from it without squaring the condition
number; given as normal equations ``(J^T J, J^T e)``, the scaled system ``H_s + mu I`` is solved). A trial is accepted when it is feasible and lowers ``||e||^2``; otherwise
``mu`` grows by ``mu_up`` (at most ``max_tries`` times per iteration) or, with ``shrink``, to
where the step is that fraction as long (Moré's step-length control, read off the same SVD);
after an accepted step it shrinks by ``mu_down`` (not below ``mu_min``). Stopping: relative
decrease below ``tol``, a Gauss–Newton prediction below ``gn_tol``, a slow ``window``, or linear
convergence with a small predicted rest (``rest_tol``).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy import linalg
import numpy.typing as npt
from .checks import as_callable, as_float, as_int, as_real_array
from .data import DataError

__all__ = ["LMResult", "levenberg_marquardt", "qr_r"]



@functools.lru_cache(maxsize=64)   # bounded: a long session meets many shapes
def _lower_mask(shape: tuple[int, ...]) -> np.ndarray:
    """Strictly-lower mask of a shape (geqrf leaves its Householder vectors there); read-only."""
    mask = np.tril(np.ones(shape, bool), -1)
    mask.flags.writeable = False
    return mask

_GEQRF = linalg.get_lapack_funcs("geqrf", (np.zeros(1),))


def qr_r(M: npt.ArrayLike, overwrite: bool = False) -> np.ndarray:
    """The upper-triangular factor R (``min(m, n) x n``) of the QR of a real matrix, without Q.

    LAPACK's geqrf directly: ``scipy.linalg.qr(M, mode="r")`` returns an R with as many rows as
    ``M`` (the triangle of the whole tall array is copied and zeroed), which for the tall
    least-squares problems of FREQID and the LM costs as much as the factorisation.

    Parameters
    ----------
    M : array_like
        Real (m, n) matrix.
    overwrite : bool
        Let LAPACK work in ``M`` itself (it must then be a Fortran-ordered float array; its
        contents are destroyed).

    Returns
    -------
    ndarray
        R with ``R^T R = M^T M``.

    Examples
    --------
    >>> import numpy as np
    >>> M = np.array([[3.0, 1.0], [4.0, 2.0], [0.0, 2.0]])
    >>> R = qr_r(M)
    >>> bool(np.allclose(R.T @ R, M.T @ M)), R.shape
    (True, (2, 2))
    """
    if (overwrite and isinstance(M, np.ndarray) and M.dtype == np.float64 and M.ndim == 2
            and M.flags.f_contiguous):
        A = M
        # the sum is finite only if every entry is (NaN and inf propagate); if it overflowed,
        # the entries are checked one by one
        if not (math.isfinite(A.sum()) or np.isfinite(A).all()):
            raise DataError("M must be a finite 2-D real matrix: it contains NaN or inf")
    else:
        A = np.asfortranarray(as_real_array("M", M, ndim=2))
        if A is M:   # as_real_array handed back the caller's array: do not overwrite it
            A = A.copy(order="F")
    if A.size == 0:
        return np.zeros((min(A.shape), A.shape[1]))
    qr, _, _, info = _GEQRF(A, overwrite_a=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"geqrf failed (info {info})")
    R = qr[:min(A.shape)]
    R[_lower_mask(R.shape)] = 0.0
    return R


@dataclass
class LMResult:
    """Result of :func:`levenberg_marquardt`.

    Attributes
    ----------
    x : ndarray
        Final parameters (the best point found: every accepted step lowered the cost).
    cost : float
        ``||e(x)||^2``.
    residual : ndarray
        ``e(x)``.
    jac : ndarray, tuple or None
        ``J`` at ``x`` as returned by ``resjac`` (None if no step was taken and ``resjac`` gave
        none).
    nit : int
        Number of iterations run (accepted steps, plus the last, failed one if any).
    history : list of float
        Cost after every accepted step.
    status : str
        Why it stopped: ``"floor"``, ``"tol"``, ``"step"``, ``"no descent"``, ``"max_iter"``,
        ``"window"``, ``"no parameters"``.
    """

    x: np.ndarray
    cost: float
    residual: np.ndarray
    jac: object
    nit: int
    history: list = field(default_factory=list)
    status: str = ""


def _damped_solver(J, e):
    """For J (array) or (H, g) = (J^T J, J^T e): a function mu -> scaled step, the column scales,
    the decrease the Gauss-Newton step predicts, and a function ``(mu, f) -> mu'``, the damping
    that makes the scaled step ``f`` times as long as at ``mu`` (None for normal equations)."""
    if isinstance(J, tuple):
        H, g = (np.asarray(a, float) for a in J)
        d = np.sqrt(np.clip(np.diag(H), 1e-300, None))
        Hs = H / np.outer(d, d)
        gs = g / d
        eye = np.eye(Hs.shape[0])
        return (lambda mu: np.linalg.solve(Hs + mu * eye, gs)), d, np.inf, None
    J = np.asarray(J, float)
    d = np.sqrt(np.sum(J * J, axis=0))
    d[d == 0] = 1.0
    Js = J / d
    # one SVD per iteration, J_s = U S V^T: the damped step of every trial mu is then
    # V diag(s / (s^2 + mu)) U^T e, the exact solution of min ||J_s x - e||^2 + mu ||x||^2 without
    # squaring the condition number and without a factorisation per trial
    m, n = Js.shape
    if m > 2 * n and m * n > _RSVD_SIZE:
        # tall: R-SVD. The QR of [J_s | e] (R only) gives R and Q^T e; the SVD of the small R has
        # the same S and V, and U_R^T Q^T e = U^T e (U = Q U_R is never formed)
        Ra = qr_r(np.column_stack([Js, e]).astype(float, order="F"), overwrite=True)
        U, sv, Vt = _svd(Ra[:n, :n])
        ue = U.T @ Ra[:n, n]
    else:
        U, sv, Vt = _svd(Js)
        ue = U.T @ e

    def shorter(mu, f):
        # ||x(mu)||^2 = sum (s_i u_i / (s_i^2 + mu))^2 falls monotonically in mu: the smallest mu'
        # on a grid of 8 per decade (above mu) whose step is at most f times as long
        grid = max(mu, 1e-300) * _SHRINK_GRID
        n2 = np.sum((sv * ue)[None, :] ** 2 / (sv[None, :] ** 2 + grid[:, None]) ** 2, axis=1)
        ok = np.flatnonzero(n2 <= f * f * n2[0])
        return float(grid[ok[0]] if ok.size else grid[-1])

    # the Gauss-Newton step lowers the linearised cost by ||U^T e||^2 (its predicted decrease)
    return (lambda mu: Vt.T @ (sv * ue / (sv * sv + mu))), d, float(ue @ ue), shorter


_SHRINK_GRID = 10.0 ** (np.arange(0, 121) / 8.0)   # 1 ... 1e15, 8 per decade
# below this many entries the SVD of J itself is cheaper than QR + SVD of R (call overheads:
# 20 x 9, an LM step on ten frequencies, 24 vs 72 us; 400 x 9 equal; 2000 x 20 1.1 ms vs 0.4)
_RSVD_SIZE = 4000
_GESDD = linalg.get_lapack_funcs("gesdd", (np.zeros(1),))


def _svd(A):
    """Thin SVD (U, s, V^T) by LAPACK gesdd directly: numpy's svd costs twice as much on the
    small matrices of LM steps (20 x 19: 140 vs 66 us); numpy's (gesdd too, then its own
    fallbacks) where LAPACK reports a failure."""
    U, sv, Vt, info = _GESDD(A, compute_uv=1, full_matrices=0)
    if info != 0:
        return np.linalg.svd(A, full_matrices=False)
    return U, sv, Vt


def linear_rest(costs: Sequence[float], rate: float = 0.8, spread: float = 2.0) -> float:
    """The rest of a linearly converging descent: ``d rho / (1 - rho)`` from the last three
    decreases of ``costs`` (``d`` the last, ``rho`` the larger of the two ratios) when each ratio
    is at most ``rate`` and the two agree within ``spread``; ``inf`` otherwise (fewer than four
    costs, a rise, or no single rate: the first steps of a descent fall by orders of magnitude).

    Examples
    --------
    >>> linear_rest([1.0 + 0.5 ** k for k in range(5)])   # rate 1/2: the rest equals the last decrease
    0.0625
    >>> linear_rest([4.0, 3.0, 2.9, 2.0])
    inf
    """
    if len(costs) < 4:
        return np.inf
    c0, c1, c2, c3 = (float(c) for c in costs[-4:])   # plain floats: called every LM step
    d1, d2, d3 = c0 - c1, c1 - c2, c2 - c3
    if not (d1 > 0 and d2 > 0 and d3 > 0 and math.isfinite(d1 + d2 + d3)):
        return np.inf
    r1, r2 = d2 / d1, d3 / d2
    r = max(r1, r2)
    if not (r <= rate and r <= spread * min(r1, r2)):
        return np.inf
    return d3 * r / (1 - r)


def levenberg_marquardt(resjac: Callable, x0: npt.ArrayLike, max_iter: int, *, tol: float = 1e-10,
                        feasible: Callable | None = None, floor: float = 0.0,
                        step_tol: float = 0.0, window: int = 0, window_tol: float = 0.0,
                        mu0: float = 1e-4, mu_up: float = 10.0,
                        mu_down: float = 10.0, mu_min: float = 1e-12, max_tries: int = 10,
                        gn_tol: float = 0.0, rest_tol: float = 0.0, shrink: float = 0.0,
                        final_jac: bool = True,
                        progress: Callable | None = None) -> LMResult:
    """Minimise ``||e(x)||^2`` by Levenberg–Marquardt steps that stay feasible.

    Parameters
    ----------
    resjac : callable
        ``resjac(x, jac) -> (e, J)``: residual vector ``e`` (real) and, when ``jac`` is True,
        ``J = -de/dx`` (the derivative of the prediction), an ``(e.size, x.size)`` array or the
        normal equations ``(J^T J, J^T e)`` as a tuple; with ``jac=False`` ``J`` may be None.
        Variable projection (Golub & Pereyra 1973) is the caller's business: ``e`` is then the
        projected residual and ``J`` its (e.g. Kaufman) Jacobian.
    x0 : array_like
        Start (1-D, real, finite).
    max_iter : int
        Maximum number of iterations (accepted steps).
    tol : float
        Stop when a step lowers the cost by less than ``tol`` times the previous cost.
    feasible : callable, optional
        ``feasible(x) -> bool``; infeasible trials are rejected without evaluating ``e`` there.
    floor : float
        Stop as soon as the cost is at or below ``floor`` (exact to rounding).
    step_tol : float
        Stop when ``||dx|| <= step_tol (1 + ||x||)``.
    window, window_tol : int, float
        Stop when the last ``window`` accepted steps together lowered the cost by less than
        ``window_tol`` times the cost before them (slow linear convergence of a problem with a
        non-zero residual: further steps would not change the fit visibly); 0: not used.
    mu0, mu_up, mu_down, mu_min : float
        Initial damping, its growth factor after a rejected trial, its reduction after an
        accepted step, and its lower bound (damping of the column-scaled problem).
    max_tries : int
        Bounded damping search: at most this many trials per iteration.
    gn_tol : float
        Stop (status ``"tol"``) before a trial when the Gauss–Newton step predicts a decrease of
        the cost below ``gn_tol`` times the cost (a stationary point to that accuracy: no trial
        is evaluated); 0: not used. Array Jacobians only.
    rest_tol : float
        Stop (status ``"rest"``) when the cost converges linearly: the last three decreases
        shrink, each at most 0.8 times the one before, at one rate (the two ratios within a factor
        2 of each other), and the rest of the descent they predict (a geometric series,
        ``d rho / (1 - rho)``) is below ``rest_tol`` times the cost; 0: not used.
    shrink : float
        After a rejected trial, damp the next one so that its (column-scaled) step is ``shrink``
        times as long (found on the SVD of the Jacobian; at least ``mu_up`` times the damping
        when that is larger), instead of multiplying the damping by ``mu_up`` alone: where weak
        directions dominate the step, ten times the damping hardly shortens it. 0: not used
        (and not with normal-equation Jacobians).
    final_jac : bool
        Evaluate the Jacobian at the final point (``LMResult.jac``); False saves that evaluation
        when the caller needs only ``x`` and the cost (``jac`` is then None unless no step was
        accepted).
    progress : callable, optional
        ``progress(iteration, cost)`` after every accepted step (iterations from 1).

    Returns
    -------
    LMResult

    Examples
    --------
    >>> import numpy as np
    >>> def rosen(x, jac=True):   # Rosenbrock as residuals; J = -de/dx
    ...     e = np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]])
    ...     return e, (-np.array([[-20 * x[0], 10.0], [-1.0, 0.0]]) if jac else None)
    >>> res = levenberg_marquardt(rosen, [-1.2, 1.0], 100, tol=1e-15)
    >>> bool(np.allclose(res.x, [1.0, 1.0]))
    True
    """
    x = _lm_start(resjac, x0)
    max_iter = as_int("max_iter", max_iter, 0, 10 ** 6)
    max_tries = as_int("max_tries", max_tries, 1, 1000)
    tol = as_float("tol", tol, 0.0)
    floor = as_float("floor", floor, 0.0)
    step_tol = as_float("step_tol", step_tol, 0.0)
    mu = as_float("mu0", mu0, 0.0)
    mu_up = as_float("mu_up", mu_up, 1.0, strict_min=True)
    mu_down = as_float("mu_down", mu_down, 1.0)
    mu_min = as_float("mu_min", mu_min, 0.0)
    window = as_int("window", window, 0, 10 ** 6)
    window_tol = as_float("window_tol", window_tol, 0.0)
    gn_tol = as_float("gn_tol", gn_tol, 0.0)
    rest_tol = as_float("rest_tol", rest_tol, 0.0)
    shrink = as_float("shrink", shrink, 0.0)
    if shrink >= 1.0:
        raise DataError(f"shrink must be below 1 (the next step's length relative to the rejected "
                        f"one), got {shrink}")
    feasible = as_callable("feasible", feasible)
    progress = as_callable("progress", progress)
    e, J = resjac(x, True)
    e = np.asarray(e, float)
    V = float(e @ e)
    costs = [V]
    hist: list = []
    status = "max_iter"
    it = 0
    for it in range(1, max_iter + 1):
        if not math.isfinite(V) or V <= floor:
            status, it = "floor", it - 1
            break
        if x.size == 0:   # nothing to optimise
            status, it = "no parameters", it - 1
            break
        if J is None:   # the Jacobian of the last accepted point, evaluated only now
            e, J = resjac(x, True)
            e = np.asarray(e, float)
        try:
            solve, d, pred, shorter = _damped_solver(J, e)
        except (np.linalg.LinAlgError, ValueError):   # a non-finite Jacobian
            status = "no descent"
            break
        if gn_tol and pred <= gn_tol * V:
            status, it = "tol", it - 1
            break
        accepted, cand, e2, V2, step, mu = _damped_trials(resjac, x, V, solve, d, shorter, mu, mu_min, mu_up,
                                                          shrink, max_tries, feasible)
        if not accepted:
            status = "no descent"
            break
        rel = (V - V2) / V
        x, e, V, J = cand, e2, V2, None
        hist.append(V)
        costs.append(V)
        mu = max(mu / mu_down, mu_min)
        if progress is not None:
            progress(it, V)
        status = _lm_stop(rel, step, x, V, costs, tol, step_tol, window, window_tol, rest_tol)
        if status != "max_iter":
            break
    if J is None and final_jac:
        e, J = resjac(x, True)
        e = np.asarray(e, float)
    return LMResult(x=x, cost=V, residual=e, jac=J, nit=it, history=hist, status=status)


def _lm_start(resjac, x0):
    """levenberg_marquardt's checks of ``resjac`` and ``x0``; the start as a float copy."""
    if not callable(resjac):
        raise DataError(f"resjac must be callable (x, jac) -> (e, J), got {type(resjac).__name__}")
    try:
        x = np.array(x0, dtype=float, copy=True)
    except (TypeError, ValueError):
        raise DataError(f"x0 must be a finite 1-D real vector, got {type(x0).__name__}") from None
    if x.ndim != 1 or not np.all(np.isfinite(x)):
        raise DataError(f"x0 must be a finite 1-D real vector, got shape {x.shape}")
    return x


def _damped_trials(resjac, x, V, solve, d, shorter, mu, mu_min, mu_up, shrink, max_tries, feasible):
    """The bounded damping search of one LM iteration: at most ``max_tries`` trials, the damping
    raised after each rejected one. Returns ``(accepted, x, e, V, step, mu)`` of the accepted
    trial (``accepted`` False and Nones when none lowered the cost)."""
    for _ in range(max_tries):   # bounded damping search
        try:
            step = solve(max(mu, mu_min)) / d
        except (np.linalg.LinAlgError, ValueError):
            mu = max(mu, mu_min) * mu_up
            continue
        cand = x + step
        if np.all(np.isfinite(cand)) and (feasible is None or feasible(cand)):
            e2, _ = resjac(cand, False)   # residual only; the Jacobian once accepted
            e2 = np.asarray(e2, float)
            V2 = float(e2 @ e2)
            if V2 < V:
                return True, cand, e2, V2, step, mu
        m = max(mu, mu_min)
        # at least mu_up times; with shrink as far as the step must go to be that much shorter
        mu = m * mu_up if not (shrink and shorter) else max(m * mu_up, shorter(m, shrink))
    return False, None, None, None, None, mu


def _lm_stop(rel, step, x, V, costs, tol, step_tol, window, window_tol, rest_tol):
    """The stopping test after an accepted step: its status, ``"max_iter"`` to go on."""
    if rel <= tol:
        return "tol"
    if step_tol and np.linalg.norm(step) <= step_tol * (1 + np.linalg.norm(x)):
        return "step"
    if window and len(costs) > window and costs[-1 - window] - V <= window_tol * costs[-1 - window]:
        return "window"
    if rest_tol and linear_rest(costs) <= rest_tol * V:
        return "rest"
    return "max_iter"
