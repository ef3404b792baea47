"""Session-level tests of the app without a browser: the same methods the callbacks call
(app.actions.Actions), the desk geometry, the token registry and the autosave/restore path."""
import json
import os

import numpy as np
import pytest

from engines.data import DataError

from boards.session import Session

from app import layout as L  # noqa: E402
from app.actions import Actions  # noqa: E402
from app.panel_closid import closid_options, make_structure  # noqa: E402
from app.panel_orttool import parse_poles  # noqa: E402
from app.tokens import TokenRegistry, parse_tokens  # noqa: E402


@pytest.fixture(scope="module")
def demo_bytes():
    return Session.demo().to_bytes()


@pytest.fixture
def actions(demo_bytes):
    return Actions(Session.from_bytes(demo_bytes), session_factory=lambda: Session.from_bytes(demo_bytes))


def _by_name(s, kind, name):
    return next(it for it in s.boards[kind].items if it.name == name)


# -- desk geometry --------------------------------------------------------------------------------
def test_every_zone_is_hit_at_its_centre_and_areas_do_not_overlap():
    for a in L.AREAS:
        assert L.hit(*a.center).key == a.key
    for i, a in enumerate(L.AREAS):
        for b in L.AREAS[i + 1:]:
            overlap = a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1
            assert not overlap, (a.key, b.key)
    assert L.hit(-5, -5) is None
    required = {"working_data", "validation_data", "current_controller", "closid", "freqid", "orttool", "robust", "experiment",
                "evaluate", "bin", "data", "frequency", "controller", "model"}
    assert {a.key for a in L.AREAS} == required


@pytest.mark.parametrize("n", [1, 5, 12, 40])
def test_icon_grid_stays_inside_its_board(n):
    pos, scale = L.grid_positions("data", n)
    a = L.AREA["data"]
    hw, hh = L.ICON_W * scale / 2, L.ICON_H * scale / 2
    assert np.all(pos[:, 0] - hw >= a.x0) and np.all(pos[:, 0] + hw <= a.x1)
    assert np.all(pos[:, 1] - hh - 0.3 * scale >= a.y0) and np.all(pos[:, 1] + hh <= a.y1)
    # no two icons overlap
    d = np.abs(pos[:, None, :] - pos[None, :, :])
    off = ~np.eye(len(pos), dtype=bool)   # one page's icons (the board has pages: layout.board_grid)
    assert np.all((d[..., 0] >= 2 * hw) | (d[..., 1] >= 2 * hh) | ~off)


@pytest.mark.parametrize("aspect", [0.55, 0.8, 1.3, 1.64, 2.0, 3.0])
def test_camera_sees_the_whole_desk_and_fills_the_canvas(aspect):
    pos, look, fov = L.camera_for(aspect)
    half_h = pos[2] * np.tan(np.radians(fov) / 2)
    half_w = half_h * aspect
    # everything drawn (background and the hint line under it) is inside the view ...
    assert pos[0] - half_w <= L.VIEW_X0 and pos[0] + half_w >= L.VIEW_X1
    assert pos[1] - half_h <= L.VIEW_Y0 and pos[1] + half_h >= L.VIEW_Y1
    assert L.VIEW_X0 < 0 and L.VIEW_X1 > L.DESK_W and L.VIEW_Y0 < 0 and L.VIEW_Y1 > L.DESK_H
    # ... and as large as possible: the limiting direction is filled up to the 2 % margin
    fill = max((L.VIEW_X1 - L.VIEW_X0) / (2 * half_w), (L.VIEW_Y1 - L.VIEW_Y0) / (2 * half_h))
    assert fill == pytest.approx(1 / 1.02, rel=1e-9)


def test_desk_refits_to_the_aspect_reported_last():
    from unittest.mock import MagicMock

    from app.desk import Desk

    client = MagicMock()
    client.camera.aspect = 1.6
    desk = Desk(client, Session.demo(), on_select=lambda *a: None, on_drop=lambda *a: None)
    desk.set_camera()
    assert desk._aspect == 1.6
    # a panel docks: the canvas narrows; an event handled late still fits the latest shape
    client.camera.aspect = 0.7
    desk._camera_moved(None)
    assert desk._aspect == 0.7 and tuple(client.camera.position) == L.camera_for(0.7)[0]
    client.camera.aspect = 0.703          # a change of 0.4 % refits too (the margin is 2 %)
    desk._camera_moved(None)
    assert desk._aspect == 0.703
    client.camera.aspect = 1.6            # the panel closes: back to the full canvas
    desk._camera_moved(None)
    assert tuple(client.camera.position) == L.camera_for(1.6)[0]


def test_desk_refits_when_the_browser_reports_a_stale_pose():
    """Seen in browser runs: with a panel open (same aspect), the browser reported the camera at the
    fit of the full canvas (an earlier pose) — the desk at full-width scale behind the panel, and
    no change of the canvas followed to refit it."""
    from unittest.mock import MagicMock

    from app.desk import Desk

    client = MagicMock()
    client.camera.aspect = 0.7
    desk = Desk(client, Session.demo(), on_select=lambda *a: None, on_drop=lambda *a: None)
    desk.set_camera()
    assert tuple(client.camera.position) == L.camera_for(0.7)[0]
    client.camera.position = L.camera_for()[0]   # back to the initial camera, with the unchanged aspect
    desk._camera_moved(None)
    assert tuple(client.camera.position) == L.camera_for(0.7)[0]
    client.camera.aspect = 1.2                   # panel closed, refit; panel open again, refit ...
    desk._camera_moved(None)
    client.camera.aspect = 0.7
    desk._camera_moved(None)
    client.camera.position = L.camera_for(1.2)[0]  # ... but the browser reports the earlier fit
    desk._camera_moved(None)
    assert tuple(client.camera.position) == L.camera_for(0.7)[0]
    zoomed = tuple(np.array(L.camera_for(0.7)[0]) * (1, 1, 0.8))
    client.camera.position = zoomed              # a user's own zoom is left alone
    desk._camera_moved(None)
    assert tuple(client.camera.position) == zoomed


# -- actions: drag & drop and its button twins ------------------------------------------------------
def test_drop_data_on_closid_then_indirect_puts_a_model_on_the_board(actions):
    s = actions.session
    maglev = _by_name(s, "data", "maglev experiment")
    msg = actions.drop(maglev.id, "closid")
    assert "maglev" in msg and s.slots["working_data"] == maglev.id
    item = actions.closid("indirect", **closid_options("indirect", "ARX", {"na": 3, "nb": 3, "nk": 1}))
    assert item.kind == "model" and item in s.boards["model"].items
    assert "closid.indirect" in item.origin and "maglev" in item.origin
    # the maglev plant has an unstable pole pair with product 1 (ALGORITHMS §5.8): the model sees it
    p = np.abs(np.roots(np.asarray(item.model.den[0][0])))
    assert p.max() > 1.05
    assert actions.messages[-1].startswith("CLOSID indirect")


def test_bad_drop_raises_and_leaves_the_session_unchanged(actions):
    s = actions.session
    ctrl = s.boards["controller"].items[0]
    v = s.version
    before = s.to_bytes()
    with pytest.raises(DataError):
        actions.drop(ctrl.id, "working_data")
    with pytest.raises(DataError):
        actions.drop(ctrl.id, "no such zone")
    assert s.version == v and s.to_bytes() == before


def test_put_selected_into_is_the_button_twin_of_the_drag(actions):
    s = actions.session
    with pytest.raises(DataError, match="nothing is selected"):
        actions.put_selected_into("validation_data")
    pi = _by_name(s, "data", "PI loop")
    actions.select(pi.id)
    actions.put_selected_into("validation_data")
    assert s.slots["validation_data"] == pi.id
    n = len(s.boards["data"].items)
    actions.drop(pi.id, "data")  # onto its own board: copy
    assert len(s.boards["data"].items) == n + 1
    actions.drop(s.boards["data"].items[-1].id, "bin")
    assert len(s.boards["data"].items) == n


def test_bad_upload_raises_and_changes_nothing(actions):
    s = actions.session
    v, before = s.version, s.to_bytes()
    for name, content in (("bad.csv", b"u,y\n1,2\nthree,4\n"), ("empty.csv", b""), ("x.exe", b"MZ\x00\x01")):
        with pytest.raises(DataError):
            actions.upload(name, content)
    assert s.version == v and s.to_bytes() == before


def test_upload_csv_and_typed_lti(actions):
    s = actions.session
    t = np.arange(50)
    csv = "u,y\n" + "\n".join(f"{np.sin(k / 5):.6f},{np.cos(k / 5):.6f}" for k in t)
    with pytest.raises(DataError, match="sampling period"):
        actions.upload("sine.csv", csv.encode())
    item = actions.upload("sine.csv", csv.encode(), Ts=0.1)   # the side panel's "Ts" field
    assert item.kind == "data" and item.data.N == 50 and item.data.Ts == 0.1
    np.testing.assert_allclose(np.ravel(item.data.u), np.round(np.sin(t / 5), 6))
    c = actions.import_lti("[0 0.5; 1 -0.9]", form="numden", Ts=0.1, kind="controller", name="typed")
    assert c.name == "typed" and c.lti.dt == 0.1
    np.testing.assert_allclose(c.lti(np.exp(1j * 0.3 * 0.1)), 0.5 / (np.exp(1j * 0.03) - 0.9), rtol=1e-12)


def test_session_file_roundtrip_load_and_reset(actions, demo_bytes):
    s = actions.session
    actions.rename(s.boards["data"].items[0].id, "renamed")
    blob = actions.session_bytes()
    replaced = []
    actions.on_replace.append(replaced.append)
    actions.reset_demo()
    assert all(it.name != "renamed" for it in actions.session.items())
    actions.load_session("mine.idb", blob)
    assert actions.session.boards["data"].items[0].name == "renamed"
    assert len(replaced) == 2
    cur = actions.session
    with pytest.raises(DataError):
        actions.load_session("broken.idb", b"not a zip")
    assert actions.session is cur  # a bad file keeps the session


def test_export_item(actions):
    s = actions.session
    fn, content = actions.export_item(s.boards["data"].items[0].id, "csv")
    assert fn.endswith(".csv") and len(content) > 100


def test_evaluation_items_follow_selection_and_drops(actions):
    s = actions.session
    m = actions.closid("indirect", **closid_options("indirect", "ARX", {"na": 2, "nb": 2, "nk": 1}))
    s.boards["model"].clear_selection()
    assert actions.evaluation_items() == []
    actions.drop(m.id, "evaluate")
    assert [i.id for i in actions.evaluation_items()] == [m.id]


# -- panel option builders ------------------------------------------------------------------------------
def test_closid_options_per_method():
    from engines.estimate import ARX, FIR

    o = closid_options("two_stage", "ARX", {"na": 2, "nb": 2, "nk": 1}, fir_order=30)
    assert o["structure"] == ARX(2, 2, 1) and o["sensitivity"] == FIR(30, 0)
    assert closid_options("tailor_made", "ARX", {}, tm=(2, 2, 1)) == {"nb": 2, "nf": 2, "nk": 1}
    assert closid_options("spectral", "ARX", {}) == {}
    assert "auxiliary" not in closid_options("coprime", "ARX", {"na": 1, "nb": 1, "nk": 1})
    assert make_structure("FIR", {"nb": 5, "nk": 0}) == FIR(5, 0)


def test_parse_poles():
    np.testing.assert_allclose(parse_poles("0.9, 0.5+0.3j; 0.5-0.3i"), [0.9, 0.5 + 0.3j, 0.5 - 0.3j])
    with pytest.raises(DataError):
        parse_poles("0.9, abc")
    with pytest.raises(DataError):
        parse_poles("")


# -- tokens, autosave, restore -------------------------------------------------------------------------
def test_token_registry(tmp_path):
    reg = TokenRegistry(tmp_path)
    t1, own = reg.claim(None)             # a fresh tab: a new token
    assert len(t1) >= 30 and not own
    t2, own = reg.claim(t1)               # a duplicated tab while the first is connected: a new token
    assert t2 != t1 and not own
    reg.release(t1)
    assert reg.claim(t1) == (t1, True)    # a reload of the first tab gets its own token back
    assert not reg.acquire(t1) and not reg.acquire(t2)
    d = reg.directory(t1)
    assert t1 not in d and os.path.dirname(d) == str(tmp_path)
    assert parse_tokens(json.dumps([t1, "bad token!", 3])) == [t1]
    assert parse_tokens("{not json") == [] and parse_tokens(None) == []


def test_tab_scripts_round_trip():
    from app.tokens import emulate, hello_html, parse_hello, tab_html

    local, tab = {"identboard.session." + "s" * 32: "1", "identboard.tokens": json.dumps(["l" * 32])}, {}
    emulate(hello_html("n" * 24), local, tab)
    assert parse_hello(local["identboard.hello." + "n" * 24]) == (None, ["s" * 32, "l" * 32])
    emulate(tab_html("t" * 32, "m" * 24), local, tab)
    assert tab["identboard.tab"] == "t" * 32 and local["identboard.ack." + "m" * 24] == "1"
    emulate(hello_html("k" * 24), local, tab)
    assert parse_hello(local["identboard.hello." + "k" * 24])[0] == "t" * 32
    assert parse_hello("{bad") == (None, [])
    assert parse_hello(json.dumps({"tab": "x'); alert(1)//", "sessions": ["bad token!"]})) == (None, [])


def test_server_restart_restores_the_session(tmp_path, demo_bytes):
    import viser

    from app.server import IdentboardApp

    def start():
        srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        return srv, IdentboardApp(srv, sessions_dir=str(tmp_path))

    srv, app = start()
    try:
        token = app.tokens.claim()[0]
        s, restored, directory = app.session_for(token)
        assert not restored and s.autosave_dir == directory
        a = Actions(s, autosave_dir=directory)
        a.rename(s.boards["data"].items[0].id, "kept across restarts")
        s.flush_autosave(30)  # what the process does when it exits (boards.autosave flushes at exit)
    finally:
        srv.stop()
    srv, app = start()
    try:
        s2, restored, _ = app.session_for(token)
        assert restored and s2.boards["data"].items[0].name == "kept across restarts"
        other, restored_other, _ = app.session_for(app.tokens.claim()[0])
        assert not restored_other and all(it.name != "kept across restarts" for it in other.items())
    finally:
        srv.stop()


# -- one client's UI with a stand-in viser client: errors become notifications, work is off-loop -----
def test_client_ui_runs_actions_on_its_worker_and_notifies_errors(demo_bytes):
    import threading
    from unittest.mock import MagicMock

    from app.client import ClientUI

    client = MagicMock()
    client.client_id = 7
    ui = ClientUI(client, Session.from_bytes(demo_bytes))
    try:
        assert set(ui.desk._nodes) == {it.id for it in ui.session.items()}  # every icon drawn
        gate, caller = threading.Event(), threading.current_thread()
        seen = {}

        def slow():
            seen["thread"] = threading.current_thread()
            gate.wait(10)
            return "slow done"

        fut = ui.run(slow, title="slow")
        assert not fut.done()            # run() returned at once: the caller (event loop) is free
        gate.set()
        assert fut.result(10) == "slow done" and seen["thread"] is not caller
        # a DataError: red notification, session unchanged
        v, before = ui.session.version, ui.session.to_bytes()
        ctrl = ui.session.boards["controller"].items[0]
        assert ui.run(ui.actions.drop, ctrl.id, "working_data", title="Drop").result(10) is None
        kw = client.add_notification.call_args.kwargs
        assert kw["color"] == "red" and "Drop" in client.add_notification.call_args.args[0]
        assert ui.session.version == v and ui.session.to_bytes() == before
        # a successful drop redraws the desk: the slot shows the dropped item
        pi = _by_name(ui.session, "data", "PI loop")
        ui.run(ui.actions.drop, pi.id, "validation_data").result(10)
        assert ui.desk._slot_nodes["validation_data"]["key"][0] == pi.id
        # the bin removes the icon from the scene
        ui.run(ui.actions.drop, pi.id, "bin").result(10)
        assert pi.id not in ui.desk._nodes
    finally:
        ui.close()


def test_cli_defaults_bind_loopback():
    from app.__main__ import build_parser

    a = build_parser().parse_args([])
    assert (a.host, a.port, a.session) == ("127.0.0.1", 8080, None)
    b = build_parser().parse_args(["--host", "0.0.0.0", "--port", "0", "--session", "x.idb"])
    assert (b.host, b.port, b.session) == ("0.0.0.0", 0, "x.idb")


# -- the tool panels' computations, driven without a browser (stand-in viser client) ---------------------
class FakeHandle:
    """Stands in for a viser GUI handle: keeps value / options / figure, accepts callbacks."""

    def __init__(self, **kw):
        self.visible = True
        self.__dict__.update(kw)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def _register(self, fn):
        return fn

    on_click = on_update = on_upload = _register

    def add_tab(self, *a, **k):
        return FakeHandle()

    def __getattr__(self, name):  # dock_left, set_width, remove, expand, ...
        return lambda *a, **k: None


class FakeGui:
    main_panel = FakeHandle()

    def configure_theme(self, **kw):
        pass

    def add_dropdown(self, label, options, initial_value=None, **kw):
        return FakeHandle(label=label, options=tuple(options), value=initial_value or options[0], **kw)

    def add_plotly(self, figure, **kw):
        return FakeHandle(figure=figure, **kw)

    def add_button_group(self, label, options, **kw):
        return FakeHandle(label=label, options=tuple(options), value=options[0])

    def __getattr__(self, name):
        def make(*args, **kw):
            init = kw.pop("initial_value", args[1] if len(args) > 1 else (args[0] if args and name in (
                "add_progress_bar",) else None))
            return FakeHandle(label=args[0] if args else None, value=init, **kw)
        return make


@pytest.fixture
def mock_ui(demo_bytes):
    from unittest.mock import MagicMock

    from app.client import ClientUI

    client = MagicMock()
    client.client_id = 9
    client.gui = FakeGui()
    ui = ClientUI(client, Session.from_bytes(demo_bytes))
    yield ui
    ui.close()


def _shown(panel, key):
    import plotly.graph_objects as go

    fig = panel.plots[key].figure
    return isinstance(fig, go.Figure) and len(fig.data) > 0


def test_closid_panel_steps(mock_ui):
    p = mock_ui.open_tool("closid")
    assert p.method.value == "indirect" and p.data.value.startswith("maglev experiment")
    assert p.controller.value.startswith("maglev C0")   # follows the current-controller slot
    p._construct()
    assert _shown(p, "signals")
    n = len(mock_ui.session.boards["model"].items)
    p.method.value = "two-stage"
    p.structure.value = "ARX"
    item = mock_ui.actions.closid(p._method(), data_id=p.chosen(p.data), **p.options())
    p._show_result(item)
    assert len(mock_ui.session.boards["model"].items) == n + 1 and _shown(p, "object")


def test_freqid_panel_weight_editor_and_fit(mock_ui):
    p = mock_ui.open_tool("freqid")
    assert p.domain.value == "continuous"   # the demo FRF has no Ts
    # issue 13 defect: the editor's default interval lies inside the data's band
    fd0 = mock_ui.session.frequency.items[0].data
    assert fd0.omega.min() < p.wa.value < p.wb.value < fd0.omega.max()
    n_journal = len(mock_ui.session.journal)
    p.wa.value, p.wb.value, p.wdrag.value, p.wlevel.value = 50.0, 200.0, 100.0, -6.0
    for op in ("load", "smooth", "integrate", "differentiate", "shape"):
        p._edit_weight(op)
    assert _shown(p, "weight") and p.weight.value == "advanced"
    # every editor operation was one session action (replayed by a session script)
    ops = [e.kwargs.get("op", e.args[0] if e.args else None) for e in mock_ui.session.journal[n_journal:]]
    assert [e.op for e in mock_ui.session.journal[n_journal:]] == ["weight_operation"] * 5
    p._save_weight()
    assert mock_ui.session.boards["frequency"].items[-1].is_weight
    p.weight.value = "inverse"
    # FREQID's model dialog: name, description and evaluation range before the model goes on the board
    n = len(mock_ui.session.models)
    runs = []
    mock_ui.run = lambda fn, *a, **k: runs.append((fn, a, k))
    confirm = p._model_dialog(p.chosen(p.data), 4, 2, "ls", p.options())
    fd = mock_ui.session.frequency.items[0].data
    assert (p.w_from.value, p.w_to.value) == (fd.omega.min(), fd.omega.max())   # the data's range
    assert len(mock_ui.session.models) == n                                     # nothing on the board yet
    p.name.value, p.desc.value, p.w_from.value, p.w_to.value = "my fit", "four poles", 10.0, 300.0
    confirm()
    fn, a, k = runs[-1]
    item = fn(*a, **{kk: v for kk, v in k.items() if kk in ("name", "description", "omega_range")})
    p._show_result(item)
    assert item.name == "my fit" and item.description == "four poles" and item.omega_range == (10.0, 300.0)
    assert _shown(p, "criterion") and _shown(p, "fit")
    # the fit view is drawn on the model's evaluation range
    x = p.plots["fit"].figure.data[-1].x
    assert x.min() == pytest.approx(10.0) and x.max() == pytest.approx(300.0)


def test_orttool_panel_frames(mock_ui):
    p = mock_ui.open_tool("orttool")
    p._arx()
    assert "," in p.poles.value
    p.src.value = "Laguerre"
    p._max()
    assert p.n.value >= 1
    p.n.value = 4
    p._ic_test()
    assert _shown(p, "ic")
    item = mock_ui.actions.orttool(data_id=p.chosen(p.data), poles=p.basis_poles(), n=4, initial_conditions="none")
    p._done(item)
    for v in ("simulation + impulse response", "Bode", "prediction error", "coefficients", "poles + zeros"):
        p.view.value = v
        p._view()
        assert _shown(p, "view1"), v
    p.red_order.value = 2
    p._hsv()
    assert _shown(p, "hsv")
    n = len(mock_ui.session.boards["model"].items)
    p._reduce()
    assert len(mock_ui.session.boards["model"].items) == n + 1
    p.iters.value, p.reduce_to.value = 2, 2
    n = len(mock_ui.session.boards["model"].items)
    p._iterate()
    # the iterated model is on the board (no hidden state) and is the basis of the next Run
    it = mock_ui.session.boards["model"].items[-1]
    assert len(mock_ui.session.boards["model"].items) == n + 1 and it.name.startswith("orttool iter. 2x")
    assert p.src.value == "from a model" and p.chosen(p.model) == it.id
    # the reduction offers all four methods, and each result gets its own name
    assert list(p.red_method.options) == ["balanced truncation", "singular perturbation", "frequency weighted",
                                          "approximate realization"]
    p.red_method.value = "frequency weighted"
    p._reduce()
    assert mock_ui.session.boards["model"].items[-1].name.endswith("red. FW 2")
    assert "red. FW 2" in mock_ui.actions.messages[-1]
    # initial conditions are typed as numbered in the plot (from 1)
    p.ic.value, p.ic_idx.value = "chosen", "1, 3"
    assert p.ic_option() == [0, 2]
    p._prepare()
    assert "means removed" in mock_ui.session.boards["data"].items[-1].name


def test_robust_panel_steps_reach_a_robust_controller(mock_ui):
    p = mock_ui.open_tool("robust")
    p.step2_4()
    assert p.state["validation"].close and _shown(p, "poles")
    p.step5()
    assert _shown(p, "ellipse")
    p.step7()
    res = p.state["design"]
    assert res.feasible and res.margin > 1 and _shown(p, "dregion")
    # every designed pole lies in the D-region (ALGORITHMS §5.5 membership test)
    from engines.robust import DRegion
    z = np.asarray(res.poles, complex)
    assert np.all(np.abs(z) < DRegion(0.05, 0.7).kappa(np.abs(np.angle(z))))
    # the plant model of steps 2-4 is on the board and is what steps 5-7 used
    assert p.state["design_step"].model_id == p.state["plant"].id
    assert p.chosen(p.plant) == p.state["plant"].id
    p.sample_check()                      # the batch step (in-process here: no batch executor)
    assert "10000 plants sampled" in p.tcheck.content and "all inside D" in p.tcheck.content
    n = len(mock_ui.session.boards["controller"].items)
    p.copy_controller()
    assert len(mock_ui.session.boards["controller"].items) == n + 1
    robust_item = mock_ui.session.boards["controller"].items[-1]
    assert "robust design" in robust_item.origin
    assert p.loop_ctrl.value.startswith(robust_item.name)
    # step 8: a simulated second experiment with the robust controller, steps 2-4 on it
    p.step8_experiment()
    exp2 = [i for i in mock_ui.session.data if i.name.startswith("second experiment")][-1]
    assert exp2.origin.startswith("simulated") and p.exp2.value.startswith(exp2.name)
    p.step8()
    assert _shown(p, "poles2") and "θ̂2" in p.t8.content
    plant2 = p.state["r8"].item
    assert p.plant2.value.startswith(plant2.name)
    # step 9 with the paper's defaults R_fix = 1, S_fix = 1 + q^-1, deg Q = 1
    assert (p.rfix9.value, p.sfix9.value, int(p.degq.value)) == ("none", "1 + q⁻¹ (zero gain at Nyquist)", 1)
    p.step9()
    q = [i for i in mock_ui.session.controllers if i.name == "Q-controller"]
    assert len(q) == 1 and _shown(p, "eu") and "% lower" in p.t9.content
    # issue 30 item 8: step 9 on a θ̂2 that failed step 8's check says so
    assert ("failed step 8's pole comparison" in p.t9.content) == (not p.state["r8"].validation.close)
    # issue 30 item 9: the paper's figure for this deg Q (dim θ_Q = 2: 18.66 %), not "19 %"
    assert "18.66 % at deg Q = 1 (dim θ_Q = 2)" in p.t9.content and "19 % on its maglev" not in p.t9.content


def test_evaluation_panel_draws_every_checked_view(mock_ui):
    a = mock_ui.actions
    m = a.closid("indirect", **closid_options("indirect", "ARX", {"na": 3, "nb": 3, "nk": 1}))
    a.select(m.id, add=False)
    for cb in mock_ui.sidebar.checks.values():
        cb.value = True
    p = mock_ui.open_tool("evaluate")
    p.draw(True)
    from figures import EVALUATION_VIEWS
    for k in EVALUATION_VIEWS:
        assert _shown(p, k), k
    assert any(t.name == m.name for t in p.plots["bode"].figure.data)


# -- selection-based buttons act on what the side panel showed (no rename race) ----------------------
def _gate(ui):
    """Block the client's worker until the returned event is set (a slow job ahead in the queue)."""
    import threading

    gate = threading.Event()
    ui.run(lambda: gate.wait(10))
    return gate


def test_rename_clicked_before_the_panel_caught_up_renames_nothing(mock_ui):
    ui, sb = mock_ui, mock_ui.sidebar
    s = ui.session
    a = _by_name(s, "data", "maglev experiment")
    b = _by_name(s, "data", "PI loop")
    ui._select_and_show(a.id, False)
    assert sb.rename_btn.label == "rename 'maglev experiment'"
    gate = _gate(ui)
    ui._desk_select(b.id, False)          # the desk click on B is queued behind a slow job ...
    fut = sb.request_rename("renamed")    # ... and rename is clicked while the panel still shows A
    gate.set()
    assert fut.result(10) is None
    assert a.name == "maglev experiment" and b.name == "PI loop"
    title, body = ui.client.add_notification.call_args.args[:2]
    assert title == "Rename" and "changed" in body and "'PI loop'" in body
    assert ui.client.add_notification.call_args.kwargs["color"] == "red"
    # now the panel shows B, with B's name on the button: the next click renames B
    assert sb._info_id == b.id and sb.rename_btn.label == "rename 'PI loop'"
    sb.request_rename("renamed").result(10)
    assert b.name == "renamed" and a.name == "maglev experiment"
    assert sb.rename_btn.label == "rename 'renamed'"


def test_download_and_put_refuse_when_the_selection_changed_after_the_click(mock_ui):
    ui, sb = mock_ui, mock_ui.sidebar
    s = ui.session
    a = _by_name(s, "data", "maglev experiment")
    b = _by_name(s, "data", "PI loop")
    ui._select_and_show(a.id, False)
    ui.client.send_file_download.reset_mock()
    gate = _gate(ui)
    ui._desk_select(b.id, False)
    fut = sb.request_download("npz")
    gate.set()
    fut.result(10)
    ui.client.send_file_download.assert_not_called()
    sb.request_download("npz").result(10)   # the panel shows B now: B is downloaded
    assert ui.client.send_file_download.call_args.args[0].startswith("PI_loop")
    # one click: the browser saves at once (issue 13: no second click on a notification link)
    assert ui.client.send_file_download.call_args.kwargs.get("save_immediately") is True
    # put: the click counted B selected; a clear queued ahead of it changes the selection
    slot = s.slots.get("validation_data")
    gate = _gate(ui)
    ui._desk_background()
    fut = sb.request_put("validation_data")
    gate.set()
    fut.result(10)
    assert s.slots.get("validation_data") == slot
    assert "selection changed" in ui.client.add_notification.call_args.args[1]
    ui._select_and_show(b.id, False)
    sb.request_put("validation_data").result(10)
    assert s.slots.get("validation_data") == b.id


# -- ORTTOOL: data-based basis poles -------------------------------------------------------------------------
def test_orttool_proposes_arx_poles_of_the_chosen_data_and_keeps_typed_ones(mock_ui):
    from engines.orttool import arx_poles

    from app.panel_orttool import DEFAULT_POLES

    ui = mock_ui
    p = ui.open_tool("orttool")
    ui.jobs.submit(lambda: None).result(10)     # the proposal queued by opening the panel has run
    it = ui.actions.item(p.chosen(p.data))
    want = arx_poles(it.data, int(p.arx_order.value))
    got = parse_poles(p.poles.value)
    assert p.poles.value != DEFAULT_POLES and len(got) == len(want) == 3
    assert np.all(np.abs(got) < 1)
    # the text is the ARX poles to its 4 printed digits (any order of the conjugates)
    assert np.allclose(np.sort_complex(got), np.sort_complex(want), rtol=1e-3, atol=1e-3)
    assert "ARX(3)" in p.poles_note.content and it.name in p.poles_note.content
    # another data set: a new proposal (the field still holds our proposal)
    other = _by_name(ui.session, "data", "PI loop")
    p.data.value = f"{other.name} · {other.id[:4]}"
    p.propose_poles()
    assert np.allclose(np.sort_complex(parse_poles(p.poles.value)),
                       np.sort_complex(arx_poles(other.data, 3)), rtol=1e-3, atol=1e-3)
    # the user types poles: a later change of data keeps them and says so
    p.poles.value = "0.5, 0.2"
    p.data.value = f"{it.name} · {it.id[:4]}"
    p.propose_poles()
    assert p.poles.value == "0.5, 0.2" and "your poles are kept" in p.poles_note.content


def test_closid_panel_offers_the_subspace_structure(mock_ui):
    from app.panel_closid import closid_options, make_structure
    from engines.estimate import N4SID

    assert make_structure("N4SID", {"nx": 0}) == N4SID(nx="auto")
    assert make_structure("N4SID", {"nx": 3}) == N4SID(nx=3)
    a = mock_ui.actions
    m = a.closid("dual-Youla", **closid_options("dual_youla", "N4SID", {"nx": 0}))
    assert m.estimate.settings["structure"]["structure"] == "N4SID"
    assert abs(max(abs(m.model.poles())) - 1.13) < 0.1   # the maglev's unstable pole (README)


def test_the_information_follows_the_selection(mock_ui):
    """Issue 13 defect: "clear selection" left the old information shown."""
    a, sb = mock_ui.actions, mock_ui.sidebar
    d = mock_ui.session.data.by_name("PI loop")
    mock_ui._select_and_show(d.id, False)
    assert "PI loop" in sb.info.content and sb.name.value == "PI loop"
    a.clear_selection()
    sb.refresh()
    assert "Click an icon" in sb.info.content and sb.name.value == "" and sb.rename_btn.label == "rename"
    a.select(d.id, add=False)             # selected without the click path (e.g. restored after a reload)
    sb.refresh()
    assert "PI loop" in sb.info.content and sb.name.value == "PI loop"
    sb.name.value = "PI loop, renamed"    # a name being typed survives a redraw
    sb.refresh()
    assert sb.name.value == "PI loop, renamed"


# -- issue 13: explicit inputs, "(none)" controller, RST as RST, names ------------------------------------
def _label(item):
    from app.panel_base import _choice_label

    return _choice_label(item)


def test_none_controller_means_none_two_stage_and_spectral_run_indirect_needs_one(mock_ui):
    s = mock_ui.session
    p = mock_ui.open_tool("closid")
    assert s.slots["current_controller"] is not None        # the slot holds maglev C0 ...
    p.controller.value = "(none)"                           # ... but the user chose no controller
    for method in ("two-stage", "spectral"):
        n = len(s.models.items)
        p.method.value = method
        p._run()                                            # the panel's Run button
        mock_ui.jobs.submit(lambda: None).result(60)
        assert len(s.models.items) == n + 1, method
        item = s.models.items[-1]
        assert "with controller" not in item.origin, item.origin
    p.method.value = "indirect"
    n = len(s.models.items)
    p._run()
    mock_ui.jobs.submit(lambda: None).result(60)
    assert len(s.models.items) == n
    assert "indirect method needs the controller" in mock_ui.client.add_notification.call_args.args[1]
    with pytest.raises(DataError, match="indirect method needs the controller"):
        mock_ui.actions.closid("indirect", data_id=p.chosen(p.data), controller_id=False, **p.options())


def test_a_drop_on_a_tool_sets_that_tools_input_and_no_slot(mock_ui):
    ui, s = mock_ui, mock_ui.session
    maglev, pi = _by_name(s, "data", "maglev experiment"), _by_name(s, "data", "PI loop")
    pic = _by_name(s, "controller", "PI controller")
    ort = ui.open_tool("orttool")
    assert ort.data.value == _label(maglev)
    slots = dict(s.slots)
    ui.run(ui.actions.drop, pi.id, "closid", on_done=lambda _m: ui._after_drop(pi.id, "closid")).result(30)
    ui.run(ui.actions.drop, pic.id, "closid", on_done=lambda _m: ui._after_drop(pic.id, "closid")).result(30)
    ui.jobs.submit(lambda: None).result(30)
    cl = ui.panels["closid"]
    assert s.slots == slots                                        # no tool changed a slot ...
    assert cl.data.value == _label(pi) and cl.controller.value == _label(pic)   # ... CLOSID took both
    assert "PI controller" in cl.input_note.content and "dropped" in cl.input_note.content
    assert ort.data.value == _label(maglev)                         # ORTTOOL still uses its own data
    assert "CLOSID" in ui.client.add_notification.call_args.args[1]
    # ORTTOOL's "put the selected range on the data board" is ORTTOOL's data, not the working data
    ort._prepare()
    assert s.slots == slots and ort.data.value.startswith("maglev experiment (samples")
    # a frequency item dropped on FREQID is FREQID's input only: the Bode view does not overlay it
    frf = _by_name(s, "frequency", "flexible FRF")
    ui.run(ui.actions.drop, frf.id, "freqid", on_done=lambda _m: ui._after_drop(frf.id, "freqid")).result(30)
    ui.jobs.submit(lambda: None).result(30)
    assert ui.panels["freqid"].data.value == _label(frf)
    ev = ui.open_tool("evaluate")
    assert ev.inputs()[4] == []
    # choosers at the top of every tool: the first GUI element after the header line is an input
    for key in ("closid", "orttool", "freqid", "robust", "evaluate", "openloop"):
        panel = ui.open_tool(key)
        assert panel.input_note is not None and panel._choosers, key


def test_rst_step_response_in_the_evaluation_view_equals_robust_step_8(mock_ui):
    """The robust controller (R, S, T) in the evaluation view: its r -> y step response is the loop
    that step 8 simulates (here noise-free, on the scenario's own plant)."""
    from boards.items import DataItem, ModelItem
    from engines.estimate import Estimate
    from engines.lti import tf_q
    from engines.scenarios import maglev_plant

    a, s = mock_ui.actions, mock_ui.session
    d = _by_name(s, "data", "maglev experiment")
    c0 = _by_name(s, "controller", "maglev C0")
    k = s.design_robust(d.id, c0.id, Sfix=(1.0, 1.0), add_model=False, require_feasible=True)
    assert k.is_rst and len(k.controller.T) >= 1
    st = dict(d.scenario["settings"], noise_std=0.0)
    quiet = s.add(DataItem(d.data, name="maglev, noise-free", scenario={"function": d.scenario["function"],
                                                                         "settings": st}))
    exp = s.robust_second_experiment(k.id, quiet.id)                 # step 8, simulated
    B0, A0 = maglev_plant(tuple(st["theta"]), st["unmodelled_pole"], st["Ts"])
    true = s.add(ModelItem(Estimate(model=tf_q(B0, A0, st["Ts"]), method="true plant"), name="true plant"))
    for key, cb in mock_ui.sidebar.checks.items():
        cb.value = key == "steps"
    p = mock_ui.open_tool("evaluate")
    p.refresh()
    p.models_dd.value, p.ctrl_dd.value = _label(true), _label(k)
    p.draw(True)
    fig = p.plots["steps"].figure
    ry = next(t for t in fig.data if (t.meta or "").startswith("r → y (T/R 2-DOF)"))
    ru = next(t for t in fig.data if (t.meta or "").startswith("r → u (T/R 2-DOF)"))
    half = int(round(st["period"] / 2 / st["Ts"]))                # the square wave's first up-step
    n = min(half, len(ry.y))
    assert n >= 50
    amp = st["amplitude"]
    np.testing.assert_allclose(np.asarray(ry.y[:n]) * amp, np.ravel(exp.data.y)[:n], atol=1e-9)
    np.testing.assert_allclose(np.asarray(ru.y[:n]) * amp, np.ravel(exp.data.u)[:n], atol=1e-9)
    # the four blocks stay those of the feedback part S/R, and say so
    titles = [a_.text for a_ in fig.layout.annotations]
    assert any("(S/R feedback)" in t for t in titles) and any("T/R 2-DOF" in t for t in titles)
    assert "RST" in p.msg.content


def test_new_items_get_names_that_tell_them_apart(actions):
    from engines.estimate import ARX, OE

    s = actions.session
    maglev = _by_name(s, "data", "maglev experiment")
    c0 = _by_name(s, "controller", "maglev C0")
    ind = actions.closid("indirect", data_id=maglev.id, controller_id=c0.id, structure=ARX(3, 3, 1))
    ind2 = actions.closid("indirect", data_id=maglev.id, controller_id=c0.id, structure=ARX(3, 3, 1))
    two = actions.closid("two-stage", data_id=maglev.id, structure=OE(2, 2, 1))
    assert ind.name == "indirect ARX(3,3,1) on maglev experiment"
    assert ind2.name == "indirect ARX(3,3,1) on maglev experiment 2"
    assert two.name == "two-stage OE(2,2,1) on maglev experiment"
    frf = _by_name(s, "frequency", "flexible FRF")
    fq = actions.freqid(frf.id, 4, 2)
    assert fq.name == "freqid LS 4/2 on flexible FRF"
    ort = actions.orttool(data_id=maglev.id, poles=[0.9, 0.5], n=4)
    assert ort.name == "orttool n=4 on maglev experiment"
    red = s.reduce_model(ort.id, 2, "balanced_truncation")
    assert red.name == "orttool n=4 on maglev experiment red. BT 2"
    ol = s.identify_open_loop(ARX(2, 2, 1), data_id=maglev.id)
    assert ol.name == "ARX(2,2,1) on maglev experiment"
    rob = s.robust_estimate(maglev.id, c0.id)
    assert rob.item.name == "robust plant θ̂ on maglev experiment"
    # the frequency responses of one model, and saved weights, are told apart too
    r1, r2 = s.frequency_response(ind.id), s.frequency_response(ind.id)
    w1, w2 = actions.add_weight(frf.data, "weight for flexible FRF"), actions.add_weight(frf.data, "weight for flexible FRF")
    assert r1.name != r2.name and w1.name == "weight for flexible FRF" and w2.name == "weight for flexible FRF 2"
    names = [m.name for m in s.models.items]
    assert len(names) == len(set(names))


def test_ts_of_imported_data_applies_to_the_next_time_data_import_only(mock_ui):
    ui, sb, s = mock_ui, mock_ui.sidebar, mock_ui.session
    csv = b"u,y\n1,2\n3,4\n5,6\n7,8\n"
    n = len(s.data.items)
    # without Ts and without a time column: the error speaks of the side panel's field, not of Ts=
    assert sb.import_file("a.csv", csv).result(30) is None
    body = ui.client.add_notification.call_args.args[1]
    assert "set the sampling time Ts of the imported data in the side panel" in body and "Ts=" not in body
    assert len(s.data.items) == n
    # the user sets Ts and chooses the same file again: imported with it, then the field clears
    sb.import_ts.value = 0.01
    item = sb.import_file("a.csv", csv).result(30)
    assert item.kind == "data" and item.data.Ts == 0.01 and sb.import_ts.value == 0.0
    assert "next time-data file" in sb.import_ts.hint
    # the next import does not reuse it
    assert sb.import_file("a.csv", csv).result(30) is None and len(s.data.items) == n + 1
    # a frequency file keeps its own time base although a time-data Ts is set ...
    sb.import_ts.value = 0.02
    frf = b"# Ts = 0.05\nomega,real,imag\n0.1,1,0\n1,0.5,-0.5\n10,0.1,-0.1\n"
    f1 = sb.import_file("f.csv", frf).result(30)
    assert f1.kind == "frequency" and f1.data.Ts == 0.05 and sb.import_ts.value == 0.02
    # ... unless the user sets one for frequency data (next import only, too)
    sb.import_ts_f.value = 0.2
    f2 = sb.import_file("f.csv", frf).result(30)
    assert f2.data.Ts == 0.2 and sb.import_ts_f.value == 0.0


def test_the_upload_button_is_new_after_every_upload(mock_ui):
    from types import SimpleNamespace

    sb = mock_ui.sidebar
    first = sb.upload
    ev = SimpleNamespace(target=SimpleNamespace(value=SimpleNamespace(name="a.csv", content=b"u,y\n1,2\n")))
    sb._on_upload(ev)
    mock_ui.jobs.submit(lambda: None).result(30)
    assert sb.upload is not first   # choosing the same file again is a new upload


def test_first_run_guide_advances_with_the_steps_and_is_remembered(mock_ui):
    from app.guide import DONE_TEXT, HIDDEN, STEPS, STORAGE_KEY

    ui, s = mock_ui, mock_ui.session
    g = ui.desk.guide
    assert g.visible and g.step == 0 and "maglev experiment" in g.text()
    maglev = _by_name(s, "data", "maglev experiment")
    pi = _by_name(s, "data", "PI loop")
    ui.desk.on_drop(pi.id, "orttool")                # not the step: nothing advances
    assert g.step == 0
    ui.desk.on_drop(maglev.id, "closid")
    ui.jobs.submit(lambda: None).result(30)
    assert g.step == 1 and "indirect" in g.text()
    p = ui.panels["closid"]
    p._run()
    ui.jobs.submit(lambda: None).result(60)
    model = next(m for m in s.models.items if "closid.indirect" in m.origin)
    assert g.step == 2 and "evaluation views" in g.text()
    ui.desk.on_drop(model.id, "evaluate")
    ui.jobs.submit(lambda: None).result(60)
    assert g.step == len(STEPS)
    ui.client.local_storage.set_item.assert_called_with(STORAGE_KEY, HIDDEN)
    assert g.text() == DONE_TEXT
    # hidden with the side panel's button (or a click on the guide), brought back from the start
    g.toggle()
    assert not g.visible and g.text() == "" and g.button.label == "show first-run guide"
    ui.client.local_storage.set_item.assert_called_with(STORAGE_KEY, HIDDEN)
    g.toggle()
    assert g.visible and g.step == 0 and g.button.label == "hide first-run guide"
    ui.client.local_storage.set_item.assert_called_with(STORAGE_KEY, "shown")
