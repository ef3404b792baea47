"""Real browser: Debian's headless Chromium driven by Playwright against identboard on a free port.

One Chromium process for the module (``chromium`` of tests/browser_util.py); every test has its
own server and browser context (the ``desk`` fixture) and sets up what it needs itself (a model
made through the session's actions where the test is about something else), so the tests are
independent of each other and of their order (pytest-xdist may run them on different workers).
Screenshots of the desk and of each panel go to the test's output directory
(``test-output/browser`` in the repository, or $IDENTBOARD_TEST_OUTPUT).
"""
from pathlib import Path

import pytest

from tests.browser_util import (canvas_box, chromium_path, click_at, close_tool, drag, frames_drawn, goto_desk, icon_xy as _icon_xy,
                                output_dir, pixel, project, screenshot, ui_of, desk_fit, side_button, wait_camera,
                                wait_desk_fits, wait_drawn, wait_for)

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(chromium_path() is None, reason="Debian's chromium is not installed")]
pytest.importorskip("playwright.sync_api")

OUT = output_dir()


def shot(page, name):
    screenshot(page, OUT / f"{name}.png")


def shot_desk_fitted(ui, page, name):
    """Wait for the camera refit, save a screenshot, and check the whole desk is in the canvas and
    fills at least 95 % of its limiting side."""
    wait_desk_fits(ui, page)
    shot(page, name)
    inside, fill = desk_fit(ui, page)
    assert inside and fill >= 0.95, (name, inside, fill)


def _closid_model(ui):
    """The indirect CLOSID model of the demo's maglev loop, made through the session's action (what
    the CLOSID panel's button calls), for the tests that need a model on the board."""
    from engines.estimate import ARX

    model = ui.run(ui.actions.closid, "indirect", structure=ARX(3, 3, 1)).result(timeout=120)
    assert model is not None, list(ui.actions.messages)
    assert "closid.indirect" in model.origin
    wait_for(lambda: model.id in ui.desk._nodes, 30, what="the model icon")
    return model


def test_desk_renders_demo_icons(desk, tmp_path):
    page, ui = desk.page, desk.ui
    s = ui.session
    names = [it.name for it in s.items()]
    assert "maglev experiment" in names
    # every demo item has its icon node in this client's scene
    wait_for(lambda: set(ui.desk._nodes) == {it.id for it in s.items()}, 60, what="all icons")
    # the icon is drawn where the server put it: its light plot background, not the grey board
    # (screenshots until the software-WebGL canvas has drawn it; a wrong position never passes)
    data = s.boards["data"].items[0]
    xy = _icon_xy(ui, page, data.id)
    from app import layout as L

    a = L.AREA["data"]
    board_xy = project(ui, page, (a.x1 - 0.4, a.y0 + 0.4, 0.0))  # an empty corner of the data board

    def icon_lighter(path):
        icon_px, board_px = pixel(path, xy), pixel(path, board_xy)
        return icon_px.mean() > board_px.mean() + 15
    wait_drawn(page, tmp_path / "desk.png", icon_lighter, 90, what="the data icon drawn over its board")
    shot(page, "desk")
    box = canvas_box(page)
    assert box["width"] > 600 and box["height"] > 400


def test_drag_maglev_onto_closid_and_run_indirect(desk):
    page, ui = desk.page, desk.ui
    s = ui.session
    maglev = next(it for it in s.boards["data"].items if it.name == "maglev experiment")
    n_models = len(s.boards["model"].items)
    from app import layout as L

    start = _icon_xy(ui, page, maglev.id)
    cx, cy = L.AREA["closid"].center
    end = project(ui, page, (cx, cy, 0.0))
    drag(page, start, end)
    wait_for(lambda: "closid" in ui.panels, 30, what="the CLOSID panel to open after the drop")
    assert ui.session.slots["working_data"] == maglev.id
    panel = ui.panels["closid"]
    assert panel.method.value == "indirect"
    frames_drawn(page)             # the panel has been laid out (the canvas narrowed beside it)
    page.get_by_role("button", name="calculate and copy plant model").click()
    wait_for(lambda: len(ui.session.boards["model"].items) == n_models + 1, 60, what="the model on the model board")
    model = ui.session.boards["model"].items[-1]
    assert "closid.indirect" in model.origin
    wait_for(lambda: model.id in ui.desk._nodes, 60, what="the model icon")
    shot(page, "panel-closid")


def test_bode_view_of_the_model_shows_a_figure(desk):
    page, ui = desk.page, desk.ui
    mid = _closid_model(ui).id
    click_at(page, _icon_xy(ui, page, mid))  # click the model icon: selects it
    wait_for(lambda: mid in ui.session.boards["model"].selected, 60, what="the model to be selected")
    side_button(page, "show views of the selected models").click()
    wait_for(lambda: "evaluate" in ui.panels and ui.panels["evaluate"].plots["bode"].visible, 40,
             what="the Bode view")
    fig = ui.panels["evaluate"].plots["bode"].figure
    assert any(t.name == ui.session.find(mid).name for t in fig.data)
    # the figure is drawn in the browser: plotly made its svg with the curves
    wait_for(lambda: page.locator(".js-plotly-plot .scatterlayer .trace").count() >= 2, 40,
             what="plotly traces in the page")
    shot(page, "panel-evaluation")


def _open_and_run(page, ui, tool_button, run_button, done, name, timeout=90):
    side_button(page, tool_button).click()
    wait_for(lambda: any(p.title.lower().startswith(name) for p in ui.panels.values()), 30, what=f"the {name} panel")
    frames_drawn(page)             # the panel has been laid out (the canvas narrowed beside it)
    page.get_by_role("button", name=run_button).click()
    wait_for(done, timeout, what=f"the {name} result")


def test_freqid_and_orttool_panels(desk):
    page, ui = desk.page, desk.ui
    s = ui.session
    n = len(s.boards["model"].items)
    _open_and_run(page, ui, "FREQID frequency-response fit", "fit and put on the model board",
                  lambda: getattr(ui.panels["freqid"], "modal", None) is not None, "freqid")
    # FREQID's model dialog ([FQ] §3.1): name, description, evaluation range, then the board
    page.get_by_role("button", name="put the new model on the board").wait_for(timeout=120_000)
    shot(page, "freqid-model-dialog")
    page.get_by_role("button", name="put the new model on the board").click()
    wait_for(lambda: len(ui.session.boards["model"].items) == n + 1, 90, what="the FREQID model")
    m = ui.session.boards["model"].items[-1]
    assert "freqid" in m.origin and m.omega_range is not None
    wait_for(lambda: ui.panels["freqid"].plots["fit"].visible, 60, what="the FREQID fit plot")
    shot_desk_fitted(ui, page, "panel-freqid")
    ui.close_tool("freqid")
    _open_and_run(page, ui, "ORTTOOL orthonormal bases", "Run (estimate and put on the model board)",
                  lambda: len(ui.session.boards["model"].items) == n + 2, "orttool")
    assert "orttool" in ui.session.boards["model"].items[-1].origin
    assert "proposed from the data" in ui.panels["orttool"].poles_note.content  # data-based basis poles
    wait_for(lambda: ui.panels["orttool"].plots["view1"].visible, 60, what="the ORTTOOL validation view")
    shot_desk_fitted(ui, page, "panel-orttool")
    # the panel closed: the canvas is wider again and the desk grows back to fill it (the robust
    # panel's steps, which this test also ran before, are test_robust_panel_steps_1_to_9's)
    close_tool(ui, page, "orttool")
    shot_desk_fitted(ui, page, "panel-closed")


def test_robust_panel_steps_1_to_9(desk):
    """[HVB] steps 1-9 through the robust panel: design, second experiment (simulated on the
    demo's plant), steps 2-4 on it, and the internal-model controller on the controller board."""
    page, ui = desk.page, desk.ui
    _open_and_run(page, ui, "robust RST design (9 steps)", "run steps 2–4",
                  lambda: ui.panels["robust"].plots["poles"].visible, "robust")
    p = ui.panels["robust"]
    assert p.data.value.startswith("maglev experiment")          # step 1: the demo's experiment
    page.get_by_role("button", name="compute ellipse").click()
    wait_for(lambda: p.plots["ellipse"].visible, 30, what="the uncertainty ellipse")
    assert abs(p.state["ls"].theta[0] - 2.0203) < 0.1  # the demo's maglev plant (HVB (15)) recovered
    page.get_by_role("button", name="7 · robust design (search)").click()
    wait_for(lambda: p.plots["dregion"].visible, 60, what="the D-region plot of the design")
    assert p.state["design"].feasible
    nc = len(ui.session.controllers.items)
    page.get_by_role("button", name="copy the controller to the controller board").click()
    wait_for(lambda: len(ui.session.controllers.items) == nc + 1, 30, what="the robust controller")
    nd = len(ui.session.data.items)
    page.get_by_role("button", name="8 · run a second experiment").click()
    wait_for(lambda: len(ui.session.data.items) == nd + 1, 30, what="the simulated second experiment")
    assert ui.session.data.items[-1].origin.startswith("simulated")
    page.get_by_role("button", name="8 · steps 2–4 on the second experiment").click()
    wait_for(lambda: p.plots["poles2"].visible, 30, what="the step-8 pole comparison")
    page.get_by_role("button", name="9 · estimate θ̂_Q").click()
    wait_for(lambda: any(i.name == "Q-controller" for i in ui.session.controllers), 30, what="the Q-controller")
    wait_for(lambda: p.plots["eu"].visible, 30, what="the e_u figure")
    q = next(i for i in ui.session.controllers if i.name == "Q-controller")
    assert "STD(e_u)" in q.description and "% lower" in p.t9.content
    shot_desk_fitted(ui, page, "panel-robust-steps-8-9")
    ui.close_tool("robust")


def test_mimo_demo_through_closid_and_the_mimo_evaluation_views(desk):
    """Issue 15: the 2 x 2 demo loop dragged onto CLOSID, its controller onto the current-controller
    slot, the object chooser shown, dual-Youla run from the panel's button, and the closed-loop
    views of the MIMO model drawn as matrices in the browser."""
    page, ui = desk.page, desk.ui
    from app import layout as L
    from app.panel_base import _choice_label

    wait_desk_fits(ui, page)       # icon positions are valid once the camera has fitted the canvas
    frames_drawn(page)             # ... and the canvas has drawn the icons there
    s = ui.session
    data = next(it for it in s.boards["data"].items if it.name == "MIMO loop")
    ctrl = next(it for it in s.boards["controller"].items if it.name == "MIMO PI controller")
    drag(page, _icon_xy(ui, page, ctrl.id), project(ui, page, (*L.AREA["current_controller"].center, 0.0)))
    wait_for(lambda: ui.session.slots["current_controller"] == ctrl.id, 30, what="the MIMO controller in its slot")
    working = ui.session.slots["working_data"]
    drag(page, _icon_xy(ui, page, data.id), project(ui, page, (*L.AREA["closid"].center, 0.0)))
    wait_for(lambda: "closid" in ui.panels, 30, what="the CLOSID panel")
    panel = ui.panels["closid"]
    # the drop is CLOSID's input (issue 13: no slot changes); the controller follows its slot
    wait_for(lambda: panel.data.value == _choice_label(data) and panel.controller.value == _choice_label(ctrl), 60,
             what="the panel with the MIMO data and controller")
    assert ui.session.slots["working_data"] == working
    panel._visibility()
    assert panel.mimo_object.visible                       # the object chooser is offered for MIMO data
    page.get_by_role("button", name="construct signals").click()
    wait_for(lambda: panel.plots["signals"].visible and len(panel.plots["signals"].figure.data) == 4, 40,
             what="the constructed signals, one row per channel")
    panel.method.value = "dual-Youla"
    n = len(s.boards["model"].items)
    page.get_by_role("button", name="calculate and copy plant model").click()
    wait_for(lambda: len(ui.session.boards["model"].items) == n + 1, 90, what="the MIMO model on the board")
    model = ui.session.boards["model"].items[-1]
    assert model.model.noutputs == 2 and model.model.ninputs == 2 and model.estimate.details["stabilized"]
    wait_for(lambda: model.id in ui.desk._nodes, 60, what="the MIMO model icon")
    shot(page, "panel-closid-mimo")
    close_tool(ui, page, "closid")   # the wider canvas before the click is placed
    wait_desk_fits(ui, page)
    frames_drawn(page)
    click_at(page, _icon_xy(ui, page, model.id))
    wait_for(lambda: ui.session.boards["model"].selected == [model.id], 60, what="only the MIMO model selected")
    for k in ("cl_transfers", "cl_poles", "steps", "corr"):
        ui.sidebar.checks[k].value = True
    ui.sidebar.checks["bode"].value = False
    side_button(page, "show views of the selected models").click()
    ev = wait_for(lambda: ui.panels.get("evaluate"), 40, what="the evaluation panel")
    # the drop on CLOSID left the data slots alone (issue 13): the views' data are chosen in their panel
    ev.data_dd.value = _choice_label(data)
    ev.draw(True)
    for k, n_traces in (("cl_transfers", 16), ("steps", 16), ("corr", 16)):
        wait_for(lambda k=k: ev.plots[k].visible, 40, what=f"the MIMO view {k}")
        assert len(ev.plots[k].figure.data) == n_traces, k
    assert ev.plots["cl_poles"].visible
    wait_for(lambda: page.locator(".js-plotly-plot .scatterlayer .trace").count() >= 16, 40,
             what="the matrix of curves drawn by plotly in the page")
    shot(page, "panel-evaluation-mimo")


def test_freqid_mimo_matrix_bode_view(desk):
    """FREQID on the demo's 3x3 wafer-stepper response: left and right MFD fits, the 3x3 matrix of
    Bode magnitude plots (data and model) drawn in the browser, fit per element, McMillan degree."""
    page, ui = desk.page, desk.ui
    s = ui.session
    wafer = next(it for it in s.boards["frequency"].items if it.name == "wafer stepper 3x3")
    side_button(page, "FREQID frequency-response fit").click()
    wait_for(lambda: "freqid" in ui.panels and ui.panels["freqid"].panel is not None, 30, what="the FREQID panel")
    panel = ui.panels["freqid"]
    label = next(o for o in panel.data.options if o.startswith("wafer stepper 3x3"))
    for mfd in ("left", "right"):
        n = len(s.boards["model"].items)
        panel.data.value = label
        panel.domain.value = "continuous"
        panel.mfd.value = mfd
        panel.na.value = 16
        panel.nb.value = 1
        panel.plots["fit_matrix"].visible = False
        page.get_by_role("button", name="fit and put on the model board").click()
        # FREQID's model dialog (name, description, evaluation range) before the board
        page.get_by_role("button", name="put the new model on the board").wait_for(timeout=90_000)
        page.get_by_role("button", name="put the new model on the board").click()
        wait_for(lambda: len(s.boards["model"].items) == n + 1, 90, what=f"the {mfd} MFD model")
        wait_for(lambda: panel.plots["fit_matrix"].visible, 30, what="the matrix Bode view")
        model = s.boards["model"].items[-1]
        assert model.estimate.settings["mfd"] == mfd and wafer.name in model.origin
        fig = panel.plots["fit_matrix"].figure
        assert len(fig.layout.annotations) == 9                       # G11 .. G33
        assert all("fit" in a.text for a in fig.layout.annotations)
        assert sum(t.mode == "lines" for t in fig.data) == 9 and sum(t.mode == "markers" for t in fig.data) == 9
        assert "McMillan degree" in panel.result.content
    # plotly drew the nine subplots with data and model curves in the page
    wait_for(lambda: page.locator(".js-plotly-plot .cartesianlayer .subplot").count() >= 9, 40,
             what="nine subplots in the page")
    wait_for(lambda: page.locator(".js-plotly-plot .scatterlayer .trace").count() >= 18, 40,
             what="data and model traces in the page")
    page.locator(".js-plotly-plot").last.scroll_into_view_if_needed()
    shot(page, "panel-freqid-mimo")


def test_session_script_download_replays_the_session(desk, tmp_path):
    """Issue 12: a session built by the app's actions (CLOSID indirect, FREQID LS, ORTTOOL: what the
    panels' buttons call) downloaded from the side panel as a Python script, run headless,
    rebuilds the same session item by item."""
    import subprocess
    import sys

    from boards.session import Session
    from tests.test_script import assert_same_session

    page, ui = desk.page, desk.ui
    s = ui.session
    _closid_model(ui)
    pi = s.data.by_name("PI loop")
    assert ui.run(ui.actions.freqid, s.frequency.by_name("flexible FRF").id, 4, 3).result(timeout=120) is not None
    assert ui.run(ui.actions.orttool, data_id=pi.id, poles=[0.5, 0.7], n=4).result(timeout=120) is not None
    page.get_by_text("File", exact=True).click()           # the side panel's File folder opens
    try:
        with page.expect_download(timeout=90_000) as dl:
            side_button(page, "session as Python script").click()
    except Exception as exc:
        raise AssertionError(f"no download: status {list(ui.actions.messages)}") from exc
    script = tmp_path / dl.value.suggested_filename
    dl.value.save_as(script)
    text = script.read_text()
    assert script.name.endswith(".py")
    assert all(f"s.{a}(" in text for a in ("identify_closid", "fit_freqid", "fit_orttool")), text[-2000:]
    out = tmp_path / "rebuilt.idb"
    root = str(Path(__file__).resolve().parent.parent)
    r = subprocess.run([sys.executable, str(script), "--save", str(out)], capture_output=True, text=True,
                       timeout=600, cwd=str(tmp_path),
                       env={"PYTHONPATH": root, "PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    assert_same_session(ui.session, Session.load(out), rtol=1e-8)


def test_two_tabs_are_isolated(desk):
    page, ui, app, ctx = desk.page, desk.ui, desk.app, desk.ctx
    _closid_model(ui)                      # work in the first tab
    before = set(app.clients)
    page2 = ctx.new_page()
    goto_desk(page2, desk.url)
    ui2 = ui_of(app, before)
    assert ui2.session is not ui.session
    # the second tab starts from the demo session: no model from the first tab
    assert len(ui2.session.boards["model"].items) == 0
    assert len(ui.session.boards["model"].items) >= 1
    # an action in the second tab does not touch the first
    v1 = ui.session.version
    d2 = ui2.session.boards["data"].items[0]
    ui2.run(ui2.actions.rename, d2.id, "renamed in tab 2").result(timeout=20)
    assert ui2.session.find(d2.id).name == "renamed in tab 2"
    assert all(it.name != "renamed in tab 2" for it in ui.session.items())
    assert ui.session.version == v1
    wait_camera(ui2)
    shot(page2, "desk-tab2")


def test_reload_restores_the_boards(desk):
    page, app, old = desk.page, desk.app, desk.ui
    d = old.session.boards["data"].items[0]
    old.run(old.actions.rename, d.id, "renamed before the reload").result(timeout=20)
    old.session.flush_autosave(30)
    n = {k: [it.id for it in b.items] for k, b in old.session.boards.items()}
    before = set(app.clients)
    page.bring_to_front()  # a tab in the background renders nothing: it tells its token once shown
    page.reload()
    ui = ui_of(app, before - {old.client.client_id})
    wait_for(lambda: ui.client.client_id != old.client.client_id, 60, what="a new client after reload")
    assert {k: [it.id for it in b.items] for k, b in ui.session.boards.items()} == n
    assert ui.session.find(d.id).name == "renamed before the reload"
    wait_camera(ui)


def test_bad_upload_shows_an_error_and_changes_nothing(desk, tmp_path):
    page, ui = desk.page, desk.ui
    bad = tmp_path / "bad.csv"
    bad.write_text("u,y\n1,2\nthree,4\n")
    v0, items0 = ui.session.version, [it.id for it in ui.session.items()]
    page.get_by_text("File", exact=True).click()
    page.locator("input[type=file]").first.set_input_files(str(bad))   # waits for the input to exist
    wait_for(lambda: page.get_by_text("Import bad.csv").count() > 0, 30, what="the error notification")
    assert ui.session.version == v0
    assert [it.id for it in ui.session.items()] == items0
    shot(page, "bad-upload")


def test_server_restart_restores_the_tab(desk):
    """The server stops and starts again on the same port and sessions directory: the reloaded
    tab gets its own session back (its token kept in the browser)."""
    page, app, ui = desk.page, desk.app, desk.ui
    d = ui.session.boards["data"].items[0]
    ui.run(ui.actions.rename, d.id, "kept across the restart").result(timeout=20)
    ui.session.flush_autosave(30)
    n = {k: [it.id for it in b.items] for k, b in ui.session.boards.items()}
    from app.server import serve

    port = app.server.get_port()
    app.server.stop()

    def restarted():   # on the same port (the tab's URL), once the old server has let it go
        try:
            server2, app2 = serve(host="127.0.0.1", port=port, sessions_dir=str(desk.sessions), block=False)
        except OSError:
            return None
        if server2.get_port() != port:   # viser took the next free port instead
            server2.stop()
            return None
        return app2
    app2 = wait_for(restarted, 30, step=0.2, what=f"port {port} free for the restarted server")
    try:
        page.reload()
        ui2 = ui_of(app2)
        assert {k: [it.id for it in b.items] for k, b in ui2.session.boards.items()} == n
        assert ui2.session.find(d.id).name == "kept across the restart"
        assert "session restored" in list(ui2.actions.messages)
    finally:
        app2.server.stop()
