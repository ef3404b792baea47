"""CLOSID two-stage method ([CL] §3; ALGORITHMS §2.1): ``x = S_hat r``, ``z = y``; the plant
``G(theta)`` fitted directly on the simulated input.
"""
from __future__ import annotations

import numpy as np

from ..data import DataError, TimeData
from ..estimate.structures import FIR, Estimate
from ..lti import q_coeffs
from ..poly import roots as _proots
from . import mimo as _mimo
from ..estimate import uncertainty as _unc
from ..types import LTIModel, Progress, Structure
from .common import _check_structure, _fit_object, _mimo_structure, _progress, _struct_settings
from .factors import _pstable
from .signals import _Ctrl, _Sig, _filt, _is_mimo, _reference, combined_excitation

__all__ = ["two_stage"]


# ============================================================================================
# 1. two-stage method  [CL §4.1; AV §4.4]
# ============================================================================================
def two_stage(data: TimeData, structure: Structure, sensitivity: Structure = FIR(40, 0),
              controller: LTIModel | None = None, progress: Progress = None) -> Estimate:
    """Two-stage method: estimate the sensitivity, simulate the noise-free input, fit the plant.

    Stage 1 fits ``sensitivity`` to ``r -> u`` (``S_o = 1/(1 + C G_o)``); ``x = S_hat r`` is the
    simulated noise-free input; stage 2 fits ``structure`` to ``x -> y`` and returns it as the
    plant. No controller knowledge is needed when only r1 (or only r2) excites the loop; with
    only r2 stage 1 identifies ``r2 -> u`` (= ``C S_o``), which serves equally ([AV] §4.4).

    Multivariable data (p x m): stage 1 fits the map from all present references, side by side,
    to ``u`` (the m x m sensitivity for r1, ``(I + C P)^-1 C`` for r2, both blocks for both), so
    no controller is needed and ``r2`` is never run through ``C``; the plant is a minimal p x m
    state space. Structures: ARX (left MFD), FIR or any MIMO state-space structure. An
    ``N4SID`` with method "auto" is fitted in stage 2 with the references as instruments
    (PI-MOESP, no noise model: the stage-2 noise has the closed-loop poles, which an innovation
    form of the plant's order cannot describe); it is consistent on an unstable plant (issue 27
    item 2), ``details["stage2"]`` says so.

    Parameters
    ----------
    data : TimeData
        With u, y and r1 and/or r2.
    structure : ARX, OE, ARMAX, BJ or FIR
        Plant model structure (stage 2). With OE the plant model is always stable: [CL] warns the
        method cannot return an unstable model of an unstable plant.
    sensitivity : structure, optional
        Stage-1 structure; default a 40-tap FIR (the quick-start of ALGORITHMS §2.1).
    controller : control.LTI, optional
        Needed only when both r1 and r2 are present (to form ``r = r1 + C r2``).
    progress : callable, optional

    Returns
    -------
    Estimate
        ``model`` the plant; ``details`` holds ``x``, ``z``, ``sensitivity`` (the stage-1 Estimate),
        ``object`` (= the plant), ``plant_formula``, ``prefilter``.

    Examples
    --------
    >>> import numpy as np
    >>> from engines.lti import tf_q, loop_ss, lsim
    >>> from engines.data import TimeData
    >>> from engines.estimate import ARX
    >>> G = tf_q([0, 0.5, 0.3], [1, -1.2, 0.5]); C = tf_q([0.3, -0.2], [1, -1.0])
    >>> r1 = np.random.default_rng(1).standard_normal(400)
    >>> yu = lsim(loop_ss(G, C), np.column_stack([0 * r1, r1]))
    >>> est = two_stage(TimeData(yu[:, 1], yu[:, 0], r1=r1), ARX(2, 2), sensitivity=ARX(3, 4, 0))
    >>> np.round(est.parameters, 6)
    array([-1.2,  0.5,  0.5,  0.3])
    """
    cb = _progress(progress)
    if _is_mimo(data):
        msig = _mimo.MSig(data)
        _mimo_structure("structure", structure)
        _mimo_structure("sensitivity", sensitivity)
        mctrl = None if controller is None else _mimo.MCtrl(controller, msig)
        return _mimo.two_stage(msig, structure, sensitivity, cb, _struct_settings(structure),
                               _struct_settings(sensitivity), mctrl)
    sig = _Sig(data)
    _check_structure("structure", structure)
    _check_structure("sensitivity", sensitivity)
    if controller is None:
        r, L = combined_excitation(data)
    else:
        r, L = _reference(sig, _Ctrl(controller, sig.Ts))
    uL, yL = _filt(L, [1.0], sig.u), _filt(L, [1.0], sig.y)
    cb(0.05, "stage 1: sensitivity r -> u")
    S_est = _fit_object(sensitivity, r, uL, sig.Ts, "stage 1 (sensitivity)")
    sb, sa = q_coeffs(S_est.model)
    if not _pstable(sa):
        rad = float(np.abs(_proots(sa)).max())
        raise DataError(_mimo.sensitivity_unstable_message(type(sensitivity).__name__, rad))
    x = _filt(sb, sa, r)  # noise-free simulated input, zero initial state
    cb(0.5, "stage 2: plant x -> y")
    est = _fit_object(structure, x, yL, sig.Ts, "stage 2 (plant)")
    G = est.model
    # the stage-1 error propagated into the plant parameters (uncertainty.two_stage_covariance)
    cov = _unc.two_stage_covariance(S_est, r, uL, est, x, yL)
    cb(1.0, "done")
    return Estimate(
        model=G, method="closid.two_stage",
        settings={"structure": _struct_settings(structure), "sensitivity": _struct_settings(sensitivity),
                  "controller": None if controller is None else _Ctrl(controller, sig.Ts).settings()},
        parameters=est.parameters, covariance=est.covariance if cov is None else cov, loss=est.loss, fit=est.fit,
        details={"x": x, "z": yL, "r": r, "prefilter": L, "sensitivity": S_est, "object": G,
                 "object_estimate": est, "plant_formula": "G = G(theta)  (x = S_hat r, z = y)",
                 "steps": ("stage 1: identify S: r -> u; construct x = S_hat r, z = y",
                           "identify G: x -> z", "plant G = G(theta_hat)")},
        data_name=sig.name,
    )
