"""The "scan orders" controls shared by the open-loop identification panel and CLOSID's step 2:
family and criterion choosers, order ranges, scan with a progress bar and cancel, the
criterion-vs-parameters plot and the candidate to keep (plotly clicks do not reach Python, so the
candidate is chosen by its row number, shown in the plot's hover and the table)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Sequence

import viser

from engines.data import DataError
from engines.estimate.select import CRITERIA, FAMILIES

import figures
from .faults import cosmetic

if TYPE_CHECKING:  # names for the annotations only
    from boards.items import ModelItem
    from engines.estimate.select import Scan
    from engines.types import Progress

    from .panel_base import ToolPanel


#: default text of each order range field
DEFAULT_RANGES = {"na": "1:5", "nb": "1:5", "nc": "1:3", "nd": "1:3", "nf": "1:4", "nk": "1", "nx": "1:8"}


def parse_range(name: str, text: object) -> range | list[int] | int:
    """``"1:5"`` -> range(1, 6) (inclusive), ``"1:9:2"`` -> range(1, 10, 2), ``"3"`` -> 3, ``"1,2,4"`` -> [1, 2, 4]."""
    t = str(text).strip()
    try:
        if ":" in t:
            parts = [int(p) for p in t.split(":")]
            if len(parts) not in (2, 3):
                raise ValueError
            step = parts[2] if len(parts) == 3 else 1
            if step <= 0:
                raise ValueError
            return range(parts[0], parts[1] + 1, step)
        if "," in t:
            return [int(p) for p in t.split(",") if p.strip()]
        return int(t)
    except ValueError:
        raise DataError(f"{name} range must look like 3, 1:5 (inclusive), 1:9:2 or 1,2,4; got {text!r}") from None


class ScanControls:
    """Widgets and callbacks of one order scan inside a tool panel.

    Parameters
    ----------
    panel : ToolPanel
        The panel (its gui context must be open when this is built).
    run_scan : callable(family, criterion, orders, progress) -> Scan
        Calls the session (through the panel's actions) with the panel's data choices.
    on_kept : callable(item), optional
        Called with the model item of a kept candidate.
    families : sequence of str
    key : str
        Plot slot name.
    """

    def __init__(self, panel: ToolPanel, run_scan: Callable[[str, str, dict[str, Any], Progress], Scan],
                 on_kept: Callable[[ModelItem], object] | None = None, families: Sequence[str] = tuple(FAMILIES),
                 key: str = "scan") -> None:
        self.panel, self.run_scan, self.on_kept, self.key = panel, run_scan, on_kept, key
        g = panel.gui
        self.scan: Scan | None = None
        self._cancel = False
        self.family = g.add_dropdown("family", list(families), initial_value=list(families)[0])
        self.criterion = g.add_dropdown("criterion", list(CRITERIA), initial_value="mdl",
                                        hint="mdl = BIC; validation = loss on the validation data")
        self.ranges = {k: g.add_text(f"{k} range", DEFAULT_RANGES[k]) for k in DEFAULT_RANGES}
        self.scan_btn = g.add_button("scan orders", icon=viser.Icon.SEARCH, color="green")
        self.bar = g.add_progress_bar(0.0, visible=False, animated=True)
        self.cancel_btn = g.add_button("cancel scan", icon=viser.Icon.X, color="red")
        panel.plot_slot(key, aspect=1.4)
        self.table = g.add_markdown("")
        self.row = g.add_number("candidate row to keep", 0, min=0, step=1)
        self.keep_btn = g.add_button("keep candidate (fit it, put on the model board)", icon=viser.Icon.CHECK)
        self.family.on_update(lambda _e: self.visibility())
        self.scan_btn.on_click(lambda _e: self.start())
        self.cancel_btn.on_click(lambda _e: self.cancel())
        self.keep_btn.on_click(lambda _e: self.keep())
        self.visibility()

    def visibility(self) -> None:
        used = FAMILIES[self.family.value]
        for k, h in self.ranges.items():
            h.visible = k in used

    def orders(self) -> dict[str, range | list[int] | int]:
        return {k: parse_range(k, self.ranges[k].value) for k in FAMILIES[self.family.value]}

    # -- scan ----------------------------------------------------------------------------------------
    def progress(self, frac: float, msg: str = "") -> bool:
        try:
            self.bar.value = float(max(0.0, min(1.0, frac))) * 100.0
        except Exception:
            cosmetic("scan progress bar")
        return not self._cancel

    def cancel(self) -> None:
        """Runs in viser's callback threads while the scan runs on the client's worker."""
        self._cancel = True

    def start(self) -> None:
        try:
            orders = self.orders()
        except Exception as e:  # a refusal of the orders (or a bug): nothing runs
            self.panel.ui.fault(e, "Scan")
            return
        self._cancel = False
        self.bar.value, self.bar.visible = 0.0, True
        self.panel.ui.run(self.run_scan, self.family.value, self.criterion.value, orders, self.progress,
                          title="Order scan", on_done=self.show)

    def show(self, sc: Scan | None) -> None:
        self.bar.visible = False
        if sc is None:
            return
        self.scan = sc
        try:
            self.panel.show_figure(self.key, figures.selection.scan(sc.plot_data()))
        except Exception as e:  # no plot of this scan; its table still shows
            self.panel.ui.fault(e, "Scan")
        self.table.content = self.summary(sc)
        if sc.best_index is not None:
            self.row.value = sc.best_index

    @staticmethod
    def summary(sc: Scan, top: int = 8) -> str:
        ok = sorted((i for i, r in enumerate(sc.table) if r["error"] is None), key=lambda i: sc.table[i]["criterion"])
        failed = sum(r["error"] not in (None, "cancelled") for r in sc.table)
        head = f"**{sc.family} scan, {len(sc.table)} candidates**"
        if sc.cancelled:
            ran = sum(r["error"] != "cancelled" for r in sc.table)
            head += f" — **cancelled** after {ran} of {len(sc.table)} candidates"
        if failed:
            head += f" · {failed} failed (see their rows)"
        lines = [head, "", "| row | orders | d | " + sc.criterion + " | fit % |", "|---|---|---|---|---|"]
        for i in ok[:top]:
            r = sc.table[i]
            lines.append(f"| {i}{' ★' if i == sc.best_index else ''} | "
                         + " ".join(f"{k}={r[k]}" for k in sc.order_names)
                         + f" | {r['n_parameters']} | {r['criterion']:.4g} | {r['fit']:.1f} |")
        return "\n".join(lines)

    # -- keep ------------------------------------------------------------------------------------------
    def keep(self) -> None:
        if self.scan is None:
            self.panel.ui.notify("Keep candidate", "run a scan first", error=True)
            return
        self.panel.ui.run(self.panel.ui.actions.keep_candidate, self.scan, int(self.row.value),
                          title="Keep candidate", on_done=self.kept)

    def kept(self, item: ModelItem | None) -> None:
        if item is not None and self.on_kept is not None:
            self.on_kept(item)
