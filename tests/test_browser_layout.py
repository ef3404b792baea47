"""Real browser: the desk with a tool panel open, measured (issue 13, "Layout" and "Plots").

At 1500 x 900 and 1280 x 720, each tool panel is opened in turn from the side panel's buttons (as a
user would, unfolding the side panel from its rail) and closed with its "close panel" button. With
the panel open and the desk refitted, the desk's on-screen width and the on-screen height of an
icon's name are computed from the camera the browser reports (``browser_util.project``) and must
meet the targets; every plotly figure in the page is at least as wide as tall, the evaluation
views at least 480 x 320 px and the seven CLOSID views in at most two screens; the pole-zero view
keeps the unit circle with a far zero present. The names on the desk are measured with the
browser's own font metrics: never wider than the layout assumed (so the label boxes the layout
computes, which do not overlap, hold on screen).

Screenshots of every state go to the test output directory; with IDENTBOARD_UPDATE_DOCS=1 the
1500 x 900 ones also to docs/ (docs/desk.png, docs/panel-<tool>.png; linked from docs/app.md). The measures go to
layout-measures-<size>.json in the test output directory.

Each size is a test with its own server and browser context (the ``desk`` fixture, at that size) and makes the
models it measures with through the session's actions; it waits on conditions (the canvas resized,
the camera report fitted to it, the figures laid out), never for a fixed time.
"""
import json
import os

import numpy as np
import pytest

from tests.browser_util import (ROOT, canvas_box, chromium_path, frames_drawn, open_desk, output_dir, screenshot,
                                side_button, wait_desk_fits, wait_for)

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(chromium_path() is None, reason="Debian's chromium is not installed")]
pytest.importorskip("playwright.sync_api")

OUT = output_dir()
DOCS = ROOT / "docs" if os.environ.get("IDENTBOARD_UPDATE_DOCS") else None

#: (window, least desk width on screen (px), least icon-name height on screen (px))
SIZES = {"1500x900": ((1500, 900), 900, 11.0), "1280x720": ((1280, 720), None, 10.0)}
#: tool key -> the side panel's button that opens it
TOOLS = {"closid": "CLOSID closed-loop identification", "freqid": "FREQID frequency-response fit",
         "orttool": "ORTTOOL orthonormal bases", "robust": "robust RST design (9 steps)",
         "openloop": "open-loop identification (order scan)", "experiment": "experiment: design, predict, run",
         "evaluate": "show views of the selected models"}
CLOSID_VIEWS = ("cl_transfers", "cl_poles", "io_sim", "corr", "steps", "bode", "pz")
LABEL_FONT_STACK = '-apple-system, BlinkMacSystemFont, "Segoe UI", "Roboto", "Helvetica Neue", Arial, sans-serif'


@pytest.fixture
def desk(chromium, server, size):
    """A fresh server and browser context with the desk open at the test's window ``size``
    (browser_util.open_desk)."""
    with open_desk(chromium, server, viewport=SIZES[size][0]) as d:
        yield d


def _shot(page, name, docs=False):
    screenshot(page, OUT / f"layout-{name}.png")  # after 3 frames drawn (software WebGL: 1-2 frames/s)
    if docs and DOCS is not None:
        page.screenshot(path=str(DOCS / f"{name}.png"))


def _projector(ui, page):
    """Page pixel of world points with ONE snapshot of the camera the browser reported and of the
    canvas (browser_util.project reads both anew for every point)."""
    import viser.transforms as tf

    cam = ui.client.camera
    R, pos, fov = tf.SO3(np.asarray(cam.wxyz)).as_matrix(), np.asarray(cam.position, float), float(cam.fov)
    box = canvas_box(page)
    f = (box["height"] / 2) / np.tan(fov / 2)

    def proj(xyz):
        p = R.T @ (np.asarray(xyz, float) - pos)
        return np.array([box["x"] + box["width"] / 2 + f * p[0] / p[2], box["y"] + box["height"] / 2 + f * p[1] / p[2]])
    return proj, box


def _desk_measure(ui, page):
    """(desk width on screen, height of an icon's name on screen, canvas box), px, from the camera
    projection: the desk's background from edge to edge, and the font height of the first data
    item's name at its place under the icon."""
    from app import layout as L

    proj, box = _projector(ui, page)
    width = proj((L.DESK_W + 0.2, 0, 0))[0] - proj((-0.2, 0, 0))[0]
    items = ui.session.boards["data"].items
    x, y = ui.desk.icon_position(items[0].id)
    _text, fh, dy = L.icon_label(items[0].name, L.grid_positions("data", len(items))[1])
    height = abs(proj((x, y - dy - fh, 0.02))[1] - proj((x, y - dy, 0.02))[1])
    return width, height, box


def _reported(ui, page):
    """Whether the camera the browser last reported is of the canvas the page shows now (its aspect):
    the server knows the canvas's current size."""
    box = canvas_box(page)
    try:
        aspect = float(ui.client.camera.aspect)
    except AssertionError:   # no camera report yet
        return False
    return bool(box) and box["height"] > 10 and abs(box["width"] / box["height"] - aspect) / aspect < 0.01


def _settled_measure(ui, page, timeout=60):
    """Measure once the camera report is of the canvas shown, the desk fits the canvas and two
    measures three drawn frames apart agree (the camera and the canvas have settled after the panel
    docked or closed)."""
    def ok():
        wait_for(lambda: _reported(ui, page), timeout, what="the camera report of the resized canvas")
        wait_desk_fits(ui, page)
        m1 = _desk_measure(ui, page)
        frames_drawn(page, 3)
        m2 = _desk_measure(ui, page)
        same = abs(m1[0] - m2[0]) < 1 and abs(m1[1] - m2[1]) < 0.2 and m1[2] == m2[2]
        return m2 if same and _reported(ui, page) else None
    return wait_for(ok, timeout, step=0.5, what="the desk to settle")


def _plot_boxes(page):
    """Bounding boxes of the plotly figures drawn in the page (the visible ones)."""
    return [b for b in (e.bounding_box() for e in page.query_selector_all(".js-plotly-plot"))
            if b and b["width"] > 5 and b["height"] > 5]


def _plots_settled(page, timeout=60):
    """The plot boxes once two reads two drawn frames apart agree (the figures laid out at their
    panel's width, not in the middle of a resize)."""
    def ok():
        b1 = _plot_boxes(page)
        frames_drawn(page, 2)
        b2 = _plot_boxes(page)
        return (b2,) if b1 == b2 else None
    return wait_for(ok, timeout, step=0.2, what="the figures laid out")[0]


def _prepare(ui):
    """A CLOSID model and a model with a zero at 12 (far outside the unit circle; its loop with the
    demo controller is stable), both selected,
    with the seven CLOSID views checked: every view has something to draw."""
    from app.panel_closid import closid_options

    a = ui.actions
    maglev = next(it for it in ui.session.boards["data"].items if it.name == "maglev experiment")
    ui.run(a.drop, maglev.id, "working_data").result(60)
    m1 = ui.run(a.closid, "indirect", **closid_options("indirect", "ARX", {"na": 3, "nb": 3, "nk": 1})).result(90)
    ui.run(a.import_lti, "[0 0.05 -0.6; 1 -0.5 0.06]", form="numden", Ts=float(maglev.data.Ts), kind="model",
           name="far zero").result(30)
    m2 = ui.session.boards["model"].items[-1]
    assert m2.name == "far zero" and m1 is not None
    ui.run(a.clear_selection).result(30)
    for m in (m1, m2):
        ui.run(ui._select_and_show, m.id, True).result(30)
    for k, cb in ui.sidebar.checks.items():
        cb.value = k in CLOSID_VIEWS


def _open(page, ui, key):
    before = canvas_box(page)["width"]
    side_button(page, TOOLS[key]).click(no_wait_after=True)  # a busy page (software WebGL) stalls the wait
    wait_for(lambda: key in ui.panels and ui.panels[key].panel is not None, 30, what=f"the {key} panel")
    # the panel docks in the side panel's place, wider than it (the side panel folds to its rail)
    wait_for(lambda: canvas_box(page)["width"] < before - 20, 30, what=f"the canvas to narrow beside the {key} panel")


def _close(page, ui, key):
    open_width = canvas_box(page)["width"]
    page.get_by_role("button", name="close panel").first.click(no_wait_after=True)
    wait_for(lambda: key not in ui.panels, 60, what=f"the {key} panel to close")
    wait_for(lambda: canvas_box(page)["width"] > open_width + 20, 30, what=f"the canvas to widen after the {key} panel")


def _evaluation_checks(page, ui, height):
    """Views ≥ 480 x 320 px, the seven CLOSID views within two screens, the unit circle kept."""
    ev = ui.panels["evaluate"]
    wait_for(lambda: all(ev.plots[k].visible for k in CLOSID_VIEWS), 60, what="the seven CLOSID views")
    from app.panel_eval import EVALUATION_TABS

    extents = {}
    for tab, (_icon, keys) in EVALUATION_TABS.items():
        if not any(k in CLOSID_VIEWS for k in keys):
            continue
        page.get_by_role("tab", name=tab).click()
        n = sum(k in CLOSID_VIEWS for k in keys)
        boxes = wait_for(lambda: (lambda b: b if len(b) >= n else None)(_plot_boxes(page)), 40,
                         what=f"the views of the {tab} tab drawn")
        for b in boxes:
            assert b["width"] >= 480 and b["height"] >= 320, (tab, b)
            # a one-row view is at most as tall as wide; a view of several subplot rows grows with its
            # rows, legend and titles so that each row keeps its plot area (issue 30 item 4), but it
            # stays within the window
            assert b["height"] <= max(b["width"], 0.0) * 1.25 and b["height"] <= height, (tab, b)
        extents[tab] = max(b["y"] + b["height"] for b in boxes) - min(b["y"] for b in boxes)
        if tab == "frequency":
            _pole_zero_checks(page)
            _shot(page, "panel-evaluate-frequency", docs=True)
    # every tab's views, from the panel's top, fit in two screens (the longest tab counts) and one
    # subplot row: the 2-DOF closed-loop transfers have a third row, and since issue 30 item 4 each
    # row keeps its plot area (>= 120 px) with the legend below it instead of over it
    from figures.common import ROW_CAP

    assert max(extents.values()) + 250 <= 2 * height + ROW_CAP, extents
    first = page.get_by_role("tab", name="closed loop")   # the panel's screenshot shows the first tab
    first.click()
    wait_for(lambda: first.get_attribute("aria-selected") == "true", 60, what="the first tab shown")
    _plots_settled(page)
    return extents


def _pole_zero_checks(page):
    pz = page.evaluate("""() => {
        for (const gd of document.querySelectorAll('.js-plotly-plot')) {
            const t = gd.layout && gd.layout.title && gd.layout.title.text;
            if (!t || !t.startsWith('Poles')) continue;
            const far = [];
            for (const tr of gd._fullData) for (let i = 0; i < (tr.hovertext || []).length; i++)
                if (String(tr.hovertext[i]).includes('outside the view')) far.push([tr.x[i], tr.y[i], tr.hovertext[i]]);
            return {x: gd._fullLayout.xaxis.range, y: gd._fullLayout.yaxis.range, far: far};
        }
        return null;
    }""")
    assert pz is not None, "no pole-zero view in the page"
    for lo, hi in (pz["x"], pz["y"]):
        assert lo <= -1.1 and hi >= 1.1, pz      # the unit circle with a margin
    assert any("far zero zeros: 12+0j" in t for _x, _y, t in pz["far"]), pz  # the zero at 12, with its value
    for x, y, _t in pz["far"]:                        # ... on the edge of the view, not off it
        assert pz["x"][0] <= x <= pz["x"][1] and pz["y"][0] <= y <= pz["y"][1], pz


def _names_fit_the_browser_font(page, ui):
    """The names drawn on the desk, measured with the browser's canvas font metrics (the font stack
    viser's labels use), are no wider than layout.text_width assumed."""
    from app import layout as L

    lines = sorted({ln for n in ui.desk._nodes.values() for ln in n["text"].split("\n")})
    lines += [ln for a in L.AREAS for t, *_r in L.zone_texts(a) for ln in t.split("\n")]
    measured = page.evaluate("""([lines, font]) => {
        const ctx = document.createElement('canvas').getContext('2d');
        ctx.font = '100px ' + font;
        return lines.map(s => ctx.measureText(s).width / 100);
    }""", [lines, LABEL_FONT_STACK])
    for s, w in zip(lines, measured):
        assert w <= L.text_width(s, 1.0) + 1e-6, (s, w, L.text_width(s, 1.0))
    # and the boxes of the names on each board, computed by the layout, do not overlap
    for kind in L.BOARD_KINDS:
        boxes = [lab for _icon, _t, _h, lab in L.board_boxes(kind, [i.name for i in ui.session.boards[kind].items])]
        for i, b in enumerate(boxes):
            for c in boxes[i + 1:]:
                assert not (b[0] < c[2] and c[0] < b[2] and b[1] < c[3] and c[1] < b[3]), (kind, b, c)


@pytest.mark.parametrize("size", list(SIZES))
def test_desk_layout_with_each_tool_panel_open(desk, size):
    """One window size per test: the two run on both workers (one test was the suite's longest)."""
    page, ui = desk.page, desk.ui
    _prepare(ui)
    measures = {}
    try:
        _measure_every_panel(page, ui, measures, size)
    finally:   # what was measured, also from a failed run
        (OUT / f"layout-measures-{size}.json").write_text(json.dumps(measures, indent=1))
    print(json.dumps(measures, indent=1))


def _measure_every_panel(page, ui, measures, size):
    """At the window ``size``: the desk, then each tool panel opened, measured, checked and closed."""
    (w, h), min_width, min_label = SIZES[size]
    page.set_viewport_size({"width": w, "height": h})
    dw, lh, box = _settled_measure(ui, page)
    measures[f"{size} none"] = {"desk_px": round(dw), "label_px": round(lh, 1),
                                "canvas": [round(box["width"]), round(box["height"])]}
    if size == "1500x900":
        _names_fit_the_browser_font(page, ui)
    for key in TOOLS:
        _open(page, ui, key)
        dw, lh, box = _settled_measure(ui, page)
        measures[f"{size} {key}"] = {"desk_px": round(dw), "label_px": round(lh, 1),
                                     "canvas": [round(box["width"]), round(box["height"])]}
        print(size, key, measures[f"{size} {key}"])
        if min_width is not None:
            assert dw >= min_width, (size, key, dw)
        # the panel has its width (not viser's narrow default region, with the desk behind it)
        width = 560 if key == "evaluate" else 520
        assert box["width"] <= w - width + 15, (size, key, box)
        assert lh >= min_label, (size, key, lh)
        if key == "evaluate" and size == "1500x900":
            measures["evaluation tab extents"] = _evaluation_checks(page, ui, h)
        for b in _plots_settled(page):   # every figure: a row no taller than wide (views of several
            # subplot rows grow by their rows and legend, issue 30 item 4), within the window
            assert b["height"] <= 1.25 * b["width"] + 0.5 and b["height"] <= h, (size, key, b)
        _shot(page, f"panel-{key}" if size == "1500x900" else f"panel-{key}-{size}", docs=size == "1500x900")
        _close(page, ui, key)
    # the desk again with every panel closed (its labels have long been rasterised by now)
    dw, lh, box = _settled_measure(ui, page)
    assert abs(dw - measures[f"{size} none"]["desk_px"]) < 2, (size, dw)   # back to the full canvas
    _shot(page, "desk" if size == "1500x900" else f"desk-{size}", docs=size == "1500x900")

