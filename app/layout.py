"""Geometry of the desk: board areas, drop zones, icon grid, hit-testing. Pure functions, no viser.

World coordinates: the desk lies in the plane z = 0, x to the right, y up; the camera looks down
the -z axis. Units are arbitrary ("desk units"); an icon is 1.44 x 1.08 (the 128 x 96 PNG's 4:3).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Sequence, TypeAlias

import numpy as np

from engines.types import FloatArray

ICON_W, ICON_H = 1.44, 1.08
# A squarish desk (view aspect 1.14): with a tool panel open the canvas is about square (≈ 940 x 900
# at 1500 x 900), and a desk as wide as before (22 x 13.4) only used 60 % of its height there.
DESK_W, DESK_H = 18.0, 15.4
#: what the camera must show: the desk's background (0.2 beyond the areas) and the hint line under it
VIEW_X0, VIEW_X1 = -0.2, DESK_W + 0.2
VIEW_Y0, VIEW_Y1 = -0.5, DESK_H + 0.2
TITLE_H = 0.62                        # room for a board's title (one line at 0.32 and its padding)
LABEL_H = 0.27                        # font height of an icon's name (world units)
LABEL_LINES = 2                       # an icon's name wraps to at most two lines, then "…"
LINE_H = 1.25                         # line height / font height of viser's labels (system sans; Segoe UI's is 1.33 em, Arial's 1.15)
LABEL_PAD = 0.2                       # viser pads a label's background by 0.2 line heights
CELL_W = 1.95                         # icon + a gap wide enough for a name of ~11 characters a line
CELL_H = ICON_H + 0.05 + LABEL_LINES * LINE_H * LABEL_H + LABEL_PAD * LINE_H * LABEL_H + 0.1

#: a rectangle of the desk (x0, y0, x1, y1), desk units
Box: TypeAlias = tuple[float, float, float, float]
#: a point of the desk (x, y), desk units
Point: TypeAlias = tuple[float, float]


@dataclass(frozen=True)
class Rect:
    key: str          # zone key passed to Session.drop (a board kind for the boards)
    title: str
    x0: float
    y0: float
    x1: float
    y1: float
    kind: str         # "board", "slot", "tool", "evaluate", "bin"
    color: tuple[int, int, int]      # fill colour (r, g, b)

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1

    @property
    def center(self) -> Point:
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)

    @property
    def size(self) -> tuple[float, float]:
        return (self.x1 - self.x0, self.y1 - self.y0)


_BOARD = (222, 228, 238)
_SLOT = (250, 221, 160)
_TOOL = {"closid": (176, 208, 240), "freqid": (180, 226, 180), "orttool": (214, 190, 232),
         "robust": (240, 186, 178), "experiment": (238, 214, 168)}

#: every area of the desk; boards first (their keys are the board kinds of the contract)
AREAS = (
    # top row: the boards that grow (data, models) beside the three slots
    Rect("data", "data board (time data)", 0.2, 7.7, 6.2, 15.2, "board", _BOARD),
    Rect("model", "model board", 9.2, 7.7, 17.8, 15.2, "board", _BOARD),
    Rect("working_data", "working data", 6.4, 12.84, 9.0, 15.2, "slot", _SLOT),
    Rect("validation_data", "validation data", 6.4, 10.27, 9.0, 12.64, "slot", _SLOT),
    Rect("current_controller", "current controller", 6.4, 7.7, 9.0, 10.07, "slot", _SLOT),
    # middle row: frequency data, controllers (two rows of icons each), evaluation, bin
    Rect("frequency", "frequency (FRFs, weights)", 0.2, 2.8, 6.2, 7.5, "board", _BOARD),
    Rect("controller", "controller board", 6.4, 2.8, 11.4, 7.5, "board", _BOARD),
    Rect("evaluate", "evaluation views", 11.6, 2.8, 15.6, 7.5, "evaluate", (250, 236, 170)),
    Rect("bin", "bin", 15.8, 2.8, 17.8, 7.5, "bin", (200, 200, 200)),
    # bottom row: the lab (the experiment comes first), then the four identification tools
    Rect("experiment", "experiment (the lab)", 0.2, 0.2, 3.56, 2.6, "tool", _TOOL["experiment"]),
    Rect("closid", "CLOSID closed loop", 3.76, 0.2, 7.12, 2.6, "tool", _TOOL["closid"]),
    Rect("freqid", "FREQID curve fit", 7.32, 0.2, 10.68, 2.6, "tool", _TOOL["freqid"]),
    Rect("orttool", "ORTTOOL basis fit", 10.88, 0.2, 14.24, 2.6, "tool", _TOOL["orttool"]),
    Rect("robust", "robust design", 14.44, 0.2, 17.8, 2.6, "tool", _TOOL["robust"]),
)
AREA = {a.key: a for a in AREAS}
BOARD_KINDS = ("data", "frequency", "controller", "model")
SLOT_KIND = {"working_data": "data", "validation_data": "data", "current_controller": "controller"}


#: what each zone takes, written small under its title on the desk
ZONE_HINTS = {
    "working_data": "", "validation_data": "", "current_controller": "",
    "evaluate": "drop models: the views of the side panel's check boxes",
    "bin": "drop to delete",
    "closid": "drop closed-loop data (and a controller); two-stage, indirect, tailor-made, coprime, dual-Youla, spectral",
    "freqid": "drop a frequency response; LS or max-amplitude fit, weight editor",
    "orttool": "drop time data; Laguerre, Kautz or general orthonormal bases",
    "robust": "drop closed-loop data and the controller; 9 steps to a robust RST",
    "experiment": "drop a model (the true plant) or a controller; design, predict, run",
}


# -- text fitting: names and hints never run into each other --------------------------------------
# viser draws labels with the system sans-serif (Arial / Liberation Sans in Debian's Chromium; Segoe
# UI, SF or Roboto elsewhere). Advance widths in em of Arial, by character class, and a slack for
# the wider system fonts: text measured with these is at least as wide as drawn (the browser test
# checks it against the browser's own measureText).
_EM: dict[str, float] = {}
for _chars, _w in (("'", 0.19), ("ijl", 0.22), ("|", 0.26), ("ftI!,./:;[]\\ ·", 0.28), ('r()-`{}"', 0.33),
                   ("*", 0.39), ("^", 0.47), ("cksvxyzJ", 0.5), ("+<=>~", 0.58), ("FTZ", 0.61),
                   ("ABEKPSVXY&", 0.67), ("wCDHNRU", 0.72), ("GOQ", 0.78), ("mM", 0.83), ("%", 0.89),
                   ("W", 0.94), ("@…", 1.02)):
    for _c in _chars:
        _EM[_c] = _w
EM_DEFAULT = 0.56     # digits, most lower-case letters, anything not listed
FONT_SLACK = 1.1      # Segoe UI / SF are up to ~8 % wider than Arial
ELLIPSIS = "…"


def text_width(text: str, height: float) -> float:
    """Width of one line of ``text`` drawn at font height ``height`` (an upper estimate)."""
    return FONT_SLACK * height * sum(_EM.get(c, EM_DEFAULT) for c in text)


def fit_text(text: str, width: float, height: float, lines: int = LABEL_LINES) -> str:
    """``text`` wrapped at spaces into at most ``lines`` lines no wider than ``width``; what does not
    fit is cut and ends in "…". Returns the lines joined by newlines (viser's label line break)."""
    # break at spaces, and inside a long word after . _ / , - (a name like "closid.indirect")
    words = [w for part in str(text).split() for w in _pieces(part)]
    out: list[str] = []
    cur = ""
    i = 0
    while i < len(words) and len(out) < lines:
        w, glued = words[i]
        trial = (cur + w if glued else f"{cur} {w}") if cur else w
        if text_width(trial, height) <= width:
            cur, i = trial, i + 1
        elif cur:
            out.append(cur)
            cur = ""
        else:  # one piece wider than the line: break it
            k = len(w)
            while k > 1 and text_width(w[:k], height) > width:
                k -= 1
            out.append(w[:k])
            words[i] = (w[k:], False)
    if cur and len(out) < lines:
        out.append(cur)
        cur = ""
    if i < len(words) or cur:  # cut: the last line ends in an ellipsis that fits
        last = out[-1] if out else ""
        while last and text_width(last + ELLIPSIS, height) > width:
            last = last[:-1].rstrip()
        out[-1:] = [last + ELLIPSIS]
    return "\n".join(out)


def _cut(text: str, fitted: str) -> bool:
    """Whether ``fitted`` (from :func:`fit_text`) lost part of ``text``."""
    return "".join(fitted.split()) != "".join(str(text).split())


def fit_name(text: str, width: float, height: float, lines: int = LABEL_LINES) -> str:
    """An item's name fitted like :func:`fit_text`, but a name that must be cut keeps its ending:
    the cut is in the middle ("orttool n=6 on PI… red. BT 4").

    Why the ending: names made by the tools grow at the end ("… 2", "… red. BT 4", "… (copy)"),
    so the ending is what tells a fit from its reductions and copies. The tail is the name's last
    words that fit into 0.7 of a line after the "…" (a name whose last word alone does not fit is
    cut at its end, as :func:`fit_text` cuts it; one long word keeps its last characters); the lines
    before it are the name's start, wrapped as :func:`fit_text` wraps it.
    """
    text = str(text)
    whole = fit_text(text, width, height, lines)
    if not _cut(text, whole):
        return whole
    budget = 0.7 * width
    words = text.split()
    tail = ""
    for w in reversed(words):
        trial = f"{w} {tail}" if tail else w
        if text_width(ELLIPSIS + trial, height) > budget:
            break
        tail = trial
    if not tail and len(words) > 1:
        # the last word alone is too long: a fragment of it ("…riment" of "experiment") tells
        # nothing, so the name is cut at its end instead (its start is what differs: "ARX(2,2,1) on…")
        return whole
    if not tail:  # one long word: its last characters
        last = words[-1] if words else text
        k = 1
        while k < len(last) and text_width(ELLIPSIS + last[-(k + 1):], height) <= budget:
            k += 1
        tail = last[-k:]
    head = text[: len(text.rstrip()) - len(tail)].rstrip()
    # the head wrapped without a limit of lines: its first lines - 1 lines are kept whole
    wrapped = fit_text(head, width, height, lines=10_000).split("\n") if head else []
    out = wrapped[: lines - 1]
    rest = " ".join(wrapped[lines - 1:])
    while rest and text_width(rest + ELLIPSIS + tail, height) > width:
        rest = rest[:-1]
    out.append(rest.rstrip() + ELLIPSIS + tail)
    return "\n".join(out)


def _pieces(word: str) -> list[tuple[str, bool]]:
    """A word split after its punctuation: [(piece, glued to the previous piece), ...]."""
    parts = re.findall(r"[^._/,-]*[._/,-]+|[^._/,-]+$", word) or [word]
    return [(p, k > 0) for k, p in enumerate(parts)]


def label_box(x: float, y: float, text: str, height: float, anchor: str = "top-center") -> Box:
    """The background rectangle (x0, y0, x1, y1) viser draws for a label at (x, y): text block plus
    its padding of 0.2 line heights (viser 1.1.1, ``labelLayout.ts``)."""
    lines = text.split("\n")
    lh = LINE_H * height
    pad = LABEL_PAD * lh
    w = max(text_width(t, height) for t in lines) + pad
    h = len(lines) * lh + pad
    if anchor == "top-center":
        return (x - w / 2, y - h, x + w / 2, y)
    if anchor == "top-left":
        return (x, y - h, x + w, y)
    raise ValueError(f"anchor {anchor!r}: only top-center and top-left are used on the desk")


def icon_label(name: str, scale: float = 1.0) -> tuple[str, float, float]:
    """(text, font height, offset below the icon centre) of an icon's name on a board drawn at ``scale``."""
    h = LABEL_H * scale
    return fit_name(name, (CELL_W - 0.12) * scale - LABEL_PAD * LINE_H * h, h), h, (ICON_H / 2 + 0.04) * scale


def zone_texts(area: Rect) -> list[tuple[str, float, float, float]]:
    """Title and hint of a zone, fitted to its width: ((text, font height, x, y), ...) with top-left
    anchors; the title takes up to two lines, the hint up to four."""
    w = area.x1 - area.x0 - 0.3
    if area.kind == "board":  # the title row's right end holds the page controls (pager_geometry)
        w = pager_geometry(area.key)[0][0] - area.x0 - 0.15
    title_h = TITLE_FONT[area.kind]
    title = fit_text(area.title, w, title_h, lines=2)
    out = [(title, title_h, area.x0 + 0.12, area.y1 - 0.1)]
    hint = ZONE_HINTS.get(area.key, "")
    if hint:
        y = out[0][3] - block_height(title, title_h) - 0.05
        out.append((fit_text(hint, w, HINT_H, lines=4), HINT_H, area.x0 + 0.14, y))
    return out


def block_height(text: str, height: float) -> float:
    """Height of a label's background box (its lines and padding)."""
    return (text.count("\n") + 1 + LABEL_PAD) * LINE_H * height


TITLE_FONT = {"board": 0.32, "slot": 0.27, "tool": 0.30, "evaluate": 0.30, "bin": 0.30}
SLOT_ICON = 0.8       # the slotted item's icon, relative to a board icon
SLOT_LABEL_H = 0.24


def slot_geometry(slot_key: str, name: str) -> tuple[Point, str, Point, float]:
    """Where a slot draws the item it holds: (icon centre (x, y), label text, label position (x, y),
    label font height); the icon sits under the slot's title."""
    a = AREA[slot_key]
    title, th, _x, ty = zone_texts(a)[0]
    top = ty - block_height(title, th) - 0.06
    cx = (a.x0 + a.x1) / 2
    cy = top - ICON_H * SLOT_ICON / 2
    text = fit_name(name, a.x1 - a.x0 - 0.3, SLOT_LABEL_H, lines=2)
    return (cx, cy), text, (cx, cy - ICON_H * SLOT_ICON / 2 - 0.03), SLOT_LABEL_H


HINT_H = 0.2

#: the least height (px) of an icon's name on screen, and the smallest desk it must hold on: the
#: canvas beside a tool panel in a 1280 x 720 window (751 x 720 px measured by
#: tests/test_browser_layout.py). A board never shrinks its icons below the scale that keeps this;
#: what does not fit goes to further pages (see :func:`board_grid`).
MIN_LABEL_PX = 10.0
SMALL_CANVAS = (751.0, 720.0)


def px_per_unit(canvas: tuple[float, float], margin: float = 1.02) -> float:
    """Screen pixels per desk unit for a canvas (w, h) in px, with the camera of :func:`camera_for`."""
    w, h = VIEW_X1 - VIEW_X0, VIEW_Y1 - VIEW_Y0
    return min(canvas[0] / w, canvas[1] / h) / margin


#: the smallest icon scale: names stay >= MIN_LABEL_PX on SMALL_CANVAS
MIN_SCALE = min(1.0, MIN_LABEL_PX / (LABEL_H * px_per_unit(SMALL_CANVAS)))


@dataclass(frozen=True)
class Grid:
    """How a board lays out its items: ``cols`` x ``rows`` icons a page at ``scale``, ``pages`` pages."""
    cols: int
    rows: int
    scale: float
    pages: int

    @property
    def per_page(self) -> int:
        return self.cols * self.rows


def board_grid(board_key: str, n: int) -> Grid:
    """The grid of a board holding ``n`` items.

    The icons shrink (scale < 1) until all fit, but never below :data:`MIN_SCALE`; then the board
    has pages. Why pages rather than scrolling or grouping: the desk is a 3D scene without clipping
    (a scrolled icon would be drawn over the neighbouring zones), and grouping hides items whose
    names tell them apart; a page keeps every icon at a readable size and a drop target simple.
    """
    r = AREA[board_key]
    w, h = r.size
    h -= TITLE_H
    scale = 1.0
    while True:
        cols = max(1, int((w - 0.1) // (CELL_W * scale)))
        rows = max(1, int((h - 0.05) // (CELL_H * scale)))
        if cols * rows >= n or scale * 0.9 < MIN_SCALE - 1e-12:
            break
        scale *= 0.9
    return Grid(cols, rows, scale, max(1, -(-n // (cols * rows))))


def grid_positions(board_key: str, n: int) -> tuple[FloatArray, float]:
    """Centres of the icons of one page of a board of ``n`` items, row by row; returns
    (positions (min(n, per page), 2), scale). Item k is drawn on page k // per page at the place
    of item k % per page (:func:`board_grid`)."""
    g = board_grid(board_key, n)
    r = AREA[board_key]
    cw, ch = CELL_W * g.scale, CELL_H * g.scale
    k = np.arange(min(n, g.per_page))
    col, row = k % g.cols, k // g.cols
    x = r.x0 + 0.1 + cw * (col + 0.5)
    y = r.y1 - TITLE_H - ch * row - ICON_H * g.scale / 2 - 0.05
    return np.column_stack([x, y]), g.scale


PAGER_H = 0.26     # font height of a board's page label "2/3"
PAGER_BTN = 0.36   # side of the page buttons (‹ ›)


def pager_geometry(board_key: str) -> tuple[Box, Box, Point]:
    """Where a board with pages draws its page controls, in its title row at the right:
    (box of the "previous" button, box of the "next" button, centre of the page label)."""
    a = AREA[board_key]
    y1 = a.y1 - 0.1
    y0 = y1 - PAGER_BTN
    nxt = (a.x1 - 0.1 - PAGER_BTN, y0, a.x1 - 0.1, y1)
    label_w = text_width("88/88", PAGER_H) + 0.06
    prev = (nxt[0] - label_w - PAGER_BTN, y0, nxt[0] - label_w, y1)
    return prev, nxt, ((prev[2] + nxt[0]) / 2, y1 - 0.04)


def hit(x: float, y: float) -> Rect | None:
    """The area under the desk point (x, y), or None. Zones win over boards (they do not overlap)."""
    for a in AREAS:
        if a.contains(x, y):
            return a
    return None


def drop_target(item_kind: str, x: float, y: float) -> str | None:
    """What a drop of an icon of ``item_kind`` at (x, y) means: the zone key for Session.drop, or
    None for "snap back" (the desk background, or the icon's own board position without moving)."""
    a = hit(x, y)
    if a is None:
        return None
    return a.key




def camera_for(aspect: float = 1.6, fov_deg: float = 30.0,
               margin: float = 1.02) -> tuple[tuple[float, float, float], tuple[float, float, float], float]:
    """Camera position / look-at that shows the whole desk from above for a canvas aspect (w/h).

    The camera looks at the centre of the visible extent (``VIEW_*``) and backs off until that
    extent fills the canvas in its limiting direction (width on a narrow canvas, e.g. with a tool
    panel docked, height on a wide one), with ``margin`` around it.
    """
    w, h = VIEW_X1 - VIEW_X0, VIEW_Y1 - VIEW_Y0
    cx, cy = (VIEW_X0 + VIEW_X1) / 2, (VIEW_Y0 + VIEW_Y1) / 2
    half_h = max(h / 2, w / 2 / max(float(aspect), 0.05)) * margin
    d = half_h / np.tan(np.radians(fov_deg) / 2)
    return (cx, cy, d), (cx, cy, 0.0), fov_deg


def board_boxes(board_key: str, names: Sequence[str]) -> list[tuple[Box, str, float, Box]]:
    """What a board draws for items named ``names``: per item (icon box, label text, font height,
    label box), boxes as (x0, y0, x1, y1) in desk units. Used by the desk and by the tests that
    check that no two of them overlap."""
    pos, scale = grid_positions(board_key, len(names))
    out = []
    for name, (x, y) in zip(names, pos):
        text, fh, dy = icon_label(name, scale)
        icon = (x - ICON_W * scale / 2, y - ICON_H * scale / 2, x + ICON_W * scale / 2, y + ICON_H * scale / 2)
        out.append((icon, text, fh, label_box(x, y - dy, text, fh)))
    return out
