"""Experiment panel plots (the lab, issue 28): the predicted band and the least-costly margin curve.

Both draw what :mod:`boards.tools_experiment` returned; for a hidden plant the prediction has no
band of ``|G|`` (it would show the plant), only the band's relative width, which is drawn instead.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import plotly.graph_objects as go

from .common import need, style


def prediction_band(pred: Any, title: str = "Predicted band of the plant model") -> go.Figure:
    """``|G|`` with its predicted confidence band, or (hidden plant) the band's relative half width
    in percent; ``pred`` is a :class:`boards.tools_experiment.ExperimentPrediction`."""
    need(hasattr(pred, "relative_band") and hasattr(pred, "omega"),
         "the band plot needs a prediction of Session.predict_experiment")
    fig = go.Figure()
    w = np.asarray(pred.omega, float)
    level = f"{pred.confidence:.0%}"
    if pred.band is not None:
        b = pred.band
        fig.add_trace(go.Scatter(x=w, y=np.asarray(b.magnitude_high), mode="lines", name=f"{level} band",
                                 line=dict(color="rgba(31,119,180,0.4)", width=1)))
        fig.add_trace(go.Scatter(x=w, y=np.maximum(np.asarray(b.magnitude_low), 1e-300), mode="lines",
                                 name=f"{level} band (low)", fill="tonexty", fillcolor="rgba(31,119,180,0.15)",
                                 line=dict(color="rgba(31,119,180,0.4)", width=1), showlegend=False))
        fig.add_trace(go.Scatter(x=w, y=np.asarray(b.magnitude), mode="lines", name="|G| (limit model)",
                                 line=dict(color="#1f77b4")))
        fig.update_yaxes(title_text="|G|", type="log")
    else:
        fig.add_trace(go.Scatter(x=w, y=100 * np.asarray(pred.relative_band, float), mode="lines",
                                 name=f"{level} band half width", line=dict(color="#1f77b4")))
        fig.update_yaxes(title_text="± % of |G|", type="log")
    fig.update_xaxes(title_text="ω (rad/s)", type="log")
    return style(fig, f"{title} ({pred.method}, N = {pred.N})", "experiment-band", height=300)


def margin_curve(lc: Any, title: str = "Least costly experiment: predicted margin vs N") -> go.Figure:
    """The predicted robust margin (and its lower quantile) against the length N, the target and
    the shortest N found; ``lc`` is a :class:`boards.tools_experiment.LeastCostly`."""
    need(hasattr(lc, "curve_N") and hasattr(lc, "curve_margin"), "the margin curve needs a least-costly result")
    fig = go.Figure()
    n = np.asarray(lc.curve_N, float)
    fig.add_trace(go.Scatter(x=n, y=np.asarray(lc.curve_margin), mode="lines", name="predicted margin",
                             line=dict(color="#1f77b4")))
    fig.add_trace(go.Scatter(x=n, y=np.asarray(lc.curve_low), mode="lines", name="lower quantile",
                             line=dict(color="#1f77b4", dash="dot")))
    fig.add_trace(go.Scatter(x=[n.min(), n.max()], y=[lc.target_margin] * 2, mode="lines", name="target",
                             line=dict(color="#d62728", dash="dash")))
    fig.add_trace(go.Scatter(x=[lc.N], y=[lc.margin], mode="markers", name=f"N = {lc.N}",
                             marker=dict(size=10, color="#2ca02c")))
    fig.update_xaxes(title_text="N (samples)", type="log")
    fig.update_yaxes(title_text="robust margin")
    return style(fig, title, "experiment-curve", height=300)
