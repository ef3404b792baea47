"""FREQID panel plots: the weight editor and the SK iteration criterion (ALGORITHMS §3.4, §3.7)."""
from __future__ import annotations

import numpy as np
import plotly.graph_objects as go

from engines.data import FreqData

from .common import MEASURED, need, style


def weight(w, intervals=(), data=None, title="Weighting function"):
    """Amplitude of a weighting function (FreqData), with the editor's interval markers.

    Parameters
    ----------
    w : FreqData
        The weight (element (1,1) is drawn).
    intervals : sequence of (omega_lo, omega_hi)
        Frequency intervals selected in the editor (drawn as shaded bands).
    data : FreqData, optional
        The measured response the weight belongs to, drawn faintly for orientation.
    """
    need(isinstance(w, FreqData), "the weight editor needs a frequency-data weight (FreqData)")
    fig = go.Figure()
    if data is not None:
        fig.add_trace(go.Scatter(x=data.omega, y=np.abs(data.H3[0, 0]), mode="lines", name="|data|",
                                 line=dict(color=MEASURED, width=1, dash="dot")))
    fig.add_trace(go.Scatter(x=w.omega, y=np.abs(w.H3[0, 0]), mode="lines+markers", name="|weight|",
                             line=dict(color="#d62728"), marker=dict(size=3)))
    for k, (lo, hi) in enumerate(intervals):
        fig.add_vrect(x0=float(lo), x1=float(hi), fillcolor="#ff7f0e", opacity=0.15, line_width=0,
                      annotation_text=f"interval {k + 1}", annotation_position="top left")
        for x in (lo, hi):
            fig.add_vline(x=float(x), line=dict(color="#ff7f0e", width=1, dash="dash"))
    fig.update_xaxes(type="log", title_text="ω (rad/s)")
    fig.update_yaxes(type="log")
    return style(fig, title, "weight", height=340)


def criterion(values, title="SK iterations: criterion per iteration"):
    """The criterion J after each Sanathanan–Koerner / max-amplitude iteration (log scale)."""
    v = np.asarray(values, float).ravel()
    fig = go.Figure(go.Scatter(x=np.arange(1, v.size + 1), y=v, mode="lines+markers", name="J",
                               line=dict(color="#1f77b4")))
    fig.update_xaxes(title_text="iteration", dtick=1)
    fig.update_yaxes(type="log" if v.size and np.all(v > 0) else "linear", title_text="J")
    return style(fig, title, "sk", height=300)
