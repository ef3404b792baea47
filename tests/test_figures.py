"""The public figures (issue 29): each view takes engine objects or board items and draws the
engine's numbers; the desk's evaluation panel (figures.view) gives the same figure."""
from __future__ import annotations

import inspect

import numpy as np
import pytest

import figures
from boards import Session
from engines.data import DataError
from engines.estimate import ARX, OE, ARMAX
from engines.estimate.uncertainty import bode_bands, pole_ellipses
from engines.estimate.validation import compare, residual_test
from engines.lti import tf_q
from engines.robust import RST
from engines.simulate import open_loop, prbs

G0 = tf_q([0, 0.5, 0.2], [1, -1.2, 0.5], 1.0)


@pytest.fixture(scope="module")
def fitted():
    d = open_loop(G0, prbs(600, seed=1), noise=0.05, seed=2, name="open loop")
    v = open_loop(G0, prbs(400, seed=3), noise=0.05, seed=4, name="validation")
    return d, v


def _traces(fig, name):
    return [t for t in fig.data if t.name == name]


def test_bode_of_an_estimate_draws_its_response_and_band(fitted):
    d, _v = fitted
    est = OE(2, 2, 1).fit(d)
    fig = figures.bode(est, bands=True)
    mag, ph = _traces(fig, "OE")
    w = np.asarray(mag.x)
    H = np.asarray(est.model(np.exp(1j * w * est.model.dt)))
    np.testing.assert_allclose(mag.y, np.abs(H), rtol=1e-9)
    b = bode_bands(est, omega=w, confidence=0.95)
    band = _traces(fig, "OE bounds")[0]
    n = w.size
    np.testing.assert_allclose(band.y[:n], b.magnitude_high, rtol=1e-9)
    np.testing.assert_allclose(band.y[n:], b.magnitude_low[::-1], rtol=1e-9)
    assert "95 %" in fig.layout.title.text
    plain = figures.bode(est)
    assert not _traces(plain, "OE bounds")        # bands only when asked


def test_two_estimates_of_one_method_get_two_labels_and_a_tuple_keeps_its_label(fitted):
    d, _v = fitted
    a, b = ARX(2, 2, 1).fit(d), ARX(3, 3, 1).fit(d)
    names = {t.name for t in figures.bode([a, b]).data}
    assert {"ARX", "ARX 2"} <= names
    assert "mine" in {t.name for t in figures.bode(("mine", "#000000", a)).data}


def test_pole_zero_ellipses_are_the_engines(fitted):
    d, _v = fitted
    est = ARMAX(2, 2, 1, 1).fit(d)
    fig = figures.pole_zero(est, ellipses=True, confidence=0.9)
    pe = pole_ellipses(est, confidence=0.9)
    drawn = [t for t in fig.data if (t.name or "").endswith("90 % regions")]
    assert len(drawn) == pe.poles.size
    np.testing.assert_allclose(drawn[0].x, pe.ellipses[0][0])
    np.testing.assert_allclose(drawn[0].y, pe.ellipses[0][1])
    assert not [t for t in figures.pole_zero(est).data if "regions" in (t.name or "")]


def test_residual_test_and_compare_draw_the_engines_numbers(fitted):
    d, v = fitted
    est = OE(2, 2, 1).fit(d)
    fig = figures.residual_test(est, v)
    rt = residual_test(est, v)
    bars = [t for t in fig.data if t.type == "bar"]
    np.testing.assert_allclose(bars[0].y, np.atleast_2d(rt.r_ee)[0][1:])
    cmp = compare({"OE": est}, v)
    fig = figures.compare(est, v)
    sim = next(t for t in fig.data if (t.name or "").startswith("OE"))
    np.testing.assert_allclose(sim.y, np.asarray(cmp.simulated["OE"]).ravel())
    with pytest.raises(DataError, match="no estimate"):
        figures.residual_test(("imported", None, G0), v)   # an LTI has no residuals


def test_board_items_give_the_same_figures_as_engine_objects():
    s = Session.demo()
    s.disable_autosave()
    m = s.identify_closid("two_stage", structure={"structure": "ARX", "na": 2, "nb": 2, "nk": 1}, name="ts")
    c = s.find(s.slots["current_controller"])
    dat = s.find(s.slots["working_data"])
    est = m.estimate
    for k in figures.EVALUATION_VIEWS:
        by_item = figures.view(k, m, c, dat, bands=True)
        by_engine = figures.view(k, ("ts", m.color, est), c.controller if c.is_rst else c.lti, dat.data, bands=True)
        a, b = by_item.data, by_engine.data
        assert len(a) == len(b) and len(a) > 0, k
        for ta, tb in zip(a, b):
            assert ta.name == tb.name, k
            for key in ("x", "y"):
                xa, xb = getattr(ta, key, None), getattr(tb, key, None)
                if xa is not None and np.asarray(xa).dtype.kind in "fi":
                    np.testing.assert_allclose(np.asarray(xa, float), np.asarray(xb, float), rtol=1e-12,
                                               err_msg=f"{k} {ta.name}")


def test_rst_controller_gives_the_2dof_views():
    K = RST([1, -0.5], [0.4, -0.1], [0.15])
    fig = figures.step_responses(("G", None, G0), K, n=40)
    assert any((t.meta or "").startswith("r → y (T/R 2-DOF)") for t in fig.data)
    lti_only = figures.step_responses(("G", None, G0), K.to_lti(1.0), n=40)
    assert not any((t.meta or "").startswith("r → y (T/R 2-DOF)") for t in lti_only.data)
    with pytest.raises(DataError, match="controller"):
        figures.closed_loop_poles(("G", None, G0), None)


def test_scan_hankel_coefficients_and_data_views(fitted):
    d, _v = fitted
    from engines import orttool
    from engines.estimate.select import scan
    from engines.reduce import hankel_singular_values

    sc = scan(d, "arx", na=[1, 2], nb=[1, 2], nk=[1])
    a, b = figures.scan(sc), figures.scan(sc.plot_data())
    assert [(t.name, list(t.y)) for t in a.data] == [(t.name, list(t.y)) for t in b.data]
    est = orttool.fit(d, poles=[0.7], n=4)
    bars = figures.hankel(est).data[0]
    np.testing.assert_allclose(bars.y, hankel_singular_values(est.model))
    coef = figures.coefficients(est)
    assert coef.data and np.all(np.isfinite(coef.data[0].y))
    ts = figures.time_series(d)
    assert ts.data[0].name and len(ts.data) >= 2
    with pytest.raises(DataError, match="data"):
        figures.time_series(object())
    with pytest.raises(DataError, match="key"):
        figures.view("nope", [])


def test_a_model_whose_loop_is_unstable_keeps_the_view_for_the_others(fitted):
    # the i/o simulation and the correlation test with five models: one unstable loop used to take
    # the whole view away ("the loop simulation diverged"); now it is a legend entry saying why
    from engines.simulate import closed_loop

    C = tf_q([0.4], [1.0], 1.0)                          # a gain: stable with G0, unstable with 20 G0
    d = closed_loop(G0, C, r1=prbs(300, seed=5), noise=0.01, seed=6)
    bad = tf_q([0, 10.0, 4.0], [1, -1.2, 0.5], 1.0)
    for view in (figures.io_simulation, figures.correlation_test):
        fig = view([("good", None, G0), ("bad", None, bad)], C, d)
        names = [t.name for t in fig.data]
        assert "good" in names and any(n.startswith("bad (not drawn: ") for n in names), names
        with pytest.raises(DataError, match="'bad'"):
            view([("bad", None, bad)], C, d)


def test_every_public_figure_function_has_an_examples_section():
    # issue 29: the public API is documented by running examples (collected by --doctest-modules)
    funcs = {name: getattr(figures, name) for name in figures.__all__ if inspect.isfunction(getattr(figures, name))}
    assert len(funcs) > 30          # the check must see the functions, not an empty list
    missing = [name for name, f in funcs.items() if "Examples\n" not in inspect.cleandoc(f.__doc__ or "")
               or ">>> " not in (f.__doc__ or "")]
    assert not missing, f"no Examples section with a doctest in the docstring of: {', '.join(missing)}"
