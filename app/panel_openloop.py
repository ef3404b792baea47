"""Open-loop identification tool: estimation / validation split, order scan (SITB ``arxstruc`` /
``selstruc`` on ARX, ARMAX, OE, BJ, FIR, N4SID), keep a candidate, and its residual test."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import viser

import figures
from .panel_base import ToolPanel
from .scan_controls import ScanControls

if TYPE_CHECKING:  # names for the annotations only
    from boards.items import ModelItem
    from engines.estimate.select import Scan
    from engines.types import Progress


class OpenLoopPanel(ToolPanel):
    key = "openloop"
    title = "open-loop identification"
    icon = viser.Icon.CHART_DOTS
    width = 520

    def build(self) -> None:
        g = self.gui
        self.inputs_header()
        self.data = self.chooser("estimation data", "data", slot="working_data")
        self.validation = self.chooser("validation data", "data", allow_none=True, slot="validation_data", drops=False)
        with g.add_folder("split the data", expand_by_default=False):
            self.fraction = g.add_slider("estimation part", 0.1, 0.9, 0.05, 0.5)
            self.split_btn = g.add_button("split into estimation / validation data", icon=viser.Icon.SCISSORS)
        with g.add_folder("scan orders"):
            batch = self.ui.actions.batch_executor
            g.add_markdown(f"_candidates run on: {getattr(batch, 'describe', lambda: 'this process')()}_")
            self.controls = ScanControls(self, self._run_scan, on_kept=self._kept)
        with g.add_folder("residual test of the kept model"):
            self.result = g.add_markdown("")
            self.plot_slot("resid", aspect=1.3)
        self.split_btn.on_click(lambda _e: self._split())

    def _split(self) -> None:
        data_id = self.chosen(self.data, what="data set")
        self.ui.run(self.ui.actions.split_data, data_id, fraction=float(self.fraction.value), title="Split data")

    def _run_scan(self, family: str, criterion: str, orders: dict[str, Any], progress: Progress) -> Scan:
        data_id = self.chosen(self.data, what="data set")
        val_id = self.chosen(self.validation, required=False)
        return self.ui.actions.scan_orders(family, data_id=data_id, criterion=criterion, validation_id=val_id,
                                           progress=progress, **orders)

    def _kept(self, item: ModelItem) -> None:
        self.result.content = f"**{item.name}** is on the model board.\n\n" + item.info()
        val_id = self.chosen(self.validation, required=False) or self.chosen(self.data, what="data set")

        def show(rt: Any) -> None:
            if rt is not None:
                self.show_figure("resid", figures.selection.residual_tests([(item.name, item.color, rt)]))

        self.ui.run(self.ui.actions.residual_analysis, item.id, data_id=val_id, title="Residual test", on_done=show)
