"""Experiment panel (the lab, issue 28): plant, controller, excitation, length, noise; the predicted
band (and margin) redrawn as settings change, the least costly length, and "run" → the data board.

Every number comes from one Session method of :mod:`boards.tools_experiment`
(``predict_experiment``, ``least_costly_experiment``: analyses; ``run_experiment``: an action);
a hidden plant shows up by its name only and its prediction without the model."""
from __future__ import annotations

from typing import Any

import numpy as np
import viser

from engines.data import DataError

from .panel_base import ToolPanel
from .panel_robust import FIXED
from figures.experiment import margin_curve, prediction_band, prediction_ellipse

KINDS = ("prbs", "multisine", "rbs", "chirp", "square")
OPEN_LOOP = "(none: open loop)"


class ExperimentPanel(ToolPanel):
    key = "experiment"
    title = "experiment"
    icon = viser.Icon.FLASK
    width = 520

    def build(self) -> None:
        g = self.gui
        g.add_markdown("Design the experiment before the plant is touched: the prediction (from spectra) "
                       "follows the settings; **least costly** finds the shortest length for a robust margin; "
                       "**run** puts the data on the data board. A *hidden* plant is an exercise: its model "
                       "stays on the server.")
        self.inputs_header()
        self._plants: dict[str, str] = {}
        self.plant = g.add_dropdown("plant", self._plant_options())
        self.controller = self.chooser("controller in the loop", "controller", allow_none=True,
                                       none_label=OPEN_LOOP, slot="current_controller")
        with g.add_folder("excitation"):
            self.kind = g.add_dropdown("signal", list(KINDS), initial_value="multisine")   # no mean: fits an integrator in R
            self.period = g.add_number("period (samples; PRBS: 2ⁿ − 1)", 256, min=4, max=65536, step=1)
            self.wlo = g.add_number("band from (rad/s)", 0.0, min=0.0, step=0.1)
            self.whi = g.add_number("band to (rad/s; 0 = Nyquist)", 0.0, min=0.0, step=0.1)
            self.r_lim = g.add_number("amplitude limit on r", 1.0, min=1e-9, step=0.1)
            self.u_lim = g.add_number("limit on |u| (0 = none)", 0.0, min=0.0, step=0.1)
        self.N = g.add_number("length N (samples)", 1000, min=10, max=10_000_000, step=1)
        self.noise = g.add_number("noise std of e (0 = the plant's own)", 0.0, min=0.0, step=0.01,
                                  hint="scenario and board-model plants; a hidden plant has its own noise")
        self.seed = g.add_number("seed", 0, min=0, step=1)
        with g.add_folder("robust margin (RST controller)", expand_by_default=False):
            self.wmin = g.add_number("ω_min (rad/sample)", 0.2, min=0.001, max=3.0, step=0.01)
            self.zmin = g.add_number("ζ_min", 0.7, min=0.01, max=0.99, step=0.01)
            self.rfix = g.add_dropdown("R_fix of the new design", list(FIXED), initial_value="1 - q⁻¹ (integral action)")
        self.prediction = g.add_markdown("")
        self.plot_slot("band", aspect=0.6)
        self.plot_slot("ellipse", aspect=0.8)
        self.lc_btn = g.add_button("least costly length (RST controller)", icon=viser.Icon.SCALE)
        self.lc_bar = g.add_progress_bar(0.0, visible=False, animated=True)
        self.lc_text = g.add_markdown("")
        self.plot_slot("curve", aspect=0.6)
        self.run_btn, self.bar = self.run_button("run the experiment → data board")
        self.result = g.add_markdown("")
        for h in (self.plant, self.controller, self.kind, self.period, self.wlo, self.whi, self.r_lim, self.u_lim,
                  self.N, self.noise, self.wmin, self.zmin):
            h.on_update(lambda _e: self.predict())
        self.lc_btn.on_click(lambda _e: self.least_costly())
        self.run_btn.on_click(lambda _e: self.run())
        self.predict()

    # -- inputs ----------------------------------------------------------------------------------
    def _plant_options(self) -> list[str]:
        self._plants = {label: key for key, label in self.ui.session.experiment_plants().items()}
        return list(self._plants)

    def refresh(self) -> None:
        super().refresh()
        if self.panel is None:
            return
        opts = self._plant_options()
        if tuple(self.plant.options) != tuple(opts):
            current = self.plant.value
            self.plant.options = opts
            self.plant.value = current if current in opts else opts[0]

    def on_item(self, item_id: str) -> Any:
        """A drop on the lab's zone: a model becomes the plant (the "true" system), a controller the
        controller in the loop."""
        plants = self.ui.session.experiment_plants()
        if item_id not in plants:
            return super().on_item(item_id)   # a controller: its chooser
        self.refresh()
        self.plant.value = plants[item_id]
        self.say_input(f"dropped: **{plants[item_id].split(': ', 1)[-1]}** is now the plant of the experiment")
        return self.plant

    def excitation(self) -> dict[str, Any]:
        """The excitation settings as :func:`boards.tools_experiment.excitation_signal` takes them."""
        kind = self.kind.value
        spec: dict[str, Any] = {"kind": kind, "amplitude": float(self.r_lim.value)}
        period = int(self.period.value)
        if kind == "prbs":
            spec["n_bits"] = max(2, min(20, round(float(period + 1)).bit_length() - 1))
        else:
            spec["period"] = period
        if kind in ("multisine", "rbs", "chirp") and (self.wlo.value > 0 or self.whi.value > 0):
            hi = float(self.whi.value)
            spec["band"] = [float(self.wlo.value), hi if hi > 0 else None]   # None: up to Nyquist
        if self.u_lim.value > 0:
            spec["u_limit"] = float(self.u_lim.value)
        return spec

    def settings(self) -> dict[str, Any]:
        """plant, controller_id, excitation, N, noise: the arguments of the session's lab methods."""
        if self.plant.value not in self._plants:
            raise DataError("choose a plant first")
        plant = self._plants[self.plant.value]
        ctrl = None if self.controller.value == OPEN_LOOP else self.chosen(self.controller, what="controller")
        noise = float(self.noise.value)
        return {"plant": plant, "controller_id": ctrl, "excitation": self.excitation(), "N": int(self.N.value),
                "noise": None if noise <= 0 or plant in self.ui.session.hidden_plants else noise}

    def _region(self) -> tuple[float, float]:
        return float(self.wmin.value), float(self.zmin.value)

    # -- predict, least costly, run -----------------------------------------------------------------
    def predict(self) -> Any:
        """Redraw the prediction (on the tab's worker; returns its future)."""
        return self.ui.run(self._predict_job, title="Experiment prediction")

    def _predict_job(self) -> None:
        try:
            kw = self.settings()
            pred = self.ui.actions.tool("predict_experiment", region=self._region(), **kw)
        except DataError as e:  # a setting that cannot be predicted: said in the panel, not a pop-up
            self.prediction.content = f"_no prediction: {e}_"
            return
        self.prediction.content = f"**predicted**: {pred.summary()}; r amplitude {pred.amplitude:.4g}"
        self.show_figure("band", prediction_band(pred))
        if pred.ellipsoid is not None and np.size(pred.ellipsoid.center) >= 2:
            self.show_figure("ellipse", prediction_ellipse(pred))
        else:  # a hidden plant (its ellipse would show the model) or a one-parameter model
            self.plots["ellipse"].visible = False
        self.last_prediction = pred

    def least_costly(self) -> Any:
        kw = self.settings()
        kw.pop("N")

        def job() -> Any:
            return self.ui.actions.tool("least_costly_experiment", region=self._region(),
                                        Rfix=FIXED[self.rfix.value], **kw)
        return self.ui.run(job, title="Least costly experiment", on_done=self._show_least_costly)

    def _show_least_costly(self, lc: Any) -> None:
        if lc is None:
            return
        self.last_least_costly = lc
        verdict = "reaches" if lc.feasible else "does not reach (longest length tried)"
        self.lc_text.content = (f"**N = {lc.N}** {verdict} the margin {lc.target_margin:g}: predicted "
                                f"{lc.margin:.3g} (lower quantile {lc.margin_low:.3g}). N is set below.")
        if lc.feasible:
            self.N.value = int(lc.N)
        self.show_figure("curve", margin_curve(lc))

    def run(self) -> Any:
        kw = self.settings()
        seed = int(self.seed.value)

        def job() -> Any:
            return self.ui.actions.tool("run_experiment", seed=seed, **kw)
        return self.ui.run(job, title="Run experiment", on_done=self._show_run)

    def _show_run(self, item: Any) -> None:
        if item is None:
            return
        self.last_run = item
        self.result.content = f"**{item.name}** is on the data board.\n\n{item.origin}"

