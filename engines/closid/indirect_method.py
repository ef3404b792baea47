"""CLOSID indirect method ([CL] §3; ALGORITHMS §2.2): ``x = r``, ``z = y``, object
``R = G / (1 + C G)``, plant ``G = R / (1 - C R)`` (:func:`indirect_plant`); multivariable data go
to the [DY] Prop. 3.1 objects of :mod:`engines.closid.mimo`.
"""
from __future__ import annotations

from ..checks import as_choice
from ..data import TimeData
from ..estimate.structures import Estimate
from ..lti import check_lti, is_stable, q_coeffs
from ..poly import padd as _padd
from ..poly import pmul as _pmul
from . import mimo as _mimo
from ..estimate import uncertainty as _unc
from .mimo import OBJECTS
from ..types import LTIModel, Progress, Structure
from .common import (_check_structure, _fit_object, _is_mimo_lti, _mimo_structure,
                     _plant_noise_model, _progress, _struct_settings)
from .factors import CANCEL_TOL, _check_tol, _poly_of, _reduce, _ts, stabilizes
from .signals import _Ctrl, _Sig, _filt, _is_mimo, _reference

__all__ = ["indirect", "indirect_plant"]


# ============================================================================================
# 2. indirect method  [CL §4.2; DY §3-4]
# ============================================================================================
def _indirect_plant(R, ctrl, Ts, tol):
    beta, alpha = _poly_of(R)
    num = _pmul(beta, ctrl.dc)
    den = _padd(_pmul(alpha, ctrl.dc), -_pmul(beta, ctrl.nc))
    return _reduce(num, den, Ts, tol)


def indirect_plant(R: LTIModel, controller: LTIModel, tol: float = CANCEL_TOL,
                   object: str | None = None) -> tuple[LTIModel, int, int]:
    """Step 3 of the indirect method: ``G = R / (1 - C R)`` ([DY] eq. 8), common factors cancelled.

    Multivariable ``R`` (or ``object`` other than "GS"): the [DY] Prop. 3.1 reconstruction of
    the object ``object`` as a minimal state space (see :func:`indirect`).

    Parameters
    ----------
    R : control.LTI
        Closed-loop object ``r -> y`` (SISO, discrete).
    controller : control.LTI
        Same sampling time as ``R``.
    tol : float

    Returns
    -------
    G : control.TransferFunction
    order_before, order_after : int
    """
    if object is not None:
        object = as_choice("object", object, OBJECTS)
    if object not in (None, "GS") or _is_mimo_lti(R):
        return _mimo.plant_from_object("indirect", R, controller, None, _check_tol(tol), object or "GS")
    check_lti("R", R, discrete=True, siso=True)
    ctrl = _Ctrl(controller, _ts(R))
    return _indirect_plant(R, ctrl, _ts(R), _check_tol(tol))


def indirect(data: TimeData, controller: LTIModel, structure: Structure, tol: float = CANCEL_TOL,
             progress: Progress = None, object: str | None = None) -> Estimate:
    """Indirect method: identify ``R_o = G_o / (1 + C G_o)`` from ``r -> y``, then
    ``G = R / (1 - C R)``.

    With ``R_hat = beta/alpha`` and ``C = n_c/d_c`` the plant is
    ``G = beta d_c / (alpha d_c - beta n_c)``, reduced with tolerance ``tol``; its order is
    generically order(R) + order(C) before reduction [DY §3.1]. If ``C`` is stable, the model is
    stabilised by ``C`` iff ``R_hat`` is stable [DY Cor. 4.2].

    ``object`` chooses which closed-loop transfer is identified ([DY] Prop. 3.1, see
    :mod:`engines.closid.mimo`): ``"GS"`` (r1 -> y, the default when r1 is present; no condition),
    ``"S"`` (r1 -> u; p <= m and a left inverse of C), ``"T"`` (r2 -> y, the default with only r2
    when its condition holds; p >= m and a right inverse of C) or ``"CS"`` (r2 -> u; p = m and C
    invertible). A failing condition is refused with a DataError that names the objects that work.
    SISO data with ``object`` None or ``"GS"`` take the polynomial path below (unchanged); the
    other objects, and all multivariable data, the state-space path (minimal StateSpace model;
    a transfer function again for SISO data).

    Parameters
    ----------
    data : TimeData
        With y and r1 and/or r2.
    controller : control.LTI
        The controller that closed the loop (discrete, ``dt`` = data Ts; stable or unstable).
    structure : ARX, OE, ARMAX, BJ or FIR
        Structure of the closed-loop object ``R``.
    tol : float
        Relative tolerance for cancelling common factors.
    progress : callable, optional
    object : {"GS", "S", "T", "CS"}, optional

    Returns
    -------
    Estimate
        ``parameters``/``covariance``/``loss``/``fit`` are those of the object fit; ``details``:
        ``x``, ``z``, ``object`` (R_hat), ``object_estimate``, ``plant_formula``, ``prefilter``,
        ``order_before``, ``order_after``, ``stabilized`` (closed-loop poles of the reconstructed
        loop inside the unit circle); on the state-space path also ``object_name``,
        ``admissible_objects``, ``stabilized_guaranteed`` and ``stability_reason`` ([DY] Prop. 4.1,
        Cor. 4.2, 4.3), ``closed_loop_radius``.
    """
    cb = _progress(progress)
    if object is not None:
        object = as_choice("object", object, OBJECTS)
    if _is_mimo(data) or object not in (None, "GS"):
        return _mimo_indirect(data, controller, structure, tol, cb, object)
    sig = _Sig(data)
    ctrl = _Ctrl(controller, sig.Ts)
    _check_structure("structure", structure)
    tol = _check_tol(tol)
    x, L = _reference(sig, ctrl)
    z = _filt(L, [1.0], sig.y)
    cb(0.1, "identify R = G/(1+CG): r -> y")
    obj = _fit_object(structure, x, z, sig.Ts, "indirect (object r -> y)")
    cb(0.9, "plant G = R/(1 - C R)")
    G, n0, n1 = _indirect_plant(obj.model, ctrl, sig.Ts, tol)
    # v = (1 + C G) K e: H = K (d_c a + n_c b) / (d_c a) for G = b/a   ([DY] §3, derived)
    gb, ga = q_coeffs(G)
    H = _plant_noise_model(obj, structure, _padd(_pmul(ctrl.dc, ga), _pmul(ctrl.nc, gb)),
                           _pmul(ctrl.dc, ga), sig.Ts, tol)
    return Estimate(
        model=G, method="closid.indirect",
        settings={"structure": _struct_settings(structure), "controller": ctrl.settings(), "tol": tol},
        parameters=obj.parameters, covariance=_unc.object_covariance(obj, x, z), loss=obj.loss, fit=obj.fit,
        details={"x": x, "z": z, "prefilter": L, "object": obj.model, "object_estimate": obj,
                 "plant_formula": "G = R / (1 - C R)", "order_before": n0, "order_after": n1,
                 "stabilized": stabilizes(ctrl.sys, G), "object_stable": is_stable(obj.model),
                 # [DY] Cor. 4.2a: a stable C stabilises G iff R is stable; no a-priori result otherwise
                 "stabilized_guaranteed": bool(ctrl.stable and is_stable(obj.model)),
                 "noise_model": H,
                 "steps": ("construct x = r (r1 + C r2), z = y", "identify R: x -> z",
                           "plant G = R / (1 - C R)")},
        data_name=sig.name,
    )


def _mimo_indirect(data, controller, structure, tol, cb, obj):
    msig = _mimo.MSig(data)
    ctrl = _mimo.MCtrl(controller, msig)
    _mimo_structure("structure", structure)
    tol = _check_tol(tol)
    est = _mimo.indirect(msig, ctrl, structure, obj, tol, cb, _struct_settings(structure))
    return _siso_back(est, data)


def _siso_back(est, data):
    """SISO data on the state-space path: the plant as a q^-1 transfer function like the SISO code."""
    if data.is_siso:
        est.model = _mimo.to_siso_tf(est.model)
    return est
