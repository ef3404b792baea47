"""Tests of engines.closid: the CLOSID closed-loop identification methods.

* exact recovery from noise-free closed-loop data (three plant/controller pairs, three excitations);
* consistency on noisy data with coloured noise (Monte-Carlo, fixed seeds) against the biased
  direct OE fit;
* the stability properties the papers state, and the algebraic identities of ALGORITHMS §6.7;
* clear DataErrors.
"""
import control
import numpy as np
import pytest

from engines.closid import siso as cl
from engines.closid.tailor_made_method import _tm_predict
from engines.data import DataError, TimeData
from engines.estimate import ARX, OE
from engines.lti import freqresp, is_stable, loop_ss, lsim, tf_q

W = np.linspace(0.02, 3.1, 60)  # rad/sample grid (Ts = 1)

# ---- the three loops of the issue ---------------------------------------------------------
PLANT = tf_q([0, 0.5, 0.3], [1, -1.2, 0.5])          # stable 2nd order
PI = tf_q([0.3, -0.2], [1, -1.0])                      # PI: 0.1 + 0.2/(1 - q^-1), unstable
BETA, GAMMA = 2.0203, 0.9217                           # ALGORITHMS §5.8-5.10
MAGLEV = tf_q([0, GAMMA, GAMMA], [1, -BETA, 1])        # unstable plant
MAGLEV_C = tf_q([0.1344, -0.091], [1, -0.11])          # C = S/R of [HVB] §6.1
UNSTABLE_C = tf_q([0.2, -0.05], [1, -1.3])             # pole at 1.3, stabilises PLANT

CASES = {"PI": (PLANT, PI), "maglev": (MAGLEV, MAGLEV_C), "unstable_C": (PLANT, UNSTABLE_C)}


def relerr(Gh, G, w=W):
    a, b = freqresp(Gh, w)[0, 0], freqresp(G, w)[0, 0]
    return float(np.max(np.abs(a - b) / np.abs(b)))


def loop_data(G, C, N=1500, seed=0, exc="r1", r=None, noise=None):
    """Closed-loop data from zero initial state; exc in {'r1', 'r2', 'both'}."""
    rng = np.random.default_rng(seed)
    r1 = rng.standard_normal(N) if r is None else r
    r2 = rng.standard_normal(N) if r is None else np.roll(r, 7)
    use1, use2 = exc in ("r1", "both"), exc in ("r2", "both")
    U = [r2 if use2 else 0 * r2, r1 if use1 else 0 * r1]
    if noise is not None:
        U.append(noise)
    yu = lsim(loop_ss(G, C, with_noise=noise is not None), np.column_stack(U))
    return TimeData(yu[:, 1], yu[:, 0], r1=r1 if use1 else None, r2=r2 if use2 else None)


def test_loops_are_closed_loop_stable():
    for G, C in CASES.values():
        assert cl.stabilizes(C, G)
    assert not is_stable(MAGLEV) and not is_stable(PI) and not is_stable(UNSTABLE_C)


# ---- normalised coprime factorisation (Appendix A) -------------------------------------------
@pytest.mark.parametrize("G", [tf_q([0, 0.5, 0.2], [1, -1.5, 0.7]), tf_q([0, 0, 1], [1, -2, 1]),
                               tf_q([0, 1], [1, -2.0]), MAGLEV, PI, tf_q([2.0], [1.0]),
                               tf_q([0, 1, 0], [1, 0, 0.25])])
def test_normalized_coprime(G):
    F = cl.normalized_coprime(G)
    w = np.linspace(0, np.pi, 301)
    N, D = freqresp(F.N, w)[0, 0], freqresp(F.D, w)[0, 0]
    np.testing.assert_allclose(np.abs(N) ** 2 + np.abs(D) ** 2, 1.0, atol=1e-12)
    assert is_stable(F.N) and is_stable(F.D)
    wg = w[1:]  # G may have a pole at z = 1
    Gw = freqresp(G, wg)[0, 0]
    np.testing.assert_allclose((N / D)[1:], Gw, rtol=1e-9, atol=1e-12 * np.abs(Gw).max())


def test_normalized_coprime_rejects_common_unit_circle_zero():
    # n and d share the zero z = 1: G = (z - 1)/((z - 1)(z - 0.5)) not reduced
    G = control.tf([1.0, -1.0, 0.0], [1.0, -1.5, 0.5], 1.0)
    with pytest.raises(DataError, match="unit circle"):
        cl.normalized_coprime(G)


def test_deadbeat_auxiliary_is_stabilised():
    for C in (PI, UNSTABLE_C, MAGLEV_C):
        Gx = cl.deadbeat_auxiliary(C)
        L = loop_ss(Gx, C)
        np.testing.assert_allclose(np.linalg.eigvals(L.A), 0, atol=1e-6)  # dead-beat loop


# ---- noise-free exact recovery --------------------------------------------------------------
def _orders(C, factors):
    """Exact object orders for our loops (plant 2nd order, nb = 2, nk = 1; C first order)."""
    stable = is_stable(C)
    if stable:  # G_x = 0: R_o = f_c B / Lambda_o (normalised) or B / Lambda_o
        dy = ARX(3, 3, 1) if factors == "normalized" else ARX(3, 2, 1)
        cp = ARX(3, 3, 1)  # (N_o, D_o) = (B d_c, A d_c) / Lambda_o
    else:  # dead-beat G_x: normalised factors add f_x to the denominators
        dy = ARX(4, 4, 1) if factors == "normalized" else ARX(3, 3, 1)
        cp = ARX(4, 2, 1) if factors == "normalized" else ARX(3, 2, 1)
    return dy, cp


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("exc", ["r1", "r2", "both"])
def test_noise_free_recovery(case, exc):
    G, C = CASES[case]
    d = loop_data(G, C, exc=exc)
    tol = 1e-6
    e = cl.indirect(d, C, ARX(3, 3, 1))
    assert relerr(e.model, G) < tol and e.details["order_after"] == 2
    assert e.details["plant_formula"] == "G = R / (1 - C R)"
    e = cl.tailor_made(d, C, nb=2, nf=2)
    assert relerr(e.model, G) < tol
    for factors in ("normalized", "polynomial"):
        dy, cp = _orders(C, factors)
        e = cl.dual_youla(d, C, dy, factors=factors)
        assert relerr(e.model, G) < tol, factors
        assert e.details["order_after"] == 2 and e.details["stabilized"]
        e = cl.coprime(d, C, cp, factors=factors)
        assert relerr(e.model, G) < tol, factors
        assert e.details["order_after"] == 2
    e = cl.two_stage(d, ARX(2, 2, 1), sensitivity=ARX(3, 4, 0), controller=C)
    assert relerr(e.model, G) < tol
    # noise-free: the simulated input x = S_hat r equals the (prefiltered) measured input
    uL = np.convolve(d.u.ravel(), e.details["prefilter"])[: d.N]
    np.testing.assert_allclose(e.details["x"], uL, atol=1e-8 * np.abs(uL).max())


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("exc", ["r1", "r2", "both"])
def test_spectral_periodic_exact(case, exc):
    G, C = CASES[case]
    P, K = 256, 3
    rng = np.random.default_rng(3)
    spec = np.zeros(P // 2 + 1, complex)
    spec[1:P // 2] = np.exp(2j * np.pi * rng.random(P // 2 - 1))
    r = np.tile(np.fft.irfft(spec, P), K) * 10
    d = loop_data(G, C, N=P * K, exc=exc, r=r)
    e = cl.spectral(d, controller=C if exc == "both" else None, period=P)
    om = e.details["omega"]
    Gt = freqresp(G, om)[0, 0]
    H = np.asarray(e.model.frdata).reshape(-1)
    assert np.max(np.abs(H - Gt) / np.abs(Gt)) < 1e-6


def test_spectral_blackman_tukey_close_on_noise_free_data():
    d = loop_data(PLANT, PI, N=20000, seed=5)
    e = cl.spectral(d, lag=60)
    om = e.details["omega"]
    H = np.asarray(e.model.frdata).reshape(-1)
    sel = om < 1.5  # the windowed estimate is smooth; the plant is smooth: a few % agreement
    assert np.median(np.abs(H - freqresp(PLANT, om)[0, 0])[sel] / np.abs(freqresp(PLANT, om)[0, 0])[sel]) < 0.05


def test_two_stage_default_fir_quick_start_is_accurate():
    d = loop_data(PLANT, MAGLEV_C, N=3000, seed=2)
    e = cl.two_stage(d, ARX(2, 2, 1))
    assert relerr(e.model, PLANT) < 1e-3  # FIR(40) truncation of S_o only


# ---- noisy data: consistency vs the biased direct method ---------------------------------------
def test_monte_carlo_consistency_vs_biased_direct_oe():
    """Coloured noise v = e/(1 - 0.9 q^-1); 12 runs (seeds 100..111). Closed-loop methods are
    unbiased (mean error within a few standard errors, and small), the direct OE fit u -> y is
    biased (its mean error is many standard errors and much larger)."""
    G, C = PLANT, MAGLEV_C
    N, R = 3000, 12
    w = np.array([0.05, 0.2, 0.5, 1.0, 2.0])
    Gt = freqresp(G, w)[0, 0]
    runs = {k: [] for k in ("direct", "indirect", "tailor_made", "dual_youla", "coprime", "two_stage")}
    for s in range(R):
        rng = np.random.default_rng(100 + s)
        v = np.convolve(rng.standard_normal(N + 200) * 0.6, 0.9 ** np.arange(200))[200:N + 200]
        d = loop_data(G, C, N=N, seed=1000 + s, noise=v)
        runs["direct"].append(OE(2, 2, 1).fit(d.u.ravel(), d.y.ravel()).model)
        runs["indirect"].append(cl.indirect(d, C, OE(3, 3, 1)).model)
        runs["tailor_made"].append(cl.tailor_made(d, C, 2, 2).model)
        e = cl.dual_youla(d, C, OE(2, 3, 1), factors="polynomial")
        assert e.details["stabilized"]
        runs["dual_youla"].append(e.model)
        runs["coprime"].append(cl.coprime(d, C, OE(3, 3, 1)).model)
        runs["two_stage"].append(cl.two_stage(d, OE(2, 2, 1)).model)
    stats = {}
    for k, models in runs.items():
        H = np.array([freqresp(m, w)[0, 0] for m in models])
        bias = np.abs(H.mean(0) - Gt) / np.abs(Gt)
        se = H.std(0, ddof=1) / np.sqrt(R) / np.abs(Gt)
        stats[k] = (bias.max(), (bias / np.maximum(se, 1e-12)).max())
    print({k: (round(float(a), 4), round(float(b), 2)) for k, (a, b) in stats.items()})
    for k in ("indirect", "tailor_made", "dual_youla", "coprime", "two_stage"):
        assert stats[k][0] < 0.06, (k, stats[k])
        assert stats[k][1] < 4.5, (k, stats[k])
    assert stats["direct"][0] > 0.1 and stats["direct"][1] > 10, stats["direct"]
    assert stats["direct"][0] > 4 * max(stats[k][0] for k in runs if k != "direct")


# ---- stability properties ------------------------------------------------------------------------
def _random_tf(rng, n, stable=True, radius=0.9):
    poles_ = []
    while len(poles_) < n:
        if n - len(poles_) >= 2 and rng.random() < 0.5:
            z = rng.uniform(0.1, radius) * np.exp(1j * rng.uniform(0.1, 3.0))
            poles_ += [z, np.conj(z)]
        else:
            poles_.append(rng.uniform(-radius, radius))
    a = np.real(np.poly(poles_))
    if not stable:
        a = np.real(np.poly(np.concatenate([poles_[:-1], [1.2 + rng.random()]])))
    b = np.concatenate([[0.0], rng.standard_normal(n)])
    return tf_q(b, a)


def test_indirect_with_stable_controller_stable_iff_object_stable():
    rng = np.random.default_rng(7)
    for _ in range(20):
        R = _random_tf(rng, 2)
        G, _, _ = cl.indirect_plant(R, MAGLEV_C)
        assert cl.stabilizes(MAGLEV_C, G)
        Ru = _random_tf(rng, 2, stable=False)
        G, _, _ = cl.indirect_plant(Ru, MAGLEV_C)
        assert not cl.stabilizes(MAGLEV_C, G)


def test_indirect_estimate_from_data_is_stabilised_by_stable_controller():
    d = loop_data(MAGLEV, MAGLEV_C, N=2000, seed=4, noise=0.3 * np.random.default_rng(9).standard_normal(2000))
    e = cl.indirect(d, MAGLEV_C, OE(3, 3, 1))
    assert e.details["object_stable"] and e.details["stabilized"]
    assert cl.stabilizes(MAGLEV_C, e.model)


@pytest.mark.parametrize("C", [PI, UNSTABLE_C, MAGLEV_C])
@pytest.mark.parametrize("factors", ["normalized", "polynomial"])
def test_dual_youla_every_stable_R_is_stabilised(C, factors):
    rng = np.random.default_rng(11)
    for _ in range(15):
        R = _random_tf(rng, int(rng.integers(1, 4)), radius=0.98)
        G, _, _ = cl.dual_youla_plant(R, C, factors=factors, tol=0.0)
        assert cl.stabilizes(C, G)


def test_two_stage_oe_cannot_return_unstable_plant():
    d = loop_data(MAGLEV, MAGLEV_C, N=2000, seed=8)
    e = cl.two_stage(d, OE(2, 2, 1), sensitivity=ARX(3, 4, 0))
    assert is_stable(e.model) and not is_stable(MAGLEV)
    assert relerr(e.model, MAGLEV) > 0.1   # the unstable plant is not found


def test_tailor_made_closed_loop_in_theta():
    d = loop_data(MAGLEV, MAGLEV_C, N=1500, seed=12, noise=0.5 * np.random.default_rng(1).standard_normal(1500))
    e = cl.tailor_made(d, MAGLEV_C, 2, 2)
    assert np.all(np.abs(np.roots(e.details["closed_loop_denominator"])) < 1)
    assert cl.stabilizes(MAGLEV_C, e.model)
    assert abs(e.parameters[0] + BETA) < 0.05 and e.std is not None


def test_maglev_initial_loop_published_poles():
    """ALGORITHMS §5.10-1: with (beta, gamma) = (2.0203, 0.9217) and the initial controller,
    A_c = 1 - 2.006424 q^-1 + 1.262235 q^-2 - 0.193875 q^-3, roots 0.8907 +- 0.2607i, 0.2251
    (published in [HVB] §6.1 rounded: 0.89 +- 0.26i, 0.23). The tailor-made fit on noise-free data
    returns exactly this closed-loop denominator."""
    d = loop_data(MAGLEV, MAGLEV_C, N=1000, seed=31)
    e = cl.tailor_made(d, MAGLEV_C, nb=2, nf=2)
    lam = e.details["closed_loop_denominator"]
    np.testing.assert_allclose(lam, [1, -2.006424, 1.262235, -0.193875], atol=1e-6)
    roots = np.sort_complex(np.roots(lam))
    np.testing.assert_allclose(roots, np.sort_complex([0.23, 0.89 - 0.26j, 0.89 + 0.26j]), atol=5e-3)
    np.testing.assert_allclose(e.parameters, [-BETA, 1.0, GAMMA, GAMMA], atol=1e-9)


# ---- algebraic identities of ALGORITHMS §6.7 ----------------------------------------------------
def _fr(sys):
    return freqresp(sys, W)[0, 0]


@pytest.mark.parametrize("seed", range(4))
def test_R0_formulas_and_reconstruction(seed):
    """R_0 = D_c^-1 S_0 (P_0 - P_x) D_x: Prop 6.1 factors give P_0 S_0, Prop 6.2 give T_0, Prop 7.3
    give Q_0 and S_0; the dual-Youla reconstruction (18) from the exact R_0 returns P_0."""
    rng = np.random.default_rng(seed)
    C = tf_q([0.3 + rng.random(), 0.1 * rng.standard_normal()], [1, -0.5 * rng.random()])
    P0 = tf_q([0, 0.2 * rng.standard_normal(), 0.1], [1, -0.6, 0.1 * rng.random()])
    if not cl.stabilizes(C, P0):
        pytest.skip("random pair not closed-loop stable")
    c, p0 = _fr(C), _fr(P0)
    S0 = 1 / (1 + c * p0)
    R0 = lambda Nc, Dc, Nx, Dx: S0 * (p0 - Nx / Dx) * Dx / Dc
    np.testing.assert_allclose(R0(c, 1, 0, 1), p0 * S0, rtol=1e-12)      # Prop 6.1
    np.testing.assert_allclose(R0(c, 1, 0, c), p0 * S0 * c, rtol=1e-12)  # Prop 6.2: T_0
    # C^-1-based form (20): R_0 = D_c^-1 (1 + P_0 C)^-1 (D_x - P_0 N_x); Prop 7.3: N_c = 1, D_c = C^-1
    R0inv = lambda Nc, Dc, Nx, Dx: S0 * (Dx - p0 * Nx) / Dc
    np.testing.assert_allclose(R0inv(1, 1 / c, 0, 1), S0 * c, rtol=1e-12)      # D_x = I: Q_0
    np.testing.assert_allclose(R0inv(1, 1 / c, 0, 1 / c), S0, rtol=1e-12)      # D_x = C^-1: S_0
    # reconstruction (18) from the exact R_0 with the default (normalised) factors
    Fc = cl.normalized_coprime(C)
    Gx = cl.deadbeat_auxiliary(C)
    Fx = cl.normalized_coprime(Gx)
    R0_lti = tf_q(*_qc(control.minreal(
        (Fx.D * control.feedback(control.tf(1, 1, 1.0), C * P0) * (P0 - Gx)) / Fc.D, verbose=False)))
    G, before, after = cl.dual_youla_plant(R0_lti, C, auxiliary=Gx, factors="normalized", tol=1e-7)
    assert relerr(G, P0) < 1e-7 and after == 2


def _qc(sys):
    from engines.lti import q_coeffs
    return q_coeffs(sys)


def test_prop_6_1_dual_youla_is_indirect():
    d = loop_data(PLANT, MAGLEV_C, N=800, seed=21, noise=0.2 * np.random.default_rng(2).standard_normal(800))
    a = cl.dual_youla(d, MAGLEV_C, ARX(3, 2, 1), auxiliary="zero", factors="unit")
    b = cl.indirect(d, MAGLEV_C, ARX(3, 2, 1))
    np.testing.assert_allclose(a.details["x"], b.details["x"], atol=1e-12)
    np.testing.assert_allclose(a.details["z"], b.details["z"], atol=1e-12)
    np.testing.assert_allclose(a.parameters, b.parameters, rtol=1e-9)
    assert relerr(a.model, b.model) < 1e-9


@pytest.mark.parametrize("factors", ["normalized", "polynomial"])
def test_lambda_form_filters_equal_original(factors):
    """x = (D_x + C N_x)^-1 (r1 + C r2) and z = (D_c + G_x N_c)^-1 (y - G_x u) ([DY] eq. 14-15),
    computed with python-control algebra for a stable C, equal the Lambda-form signals."""
    rng = np.random.default_rng(5)
    N = 400
    d = TimeData(rng.standard_normal(N), rng.standard_normal(N), r1=rng.standard_normal(N),
                 r2=rng.standard_normal(N))
    C = MAGLEV_C
    Gx = tf_q([0, 0.4, 0.1], [1, -0.5, 0.2])
    e = cl.dual_youla(d, C, ARX(2, 2, 1), auxiliary=Gx, factors=factors)
    Fc, Fx = e.details["controller_factors"], e.details["auxiliary_factors"]
    r = d.r1.ravel() + lsim(C, d.r2.ravel())[:, 0]
    x = lsim(control.minreal(1 / (Fx.D + C * Fx.N), verbose=False), r)[:, 0]
    z = lsim(control.minreal(1 / (Fc.D + Gx * Fc.N), verbose=False),
             d.y.ravel() - lsim(Gx, d.u.ravel())[:, 0])[:, 0]
    # (python-control's minreal cancels to ~1e-8, the reference signals carry that error)
    np.testing.assert_allclose(e.details["x"], x, atol=1e-7 * np.abs(x).max())
    np.testing.assert_allclose(e.details["z"], z, atol=1e-7 * np.abs(z).max())


def test_tailor_made_theta_set_rank_and_jacobian():
    # rank S = n when ns >= nc and N_c, D_c coprime ([TM] Prop. 4.4)
    for C in (PI, MAGLEV_C, UNSTABLE_C, tf_q([0.5, -0.2, 0.1], [1, -0.3, 0.4])):
        nC = len(np.trim_zeros(C.den[0][0], "f")) - 1
        for ns in range(nC, nC + 3):
            S, rho = cl.theta_set_matrix(C, nb=ns, nf=ns)
            assert S.shape[0] == ns + nC and np.linalg.matrix_rank(S) == S.shape[0]
            # affine form: D_c A + N_c B = 1 + [q^-1..q^-n](S theta + rho)
            th = np.random.default_rng(ns).standard_normal(2 * ns)
            nc_, dc_ = _qc(C)
            A = np.concatenate([[1], th[:ns]])
            B = np.concatenate([[0], th[ns:]])
            lam = np.convolve(dc_, A)
            lam[: len(np.convolve(nc_, B))] += np.convolve(nc_, B)
            lam = np.pad(lam, (0, S.shape[0] + 1 - lam.size))[: S.shape[0] + 1]
            np.testing.assert_allclose(lam[1:], S @ th + rho, atol=1e-12)
    # low-order model, high-order controller: rank condition not met ([TM] Ex. 4.2 has ns = 0)
    C7 = tf_q([0, 0.3, 0.2, 0.1], [1, -0.5, 0.3, -0.1])
    S, _ = cl.theta_set_matrix(C7, nb=1, nf=0)
    assert np.linalg.matrix_rank(S) < S.shape[0]
    # Jacobian M^T psi_F ([TM] eq. 10-11) vs central finite differences
    rng = np.random.default_rng(0)
    w = rng.standard_normal(300)
    nc_, dc_ = _qc(MAGLEV_C)
    th = np.array([-1.9, 0.95, 0.8, 0.9])
    yhat, J = _tm_predict(th, w, dc_, nc_, 2, 2, 1)
    h = 1e-6
    for k in range(4):
        dth = np.zeros(4)
        dth[k] = h
        fd = (_tm_predict(th + dth, w, dc_, nc_, 2, 2, 1)[0] - _tm_predict(th - dth, w, dc_, nc_, 2, 2, 1)[0]) / (2 * h)
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def test_cancel_common_factors():
    # (1 - 0.5 q^-1) common factor; and the near-cancellation of a pole at 1e-7 with a zero at 0
    b = np.convolve([0, 1, 0.3], [1, -0.5])
    a = np.convolve([1, -0.9, 0.2], [1, -0.5])
    bb, aa, n0, n1 = cl.cancel_common_factors(b, a)
    assert (n0, n1) == (3, 2)
    np.testing.assert_allclose(aa[:3], [1, -0.9, 0.2], atol=1e-10)
    np.testing.assert_allclose(bb[:3], [0, 1, 0.3], atol=1e-10)
    bb, aa, n0, n1 = cl.cancel_common_factors([0, 1, 0.3, 0], [1, -0.9, 0.2, 1e-9])
    assert n1 == 2
    # no common factor: nothing cancelled
    assert cl.cancel_common_factors([0, 1, 0.3], [1, -0.9, 0.2])[3] == 2


# ---- tailor-made multi-start: disconnected stability set --------------------------------------------
def test_tailor_made_disconnected_theta_multistart():
    """A static plant G = theta with a controller whose stability set in theta is a union of
    intervals (the situation of [TM] Ex. 4.2). Started in the wrong interval the search ends at a
    local minimum on the stability boundary ([TM] Sim. 1); the starts along the gain ray reach the
    right interval, and the best one wins."""
    C = tf_q(np.convolve([0.2, 0.1], [1, -1.6, 0.95]), np.convolve([1, -0.2], [1, -1.9, 0.99]))
    nc_, dc_ = _qc(C)
    thetas = np.linspace(0.01, 30, 3000)
    ok = np.array([np.abs(np.roots(dc_ + t * nc_)).max() < 1 for t in thetas])
    idx = np.flatnonzero(ok)
    groups = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    assert len(groups) == 2 and thetas[groups[0][-1]] < 0.35 < 5 < thetas[groups[1][0]]
    theta0 = 17.59
    rng = np.random.default_rng(0)
    v = np.convolve(rng.standard_normal(2200), 0.95 ** np.arange(200))[200:2200]
    d = loop_data(tf_q([theta0], [1.0]), C, N=2000, seed=3, noise=v)
    e = cl.tailor_made(d, C, nb=1, nf=0, nk=0, init=[np.array([0.1])])
    starts = {s["label"]: s for s in e.details["starts"]}
    low = starts["init 0"]
    assert 0.2 < low["theta"][0] < thetas[groups[0][-1]] + 0.01 and low["loss"] > 50 * e.loss  # stuck at the boundary
    assert abs(e.parameters[0] - theta0) < 0.03 * theta0
    assert not e.details["theta_set_connected"]


# ---- errors --------------------------------------------------------------------------------------------
def test_data_errors():
    d = loop_data(PLANT, PI, N=300)
    nor = TimeData(d.u, d.y)
    for f in (lambda: cl.indirect(nor, PI, ARX(3, 3, 1)), lambda: cl.two_stage(nor, ARX(2, 2)),
              lambda: cl.tailor_made(nor, PI, 2, 2), lambda: cl.coprime(nor, PI, ARX(3, 3, 1)),
              lambda: cl.dual_youla(nor, PI, ARX(3, 3, 1)), lambda: cl.spectral(nor)):
        with pytest.raises(DataError, match="reference"):
            f()
    C2 = tf_q([0.3, -0.2], [1, -1.0], Ts=0.5)
    for f in (lambda: cl.indirect(d, C2, ARX(3, 3, 1)), lambda: cl.tailor_made(d, C2, 2, 2),
              lambda: cl.dual_youla(d, C2, ARX(3, 3, 1)), lambda: cl.coprime(d, C2, ARX(3, 3, 1))):
        with pytest.raises(DataError, match="sampling time"):
            f()
    with pytest.raises(DataError, match="continuous"):
        cl.indirect(d, control.tf([1], [1, 1]), ARX(3, 3, 1))
    with pytest.raises(DataError, match="not stabilised"):  # G_x = 1/(1 - 1.5 q^-1) with the PI
        cl.dual_youla(d, PI, ARX(3, 3, 1), auxiliary=tf_q([0, -5.0], [1, -1.5]))
    with pytest.raises(DataError, match="stable controller"):
        cl.coprime(d, PI, ARX(3, 3, 1), auxiliary="zero")
    with pytest.raises(DataError):
        cl.indirect(d, PI, ARX(100, 100, 1))  # orders too high for N = 300
    with pytest.raises(DataError, match="samples"):
        cl.tailor_made(d, PI, 150, 150)
    with pytest.raises(DataError, match="structure"):
        cl.indirect(d, PI, "OE")
    with pytest.raises(DataError, match="TimeData"):
        cl.indirect(np.zeros(10), PI, ARX(1, 1))
    with pytest.raises(DataError, match="improper"):
        cl.indirect(d, control.tf([1, 0, 0], [1, 0.5], 1.0), ARX(3, 3, 1))
    with pytest.raises(DataError, match="controller"):
        cl.two_stage(loop_data(PLANT, PI, N=300, exc="both"), ARX(2, 2))
    # multivariable data are accepted (issue 15); a SISO controller for 2 inputs is refused
    with pytest.raises(DataError, match="controller must have 2 outputs"):
        cl.indirect(TimeData(np.zeros((50, 2)), np.zeros(50), r1=np.ones((50, 2))), PI, ARX(1, 1))
    with pytest.raises(DataError, match="factors"):
        cl.dual_youla(d, PI, ARX(3, 3, 1), factors="bogus")
    with pytest.raises(DataError, match="identically zero"):
        cl.tailor_made(TimeData(d.u, d.y, r1=np.zeros(d.N)), PI, 2, 2)
    with pytest.raises(DataError, match="Theta"):  # unstable C and no ARX start (u = 0)
        cl.tailor_made(TimeData(0 * d.u, d.y, r1=d.r1), PI, 2, 2)
    with pytest.raises(DataError, match="progress"):
        cl.indirect(d, PI, ARX(3, 3, 1), progress=3)


def test_progress_and_provenance():
    d = TimeData(*(lambda x: (x.u, x.y))(loop_data(PLANT, PI)), r1=loop_data(PLANT, PI).r1, name="run7")
    seen = []
    e = cl.tailor_made(d, PI, 2, 2, progress=lambda f, m: seen.append((f, m)))
    assert seen and all(0 <= f <= 1 for f, _ in seen) and seen[-1][0] == 1.0
    assert e.data_name == "run7" and e.method == "closid.tailor_made"
    for est in (cl.indirect(d, PI, ARX(3, 3, 1)), cl.dual_youla(d, PI, ARX(4, 4, 1)),
                cl.coprime(d, PI, ARX(4, 2, 1))):
        assert {"x", "z", "object", "plant_formula", "order_before", "order_after"} <= set(est.details)
        assert est.data_name == "run7" and est.method.startswith("closid.")


def test_with_engines_simulate_closed_loop():
    """Data from the shared loop simulator (engines.simulate.closed_loop): same conventions."""
    simulate = pytest.importorskip("engines.simulate")
    rng = np.random.default_rng(41)
    d = simulate.closed_loop(PLANT, PI, r1=rng.standard_normal(1200), r2=rng.standard_normal(1200))
    for e in (cl.indirect(d, PI, ARX(3, 3, 1)), cl.dual_youla(d, PI, ARX(4, 4, 1)),
              cl.coprime(d, PI, ARX(4, 2, 1)), cl.tailor_made(d, PI, 2, 2)):
        assert relerr(e.model, PLANT) < 1e-6, e.method
    # coloured noise through the simulator's noise model: dual-Youla stays close and stabilised
    H = tf_q([1.0], [1, -0.8])
    d = simulate.closed_loop(MAGLEV, MAGLEV_C, r1=rng.standard_normal(4000), noise=0.1,
                             noise_model=H, seed=5)
    e = cl.dual_youla(d, MAGLEV_C, OE(3, 3, 1))
    assert e.details["stabilized"] and relerr(e.model, MAGLEV, np.linspace(0.05, 2, 20)) < 0.1


def test_noise_models_indirect_and_dual_youla():
    """With an ARX object the closed-loop noise filter maps back to the plant noise model
    (indirect: H = K (1 + C G); dual-Youla [AV] eq. 34: H = K D_c (1 + C G)). The noise
    v = e / (A_0 d_c) makes the object exactly ARX: S_0 v = e / Lambda_0."""
    A0 = np.array([1, -1.2, 0.5])
    dc = np.array([1, -0.11])                              # denominator of MAGLEV_C
    Htrue = tf_q([1.0], np.convolve(A0, dc))
    rng = np.random.default_rng(17)
    N = 4000
    v = lsim(Htrue, rng.standard_normal(N) * 0.1)[:, 0]
    d = loop_data(PLANT, MAGLEV_C, N=N, seed=17, noise=v)
    for est in (cl.indirect(d, MAGLEV_C, ARX(3, 3, 1)),
                cl.dual_youla(d, MAGLEV_C, ARX(3, 3, 1), auxiliary="zero", factors="unit")):
        assert relerr(est.model, PLANT) < 0.02
        assert relerr(est.details["noise_model"], Htrue) < 0.06
    assert cl.indirect(d, MAGLEV_C, OE(3, 3, 1)).details["noise_model"] is None


def test_monte_carlo_unstable_controller_with_r2():
    """PI controller (integrator) excited through r2 and r1, coloured noise, 8 runs (seeds
    200..207): the methods that never run r2 through 1/d_c (prefilter d_u for indirect and
    two-stage, Lambda-form filters for dual-Youla and coprime, w = d_c r for tailor-made) stay
    unbiased, and every dual-Youla model is stabilised by the PI controller."""
    G, C = PLANT, PI
    N, R = 2500, 8
    w = np.array([0.1, 0.3, 1.0, 2.0])
    Gt = freqresp(G, w)[0, 0]
    runs = {k: [] for k in ("indirect", "tailor_made", "dual_youla", "coprime", "two_stage")}
    for s in range(R):
        rng = np.random.default_rng(200 + s)
        v = np.convolve(rng.standard_normal(N + 200) * 0.3, 0.8 ** np.arange(200))[200:N + 200]
        d = loop_data(G, C, N=N, seed=2000 + s, exc="both", noise=v)
        runs["indirect"].append(cl.indirect(d, C, OE(3, 3, 1)).model)
        runs["tailor_made"].append(cl.tailor_made(d, C, 2, 2).model)
        e = cl.dual_youla(d, C, OE(3, 3, 1), factors="polynomial")
        assert e.details["stabilized"]
        runs["dual_youla"].append(e.model)
        runs["coprime"].append(cl.coprime(d, C, OE(2, 3, 1), factors="polynomial").model)
        runs["two_stage"].append(cl.two_stage(d, OE(2, 2, 1), controller=C).model)
    for k, models in runs.items():
        H = np.array([freqresp(m, w)[0, 0] for m in models])
        bias = np.abs(H.mean(0) - Gt) / np.abs(Gt)
        se = H.std(0, ddof=1) / np.sqrt(R) / np.abs(Gt)
        assert bias.max() < 0.05 and (bias / se).max() < 4.5, (k, bias, se)


# -- the subspace structure (N4SID) as CLOSID's step 2, SISO ------------------------------------------------
def _loop_data(G, C, N=4000, seed=0):
    from engines import simulate
    r1 = np.random.default_rng(seed).standard_normal(N)
    d = simulate.closed_loop(G, C, r1=r1, Ts=1.0)
    return d[0] if isinstance(d, tuple) else d


def _rel_err(model, G):
    w = np.linspace(0.05, 3.0, 25)
    return np.max(np.abs(freqresp(model, w) - freqresp(G, w)) / np.abs(freqresp(G, w)))


def test_n4sid_structure_in_every_factor_and_indirect_method():
    from engines.estimate import FIR, N4SID

    from tests.helpers import maglev

    G, C = maglev()                                   # unstable plant (poles on the unit circle)
    d = _loop_data(G, C)
    assert _rel_err(cl.indirect(d, C, N4SID("auto")).model, G) < 1e-8
    assert _rel_err(cl.dual_youla(d, C, N4SID("auto")).model, G) < 1e-8
    Gs, Cs = tf_q([0.0, 0.1, 0.05], [1.0, -1.3, 0.45]), tf_q([0.8, -0.6], [1.0, -1.0])
    d2 = _loop_data(Gs, Cs, seed=1)
    cop = cl.coprime(d2, Cs, N4SID("auto"))          # the 1-in-2-out object as a state-space model
    assert _rel_err(cop.model, Gs) < 1e-8 and cop.details["order_after"] == 2
    ts = cl.two_stage(d2, N4SID(2), sensitivity=FIR(60, 0))
    assert _rel_err(ts.model, Gs) < 1e-5            # the FIR(60) sensitivity is truncated at 1e-6
    with pytest.raises(DataError, match="nx"):
        cl.dual_youla(d, C, N4SID(9))                # more states than the data show: said so
