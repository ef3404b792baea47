"""identboard behind jupyter-server-proxy (issue 25, "Past one machine: JupyterHub").

The real path: a Jupyter server (token auth, loopback, a free port) in a subprocess, with the
identboard server process registered from :func:`app.jupyter.setup_identboard`, the function
pyproject.toml's ``jupyter_serverproxy_servers`` entry point names (the entry point itself is
only visible once the package metadata is installed, so the generated config registers the same
function through ``c.ServerProxy.servers``). Headless Chromium opens ``/identboard/``: the proxy
starts identboard, the page comes through the prefix, viser's websocket connects through it,
a file is uploaded, an icon is dragged onto the CLOSID zone, the identification runs, the session
script is downloaded, and a reload brings the tab's session back.
"""
from __future__ import annotations

import contextlib
import glob
import json
import os
import re
import subprocess
import sys
import time
import tomllib
import urllib.request
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tests.browser_util import (DEVICE_SCALE, ROOT, canvas_box, chromium_path, desk_url, drag, goto_desk, new_context, pixel,
                                wait_drawn, wait_for)

pytestmark = pytest.mark.app
TOKEN = "identboard-test-token"
#: page size (px): smaller than the other browser tests' (software WebGL draws it faster)
VIEWPORT = (1120, 720)


# -- the entry point ------------------------------------------------------------------------------
def test_pyproject_entry_point_names_setup_identboard():
    """The entry point jupyter-server-proxy reads names the function the live test registers."""
    import importlib

    from app import jupyter

    with open(ROOT / "pyproject.toml", "rb") as f:
        doc = tomllib.load(f)
    eps = doc["project"]["entry-points"]["jupyter_serverproxy_servers"]
    assert eps == {"identboard": "app.jupyter:setup_identboard"}
    module, _, attr = eps["identboard"].partition(":")
    assert getattr(importlib.import_module(module), attr) is jupyter.setup_identboard
    # the icon ships with the package (setuptools package-data of assets/)
    assert "*.svg" in doc["tool"]["setuptools"]["package-data"]["assets"]


def test_setup_identboard_is_a_valid_server_process():
    """jupyter-server-proxy accepts the dict (its own ServerProcess validation) as the launcher tile."""
    from jupyter_server_proxy.config import ServerProcess

    from app import jupyter

    d = jupyter.setup_identboard()
    assert "{port}" in d["command"] and d["command"][:4] == [sys.executable, "-P", "-m", "app"]
    assert d["absolute_url"] is False      # identboard serves its page at / : the prefix is stripped
    sp = ServerProcess(name=jupyter.NAME, **d)
    assert sp.launcher_entry.title == "identboard"
    assert sp.launcher_entry.path_info == "identboard/index.html"
    assert Path(sp.launcher_entry.icon_path).is_file() and sp.launcher_entry.icon_path.endswith(".svg")
    assert sp.timeout >= 60


def test_redirect_root_sends_the_prefix_to_the_page():
    """``…/identboard/`` → ``index.html`` (relative, the query kept); any other path untouched."""
    from app.jupyter import redirect_root

    def response(code=200):
        return SimpleNamespace(code=code, reason="OK", body=b"<html>",
                               headers={"Content-Type": "text/html", "Content-Encoding": "gzip"})
    r = response()
    redirect_root(r, "/", SimpleNamespace(query="token=abc"))
    assert (r.code, r.headers, r.body) == (302, {"Location": "index.html?token=abc"}, b"")
    r = response()
    redirect_root(r, "", SimpleNamespace(query=""))
    assert r.headers == {"Location": "index.html"}
    for path, code in (("/index.html", 200), ("/x.js", 200), ("/", 404)):
        r = response(code)
        redirect_root(r, path, SimpleNamespace(query=""))
        assert r.code == code and r.body == b"<html>", path


# -- what viser does under a prefix (app.viser_compat.client_websocket_url) ----------------------
VISER_DIR = Path(__import__("viser").__file__).parent


def test_viser_client_takes_its_websocket_url_from_the_page_url():
    """Pins the client code :func:`app.viser_compat.client_websocket_url` mirrors (viser 1.1.1)."""
    from app.viser_compat import client_websocket_url

    src = (VISER_DIR / "client" / "src" / "App.tsx").read_text()
    body = src[src.index("const getDefaultServerFromUrl"):]
    body = body[:body.index("};")]
    assert [ln.strip() for ln in body.splitlines()[1:]] == [
        "let server = window.location.href;",
        'server = server.replace("http://", "ws://");',
        'server = server.replace("https://", "wss://");',
        'server = server.split("?")[0];',
        'if (server.endsWith("/")) server = server.slice(0, -1);',
        "return server;"]
    # the launcher's page keeps the websocket under the prefix; the bare prefix would leave it
    assert client_websocket_url("https://hub.example/user/ann/identboard/index.html?token=x") == \
        "wss://hub.example/user/ann/identboard/index.html"
    assert client_websocket_url("http://127.0.0.1:8888/identboard/") == "ws://127.0.0.1:8888/identboard"
    # the client is one self-contained page: no asset URL (absolute or relative) to break under a prefix
    page = (VISER_DIR / "client" / "build" / "index.html").read_text()
    assert re.findall(r"""\b(?:src|href)\s*=\s*["'](?!data:)""", page) == []


def test_viser_serves_its_page_at_index_html_and_a_websocket_on_that_path():
    """Pins the server side of :func:`app.viser_compat.client_websocket_url`: ``/index.html`` is
    the client page, and a websocket on ``/index.html`` is a viser client."""
    import viser
    from websockets.sync.client import connect

    from app.viser_compat import CLIENT_PAGE

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        base = f"127.0.0.1:{server.get_port()}"
        pages = [urllib.request.urlopen(f"http://{base}/{p}", timeout=10).read() for p in ("", CLIENT_PAGE)]
        assert pages[0] == pages[1] and b'<div id="root">' in pages[0]
        with connect(f"ws://{base}/{CLIENT_PAGE}", subprotocols=[f"viser-v{viser.__version__}"],
                     open_timeout=10) as ws:
            assert ws.recv(timeout=10)       # the server's first messages to a new client
    finally:
        server.stop()


# -- the live path --------------------------------------------------------------------------------
@contextlib.contextmanager
def jupyter_server(tmp):
    """A Jupyter server with jupyter-server-proxy on 127.0.0.1 (a free port, token auth) whose
    ``identboard`` process comes from :func:`app.jupyter.setup_identboard`; yields its base URL.
    Its home (identboard's sessions directory) and Jupyter's own directories are in ``tmp``."""
    cfg = tmp / "jupyter_server_config.py"
    cfg.write_text(
        "import sys\n"
        f"sys.path.insert(0, {str(ROOT)!r})\n"
        "from app.jupyter import setup_identboard\n"
        "c.ServerProxy.servers = {'identboard': setup_identboard()}\n")
    runtime = tmp / "runtime"
    env = dict(os.environ, HOME=str(tmp), JUPYTER_CONFIG_DIR=str(tmp / "config"), JUPYTER_DATA_DIR=str(tmp / "data"),
               JUPYTER_RUNTIME_DIR=str(runtime), JUPYTER_PLATFORM_DIRS="1",
               # identboard (started by the proxy with the server's environment) imports this tree's app/
               PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    log = open(tmp / "jupyter.log", "w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "jupyter_server", "--no-browser", "--allow-root", "--ServerApp.ip=127.0.0.1",
         "--ServerApp.port=0", f"--IdentityProvider.token={TOKEN}", f"--config={cfg}", f"--ServerApp.root_dir={tmp}"],
        env=env, cwd=str(tmp), stdout=log, stderr=subprocess.STDOUT)

    def started():
        assert proc.poll() is None, (tmp / "jupyter.log").read_text()[-3000:]
        files = glob.glob(str(runtime / "jpserver-*.json"))
        if not files:
            return None
        try:
            port = json.loads(Path(files[0]).read_text())["port"]
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/status?token={TOKEN}", timeout=5) as r:
                return port if r.status == 200 else None
        except (OSError, ValueError, KeyError):
            return None
    try:
        port = wait_for(started, 60, step=0.1, what="the Jupyter server")
        yield f"http://127.0.0.1:{port}"
    finally:
        proc.terminate()   # jupyter-server-proxy stops identboard with it
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
        log.close()


def desk_pixel(page, xy):
    """Page pixel of a desk point (x, y) under the top-down camera the server fits to this canvas
    (:func:`app.layout.camera_for`): the test has no handle on the server, which runs behind the proxy."""
    from app import layout as L

    box = canvas_box(page)
    (cx, cy, d), _look, fov = L.camera_for(box["width"] / box["height"])
    f = (box["height"] / 2) / np.tan(np.radians(fov) / 2)
    return (box["x"] + box["width"] / 2 + f * (xy[0] - cx) / d, box["y"] + box["height"] / 2 - f * (xy[1] - cy) / d)


def page_text(page):
    return page.evaluate("() => document.body.innerText")


def file_button(page, name, timeout=60.0):
    """A button of the side panel's File folder, made visible as a user would: the side panel
    unfolded from its rail (a tool panel is open in its place), then the folder opened."""
    btn = page.get_by_role("button", name=name).first

    def shown():
        if btn.is_visible():
            return True
        rail = page.get_by_label("Expand column")
        folder = page.get_by_text("File", exact=True)
        try:
            if rail.count() and rail.first.is_visible():
                rail.first.click(timeout=3_000)
            elif folder.count() and folder.first.is_visible():
                folder.first.click(timeout=3_000)
        except Exception:   # the panel re-rendered under the click: look again
            pass
        return False
    wait_for(shown, timeout, step=0.5, what=f"the side panel's {name!r} button")
    return btn


class Steps:
    """Seconds each step of the live test took (printed with a failure: which step was slow)."""

    def __init__(self):
        self.t0 = self.last = time.monotonic()
        self.done = []

    def __call__(self, name):
        now = time.monotonic()
        self.done.append(f"{name} {now - self.last:.1f} s")
        self.last = now

    def __str__(self):
        return ", ".join(self.done) + f" (total {time.monotonic() - self.t0:.1f} s)"


@pytest.mark.browser
@pytest.mark.skipif(chromium_path() is None, reason="Debian's chromium is not installed")
def test_identboard_under_the_jupyter_prefix(chromium, tmp_path):
    from app import layout as L
    from boards.session import Session

    demo = Session.demo()       # what a new tab gets: the demo session, its icons where the layout puts them
    data = demo.boards["data"]
    maglev = next(i for i, it in enumerate(data.items) if it.name == "maglev experiment")
    upload = tmp_path / "step test.csv"
    t = np.arange(200)
    u = np.sign(np.sin(2 * np.pi * t / 40))
    y = np.convolve(u, 0.3 * 0.7 ** np.arange(20))[:200]
    upload.write_text("t,u,y\n" + "\n".join(f"{0.01 * k:.2f},{a:.6g},{b:.6g}" for k, a, b in zip(t, u, y)) + "\n")

    step = Steps()
    try:
        with jupyter_server(tmp_path) as base, new_context(chromium, VIEWPORT) as ctx:
            step("Jupyter server up")
            page = ctx.new_page()
            goto_desk(page, f"{base}/identboard/?token={TOKEN}")   # the proxy starts identboard on this first request
            assert page.url == desk_url(f"{base}/identboard/index.html?token={TOKEN}", DEVICE_SCALE)   # redirect_root
            step("page through the proxy")
            wait_for(lambda: "new session (demo)" in page_text(page), 90, what="the tab's session")
            step("websocket and the tab's session")

            # upload: the file travels over the proxied websocket
            page.get_by_text("File", exact=True).click()
            page.locator("input[type=file]").first.set_input_files(str(upload))
            wait_for(lambda: "imported step test.csv" in page_text(page), 60, what="the upload's status line")
            step("upload")

            # the desk as the layout draws it for this canvas (the camera fitted): the maglev icon is
            # lighter than the empty corner of its board
            pos, _scale = L.grid_positions("data", len(data.items) + 1)
            icon = desk_pixel(page, pos[maglev])
            a = L.AREA["data"]
            corner = desk_pixel(page, (a.x1 - 0.4, a.y0 + 0.4))
            wait_drawn(page, tmp_path / "desk.png", lambda p: pixel(p, icon).mean() > pixel(p, corner).mean() + 15,
                       90, what="the maglev icon where the layout puts it")
            step("desk drawn")

            # drop it onto the CLOSID zone: the panel opens; identify
            drag(page, icon, desk_pixel(page, L.AREA["closid"].center), steps=6)
            wait_for(lambda: "dropped: maglev experiment" in page_text(page), 60, what="the CLOSID panel after the drop")
            step("drop onto CLOSID")
            run = page.get_by_role("button", name="calculate and copy plant model")
            run.click()
            wait_for(lambda: "is on the model board" in page_text(page), 120, what="the CLOSID model")
            step("identification")

            # the download (viser sends the file over the websocket; the page saves it from a blob
            # URL): the session script replays the upload and the identification
            btn = file_button(page, "session as Python script")
            with page.expect_download() as dl:
                btn.click()
            script = tmp_path / dl.value.suggested_filename
            dl.value.save_as(script)
            step("download")
            text = script.read_text()
            assert script.suffix == ".py"
            assert "s.import_file(" in text and "filename='step test.csv'" in text, text[-1500:]
            assert "s.identify_closid('indirect', data_id=" in text, text[-1500:]

            # the tab's session (its token in the browser's storage of the Jupyter origin) comes back
            # after a reload
            page.reload()
            wait_for(lambda: "session restored" in page_text(page), 90, what="the restored session")
            step("reload")
    finally:
        print("steps:", step)
