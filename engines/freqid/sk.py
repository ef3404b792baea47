"""Sanathanan–Koerner iterations and Gauss–Newton refinement of the polynomial MFD ([MFD] eq. 20–22;
ALGORITHMS §3.4–§3.5): the Levy start, SK steps keeping the best iterate on the true criterion, and
Levenberg–Marquardt on ``J``.
"""
from __future__ import annotations

import numpy as np

from ..data import DataError
from ..optimize import levenberg_marquardt
from .problem import _EXACT, _lstsq, _ri


# ============================================================================================
# least squares: SK iterations + Gauss-Newton  ([MFD] §4)
# ============================================================================================
def _sk(pr, iterations, tol, progress, p0=0.0, p1=1.0, Ainv0=None):
    """Sanathanan-Koerner iterations from a Levy start; returns best theta, J, history, conds."""
    if Ainv0 is None:
        Ainv = np.broadcast_to(np.eye(pr.p), (pr.K, pr.p, pr.p)).copy()  # Levy: A_prev = I
    else:
        Ainv = Ainv0
    hist, conds = [], []
    best_theta, best_J = None, np.inf
    J_prev = np.inf
    stale = 0
    for t in range(iterations):
        M = pr.regressor(pr.G, Ainv)
        y = pr.target(Ainv)
        vec, cond, rank = _lstsq(_ri(M), _ri(y))
        theta = pr.theta_of(vec)
        P, Ainv_new = pr.response(theta)
        J = pr.J(P)
        hist.append(J)
        conds.append(cond)
        if J < best_J:
            best_theta, best_J, stale = theta, J, 0
        else:
            stale += 1  # SK may wander (no convergence guarantee): stop after 5 non-improving steps
        if progress is not None:
            progress(p0 + (p1 - p0) * (t + 1) / iterations, f"SK iteration {t + 1}: J = {J:.6g}")
        if Ainv_new is None:
            break  # A(xi^-1) singular at a data point: no further SK weighting possible
        if (J <= _EXACT * pr.J0 or stale >= 5
                or (np.isfinite(J_prev) and abs(J_prev - J) <= tol * J_prev)):
            break
        J_prev = J
        Ainv = Ainv_new
    if best_theta is None:
        raise DataError("the SK iteration failed (the fitted denominator is singular at the data "
                        "frequencies); lower the orders or change the weighting")
    return best_theta, best_J, hist, conds


def _spread_start(pr):
    """A_prev^-1 (K, p, p) for an SK start from lightly damped poles spread over the band.

    The vector-fitting start (Gustavsen & Semlyen 1999): ``na // 2`` complex pairs
    ``-w_k / 100 +- i w_k`` with ``w_k`` log-spaced inside the data band (plus one real pole at the
    band's geometric mean for odd ``na``), mapped to the model variable, times the identity.
    Levy's start weights the equation error by ``|A(xi)|``, which with noise on lightly damped
    modes can leave SK wandering far from the minimum (found on a two-mode continuous-time FRF
    with 2 % noise: fit 2 % from Levy, 99 % from this start).
    """
    n = pr.a
    w = pr.data.omega
    w = w[w > 0]
    if n == 0 or w.size == 0:
        return None
    if pr.domain != "continuous":
        w = w[w < np.pi / pr.Ts]
        if w.size == 0:
            return None
    lo, hi = float(w.min()), float(w.max())
    wk = np.geomspace(lo, hi, n // 2 + 2)[1:-1] if n >= 2 else np.empty(0)
    sl = [x * (-0.01 + 1j) for x in wk] + [x * (-0.01 - 1j) for x in wk]
    if n % 2:
        sl.append(-np.sqrt(lo * hi) + 0j)
    s = np.asarray(sl[:n])
    if pr.domain == "continuous":
        poles = s
    else:
        z = np.exp(s * pr.Ts)
        poles = z if pr.domain == "discrete" else (z - 1.0) / pr.Ts
    poles = poles / pr.xi0
    A0 = np.prod(1.0 - poles[None, :] / pr.xi[:, None], axis=1)  # monic in xi^-1
    if not np.all(np.isfinite(A0)) or np.any(A0 == 0):
        return None
    return (1.0 / A0)[:, None, None] * np.eye(pr.p)[None]


def _sk_best(pr, iterations, tol, progress=None, p0=0.0, p1=1.0):
    """SK from Levy's start and, unless that is exact, from :func:`_spread_start`; the best on J."""
    pm = p0 + (p1 - p0) / 2
    theta, J, hist, conds = _sk(pr, iterations, tol, progress, p0, pm)
    start = "levy"
    if J > _EXACT * pr.J0:
        Ainv0 = _spread_start(pr)
        if Ainv0 is not None:
            try:
                theta2, J2, hist2, conds2 = _sk(pr, iterations, tol, progress, pm, p1, Ainv0=Ainv0)
            except DataError:
                theta2, J2, hist2, conds2 = None, np.inf, [], []
            if J2 < J:
                theta, J, start = theta2, J2, "spread poles"
            hist, conds = hist + hist2, conds + conds2
    return theta, J, hist, conds, start


def _spread_gn(pr, iterations, tol):
    """Gauss-Newton on J from the spread-pole denominator of :func:`_spread_start` and its
    least-squares numerator (scalar denominator, no structure or input/output weighting only).

    With strong noise (~10 % relative) on lightly damped modes both SK runs can wander; a
    Gauss-Newton descent from well-placed poles does not depend on the SK fixed point (two-mode
    FRF, 10 % noise, inverse weight: J 177 from SK, 4.0 = the noise level from here).
    Returns (theta, J, history) or None.
    """
    if pr.p != 1 or pr.m != 1 or not pr.free.all() or pr.Wo is not None or pr.Wi is not None:
        return None
    Ainv0 = _spread_start(pr)
    if Ainv0 is None:
        return None
    Ainv0 = Ainv0[:, 0, 0]
    S = pr.S[:, 0, 0]
    Zb = pr.Z[:, pr.d:pr.d + pr.b]
    beta = _lstsq(_ri((S * Ainv0)[:, None] * Zb), _ri(S * pr.G[:, 0, 0]))[0]
    alpha = _lstsq(_ri(pr.Z[:, 1:pr.a + 1]), _ri(1.0 / Ainv0 - 1.0))[0]
    theta = pr.theta_of(np.concatenate([beta, alpha]))
    P, _ = pr.response(theta)
    J = pr.J(P)
    if not np.isfinite(J):
        return None
    return _gauss_newton(pr, theta, J, iterations, tol)


def _gauss_newton(pr, theta, J, iterations, tol, progress=None, p0=0.0, p1=1.0, guard=None):
    """Levenberg-Marquardt on the true weighted criterion J (analytic Jacobian;
    :func:`engines.optimize.levenberg_marquardt`).

    ``guard(theta) -> bool`` rejects trial steps (used to stay in the stable region).
    """
    cache: dict = {}

    def resjac(vec, jac=True):
        key = vec.tobytes()
        if key not in cache:    # the accepted trial's response is reused for its Jacobian
            cache.clear()
            cache[key] = pr.response(pr.theta_of(vec))
        P, Ainv = cache[key]
        if P is None:
            return np.array([np.inf]), None
        e = _ri(pr.werr(P).transpose(0, 2, 1).reshape(-1))
        # d(weighted error)/d theta = -regressor: the prediction's derivative, as the LM wants
        return e, (_ri(pr.regressor(P, Ainv)) if jac else None)

    def prog(it, V):
        progress(p0 + (p1 - p0) * it / iterations, f"Gauss-Newton step {it}: J = {V:.6g}")

    res = levenberg_marquardt(
        resjac, theta.flatten(order="F")[pr.free], iterations, tol=tol, floor=_EXACT * pr.J0,
        feasible=None if guard is None else (lambda v: guard(pr.theta_of(v))),
        mu0=1e-6, max_tries=8, progress=prog if progress is not None else None)
    return pr.theta_of(res.x), res.cost, res.history
