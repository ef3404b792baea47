"""Geometry of the desk: board areas, drop zones, icon grid, hit-testing. Pure functions, no viser.

World coordinates: the desk lies in the plane z = 0, x to the right, y up; the camera looks down
the -z axis. Units are arbitrary ("desk units"); an icon is 1.44 x 1.08 (the 128 x 96 PNG's 4:3).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ICON_W, ICON_H = 1.44, 1.08
CELL_W, CELL_H = 1.72, 1.62          # icon + its name below
DESK_W, DESK_H = 22.0, 13.4
TITLE_H = 0.55                        # room for the area title


@dataclass(frozen=True)
class Rect:
    key: str          # zone key passed to Session.drop (a board kind for the boards)
    title: str
    x0: float
    y0: float
    x1: float
    y1: float
    kind: str         # "board", "slot", "tool", "evaluate", "bin"
    color: tuple      # fill colour (r, g, b)

    def contains(self, x, y):
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1

    @property
    def center(self):
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)

    @property
    def size(self):
        return (self.x1 - self.x0, self.y1 - self.y0)


_BOARD = (222, 228, 238)
_SLOT = (250, 221, 160)
_TOOL = {"closid": (176, 208, 240), "freqid": (180, 226, 180), "orttool": (214, 190, 232),
         "robust": (240, 186, 178)}

#: every area of the desk; boards first (their keys are the board kinds of the contract)
AREAS = (
    Rect("data", "data board (time data)", 0.2, 7.0, 7.3, 13.2, "board", _BOARD),
    Rect("frequency", "frequency board (FRFs, weights)", 0.2, 3.2, 7.3, 6.8, "board", _BOARD),
    Rect("controller", "controller board", 7.5, 3.2, 14.6, 6.8, "board", _BOARD),
    Rect("model", "model board", 10.4, 7.0, 21.8, 13.2, "board", _BOARD),
    Rect("working_data", "working data", 7.5, 11.2, 10.2, 13.2, "slot", _SLOT),
    Rect("validation_data", "validation data", 7.5, 9.1, 10.2, 11.0, "slot", _SLOT),
    Rect("current_controller", "current controller", 7.5, 7.0, 10.2, 8.9, "slot", _SLOT),
    Rect("evaluate", "evaluation views", 14.8, 3.2, 19.6, 6.8, "evaluate", (250, 236, 170)),
    Rect("bin", "bin", 19.8, 3.2, 21.8, 6.8, "bin", (200, 200, 200)),
    Rect("closid", "CLOSID identification", 0.2, 0.2, 5.5, 3.0, "tool", _TOOL["closid"]),
    Rect("freqid", "FREQID curve fit", 5.7, 0.2, 11.0, 3.0, "tool", _TOOL["freqid"]),
    Rect("orttool", "ORTTOOL basis fit", 11.2, 0.2, 16.5, 3.0, "tool", _TOOL["orttool"]),
    Rect("robust", "robust design", 16.7, 0.2, 21.8, 3.0, "tool", _TOOL["robust"]),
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
}


def grid_positions(board_key, n):
    """Centres of ``n`` icons on a board, row by row; returns (positions (n, 2), scale).

    When the items do not fit, the grid shrinks (scale < 1) rather than overflowing the area.
    """
    r = AREA[board_key]
    w, h = r.size
    h -= TITLE_H
    scale = 1.0
    while True:
        cw, ch = CELL_W * scale, CELL_H * scale
        cols = max(1, int((w - 0.1) // cw))
        rows = max(1, int((h - 0.05) // ch))
        if cols * rows >= n or scale < 0.3:
            break
        scale *= 0.9
    k = np.arange(n)
    col, row = k % cols, k // cols
    x = r.x0 + 0.1 + cw * (col + 0.5)
    y = r.y1 - TITLE_H - ch * row - ICON_H * scale / 2 - 0.05
    return np.column_stack([x, y]), scale


def hit(x, y):
    """The area under the desk point (x, y), or None. Zones win over boards (they do not overlap)."""
    for a in AREAS:
        if a.contains(x, y):
            return a
    return None


def drop_target(item_kind, x, y):
    """What a drop of an icon of ``item_kind`` at (x, y) means: the zone key for Session.drop, or
    None for "snap back" (the desk background, or the icon's own board position without moving)."""
    a = hit(x, y)
    if a is None:
        return None
    return a.key


#: what the camera must show: the desk's background (0.2 beyond the areas) and the hint line under it
VIEW_X0, VIEW_X1 = -0.2, DESK_W + 0.2
VIEW_Y0, VIEW_Y1 = -0.5, DESK_H + 0.2


def camera_for(aspect=1.6, fov_deg=30.0, margin=1.02):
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
