"""One browser tab: its session, its desk, its side panel and tool panels.

Everything here is per client (``client.gui`` / ``client.scene``); nothing lives in
``server.gui``. Callbacks stay thin: they hand one :class:`app.actions.Actions` call to this
client's own job queue (:class:`app.jobs.TabJobs`, on a pool of threads shared by the tabs), so long work (PEM, SK iterations, robust search) never blocks the
event loop or viser's shared thread pool, actions of one user run in order, and other users
are not delayed.
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import threading
from typing import TYPE_CHECKING, Any, Callable

from engines.data import DataError

from .actions import Actions
from .desk import Desk
from .faults import cosmetic, is_refusal, report_fault
from .jobs import TabJobs
from .viser_compat import guard_uploads, handle_uuid

if TYPE_CHECKING:  # names for the annotations only
    import viser

    from boards.session import Session

    from .panel_base import ToolPanel
    from .server import IdentboardApp
    from .types import Widget


class ClientUI:
    def __init__(self, client: viser.ClientHandle, session: Session, autosave_dir: str | None = None,
                 session_factory: Callable[[], Session] | None = None, app: IdentboardApp | None = None) -> None:
        self.client = client
        self.app = app                 # the IdentboardApp (sessions menu), None in tests without a server
        self.actions = Actions(session, session_factory=session_factory, autosave_dir=autosave_dir)
        self.actions.on_replace.append(self._session_replaced)
        # this tab's actions, in order, on the threads shared by the tabs (a thread per tab cost
        # a malloc arena per tab: app.jobs)
        self.jobs = TabJobs()
        self.closed = False
        # what the last redraw showed (see _stamp): a job's closing redraw is skipped when its
        # session change was drawn already (it was drawn twice: on the change, and at the end)
        self._drawn: tuple[Any, ...] | None = None
        self.panels: dict[str, ToolPanel] = {}
        self._panel_lock = threading.RLock()
        from .sidebar import Sidebar

        self.desk = Desk(client, session, on_select=self._desk_select, on_drop=self._desk_drop,
                         on_background=self._desk_background)
        self.desk.set_camera()
        self.sidebar = Sidebar(self)
        self._listen(session)
        self._guard_uploads()

    # -- upload limits ------------------------------------------------------------------------------
    def upload_limit(self, button_uuid: str | None) -> int:
        """Largest upload accepted by an upload button (bytes): a data/model file or a session file."""
        from boards.io import MAX_FILE_BYTES
        from boards.session import MAX_SESSION_BYTES

        load = getattr(self.sidebar, "load", None)
        return MAX_SESSION_BYTES if load is not None and handle_uuid(load) == button_uuid else MAX_FILE_BYTES

    def _guard_uploads(self) -> None:
        """Refuse an oversized upload while it arrives, not once it is all in memory
        (:func:`app.viser_compat.guard_uploads`): the user gets a notification, the session is not
        touched."""
        def refused(filename: str, size: int, limit: int) -> None:
            self.notify("File refused", f"{filename!r} is {size / 2**20:.1f} MB; at most {limit / 2**20:.0f} MB "
                        "are accepted (nothing was imported)", error=True)

        guard_uploads(self.client, self.upload_limit, refused)

    # -- session plumbing ----------------------------------------------------------------------------
    @property
    def session(self) -> Session:
        return self.actions.session

    def _listen(self, session: Session) -> None:
        if self._on_change not in session.listeners:
            session.listeners.append(self._on_change)

    def _on_change(self, session: Session) -> None:
        if session is not self.session or self.closed:
            return
        self.refresh()

    def _session_replaced(self, new: Session) -> None:
        self._listen(new)
        self.desk.session = new
        self.refresh()

    def _stamp(self) -> tuple[Any, ...]:
        """What a redraw depends on besides the widgets' own state: the session and its version,
        and the status line's messages."""
        return (id(self.session), self.session.version, tuple(self.actions.messages)[-4:])

    def refresh(self, unless_drawn: bool = False) -> None:
        """Redraw desk and side panel; with ``unless_drawn``, only if the session or the status
        changed since the last redraw (a job's closing redraw after a change that was drawn as it
        happened). The redraw's messages go to the browser as one batch (``client.atomic()``: one
        wake-up of the event loop instead of one per message)."""
        if self.closed:
            return
        stamp = self._stamp()
        if unless_drawn and stamp == self._drawn:
            return
        self._drawn = stamp
        try:
            with self.client.atomic():
                self.desk.refresh()
                self.sidebar.refresh()
                for p in list(self.panels.values()):
                    if hasattr(p, "refresh"):
                        # under the panel's lock: a close clicked meanwhile (on viser's thread) waits
                        # for this refresh instead of removing the widgets it writes to
                        with getattr(p, "lock", None) or contextlib.nullcontext():
                            p.refresh()
        except Exception as e:  # a redraw must never kill the worker; it changes no session
            self.fault(e, "Redraw")

    # -- running actions -------------------------------------------------------------------------------
    def notify(self, title: str, body: str, error: bool = False) -> None:
        if self.closed:
            return
        try:
            self.client.add_notification(title, body, color="red" if error else "teal",
                                         auto_close_seconds=None if error else 4.0)
        except Exception:  # the tab went away
            cosmetic("notification")

    def fault(self, exc: BaseException, title: str = "", unchanged: bool | None = True,
              fields: dict[str, str] | None = None) -> str:
        """Tell the user about an exception (the app's one fault path, :mod:`app.faults`).

        A refusal (DataError) shows its message under ``title``; anything else is an internal
        error: the notification gives its id, the server log its traceback. Returns the text.
        """
        text = report_fault(exc, fields=fields, unchanged=unchanged, where=title)
        refusal = is_refusal(exc)
        self.actions._status(f"error: {text}" if refusal else text)
        self.notify((title or "Not possible") if refusal else "Internal error", text, error=True)
        return text

    def run(self, fn: Callable[..., Any], *args: Any, title: str = "", progress_bar: Widget | None = None,
            on_done: Callable[[Any], object] | None = None, **kw: Any) -> cf.Future[Any] | None:
        """Run one action on this client's worker; errors become notifications.

        ``progress_bar`` (a viser progress bar handle) is shown while the action runs and fed by
        the engines' ``progress(fraction, message)`` callback.
        """
        def progress(frac: float, msg: str = "") -> None:
            if progress_bar is not None:
                try:
                    progress_bar.value = float(max(0.0, min(1.0, frac))) * 100.0
                except Exception:
                    cosmetic("progress bar")
            if msg and hasattr(self.sidebar, "set_progress_text"):
                self.sidebar.set_progress_text(msg)

        def job() -> Any:
            if progress_bar is not None:
                progress_bar.value = 0.0
                progress_bar.visible = True
            # the session before the job: an internal error says truly whether it is unchanged
            s0, v0 = self.session, self.session.version

            def unchanged() -> bool:
                return self.session is s0 and s0.version == v0
            try:
                if progress_bar is not None:
                    kw["progress"] = progress
                result = fn(*args, **kw)
            except Exception as e:  # a refusal, or a bug: tell the user, keep the server alive
                self.fault(e, title, unchanged=unchanged())
                self.sidebar.refresh()
                return None
            finally:
                if progress_bar is not None:
                    progress_bar.value = 100.0
            if isinstance(result, str) and result:
                self.notify(title or "Done", result)
            self.refresh(unless_drawn=True)
            if on_done is not None:
                try:
                    with self.client.atomic():  # e.g. a tool panel built: its widgets in one batch
                        on_done(result)
                except Exception as e:
                    self.fault(e, title, unchanged=unchanged())
            return result

        if self.closed:
            return None
        return self.jobs.submit(job)

    def confirm(self, heading: str, body: str, ok_label: str, fn: Callable[..., Any], *args: Any,
                **kw: Any) -> Widget | None:
        """A viser modal asking to confirm; ``ok_label`` runs ``fn(*args, **kw)`` like :meth:`run`."""
        if self.closed:
            return None
        gui = self.client.gui
        modal = gui.add_modal(heading)
        with modal:
            gui.add_markdown(body)
            ok = gui.add_button(ok_label, color="red")
            cancel = gui.add_button("cancel")

        @ok.on_click
        def _(_e: Any) -> None:
            modal.close()
            self.run(fn, *args, **kw)

        cancel.on_click(lambda _e: modal.close())
        self.modal = modal  # the open confirmation (tests)
        return modal

    # -- desk gestures -------------------------------------------------------------------------------------
    def _desk_select(self, item_id: str, add: bool) -> None:
        self.run(self._select_and_show, item_id, add)

    def _select_and_show(self, item_id: str, add: bool) -> None:
        item = self.actions.select(item_id, add)
        self.sidebar.show_info(item)

    def _desk_background(self) -> None:
        self.run(self.actions.clear_selection)

    def _desk_drop(self, item_id: str, zone: str) -> None:
        if zone == "bin":  # the icon snaps back; it goes once confirmed (and can be undone)
            try:
                name = self.session.find(item_id).name
            except DataError:
                return
            self.confirm(f"Delete '{name}'?", f"**{name}** goes in the bin. Undo (Ctrl+Z) brings it back.",
                         "delete", self.actions.drop, item_id, "bin", title="Drop")
            return
        self.run(self.actions.drop, item_id, zone, title="Drop", on_done=lambda msg: self._after_drop(item_id, zone))

    def _after_drop(self, item_id: str, zone: str) -> None:
        if zone in ("closid", "freqid", "orttool", "robust", "experiment"):
            self.open_tool(zone, item_id)
        elif zone == "evaluate":
            self.open_tool("evaluate", item_id)

    # -- tool panels ------------------------------------------------------------------------------------------
    def open_tool(self, name: str, item_id: str | None = None) -> ToolPanel:
        from . import (panel_closid, panel_eval, panel_experiment, panel_freqid, panel_openloop, panel_orttool,
                       panel_robust)

        classes: dict[str, type[ToolPanel]] = {
            "closid": panel_closid.ClosidPanel, "freqid": panel_freqid.FreqidPanel,
            "orttool": panel_orttool.OrttoolPanel, "robust": panel_robust.RobustPanel,
            "evaluate": panel_eval.EvaluationPanel, "openloop": panel_openloop.OpenLoopPanel,
            "experiment": panel_experiment.ExperimentPanel}
        with self._panel_lock:
            p = self.panels.get(name)
            if p is None:
                p = classes[name](self)
                p.show(item_id)
                self.panels[name] = p  # registered once built: refresh() may use it from now on
            else:
                p.show(item_id)
        self.desk.probe_canvas()  # the panel docks and narrows the canvas
        return p

    def close_tool(self, name: str) -> None:
        # under the lock: a "close" clicked while open_tool is still building the panel waits for
        # it to be registered instead of finding nothing to close (seen under load)
        with self._panel_lock:
            p = self.panels.pop(name, None)
        if p is not None:
            p.close()
            self.desk.probe_canvas()

    def close(self) -> None:
        self.closed = True
        self.desk.closed = True
        try:
            self.session.listeners.remove(self._on_change)
        except ValueError:
            pass
        self.jobs.shutdown(wait=False, cancel_futures=True)
