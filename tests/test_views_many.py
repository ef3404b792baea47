"""The views with several models (issue 30 items 3, 11, 4): compare of unstable models, one branch
for every phase curve, and plots that keep their height whatever the legend holds."""
import control
import numpy as np
import pytest

from engines.estimate import ARX, OE

from app import views


@pytest.fixture(scope="module")
def maglev():
    """The demo session with five CLOSID models of the maglev (unstable plant: four are unstable)."""
    from boards import Session

    s = Session.demo()
    ms = [s.identify_closid("two_stage", structure=OE(2, 3, 1)),
          s.identify_closid("indirect", structure=ARX(3, 3, 1)),
          s.identify_closid("tailor_made", nb=2, nf=3),
          s.identify_closid("coprime", structure=ARX(3, 3, 1)),
          s.identify_closid("dual_youla", structure=ARX(3, 3, 1))]
    return s, ms


# ---------------------------------------------------------------------------------------------
# item 3: compare shows unstable models with their one-step prediction
# ---------------------------------------------------------------------------------------------
def test_compare_draws_every_maglev_model_unstable_ones_by_their_prediction(maglev):
    from engines.lti import is_stable

    s, ms = maglev
    assert sum(not is_stable(m.model) for m in ms) >= 3
    cmp = s.compare_models([m.id for m in ms], data_id=s.slots["working_data"])
    fig = views.selection.comparison(cmp)
    names = [t.name for t in fig.data if t.showlegend is not False]
    for m in ms:
        entry = [n for n in names if n.startswith(m.name)]
        assert len(entry) == 1, (m.name, names)
        if not is_stable(m.model):
            assert "(1-step prediction: unstable model)" in entry[0] and "fit" in entry[0]
            tr = next(t for t in fig.data if t.name == entry[0])
            assert np.all(np.isfinite(tr.y)) and np.ptp(tr.y) > 0
            # the prediction follows the measurement (a diverging curve would not)
            assert cmp.fit_predicted[m.name] > 50
            assert "one-step prediction is shown" in cmp.errors[m.name]


def test_compare_unstable_mimo_models_by_their_prediction():
    from boards import Session
    from engines.lti import is_stable

    s = Session.demo()
    d, c = s.data.by_name("MIMO loop"), s.controllers.by_name("MIMO PI controller")
    ms = [s.identify_closid("dual_youla", data_id=d.id, controller_id=c.id, structure=ARX(3, 3, 1)),
          s.identify_closid("two_stage", data_id=d.id, controller_id=c.id, structure=ARX(2, 2, 1))]
    assert not any(is_stable(m.model) for m in ms)
    cmp = s.compare_models([m.id for m in ms], data_id=d.id)
    fig = views.selection.comparison(cmp)
    names = [t.name for t in fig.data]
    for m in ms:
        assert any(n.startswith(m.name) and "1-step prediction: unstable model" in n for n in names), names
        assert cmp.predicted[m.name].shape == d.data.y.shape and cmp.fit_predicted[m.name] > 50


def test_unstable_prediction_siso_is_exact_on_noise_free_data():
    from engines.estimate.validation import unstable_prediction
    from engines.lti import tf_q
    from scipy.signal import lfilter

    u = np.random.default_rng(1).standard_normal((200, 1))
    y = lfilter([0, 0.3, 0.1], [1, -2.1, 1.0], u[:, 0])[:, None]    # poles 1.43, 0.67: y grows to 1e30
    yp = unstable_prediction(tf_q([0, 0.3, 0.1], [1, -2.1, 1.0], 1.0), u, y)
    np.testing.assert_allclose(yp, y, rtol=1e-9, atol=1e-9 * np.abs(y).max())


def test_compare_names_a_model_it_cannot_draw():
    from engines.estimate.validation import Comparison

    t = np.arange(5.0)
    cmp = Comparison(t, t, {"bad": None}, {"bad": None}, {"bad": None}, {"bad": None}, {"bad": "it diverges"})
    fig = views.selection.comparison(cmp)
    assert any(t.name == "bad: not shown (it diverges)" for t in fig.data)
    assert any("bad" in a.text for a in fig.layout.annotations)


# ---------------------------------------------------------------------------------------------
# item 11: one phase branch for every curve
# ---------------------------------------------------------------------------------------------
def _phases(fig):
    return {t.name: np.asarray(t.y) for t in fig.data if t.yaxis == "y2"}


def test_phase_branch_rule_at_the_lowest_frequency():
    from app.views.common import PHASE_LOW, phase_deg

    for deg in (-224.0, -180.5, -179.5, 0.0, 90.0, 134.0, 179.5, 180.0, 300.0):
        ph = phase_deg(np.exp(1j * np.radians([deg, deg - 30.0, deg - 60.0])))
        assert PHASE_LOW < ph[0] <= PHASE_LOW + 360 and np.isclose((ph[0] - deg) % 360, 0, atol=1e-9)
        np.testing.assert_allclose(np.diff(ph), -30.0, atol=1e-9)     # unwrapped


def test_equal_models_on_both_sides_of_180_degrees_overlay():
    # 1/(s^2 - 1) (the maglev's pole pair) is real and negative on the jω axis: a zero at ±1e5
    # puts np.angle at +180° - ... for one and -180° + ... for the other, equal to 0.01°
    a = control.tf([1e-5, 1], [1, 0, -1])
    b = control.tf([-1e-5, 1], [1, 0, -1])
    w = np.logspace(-2, 2, 100)
    ph = _phases(views.bode([("a", None, a), ("b", None, b)], omega=w))
    assert np.max(np.abs(ph["a"] - ph["b"])) < 1.0


def test_maglev_models_phases_on_one_branch(maglev):
    """The five maglev models start near -180°; before, two-stage and tailor-made ran near +180°."""
    _, ms = maglev
    ph = _phases(views.bode(ms))
    first = np.array([ph[m.name][0] for m in ms])
    assert np.ptp(first) < 10.0, first
    two, tm = ph[ms[0].name], ph[ms[2].name]
    n = len(two) // 2
    assert np.max(np.abs(two[:n] - tm[:n])) < 45.0
