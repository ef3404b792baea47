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

from ..viser_compat import layout_keys, set_template

if TYPE_CHECKING:  # names for the annotations only
    from engines.types import ArrayLike, ComplexArray, FloatArray

    from ..types import Curve, Curves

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


def figure_aspect(fig: go.Figure, default: float = 0.75, width: float = PANEL_PLOT_W,
                  minimum: float = MIN_ASPECT) -> float:
    """viser's aspect (height / width) for ``fig`` drawn ``width`` px wide: its own layout height
    when it sets one (matrices of subplots do), else ``default``; always in [minimum, 1]."""
    h = getattr(fig.layout, "height", None)
    a = float(default) if not h else float(h) / float(width)
    return float(min(MAX_ASPECT, max(minimum, MIN_ASPECT, a)))


def style(fig: go.Figure, title: str, uirevision: str | None = None, height: float | None = None) -> go.Figure:
    """Common layout: white template (:data:`TEMPLATE`), title at the left, plotly's mode
    bar upright in the right margin (it never covers a title), legend below, readable log ticks,
    the unit circle kept in view, and a ``uirevision`` so the user's zoom survives updates.

    ``height`` is the figure's height in px for a plot :data:`PANEL_PLOT_W` wide (the app turns
    it into viser's aspect, :func:`figure_aspect`); at most as tall as wide."""
    set_template(fig, TEMPLATE)
    fig.update_layout(
        title=dict(text=title, x=0.01, xanchor="left", font=dict(size=13)),
        margin=dict(l=55, r=38, t=44, b=40),
        legend=dict(orientation="h", y=-0.15, font=dict(size=10)),
        modebar=dict(orientation="v", remove=["lasso2d", "select2d"]),
        uirevision=uirevision or title,
        font=dict(size=11),
    )
    if height:
        fig.update_layout(height=min(float(height), MAX_ASPECT * PANEL_PLOT_W))
    _log_ticks(fig)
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


def _log_ticks(fig: go.Figure) -> None:
    """Log axes with one labelled tick per decade (or per two) written as powers of ten, instead of
    plotly's crowded 2-5-10 labels; an axis spanning less than a decade and a half keeps 2 and 5."""
    lay = fig.layout
    logs = [n for n in _axis_names(fig) if lay[n].type == "log"]
    if not logs:
        return
    update = {}
    for name, trs in _axes_of(fig).items():
        if name not in logs:
            continue
        parts = [_positive(t[name[0]]) for t in trs]
        vals = np.concatenate(parts) if parts else np.empty(0)
        span = float(np.log10(vals.max() / vals.min())) if vals.size else 0.0
        update[name] = dict(dtick=(1 if span <= 7 else 2) if span >= 1.5 else "D2", exponentformat="power",
                            showexponent="all")
    fig.update_layout(update)   # one validated update for all axes (this runs for every figure)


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
