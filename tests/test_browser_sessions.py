"""Real browser: tabs keep their own sessions (app.tokens), the sessions menu, undo after the bin.

One server and one Chromium profile (one browser: its tabs share localStorage) for the module;
the tests run in order and build on each other. Screenshots go to test-output/browser-sessions.
"""
import os
import time

import pytest

from tests.browser_util import (browser_env, chromium_path, drag, frames_drawn, icon_xy, output_dir, project,
                                screenshot, ui_of, wait_camera, wait_for)

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(chromium_path() is None, reason="Debian's chromium is not installed")]
pytest.importorskip("playwright.sync_api")

OUT = output_dir("browser-sessions")
env = browser_env(OUT)


def shot(page, name):
    screenshot(page, OUT / f"{name}.png")


def open_tab(env, page=None):
    app = env["app"]
    before = set(app.clients)
    page = page or env["ctx"].new_page()
    page.goto(env["url"])
    return page, ui_of(app, before)


def reload(env, page, old):
    app = env["app"]
    before = set(app.clients) - {old.client.client_id}
    page.bring_to_front()  # a tab in the background renders nothing: it tells its token once shown
    page.reload()
    ui = ui_of(app, before)
    wait_for(lambda: ui.client.client_id != old.client.client_id, 20, what="a new client after the reload")
    return ui


def data_names(ui):
    return [it.name for it in ui.session.boards["data"].items]


def rename_first(ui, name):
    d = ui.session.boards["data"].items[0]
    ui.run(ui.actions.rename, d.id, name).result(timeout=30)


def test_each_tab_keeps_its_own_session(env):
    app = env["app"]
    page_a, a = open_tab(env, env["ctx"].pages[0] if env["ctx"].pages else None)
    rename_first(a, "work of A")
    page_b, b = open_tab(env)
    assert "work of A" not in data_names(b)            # a fresh tab gets the demo
    assert "maglev experiment" in data_names(b)
    rename_first(b, "work of B")
    page_c, c = open_tab(env)                          # a third tab opens and closes in between
    assert "work of A" not in data_names(c) and "work of B" not in data_names(c)
    token_c = app.token_of(c.client.client_id)
    page_c.close()
    wait_for(lambda: not app.tokens.in_use(token_c), 20, what="the closed tab to disconnect")
    a = reload(env, page_a, a)                         # today's bug: A took the token of the closed tab
    assert data_names(a)[0] == "work of A"
    assert "session restored" in list(a.actions.messages)
    b = reload(env, page_b, b)
    assert data_names(b)[0] == "work of B"
    page_b.close()
    wait_for(lambda: len(app.clients) == 1, 20, what="tab B to disconnect")
    a = reload(env, page_a, a)                         # B closed, A reloaded: still A's
    assert data_names(a)[0] == "work of A"
    page_b, b = open_tab(env)                          # a new tab after all this: the demo again
    assert data_names(b)[0] == "maglev experiment"
    page_b.close()
    env.update(page=page_a, ui=a, token_c=token_c)


def test_sessions_menu_lists_renames_duplicates_opens_and_deletes(env):
    app, page, ui = env["app"], env["page"], env["ui"]
    menu = ui.sidebar.sessions
    page.bring_to_front()
    ui.run(app.refresh_sessions, ui).result(timeout=30)
    menu.refresh()
    infos = app.list_sessions(ui)
    # this browser's sessions: A (here), B, C and the last fresh tab
    assert infos[0].here and infos[0].n_items == len(ui.session.items())
    assert len(infos) == 4, [(i.label, i.n_items) for i in infos]
    assert env["token_c"] in [i.token for i in infos]
    page.get_by_text("Sessions", exact=True).click()
    shot(page, "sessions-menu")
    # rename this session (journaled, undoable) and a closed one (its file)
    ui.run(app.rename_session, ui, infos[0].token, "maglev study").result(timeout=30)
    assert ui.session.name == "maglev study"
    ui.run(app.rename_session, ui, env["token_c"], "third tab").result(timeout=30)
    assert [i.label for i in app.list_sessions(ui) if i.token == env["token_c"]] == ["third tab"]
    # duplicate this one: a new session in the list, with this one's items
    n_items = len(ui.session.items())
    ui.run(app.duplicate_session, ui, infos[0].token).result(timeout=30)
    copy = next(i for i in app.list_sessions(ui) if i.label == "copy of maglev study")
    assert copy.n_items == n_items and not copy.here
    # open the copy in this tab with the menu's button; a reload then keeps the copy
    menu.refresh()
    label = next(k for k, t in menu._choices.items() if t == copy.token)
    menu.choice.value = label
    time.sleep(1.0)
    page.get_by_role("button", name="open", exact=True).click()
    # done once the tab holds the copy's token (its sessionStorage) and the status says so
    wait_for(lambda: any("opened session" in m for m in ui.actions.messages), 30, what="the copy to open")
    assert app.token_of(ui.client.client_id) == copy.token
    assert ui.session.name == "copy of maglev study"
    ui = reload(env, page, ui)
    assert ui.session.name == "copy of maglev study" and app.token_of(ui.client.client_id) == copy.token
    # delete the original: it asks first (viser modal), then it is gone from the list and the disk
    menu = ui.sidebar.sessions
    menu.refresh()
    label = next(k for k, t in menu._choices.items() if t == infos[0].token)
    menu.choice.value = label
    directory = app.tokens.directory(infos[0].token)
    assert os.path.isdir(directory)
    page.get_by_text("Sessions", exact=True).click()
    time.sleep(1.5)
    page.get_by_role("button", name="delete …").click()
    wait_for(lambda: page.get_by_role("button", name="delete session").count() > 0, 20, what="the confirmation")
    shot(page, "sessions-delete-confirm")
    assert os.path.isdir(directory)                    # nothing deleted before the confirmation
    page.get_by_role("button", name="delete session").click()
    wait_for(lambda: not os.path.isdir(directory), 30, what="the session directory to go")
    assert infos[0].token not in [i.token for i in app.list_sessions(ui)]
    env["ui"] = ui


def test_undo_button_after_a_drop_on_the_bin(env):
    from app import layout as L

    page, ui = env["page"], env["ui"]
    wait_camera(ui)
    frames_drawn(page)                 # the icons drawn where the camera shows them
    s = ui.session
    item = s.boards["data"].items[0]
    before = s.to_bytes()
    start = icon_xy(ui, page, item.id)
    end = project(ui, page, (*L.AREA["bin"].center, 0.0))
    drag(page, start, end)
    wait_for(lambda: page.get_by_role("button", name="delete", exact=True).count() > 0, 30,
             what="the bin's confirmation")
    assert s.to_bytes() == before                      # asked first: nothing deleted yet
    shot(page, "bin-confirm")
    page.get_by_role("button", name="delete", exact=True).click()
    wait_for(lambda: item.id not in [it.id for it in s.items()], 30, what="the item to go in the bin")
    wait_for(lambda: not ui.sidebar.sessions.undo_btn.disabled, 10, what="the undo button")
    page.get_by_role("button", name="undo drop").click()     # Playwright waits until it is enabled
    wait_for(lambda: item.id in [it.id for it in s.items()], 30, what="the undo")
    assert s.to_bytes() == before
    # Ctrl+Shift+Z redoes (viser's command-palette hotkey), Ctrl+Z undoes again
    page.evaluate("() => document.activeElement && document.activeElement.blur()")
    time.sleep(0.5)
    page.keyboard.press("Control+Shift+Z")
    wait_for(lambda: item.id not in [it.id for it in s.items()], 30, what="the redo by hotkey")
    page.keyboard.press("Control+Z")
    wait_for(lambda: item.id in [it.id for it in s.items()], 30, what="the undo by hotkey")
    assert s.to_bytes() == before
    shot(page, "after-undo")
