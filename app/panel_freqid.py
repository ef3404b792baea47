"""FREQID panel: least squares / maximum amplitude, discrete/continuous, left/right MFD, orders,
weighting (inverse / none / advanced with the weight editor), SK iteration options, a progress bar
with the criterion per iteration, and FREQID's model dialog ([FQ] §3.1, :meth:`_model_dialog`):
before a model goes on the model board the user sets its name, description and the frequency
range in which it is evaluated (kept on the model item, used by its icon and the Bode views)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, cast

import numpy as np
import viser

from engines.data import DataError

import figures
from .panel_base import ToolPanel

if TYPE_CHECKING:  # names for the annotations only
    from boards.items import FrequencyItem, ModelItem
    from engines.data import FreqData
    from engines.types import Progress


class FreqidPanel(ToolPanel):
    key = "freqid"
    title = "FREQID"
    icon = viser.Icon.WAVE_SINE

    def build(self) -> None:
        g = self.gui
        self.weight_fd: FreqData | None = None   # the weight being edited (engines.data.FreqData)
        self.inputs_header()
        self.data = self.chooser("frequency data", "frequency")
        self.method = g.add_dropdown("criterion", ["least squares", "maximum amplitude"], initial_value="least squares")
        self.domain = g.add_dropdown("model", ["discrete", "continuous"], initial_value="discrete")
        self.mfd = g.add_dropdown("MFD", ["left", "right"], initial_value="left")
        self.na = g.add_number("poles na", 4, min=0, max=200, step=1)
        self.nb = g.add_number("zeros nb", 2, min=0, max=200, step=1)
        with g.add_folder("weighting"):
            self.weight = g.add_dropdown("weighting", ["inverse", "none", "advanced"], initial_value="inverse")
            self.wsrc = self.chooser("weight item", "frequency", allow_none=True, none_label="(inverse of the data)",
                                     drops=False)
            self.wa = g.add_number("interval from ω (rad/s)", 0.1, min=0.0, step=0.01)
            self.wb = g.add_number("interval to ω (rad/s)", 1.0, min=0.0, step=0.01)
            self.wdrag = g.add_number("shape at ω (rad/s)", 0.3, min=0.0, step=0.01)
            self.wlevel = g.add_number("shape to level (dB)", 0.0, step=1.0)
            self.wops = g.add_button_group("edit", ["load", "smooth", "integrate", "differentiate", "shape"])
            self.wsave = g.add_button("put weight on the frequency board", icon=viser.Icon.DEVICE_FLOPPY)
            self.plot_slot("weight")
        with g.add_folder("iterations"):
            self.iters = g.add_number("max. iterations", 100, min=1, max=500, step=1)
            self.tol = g.add_number("tolerance 10^x, x =", -10, min=-16, max=0, step=1)
        self.run_btn, self.bar = self.run_button("fit and put on the model board")
        self.result = g.add_markdown("")
        self.plot_slot("criterion", aspect=1.8)
        self.plot_slot("fit")
        self.plot_slot("fit_matrix", aspect=0.9)   # MIMO data: matrix of Bode magnitude plots
        self.wops.on_click(lambda e: self.ui.run(self._edit_weight, self.wops.value, title="Weight editor"))
        self.wsave.on_click(lambda _e: self.ui.run(self._save_weight, title="Weight"))
        self.run_btn.on_click(lambda _e: self._run())

    def refresh(self) -> None:
        super().refresh()
        if self.panel is None:
            return
        # the model domain and the editor's interval follow the data: continuous for a FreqData
        # without Ts, the interval inside its band
        v = self.data.value
        if v != getattr(self, "_domain_for", None):
            self._domain_for = v
            try:
                fd = cast("FrequencyItem", self.ui.actions.item(self.chosen(self.data))).data
                self.domain.value = "discrete" if fd.Ts else "continuous"
                self._default_interval(fd)
                # a weight belongs to its data set: an "advanced" weight made for the previous
                # data is dropped and the weighting goes back to the default (issue 30 item 8)
                self.weight_fd = None
                if self.weight.value == "advanced":
                    self.weight.value = "inverse"
            except DataError:
                pass

    # -- weight editor -----------------------------------------------------------------------------
    def _edit_weight(self, op: str) -> None:
        """One editor operation = one session action (``Session.weight_operation``)."""
        a = self.ui.actions
        fid = self.chosen(self.data, what="frequency data set")
        fd = cast("FrequencyItem", a.item(fid)).data
        if op == "load" or self.weight_fd is None:
            wid = self.chosen(self.wsrc, required=False)
            self.weight_fd = (a.tool("weight_operation", "inverse", fid) if wid is None
                              else cast("FrequencyItem", a.item(wid)).data)
            if op == "load":
                return self._draw_weight(fd)
        lo, hi = float(self.wa.value), float(self.wb.value)
        extra: dict[str, Any] = ({"drag": float(self.wdrag.value), "level_db": float(self.wlevel.value)}
                                 if op == "shape" else {})
        self.weight_fd = a.tool("weight_operation", op, self.weight_fd, lo, hi, **extra)
        self.weight.value = "advanced"
        return self._draw_weight(fd)

    def _draw_weight(self, fd: FreqData) -> None:
        assert self.weight_fd is not None  # the caller has just loaded or edited it
        self.show_figure("weight", figures.freqid.weight(self.weight_fd, intervals=[(self.wa.value, self.wb.value)],
                                                       data=fd))
        return None

    def _default_interval(self, fd: FreqData) -> None:
        """The editor's interval inside the data: the middle decade of its band (log scale), and
        "shape at ω" at the interval's middle (log scale), so that *shape* works at once."""
        w = np.asarray(fd.omega, float)
        w = w[w > 0]
        if w.size < 2:
            return
        lo, hi = np.log10(w.min()), np.log10(w.max())
        mid = 0.5 * (lo + hi)
        half = min(0.5, 0.25 * (hi - lo))
        self.wa.value, self.wb.value = float(f"{10 ** (mid - half):.4g}"), float(f"{10 ** (mid + half):.4g}")
        self.wdrag.value = float(f"{10 ** mid:.4g}")

    def _save_weight(self) -> str:
        if self.weight_fd is None:
            raise DataError("load or edit a weight first")
        data = self.ui.actions.item(self.chosen(self.data, what="frequency data set"))
        item = self.ui.actions.add_weight(self.weight_fd, name=f"weight for {data.name}")
        return f"weight {item.name!r} on the frequency board"

    # -- fit ----------------------------------------------------------------------------------------
    def options(self, fid: str | None = None) -> dict[str, Any]:
        """The fit's keyword options; ``fid``: the data they are for (an advanced weight is checked
        against its frequencies here, before the model dialog, not by the fit after it)."""
        opts: dict[str, Any] = {"domain": self.domain.value, "iterations": int(self.iters.value),
                                "tol": 10.0 ** float(self.tol.value)}
        if self.method.value == "least squares":
            opts["mfd"] = self.mfd.value
        w = self.weight.value
        if w == "advanced":
            if self.weight_fd is None:
                wid = self.chosen(self.wsrc, required=False)
                if wid is None:
                    raise DataError("advanced weighting: load a weight in the editor first")
                self.weight_fd = cast("FrequencyItem", self.ui.actions.item(wid)).data
            if fid is not None:
                self._check_weight(self.weight_fd, cast("FrequencyItem", self.ui.actions.item(fid)))
            opts["weight"] = self.weight_fd
        else:
            opts["weight"] = w
        return opts

    @staticmethod
    def _check_weight(w: FreqData, fd_item: FrequencyItem) -> None:
        """Refuse an advanced weight that is not on the data's frequency grid."""
        fd = fd_item.data
        if w.K != fd.K or not np.allclose(w.omega, fd.omega, rtol=1e-12, atol=0):
            raise DataError(f"advanced weighting: the weight has {w.K} frequencies from {w.omega.min():.4g} to "
                            f"{w.omega.max():.4g} rad/s, not those of {fd_item.name!r} ({fd.K} from "
                            f"{fd.omega.min():.4g} to {fd.omega.max():.4g}); load a weight made for this data "
                            "in the editor, or choose the weighting 'inverse' or 'none'")

    def _run(self) -> None:
        try:
            fid = self.chosen(self.data, what="frequency data set")
            opts = self.options(fid)
        except Exception as e:  # a refusal of the inputs (or a bug): nothing runs
            self.ui.fault(e, "FREQID")
            return
        method = "ls" if self.method.value == "least squares" else "max"
        self._model_dialog(fid, int(self.na.value), int(self.nb.value), method, opts)

    # -- FREQID's model dialog ([FQ] §3.1) --------------------------------------------------------
    def _model_dialog(self, fid: str, na: int, nb: int, method: str, opts: dict[str, Any]) -> Callable[..., None]:
        """Name, description and evaluation range of the new model, asked before it goes on the board."""
        fd = cast("FrequencyItem", self.ui.actions.item(fid)).data
        w = np.asarray(fd.omega, float)
        lo = float(w[w > 0].min()) if np.any(w > 0) else 1e-3
        hi = float(w.max()) if not fd.Ts else min(float(w.max()), float(np.pi / fd.Ts))
        last = getattr(self, "dialog_values", {})
        self.modal = m = self.gui.add_modal("FREQID: the new model")
        with m:
            self.name = self.gui.add_text("name", last.get("name", ""))
            # the description is this model's own: not the previous model's (issue 30 item 8)
            self.desc = self.gui.add_text("description", "")
            self.w_from = self.gui.add_number("evaluate from ω (rad/s)", lo, min=0.0, step=lo / 10)
            self.w_to = self.gui.add_number("evaluate to ω (rad/s)", hi, min=0.0, step=hi / 100)
            ok = self.gui.add_button("put the new model on the board", icon=viser.Icon.CHECK, color="green")
            cancel = self.gui.add_button("cancel", icon=viser.Icon.X, color="gray")

        def confirm(_e: object = None) -> None:
            vals = self.dialog_values = {"name": self.name.value.strip(), "description": self.desc.value.strip(),
                                         "omega_range": (float(self.w_from.value), float(self.w_to.value))}
            m.close()
            self.ui.run(self._fit, fid, na, nb, method, opts, name=vals["name"] or None,
                        description=vals["description"], omega_range=vals["omega_range"],
                        title="FREQID", progress_bar=self.bar, on_done=self._show_result)

        ok.on_click(confirm)
        cancel.on_click(lambda _e: m.close())
        return confirm

    def _fit(self, fid: str, na: int, nb: int, method: str, opts: dict[str, Any], progress: Progress = None,
             name: str | None = None, description: str = "",
             omega_range: tuple[float, float] | None = None) -> ModelItem:
        return self.ui.actions.freqid(fid, na, nb, method=method, progress=progress, name=name,
                                      description=description, omega_range=omega_range, **opts)

    def _show_result(self, item: ModelItem | None) -> None:
        if item is None:
            return
        est = item.estimate
        self.result.content = f"**{item.name}** is on the model board.\n\n" + item.info()
        hist = (est.details or {}).get("history")
        if hist is not None and len(hist):
            title = ("max-amplitude iterations: criterion per iteration" if est.method in ("freqid.max", "freqid.fit_max")
                     else "SK iterations: criterion per iteration")
            self.show_figure("criterion", figures.freqid.criterion(hist, title=title))
        try:
            fd_item = cast("FrequencyItem", self.ui.actions.item(self.chosen(self.data)))
            if fd_item.data.shape != (1, 1):
                return self._show_mimo(item, fd_item)
            self.plots["fit_matrix"].visible = False
            grid = item.evaluation_grid()
            self.show_figure("fit", figures.bode([(item.name, item.color, item.model)],
                                               data=[(fd_item.name, None, fd_item.data)],
                                               title="Frequency response: data and model",
                                               omegas=None if grid is None else {item.name: grid}))
        except DataError:
            pass

    def _show_mimo(self, item: ModelItem, fd_item: FrequencyItem) -> None:
        """MIMO result: p x m Bode magnitudes (data and model), the fit per element, McMillan degree
        (computed by the fit action, ``Session.fit_freqid``: ``details["element_fit"]``, ``["mcmillan"]``)."""
        det = item.estimate.details or {}
        fit, mcm = det.get("element_fit"), det.get("mcmillan")
        self.plots["fit"].visible = False
        if fit is not None and mcm is not None:   # (always, for a model made by the fit action)
            fit, mcm = np.asarray(fit, float), int(mcm)
            rows = [" | ".join(f"{v:.1f}" for v in row) for row in fit]
            p, m = fit.shape
            table = ("| " + " | ".join(f"u{j + 1}" for j in range(m)) + " |\n|" + "---|" * m + "\n"
                     + "\n".join(f"| {row} |" for row in rows))
            self.result.content += (f"\n\n**McMillan degree {mcm}** · fit per element (%), "
                                    f"rows y1..y{p}:\n\n{table}")
        self.show_figure("fit_matrix", figures.freqid.bode_matrix(
            [(item.name, item.color, item.model)], data=[(fd_item.name, None, fd_item.data)],
            fits=None if fit is None else {item.name: fit}, mcmillan=None if mcm is None else {item.name: mcm}))
