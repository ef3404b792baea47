"""This browser's sessions (the side panel's "Sessions" folder), and undo/redo in the side panel.

:class:`SessionsMixin` (on :class:`app.server.IdentboardApp`) lists the sessions whose tokens this
browser holds (see :mod:`app.tokens`) and opens, renames, duplicates, deletes or starts one for a
tab. :class:`SessionsMenu` is the folder's widgets and the undo/redo buttons and hotkeys
(Ctrl+Z, Ctrl+Shift+Z: viser's command palette ``add_command`` with a hotkey). Callbacks stay
thin: each is one call on the client's worker (:meth:`app.client.ClientUI.run`).
"""
from __future__ import annotations

import dataclasses
import json
import os
import shutil
import threading
import time
import zipfile
from concurrent.futures import Future
from typing import TYPE_CHECKING, Any, Callable

import viser

from engines.data import DataError

from .faults import cosmetic
from .tokens import SESSION_PREFIX, new_token

if TYPE_CHECKING:  # names for the annotations only
    from boards.session import Session

    from .client import ClientUI
    from .server import IdentboardApp
    from .tokens import TokenRegistry
    from .types import Gui, Widget

_META_CACHE: dict[str, tuple[tuple[int, int], tuple[str, int]]] = {}   # path -> ((mtime_ns, size), (name, n_items))
_META_LOCK = threading.Lock()


@dataclasses.dataclass
class SessionInfo:
    token: str
    name: str
    changed: float | None      # time of the last change (autosave file's mtime), None if unknown
    n_items: int
    here: bool                 # the session of the asking tab
    elsewhere: bool            # open in another tab

    @property
    def label(self) -> str:
        return self.name or "unnamed session"

    @property
    def when(self) -> str:
        return "—" if self.changed is None else time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(self.changed))


def session_meta(path: str) -> tuple[str, int] | None:
    """(name, number of items) of a session file, from its session.json only (arrays are not read);
    None for a missing or unreadable file. Cached by modification time and size."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    key = (st.st_mtime_ns, st.st_size)
    with _META_LOCK:
        hit = _META_CACHE.get(path)
        if hit is not None and hit[0] == key:
            return hit[1]
    try:
        with zipfile.ZipFile(path) as zf:
            doc = json.loads(zf.read("session.json").decode("utf-8"))
        meta = (str(doc.get("name", "")), len(doc.get("items", [])))
    except (OSError, zipfile.BadZipFile, KeyError, ValueError, AttributeError):
        return None
    with _META_LOCK:
        _META_CACHE[path] = (key, meta)
    return meta


def _session_file(directory: str) -> str:
    from boards.session import AUTOSAVE_NAME

    return os.path.join(directory, AUTOSAVE_NAME)


if TYPE_CHECKING:
    _app: IdentboardApp  # only its members' types are read (below); never a value

    class AppHost:
        """What :class:`SessionsMixin` uses of :class:`app.server.IdentboardApp`.

        For the type checker only (at run time the mixin derives from ``object``), as
        :class:`boards.board.SessionHost` for the session's mixins: each method is the app's own bound
        method, so its signature is written once, in app.server; the data attributes are declared
        with their types, which the app's assignments must match.
        """

        tokens: TokenRegistry
        _lock: threading.Lock
        _tokens_of: dict[int, str]
        _known: dict[int, list[str]]

        def __init__(self) -> None:
            self.token_of = _app.token_of
            self.browser_sessions = _app.browser_sessions
            self.session_for = _app.session_for
            self._hello = _app._hello
            self._remember = _app._remember
            self._tell_tab = _app._tell_tab
else:
    AppHost = object


class SessionsMixin(AppHost):
    """Session management for the tabs of :class:`app.server.IdentboardApp`."""

    def list_sessions(self, ui: ClientUI) -> list[SessionInfo]:
        """This browser's sessions, the tab's own first, then by last change (newest first)."""
        cid = ui.client.client_id
        mine = self.token_of(cid)
        out: list[SessionInfo] = []
        for t in [mine] + [t for t in self.browser_sessions(cid) if t != mine]:
            if t is None:
                continue
            path = _session_file(self.tokens.directory(t))
            if t == mine:
                s = ui.session
                try:
                    changed = os.path.getmtime(path)
                except OSError:
                    changed = None
                out.append(SessionInfo(t, s.name, changed, len(s.items()), True, False))
                continue
            meta = session_meta(path)
            if meta is None:
                continue
            out.append(SessionInfo(t, meta[0], os.path.getmtime(path), meta[1], False, self.tokens.in_use(t)))
        return out[:1] + sorted(out[1:], key=lambda i: -(i.changed or 0))

    def refresh_sessions(self, ui: ClientUI) -> None:
        """Ask the tab again for this browser's sessions (other tabs may have made some)."""
        hello = self._hello(ui.client, timeout=3.0)
        if hello is not None:
            cid = ui.client.client_id
            mine = self.token_of(cid)
            with self._lock:
                known = self._known.setdefault(cid, [])
                known[:] = [t for t in hello[1] if t != mine] + [t for t in known if t not in hello[1] and t != mine]

    def _switch(self, ui: ClientUI, token: str) -> bool:
        """Open the session ``token`` (already acquired) in the tab ``ui``."""
        try:
            session, restored, directory = self.session_for(token)
        except BaseException:
            self.tokens.release(token)
            raise
        cid = ui.client.client_id
        ui.actions._replace(session, autosave_dir=directory)
        with self._lock:
            old = self._tokens_of.get(cid)
            self._tokens_of[cid] = token
            known = self._known.setdefault(cid, [])
            known[:] = ([old] if old else []) + [t for t in known if t not in (old, token)]
        if old is not None:
            self.tokens.release(old)
        self._remember(cid, token, ui.client)
        self._tell_tab(ui.client, token)
        return restored

    def open_session(self, ui: ClientUI, token: str) -> str:
        if token == self.token_of(ui.client.client_id):
            return "this session is already open here"
        if not self.tokens.acquire(token):
            raise DataError("that session is open in another tab: switch to that tab (or close it first)")
        self._switch(ui, token)
        return ui.actions._status(f"opened session '{ui.session.name or 'unnamed session'}'")

    def new_session_here(self, ui: ClientUI) -> str:
        token = new_token()
        self.tokens.acquire(token)
        self._switch(ui, token)
        return ui.actions._status("new session (demo)")

    def _edit_closed(self, token: str, edit: Callable[[Session], object]) -> None:
        """Load the closed session ``token``, ``edit(session)``, save it back (atomically)."""
        from boards.session import Session

        if not self.tokens.acquire(token):
            raise DataError("that session is open in another tab: change it there")
        try:
            path = _session_file(self.tokens.directory(token))
            s = Session.load(path)
            edit(s)
            s.save(path)
        finally:
            self.tokens.release(token)

    def rename_session(self, ui: ClientUI, token: str, name: str) -> str:
        if token == self.token_of(ui.client.client_id):
            ui.actions._call(ui.session.set_name, name)  # journaled and undoable
        else:
            self._edit_closed(token, lambda s: s.set_name(name))
        return ui.actions._status(f"session renamed to '{name.strip()}'")

    def duplicate_session(self, ui: ClientUI, token: str) -> str:
        """A copy of the session ``token`` (named "copy of …") as a new session of this browser."""
        from boards.session import Session

        if token == self.token_of(ui.client.client_id):
            with ui.actions.lock:
                s = Session.from_bytes(ui.session.to_bytes())
        else:  # a closed session, or one open in another tab (its autosave is at most a write behind)
            s = Session.load(_session_file(self.tokens.directory(token)))
        s.set_name(f"copy of {s.name or 'unnamed session'}"[:200])
        new = new_token()
        d = self.tokens.directory(new)
        os.makedirs(d, exist_ok=True)
        s.save(_session_file(d))
        self._remember(ui.client.client_id, new, ui.client)
        return ui.actions._status(f"duplicated as '{s.name}' (in the sessions list)")

    def delete_session(self, ui: ClientUI, token: str) -> str:
        """Delete the session ``token`` (its autosave directory); this tab's own gives it a new demo."""
        cid = ui.client.client_id
        if token == self.token_of(cid):
            self.new_session_here(ui)
        elif self.tokens.in_use(token):
            raise DataError("that session is open in another tab: close that tab first")
        if not self.tokens.acquire(token):
            raise DataError("that session is open in another tab: close that tab first")
        try:
            shutil.rmtree(self.tokens.directory(token), ignore_errors=True)
        finally:
            self.tokens.release(token)
        with self._lock:
            known = self._known.setdefault(cid, [])
            known[:] = [t for t in known if t != token]
        ui.client.local_storage.remove_item(SESSION_PREFIX + token)
        return ui.actions._status("session deleted")


def _set(handle: Any, prop: str, value: object) -> None:
    if getattr(handle, prop) != value:
        setattr(handle, prop, value)


class SessionsMenu:
    """The undo/redo buttons (and hotkeys) and the "Sessions" folder of one tab's side panel."""

    def __init__(self, ui: ClientUI, gui: Gui) -> None:
        self.ui = ui
        self._choices: dict[str, str] = {}       # dropdown label -> token
        with gui.add_folder("Undo"):
            self.undo_btn = gui.add_button("undo", icon=viser.Icon.ARROW_BACK_UP, disabled=True,
                                           hint="Ctrl+Z: take back the last change")
            self.redo_btn = gui.add_button("redo", icon=viser.Icon.ARROW_FORWARD_UP, disabled=True,
                                           hint="Ctrl+Shift+Z: do the undone change again")
        try:  # viser's command palette: the hotkeys work wherever the page has the focus
            self.undo_cmd = gui.add_command("Undo", description="take back the last change", hotkey="Z",
                                            modifier="cmd/ctrl", icon=viser.Icon.ARROW_BACK_UP)
            self.redo_cmd = gui.add_command("Redo", description="do the undone change again", hotkey="Z",
                                            modifier="cmd/ctrl+shift", icon=viser.Icon.ARROW_FORWARD_UP)
        except Exception:  # a stand-in client without a command palette
            cosmetic("command palette")
            self.undo_cmd = self.redo_cmd = None
        with gui.add_folder("Sessions", expand_by_default=False):
            self.table = gui.add_markdown("")
            self.choice = gui.add_dropdown("session", ["(this session)"], initial_value="(this session)")
            self.new_name = gui.add_text("new name", "")
            self.open_btn = gui.add_button("open", icon=viser.Icon.FOLDER_OPEN)
            self.rename_btn = gui.add_button("rename", icon=viser.Icon.PENCIL)
            self.dup_btn = gui.add_button("duplicate", icon=viser.Icon.COPY)
            self.delete_btn = gui.add_button("delete …", icon=viser.Icon.TRASH, color="red")
            self.new_btn = gui.add_button("new session (demo)", icon=viser.Icon.PLUS)
            self.refresh_btn = gui.add_button("refresh list", icon=viser.Icon.REFRESH)
        self._wire()

    @property
    def app(self) -> IdentboardApp | None:
        return self.ui.app

    def _the_app(self) -> IdentboardApp:
        """The app behind the buttons (None only for a tab built without a server, in tests: a click
        there is an internal error)."""
        app = self.app
        assert app is not None, "the sessions menu of a tab without a server"
        return app

    def chosen(self) -> str | None:
        return self._choices.get(self.choice.value)

    def _wire(self) -> None:
        ui = self.ui
        undo = lambda _e: ui.run(ui.actions.undo, title="Undo")  # noqa: E731
        redo = lambda _e: ui.run(ui.actions.redo, title="Redo")  # noqa: E731
        self.undo_btn.on_click(undo)
        self.redo_btn.on_click(redo)
        if self.undo_cmd is not None:
            self.undo_cmd.on_trigger(undo)
            self.redo_cmd.on_trigger(redo)

        def on(btn: Widget, fn: Callable[[Any], object], title: str, **kw: Any) -> None:
            btn.on_click(lambda _e: self._run(fn, title, **kw))

        on(self.open_btn, lambda t: self._the_app().open_session(ui, t), "Open session")
        on(self.rename_btn, lambda t: self._the_app().rename_session(ui, t, self.new_name.value), "Rename session")
        on(self.dup_btn, lambda t: self._the_app().duplicate_session(ui, t), "Duplicate session")
        on(self.new_btn, lambda _t: self._the_app().new_session_here(ui), "New session", need=False)
        on(self.refresh_btn, lambda _t: self._the_app().refresh_sessions(ui), "Sessions", need=False)

        @self.delete_btn.on_click
        def _(_e: object) -> None:
            token, label = self.chosen(), self.choice.value
            if token is None:
                ui.notify("Delete session", "choose a session first", error=True)
                return
            ui.confirm("Delete this session?", f"**{label}** and its autosave are deleted for good "
                       "(undo does not bring a deleted session back).", "delete session",
                       lambda: self._the_app().delete_session(ui, token), title="Delete session",
                       on_done=lambda _r: self.refresh())

    def _run(self, fn: Callable[[Any], object], title: str, need: bool = True) -> Future[Any] | None:
        """``fn(token)`` on the client's worker, for the session chosen (a str; with ``need=False`` it may
        be None, and ``fn`` ignores it)."""
        token = self.chosen()
        if need and token is None:
            self.ui.notify(title, "choose a session first", error=True)
            return None
        return self.ui.run(fn, token, title=title, on_done=lambda _r: self.refresh())

    def refresh(self) -> None:
        """Undo/redo labels, and the sessions table and chooser (cheap: cached file metadata)."""
        s = self.ui.session
        # the side panel redraws after every change: send only what differs
        _set(self.undo_btn, "disabled", not s.can_undo)
        _set(self.redo_btn, "disabled", not s.can_redo)
        _set(self.undo_btn, "label", f"undo {s.undo_label.replace('_', ' ')}" if s.can_undo else "undo")
        _set(self.redo_btn, "label", f"redo {s.redo_label.replace('_', ' ')}" if s.can_redo else "redo")
        if self.app is None:
            return
        infos = self.app.list_sessions(self.ui)
        rows = ["| | session | last change | items |", "|---|---|---|---|"]
        choices = {}
        for k, i in enumerate(infos, 1):
            mark = "▶" if i.here else ("(open in another tab)" if i.elsewhere else "")
            rows.append(f"| {mark} | {i.label} | {i.when} | {i.n_items} |")
            choices[f"{k}. {i.label} · {'this tab' if i.here else i.when[5:16]}"] = i.token
        _set(self.table, "content", "\n".join(rows))
        keep = self.choice.value if self.choice.value in choices else next(iter(choices), "(this session)")
        if list(choices) != list(self._choices):
            self.choice.options = list(choices) or ["(this session)"]
        self._choices = choices
        if self.choice.value != keep:
            self.choice.value = keep
