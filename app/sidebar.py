"""The side panel of one client (``client.gui``): selection and its buttons (the twins of the
desk's drags), import / export, the identification menu, the model-evaluation check boxes and
the status line."""
from __future__ import annotations

import viser

from .views import EVALUATION_VIEWS

PUT_INTO = {"working data": "working_data", "validation data": "validation_data",
            "current controller": "current_controller", "CLOSID identification": "closid",
            "FREQID curve fit": "freqid", "ORTTOOL basis fit": "orttool", "robust design": "robust",
            "evaluation views": "evaluate", "bin": "bin", "its own board (copy)": "copy"}
IMPORT_KINDS = {"detect from file": None, "time data": "data", "frequency data": "frequency",
                "controller": "controller", "model": "model"}


class Sidebar:
    def __init__(self, ui):
        self.ui = ui
        gui = ui.client.gui
        self._info_id = None
        gui.configure_theme(show_share_button=False, control_width="medium",
                            titlebar_content=None)
        try:  # dock the side panel: the canvas (the desk) keeps the rest of the window
            gui.main_panel.dock_right()
            gui.main_panel.set_width(370)
        except Exception:
            pass
        gui.add_markdown("**identboard** · identification for control — CLOSID · FREQID · ORTTOOL · robust RST")

        with gui.add_folder("Selection"):
            self.info = gui.add_markdown("_Click an icon on the desk to select it and see its information._")
            self.put_into = gui.add_dropdown("put into", list(PUT_INTO), initial_value="working data")
            self.put_btn = gui.add_button("put selected into …", icon=viser.Icon.ARROW_RIGHT)
            self.name = gui.add_text("name", "")
            self.rename_btn = gui.add_button("rename", icon=viser.Icon.PENCIL)
            self.fmt = gui.add_dropdown("download as", ["mat", "npz", "csv"], initial_value="mat")
            self.export_btn = gui.add_button("download item", icon=viser.Icon.DOWNLOAD)
            self.clear_btn = gui.add_button("clear selection", icon=viser.Icon.X)

        with gui.add_folder("Identification"):
            self.tool_btns = {
                "closid": gui.add_button("CLOSID closed-loop identification", icon=viser.Icon.REPEAT),
                "freqid": gui.add_button("FREQID frequency-response fit", icon=viser.Icon.WAVE_SINE),
                "orttool": gui.add_button("ORTTOOL orthonormal bases", icon=viser.Icon.GRID_DOTS),
                "robust": gui.add_button("robust RST design (9 steps)", icon=viser.Icon.SHIELD),
            }

        with gui.add_folder("Model evaluation"):
            self.checks = {k: gui.add_checkbox(label, k in ("bode", "cl_poles")) for k, label in EVALUATION_VIEWS.items()}
            self.eval_btn = gui.add_button("show views of the selected models", icon=viser.Icon.CHART_LINE)

        with gui.add_folder("File", expand_by_default=False):
            self.import_kind = gui.add_dropdown("import as", list(IMPORT_KINDS), initial_value="detect from file")
            self.import_ts = gui.add_number("Ts of imported data (s; 0 = from the file)", 0.0, min=0.0, step=0.001)
            self.upload = gui.add_upload_button("import file (CSV, .npz, .mat)", icon=viser.Icon.UPLOAD)
            self.lti_text = gui.add_text("[num; den] or [A B; C D]", "[0 0.5; 1 -0.9]", multiline=True)
            self.lti_form = gui.add_dropdown("form", ["[num; den]", "[A B; C D]"], initial_value="[num; den]")
            self.lti_n = gui.add_number("states (for [A B; C D])", 1, min=0, step=1)
            self.lti_ts = gui.add_number("Ts (s)", 1.0, min=0.0, step=0.001)
            self.lti_kind = gui.add_dropdown("put on", ["controller", "model"], initial_value="controller")
            self.lti_name = gui.add_text("name of the new item", "")
            self.lti_btn = gui.add_button("import LTI", icon=viser.Icon.MATH_FUNCTION)
            self.save_btn = gui.add_button("download session file (.idb)", icon=viser.Icon.DEVICE_FLOPPY)
            self.load = gui.add_upload_button("load session file", icon=viser.Icon.FOLDER_OPEN, mime_type="*/*")
            self.reset_btn = gui.add_button("reset to demo session", icon=viser.Icon.REFRESH, color="red")

        with gui.add_folder("Status"):
            self.progress = gui.add_progress_bar(0.0, visible=False, animated=True)
            self.status = gui.add_markdown("ready")

        self._wire()
        self.refresh()

    # -- callbacks (thin: one action each, on the client's worker) ---------------------------------------
    def _wire(self):
        ui = self.ui

        @self.put_btn.on_click
        def _(_):
            zone = PUT_INTO[self.put_into.value]
            if zone == "copy":
                ui.run(self._copy_selected, title="Copy")
            else:
                ui.run(ui.actions.put_selected_into, zone, title="Put into",
                       on_done=lambda _m: zone in ("closid", "freqid", "orttool", "robust", "evaluate")
                       and ui.open_tool(zone))

        @self.rename_btn.on_click
        def _(_):
            if self._info_id is not None:
                ui.run(ui.actions.rename, self._info_id, self.name.value, title="Rename")

        @self.export_btn.on_click
        def _(_):
            if self._info_id is None:
                ui.notify("Download", "select an item first", error=True)
                return
            ui.run(self._download, self._info_id, self.fmt.value, title="Download")

        @self.clear_btn.on_click
        def _(_):
            ui.run(ui.actions.clear_selection)

        for name, btn in self.tool_btns.items():
            btn.on_click(lambda _e, n=name: ui.open_tool(n))

        @self.eval_btn.on_click
        def _(_):
            ui.open_tool("evaluate")

        @self.upload.on_upload
        def _(_):
            f = self.upload.value
            kind = IMPORT_KINDS[self.import_kind.value]
            opts = {"Ts": float(self.import_ts.value)} if self.import_ts.value > 0 and kind in (None, "data") else {}
            ui.run(ui.actions.upload, f.name, f.content, kind=kind, title=f"Import {f.name}", **opts)

        @self.lti_btn.on_click
        def _(_):
            form = "numden" if self.lti_form.value.startswith("[num") else "abcd"
            ui.run(ui.actions.import_lti, self.lti_text.value, form=form,
                   nstates=int(self.lti_n.value) if form == "abcd" else None, Ts=float(self.lti_ts.value),
                   kind=self.lti_kind.value, name=self.lti_name.value.strip() or None, title="Import LTI")

        @self.save_btn.on_click
        def _(_):
            ui.run(lambda: ui.client.send_file_download("identboard-session.idb", ui.actions.session_bytes()),
                   title="Session file")

        @self.load.on_upload
        def _(_):
            f = self.load.value
            ui.run(ui.actions.load_session, f.name, f.content, title="Load session")

        @self.reset_btn.on_click
        def _(_):
            ui.run(ui.actions.reset_demo, title="Reset")

    def _copy_selected(self):
        a = self.ui.actions
        ids = a.selected_ids()
        if not ids:
            from engines.data import DataError
            raise DataError("nothing is selected: click an icon first")
        return "; ".join(a.drop(i, a.item(i).kind) or "" for i in ids)

    def _download(self, item_id, fmt):
        filename, content = self.ui.actions.export_item(item_id, fmt)
        self.ui.client.send_file_download(filename, content)

    # -- display -------------------------------------------------------------------------------------------
    def show_info(self, item):
        self._info_id = item.id
        self.name.value = item.name
        self.info.content = item.info()

    def set_progress_text(self, msg):
        self.status.content = self._status_text(extra=msg)

    def _status_text(self, extra=None):
        msgs = list(self.ui.actions.messages)[-4:]
        lines = [f"- {m}" for m in msgs] or ["ready"]
        if extra:
            lines.append(f"- _{extra}_")
        return "\n".join(lines)

    def refresh(self):
        s = self.ui.session
        if self._info_id is not None:
            try:
                item = s.find(self._info_id)
                self.info.content = item.info()
            except Exception:
                self._info_id = None
                self.info.content = "_Click an icon on the desk to select it and see its information._"
        n_sel = sum(len(b.selected) for b in s.boards.values())
        self.put_btn.label = f"put {n_sel} selected into …" if n_sel else "put selected into …"
        self.status.content = self._status_text()
