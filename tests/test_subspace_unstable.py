"""N4SID on unstable plants under feedback (issue 27, items 1, 2 and 4).

Loops are simulated by plain recursions (no engine code): the estimate must not come from
simulating the unstable A over the record, and A, C must be consistent under feedback.
"""
import control
import numpy as np
import pytest

from engines import closid
from engines.data import TimeData
from engines.estimate import N4SID
from engines.lti import freqresp

W = np.linspace(0.05, 3.0, 30)


def _first_order_loop(N, seed=0, sigma=0.0):
    """The issue's loop: x(t+1) = 1.1 x + u + 0.5 e, y = x + e, u = r - 0.6 y."""
    rng = np.random.default_rng(seed)
    r = rng.standard_normal(N)
    e = sigma * rng.standard_normal(N)
    y, u, x = np.zeros(N), np.zeros(N), 0.0
    for t in range(N):  # reference recursion
        y[t] = x + e[t]
        u[t] = r[t] - 0.6 * y[t]
        x = 1.1 * x + u[t] + 0.5 * e[t]
    return u, y


@pytest.mark.parametrize("N", [500, 2000, 4000, 20000, 100000])
def test_unstable_first_order_closed_loop_exact(N):
    est = N4SID(1).fit(*_first_order_loop(N))
    m = est.model
    assert abs(float(m.A[0, 0]) - 1.1) < 1e-6
    assert abs(float((m.C @ m.B)[0, 0]) - 1.0) < 1e-6
    assert est.details["kalman"].startswith("zero")


# 3 states: an unstable complex pair 1.05 e^{+-0.5i} and a pole at 0.6
_DEN = np.poly([1.05 * np.exp(0.5j), 1.05 * np.exp(-0.5j), 0.6]).real
_NUM = np.array([1.0, -0.5, 0.2])   # b1 q^-1 + b2 q^-2 + b3 q^-3
_K0, _K1, _C1 = 1.48, -1.23, 0.08   # C = (k0 + k1 q^-1) / (1 + c1 q^-1), closed-loop radius 0.77


def _complex_pair_loop(N, seed=0, sigma=0.0):
    rng = np.random.default_rng(seed)
    r = rng.standard_normal(N)
    e = sigma * rng.standard_normal(N)
    y, u, v = np.zeros(N + 3), np.zeros(N + 3), np.zeros(N + 3)
    for t in range(3, N + 3):  # reference recursion (3 leading zeros: the initial rest)
        y[t] = -_DEN[1:] @ y[t - 3:t][::-1] + _NUM @ u[t - 3:t][::-1] + e[t - 3]
        v[t] = -_C1 * v[t - 1] + _K0 * y[t] + _K1 * y[t - 1]
        u[t] = r[t - 3] - v[t]
    return u[3:], y[3:]


def _markov(A, B, C, k):
    out, x = [], np.asarray(B)
    for _ in range(k):
        out.append((C @ x).item())
        x = A @ x
    return np.array(out)


@pytest.mark.parametrize("N", [500, 4000, 100000])
def test_unstable_complex_pair_closed_loop_exact(N):
    est = N4SID(3).fit(*_complex_pair_loop(N))
    m = est.model
    A, B, C = (np.asarray(v) for v in (m.A, m.B, m.C))
    assert np.allclose(np.sort_complex(np.linalg.eigvals(A)), np.sort_complex(np.roots(_DEN)), atol=1e-6)
    # impulse response of the true plant: the recursion with a unit pulse input
    h = np.zeros(25)
    uu = np.r_[1.0, np.zeros(24)]
    yy = np.zeros(28)
    for t in range(3, 28):
        yy[t] = -_DEN[1:] @ yy[t - 3:t][::-1] + _NUM @ np.r_[np.zeros(3), uu][t - 3:t][::-1]
    h = yy[4:]
    assert np.abs(_markov(A, B, C, 24) - h).max() < 1e-6 * np.abs(h).max()


def test_unstable_closed_loop_consistent_with_noise():
    """Monte Carlo (fixed seeds): no bias (PO-MOESP had A - 1.1 = -0.09 at every N), error ~ 1/sqrt(N)."""
    rms, bias = {}, {}
    for N in (4000, 40000):
        ea, eb = [], []
        for seed in range(10):
            m = N4SID(1).fit(*_first_order_loop(N, seed=seed, sigma=0.5)).model
            ea.append(float(m.A[0, 0]) - 1.1)
            eb.append(float((m.C @ m.B)[0, 0]) - 1.0)
        rms[N] = (np.sqrt(np.mean(np.square(ea))), np.sqrt(np.mean(np.square(eb))))
        bias[N] = (abs(np.mean(ea)), abs(np.mean(eb)))
        assert bias[N][0] < 3 * rms[N][0] / np.sqrt(10) + 1e-3
    assert rms[40000][0] < 0.005 and rms[40000][1] < 0.005
    for i in (0, 1):  # 10 x the data: about sqrt(10) = 3.2 x smaller
        assert 2.0 < rms[4000][i] / rms[40000][i] < 5.0, rms


@pytest.mark.slow
def test_unstable_complex_pair_with_noise():
    """The 3-state plant with innovation noise under feedback: poles within statistical error."""
    errs = {}
    for N in (4000, 40000):
        e = []
        for seed in range(4):
            est = N4SID(3).fit(*_complex_pair_loop(N, seed=seed, sigma=0.2))
            assert est.details["subspace"] == "pbsid"
            e.append(np.abs(np.sort_complex(np.linalg.eigvals(est.model.A)) - np.sort_complex(np.roots(_DEN))).max())
        errs[N] = np.sqrt(np.mean(np.square(e)))
    assert errs[40000] < 0.02 and errs[4000] / errs[40000] > 2.0, errs


def test_explicit_horizon_kept_and_default_from_data():
    u, y = _first_order_loop(20000, sigma=0.5)
    assert N4SID(1, horizon=7).fit(u, y).settings["horizon"] == 7
    est = N4SID(1).fit(u, y)
    assert est.details["aic_order"] is not None and est.settings["horizon"] >= 10
    # noise-free data: the fixed default (the long ARX is exact at order 1)
    est0 = N4SID(1).fit(*_first_order_loop(2000))
    assert est0.settings["horizon"] == 10 and est0.details["aic_order"] is None


def test_default_horizon_grows_with_slow_dynamics():
    """A slow predictor needs many ARX lags: the default horizon follows (at most 30)."""
    rng = np.random.default_rng(3)
    N = 20000
    u = rng.standard_normal(N)
    e = 0.3 * rng.standard_normal(N)
    y, x = np.zeros(N), 0.0
    for t in range(N):  # y = 1/(q - 0.8) u + (1 - 0.95 q^-1)^-1 e... as innovation form x(t+1)=0.97x+u+0.9e
        y[t] = x + e[t]
        x = 0.97 * x + u[t] + 0.05 * e[t]
    est = N4SID(1).fit(u, y)
    assert est.settings["horizon"] > 10
    assert abs(float(est.model.A[0, 0]) - 0.97) < 0.01


# the multivariable loop of issue 27 item 2: unstable 2x2 plant, 3 states, stable 2-state controller
_A = np.array([[1.1, 0, 0], [0, 0.7, 0.3], [0, -0.3, 0.7]])
_B = np.array([[1.0, 0.3], [0.2, 1.0], [-0.4, 0.5]])
_C = np.array([[1.0, 0.5, 0.0], [0.2, 0.0, 1.0]])
_K = np.array([[0.5, 0.1], [0.0, 0.3], [0.2, -0.1]])
_AC, _CC, _DC = np.diag([0.5, -0.2]), np.diag([0.3, 0.2]), np.diag([0.6, 0.2])


def _mimo_loop(N, seed=0, sigma=0.0):
    rng = np.random.default_rng(seed)
    r = rng.standard_normal((N, 2))
    e = sigma * rng.standard_normal((N, 2))
    x, xc = np.zeros(3), np.zeros(2)
    U, Y = np.empty((N, 2)), np.empty((N, 2))
    for t in range(N):  # reference recursion: y = C x + e, u = r + C_c xc - D_c y
        Y[t] = _C @ x + e[t]
        U[t] = r[t] + _CC @ xc - _DC @ Y[t]
        x = _A @ x + _B @ U[t] + _K @ e[t]
        xc = _AC @ xc - Y[t]
    return TimeData(U, Y, r1=r)


@pytest.mark.parametrize("N", [2000, 20000])
def test_two_stage_mimo_unstable_plant_noise_free(N):
    """Before: the N4SID stage 2 raised 'responses overflow' (or 'not identifiable' at N = 2000)."""
    est = closid.two_stage(_mimo_loop(N), N4SID(3), sensitivity=N4SID(5, feedthrough=True))
    G0 = freqresp(control.ss(_A, _B, _C, np.zeros((2, 2)), 1.0), W)
    assert np.abs(freqresp(est.model, W) - G0).max() < 1e-6 * np.abs(G0).max()
    assert np.allclose(np.sort_complex(np.linalg.eigvals(est.model.A)), np.sort_complex(np.linalg.eigvals(_A)),
                       atol=1e-6)


def test_method_option():
    from engines.data import DataError
    with pytest.raises(DataError, match="method must be one of"):
        N4SID(1, method="cva")
    u, y = _first_order_loop(2000)
    with pytest.raises(DataError, match="needs noisy data"):
        N4SID(1, method="pbsid").fit(u, y)
    est = N4SID(1, method="PO-MOESP").fit(u, y)
    assert est.details["subspace"] == "po-moesp" and abs(float(est.model.A[0, 0]) - 1.1) < 1e-6
