"""Evaluation views of the selected models, overlaid: the seven CLOSID views, FREQID's
frequency-response and pole/zero windows (with the frequency data), and the data views.

The inputs are choosers at the top: the models (the selected ones on the model board and those
dropped on "evaluation views", or one chosen model), the controller (default: the current
controller; "(none)" means none) and the data (default: the validation data, else the working
data). The Bode view overlays the frequency data selected on the frequency board (or dropped on
the views), nothing else. A controller with R, S, T is evaluated as the 2-DOF RST loop
(``engines.evaluate.rst_responses``) besides the four transfers of its feedback part S/R.
Which views are drawn follows the side panel's check boxes."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import viser

from engines.data import DataError

import figures
from .panel_base import PLOT_INSET_PX, ToolPanel
from .viser_compat import DOCK_MIN_CANVAS_PX, fill_window, window_size

if TYPE_CHECKING:  # names for the annotations only
    from boards.items import ControllerItem, DataItem, FrequencyItem, ModelItem


#: tabs of the evaluation panel: label -> (icon, view keys); every view of figures.EVALUATION_VIEWS once
EVALUATION_TABS = {
    "closed loop": (viser.Icon.REPEAT, ("cl_transfers", "cl_poles", "steps")),
    "time": (viser.Icon.CHART_LINE, ("io_sim", "corr")),
    "frequency": (viser.Icon.WAVE_SINE, ("bode", "pz")),
    "validation": (viser.Icon.CHECKLIST, ("resid", "compare")),
    "data": (viser.Icon.DATABASE, ("time", "spectra")),
}
EVALUATION_ASPECT = 0.7   # least height / width of a view: ≥ 340 px tall at the tab's ≈ 500 px
#: the large views' button: (label, icon) to enter the mode and to leave it
LARGE_BUTTON = {False: ("large views (the desk folds to a strip)", viser.Icon.ARROWS_MAXIMIZE),
                True: ("back to the desk (normal views)", viser.Icon.ARROWS_MINIMIZE)}
#: px the docked region takes beyond the width set (its gaps), and px a view is narrower than the
#: width set (the side panel's rail in the same region, the panel's padding): measured in
#: Chromium with viser 1.1.1 (1500 px window: canvas 931 px, views 510 px beside the panel at 560)
DOCK_EXTRA_PX = 9
VIEW_INSET_PX = 50
#: px of the window's height that a large view leaves free (the tab strip above it, a margin), so
#: that one view is seen whole
LARGE_HEADROOM_PX = 90


class EvaluationPanel(ToolPanel):
    key = "evaluate"
    title = "evaluation"
    icon = viser.Icon.CHART_LINE
    width = 560   # its views ≥ 480 px wide inside the tabs; the desk keeps ≈ 910 px at 1500

    def build(self) -> None:
        self._key: tuple[Any, ...] | None = None   # what the views were last drawn for
        self._models_seen: tuple[str, ...] | None = None   # the models the choosers last followed
        self.inputs_header()
        self.models_dd = self.chooser("models", "model", allow_none=True, none_label="(selected or dropped models)",
                                      drops=False)
        self.ctrl_dd = self.chooser("controller", "controller", allow_none=True, slot="current_controller")
        self.data_dd = self.chooser("data", "data", allow_none=True, slot=("validation_data", "working_data"))
        for dd in (self.models_dd, self.ctrl_dd, self.data_dd):
            dd.on_update(lambda _e: self.ui.run(self.draw, False, title="Evaluation"))
        self.msg = self.gui.add_markdown("")
        self.update_btn = self.gui.add_button("update views", icon=viser.Icon.REFRESH)
        self.update_btn.on_click(lambda _e: self.ui.run(self.draw, True, title="Evaluation"))
        # large views (issue 30 item 12): the panel takes the desk's place, one click there and back
        self.large = False
        self.plot_width, self.plot_max_height = self.width - PLOT_INSET_PX, None
        self._normal_aspect: float | None = None   # the canvas aspect beside the panel at its width
        label, icon = LARGE_BUTTON[False]
        self.large_btn = self.gui.add_button(label, icon=icon, hint="the views at the window's width (the desk "
                                             "stays a strip at the left); click again for the desk")
        self.large_btn.on_click(lambda _e: self.ui.run(self.set_large, not self.large, title="Evaluation"))
        self.bands = self.gui.add_checkbox("95 % confidence bands (Bode, pole-zero)", False)
        self.bands.on_update(lambda _e: self.ui.run(self.draw, True, title="Evaluation"))
        # the views in tabs (each view at the tab's full width, ≈ 500 x 350-380 px): a tab holds at
        # most three, so the seven CLOSID views take three tabs instead of a 4,500 px column
        self._tab_notes = {}
        tabs = self.gui.add_tab_group()
        for tab, (icon, keys) in EVALUATION_TABS.items():
            with tabs.add_tab(tab, icon):
                self._tab_notes[tab] = self.gui.add_markdown(
                    "_None of these views is checked in the side panel (Model evaluation)._")
                for k in keys:
                    self.plot_slot(k, aspect=EVALUATION_ASPECT, min_aspect=EVALUATION_ASPECT)

    def show(self, item_id: str | None = None) -> None:
        super().show(item_id)  # its refresh() draws what changed; a dropped item becomes its input
        self.ui.run(self.draw, False, title="Evaluation")  # no-op unless that draw was skipped

    def refresh(self) -> None:
        if self.panel is None:
            return
        super().refresh()
        try:
            self.draw(False)
        except Exception as e:  # a redraw changes no session
            self.ui.fault(e, "Evaluation")

    # -- large views ---------------------------------------------------------------------------------
    def set_large(self, on: bool) -> None:
        """Large views on: the panel docked as wide as the window (``viser_compat.fill_window``;
        the desk's canvas a strip at the left) and the views redrawn at that width, each at most
        as tall as the window; off: the panel at its width and the views as before.

        The server learns the window's size from the desk's canvas reports (their aspect, the
        only size in CSS terms): the one before, with the panel at its width, and the first after
        the canvas narrowed (:meth:`_laid_out_large`). Until then the views keep their aspect."""
        if self.panel is None or bool(on) == self.large:
            return
        desk = self.ui.desk
        self.large = bool(on)
        label, icon = LARGE_BUTTON[self.large]
        self.large_btn.label = label
        self.large_btn.icon = icon
        if self.large:
            self._normal_aspect = desk.canvas_aspect()
            desk.after_canvas_change(self._laid_out_large)
            fill_window(self.panel)
        else:
            self.panel.set_width(self.width)
            self.plot_width, self.plot_max_height = self.width - PLOT_INSET_PX, None
            self.draw(True)
        desk.probe_canvas()

    def close(self) -> None:
        # the region keeps the width set last: a tool that shared the column would fill the window
        if self.large and self.panel is not None:
            try:
                self.panel.set_width(self.width)
            except Exception:  # the client left
                pass
        self.large = False
        super().close()

    def _laid_out_large(self) -> None:
        """The browser has narrowed the canvas for the large views: size the views to the window
        and redraw them (queued: this runs in viser's thread pool)."""
        if not self.large or self.panel is None:
            return
        filled = self.ui.desk.canvas_aspect()
        if not filled or not self._normal_aspect:
            return
        w, h = window_size(self._normal_aspect, filled, self.width + DOCK_EXTRA_PX)
        # the region is drawn the window's width less the canvas strip (its gaps and the rail inside)
        self.plot_width = max(w - DOCK_MIN_CANVAS_PX - DOCK_EXTRA_PX - VIEW_INSET_PX, self.width - PLOT_INSET_PX)
        self.plot_max_height = max(h - LARGE_HEADROOM_PX, 1.0)
        self.ui.run(self.draw, True, title="Evaluation")

    # -- drawing -------------------------------------------------------------------------------------
    def _chosen_item(self, dd):
        try:
            iid = self.chosen(dd, required=False)
        except DataError:  # removed since the last refresh
            return None
        return None if iid is None else self.ui.actions.item(iid)

    def inputs(self) -> tuple[list[ModelItem], ControllerItem | None, DataItem | None, list[DataItem],
                              list[FrequencyItem]]:
        """(models, controller item, data item, data sets for the data views, frequency data): what
        the choosers at the top and the selection say, and nothing else."""
        a = self.ui.actions
        s = self.ui.session
        one = self._chosen_item(self.models_dd)
        models = [one] if one is not None else [cast("ModelItem", i) for i in a.evaluation_items() if i.kind == "model"]
        ctrl = self._chosen_item(self.ctrl_dd)
        data = self._chosen_item(self.data_dd)
        sel_data = ([cast("DataItem", a.item(i)) for i in s.boards["data"].selected]
                    or ([data] if data is not None else []))
        sel_freq = [cast("FrequencyItem", a.item(i)) for i in s.boards["frequency"].selected]
        return models, ctrl, data, sel_data, sel_freq

    def draw(self, force: bool = False) -> None:
        with self.lock:  # close() waits for a draw in progress
            self.follow_models()
            return self._draw(force)

    # -- choosers that follow the models (issue 30 item 6) -------------------------------------------
    def _models(self) -> list[ModelItem]:
        dd = getattr(self, "models_dd", None)
        one = None if dd is None else self._chosen_item(dd)
        if one is not None:
            return [one]
        return [cast("ModelItem", i) for i in self.ui.actions.evaluation_items() if i.kind == "model"]

    def preferred(self, dd: Any, kind: str, default: str | None) -> str | None:
        """The controller and data default to ones that fit the (first) model: its sampling period
        and dimensions (a MIMO model gets the MIMO loop's, not the SISO current controller)."""
        if kind not in ("controller", "data"):
            return default
        models = self._models()
        if not models:
            return default
        m = models[0]
        s = self.ui.session
        if default is not None:
            try:
                if fits(s.find(default), m):
                    return default
            except DataError:
                pass
        for it in s.boards[kind].items:
            if fits(it, m):
                return it.id
        return default

    def follow_models(self) -> None:
        """When the models change, a controller or data set that does not fit them is replaced by
        one that does (if there is one); one that fits, or "(none)", is left as chosen."""
        models = self._models()
        ids = tuple(m.id for m in models)
        if ids == self._models_seen or not models:
            self._models_seen = ids
            return
        self._models_seen = ids
        for dd, kind in ((self.ctrl_dd, "controller"), (self.data_dd, "data")):
            cur = self._chosen_item(dd)
            if cur is None or fits(cur, models[0]):
                continue
            pick = self.preferred(dd, kind, None)
            if pick is not None:
                label = f"{self.ui.session.find(pick).name} · {pick[:4]}"
                if label in dd.options:
                    dd.value = label

    def _draw(self, force: bool = False) -> None:
        if self.panel is None:  # closed before this queued draw ran
            return None
        models, ctrl, data, sel_data, sel_freq = self.inputs()
        checks = {k: cb.value for k, cb in self.ui.sidebar.checks.items()}
        key = (tuple((m.id, m.name, m.color, getattr(m, "omega_range", None)) for m in models),
               None if ctrl is None else ctrl.id,
               None if data is None else data.id, tuple(d.id for d in sel_data), tuple(f.id for f in sel_freq),
               tuple(sorted(k for k, v in checks.items() if v)), self.bands.value)
        if key == self._key and not force:
            return None
        self._key = key
        notes: list[str] = []
        for k in figures.EVALUATION_VIEWS:
            h = self.plots[k]
            if not checks.get(k):
                h.visible = False
                continue
            try:
                fig = self._figure(k, models, ctrl, data, sel_data, sel_freq)
            except Exception as e:  # this view is not drawn (a bug is also notified): the others are
                text = str(e) if isinstance(e, DataError) else self.ui.fault(e, "Evaluation")
                notes.append(f"- {figures.EVALUATION_VIEWS[k]}: {text}")
                h.visible = False
                continue
            self.show_figure(k, fig)
        for tab, (_icon, keys) in EVALUATION_TABS.items():
            self._tab_notes[tab].visible = not any(checks.get(k) for k in keys)
        head = (f"**{len(models)} model(s)**: " + ", ".join(m.name for m in models)) if models else \
            "_Select models on the model board (click their icons) or drop them on **evaluation views**._"
        ctx = (f"controller: {ctrl.name + (' (RST: S/R feedback and T/R 2-DOF)' if ctrl.is_rst else '') if ctrl else '(none)'}"
               f" · data: {data.name if data else '(none)'}"
               f" · frequency data: {', '.join(f.name for f in sel_freq) if sel_freq else '(none selected)'}")
        self.msg.content = head + "\n\n" + ctx + ("\n\n" + "\n".join(notes) if notes else "")
        return None

    def _figure(self, k, models, ctrl, data, sel_data, sel_freq):
        """View ``k`` as ``figures.view`` draws it (the same figure a notebook gets), after the
        checks that say which field of this panel to set."""
        closed_loop = k in ("cl_transfers", "cl_poles", "io_sim", "corr", "steps")
        if k not in ("bode", "time", "spectra") and not models:
            raise DataError("select at least one model")
        if k == "bode" and not models and not sel_freq:
            raise DataError("select models (or frequency data)")
        if closed_loop and ctrl is None:
            raise DataError("choose a controller in the controller field at the top of this panel (it says '(none)')")
        if k in ("io_sim", "corr", "resid", "compare") and data is None:
            raise DataError("choose a data set in the data field at the top of this panel (it says '(none)')")
        if k in ("time", "spectra") and not sel_data:
            raise DataError("select a data set on the data board or choose one in the data field at the top")
        return figures.view(k, models, controller=ctrl, data=data, data_sets=sel_data, frequency_data=sel_freq,
                            bands=bool(self.bands.value) and k in ("bode", "pz"))


def _dims(item: Any) -> tuple[int, int, float] | None:
    """(outputs, inputs, Ts) of a model, controller or data item (Ts 0 for continuous time)."""
    from engines.lti import dt_of

    try:
        if item.kind == "model":
            sys = item.estimate.model
            return int(sys.noutputs), int(sys.ninputs), float(dt_of(sys))
        if item.kind == "controller":
            c = item.lti
            return int(c.noutputs), int(c.ninputs), float(item.Ts)
        if item.kind == "data":
            d = item.data
            return (1 if d.y.ndim == 1 else d.y.shape[1]), (1 if d.u.ndim == 1 else d.u.shape[1]), float(d.Ts)
    except (AttributeError, TypeError, ValueError):  # an object without these: no preference
        return None
    return None


def fits(item: Any, model: Any) -> bool:
    """Whether a controller or data set fits a model: the same sampling period (a continuous-time
    model fits any) and dimensions (data: as many outputs and inputs; a controller: from the
    model's outputs to its inputs)."""
    a, b = _dims(item), _dims(model)
    if a is None or b is None:
        return True
    p, m, Ts = b
    if Ts > 0 and abs(a[2] - Ts) > 1e-9 * Ts:
        return False
    if item.kind == "controller":
        return (a[0], a[1]) == (m, p)
    return (a[0], a[1]) == (p, m)
