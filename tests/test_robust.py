"""Tests of engines.robust (the Holmberg-Valentinotti-Bonvin procedure) and the maglev scenario.

Published numbers: ALGORITHMS §5.9-5.10 (items 1, 2, 4, 5, 6, 8, 10). End to end: the simulated
maglev experiment of engines.scenarios with fixed seeds.
"""
import numpy as np
import pytest

from engines import lti
from engines.data import DataError, TimeData
from engines.robust import (
    RST, DRegion, PlantStructure, closed_loop_poly, compare_poles, data_filter, design, diophantine,
    ellipsoid, filtered_ls, internal_model, place, robust_margin, sample_check, unmodeled_response,
    validate, Ellipsoid,
)
from engines.scenarios import MAGLEV_THETA, MAGLEV_THETA2, maglev_controller, maglev_experiment

TH1 = np.array(MAGLEV_THETA)
TH2 = np.array(MAGLEV_THETA2)
SLOW_POLES = [0.9465, 0.5884, 0.4220, 0.1528]
FAST_POLES = [0.7603 + 0.0954j, 0.7603 - 0.0954j, 0.5416, 0.1201 + 0.1312j, 0.1201 - 0.1312j]
EQ18 = [0.8284 + 0.0956j, 0.8284 - 0.0956j, 0.3691 + 0.5607j, 0.3691 - 0.5607j, -0.1674]


def roots(p):
    return np.roots(np.trim_zeros(np.asarray(p, float), "b"))


def match(a, b):
    """max distance between two root sets after sorting each root of b to its nearest in a."""
    a = list(np.asarray(a, complex))
    d = 0.0
    for z in np.asarray(b, complex):
        j = int(np.argmin([abs(z - x) for x in a]))
        d = max(d, abs(z - a.pop(j)))
    return d


# ------------------------------------------------------------------------------------------
# published numbers (ALGORITHMS §5.10)
# ------------------------------------------------------------------------------------------
def test_initial_loop_poles_5_10_1():
    Ac = closed_loop_poly(TH1, maglev_controller())
    np.testing.assert_allclose(Ac, [1.0, -2.006424, 1.262235, -0.193875], atol=1e-6)
    # published (ARMAX case, §6.1), rounded to two decimals
    assert match(roots(Ac), [0.89 + 0.26j, 0.89 - 0.26j, 0.23]) < 5e-3


def test_open_loop_poles_5_10_2():
    for th, ref in ((TH1, [1.15299, 0.86731]), (TH2, [1.19157, 0.83923])):
        A, B = PlantStructure.maglev().polys(th)
        r = np.sort(roots(A).real)[::-1]
        np.testing.assert_allclose(r, ref, atol=1e-5)
        assert abs(r[0] * r[1] - 1) < 1e-12          # reciprocal pair
        np.testing.assert_allclose(B, [0, th[1], th[1]])


def test_slow_controller_5_10_4():
    K = place(TH1, SLOW_POLES, Rfix=[1, -1])
    np.testing.assert_allclose(K.R, [1, -0.630347, -0.369653], atol=2e-6)
    np.testing.assert_allclose(K.S, [0.586901, -1.021069, 0.440018], atol=2e-6)
    np.testing.assert_allclose(K.T, [0.0058496], atol=1e-7)
    np.testing.assert_allclose(np.sort(roots(K.S).real), [0.7864, 0.9533], atol=1e-4)
    assert abs(np.polyval(K.R[::-1], 1.0)) < 1e-12   # integrator R(1) = 0
    assert match(roots(closed_loop_poly(TH1, K)), SLOW_POLES) < 1e-9
    assert K.T[0] == pytest.approx(K.S.sum(), rel=1e-12)   # unit gain t0 = S(1) with integral action


def test_fast_controller_5_10_5():
    K = place(TH1, FAST_POLES, Rfix=[1, -0.96], Sfix=[1, 1])
    np.testing.assert_allclose(K.R, [1, -0.531846, -0.209595, -0.193375], atol=2e-6)
    np.testing.assert_allclose(K.S, [0.270962, -0.191979, -0.264054, 0.198887], atol=2e-6)
    np.testing.assert_allclose(K.T, [0.0130990], atol=1e-7)
    assert match(roots(K.R), [0.96, -0.2141 + 0.3945j, -0.2141 - 0.3945j]) < 1e-4
    assert match(roots(K.S), [-1, 0.8543 + 0.0652j, 0.8543 - 0.0652j]) < 1e-4
    assert match(roots(closed_loop_poly(TH1, K)), FAST_POLES) < 1e-9


def test_key_crosscheck_eq18_5_10_6():
    K = place(TH1, FAST_POLES, Rfix=[1, -0.96], Sfix=[1, 1])
    p = roots(closed_loop_poly(TH2, K))
    assert p.size == 5
    assert match(p, EQ18) < 2e-3
    # the slow controller does not give (18) (ALGORITHMS §7, 36)
    Ks = place(TH1, SLOW_POLES, Rfix=[1, -1])
    assert roots(closed_loop_poly(TH2, Ks)).size == 4


def test_dregion_values_and_membership_5_10_8():
    D1, D2 = DRegion(0.05, 0.7), DRegion(0.2, 0.7)
    assert D1.kappa(0.0) == pytest.approx(0.951229, abs=1e-6)
    assert D2.kappa(0.0) == pytest.approx(0.818731, abs=1e-6)
    assert D1.omega_break == pytest.approx(0.035707, abs=1e-6)
    assert D2.omega_break == pytest.approx(0.142829, abs=1e-6)
    assert D1.kappa(np.pi) == pytest.approx(0.045988, abs=1e-6)
    # continuity at the break, value exp(-zeta omega_min)
    for D in (D1, D2):
        wb = D.omega_break
        assert D.kappa(wb * (1 - 1e-12)) == pytest.approx(np.exp(-D.zeta_min * D.omega_min), rel=1e-9)
        assert D.kappa(wb * (1 + 1e-12)) == pytest.approx(np.exp(-D.zeta_min * D.omega_min), rel=1e-9)
    assert np.all(D1.contains(SLOW_POLES))
    assert np.all(D2.contains(FAST_POLES))
    assert not D1.contains(0.9512 + 0.0005)          # re-estimated slow pole sits on the boundary
    assert np.all(D2.contains([0.8270 + 0.1043j, 0.8270 - 0.1043j]))          # (17)
    assert np.all(D2.contains([0.7821 + 0.0547j, 0.7821 - 0.0547j]))          # (20)
    inside18 = D2.contains(EQ18)
    assert inside18.tolist() == [True, True, False, False, False]             # (18)
    assert D2.contains([0.8368, 0.7020]).tolist() == [False, True]            # (19)
    # the definition: z = e^s in D iff w0 > omega_min and zeta > zeta_min
    rng = np.random.default_rng(3)
    s = -rng.uniform(0, 1, 4000) + 1j * rng.uniform(0, np.pi, 4000)
    w0, zeta = np.abs(s), -s.real / np.abs(s)
    expect = (w0 > 0.2) & (zeta > 0.7)
    assert np.array_equal(D2.contains(np.exp(s)), expect)
    b = D2.boundary(500)
    assert np.allclose(D2.depth(b), 0, atol=1e-12)


def test_q_invariance_5_10_10():
    rng = np.random.default_rng(7)
    K = place(TH1, FAST_POLES, Rfix=[1, -0.96], Sfix=[1, 1])
    A, B = PlantStructure.maglev().polys(TH2)
    Sfix = np.array([1.0, 1.0])
    R1, S1 = K.R, np.polydiv(K.S[::-1], Sfix[::-1])[0][::-1]      # Rfix = 1
    base = roots(closed_loop_poly(TH2, K))
    for _ in range(5):
        Q = rng.standard_normal(rng.integers(1, 4))
        R = np.polysub(R1[::-1], np.convolve(Q, np.convolve(B, Sfix))[::-1])[::-1]
        S = np.convolve(np.polyadd(S1[::-1], np.convolve(Q, A)[::-1])[::-1], Sfix)
        p = roots(closed_loop_poly(TH2, RST(R, S, K.T)))
        p = p[np.abs(p) > 1e-7]
        assert match(p, base) < 1e-7


# ------------------------------------------------------------------------------------------
# RST controller, Diophantine, conversions
# ------------------------------------------------------------------------------------------
def test_rst_conversions_and_dict():
    K = place(TH1, FAST_POLES, Rfix=[1, -0.96], Sfix=[1, 1])
    C = K.to_lti(0.005)
    assert lti.dt_of(C) == 0.005
    K2 = RST.from_lti(C, T=K.T)
    np.testing.assert_allclose(K2.R, K.R, atol=1e-12)
    np.testing.assert_allclose(K2.S, K.S, atol=1e-12)
    assert RST.from_dict(K.to_dict()) == K
    # default T = S(1)
    assert RST.from_lti(C).T[0] == pytest.approx(K.S.sum())
    # r1 = (T/R) r in the Delft loop gives the RST response: compare with loop_ss + lsim
    data, info = maglev_experiment(seed=4, noise_std=0.0)
    Kc = info["controller"]
    loop = lti.loop_ss(info["plant"], Kc.to_lti(data.Ts))
    r1 = lti.lsim(Kc.reference_filter(data.Ts), info["r"])[:, 0]
    Y = lti.lsim(loop, np.column_stack([np.zeros(data.N), r1]))
    np.testing.assert_allclose(Y[:, 0], data.y, atol=1e-9 * np.abs(data.y).max())
    np.testing.assert_allclose(Y[:, 1], data.u, atol=1e-9 * np.abs(data.u).max())
    np.testing.assert_allclose(data.r1, r1, atol=1e-12)
    # normalisation: R[0] != 1 scales all three polynomials
    K3 = RST([2, -0.22], [0.2688, -0.182], 0.0998)
    np.testing.assert_allclose(K3.eta, [-0.11, 0.1344, -0.091, 0.0499])


def test_diophantine_exact_random():
    rng = np.random.default_rng(11)
    for _ in range(20):
        na, nb = rng.integers(1, 4), rng.integers(1, 4)
        A = np.concatenate([[1.0], rng.standard_normal(na)])
        B = np.concatenate([[0.0], rng.standard_normal(nb)])
        Rfix = [1.0, -1.0] if rng.random() < 0.5 else [1.0]
        Sfix = [1.0, 1.0] if rng.random() < 0.5 else [1.0]
        L = (na + len(Rfix) - 1) + (nb + len(Sfix) - 1) - 1
        Ac = np.poly(rng.uniform(-0.9, 0.9, L))
        R, S = diophantine(A, B, Ac, Rfix, Sfix)
        got = np.polyadd(np.convolve(A, R)[::-1], np.convolve(B, S)[::-1])[::-1]
        np.testing.assert_allclose(np.pad(got, (0, max(0, L + 1 - got.size)))[:L + 1], Ac, atol=1e-8)
        assert R[0] == pytest.approx(1.0)
        assert np.allclose(np.polydiv(R[::-1], np.asarray(Rfix)[::-1])[1], 0, atol=1e-9)
    with pytest.raises(DataError, match="common factor"):
        diophantine([1, -0.5], [0, 1, -0.5], [1, -0.2], Rfix=[1], Sfix=[1])
    with pytest.raises(DataError, match="at most"):
        diophantine([1, -0.5], [0, 1], [1, -0.2, 0.01, 0.001])


# ------------------------------------------------------------------------------------------
# steps 2-3 exact recovery on noise-free data
# ------------------------------------------------------------------------------------------
def test_exact_recovery_noise_free():
    data, info = maglev_experiment(seed=0, noise_std=0.0, unmodelled_pole=0.0)
    K = info["controller"]
    F3 = data_filter(data, K, "arx", order=3)         # the true r -> y denominator has degree 3
    np.testing.assert_allclose(F3.Ac, closed_loop_poly(TH1, K), atol=1e-8)
    for F in (F3, data_filter(data, K, "arx", 2), np.array([1.0, -1.7, 0.75])):
        ls = filtered_ls(data, K, F, "maglev")
        np.testing.assert_allclose(ls.theta, TH1, rtol=1e-9)
        assert ls.V < 1e-20
    g = filtered_ls(data, K, F, (2, 2, 1))
    np.testing.assert_allclose(g.theta, [-TH1[0], 1.0, TH1[1], TH1[1]], rtol=1e-8, atol=1e-9)
    # the reference is rebuilt from r1 exactly
    F2 = data_filter(data, K, "arx", 3, reference=info["r"])
    np.testing.assert_allclose(F2.Ac, F3.Ac, atol=1e-10)


def test_ellipsoid_formula_and_geometry():
    data, info = maglev_experiment(seed=2)
    K = info["controller"]
    ls = filtered_ls(data, K, data_filter(data, K))
    e99, e90 = ellipsoid(ls, 0.99), ellipsoid(ls, 0.90)
    assert e99.chi2 == pytest.approx(9.2103, abs=1e-4) and e90.chi2 == pytest.approx(4.6052, abs=1e-4)
    res = ls.z - ls.phi @ ls.theta
    P = 9.21034 * ls.N / (ls.N - 2) * np.mean(res ** 2) * np.linalg.inv(ls.phi.T @ ls.phi)
    np.testing.assert_allclose(e99.P, P, rtol=1e-5)
    np.testing.assert_allclose(e99.P / e90.P, e99.chi2 / e90.chi2, rtol=1e-12)
    b = e99.boundary(64)
    d = b - e99.center
    np.testing.assert_allclose(np.einsum("ki,ij,kj->k", d, np.linalg.inv(e99.P), d), 1.0, rtol=1e-10)
    s = e99.sample(500, seed=1)
    assert np.all(e99.contains(s))


# ------------------------------------------------------------------------------------------
# robust margin: exactness against brute force
# ------------------------------------------------------------------------------------------
def test_robust_margin_is_exact():
    K = place(TH1, SLOW_POLES, Rfix=[1, -1])
    P0 = np.array([[1.0e-4, 3.0e-4], [3.0e-4, 4.0e-3]])
    D = DRegion(0.05, 0.7)
    mu = robust_margin(K, TH1, P0, D)
    assert 0.2 < mu < 20
    # the margin is the ellipsoid scale at which the first plant reaches the boundary of D
    inside = sample_check(K, Ellipsoid(TH1, P0 * (mu * 0.995) ** 2), D, n=20000, surface_fraction=1.0)
    outside = sample_check(K, Ellipsoid(TH1, P0 * (mu * 1.01) ** 2), D, n=20000, surface_fraction=1.0)
    assert inside.n_outside == 0
    assert outside.n_outside > 0
    # grid-independent (the refinement finds the same minimum)
    assert robust_margin(K, TH1, P0, D, n=200) == pytest.approx(robust_margin(K, TH1, P0, D, n=20000), rel=1e-6)
    # nominal poles outside D -> 0
    assert robust_margin(K, TH1, P0, DRegion(0.2, 0.7)) == 0.0


# ------------------------------------------------------------------------------------------
# end to end on the simulated maglev experiment
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def e2e():
    out = []
    D = DRegion(0.05, 0.7)
    for seed in (0, 1, 2):
        data, info = maglev_experiment(seed=seed)
        K = info["controller"]
        F = data_filter(data, K, "armax", 2)
        ls = filtered_ls(data, K, F, "maglev")
        v = validate(ls, F)
        ell = ellipsoid(ls, 0.99)
        des = design(ls.theta, ell, D, Rfix=[1, -1])
        out.append(dict(seed=seed, data=data, info=info, F=F, ls=ls, v=v, ell=ell, des=des, D=D))
    return out


def test_steps_2_to_4(e2e):
    for c in e2e:
        th = c["ls"].theta
        assert abs(th[0] / TH1[0] - 1) < 0.01
        assert abs(th[1] / TH1[1] - 1) < 0.06
        assert c["v"].close and c["v"].delta < 0.02
        assert c["ell"].contains(TH1)                 # the truth is inside the 99 % ellipse
        # dominant roots of the model close to the true closed-loop dominant roots
        true_dom = roots(closed_loop_poly(TH1, c["info"]["controller"]))[:2]
        assert match(c["ls"].poles, true_dom) < 0.02


def test_step_7_design_is_robust(e2e):
    for c in e2e:
        des, ell, D = c["des"], c["ell"], c["D"]
        assert des.feasible and des.margin > 1.0, des.message
        assert np.all(D.contains(des.poles))
        assert des.poles.size == 4 and abs(des.controller.R.sum()) < 1e-12     # integral action kept
        assert robust_margin(des.controller, c["ls"].theta, ell, D) == pytest.approx(des.margin, rel=1e-9)
        # 200 plants of the ellipse (half on its boundary): every closed-loop pole in D
        sc = sample_check(des.controller, ell, D, n=200, seed=c["seed"])
        assert sc.all_inside and sc.worst_depth > 0
        # the simulated loop with the new controller: stable, dominant poles in D
        d2, i2 = maglev_experiment(seed=100 + c["seed"], controller=des.controller)
        assert i2["stable"]
        p = roots(i2["Ac0"])
        assert np.all(D.contains(p[np.abs(p) > 0.6]))
        F2 = data_filter(d2, des.controller, "armax", 2)
        assert np.all(D.contains(F2.poles))          # re-estimated closed-loop poles meet the region
        e_u, _ = unmodeled_response(d2, des.controller, c["ls"].theta)
        assert np.std(e_u) < np.std(d2.y)
        # noise-free true loop: well damped (overshoot below 5 % of the 3-unit step, zeta_min = 0.7)
        # and settled within 2 % of the set point in each half period
        d0, _ = maglev_experiment(seed=0, controller=des.controller, noise_std=0.0)
        y = d0.y.ravel()
        down = y[100:200]
        assert y[:100].max() < 1.5 + 0.15 and down.min() > -1.5 - 0.15
        assert abs(y[99] - 1.5) < 0.03 and abs(down[-1] + 1.5) < 0.03


def test_design_infeasible_says_so(e2e):
    c = e2e[0]
    big = Ellipsoid(c["ls"].theta, c["ell"].P * 400.0)
    des = design(c["ls"].theta, big, DRegion(0.3, 0.9), Rfix=[1, -1], starts=1, maxfev=60)
    assert not des.feasible and des.margin <= 1
    assert "lower the confidence level" in des.message and "relax" in des.message


def test_step_9_internal_model_reduces_eu(e2e):
    for c in e2e[:2]:
        K7 = c["des"].controller
        th = c["ls"].theta
        d2, i2 = maglev_experiment(seed=100 + c["seed"], controller=K7)       # step 8 experiment
        # step 8 re-estimate fails the step-4 validation here (slow loop, little excitation);
        # the step-7 model is kept, as the procedure prescribes
        F2 = data_filter(d2, K7)
        assert not validate(filtered_ls(d2, K7, F2), F2).close
        im = internal_model(d2, K7, th, deg_q=1, Rfix=[1], Sfix=[1])
        assert im.std_after < 0.97 * im.std_before
        # nominal closed-loop poles unchanged by Q
        assert match(roots(closed_loop_poly(th, im.controller)), roots(closed_loop_poly(th, K7))) < 1e-7
        # a fresh experiment with the new controller has a smaller STD(e_u) than with K7
        d3, _ = maglev_experiment(seed=200 + c["seed"], controller=im.controller)
        d4, _ = maglev_experiment(seed=200 + c["seed"], controller=K7)
        s_new = np.std(unmodeled_response(d3, im.controller, th)[0][20:])
        s_old = np.std(unmodeled_response(d4, K7, th)[0][20:])
        assert s_new < 0.95 * s_old


# ------------------------------------------------------------------------------------------
# validation helper and bad input
# ------------------------------------------------------------------------------------------
def test_compare_poles_published():
    arx = compare_poles([0.8663 + 0.2771j, 0.8663 - 0.2771j, 0.2604], [0.7622 + 0.2458j, 0.7622 - 0.2458j])
    armax = compare_poles([0.89 + 0.26j, 0.89 - 0.26j, 0.23], [0.8821 + 0.2554j, 0.8821 - 0.2554j])
    assert armax.delta < arx.delta          # "the dominant closed-loop poles are closer" (§6.1)
    assert armax.close and not arx.close
    assert arx.delta == pytest.approx(0.1273, abs=1e-3)


def test_bad_input_raises_dataerror():
    data, info = maglev_experiment(seed=0)
    K = info["controller"]
    bare = TimeData(data.u, data.y, Ts=data.Ts)
    with pytest.raises(DataError, match="reference"):
        data_filter(bare, K)
    with pytest.raises(DataError, match="structure"):
        data_filter(data, K, "oe")
    with pytest.raises(DataError, match="controller"):
        data_filter(data, "PID")
    with pytest.raises(DataError, match="unstable"):
        filtered_ls(data, K, [1.0, -2.5, 1.2])
    with pytest.raises(DataError, match="parametrization"):
        filtered_ls(data, K, [1.0, -1.7, 0.75], "tailor")
    ls = filtered_ls(data, K, [1.0, -1.7, 0.75])
    with pytest.raises(DataError, match="confidence"):
        ellipsoid(ls, 1.0)
    with pytest.raises(DataError, match="zeta_min"):
        DRegion(0.05, 1.0)
    with pytest.raises(DataError, match="omega_min"):
        DRegion(-0.1, 0.7)
    with pytest.raises(DataError, match="theta"):
        robust_margin(K, [1.0, 2.0, 3.0], np.eye(2), DRegion(0.05, 0.7))
    with pytest.raises(DataError, match="P must"):
        robust_margin(K, TH1, [[1, 2], [0, 1]], DRegion(0.05, 0.7))
    with pytest.raises(DataError, match="region"):
        robust_margin(K, TH1, np.eye(2) * 1e-6, (0.05, 0.7))
    with pytest.raises(DataError, match="conjugate"):
        place(TH1, [0.5 + 0.1j, 0.3, 0.2])
    with pytest.raises(DataError, match="R"):
        RST([0, 1], [1])
    with pytest.raises(DataError, match="stabilise"):
        maglev_experiment(controller=RST([1], [0.0]))
    with pytest.raises(DataError, match="deg_q"):
        internal_model(data, K, TH1, deg_q=-1)
    with pytest.raises(DataError):
        RST.from_dict({"R": [1]})


def test_fast_design_paper_spec(e2e):
    """[HVB] §6.4 specification: 90 % ellipse, D(0.2, 0.7), R_fix = 1 - 0.96 q^-1, S_fix = 1 + q^-1."""
    c = e2e[0]
    e90 = ellipsoid(c["ls"], 0.90)
    D = DRegion(0.2, 0.7)
    calls = []
    des = design(c["ls"].theta, e90, D, Rfix=[1, -0.96], Sfix=[1, 1], progress=lambda f, m: calls.append(f))
    assert des.feasible and des.margin > 1.0
    K = des.controller
    assert abs(np.polyval(K.S[::-1], -1.0)) < 1e-12            # zero gain at Nyquist
    assert abs(np.polyval(K.R[::-1], 1 / 0.96)) < 1e-12         # R_fix = 1 - 0.96 q^-1 kept
    assert des.poles.size == 5 and np.all(D.contains(des.poles))
    assert sample_check(K, e90, D, n=2000).all_inside
    assert calls and all(0 < f <= 1 for f in calls)
    # unit nominal static gain
    A, B = PlantStructure.maglev().polys(c["ls"].theta)
    Ac = closed_loop_poly(c["ls"].theta, K)
    assert B.sum() * K.T[0] / Ac.sum() == pytest.approx(1.0, rel=1e-12)


def test_general_structure_design(e2e):
    """The general (na, nb, d) parametrization: 4 parameters, the same robust test and design."""
    c = e2e[1]
    K0 = c["info"]["controller"]
    ls = filtered_ls(c["data"], K0, c["F"], (2, 2, 1))
    assert ls.theta.size == 4
    np.testing.assert_allclose(ls.theta[:2], [-TH1[0], 1.0], atol=0.02)
    ell = ellipsoid(ls, 0.90)
    D = DRegion(0.05, 0.7)
    des = design(ls.theta, ell, D, Rfix=[1, -1], structure=ls.structure)
    mu = robust_margin(des.controller, ls.theta, ell, D, structure=ls.structure)
    assert mu == pytest.approx(des.margin, rel=1e-9)
    sc = sample_check(des.controller, ell, D, n=5000)
    assert sc.all_inside == (mu > 1)
    # scaled just past the margin, some sampled plant (on the surface) leaves D
    if np.isfinite(mu):
        big = Ellipsoid(ls.theta, ell.P * (1.05 * mu) ** 2, structure=ls.structure)
        assert not sample_check(des.controller, big, D, n=20000, surface_fraction=1.0).all_inside


def test_maglev_scenario():
    data, info = maglev_experiment(seed=5)
    assert data.N == 1000 and data.Ts == 0.005 and info["stable"]
    r = info["r"]
    assert set(np.unique(r)) == {-1.5, 1.5} and r[0] == 1.5 and r[100] == -1.5   # +-1.5, period 1 s
    assert np.std(info["v"]) == pytest.approx(0.15, rel=0.15)
    again, _ = maglev_experiment(seed=5)
    np.testing.assert_array_equal(again.y, data.y)                     # reproducible
    assert not np.array_equal(maglev_experiment(seed=6)[0].y, data.y)
    # re-sampling keeps the continuous plant: static gain -b/a and the pole pair e^{+-sqrt(a) h}
    from engines.scenarios import _theta_at
    th_h = _theta_at(MAGLEV_THETA, 0.0025)
    _, i10 = maglev_experiment(seed=5, Ts=0.0025, unmodelled_pole=0.0,
                               controller=place(th_h, [0.95, 0.9, 0.8], Rfix=[1]))
    assert np.allclose(i10["theta"], th_h)
    b10, g10 = i10["theta"]
    assert 2 * g10 / (2 - b10) == pytest.approx(2 * TH1[1] / (2 - TH1[0]), rel=1e-10)
    assert np.arccosh(b10 / 2) == pytest.approx(np.arccosh(TH1[0] / 2) / 2, rel=1e-10)
    # an LTI controller is accepted (T = S(1))
    d2, i2 = maglev_experiment(seed=5, controller=maglev_controller().to_lti(0.005))
    assert i2["controller"].T[0] == pytest.approx(0.1344 - 0.091)


def test_ellipsoid_coverage_monte_carlo():
    """With white equation error (W e_u = e: identity filter, A y = B_d u + e) the alpha-ellipsoid
    (11) covers the true theta in about alpha of the runs (200 runs, fixed seeds)."""
    from scipy.signal import lfilter

    K = maglev_controller()
    A, B = PlantStructure.maglev().polys(TH1)
    Ac = closed_loop_poly(TH1, K)
    N = 1000
    r = 1.5 * np.where((np.arange(N) // 100) % 2 == 0, 1.0, -1.0)
    yr, ur = lfilter(np.convolve(B, K.T), Ac, r), lfilter(np.convolve(A, K.T), Ac, r)
    hits = {0.9: 0, 0.5: 0}
    runs = 200
    rng = np.random.default_rng(2024)
    for _ in range(runs):
        e = 0.05 * rng.standard_normal(N)
        y = yr + lfilter(K.R, Ac, e)
        u = ur - lfilter(K.S, Ac, e)
        ls = filtered_ls(TimeData(u, y, Ts=0.005), K, ([1.0], [1.0]), "maglev", skip=2)
        for a in hits:
            hits[a] += ellipsoid(ls, a).contains(TH1)
    # binomial standard deviations: 2.1 % (alpha 0.9) and 3.5 % (alpha 0.5); 3-sigma bands
    assert abs(hits[0.9] / runs - 0.9) < 0.065
    assert abs(hits[0.5] / runs - 0.5) < 0.11


def test_robust_margin_matches_brute_force_random_cases():
    """Random nominal designs and ellipses: the margin is where brute force starts to fail."""
    rng = np.random.default_rng(99)
    D = DRegion(0.05, 0.7)
    checked = 0
    for _ in range(12):
        # random nominal poles inside D: one real dominant pole and a damped pair, integral action
        p = [rng.uniform(0.6, 0.94), rng.uniform(0.0, 0.5)]
        phi = rng.uniform(0.05, 0.6)
        rad = D.kappa(phi) * rng.uniform(0.3, 0.9)
        p += [rad * np.exp(1j * phi), rad * np.exp(-1j * phi)]
        K = place(TH1, p, Rfix=[1, -1])
        L = rng.standard_normal((2, 2)) * [0.01, 0.1]
        P0 = L @ L.T + 1e-6 * np.eye(2)
        mu = robust_margin(K, TH1, P0, D)
        assert mu > 0
        if not np.isfinite(mu) or mu > 1e3:
            continue
        ok = sample_check(K, Ellipsoid(TH1, P0 * (0.995 * mu) ** 2), D, n=8000, surface_fraction=1.0, seed=1)
        bad = sample_check(K, Ellipsoid(TH1, P0 * (1.03 * mu) ** 2), D, n=8000, surface_fraction=1.0, seed=1)
        assert ok.all_inside and not bad.all_inside
        checked += 1
    assert checked >= 8


# -- steps 5 and Fig. 3b from a stored estimate (the session's robust steps start from a model) ------
def test_ellipsoid_from_covariance_equals_step5_and_boundary_poles_equal_roots():
    from engines import robust
    from engines.scenarios import maglev_experiment

    data, info = maglev_experiment(seed=1)
    K = info["controller"]
    filt = robust.data_filter(data, K, structure="armax", order=2)
    ls = robust.filtered_ls(data, K, filt)
    # the covariance the session stores with the plant model gives step 5's ellipsoid back
    e1, e2 = robust.ellipsoid(ls, 0.95), robust.ellipsoid_from_covariance(ls.theta, ls.covariance, 0.95, ls.structure)
    np.testing.assert_allclose(e2.P, e1.P, rtol=1e-12)
    np.testing.assert_allclose(e2.center, e1.center)
    bp = robust.boundary_poles(e1, K, n=50)
    for th, z in zip(e1.boundary(50), bp):
        want = np.roots(robust.closed_loop_poly(th, K, ls.structure))
        np.testing.assert_allclose(np.sort_complex(z), np.sort_complex(want), atol=1e-10)
    with pytest.raises(DataError, match="parameters"):
        robust.ellipsoid_from_covariance([1.0, 2.0, 3.0], np.eye(3), 0.9)
    with pytest.raises(DataError, match="confidence"):
        robust.ellipsoid_from_covariance(ls.theta, ls.covariance, 1.0)
    with pytest.raises(DataError, match="Ellipsoid"):
        robust.boundary_poles(ls.covariance, K)


def test_ellipsoid_projection_is_the_block_of_P_and_refuses_one_axis():
    from engines.robust import Ellipsoid

    rng = np.random.default_rng(3)
    M = rng.standard_normal((4, 4))
    e = Ellipsoid(np.arange(4.0), M @ M.T + np.eye(4), confidence=0.99)
    p = e.project(3, 1)
    np.testing.assert_allclose(p.P, (M @ M.T + np.eye(4))[np.ix_([3, 1], [3, 1])])
    np.testing.assert_allclose(p.center, [3.0, 1.0])
    # the shadow: every sampled point of the ellipsoid lies in its projection
    assert np.all(p.contains(e.sample(500, seed=1)[:, [3, 1]]))
    with pytest.raises(DataError, match="two different"):
        e.project(2, 2)
    with pytest.raises(DataError):
        e.project(0, 4)
