"""One fault path (issue 26, items 1 and 2).

Faults are injected into an engine function that a session action calls: headless, a bug (an
AttributeError) reaches the caller as it was raised and a refusal (DataError) as a DataError, and
either way the session — its bytes, journal, log, undo stack, version, listeners, autosave — is
as it was. In the app (a stand-in viser client, and a real server over its websocket) a bug
becomes "internal error (id …) — the session is unchanged" and the server log has its traceback
under the same id. Read-only analyses are no actions: twenty redraws of the evaluation views
leave no journal line, no autosave request, no undo step and no change notification.
"""
from __future__ import annotations

import asyncio
import logging
import re
import traceback

import numpy as np
import pytest

import engines.closid
import engines.orttool
from boards.journal import Entry
from boards.session import Session
from engines.data import DataError
from engines.estimate import ARX

INTERNAL = re.compile(r"^internal error \(id ([0-9a-f]{8})\) — the session is unchanged$")
ANALYSES = ("residual_analysis", "compare_models", "model_uncertainty", "hankel_singular_values", "robust_ellipsoid")


@pytest.fixture(scope="module")
def demo_bytes():
    return Session.demo().to_bytes()


def _injected(exc):
    """A stand-in for an engine function that raises ``exc`` (the same object every call)."""
    def broken_engine_function(*_args, **_kwargs):
        raise exc
    return broken_engine_function


class Counts:
    """What a session did that the app and the autosave see: notifications and autosave requests."""

    def __init__(self, s):
        self.notified = 0
        self.autosaves = 0
        s.listeners.append(self._listener)
        saver = s._autosaver
        if saver is not None:
            request = saver.request

            def counted(state):
                self.autosaves += 1
                return request(state)
            saver.request = counted

    def _listener(self, _s):
        self.notified += 1


def _trace(s):
    """Everything an action leaves behind, for before/after comparisons."""
    return (s.to_bytes(), len(s.journal), list(s.log), len(s._undo), len(s._redo), s.version)


def _fit(s):
    return s.fit_orttool(s.data.by_name("PI loop").id, poles=[0.5], n=4)


# -- headless: the session re-raises what the engine raised, after a full rollback --------------------------
@pytest.mark.parametrize("exc", [AttributeError("'NoneType' object has no attribute 'T'"),
                                 DataError("n must be at most 3 for these data")], ids=["bug", "refusal"])
def test_a_failed_action_reraises_unchanged_and_rolls_back(demo_bytes, tmp_path, monkeypatch, exc):
    s = Session.from_bytes(demo_bytes)
    s.identify_open_loop(ARX(2, 2, 1))         # an undo step and a journal line before the fault
    s.enable_autosave(tmp_path)
    counts = Counts(s)
    before, on_disk = _trace(s), (tmp_path / "session.idb").read_bytes()
    monkeypatch.setattr(engines.orttool, "fit", _injected(exc))
    with pytest.raises(type(exc)) as info:
        _fit(s)
    assert info.value is exc and type(info.value) is type(exc)  # not wrapped, not converted
    # the traceback goes down to the engine function that raised it
    assert traceback.extract_tb(info.value.__traceback__)[-1].name == "broken_engine_function"
    assert _trace(s) == before and counts.notified == 0
    assert s.flush_autosave(30) and counts.autosaves == 0 and (tmp_path / "session.idb").read_bytes() == on_disk
    assert s.undo_label == "identify_open_loop"   # the last step is still the one before the fault
    s.disable_autosave()


def test_a_fault_after_a_partial_change_rolls_the_change_back(demo_bytes, monkeypatch):
    """The estimate is made, then putting it on the board fails: no model is left on the board."""
    s = Session.from_bytes(demo_bytes)
    before = _trace(s)
    bug = KeyError("color")

    def add_then_fail(self, est, name, *args, **kwargs):
        from boards.items import ModelItem

        self.add(ModelItem(est, name=name))
        raise bug
    monkeypatch.setattr(Session, "_add_estimate", add_then_fail)
    with pytest.raises(KeyError) as info:
        _fit(s)
    assert info.value is bug and _trace(s) == before and not s.models.items


def test_the_action_works_again_once_the_fault_is_gone(demo_bytes, monkeypatch):
    s = Session.from_bytes(demo_bytes)
    with monkeypatch.context() as m:
        m.setattr(engines.orttool, "fit", _injected(AttributeError("injected")))
        with pytest.raises(AttributeError):
            _fit(s)
    item = _fit(s)
    assert item in s.models.items and s.journal[-1].op == "fit_orttool" and s.undo_label == "fit_orttool"


def test_an_unknown_engine_option_is_a_refusal_not_a_type_error(demo_bytes):
    """Found by the fuzzing once TypeErrors were no longer turned into DataErrors."""
    s = Session.from_bytes(demo_bytes)
    before = _trace(s)
    with pytest.raises(DataError, match=r"closid.indirect has no option 'init'; it takes structure, tol"):
        s.identify_closid("indirect", structure=ARX(2, 2, 1), init=10)
    with pytest.raises(DataError, match=r"orttool.fit has no option 'order'"):
        s.fit_orttool(s.data.items[0].id, poles=[0.5], n=4, order=2)
    with pytest.raises(DataError, match=r"freqid.fit_ls has no option 'poles'"):
        s.fit_freqid(s.frequency.items[0].id, 2, 2, poles=3)
    assert _trace(s) == before


# -- the app: one helper turns an exception into the user's text and the server log's record -------------
def test_report_fault_refusal_is_the_message_and_logs_nothing(caplog):
    from app.faults import report_fault

    with caplog.at_level(logging.DEBUG, logger="identboard"):
        text = report_fault(DataError("Ts must be greater than 0.0, got -1.0"))
    assert text == "'the sampling time Ts' must be greater than 0.0, got -1.0"  # in the app's words
    assert caplog.records == []


def test_report_fault_bug_gets_an_id_and_its_traceback_is_logged(caplog):
    from app.faults import report_fault

    try:
        {}["missing"]
    except KeyError as caught:
        e = caught
        with caplog.at_level(logging.ERROR, logger="identboard"):
            text = report_fault(e, where="test")
            again = report_fault(e, unchanged=False)
    fid = INTERNAL.match(text).group(1)
    assert "may have changed" in again and fid not in again  # every report its own id
    rec = caplog.records[0]
    assert rec.name == "identboard" and rec.levelno == logging.ERROR and fid in rec.getMessage()
    assert rec.exc_info[1] is e and "KeyError: 'missing'" in caplog.text and "Traceback" in caplog.text


def _fake_ui(demo_bytes):
    from unittest.mock import MagicMock

    from app.client import ClientUI
    from tests.test_app import FakeGui

    client = MagicMock()
    client.client_id = 11
    client.gui = FakeGui()
    return client, ClientUI(client, Session.from_bytes(demo_bytes))


def _last_notification(client):
    call = client.add_notification.call_args
    return call.args[0], call.args[1], call.kwargs["color"]


@pytest.mark.app   # through the app (tests/conftest.py: not in --quick)
def test_an_engine_bug_in_the_app_is_an_internal_error_with_its_traceback_in_the_log(demo_bytes, monkeypatch,
                                                                                    caplog):
    client, ui = _fake_ui(demo_bytes)
    try:
        s = ui.session
        before = _trace(s)
        monkeypatch.setattr(engines.orttool, "fit", _injected(AttributeError("injected into orttool.fit")))
        with caplog.at_level(logging.ERROR, logger="identboard"):
            out = ui.run(ui.actions.orttool, data_id=s.data.by_name("PI loop").id, poles=[0.5], n=4,
                         title="ORTTOOL").result(30)
        assert out is None
        title, body, color = _last_notification(client)
        assert title == "Internal error" and color == "red"
        fid = INTERNAL.match(body).group(1)
        assert "AttributeError" not in body      # the user reads the id, not the bug
        errors = [r for r in caplog.records if r.name == "identboard" and r.levelno == logging.ERROR]
        assert len(errors) == 1 and fid in errors[0].getMessage()
        assert isinstance(errors[0].exc_info[1], AttributeError)
        assert "broken_engine_function" in caplog.text and "injected into orttool.fit" in caplog.text
        assert _trace(s) == before
        assert ui.actions.messages[-1] == body   # the status line says the same
    finally:
        ui.close()


@pytest.mark.app   # through the app (tests/conftest.py: not in --quick)
def test_a_refusal_in_the_app_is_the_message_and_nothing_is_logged(demo_bytes, monkeypatch, caplog):
    client, ui = _fake_ui(demo_bytes)
    try:
        before = _trace(ui.session)
        monkeypatch.setattr(engines.orttool, "fit", _injected(DataError("n must be at most 3 for these data")))
        with caplog.at_level(logging.DEBUG, logger="identboard"):
            ui.run(ui.actions.orttool, data_id=ui.session.data.items[0].id, poles=[0.5], n=4,
                   title="ORTTOOL").result(30)
        title, body, color = _last_notification(client)
        assert (title, color) == ("ORTTOOL", "red") and "'number of functions n' must be at most 3" in body
        assert not [r for r in caplog.records if r.levelno >= logging.ERROR]
        assert _trace(ui.session) == before
    finally:
        ui.close()


@pytest.mark.app   # through the app (tests/conftest.py: not in --quick)
def test_a_bug_after_the_action_succeeded_does_not_claim_the_session_unchanged(demo_bytes, caplog):
    client, ui = _fake_ui(demo_bytes)
    try:
        n = len(ui.session.models.items)

        def show_result(_item):
            raise IndexError("injected into showing the result")
        with caplog.at_level(logging.ERROR, logger="identboard"):
            ui.run(ui.actions.closid, "indirect", structure=ARX(2, 2, 1), title="CLOSID",
                   on_done=show_result).result(60)
        assert len(ui.session.models.items) == n + 1   # the action's change stays (Undo takes it back)
        title, body, _color = _last_notification(client)
        fid = re.match(r"^internal error \(id ([0-9a-f]{8})\) — the session may have changed", body).group(1)
        assert title == "Internal error" and fid in caplog.text and "IndexError" in caplog.text
    finally:
        ui.close()


@pytest.mark.app   # through the app (tests/conftest.py: not in --quick)
def test_a_bug_in_a_view_is_reported_and_the_other_views_are_drawn(demo_bytes, monkeypatch, caplog):
    import figures as views

    client, ui = _fake_ui(demo_bytes)
    try:
        a = ui.actions
        m = a.closid("indirect", structure=ARX(3, 3, 1))
        a.select(m.id, add=False)
        for cb in ui.sidebar.checks.values():
            cb.value = True
        p = ui.open_tool("evaluate")

        def broken(*_a, **_k):
            raise ZeroDivisionError("injected into a view")
        monkeypatch.setattr(views.views, "pole_zero", broken)   # what figures.view draws with
        with caplog.at_level(logging.ERROR, logger="identboard"):
            p.draw(True)
        title, body, _color = _last_notification(client)
        fid = INTERNAL.match(body).group(1)
        assert title == "Internal error" and f"- {views.EVALUATION_VIEWS['pz']}: {body}" in p.msg.content and fid in caplog.text and "ZeroDivisionError" in caplog.text
        assert not p.plots["pz"].visible and p.plots["bode"].visible
    finally:
        ui.close()


# -- over the websocket: a real server, a simulated browser, the same fault ------------------------------------
@pytest.mark.app   # through the app (tests/conftest.py: not in --quick)
def test_an_engine_bug_over_the_websocket(tmp_path, monkeypatch, caplog):
    pytest.importorskip("websockets")
    import viser

    from app.server import IdentboardApp
    from bench.load import CLOSID_XY, DATA_NAME, SimClient

    monkeypatch.setattr(engines.closid, "indirect", _injected(AttributeError("injected into closid.indirect")))
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = IdentboardApp(srv, sessions_dir=str(tmp_path))
    found = {}

    async def go():
        c = SimClient(f"ws://127.0.0.1:{srv.get_port()}")
        await c.connect()
        try:
            await c.wait(lambda: DATA_NAME in c.items().values())
            data = c.item_id(DATA_NAME)
            icon = f"/desk/items/{data}/icon"
            home = c.scene[f"/desk/items/{data}"].get("position", (0.0, 0.0, 0.0))[:2]

            def run_button():
                btns = c.widgets("GuiButtonMessage", "calculate and copy plant model")
                if not btns:
                    return None
                t = c.gui[btns[-1][0]]["created"]  # callbacks are attached once "close panel" is made
                done = any(g["created"] >= t for _u, g in c.widgets("GuiButtonMessage", "close panel"))
                return btns[-1][0] if done else None
            await c.drag_node(icon, home, CLOSID_XY)
            await c.wait(run_button)
            ui = next(iter(app.clients.values()))
            found["before"] = _trace(ui.session)
            k = len(c.notifications)
            await c.click_button(run_button())
            await c.wait(lambda: any(n["props"].get("color") == "red" for n in c.notifications[k:]))
            found["note"] = next(n["props"] for n in c.notifications[k:] if n["props"].get("color") == "red")
            found["after"] = _trace(ui.session)
        finally:
            await c.close()
    try:
        with caplog.at_level(logging.ERROR, logger="identboard"):
            asyncio.run(go())
    finally:
        srv.stop()
    note = found["note"]
    assert note["title"] == "Internal error"
    fid = INTERNAL.match(note["body"]).group(1)
    rec = [r for r in caplog.records if r.name == "identboard" and fid in r.getMessage()]
    assert len(rec) == 1 and isinstance(rec[0].exc_info[1], AttributeError)
    assert "broken_engine_function" in caplog.text and "injected into closid.indirect" in caplog.text
    assert found["after"] == found["before"]


# -- analyses are not actions -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def evaluated(demo_bytes):
    """The demo with a CLOSID model (covariance, residuals) and a robust plant model θ̂ (steps 2-4)."""
    s = Session.from_bytes(demo_bytes)
    d, c = s.data.by_name("maglev experiment"), s.controllers.by_name("maglev C0")
    m = s.identify_closid("indirect", data_id=d.id, controller_id=c.id, structure=ARX(3, 3, 1))
    r24 = s.robust_estimate(d.id, c.id)
    return s.to_bytes(), m.id, r24.item.id


def test_the_analyses_are_marked_and_not_journaled():
    for name in ANALYSES:
        fn = getattr(Session, name)
        assert getattr(fn, "__analysis__", False) and not getattr(fn, "__journaled__", False), name
    assert getattr(Session.scan_orders, "__journaled__", False)  # a scan is kept by a later action


def test_twenty_redraws_of_the_analyses_leave_no_trace(evaluated, tmp_path):
    raw, model_id, plant_id = evaluated
    s = Session.from_bytes(raw)
    s.enable_autosave(tmp_path)
    counts = Counts(s)
    before = _trace(s)
    w = np.logspace(-2, np.log10(np.pi / s.models.items[0].model.dt), 30)
    for _ in range(20):  # what the evaluation, ORTTOOL and robust panels call on a redraw
        assert s.residual_analysis(model_id).N > 0
        assert s.compare_models([model_id]).fit_simulated
        assert s.model_uncertainty(model_id, omega=w)["bode"] is not None
        assert len(s.hankel_singular_values(model_id)) > 0
        assert s.robust_ellipsoid(plant_id, 0.99).chi2 > 0
    assert s.flush_autosave(30)
    assert _trace(s) == before            # bytes, journal lines, log lines, undo and redo steps, version
    assert (counts.notified, counts.autosaves) == (0, 0)
    assert all(e.op not in ANALYSES for e in s.journal)
    s.disable_autosave()


@pytest.mark.app   # through the app (tests/conftest.py: not in --quick)
def test_redraws_of_the_evaluation_panel_leave_no_trace(evaluated, monkeypatch):
    # three redraws of every view (the twenty of the issue are the headless test's above: the
    # panel calls no session analysis at all, which one redraw shows and three repeat)
    from figures import EVALUATION_VIEWS

    raw, model_id, _plant = evaluated
    client, ui = _fake_ui(raw)
    try:
        s = ui.session
        ui.actions.select(model_id, add=False)
        for cb in ui.sidebar.checks.values():
            cb.value = True
        p = ui.open_tool("evaluate")
        p.bands.value = True                  # Bode and pole-zero with bands: model_uncertainty
        calls = {name: 0 for name in ANALYSES}
        for name in ANALYSES:
            orig = getattr(s, name)

            def counted(*a, _orig=orig, _name=name, **k):
                calls[_name] += 1
                return _orig(*a, **k)
            monkeypatch.setattr(s, name, counted)
        counts = Counts(s)
        before = _trace(s)
        for _ in range(3):
            p.draw(True)
        # the views compute from the engines (figures.view, the notebook's path): no session analysis runs
        assert calls == {name: 0 for name in ANALYSES}
        assert all(p.plots[k].visible for k in EVALUATION_VIEWS)
        assert _trace(s) == before and counts.notified == 0
        assert client.add_notification.call_count == 0   # nothing failed
    finally:
        ui.close()


def test_a_script_does_not_replay_analyses_an_older_version_journaled(evaluated):
    raw, model_id, _plant = evaluated
    s = Session.from_bytes(raw)
    n = len(s.journal)
    # as an older version wrote them: between the actions, with their arguments
    s.journal.insert(1, Entry("residual_analysis", [model_id], {"lags": 25}, []))
    s.journal.append(Entry("hankel_singular_values", [], {"model_id": model_id}, []))
    text = s.to_script()
    assert "residual_analysis" not in text and "hankel_singular_values" not in text
    assert text.count("s.identify_closid(") == 1 and len(s.journal) == n + 2
