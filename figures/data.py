"""Data views: time series of every signal of a data set, and their spectra."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import plotly.graph_objects as go
from .plotly_compat import make_subplots

from engines import evaluate
from engines.data import TimeData

from .common import PALETTE, curves, need, style

if TYPE_CHECKING:  # names for the annotations only
    from .types import Curve, Curves

_ORDER = ("r1", "r2", "u", "y")


def _timedata(items: Curves) -> list[Curve]:
    cs = curves(items)
    need(cs and all(isinstance(c[2], TimeData) for c in cs), "select time-domain data sets for this view")
    return cs


def time_series(items: Curves, max_points: int = 20000) -> go.Figure:
    """One subplot per signal present in any of the data sets (r1, r2, u, y); sets overlaid."""
    cs = _timedata(items)
    names = [k for k in _ORDER if any(k in c[2].signals() for c in cs)]
    fig = make_subplots(rows=len(names), cols=1, shared_xaxes=True, subplot_titles=names, vertical_spacing=0.06)
    for k, (label, color, d) in enumerate(cs):
        step = max(1, d.N // max_points)  # decimate only for drawing very long records
        sig = d.signals()
        for row, nm in enumerate(names, start=1):
            if nm not in sig:
                continue
            s = np.asarray(sig[nm]).reshape(d.N, -1)
            for ch in range(s.shape[1]):
                fig.add_trace(go.Scatter(x=d.t[::step], y=s[::step, ch], name=label, legendgroup=label,
                                         showlegend=row == 1 and ch == 0, line=dict(width=1, color=color)),
                              row=row, col=1)
    fig.update_xaxes(title_text="t (s)", row=len(names))
    return style(fig, "Time series", "time-series", height=120 + 110 * len(names))


def spectra(items: Curves, nperseg: int = 256) -> go.Figure:
    """Welch power spectral densities (one-sided, rad/s) of every signal of the data sets."""
    cs = _timedata(items)
    names = [k for k in _ORDER if any(k in c[2].signals() for c in cs)]
    fig = make_subplots(rows=len(names), cols=1, shared_xaxes=True, subplot_titles=[f"Φ_{n}" for n in names],
                        vertical_spacing=0.06)
    for label, color, d in cs:
        spec = evaluate.signal_spectra(d, nperseg=nperseg)
        for row, nm in enumerate(names, start=1):
            if nm not in spec:
                continue
            w, P = spec[nm]
            for ch in range(P.shape[1]):
                fig.add_trace(go.Scatter(x=w, y=P[:, ch], name=label, legendgroup=label,
                                         showlegend=row == 1 and ch == 0, line=dict(width=1, color=color)),
                              row=row, col=1)
    fig.update_xaxes(type="log")
    fig.update_yaxes(type="log")
    fig.update_xaxes(title_text="ω (rad/s)", row=len(names))
    return style(fig, "Spectra (Welch)", "spectra", height=120 + 110 * len(names))


__all__ = ["time_series", "spectra", "PALETTE"]
