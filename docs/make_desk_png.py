"""Regenerate docs/desk.png: the desk with the demo session after one CLOSID run.

    python docs/make_desk_png.py

Starts identboard on a free port with a throw-away sessions directory, drives Debian's headless
Chromium (Playwright), runs the indirect CLOSID method on the maglev data through the same
action the Run button calls, waits for the labels to render (software WebGL is slow) and saves
the screenshot.
"""
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.panel_closid import closid_options  # noqa: E402
from tests.browser_util import browser, identboard_server, ui_of, wait_camera  # noqa: E402


def main(out=ROOT / "docs" / "desk.png", wait=25):
    with tempfile.TemporaryDirectory() as sessions, identboard_server(sessions) as (url, app):
        with browser() as ctx:
            page = ctx.pages[0] if ctx.pages else ctx.new_page()
            page.set_viewport_size({"width": 1500, "height": 900})
            page.goto(url)
            ui = ui_of(app)
            wait_camera(ui)
            a = ui.actions
            maglev = next(it for it in ui.session.boards["data"].items if it.name == "maglev experiment")
            ui.run(a.drop, maglev.id, "closid").result(60)
            item = ui.run(a.closid, "indirect", **closid_options("indirect", "ARX", {"na": 3, "nb": 3, "nk": 1})).result(60)
            ui.run(ui._select_and_show, item.id, True).result(30)
            time.sleep(wait)
            page.evaluate("() => document.querySelectorAll('.mantine-Notification-closeButton').forEach(b => b.click())")
            time.sleep(2)
            page.screenshot(path=str(out))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
