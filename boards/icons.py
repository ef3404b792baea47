"""Item icons: small RGB images drawn with numpy and PIL (no matplotlib).

The toolboxes drew each object on their boards as a tiny Bode amplitude plot; we do the same:
the amplitude of element (1,1) on a logarithmic frequency axis for models, controllers and
frequency data, and the (first) output signal for time data. The curve is drawn in the item's
colour on a light background with a thin frame.
"""
from __future__ import annotations

import io

import numpy as np
from PIL import Image, ImageDraw
import numpy.typing as npt
from engines.types import ArrayLike, ComplexArray

__all__ = ["ICON_W", "ICON_H", "draw_curve", "draw_curve_matrix", "draw_model_icon", "draw_envelope", "to_png",
           "hex_to_rgb", "add_badge", "dims_badge"]

ICON_W, ICON_H = 128, 96
BACKGROUND = (248, 248, 244)
FRAME = (200, 200, 196)
GRID = (232, 232, 226)
MARGIN = 6


def hex_to_rgb(color: str) -> tuple[int, ...]:
    color = color.lstrip("#")
    return tuple(int(color[i:i + 2], 16) for i in (0, 2, 4))


def _canvas(with_grid_x=None):
    img = Image.new("RGB", (ICON_W, ICON_H), BACKGROUND)
    draw = ImageDraw.Draw(img)
    if with_grid_x is not None:
        for x in with_grid_x:
            draw.line([(x, MARGIN), (x, ICON_H - 1 - MARGIN)], fill=GRID, width=1)
    draw.rectangle([0, 0, ICON_W - 1, ICON_H - 1], outline=FRAME, width=1)
    return img, draw


def _scale(v, lo, hi, a, b):
    """Map v in [lo, hi] linearly onto [a, b] (b may be < a: screen y grows downwards)."""
    if hi - lo <= 0:
        return np.full_like(v, (a + b) / 2.0, dtype=float)
    return a + (v - lo) * (b - a) / (hi - lo)


def _y_limits(v):
    lo, hi = float(np.min(v)), float(np.max(v))
    span = hi - lo
    if span < 1e-12 * max(1.0, abs(hi)):
        span = max(1.0, abs(hi) * 0.1)
        return lo - span / 2, hi + span / 2
    return lo - 0.08 * span, hi + 0.08 * span


def draw_curve(omega: ArrayLike, mag: ArrayLike, color: str) -> npt.NDArray[np.uint8]:
    """Bode amplitude icon: ``mag`` (linear) against ``omega`` (log axis). Returns uint8 (H, W, 3)."""
    omega = np.asarray(omega, float).ravel()
    mag = np.abs(np.asarray(mag)).ravel()
    ok = np.isfinite(omega) & (omega > 0) & np.isfinite(mag) & (mag > 0)
    lw, ldb = np.log10(omega[ok]), 20 * np.log10(mag[ok])
    if lw.size:
        decades = np.arange(np.ceil(lw.min()), np.floor(lw.max()) + 1)
        gx = _scale(decades, lw.min(), lw.max(), MARGIN, ICON_W - 1 - MARGIN) if lw.size > 1 else []
    else:
        gx = []
    img, draw = _canvas(gx)
    if lw.size >= 2:
        x = _scale(lw, lw.min(), lw.max(), MARGIN, ICON_W - 1 - MARGIN)
        lo, hi = _y_limits(ldb)
        y = _scale(ldb, lo, hi, ICON_H - 1 - MARGIN, MARGIN)
        draw.line(list(zip(x.tolist(), y.tolist())), fill=hex_to_rgb(color), width=2, joint="curve")
    return np.asarray(img, dtype=np.uint8)


def draw_curve_matrix(omega: ArrayLike, H: ComplexArray, color: str, max_cells: int = 4) -> npt.NDArray[np.uint8]:
    """MIMO icon: a small matrix of Bode amplitude curves, one cell per element ``H[i, j]``.

    ``H`` has shape (p, m, K); at most ``max_cells`` rows and columns are drawn (the leading
    block of larger models). Every cell has its own amplitude scale; all cells share the
    frequency axis. Returns uint8 (H, W, 3).
    """
    omega = np.asarray(omega, float).ravel()
    H = np.abs(np.asarray(H))
    badge = dims_badge(H.shape[0], H.shape[1])
    p, m = min(H.shape[0], max_cells), min(H.shape[1], max_cells)
    img, draw = _canvas()
    ok_w = np.isfinite(omega) & (omega > 0)
    if not np.any(ok_w):
        return np.asarray(img, dtype=np.uint8)
    lw_all = np.log10(omega[ok_w])
    cw, ch = (ICON_W - 2 * MARGIN) / m, (ICON_H - 2 * MARGIN) / p
    rgb = hex_to_rgb(color)
    for i in range(p):          # loop over the (few) cells
        for j in range(m):
            x0, y0 = MARGIN + j * cw, MARGIN + i * ch
            draw.rectangle([x0 + 1, y0 + 1, x0 + cw - 2, y0 + ch - 2], outline=GRID, width=1)
            mag = H[i, j][ok_w]
            ok = np.isfinite(mag) & (mag > 0)
            if ok.sum() < 2:
                continue
            lw, ldb = lw_all[ok], 20 * np.log10(mag[ok])
            x = _scale(lw, lw_all.min(), lw_all.max(), x0 + 3, x0 + cw - 4)
            lo, hi = _y_limits(ldb)
            y = _scale(ldb, lo, hi, y0 + ch - 4, y0 + 3)
            draw.line(list(zip(x.tolist(), y.tolist())), fill=rgb, width=1)
    return add_badge(np.asarray(img, dtype=np.uint8), badge, color)


def draw_model_icon(omega: ArrayLike, H: ComplexArray, color: str) -> npt.NDArray[np.uint8]:
    """``draw_curve`` for a SISO response (K,) or (1, 1, K), else ``draw_curve_matrix``."""
    H = np.asarray(H)
    if H.ndim == 3 and H.shape[0] * H.shape[1] > 1:
        return draw_curve_matrix(omega, H, color)
    return draw_curve(omega, H.reshape(-1), color)


def draw_envelope(signal: ArrayLike, color: str) -> npt.NDArray[np.uint8]:
    """Time-signal icon: ``signal`` against the sample index, min/max per pixel column."""
    s = np.asarray(signal, float).ravel()
    s = s[np.isfinite(s)]
    img, draw = _canvas()
    if s.size >= 2:
        width = ICON_W - 2 * MARGIN
        lo, hi = _y_limits(s)
        rgb = hex_to_rgb(color)
        if s.size > width:
            # one column per pixel: the min..max envelope keeps noise and steps visible
            starts = np.linspace(0, s.size, width + 1).astype(int)[:-1]
            mn = np.minimum.reduceat(s, starts)
            mx = np.maximum.reduceat(s, starts)
            x = MARGIN + np.arange(width, dtype=float)
            y0 = _scale(mn, lo, hi, ICON_H - 1 - MARGIN, MARGIN)
            y1 = _scale(mx, lo, hi, ICON_H - 1 - MARGIN, MARGIN)
            for xi, a, b in zip(x.tolist(), y0.tolist(), y1.tolist()):  # one line per pixel column
                draw.line([(xi, a), (xi, b)], fill=rgb, width=1)
            mid = (y0 + y1) / 2
            draw.line(list(zip(x.tolist(), mid.tolist())), fill=rgb, width=1)
        else:
            x = _scale(np.arange(s.size, dtype=float), 0, s.size - 1, MARGIN, ICON_W - 1 - MARGIN)
            y = _scale(s, lo, hi, ICON_H - 1 - MARGIN, MARGIN)
            draw.line(list(zip(x.tolist(), y.tolist())), fill=rgb, width=2)
    return np.asarray(img, dtype=np.uint8)


BADGE_FONT = 22      # px in the 128 x 96 icon: about 11 px on the desk at 1500 x 900


def dims_badge(p: int, m: int) -> str:
    """The badge of a p-output, m-input object ("2x3"): what tells it from a SISO one on the desk.
    A plain "x": Pillow's default font has no "×"."""
    return f"{int(p)}x{int(m)}"


def _badge_font():
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=BADGE_FONT)
    except (TypeError, OSError):  # a Pillow without FreeType: the small bitmap font
        return ImageFont.load_default()


def add_badge(rgb: npt.NDArray[np.uint8], text: str, color: str) -> npt.NDArray[np.uint8]:
    """``rgb`` with ``text`` written white (or dark) on a box of ``color`` in its top right corner (a MIMO
    item's dimensions: at desk scale the cells of the matrix icon alone look like one curve)."""
    img = Image.fromarray(np.asarray(rgb, dtype=np.uint8), "RGB")
    draw = ImageDraw.Draw(img)
    font = _badge_font()
    x0, y0, x1, y1 = draw.textbbox((0, 0), text, font=font)
    w, h = x1 - x0 + 8, y1 - y0 + 6
    bx, by = ICON_W - 2 - w, 2
    fill = hex_to_rgb(color)
    light = 0.299 * fill[0] + 0.587 * fill[1] + 0.114 * fill[2] > 150   # dark text on a light colour
    draw.rectangle([bx, by, bx + w, by + h], fill=fill)
    draw.text((bx + 4 - x0, by + 3 - y0), text, fill=(30, 30, 30) if light else (255, 255, 255), font=font)
    return np.asarray(img, dtype=np.uint8)


def to_png(rgb: npt.NDArray[np.uint8]) -> bytes:
    """PNG bytes of a uint8 (H, W, 3) image."""
    buf = io.BytesIO()
    Image.fromarray(np.asarray(rgb, dtype=np.uint8), "RGB").save(buf, format="PNG", optimize=False)
    return buf.getvalue()
