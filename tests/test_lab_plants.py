"""The lab's plants (issue 28, "Plants to experiment on"): the scenario library
engines.scenarios.lab_plants and the session's lab methods on each of its plants."""
from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.signal import cont2discrete

from boards.session import Session
from boards.tools_experiment import SCENARIO_PLANTS
from engines import scenarios
from engines.data import DataError
from engines.estimate import ARMAX, ARX
from engines.lti import q_coeffs, tf_q
from engines.scenarios import LAB_PLANTS, lab_plants

SISO = [k for k in LAB_PLANTS if k != "mimo"]
#: a stabilising controller for the plants that need one (the unstable maglev): the scenario's own
NEEDS_CONTROLLER = {"maglev"}


@pytest.fixture
def s():
    return Session()


def test_the_registry_is_the_labs_list_of_plants(s):
    lab = lab_plants()
    assert tuple(lab) == LAB_PLANTS == SCENARIO_PLANTS
    assert s.experiment_plants() == {k: f"scenario: {p.name}" for k, p in lab.items()}
    for k, p in lab.items():
        assert p.key == k and p.plant.dt == p.Ts and p.description
        if p.siso:   # strictly proper: the loop has its delay
            assert q_coeffs(p.plant)[0][0] == 0
    # maglev exactly as before the registry: maglev_plant at 5 ms, maglev_experiment's disturbance
    m = lab["maglev"]
    b, a = q_coeffs(m.plant)
    B0, A0 = scenarios.maglev_plant()
    np.testing.assert_allclose(b, np.pad(B0, (0, a.size - B0.size)), atol=1e-15)   # q_coeffs pads b
    np.testing.assert_allclose(a, A0, atol=1e-15)
    assert m.Ts == scenarios.MAGLEV_TS and m.noise == (0.15 * np.sqrt(0.75), ((1.0,), (1.0, -0.5)))
    assert m.structure == "maglev" and not lab["mimo"].siso


def test_the_plants_are_what_their_descriptions_say():
    lab = lab_plants()
    ba, aa = q_coeffs(lab["astrom"].plant)
    np.testing.assert_allclose(ba, [0, 1.0, 0.5], atol=1e-15)
    np.testing.assert_allclose(aa, [1, -1.5, 0.7], atol=1e-15)
    assert lab["astrom"].noise == (1.0, ((1.0, -1.0, 0.2), (1.0, -1.5, 0.7)))
    # flexible: static gain 0.5, resonance peaks at 5 Hz and 23 Hz (above their neighbours at +-20 %)
    fl = lab["flexible"]
    mag = lambda G, f: np.abs(G(np.exp(2j * np.pi * np.asarray(f) * G.dt)))  # noqa: E731
    assert abs(float(fl.plant.dcgain()) - 0.5) < 1e-9 and fl.noise == 0.005
    for f0 in (5.0, 23.0):
        assert mag(fl.plant, f0) > 5 * mag(fl.plant, [0.8 * f0, 1.2 * f0]).max()
    # wafer stepper: its (1,1) element with all 16 poles; the (b, a) polynomial keeps the state space's
    # response at 2.5 kHz, not at 5 kHz (why WAFER_TS is not faster)
    G = scenarios.wafer_stepper_modes()
    A, Bm, C = (np.asarray(x, float) for x in (G.A, G.B, G.C))
    f = np.geomspace(0.5, 1240.0, 300)
    err = {}
    for fs in (2500.0, 5000.0):
        Ad, Bd, Cd, Dd, _ = cont2discrete((A, Bm[:, :1], C[:1], np.zeros((1, 1))), 1 / fs, "zoh")
        ss = control.ss(Ad, Bd, Cd, Dd, 1 / fs)
        tf = scenarios.wafer_stepper_element(Ts=1 / fs)
        z = np.exp(2j * np.pi * f / fs)
        err[fs] = float(np.max(np.abs(tf(z) - ss(z)) / np.abs(ss(z))))
    assert err[2500.0] < 1e-4 < 0.5 < err[5000.0]
    w = lab["wafer stepper"]
    assert w.Ts == 1 / 2500 and len(w.plant.den[0][0]) == 17 and 1 / (2 * w.Ts) > 1150


@pytest.mark.parametrize("key", SISO)
def test_predict_and_run_on_every_siso_scenario(s, key):
    lp = lab_plants()[key]
    ctrl = "scenario" if key in NEEDS_CONTROLLER else None
    exc = {"kind": "prbs", "n_bits": 8}
    pred = s.predict_experiment(key, controller_id=ctrl, excitation=exc, N=1500)
    assert pred.N == 1500 and pred.std is not None and np.all(np.isfinite(pred.std)) and pred.std.size > 0
    assert np.all(np.isfinite(pred.relative_band)) and np.median(pred.relative_band) > 0
    # the default structure has the true orders
    n_true = {"maglev": 2, "astrom": 4, "flexible": 8, "wafer stepper": 32}[key]
    assert len(pred.names) == n_true
    it = s.run_experiment(key, controller_id=ctrl, excitation=exc, N=1500, seed=3)
    d = it.data
    assert d.N == 1500 and d.Ts == lp.Ts and d.nu == 1 and d.ny == 1
    assert f"scenario {key}" in it.origin and "predicted" in it.origin and it.name == f"experiment on {key}"
    assert np.all(np.isfinite(d.y)) and np.std(d.y) > 0


def test_a_stable_scenario_in_closed_loop_and_an_unstable_loop_named(s):
    # the Åström system under a P controller: A + k B = 1 - 1.3 q^-1 + 0.8 q^-2 for k = 0.2 (stable)
    ok = s.add_controller(tf_q([0.2], [1.0], 1.0), name="P 0.2").id
    pred = s.predict_experiment("astrom", controller_id=ok, N=1000)
    assert pred.method == "indirect" and np.all(np.isfinite(pred.std))
    d = s.run_experiment("astrom", controller_id=ok, N=1000).data
    assert d.r1 is not None and d.N == 1000
    # k = 1: 1 - 0.5 q^-1 + 1.2 q^-2, poles of modulus sqrt(1.2)
    bad = s.add_controller(tf_q([1.0], [1.0], 1.0), name="P 1").id
    for call in (s.predict_experiment, s.run_experiment):
        with pytest.raises(DataError, match=r"scenario 'astrom': the closed loop is unstable"):
            call("astrom", controller_id=bad, N=500)
    # an unstable plant in open loop: named, with the way out
    with pytest.raises(DataError, match=r"scenario 'maglev': the plant is unstable.*controller_id='scenario'"):
        s.run_experiment("maglev", N=500)
    with pytest.raises(DataError, match=r"'scenario' is a scenario's own controller, but scenario 'astrom' has none"):
        s.run_experiment("astrom", controller_id="scenario", N=500)


def test_astrom_arx_recovers_the_coefficients_of_a_noise_free_run(s):
    d = s.run_experiment("astrom", excitation={"kind": "prbs", "n_bits": 9}, N=4000, noise=0.0).data
    est = ARX(2, 2, 1).fit(d)
    np.testing.assert_allclose(est.parameters, [-1.5, 0.7, 1.0, 0.5], atol=1e-9)
    # with the scenario's noise (C = 1 - q^-1 + 0.2 q^-2, unit variance), ARMAX is the true structure:
    # one long run, every parameter within 4 of its standard deviations
    d = s.run_experiment("astrom", excitation={"kind": "prbs", "n_bits": 9}, N=4000, seed=5).data
    est = ARMAX(2, 2, 2, 1).fit(d)
    true = np.array([-1.5, 0.7, 1.0, 0.5, -1.0, 0.2])
    assert np.all(np.abs(est.parameters - true) < 4 * est.std)


def test_the_scenarios_band_is_the_default_of_band_limited_signals(s):
    it = s.run_experiment("flexible", excitation={"kind": "multisine", "period": 500}, N=1000)
    lo, hi = lab_plants()["flexible"].band
    assert f"band=[{lo}, {hi}]" in it.origin
    X = np.abs(np.fft.rfft(it.data.u[:500]))
    f = np.fft.rfftfreq(500, it.data.Ts) * 2 * np.pi
    assert np.all(X[(f > 1.05 * hi)] < 1e-9 * X.max())   # nothing above the scenario's band
    # an explicit band wins
    it = s.run_experiment("flexible", excitation={"kind": "multisine", "period": 500, "band": [20.0, 200.0]}, N=500)
    assert "band=[20.0, 200.0]" in it.origin


def test_mimo_runs_and_the_prediction_refuses_it(s):
    it = s.run_experiment("mimo", controller_id="scenario", excitation={"kind": "prbs", "n_bits": 6}, N=630, seed=2)
    d = it.data
    assert d.u.shape == d.y.shape == d.r1.shape == (630, 2) and d.Ts == scenarios.MIMO_TS
    # one column per input, the second shifted by half a period: not collinear
    assert abs(np.corrcoef(d.r1[:, 0], d.r1[:, 1])[0, 1]) < 0.1
    np.testing.assert_array_equal(d.r1[:, 1], np.roll(d.r1[:63, 0], 31)[np.arange(630) % 63])
    assert "scenario mimo" in it.origin and "prediction is for SISO plants" in it.origin
    # the same loop as the engine's run with the scenario's noise and controller
    lp = lab_plants()["mimo"]
    from engines.experiment import run

    d2 = run(lp.plant, lp.noise, lp.controller, d.r1[:63], 630, seed=2, Ts=lp.Ts)
    np.testing.assert_allclose(d2.y, d.y, atol=1e-12)
    # the limit on |u| holds on both channels (noise-free steady state)
    d3 = s.run_experiment("mimo", controller_id="scenario", N=630, noise=0.0,
                          excitation={"kind": "prbs", "n_bits": 6, "u_limit": 0.5}).data
    assert np.max(np.abs(d3.u[63:])) <= 0.5 + 1e-9
    for call in (lambda: s.predict_experiment("mimo", controller_id="scenario"),
                 lambda: s.least_costly_experiment("mimo", "scenario", (0.2, 0.7))):
        with pytest.raises(DataError, match="the prediction is for SISO plants; the scenario 'mimo' is 2x2"):
            call()
    # a SISO controller does not fit the 2 x 2 plant; open loop is unstable
    pi = s.add_controller(tf_q([0.5, -0.3], [1, -1], scenarios.MIMO_TS), name="PI").id
    with pytest.raises(DataError, match="2x2 plant needs a 2x2 LTI controller"):
        s.run_experiment("mimo", controller_id=pi)
    with pytest.raises(DataError, match=r"scenario 'mimo': the plant is unstable"):
        s.run_experiment("mimo")
