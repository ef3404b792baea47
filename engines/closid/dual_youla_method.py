"""CLOSID dual-Youla method ([DY]; ALGORITHMS §2.5): ``x = r / (D_x + C N_x)``,
``z = (y - G_x u) / (D_c + G_x N_c)``, object ``R``; plant ``G = (N_x + D_c R) / (D_x - N_c R)``
(:func:`dual_youla_plant`).
"""
from __future__ import annotations

from ..checks import as_choice
from ..data import DataError, TimeData
from ..estimate.structures import Estimate
from ..lti import check_lti, is_stable, q_coeffs
from ..poly import padd as _padd
from ..poly import pmul as _pmul
from . import mimo as _mimo
from ..estimate import uncertainty as _unc
from ..types import LTIModel, Progress, Structure
from .common import (_factor_method_args, _fit_object, _is_mimo_lti, _mimo_factor_method,
                     _plant_noise_model, _struct_settings)
from .factors import (CANCEL_TOL, _FACTORS, _auxiliary, _check_tol, _factor, _poly_of, _reduce, _ts,
                      stabilizes)
from .signals import _Ctrl, _filt, _is_mimo

__all__ = ["dual_youla", "dual_youla_plant"]


# ============================================================================================
# 5. dual-Youla method  [CL §4.5; DY §5-7; AV §4.3]
# ============================================================================================
def _dual_youla_plant(R, Fc, Fx, Ts, tol):
    beta, alpha = _poly_of(R)
    num = _padd(_pmul(Fc.f, Fx.n, alpha), _pmul(Fx.f, Fc.d, beta))
    den = _padd(_pmul(Fc.f, Fx.d, alpha), -_pmul(Fx.f, Fc.n, beta))
    return _reduce(num, den, Ts, tol)


def dual_youla_plant(R: LTIModel, controller: LTIModel, auxiliary: str | LTIModel | None = None,
                     factors: str = "normalized", tol: float = CANCEL_TOL) -> tuple[LTIModel, int, int]:
    """Step 3 of the dual-Youla method: ``G = (N_x + D_c R) / (D_x - N_c R)`` ([DY] eq. 18).

    Multivariable ``R`` (p x m): normalised factors, a minimal p x m state space.

    Arguments ``auxiliary`` and ``factors`` as in :func:`dual_youla`. For every stable ``R`` the
    result is stabilised by ``controller`` [DY Prop. 5.1].

    Returns
    -------
    G : control.TransferFunction
    order_before, order_after : int
    """
    if _is_mimo_lti(R):
        if as_choice("factors", factors, _FACTORS) != "normalized":
            raise DataError("factors: multivariable R needs factors='normalized'")
        return _mimo.plant_from_object("dual_youla", R, controller, auxiliary, _check_tol(tol))
    check_lti("R", R, discrete=True, siso=True)
    Ts = _ts(R)
    ctrl = _Ctrl(controller, Ts)
    factors = as_choice("factors", factors, _FACTORS)
    Fc = _factor(ctrl.sys, factors)
    _, Fx, _ = _auxiliary(auxiliary, ctrl, Ts, factors)
    return _dual_youla_plant(R, Fc, Fx, Ts, _check_tol(tol))


def dual_youla(data: TimeData, controller: LTIModel, structure: Structure, auxiliary: str | LTIModel | None = None,
               factors: str = "normalized", tol: float = CANCEL_TOL, progress: Progress = None) -> Estimate:
    """Dual-Youla method: identify the dual-Youla parameter ``R_o``, then
    ``G = (N_x + D_c R) / (D_x - N_c R)``.

    With ``C = N_c/D_c``, ``N_c = n_c/f_c``, ``D_c = d_c/f_c`` and ``G_x = N_x/D_x``,
    ``N_x = b_x/f_x``, ``D_x = a_x/f_x`` (stable coprime factors) and
    ``Lambda_x = d_c a_x + n_c b_x`` (stable iff ``C`` stabilises ``G_x``) the signals of [DY]
    eq. 14-17 become

    ``x = (D_x + C N_x)^-1 r = f_x (d_c r1 + n_c r2) / Lambda_x``,
    ``z = (D_c + G_x N_c)^-1 (y - G_x u) = f_c (a_x y - b_x u) / Lambda_x``,

    and with ``R_hat = beta/alpha`` the plant (18) is
    ``G = (f_c b_x alpha + f_x d_c beta) / (f_c a_x alpha - f_x n_c beta)``, common factors
    cancelled with ``tol``. Every stable ``R_hat`` gives a plant stabilised by ``C`` (also for
    unstable controllers) [DY Prop. 5.1].

    Multivariable data (p x m): normalised right and left coprime factors of ``C`` and ``G_x`` by
    the Riccati formulas (:func:`normalized_rcf`, :func:`normalized_lcf`), signals in the stable
    left-factor form of :mod:`engines.closid.mimo`, ``P = (N_x + D_c R)(D_x - N_c R)^-1`` as a
    minimal state space; default ``G_x``: zero for a stable ``C``, else
    :func:`stabilized_auxiliary`; ``factors`` must be ``"normalized"``. ``details`` then also has
    ``factors``, ``stabilized_guaranteed`` (= object stable, Prop. 5.1) and ``closed_loop_radius``.

    Parameters
    ----------
    data : TimeData
        With u, y and r1 and/or r2.
    controller : control.LTI
    structure : ARX, OE, ARMAX, BJ or FIR
        Structure of ``R``.
    auxiliary : control.LTI or {"zero", "deadbeat"}, optional
        ``G_x``; default ``"zero"`` for a stable ``C``, ``"deadbeat"`` otherwise (see :func:`coprime`).
        Since ``R_o`` is proportional to ``G_o - G_x``, a good preliminary model makes ``R_o`` small.
    factors : {"normalized", "polynomial", "unit"}
        Factorisation used for both ``C`` and ``G_x``: normalised (Appendix A, the default),
        polynomial (``f = 1``), or ``"unit"`` (``N = G``, ``D = 1``; stable systems only — with
        ``G_x = 0`` this is [DY] Prop. 6.1, i.e. exactly the indirect method).
    tol : float
    progress : callable, optional

    Returns
    -------
    Estimate
        ``details``: ``x``, ``z``, ``object`` (R_hat), ``object_estimate``, ``auxiliary``,
        ``auxiliary_factors``, ``controller_factors``, ``Lambda_x``, ``plant_formula``,
        ``order_before``, ``order_after``, ``stabilized``, ``object_stable``.
    """
    if _is_mimo(data):
        return _mimo_factor_method(_mimo.dual_youla, data, controller, structure, auxiliary, factors, tol,
                                   progress)
    cb, sig, ctrl, factors, tol = _factor_method_args(data, controller, structure, factors, tol, progress)
    Fc = _factor(ctrl.sys, factors)
    Gx, Fx, Lam = _auxiliary(auxiliary, ctrl, sig.Ts, factors)
    # Fc.n, Fc.d equal ctrl.nc, ctrl.dc (both from q_coeffs of the same model)
    nc, dc, fc = Fc.n, Fc.d, Fc.f
    bx, ax, fx = Fx.n, Fx.d, Fx.f
    x = _filt(fx, Lam, ctrl.w(sig))
    z = _filt(fc, Lam, _filt(ax, [1.0], sig.y) - _filt(bx, [1.0], sig.u))
    cb(0.1, "identify the dual-Youla parameter R: x -> z")
    obj = _fit_object(structure, x, z, sig.Ts, "dual-Youla (object x -> z)")
    cb(0.9, "plant G = (N_x + D_c R)/(D_x - N_c R)")
    G, n0, n1 = _dual_youla_plant(obj.model, Fc, Fx, sig.Ts, tol)
    # [AV] eq. 34: H = K D_c (1 + C G) = K (d_c a + n_c b) / (f_c a) for G = b/a
    gb, ga = q_coeffs(G)
    H = _plant_noise_model(obj, structure, _padd(_pmul(dc, ga), _pmul(nc, gb)), _pmul(fc, ga),
                           sig.Ts, tol)
    return Estimate(
        model=G, method="closid.dual_youla",
        settings={"structure": _struct_settings(structure), "controller": ctrl.settings(),
                  "factors": factors, "tol": tol,
                  "auxiliary": {"num": q_coeffs(Gx)[0].tolist(), "den": q_coeffs(Gx)[1].tolist()}},
        parameters=obj.parameters, covariance=_unc.object_covariance(obj, x, z), loss=obj.loss, fit=obj.fit,
        details={"x": x, "z": z, "object": obj.model, "object_estimate": obj, "auxiliary": Gx,
                 "auxiliary_factors": Fx, "controller_factors": Fc, "Lambda_x": Lam,
                 "plant_formula": "G = (N_x + D_c R) / (D_x - N_c R)", "order_before": n0,
                 "order_after": n1, "stabilized": stabilizes(ctrl.sys, G),
                 "object_stable": is_stable(obj.model), "noise_model": H,
                 "steps": ("construct x = (D_x + C N_x)^-1 r, z = (D_c + G_x N_c)^-1 (y - G_x u)",
                           "identify the dual-Youla parameter R: x -> z",
                           "plant G = (N_x + D_c R) / (D_x - N_c R)")},
        data_name=sig.name,
    )
