"""app/viser_compat.py: each viser/plotly internal the app relies on, pinned against the installed
versions (these tests fail when an upgrade changes one of them); no private viser/plotly name used
elsewhere in app/; the desk and the tool panels wait on viser's events, not on timers; plotly's
global default template left alone."""
from __future__ import annotations

import ast
import asyncio
import json
import pathlib
import re
import subprocess
import sys
import threading

import numpy as np
import plotly
import plotly.graph_objects as go
import plotly.io as pio
import pytest
import viser

from app import viser_compat as vc

ROOT = pathlib.Path(__file__).resolve().parent.parent
APP = ROOT / "app"
VISER_DIR = pathlib.Path(viser.__file__).parent


# ================================================================================================
# viser
# ================================================================================================
def test_viser_is_the_version_viser_compat_was_written_for():
    assert viser.__version__ == vc.VISER_VERSION
    assert f'"viser=={vc.VISER_VERSION}"' in (ROOT / "pyproject.toml").read_text()


class _Browser:
    """A bare websocket client speaking viser's protocol: the browser as the server sees it."""

    def __init__(self, url):
        self.url = url
        self.messages = []
        self._changed = asyncio.Event()

    async def connect(self):
        import websockets

        self.ws = await websockets.connect(self.url, subprotocols=[f"viser-v{viser.__version__}"],
                                           max_size=None, compression=None, ping_interval=None)
        self._reader = asyncio.create_task(self._read())
        await self.send({"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [0.0, 0.0, 10.0],
                         "fov": 0.5, "near": 0.01, "far": 1000.0, "image_height": 800, "image_width": 1280,
                         "look_at": [0.0, 0.0, 0.0], "up_direction": [0.0, 1.0, 0.0]})

    async def send(self, msg):
        import msgspec

        await self.ws.send(msgspec.msgpack.encode(msg))

    async def _read(self):
        from bench.load import decode_frame

        try:
            async for raw in self.ws:
                self.messages.extend(decode_frame(raw))
                self._changed.set()
        except Exception:
            pass

    def of_type(self, t):
        return [m for m in self.messages if m.get("type") == t]

    async def wait(self, predicate, timeout=20.0):
        deadline = asyncio.get_running_loop().time() + timeout
        while not predicate():
            left = deadline - asyncio.get_running_loop().time()
            if left <= 0:
                raise TimeoutError("the server did not send what was waited for")
            self._changed.clear()
            try:
                await asyncio.wait_for(self._changed.wait(), min(left, 0.5))
            except asyncio.TimeoutError:
                pass


def _wait_for(predicate, timeout=20.0):
    ev = threading.Event()
    for _ in range(int(timeout / 0.05)):
        if predicate():
            return True
        ev.wait(0.05)
    return predicate()


@pytest.fixture
def server():
    pytest.importorskip("websockets")
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        yield s
    finally:
        s.stop()


def test_uploads_are_refused_while_they_arrive_and_a_small_one_still_goes_in(server):
    """guard_uploads: handle_uuid is the uuid upload messages carry; a declared oversize is refused at
    its first message; a client sending more than it declared is refused as soon as the bytes
    received (counted by viser's own handler, which runs first) pass the limit; refused transfers
    never reach on_upload; a file within the limit does."""
    limit = 1000
    seen = {}
    refused = []
    uploaded = []

    def connect(client):
        btn = client.gui.add_upload_button("up")
        btn.on_upload(lambda _e: uploaded.append(btn.value.name))
        seen["uuid"] = vc.handle_uuid(btn)
        seen["states"] = client.gui._current_file_upload_states
        seen["guarded"] = vc.guard_uploads(client, lambda u: limit if u == seen["uuid"] else 0,
                                           lambda name, size, lim: refused.append((name, size, lim)))
    server.on_client_connect(connect)

    async def go():
        b = _Browser(f"ws://127.0.0.1:{server.get_port()}")
        await b.connect()
        await b.wait(lambda: b.of_type("GuiUploadButtonMessage"))
        btn = b.of_type("GuiUploadButtonMessage")[0]["uuid"]
        assert btn == seen["uuid"] and isinstance(btn, str)

        def start(tid, name, parts, size):
            return b.send({"type": "FileTransferStartUpload", "source_component_uuid": btn, "transfer_uuid": tid,
                           "filename": name, "mime_type": "text/plain", "part_count": parts, "size_bytes": size})

        def part(tid, i, content):
            return b.send({"type": "FileTransferPart", "source_component_uuid": btn, "transfer_uuid": tid,
                           "part_index": i, "content": content})
        await start("t-big", "big.txt", 10, 5000)
        await b.wait(lambda: len(refused) >= 1)
        await start("t-liar", "liar.txt", 3, 100)
        for i in range(3):
            await part("t-liar", i, b"x" * 600)
        await b.wait(lambda: len(refused) >= 2)
        await start("t-ok", "ok.txt", 1, 500)
        await part("t-ok", 0, b"y" * 500)
        await b.wait(lambda: uploaded)
        await b.ws.close()
    asyncio.run(go())
    assert seen["guarded"] is True
    # refused at the second part: 1200 bytes, counted by viser's handler before ours ran
    assert refused == [("big.txt", 5000, limit), ("liar.txt", 1200, limit)]
    assert uploaded == ["ok.txt"]
    assert seen["states"] == {}


def test_guard_uploads_ignores_an_object_that_is_not_a_viser_client():
    from unittest.mock import MagicMock

    assert vc.guard_uploads(MagicMock(), lambda u: 0, lambda *a: None) is False
    assert vc.handle_uuid(object()) is None


def test_the_fov_nudge_is_sent_and_the_browser_answers_a_fov_message_with_its_camera(server):
    """request_camera_report: the server sends a fov only when it changes (np.allclose), the nudge is
    such a change at the desk's fov, and viser's browser client answers a fov message by sending its
    camera (pinned in the client source shipped with viser)."""
    clients = []
    server.on_client_connect(clients.append)
    fov = float(np.radians(30.0))
    assert not np.allclose(fov, fov + vc.CAMERA_NUDGE)

    async def go():
        b = _Browser(f"ws://127.0.0.1:{server.get_port()}")
        await b.connect()
        await asyncio.get_running_loop().run_in_executor(None, _wait_for, lambda: clients)
        cam = clients[0].camera
        n0 = len(b.of_type("SetCameraFovMessage"))
        sent = []
        for nudged in (False, False, True, False):
            vc.request_camera_report(cam, fov, nudged)
            # a marker message after each request: once it arrives, the request's message (if any) has
            cam.near = 0.02 + 0.001 * len(sent)   # ... arrived before it (one connection, in order)
            sent.append(cam.near)
            await b.wait(lambda: len(b.of_type("SetCameraNearMessage")) >= len(sent))
        await b.ws.close()
        return [m["fov"] for m in b.of_type("SetCameraFovMessage")[n0:]]
    fovs = asyncio.run(go())
    # fov (a change from the browser's 0.5), fov again (nothing), the nudge, back to fov
    assert fovs == pytest.approx([fov, fov + vc.CAMERA_NUDGE, fov], abs=1e-12)
    handler = (VISER_DIR / "client" / "src" / "MessageHandler.tsx").read_text()
    case = handler.split('case "SetCameraFovMessage"', 1)[1].split("case ", 1)[0]
    assert "sendCamera()" in case
    controls = (VISER_DIR / "client" / "src" / "CameraControls.tsx").read_text()
    sender = controls.split("const sendCamera = React.useCallback", 1)[1].split("}, [", 1)[0]
    assert "image_width: canvas.width" in sender and "image_height: canvas.height" in sender


def test_a_dock_wider_than_the_window_leaves_the_canvas_strip():
    """fill_window / window_size (the large views): set_width takes any positive width and sends
    it; viser's client has no upper bound on a docked region and draws the regions at the window's
    width less MIN_CANVAS_PX (pinned in the client source shipped with viser; the browser side in
    tests/test_browser_large_views.py)."""
    sent = []

    class Panel:
        set_width = sent.append

    vc.fill_window(Panel())
    assert sent == [vc.DOCK_FILL_PX] and vc.DOCK_FILL_PX > 10_000
    from viser._gui_handles import _check_dimension   # what PanelHandle.set_width checks

    _check_dimension(vc.DOCK_FILL_PX, "width", allow_none=False)   # no upper bound on the server either
    types = (VISER_DIR / "client" / "src" / "dock" / "types.ts").read_text()
    assert re.search(rf"export const MIN_CANVAS_PX = {vc.DOCK_MIN_CANVAS_PX};", types)
    manager = (VISER_DIR / "client" / "src" / "dock" / "DockManager.tsx").read_text()
    squeeze = manager.split("function squeezeRendered", 1)[1].split("\n}\n", 1)[0]
    assert "const available = containerWidth - MIN_CANVAS_PX;" in squeeze
    assert "const scale = Math.max(0, available) / total;" in squeeze
    recon = (VISER_DIR / "client" / "src" / "dock" / "widthReconciliation.ts").read_text()
    assert "There is no upper bound on" in recon
    w, h = vc.window_size(931 / 900, vc.DOCK_MIN_CANVAS_PX / 900, 569)
    assert (w, h) == pytest.approx((1500, 900))


# ================================================================================================
# plotly
# ================================================================================================
def test_layout_keys_are_the_layout_properties_set():
    from plotly.subplots import make_subplots

    fig = make_subplots(rows=2, cols=2)
    fig.update_layout(title="t")
    assert set(vc.layout_keys(fig)) == set(fig.layout.to_plotly_json())
    names = {a.plotly_name for a in fig.select_xaxes()} | {a.plotly_name for a in fig.select_yaxes()}
    assert {k for k in vc.layout_keys(fig) if k[1:5] == "axis"} == names
    assert "xaxis" not in vc.layout_keys(go.Figure())


def test_set_template_stores_the_template_as_it_is_without_validating_it(monkeypatch):
    from _plotly_utils.basevalidators import BaseTemplateValidator

    T = go.layout.Template(pio.templates["plotly_white"])
    validated = json.loads(go.Figure(layout=dict(template=T)).to_json())

    def refuse(self, *a, **k):
        raise AssertionError("the template was validated")
    monkeypatch.setattr(BaseTemplateValidator, "validate_coerce", refuse)
    fig = go.Figure(go.Scatter(x=[1, 2], y=[3, 4]))
    assert vc.set_template(fig, T) is fig
    assert fig.layout.template == T
    assert json.loads(fig.to_json())["layout"] == validated["layout"]
    with pytest.raises(AssertionError):      # the public route validates it (the 20 ms)
        go.Figure().update_layout(template=T)
    monkeypatch.undo()
    with pytest.raises(ValueError):          # validation is on again for everything else
        fig.update_layout(not_a_property=1)
    fig.layout.template.layout.paper_bgcolor = "red"   # the figure's own copy: T is unchanged
    assert T.layout.paper_bgcolor == "white"


def test_importing_the_app_and_drawing_leaves_plotlys_default_template_alone():
    code = """
import plotly.io as pio
before = pio.templates.default
import app.server, app.client, figures
from figures import common
from engines.lti import tf_q
G = tf_q([0, 0.5], [1, -0.9], 0.1)
figs = [figures.bode([("G", "#ff0000", G)]), figures.pole_zero([("G", "#ff0000", G)])]
print(pio.templates.default == before, before,
      all(f.layout.template == pio.templates["plotly_white"] for f in figs),
      common.TEMPLATE == pio.templates["plotly_white"])
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "plotly", "True", "True"]


# ================================================================================================
# no private viser/plotly name outside viser_compat.py
# ================================================================================================
def _library_private_names():
    """Private names viser and plotly define (attributes, methods, module-level names)."""
    import _plotly_utils

    pd = pathlib.Path(plotly.__file__).parent
    files = [*VISER_DIR.rglob("*.py"), pd / "basedatatypes.py", pd / "basewidget.py", pd / "subplots.py",
             *(pd / "io").glob("*.py"), *pathlib.Path(_plotly_utils.__file__).parent.glob("*.py")]
    pat = re.compile(r"\bself\.(_[A-Za-z]\w*)|^[ \t]*(?:async[ \t]+)?def[ \t]+(_[A-Za-z]\w*)"
                     r"|^[ \t]*(_[A-Za-z]\w*)[ \t]*(?::[^=\n]*)?=", re.M)
    out = set()
    for f in files:
        for m in pat.finditer(f.read_text(encoding="utf-8", errors="replace")):
            name = next(g for g in m.groups() if g)
            if not name.startswith("__"):
                out.add(name)
    return out


LIBRARIES = ("viser", "plotly", "_plotly_utils")


def private_uses(source, names):
    """(line, text) of each use in ``source`` of a private viser/plotly name: ``x._name`` (x not
    self/cls), ``getattr(x, "_name")``, an import of a private module or name of viser/plotly."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Attribute) and node.attr in names:
            if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                out.append((node.lineno, ast.unparse(node)))
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and \
                node.func.id in ("getattr", "setattr", "hasattr") and len(node.args) >= 2:
            target, attr = node.args[0], node.args[1]
            if isinstance(attr, ast.Constant) and attr.value in names and \
                    not (isinstance(target, ast.Name) and target.id in ("self", "cls")):
                out.append((node.lineno, ast.unparse(node)))
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            for mod in mods:
                parts = mod.split(".")
                if parts[0] in LIBRARIES and any(p.startswith("_") for p in parts):
                    out.append((node.lineno, ast.unparse(node)))
            if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in LIBRARIES:
                out += [(node.lineno, ast.unparse(node)) for a in node.names if a.name.startswith("_")]
    return out


def test_the_scan_finds_private_uses():
    names = _library_private_names()
    assert {"_websock_connection", "_current_file_upload_states", "_impl", "_props", "_validate"} <= names
    bad = ("conn = client._websock_connection\nu = getattr(getattr(h, '_impl', None), 'uuid', None)\n"
           "from viser import _messages as vm\nimport plotly.io._templates\nk = fig.layout._props\n")
    assert len(private_uses(bad, names)) == 5
    assert private_uses("self._props = 1\nx = ui.actions._status\nimport viser\n", names) == []


def test_no_private_viser_or_plotly_name_outside_viser_compat():
    names = _library_private_names()
    found = []
    for f in sorted([*APP.rglob("*.py"), *(ROOT / "figures").rglob("*.py")]):
        if f.name in ("viser_compat.py", "plotly_compat.py"):
            continue
        found += [f"{f.relative_to(ROOT)}:{line}: {text}" for line, text in private_uses(f.read_text(), names)]
    assert found == []


# ================================================================================================
# events instead of timers
# ================================================================================================
def test_no_timers_in_the_desk_and_the_tool_panels():
    for f in ("desk.py", "panel_base.py", "client.py"):
        src = (APP / f).read_text()
        for word in ("threading.Timer", "time.sleep", "Thread("):
            assert word not in src, f"{word} in app/{f}"
    assert "threading.Timer" not in "".join(f.read_text() for f in APP.rglob("*.py"))


@pytest.fixture
def ui(monkeypatch):
    """A ClientUI on a mock viser client; a timer would fail the test."""
    from unittest.mock import MagicMock

    from boards.session import Session

    from app.client import ClientUI

    def no_timer(*a, **k):
        raise AssertionError("a timer was started")
    monkeypatch.setattr(threading, "Timer", no_timer)
    from tests.test_app import FakeGui

    client = MagicMock(client_id=7)
    client.camera.aspect = 1.6
    client.gui = FakeGui()
    client.gui.add_panel = lambda *a, **k: MagicMock()   # records the panel's set_width calls
    u = ClientUI(client, Session.demo())
    yield u
    u.close()


def test_a_refit_asks_the_browser_once_more_and_an_unchanged_report_asks_nothing(ui, monkeypatch):
    asked = []
    monkeypatch.setattr("app.desk.request_camera_report", lambda cam, fov, nudged: asked.append(nudged))
    desk, cam = ui.desk, ui.client.camera
    ui.desk.probe_canvas()                        # a layout change: one request, now
    assert asked == [True]
    desk._camera_moved(cam)                       # its answer: the same canvas -> the chain ends
    assert asked == [True]
    cam.aspect = 0.9                              # the canvas narrowed: refit, ask once more
    desk._camera_moved(cam)
    assert asked == [True, False] and desk._aspect == 0.9
    cam.aspect = 0.8                              # that answer shows the final size: refit, ask again
    desk._camera_moved(cam)
    desk._camera_moved(cam)                       # confirmed: nothing more
    assert asked == [True, False, True] and desk._aspect == 0.8


def test_a_docked_tool_sends_its_width_again_once_the_browser_has_laid_it_out(ui):
    from app.panel_base import ToolPanel

    p = ui.open_tool("closid")
    assert isinstance(p, ToolPanel)
    widths = p.panel.set_width
    n = widths.call_count
    assert n >= 1
    ui.desk._camera_moved(ui.client.camera)       # a report with the canvas unchanged: not yet
    assert widths.call_count == n
    ui.client.camera.aspect = 1.1                 # the dock region exists: the canvas narrowed
    ui.desk._camera_moved(ui.client.camera)
    assert widths.call_count == n + 1 and widths.call_args.args == (p.width,)
    ui.client.camera.aspect = 1.3                 # later changes (the user's own) are left alone
    ui.desk._camera_moved(ui.client.camera)
    assert widths.call_count == n + 1


def test_a_tool_closed_before_the_browser_laid_it_out_is_not_sized_again(ui):
    p = ui.open_tool("closid")
    panel = p.panel
    n = panel.set_width.call_count
    ui.close_tool("closid")
    ui.client.camera.aspect = 1.1
    ui.desk._camera_moved(ui.client.camera)
    assert panel.set_width.call_count == n


def test_uuid_of_fresh_handles_differ(server):
    a, b = server.gui.add_button("a"), server.gui.add_button("b")
    assert isinstance(vc.handle_uuid(a), str) and vc.handle_uuid(a) != vc.handle_uuid(b)
