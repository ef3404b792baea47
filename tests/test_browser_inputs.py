"""Real browser (issue 13): the first-run guide on the desk, and re-importing a file after an error.

Each test has its own server and browser context (the ``desk`` fixture: a fresh profile, so a
first visit). Screenshots go to ``test-output/browser`` (or $IDENTBOARD_TEST_OUTPUT).
"""
import numpy as np
import pytest

from tests.browser_util import (DEVICE_SCALE, chromium_path, click_side, close_tool, drag, icon_xy as _icon_xy, open_desk, output_dir,
                                pixel as _pixel, project, screenshot, ui_of, wait_camera, wait_drawn, wait_for)

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(chromium_path() is None, reason="Debian's chromium is not installed")]
pytest.importorskip("playwright.sync_api")

OUT = output_dir()


def _shot(page, name):
    return screenshot(page, OUT / f"{name}.png")


_RECTS = {}  # zone -> the guide panel's rectangle where it was last drawn (kept across reloads)


def _guide_on_screen(ui, page, zone, name, expected=True, timeout=60):
    """Whether the guide's panel is drawn over the zone: a point near the bottom of the panel's
    rectangle (below its text and below the zone's own hint) against the zone's corner (outside the
    panel), in a screenshot. Screenshots are taken until that is ``expected`` (software WebGL draws
    1-2 frames/s) or ``timeout`` s pass; returns (drawn as expected, the two colours)."""
    from app import layout as L

    a = L.AREA[zone]
    _RECTS.update(ui.desk.guide.rects)
    x0, y0, x1, _y1 = _RECTS[zone]
    seen = []

    def as_expected(path):
        centre = _pixel(path, project(ui, page, ((x0 + x1) / 2, y0 + 0.06, 0.2)))
        corner = _pixel(path, project(ui, page, (a.x0 + 0.05, a.y0 + 0.05, 0.0)))
        seen[:] = [centre, corner]
        return (float(np.abs(centre - corner).max()) > 25) == expected
    try:
        wait_drawn(page, OUT / f"{name}.png", as_expected, timeout, what=f"the guide {'on' if expected else 'off'}")
    except AssertionError:
        return not expected, tuple(seen)
    return expected, tuple(seen)


@pytest.fixture
def sharp_desk(chromium, server):
    """The desk at a device pixel ratio of at least 0.5: the guide's pixel check compares a point
    0.05 desk units inside its zone's corner, which a quarter-resolution canvas blends with the
    zone's border (a failed run at 0.25: 29 grey levels apart with the guide hidden)."""
    with open_desk(chromium, server, scale=max(DEVICE_SCALE, 0.5)) as d:
        yield d


def test_first_run_guide_shows_advances_and_stays_dismissed(sharp_desk):
    desk = sharp_desk
    from app import layout as L

    page, app, ui = desk.page, desk.app, desk.ui
    g = ui.desk.guide
    wait_for(lambda: g.visible and g.step == 0, 60, what="the guide at step 1 (the local storage is empty)")
    on, px = _guide_on_screen(ui, page, "closid", "guide-step1")
    assert on, px
    # step 1: drag maglev experiment onto CLOSID
    s = ui.session
    maglev = next(it for it in s.data.items if it.name == "maglev experiment")
    drag(page, _icon_xy(ui, page, maglev.id), project(ui, page, (*L.AREA["closid"].center, 0.0)))
    wait_for(lambda: g.step == 1, 30, what="the guide at step 2")
    wait_for(lambda: "closid" in ui.panels, 30, what="the CLOSID panel")
    # step 2: run indirect
    n = len(s.models.items)
    page.get_by_role("button", name="calculate and copy plant model").click()
    wait_for(lambda: len(s.models.items) == n + 1, 60, what="the model")
    wait_for(lambda: g.step == 2, 30, what="the guide at step 3")
    model = s.models.items[-1]
    assert model.name == "indirect ARX(3,3,1) on maglev experiment"
    close_tool(ui, page, "closid")
    wait_camera(ui)
    on, px = _guide_on_screen(ui, page, "evaluate", "guide-step3")
    assert on, px
    # step 3: the model onto the evaluation views
    drag(page, _icon_xy(ui, page, model.id), project(ui, page, (*L.AREA["evaluate"].center, 0.0)))
    wait_for(lambda: g.step == 3, 30, what="the guide done")
    # the drop opens the panel after the guide's step: a close before it is registered closes
    # nothing, and the panel then folds the side panel to its rail (a 30 s click time-out). Not
    # close_tool: the panel may not have docked yet, so the canvas need not widen after the close
    wait_for(lambda: "evaluate" in ui.panels, 30, what="the evaluation panel")
    ui.close_tool("evaluate")
    # dismissed with the side panel's button
    click_side(page, "hide first-run guide")
    wait_for(lambda: not g.visible, 60, what="the guide hidden")
    wait_camera(ui)
    on, px = _guide_on_screen(ui, page, "evaluate", "guide-dismissed", expected=False)
    assert not on, px
    # a reload keeps it hidden (remembered in the browser), the button brings it back
    before = set(app.clients)
    page.reload()
    ui2 = ui_of(app, before - {ui.client.client_id})
    wait_for(lambda: ui2.client.client_id != ui.client.client_id, 60, what="a new client")
    wait_camera(ui2)
    wait_for(lambda: not ui2.desk.guide.visible, 60, what="the guide to stay hidden after the reload")
    on, px = _guide_on_screen(ui2, page, "closid", "guide-after-reload", expected=False)
    assert not on, px
    click_side(page, "show first-run guide")
    wait_for(lambda: ui2.desk.guide.visible, 60, what="the guide back")


def test_the_same_file_again_after_an_error_is_imported(desk, tmp_path):
    page, ui = desk.page, desk.ui
    f = tmp_path / "steps.csv"
    f.write_text("u,y\n" + "\n".join(f"{i % 3},{i % 5}" for i in range(50)) + "\n")
    n = len(ui.session.data.items)
    click_side(page, "File", text=True)
    page.locator("input[type=file]").first.set_input_files(str(f))
    wait_for(lambda: page.get_by_text("set the sampling time Ts of the imported data").count() > 0, 30,
             what="the error in the user's words")
    assert len(ui.session.data.items) == n
    ui.sidebar.import_ts.value = 0.01   # the user sets Ts (the upload handler reads it on the server) ...
    page.locator("input[type=file]").first.set_input_files(str(f))   # ... and chooses the same file again
    wait_for(lambda: len(ui.session.data.items) == n + 1, 30, what="the file imported")
    item = ui.session.data.items[-1]
    assert item.data.Ts == 0.01 and item.data.N == 50
    wait_for(lambda: ui.sidebar.import_ts.value == 0.0, 10, what="Ts back to 0 (next import only)")
    _shot(page, "reimport")



def test_upload_notifications_finish_and_the_error_closes(desk, tmp_path):
    """Issue 30 items 1 and 8: viser's "Uploading X" notification finishes for every upload (the
    import button is made anew after each upload, so its own finish never reached the page), the
    bad file's error notification can be closed, and "Ts of imported data" (for the next time-data
    file) is left as typed by a frequency import and used by the next time-data import."""
    from app.viser_compat import handle_uuid

    page, ui = desk.page, desk.ui
    good, bad, frf = tmp_path / "good.csv", tmp_path / "bad.csv", tmp_path / "frf.csv"
    good.write_text("u,y\n" + "\n".join(f"{i % 3},{i % 5}" for i in range(50)) + "\n")
    bad.write_text("u,y\n1,2\nthree,4\n")
    w = np.logspace(-1, 1, 30)
    H = 1 / (1j * w + 1)
    frf.write_text("omega,real,imag\n" + "".join(f"{a},{b.real},{b.imag}\n" for a, b in zip(w, H)))
    n, nf = len(ui.session.data.items), len(ui.session.frequency.items)
    click_side(page, "File", text=True)

    def import_input():  # the import button's file input (the button is made anew after each upload)
        return page.locator(f"#file_upload_{handle_uuid(ui.sidebar.upload)}")

    def upload(path):
        wait_for(lambda: import_input().count() == 1, 30, what="the import button")
        import_input().set_input_files(str(path))

    field = page.get_by_label("Ts of imported data (s; 0 = from the file)")
    field.fill("0.02")
    field.press("Enter")
    wait_for(lambda: ui.sidebar.import_ts.value == 0.02, 30, what="the typed Ts on the server")
    upload(frf)
    wait_for(lambda: len(ui.session.frequency.items) == nf + 1, 30, what="the frequency file imported")
    assert ui.sidebar.import_ts.value == 0.02 and field.input_value() == "0.02"
    upload(good)
    wait_for(lambda: len(ui.session.data.items) == n + 1, 30, what="the good file imported")
    assert ui.session.data.items[-1].data.Ts == 0.02
    upload(bad)
    wait_for(lambda: page.get_by_text("Import bad.csv").count() > 0, 30, what="the error notification")
    # no notification keeps a spinner: every upload's "Uploading ..." notification is finished
    wait_for(lambda: page.locator(".mantine-Notification-root[data-loading]").count() == 0
             and page.get_by_text("Uploading").count() == 0, 30,
             what="no upload notification with a spinner left")
    err = page.locator(".mantine-Notification-root", has_text="Import bad.csv")
    err.locator(".mantine-Notification-closeButton").click()
    wait_for(lambda: page.get_by_text("Import bad.csv").count() == 0, 20, what="the error notification closed")
    _shot(page, "uploads-finished")
