"""Real browser: the evaluation panel's large views (issue 30 item 12).

At 1500 x 900 and 1280 x 720, with five models selected and the seven CLOSID views checked, the
evaluation panel is opened from the side panel; its "large views" button makes the views take the
desk's place (a view at least 1.8 times as wide as before, and no taller than the window), and the
second click ("back to the desk") brings the desk back at the scale it had with the panel at its
normal width. Screenshots of the three states go to the test output directory (large-views-*.png).
Waits are on conditions (the plots laid out, the canvas resized, the camera report fitted to it).
"""
import json

import pytest

from tests.browser_util import canvas_box, chromium_path, open_desk, output_dir, screenshot, side_button, wait_for
from tests.test_browser_layout import _plot_boxes, _plots_settled, _prepare, _settled_measure

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(chromium_path() is None, reason="Debian's chromium is not installed")]
pytest.importorskip("playwright.sync_api")

OUT = output_dir()
SIZES = {"1500x900": (1500, 900), "1280x720": (1280, 720)}


def _five_models(ui):
    """The layout test's two models (a CLOSID fit and one with a far zero) and three more, all
    five selected, the seven CLOSID views checked."""
    _prepare(ui)
    a = ui.actions
    Ts = float(ui.session.boards["data"].items[0].data.Ts)
    for i, num in enumerate(("0 0.04 -0.5", "0 0.06 -0.55", "0 0.05 -0.45")):
        ui.run(a.import_lti, f"[{num}; 1 -0.5 0.06]", form="numden", Ts=Ts, kind="model",
               name=f"variant {i + 1}").result(30)
        ui.run(ui._select_and_show, ui.session.boards["model"].items[-1].id, True).result(30)
    assert sum(1 for it in a.evaluation_items() if it.kind == "model") == 5


#: s: the longest wait for one step (software WebGL on a loaded 2-core machine; five models' views)
WAIT = 180


def _open(page, ui):
    before = canvas_box(page)["width"]
    side_button(page, "show views of the selected models").click(no_wait_after=True)
    wait_for(lambda: "evaluate" in ui.panels and ui.panels["evaluate"].panel is not None, WAIT,
             what="the evaluation panel")
    wait_for(lambda: canvas_box(page)["width"] < before - 20, WAIT, what="the canvas to narrow beside the panel")


def _close(page, ui):
    open_width = canvas_box(page)["width"]
    page.get_by_role("button", name="close panel").first.click(no_wait_after=True)
    wait_for(lambda: "evaluate" not in ui.panels, WAIT, what="the evaluation panel to close")
    wait_for(lambda: canvas_box(page)["width"] > open_width + 20, WAIT, what="the canvas to widen after the panel")


def _widest(page):
    boxes = _plot_boxes(page)
    return max(boxes, key=lambda b: b["width"]) if boxes else None


def test_large_views_take_the_desks_place_and_give_it_back(chromium, server):
    measures = {}
    with open_desk(chromium, server, viewport=SIZES["1500x900"]) as d:
        page, ui = d.page, d.ui
        _five_models(ui)
        try:
            for size, (w, h) in SIZES.items():
                page.set_viewport_size({"width": w, "height": h})
                _settled_measure(ui, page, WAIT)
                _open(page, ui)
                ev = ui.panels["evaluate"]
                wait_for(lambda: ev.plots["cl_transfers"].visible, WAIT, what="the closed-loop views")
                desk_px, _lh, canvas = _settled_measure(ui, page, WAIT)
                before = max(b["width"] for b in _plots_settled(page, WAIT))
                screenshot(page, OUT / f"large-views-{size}-normal.png")
                # one click: the views at the window's width, each no taller than the window
                page.get_by_role("button", name="large views").click(no_wait_after=True)
                wait_for(lambda: ev.plot_max_height is not None, WAIT, what="the views sized to the window")
                boxes = wait_for(lambda: (lambda b: b if b and min(x["width"] for x in b) >= 1.8 * before
                                          and max(x["height"] for x in b) <= h else None)(_plots_settled(page, WAIT)),
                                 WAIT, step=0.5, what="the large views laid out")
                large = max(b["width"] for b in boxes)
                measures[size] = {"view_px_before": round(before), "view_px_large": round(large),
                                  "view_heights_large": [round(b["height"]) for b in boxes],
                                  "desk_px_before": round(desk_px), "canvas_before": round(canvas["width"])}
                print(size, measures[size])
                assert large >= 1.8 * before and large <= w, measures[size]
                screenshot(page, OUT / f"large-views-{size}-large.png")
                # second click: the desk back as it was beside the panel, the views at their width
                page.get_by_role("button", name="back to the desk").click(no_wait_after=True)
                wait_for(lambda: not ev.large and ev.plot_max_height is None, WAIT, what="the normal views")
                wait_for(lambda: (lambda b: b is not None and abs(b["width"] - before) < 2)(_widest(page)), WAIT,
                         step=0.5, what="the views back at their width")
                desk_again, _lh, canvas_again = _settled_measure(ui, page, WAIT)
                measures[size]["desk_px_again"] = round(desk_again)
                assert abs(canvas_again["width"] - canvas["width"]) < 2, (size, canvas, canvas_again)
                assert abs(desk_again - desk_px) < 2, (size, desk_px, desk_again)
                screenshot(page, OUT / f"large-views-{size}-back.png")
                _close(page, ui)
        finally:
            (OUT / "large-views-measures.json").write_text(json.dumps(measures, indent=1))
