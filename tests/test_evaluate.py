"""Tests of engines.evaluate: the CLOSID / FREQID / ORTTOOL evaluation views as data."""
import control
import numpy as np
import pytest
from scipy import signal

from engines import evaluate as ev
from engines import simulate as sm
from engines.data import DataError, TimeData
from engines.lti import tf_q
from tests.helpers import A_MAG, B_MAG, BETA, GAMMA, R_MAG, S_MAG, maglev


def pi_loop():
    """Stable plant, PI controller (integrator: unstable controller)."""
    return tf_q([0.0, 0.5, 0.25], [1.0, -1.5, 0.7]), tf_q([0.4, -0.3], [1.0, -1.0])


def zval(b, a, z):
    """b(z^-1) / a(z^-1) for ascending q^-1 arrays."""
    zi = 1 / z
    return np.polyval(b[::-1], zi) / np.polyval(a[::-1], zi)


# --------------------------------------------------------------------------------------------
# four transfers and closed-loop poles
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", ["maglev", "pi", "stable"])
def test_four_transfers_equal_formulas(case):
    if case == "maglev":
        b, a, n, d = B_MAG, A_MAG, S_MAG, R_MAG
    elif case == "pi":
        b, a, n, d = np.array([0.0, 0.5, 0.25]), np.array([1.0, -1.5, 0.7]), np.array([0.4, -0.3]), np.array([1.0, -1.0])
    else:
        b, a, n, d = np.array([0.0, 0.2, 0.1]), np.array([1.0, -0.6, 0.2]), np.array([1.2, -0.5]), np.array([1.0, 0.3])
    G, C = tf_q(b, a, Ts=0.01), tf_q(n, d, Ts=0.01)
    w = np.linspace(0.05, 0.999, 50) * np.pi / 0.01
    z = np.exp(1j * w * 0.01)
    g, c = zval(b, a, z), zval(n, d, z)
    expect = {"T": g * c / (1 + c * g), "GS": g / (1 + c * g), "CS": c / (1 + c * g), "S": 1 / (1 + c * g)}
    tr = ev.four_transfers(G, C)
    assert set(tr) == {"T", "GS", "CS", "S"}
    for k, H in expect.items():
        assert isinstance(tr[k], control.StateSpace) and tr[k].nstates == 3
        got = ev.frequency_response(tr[k], w).H
        np.testing.assert_allclose(got, H, rtol=1e-9, atol=1e-12)
    trm = ev.four_transfers(G, C, minimal=True)
    for k, H in expect.items():
        assert trm[k].nstates <= 3
        np.testing.assert_allclose(ev.frequency_response(trm[k], w).H, H, rtol=1e-7, atol=1e-10)


def test_four_transfers_mimo_matrix_formulas():
    rng = np.random.default_rng(1)
    A = np.diag([0.5, -0.3, 0.8])
    G = control.ss(A, rng.standard_normal((3, 2)), rng.standard_normal((2, 3)), np.zeros((2, 2)), 1.0)
    C = control.ss([[0.2]], [[1.0, 0.5]], [[0.3], [-0.2]], [[0.2, 0.0], [0.05, 0.1]], 1.0)
    w = np.array([0.1, 0.7, 2.0])
    tr = ev.four_transfers(G, C)
    Gf = ev.frequency_response(G, w).H
    Cf = ev.frequency_response(C, w).H
    for i in range(w.size):
        g, c = Gf[:, :, i], Cf[:, :, i]
        Si = np.linalg.inv(np.eye(2) + c @ g)
        np.testing.assert_allclose(ev.frequency_response(tr["T"], w).H[:, :, i], g @ Si @ c, atol=1e-12)
        np.testing.assert_allclose(ev.frequency_response(tr["GS"], w).H[:, :, i], g @ Si, atol=1e-12)
        np.testing.assert_allclose(ev.frequency_response(tr["CS"], w).H[:, :, i], Si @ c, atol=1e-12)
        np.testing.assert_allclose(ev.frequency_response(tr["S"], w).H[:, :, i], Si, atol=1e-12)


def test_closed_loop_poles_mimo_equal_algorithms_formula():
    # A_cl of ALGORITHMS §2.9 view 2, with direct feedthrough in plant and controller
    rng = np.random.default_rng(3)
    Ag, Bg, Cg, Dg = 0.3 * rng.standard_normal((3, 3)), rng.standard_normal((3, 2)), rng.standard_normal((2, 3)), 0.2 * rng.standard_normal((2, 2))
    Ak, Bk, Ck, Dk = 0.3 * rng.standard_normal((2, 2)), rng.standard_normal((2, 2)), rng.standard_normal((2, 2)), 0.3 * rng.standard_normal((2, 2))
    M = np.linalg.inv(np.eye(2) + Dk @ Dg)
    Acl = np.block([[Ag - Bg @ M @ Dk @ Cg, Bg @ M @ Ck],
                    [-Bk @ (np.eye(2) - Dg @ M @ Dk) @ Cg, Ak - Bk @ Dg @ M @ Ck]])
    lam = ev.closed_loop_poles(control.ss(Ag, Bg, Cg, Dg, 1.0), control.ss(Ak, Bk, Ck, Dk, 1.0))
    np.testing.assert_allclose(np.sort_complex(lam), np.sort_complex(np.linalg.eigvals(Acl)), atol=1e-10)


def test_closed_loop_poles_roots_of_characteristic_polynomial():
    G, C = maglev()
    lam = ev.closed_loop_poles(G, C)
    Ac = np.convolve(A_MAG, R_MAG) + np.convolve(B_MAG, S_MAG)[:4]
    np.testing.assert_allclose(Ac, [1, -2.006424, 1.262235, -0.193875], atol=1e-6)  # ALGORITHMS §5.10-1
    np.testing.assert_allclose(np.sort_complex(lam), np.sort_complex(np.roots(Ac)), atol=1e-10)
    for z in (0.8907 + 0.2607j, 0.8907 - 0.2607j, 0.2251):
        assert np.min(np.abs(lam - z)) < 1e-4
    # published [HVB] §6.1 (ARMAX filter): 0.8900 +- 0.2600i, 0.2300 (2-decimal rounding; tol 5e-3)
    for z in (0.89 + 0.26j, 0.89 - 0.26j, 0.23):
        assert np.min(np.abs(lam - z)) < 5e-3
    assert np.all(np.diff(np.abs(lam)) <= 0)  # sorted by decreasing modulus
    # static-gain controller adds no spurious pole
    assert ev.closed_loop_poles(tf_q([0, 0.5], [1, -0.9]), tf_q([0.4], [1])).size == 1


def test_continuous_time_loop():
    # G = 1 / (s (s + 1)), C = 2: characteristic polynomial s^2 + s + 2
    G, C = control.tf([1], [1, 1, 0]), control.tf([2.0], [1])
    lam = ev.closed_loop_poles(G, C)
    np.testing.assert_allclose(np.sort_complex(lam), np.sort_complex(np.roots([1, 1, 2])), atol=1e-12)
    S = ev.four_transfers(G, C)["S"]
    s = 1j * 0.7
    np.testing.assert_allclose(ev.frequency_response(S, [0.7]).H, 1 / (1 + 2 / (s * (s + 1))), rtol=1e-12)
    with pytest.raises(DataError, match="continuous"):
        ev.closed_loop_poles(G, tf_q([1.0], [1.0]))


def test_closed_loop_poles_keep_hidden_unstable_mode():
    # the controller zero cancels the unstable plant pole 1.5: C G = 0.2 q^-1 / (1 - 0.5 q^-1)
    G = tf_q([0, 1.0], [1, -1.5])
    C = tf_q([0.2, -0.3], [1, -0.5])
    lam = ev.closed_loop_poles(G, C)
    assert np.min(np.abs(lam - 1.5)) < 1e-9
    # A d_c + B n_c = (1 - 1.5 q^-1)(1 - 0.3 q^-1)
    np.testing.assert_allclose(np.sort(lam.real), [0.3, 1.5], atol=1e-9)
    np.testing.assert_allclose(lam.imag, 0, atol=1e-12)
    with pytest.raises(DataError, match="unstable"):
        ev.step_responses(G, C, 10)


# --------------------------------------------------------------------------------------------
# simulation and correlation test
# --------------------------------------------------------------------------------------------
def test_simulate_loop_noise_free_matches_data():
    G, C = maglev()
    r2 = sm.square_wave(600, period=120, amplitude=1.5)
    d = sm.closed_loop(G, C, r2=r2, r1=0.1 * sm.prbs(600, 6, seed=1), noise=0.3, seed=4)
    y_hat, u_hat = ev.simulate_loop(G, C, d)
    d0 = sm.closed_loop(G, C, r2=r2, r1=d.r1)
    np.testing.assert_allclose(y_hat, d0.y, atol=1e-12)
    np.testing.assert_allclose(u_hat, d0.u, atol=1e-12)
    sim = ev.simulate_loop(G, C, d)
    np.testing.assert_array_equal(sim.y, d.y)
    np.testing.assert_allclose(sim.t, np.arange(600.0))
    # the simulation errors are S v and -C S v (no reference left in them)
    v = d.y - sm.closed_loop(G, C, r2=r2, r1=d.r1).y  # y - y_hat
    np.testing.assert_allclose(d.y - y_hat, v, atol=1e-12)


def test_correlation_definition_and_band():
    G, C = maglev()
    N = 400
    d = sm.closed_loop(G, C, r1=sm.prbs(N, 7, seed=2), noise=0.2, seed=3)
    ct = ev.correlation_test(G, C, d, maxlag=5, confidence=0.95)
    y_hat, u_hat = ev.simulate_loop(G, C, d)
    ey = d.y - y_hat
    ey = ey - ey.mean()
    r = d.r1 - d.r1.mean()
    for i, tau in enumerate(range(-5, 6)):
        direct = sum(ey[t + tau] * r[t] for t in range(max(0, -tau), min(N, N - tau))) / N
        assert abs(ct.R_yr[i] - direct) < 1e-14
    Re = np.array([np.dot(ey[k:], ey[:N - k]) / N for k in range(6)])
    Rr = np.array([np.dot(r[k:], r[:N - k]) / N for k in range(6)])
    P = Re[0] * Rr[0] + 2 * np.sum(Re[1:] * Rr[1:])
    assert abs(ct.bound_yr - 1.959964 * np.sqrt(P / N)) < 1e-6 * ct.bound_yr
    np.testing.assert_array_equal(ct.lags, np.arange(-5, 6))
    assert ct.reference == "r" and ct.N == N and ct.bound == (ct.bound_yr, ct.bound_ur)
    np.testing.assert_allclose(ct.rho_yr, ct.R_yr / np.sqrt(Re[0] * Rr[0]))


def _maglev_data(seed, N=1000):
    G, C = maglev()
    H = tf_q([1.0, 0.5], [1.0, -0.8])
    r2 = sm.prbs(N, 7, seed=seed, amplitude=1.5)
    return sm.closed_loop(G, C, r2=r2, noise=0.1, noise_model=H, seed=1000 + seed)


def test_correlation_test_correct_model_inside_wrong_model_outside():
    G, C = maglev()
    d = _maglev_data(0)
    ok = ev.correlation_test(G, C, d)
    assert ok.outside_yr <= 0.06 and ok.outside_ur <= 0.06
    # gain 30 % too high: the reference shows up in the simulation errors
    Gw = tf_q(1.3 * B_MAG, A_MAG)
    bad = ev.correlation_test(Gw, C, d)
    assert bad.outside_yr > 0.3 and bad.outside_ur > 0.3
    assert np.max(np.abs(bad.R_yr)) > 2.5 * bad.bound_yr
    # Monte Carlo (fixed seeds): the 99 % band is exceeded rarely on average
    frac = [ev.correlation_test(G, C, _maglev_data(s)).outside_yr for s in range(1, 21)]
    assert np.mean(frac) < 0.04


def test_correlation_test_with_integrating_controller():
    G, C = pi_loop()
    N = 2000
    rng = np.random.default_rng(5)
    r2 = np.cumsum(rng.standard_normal(N)) * 0 + sm.prbs(N, 8, seed=1)
    d = sm.closed_loop(G, C, r2=r2, noise=0.1, noise_model=tf_q([1, 0.3], [1, -0.7]), seed=8)
    ok = ev.correlation_test(G, C, d)
    assert ok.reference == "Du r"
    # r_f = (1 - q^-1) (r1 + C r2) exactly (C r2 by its recursion, then differenced)
    Cr2 = signal.lfilter([0.4, -0.3], [1.0, -1.0], d.r2)
    rf = np.diff(np.r_[0.0, Cr2])
    np.testing.assert_allclose(ok.r, rf - rf.mean(), atol=1e-10)
    assert ok.outside_yr <= 0.06 and ok.outside_ur <= 0.06
    bad = ev.correlation_test(tf_q([0.0, 0.8, 0.1], [1.0, -1.5, 0.7]), C, d)
    assert bad.outside_yr > 0.3
    # forcing r = r1 + C r2 and the u_hat reference
    assert ev.correlation_test(G, C, d, reference="r").reference == "r"
    # the controller as a state-space object gives the same test
    ss = ev.correlation_test(G, control.ss(C), d)
    assert ss.reference == "Du r"
    np.testing.assert_allclose(ss.R_yr, ok.R_yr, atol=1e-10)
    uh = ev.correlation_test(G, C, d, reference="u_hat")
    assert uh.reference == "u_hat" and uh.outside_yr <= 0.06


# --------------------------------------------------------------------------------------------
# step responses
# --------------------------------------------------------------------------------------------
def test_step_responses_match_loop_simulation():
    G, C = maglev()
    n = 300
    s = ev.step_responses(G, C, n)
    d2 = sm.closed_loop(G, C, r2=np.ones(n))
    d1 = sm.closed_loop(G, C, r1=np.ones(n))
    np.testing.assert_allclose(s.T, d2.y, atol=1e-12)
    np.testing.assert_allclose(s.CS, d2.u, atol=1e-12)
    np.testing.assert_allclose(s.GS, d1.y, atol=1e-12)
    np.testing.assert_allclose(s.S, d1.u, atol=1e-12)
    # final values are the static gains of the formulas
    g1, c1 = zval(B_MAG, A_MAG, 1.0), zval(S_MAG, R_MAG, 1.0)
    sl = ev.step_responses(G, C, 3000)
    assert abs(sl.T[-1] - g1 * c1 / (1 + c1 * g1)) < 1e-8
    assert abs(sl.S[-1] - 1 / (1 + c1 * g1)) < 1e-8
    # the hand recursion for a first-order loop: y(t) = 0.7 y(t-1) + 0.2
    s1 = ev.step_responses(tf_q([0, 0.5], [1, -0.9], Ts=0.1), tf_q([0.4], [1], Ts=0.1), 5)
    np.testing.assert_allclose(s1.T, [0, 0.2, 0.34, 0.438, 0.5066])
    np.testing.assert_allclose(s1.t, [0, 0.1, 0.2, 0.3, 0.4])
    assert set(s1.as_dict()) == {"T", "GS", "CS", "S"}


def test_step_responses_mimo_shapes():
    G = control.ss(np.diag([0.5, 0.2]), np.eye(2), np.eye(2), np.zeros((2, 2)), 1.0)
    K = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), 0.5 * np.eye(2), 1.0)
    s = ev.step_responses(G, K, 50)
    assert s.T.shape == (50, 2, 2)
    # decoupled loops: off-diagonal zero; diagonal y(inf) = g c / (1 + g c), g = 1 / (1 - a)
    assert np.all(s.T[:, 0, 1] == 0)
    g = 1 / (1 - 0.5)
    assert abs(s.T[-1, 0, 0] - g * 0.5 / (1 + 0.5 * g)) < 1e-9


# --------------------------------------------------------------------------------------------
# frequency responses, poles and zeros, impulse responses
# --------------------------------------------------------------------------------------------
def test_bode_hand_computed_values():
    Ts = 0.1
    G = tf_q([0, 0.5], [1, -0.9], Ts=Ts)   # 0.5 / (z - 0.9)
    w = np.array([np.pi / 2, np.pi]) / Ts  # z = i, z = -1
    b = ev.bode(G, w)
    np.testing.assert_allclose(b.magnitude, [0.5 / np.sqrt(1.81), 0.5 / 1.9], rtol=1e-12)
    np.testing.assert_allclose(b.phase[0], -np.degrees(np.arctan2(1, -0.9)), atol=1e-9)
    assert abs(abs(b.phase[1]) - 180) < 1e-9
    np.testing.assert_allclose(b.magnitude_db, 20 * np.log10(b.magnitude))
    # continuous time: 1 / (s + 1) at 1 rad/s
    bc = ev.bode(control.tf([1], [1, 1]), [1.0])
    np.testing.assert_allclose([bc.magnitude[0], bc.phase[0]], [1 / np.sqrt(2), -45.0], atol=1e-12)
    # phase unwrapping: third-order lag goes below -180 degrees continuously
    b3 = ev.bode(control.tf([1], [1, 3, 3, 1]), np.logspace(-1, 2, 100))
    assert b3.phase[-1] < -260 and np.all(np.abs(np.diff(b3.phase)) < 20)


def test_bode_default_grid_lists_and_frd():
    G1 = tf_q([0, 0.5], [1, -0.9], Ts=0.1)
    G2 = tf_q([0, 1.0], [1, -0.5], Ts=0.05)
    out = ev.bode([G1, G2])
    assert isinstance(out, list) and len(out) == 2
    w = out[0].omega
    assert w.size == 200 and abs(w[-1] - np.pi / 0.1) < 1e-9 and abs(w[0] - np.pi / 0.1 * 1e-3) < 1e-12
    np.testing.assert_allclose(np.diff(np.log(w)), np.log(w[1] / w[0]))
    frd = control.frd(np.array([1.0, 2.0, 0.5j]), np.array([0.1, 0.2, 0.3]))
    f = ev.frequency_response([frd, G1])
    np.testing.assert_array_equal(f[0].omega, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(f[0].H, [1.0, 2.0, 0.5j])
    assert f[1].omega.size == 200
    # MIMO shapes
    M = control.ss(np.diag([0.5, 0.2]), np.eye(2), np.eye(2), np.zeros((2, 2)), 1.0)
    assert ev.bode(M, [0.1, 0.2]).magnitude.shape == (2, 2, 2)
    with pytest.raises(DataError, match="at least one"):
        ev.bode([])
    with pytest.raises(DataError, match="models"):
        ev.bode(["G"])


def test_poles_zeros():
    G = control.tf([1.0, -0.5], [1.0, -0.2, -0.15], 1.0)
    pz = ev.poles_zeros(G)
    np.testing.assert_allclose(np.sort(pz.poles.real), [-0.3, 0.5], atol=1e-12)
    np.testing.assert_allclose(pz.zeros, [0.5], atol=1e-12)
    assert pz.is_stable and pz.Ts == 1.0
    # state space: zeros from the Rosenbrock pencil equal the numerator roots
    b, a = np.array([0.0, 1.0, -1.3, 0.4]), np.array([1.0, -0.5, 0.3, -0.1])
    pzs = ev.poles_zeros(control.ss(tf_q(b, a)))
    np.testing.assert_allclose(np.sort(pzs.zeros.real), np.sort(np.roots(b[1:]).real), atol=1e-9)
    np.testing.assert_allclose(np.sort_complex(pzs.poles), np.sort_complex(np.roots(a)), atol=1e-9)
    # MIMO diagonal: zeros of each channel
    M = control.ss(np.diag([0.5, 0.2]), np.eye(2), np.eye(2), np.eye(2), 1.0)  # 1 + 1/(z - a): zero at a - 1
    np.testing.assert_allclose(np.sort(ev.poles_zeros(M).zeros.real), [-0.8, -0.5], atol=1e-12)
    assert not ev.poles_zeros(tf_q([0, 1], [1, -1.2])).is_stable


def test_impulse_response():
    b, a = np.array([0.0, 0.4, 0.2]), np.array([1.0, -1.2, 0.5])
    ir = ev.impulse_response(tf_q(b, a, Ts=0.5), 30)
    np.testing.assert_allclose(ir.h, signal.lfilter(b, a, np.r_[1.0, np.zeros(29)]), atol=1e-12)
    np.testing.assert_allclose(ir.t, 0.5 * np.arange(30))
    M = control.ss(np.diag([0.5, 0.2]), np.eye(2), [[1.0, 1.0]], np.zeros((1, 2)), 1.0)
    h = ev.impulse_response(M, 5).h
    assert h.shape == (5, 1, 2)
    np.testing.assert_allclose(h[:, 0, 1], [0, 1, 0.2, 0.04, 0.008])
    irc = ev.impulse_response(control.tf([1], [1, 1]), 20, Ts=0.1)
    np.testing.assert_allclose(irc.h, np.exp(-0.1 * np.arange(20)), atol=1e-9)
    with pytest.raises(DataError, match="Ts"):
        ev.impulse_response(control.tf([1], [1, 1]), 20)


# --------------------------------------------------------------------------------------------
# prediction errors
# --------------------------------------------------------------------------------------------
def test_prediction_error_arx_exact_and_simulation():
    rng = np.random.default_rng(2)
    b, a = np.array([0.0, 0.4, 0.2]), np.array([1.0, -1.2, 0.5])
    N = 500
    u, e = rng.standard_normal(N), 0.1 * rng.standard_normal(N)
    y = signal.lfilter(b, a, u) + signal.lfilter([1.0], a, e)
    d = TimeData(u, y)
    pe = ev.prediction_error(tf_q(b, a), d, noise_model=tf_q([1.0], a))
    np.testing.assert_allclose(pe.e, e, atol=1e-12)   # e = A y - B u
    assert abs(pe.loss - np.mean(e**2)) < 1e-14 and pe.kind == "one-step prediction"
    sim = ev.prediction_error(tf_q(b, a), d)
    np.testing.assert_allclose(sim.e, signal.lfilter([1.0], a, e), atol=1e-12)
    assert sim.kind == "simulation" and 0 < sim.fit < 100


def test_prediction_error_unstable_arx_in_closed_loop():
    # A y = B u + e with the unstable maglev A, u from the controller: the predictor A y - B u is
    # FIR although the plant and the noise model 1/A are unstable
    N = 300
    rng = np.random.default_rng(4)
    e, r2 = 0.05 * rng.standard_normal(N), sm.square_wave(N, period=60)
    y, u = np.zeros(N), np.zeros(N)
    for t in range(N):
        y[t] = (BETA * y[t - 1] - y[t - 2] if t >= 2 else (BETA * y[t - 1] if t == 1 else 0.0)) \
            + GAMMA * ((u[t - 1] if t >= 1 else 0) + (u[t - 2] if t >= 2 else 0)) + e[t]
        u[t] = 0.11 * (u[t - 1] if t else 0) + 0.1344 * (r2[t] - y[t]) - 0.091 * ((r2[t - 1] - y[t - 1]) if t else 0)
    d = TimeData(u, y, r2=r2)
    pe = ev.prediction_error(tf_q(B_MAG, A_MAG), d, noise_model=tf_q([1.0], A_MAG))
    np.testing.assert_allclose(pe.e, e, atol=1e-9)
    with pytest.raises(DataError, match="unstable"):
        ev.prediction_error(tf_q(B_MAG, A_MAG), d)
    with pytest.raises(DataError, match="unstable"):
        ev.prediction_error(tf_q(B_MAG, A_MAG), d, noise_model=tf_q([1.0], [1.0, -0.5]))


# --------------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------------
def test_evaluate_argument_errors():
    G, C = maglev()
    d = _maglev_data(0, N=200)
    with pytest.raises(DataError, match="sampling time"):
        ev.four_transfers(G, tf_q(S_MAG, R_MAG, Ts=0.5))
    with pytest.raises(DataError, match="Ts"):
        ev.simulate_loop(G, C, d.replace(Ts=0.01))
    with pytest.raises(DataError, match="neither r1 nor r2"):
        ev.simulate_loop(G, C, TimeData(d.u, d.y))
    with pytest.raises(DataError, match="TimeData"):
        ev.correlation_test(G, C, (d.u, d.y))
    with pytest.raises(DataError, match="input"):
        ev.simulate_loop(G, C, TimeData(np.ones((200, 2)), d.y, r2=d.r2))
    with pytest.raises(DataError, match="maxlag"):
        ev.correlation_test(G, C, d, maxlag=150)
    with pytest.raises(DataError, match="confidence"):
        ev.correlation_test(G, C, d, confidence=1.0)
    with pytest.raises(DataError, match="reference"):
        ev.correlation_test(G, C, d, reference="r1")
    with pytest.raises(DataError, match="controller must be"):
        ev.closed_loop_poles(G, control.ss([], [], [], np.ones((2, 1)), 1.0))
    with pytest.raises(DataError, match="continuous-time model"):
        ev.closed_loop_poles(control.tf([1], [1, 1]), C)
    with pytest.raises(DataError, match="discrete"):
        ev.step_responses(control.tf([1], [1, 1]), control.tf([1], [1]), 10)
    with pytest.raises(DataError, match="closed loop is unstable"):
        ev.simulate_loop(G, tf_q([0.01], [1]), d)
    with pytest.raises(DataError, match="closed loop is unstable"):
        ev.step_responses(G, tf_q([0.01], [1]), 20)
    with pytest.raises(DataError, match="n must"):
        ev.step_responses(G, C, 0)
    with pytest.raises(DataError, match="omega"):
        ev.bode(G, [-1.0])
    with pytest.raises(DataError, match="model"):
        ev.poles_zeros(np.ones(3))
    with pytest.raises(DataError, match="biproper"):
        ev.prediction_error(G, d, noise_model=tf_q([0, 1.0], [1.0, -0.5]))
    # Estimate objects are accepted wherever a model is
    from engines.estimate import Estimate
    est = Estimate(model=G, method="test", data_name="d")
    np.testing.assert_allclose(ev.closed_loop_poles(est, C), ev.closed_loop_poles(G, C))
    assert ev.bode([est], [0.1])[0].name == "test (d)"


def test_the_one_cross_covariance_helper_matches_the_direct_sum():
    from engines.correlation import DIRECT_LAGS, xcov

    rng = np.random.default_rng(3)
    a, b = rng.standard_normal(300), rng.standard_normal(300) + 0.5
    for M in (5, DIRECT_LAGS // 2 + 3):        # the dot-product branch and the FFT branch
        R = xcov(a, b, M, remove_means=True)
        a0, b0 = a - a.mean(), b - b.mean()
        want = [sum(a0[t + tau] * b0[t] for t in range(300) if 0 <= t + tau < 300) / 300
                for tau in range(-M, M + 1)]
        np.testing.assert_allclose(R, want, atol=1e-13)
    with pytest.raises(DataError):
        xcov(a, b[:10], 3)


# -- RST controllers: the 2-DOF loop (issue 13) ---------------------------------------------------
def _rst_loop_by_recursion(B, A, R, S, T, n):
    """R u = T r - S y, A y = B u with a unit step r, sample by sample (independent of the engine)."""
    y, u = np.zeros(n), np.zeros(n)
    for k in range(n):
        def past(x, p, j0):
            return sum(p[j] * x[k - j] for j in range(j0, len(p)) if k - j >= 0)
        # y[k] depends on u up to k - nk (B[0] = 0 here), so solve y first, then u
        y[k] = (past(u, B, 1) - past(y, A, 1)) / A[0]
        u[k] = (sum(T[j] for j in range(len(T)) if k - j >= 0) - past(y, S, 0) - past(u, R, 1)) / R[0]
    return y, u


def test_rst_responses_are_the_two_degree_of_freedom_loop():
    from engines.robust import RST

    B, A = B_MAG, A_MAG
    K = RST(R_MAG, S_MAG, [0.05, 0.02])
    G = tf_q(B, A, 0.005)
    r = ev.rst_responses(G, K, n=120, omega=np.logspace(-1, 2.7, 30))
    y, u = _rst_loop_by_recursion(B, A, K.R, K.S, K.T, 120)
    np.testing.assert_allclose(r.ry, y, atol=1e-9)
    np.testing.assert_allclose(r.ru, u, atol=1e-9)
    # the feedback part S/R keeps its four transfers, and the same loop poles
    fb = ev.step_responses(G, K.to_lti(0.005), n=120)
    np.testing.assert_allclose(r.feedback.T, fb.T)
    lam = ev.closed_loop_poles(G, K.to_lti(0.005))
    assert np.allclose(np.sort_complex(r.poles), np.sort_complex(lam[np.abs(lam) > 1e-9]), atol=1e-7)
    # r -> y differs from the one-DOF T (r2 -> y) when T != S
    assert np.max(np.abs(r.ry - fb.T)) > 1e-3
    # magnitudes: |B T / (A R + B S)| at e^{jωTs}, checked with python-control
    ry_tf = tf_q(np.convolve(B, K.T), np.polyadd(np.convolve(A, K.R)[::-1], np.convolve(B, K.S)[::-1])[::-1], 0.005)
    np.testing.assert_allclose(r.magnitude_ry, np.abs(ry_tf(np.exp(1j * r.omega * 0.005))), rtol=1e-9)
    with pytest.raises(DataError, match="RST controller"):
        ev.rst_responses(G, K.to_lti(0.005))


# --------------------------------------------------------------------------------------------
# the package (issue 26): every view of its modules is re-exported, each from one module
# --------------------------------------------------------------------------------------------
def test_package_reexports_every_module_name_once():
    import importlib
    mods = ("loop", "loop_mimo", "responses", "results")
    owners: dict[str, list[str]] = {}
    for m in mods:
        mod = importlib.import_module(f"engines.evaluate.{m}")
        for name in mod.__all__:
            owners.setdefault(name, []).append(m)
            assert getattr(ev, name) is getattr(mod, name), name
    assert {n: o for n, o in owners.items() if len(o) > 1} == {}
    # the package adds only the re-exports of the core and of engines.estimate
    extra = set(ev.__all__) - set(owners)
    assert extra == {"default_omega", "residual_test", "compare", "prediction_errors", "bode_bands", "step_bands",
                     "pole_ellipses", "model_of", "ResidualTest", "Comparison", "BodeBands", "StepBands",
                     "PoleEllipses"}
    assert set(owners) <= set(ev.__all__) and len(ev.__all__) == len(set(ev.__all__))
    assert ev.MAX_RESPONSE_SAMPLES == 1_000_000   # tests and the fuzz cases read it from the package
