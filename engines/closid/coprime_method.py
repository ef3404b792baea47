"""CLOSID coprime-factor method ([CL] §4, [DY]; ALGORITHMS §2.4): ``x = r / (D_x + C N_x)``,
``z = (y, u)``, object ``(N, D)`` fitted as one SIMO model; plant ``G = N / D``.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..data import DataError, TimeData
from ..estimate.structures import ARX, FIR, N4SID, OE, Estimate, nrmse_fit
from ..lti import q_coeffs, tf_q
from . import mimo as _mimo
from ..estimate import uncertainty as _unc
from ..types import LTIModel, Progress, Structure
from .common import _factor_method_args, _lm, _mimo_factor_method, _struct_settings
from .factors import CANCEL_TOL, _auxiliary, _pstable, _reduce, stabilizes
from .signals import _filt, _is_mimo, _shift

__all__ = ["coprime"]


# ============================================================================================
# 4. coprime-factor method  [CL §4.4; AV §4.2]
# ============================================================================================
def _simo_fit(structure, x, ys, us):
    """Common-denominator one-input two-output fit: ys = b/f x, us = c/f x (+ errors).

    Returns (b, c, f, theta, cov, loss, e_y, e_u). ``c`` has as many coefficients as ``f``
    (biproper D), ``b`` those of the structure.
    """
    # long: starts, their iterations and the refinement share the row blocks
    N = x.shape[0]
    if isinstance(structure, N4SID):
        return _simo_fit_n4sid(structure, x, ys, us)
    if isinstance(structure, FIR):
        nf, nb, nk = 0, structure.nb, structure.nk
        ncc = nb + nk
    elif isinstance(structure, (ARX, OE)):
        nf = structure.na if isinstance(structure, ARX) else structure.nf
        nb, nk = structure.nb, structure.nk
        ncc = nf + 1
    else:
        raise DataError("coprime: structure must be ARX, OE or FIR (a common-denominator one-input "
                        f"two-output model); got {type(structure).__name__}")
    p = nf + nb + ncc
    if N <= p + max(nf, nk + nb, ncc) + 1:
        raise DataError(f"coprime: {p} parameters need more samples than N = {N}; lower the orders")
    lb = list(range(nk, nk + nb))
    lc = list(range(0, ncc))
    la = list(range(1, nf + 1))

    def blocks(ylag, ulag, xf):
        # the y rows have no c columns and the u rows no b columns: keep the two blocks apart
        n = xf.shape[0]
        Jy = np.empty((n, nf + nb), order="F")
        Ju = np.empty((n, nf + ncc), order="F")
        for j, k in enumerate(la):
            Jy[:, j] = -_shift(ylag, k)
            Ju[:, j] = -_shift(ulag, k)
        for j, k in enumerate(lb):
            Jy[:, nf + j] = _shift(xf, k)
        for j, k in enumerate(lc):
            Ju[:, nf + j] = _shift(xf, k)
        return Jy, Ju

    iy = np.r_[0:nf, nf:nf + nb]
    iu = np.r_[0:nf, nf + nb:p]

    def normal(Jy, Ju, ey, eu):
        """(J^T J, J^T e) of the stacked problem, formed blockwise (about 3x fewer flops)."""
        H = np.zeros((p, p))
        g = np.zeros(p)
        H[np.ix_(iy, iy)] += Jy.T @ Jy
        H[np.ix_(iu, iu)] += Ju.T @ Ju
        g[iy] += Jy.T @ ey
        g[iu] += Ju.T @ eu
        return H, g

    def linear(xf, yf, uf):
        Jy, Ju = blocks(yf, uf, xf)
        H, g = normal(Jy, Ju, yf, uf)
        sc = np.sqrt(np.diag(H))
        if np.any(sc == 0):
            raise DataError("coprime: the regression is singular (an excitation is zero or the orders "
                            "are too high)")
        Hs = H / np.outer(sc, sc)
        if np.linalg.cond(Hs) > 1e14:
            raise DataError("coprime: the regression is singular (condition > 1e14); the orders are "
                            "too high for the excitation (e.g. a denominator order above the object's)")
        th = np.linalg.solve(Hs, g / sc) / sc
        e = np.concatenate([yf - Jy @ th[iy], uf - Ju @ th[iu]])
        return th, (H, normal(Jy, Ju, e[: xf.shape[0]], e[xf.shape[0]:])[1]), e

    def split(th):
        f = np.concatenate([[1.0], th[:nf]])
        b = np.concatenate([np.zeros(nk), th[nf:nf + nb]])
        c = th[nf + nb:]
        return b, c, f

    def make_resjac(xx, yy, uu):
        n = xx.shape[0]

        def resjac(t, jac=True):
            b, c, f = split(t)
            yh, uh = _filt(b, f, xx), _filt(c, f, xx)
            e = np.concatenate([yy - yh, uu - uh])
            if not jac:
                return e, None
            Jy, Ju = blocks(_filt(1, f, yh), _filt(1, f, uh), _filt(1, f, xx))
            return e, normal(Jy, Ju, e[:n], e[n:])

        return resjac

    if isinstance(structure, OE):
        # starts are generated and compared on a leading segment (all of the data up to 20000
        # samples, else max(20000, N/10)); the best is then refined on all the data
        Ns = N if N <= 20_000 else max(20_000, N // 10)
        xs_, ys_, us_ = x[:Ns], ys[:Ns], us[:Ns]
        th = linear(xs_, ys_, us_)[0]
        starts = [th] if _pstable(split(th)[2]) else []
        # Steiglitz-McBride iterations (filter by 1/f), each iterate is a start
        for _ in range(5):
            f = split(th)[2]
            if not _pstable(f):
                break
            th_new = linear(_filt(1, f, xs_), _filt(1, f, ys_), _filt(1, f, us_))[0]
            if not _pstable(split(th_new)[2]):
                break
            starts.append(th_new)
            conv = np.linalg.norm(th_new - th) <= 1e-8 * (1 + np.linalg.norm(th))
            th = th_new
            if conv:
                break
        # f = 1 with least-squares numerators (always feasible)
        Jy, Ju = blocks(np.zeros(Ns), np.zeros(Ns), xs_)
        th0 = np.zeros(p)
        th0[nf:nf + nb] = np.linalg.lstsq(Jy[:, nf:], ys_, rcond=None)[0]
        th0[nf + nb:] = np.linalg.lstsq(Ju[:, nf:], us_, rcond=None)[0]
        starts.append(th0)
        feas = (lambda t: _pstable(split(t)[2]))
        # a few iterations from every start, then the best one to convergence on all the data
        rj_s = make_resjac(xs_, ys_, us_)
        trial = [_lm(t0, rj_s, feas, 10) for t0 in starts]
        th = min(trial, key=lambda r: r[3])[0]
        th, e, J, V, _ = _lm(th, make_resjac(x, ys, us), feas, 100)
    else:
        th, J, e = linear(x, ys, us)
    lam = float(e @ e) / max(2 * N - p, 1)
    try:
        cov = lam * np.linalg.inv(J[0] if isinstance(J, tuple) else J.T @ J)
    except np.linalg.LinAlgError:
        cov = None
    b, c, f = split(th)
    return b, c, f, th, cov, float(e @ e) / (2 * N), e[:N], e[N:]


def _simo_fit_n4sid(structure, x, ys, us):
    """The common-denominator fit of :func:`_simo_fit` by a one-input two-output subspace model.

    ``b/f`` and ``c/f`` are the two channels of the state-space object with ``f = det(zI - A)``
    and ``C_i adj(zI - A) B + D_i f = det(zI - A + B C_i) - f + D_i f`` (determinant lemma). The
    object ``D`` is biproper, so the model gets a feedthrough. No parameter covariance.
    """
    if not structure.feedthrough:
        structure = dataclasses.replace(structure, feedthrough=True)
    est = structure.fit(x, np.column_stack([ys, us]), 1.0)
    A, B, Cm, D = (np.atleast_2d(np.asarray(M, float)) for M in (est.model.A, est.model.B, est.model.C,
                                                                  est.model.D))
    f = np.real(np.poly(A)) if A.size else np.ones(1)
    b, c = (np.real(np.poly(A - B @ Cm[i:i + 1])) - f + D[i, 0] * f if A.size else D[i, 0] * f for i in (0, 1))
    ey, eu = ys - _filt(b, f, x), us - _filt(c, f, x)
    N = x.shape[0]
    return b, c, f, est.parameters, None, float(ey @ ey + eu @ eu) / (2 * N), ey, eu


def coprime(data: TimeData, controller: LTIModel, structure: Structure, auxiliary: str | LTIModel | None = None,
            factors: str = "normalized", tol: float = CANCEL_TOL, progress: Progress = None) -> Estimate:
    """Coprime-factor method: identify ``(N_o, D_o)`` from ``x -> (y, u)``, then ``G = N / D``.

    ``x = r / (D_x + C N_x)`` (the corrected [CL] Table 1 signal, ALGORITHMS pitfall 6), computed
    as ``x = f_x w / Lambda_x`` with ``w = d_c r1 + n_c r2`` and ``Lambda_x = d_c a_x + n_c b_x``
    for the auxiliary factors ``N_x = b_x/f_x``, ``D_x = a_x/f_x``. The object
    ``(N_o, D_o) = (G_o S_o, S_o) (D_x + C N_x)`` is fitted with a common denominator ``f``:
    ``N = b/f``, ``D = c/f`` (``c`` biproper, as many coefficients as ``f``), after scaling ``y``
    and ``u`` to unit RMS (the trace criterion weights both channels equally, pitfall 16). ARX:
    joint least squares; FIR: ``f = 1``; OE: starts from the joint ARX estimate, its
    Steiglitz-McBride iterates (filtering by ``1/f``) and ``f = 1``, each refined by 10
    Levenberg-Marquardt steps on a leading segment (``max(20000, N/10)`` samples), the best one
    then to convergence on all data (a single Steiglitz-McBride start can stop in a poor local
    minimum with coloured noise).
    Plant ``G = b / c`` (common factors cancelled with ``tol``): its order is that of the
    common-denominator model, as [CL] states.

    Multivariable data: normalised factors of ``C`` and ``G_x`` (Riccati formulas,
    :func:`normalized_rcf`), ``x = Lambda^-1 (D~_c r1 + N~_c r2)``, the (p + m) x m object fitted
    after scaling every channel of ``(y, u)`` to unit RMS (ARX/FIR: one MISO fit per channel,
    see :func:`engines.closid.mimo.fit_rows`), plant ``P = N D^-1`` as a minimal state space;
    default ``G_x``: zero for a stable ``C``, else :func:`stabilized_auxiliary`.

    Parameters
    ----------
    data : TimeData
        With u, y and r1 and/or r2.
    controller : control.LTI
    structure : ARX, OE, FIR or N4SID
        Orders of the common-denominator model: ``ARX(na, nb, nk)``/``OE(nb, nf, nk)`` give the
        denominator order and the ``N`` numerator; ``N4SID(nx)`` fits the one-input two-output
        object as a state-space model (``f = det(zI - A)``, with a feedthrough).
    auxiliary : control.LTI or {"zero", "deadbeat"}, optional
        ``G_x``, stabilised by ``C``. Default ``"zero"`` for a stable ``C`` (then ``x = r``: the
        joint input/output method) and ``"deadbeat"`` (:func:`deadbeat_auxiliary`) otherwise. A
        good preliminary plant model makes the identified factors nearly normalised.
    factors : {"normalized", "polynomial", "unit"}
        Factorisation of ``G_x``.
    tol : float
    progress : callable, optional

    Returns
    -------
    Estimate
        ``details``: ``x``, ``z`` (N x 2: y, u), ``object`` (tuple N_hat, D_hat), ``auxiliary``,
        ``auxiliary_factors``, ``Lambda_x``, ``plant_formula``, ``order_before``, ``order_after``,
        ``stabilized``, ``scales``.
    """
    if _is_mimo(data):
        return _mimo_factor_method(_mimo.coprime, data, controller, structure, auxiliary, factors, tol,
                                   progress)
    cb, sig, ctrl, factors, tol = _factor_method_args(data, controller, structure, factors, tol, progress)
    Gx, Fx, Lam = _auxiliary(auxiliary, ctrl, sig.Ts, factors)
    x = _filt(Fx.f, Lam, ctrl.w(sig))
    sy, su = np.sqrt(np.mean(sig.y ** 2)), np.sqrt(np.mean(sig.u ** 2))
    if sy == 0 or su == 0:
        raise DataError("coprime: y or u is identically zero")
    cb(0.1, "identify (N, D): x -> (y, u)")
    b, c, f, th, cov, loss, ey, eu = _simo_fit(structure, x, sig.y / sy, sig.u / su)
    if cov is not None and isinstance(structure, (OE, FIR)):  # coloured, correlated channel errors
        nf = 0 if isinstance(structure, FIR) else structure.nf
        cov = _unc.coprime_covariance(th, nf, structure.nb, structure.nk, x, sig.y / sy, sig.u / su)
    b, c = b * sy, c * su
    cb(0.9, "plant G = N/D")
    if abs(c[0]) <= 1e-10 * max(np.abs(c).max(), 1e-300):
        raise DataError("coprime: the identified D has no direct feedthrough, so N/D is improper")
    G, n0, n1 = _reduce(b, c, sig.Ts, tol)
    Nh, Dh = tf_q(b, f, sig.Ts), tf_q(c, f, sig.Ts)
    fit = nrmse_fit(np.column_stack([sig.y / sy, sig.u / su]),
                    np.column_stack([sig.y / sy - ey, sig.u / su - eu]))
    return Estimate(
        model=G, method="closid.coprime",
        settings={"structure": _struct_settings(structure), "controller": ctrl.settings(),
                  "factors": factors, "tol": tol,
                  "auxiliary": {"num": q_coeffs(Gx)[0].tolist(), "den": q_coeffs(Gx)[1].tolist()}},
        parameters=th, covariance=cov, loss=loss, fit=fit,
        details={"x": x, "z": np.column_stack([sig.y, sig.u]), "object": (Nh, Dh),
                 "N": Nh, "D": Dh, "auxiliary": Gx, "auxiliary_factors": Fx, "Lambda_x": Lam,
                 "plant_formula": "G = N / D", "order_before": n0, "order_after": n1,
                 "stabilized": stabilizes(ctrl.sys, G), "scales": (sy, su),
                 "steps": ("construct x = (D_x + C N_x)^-1 r, z = (y, u)",
                           "identify (N, D): x -> (y, u), common denominator", "plant G = N / D")},
        data_name=sig.name,
    )
