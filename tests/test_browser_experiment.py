"""Real browser: the experiment panel (the lab, issue 28) in Debian's headless Chromium.

The panel opens from the side panel; its prediction is drawn at once and follows a length typed
into the browser; "least costly length" draws the margin curve and sets N; "run" puts the data
set on the data board.
"""
from __future__ import annotations

import time

import pytest

from tests.browser_util import browser_env, chromium_path, output_dir, screenshot, side_button, wait_for

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(chromium_path() is None, reason="Debian's chromium is not installed")]
pytest.importorskip("playwright.sync_api")

OUT = output_dir("browser-experiment")
env = browser_env(OUT, desk=True)


def test_experiment_panel_predict_least_costly_run(env):
    page, ui = env["page"], env["ui"]
    side_button(page, "experiment: design, predict, run").click(no_wait_after=True)
    wait_for(lambda: getattr(ui.panels.get("experiment"), "last_prediction", None) is not None, 90,
             what="the first prediction")
    p = ui.panels["experiment"]
    first = p.last_prediction
    assert first.method == "holmberg" and p.plots["band"].visible   # the demo's maglev loop, RST C0
    wait_for(lambda: page.locator(".js-plotly-plot .scatterlayer .trace").count() >= 3, 40, what="the band plot")
    # a length typed into the browser: the prediction follows (4 x N: the band half as wide)
    box = page.get_by_text("length N (samples)", exact=True).locator("xpath=following::input[1]")
    box.fill("4000")
    box.press("Enter")
    wait_for(lambda: p.last_prediction.N == 4000, 60, what="the prediction for N = 4000")
    ratio = float((first.relative_band / p.last_prediction.relative_band).mean())
    assert abs(ratio - 2.0) < 0.1
    page.get_by_role("button", name="least costly length (RST controller)").click()
    wait_for(lambda: getattr(p, "last_least_costly", None) is not None, 300, what="the least costly length")
    lc = p.last_least_costly
    assert lc.feasible and int(p.N.value) == lc.N
    wait_for(lambda: p.plots["curve"].visible, 30, what="the margin curve")
    n = len(ui.session.data.items)
    page.get_by_role("button", name="run the experiment → data board").click()
    wait_for(lambda: len(ui.session.data.items) == n + 1, 120, what="the experiment's data set")
    item = ui.session.data.items[-1]
    assert item.data.N == lc.N and "scenario maglev" in item.origin
    time.sleep(2)
    screenshot(page, OUT / "panel-experiment.png")
