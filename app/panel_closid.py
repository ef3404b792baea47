"""CLOSID panel: method chooser and the three steps of every method (ALGORITHMS §2.0):
1 construct signals (with quick-start), 2 identify with a structure and orders,
3 calculate and copy the plant model to the model board."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal, Mapping, Sequence, cast

import numpy as np
import viser

from engines.data import DataError
from engines.estimate import ARMAX, ARX, BJ, FIR, N4SID, OE

import figures
from .actions import CLOSID_METHODS
from .panel_base import ToolPanel

if TYPE_CHECKING:  # names for the annotations only
    from boards.items import DataItem, ModelItem
    from engines.estimate.select import Scan
    from engines.types import LTIModel, Progress, Structure

    from .types import Curve

STRUCTURES = ("ARX", "ARMAX", "OE", "BJ", "FIR", "N4SID")
SCAN_FAMILIES = ("ARX", "ARMAX", "OE", "BJ", "FIR")
# object chooser of the indirect method for multivariable data (first entry: the engine's default)
MIMO_OBJECTS = ("(default)", "GS (r1 → y)", "S (r1 → u)", "T (r2 → y)", "CS (r2 → u)")
# which orders each structure uses (SITB names)
ORDERS = {"ARX": ("na", "nb", "nk"), "ARMAX": ("na", "nb", "nc", "nk"), "OE": ("nb", "nf", "nk"),
          "BJ": ("nb", "nc", "nd", "nf", "nk"), "FIR": ("nb", "nk"), "N4SID": ("nx",)}


def make_structure(kind: str, orders: Mapping[str, float]) -> Structure:
    """An engines.estimate structure from the panel's order fields."""
    o = {k: int(orders[k]) for k in ORDERS[kind]}
    if kind == "N4SID":  # subspace state space; nx = 0 picks the order from the singular values
        return N4SID(nx=o["nx"] or "auto")
    return {"ARX": ARX, "ARMAX": ARMAX, "OE": OE, "BJ": BJ, "FIR": FIR}[kind](**o)


def closid_options(method: str, structure: str, orders: Mapping[str, float], fir_order: float = 40,
                   auxiliary: LTIModel | None = None, tm: Sequence[float] = (2, 2, 1)) -> dict[str, Any]:
    """Keyword options of ``Session.identify_closid`` for one method (what the Run button sends)."""
    if method == "spectral":
        return {}
    if method == "tailor_made":
        nb, nf, nk = tm
        return {"nb": int(nb), "nf": int(nf), "nk": int(nk)}
    opts: dict[str, Any] = {"structure": make_structure(structure, orders)}
    if method == "two_stage":
        opts["sensitivity"] = FIR(int(fir_order), 0)
    if method in ("coprime", "dual_youla") and auxiliary is not None:
        opts["auxiliary"] = auxiliary
    return opts


class ClosidPanel(ToolPanel):
    key = "closid"
    title = "CLOSID"
    icon = viser.Icon.REPEAT

    def build(self) -> None:
        g = self.gui
        self.inputs_header()
        self.data = self.chooser("data", "data", slot="working_data")
        self.controller = self.chooser("controller", "controller", allow_none=True, slot="current_controller",
                                       hint="the controller in the loop during the experiment; (none): two-stage "
                                            "and spectral run without one, the other methods need it")
        self.method = g.add_dropdown("method", list(CLOSID_METHODS), initial_value="indirect")
        with g.add_folder("1 · construct signals"):
            self.quick = g.add_checkbox("quick start (default settings)", True)
            self.fir = g.add_number("stage-1 sensitivity FIR order", 40, min=1, max=400, step=1, visible=False)
            self.aux = self.chooser("auxiliary model G_x", "model", allow_none=True, none_label="(default)")
            self.aux.visible = False
            self._build_mimo()
            self.construct = g.add_button("construct signals", icon=viser.Icon.WAVE_SQUARE)
            self.plot_slot("signals")
        with g.add_folder("2 · identify"):
            self.structure = g.add_dropdown("structure", list(STRUCTURES), initial_value="ARX")
            self.orders = {k: g.add_number(k, v, min=0 if k == "nk" else 1, max=200, step=1)
                           for k, v in (("na", 3), ("nb", 3), ("nc", 2), ("nd", 2), ("nf", 2), ("nk", 1))}
            self.orders["nx"] = g.add_number("nx (0 = from the singular values)", 0, min=0, max=200, step=1)
            self.tm = {k: g.add_number(f"tailor-made {k}", v, min=0 if k == "nk" else 1, max=50, step=1, visible=False)
                       for k, v in (("nb", 2), ("nf", 2), ("nk", 1))}
            self._build_scan()
        with g.add_folder("3 · calculate and copy plant model"):
            self.run_btn, self.bar = self.run_button("calculate and copy plant model")
            self.result = g.add_markdown("")
            self.plot_slot("object")
        self.method.on_update(lambda _e: self._visibility())
        self.data.on_update(lambda _e: self._visibility())
        self.structure.on_update(lambda _e: self._visibility())
        self.quick.on_update(lambda _e: self._visibility())
        self.construct.on_click(lambda _e: self.ui.run(self._construct, title="Construct signals"))
        self.run_btn.on_click(lambda _e: self._run())
        self._visibility()

    def _method(self) -> str:
        return CLOSID_METHODS[self.method.value]

    def controller_id(self) -> str | Literal[False]:
        """The chosen controller's id; False for "(none)": no controller (never the slot's)."""
        return self.chosen(self.controller, required=False) or False

    # -- step 2: order scan of the closed-loop object (issue 16) -------------------------------------
    def _build_scan(self) -> None:
        from .scan_controls import ScanControls

        with self.gui.add_folder("scan orders of the object", expand_by_default=False):
            self.scan_controls = ScanControls(self, self._run_scan, on_kept=self._show_result,
                                              families=SCAN_FAMILIES, key="object_scan")

    def _run_scan(self, family: str, criterion: str, orders: dict[str, Any], progress: Progress) -> Scan:
        m = self._method()
        opts: dict[str, Any] = {}
        if m == "two_stage":
            opts["sensitivity"] = FIR(int(self.fir.value), 0)
        return self.ui.actions.scan_closid_object(
            m, family, data_id=self.chosen(self.data, what="data set"),
            controller_id=self.controller_id(), criterion=criterion, progress=progress,
            **opts, **orders)

    def _visibility(self) -> None:
        m = self._method()
        adv = not self.quick.value
        self.fir.visible = adv and m == "two_stage"
        self.aux.visible = adv and m in ("coprime", "dual_youla")
        tm = m == "tailor_made"
        parametric = m != "spectral"
        self.structure.visible = parametric and not tm
        used = ORDERS[self.structure.value]
        for k, h in self.orders.items():
            h.visible = parametric and not tm and k in used
        for h in self.tm.values():
            h.visible = tm
        self._mimo_visibility()

    # -- step 1 ------------------------------------------------------------------------------------
    def _construct(self) -> str:
        """Step 1: the session constructs the signals (``Session.closid_signals``), the panel draws them."""
        sig = self.ui.actions.tool("closid_signals", self._method(), data_id=self.chosen(self.data, what="data set"),
                                   controller_id=self.controller_id(), **self._mimo_options())
        if sig["mimo"]:
            fig = figures.closid_mimo.signals(sig["x"], sig["z"], sig["Ts"], x_name=sig["x_name"], z_name=sig["z_name"],
                                            title=f"Step 1 ({self.method.value}, object {sig['object']}): "
                                                  "constructed signals per channel")
        else:
            fig = figures.closid.signals(sig["x"], sig["z"], sig["Ts"], x_name=sig["x_name"], z_name=sig["z_name"],
                                       title=f"Step 1 ({self.method.value}): constructed signals")
        self.show_figure("signals", fig)
        return "signals constructed"

    # -- steps 2 and 3 ------------------------------------------------------------------------------
    def options(self) -> dict[str, Any]:
        m = self._method()
        aux = None
        if m in ("coprime", "dual_youla") and not self.quick.value:
            aid = self.chosen(self.aux, required=False)
            aux = None if aid is None else cast("ModelItem", self.ui.actions.item(aid)).model
        opts = closid_options(m, self.structure.value, {k: h.value for k, h in self.orders.items()},
                              fir_order=self.fir.value, auxiliary=aux,
                              tm=tuple(self.tm[k].value for k in ("nb", "nf", "nk")))
        return {**opts, **self._mimo_options()}

    def _run(self) -> None:
        try:
            data_id = self.chosen(self.data, what="data set")
            ctrl_id = self.controller_id()
            opts = self.options()
        except Exception as e:  # a refusal of the inputs (or a bug): nothing runs
            self.ui.fault(e, "CLOSID")
            return
        self.ui.run(self.ui.actions.closid, self._method(), data_id=data_id, controller_id=ctrl_id,
                    title="CLOSID", progress_bar=self.bar, on_done=self._show_result, **opts)

    def _show_result(self, item: ModelItem | None) -> None:
        if item is None:
            return
        est = item.estimate
        self.result.content = f"**{item.name}** is on the model board.\n\n" + item.info()
        det = est.details or {}
        if "x" in det and "z" in det:
            z = np.asarray(det["z"])
            Ts = float(getattr(item.model, "dt", 1.0) or 1.0)
            plot = figures.closid_mimo.signals if self._is_mimo_model(item.model) else figures.closid.signals
            self.show_figure("signals", plot(det["x"], z, Ts, title="Constructed signals x, z"))
        obj = det.get("object")
        curves: list[Curve] = []
        if isinstance(obj, tuple):
            curves = [("N̂", "#1f77b4", obj[0]), ("D̂", "#d62728", obj[1])]
        elif obj is not None and (hasattr(obj, "A") or hasattr(obj, "num") or hasattr(obj, "omega")):
            curves = [("identified object", "#1f77b4", obj)]
        curves.append((item.name, item.color, item.model))
        try:
            self.show_figure("object", figures.bode(curves, title="Identified closed-loop object and plant model"))
        except DataError:
            pass

    # -- multivariable data (issue 15) ------------------------------------------------------------
    def _build_mimo(self) -> None:
        """The object chooser of the indirect method for MIMO data ([DY] Prop. 3.1)."""
        self.mimo_object = self.gui.add_dropdown(
            "object (MIMO indirect)", list(MIMO_OBJECTS), initial_value=MIMO_OBJECTS[0], visible=False,
            hint="closed-loop transfer to identify: GS r1→y (no condition), S r1→u (p ≤ m), "
                 "T r2→y (p ≥ m, only r2), CS r2→u (p = m, only r2)")
        self.mimo_object.on_update(lambda _e: self._visibility())

    def _chosen_data(self):
        try:
            return cast("DataItem", self.ui.actions.item(self.chosen(self.data, what="data set"))).data
        except DataError:  # nothing chosen, or no longer on its board
            return None

    def _is_mimo_data(self) -> bool:
        d = self._chosen_data()
        return d is not None and hasattr(d, "is_siso") and not d.is_siso

    @staticmethod
    def _is_mimo_model(model: LTIModel) -> bool:
        return hasattr(model, "ninputs") and model.ninputs * model.noutputs > 1

    def _mimo_visibility(self) -> None:
        self.mimo_object.visible = self._method() == "indirect" and self._is_mimo_data()

    def _mimo_options(self) -> dict[str, Any]:
        if self._method() != "indirect" or not self._is_mimo_data():
            return {}
        v = self.mimo_object.value
        return {} if v == MIMO_OBJECTS[0] else {"object": v.split()[0]}
