"""Tests of the uncertainty bands (engines.estimate.uncertainty), residual_test and compare (engines.estimate.validation),
through their engines.evaluate names."""
import control
import numpy as np
import pytest
from scipy.signal import lfilter

from engines import closid, freqid, lti, orttool, simulate
from engines.data import DataError, FreqData, TimeData
from engines.estimate import ARMAX, ARX, N4SID, OE, nrmse_fit
from engines.evaluate import bode_bands, compare, model_of, pole_ellipses, residual_test, step_bands

B0, A0 = [0, 1.0, 0.5], [1, -1.5, 0.7]
G0 = lti.tf_q(B0, A0, 1.0)
W = np.array([0.05, 0.2, 0.5, 1.0, 2.0, 3.0])
H0 = lti.freqresp(G0, W)[0, 0]
S0 = lti.lsim(G0, np.ones(40))[:, 0]
P0 = np.roots(A0)


def arx_data(seed, N=400, sigma=0.3):
    rng = np.random.default_rng(seed)
    u, e = rng.standard_normal(N), sigma * rng.standard_normal(N)
    return TimeData(u, lfilter(B0, A0, u) + lfilter([1], A0, e))


def oe_data(seed, N=400, sigma=0.3):
    rng = np.random.default_rng(seed)
    u, e = rng.standard_normal(N), sigma * rng.standard_normal(N)
    return TimeData(u, lfilter(B0, A0, u) + e)


def _coverage(make, fit, runs, true_H=H0, true_step=S0, true_poles=P0, poles=True, omega=W):
    """Fractions of (run, frequency / time / true pole) where the 95 % band covers the truth.

    Each true pole is compared with the ellipse of the nearest estimated pole (a model with
    more poles than the truth, e.g. a CLOSID plant before all near-cancellations, has extra poles
    that correspond to no true pole).
    """
    cm, cp, cs, ce = [], [], [], []
    for s in range(runs):
        est = fit(make(s))
        b = bode_bands(est, omega, 0.95)
        cm.append((b.magnitude_low <= np.abs(true_H)) & (np.abs(true_H) <= b.magnitude_high))
        ph = np.degrees(np.angle(true_H))
        ph = ph + 360 * np.round((b.phase - ph) / 360)  # the band's phase branch
        cp.append((b.phase_low <= ph) & (ph <= b.phase_high))
        if true_step is not None:
            sb = step_bands(est, true_step.size, 0.95)
            cs.append((sb.low <= true_step) & (true_step <= sb.high))
        if poles:
            pe = pole_ellipses(est, 0.95)
            for q in true_poles:
                i = np.argmin(np.abs(pe.poles - q))
                d = np.array([q.real - pe.poles[i].real, q.imag - pe.poles[i].imag])
                ce.append(d @ np.linalg.pinv(pe.covariances[i]) @ d <= pe.scale ** 2)
    return np.mean(cm), np.mean(cp), (np.mean(cs) if cs else None), (np.mean(ce) if ce else None)


# closed loop of G0 with a stable lead-lag controller; r excites at the plant input (r1) or the
# set-point (r2); white output noise (so every object's noise is coloured by the loop)
C0 = lti.tf_q([0.5, -0.3], [1, -0.2], 1.0)  # closed-loop poles |z| = 0.78, 0.48


def cl_data(seed, N=2000, where="r2", sigma=0.3):
    return simulate.closed_loop(G0, C0, **{where: simulate.prbs(N, nbits=8, seed=seed)}, noise=sigma,
                                seed=1000 + seed)


#: the CLOSID coverage set-ups (also run by bench/band_coverage.py)
CASES = {
    "indirect": {"make": cl_data, "fit": lambda d: closid.indirect(d, C0, ARMAX(3, 3, 3, 1))},
    "two_stage": {"make": lambda s: cl_data(s, where="r1"), "fit": lambda d: closid.two_stage(d, OE(2, 2, 1))},
    "coprime": {"make": cl_data, "fit": lambda d: closid.coprime(d, C0, OE(3, 3, 1))},
    "dual_youla": {"make": cl_data, "fit": lambda d: closid.dual_youla(d, C0, OE(3, 3, 1))},
}


@pytest.mark.parametrize("name, make, fit, runs", [
    ("ARX", arx_data, lambda d: ARX(2, 2, 1).fit(d), 200),
    ("OE", oe_data, lambda d: OE(2, 2, 1).fit(d), 150),
    ("N4SID", oe_data, lambda d: N4SID(2).fit(d), 60),
])
@pytest.mark.slow   # Monte-Carlo / subprocess runs: in the full run, not in --quick
def test_95_percent_bands_cover_the_truth_in_90_to_99_percent(name, make, fit, runs):
    # measured: ARX 0.94 / 0.95 / 0.93 / 0.95; OE 0.955 / 0.96 / 0.95 / 0.98; N4SID 0.94 / 0.95 / 0.92 / 0.98
    mag, phase, step, pol = _coverage(make, fit, runs)
    assert 0.90 <= mag <= 0.99 and 0.90 <= phase <= 0.99, (mag, phase)
    assert 0.90 <= step <= 0.99, step
    assert 0.90 <= pol <= 0.995, pol


@pytest.mark.slow   # Monte-Carlo / subprocess runs: in the full run, not in --quick
@pytest.mark.parametrize("name, runs", [("indirect", 100), ("two_stage", 80), ("coprime", 80),
                                        ("dual_youla", 100)])
def test_closid_95_percent_bands_cover_the_truth_in_90_to_99_percent(name, runs):
    """Bode magnitude, phase, step and pole coverage of every CLOSID method with a covariance.

    Before the coloured-noise (sandwich) and two-stage covariances the same set-ups covered
    (100 runs, magnitude / phase / step / poles): two-stage 0.84 / 0.94 / 0.75 / 0.81 (too
    narrow), coprime 0.985 / 0.995 / 0.99 / 0.99 and dual-Youla 0.955 / 0.96 / 0.996 / 0.98 (too
    wide); indirect (ARMAX object, a consistent noise model: unchanged) 0.95 / 0.97 / 0.95 / 0.97.
    """
    # measured (bench/band_coverage.py, 200 runs): indirect .95/.96/.94/.97, two-stage .95/.95/.94/.94,
    # coprime .94/.95/.94/.93, dual-Youla .95/.95/.96/.92
    c = CASES[name]
    mag, phase, step, pol = _coverage(c["make"], c["fit"], runs)
    assert 0.90 <= mag <= 0.99 and 0.90 <= phase <= 0.99, (mag, phase)
    assert 0.90 <= step <= 0.99 and 0.90 <= pol <= 0.99, (step, pol)


def test_sandwich_covariance_is_the_textbook_one_for_white_errors_and_follows_coloured_ones():
    """OE fits of open-loop data: white errors -> lambda R^-1; coloured errors -> the Monte-Carlo spread."""
    from engines.estimate.uncertainty import sandwich_covariance
    from engines.estimate.uncertainty import _pe_gradient

    d = oe_data(0, 2000)
    est = OE(2, 2, 1).fit(d)
    e, psi = _pe_gradient(est, d.u, d.y)
    assert np.allclose(psi.T @ psi * est.details["lambda"] / (e @ e / (e.size - 4)),
                       np.linalg.inv(est.covariance) * est.details["lambda"], rtol=0.05)
    P = sandwich_covariance(psi, e)
    assert np.allclose(np.sqrt(np.diag(P)), est.std, rtol=0.15)
    # coloured errors (1 / (1 - 0.9 q^-1)): the textbook formula is far off, the sandwich is not
    th, sd_s, sd_t = [], [], []
    for s in range(40):
        rng = np.random.default_rng(s)
        u = rng.standard_normal(2000)
        y = lfilter(B0, A0, u) + lfilter([1], [1, -0.9], 0.3 * rng.standard_normal(2000))
        est = OE(2, 2, 1).fit(u, y)
        e, psi = _pe_gradient(est, u, y)
        th.append(est.parameters)
        sd_s.append(np.sqrt(np.diag(sandwich_covariance(psi, e))))
        sd_t.append(est.std)
    sd_mc = np.std(th, axis=0)
    assert np.all(np.abs(np.mean(sd_s, axis=0) / sd_mc - 1) < 0.3), np.mean(sd_s, axis=0) / sd_mc
    # measured: textbook / Monte Carlo 1.02, 0.98, 0.70, 0.59 (the denominator is too confident)
    assert np.any(np.abs(np.mean(sd_t, axis=0) / sd_mc - 1) > 0.35), np.mean(sd_t, axis=0) / sd_mc
    with pytest.raises(DataError, match="v must have shape"):
        sandwich_covariance(psi, e[:10])


def test_sandwich_covariance_names_the_shape_of_a_wrong_v():
    """The error names the shape given (it said "got ()" when v had the wrong size; found by mypy)."""
    from engines.estimate.uncertainty import sandwich_covariance

    psi = np.ones((50, 2)) + np.arange(100).reshape(50, 2)
    with pytest.raises(DataError, match=r"v must have shape .* like psi, got \(10, 3\)"):
        sandwich_covariance(psi, np.ones((10, 3)))
    assert sandwich_covariance(psi, np.ones((50, 1))).shape == (2, 2)  # (N, 1) is the (N,) channel


def test_two_stage_covariance_includes_the_stage_one_error():
    """The plant's standard deviations match the Monte-Carlo spread only with stage 1 propagated."""
    from engines.estimate.uncertainty import object_covariance

    th, sd, sd2 = [], [], []
    for s in range(40):
        est = closid.two_stage(cl_data(s, where="r1"), OE(2, 2, 1))
        th.append(est.parameters)
        sd.append(est.std)
        o = est.details["object_estimate"]  # stage 2 alone, coloured noise accounted for
        sd2.append(np.sqrt(np.diag(object_covariance(o, est.details["x"], est.details["z"]))))
    mc = np.std(th, axis=0)
    # measured: two-stage / Monte Carlo 1.02, 1.09, 0.94, 0.90; stage 2 alone 0.91, 1.69, 0.51, 0.56
    assert np.all(np.abs(np.mean(sd, axis=0) / mc - 1) < 0.2), np.mean(sd, axis=0) / mc
    assert np.any(np.abs(np.mean(sd2, axis=0) / mc - 1) > 0.35), np.mean(sd2, axis=0) / mc
    # an N4SID stage (not a polynomial PEM fit) keeps the stage-2 covariance
    est_n4 = closid.two_stage(cl_data(0, where="r1"), N4SID(2))
    assert np.array_equal(est_n4.covariance, est_n4.details["object_estimate"].covariance)


def test_closid_models_rebuilt_from_the_object_parameters():
    """model_of at the estimate's parameters is the CLOSID plant (before/after cancellation alike)."""
    C = lti.tf_q([0.3, -0.1], [1, -0.5], 1.0)
    d = simulate.closed_loop(G0, C, r2=simulate.prbs(800, nbits=8, seed=3), noise=0.1, seed=4)
    for est in (closid.indirect(d, C, ARMAX(3, 3, 3, 1)), closid.dual_youla(d, C, ARX(3, 3, 1)),
                closid.two_stage(d, OE(2, 2, 1)), closid.tailor_made(d, C, 2, 2, 1),
                closid.coprime(d, C, ARX(3, 3, 1)), closid.coprime(d, C, OE(3, 3, 1))):
        H = lti.freqresp(model_of(est, est.parameters), W)[0, 0]
        assert np.allclose(H, lti.freqresp(est.model, W)[0, 0], rtol=1e-6, atol=1e-9), est.method
        b = bode_bands(est, W)
        assert np.all(b.std_magnitude > 0) and np.all(np.isfinite(b.std_phase)), est.method
    with pytest.raises(DataError, match="no parameter covariance"):
        bode_bands(closid.spectral(d, C), W)


def test_band_width_shrinks_with_data_and_matches_the_spread():
    est = [ARX(2, 2, 1).fit(arx_data(s, 4000)) for s in range(40)]
    H = np.array([lti.freqresp(e.model, W)[0, 0] for e in est])
    sd_mc = np.std(np.abs(H), axis=0)
    sd_band = np.mean([bode_bands(e, W).std_magnitude for e in est], axis=0)
    assert np.all(np.abs(sd_band / sd_mc - 1) < 0.4), sd_band / sd_mc
    small = bode_bands(ARX(2, 2, 1).fit(arx_data(0, 400)), W).std_magnitude
    assert np.all(sd_band < small / 2)


def test_model_of_rebuilds_the_model():
    for est in (ARX(2, 2, 1).fit(arx_data(1)), OE(2, 2, 1).fit(oe_data(1)), N4SID(2).fit(oe_data(1))):
        H = lti.freqresp(model_of(est, est.parameters), W)
        assert np.allclose(H, lti.freqresp(est.model, W), rtol=1e-9, atol=1e-12)
    u = np.random.default_rng(2).standard_normal((500, 2))
    y = lfilter([0, 1.0], [1, -0.5], u[:, 0]) + lfilter([0, 0, -0.5], [1, -0.5], u[:, 1])
    est = ARX(1, [1, 2], [1, 1]).fit(u, y + 0.01 * np.random.default_rng(3).standard_normal(500))
    b = bode_bands(est, W)
    assert b.magnitude.shape == (1, 2, W.size) and np.all(b.magnitude_high >= b.magnitude)


def test_orttool_bands_are_the_linear_formula():
    d = oe_data(5, 600)
    est = orttool.fit(d, [0.6, 0.6], 4)
    b = bode_bands(est, W)
    # H = alpha_0 + sum alpha_k f_k: the Jacobian is [1, f_1, ..., f_n] (exactly linear)
    M = est.model
    F = lti.freqresp(control.ss(M.A, M.B, np.eye(M.nstates), np.zeros((M.nstates, 1)), M.dt), W)[:, 0, :]
    J = np.vstack([np.ones(W.size), F]).T  # (K, n+1) complex
    H = b.H
    Jm = np.real(np.conj(H)[:, None] * J) / np.abs(H)[:, None]
    sd = np.sqrt(np.einsum("fk,kl,fl->f", Jm, est.covariance, Jm))
    assert np.allclose(b.std_magnitude, sd, rtol=1e-4)


def test_no_covariance_or_unsupported_is_a_data_error():
    fd = FreqData(W, H0 * (1 + 0.01 * np.cos(5 * W)), Ts=1.0)
    est = freqid.fit_max(fd, 2, 2, d=1)   # a Chebyshev fit: no Gauss approximation
    with pytest.raises(DataError, match="no parameter covariance"):
        bode_bands(est, W)
    d = arx_data(0)
    with pytest.raises(DataError, match="confidence"):
        bode_bands(ARX(2, 2, 1).fit(d), W, confidence=1.0)
    with pytest.raises(DataError, match="omega"):
        bode_bands(ARX(2, 2, 1).fit(d), [-1.0])
    with pytest.raises(DataError, match="estimate must be"):
        step_bands(G0)
    with pytest.raises(DataError, match="theta has"):
        model_of(ARX(2, 2, 1).fit(d), [1.0, 2.0])


def test_mimo_arx_bands():
    """2x2 ARX: the model rebuilt from the parameters is the estimate; the bands cover the truth."""
    from engines.estimate.arx import left_mfd_ss
    A1 = np.array([[-0.5, 0.1], [0.0, -0.3]])
    Apm = np.stack([np.eye(2), A1], axis=2)
    Bpm = np.zeros((2, 2, 2))
    Bpm[:, :, 1] = [[1.0, 0.5], [0.2, 1.0]]
    G = left_mfd_ss(Apm, Bpm, 1.0)
    H = lti.freqresp(G, W)
    cover = []
    for s in range(60):
        rng = np.random.default_rng(s)
        u, e = rng.standard_normal((600, 2)), 0.3 * rng.standard_normal((600, 2))
        y = lti.lsim(G, u) + lti.lsim(left_mfd_ss(Apm, np.eye(2)[:, :, None], 1.0), e)
        est = ARX(1, 1, 1).fit(u, y)
        if s == 0:
            assert np.allclose(lti.freqresp(model_of(est, est.parameters), W), lti.freqresp(est.model, W))
        b = bode_bands(est, W)
        assert b.magnitude.shape == (2, 2, W.size)
        cover.append((b.magnitude_low <= np.abs(H)) & (np.abs(H) <= b.magnitude_high))
    assert 0.88 <= np.mean(cover) <= 0.99, np.mean(cover)


# --------------------------------------------------------------------------------------------
# residual test and compare
# --------------------------------------------------------------------------------------------
def test_residual_test_passes_white_and_fails_under_modelled():
    passes = [residual_test(ARX(2, 2, 1).fit(d), d).passed for d in (arx_data(s, 2000) for s in range(20))]
    # with 99 % tests on whiteness and independence, ~2 % of correct models fail
    assert np.mean(passes) >= 0.85
    d = arx_data(0, 2000)
    under = residual_test(ARX(1, 1, 1).fit(d), d)
    assert not under.white and not under.passed
    assert under.whiteness > under.whiteness_limit
    # OE of ARX-noise data: the plant is right (independent of u) but the errors are coloured
    oe = residual_test(OE(2, 2, 1).fit(d), d)
    assert oe.independent and not oe.white
    # a wrong plant: residuals correlated with the input
    wrong = residual_test(OE(1, 1, 1).fit(d), d)
    assert not wrong.independent
    # the reported bands are the white-noise band and the independence band
    assert np.isclose(under.bound_auto, 2.5758 / np.sqrt(2000), rtol=1e-4)
    assert under.r_ee[0] == 1.0 and under.r_eu.shape == (51,) and under.lags_cross[0] == -25


def test_residual_test_closed_loop_reports_the_reference():
    C = lti.tf_q([0.3, -0.1], [1, -0.5], 1.0)
    d = simulate.closed_loop(G0, C, r2=simulate.prbs(1500, nbits=8, seed=1), noise=0.3, seed=2)
    est = closid.indirect(d, C, ARMAX(3, 3, 3, 1))
    rt = residual_test(est, d, lags=20)
    assert rt.r_er is not None and rt.r_er.shape == (41,) and rt.bound_r > 0


def test_residual_test_mimo_shapes():
    from tests.test_subspace import _noisy
    u, y = _noisy(3, 3000)[4:]
    d = TimeData(u, y)
    rt = residual_test(N4SID(4).fit(d), d, lags=10)
    assert rt.r_ee.shape == (2, 11) and rt.r_eu.shape == (2, 2, 21) and rt.independence.shape == (2, 2)
    assert rt.passed


def test_compare_fits():
    d = oe_data(4, 500)
    a, o = ARX(2, 2, 1).fit(d), OE(2, 2, 1).fit(d)
    c = compare([a, o, G0], d)
    assert list(c.fit_simulated) == ["ARX", "OE", "model 3"]
    assert np.isclose(c.fit_simulated["OE"], nrmse_fit(d.y, lfilter(o.details["B"], o.details["F"], d.u)))
    assert np.isclose(c.fit_predicted["ARX"], nrmse_fit(d.y, d.y - (lfilter(a.details["A"], 1, d.y)
                                                                   - lfilter(a.details["B"], 1, d.u))))
    assert c.fit_predicted["model 3"] == c.fit_simulated["model 3"]
    # the ARX one-step prediction fits better than its simulation on OE data? no: both reported
    assert c.fit_simulated["OE"] >= c.fit_simulated["ARX"] - 1e-9
    unstable = compare({"u": lti.tf_q([0, 1.0], [1, -1.5], 1.0)}, d)
    assert unstable.fit_simulated["u"] is None and "diverges" in unstable.errors["u"]
    with pytest.raises(DataError, match="models is empty"):
        compare([], d)


# --------------------------------------------------------------------------------------------
# FREQID: Gauss approximation at the least-squares optimum
# --------------------------------------------------------------------------------------------
G2M = control.tf([1.0], [1, 0.2, 1]) + control.tf([0.5], [1, 0.3, 9])   # two lightly damped modes
W2M = np.logspace(-1, 1.2, 120)


def frf_data(seed, sigma=0.05, G=G2M, w=W2M, Ts=None):
    """Relative complex noise (what the default inverse weight assumes)."""
    rng = np.random.default_rng(seed)
    H = lti.freqresp(G, w)[0, 0]
    return FreqData(w, H * (1 + sigma * (rng.standard_normal(w.size) + 1j * rng.standard_normal(w.size))
                            / np.sqrt(2)), Ts=Ts)


def test_freqid_95_percent_bands_cover_the_truth_in_90_to_99_percent():
    """fit_ls of a noisy 2-mode FRF (continuous time, order 4/2): Bode and pole coverage."""
    w = W2M[::6]
    P2 = np.roots(np.polymul([1, 0.2, 1], [1, 0.3, 9]))
    # measured (100 runs): magnitude 0.936, phase 0.931, poles 0.920
    mag, phase, _, pol = _coverage(frf_data, lambda d: freqid.fit_ls(d, 4, 2), 100,
                                   true_H=lti.freqresp(G2M, w)[0, 0], true_step=None, true_poles=P2, omega=w)
    assert 0.90 <= mag <= 0.99 and 0.90 <= phase <= 0.99, (mag, phase)
    assert 0.90 <= pol <= 0.99, pol


def test_freqid_covariance_structure():
    """Free parameters = the fit's (a delay and a short numerator are constraints), the model is
    rebuilt from the modal parameters, and the MFD-parameter covariance matches the spread."""
    est = freqid.fit_ls(frf_data(0), 4, 2)
    m = est.details["modal"]
    assert m["n_free"] == 4 + 3 and est.covariance.shape == (7, 7)
    assert np.allclose(lti.freqresp(model_of(est, m["theta"]), W2M), lti.freqresp(est.model, W2M), rtol=1e-8)
    # discrete G0 = (q^-1 + 0.5 q^-2) / A0: delay 1, two numerator coefficients
    fits = [freqid.fit_ls(frf_data(s, 0.02, G0, W, 1.0), 2, 1) for s in range(60)]
    assert all(f.details["modal"]["n_free"] == 4 for f in fits)
    assert np.linalg.matrix_rank(fits[0].details["modal"]["covariance"], tol=1e-12) == 4
    th = np.array([f.parameters for f in fits])
    assert np.allclose(th.mean(axis=0), [1.0, 0.5, -1.5, 0.7], atol=0.05)
    ratio = np.mean([f.std for f in fits], axis=0) / th.std(axis=0)
    assert np.all(np.abs(ratio - 1) < 0.3), ratio
    sb = step_bands(fits[0], 30)
    assert np.all(sb.std[1:] > 0) and sb.std[0] < 1e-9 * sb.std[1:].max()  # no feedthrough: y(0) = 0 exactly
