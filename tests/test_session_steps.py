"""Issue 26 item 3: the steps that ran in the app outside the session.

* the frequency grid of the views comes from ``engines.evaluate.frequency_grid``;
* ORTTOOL's ±3σ bounds come from ``engines.orttool.magnitude_bounds`` (a DataError is shown, a
  bug propagates: no silent ``except Exception``);
* ORTTOOL's ARX proposal: a pure engine call, and a step that uses the proposed poles asks the
  session for them (``orttool_basis_poles("arx", ...)``: journaled, replayed, undone);
* FREQID's MIMO element fit is computed by the fit action (``Session.fit_freqid``) and kept in the
  estimate's details (journaled, replayed, undone with the fit);
* CLOSID's step 1 is ``Session.closid_signals``: one session call, and (an analysis) no journal
  line, log line or undo step.
"""
import control
import numpy as np
import pytest

from boards import Session
from engines.data import DataError, FreqData, TimeData
from tests.test_app import demo_bytes, mock_ui  # noqa: F401  (fixtures)
from tests.test_script import assert_same_session


@pytest.fixture
def ui(mock_ui):
    """A client UI on the demo session without a browser (tests/test_app.py)."""
    return mock_ui


def _replayed(s):
    """The session rebuilt by running its exported script (in this process)."""
    ns = {"__name__": "replayed_script"}
    exec(compile(s.to_script(), "replay.py", "exec"), ns)  # noqa: S102  (our own generated script)
    return ns["s"]


def _ops(s):
    return [e.op for e in s.journal]


# -- the frequency grid ----------------------------------------------------------------------------------
def test_frequency_grid_joins_the_data_band_and_the_models_and_clips_at_nyquist():
    from engines.evaluate import default_omega, frequency_grid

    from figures.common import frequency_grid as view_grid

    Gd = control.tf([0.5], [1, -0.5], 0.1)
    Gc = control.tf([1.0], [1.0, 1.0])
    fd = FreqData(np.logspace(-1, 3, 50), np.ones(50))
    # the measured band, clipped at the discrete model's Nyquist frequency (pi / 0.1)
    w = frequency_grid([Gd, fd], n=80)
    assert w.size == 80 and np.all(np.diff(w) > 0)
    assert w[-1] == pytest.approx(np.pi / 0.1) and w[0] == pytest.approx(np.pi / 0.1 / 1000)
    # a continuous model alone: its default grid; with data: the union of both bands
    np.testing.assert_allclose(frequency_grid([Gc]), default_omega([Gc]))
    w = frequency_grid([Gc, fd])
    assert w[0] == pytest.approx(0.1) and w[-1] == pytest.approx(1000.0)
    # data alone (a FreqData or an FRD), at least a decade, and the empty fallback
    frd = control.frd(np.ones(5), [2.0, 3.0, 4.0, 5.0, 6.0])
    w = frequency_grid([frd])
    assert w[0] == pytest.approx(2.0) and w[-1] == pytest.approx(20.0)
    np.testing.assert_allclose(frequency_grid([], n=7), np.logspace(-3, np.log10(np.pi), 7))
    # an Estimate counts as its model; the views' helper is the engine's
    from engines.estimate import Estimate

    np.testing.assert_allclose(frequency_grid([Estimate(model=Gd, method="x")]), frequency_grid([Gd]))
    np.testing.assert_array_equal(view_grid([Gd, fd], n=33), frequency_grid([Gd, fd], n=33))
    with pytest.raises(DataError, match="n"):
        frequency_grid([Gd], n=1)


# -- ORTTOOL: the ±3σ bounds ------------------------------------------------------------------------------
def _orttool_estimate():
    from engines.orttool import fit

    u = np.random.default_rng(1).standard_normal(300)
    y = np.convolve(u, [0.0, 0.5, 0.25])[:300] + 0.05 * np.random.default_rng(2).standard_normal(300)
    return fit(TimeData(u, y), [0.5], 4)


def test_magnitude_bounds_are_the_uncertainty_of_the_magnitude():
    from engines.orttool import frequency_uncertainty, magnitude_bounds

    est = _orttool_estimate()
    w = np.logspace(-2, np.log10(np.pi), 30)
    b = magnitude_bounds(est, w, level=3.0)
    fu = frequency_uncertainty(est, w, level=3.0)
    np.testing.assert_allclose(b["H"], fu["H"])
    np.testing.assert_allclose(b["upper"], np.abs(fu["H"]) + fu["std_abs"])
    np.testing.assert_allclose(b["lower"], np.maximum(np.abs(fu["H"]) - fu["std_abs"], 1e-300))
    assert np.all(b["lower"] > 0) and np.array_equal(b["omega"], w)
    est.covariance = None
    with pytest.raises(DataError, match="covariance"):
        magnitude_bounds(est, w)


def _orttool_run(ui):
    p = ui.open_tool("orttool")
    ui.jobs.submit(lambda: None).result(30)   # the proposal queued by opening the panel has run
    item = ui.actions.orttool(data_id=p.chosen(p.data), poles=p.basis_poles(), n=4, initial_conditions="none")
    p._done(item)
    p.view.value = "Bode"
    return p, item


def test_orttool_bode_draws_the_engine_bounds_shows_a_data_error_and_lets_a_bug_through(ui, monkeypatch):
    import engines.orttool as eo

    p, item = _orttool_run(ui)
    p._view()
    fig = p.plots["view1"].figure
    assert "±3σ" in fig.layout.title.text and len(fig.data) > 2        # curves and the shaded band
    # a model without a covariance: the plain Bode, and the reason shown to the user
    item.estimate.covariance = None
    ui.client.add_notification.reset_mock()
    p._view()
    assert "±3σ" not in p.plots["view1"].figure.layout.title.text
    (title, body), _kw = ui.client.add_notification.call_args
    assert title == "ORTTOOL" and "covariance" in body
    # a bug in the engine is not swallowed
    def broken(*_a, **_k):
        raise AttributeError("injected")
    monkeypatch.setattr(eo, "magnitude_bounds", broken)
    with pytest.raises(AttributeError, match="injected"):
        p._view()


# -- ORTTOOL: the ARX proposal ----------------------------------------------------------------------------
def test_orttool_run_with_the_proposed_poles_journals_the_arx_step_replays_and_undoes(ui):
    from engines.orttool import arx_poles

    s = ui.session
    n_models = len(s.models.items)
    p = ui.open_tool("orttool")
    ui.jobs.submit(lambda: None).result(30)
    data_id, k = p.chosen(p.data), int(p.arx_order.value)
    assert len(s.journal) == 0                   # the proposal itself is no session step
    before = s.to_bytes()
    poles = p.basis_poles()
    # the session made the poles: the ARX poles of the data (not the 4 digits of the text)
    e = s.journal[-1]
    assert e.op == "orttool_basis_poles" and e.kwargs == {"source": "arx", "data_id": data_id, "order": k}
    np.testing.assert_allclose(poles, arx_poles(s.find(data_id).data, k))
    before_fit = s.to_bytes()
    item = ui.actions.orttool(data_id=data_id, poles=poles, n=4, initial_conditions="none")
    assert _ops(s)[-2:] == ["orttool_basis_poles", "fit_orttool"]
    assert "s.orttool_basis_poles('arx', data_id=" in s.to_script()
    rebuilt = _replayed(s)
    assert_same_session(s, rebuilt)
    np.testing.assert_allclose(rebuilt.models.by_name(item.name).model.poles(), item.model.poles())
    # typed poles are taken as typed
    p.poles.value = "0.5, 0.2"
    p.basis_poles()
    assert s.journal[-1].kwargs["source"] == "poles"
    np.testing.assert_allclose(s.journal[-1].kwargs["value"], [0.5, 0.2])
    # undo takes the fit back (the pole steps change no item: no undo steps of their own)
    s.undo()
    assert len(s.models.items) == n_models and s.to_bytes() == before_fit
    assert not s.can_undo and s.to_bytes() != before   # before_fit holds the journaled ARX step


def test_orttool_proposal_for_a_deleted_data_set_falls_back_to_the_text(ui):
    s = ui.session
    p = ui.open_tool("orttool")
    ui.jobs.submit(lambda: None).result(30)
    copy = s.copy(p.chosen(p.data))
    p._proposed_for = copy.id                    # as if proposed for the copy, which is then deleted
    s.delete(copy.id)
    p.basis_poles()
    assert s.journal[-1].op == "orttool_basis_poles" and s.journal[-1].kwargs["source"] == "poles"


# -- FREQID: the MIMO element fit -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def freqid_mimo(demo_bytes):
    s = Session.from_bytes(demo_bytes)
    wafer = s.frequency.by_name("wafer stepper 3x3")
    before = s.to_bytes()
    item = s.fit_freqid(wafer.id, 2, 1, domain="continuous")
    return s, wafer, item, before


def test_freqid_mimo_fit_carries_its_element_fit(freqid_mimo):
    from engines.mimo import element_fit

    s, wafer, item, _ = freqid_mimo
    r = element_fit(wafer.data, item.model)
    det = item.estimate.details
    np.testing.assert_allclose(det["element_fit"], r.fit)
    assert det["mcmillan"] == r.mcmillan and det["element_fit"].shape == (3, 3)
    assert s.journal[-1].op == "fit_freqid" and s.journal[-1].created == [item.id]
    # kept in session files (a reload shows the same table)
    again = Session.from_bytes(s.to_bytes()).find(item.id)
    np.testing.assert_allclose(again.estimate.details["element_fit"], r.fit)
    # SISO data: no element fit
    f = s.frequency.by_name("flexible FRF")
    assert "element_fit" not in s.fit_freqid(f.id, 2, 1).estimate.details


def test_freqid_mimo_element_fit_is_replayed_and_undone(freqid_mimo):
    s, _wafer, item, before = freqid_mimo
    s2 = Session.from_bytes(s.to_bytes())
    s2.journal = s2.journal[:1]                   # the MIMO fit only
    rebuilt = _replayed(s2)
    got = rebuilt.models.by_name(item.name)
    np.testing.assert_allclose(got.estimate.details["element_fit"], item.estimate.details["element_fit"],
                               rtol=1e-8)
    assert got.estimate.details["mcmillan"] == item.estimate.details["mcmillan"]
    s3 = Session.from_bytes(before)
    wafer = s3.frequency.by_name("wafer stepper 3x3")
    s3.fit_freqid(wafer.id, 2, 1, domain="continuous")
    s3.undo()
    assert s3.to_bytes() == before


def test_freqid_panel_shows_the_element_fit_of_the_action_without_an_engine_call(ui, freqid_mimo, monkeypatch):
    import engines.mimo

    from app.panel_base import _choice_label

    s, wafer, item, _ = freqid_mimo
    mine = ui.session.add(item.__class__(item.estimate, name=item.name, origin=item.origin))
    p = ui.open_tool("freqid")
    p.data.value = _choice_label(ui.session.frequency.by_name(wafer.name))

    def no(*_a, **_k):
        raise AssertionError("the panel computed the element fit itself")
    monkeypatch.setattr(engines.mimo, "element_fit", no)
    p._show_result(mine)
    assert "McMillan degree" in p.result.content
    fig = p.plots["fit_matrix"].figure
    assert len(fig.layout.annotations) == 9 and all("fit" in a.text for a in fig.layout.annotations)


# -- CLOSID: step 1 ---------------------------------------------------------------------------------------
def test_closid_signals_are_the_engines_and_change_nothing(demo_bytes):
    from engines.closid import combined_excitation, construct_signals

    s = Session.from_bytes(demo_bytes)
    d, c = s.data.by_name("maglev experiment"), s.controllers.by_name("maglev C0")
    md, mc = s.data.by_name("MIMO loop"), s.controllers.by_name("MIMO PI controller")
    before, log, version = s.to_bytes(), list(s.log), s.version
    sig = s.closid_signals("two_stage", data_id=d.id, controller_id=c.id)
    r, _L = combined_excitation(d.data, c.lti)
    np.testing.assert_array_equal(sig["x"], r)
    np.testing.assert_array_equal(sig["z"], np.ravel(d.data.y))
    assert sig["x_name"].startswith("r (x = Ŝ r") and sig["Ts"] == d.data.Ts and not sig["mimo"]
    # the slots are the defaults, as for identify_closid
    np.testing.assert_array_equal(s.closid_signals("indirect")["x"],
                                  combined_excitation(s.find(s.slots["working_data"]).data,
                                                      s.find(s.slots["current_controller"]).lti)[0])
    m = s.closid_signals("indirect", data_id=md.id, controller_id=mc.id, object="S")
    want = construct_signals(md.data, mc.lti, "indirect", object="S")
    np.testing.assert_array_equal(m["x"], want["x"])
    np.testing.assert_array_equal(m["z"], want["z"])
    assert m["object"] == "S" and m["mimo"]
    # an analysis: no journal line, no log line, no undo step, no change
    assert s.journal == [] and s.log == log and s.version == version and not s.can_undo
    assert s.to_bytes() == before
    with pytest.raises(DataError, match="method"):
        s.closid_signals("fourier", data_id=d.id)
    with pytest.raises(DataError, match="options"):
        s.closid_signals("indirect", data_id=d.id, controller_id=c.id, object="S")   # SISO data
    with pytest.raises(DataError, match="options"):
        s.closid_signals("indirect", data_id=md.id, controller_id=mc.id, structure=None)


def test_closid_panel_step1_is_one_session_call(ui, monkeypatch):
    s = ui.session
    calls = []
    real = Session.closid_signals

    def spy(self, *a, **k):
        calls.append((a, k))
        return real(self, *a, **k)
    monkeypatch.setattr(Session, "closid_signals", spy)
    p = ui.open_tool("closid")
    p._construct()
    assert len(calls) == 1 and calls[0][0] == ("indirect",)
    assert calls[0][1]["data_id"] == p.chosen(p.data) and calls[0][1]["controller_id"] == p.chosen(p.controller)
    fig = p.plots["signals"].figure
    assert len(fig.data) > 0 and "Step 1 (indirect)" in fig.layout.title.text
    assert s.journal == []
