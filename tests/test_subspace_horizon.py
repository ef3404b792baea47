"""N4SID's default horizon on an indirect r1 -> y object whose controller pole lies near a
closed-loop pole (issue 27 item 4).

The loop (plain recursions via lfilter, no engine code): plant ``G = b / a`` with ARX noise
``e / a``, controller ``C = (k0 + k1 q^-1) / (1 - 0.95 q^-1)``, ``u = r1 - C y``. The closed-loop
poles are 0.93 and 0.554 +- 0.519i: the object ``R = b d_c / P`` has its slow pole 0.93 next to
the zero 0.95 (the controller pole), so that mode is weakly excited, and the predictor (its poles
include 0.95) has a small, slowly decaying tail that the AIC order of the long ARX cuts off.
"""
import control
import numpy as np
import pytest
from scipy.signal import lfilter

from engines import closid
from engines.data import TimeData
from engines.estimate import N4SID
from engines.lti import freqresp

_A = np.array([1.0, -1.2, 0.5])
_B = np.array([0.0, 0.5, 0.3])
_NC = np.array([0.2241, -0.2019])   # pole placement: closed-loop poles 0.93, 0.554 +- 0.519i
_DC = np.array([1.0, -0.95])
_P = np.polyadd(np.convolve(_A, _DC), np.convolve(_B, _NC))
_W = np.linspace(0.02, 3.0, 60)


def _loop(N, seed, sigma=1.0):
    rng = np.random.default_rng(seed)
    r = rng.standard_normal(N)
    e = sigma * rng.standard_normal(N)
    y = lfilter(np.convolve(_B, _DC), _P, r) + lfilter(_DC, _P, e)   # y = G S r + S e / a
    u = r - lfilter(_NC, _DC, y)
    return TimeData(u, y, r1=r)


def _errors(structure, seeds):
    R0 = control.tf(np.convolve(_B, _DC), _P, 1.0)
    g0 = freqresp(R0, _W).ravel()
    pole, resp, horizons = [], [], []
    for seed in seeds:
        est = closid.indirect(_loop(20000, seed), control.tf(_NC, _DC, 1.0), structure)
        obj = est.details["object_estimate"]
        pole.append(np.abs(np.sort_complex(control.poles(obj.model)) - np.sort_complex(np.roots(_P))).max())
        resp.append(np.linalg.norm(freqresp(obj.model, _W).ravel() - g0) / np.linalg.norm(g0))
        horizons.append(obj.settings["horizon"])
    return np.sqrt(np.mean(np.square(pole))), np.sqrt(np.mean(np.square(resp))), horizons


@pytest.mark.slow   # Monte Carlo, 2 x 6 fits at N = 20,000
def test_default_horizon_on_indirect_object_with_controller_pole_near_closed_loop_pole():
    seeds = range(6)
    pole, resp, horizons = _errors(N4SID(3), seeds)
    pole10, resp10, _ = _errors(N4SID(3, horizon=10), seeds)
    # the default follows the slow mode (AIC alone chose 10 on seed 0: pole RMS 0.081, as horizon 10)
    assert min(horizons) > 15, horizons
    assert pole < 0.045 and resp < 0.04, (pole, resp)
    assert pole10 > 0.06 and pole10 > 2 * pole, (pole10, pole)
