"""The side panel of one client (``client.gui``): selection and its buttons (the twins of the
desk's drags), import / export, the identification menu, the model-evaluation check boxes and
the status line."""
from __future__ import annotations

from concurrent.futures import Future
from typing import TYPE_CHECKING, Any, TypeAlias

import viser

from engines.data import DataError

from .faults import cosmetic
from figures import EVALUATION_VIEWS

if TYPE_CHECKING:  # names for the annotations only
    from boards.items import Item

    from .client import ClientUI
    from .types import Gui, Widget

PUT_INTO = {"working data": "working_data", "validation data": "validation_data",
            "current controller": "current_controller", "CLOSID identification": "closid",
            "FREQID curve fit": "freqid", "ORTTOOL basis fit": "orttool", "robust design": "robust",
            "experiment (the lab)": "experiment", "evaluation views": "evaluate", "bin": "bin", "its own board (copy)": "copy"}
IMPORT_KINDS = {"detect from file": None, "time data": "data", "frequency data": "frequency",
                "controller": "controller", "model": "model"}
#: what the side panel showed when a button was clicked: (item id of the info, its draw number,
#: the selection), see :meth:`Sidebar.shown`
Shown: TypeAlias = "tuple[str | None, int, tuple[str, ...]]"


class Sidebar:
    def __init__(self, ui: ClientUI) -> None:
        self.ui = ui
        gui: Gui = ui.client.gui  # Any: the widgets' `value` is set (app.types)
        self._info_id: str | None = None
        self._draw = 0                 # counts redraws of the info: a click remembers which one it saw
        self._shown_selection: tuple[str, ...] = ()     # the selection the panel counted at its last redraw
        gui.configure_theme(show_share_button=False, control_width="medium",
                            titlebar_content=None)
        try:  # dock the side panel: the canvas (the desk) keeps the rest of the window
            gui.main_panel.dock_right()
            gui.main_panel.set_width(370)
        except Exception:
            cosmetic("side panel dock")
        gui.add_markdown("**identboard** · identification for control — CLOSID · FREQID · ORTTOOL · robust RST")
        from .sessions import SessionsMenu

        self.sessions = SessionsMenu(ui, gui)  # undo/redo, and the "Sessions" folder

        with gui.add_folder("Selection"):
            self.info = gui.add_markdown("_Click an icon on the desk to select it and see its information._")
            self.put_into = gui.add_dropdown("put into", list(PUT_INTO), initial_value="working data")
            self.put_btn = gui.add_button("put selected into …", icon=viser.Icon.ARROW_RIGHT)
            self.name = gui.add_text("name", "")
            self.rename_btn = gui.add_button("rename", icon=viser.Icon.PENCIL)
            self.fmt = gui.add_dropdown("download as", ["mat", "npz", "csv", "theta", "theta_txt"], initial_value="mat")
            self.export_btn = gui.add_button("download item", icon=viser.Icon.DOWNLOAD)
            self.clear_btn = gui.add_button("clear selection", icon=viser.Icon.X)

        with gui.add_folder("Identification"):
            self.tool_btns = {
                "closid": gui.add_button("CLOSID closed-loop identification", icon=viser.Icon.REPEAT),
                "freqid": gui.add_button("FREQID frequency-response fit", icon=viser.Icon.WAVE_SINE),
                "orttool": gui.add_button("ORTTOOL orthonormal bases", icon=viser.Icon.GRID_DOTS),
                "robust": gui.add_button("robust RST design (9 steps)", icon=viser.Icon.SHIELD),
                "openloop": gui.add_button("open-loop identification (order scan)", icon=viser.Icon.CHART_DOTS),
                "experiment": gui.add_button("experiment: design, predict, run", icon=viser.Icon.FLASK),
            }

        with gui.add_folder("Model evaluation"):
            self.checks = {k: gui.add_checkbox(label, k in ("bode", "cl_poles")) for k, label in EVALUATION_VIEWS.items()}
            self.eval_btn = gui.add_button("show views of the selected models", icon=viser.Icon.CHART_LINE)

        with gui.add_folder("File", expand_by_default=False) as self.file_folder:
            self.import_kind = gui.add_dropdown("import as", list(IMPORT_KINDS), initial_value="detect from file")
            self.import_ts = gui.add_number(
                "Ts of imported data (s; 0 = from the file)", 0.0, min=0.0, step=0.001,
                hint="the sampling time of the next time-data file you import (then back to 0: from the file)")
            self.import_ts_f = gui.add_number(
                "Ts of imported frequency data (s; 0 = from the file)", 0.0, min=0.0, step=0.001,
                hint="the sampling time of the next frequency file you import (then back to 0: the file's own "
                     "time base, continuous time if it has none)")
            self.upload: Widget = None   # made by _make_upload
            self._make_upload(inside=True)
            self.lti_text = gui.add_text("[num; den] or [A B; C D]", "[0 0.5; 1 -0.9]", multiline=True)
            self.lti_form = gui.add_dropdown("form", ["[num; den]", "[A B; C D]", "THETA (SITB v4)"],
                                            initial_value="[num; den]")
            self.lti_n = gui.add_number("states (for [A B; C D])", 1, min=0, step=1)
            self.lti_ts = gui.add_number("Ts (s)", 1.0, min=0.0, step=0.001)
            self.lti_kind = gui.add_dropdown("put on", ["controller", "model"], initial_value="controller")
            self.lti_name = gui.add_text("name of the new item", "")
            self.lti_btn = gui.add_button("import LTI", icon=viser.Icon.MATH_FUNCTION)
            self.save_btn = gui.add_button("download session file (.idb)", icon=viser.Icon.DEVICE_FLOPPY)
            self.script_btn = gui.add_button("session as Python script", icon=viser.Icon.CODE)
            self.report_btn = gui.add_button("session report (HTML)", icon=viser.Icon.FILE_REPORT)
            self.load = gui.add_upload_button("load session file", icon=viser.Icon.FOLDER_OPEN, mime_type="*/*")
            self.reset_btn = gui.add_button("reset to demo session", icon=viser.Icon.REFRESH, color="red")

        with gui.add_folder("Status"):
            self.progress = gui.add_progress_bar(0.0, visible=False, animated=True)
            self.status = gui.add_markdown("ready")

        self._wire()
        self.refresh()

    # -- callbacks (thin: one action each, on the client's worker) ---------------------------------------
    def _wire(self) -> None:
        ui = self.ui

        # the selection-based buttons act on what the side panel showed when they were clicked
        # (see shown()); the job refuses if the panel or the selection changed before it ran
        self.put_btn.on_click(lambda _e: self.request_put(PUT_INTO[self.put_into.value]))
        self.rename_btn.on_click(lambda _e: self.request_rename(self.name.value))
        self.export_btn.on_click(lambda _e: self.request_download(self.fmt.value))

        @self.clear_btn.on_click
        def _(_):
            ui.run(ui.actions.clear_selection)

        for name, btn in self.tool_btns.items():
            btn.on_click(lambda _e, n=name: ui.open_tool(n))

        @self.eval_btn.on_click
        def _(_):
            ui.open_tool("evaluate")


        @self.lti_btn.on_click
        def _(_):
            form = {"[num; den]": "numden", "[A B; C D]": "abcd"}.get(self.lti_form.value, "theta")
            ui.run(ui.actions.import_lti, self.lti_text.value, form=form,
                   nstates=int(self.lti_n.value) if form == "abcd" else None, Ts=float(self.lti_ts.value),
                   kind=self.lti_kind.value, name=self.lti_name.value.strip() or None, title="Import LTI")

        @self.save_btn.on_click
        def _(_):
            # save_immediately: the browser's save starts on the click (no second click on a link)
            ui.run(lambda: ui.client.send_file_download("identboard-session.idb", ui.actions.session_bytes(),
                                                        save_immediately=True),
                   title="Session file")

        @self.script_btn.on_click
        def _(_):
            ui.run(lambda: ui.client.send_file_download("identboard-session.py", ui.actions.session_script(),
                                                        save_immediately=True),
                   title="Session script")

        @self.report_btn.on_click
        def _(_):
            ui.run(lambda: ui.client.send_file_download("identboard-report.html", ui.actions.session_report(),
                                                        save_immediately=True),
                   title="Session report")

        @self.load.on_upload
        def _(_):
            f = self.load.value
            ui.run(ui.actions.load_session, f.name, f.content, title="Load session")

        @self.reset_btn.on_click
        def _(_):
            ui.confirm("Reset to the demo session?", "The boards go back to the demo. Undo (Ctrl+Z) brings "
                       "your work back.", "reset", ui.actions.reset_demo, title="Reset")

    # -- file import ---------------------------------------------------------------------------------------
    def _make_upload(self, inside: bool = False) -> Widget:
        """The import button, made anew after every upload: choosing the same file again (after an
        error, or after setting Ts) is a new upload, not a repeat the browser may swallow.
        ``inside``: called within the File folder's ``with`` block (at start-up)."""
        import contextlib

        old = self.upload
        order = None if old is None else old.order
        with contextlib.nullcontext() if inside else self.file_folder:
            self.upload = self.ui.client.gui.add_upload_button("import file (CSV, .npz, .mat)", icon=viser.Icon.UPLOAD,
                                                               order=order)
        self.upload.on_upload(self._on_upload)
        if old is not None:
            old.remove()
        return self.upload

    def _on_upload(self, event: Any) -> None:
        f = event.target.value if getattr(event, "target", None) is not None else self.upload.value
        self._make_upload()
        self.import_file(f.name, f.content)

    def import_file(self, filename: str, content: bytes) -> Future[Any] | None:
        """Import an uploaded file. The "Ts of imported …" values apply to this import only: after a
        successful import of their kind they go back to 0 (from the file); after an error they stay."""
        ui = self.ui
        kind = IMPORT_KINDS[self.import_kind.value]
        ts_d, ts_f = float(self.import_ts.value or 0.0), float(self.import_ts_f.value or 0.0)

        def done(item: Item | None) -> None:
            if item is None:
                return
            if item.kind == "data" and ts_d > 0:
                self.import_ts.value = 0.0
            if item.kind == "frequency" and ts_f > 0:
                self.import_ts_f.value = 0.0

        return ui.run(ui.actions.upload, filename, content, kind=kind, title=f"Import {filename}",
                      ts_data=ts_d if ts_d > 0 else None, ts_frequency=ts_f if ts_f > 0 else None, on_done=done)

    # -- selection-based buttons: unambiguous targets ----------------------------------------------------
    def shown(self) -> Shown:
        """What the side panel shows right now: (item id of the info, its draw number, the selection).

        A button click captures this; the job it queues checks it against the panel when it runs
        (:meth:`check_shown`), so a click made before the panel caught up with a new desk click
        never acts on the previous item.
        """
        return (self._info_id, self._draw, self._shown_selection)

    def check_shown(self, shown: Shown, what: str) -> None:
        """Raise DataError when the panel or the selection changed since ``shown`` was captured."""
        from engines.data import DataError

        info_id, draw, selection = shown
        if (self._info_id, self._draw) != (info_id, draw):
            now = self._info_name()
            raise DataError(f"the side panel changed (now: {now}) after you clicked '{what}': nothing was done; "
                            "check the item shown and click again")
        if tuple(self.ui.actions.selected_ids()) != selection:
            raise DataError(f"the selection changed after you clicked '{what}': nothing was done; "
                            "check the selection and click again")

    def _info_name(self) -> str:
        try:
            return repr(self.ui.session.find(self._info_id).name) if self._info_id is not None else "no item"
        except DataError:  # deleted meanwhile
            return "no item"

    def request_rename(self, name: str) -> Future[Any] | None:
        """The "rename" button: rename the item whose information is shown (its name is on the button)."""
        shown = self.shown()
        if shown[0] is None:
            self.ui.notify("Rename", "click an icon first: rename acts on the item shown here", error=True)
            return None
        return self.ui.run(self._rename_shown, shown, name, title="Rename")

    def _rename_shown(self, shown: Shown, name: str) -> str:
        self.check_shown(shown, "rename")
        item_id = shown[0]
        assert item_id is not None  # request_rename queues this for an item shown only
        return self.ui.actions.rename(item_id, name)

    def request_download(self, fmt: str) -> Future[Any] | None:
        shown = self.shown()
        if shown[0] is None:
            self.ui.notify("Download", "select an item first", error=True)
            return None
        return self.ui.run(self._download_shown, shown, fmt, title="Download")

    def _download_shown(self, shown: Shown, fmt: str) -> None:
        self.check_shown(shown, "download")
        item_id = shown[0]
        assert item_id is not None  # request_download queues this for an item shown only
        return self._download(item_id, fmt)

    def request_put(self, zone: str) -> Future[Any] | Widget | None:
        """The "put N selected into" button: the N selected items the panel counted when clicked."""
        ui = self.ui
        shown = self.shown()
        tools = ("closid", "freqid", "orttool", "robust", "experiment", "evaluate")
        if zone == "bin":
            n = len(shown[2])
            return ui.confirm("Delete the selected items?", f"{n} selected item{'s' * (n != 1)} go in the bin. "
                              "Undo (Ctrl+Z) brings them back.", "delete", self._put_shown, shown, zone,
                              title="Put into")
        return ui.run(self._put_shown, shown, zone, title="Copy" if zone == "copy" else "Put into",
                      on_done=lambda _m: zone in tools and ui.open_tool(zone))

    def _put_shown(self, shown: Shown, zone: str) -> str:
        from engines.data import DataError

        # only the selection matters here (the info shown is not the target)
        if tuple(self.ui.actions.selected_ids()) != shown[2]:
            raise DataError("the selection changed after you clicked 'put selected into': nothing was done; "
                            "check the selection and click again")
        if zone == "copy":
            return self._copy_selected()
        return self.ui.actions.put_selected_into(zone)

    def _copy_selected(self) -> str:
        a = self.ui.actions
        ids = a.selected_ids()
        if not ids:
            from engines.data import DataError
            raise DataError("nothing is selected: click an icon first")
        return "; ".join(a.drop(i, a.item(i).kind) or "" for i in ids)

    def _download(self, item_id: str, fmt: str) -> None:
        filename, content = self.ui.actions.export_item(item_id, fmt)
        self.ui.client.send_file_download(filename, content, save_immediately=True)

    # -- display -------------------------------------------------------------------------------------------
    def show_info(self, item: Item) -> None:
        self._info_id = item.id
        self._draw += 1
        self.name.value = item.name
        self.info.content = item.info()
        self._label_buttons(item.name)
        self._shown_selection = tuple(self.ui.actions.selected_ids())

    def _label_buttons(self, name: str) -> None:
        # the target of rename / download is written on the button: no guessing which item it is
        short = name if len(name) <= 28 else name[:27] + "…"
        self.rename_btn.label = f"rename '{short}'" if name else "rename"
        self.export_btn.label = f"download '{short}'" if name else "download item"

    def set_progress_text(self, msg: str) -> None:
        self.status.content = self._status_text(extra=msg)

    def _status_text(self, extra: str | None = None) -> str:
        msgs = list(self.ui.actions.messages)[-4:]
        lines = [f"- {m}" for m in msgs] or ["ready"]
        if extra:
            lines.append(f"- _{extra}_")
        return "\n".join(lines)

    def _show_nothing(self) -> None:
        self._info_id = None
        self._draw += 1
        self.name.value = ""
        self.info.content = "_Click an icon on the desk to select it and see its information._"
        self._label_buttons("")

    def refresh(self) -> None:
        s = self.ui.session
        sel = self.ui.actions.selected_ids()
        # the information follows the selection: after "clear selection" it goes, after a reload it
        # comes back for the selected item; the name field is set only when the item shown changes
        # (a name being typed is kept)
        before = self._info_id
        if self._info_id is not None and self._info_id not in sel:
            self._info_id = sel[-1] if sel else None
        elif self._info_id is None and sel:
            self._info_id = sel[-1]
        if self._info_id is None:
            if before is not None:
                self._show_nothing()
        else:
            try:
                item = s.find(self._info_id)
                if self._info_id != before:
                    self._draw += 1
                    self.name.value = item.name
                self.info.content = item.info()
                self._label_buttons(item.name)
            except DataError:  # deleted meanwhile
                self._show_nothing()
        self._shown_selection = tuple(self.ui.actions.selected_ids())
        n_sel = len(self._shown_selection)
        self.put_btn.label = f"put {n_sel} selected into …" if n_sel else "put selected into …"
        self.status.content = self._status_text()
        self.sessions.refresh()
