"""CLOSID tailor-made parametrization ([TM], [CL] §4; ALGORITHMS §2.3): ``x = r``, ``z = y``; the plant
``G(theta)`` fitted through ``G / (1 + C G)`` by Levenberg–Marquardt, with the parameter-set matrix
of :func:`theta_set_matrix`.
"""
from __future__ import annotations

import control
import numpy as np

from ..checks import as_int, as_real_array
from ..data import DataError, TimeData
from ..estimate.structures import ARX, Estimate, nrmse_fit
from ..lti import check_lti, q_coeffs, tf_q
from ..poly import padd as _padd
from ..poly import pmul as _pmul
from ..poly import trim as _ptrim
from ..types import ArrayLike, FloatArray, LTIModel, Progress
from .common import _lm, _progress
from .factors import _pstable
from .signals import _Ctrl, _Sig, _filt, _reference, _shift

__all__ = ["tailor_made", "theta_set_matrix"]


# ============================================================================================
# 3. tailor-made parametrisation  [CL §4.3; TM]
# ============================================================================================
def _tm_polys(theta, nf, nb, nk):
    A = np.concatenate([[1.0], theta[:nf]])
    B = np.concatenate([np.zeros(nk), theta[nf:]])
    return A, B


def theta_set_matrix(controller: LTIModel, nb: int, nf: int, nk: int = 1) -> tuple[FloatArray, FloatArray]:
    """The matrix ``S`` of the affine map ``theta_cl = S theta + rho`` ([TM] eq. 8-9).

    ``D_c A + N_c B = 1 + [q^-1 ... q^-n] (S theta + rho)`` with ``theta = [a; b]``. Full row rank
    of ``S`` implies a connected stability set Theta ([TM] Lemma 4.3).

    Returns
    -------
    S : ndarray, shape (n, nf + nb)
    rho : ndarray, shape (n,)
    """
    check_lti("controller", controller, discrete=True, siso=True)
    nb, nf, nk = as_int("nb", nb, 0), as_int("nf", nf, 0), as_int("nk", nk, 0)
    nc, dc = q_coeffs(controller)
    # true degrees: q_coeffs pads to equal length
    dc = _ptrim(dc)
    nc = _ptrim(nc)
    n = max(nf + dc.size - 1, nk + nb - 1 + nc.size - 1, 1)
    S = np.zeros((n + 1, nf + nb))
    for j in range(1, nf + 1):
        S[j: j + dc.size, j - 1] = dc
    for j in range(nb):
        k = nk + j
        S[k: k + nc.size, nf + j] = nc
    rho = np.zeros(n + 1)
    rho[: dc.size] = dc
    # row 0 (constant term) only carries n_0 b_1 when nk = 0; [TM] assumes nk >= 1
    return S[1:], rho[1:]


def _tm_predict(theta, w, dc, nc, nf, nb, nk, jac=True):
    """Tailor-made predictor yhat = B/Lambda w and its Jacobian d yhat / d theta ([TM] eq. 10-11)."""
    A, B = _tm_polys(theta, nf, nb, nk)
    Lam = _padd(_pmul(dc, A), _pmul(nc, B))
    yhat = _filt(B, Lam, w)
    if not jac:
        return yhat, None
    sa = _filt(dc, Lam, yhat)                            # d_c yhat / Lambda
    sb = _filt([1.0], Lam, w - _filt(nc, [1.0], yhat))   # (w - n_c yhat) / Lambda
    J = np.empty((w.shape[0], nf + nb))
    for k in range(1, nf + 1):  # loop over parameters, not samples
        J[:, k - 1] = -_shift(sa, k)
    for j in range(nb):
        J[:, nf + j] = _shift(sb, nk + j)
    return yhat, J


def tailor_made(data: TimeData, controller: LTIModel, nb: int, nf: int, nk: int = 1,
                init: LTIModel | ArrayLike | None = None, max_iter: int = 100,
                progress: Progress = None) -> Estimate:
    """Tailor-made parametrisation: fit the plant ``G = B/A`` through the closed-loop output error.

    Minimises ``V_N = 1/N sum (y - D_c B / (D_c A + N_c B) r)^2`` over ``theta = [a_1..a_nf,
    b_1..b_nb]`` ([TM] eq. 1, 5; the ``a``-first ordering of [TM] §4) by Levenberg-Marquardt with the
    analytic gradient of [TM] eq. 10-11, restricted to the stability set Theta (closed-loop roots
    inside the unit circle; steps leaving Theta are rejected and shortened). The predictor is run
    as ``B / Lambda(theta) w`` with ``w = d_c r1 + n_c r2`` and ``Lambda = d_c A + n_c B``, so it
    is safe for unstable controllers.

    Starts (ALGORITHMS §2.3): the direct ARX(nf, nb, nk) estimate from u -> y; ``A = 1, B = 0``
    when ``C`` is stable; one point per stability interval of the ray ``(A_arx, s B_arx)``,
    ``s`` in [1e-3, 1e3] (these reach the separate components of a disconnected Theta); and
    ``init``. Every start gets 8 iterations; the best (and up to two other distinct candidates
    with a loss within a factor 2) are iterated to convergence; the lowest loss wins. All starts
    are reported in ``details["starts"]`` (a start in the wrong component of a disconnected Theta
    ends on the stability boundary, [TM] Sim. 1).

    Parameters
    ----------
    data : TimeData
        With y (and u for the ARX start), r1 and/or r2.
    controller : control.LTI
    nb, nf, nk : int
        ``B = b_1 q^-nk + ... + b_nb q^-(nk+nb-1)``, ``A = 1 + a_1 q^-1 + ... + a_nf q^-nf``.
    init : control.LTI or array_like or list of these, optional
        Extra initial plant model(s) or parameter vector(s) ``[a; b]``.
    max_iter : int
        Iterations of a start that is finished (bounded, at most 10000).
    progress : callable, optional

    Returns
    -------
    Estimate
        ``details``: ``x`` (r, or ``d_u r`` when r2 drives an unstable C; see
        :func:`combined_excitation`), ``prefilter``, ``w`` (the predictor's input), ``z`` (y), ``object``
        (``G/(1 + C G)`` at the estimate), ``closed_loop_denominator``, ``starts``,
        ``theta_set_rank``, ``theta_set_connected`` (True if [TM] Lemma 4.3 guarantees it),
        ``plant_formula``.
    """
    # long: checks, starts and optimisation (marked below) share the predictor data
    cb = _progress(progress)
    sig = _Sig(data)
    ctrl = _Ctrl(controller, sig.Ts)
    nb = as_int("nb", nb, 1)
    nf = as_int("nf", nf, 0)
    nk = as_int("nk", nk, 0)
    max_iter = as_int("max_iter", max_iter, 1, 10_000)
    p = nf + nb
    n_cl = max(nf + ctrl.dc.size - 1, nk + nb - 1 + ctrl.nc.size - 1)
    if sig.N <= 2 * p + n_cl + 1:
        raise DataError(f"tailor_made: {p} parameters need more than {2 * p + n_cl + 1} samples, "
                        f"got N = {sig.N}; lower nb/nf or give more data")
    w = ctrl.w(sig)
    y = sig.y
    dc, nc = ctrl.dc, ctrl.nc

    def lam(theta):
        A, B = _tm_polys(theta, nf, nb, nk)
        return A, B, _padd(_pmul(dc, A), _pmul(nc, B))

    def feasible(theta):
        return bool(np.all(np.isfinite(theta))) and _pstable(lam(theta)[2])

    def resjac(theta, jac=True):
        yhat, J = _tm_predict(theta, w, dc, nc, nf, nb, nk, jac)
        return y - yhat, J

    # ---- starts ----------------------------------------------------------------------------
    starts = []
    try:
        arx = ARX(nf, nb, nk).fit(sig.u, sig.y, Ts=sig.Ts)
        th_arx = None if arx.parameters is None else arx.parameters.copy()
    except DataError:
        th_arx = None
    if th_arx is not None:
        starts.append(("direct ARX", th_arx))
        scales = np.logspace(-3, 3, 61)
        ok = np.array([feasible(np.concatenate([th_arx[:nf], s * th_arx[nf:]])) for s in scales])
        # one start per stability interval along the ray (middle of the interval)
        idx = np.flatnonzero(ok)
        if idx.size:
            groups = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
            for g in groups[:6]:
                s = scales[g[len(g) // 2]]
                starts.append((f"ARX gain x{s:.3g}", np.concatenate([th_arx[:nf], s * th_arx[nf:]])))
    if ctrl.stable:
        starts.append(("zero plant", np.zeros(p)))
    if init is not None:
        for i, it in enumerate(init if isinstance(init, (list, tuple)) else [init]):
            if isinstance(it, control.LTI):
                check_lti(f"init[{i}]", it, Ts=sig.Ts, discrete=True, siso=True)
                b0, a0 = q_coeffs(it)
                th = np.concatenate([np.pad(a0[1:], (0, max(0, nf - a0.size + 1)))[:nf],
                                     np.pad(b0[nk:], (0, max(0, nb - b0.size + nk)))[:nb]])
            else:
                th = as_real_array(f"init[{i}]", it, ndim=1)
                if th.size != p:
                    raise DataError(f"init[{i}] must have nf + nb = {p} entries [a; b], got {th.size}")
            starts.append((f"init {i}", th))
    starts = [(lbl, th) for lbl, th in starts if feasible(th)]
    if not starts:
        raise DataError("tailor_made: no initial model is stabilised by the controller (no start in "
                        "the stability set Theta); give one with init=")
    # ---- optimise from each start -------------------------------------------------------------
    # a few iterations from every start, then the best ones to convergence: starts that end in
    # the same component converge to the same point, so only distinct candidates are finished
    results = []
    for i, (lbl, th0) in enumerate(starts):
        th, e, J, V, nit = _lm(th0, resjac, feasible, min(8, max_iter))
        results.append({"label": lbl, "theta0": th0, "theta": th, "loss": V / sig.N, "iterations": nit,
                        "_e": e, "_J": J})
        cb(0.5 * (i + 1) / len(starts), f"start {i + 1}/{len(starts)}: loss {V / sig.N:.4g}")
    order = sorted(range(len(results)), key=lambda i: results[i]["loss"])
    finish = [order[0]] + [i for i in order[1:3] if results[i]["loss"] < 2 * results[order[0]]["loss"]
                           and np.linalg.norm(results[i]["theta"] - results[order[0]]["theta"])
                           > 1e-3 * (1 + np.linalg.norm(results[order[0]]["theta"]))]
    for n, i in enumerate(finish):
        r = results[i]
        th, e, J, V, nit = _lm(r["theta"], resjac, feasible, max_iter, cb,
                               (0.5 + 0.5 * n / len(finish), 0.5 + 0.5 * (n + 1) / len(finish)))
        r.update(theta=th, loss=V / sig.N, iterations=r["iterations"] + nit, _e=e, _J=J)
    best = min(results, key=lambda r: r["loss"])
    th, e, J = best["theta"], best["_e"], best["_J"]
    A, B, Lam = lam(th)
    lam0 = float(e @ e) / max(sig.N - p, 1)
    try:
        cov = lam0 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        cov = None
    S, _ = theta_set_matrix(ctrl.sys, nb, nf, nk)
    rank = int(np.linalg.matrix_rank(S))
    x, L = _reference(sig, ctrl)  # r (prefiltered by d_u when r2 drives an unstable C), for display
    G = tf_q(B, A, sig.Ts)
    cb(1.0, "done")
    return Estimate(
        model=G, method="closid.tailor_made",
        settings={"nb": nb, "nf": nf, "nk": nk, "controller": ctrl.settings(), "max_iter": max_iter},
        parameters=th, covariance=cov, loss=best["loss"], fit=nrmse_fit(y, y - e),
        details={"x": x, "prefilter": L, "w": w, "z": y, "object": tf_q(_pmul(dc, B), Lam, sig.Ts),
                 "closed_loop_denominator": Lam, "A": A, "B": B,
                 "starts": [{k: v for k, v in r.items() if not k.startswith("_")} for r in results],
                 "theta_set_rank": rank, "theta_set_connected": rank == S.shape[0],
                 "plant_formula": "G = B(theta)/A(theta), fitted via y = D_c B/(D_c A + N_c B) r",
                 "steps": ("construct x = r, z = y", "minimise |y - G(theta)/(1 + C G(theta)) r|^2",
                           "plant G = G(theta_hat)")},
        data_name=sig.name,
    )
