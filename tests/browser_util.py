"""Harness for the real-browser tests: an identboard server on a free port in this process, and
Debian's headless Chromium driven by Playwright (never ``playwright install``).

The fixtures (registered for every test module by ``tests/conftest.py``):

- ``chromium``: ONE headless Chromium process per test module (so per pytest-xdist worker too),
  launched by :func:`launch_chromium` with :data:`CHROMIUM_ARGS`;
- ``server``: a fresh identboard server for one test (port 0, sessions in the test's tmp_path);
- ``desk``: that server, a fresh browser context (its own cookies and local storage: a first
  visit) with one page on the desk, the client's ``ui`` once its top-down camera is set.

So every test sets up what it needs and shares only the browser process with the others; no test
depends on another's state. Waits are on conditions (:func:`wait_for`, Playwright's auto-waiting,
:func:`frames_drawn` for the slow software-WebGL canvas), not on fixed sleeps.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent  # the repository

#: the flags of shared/DESIGN.md and VISER-NOTES.md (software WebGL with --disable-gpu), and no
#: multisampling of WebGL: software WebGL (SwiftShader) costs ~0.8 CPU-s per frame of the desk at
#: 1226 x 1000 px with viser's 4x MSAA, ~0.5 without it, and an idle desk still draws a frame a
#: second (viser's render heartbeat), so on two cores every open page took most of one core from
#: the other tests. Antialiasing only softens edges; nothing a test checks depends on it.
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--webgl-msaa-sample-count=0"]
#: the default page size (px) of the browser tests: a laptop's window (the layout test measures
#: 1500 x 900 and 1280 x 720 itself). Software WebGL's cost per frame grows with the canvas's pixels.
VIEWPORT = (1280, 800)
#: the pages' device pixel ratio: 0.25 draws the WebGL canvas at a quarter of the resolution (a
#: sixteenth of the pixels). Chromium's GPU process (software WebGL and compositing, SwiftShader)
#: is most of a browser test's CPU, and its cost per frame follows the pixels: per browser test,
#: CPU 34 % lower at 0.25 than at 0.5 (the 17 tests of test_browser.py and test_browser_inputs.py:
#: 496 -> 328 CPU-s; an open tool panel: 0.17 -> 0.04 CPU-s per frame), which also makes
#: Playwright's clicks fast (their "stable" check waits for animation frames). Layout,
#: hit-testing and measures are in CSS pixels and do not change; screenshots are taken at one
#: pixel per CSS pixel (``scale="css"``), so pixel checks read the points they project (the canvas
#: is blurred there: names are not legible in the test's screenshots). IDENTBOARD_TEST_DSF sets
#: another ratio; with IDENTBOARD_UPDATE_DOCS (the docs' screenshots) it is 1.
DEVICE_SCALE = float(os.environ.get("IDENTBOARD_TEST_DSF") or (1.0 if os.environ.get("IDENTBOARD_UPDATE_DOCS") else 0.25))
#: Viser's canvas follows the device pixel ratio only until its first resize: then react-three-fiber
#: clamps its ratio to at least 1 (its default range [1, 2]) and a page at 0.25 draws a canvas with
#: sixteen times the pixels (measured: 711 x 800 instead of 177 x 200 beside the evaluation panel;
#: Chromium's GPU process 2.5 instead of 0.7 CPU-s per 10 s of an idle page with that panel open,
#: 6.1 instead of 2.1 for opening it). Viser's ``?fixedDpr=`` keeps the page's ratio:
#: :func:`goto_desk` opens every test page with it.
FIXED_DPR_PARAM = "fixedDpr"
#: Playwright's default timeout (ms) for every action and wait of a page
PAGE_TIMEOUT_MS = 120_000
#: every limit of :func:`wait_for`, :func:`frames_drawn` and :func:`side_button` is multiplied by
#: this: the limits written in the tests are what an idle machine needs, and a loaded one (issue 30
#: item 10: a second test run, load 13 on 2 cores) is several times slower. The limits are hang
#: guards, not measures: a wait returns as soon as its condition holds, so a larger factor only
#: makes a failing test take longer to fail. $IDENTBOARD_TEST_WAIT_FACTOR sets another factor.
WAIT_FACTOR = float(os.environ.get("IDENTBOARD_TEST_WAIT_FACTOR") or 3.0)


def chromium_path():
    return shutil.which("chromium") or shutil.which("chromium-browser")


def output_dir(name="browser"):
    """Where a browser test module saves its screenshots: ``test-output/<name>`` in the repository;
    with $IDENTBOARD_TEST_OUTPUT set, that directory itself for ``"browser"`` and ``<name>`` under it
    for any other name. Created here. Every test writes files of its own names only (a test that
    reads a screenshot back takes it in its tmp_path), so pytest-xdist workers never share a file."""
    out = os.environ.get("IDENTBOARD_TEST_OUTPUT")
    path = ROOT / "test-output" / name if out is None else (Path(out) if name == "browser" else Path(out) / name)
    path.mkdir(parents=True, exist_ok=True)
    return path


# --------------------------------------------------------------------------------------------
# the browser fixture factory
# --------------------------------------------------------------------------------------------
@contextlib.contextmanager
def launch_chromium():
    """One headless Debian Chromium (Playwright ``Browser``) to open contexts in."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=shutil.which("chromium") or chromium_path(), headless=True,
                              args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@contextlib.contextmanager
def new_context(chromium, viewport=None, scale=None):
    """A fresh browser context (own cookies and local storage, as a new browser profile), closed after."""
    w, h = viewport or VIEWPORT
    ctx = chromium.new_context(viewport={"width": w, "height": h}, accept_downloads=True,
                               device_scale_factor=DEVICE_SCALE if scale is None else scale)
    # Playwright's waits (click, wait_for, expect_download) are hang guards: generous, because a
    # page on a loaded 2-core machine (two test runs, software WebGL) can take many seconds per frame
    ctx.set_default_timeout(PAGE_TIMEOUT_MS)
    try:
        yield ctx
    finally:
        ctx.close()


@pytest.fixture(scope="module")
def chromium():
    """The module's Chromium process (shared by its tests; each opens its own context)."""
    pytest.importorskip("playwright.sync_api")
    if chromium_path() is None:
        pytest.skip("Debian's chromium is not installed")
    with launch_chromium() as b:
        yield b


@pytest.fixture
def server(tmp_path):
    """A fresh identboard server for one test: ``.url``, ``.app``, ``.sessions`` (its directory)."""
    sessions = tmp_path / "sessions"
    with identboard_server(sessions) as (url, app):
        yield SimpleNamespace(url=url, app=app, sessions=sessions)


def desk_url(url, dpr):
    """``url`` with viser's ``fixedDpr`` query parameter set to ``dpr`` (see :data:`FIXED_DPR_PARAM`)."""
    from urllib.parse import parse_qsl, urlencode, urlsplit, urlunsplit

    parts = urlsplit(url)
    query = [(k, v) for k, v in parse_qsl(parts.query) if k != FIXED_DPR_PARAM] + [(FIXED_DPR_PARAM, f"{dpr:g}")]
    return urlunsplit(parts._replace(path=parts.path or "/", query=urlencode(query)))


def goto_desk(page, url, **kwargs):
    """``page.goto(url)`` with the canvas held at the page's device pixel ratio (:func:`desk_url`)."""
    return page.goto(desk_url(url, float(page.evaluate("devicePixelRatio"))), **kwargs)


def open_desk(chromium_or_ctx, server, viewport=None, scale=None):
    """Context manager: a page on ``server``'s desk, its ``ui`` once the top-down camera is set.
    Yields a namespace ``url, app, sessions, ctx, page, ui``."""
    @contextlib.contextmanager
    def cm():
        with new_context(chromium_or_ctx, viewport, scale) as ctx:
            page = ctx.new_page()
            goto_desk(page, server.url)
            ui = ui_of(server.app)
            wait_camera(ui)
            desk_drawn(ui, page)
            yield SimpleNamespace(url=server.url, app=server.app, sessions=server.sessions, ctx=ctx, page=page,
                                  ui=ui)
    return cm()


@pytest.fixture
def desk(chromium, server):
    """A fresh server and a fresh browser context with one page on the desk (``url, app, sessions,
    ctx, page, ui``)."""
    with open_desk(chromium, server) as d:
        yield d


def desk_drawn(ui, page, timeout=60):
    """Wait until the desk fills the canvas (the camera fitted to the canvas's final size), every
    item the desk shows (:func:`shown_ids`) has its icon node in the client's scene and the page
    has drawn frames since (so a gesture finds the icons where the camera shows them)."""
    wait_desk_fits(ui, page, timeout)
    wait_for(lambda: set(ui.desk._nodes) >= shown_ids(ui), timeout, what="all icons on the desk")
    frames_drawn(page, 3, timeout)


def shown_ids(ui):
    """Ids of the items whose icons the desk shows: every item, but of a board with pages
    (layout.board_grid) only the items of the page it shows."""
    from app import layout as L

    out = set()
    for kind in L.BOARD_KINDS:
        items = ui.session.boards[kind].items
        per = L.board_grid(kind, len(items)).per_page
        page = ui.desk.pages.get(kind, 0)
        out |= {it.id for it in items[page * per:(page + 1) * per]}
    return out


def browser_env(out, viewport=None, desk=False, teardown=None):
    """A module-scoped ``env`` fixture for a module whose test walks through one long scenario
    (tests/test_browser_experiment.py): an identboard server (sessions in a fresh temporary
    directory) and one browser context of the module's ``chromium``. Tests that need their own
    state take the ``server``/``desk`` fixtures instead.

    Parameters
    ----------
    out : Path
        The module's screenshot directory (:func:`output_dir`).
    viewport : (int, int), optional
        The page's size in px (default :data:`VIEWPORT`).
    desk : bool
        Open the desk in the page and wait for its top-down camera first (adds ``"ui"``).
    teardown : callable, optional
        Called with the dict at the end of the module, before the browser and the server close.

    Returns
    -------
    A pytest fixture yielding ``{"url", "app", "ctx", "page", "sessions"}`` (and ``"ui"``).
    """
    @pytest.fixture(scope="module")
    def env(chromium, tmp_path_factory):
        """The module's server, browser context and page (tests/browser_util.py: browser_env)."""
        out.mkdir(parents=True, exist_ok=True)
        sessions = tmp_path_factory.mktemp("sessions")
        with identboard_server(sessions) as (url, app), new_context(chromium, viewport) as ctx:
            page = ctx.new_page()
            state = {"url": url, "app": app, "ctx": ctx, "page": page, "sessions": sessions}
            if desk:
                goto_desk(page, url)
                state["ui"] = ui_of(app)
                wait_camera(state["ui"])
            try:
                yield state
            finally:
                if teardown is not None:
                    teardown(state)
    return env


# --------------------------------------------------------------------------------------------
# waits and screenshots
# --------------------------------------------------------------------------------------------
def frames_drawn(page, n=3, timeout=20.0):
    """Wait until the page has drawn ``n`` more animation frames (software WebGL draws 1-2 frames/s:
    after this the canvas shows the scene as the server last set it). A condition, not a sleep:
    it returns as soon as the frames are drawn, and raises if they are not within ``timeout`` s."""
    timeout *= WAIT_FACTOR
    done = page.evaluate("""([n, ms]) => new Promise(resolve => {
        const timer = setTimeout(() => resolve(false), ms);
        let left = n;
        const tick = () => { if (--left <= 0) { clearTimeout(timer); resolve(true); } else requestAnimationFrame(tick); };
        requestAnimationFrame(tick);
    })""", [int(n), int(timeout * 1000)])
    if not done:
        raise TimeoutError(f"the page drew fewer than {n} frames in {timeout:.0f} s (a tab in the background?)")


def screenshot(page, path, frames=3):
    """Save a screenshot of the page to ``path`` (returned), the notifications closed first (the
    "software WebGL" notice covers the data board) and ``frames`` frames drawn without them."""
    close_notifications(page)
    frames_drawn(page, frames)
    page.screenshot(path=str(path), scale="css")
    return path


def wait_drawn(page, path, check, timeout=60.0, what="the expected drawing"):
    """Take screenshots to ``path`` until ``check(path)`` is true (the canvas has drawn what the
    test expects); returns the last ``check`` value. For pixel checks on the slow WebGL canvas."""
    last = []

    def ok():
        screenshot(page, path, frames=1)
        last[:] = [check(path)]
        return last[0]
    try:
        return wait_for(ok, timeout, step=0.0, what=what)
    except TimeoutError as exc:
        raise AssertionError(f"{exc}; last check: {last}") from None


def close_notifications(page):
    page.evaluate("() => document.querySelectorAll('.mantine-Notification-closeButton').forEach(b => b.click())")


def clear_notifications(page, timeout=20.0):
    """Close the notifications and wait until none is left in the page (the "software WebGL" notice
    lies over the data board: a press on an icon under it would hit the notice)."""
    def gone():
        close_notifications(page)
        return page.locator(".mantine-Notification-closeButton").count() == 0
    wait_for(gone, timeout, step=0.2, what="the notifications to close")


def click_at(page, xy):
    """Click a point of the canvas (an icon), the notifications cleared and a frame drawn first."""
    clear_notifications(page)
    frames_drawn(page, 2)
    page.mouse.click(*xy)


@contextlib.contextmanager
def identboard_server(sessions_dir, session_file=None, port=0):
    """Start the app on 127.0.0.1, ``port`` (0: a free one); yields (url, app)."""
    from app.server import serve

    server, app = serve(host="127.0.0.1", port=port, session_file=session_file, sessions_dir=str(sessions_dir),
                        block=False)
    try:
        yield f"http://127.0.0.1:{server.get_port()}", app
    finally:
        server.stop()


def log_slow(seconds, what, least=5.0):
    """With $IDENTBOARD_TEST_WAITS set to a file: append "seconds what test" for a wait of at least
    ``least`` s (a click retried after its time-out, a condition slow to hold), so that a run's
    lost minutes can be found by name."""
    path = os.environ.get("IDENTBOARD_TEST_WAITS")
    if path and seconds >= least:
        with open(path, "a") as fh:
            fh.write(f"{seconds:7.1f} {what} | {os.environ.get('PYTEST_CURRENT_TEST', '?')}\n")


def wait_for(cond, timeout=30.0, step=0.25, what="condition"):
    """Poll ``cond()`` every ``step`` s until it is true (returned); TimeoutError after ``timeout``
    s times :data:`WAIT_FACTOR`."""
    timeout *= WAIT_FACTOR
    t0 = time.monotonic()
    t_end = t0 + timeout
    while True:
        v = cond()
        if v:
            log_slow(time.monotonic() - t0, what)
            return v
        if time.monotonic() > t_end:
            raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(step)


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
    """Page pixel of an item's icon on the desk, once the desk has placed it (its board turned to
    the item's page first: a full board has pages). A generous limit: a loaded machine is slow."""
    if ui.desk.icon_position(item_id) is None:
        ui.desk.show_item(item_id)
    x, y = wait_for(lambda: ui.desk.icon_position(item_id), 60, what="the icon on the desk")
    return project(ui, page, (x, y, 0.02))


def pixel(png_path, xy):
    """Mean RGB colour of the 7 x 7 px around page pixel ``xy`` in a screenshot."""
    from PIL import Image

    im = Image.open(png_path).convert("RGB")
    x, y = int(round(xy[0])), int(round(xy[1]))
    return np.array(im.crop((x - 3, y - 3, x + 4, y + 4))).reshape(-1, 3).mean(axis=0)


def drag(page, start, end, steps=14, pause=0.12):
    """Press at ``start``, move to ``end`` in steps, release. The page draws a frame between the
    phases (software WebGL at 1-2 frames/s, slower on a loaded machine: the press must reach the
    icon's node, the last move the drop zone); ``pause`` paces the moves above viser's 20 Hz
    drag-event throttle."""
    clear_notifications(page)
    page.mouse.move(*start)
    frames_drawn(page, 2)
    page.mouse.down()
    frames_drawn(page, 2)
    for k in range(1, steps + 1):
        t = k / steps
        page.mouse.move(start[0] + t * (end[0] - start[0]), start[1] + t * (end[1] - start[1]))
        time.sleep(pause)
    frames_drawn(page, 3)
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


def _desk_view(ui, page):
    """The canvas box and the camera as the server knows them: equal twice, the layout has settled."""
    cam = ui.client.camera
    box = canvas_box(page) or {}
    return (tuple(round(box.get(k, 0.0), 1) for k in ("x", "y", "width", "height")),
            tuple(np.round(cam.position, 4)), round(float(cam.fov), 5))


def wait_desk_fits(ui, page, timeout=30):
    """Wait until the whole desk is in the canvas, fills its limiting side (≥ 95 %), and the canvas
    and camera stay as they are across two drawn frames: a tool panel that just closed unfolds the
    side panel a moment later, and a click placed before the refit misses its icon."""
    def fits():
        try:
            inside, fill = desk_fit(ui, page)
        except AssertionError:
            return False
        return inside and fill >= 0.95

    def ok():
        if not fits():
            return False
        before = _desk_view(ui, page)
        frames_drawn(page, 2)
        return fits() and _desk_view(ui, page) == before
    try:
        return wait_for(ok, timeout, what="the desk fitted into the visible canvas")
    except TimeoutError as exc:  # say how it sat, for the log of a failed run
        cam = ui.client.camera
        raise TimeoutError(f"{exc}: fit {desk_fit(ui, page)}, canvas {canvas_box(page)}, browser aspect "
                           f"{cam.aspect:.4f}, desk fitted for {ui.desk._aspect}, camera at "
                           f"{np.round(cam.position, 3).tolist()} fov {cam.fov:.5f}") from None


def close_tool(ui, page, name, timeout=60):
    """Close the tool panel ``name`` (``ui.close_tool``), docked beside a narrowed canvas, and wait
    until the canvas has widened: the side panel unfolds a moment after the close, and the desk fits
    the narrow canvas too, so a click or a pixel read placed before then lands where an icon was."""
    wait_for(lambda: name in ui.panels, 30, what=f"the {name} panel")
    narrow = canvas_box(page)["width"]
    ui.close_tool(name)
    wait_for(lambda: canvas_box(page)["width"] > narrow + 100, timeout, what="the canvas to widen")


def side_button(page, name, timeout=30_000):
    """A button of the side panel, unfolded first when it is folded to its rail (a tool panel is open
    in its place): the user's click on the rail ("Expand column"). The side panel also unfolds by
    itself when the last tool closes, so the rail may vanish under the click: retried until the
    button shows (``timeout`` in ms)."""
    btn = page.get_by_role("button", name=name)
    t_end = time.monotonic() + WAIT_FACTOR * timeout / 1000
    while not btn.first.is_visible():
        if time.monotonic() > t_end:
            btn.first.wait_for(state="visible", timeout=10_000)   # raises, naming the button
        rail = page.get_by_label("Expand column")
        try:
            if rail.count() and rail.first.is_visible():
                rail.first.click(timeout=3_000)
        except Exception:   # the rail went away meanwhile (the panel unfolded by itself)
            pass
        time.sleep(0.5)
    return btn


def click_side(page, name, text=False, timeout=120.0):
    """Click a side-panel button (or, with ``text``, a folder title such as "File"), unfolding the
    side panel from its rail first; retried while the panel re-renders (it unfolds by itself when
    the last tool closes, and a click during that animation lands on a detached element)."""
    t0 = time.monotonic()
    t_end = t0 + WAIT_FACTOR * timeout
    while True:
        try:
            if text:
                loc = page.get_by_text(name, exact=True)
                if not loc.first.is_visible():
                    rail = page.get_by_label("Expand column")
                    if rail.count():
                        rail.first.click(timeout=30_000)
                loc.first.click(timeout=30_000)
            else:
                side_button(page, name, timeout=30_000).first.click(timeout=30_000)
            log_slow(time.monotonic() - t0, f"click {name!r}")
            return
        except Exception:
            log_slow(time.monotonic() - t0, f"click {name!r} failed, retried", least=0.0)
            if time.monotonic() > t_end:
                raise
            time.sleep(0.5)

