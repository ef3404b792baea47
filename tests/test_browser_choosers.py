"""Real browser: the robust panel's step 8-9 choosers keep the user's picks across a reload
(issue 30 item 6).

The user picks, in the browser's dropdowns, a controller, a second experiment and a model that are
not the panel's defaults (the first items of their boards); the tab is reloaded, the robust panel
opened again from the side panel: its choosers show the picks (in the page's inputs, not only on
the server). Screenshots: ``robust-choosers-picked.png``, ``robust-choosers-after-reload.png``.
"""
import pytest

from tests.browser_util import (chromium_path, click_side, output_dir, screenshot, ui_of, wait_camera, wait_for)

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(chromium_path() is None, reason="Debian's chromium is not installed")]
pytest.importorskip("playwright.sync_api")

OUT = output_dir()
ROBUST = "robust RST design (9 steps)"


def _input_value(page, dd):
    return page.evaluate("(id) => { const e = document.getElementById(id); return e ? e.value : null; }",
                         dd._impl.uuid)


def _pick(page, dd, label):
    """Choose ``label`` in the dropdown as a user does: a click on its input opens the list, a click
    on the option picks it (the pick reaches the server as the browser's update)."""
    box = page.locator(f"[id='{dd._impl.uuid}']")
    box.scroll_into_view_if_needed()
    box.click()
    page.get_by_role("option", name=label, exact=True).click()
    wait_for(lambda: dd.value == label, 60, what=f"the server to get the pick {label!r}")
    page.wait_for_function("([id, v]) => { const e = document.getElementById(id); return e && e.value === v; }",
                           arg=[dd._impl.uuid, label])


def _open_robust(page, ui):
    click_side(page, ROBUST)
    wait_for(lambda: "robust" in ui.panels and ui.panels["robust"].panel is not None, 60, what="the robust panel")
    return ui.panels["robust"]


def test_robust_step_8_and_9_choosers_show_the_picks_after_a_reload(desk):
    from app.panel_base import _choice_label

    page, app, ui = desk.page, desk.app, desk.ui
    a = ui.actions
    for k, name in enumerate(("first model", "second model")):   # the step 9 chooser needs a choice
        ui.run(a.import_lti, f"[0 0.{k + 1}; 1 -0.5]", form="numden", Ts=0.01, kind="model", name=name).result(60)
    s = ui.session
    want = {"loop_ctrl": s.controllers.items[1], "exp2": s.data.items[1], "plant2": s.models.items[1]}
    panel = _open_robust(page, ui)
    for attr, item in want.items():   # the defaults are the boards' first items: the picks differ
        dd = getattr(panel, attr)
        assert dd.value != _choice_label(item), (attr, dd.value)
    for attr, item in want.items():
        _pick(page, getattr(panel, attr), _choice_label(item))
    wait_for(lambda: all(s.tool_choice(panel.choice_key(getattr(panel, k))) == it.id for k, it in want.items()), 60,
             what="the session to keep the picks")
    page.locator(f"[id='{panel.plant2._impl.uuid}']").scroll_into_view_if_needed()
    screenshot(page, OUT / "robust-choosers-picked.png")
    assert s.flush_autosave(60)
    # the reload: a new client, the session restored from its autosave
    before = set(app.clients)
    page.bring_to_front()
    page.reload()
    ui2 = ui_of(app, before - {ui.client.client_id})
    wait_for(lambda: ui2.client.client_id != ui.client.client_id, 60, what="a new client after the reload")
    wait_camera(ui2, 60)
    panel2 = _open_robust(page, ui2)
    for attr, item in want.items():
        dd = getattr(panel2, attr)
        label = _choice_label(item)
        assert dd.value == label, (attr, dd.value, label)
        page.wait_for_function("([id, v]) => { const e = document.getElementById(id); return e && e.value === v; }",
                               arg=[dd._impl.uuid, label])
        assert _input_value(page, dd) == label
    page.locator(f"[id='{panel2.plant2._impl.uuid}']").scroll_into_view_if_needed()   # steps 8-9 in the shot
    screenshot(page, OUT / "robust-choosers-after-reload.png")
