"""Robust design panel: the Holmberg–Valentinotti–Bonvin procedure as a guided sequence
([HVB] §4, ALGORITHMS §5.1): data filter and pole comparison, the uncertainty ellipse (Fig. 3a),
the D-region with the closed-loop poles for the ellipse boundary (Fig. 3b), fixed factors, the
robust design, the simulated closed loop with the new controller, and the copy of the controller
to the controller board.

Steps 2–8 are computations shown in the panel (they change nothing); only the last step changes
the session (one ``Session.add`` of the designed controller)."""
from __future__ import annotations

import numpy as np
import viser

from engines.data import DataError

from . import views
from .panel_base import ToolPanel

FIXED = {"none": [1.0], "1 - q⁻¹ (integral action)": [1.0, -1.0], "1 - 0.96 q⁻¹": [1.0, -0.96],
         "1 + q⁻¹ (zero gain at Nyquist)": [1.0, 1.0]}


class RobustPanel(ToolPanel):
    key = "robust"
    title = "robust design"
    icon = viser.Icon.SHIELD
    width = 540

    def build(self):
        g = self.gui
        self.state = {}
        g.add_markdown("Steps of the procedure ([HVB] §4): **1** experiment with the initial controller "
                       "(data below) · **2** data filter · **3** filtered least squares · **4** pole comparison · "
                       "**5** uncertainty ellipse · **6** D-region · **7** robust design · **8–9** new experiment, "
                       "internal model (use the result as initial controller of a new run).")
        self.data = self.chooser("1 · data (closed-loop experiment)", "data", slot="working_data")
        self.controller = self.chooser("1 · initial controller", "controller", slot="current_controller")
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
            self.sfix = g.add_dropdown("S_fix", list(FIXED), initial_value="none")
            self.b7, self.bar = self.run_button("7 · robust design (search)")
            self.t7 = g.add_markdown("")
            self.plot_slot("dregion", aspect=1.1)
        with g.add_folder("8–9 · closed loop with the new controller, copy"):
            self.b8 = g.add_button("simulate the closed loop", icon=viser.Icon.CHART_LINE)
            self.plot_slot("sim", aspect=1.3)
            self.cname = g.add_text("controller name", "robust RST")
            self.b9 = g.add_button("copy the controller to the controller board", icon=viser.Icon.COPY, color="green")
        self.b24.on_click(lambda _e: self.ui.run(self.step2_4, title="steps 2–4"))
        self.b5.on_click(lambda _e: self.ui.run(self.step5, title="step 5"))
        self.b7.on_click(lambda _e: self.ui.run(self.step7, title="step 7", progress_bar=self.bar))
        self.b8.on_click(lambda _e: self.ui.run(self.step8, title="closed loop"))
        self.b9.on_click(lambda _e: self.ui.run(self.step9, title="copy controller"))

    # -- the steps ----------------------------------------------------------------------------
    def _inputs(self):
        a = self.ui.actions
        d = a.item(self.chosen(self.data, what="data set"))
        c = a.item(self.chosen(self.controller, what="controller"))
        return d, c

    def step2_4(self):
        from engines import robust

        d, c = self._inputs()
        filt = robust.data_filter(d.data, c.controller, structure=self.fstruct.value, order=int(self.forder.value))
        ls = robust.filtered_ls(d.data, c.controller, filt)
        val = robust.validate(ls, filt)
        self.state.update(data=d, controller=c, filter=filt, ls=ls, validation=val)
        self.state.pop("ellipsoid", None)
        self.state.pop("design", None)
        th = ", ".join(f"{v:.4f}" for v in ls.theta)
        self.t24.content = (f"θ̂ = ({th}) from {ls.N} samples, V = {ls.V:.3g}\n\n"
                            f"{'**close**' if val.close else '**not close**'}: {val.message}")
        self.show_figure("poles", views.robust.pole_comparison(ls.poles, filt.poles))
        return None

    def step5(self):
        from engines import robust

        if "ls" not in self.state:
            self.step2_4()
        ell = robust.ellipsoid(self.state["ls"], confidence=float(self.conf.value))
        self.state["ellipsoid"] = ell
        names = tuple(getattr(self.state["ls"].structure, "names", ("θ1", "θ2")))[:2]
        if ell.center.size == 2:
            self.show_figure("ellipse", views.robust.uncertainty_ellipse(ell.center, ell.P, names=names,
                                                                          title=f"{ell.confidence:.0%} uncertainty ellipse"))
        return None

    def _region(self):
        from engines import robust

        return robust.DRegion(float(self.wmin.value), float(self.zmin.value))

    def _boundary_poles(self, rst):
        from engines import poly, robust

        ell = self.state["ellipsoid"]
        if ell.center.size != 2:
            return []
        return [poly.roots(robust.closed_loop_poly(th, rst, self.state["ls"].structure)) for th in ell.boundary(120)]

    def step7(self, progress=None):
        from engines import robust

        if "ellipsoid" not in self.state:
            self.step5()
        ls, ell = self.state["ls"], self.state["ellipsoid"]
        res = robust.design(ls.theta, ell, self._region(), Rfix=FIXED[self.rfix.value], Sfix=FIXED[self.sfix.value],
                            structure=ls.structure, progress=progress)
        self.state["design"] = res
        mark = "**robust**" if res.feasible else "**not robust**"
        self.t7.content = f"{mark}: margin μ = {res.margin:.3f}\n\n{res.message}"
        if res.controller is not None:
            self.show_figure("dregion", views.robust.d_region(
                float(self.wmin.value), float(self.zmin.value), boundary_poles=self._boundary_poles(res.controller),
                nominal=res.poles, title="D-region and closed-loop poles for the ellipse boundary"))
        return None

    def _new_controller(self):
        res = self.state.get("design")
        if res is None or res.controller is None:
            raise DataError("run step 7 (robust design) first")
        return res

    def step8(self):
        from engines.lti import loop_ss, lsim

        res = self._new_controller()
        d = self.state["data"].data
        plant = self.state["ls"].model(d.Ts)
        rst = res.controller
        C = rst.to_lti(d.Ts)
        # Holmberg's reference enters as r1 = (T/R) r; simulate a unit square wave like the experiment
        N = d.N
        r = np.where((np.arange(N) * d.Ts) % 1.0 < 0.5, 1.0, -1.0)
        from scipy.signal import lfilter

        r1 = lfilter(np.atleast_1d(rst.T), np.atleast_1d(rst.R), r)
        Y = lsim(loop_ss(plant, C), np.column_stack([np.zeros(N), r1]))
        from engines.data import TimeData

        sim = TimeData(Y[:, 1], Y[:, 0], r1=r1, Ts=d.Ts, name="new loop")
        fig = views.time_series([("new controller", "#d62728", sim)])
        fig.update_layout(title=dict(text="Simulated closed loop with the new controller (model θ̂)"))
        self.show_figure("sim", fig)
        return None

    def step9(self):
        res = self._new_controller()
        d, c = self.state["data"], self.state["controller"]
        name = self.cname.value.strip() or "robust RST"
        origin = (f"robust design from data '{d.name}' with controller '{c.name}', ω_min={self.wmin.value:g}, "
                  f"ζ_min={self.zmin.value:g}, R_fix={self.rfix.value}, S_fix={self.sfix.value}")
        item = self.ui.actions.add_controller(res.controller, d.data.Ts, name, origin,
                                              description=f"margin μ = {res.margin:.4g}")
        return f"controller {item.name!r} on the controller board"
