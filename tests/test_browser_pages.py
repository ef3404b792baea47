"""Real browser: a full model board has pages (issue 30 item 5).

A session with 28 models (ARX fits on the demo's maglev experiment, made headless through
``Session.identify_open_loop`` and loaded into the app as its session file) at 1500 x 900 and
1280 x 720: the model board shows one page of icons and the "‹ 1/3 ›" controls in its title row;
a click on "›" turns the page (the icons shown are the next page's, on the server and in the
screenshot); every name shown is at least 10 px high on screen (from the camera the browser
reports, as tests/test_browser_layout.py measures). Screenshots: ``pages-<size>-page1.png`` and
``pages-<size>-page2.png`` in the test output directory.
"""
from types import SimpleNamespace

import numpy as np
import pytest

from tests.browser_util import (click_at, chromium_path, frames_drawn, identboard_server, open_desk, output_dir,
                                project, screenshot, wait_for)

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(chromium_path() is None, reason="Debian's chromium is not installed")]
pytest.importorskip("playwright.sync_api")

OUT = output_dir()
N_MODELS = 28


@pytest.fixture(scope="module")
def full_session(tmp_path_factory):
    """The demo session with 28 ARX models on its model board, saved to a session file."""
    from boards.session import Session
    from engines.estimate import ARX

    s = Session.demo()
    data = s.data.items[0]
    for na in range(1, 5):
        for nb in range(1, 8):
            s.identify_open_loop(ARX(na, nb, 1), data_id=data.id)
    assert len(s.models.items) == N_MODELS
    return s.save(tmp_path_factory.mktemp("full") / "28 models.idb")


def _shown(ui):
    """Ids of the models whose icons the desk shows now."""
    return [it.id for it in ui.session.models.items if ui.desk.icon_position(it.id) is not None]


def _name_heights(ui, page):
    """On-screen height (px) of every shown model's name, from the camera the browser reported."""
    from app import layout as L

    items = ui.session.models.items
    _pos, scale = L.grid_positions("model", len(items))
    out = {}
    for it in items:
        xy = ui.desk.icon_position(it.id)
        if xy is None:
            continue
        _text, fh, dy = L.icon_label(it.name, scale)
        top, bottom = project(ui, page, (xy[0], xy[1] - dy, 0.02)), project(ui, page, (xy[0], xy[1] - dy - fh, 0.02))
        out[it.name] = abs(bottom[1] - top[1])
    return out


def _board_crop(ui, page, png):
    """The model board's pixels in a screenshot (for "the page drawn has changed")."""
    from PIL import Image

    from app import layout as L

    a = L.AREA["model"]
    (x0, y0), (x1, y1) = project(ui, page, (a.x0, a.y1 - L.TITLE_H, 0)), project(ui, page, (a.x1, a.y0, 0))
    return np.asarray(Image.open(png).convert("L").crop((int(x0), int(y0), int(x1), int(y1))), dtype=float)


@pytest.mark.parametrize("size", [(1500, 900), (1280, 720)], ids=["1500x900", "1280x720"])
def test_a_full_model_board_turns_its_pages_and_keeps_names_readable(chromium, tmp_path, full_session, size):
    from app import layout as L

    with identboard_server(tmp_path / "sessions", session_file=str(full_session)) as (url, app):
        srv = SimpleNamespace(url=url, app=app, sessions=tmp_path / "sessions")
        with open_desk(chromium, srv, viewport=size) as d:
            page, ui = d.page, d.ui
            items = ui.session.models.items
            grid = L.board_grid("model", len(items))
            assert len(items) == N_MODELS and grid.pages == 3, grid
            tag = f"{size[0]}x{size[1]}"
            # page 1: the first per_page models, the page controls in the title row
            wait_for(lambda: _shown(ui) == [it.id for it in items[:grid.per_page]], 60, what="page 1 of the models")
            assert ui.desk.pages["model"] == 0 and "model" in ui.desk._pager_nodes
            heights = _name_heights(ui, page)
            assert len(heights) == grid.per_page
            assert min(heights.values()) >= 10.0, heights
            first = screenshot(page, OUT / f"pages-{tag}-page1.png")
            before = _board_crop(ui, page, first)
            # a click on "›" (the box right of the "1/3" label) shows page 2
            _prev, nxt, _label = L.pager_geometry("model")
            click_at(page, project(ui, page, ((nxt[0] + nxt[2]) / 2, (nxt[1] + nxt[3]) / 2, 0.02)))
            wait_for(lambda: ui.desk.pages["model"] == 1, 60, what="the click on › to turn the model board's page")
            page2 = [it.id for it in items[grid.per_page:2 * grid.per_page]]
            wait_for(lambda: _shown(ui) == page2, 60, what="page 2 of the models")
            heights2 = _name_heights(ui, page)
            assert min(heights2.values()) >= 10.0, heights2
            assert set(heights2).isdisjoint(heights), (heights, heights2)   # other models, other names
            # ... and the browser draws them: the board's pixels change (the canvas is slow to draw)
            shot2 = OUT / f"pages-{tag}-page2.png"

            def redrawn():
                frames_drawn(page, 2)
                screenshot(page, shot2, frames=1)
                after = _board_crop(ui, page, shot2)
                # names and curves: 0.24 % of the board's pixels change by more than 20 grey levels with the
                # canvas at a quarter resolution (browser_util.DEVICE_SCALE), none without a redraw
                return after.shape == before.shape and (np.abs(after - before) > 20).mean() > 0.001
            wait_for(redrawn, 60, step=0.5, what="the second page drawn in the canvas")
            print(tag, "names px page 1:", round(min(heights.values()), 1), "page 2:", round(min(heights2.values()), 1))
