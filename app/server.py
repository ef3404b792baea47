"""The identboard server: one ViserServer, one session per browser tab.

``serve()`` is what the ``identboard`` command runs. Per-tab state is built in
``on_client_connect`` (``client.gui`` / ``client.scene``); ``server.gui`` holds nothing per user.
Each tab's session is tied to a token kept in the browser (see :mod:`app.tokens`) and autosaved
to its own directory, so a reload or a server restart restores it.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time
from typing import TYPE_CHECKING, Literal, overload

from engines.data import DataError
from figures.plotly_compat import share_key_paths

from . import layout as L
from .faults import configure_server_log, cosmetic, report_fault
from .sessions import SessionsMixin
from .jobs import limit_malloc_arenas, trim_memory
from .viser_compat import share_image_encodings, share_prop_hints
from .tokens import (ACK_PREFIX, HELLO_PREFIX, HELLO_TIMEOUT, SESSION_PREFIX, TokenRegistry, hello_html, new_token,
                     parse_hello, tab_html)

if TYPE_CHECKING:  # names for the annotations only (viser is imported when the server starts)
    import viser

    from boards.session import Session

    from .client import ClientUI

DEFAULT_SESSIONS_DIR = os.path.join("~", ".identboard", "sessions")


class IdentboardApp(SessionsMixin):
    """The application on a running ViserServer.

    Parameters
    ----------
    server : viser.ViserServer
    session_file : str, optional
        Session (.idb) preloaded into every new tab instead of the demo session.
    sessions_dir : str, optional
        Where the per-tab sessions are autosaved (default ``~/.identboard/sessions``).
    """

    def __init__(self, server: viser.ViserServer, session_file: str | None = None, sessions_dir: str | None = None,
                 dask: str | None = None, workers: int | None = None) -> None:
        from boards.session import Session

        from .batch import Batch

        # where the tabs' engine work and order scans run (--dask ADDRESS, else a pool of --workers N)
        self.batch = Batch(dask, workers=workers)
        self.server = server
        self.session_file = session_file
        if session_file is not None:
            Session.load(session_file)  # fail at start-up, not in every tab, for a bad file
        self.tokens = TokenRegistry(sessions_dir or DEFAULT_SESSIONS_DIR)
        self.clients: dict[int, ClientUI] = {}     # client id -> ClientUI
        self._tokens_of: dict[int, str] = {}       # client id -> token
        self._known: dict[int, list[str]] = {}     # client id -> this browser's other session tokens
        self._connecting: set[int] = set()         # client ids waiting for their tab's hello
        self._lock = threading.Lock()
        server.gui.configure_theme(show_share_button=False)
        share_image_encodings()   # the tabs' icons are encoded once per content, not once per tab
        share_prop_hints()        # and viser's handles evaluate their type hints once per class
        share_key_paths()         # plotly parses each property path once
        pos, look, fov = L.camera_for()
        cam = server.initial_camera
        cam.position, cam.look_at, cam.up = pos, look, (0.0, 1.0, 0.0)
        try:
            import numpy as np

            cam.fov = float(np.radians(fov))
        except Exception:
            cosmetic("initial camera fov")
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)

    # -- sessions ------------------------------------------------------------------------------
    def new_session(self) -> Session:
        """The session a new tab starts with: the --session file, else the demo session."""
        from boards.session import Session

        if self.session_file is not None:
            return Session.load(self.session_file)
        return Session.demo()

    def session_for(self, token: str) -> tuple[Session, bool, str]:
        """Restore the tab's autosaved session or start a new one; autosave from now on."""
        from boards.session import Session

        directory = self.tokens.directory(token)
        restored = os.path.isfile(os.path.join(directory, "session.idb"))
        try:
            s = Session.restore(directory) if restored else self.new_session()
        except DataError as e:  # damaged autosave: keep it aside, start fresh
            print(f"identboard: autosaved session unreadable ({e}); starting a new one", file=sys.stderr)
            try:
                os.replace(os.path.join(directory, "session.idb"),
                           os.path.join(directory, f"session.damaged.{int(time.time())}.idb"))
            except OSError:
                pass
            s, restored = self.new_session(), False
        s.enable_autosave(directory)
        return s, restored, directory

    # -- clients ---------------------------------------------------------------------------------
    def _hello(self, client: viser.ClientHandle, timeout: float | None = None) -> tuple[str | None, list[str]] | None:
        """Ask the tab (see :mod:`app.tokens`) for its own token and this browser's sessions.

        Returns (tab token or None, session tokens), or None when no answer came within
        ``timeout`` seconds (None: as long as the client is connected). A tab in the background
        renders nothing, so it answers once it is shown (after a server restart, a background tab
        gets its session when the user comes back to it). RuntimeError when the client went away
        or the browser blocks local storage."""
        nonce = new_token()
        key = HELLO_PREFIX + nonce
        handle = client.gui.add_html(hello_html(nonce), order=-1e6)
        t0 = time.monotonic()
        pause, told = 0.05, False
        try:
            while True:
                text = client.local_storage.get_item(key, timeout=30.0)
                if text is not None:
                    break
                waited = time.monotonic() - t0
                if timeout is not None and waited >= timeout:
                    return None
                if waited > HELLO_TIMEOUT and not told:
                    told = True
                    print(f"identboard: client {client.client_id} has not answered for {HELLO_TIMEOUT:.0f} s "
                          "(a tab in the background?): its session starts once it does", file=sys.stderr)
                time.sleep(pause)
                pause = min(2.0, pause * 1.5)  # a hidden tab may take hours: poll ever more slowly
        except TimeoutError:
            return None
        finally:
            try:
                handle.remove()
            except Exception:
                cosmetic("remove the tab's script")
        client.local_storage.remove_item(key)
        return parse_hello(text)

    def _tell_tab(self, client: viser.ClientHandle, token: str) -> bool:
        """Make ``token`` the tab's own (its sessionStorage), so that a reload comes back to it;
        True once the tab acknowledged it."""
        nonce = new_token()
        handle = client.gui.add_html(tab_html(token, nonce), order=-1e6)
        try:
            deadline = time.monotonic() + HELLO_TIMEOUT
            while time.monotonic() < deadline:
                if client.local_storage.get_item(ACK_PREFIX + nonce, timeout=5.0) is not None:
                    client.local_storage.remove_item(ACK_PREFIX + nonce)
                    return True
                time.sleep(0.05)
        except (TimeoutError, RuntimeError):  # the tab went away
            pass
        finally:
            try:
                handle.remove()
            except Exception:
                cosmetic("remove the tab's script")
        return False

    def browser_sessions(self, client_id: int) -> list[str]:
        """This browser's session tokens as the tab last reported them (plus those made since)."""
        with self._lock:
            return list(self._known.get(client_id, []))

    def _remember(self, client_id: int, token: str, client: viser.ClientHandle | None = None) -> None:
        with self._lock:
            known = self._known.setdefault(client_id, [])
            if token not in known:
                known.insert(0, token)
        if client is not None:
            client.local_storage.set_item(SESSION_PREFIX + token, "1")

    def _connect(self, client: viser.ClientHandle) -> None:
        # the tab's hello may take long (a tab in the background answers once shown): wait for it on
        # a thread of our own, not in viser's shared pool
        with self._lock:
            self._connecting.add(client.client_id)
        threading.Thread(target=self._start_tab, args=(client,), daemon=True,
                         name=f"identboard-connect{client.client_id}").start()

    def _start_tab(self, client: viser.ClientHandle) -> None:
        from .client import ClientUI

        try:
            try:
                hello = self._hello(client)
            except RuntimeError:  # the tab went away, or its browser blocks local storage
                hello = None
            with self._lock:
                if client.client_id not in self._connecting:  # disconnected meanwhile
                    return
            tab, known = hello if hello is not None else (None, [])
            token, own = self.tokens.claim(tab)
            if tab is not None and not own:
                print("identboard: a tab came with a token another tab holds (a duplicated tab?): "
                      "it gets a new session", file=sys.stderr)
            with self._lock:
                self._tokens_of[client.client_id] = token
                self._known[client.client_id] = [t for t in known if t != token]
            self._remember(client.client_id, token, client)
            if hello is not None and not self._tell_tab(client, token):
                print(f"identboard: client {client.client_id} did not confirm its token: a reload of it "
                      "may start a new session", file=sys.stderr)
            session, restored, directory = self.session_for(token)
            session.compute = self.batch.compute   # the tab's engine calls go to the server's pool
            # the tab's desk and side panel (a few hundred messages) go to the browser as one batch:
            # one wake-up of the event loop instead of one per message (measured: the largest
            # single cost of a connect)
            with client.atomic():
                ui = ClientUI(client, session, autosave_dir=directory, session_factory=self.new_session, app=self)
            ui.actions.batch_executor = self.batch
            with self._lock:
                gone = client.client_id not in self._tokens_of
                self.clients[client.client_id] = ui
            if gone:  # disconnected while we were building
                self._disconnect(client)
                return
            ui.actions._status("session restored" if restored else "new session (demo)")
            ui.sidebar.refresh()
        except Exception as e:
            text = report_fault(e, unchanged=None, where="starting a tab's session")
            try:
                client.add_notification("identboard could not start your session",
                                        f"{text}; reload the page to try again", color="red")
            except Exception:
                cosmetic("notification")
        finally:
            with self._lock:
                self._connecting.discard(client.client_id)

    def token_of(self, client_id: int) -> str | None:
        with self._lock:
            return self._tokens_of.get(client_id)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            ui = self.clients.pop(client.client_id, None)
            token = self._tokens_of.pop(client.client_id, None)
            self._known.pop(client.client_id, None)
            self._connecting.discard(client.client_id)
        if ui is not None:
            ui.close()
            # a reload reconnects at once and reads the autosave: it must hold every change
            ui.session.flush_autosave(timeout=60)
        if token is not None:
            self.tokens.release(token)
        if ui is not None:
            # the tab's pages (its widgets' messages, its redraws' garbage) go back to the system;
            # without it the server's RSS stays at its peak after a class leaves
            trim_memory()

    def flush(self, timeout: float = 60) -> None:
        """Write every tab's pending autosave (on shutdown)."""
        with self._lock:
            uis = list(self.clients.values())
        for ui in uis:
            ui.session.flush_autosave(timeout=timeout)


@overload
def serve(host: str = ..., port: int = ..., session_file: str | None = ..., sessions_dir: str | None = ...,
          block: Literal[True] = ..., dask: str | None = ..., workers: int | None = ...) -> int: ...
@overload
def serve(host: str = ..., port: int = ..., session_file: str | None = ..., sessions_dir: str | None = ...,
          *, block: Literal[False], dask: str | None = ...,
          workers: int | None = ...) -> int | tuple[viser.ViserServer, IdentboardApp]: ...


def serve(host: str = "127.0.0.1", port: int = 8080, session_file: str | None = None, sessions_dir: str | None = None,
          block: bool = True, dask: str | None = None,
          workers: int | None = None) -> int | tuple[viser.ViserServer, IdentboardApp]:
    """Start identboard; with ``block=False`` return the running ``(server, app)``.

    ``dask``: address of a Dask scheduler for every tab's engine work and the order scans;
    ``workers``: processes of the local pool otherwise (0: all in the server process; None, for
    a program embedding the app: actions in this process, scans on a pool; the ``identboard``
    command passes one per core). :mod:`app.batch`.
    """
    import viser

    if block:
        # the identboard command owns its process: few malloc arenas for its many threads (measured:
        # an arena per thread was about half of a tab's memory; app.jobs). Before viser's threads start.
        limit_malloc_arenas()
    configure_server_log()  # internal errors (app.faults) go to stderr with their id and traceback
    server = viser.ViserServer(host=host, port=port, verbose=False)
    try:
        app = IdentboardApp(server, session_file=session_file, sessions_dir=sessions_dir, dask=dask, workers=workers)
    except DataError as e:
        server.stop()
        print(f"identboard: {e}", file=sys.stderr)
        return 2
    shown = "localhost" if host in ("127.0.0.1", "::1") else host
    print(f"identboard serving on http://{shown}:{server.get_port()}", flush=True)
    if not block:
        return server, app

    def _terminate(_signum: int, _frame: object) -> None:  # a service manager's stop: write pending autosaves, then exit
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, _terminate)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        app.flush()
        server.stop()
        app.batch.shutdown()
    return 0
