"""Shared helpers of the plot builders: curve lists, colours, frequency grids, layout.

A *curve* is what the builders overlay: ``(label, color, obj)`` where ``obj`` is a python-control
LTI model (or a ``control.FrequencyResponseData``, or an ``engines.data.FreqData``). Board items
are accepted too (anything with ``name``, ``color`` and ``model`` / ``lti`` / ``data``), so the
app can pass the selected items directly.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio

from engines.data import DataError, FreqData

from .plotly_compat import layout_keys, set_template

if TYPE_CHECKING:  # names for the annotations only
    from engines.types import ArrayLike, ComplexArray, FloatArray

    from .types import Curve, Curves

PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")
MEASURED = "#7f7f7f"  # measured signals and data are drawn grey, models in their colours


def curves(models: Curves) -> list[Curve]:
    """Normalise the builders' model argument to a list of ``(label, color, obj)``."""
    if models is None:
        return []
    one = isinstance(models, tuple) and len(models) == 3 and isinstance(models[0], str)
    seq: Sequence[Any] = [models] if one or not isinstance(models, (list, tuple)) else models
    out: list[Curve] = []
    for k, m in enumerate(seq):
        if isinstance(m, tuple) and len(m) == 3:
            label, color, obj = m
        elif hasattr(m, "name") and (hasattr(m, "model") or hasattr(m, "lti") or hasattr(m, "data")):
            label, color = m.name, getattr(m, "color", None)
            obj = getattr(m, "model", None)
            if obj is None:
                obj = getattr(m, "lti", None)
            if obj is None:
                obj = m.data
        else:
            label, color, obj = f"model {k + 1}", None, m
        out.append((str(label), color or PALETTE[k % len(PALETTE)], obj))
    return out


def is_frd(obj: object) -> bool:
    return type(obj).__name__ == "FrequencyResponseData"


def frequency_grid(objs: Any, n: int = 200) -> FloatArray:
    """Log-spaced grid (rad/s) for the models and data drawn together:
    ``engines.evaluate.frequency_grid`` (the measured data's band joined with the models'
    ``default_omega``, never past the Nyquist frequency of a discrete model)."""
    from engines.evaluate import frequency_grid as grid

    return grid(objs, n=n)


#: The template of every figure the app draws (a copy of plotly's "plotly_white"), given by
#: :func:`style` without validating it again (:func:`app.viser_compat.set_template`):
#: ``update_layout(template=...)`` re-validates the whole template on every figure (measured 19 ms
#: vs 4.5 ms per figure; under load with 40 clients that was the largest cost of drawing the
#: evaluation views). plotly's global default template (``plotly.io.templates.default``) is left
#: as it is.
TEMPLATE = go.layout.Template(pio.templates["plotly_white"])


MAX_ASPECT = 1.0        # height / width: no plot is taller than wide
MIN_ASPECT = 0.5
PANEL_PLOT_W = 490      # px: a plot's width in a 520 px tool panel, what the builders' heights are for
UNIT_CIRCLE = "unit circle"
PZ_MIN, PZ_MAX = 1.25, 2.0   # half-width of a pole-zero view with the unit circle: at least, at most


#: the margins of a view without a legend and with a one-line title (px); a legend below the
#: plot area, a longer title, or subplot titles of two lines add to them and to the height
MARGIN = dict(l=55, r=38, t=44, b=56)   # b: what plotly's automargin asks for the x ticks and title
TITLE_SIZE, TITLE_LINE, TITLE_CHARS = 13, 17, 68   # measured ≈ 5.7 px per character   # px font, px per line, characters per line
SUBTITLE_SIZE, SUBTITLE_LINE = 11, 14               # subplot titles (make_subplots draws 16 px)
LEGEND_SIZE, LEGEND_ROW = 10, 21                    # px font, px per entry (measured 19-21)
LEGEND_CHAR, LEGEND_ITEM = 5.5, 40.0                # px per character (measured ≈ 4.9), symbol and gaps
LEGEND_GAP, LEGEND_PAD = 10, 6                      # px after each legend group (plotly's tracegroupgap), padding
ROW_CAP = 190     # px: a figure of several subplot rows may be this tall per row (one row: MAX_ASPECT)


def figure_aspect(fig: go.Figure, default: float = 0.75, width: float = PANEL_PLOT_W,
                  minimum: float = MIN_ASPECT) -> float:
    """viser's aspect (height / width) for ``fig`` drawn ``width`` px wide: its own layout height
    when it sets one (matrices of subplots do), else ``default``; at least ``minimum``, and at
    most as tall as wide (:data:`ROW_CAP` per row for several subplot rows) plus what
    :func:`style` added for the legend and the titles (:func:`extra_height`)."""
    h = getattr(fig.layout, "height", None)
    a = float(default) if not h else float(h) / float(width)
    cap = max(MAX_ASPECT, subplot_rows(fig) * ROW_CAP / float(width)) + extra_height(fig) / float(width)
    return float(min(cap, max(minimum, MIN_ASPECT, a)))


def subplot_rows(fig: go.Figure) -> int:
    """Number of subplot rows: the distinct vertical domains of the y axes (1 without subplots)."""
    doms = {tuple(np.round(fig.layout[n].domain, 4)) for n in _axis_names(fig)
            if n[0] == "y" and fig.layout[n].domain is not None}
    return max(1, len(doms))


def extra_height(fig: go.Figure) -> float:
    """px that :func:`style` added to the margins beyond :data:`MARGIN` (legend, long titles)."""
    m = fig.layout.margin
    if m is None or m.t is None or m.b is None:
        return 0.0
    return max(0.0, float(m.t) - MARGIN["t"]) + max(0.0, float(m.b) - MARGIN["b"])


def legend_blocks(fig: go.Figure) -> list[tuple[int, int, bool]]:
    """The legend's blocks as plotly lays them out: ``(entries, characters of the longest,
    grouped)`` per legend group (a trace without a group is a block of its own), in order; none
    when plotly would list fewer than two entries."""
    blocks: dict[Any, list[Any]] = {}
    for k, t in enumerate(fig.data):
        if t.showlegend is False or not t.name:
            continue
        b = blocks.setdefault(t.legendgroup or ("", k), [0, 0, bool(t.legendgroup)])
        b[0], b[1] = b[0] + 1, max(b[1], len(str(t.name)))
    shown = fig.layout.showlegend
    if shown is False or (sum(b[0] for b in blocks.values()) < 2 and shown is not True):
        return []
    return [(n, c, g) for n, c, g in blocks.values()]


def legend_height(fig: go.Figure, width: float = PANEL_PLOT_W - 20) -> float:
    """px of a horizontal legend of ``fig``'s entries ``width`` px wide, as plotly draws it (measured
    in Chromium): blocks packed in order into rows, a block as wide as its longest name
    (:data:`LEGEND_CHAR` px per character, an upper estimate), :data:`LEGEND_ROW` px per entry and
    :data:`LEGEND_GAP` more for a legend group; 0 without a legend."""
    blocks = legend_blocks(fig)
    widths = [LEGEND_ITEM + LEGEND_CHAR * c for _, c, _ in blocks]
    if blocks and not any(g for _, _, g in blocks) and sum(widths) > width:
        # plotly wraps ungrouped entries into columns as wide as the widest entry
        per_row = max(1, int(width // max(widths)))
        return -(-len(blocks) // per_row) * LEGEND_ROW + LEGEND_PAD
    rows: list[float] = []
    used = width
    for n, chars, grouped in blocks:
        w = LEGEND_ITEM + LEGEND_CHAR * chars
        h = n * LEGEND_ROW + (LEGEND_GAP if grouped else 0)
        if used + w > width:   # a new row of blocks
            rows.append(0.0)
            used = 0.0
        rows[-1], used = max(rows[-1], h), used + w
    return sum(rows) + LEGEND_PAD if rows else 0.0


def wrap(text: str, chars: int) -> list[str]:
    """``text`` in lines of at most ``chars`` characters, broken at spaces (existing ``<br>`` kept)."""
    out: list[str] = []
    for para in text.split("<br>"):
        line = ""
        for word in para.split(" "):
            if line and len(line) + 1 + len(word) > chars:
                out.append(line)
                line = word
            else:
                line = f"{line} {word}" if line else word
        out.append(line)
    return out


def style(fig: go.Figure, title: str, uirevision: str | None = None, height: float | None = None) -> go.Figure:
    """Common layout: white template (:data:`TEMPLATE`), title at the left (wrapped, never cut),
    plotly's mode bar upright in the right margin (it never covers a title), the legend below the
    plot area in a margin of its own, readable log ticks, the unit circle kept in view, and a
    ``uirevision`` so the user's zoom survives updates.

    ``height`` is the figure's height in px for a plot :data:`PANEL_PLOT_W` wide (the app turns
    it into viser's aspect, :func:`figure_aspect`), at most as tall as wide (:data:`ROW_CAP` per
    row for several subplot rows); the legend's rows and the title's extra lines are added to it,
    so the plot area keeps its height whatever the number of models."""
    set_template(fig, TEMPLATE)
    lines = wrap(title, TITLE_CHARS)
    sub_lines = 0   # lines of the first row's subplot titles: they sit in the top margin
    top = max((d[1] for d in (fig.layout[n].domain for n in _axis_names(fig) if n[0] == "y") if d is not None),
              default=1.0)
    for a in fig.layout.annotations:
        if a.font.size == 16:   # make_subplots' subplot titles
            a.font.size = SUBTITLE_SIZE
        if a.yref == "paper" and a.yanchor == "bottom" and a.y is not None and abs(a.y - top) < 1e-6:
            sub_lines = max(sub_lines, str(a.text or "").count("<br>") + 1)
    # MARGIN["t"] holds a title line and a line of the first row's subplot titles
    t = MARGIN["t"] + TITLE_LINE * (len(lines) - 1) + SUBTITLE_LINE * max(0, sub_lines - 1)
    b = MARGIN["b"] + legend_height(fig)
    extra = (t - MARGIN["t"]) + (b - MARGIN["b"])
    sized: dict[str, Any] = {}
    if height or extra:
        base = float(height) if height else 0.75 * PANEL_PLOT_W
        cap = max(MAX_ASPECT * PANEL_PLOT_W, subplot_rows(fig) * ROW_CAP)
        sized["height"] = min(base, cap) + extra
    # one validated update for the style, the height and the log axes (each update costs several
    # ms of plotly's property lookups; this runs for every figure): the same layout as three
    fig.update_layout(
        title=dict(text="<br>".join(lines), x=0.01, xanchor="left", xref="container", y=1.0, yref="container",
                   yanchor="top", pad=dict(t=6 + TITLE_LINE * (len(lines) - 1)),   # plotly anchors the first line
                   font=dict(size=TITLE_SIZE)),
        margin=dict(l=MARGIN["l"], r=MARGIN["r"], t=t, b=b),
        # in the bottom margin, below the x axis' title: never on the plot area or an axis title
        legend=dict(orientation="h", x=0.0, xref="container", xanchor="left", y=0.0, yref="container",
                    yanchor="bottom", font=dict(size=LEGEND_SIZE)),
        modebar=dict(orientation="v", remove=["lasso2d", "select2d"]),
        uirevision=uirevision or title,
        font=dict(size=11),
        **sized,
        **_log_ticks(fig),
    )
    _keep_unit_circle(fig)
    return fig


def _axes_of(fig: go.Figure) -> dict[str, list[Any]]:
    """Layout axis names ("xaxis", "yaxis2", ...) with the traces drawn on each: {name: [trace, ...]}."""
    out: dict[str, list[Any]] = {}
    for tr in fig.data:
        for ax in ("x", "y"):
            ref = getattr(tr, f"{ax}axis", None) or ax
            out.setdefault(f"{ax}axis{ref[1:]}", []).append(tr)
    return out


def _positive(values: Any) -> FloatArray:
    try:
        v = np.asarray(values, float).ravel()
    except (TypeError, ValueError):
        return np.empty(0)
    return v[np.isfinite(v) & (v > 0)]


def _log_ticks(fig: go.Figure) -> dict[str, Any]:
    """Log axes with one labelled tick per decade (or per two) written as powers of ten, instead of
    plotly's crowded 2-5-10 labels (returned as a layout update: {axis name: properties}, which
    :func:`style` applies with the rest of its layout); an axis spanning less than a decade and a half gets explicit
    ticks (:func:`log_tick_values`) labelled in full, never plotly's bare digits ("5, 2, 1, 5") nor
    no label at all (a narrow range holding no 2 or 5)."""
    lay = fig.layout
    logs = [n for n in _axis_names(fig) if lay[n].type == "log"]
    if not logs:
        return {}
    update: dict[str, Any] = {}
    for name, trs in _axes_of(fig).items():
        if name not in logs:
            continue
        parts = [_positive(t[name[0]]) for t in trs]
        vals = np.concatenate(parts) if parts else np.empty(0)
        span = float(np.log10(vals.max() / vals.min())) if vals.size else 0.0
        if vals.size and span < 1.5:
            tv, tt = log_tick_values(float(vals.min()), float(vals.max()))
            update[name] = dict(tickmode="array", tickvals=tv, ticktext=tt)
        else:
            update[name] = dict(dtick=1 if span <= 7 else 2, exponentformat="power", showexponent="all")
    return update


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def tick_label(v: float, step: float) -> str:
    """``v`` with as many digits as ticks ``step`` apart need: plain between 10⁻³ and 10⁴, else
    ``m·10ᵉ``."""
    e = int(np.floor(np.log10(abs(v)))) if v else 0
    if -3 <= e < 4:
        dec = max(0, -int(np.floor(np.log10(step))) if step > 0 else 0)
        return f"{v:.{dec}f}"
    m = v / 10.0 ** e
    dec = max(0, e - int(np.floor(np.log10(step)))) if step > 0 else 0
    ms = f"{m:.{min(dec, 6)}f}"
    return ("" if ms in ("1", "1.0") else ms + "·") + "10" + str(e).translate(_SUPERSCRIPT)


def log_tick_values(lo: float, hi: float) -> tuple[list[float], list[str]]:
    """3 to 8 tick values and their labels for a log axis over [lo, hi] (less than 1.5 decades):
    the 1-2-5 values inside, or 1..9 × 10ᵏ, or, on a narrow range, evenly spaced round values."""
    k0, k1 = int(np.floor(np.log10(lo))), int(np.ceil(np.log10(hi)))
    for mant in ((1, 2, 5), (1, 2, 3, 4, 5, 6, 7, 8, 9)):
        tv = [float(f"{m * 10.0 ** k:.12g}") for k in range(k0, k1 + 1) for m in mant if lo <= m * 10.0 ** k <= hi]
        if 3 <= len(tv) <= 8:
            return tv, [tick_label(v, v) for v in tv]   # one significant digit
    # a narrow range: round values in linear steps (a log axis this narrow is nearly linear)
    raw = (hi - lo) / 4 if hi > lo else abs(hi) * 0.1 or 1.0
    step = 10.0 ** np.floor(np.log10(raw))
    step *= next(f for f in (1, 2, 5, 10) if f * step >= raw)
    tv = [float(f"{v:.12g}") for v in np.arange(np.ceil(lo / step) * step, hi + step * 1e-9, step) if v > 0]
    if len(tv) < 2:   # a constant curve: its value
        tv = [lo] if lo == hi else [lo, hi]
    return tv, [tick_label(v, step) for v in tv]


def _axis_names(fig: go.Figure) -> list[str]:
    return [k for k in layout_keys(fig) if k[1:5] == "axis" and k[0] in "xy"]


def _keep_unit_circle(fig: go.Figure) -> None:
    """On every subplot with the unit circle: fix the axes to show it with a margin, and draw a
    pole or zero outside that view on its edge (open symbol, the true value in the hover) instead
    of letting plotly's autorange zoom the circle away."""
    groups: dict[tuple[str, str], list[Any]] = {}  # (x axis, y axis) -> traces of poles and zeros
    for tr in fig.data:
        if tr.name == UNIT_CIRCLE:
            groups[(tr.xaxis or "x", tr.yaxis or "y")] = []
    if not groups:
        return
    for tr in fig.data:
        key = (tr.xaxis or "x", tr.yaxis or "y")
        if key in groups and tr.name != UNIT_CIRCLE and "markers" in (tr.mode or ""):
            groups[key].append(tr)
    for (xa, ya), trs in groups.items():
        pts = [np.asarray(t.x, float) + 1j * np.asarray(t.y, float) for t in trs if t.x is not None]
        r = np.abs(np.concatenate(pts)) if pts else np.empty(0)
        r = r[np.isfinite(r)]
        near = r[r <= PZ_MAX / 1.1]
        L = float(np.clip(1.1 * near.max(), PZ_MIN, PZ_MAX)) if near.size else PZ_MIN
        edge = 0.96 * L
        for t in trs:
            if t.x is None:
                continue
            z = np.asarray(t.x, float) + 1j * np.asarray(t.y, float)
            m = np.maximum(np.abs(z.real), np.abs(z.imag))
            far = m > edge
            if not far.any():
                continue
            zs = np.where(far, z * (edge / np.where(far, m, 1.0)), z)
            base = t.marker.symbol if isinstance(t.marker.symbol, str) else "circle"
            open_sym = base if "open" in base else f"{base}-open"
            t.update(x=zs.real, y=zs.imag,
                     marker=dict(symbol=np.where(far, f"{open_sym}-dot" if "dot" not in open_sym else open_sym,
                                                 base).tolist()),
                     hovertext=[f"{t.name}: {v.real:.4g}{v.imag:+.4g}j" + (" (outside the view, drawn at its edge)"
                                                                        if f else "") for v, f in zip(z, far)],
                     hoverinfo="text")
        getattr(fig.layout, f"xaxis{xa[1:]}").update(range=[-L, L], autorange=False)
        getattr(fig.layout, f"yaxis{ya[1:]}").update(range=[-L, L], autorange=False)


def unit_circle(fig: go.Figure, row: int | None = None, col: int | None = None, name: str = UNIT_CIRCLE) -> None:
    th = np.linspace(0, 2 * np.pi, 361)
    kw = {} if row is None else dict(row=row, col=col)
    fig.add_trace(go.Scatter(x=np.cos(th), y=np.sin(th), mode="lines", name=name,
                             line=dict(color="#999", width=1, dash="dot"), hoverinfo="skip",
                             showlegend=False), **kw)


def siso_response(obj: Any, omega: ArrayLike | None) -> tuple[FloatArray, ComplexArray]:
    """Element (1,1) of the frequency response at ``omega`` (or at the object's own grid):
    measured data as they are, models by ``engines.evaluate.frequency_response``.

    Returns (omega, H) with H complex 1-D.
    """
    from engines import evaluate
    if isinstance(obj, FreqData):
        return np.asarray(obj.omega), np.asarray(obj.H3[0, 0])
    fr = evaluate.frequency_response(obj, omega)
    H = np.asarray(fr.H)
    return np.asarray(fr.omega), (H if H.ndim == 1 else H[0, 0])


#: the branch rule of every phase curve: unwrapped along frequency, then shifted by a multiple of
#: 360° so that its phase at the lowest frequency lies in (PHASE_LOW, PHASE_LOW + 360]. The cut sits
#: at -225° / +135°, away from the usual low-frequency asymptotes 0°, ±90° and ±180°: a cut at ±180°
#: would split models of an unstable or sign-inverting plant (the maglev's start at ≈ -180°) onto
#: branches 360° apart.
PHASE_LOW = -225.0


def phase_deg(H: ArrayLike) -> FloatArray:
    """Phase in degrees of a frequency response on an ascending grid, by :data:`PHASE_LOW`'s rule.

    Every phase trace of the views goes through here, so equal models overlay whatever their
    grids or the branch ``numpy.angle`` happened to return at the first point."""
    ph = np.degrees(np.unwrap(np.angle(np.asarray(H, complex))))
    ok = np.isfinite(ph)
    if not ok.any():
        return ph
    first = ph[np.argmax(ok)]
    return ph - 360.0 * np.ceil((first - PHASE_LOW) / 360.0 - 1.0)


def need(cond: object, message: str) -> None:
    if not cond:
        raise DataError(message)
