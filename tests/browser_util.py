"""Harness for the real-browser tests: an identboard server on a free port in this process, and
Debian's headless Chromium driven by Playwright (never ``playwright install``).

Software WebGL renders at about 1–2 frames/s, so every gesture moves in steps with pauses.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent  # the repository

CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def chromium_path():
    return shutil.which("chromium") or shutil.which("chromium-browser")


def output_dir(name="browser"):
    """Where a browser test module saves its screenshots: ``test-output/<name>`` in the repository;
    with $IDENTBOARD_TEST_OUTPUT set, that directory itself for ``"browser"`` and ``<name>`` under it
    for any other name. Not created here (the ``env`` fixture creates it)."""
    out = os.environ.get("IDENTBOARD_TEST_OUTPUT")
    if out is None:
        return ROOT / "test-output" / name
    return Path(out) if name == "browser" else Path(out) / name


def browser_env(out, viewport=None, desk=False, teardown=None):
    """A module-scoped ``env`` fixture: an identboard server (sessions in a fresh temporary directory)
    and one Chromium profile for the whole module, whose tests run in order and share the dict.

    Parameters
    ----------
    out : Path
        The module's screenshot directory (:func:`output_dir`), created first.
    viewport : (int, int), optional
        The page's size in px (default: the browser's 1600 x 1000).
    desk : bool
        Open the desk in the page and wait for its top-down camera first (adds ``"ui"``).
    teardown : callable, optional
        Called with the dict at the end of the module, before the browser and the server close.

    Returns
    -------
    A pytest fixture yielding ``{"url", "app", "ctx", "page", "sessions", "profile"}`` (and ``"ui"``).
    """
    @pytest.fixture(scope="module")
    def env(tmp_path_factory):
        """The module's server, browser and page (tests/browser_util.py: browser_env)."""
        out.mkdir(parents=True, exist_ok=True)
        sessions = tmp_path_factory.mktemp("sessions")
        profile = str(tmp_path_factory.mktemp("chromium-profile"))
        with identboard_server(sessions) as (url, app), browser(profile) as ctx:
            page = ctx.pages[0] if ctx.pages else ctx.new_page()
            state = {"url": url, "app": app, "ctx": ctx, "page": page, "sessions": sessions, "profile": profile}
            if viewport is not None:
                page.set_viewport_size({"width": viewport[0], "height": viewport[1]})
            if desk:
                page.goto(url)
                state["ui"] = ui_of(app)
                wait_camera(state["ui"])
            try:
                yield state
            finally:
                if teardown is not None:
                    teardown(state)
    return env


def screenshot(page, path, settle=0.8):
    """Save a screenshot of the page to ``path`` (returned), the notifications closed first (the
    "software WebGL" notice covers the data board) and ``settle`` s let pass to draw without them."""
    close_notifications(page)
    time.sleep(settle)
    page.screenshot(path=str(path))
    return path


def close_notifications(page):
    page.evaluate("() => document.querySelectorAll('.mantine-Notification-closeButton').forEach(b => b.click())")


@contextlib.contextmanager
def identboard_server(sessions_dir, session_file=None):
    """Start the app on 127.0.0.1, port 0; yields (url, app)."""
    from app.server import serve

    server, app = serve(host="127.0.0.1", port=0, session_file=session_file, sessions_dir=str(sessions_dir),
                        block=False)
    try:
        yield f"http://127.0.0.1:{server.get_port()}", app
    finally:
        server.stop()


@contextlib.contextmanager
def browser(profile_dir=None):
    """A Playwright Chromium (persistent context in a fresh user-data dir)."""
    from playwright.sync_api import sync_playwright

    own = profile_dir is None
    profile_dir = profile_dir or tempfile.mkdtemp(prefix="identboard-chromium-")
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            profile_dir, executable_path=chromium_path(), headless=True, args=CHROMIUM_ARGS,
            viewport={"width": 1600, "height": 1000}, accept_downloads=True)
        try:
            yield ctx
        finally:
            ctx.close()
            if own:
                shutil.rmtree(profile_dir, ignore_errors=True)


def wait_for(cond, timeout=30.0, step=0.25, what="condition"):
    t0 = time.time()
    while time.time() - t0 < timeout:
        v = cond()
        if v:
            return v
        time.sleep(step)
    raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")


def ui_of(app, before=()):
    """The ClientUI of the newest connected client not in ``before``."""
    def find():
        new = [ui for cid, ui in list(app.clients.items()) if cid not in before]
        return new[-1] if new else None
    return wait_for(find, 60, what="the browser to connect and its session to start")


def canvas_box(page):
    return page.evaluate("""() => {
        let best = null;
        for (const c of document.querySelectorAll('canvas')) {
            const r = c.getBoundingClientRect();
            if (!best || r.width * r.height > best.width * best.height) best = {x: r.x, y: r.y, width: r.width, height: r.height};
        }
        return best;
    }""")


def project(ui, page, xyz):
    """Page pixel of a world point, with the camera the server knows (VISER-NOTES, "Testing")."""
    import viser.transforms as tf

    cam = ui.client.camera
    R = tf.SO3(np.asarray(cam.wxyz)).as_matrix()
    p = R.T @ (np.asarray(xyz, float) - np.asarray(cam.position))
    box = canvas_box(page)
    f = (box["height"] / 2) / np.tan(cam.fov / 2)
    return (box["x"] + box["width"] / 2 + f * p[0] / p[2], box["y"] + box["height"] / 2 + f * p[1] / p[2])


def icon_xy(ui, page, item_id):
    """Page pixel of an item's icon on the desk, once the desk has placed it."""
    x, y = wait_for(lambda: ui.desk.icon_position(item_id), 20, what="the icon on the desk")
    return project(ui, page, (x, y, 0.02))


def pixel(png_path, xy):
    """Mean RGB colour of the 7 x 7 px around page pixel ``xy`` in a screenshot."""
    from PIL import Image

    im = Image.open(png_path).convert("RGB")
    x, y = int(round(xy[0])), int(round(xy[1]))
    return np.array(im.crop((x - 3, y - 3, x + 4, y + 4))).reshape(-1, 3).mean(axis=0)


def drag(page, start, end, steps=14, pause=0.12):
    """Press at ``start``, move to ``end`` in steps with pauses (slow software WebGL), release."""
    page.mouse.move(*start)
    time.sleep(0.4)
    page.mouse.down()
    time.sleep(0.4)
    for k in range(1, steps + 1):
        t = k / steps
        page.mouse.move(start[0] + t * (end[0] - start[0]), start[1] + t * (end[1] - start[1]))
        time.sleep(pause)
    time.sleep(0.8)
    page.mouse.up()


def wait_camera(ui, timeout=30):
    """Wait until the browser reports the top-down camera the server set, fitted to its canvas."""
    from app import layout as L

    look = np.array(L.camera_for()[1])

    def ok():
        try:
            cam = ui.client.camera
            pos, at, aspect = np.asarray(cam.position), np.asarray(cam.look_at), float(cam.aspect)
        except AssertionError:
            return False
        want = np.array(L.camera_for(aspect)[0])
        fitted = ui.desk._aspect is not None and abs(ui.desk._aspect - aspect) / aspect < 0.05
        return fitted and np.allclose(at, look, atol=0.3) and np.allclose(pos, want, atol=0.3)
    time.sleep(0.5)
    return wait_for(ok, timeout, what="the top-down camera")


def desk_fit(ui, page):
    """How the desk sits in the canvas: (all of it inside, fraction of the limiting side it fills)."""
    from app import layout as L

    box = canvas_box(page)
    if not box or box["width"] < 10:
        return False, 0.0
    (x0, y1), (x1, y0) = (project(ui, page, (L.VIEW_X0, L.VIEW_Y0, 0.0)),
                          project(ui, page, (L.VIEW_X1, L.VIEW_Y1, 0.0)))
    inside = (x0 >= box["x"] - 1 and x1 <= box["x"] + box["width"] + 1
              and y0 >= box["y"] - 1 and y1 <= box["y"] + box["height"] + 1)
    fill = max((x1 - x0) / box["width"], (y1 - y0) / box["height"])
    return inside, fill


def wait_desk_fits(ui, page, timeout=30):
    """Wait until the whole desk is in the canvas and fills its limiting side (≥ 95 %)."""
    def ok():
        try:
            inside, fill = desk_fit(ui, page)
        except AssertionError:
            return False
        return inside and fill >= 0.95
    try:
        return wait_for(ok, timeout, what="the desk fitted into the visible canvas")
    except TimeoutError as exc:  # say how it sat, for the log of a failed run
        cam = ui.client.camera
        raise TimeoutError(f"{exc}: fit {desk_fit(ui, page)}, canvas {canvas_box(page)}, browser aspect "
                           f"{cam.aspect:.4f}, desk fitted for {ui.desk._aspect}, camera at "
                           f"{np.round(cam.position, 3).tolist()} fov {cam.fov:.5f}") from None


def side_button(page, name, timeout=30_000):
    """A button of the side panel, unfolded first when it is folded to its rail (a tool panel is open
    in its place): the user's click on the rail ("Expand column"). The side panel also unfolds by
    itself when the last tool closes, so the rail may vanish under the click: retried until the
    button shows (``timeout`` in ms)."""
    btn = page.get_by_role("button", name=name)
    t_end = time.monotonic() + timeout / 1000
    while not btn.first.is_visible():
        if time.monotonic() > t_end:
            btn.first.wait_for(state="visible", timeout=1_000)   # raises, naming the button
        rail = page.get_by_label("Expand column")
        try:
            if rail.count() and rail.first.is_visible():
                rail.first.click(timeout=3_000)
        except Exception:   # the rail went away meanwhile (the panel unfolded by itself)
            pass
        time.sleep(0.5)
    return btn


def click_side(page, name, text=False, timeout=60.0):
    """Click a side-panel button (or, with ``text``, a folder title such as "File"), unfolding the
    side panel from its rail first; retried while the panel re-renders (it unfolds by itself when
    the last tool closes, and a click during that animation lands on a detached element)."""
    t_end = time.monotonic() + timeout
    while True:
        try:
            if text:
                loc = page.get_by_text(name, exact=True)
                if not loc.first.is_visible():
                    rail = page.get_by_label("Expand column")
                    if rail.count():
                        rail.first.click(timeout=5_000)
                loc.first.click(timeout=5_000)
            else:
                side_button(page, name, timeout=5_000).first.click(timeout=5_000)
            return
        except Exception:
            if time.monotonic() > t_end:
                raise
            time.sleep(0.5)

