"""Real browser: the open-loop identification tool's order scan (issue 16), on its own server.

Open the tool from the side panel, scan ARX orders of the working data (on the app's local process
pool), see the criterion plot drawn by plotly in the page, keep the chosen candidate.
"""
import pytest

from tests.browser_util import chromium_path, output_dir, screenshot, wait_for

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(chromium_path() is None, reason="Debian's chromium is not installed")]
pytest.importorskip("playwright.sync_api")

OUT = output_dir()


def test_scan_orders_in_the_browser_and_keep_the_best(desk):
    page, ui = desk.page, desk.ui
    try:
        page.get_by_role("button", name="open-loop identification (order scan)").click()
        wait_for(lambda: "openloop" in ui.panels, 30, what="the open-loop panel")
        page.get_by_role("button", name="scan orders").click()   # Playwright waits until it is shown
        c = ui.panels["openloop"].controls
        wait_for(lambda: c.scan is not None, 120, what="the scan result")
        assert c.scan.family == "ARX" and len(c.scan.table) == 25 and c.scan.best is not None
        wait_for(lambda: ui.panels["openloop"].plots["scan"].visible, 60, what="the scan plot")
        wait_for(lambda: page.locator(".js-plotly-plot .scatterlayer .trace").count() >= 2, 40,
                 what="the scan's plotly traces in the page")
        n = len(ui.session.boards["model"].items)
        page.get_by_role("button", name="keep candidate (fit it, put on the model board)").click()
        wait_for(lambda: len(ui.session.boards["model"].items) == n + 1, 60, what="the kept model")
        kept = ui.session.boards["model"].items[-1]
        best = c.scan.table[c.scan.best_index]
        assert kept.estimate.settings["na"] == best["na"] and kept.estimate.settings["nb"] == best["nb"]
        screenshot(page, OUT / "panel-openloop-scan.png")
    finally:
        desk.app.batch.shutdown()
