"""Scenario tests: the headless engine API used as a demanding control engineer would.

Each test here reproduces a problem found by exercising the engines on realistic problems with the
default options a user tries first; each failed before the fix it guards (see the test's docstring).
"""
import numpy as np
import control
import pytest

from engines import freqid
from engines.data import FreqData


def _two_mode_ct(noise, seed=0, K=200):
    """Two lightly damped modes (10 and 20 rad/s), 0.1..100 rad/s, relative complex noise."""
    G = control.tf([100.0], [1, 0.4, 100.0]) * control.tf([400.0], [1, 8, 400])
    w = np.logspace(-1, 2, K)
    rng = np.random.default_rng(seed)
    H = np.squeeze(G(1j * w)) * (1 + noise * (rng.standard_normal(K) + 1j * rng.standard_normal(K)))
    return G, FreqData(w, H)


@pytest.mark.parametrize("weight", ["none", "inverse"])
def test_fit_ls_continuous_two_modes_with_noise(weight):
    """fit_ls(na=4, nb=0) in continuous time on a two-mode FRF with 2 % relative noise.

    Before the fix, the Levy-started SK iteration wandered (J ~ 1e3, fit ~ 2 %, a pole at
    ~1e10 rad/s) for both weightings, although the noise-free fit is exact; a second SK start from
    lightly damped poles spread over the band (the vector-fitting start) now finds the minimum.
    """
    G, data = _two_mode_ct(0.02)
    est = freqid.fit_ls(data, 4, 0, weight=weight)
    assert est.fit > 97.0
    # with 2 % noise on 200 points, J is about the noise energy: K * 2 * 0.02^2 (relative, inverse)
    if weight == "inverse":
        assert est.loss < 3 * 200 * 2 * 0.02 ** 2
    p_true = np.sort_complex(G.poles())
    p = np.sort_complex(est.model.poles())
    assert np.all(np.abs(p - p_true) < 0.05 * np.abs(p_true))


def test_fit_ls_continuous_two_modes_noise_free_exact():
    """The second start must not spoil exact recovery (the Levy start is already exact)."""
    G, data = _two_mode_ct(0.0)
    est = freqid.fit_ls(data, 4, 0)
    np.testing.assert_allclose(np.sort_complex(est.model.poles()), np.sort_complex(G.poles()),
                               rtol=1e-8)


def test_fit_max_mimo_model_matches_its_fit():
    """fit_max on an exact 2x2 FRF with a first-order element, na = 2, nb = 0 per element.

    The first-order element is fitted exactly with a second pole near -5e18 rad/s. Before the fix,
    the joint minimal realisation (relative tolerance over the whole block-diagonal realisation)
    dropped all the other modes: the returned model was off by 20 (|G| ~ 1) while ``loss`` and
    ``fit`` (computed from the unreduced realisation) reported an exact fit.
    """
    G11 = ([100.0], [1, 0.4, 100.0])
    G12 = ([20.0], [1, 8, 400.0])
    G21 = ([5.0], [1, 5.0])
    G22 = ([400.0], [1, 8, 400.0])
    G = control.tf([[G11[0], G12[0]], [G21[0], G22[0]]], [[G11[1], G12[1]], [G21[1], G22[1]]])
    w = np.logspace(-1, 2, 150)
    H = control.ss(G).frequency_response(w).complex
    est = freqid.fit_max(FreqData(w, H), 2, 0)
    P = est.model.frequency_response(w).complex
    assert np.abs(P - H).max() < 1e-8 * np.abs(H).max()
    assert est.loss < 1e-8
    assert est.fit > 99.9999


def test_fit_ls_mimo_left_mfd_with_noise_reaches_noise_level():
    """fit_ls on a noisy 2x2 FRF (1 % relative noise), left MFD a = b = 3, d = 1, default weighting.

    The weighted criterion at the minimum is about the noise energy ``K p m 2 sigma^2 = 0.12``.
    Before the fix, SK (from Levy and from the unweighted fit) stopped at J = 24.7.
    """
    G = control.tf([[[100.0], [20.0]], [[5.0], [400.0]]],
                   [[[1, 0.4, 100.0], [1, 8, 400.0]], [[1, 5.0], [1, 8, 400.0]]])
    w = np.logspace(-1, 2, 150)
    H = control.ss(G).frequency_response(w).complex
    rng = np.random.default_rng(1)
    rng.standard_normal(H.shape), rng.standard_normal(H.shape)
    Hn = H * (1 + 0.01 * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)))
    est = freqid.fit_ls(FreqData(w, Hn), 3, 3, d=1, mfd="left")
    assert est.loss < 0.2
    assert est.fit > 98.5


@pytest.mark.parametrize("seed", [0, 1])
def test_fit_ls_continuous_two_modes_strong_noise_unweighted(seed):
    """10 % relative noise, weight="none". Before the fix: J ~ 1100-1200, fit ~ 25 %; now the
    Gauss-Newton descent on the absolute error from the relative fit reaches J ~ 12.5, fit > 90 %.
    """
    G, data = _two_mode_ct(0.10, seed=seed)
    est = freqid.fit_ls(data, 4, 0, weight="none")
    assert est.fit > 90.0
    p_true = np.sort_complex(G.poles())
    p = np.sort_complex(est.model.poles())
    assert np.all(np.abs(p - p_true) < 0.1 * np.abs(p_true))


@pytest.mark.parametrize("seed", [0, 1])
def test_fit_ls_continuous_two_modes_strong_noise_default_weight(seed):
    """As above with 10 % relative noise and the default (inverse) weighting.

    The minimum of J is about the noise energy ``K 2 sigma^2 = 4``. Before the fix SK from every
    start ended at J ~ 180-190 (fit < 1 %); Gauss-Newton from the spread-pole start reaches it.
    """
    G, data = _two_mode_ct(0.10, seed=seed)
    est = freqid.fit_ls(data, 4, 0)
    assert est.loss < 2 * 200 * 2 * 0.1 ** 2
    assert est.fit > 85.0
    p_true = np.sort_complex(G.poles())
    p = np.sort_complex(est.model.poles())
    assert np.all(np.abs(p - p_true) < 0.1 * np.abs(p_true))


@pytest.mark.parametrize("stable", [False, True])
def test_fit_max_continuous_two_modes_with_noise(stable):
    """fit_max(na=4, nb=0) on the two-mode FRF with 2 % noise (default inverse weight).

    Before the fix the start (the Levy-started SK fit) was near P = 0 and the max relative error
    stayed at 1.0 (fit 0 %); with the spread-pole start it is ~0.07 (the noise peaks ~3 sigma).
    """
    G, data = _two_mode_ct(0.02)
    est = freqid.fit_max(data, 4, 0, stable=stable)
    assert est.loss < 0.15
    assert est.fit > 90.0
    assert np.all(est.model.poles().real < 0)


# ------------------------------------------------------------------------------------------
# scenarios that worked (kept as guards): CLOSID under PI control, robust procedure seeds 0..4
# ------------------------------------------------------------------------------------------
def test_closid_pi_loop_noise_free_exact_after_cancellation():
    """Stable plant under PI control (integrating C), r1 and r2, noise-free: with object orders
    that contain the object (R: order(G) + order(C) = 3; coprime/dual-Youla with the dead-beat
    auxiliary: 4) the reconstructed plant is exact and the common factors cancel to order 2."""
    from engines import closid, simulate
    from engines.estimate import ARX, OE

    G = control.tf([0, 0.3, 0.2], [1, -1.2, 0.5], 1.0)
    C = control.tf([0.4, -0.3], [1, -1], 1.0)
    data = simulate.closed_loop(G, C, r1=simulate.prbs(3000, seed=1),
                                r2=simulate.prbs(3000, seed=2, nbits=9))
    cases = [(closid.indirect, ARX(3, 3, 1)), (closid.indirect, OE(3, 3, 1)),
             (closid.coprime, ARX(4, 4, 1)), (closid.coprime, OE(4, 4, 1)),
             (closid.dual_youla, ARX(4, 4, 1)), (closid.dual_youla, OE(4, 4, 1))]
    for method, s in cases:
        est = method(data, C, s)
        assert est.details["order_after"] == 2, (method.__name__, s)
        np.testing.assert_allclose(np.sort_complex(est.model.poles()), np.sort_complex(G.poles()),
                                   atol=1e-6)
    tm = closid.tailor_made(data, C, 2, 2)
    np.testing.assert_allclose(np.sort_complex(tm.model.poles()), np.sort_complex(G.poles()), atol=1e-6)


def test_robust_procedure_maglev_seeds_3_and_4():
    """Steps 2-9 on maglev_experiment seeds 3 and 4 (test_robust covers 0..2)."""
    from engines import robust
    from engines.scenarios import maglev_experiment

    D = robust.DRegion(0.05, 0.7)
    for seed in (3, 4):
        data, info = maglev_experiment(seed=seed)
        K = info["controller"]
        F = robust.data_filter(data, K, "armax", 2)
        ls = robust.filtered_ls(data, K, F, "maglev")
        assert robust.validate(ls, F).close
        ell = robust.ellipsoid(ls, 0.99)
        assert ell.contains(info["theta"])
        des = robust.design(ls.theta, ell, D, Rfix=[1, -1])
        assert des.feasible and des.margin > 1.0
        d2, i2 = maglev_experiment(seed=100 + seed, controller=des.controller)
        assert i2["stable"]
        im = robust.internal_model(d2, des.controller, ls.theta, deg_q=1, Rfix=[1], Sfix=[1])
        assert im.std_after < im.std_before
