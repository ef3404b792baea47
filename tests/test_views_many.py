"""The views with several models (issue 30 items 3, 11, 4): compare of unstable models, one branch
for every phase curve, and plots that keep their height whatever the legend holds."""
import control
import numpy as np
import pytest

from engines.estimate import ARX, OE

import figures as views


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
    from figures.common import PHASE_LOW, phase_deg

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


# ---------------------------------------------------------------------------------------------
# item 4: the plot area keeps its height whatever the legend holds
# ---------------------------------------------------------------------------------------------
MIN_ROW_PX = 120       # px of plot area per subplot row, at the panel's width
TICKS_PX = 18          # px of a row of x tick labels under a subplot
SUBTITLE_PX = 14       # px per line of a subplot title (11 px font)


def _cycle(ms, n):
    """n curves (label, color, model) cycling through the models, each with its own long label."""
    return [(f"{ms[k % len(ms)].name}" + (f" #{k // len(ms) + 1}" if k >= len(ms) else ""),
             ms[k % len(ms)].color, ms[k % len(ms)].model) for k in range(n)]


def _evaluation_views(s, ms, n):
    """Every SISO evaluation view of the panel (and the 2-DOF variants) for n maglev curves."""
    from engines import evaluate
    from engines.estimate.validation import compare, residual_test
    from engines.robust import RST

    C = s.find(s.slots["current_controller"]).lti
    d = s.find(s.slots["working_data"]).data
    loop_ok = [m for m in ms if evaluate.loop_is_stable(m.model, C)]   # the simulation views need these
    cur, ok = _cycle(ms, n), _cycle(loop_ok, n)
    K = RST([1, -0.5], [0.4, -0.1], [0.15])    # a 2-DOF controller: the third row of views 1 and 5
    Kd = K.to_lti(d.Ts)
    ests = {lab: next(m for m in ms if m.model is G).estimate for lab, _, G in cur}
    return {
        "cl_transfers": views.closed_loop_transfers(cur, C),
        "cl_transfers_rst": views.closed_loop_transfers(cur, Kd, rst=K),
        "cl_poles": views.closed_loop_poles(cur, C),
        "io_sim": views.io_simulation(ok, C, d),
        "corr": views.correlation_test(ok, C, d),
        "steps": views.step_responses(cur, C),
        "steps_rst": views.step_responses(cur, Kd, rst=K),
        "bode": views.bode(cur, title="Bode diagram (models and frequency data)"),
        "pz": views.pole_zero(cur),
        "resid": views.selection.residual_tests([(lab, col, residual_test(ests[lab], d)) for lab, col, _ in cur]),
        "compare": views.selection.comparison(compare(ests, d), title="Compare on 'maglev experiment': "
                                                                      "measured and simulated outputs"),
    }


def _plot_rows_px(fig):
    """px of each subplot row's plot area: the layout's height less its margins, times the y domains."""
    from figures.common import figure_aspect

    H = fig.layout.height
    # what viser gives the figure in the evaluation panel (aspect at least 0.7, the width 530 px)
    assert figure_aspect(fig, 0.7, 530, 0.7) * 530 >= H - 1e-6
    inner = H - fig.layout.margin.t - fig.layout.margin.b
    doms = sorted({tuple(fig.layout[k].domain) for k in fig.layout if k.startswith("yaxis") and fig.layout[k].domain},
                  reverse=True) or [(0.0, 1.0)]
    return inner, [inner * (d1 - d0) for d0, d1 in doms], doms


@pytest.mark.parametrize("n", [1, 5, 10])
def test_every_evaluation_view_keeps_its_plot_area_with_n_models(maglev, n):
    from figures.common import LEGEND_ROW, MARGIN

    s, ms = maglev
    for key, fig in _evaluation_views(s, ms, n).items():
        inner, rows, doms = _plot_rows_px(fig)
        assert min(rows) >= MIN_ROW_PX, (key, n, rows)
        # the legend sits in the bottom margin, below the x axis' title: never on the plot area
        lg = fig.layout.legend
        assert (lg.yref, lg.y, lg.yanchor, lg.orientation) == ("container", 0, "bottom", "h"), key
        entries = [t for t in fig.data if t.showlegend is not False and t.name]
        if len(entries) >= 2:
            # at least one row per block of entries packed two per row, and no fewer than the groups need
            groups = {}
            for t in entries:
                groups[t.legendgroup or id(t)] = groups.get(t.legendgroup or id(t), 0) + 1
            need = LEGEND_ROW * max(groups.values()) * -(-len(groups) // 2)
            assert fig.layout.margin.b >= MARGIN["b"] + need, (key, n, fig.layout.margin.b, need)
        # subplot titles: on top of their subplot, clear of the tick labels of the one above
        tops = {round(d1, 6): d0 for d0, d1 in doms}
        for a in fig.layout.annotations:
            if a.yanchor != "bottom" or a.yref != "paper" or round(a.y, 6) not in tops or a.y >= 0.999:
                continue
            above = min((d0 for d0, d1 in doms if d0 > a.y + 1e-9), default=None)
            if above is None:
                continue
            gap = inner * (above - a.y)
            lines = str(a.text).count("<br>") + 1
            shared = fig.layout.xaxis.matches is not None or any(
                fig.layout[k].matches for k in fig.layout if k.startswith("xaxis"))
            assert gap >= SUBTITLE_PX * lines + (0 if shared else TICKS_PX), (key, a.text, gap)


def test_sk_iteration_ticks_do_not_overprint():
    fig = views.freqid.criterion(np.geomspace(10, 0.1, 43))
    ax = fig.layout.xaxis
    assert 43 / ax.dtick <= 12 and ax.dtick in (5, 10)
    assert views.freqid.criterion(np.geomspace(10, 0.1, 8)).layout.xaxis.dtick == 1


def test_narrow_log_axes_have_full_tick_labels():
    # the max-amplitude criterion: J changes in its fourth digit; plotly's "D2" ticks drew no label
    fig = views.freqid.criterion(np.linspace(1.2295, 1.2281, 12), title="max-amplitude iterations: J")
    ya = fig.layout.yaxis
    assert ya.type == "log" and ya.tickmode == "array" and len(ya.tickvals) >= 2
    assert all(1.2281 <= v <= 1.2295 for v in ya.tickvals) and len(set(ya.ticktext)) == len(ya.ticktext)
    assert all(t.startswith("1.22") for t in ya.ticktext)
    # a decade: 1-2-5 values written in full, never bare digits
    fig = views.freqid.criterion(np.geomspace(0.5, 0.05, 6))
    assert list(fig.layout.yaxis.ticktext) == ["0.05", "0.1", "0.2", "0.5"]
    fig = views.freqid.criterion(np.geomspace(9e-5, 2e-5, 6))
    assert all("10⁻⁵" in t for t in fig.layout.yaxis.ticktext)
    # a wide axis keeps one labelled power of ten per decade
    bode = views.bode([("m", None, control.tf([1], [1, 1]))], omega=np.logspace(-2, 2, 50))
    assert bode.layout.xaxis.dtick == 1 and bode.layout.xaxis.exponentformat == "power"


def test_long_titles_wrap_instead_of_being_cut():
    from figures.common import MARGIN, TITLE_CHARS, TITLE_LINE

    G = control.ss([[0.5, 0], [0, 0.3]], np.eye(2), np.eye(2), np.zeros((2, 2)), 0.1)
    fig = views.freqid.bode_matrix([("freqid LS 6/6 on wafer stepper 3x3", None, G)],
                                   mcmillan={"freqid LS 6/6 on wafer stepper 3x3": 18})
    lines = fig.layout.title.text.split("<br>")
    assert len(lines) >= 2 and all(len(ln) <= TITLE_CHARS for ln in lines)
    assert "McMillan degree freqid LS 6/6 on wafer stepper 3x3: 18" in " ".join(lines)
    assert fig.layout.margin.t >= MARGIN["t"] + TITLE_LINE * (len(lines) - 1)


def test_2dof_subplot_titles_fit_their_columns():
    from engines.lti import tf_q
    from engines.robust import RST

    K = RST([1, -0.5], [0.4, -0.1], [0.15])
    G = tf_q([0, 0.5, 0.2], [1, -1.2, 0.5], 1.0)
    for fig in (views.closed_loop_transfers([("G", None, G)], K.to_lti(1.0), rst=K),
                views.step_responses([("G", None, G)], K.to_lti(1.0), n=20, rst=K)):
        col_px = 490 * (fig.layout.xaxis.domain[1] - fig.layout.xaxis.domain[0])
        for a in fig.layout.annotations:
            assert a.font.size <= 11
            # 11 px font: at most ≈ 5.5 px per character
            assert max(len(ln) for ln in a.text.split("<br>")) * 5.5 <= col_px, (a.text, col_px)


def test_mimo_matrix_views_keep_their_plot_area():
    from boards import Session

    s = Session.demo()
    d, c = s.data.by_name("MIMO loop"), s.controllers.by_name("MIMO PI controller")
    ms = [s.identify_closid("dual_youla", data_id=d.id, controller_id=c.id, structure=ARX(3, 3, 1)),
          s.identify_closid("two_stage", data_id=d.id, controller_id=c.id, structure=ARX(2, 2, 1))]
    cur = [(m.name, m.color, m.model) for m in ms]
    for fig in (views.closed_loop_transfers(cur, c.lti), views.freqid.bode_matrix(cur),
                views.freqid.pole_zero_matrix(cur)):
        _, rows, _ = _plot_rows_px(fig)
        assert min(rows) >= MIN_ROW_PX, (fig.layout.title.text, rows)
        # the columns leave room for the y tick labels of the next one ("10⁻⁴" at 11 px: ≈ 25 px)
        xs = sorted({tuple(fig.layout[k].domain) for k in fig.layout if k.startswith("xaxis")})
        gaps = [(b0 - a1) * (490 - 93) for (a0, a1), (b0, b1) in zip(xs, xs[1:])]
        assert min(gaps) >= 28, gaps
