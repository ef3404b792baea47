"""Argument checks and fit helpers shared by the CLOSID methods: model structures and their
settings, progress and tolerance arguments, the fit of the open-loop object, the Levenberg–Marquardt
wrapper of the parametrised methods, and the dispatch to the multivariable side.
"""
from __future__ import annotations

import dataclasses

import control
import numpy as np

from ..checks import as_callable, as_choice
from ..data import DataError
from ..estimate.structures import ARMAX, ARX, BJ, FIR, N4SID, OE
from ..optimize import levenberg_marquardt
from ..lti import q_coeffs
from ..poly import pmul as _pmul
from . import mimo as _mimo
from .factors import _FACTORS, _check_tol, _reduce
from .signals import _Ctrl, _Sig


_STRUCTURES = (ARX, ARMAX, OE, BJ, FIR, N4SID)


def _is_mimo_lti(R):
    return (isinstance(R, control.LTI) and not isinstance(R, control.FrequencyResponseData)
            and R.ninputs * R.noutputs > 1)


def _mimo_structure(name, s):
    """MIMO structures: the MIMO ARX (left MFD) and FIR, or any object with ``.fit(x, z, Ts)``
    returning an Estimate with a p x m state-space model (e.g. a subspace estimator)."""
    if isinstance(s, (ARMAX, OE, BJ)):
        raise DataError(f"{name}: {type(s).__name__} is single-input single-output; for multivariable "
                        "data use ARX (left matrix fraction), FIR or a MIMO state-space structure")
    if not callable(getattr(s, "fit", None)):
        raise DataError(f"{name} must be a structure with .fit(x, z, Ts) (ARX, FIR from engines.estimate or "
                        f"a MIMO state-space estimator), got {type(s).__name__}")
    return s


def _check_structure(name, s, allowed=_STRUCTURES):
    if not isinstance(s, allowed):
        raise DataError(f"{name} must be one of the structures {', '.join(c.__name__ for c in allowed)}"
                        f" from engines.estimate, got {type(s).__name__}")
    return s


def _struct_settings(s):
    try:
        return s.settings()
    except Exception:  # structures without settings() yet
        return {"structure": type(s).__name__, **dataclasses.asdict(s)}


def _progress(progress):
    cb = as_callable("progress", progress)
    return cb if cb is not None else (lambda f, m: None)


def _factor_method_args(data, controller, structure, factors, tol, progress):
    """Argument checks shared by coprime() and dual_youla(), in this order: progress, data,
    controller, structure, factors, tol. Returns (callback, signals, controller, factors, tol)."""
    cb = _progress(progress)
    sig = _Sig(data)
    ctrl = _Ctrl(controller, sig.Ts)
    _check_structure("structure", structure)
    factors = as_choice("factors", factors, _FACTORS)
    tol = _check_tol(tol)
    return cb, sig, ctrl, factors, tol


def _plant_noise_model(obj, structure, num, den, Ts, tol):
    """Plant noise model H = K * num/den from the object's noise model K (ARX/ARMAX/BJ only:
    OE and FIR do not model the noise). None when there is none."""
    if not isinstance(structure, (ARX, ARMAX, BJ)):
        return None
    K = obj.details.get("noise_model")
    if K is None:
        return None
    kb, ka = q_coeffs(K)
    try:
        return _reduce(_pmul(kb, num), _pmul(ka, den), Ts, tol)[0]
    except DataError:
        return None


def _fit_object(structure, x, z, Ts, what):
    try:
        return structure.fit(x, z, Ts=Ts)
    except DataError as exc:
        raise DataError(f"{what}: {exc}") from None


def _lm(theta0, resjac, feasible, max_iter, cb=None, frac=(0.0, 1.0)):
    """Levenberg-Marquardt on sum(e^2) with a feasibility guard (:mod:`engines.optimize`).

    ``resjac(theta, jac=True) -> (e, J)`` with J = d(prediction)/d(theta) (so de/dtheta = -J),
    or its normal equations ``(J^T J, J^T e)``; with ``jac=False`` J may be None.
    """
    size = [1]

    def rj(theta, jac=True):   # records the number of residuals for the progress message
        e, J = resjac(theta, jac)
        size[0] = max(1, np.size(e))
        return e, J

    def prog(it, V):
        cb(frac[0] + (frac[1] - frac[0]) * it / max_iter, f"iteration {it}, loss {V / size[0]:.4g}")

    r = levenberg_marquardt(rj, theta0, max_iter, tol=1e-12, feasible=feasible,
                            step_tol=1e-10, mu0=1e-4, mu_up=4.0, mu_down=5.0, max_tries=30,
                            progress=prog if cb is not None else None)
    return r.x, r.residual, r.jac, r.cost, r.nit


def _mimo_factor_method(method, data, controller, structure, auxiliary, factors, tol, progress):
    """coprime() / dual_youla() for p x m data: normalised factors (Riccati formulas)."""
    cb = _progress(progress)
    msig = _mimo.MSig(data)
    ctrl = _mimo.MCtrl(controller, msig)
    _mimo_structure("structure", structure)
    if as_choice("factors", factors, _FACTORS) != "normalized":
        raise DataError(f"factors={factors!r} is SISO only (polynomial factors); multivariable data use "
                        "factors='normalized' (the Riccati state-space formulas)")
    return method(msig, ctrl, structure, auxiliary, _check_tol(tol), cb, _struct_settings(structure))
