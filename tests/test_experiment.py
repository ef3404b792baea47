"""engines.experiment (issue 28): signals, prediction before the experiment, least costly, run.

The prediction tests compare the covariance predicted from spectra with Monte-Carlo runs of the
real estimators (fixed seeds, 200 runs each): every parameter's empirical variance must lie within
0.8-1.25 of the prediction, and the 95 % predicted Bode band must hold 90-99 % of the runs'
frequency responses.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from engines import closid, scenarios
from engines.data import DataError
from engines.estimate import ARX, OE
from engines.experiment import (chirp, crest_factor, multisine, predict, prbs, rbs, run, shortest, spectrum)
from engines.lti import freqresp, tf_q
from engines.robust import DRegion, closed_loop_poly, data_filter, ellipsoid, filtered_ls, place, robust_margin
from engines.poly import roots
from engines.simulate import closed_loop, square_wave

R_RUNS = 200
N = 1000
B = np.array([0, 0.5, 0.3])
A = np.array([1, -1.2, 0.5])
G = tf_q(B, A)
C = tf_q([0.4, -0.1], [1, -0.5])
W = np.linspace(0.02, 3.0, 40)
TABLE: list[tuple[str, str, float, float]] = []


# ---------------------------------------------------------------------------------------------
# signals
# ---------------------------------------------------------------------------------------------
def test_prbs_period_and_autocorrelation_exact():
    x = prbs(n_bits=7, amplitude=0.5)
    P = 127
    assert x.size == P
    assert np.array_equal(prbs(3 * P, n_bits=7, amplitude=0.5)[P:2 * P], x)   # periodic
    Rc = np.array([np.dot(x, np.roll(x, k)) / P for k in range(P)])
    assert Rc[0] == 0.25
    np.testing.assert_allclose(Rc[1:], -0.25 / P, rtol=0, atol=1e-15)


def test_multisine_power_only_on_chosen_lines():
    lines = [3, 7, 8, 20, 41]
    x = multisine(256, lines=lines, amplitude=2.0, phases="random", seed=3)
    s = spectrum(x)
    assert s.index.tolist() == lines
    X = np.fft.rfft(x) / 256
    off = np.delete(np.abs(X), lines)
    assert off.max() < 1e-14 * np.abs(X).max()
    xb = multisine(1000, band=(0.5, 1.0), period=200, phases="min_crest")
    sb = spectrum(xb, period=200)
    assert np.all((sb.omega >= 0.5 - 1e-12) & (sb.omega <= 1.0 + 1e-12))


def test_min_crest_below_schroeder_on_50_lines():
    lines = np.arange(10, 60)
    cf_s = crest_factor(multisine(1024, lines=lines, phases="schroeder"))
    cf_m = crest_factor(multisine(1024, lines=lines, phases="min_crest"))
    print(f"crest factor on 50 lines: Schroeder {cf_s:.4f}, min_crest {cf_m:.4f}")
    assert cf_m < cf_s - 0.05


@pytest.mark.parametrize("amp", [0.3, 1.0, 7.5])
def test_amplitude_limits_exact(amp):
    sigs = [prbs(300, n_bits=6, clock=2, amplitude=amp, seed=1), rbs(300, band=(0.1, 1.0), amplitude=amp, seed=2),
            chirp(300, band=(0.01, 2.0), amplitude=amp)]
    sigs += [multisine(300, band=(0.1, 2.0), amplitude=amp, phases=ph, seed=0) for ph in ("schroeder", "random",
                                                                                        "min_crest")]
    for x in sigs:
        assert np.max(np.abs(x)) == amp
    for x in sigs[:2]:
        assert set(np.unique(x).tolist()) == {-amp, amp}


def test_bad_input_names_the_argument():
    with pytest.raises(DataError, match="amplitude"):
        prbs(amplitude=-1)
    with pytest.raises(DataError, match="band"):
        rbs(100, band=(1.0, 0.5))
    with pytest.raises(DataError, match="phases"):
        multisine(100, band=(0.1, 1), phases="nope")
    with pytest.raises(DataError, match="method"):
        predict(G, 0.1, None, prbs(n_bits=6), 500, ARX(2, 2), method="indirect")
    with pytest.raises(DataError, match="noise"):
        predict(G, "loud", None, prbs(n_bits=6), 500, ARX(2, 2))
    with pytest.raises(DataError, match="model set|OE"):
        predict(G, 0.1, None, prbs(n_bits=6), 500, OE(1, 1))
    with pytest.raises(DataError, match="excitation"):
        run(G, 0.1, C, {"r3": np.ones(5)}, 100)


def test_run_is_the_loop_simulator():
    r = prbs(n_bits=6)
    d = run(G, (0.1, ([1.0], [1, -0.6])), C, r, 300, seed=4)
    e = np.random.default_rng(4).standard_normal(300) * 0.1
    ref = closed_loop(G, C, r1=np.resize(r, 300), noise=e, noise_model=tf_q([1.0], [1, -0.6]))
    np.testing.assert_array_equal(d.y, ref.y)
    np.testing.assert_array_equal(d.r1, np.resize(r, 300))
    assert d.r2 is None
    dm = run(scenarios.maglev_plant(), 0.0, scenarios.maglev_controller(), np.r_[1.0, 1, -1, -1], 50, Ts=0.005)
    assert dm.r1 is not None and dm.Ts == 0.005


# ---------------------------------------------------------------------------------------------
# prediction against Monte-Carlo
# ---------------------------------------------------------------------------------------------
def _check(name, pred, thetas, responses):
    emp = thetas.var(axis=0, ddof=1)
    ratio = emp / np.diag(pred.covariance)
    band = pred.bode_band(W, 0.95)
    inside = (np.abs(responses) >= band.magnitude_low) & (np.abs(responses) <= band.magnitude_high)
    dph = np.degrees(np.angle(responses * np.exp(-1j * np.radians(band.phase))))
    inside_ph = np.abs(dph) <= (band.phase_high - band.phase) + 1e-12
    # phase only where the structure lets it vary (the maglev model (14) fixes the phase)
    varies = band.std_phase > 1e-6
    cov = float(inside.mean())
    cov_ph = float(inside_ph[:, varies].mean()) if np.any(varies) else 0.95
    for nm, p, e, r in zip(pred.names, np.diag(pred.covariance), emp, ratio):
        TABLE.append((name, nm, p, e))
        print(f"{name:12s} {nm:6s} predicted {p:.4e}  empirical {e:.4e}  ratio {r:.3f}")
    print(f"{name:12s} 95 % band coverage: magnitude {cov:.3f}, phase {cov_ph:.3f}")
    assert np.all((ratio > 0.8) & (ratio < 1.25)), (name, ratio)
    assert 0.90 <= cov <= 0.99, (name, cov)
    assert 0.90 <= cov_ph <= 0.99, (name, cov_ph)


def _resp(num, den, w=W):
    z = np.exp(-1j * w)
    return np.polyval(np.asarray(num)[::-1], z) / np.polyval(np.asarray(den)[::-1], z)


@pytest.mark.slow
def test_predict_arx_open_loop_monte_carlo():
    ex = prbs(N, n_bits=8)
    pred = predict(G, (0.3, ([1.0], A)), None, ex, N, ARX(2, 2))
    np.testing.assert_allclose(pred.theta, [-1.2, 0.5, 0.5, 0.3], atol=1e-9)
    rng = np.random.default_rng(10)
    y = lfilter(B, A, ex)[None, :] + lfilter([1.0], A, rng.standard_normal((R_RUNS, N)) * 0.3, axis=1)
    th = np.array([ARX(2, 2).fit(ex, y[i]).parameters for i in range(R_RUNS)])
    H = np.array([_resp(np.r_[0, t[2:]], np.r_[1, t[:2]]) for t in th])
    _check("ARX open", pred, th, H)


@pytest.mark.slow
def test_predict_oe_open_loop_monte_carlo():
    ex = multisine(N, band=(0.02, 2.5), phases="min_crest", period=250)
    noise = (0.3, ([1.0, 0.5], [1, -0.6]))
    pred = predict(G, noise, None, ex[:250], N, OE(2, 2))
    rng = np.random.default_rng(11)
    y = lfilter(B, A, ex)[None, :] + lfilter([1.0, 0.5], [1, -0.6], rng.standard_normal((R_RUNS, N)) * 0.3, axis=1)
    th = np.array([OE(2, 2).fit(ex, y[i]).parameters for i in range(R_RUNS)])
    H = np.array([_resp(np.r_[0, t[:2]], np.r_[1, t[2:]]) for t in th])
    _check("OE open", pred, th, H)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["indirect", "dual_youla"])
def test_predict_closed_loop_monte_carlo(method):
    ex = prbs(N, n_bits=8)
    noise = (0.1, ([1.0], [1, -0.6]))
    pred = predict(G, noise, C, ex, N, OE(3, 3), method=method)
    fit = closid.indirect if method == "indirect" else closid.dual_youla
    th, H = [], []
    for i in range(R_RUNS):
        est = fit(run(G, noise, C, ex, N, seed=i), C, OE(3, 3))
        th.append(est.parameters)
        H.append(freqresp(est.model, W)[0, 0])
    _check(method, pred, np.array(th), np.array(H))


MAG_NOISE = (0.15 * np.sqrt(0.75), ([1.0], [1, -0.5]))   # maglev_experiment's v: STD 0.15, pole 0.5
MAG_R = square_wave(200, period=200, amplitude=1.5)         # +-1.5, period 1 s at 5 ms


def _mag_filter():
    B0, A0 = scenarios.maglev_plant()
    K = scenarios.maglev_controller()
    pilot = run((B0, A0), MAG_NOISE, K, MAG_R, 1000, seed=12345, Ts=0.005)
    return (B0, A0), K, data_filter(pilot, K, "armax", 2).Ac


@pytest.mark.slow
def test_predict_holmberg_filtered_ls_monte_carlo():
    plant, K, Ac = _mag_filter()
    pred = predict(plant, MAG_NOISE, K, MAG_R, N, "maglev", filter=Ac)
    th = []
    for i in range(R_RUNS):
        th.append(filtered_ls(run(plant, MAG_NOISE, K, MAG_R, N, seed=i, Ts=0.005), K, Ac).theta)
    th = np.array(th)
    np.testing.assert_allclose(th.mean(axis=0), pred.theta, atol=3 * pred.std.max() / np.sqrt(R_RUNS) * 3)
    H = np.array([_resp([0, t[1], t[1]], [1, -t[0], 1]) for t in th])
    _check("Holmberg LS", pred, th, H)


@pytest.mark.slow
def test_least_costly_maglev():
    plant, K, _pilot_Ac = _mag_filter()
    region = DRegion(0.2, 0.7)
    # the defaults: the data filter of a pilot run (experiment.pilot_filter, as the procedure's step 2
    # will estimate it) and probability 0.99 (every simulated experiment re-estimates its filter,
    # which the prediction, conditioned on one filter, does not model: the real spread is wider)
    res = shortest(plant, MAG_NOISE, K, MAG_R, region, Rfix=[1, -1], N_max=4000)
    assert res.settings["probability"] == 0.99
    assert res.feasible and np.all(np.diff(res.curve_margin) > 0)
    poles = roots(closed_loop_poly(res.prediction.theta, res.controller))
    share = {}
    runs = 40   # measured at 100 runs: 100 % at N, 0 % at N/4; 40 runs tell 0.8 from 0.5 apart
    for n in (res.N, res.N // 4):
        ok = 0
        for i in range(runs):
            d = run(plant, MAG_NOISE, K, MAG_R, n, seed=i, Ts=0.005)
            ls = filtered_ls(d, K, data_filter(d, K, "armax", 2))
            # the designed controller (its nominal poles) placed for this experiment's estimate
            Ki = place(ls.theta, poles, Rfix=[1, -1])
            ok += robust_margin(Ki, ls.theta, ellipsoid(ls, 0.99), region) >= 1.0
        share[n] = ok / runs
    print(f"least costly maglev: N = {res.N}, predicted margin {res.margin:.3f}; share with margin >= 1: "
          f"{share[res.N]:.2f} at N, {share[res.N // 4]:.2f} at N/4")
    assert share[res.N] >= 0.8
    assert share[res.N // 4] < 0.5
