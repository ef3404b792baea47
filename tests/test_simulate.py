"""Tests of engines.simulate: signal generators and loop simulation."""
import sys
import types

import control
import numpy as np
import pytest
from scipy import signal

from engines import simulate as sm
from engines.data import DataError, TimeData
from engines.lti import tf_q
from tests.helpers import A_MAG, B_MAG, R_MAG, S_MAG, maglev


def rst_loop_recursion(A, B, R, S, r1, r2, v):
    """Hand recursion of A x = B u, y = x + v, R u = R r1 + S (r2 - y) (all q^-1 polynomials).

    A[0] = R[0] = 1 and B[0] = 0 (strictly proper plant), so every sample is explicit."""
    N = len(r1)
    x, y, u = np.zeros(N), np.zeros(N), np.zeros(N)
    for t in range(N):
        xt = sum(B[k] * u[t - k] for k in range(1, len(B)) if t - k >= 0) \
            - sum(A[k] * x[t - k] for k in range(1, len(A)) if t - k >= 0)
        x[t] = xt
        y[t] = xt + v[t]
        # R u = R r1 + S (r2 - y)
        acc = sum(R[k] * r1[t - k] for k in range(len(R)) if t - k >= 0) \
            + sum(S[k] * (r2[t - k] - y[t - k]) for k in range(len(S)) if t - k >= 0) \
            - sum(R[k] * u[t - k] for k in range(1, len(R)) if t - k >= 0)
        u[t] = acc
    return y, u


# --------------------------------------------------------------------------------------------
# closed_loop
# --------------------------------------------------------------------------------------------
def test_closed_loop_first_order_hand_recursion(rng):
    a, b, k = 0.8, 0.5, 0.6
    G = tf_q([0, b], [1, -a])
    C = tf_q([k], [1])
    N = 300
    r1, r2, e = rng.standard_normal(N), rng.standard_normal(N), 0.1 * rng.standard_normal(N)
    d, v = sm.closed_loop(G, C, r1=r1, r2=r2, noise=e, return_noise=True)
    x, y, u = 0.0, np.zeros(N), np.zeros(N)
    for t in range(N):  # x(t) = a x(t-1) + b u(t-1), y = x + e, u = r1 + k (r2 - y)
        if t:
            x = a * x + b * u[t - 1]
        y[t] = x + e[t]
        u[t] = r1[t] + k * (r2[t] - y[t])
    np.testing.assert_allclose(d.y, y, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.u, u, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(v, e)
    assert isinstance(d, TimeData) and d.Ts == 1.0
    np.testing.assert_array_equal(d.r1, r1)
    np.testing.assert_array_equal(d.r2, r2)


def test_closed_loop_maglev_unstable_plant_stabilised():
    G, C = maglev()
    # the plant alone is unstable (poles 1.15299, 0.86731, ALGORITHMS §5.10 item 2)
    np.testing.assert_allclose(np.sort(np.abs(np.roots(A_MAG))), [0.86731, 1.15299], atol=1e-5)
    N = 1000
    r2 = sm.square_wave(N, period=200, amplitude=1.5)
    v = 0.02 * np.sin(0.3 * np.arange(N))
    d = sm.closed_loop(G, C, r2=r2, noise=v)
    y, u = rst_loop_recursion(A_MAG, B_MAG, R_MAG, S_MAG, np.zeros(N), r2, v)
    scale = np.abs(y).max()
    np.testing.assert_allclose(d.y, y, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(d.u, u, rtol=0, atol=1e-10 * np.abs(u).max())
    assert d.r1 is None
    # closed-loop poles published as 0.89 +- 0.26i, 0.23; exact 0.8907 +- 0.2607i, 0.2251
    from engines.evaluate import closed_loop_poles
    lam = closed_loop_poles(G, C)
    expect = np.array([0.8907 + 0.2607j, 0.8907 - 0.2607j, 0.2251])
    assert lam.size == 3
    for z in expect:
        assert np.min(np.abs(lam - z)) < 1e-4
    # the open loop is refused, and a destabilising controller too (with the poles named)
    with pytest.raises(DataError, match="unstable"):
        sm.open_loop(G, np.ones(10))
    with pytest.raises(DataError, match=r"closed loop is unstable: poles"):
        sm.closed_loop(G, tf_q([0.01], [1]), r2=np.ones(10))
    # unless explicitly allowed
    d2 = sm.closed_loop(G, tf_q([0.01], [1]), r2=np.ones(20), allow_unstable=True)
    assert np.abs(d2.y[-1]) > 10 * np.abs(d2.y[5])


def test_closed_loop_unstable_pi_controller():
    # PI controller kp + ki / (1 - q^-1): unstable (integrator) but stabilising
    kp, ki = 0.3, 0.1
    C = tf_q([kp + ki, -kp], [1, -1])
    A = np.array([1.0, -1.5, 0.7])
    B = np.array([0.0, 0.5, 0.25])
    G = tf_q(B, A)
    N = 400
    rng = np.random.default_rng(7)
    r1 = 0.3 * rng.standard_normal(N)
    r2 = np.ones(N)
    v = 0.05 * rng.standard_normal(N)
    d = sm.closed_loop(G, C, r1=r1, r2=r2, noise=v)
    y, u = rst_loop_recursion(A, B, np.array([1.0, -1.0]), np.array([kp + ki, -kp]), r1, r2, v)
    np.testing.assert_allclose(d.y, y, atol=1e-10)
    np.testing.assert_allclose(d.u, u, atol=1e-10)
    # integral action: a step set-point is tracked without offset (noise-free)
    d0 = sm.closed_loop(G, C, r2=np.ones(5 * N))
    assert abs(d0.y[-1] - 1.0) < 1e-8


def test_closed_loop_mimo_state_space_recursion(rng):
    A = np.array([[0.5, 0.2], [-0.1, 0.7]])
    B = np.array([[1.0, 0.0], [0.3, 1.0]])
    Cm = np.array([[1.0, 0.5], [0.0, 1.0]])
    G = control.ss(A, B, Cm, np.zeros((2, 2)), 1.0)
    K = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), [[0.3, 0.1], [0.0, 0.2]], 1.0)
    N = 50
    r1, r2, e = rng.standard_normal((N, 2)), rng.standard_normal((N, 2)), 0.1 * rng.standard_normal((N, 2))
    d = sm.closed_loop(G, K, r1=r1, r2=r2, noise=e)
    x = np.zeros(2)
    y, u = np.zeros((N, 2)), np.zeros((N, 2))
    Kd = np.asarray(K.D)
    for t in range(N):
        y[t] = Cm @ x + e[t]
        u[t] = r1[t] + Kd @ (r2[t] - y[t])
        x = A @ x + B @ u[t]
    np.testing.assert_allclose(d.y, y, atol=1e-12)
    np.testing.assert_allclose(d.u, u, atol=1e-12)
    assert d.y.shape == (N, 2) and d.u.shape == (N, 2)


def test_noise_through_noise_model_matches_lfilter():
    G, C = maglev()
    N = 500
    c, dd = np.array([1.0, 0.5]), np.array([1.0, -0.8])
    H = tf_q(c, dd)
    e = np.random.default_rng(3).standard_normal(N)
    d, v = sm.closed_loop(G, C, r2=np.zeros(N), noise=e, noise_model=H, return_noise=True)
    np.testing.assert_allclose(v, signal.lfilter(c, dd, e), atol=1e-12)
    # y = S v with S = A R / (A R + B S): stable filter, evaluated by lfilter
    AR = np.convolve(A_MAG, R_MAG)
    Ac = AR + np.convolve(B_MAG, S_MAG)[: AR.size]
    np.testing.assert_allclose(d.y, signal.lfilter(AR, Ac, v), atol=1e-9)
    # a standard deviation with a seed: e drawn from default_rng(seed)
    d1, v1 = sm.closed_loop(G, C, r2=np.zeros(N), noise=0.2, noise_model=H, seed=11, return_noise=True)
    e1 = 0.2 * np.random.default_rng(11).standard_normal((N, 1))[:, 0]
    np.testing.assert_allclose(v1, signal.lfilter(c, dd, e1), atol=1e-12)
    d2 = sm.closed_loop(G, C, r2=np.zeros(N), noise=0.2, noise_model=H, seed=11)
    d3 = sm.closed_loop(G, C, r2=np.zeros(N), noise=0.2, noise_model=H, seed=12)
    np.testing.assert_array_equal(d1.y, d2.y)
    assert not np.allclose(d1.y, d3.y)
    # noise-only loop with N
    d4 = sm.closed_loop(G, C, N=N, noise=0.2, noise_model=H, seed=11)
    np.testing.assert_array_equal(d4.y, d1.y)


def test_open_loop_against_lfilter(rng):
    b, a = np.array([0.0, 0.4, 0.2]), np.array([1.0, -1.2, 0.5])
    G = tf_q(b, a, Ts=0.1)
    u = rng.standard_normal(300)
    e = rng.standard_normal(300)
    H = tf_q([1.0, -0.3], [1.0, -0.6], Ts=0.1)
    d, v = sm.open_loop(G, u, noise=e, noise_model=H, return_noise=True)
    np.testing.assert_allclose(d.y, signal.lfilter(b, a, u) + signal.lfilter([1, -0.3], [1, -0.6], e), atol=1e-12)
    assert d.Ts == 0.1 and d.r1 is None
    # unstable plant: refused, unless allowed
    Gu = tf_q([0, 1.0], [1, -1.1])
    with pytest.raises(DataError, match="unstable"):
        sm.open_loop(Gu, u)
    du = sm.open_loop(Gu, np.ones(10), allow_unstable=True)
    np.testing.assert_allclose(du.y, signal.lfilter([0, 1.0], [1, -1.1], np.ones(10)))


def test_simulation_argument_errors():
    G, C = maglev()
    N = 20
    with pytest.raises(DataError, match="sampling time"):
        sm.closed_loop(G, tf_q(S_MAG, R_MAG, Ts=0.5), r2=np.ones(N))
    with pytest.raises(DataError, match="Ts"):
        sm.closed_loop(G, C, r2=np.ones(N), Ts=0.01)
    with pytest.raises(DataError, match="r1"):
        sm.closed_loop(G, C, r1=np.ones((N, 2)))
    with pytest.raises(DataError, match="r2 has 10 samples"):
        sm.closed_loop(G, C, r1=np.ones(N), r2=np.ones(10))
    with pytest.raises(DataError, match="noise samples"):
        sm.closed_loop(G, C, r2=np.ones(N), noise=np.ones(N + 1))
    with pytest.raises(DataError, match="N = 11 differs"):
        sm.closed_loop(G, C, r2=np.ones(N), N=11)
    with pytest.raises(DataError, match="r1 and/or r2"):
        sm.closed_loop(G, C)
    with pytest.raises(DataError, match="noise_model must be stable"):
        sm.closed_loop(G, C, r2=np.ones(N), noise=0.1, noise_model=tf_q([1], [1, -1.0]))
    with pytest.raises(DataError, match="noise_model is given"):
        sm.closed_loop(G, C, r2=np.ones(N), noise_model=tf_q([1], [1, -0.5]))
    with pytest.raises(DataError, match="discrete"):
        sm.closed_loop(control.tf([1], [1, 1]), C, r2=np.ones(N))
    with pytest.raises(DataError, match="controller must be"):
        sm.closed_loop(G, control.ss([], [], [], np.ones((2, 1)), 1.0), r2=np.ones(N))
    with pytest.raises(DataError, match="plant"):
        sm.closed_loop("G", C, r2=np.ones(N))
    with pytest.raises(DataError, match="NaN"):
        sm.closed_loop(G, C, r2=np.r_[np.ones(N - 1), np.nan])
    with pytest.raises(DataError, match="seed"):
        sm.closed_loop(G, C, r2=np.ones(N), noise=0.1, seed="x")
    with pytest.raises(DataError, match="u must"):
        sm.open_loop(tf_q([0, 1], [1, -0.5]), np.ones((N, 2)))


# --------------------------------------------------------------------------------------------
# signal generators
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("nbits", [3, 5, 7, 10])
def test_prbs_period_and_autocorrelation(nbits):
    P = 2**nbits - 1
    u = sm.prbs(3 * P, nbits=nbits, seed=5)
    assert set(np.unique(u).tolist()) == {-1.0, 1.0}
    np.testing.assert_array_equal(u[:P], u[P:2 * P])
    one = u[:P]
    # circular autocorrelation of a maximum-length sequence: P at lag 0, -1 elsewhere
    R = np.real(np.fft.ifft(np.abs(np.fft.fft(one)) ** 2))
    np.testing.assert_allclose(R[0], P, atol=1e-9)
    np.testing.assert_allclose(R[1:], -1.0, atol=1e-9)
    # no shorter period
    for q in range(1, P):
        if P % q == 0:
            assert not np.array_equal(one, np.roll(one, q))
    # balanced: one more +1 than -1 (or vice versa)
    assert abs(one.sum()) == 1


def test_prbs_clock_seed_amplitude():
    u = sm.prbs(2 * 3 * 31, nbits=5, clock=3, amplitude=2.0, offset=1.0, seed=1)
    assert set(np.unique(u).tolist()) == {-1.0, 3.0}
    np.testing.assert_array_equal(u[: 93], u[93:])          # period clock * 31
    blocks = u.reshape(-1, 3)
    assert np.all(blocks == blocks[:, :1])                  # held for 3 samples
    base = sm.prbs(31, nbits=5, seed=1, amplitude=2.0, offset=1.0)
    np.testing.assert_array_equal(u[::3][:31], base)
    np.testing.assert_array_equal(sm.prbs(100, 7, seed=3), sm.prbs(100, 7, seed=3))
    np.testing.assert_array_equal(sm.prbs(100, 7, seed=np.random.default_rng(3)), sm.prbs(100, 7, seed=3))
    assert not np.array_equal(sm.prbs(100, 7, seed=3), sm.prbs(100, 7, seed=4))
    np.testing.assert_array_equal(sm.prbs(50, period=127), sm.prbs(50, nbits=7))
    with pytest.raises(DataError, match="period"):
        sm.prbs(50, period=100)
    with pytest.raises(DataError, match="nbits"):
        sm.prbs(50, nbits=1)
    with pytest.raises(DataError, match="clock"):
        sm.prbs(50, clock=0)
    with pytest.raises(DataError, match="N"):
        sm.prbs(0)


def test_random_binary():
    u = sm.random_binary(10000, amplitude=0.5, clock=2, seed=9)
    assert set(np.unique(u).tolist()) == {-0.5, 0.5}
    assert np.all(u[::2] == u[1::2])
    assert abs(u.mean()) < 0.03
    np.testing.assert_array_equal(u, sm.random_binary(10000, amplitude=0.5, clock=2, seed=9))
    assert not np.array_equal(u, sm.random_binary(10000, amplitude=0.5, clock=2, seed=10))


def test_multisine_spectrum_lines():
    N, Ts = 512, 0.01
    dw = 2 * np.pi / (N * Ts)
    u = sm.multisine(N, band=(10 * dw, 40 * dw), Ts=Ts, amplitude=0.3)
    U = np.fft.rfft(u)
    k = np.arange(10, 41)
    np.testing.assert_allclose(np.abs(U[k]), 0.3 * N / 2, rtol=1e-10)
    off = np.ones(U.size, bool)
    off[k] = False
    assert np.max(np.abs(U[off])) < 1e-10 * N
    # Schroeder phases phi_j = -pi j (j - 1) / K (cosine convention)
    K = k.size
    j = np.arange(1, K + 1)
    np.testing.assert_allclose(np.exp(1j * np.angle(U[k])), np.exp(-1j * np.pi * j * (j - 1) / K), atol=1e-9)
    # Schroeder phases give a lower crest factor than zero phases
    u0 = sm.multisine(N, band=(10 * dw, 40 * dw), Ts=Ts, amplitude=0.3, phases="zero")
    crest = lambda x: np.abs(x).max() / np.sqrt(np.mean(x**2))
    assert crest(u) < 0.5 * crest(u0)
    # given frequencies are put on the grid; period shorter than N repeats
    dw64 = 2 * np.pi / (64 * Ts)
    w = np.array([3.02, 7.0]) * dw64
    u2 = sm.multisine(3 * 64, frequencies=w, Ts=Ts, period=64, amplitude=[1.0, 2.0], phases="zero")
    np.testing.assert_allclose(u2[:64], u2[64:128], atol=1e-12)
    t = np.arange(3 * 64) * Ts
    np.testing.assert_allclose(u2, np.cos(3 * dw64 * t) + 2 * np.cos(7 * dw64 * t), atol=1e-12)
    # rms scaling
    assert abs(np.sqrt(np.mean(sm.multisine(N, band=(0, 100), Ts=Ts, rms=0.7) ** 2)) - 0.7) < 1e-12


def test_multisine_random_phases_seeded_and_errors():
    a = sm.multisine(256, band=(0.1, 2.0), phases="random", seed=4)
    b = sm.multisine(256, band=(0.1, 2.0), phases="random", seed=4)
    c = sm.multisine(256, band=(0.1, 2.0), phases="random", seed=5)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    with pytest.raises(DataError, match="exactly one"):
        sm.multisine(100, frequencies=[0.5], band=(0.1, 1))
    with pytest.raises(DataError, match="exactly one"):
        sm.multisine(100)
    with pytest.raises(DataError, match="no DFT grid line"):
        sm.multisine(100, band=(0.001, 0.002))
    with pytest.raises(DataError, match="same grid line"):
        sm.multisine(100, frequencies=[0.5, 0.51])
    with pytest.raises(DataError, match="frequencies must lie"):
        sm.multisine(100, frequencies=[4.0])
    with pytest.raises(DataError, match="phases"):
        sm.multisine(100, band=(0.1, 1), phases="linear")
    with pytest.raises(DataError, match="amplitude"):
        sm.multisine(100, band=(0.1, 1), amplitude=[1.0, 2.0])


def test_square_wave():
    u = sm.square_wave(12, period=4, amplitude=1.5, offset=0.5)
    np.testing.assert_array_equal(u, np.tile([2.0, 2.0, -1.0, -1.0], 3))
    # period in seconds == period in samples
    np.testing.assert_array_equal(sm.square_wave(1000, period_s=1.0, Ts=0.005), sm.square_wave(1000, period=200))
    v = sm.square_wave(1000, period=200)
    assert v.sum() == 0 and v[99] == 1 and v[100] == -1
    # non-integer period and duty cycle
    w = sm.square_wave(10, period=2.5, duty=0.4)
    np.testing.assert_array_equal(w, [1, -1, -1, 1, -1, 1, -1, -1, 1, -1])
    with pytest.raises(DataError, match="exactly one"):
        sm.square_wave(10)
    with pytest.raises(DataError, match="at least 2"):
        sm.square_wave(10, period=1)
    with pytest.raises(DataError, match="duty"):
        sm.square_wave(10, period=4, duty=1.0)


def test_white_and_coloured_noise():
    e = sm.white_noise(20000, std=0.5, seed=2)
    assert abs(e.std() - 0.5) < 0.015 and abs(e.mean()) < 0.015
    np.testing.assert_array_equal(e, sm.white_noise(20000, std=0.5, seed=2))
    assert sm.white_noise(10, channels=3, seed=1).shape == (10, 3)
    b, a = [1.0, 0.4], [1.0, -0.9]
    v = sm.coloured_noise(20000, (b, a), std=0.5, seed=2)
    np.testing.assert_allclose(v, signal.lfilter(b, a, e), atol=1e-12)
    v2 = sm.coloured_noise(20000, tf_q(b, a), std=0.5, seed=2)
    np.testing.assert_allclose(v2, v, atol=1e-12)
    # variance 0.25 * sum h^2 = 0.25 * (1 + (1.3^2) / (1 - 0.81))
    assert abs(v.var() / (0.25 * (1 + 1.69 / 0.19)) - 1) < 0.1
    with pytest.raises(DataError, match="stable"):
        sm.coloured_noise(100, ([1.0], [1.0, -1.2]))
    with pytest.raises(DataError, match="filter"):
        sm.coloured_noise(100, "ar1")
    with pytest.raises(DataError, match="std"):
        sm.white_noise(100, std=-1)


def test_maglev_wrapper_forwards(monkeypatch):
    calls = []
    fake = types.ModuleType("engines.scenarios")

    def maglev_experiment(*args, **kwargs):
        calls.append((args, kwargs))
        return "result"

    fake.maglev_experiment = maglev_experiment
    monkeypatch.setitem(sys.modules, "engines.scenarios", fake)
    assert sm.maglev_experiment(1, seed=2) == "result"
    assert calls == [((1,), {"seed": 2})]
    assert "scenarios" in sm.maglev_experiment.__doc__
