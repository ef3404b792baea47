"""Argument helpers shared by the evaluation views: model and loop checks, sub-systems, names."""
from __future__ import annotations

import control
import numpy as np

from ..data import DataError
from ..lti import check_lti, dt_of, unstable_poles
from ..lti import ss_without_dummy_state as _ss

__all__ = ["MAX_RESPONSE_SAMPLES"]

#: longest step / impulse response computed (time and memory bound)
MAX_RESPONSE_SAMPLES = 1_000_000


# --------------------------------------------------------------------------------------------
# argument helpers
# --------------------------------------------------------------------------------------------
def _model(name, model, Ts=None, discrete=None, siso=False):
    """Unwrap an Estimate and validate an LTI model."""
    if hasattr(model, "model") and hasattr(model, "method"):  # engines.estimate.Estimate
        model = model.model
    return check_lti(name, model, Ts=Ts, discrete=discrete, siso=siso)


def _loop_args(plant, controller, Ts=None, discrete=True):
    """Validate a plant/controller pair (``discrete=None``: continuous time accepted as well, both
    in the same domain)."""
    plant = _model("plant", plant, Ts=Ts, discrete=discrete)
    cont = dt_of(plant) == 0
    controller = _model("controller", controller, Ts=None if (cont or plant.dt is True) else dt_of(plant),
                        discrete=not cont)
    p, m = plant.noutputs, plant.ninputs
    if controller.ninputs != p or controller.noutputs != m:
        raise DataError(f"controller must be {m}x{p} for a {p}x{m} plant, got {controller.noutputs}x{controller.ninputs}")
    return _ss(plant), _ss(controller)


def _eig(A):
    A = np.asarray(A, float)
    return np.linalg.eigvals(A) if A.size else np.zeros(0, complex)


def _require_stable(L, what="closed loop"):
    lam = _eig(L.A)
    bad = unstable_poles(lam)
    if bad.size:
        raise DataError(f"the {what} is unstable: poles {', '.join(f'{z:.4g}' for z in bad)} have |z| >= 1; "
                        "its responses diverge (pass allow_unstable=True to compute them anyway)")


def _sub(L, rows, cols):
    return control.ss(L.A, np.asarray(L.B)[:, cols], np.asarray(L.C)[rows, :], np.asarray(L.D)[np.ix_(rows, cols)], L.dt)


def _name(model, i):
    if hasattr(model, "model") and hasattr(model, "method"):
        nm = model.method + (f" ({model.data_name})" if getattr(model, "data_name", "") else "")
        return nm
    nm = getattr(model, "name", None)
    return nm if isinstance(nm, str) and nm else f"model {i + 1}"

