"""ORTTOOL panel: the frames of the paper ([OT] §4) — data (range, remove means), basis (poles as
text, Laguerre, Kautz, from a model, from the last result), order (with "max"), initial
conditions (projection plot, choose), iteration, reduction (method, order from a Hankel
singular-value plot), Run, ARX initial guess, the validation views and the log."""
from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import viser

from boards.tools_orttool import REDUCTION_METHODS
from engines.data import DataError

import figures
from .panel_base import ToolPanel, _choice_label

if TYPE_CHECKING:  # names for the annotations only
    from boards.items import DataItem, ModelItem
    from engines.types import ArrayLike, ComplexArray, Progress

BASIS = ("poles (text)", "Laguerre", "Kautz", "from a model", "from the last result")
VALIDATION = ("simulation + impulse response", "Bode", "prediction error", "coefficients", "poles + zeros")
REDUCTION = dict(zip(("balanced truncation", "singular perturbation", "frequency weighted",
                      "approximate realization"), REDUCTION_METHODS))


def parse_poles(text: object) -> ComplexArray:
    """Poles typed as text: ``0.9, 0.5+0.3j, 0.5-0.3j`` (also ``i``, spaces or semicolons)."""
    if not isinstance(text, str) or not text.strip():
        raise DataError("type the basis poles, e.g. 0.9, 0.6+0.3j, 0.6-0.3j")
    out = []
    for tok in re.split(r"[,;\s]+", text.strip().strip("[]")):
        if not tok:
            continue
        try:
            out.append(complex(tok.replace("i", "j")))
        except ValueError:
            raise DataError(f"basis pole {tok!r} is not a number; write e.g. 0.9 or 0.5+0.3j") from None
    return np.array(out)


#: the basis poles before any data are known (replaced by a data-based proposal, see propose_poles)
DEFAULT_POLES = "0.9, 0.6+0.3j, 0.6-0.3j"


def format_poles(p: ArrayLike) -> str:
    """Poles as the text the "poles" field takes (4 significant digits)."""
    return ", ".join(f"{z.real:.4g}" if abs(z.imag) < 1e-12 else f"{z.real:.4g}{z.imag:+.4g}j"
                     for z in np.asarray(p, complex))


class OrttoolPanel(ToolPanel):
    key = "orttool"
    title = "ORTTOOL"
    icon = viser.Icon.GRID_DOTS

    def build(self) -> None:
        g = self.gui
        self.last_item: ModelItem | None = None  # the last ORTTOOL model made here (basis "from the last result", views)
        self.inputs_header()
        self.data = self.chooser("data", "data", slot="working_data")
        with g.add_folder("data range"):
            self.start = g.add_number("from sample", 0, min=0, step=1)
            self.stop = g.add_number("to sample (0 = end)", 0, min=0, step=1)
            self.means = g.add_checkbox("remove means", True)
            self.prep = g.add_button("put the selected range on the data board", icon=viser.Icon.SCISSORS)
        with g.add_folder("basis"):
            self.src = g.add_dropdown("basis from", list(BASIS), initial_value="poles (text)")
            self.poles = g.add_text("poles", DEFAULT_POLES)
            self.poles_note = g.add_markdown("_default poles (not from the data)_")
            self.lag = g.add_number("Laguerre pole a", 0.8, min=-0.999, max=0.999, step=0.01, visible=False)
            self.kautz = g.add_text("Kautz pole pair", "0.7+0.3j", visible=False)
            self.model = self.chooser("model", "model")
            self.model.visible = False
            self.arx_order = g.add_number("ARX order", 3, min=1, max=50, step=1)
            self.arx = g.add_button("ARX initial guess (poles)", icon=viser.Icon.BULB)
        with g.add_folder("order"):
            self.n = g.add_number("number of functions n", 6, min=1, max=500, step=1)
            self.max_btn = g.add_button("max", icon=viser.Icon.ARROW_BAR_TO_UP)
        with g.add_folder("initial conditions", expand_by_default=False):
            self.ic = g.add_dropdown("initial conditions", ["auto", "none", "all", "chosen"], initial_value="auto")
            self.ic_idx = g.add_text("chosen (1, 2, … as in the plot)", "")
            self.ic_btn = g.add_button("projection test", icon=viser.Icon.CHART_BAR)
            self.plot_slot("ic", aspect=1.6)
        with g.add_folder("iteration", expand_by_default=False):
            self.iters = g.add_number("iterations", 3, min=1, max=50, step=1)
            self.reduce_to = g.add_number("reduce to", 3, min=1, max=200, step=1)
            self.iter_btn = g.add_button("iterate", icon=viser.Icon.REPEAT)
        with g.add_folder("reduction", expand_by_default=False):
            self.red_method = g.add_dropdown("method", list(REDUCTION), initial_value="balanced truncation")
            self.red_order = g.add_number("order", 2, min=1, max=200, step=1)
            self.red_model = self.chooser("model to reduce", "model", hint="default: the last ORTTOOL result")
            self.hsv_btn = g.add_button("Hankel singular values", icon=viser.Icon.CHART_BAR)
            self.red_btn = g.add_button("reduce (model on the board)", icon=viser.Icon.ARROWS_MINIMIZE)
            self.plot_slot("hsv", aspect=1.6)
        self.run_btn, self.bar = self.run_button("Run (estimate and put on the model board)")
        self.result = g.add_markdown("")
        with g.add_folder("validation"):
            self.view = g.add_dropdown("view", list(VALIDATION), initial_value="simulation + impulse response")
            self.view_btn = g.add_button("show", icon=viser.Icon.EYE)
            self.plot_slot("view1")
            self.plot_slot("view2")
        with g.add_folder("log", expand_by_default=False):
            self.log = g.add_markdown("")
        self._proposed = DEFAULT_POLES   # the text we put into "poles" (not typed by the user)
        self._proposed_for: str | None = None     # the data item id it was proposed for
        self._proposed_order: int | None = None   # and the ARX order it came from
        self.src.on_update(lambda _e: self._visibility())
        self.data.on_update(lambda _e: self.ui.run(self.propose_poles, title="ORTTOOL basis poles"))
        self.prep.on_click(lambda _e: self.ui.run(self._prepare, title="ORTTOOL data"))
        self.arx.on_click(lambda _e: self.ui.run(self._arx, title="ARX initial guess"))
        self.max_btn.on_click(lambda _e: self.ui.run(self._max, title="max functions"))
        self.ic_btn.on_click(lambda _e: self.ui.run(self._ic_test, title="initial conditions"))
        self.iter_btn.on_click(lambda _e: self.ui.run(self._iterate, title="ORTTOOL iterate", progress_bar=self.bar))
        self.hsv_btn.on_click(lambda _e: self.ui.run(self._hsv, title="Hankel singular values"))
        self.red_btn.on_click(lambda _e: self.ui.run(self._reduce, title="reduction"))
        self.run_btn.on_click(lambda _e: self._run())
        self.view_btn.on_click(lambda _e: self.ui.run(self._view, title="ORTTOOL view"))

    def show(self, item_id: str | None = None) -> None:
        super().show(item_id)
        self.ui.run(self.propose_poles, title="ORTTOOL basis poles")  # data-based poles for the chosen data

    def propose_poles(self) -> None:
        """Put data-based basis poles into the "poles" field for the chosen data set.

        The poles of an ``ARX(k, k, 1)`` fit of the data (k = "ARX order"), stabilised
        (``engines.orttool.arx_poles``, [OT] §4.6) replace the field's text only while that text
        is one we proposed (the default or an earlier proposal): poles the user typed are kept.
        The note under the field says where the poles come from. The proposal itself changes
        nothing in the session (a pure engine call, redone on every change of data); a step that
        uses the proposed poles asks the session for them (:meth:`basis_poles`), so the journal
        and the exported script say they are the ARX poles of that data set.
        """
        from engines.orttool import arx_poles

        try:
            data_id = self.chosen(self.data, what="data set")
        except DataError:
            return None
        if data_id == self._proposed_for:
            return None
        it = cast("DataItem", self.ui.actions.item(data_id))
        k = int(self.arx_order.value)
        with self.lock:
            own = self.poles.value.strip() != self._proposed.strip()
        if own:
            self.poles_note.content = (f"_your poles are kept; **ARX initial guess** proposes poles from "
                                       f"'{it.name}'_")
            return None
        try:
            text = format_poles(arx_poles(it.data, k))
        except DataError as e:
            self.poles_note.content = f"_no data-based proposal for '{it.name}' ({e}); default poles_"
            return None
        with self.lock:  # the user may have typed meanwhile: theirs wins
            if self.panel is None or self.poles.value.strip() != self._proposed.strip():
                return None
            self.poles.value = self._proposed = text
            self._proposed_for, self._proposed_order = data_id, k
            self.poles_note.content = (f"_proposed from the data: poles of an ARX({k}) fit of '{it.name}', "
                                       "stabilised; type your own to replace them_")
        return None

    def _visibility(self) -> None:
        v = self.src.value
        self.poles.visible = self.poles_note.visible = v == "poles (text)"
        self.lag.visible = v == "Laguerre"
        self.kautz.visible = v == "Kautz"
        self.model.visible = v == "from a model"

    # -- inputs ------------------------------------------------------------------------------------
    def _data(self) -> DataItem:
        return cast("DataItem", self.ui.actions.item(self.chosen(self.data, what="data set")))

    def basis_poles(self) -> ComplexArray:
        """Read the basis frame and ask the session for the poles (``Session.orttool_basis_poles``)."""
        v, act = self.src.value, self.ui.actions
        if v == "poles (text)":
            arx = self._proposal_source()
            if arx is not None:   # the field shows our ARX proposal: the session makes it (journaled)
                return act.tool("orttool_basis_poles", "arx", data_id=arx[0], order=arx[1])
            return act.tool("orttool_basis_poles", "poles", parse_poles(self.poles.value))
        if v == "Laguerre":
            return act.tool("orttool_basis_poles", "laguerre", float(self.lag.value))
        if v == "Kautz":
            p = parse_poles(self.kautz.value)
            return act.tool("orttool_basis_poles", "kautz", p[0] if p.size == 1 else p)
        if v == "from a model":
            return act.tool("orttool_basis_poles", "model", model_id=self.chosen(self.model, what="model"),
                            data_id=self.chosen(self.data, what="data set"))
        if self.last_item is None:
            raise DataError("there is no last ORTTOOL result yet: press Run first")
        return act.tool("orttool_basis_poles", "model", model_id=self.last_item.id)

    def _proposal_source(self) -> tuple[str, int] | None:
        """(data id, ARX order) when the "poles" field holds the ARX proposal for that data set, else None."""
        with self.lock:
            # (_proposed_for and _proposed_order are set together)
            if self._proposed_for is None or self._proposed_order is None \
                    or self.poles.value.strip() != self._proposed.strip():
                return None
            data_id, k = self._proposed_for, self._proposed_order
        try:
            self.ui.actions.item(data_id)
        except DataError:   # the data set is gone: the text is what is left of the proposal
            return None
        return data_id, int(k)

    def ic_option(self) -> str | list[int]:
        if self.ic.value != "chosen":
            return self.ic.value
        try:  # typed 1-based, as the projection plot numbers them; the engine counts from 0
            idx = [int(t) for t in re.split(r"[,;\s]+", self.ic_idx.value.strip()) if t]
        except ValueError:
            raise DataError("chosen initial conditions: type numbers such as 1, 3, 4 (as in the plot)") from None
        if any(i < 1 for i in idx):
            raise DataError("chosen initial conditions are numbered from 1, as in the plot")
        return [i - 1 for i in idx]

    # -- frames --------------------------------------------------------------------------------------
    def _prepare(self) -> str:
        new = self.ui.actions.tool("orttool_range", self.chosen(self.data, what="data set"), int(self.start.value),
                                   int(self.stop.value) or None, bool(self.means.value))
        self.refresh()
        with self.lock:   # this tool's own data (no slot changes)
            self.data.value = _choice_label(new)
        return f"data {new.name!r} on the data board; it is ORTTOOL's data now"

    def _arx(self) -> str:
        data_id, k = self.chosen(self.data, what="data set"), int(self.arx_order.value)
        p = self.ui.actions.tool("orttool_basis_poles", "arx", data_id=data_id, order=k)
        with self.lock:
            self.src.value = "poles (text)"
            self.poles.value = self._proposed = format_poles(p)
            self._proposed_for, self._proposed_order = data_id, k
            self.poles_note.content = f"_poles of an ARX({k}) fit of '{self._data().name}', stabilised_"
        self._visibility()
        return "ARX poles copied into the basis"

    def _max(self) -> str:
        n = self.ui.actions.tool("orttool_max_functions", self.chosen(self.data, what="data set"), self.basis_poles())
        self.n.value = n
        return f"at most {n} basis functions for these data"

    def _ic_test(self) -> None:
        t = self.ui.actions.tool("orttool_initial_conditions", self.chosen(self.data, what="data set"),
                                 self.basis_poles(), int(self.n.value))
        self.show_figure("ic", figures.orttool.initial_conditions(t["projection"], t.get("selected")))
        self.ic_idx.value = ", ".join(str(int(i) + 1) for i in t.get("selected", []))
        return None

    def _run(self) -> None:
        try:
            data_id = self.chosen(self.data, what="data set")
            poles = self.basis_poles()
            ic = self.ic_option()
        except Exception as e:  # a refusal of the inputs (or a bug): nothing runs
            self.ui.fault(e, "ORTTOOL")
            return
        self.ui.run(self.ui.actions.orttool, data_id=data_id, poles=poles, n=int(self.n.value),
                    initial_conditions=ic, title="ORTTOOL", progress_bar=self.bar, on_done=self._done)

    def _done(self, item: ModelItem | None) -> None:
        if item is None:
            return
        self.last_item = item
        self.refresh()
        with self.lock:
            self.red_model.value = _choice_label(item)
        self.result.content = f"**{item.name}** is on the model board.\n\n" + item.info()
        self.log.content = "\n".join(f"- {line}" for line in self.ui.session.log[-12:])
        self._view()

    def _iterate(self, progress: Progress = None) -> str:
        item = self.ui.actions.tool("orttool_iterate", self.chosen(self.data, what="data set"), self.basis_poles(),
                                    int(self.n.value), int(self.iters.value), int(self.reduce_to.value),
                                    progress=progress)
        self.refresh()
        with self.lock:
            self.src.value = "from a model"
            self.model.value = _choice_label(item)
        self._visibility()
        return f"{int(self.iters.value)} iterations: model {item.name!r} on the board; it is now the basis (press Run)"

    def _reduction_model(self) -> str:
        return self.chosen(self.red_model, what="model to reduce")

    def _hsv(self) -> None:
        hsv = self.ui.actions.tool("hankel_singular_values", self._reduction_model())
        self.show_figure("hsv", figures.orttool.hankel(hsv, order=int(self.red_order.value)))
        return None

    def _reduce(self) -> str:
        item = self.ui.actions.tool("reduce_model", self._reduction_model(), int(self.red_order.value),
                                    REDUCTION[self.red_method.value])
        return self.ui.actions._status(f"reduced model {item.name!r} on the model board")

    def _view(self) -> None:
        if self.last_item is None:
            raise DataError("press Run first: the views show the last ORTTOOL result")
        it = self.last_item
        cur = [(it.name, it.color, it.model)]
        v = self.view.value
        data = self._data().data
        if v == "simulation + impulse response":
            self.show_figure("view1", figures.orttool.simulation(cur, data))
            self.show_figure("view2", figures.impulse(cur, n=min(200, data.N)))
        elif v == "Bode":
            from engines.evaluate import frequency_grid
            from engines.orttool import magnitude_bounds

            w = frequency_grid([it.model])
            try:
                b = magnitude_bounds(it.estimate, w, level=3.0)
            except DataError as e:   # e.g. a model stored without its covariance: the plain Bode, and why
                self.show_figure("view1", figures.bode(cur, omega=w))
                self.ui.notify("ORTTOOL", f"Bode without ±3σ bounds for '{it.name}': {e}")
            else:
                self.show_figure("view1", figures.bode(cur, omega=w, bounds={it.name: (b["lower"], b["upper"])},
                                                     title="Bode with ±3σ"))
            self.plots["view2"].visible = False
        elif v == "prediction error":
            self.show_figure("view1", figures.orttool.prediction_error(cur, data))
            self.plots["view2"].visible = False
        elif v == "coefficients":
            self.show_figure("view1", figures.orttool.coefficients(it.estimate))
            self.plots["view2"].visible = False
        else:
            bp = (it.estimate.details or {}).get("basis_poles")
            self.show_figure("view1", figures.pole_zero(cur, basis_poles=bp))
            self.plots["view2"].visible = False
        return None
