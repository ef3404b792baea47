"""Plot builders of app/views: each returns a figure with the expected traces, and the numbers
in the traces are the ones computed independently from the transfer functions."""
import numpy as np
import plotly.graph_objects as go
import pytest

from engines.data import DataError, FreqData, TimeData
from engines.estimate import Estimate
from engines.lti import tf_q

import figures as views
from figures import freqid as vf, orttool as vo, robust as vr
from figures.closid import correlation, signals

TS = 0.1
G = tf_q([0, 0.5], [1, -0.9], TS)                # 0.5 q^-1 / (1 - 0.9 q^-1)
G2 = tf_q([0, 0.2, 0.1], [1, -1.2, 0.5], TS)
C = tf_q([0.8, -0.4], [1, -0.3], TS)             # (0.8 - 0.4 q^-1) / (1 - 0.3 q^-1)
MODELS = [("G", "#ff0000", G), ("G2", "#00aa00", G2)]


def _H(b, a, w):
    z1 = np.exp(-1j * w * TS)
    return np.polyval(np.asarray(b)[::-1], z1) / np.polyval(np.asarray(a)[::-1], z1)


def _loop_data(N=400, seed=1):
    rng = np.random.default_rng(seed)
    r1 = np.sign(np.sin(np.arange(N) / 15.0))
    r2 = rng.standard_normal(N) * 0.3
    from engines.lti import loop_ss, lsim
    Y = lsim(loop_ss(G, C), np.column_stack([r2, r1]))
    return TimeData(Y[:, 1], Y[:, 0], r1=r1, r2=r2, Ts=TS, name="loop")


def test_closed_loop_transfers_values():
    w = np.logspace(-2, np.log10(np.pi / TS), 50)
    fig = views.closed_loop_transfers(MODELS, C, omega=w)
    assert isinstance(fig, go.Figure)
    assert len(fig.data) == 8  # 2 models x 4 blocks
    g, c = _H([0, 0.5], [1, -0.9], w), _H([0.8, -0.4], [1, -0.3], w)
    S = 1 / (1 + c * g)
    expected = [np.abs(g * c * S), np.abs(g * S), np.abs(c * S), np.abs(S)]  # T, GS, CS, S
    for k in range(4):
        np.testing.assert_allclose(fig.data[k].y, expected[k], rtol=1e-9)
    assert fig.layout.uirevision == "cl-transfers"


def test_closed_loop_poles_are_roots_of_characteristic_polynomial():
    fig = views.closed_loop_poles(MODELS[:1], C)
    tr = [t for t in fig.data if t.mode == "markers"]
    assert len(tr) == 1 and "stable" in tr[0].name
    # A dc + B nc in q^-1: (1-0.9q)(1-0.3q) + 0.5q(0.8-0.4q)
    ac = np.polyadd(np.polymul([1, -0.9], [1, -0.3]), np.polymul([0, 0.5], [0.8, -0.4]))
    got = np.sort_complex(np.asarray(tr[0].x) + 1j * np.asarray(tr[0].y))
    np.testing.assert_allclose(got, np.sort_complex(np.roots(ac)), atol=1e-10)


def test_unstable_loop_is_flagged():
    fig = views.closed_loop_poles([("bad", None, G)], tf_q([5.0], [1.0], TS))
    assert "UNSTABLE" in [t for t in fig.data if t.mode == "markers"][0].name


def test_io_simulation_reproduces_noise_free_data():
    d = _loop_data()
    fig = views.io_simulation(MODELS[:1], C, d)
    # measured y, measured u, model y, model u
    assert len(fig.data) == 4
    np.testing.assert_allclose(fig.data[2].y, d.y, atol=1e-10)
    np.testing.assert_allclose(fig.data[3].y, d.u, atol=1e-10)


def test_correlation_true_model_zero_wrong_model_outside_band():
    d = _loop_data()
    res = correlation(G, C, d)
    assert np.max(np.abs(res["Ry"])) < 1e-10
    wrong = correlation(tf_q([0, 0.3], [1, -0.9], TS), C, d)
    assert np.max(np.abs(wrong["Ry"])) > 2 * wrong["band_y"]
    fig = views.correlation_test(MODELS, C, d, maxlag=10)
    assert len(fig.data) == 2 * 2 * 3  # models x rows x (curve + 2 band lines)
    assert len(fig.data[0].x) == 21


def test_closid_views_draw_the_engines_numbers():
    """Every CLOSID view plots what engines.evaluate returns for the same inputs."""
    from engines import evaluate
    d = _loop_data()
    w = np.logspace(-2, np.log10(np.pi / TS), 30)
    lm = evaluate.loop_magnitudes(G, C, w)
    fig = views.closed_loop_transfers(MODELS[:1], C, omega=w)
    for k, (i, j) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        np.testing.assert_array_equal(fig.data[k].y, lm.magnitude[i, j])
    p = evaluate.closed_loop_poles(G, C)
    tr = [t for t in views.closed_loop_poles(MODELS[:1], C).data if t.mode == "markers"][0]
    np.testing.assert_array_equal(np.asarray(tr.x) + 1j * np.asarray(tr.y), p)
    sim = evaluate.simulate_loop(G, C, d)
    fig = views.io_simulation(MODELS[:1], C, d)
    np.testing.assert_array_equal(fig.data[2].y, np.ravel(sim.y_hat))
    np.testing.assert_array_equal(fig.data[3].y, np.ravel(sim.u_hat))
    ct = evaluate.correlation_test(G2, C, d, maxlag=10)
    fig = views.correlation_test(MODELS[1:], C, d, maxlag=10)
    np.testing.assert_array_equal(fig.data[0].y, ct.R_yr)
    assert fig.data[1].y[0] == pytest.approx(ct.bound_yr)
    st = evaluate.step_responses(G, C, n=None)
    from engines.lti import loop_ss
    assert st.t.size == evaluate.response_length(loop_ss(G, C))   # n=None: five time constants
    fig = views.step_responses(MODELS[:1], C)
    for k, key in enumerate(("T", "GS", "CS", "S")):
        np.testing.assert_array_equal(fig.data[k].y, getattr(st, key))


def test_step_responses_final_values():
    fig = views.step_responses(MODELS[:1], C, n=400)
    assert len(fig.data) == 4
    g1, c1 = 0.5 / 0.1, 0.4 / 0.7  # static gains
    s1 = 1 / (1 + g1 * c1)
    for k, val in enumerate([g1 * c1 * s1, g1 * s1, c1 * s1, s1]):
        assert fig.data[k].y[-1] == pytest.approx(val, rel=1e-8)


def test_bode_values_and_data_overlay():
    w = np.logspace(-1, 1, 30)
    fd = FreqData(w, _H([0, 0.5], [1, -0.9], w), Ts=TS, name="meas")
    fig = views.bode(MODELS, omega=w, data=[("meas", None, fd)])
    assert len(fig.data) == 2 + 2 * 2
    assert fig.data[0].mode == "markers"
    np.testing.assert_allclose(fig.data[2].y, np.abs(_H([0, 0.5], [1, -0.9], w)), rtol=1e-10)
    ph = np.degrees(np.unwrap(np.angle(_H([0, 0.2, 0.1], [1, -1.2, 0.5], w))))
    np.testing.assert_allclose(fig.data[5].y, ph, atol=1e-8)
    with pytest.raises(DataError):
        views.bode([])


def test_bode_of_frequency_response_data():
    import control
    w = np.logspace(-1, 1, 20)
    frd = control.frd(_H([0, 0.5], [1, -0.9], w), w, TS)
    fig = views.bode([("spa", "#000000", frd)])
    np.testing.assert_allclose(fig.data[0].x, w)
    np.testing.assert_allclose(fig.data[0].y, np.abs(_H([0, 0.5], [1, -0.9], w)), rtol=1e-12)


def test_pole_zero():
    fig = views.pole_zero(MODELS[1:])
    poles, zeros = [t for t in fig.data if t.name.endswith("poles")], [t for t in fig.data if t.name.endswith("zeros")]
    got_p = np.sort_complex(np.asarray(poles[0].x) + 1j * np.asarray(poles[0].y))
    np.testing.assert_allclose(got_p, np.sort_complex(np.roots([1, -1.2, 0.5])), atol=1e-10)
    np.testing.assert_allclose(np.asarray(zeros[0].x) + 1j * np.asarray(zeros[0].y), [-0.5], atol=1e-10)
    assert any(t.name == "unit circle" for t in fig.data)


def test_impulse():
    fig = views.impulse(MODELS[:1], n=10)
    np.testing.assert_allclose(fig.data[0].y, [0] + [0.5 * 0.9 ** k for k in range(9)], atol=1e-12)


def test_data_views():
    d = _loop_data()
    fig = views.time_series([("loop", None, d)])
    assert [a.text for a in fig.layout.annotations] == ["r1", "r2", "u", "y"]
    assert len(fig.data) == 4
    np.testing.assert_allclose(fig.data[3].y, d.y)
    sp = views.spectra([("loop", None, d)])
    assert len(sp.data) == 4 and sp.layout.xaxis.type == "log"
    from engines import evaluate
    spec = evaluate.signal_spectra(d)
    for tr, nm in zip(sp.data, ("r1", "r2", "u", "y")):      # the engine's Welch densities, drawn
        np.testing.assert_array_equal(tr.x, spec[nm][0])
        np.testing.assert_array_equal(tr.y, spec[nm][1][:, 0])
    # the square wave r1 has much more power at low frequency than the white r2 at its peak
    with pytest.raises(DataError):
        views.time_series([("m", None, G)])


def test_signals_plot():
    fig = signals(np.arange(5.0), np.ones(5), Ts=0.5, x_name="r", z_name="y")
    assert len(fig.data) == 2
    np.testing.assert_allclose(fig.data[0].x, [0, 0.5, 1, 1.5, 2])


def test_freqid_weight_and_criterion():
    w = np.logspace(-1, 1, 20)
    W = FreqData(w, 1 / np.abs(_H([0, 0.5], [1, -0.9], w)), Ts=TS)
    fig = vf.weight(W, intervals=[(0.2, 0.5)])
    assert len(fig.data) == 1 and len(fig.layout.shapes) == 3  # band + 2 markers
    # on a log axis plotly places shapes in data units (issue 30 item 2: log10 drew them a decade
    # off) and annotations in log10 units
    band = fig.layout.shapes[0]
    assert (band.x0, band.x1) == pytest.approx((0.2, 0.5))
    assert [s.x0 for s in fig.layout.shapes[1:]] == pytest.approx([0.2, 0.5])
    assert fig.layout.annotations[0].x == pytest.approx(np.log10(0.2))
    c = vf.criterion([1.0, 0.1, 0.05])
    np.testing.assert_allclose(c.data[0].y, [1, 0.1, 0.05])
    assert c.layout.yaxis.type == "log"


def test_orttool_views():
    est = Estimate(model=G, method="orttool", parameters=np.array([1.0, 0.5, 0.1]),
                   covariance=np.diag([0.01, 0.04, 0.09]))
    fig = vo.coefficients(est)
    np.testing.assert_allclose(fig.data[0].error_y.array, [0.2, 0.4, 0.6])
    h = vo.hankel([3, 1, 0.1, 0.01], order=2)
    assert list(h.data[0].marker.color) == ["#1f77b4", "#1f77b4", "#c7c7c7", "#c7c7c7"]
    ic = vo.initial_conditions([0.01, 0.5, 0.99], selected=[1])
    np.testing.assert_allclose(ic.data[1].y, np.sqrt(1 - np.array([0.01, 0.5, 0.99]) ** 2))
    d = _loop_data()
    ol = TimeData(d.u, d.y, Ts=TS)
    sim = vo.simulation(MODELS[:1], ol)
    assert "fit 100.0 %" in sim.data[1].name
    pe = vo.prediction_error(MODELS[:1], ol)
    assert np.max(np.abs(pe.data[0].y)) < 1e-10
    # a wrong model: the views draw the engine's simulation and residual test
    from engines import evaluate
    sim = vo.simulation(MODELS[1:], ol)
    want = evaluate.prediction_error(G2, ol)
    np.testing.assert_array_equal(sim.data[1].y, np.ravel(want.y_hat))
    assert f"fit {float(want.fit):.1f} %" in sim.data[1].name
    pe = vo.prediction_error(MODELS[1:], ol, maxlag=10)
    r = evaluate.residual_test(Estimate(model=G2, method="model"), ol, lags=10)
    np.testing.assert_array_equal(pe.data[0].y, np.ravel(r.e))
    np.testing.assert_array_equal(pe.data[1].y, r.r_ee)
    np.testing.assert_array_equal(pe.data[2].y, r.r_eu)


def test_robust_views_draw_the_engines_ellipse_and_region():
    from engines import robust
    P = np.array([[0.04, 0.01], [0.01, 0.09]])
    ell = robust.Ellipsoid(center=np.array([2.0203, 0.9217]), P=P)
    fig = vr.uncertainty_ellipse(ell, others=[("θ̂₂", [2.0308, 1.2366])])
    assert len(fig.data) == 3
    outline = np.column_stack([fig.data[0].x, fig.data[0].y])
    np.testing.assert_allclose(outline[:-1], ell.boundary(200))  # the engine's boundary, closed
    d = outline - ell.center
    np.testing.assert_allclose(np.einsum("ki,ij,kj->k", d, np.linalg.inv(P), d), 1.0, rtol=1e-10)
    region = robust.DRegion(0.2, 0.7)
    dr = vr.d_region(region, boundary_poles=np.array([[0.5 + 0.1j, 0.5 - 0.1j]]), nominal=[0.76])
    assert [t.name for t in dr.data][1].startswith("∂D")
    assert len(dr.data) == 4
    z = np.asarray(dr.data[1].x) + 1j * np.asarray(dr.data[1].y)
    np.testing.assert_allclose(z[:-1], region.boundary(800, full=True))
    with pytest.raises(DataError):
        vr.uncertainty_ellipse(robust.Ellipsoid(center=np.zeros(3), P=np.eye(3)))


# --------------------------------------------------------------------------------------------
# MIMO matrix views (issue 14)
# --------------------------------------------------------------------------------------------
def _mimo_2x3():
    import control

    A = np.diag([-1.0, -5.0])
    B = np.array([[1.0, 0.0, 2.0], [0.0, 1.0, 1.0]])
    Cm = np.array([[1.0, 1.0], [0.0, 3.0]])
    return control.ss(A, B, Cm, np.zeros((2, 3)))


def test_bode_matrix_values_and_fit_titles():
    from engines.mimo import element_fit

    Gm = _mimo_2x3()
    w = np.logspace(-1, 2, 40)
    s = 1j * w
    # element (i, j) = sum_k C[i,k] B[k,j] / (s - a_k), computed here independently
    H = np.array([[1 / (s + 1), 1 / (s + 5), 2 / (s + 1) + 1 / (s + 5)],
                  [0 * s, 3 / (s + 5), 3 / (s + 5)]])
    fd = FreqData(w, H, name="meas")
    r = element_fit(fd, Gm)
    assert r.mcmillan == 2 and r.fit.shape == (2, 3)
    fig = vf.bode_matrix([("G", "#ff0000", Gm)], data=[("meas", None, fd)], fits={"G": r.fit},
                         mcmillan={"G": r.mcmillan})
    assert len(fig.data) == 12                        # 6 data + 6 model traces
    model_traces = [t for t in fig.data if t.mode == "lines"]
    for k, t in enumerate(model_traces):
        i, j = divmod(k, 3)
        np.testing.assert_allclose(t.y, np.abs(H[i, j]), rtol=1e-12, atol=1e-300)
    titles = [a.text for a in fig.layout.annotations]
    assert titles[0].startswith("G11 · fit 100.0 %") and len(titles) == 6
    assert "McMillan degree G: 2" in fig.layout.title.text.replace("<br>", " ")   # wrapped, not cut
    assert vf.is_mimo([Gm]) and vf.is_mimo([fd]) and not vf.is_mimo([G])
    with pytest.raises(DataError, match="one size"):
        vf.bode_matrix([("G", "#ff0000", Gm)], data=[("x", None, FreqData(w, H[0, 0]))])


def test_pole_zero_matrix_per_element():
    fig = vf.pole_zero_matrix([("G", "#ff0000", _mimo_2x3())])
    poles = [t for t in fig.data if t.name == "G poles"]
    assert len(poles) == 6
    np.testing.assert_allclose(poles[0].x, [-1.0])              # G11 = 1/(s+1)
    assert len(poles[3].x) == 0                                # G21 = 0: no poles
    np.testing.assert_allclose(np.sort(poles[2].x), [-5.0, -1.0])
    zeros = [t for t in fig.data if t.name == "G zeros"]
    np.testing.assert_allclose(zeros[2].x, [-11.0 / 3.0])       # (3s + 11)/((s+1)(s+5))


def test_views_of_an_order_100_fit():
    """Bode and pole-zero views draw an order-100 FREQID model (modal state space) with finite
    numbers, and the Bode magnitude is the fitted response."""
    from engines.freqid import fit_ls
    from engines.lti import freqresp

    rng = np.random.default_rng(5)
    f = np.geomspace(1.0, 1000.0, 1000)
    npair = 50
    wn = 2 * np.pi * np.geomspace(1.5, 800.0, npair)
    z = rng.uniform(0.005, 0.05, npair)
    p = -z * wn + 1j * wn * np.sqrt(1 - z ** 2)
    r = (rng.normal(size=npair) + 1j * rng.normal(size=npair)) * wn * z
    s = 2j * np.pi * f
    H = (r / (s[:, None] - p) + np.conj(r) / (s[:, None] - np.conj(p))).sum(1) + 0.1
    fd = FreqData(2 * np.pi * f, H)
    est = fit_ls(fd, 100, 100, weight="none")
    assert est.model.nstates == 100
    fig = views.bode([("fit", "#ff0000", est.model)], omega=fd.omega, data=[("data", None, fd)])
    mag = next(t for t in fig.data if t.name == "fit" and t.mode == "lines")
    np.testing.assert_allclose(mag.y, np.abs(H), rtol=1e-6)
    pz = views.pole_zero([("fit", "#ff0000", est.model)])
    poles = next(t for t in pz.data if t.name == "fit poles")
    assert len(poles.x) == 100 and np.all(np.isfinite(poles.x)) and np.all(np.asarray(poles.x) < 0)
    np.testing.assert_allclose(np.sort(np.abs(np.asarray(poles.x) + 1j * np.asarray(poles.y))),
                               np.sort(np.abs(np.concatenate([p, np.conj(p)]))), rtol=1e-6)
    assert np.allclose(freqresp(est.model, fd.omega)[0, 0], H, rtol=1e-6)


def test_rst_controller_views_draw_the_2dof_loop_and_label_it():
    from engines import evaluate
    from engines.robust import RST

    G = tf_q([0, 0.5, 0.2], [1, -1.2, 0.5], 1.0)
    K = RST([1, -0.5], [0.4, -0.1], [0.15])
    C = K.to_lti(1.0)
    steps = views.step_responses([("G", "#1f77b4", G)], C, n=40, rst=K)
    rr = evaluate.rst_responses(G, K, n=40)
    by_meta = {t.meta: t for t in steps.data}
    ry = next(t for m, t in by_meta.items() if m.startswith("r → y (T/R 2-DOF)"))
    ru = next(t for m, t in by_meta.items() if m.startswith("r → u (T/R 2-DOF)"))
    np.testing.assert_allclose(ry.y, rr.ry)
    np.testing.assert_allclose(ru.y, rr.ru)
    np.testing.assert_allclose(by_meta["T: r2 → y"].y, rr.feedback.T)   # the S/R blocks stay
    titles = [a.text for a in steps.layout.annotations]
    assert "T: r2 → y (S/R feedback)" in titles and any(t.startswith("r → u (T/R 2-DOF)") for t in titles)
    w = np.logspace(-2, np.log10(np.pi), 50)
    mags = views.closed_loop_transfers([("G", "#1f77b4", G)], C, omega=w, rst=K)
    dotted = [t for t in mags.data if t.line.dash == "dot"]
    rm = evaluate.rst_responses(G, K, n=2, omega=w)
    np.testing.assert_allclose(dotted[0].y, rm.magnitude_ry)
    np.testing.assert_allclose(dotted[1].y, rm.magnitude_ru)
    # without an RST controller the views are the four transfers only
    assert len(views.step_responses([("G", "#1f77b4", G)], C, n=40).data) == 4
