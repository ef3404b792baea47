"""Real browser: tabs keep their own sessions (app.tokens), the sessions menu, undo after the bin.

Each test has its own server (the ``server`` fixture) and its own browser profile (a fresh browser
context: its tabs share localStorage, as the tabs of one browser do), and opens the tabs and makes
the sessions it needs itself; only the Chromium process is shared (tests/browser_util.py). So any
test passes alone and in any order. Screenshots go to test-output/browser-sessions.
"""
import os

import pytest

from tests.browser_util import (chromium_path, drag, goto_desk, icon_xy, new_context, output_dir, project, screenshot, ui_of,
                                wait_for)

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(chromium_path() is None, reason="Debian's chromium is not installed")]
pytest.importorskip("playwright.sync_api")

OUT = output_dir("browser-sessions")


def shot(page, name):
    screenshot(page, OUT / f"{name}.png")


@pytest.fixture
def ctx(chromium):
    """One browser profile for the test: a fresh context (its own localStorage, shared by its tabs)."""
    with new_context(chromium) as c:
        yield c


def open_tab(server, ctx, page=None):
    """A new tab of ``ctx`` (or ``page``) on the server: (page, its ClientUI once its session started)."""
    app = server.app
    before = set(app.clients)
    page = page or ctx.new_page()
    goto_desk(page, server.url)
    return page, ui_of(app, before)


def close_tab(server, page, ui):
    """Close a tab and wait until the server has let its session go (autosaved, token released)."""
    app = server.app
    token = app.token_of(ui.client.client_id)
    page.close()
    wait_for(lambda: not app.tokens.in_use(token), 60, what="the closed tab to disconnect")
    return token


def reload(server, page, old):
    app = server.app
    before = set(app.clients) - {old.client.client_id}
    page.bring_to_front()  # a tab in the background renders nothing: it tells its token once shown
    page.reload()
    ui = ui_of(app, before)
    wait_for(lambda: ui.client.client_id != old.client.client_id, 60, what="a new client after the reload")
    return ui


def data_names(ui):
    return [it.name for it in ui.session.boards["data"].items]


def rename_first(ui, name):
    d = ui.session.boards["data"].items[0]
    ui.run(ui.actions.rename, d.id, name).result(timeout=30)


def choose(page, menu, token):
    """Choose the session ``token`` in the menu's dropdown (server side, as the user's pick arrives)
    and wait until the page shows the choice (the dropdown's input holds its label)."""
    menu.refresh()
    label = next(k for k, t in menu._choices.items() if t == token)
    menu.choice.value = label
    page.wait_for_function("([id, label]) => { const e = document.getElementById(id); return e && e.value === label; }",
                           arg=[menu.choice._impl.uuid, label])
    return label


def test_each_tab_keeps_its_own_session(server, ctx):
    app = server.app
    page_a, a = open_tab(server, ctx)
    rename_first(a, "work of A")
    page_b, b = open_tab(server, ctx)
    assert "work of A" not in data_names(b)            # a fresh tab gets the demo
    assert "maglev experiment" in data_names(b)
    rename_first(b, "work of B")
    page_c, c = open_tab(server, ctx)                  # a third tab opens and closes in between
    assert "work of A" not in data_names(c) and "work of B" not in data_names(c)
    close_tab(server, page_c, c)
    a = reload(server, page_a, a)                      # today's bug: A took the token of the closed tab
    assert data_names(a)[0] == "work of A"
    assert "session restored" in list(a.actions.messages)
    b = reload(server, page_b, b)
    assert data_names(b)[0] == "work of B"
    page_b.close()
    wait_for(lambda: len(app.clients) == 1, 60, what="tab B to disconnect")
    a = reload(server, page_a, a)                      # B closed, A reloaded: still A's
    assert data_names(a)[0] == "work of A"
    page_b, b = open_tab(server, ctx)                  # a new tab after all this: the demo again
    assert data_names(b)[0] == "maglev experiment"


def test_sessions_menu_lists_renames_duplicates_opens_and_deletes(server, ctx):
    app = server.app
    # this browser's sessions: A (the tab here), and three tabs opened and closed (B, C, D)
    page, ui = open_tab(server, ctx)
    others = [open_tab(server, ctx) for _ in range(3)]
    token_c = [close_tab(server, p, u) for p, u in others][1]
    menu = ui.sidebar.sessions
    page.bring_to_front()
    ui.run(app.refresh_sessions, ui).result(timeout=30)
    menu.refresh()
    infos = app.list_sessions(ui)
    assert infos[0].here and infos[0].n_items == len(ui.session.items())
    assert len(infos) == 4, [(i.label, i.n_items) for i in infos]
    assert token_c in [i.token for i in infos]
    page.get_by_text("Sessions", exact=True).click()
    shot(page, "sessions-menu")
    # rename this session (journaled, undoable) and a closed one (its file)
    ui.run(app.rename_session, ui, infos[0].token, "maglev study").result(timeout=30)
    assert ui.session.name == "maglev study"
    ui.run(app.rename_session, ui, token_c, "third tab").result(timeout=30)
    assert [i.label for i in app.list_sessions(ui) if i.token == token_c] == ["third tab"]
    # duplicate this one: a new session in the list, with this one's items
    n_items = len(ui.session.items())
    ui.run(app.duplicate_session, ui, infos[0].token).result(timeout=30)
    copy = next(i for i in app.list_sessions(ui) if i.label == "copy of maglev study")
    assert copy.n_items == n_items and not copy.here
    # open the copy in this tab with the menu's button; a reload then keeps the copy
    choose(page, menu, copy.token)
    page.get_by_role("button", name="open", exact=True).click()
    # done once the tab holds the copy's token (its sessionStorage) and the status says so
    wait_for(lambda: any("opened session" in m for m in ui.actions.messages), 30, what="the copy to open")
    assert app.token_of(ui.client.client_id) == copy.token
    assert ui.session.name == "copy of maglev study"
    ui = reload(server, page, ui)
    assert ui.session.name == "copy of maglev study" and app.token_of(ui.client.client_id) == copy.token
    # delete the original: it asks first (viser modal), then it is gone from the list and the disk
    menu = ui.sidebar.sessions
    directory = app.tokens.directory(infos[0].token)
    assert os.path.isdir(directory)
    page.get_by_text("Sessions", exact=True).click()   # the folder opens (closed again after the reload)
    choose(page, menu, infos[0].token)
    page.get_by_role("button", name="delete …").click()   # Playwright waits until the unfolded button is still
    wait_for(lambda: page.get_by_role("button", name="delete session").count() > 0, 60, what="the confirmation")
    shot(page, "sessions-delete-confirm")
    assert os.path.isdir(directory)                    # nothing deleted before the confirmation
    page.get_by_role("button", name="delete session").click()
    wait_for(lambda: not os.path.isdir(directory), 30, what="the session directory to go")
    assert infos[0].token not in [i.token for i in app.list_sessions(ui)]


def test_undo_button_after_a_drop_on_the_bin(desk):
    from app import layout as L

    page, ui = desk.page, desk.ui      # the desk drawn, every icon where the camera shows it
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
    # Ctrl+Shift+Z redoes (viser's command-palette hotkey), Ctrl+Z undoes again: the keys go to the
    # page, not to the button that has the focus since the click
    page.evaluate("() => document.activeElement && document.activeElement.blur()")
    page.wait_for_function("() => !document.activeElement || document.activeElement === document.body")
    page.keyboard.press("Control+Shift+Z")
    wait_for(lambda: item.id not in [it.id for it in s.items()], 30, what="the redo by hotkey")
    page.keyboard.press("Control+Z")
    wait_for(lambda: item.id in [it.id for it in s.items()], 30, what="the undo by hotkey")
    assert s.to_bytes() == before
    shot(page, "after-undo")
