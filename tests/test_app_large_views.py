"""The evaluation panel's large views without a browser (issue 30 item 12): the toggle docks the
panel as wide as the window, sizes the views to the window the desk's canvas reports give, and
gives everything back on the second click. The browser side: tests/test_browser_large_views.py."""
import pytest

from app.viser_compat import DOCK_FILL_PX, DOCK_MIN_CANVAS_PX
from tests.test_app import demo_bytes, mock_ui  # noqa: F401  (the fixtures: a ClientUI on a stand-in client)

VIEWS = ("cl_transfers", "steps", "bode")   # a matrix of subplots (its own height) and two plain views


def _flush(ui):
    """Wait for the jobs queued on the client's worker (one thread: a job queued last runs last)."""
    ui.run(lambda: None).result(30)


def test_large_views_toggle_widens_the_panel_and_the_views_and_back(mock_ui):
    from app.panel_eval import DOCK_EXTRA_PX, LARGE_BUTTON, LARGE_HEADROOM_PX, VIEW_INSET_PX

    ui = mock_ui
    Ts = float(ui.session.boards["data"].items[0].data.Ts)
    ui.actions.import_lti("[0 0.05 -0.6; 1 -0.5 0.06]", form="numden", Ts=Ts, kind="model", name="plant")
    ui.actions.select(ui.session.boards["model"].items[-1].id, add=False)
    for k, cb in ui.sidebar.checks.items():
        cb.value = k in VIEWS
    W, H = 1500, 900
    camera = ui.client.camera
    camera.aspect = (W - 569) / H     # the canvas beside the panel at its width (560 + the region's gaps)
    p = ui.open_tool("evaluate")
    widths = []
    p.panel.set_width = widths.append
    p.draw(True)
    normal = {k: p.plots[k].aspect for k in VIEWS}
    assert all(p.plots[k].visible for k in VIEWS) and p.plot_width == p.width - 30

    # one click: the panel as wide as the window; the views follow once the canvas has narrowed
    ui.run(p.set_large, True).result(30)
    assert p.large and widths[-1] == DOCK_FILL_PX
    assert p.large_btn.label == LARGE_BUTTON[True][0]
    camera.aspect = DOCK_MIN_CANVAS_PX / H   # the browser's report of the canvas strip
    ui.desk._camera_moved(camera)
    _flush(ui)
    assert p.plot_width == pytest.approx(W - DOCK_MIN_CANVAS_PX - DOCK_EXTRA_PX - VIEW_INSET_PX, abs=1)
    assert p.plot_width >= 1.8 * (p.width - 30)
    assert p.plot_max_height == pytest.approx(H - LARGE_HEADROOM_PX, abs=1)
    for k in VIEWS:   # every view re-laid at the wide panel: no taller than the window
        a = p.plots[k].aspect
        assert a * p.plot_width <= p.plot_max_height + 1e-6, (k, a)
        assert a < normal[k], (k, a, normal[k])

    # the second click: the panel at its width, the views as before
    ui.run(p.set_large, False).result(30)
    _flush(ui)
    assert not p.large and widths[-1] == p.width and p.plot_max_height is None
    assert p.large_btn.label == LARGE_BUTTON[False][0]
    assert {k: p.plots[k].aspect for k in VIEWS} == pytest.approx(normal)
    # the canvas widens again: no late report makes the views large again
    camera.aspect = (W - 569) / H
    ui.desk._camera_moved(camera)
    _flush(ui)
    assert p.plot_max_height is None and {k: p.plots[k].aspect for k in VIEWS} == pytest.approx(normal)


def test_large_views_reset_when_the_panel_is_opened_again(mock_ui):
    ui = mock_ui
    ui.client.camera.aspect = 1.0
    p = ui.open_tool("evaluate")
    ui.run(p.set_large, True).result(30)
    p.plot_width, p.plot_max_height = 1300.0, 800.0
    widths = []
    p.panel.set_width = widths.append
    ui.close_tool("evaluate")
    assert widths == [p.width]   # the region's width back first (a tool sharing the column keeps it)
    p = ui.open_tool("evaluate")
    assert not p.large and p.plot_width == p.width - 30 and p.plot_max_height is None
    assert p.large_btn.label.startswith("large views")
