"""Robust design panel: the Holmberg–Valentinotti–Bonvin procedure as a guided sequence
([HVB] §4, ALGORITHMS §5.1): data filter and pole comparison, the uncertainty ellipse (Fig. 3a),
the D-region with the closed-loop poles for the ellipse boundary (Fig. 3b), fixed factors, the
robust design and its copy to the controller board (steps 2–7); then the optional steps 8–9
([HVB] §3, §6.5): a second experiment with the robust controller in the loop (chosen from the data
board, or simulated on the scenario's own plant), steps 2–4 on it with the pole comparison, and the
internal-model controller (12) with θ̂_Q from (13), judged by STD(e_u) of both controllers on the
same reference.

Every step is one Session method (``robust_estimate`` for steps 2–4, ``robust_ellipsoid``,
``robust_design_step`` for 5–7, ``add_controller`` for the copy, ``robust_second_experiment``,
``robust_reestimate``, ``robust_internal_model`` for 8–9; see ``boards.tools_robust``), so the
session log and a script replay them. The procedure's state is on the boards: steps 2–4 put the
plant model θ̂ on the model board and steps 5–7 start from the model chosen here."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import viser

from engines.data import DataError
from engines.robust import paper_reduction_text

import figures
from .panel_base import ToolPanel

if TYPE_CHECKING:  # names for the annotations only
    from boards.items import Item, ModelItem
    from engines.types import Progress

    from .types import Widget

FIXED = {"none": [1.0], "1 - q⁻¹ (integral action)": [1.0, -1.0], "1 - 0.96 q⁻¹": [1.0, -0.96],
         "1 + q⁻¹ (zero gain at Nyquist)": [1.0, 1.0]}


class RobustPanel(ToolPanel):
    key = "robust"
    title = "robust design"
    icon = viser.Icon.SHIELD
    width = 520

    def build(self) -> None:
        g = self.gui
        self.state: dict[str, Any] = {}   # the results of the steps run so far
        g.add_markdown("Steps of the procedure ([HVB] §4): **1** experiment with the initial controller "
                       "(data below) · **2** data filter · **3** filtered least squares · **4** pole comparison · "
                       "**5** uncertainty ellipse · **6** D-region · **7** robust design · **8** second experiment "
                       "with the robust controller, steps 2–4 on it · **9** internal-model controller (12)–(13).")
        self.inputs_header()
        self.data = self.chooser("1 · data (closed-loop experiment)", "data", slot="working_data")
        self.controller = self.chooser("1 · initial controller", "controller", slot="current_controller")
        self.plant = self.chooser("5–7 · plant model θ̂ (from steps 2–4)", "model")
        with g.add_folder("2–4 · data filter, filtered LS, pole comparison"):
            self.fstruct = g.add_dropdown("filter model", ["armax", "arx"], initial_value="armax")
            self.forder = g.add_number("filter order deg A_c*", 2, min=1, max=10, step=1)
            self.b24 = g.add_button("run steps 2–4", icon=viser.Icon.PLAYER_PLAY)
            self.t24 = g.add_markdown("")
            self.plot_slot("poles", aspect=1.3)
        with g.add_folder("5 · uncertainty ellipse"):
            self.conf = g.add_number("confidence", 0.99, min=0.5, max=0.9999, step=0.01)
            self.b5 = g.add_button("compute ellipse", icon=viser.Icon.PLAYER_PLAY)
            self.plot_slot("ellipse", aspect=1.3)
        with g.add_folder("6–7 · D-region, fixed factors, design"):
            self.wmin = g.add_number("ω_min (rad/sample)", 0.05, min=0.001, max=3.0, step=0.01)
            self.zmin = g.add_number("ζ_min", 0.7, min=0.01, max=0.99, step=0.01)
            self.rfix = g.add_dropdown("R_fix", list(FIXED), initial_value="1 - q⁻¹ (integral action)")
            # S_fix = 1 + q^-1 ([HVB] §6.3, Table 1) so that step 9's S_fix = 1 + q^-1 divides S
            self.sfix = g.add_dropdown("S_fix", list(FIXED), initial_value="1 + q⁻¹ (zero gain at Nyquist)")
            self.b7, self.bar = self.run_button("7 · robust design (search)")
            self.t7 = g.add_markdown("")
            self.plot_slot("dregion", aspect=1.1)
            self.bcheck = g.add_button("7 · check 10,000 sampled plants (batch)", icon=viser.Icon.CHECKLIST)
            self.tcheck = g.add_markdown("")
            self.cname = g.add_text("controller name", "robust RST")
            self.bcopy = g.add_button("copy the controller to the controller board", icon=viser.Icon.COPY, color="green")
        self._build_steps_8_9()
        self.b24.on_click(lambda _e: self.ui.run(self.step2_4, title="steps 2–4"))
        self.b5.on_click(lambda _e: self.ui.run(self.step5, title="step 5"))
        self.b7.on_click(lambda _e: self.ui.run(self.step7, title="step 7", progress_bar=self.bar))
        self.bcopy.on_click(lambda _e: self.ui.run(self.copy_controller, title="copy controller"))
        self.bcheck.on_click(lambda _e: self.ui.run(self.sample_check, title="sample check"))

    def _build_steps_8_9(self) -> None:
        g = self.gui
        with g.add_folder("8 · second experiment with the robust controller"):
            self.loop_ctrl = self.chooser("8 · controller in the loop (robust)", "controller", drops=False)
            self.exp2 = self.chooser("8 · second experiment (data board)", "data", drops=False)
            self.b8sim = g.add_button("8 · run a second experiment (simulated on the scenario's plant)",
                                      icon=viser.Icon.PLAYER_PLAY)
            self.b8 = g.add_button("8 · steps 2–4 on the second experiment", icon=viser.Icon.PLAYER_PLAY)
            self.t8 = g.add_markdown("")
            self.plot_slot("poles2", aspect=1.3)
        with g.add_folder("9 · internal-model controller"):
            self.plant2 = self.chooser("9 · plant re-estimated (θ̂2)", "model", drops=False)
            self.degq = g.add_number("deg Q (dim θ_Q = deg Q + 1)", 1, min=0, max=10, step=1)
            self.rfix9 = g.add_dropdown("R_fix (step 9)", list(FIXED), initial_value="none")
            self.sfix9 = g.add_dropdown("S_fix (step 9)", list(FIXED), initial_value="1 + q⁻¹ (zero gain at Nyquist)")
            self.qname = g.add_text("Q-controller name", "Q-controller")
            self.b9 = g.add_button("9 · estimate θ̂_Q, put the controller on the board", icon=viser.Icon.PLAYER_PLAY,
                                   color="green")
            self.t9 = g.add_markdown("")
            self.plot_slot("eu", aspect=1.3)
        self.b8sim.on_click(lambda _e: self.ui.run(self.step8_experiment, title="second experiment"))
        self.b8.on_click(lambda _e: self.ui.run(self.step8, title="steps 2–4 on the second experiment"))
        self.b9.on_click(lambda _e: self.ui.run(self.step9, title="step 9"))

    # -- the steps ----------------------------------------------------------------------------
    def step2_4(self) -> None:
        r = self.ui.actions.tool("robust_estimate", self.chosen(self.data, what="data set"),
                                 self.chosen(self.controller, what="controller"),
                                 filter_structure=self.fstruct.value, filter_order=int(self.forder.value))
        self.state.update(ls=r.ls, validation=r.validation, filter=r.filter, plant=r.item)
        self.state.pop("design", None)
        th = ", ".join(f"{v:.4f}" for v in r.ls.theta)
        self.t24.content = (f"θ̂ = ({th}) from {r.ls.N} samples, V = {r.ls.V:.3g}\n\n"
                            f"{'**close**' if r.validation.close else '**not close**'}: {r.validation.message}\n\n"
                            f"model {r.item.name!r} on the model board")
        self.show_figure("poles", figures.robust.pole_comparison(r.ls.poles, r.filter.poles))
        self.refresh()
        self._choose(self.plant, r.item)
        return None

    def _plant_id(self) -> str:
        if self.plant.value.startswith("(") and "plant" not in self.state:
            self.step2_4()
        return self.chosen(self.plant, what="plant model (run steps 2–4)")

    def step5(self) -> None:
        pid = self._plant_id()
        ell = self.ui.actions.tool("robust_ellipsoid", pid, confidence=float(self.conf.value))
        names = tuple(getattr(ell.structure, "names", ("θ1", "θ2")))[:2]
        if ell.center.size == 2:
            self.show_figure("ellipse", figures.robust.uncertainty_ellipse(ell, names=names,
                                                                          title=f"{ell.confidence:.0%} uncertainty ellipse"))
        return None

    def step7(self, progress: Progress = None) -> None:
        r = self.ui.actions.tool("robust_design_step", self._plant_id(), confidence=float(self.conf.value),
                                 omega_min=float(self.wmin.value), zeta_min=float(self.zmin.value),
                                 Rfix=FIXED[self.rfix.value], Sfix=FIXED[self.sfix.value], progress=progress)
        self.state["design"], self.state["design_step"] = r.design, r
        res = r.design
        mark = "**robust**" if res.feasible else "**not robust**"
        self.t7.content = f"{mark}: margin μ = {res.margin:.3f}\n\n{res.message}"
        if res.controller is not None:
            self.show_figure("dregion", figures.robust.d_region(
                r.region, boundary_poles=r.boundary_poles, nominal=res.poles,
                title="D-region and closed-loop poles for the ellipse boundary"))
        return None

    def sample_check(self) -> None:
        r = self.state.get("design_step")
        if r is None or r.design.controller is None:
            raise DataError("run step 7 (robust design) first")
        chk = self.ui.actions.robust_sample_check(r.model_id, r.design.controller, confidence=r.ellipsoid.confidence,
                                                  omega_min=r.region.omega_min, zeta_min=r.region.zeta_min)
        where = getattr(self.ui.actions.batch_executor, "describe", lambda: "in this process")()
        verdict = "all inside D" if chk.all_inside else f"**{chk.n_outside} outside D**"
        self.tcheck.content = (f"{chk.n} plants sampled in the {r.ellipsoid.confidence:.0%} ellipsoid "
                               f"(half on its surface): {verdict}; worst depth {chk.worst_depth:.3g} — run on {where}")
        return None

    def copy_controller(self) -> str:
        r = self.state.get("design_step")
        if r is None or r.design.controller is None:
            raise DataError("run step 7 (robust design) first")
        a = self.ui.actions
        plant = cast("ModelItem", a.item(r.model_id))
        name = self.cname.value.strip() or "robust RST"
        origin = (f"robust design from plant model '{plant.name}' ({plant.origin}), ω_min={r.region.omega_min:g}, "
                  f"ζ_min={r.region.zeta_min:g}, R_fix={self.rfix.value}, S_fix={self.sfix.value}")
        item = a.add_controller(r.design.controller, plant.model.dt, name, origin,
                                description=f"margin μ = {r.design.margin:.4g}")
        self.refresh()
        self._choose(self.loop_ctrl, item)
        return f"controller {item.name!r} on the controller board"

    def _choose(self, dd: Widget, item: Item) -> None:
        from .panel_base import _choice_label

        if _choice_label(item) in dd.options:
            dd.value = _choice_label(item)

    # -- steps 8-9 (Session methods) -------------------------------------------------------------
    def step8_experiment(self) -> str:
        a = self.ui.actions
        item = a.robust_second_experiment(self.chosen(self.loop_ctrl, what="controller"),
                                          data_id=self.chosen(self.data, what="data set"))
        self.refresh()
        self._choose(self.exp2, item)
        return f"second experiment {item.name!r} on the data board (simulated)"

    def step8(self) -> None:
        a = self.ui.actions
        r = a.robust_reestimate(self.chosen(self.exp2, what="second experiment"),
                                self.chosen(self.loop_ctrl, what="controller"),
                                filter_structure=self.fstruct.value, filter_order=int(self.forder.value))
        self.state["r8"] = r
        th = ", ".join(f"{v:.4f} ± {sd:.2g}" for v, sd in zip(r.ls.theta, r.item.estimate.std))
        first = self.state.get("ls")
        comp = ""
        if first is not None and first.theta.size == r.ls.theta.size:
            rel = ", ".join(f"{100 * (b / a_ - 1):+.1f} %" for a_, b in zip(first.theta, r.ls.theta) if a_ != 0)
            comp = f" (vs step 3: {rel})"
        self.t8.content = (f"θ̂2 = ({th}){comp} from {r.ls.N} samples\n\n"
                           f"{'**close**' if r.validation.close else '**not close**'}: {r.validation.message}\n\n"
                           f"model {r.item.name!r} on the model board")
        self.show_figure("poles2", figures.robust.pole_comparison(
            r.ls.poles, r.filter.poles, title="Step 8: closed-loop poles on the second experiment, model vs. filter"))
        self.refresh()
        self._choose(self.plant2, r.item)
        return None

    def step9(self) -> str:
        a = self.ui.actions
        r = a.robust_internal_model(self.chosen(self.exp2, what="second experiment"),
                                    self.chosen(self.loop_ctrl, what="controller"),
                                    self.chosen(self.plant2, what="plant model (θ̂2)"),
                                    deg_q=int(self.degq.value), Rfix=FIXED[self.rfix9.value],
                                    Sfix=FIXED[self.sfix9.value], name=self.qname.value.strip() or None)
        im, cmp = r.result, r.comparison
        th = ", ".join(f"{q:.4g} ± {sd:.2g}" for q, sd in zip(im.theta_Q, im.std))
        poles = ", ".join(f"{z:.4f}" for z in im.poles_after)
        warn = f"**{r.caveat}**\n\n" if r.caveat else ""
        self.t9.content = (f"{warn}θ̂_Q = ({th})\n\nSTD(e_u): {cmp.std_before:.4g} → {cmp.std_after:.4g} "
                           f"(**{100 * cmp.reduction:.1f} % lower** at deg Q = {int(self.degq.value)}, {r.kind}; "
                           f"{paper_reduction_text(int(self.degq.value))})\n\n"
                           f"nominal closed-loop poles unchanged (max shift {im.pole_shift:.1e}): {poles}\n\n"
                           f"controller {r.item.name!r} on the controller board")
        self.show_figure("eu", figures.robust.unmodeled_responses(cmp, before=self.loop_ctrl.value.rsplit(" · ", 1)[0],
                                                                after=r.item.name, kind=r.kind))
        if r.caveat:   # said where the user looks now, not only in the step's text
            self.ui.notify("Step 9", r.caveat, error=True)
        return f"controller {r.item.name!r} on the controller board" + (f" ({r.caveat})" if r.caveat else "")
