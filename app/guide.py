"""The first-run guide, drawn on the desk: three steps shown next to the zone where each happens,
advancing as the user does them, dismissible, and remembered in the browser.

1. drag "maglev experiment" onto CLOSID,
2. run the indirect method (the CLOSID panel's green button),
3. drag the new model onto "evaluation views".

The guide watches the desk's drops (it wraps the desk's ``on_drop``) and its redraws (a new
indirect model on the model board); it changes nothing in the session. Whether it was dismissed
(or finished) is kept in the browser's local storage (``client.local_storage``, key
:data:`STORAGE_KEY`), so a reload does not bring it back; the side panel's "show first-run guide"
button does.
"""
from __future__ import annotations

import threading
from typing import TYPE_CHECKING, Any

from engines.data import DataError

from . import layout as L
from .faults import cosmetic, report_fault

if TYPE_CHECKING:  # names for the annotations only
    import viser

    from .desk import Desk

STORAGE_KEY = "identboard-guide"
HIDDEN = "hidden"
#: (text, zone it is drawn at)
STEPS = (
    ("drag the icon “maglev experiment” (data board) onto CLOSID", "closid"),
    ("press “calculate and copy plant model” in the CLOSID panel (the indirect method)", "closid"),
    ("drag the new model (model board) onto “evaluation views”", "evaluate"),
)
DONE_TEXT = ("first run done ✓ — next, the lab: drop a model or a controller on “experiment” to design, "
             "predict and run an experiment; “show first-run guide” (side panel) brings this back")
CLICK = "(click: hide the guide)"
FONTS = (0.26, 0.24, 0.22, 0.2, 0.18)   # the largest that fits the zone is used
LINE = 1.4                              # line height / font height of the guide's text
PAD = 0.12                              # the text's margin inside the guide's panel


def panel_text(head: str, body: str, width: float, height: float) -> tuple[str, float]:
    """(text, font height) of the guide's panel: the head line, the body wrapped to ``width`` and the
    "click to hide" line, at the largest of :data:`FONTS` whose lines fit ``height`` (both in desk
    units, margins included); at the smallest font the body is cut with "…" to fit."""
    inner = width - 2 * PAD
    text, font = "", FONTS[-1]
    for font in FONTS:
        rows = max(1, int((height - 2 * PAD) / (LINE * font)))
        wrapped = L.fit_text(body, inner, font, lines=max(1, rows - 2))
        text = "\n".join([L.fit_text(head, inner, font, lines=1), wrapped, L.fit_text(CLICK, inner, font, lines=1)])
        if "…" not in text and (text.count("\n") + 1) <= rows:
            break
    return text, font


def panel_box(zone: str) -> L.Box:
    """Where the guide's panel is drawn over ``zone``: under its title, in place of its hint."""
    a = L.AREA[zone]
    title, th, _x, ty = L.zone_texts(a)[0]
    top = ty - L.block_height(title, th) - 0.05
    return (a.x0 + 0.1, a.y0 + 0.1, a.x1 - 0.1, top)


class Guide:
    """The guide of one desk (one browser tab).

    Attributes
    ----------
    done : list of bool
        Which of :data:`STEPS` the user has done.
    visible : bool
        Whether the guide is on the desk.
    """

    def __init__(self, desk: Desk, read_storage: bool = True) -> None:
        self.desk = desk
        self.rects: dict[str, L.Box] = {}  # zone -> (x0, y0, x1, y1) of the panel last drawn over it (desk units)
        self.client = desk.client
        self.done = [False] * len(STEPS)
        self.visible = True
        self._handles: list[Any] = []   # the scene nodes drawn (viser handles)
        self._lock = threading.RLock()
        self._models_seen = self._indirect_models()
        on_drop = desk.on_drop

        def watched_drop(item_id: str, zone: str) -> Any:  # the desk's drop, observed
            out = on_drop(item_id, zone)
            self.dropped(item_id, zone)
            return out

        desk.on_drop = watched_drop
        refresh = desk.refresh

        def watched_refresh() -> None:
            refresh()
            self.session_changed()

        desk.refresh = watched_refresh  # type: ignore[method-assign]  # this desk's own (an instance attribute)
        self.button: viser.GuiButtonHandle | None = None
        try:
            # a high order: the button goes to the end of the side panel, built after the desk
            self.button = self.client.gui.add_button("hide first-run guide", order=1e6)
            self.button.on_click(lambda _e: self.toggle())
        except Exception:  # a client without a GUI (tests of the desk alone)
            cosmetic("guide button")
            self.button = None
        self.draw()
        if read_storage:
            threading.Thread(target=self._read_storage, daemon=True, name="identboard-guide").start()

    # -- state --------------------------------------------------------------------------------
    @property
    def step(self) -> int:
        """Index of the step to do now (``len(STEPS)`` when all are done)."""
        return next((i for i, d in enumerate(self.done) if not d), len(STEPS))

    def _indirect_models(self) -> set[str]:
        try:
            return {m.id for m in self.desk.session.models.items if "closid.indirect" in (m.origin or "")}
        except Exception as e:  # the guide is a help: it goes on (the bug is in the log)
            report_fault(e, where="first-run guide")
            return set()

    def dropped(self, item_id: str, zone: str) -> None:
        try:
            item = self.desk.session.find(item_id)
        except DataError:  # gone meanwhile
            return
        if zone == "closid" and item.kind == "data":
            self._mark(0)
        elif zone == "evaluate" and item.kind == "model" and self.done[1]:
            self._mark(2)

    def session_changed(self) -> None:
        now = self._indirect_models()
        if now - self._models_seen and self.done[0]:
            self._mark(1)
        self._models_seen = now

    def _mark(self, i: int) -> None:
        with self._lock:
            if self.done[i]:
                return
            self.done[i] = True
            if all(self.done):
                self._store(HIDDEN)   # finished: not shown again on this browser
        self.draw()

    # -- shown / hidden -----------------------------------------------------------------------------
    def toggle(self) -> None:
        self.show() if not self.visible else self.dismiss()

    def dismiss(self) -> None:
        with self._lock:
            self.visible = False
        self._store(HIDDEN)
        self.draw()

    def show(self) -> None:
        with self._lock:
            if all(self.done):
                self.done = [False] * len(STEPS)
                self._models_seen = self._indirect_models()
            self.visible = True
        self._store("shown")
        self.draw()

    def _store(self, value: str) -> None:
        try:
            self.client.local_storage.set_item(STORAGE_KEY, value)
        except Exception:
            cosmetic("guide: local storage")

    def _read_storage(self) -> None:
        try:
            v = self.client.local_storage.get_item(STORAGE_KEY, timeout=10.0)
        except Exception:
            cosmetic("guide: local storage")
            return
        if v == HIDDEN:
            with self._lock:
                self.visible = False
            self.draw()

    # -- drawing --------------------------------------------------------------------------------------
    def _clear(self) -> None:
        for h in self._handles:
            try:
                h.remove()
            except Exception:
                cosmetic("guide: remove")
        self._handles = []
        self._show_hint(None)

    def _show_hint(self, covered: str | None) -> None:
        """Every zone's own hint is shown except the one under the guide's panel (its text would run
        through the guide's: labels are drawn over the panel)."""
        for key, lab in getattr(self.desk, "zone_hints", {}).items():
            try:
                lab.visible = key != covered
            except Exception:
                cosmetic("guide: zone hint")

    def draw(self) -> None:
        """Draw the current step next to its zone (or nothing when hidden)."""
        with self._lock:
            if getattr(self.desk, "closed", False):
                return
            self._clear()
            if self.button is not None:
                try:
                    self.button.label = "hide first-run guide" if self.visible else "show first-run guide"
                except Exception:
                    cosmetic("guide button")
            if not self.visible:
                return
            sc = self.desk.scene
            k = self.step
            if k < len(STEPS):
                body, zone = STEPS[k]
                head = f"first run · step {k + 1} of {len(STEPS)}"
            else:
                zone, head, body = "evaluate", "first run", DONE_TEXT
            ticks = " ".join("✓" if d else "○" for d in self.done)
            # over the zone itself, under its title, in place of its hint (drops are decided by the
            # pointer position, so it does not block them); above the icons' z, below a dragged
            # icon's lift
            x0, y0, x1, top = panel_box(zone)
            text, font = panel_text(f"{head}   {ticks}", body, x1 - x0, top - y0)
            bw, bh = x1 - x0, min(top - y0, (text.count("\n") + 1) * LINE * font + 2 * PAD)
            cx, cy = (x0 + x1) / 2, top - bh / 2
            self.rects[zone] = (x0, top - bh, x1, top)
            self._show_hint(zone)
            box = sc.add_box("/desk/guide/panel", color=(255, 255, 255), dimensions=(bw, bh, 0.02),
                             position=(cx, cy, 0.2), cast_shadow=False, receive_shadow=False)
            box.on_click(lambda _e: self.dismiss())
            lab = sc.add_label("/desk/guide/text", text, position=(x0 + PAD, top - PAD, 0.25),
                               font_size_mode="scene", font_scene_height=font, anchor="top-left", depth_test=False)
            self._handles = [box, lab]

    def text(self) -> str:
        """What the guide shows now ("" when hidden), for tests and the status line."""
        if not self.visible:
            return ""
        k = self.step
        return STEPS[k][0] if k < len(STEPS) else DONE_TEXT
