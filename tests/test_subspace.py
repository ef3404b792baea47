"""Tests of engines.estimate.subspace (N4SID): exact recovery, consistency with noise, covariance, bad input."""
import control
import numpy as np
import pytest
from scipy import signal

from engines.data import DataError, TimeData
from engines.estimate import N4SID, structure_from_dict
from engines.lti import freqresp
from engines.estimate.subspace import identifiable_basis, similarity_tangents

W = np.linspace(0.02, 3.1, 60)


def _system_2x2(seed=0):
    """A stable 2-input, 2-output, 4-state system (a resonant pair and two real poles); the B, C
    drawn with seed 0 (the K below is the Kalman gain for them)."""
    rng = np.random.default_rng(seed)
    A = np.array([[0.8, 0.4, 0, 0], [-0.4, 0.8, 0, 0], [0, 0, 0.5, 0], [0, 0, 0, -0.6]])
    B = rng.standard_normal((4, 2))
    C = rng.standard_normal((2, 4))
    # Kalman gain of the innovation form (stable predictor A - K C, eigenvalues 0.38, 0.56, 0.59)
    K = np.array([[-0.108, -0.143], [-0.149, 0.075], [-0.017, -0.023], [-0.013, 0.038]])
    return A, B, C, K


def _simulate(A, B, C, D, u, K=None, e=None):
    """Reference simulation by plain recursion (no engine code)."""
    N = u.shape[0]
    x = np.zeros(A.shape[0])
    Y = np.empty((N, C.shape[0]))
    for t in range(N):  # reference implementation: a plain loop is the point
        Y[t] = C @ x + D @ u[t] + (0 if e is None else e[t])
        x = A @ x + B @ u[t] + (0 if e is None else K @ e[t])
    return Y


def _simulate_x0(A, b, c, u, x0):
    x, out = np.array(x0, float), np.empty(u.size)
    for t in range(u.size):  # reference recursion
        out[t] = c @ x
        x = A @ x + b * u[t]
    return out


def _markov(A, B, C, D, k):
    out = [D]
    Ak = np.eye(A.shape[0])
    for _ in range(k):
        out.append(C @ Ak @ B)
        Ak = Ak @ A
    return np.array(out)


@pytest.mark.parametrize("feedthrough", [False, True])
def test_noise_free_2x2_exact(feedthrough):
    A, B, C, _ = _system_2x2()
    D = np.array([[0.5, 0.0], [0.2, -0.3]]) if feedthrough else np.zeros((2, 2))
    u = np.random.default_rng(1).standard_normal((1500, 2))
    Y = _simulate(A, B, C, D, u)
    est = N4SID(4, feedthrough=feedthrough).fit(u, Y)
    m = est.model
    assert isinstance(m, control.StateSpace) and m.nstates == 4 and m.dt == 1.0
    G = control.ss(A, B, C, D, 1.0)
    H0 = freqresp(G, W)
    assert np.abs(freqresp(m, W) - H0).max() < 1e-6 * np.abs(H0).max()
    Mk = _markov(A, B, C, D, 20)
    Mh = _markov(*(np.asarray(v) for v in (m.A, m.B, m.C, m.D)), 20)
    assert np.abs(Mh - Mk).max() < 1e-6 * np.abs(Mk).max()
    assert np.allclose(np.sort_complex(np.linalg.eigvals(m.A)), np.sort_complex(np.linalg.eigvals(A)), atol=1e-8)
    assert est.settings["nx"] == 4 and est.details["kalman"].startswith("zero")
    assert est.fit > 99.9999


def test_auto_order_from_singular_values():
    A, B, C, _ = _system_2x2()
    u = np.random.default_rng(2).standard_normal((1000, 2))
    Y = _simulate(A, B, C, np.zeros((2, 2)), u)
    est = N4SID("auto").fit(TimeData(u, Y, Ts=0.1))
    assert est.settings["nx"] == 4 and est.model.dt == 0.1
    s = est.details["singular_values"]
    assert s[4] < 1e-10 * s[3]
    # the settings name the order: the structure rebuilt from them is the fixed-order one
    assert structure_from_dict(est.settings) == N4SID(4, horizon=10)


def test_siso_noise_free_exact_and_initial_state():
    G = signal.dlti([1.0, 0.5], np.poly([0.9, 0.5 + 0.3j, 0.5 - 0.3j]).real, dt=1.0)
    A, B, C, D = signal.tf2ss(G.num, G.den)
    u = np.random.default_rng(3).standard_normal(800)
    x = np.array([1.0, -2.0, 0.5])
    y = np.empty(800)
    for t in range(800):  # reference recursion with a nonzero initial state
        y[t] = (C @ x)[0]
        x = A @ x + B[:, 0] * u[t]
    est = N4SID(3).fit(u, y)
    H0 = freqresp(control.ss(A, B, C, D, 1.0), W)
    assert np.abs(freqresp(est.model, W) - H0).max() < 1e-6 * np.abs(H0).max()
    # the initial state is estimated too (in the estimate's coordinates): with it the output is exact
    m = est.model
    ys = _simulate_x0(np.asarray(m.A), np.asarray(m.B)[:, 0], np.asarray(m.C)[0], u, est.details["x0"])
    assert np.abs(ys - y).max() < 1e-8 * np.abs(y).max()
    assert est.fit < 99.9  # fit is of the zero-state simulation, as for every structure


def _noisy(seed, N, sigma=0.3):
    A, B, C, K = _system_2x2()
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((N, 2))
    e = sigma * rng.standard_normal((N, 2))
    return A, B, C, K, u, _simulate(A, B, C, np.zeros((2, 2)), u, K, e)


@pytest.mark.slow   # Monte-Carlo / subprocess runs: in the full run, not in --quick
def test_consistent_with_innovation_noise():
    """Monte Carlo: errors of G and of the noise model shrink like 1/sqrt(N), no bias."""
    A, B, C, K = _system_2x2()
    G0 = freqresp(control.ss(A, B, C, np.zeros((2, 2)), 1.0), W)
    H0 = freqresp(control.ss(A, K, C, np.eye(2), 1.0), W)
    err = {}
    for N in (2000, 16000):
        eg, eh, lam = [], [], []
        for seed in range(6):
            est = N4SID(4).fit(*_noisy(100 + seed, N)[4:])
            eg.append(np.sqrt(np.mean(np.abs(freqresp(est.model, W) - G0) ** 2)))
            eh.append(np.sqrt(np.mean(np.abs(freqresp(est.details["noise_model"], W) - H0) ** 2)))
            lam.append(est.details["lambda"])
            assert est.details["kalman"] == "estimated"
        err[N] = (np.mean(eg), np.mean(eh))
        # innovation covariance 0.09 I
        assert np.allclose(np.mean(lam, axis=0), 0.09 * np.eye(2), atol=0.01)
    # 8 times the data: errors down by about sqrt(8) = 2.8 (at least 2)
    assert err[2000][0] / err[16000][0] > 2.0
    assert err[2000][1] / err[16000][1] > 2.0
    assert err[16000][0] < 0.03 and err[16000][1] < 0.05


@pytest.mark.slow   # Monte-Carlo / subprocess runs: in the full run, not in --quick
def test_covariance_matches_monte_carlo_spread():
    """The Gauss-approximation std of G(e^{iw}) agrees with the spread over noise realisations."""
    N, w = 4000, np.array([0.3, 1.0])
    samples, stds = [], []
    for seed in range(30):
        est = N4SID(4).fit(*_noisy(200 + seed, N)[4:])
        th = est.parameters
        g0 = freqresp(est.model, w)[0, 0]
        # Jacobian of G_11 by finite differences of the packed parameters
        m, p = 2, 2
        Jr = []
        for k in range(th.size):
            t = th.copy()
            h = 1e-6 * max(1, abs(t[k]))
            t[k] += h
            A = t[:16].reshape(4, 4)
            B = t[16:24].reshape(4, 2)
            C = t[24:32].reshape(2, 4)
            Jr.append((freqresp(control.ss(A, B, C, np.zeros((p, m)), 1.0), w)[0, 0] - g0) / h)
        Jr = np.array(Jr).T
        var = np.real(np.einsum("fk,kl,fl->f", Jr.real, est.covariance, Jr.real)
                      + np.einsum("fk,kl,fl->f", Jr.imag, est.covariance, Jr.imag))
        samples.append(g0)
        stds.append(np.sqrt(var))
    spread = np.sqrt(np.mean(np.abs(np.array(samples) - np.mean(samples, axis=0)) ** 2, axis=0))
    predicted = np.mean(stds, axis=0)
    assert np.all(predicted / spread > 0.6) and np.all(predicted / spread < 1.6), (predicted, spread)


def test_covariance_has_the_identifiable_rank():
    est = N4SID(4).fit(*_noisy(7, 3000)[4:])
    # d = 16 + 8 + 8 + 8 = 40 entries, minus 16 similarity directions
    assert est.parameters.size == 40
    assert np.linalg.matrix_rank(est.covariance, tol=1e-12 * np.abs(est.covariance).max()) == 24
    assert N4SID(4).n_parameters(2, 2) == 24
    m = est.model
    T = similarity_tangents(m.A, m.B, m.C, est.details["K"], False, True)
    assert np.abs(est.covariance @ T).max() < 1e-8 * np.abs(est.covariance).max()
    Q = identifiable_basis(m.A, m.B, m.C, est.details["K"], False, True)
    assert Q.shape == (40, 24) and np.allclose(Q.T @ Q, np.eye(24))


def test_output_error_option():
    A, B, C, K, u, Y = _noisy(9, 4000)
    est = N4SID(4, kalman=False).fit(u, Y)
    assert not np.any(est.details["K"]) and est.parameters.size == 32
    assert np.linalg.matrix_rank(est.covariance, tol=1e-12 * np.abs(est.covariance).max()) == 16


@pytest.mark.parametrize("kw, msg", [
    (dict(nx=0), "nx must be"), (dict(nx="five"), "nx must be"), (dict(nx=3, horizon=1), "horizon"),
    (dict(nx=2, feedthrough="yes"), "feedthrough"), (dict(nx=2, kalman=None), "kalman"),
])
def test_bad_settings(kw, msg):
    with pytest.raises(DataError, match=msg):
        N4SID(**kw)


def test_bad_data():
    u = np.random.default_rng(0).standard_normal(300)
    y = signal.lfilter([0, 1.0], [1, -0.5], u)
    with pytest.raises(DataError, match="needs at least"):
        N4SID(2).fit(u[:40], y[:40])
    with pytest.raises(DataError, match="horizon of at least"):
        N4SID(12, horizon=5).fit(u, y)
    with pytest.raises(DataError, match="identically zero"):
        N4SID(2).fit(np.zeros(300), y)
    with pytest.raises(DataError, match="singular values are nonzero"):
        N4SID(3).fit(u, y)   # a first-order system shows one state, not three
    with pytest.raises(DataError, match="equal length"):
        N4SID(1).fit(u, y[:-1])


def test_n4sid_estimate_as_orttool_basis_poles():
    """ORTTOOL takes its basis poles from an estimate: an N4SID model serves as the initial guess."""
    from engines import orttool
    u = np.random.default_rng(4).standard_normal(1500)
    y = signal.lfilter([0, 0.5, 0.2], [1, -1.2, 0.5], u) + 0.01 * np.random.default_rng(5).standard_normal(1500)
    est = N4SID(2).fit(u, y)
    fit = orttool.fit(TimeData(u, y), est, 2)
    assert np.allclose(np.sort_complex(fit.details["basis_poles"]), np.sort_complex(np.roots([1, -1.2, 0.5])),
                       atol=0.02)
    assert fit.fit > 99
