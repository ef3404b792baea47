"""Common frame of the tool panels: a movable viser panel (``client.gui.add_panel``) with tabs,
item choosers, a Run button with a progress bar, and plots that keep the user's zoom."""
from __future__ import annotations

from typing import TYPE_CHECKING, Literal, TypeAlias, overload

import plotly.graph_objects as go
import viser

from engines.data import DataError

from .faults import cosmetic
from .viser_compat import set_plotly_figure

if TYPE_CHECKING:  # names for the annotations only
    from boards.items import Item
    from boards.session import Session

    from .client import ClientUI
    from .types import Gui, Widget

#: a chooser: (dropdown, kind, none label or None, default slot(s), takes drops)
Chooser: TypeAlias = "tuple[Widget, str, str | None, str | tuple[str, ...] | None, bool]"
#: the least aspect (height / width) of a plot limited in height (:attr:`ToolPanel.plot_max_height`):
#: a view in a window wider than tall stays readable
LEAST_ASPECT = 0.35
#: px a plot is narrower than its panel (the panel's padding, its scroll bar)
PLOT_INSET_PX = 30


def _choice_label(item: Item) -> str:
    return f"{item.name} · {item.id[:4]}"


class ToolPanel:
    #: the panel's name in ``ClientUI.panels`` (each tool sets its own)
    key: str
    title = "tool"
    icon: viser.IconName = viser.Icon.TOOL
    width = 520

    def __init__(self, ui: ClientUI) -> None:
        self.ui = ui
        self.gui: Gui = ui.client.gui  # Any: the widgets' `value` is set (app.types)
        self.panel: viser.PanelHandle | None = None
        self.plots: dict[str, Widget] = {}
        self._aspects: dict[str, tuple[float, float | None]] = {}  # plot key -> (aspect, minimum)
        # the px a plot is drawn wide and at most tall: the panel's width (less its padding) and no
        # limit, unless the panel is set wider (the evaluation panel's large views)
        self.plot_width: float = self.width - PLOT_INSET_PX
        self.plot_max_height: float | None = None
        self._choosers: list[Chooser] = []
        self.input_note: Widget | None = None  # the line at the top that says what a drop set
        self._slot_seen: dict[int, str | None] = {}  # id(dropdown) -> slot value at the last refresh
        import threading

        self.lock = threading.RLock()  # a close waits for a draw in progress (no removed handles)

    # -- life cycle -------------------------------------------------------------------------------
    def show(self, item_id: str | None = None) -> None:
        if self.panel is None:
            self.panel = self.gui.add_panel()
            with self.panel.add_tab(self.title, self.icon):
                self.build()
                close = self.gui.add_button("close panel", icon=viser.Icon.X, color="gray")
                close.on_click(lambda _e: self.ui.close_tool(self.key))
            self.place()
        else:
            try:
                self.panel.expand()
            except Exception:
                cosmetic("panel expand")
        self.refresh()
        if item_id is not None:
            self.on_item(item_id)

    def place(self) -> None:
        """Dock the panel on the right, in the side panel's place: the side panel folds to its rail
        (one click on the rail brings it back), so the desk keeps most of the window (≈ 940 px of
        1500; docs/app.md, "Layout"). A second tool shares the column of the first (tabs of one
        tool area would hide the first tool's run). The desk refits to the canvas that remains."""
        gui = self.gui
        panel = self.panel
        assert panel is not None, "place() follows the panel's creation in show()"
        others = [p for p in list(self.ui.panels.values())
                  if p is not self and isinstance(p, ToolPanel) and p.panel is not None]
        try:
            gui.main_panel.minimize()
        except Exception:  # viser without placement commands: the panel docks anyway
            cosmetic("side panel minimize")
        if others:
            first = others[-1].panel
            assert first is not None  # `others` are the open ones
            panel.dock_below(first)  # into the column of the first: it has its width
        else:
            panel.dock_right()
            # once more when the browser has made the dock region (the canvas narrows: the desk's
            # next camera report shows it): a region re-created after a removed panel starts at its
            # narrow default otherwise (seen: a 345 px column, the desk at full scale behind it,
            # when the browser was slow)
            self.ui.desk.after_canvas_change(lambda: self._width_again(panel))
        panel.set_width(self.width)

    def _width_again(self, panel: viser.PanelHandle) -> None:
        try:
            if self.panel is panel:  # still open (not closed, not re-made)
                panel.set_width(self.width)
        except Exception:  # the client left
            pass

    def close(self) -> None:
        with self.lock:
            if self.panel is not None:
                self.panel.remove()
                self.panel = None
        # the last tool closed: the side panel comes back from its rail
        if not any(isinstance(p, ToolPanel) and p is not self and p.panel is not None
                   for p in list(self.ui.panels.values())):
            try:
                self.gui.main_panel.expand()
            except Exception:
                cosmetic("side panel expand")

    def build(self) -> None:
        raise NotImplementedError

    def on_item(self, item_id: str) -> Widget | None:
        """An item was dropped on this tool's zone: it becomes this tool's input (its chooser at the
        top shows it, and the line above the choosers says so). No slot changes."""
        try:
            item = self.ui.actions.item(item_id)
        except DataError:
            return None
        for dd, kind, _none, _slot, drops in self._choosers:
            if kind == item.kind and drops:
                label = _choice_label(item)
                if label in dd.options:
                    dd.value = label
                    self.say_input(f"dropped: **{item.name}** is now this tool's {dd.label}")
                    return dd
                break
        return None

    # -- the inputs at the top -------------------------------------------------------------------------
    def inputs_header(self, text: str = "inputs — drop items on this tool's zone of the desk, or choose them "
                      "here") -> Widget:
        """The first line of the panel; :meth:`say_input` writes what a drop chose into it."""
        self.input_note = self.gui.add_markdown(f"_{text}_")
        return self.input_note

    def say_input(self, text: str) -> None:
        if self.input_note is not None:
            self.input_note.content = text

    # -- item choosers ---------------------------------------------------------------------------------
    def chooser(self, label: str, kind: str, allow_none: bool = False, slot: str | tuple[str, ...] | None = None,
                none_label: str = "(none)", hint: str | None = None, drops: bool = True) -> Widget:
        """A dropdown of the items of one board.

        ``slot`` (a slot name or a tuple of them, the first filled one counts) is the default
        and is followed when the user changes that slot; ``drops``: an item of this kind dropped on
        the tool is chosen here (the first such chooser of the panel).
        """
        none = none_label if allow_none else None
        # created with the board's items and its default chosen: a Run clicked right after the panel
        # appears uses them (not the placeholder of a chooser that the first refresh has not reached)
        dd = self.gui.add_dropdown(label, self._options(kind, none), hint=hint)
        self._choosers.append((dd, kind, none, slot, drops))
        self._sync(dd, kind, none, slot)

        def _picked(event: viser.GuiEvent) -> None:
            if event.client is not None:   # the user's pick (an assignment by the server has no client)
                self.user_chose(dd)

        dd.on_update(_picked)
        return dd

    def choice_key(self, dd: Widget) -> str:
        """The key of a chooser in ``Session.tool_choices``: "<tool>.<label>"."""
        return f"{self.key}.{dd.label}"

    def user_chose(self, dd: Widget) -> None:
        """The user picked ``dd``'s value: the session keeps it (``Session.set_tool_choice``), so the
        tool offers it again after a reload (issue 30 item 6)."""
        try:
            iid = self.chosen(dd, required=False)
        except DataError:  # removed meanwhile
            return
        self.ui.session.set_tool_choice(self.choice_key(dd), iid)

    def preferred(self, dd: Widget, kind: str, default: str | None) -> str | None:
        """The item id a chooser defaults to, given its slot's item ``default``; a tool overrides it
        (the evaluation panel prefers items compatible with the models)."""
        return default

    def _options(self, kind: str, none_label: str | None) -> list[str]:
        items = list(self.ui.session.boards[kind].items)
        return ([none_label] if none_label else []) + [_choice_label(i) for i in items] or ["(board is empty)"]

    @staticmethod
    def _slot_value(s: Session, slot: str | tuple[str, ...] | None) -> str | None:
        for k in (slot,) if isinstance(slot, str) else (slot or ()):
            if s.slots.get(k):
                return s.slots[k]
        return None

    def refresh(self) -> None:
        # under the lock: a "close panel" clicked meanwhile (viser's thread) waits for the sync
        # instead of removing the choosers it is writing to (seen under load: an internal error)
        with self.lock:
            if self.panel is None:
                return
            for dd, kind, none_label, slot, _drops in self._choosers:
                self._sync(dd, kind, none_label, slot)

    def _sync(self, dd: Widget, kind: str, none_label: str | None, slot: str | tuple[str, ...] | None) -> None:
        """One chooser follows its board (options) and its slot (the default when the slot changes)."""
        s = self.ui.session
        opts = self._options(kind, none_label)
        current = dd.value
        if tuple(dd.options) != tuple(opts):
            dd.options = opts
        # follow the slot when it changes (a drop on "working data" shows up in the panels)
        slot_val = self._slot_value(s, slot)
        first = id(dd) not in self._slot_seen
        slot_changed = self._slot_seen.get(id(dd), object()) != slot_val
        self._slot_seen[id(dd)] = slot_val
        # the default: on the panel's first showing the user's last pick in this tool (kept in the
        # session, so also after a reload), else what the tool prefers given the slot
        kept = s.tool_choice(self.choice_key(dd)) if first else None
        pick = kept or self.preferred(dd, kind, slot_val or None)
        default = None
        if pick:
            try:
                default = _choice_label(s.find(pick))
            except DataError:
                default = None
        if first and kept and default in opts:
            dd.value = default
        elif slot_changed and default in opts:
            dd.value = default
        elif current in opts:
            dd.value = current
        else:
            dd.value = default if default in opts else opts[0]

    @overload
    def chosen(self, dd: Widget, required: Literal[True] = True, what: str = "item") -> str: ...
    @overload
    def chosen(self, dd: Widget, required: bool, what: str = "item") -> str | None: ...

    def chosen(self, dd: Widget, required: bool = True, what: str = "item") -> str | None:
        """The item id chosen in a dropdown (None for "(none)")."""
        v = dd.value
        if v.startswith("("):
            if required:
                raise DataError(f"choose a {what} first (its board is empty)")
            return None
        iid = v.rsplit(" · ", 1)[-1]
        s = self.ui.session
        for b in s.boards.values():
            for it in b.items:
                if it.id.startswith(iid) and _choice_label(it) == v:
                    return it.id
        raise DataError(f"{v!r} is no longer on its board")

    # -- plots ---------------------------------------------------------------------------------------------
    def plot_slot(self, key: str, aspect: float = 0.75, min_aspect: float | None = None) -> Widget:
        """Reserve a place for a plot (hidden until it has a figure). ``aspect`` is height / width
        (viser's), at most 1: no plot is taller than wide. A figure that sets its own height (a
        matrix of subplots) gets the aspect of that height at the panel's width, also at most 1 and
        at least ``min_aspect`` (default: the views' minimum). The width is the panel's current one
        (:attr:`plot_width`); with :attr:`plot_max_height` set, a plot is at most that tall (down
        to :data:`LEAST_ASPECT`), so a wide panel shows a whole view in the window."""
        from figures.common import MAX_ASPECT

        aspect = min(float(aspect), MAX_ASPECT)
        h = self.gui.add_plotly(go.Figure(), aspect=aspect, visible=False)
        self.plots[key] = h
        self._aspects[key] = (aspect, min_aspect)
        return h

    def show_figure(self, key: str, fig: go.Figure) -> None:
        from figures.common import figure_aspect

        with self.lock:
            if self.panel is None:  # closed while a draw was queued: nothing to show it in
                return
            h = self.plots[key]
            default, minimum = self._aspects.get(key, (0.75, None))
            width = max(float(self.plot_width), 1.0)
            aspect = figure_aspect(fig, default, width, **({} if minimum is None else {"minimum": minimum}))
            if self.plot_max_height is not None:
                aspect = max(min(aspect, self.plot_max_height / width), LEAST_ASPECT)
            if abs(h.aspect - aspect) > 1e-6:
                h.aspect = aspect
            set_plotly_figure(h, fig)
            h.visible = True

    def run_button(self, label: str, icon: viser.IconName = viser.Icon.PLAYER_PLAY) -> tuple[Widget, Widget]:
        btn = self.gui.add_button(label, icon=icon, color="green")
        bar = self.gui.add_progress_bar(0.0, visible=False, animated=True)
        return btn, bar
