"""ORTTOOL panel plots: initial-condition selection, Hankel singular values, coefficients with
uncertainty, simulation and prediction error (ALGORITHMS §4.5–4.9)."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import plotly.graph_objects as go
from .plotly_compat import make_subplots

from engines import evaluate
from engines.data import TimeData

from .common import MEASURED, curves, need, style

if TYPE_CHECKING:  # names for the annotations only
    from engines.estimate import Estimate
    from engines.types import ArrayLike, LTIModel

    from .types import Curves


def initial_conditions(c: ArrayLike, selected: ArrayLike | None = None, lo: float = 0.05, hi: float = 0.95,
                       title: str = "Initial conditions: projection onto R_u") -> go.Figure:
    """Bars of the projection measure c_j of each initial-condition column, the companion
    sqrt(1 - c_j²), and the default selection band (ALGORITHMS §4.5).

    Parameters
    ----------
    c : array_like
        The projections c_j (``engines.orttool.initial_condition_test``'s ``projection``).
    selected : array_like of int, optional
        Indices (from 0) of the selected initial conditions, drawn green.
    lo, hi : float
        The selection band drawn shaded.
    title : str

    Returns
    -------
    plotly.graph_objects.Figure

    Examples
    --------
    >>> import figures
    >>> fig = figures.initial_conditions([0.02, 0.5, 0.99], selected=[1])
    >>> fig.data[0].marker.color                        # the selected one green
    ('#1f77b4', '#2ca02c', '#1f77b4')
    >>> np.allclose(fig.data[1].y, np.sqrt(1 - np.array([0.02, 0.5, 0.99]) ** 2))
    True
    """
    c = np.asarray(c, float).ravel()
    idx = np.arange(1, c.size + 1)
    sel = np.zeros(c.size, bool) if selected is None else np.isin(idx - 1, np.asarray(selected, int))
    fig = go.Figure()
    fig.add_trace(go.Bar(x=idx, y=c, name="c_j = ‖Π r_j‖/‖r_j‖",
                         marker_color=np.where(sel, "#2ca02c", "#1f77b4").tolist()))
    fig.add_trace(go.Scatter(x=idx, y=np.sqrt(np.clip(1 - c ** 2, 0, None)), mode="markers",
                             name="√(1 − c_j²)", marker=dict(symbol="diamond", color="#ff7f0e")))
    fig.add_hrect(y0=lo, y1=hi, fillcolor="#2ca02c", opacity=0.07, line_width=0)
    fig.update_xaxes(title_text="initial condition j", dtick=1)
    fig.update_yaxes(range=[0, 1.05])
    return style(fig, title, "ic", height=320)


def hankel(hsv: ArrayLike, order: int | None = None, title: str = "Hankel singular values") -> go.Figure:
    """Hankel singular values (log scale) with the chosen reduction order marked."""
    s = np.asarray(hsv, float).ravel()
    k = np.arange(1, s.size + 1)
    colors = ["#1f77b4" if (order is None or i <= order) else "#c7c7c7" for i in k]
    fig = go.Figure(go.Bar(x=k, y=s, marker_color=colors, name="σ_k"))
    if order is not None:
        fig.add_vline(x=order + 0.5, line=dict(color="#d62728", dash="dash"),
                      annotation_text=f"order {order}", annotation_position="top right")
    fig.update_xaxes(title_text="k", dtick=1)
    fig.update_yaxes(type="log")
    return style(fig, title, "hsv", height=320)


def coefficients(estimate: Estimate, n_sigma: float = 2.0, title: str = "Coefficients α_k with ±2σ") -> go.Figure:
    """Estimated basis coefficients with ±n_sigma error bars (fast decay = good basis)."""
    th = np.asarray(estimate.parameters, float).ravel()
    need(th.size > 0, "the estimate has no parameters")
    sd = estimate.std
    k = np.arange(th.size)
    err = None if sd is None else dict(type="data", array=n_sigma * np.asarray(sd)[: th.size], visible=True)
    fig = go.Figure(go.Bar(x=k, y=th, error_y=err, name="α_k", marker_color="#1f77b4"))
    fig.update_xaxes(title_text="k", dtick=1)
    return style(fig, title.replace("2σ", f"{n_sigma:g}σ"), "coef", height=320)


def _estimate(obj: Estimate | LTIModel) -> Estimate:
    from engines.estimate import Estimate

    return obj if isinstance(obj, Estimate) else Estimate(model=obj, method="model")


def simulation(models: Curves, data: TimeData, title: str = "Simulation ŷ = H(q) u") -> go.Figure:
    """Open-loop simulation of each model on the data's input, over the measured output, with fit
    (``engines.evaluate.prediction_error`` without a noise model: the simulation).

    Parameters
    ----------
    models : list of (label, color, LTI or Estimate)
    data : TimeData
        SISO data; the models are driven by its input.
    title : str

    Returns
    -------
    plotly.graph_objects.Figure
        The measured output and each model's simulation, its fit in the legend.

    Examples
    --------
    >>> import figures
    >>> from engines.lti import tf_q
    >>> from engines.simulate import open_loop, prbs
    >>> G = tf_q([0, 0.5, 0.2], [1, -1.2, 0.5])
    >>> d = open_loop(G, prbs(300, seed=1), noise=0.05, seed=2)
    >>> fig = figures.simulation(("G", None, G), d)
    >>> [t.name for t in fig.data]
    ['measured y', 'G (fit 96.2 %)']
    >>> np.allclose(fig.data[1].y, np.ravel(evaluate.prediction_error(G, d).y_hat))
    True
    """
    need(isinstance(data, TimeData) and data.is_siso, "the simulation view needs SISO time data")
    cs = curves(models)
    need(cs, "select at least one model")
    fig = go.Figure(go.Scatter(x=data.t, y=np.ravel(data.y), name="measured y", line=dict(color=MEASURED, width=1)))
    for label, color, sys in cs:
        pe = evaluate.prediction_error(sys, data)
        fig.add_trace(go.Scatter(x=data.t, y=np.ravel(pe.y_hat), name=f"{label} (fit {float(pe.fit):.1f} %)",
                                 line=dict(color=color)))
    fig.update_xaxes(title_text="t (s)")
    return style(fig, title, "ot-sim", height=340)


def prediction_error(models: Curves, data: TimeData, maxlag: int = 25, confidence: float = 0.99,
                     title: str = "Prediction error and residual tests") -> go.Figure:
    """Simulation error e = y − H u, its auto-correlation and its cross-correlation with u, with the
    bands (``engines.evaluate.residual_test``).

    Parameters
    ----------
    models : list of (label, color, LTI or Estimate)
    data : TimeData
        SISO data.
    maxlag : int
        Largest lag of the correlations.
    confidence : float
        Level of the bands.
    title : str

    Returns
    -------
    plotly.graph_objects.Figure
        e(t), its auto-correlation and its cross-correlation with u (three rows).

    Examples
    --------
    >>> import figures
    >>> from engines.lti import tf_q
    >>> from engines.simulate import open_loop, prbs
    >>> G = tf_q([0, 0.5, 0.2], [1, -1.2, 0.5])
    >>> d = open_loop(G, prbs(300, seed=1), noise=0.05, seed=2)
    >>> fig = figures.prediction_error(("G", None, G), d)
    >>> [t.name for t in fig.data], len(fig.layout.shapes)          # ± band of both correlations
    (['G', 'G', 'G'], 4)
    """
    need(isinstance(data, TimeData) and data.is_siso, "the prediction-error view needs SISO time data")
    cs = curves(models)
    need(cs, "select at least one model")
    fig = make_subplots(rows=3, cols=1, subplot_titles=("e(t)", "normalised R_e(τ)", "normalised R_eu(τ)"),
                        vertical_spacing=0.1)
    for label, color, sys in cs:
        r = evaluate.residual_test(_estimate(sys), data, lags=maxlag, confidence=confidence)
        fig.add_trace(go.Scatter(x=data.t, y=np.ravel(r.e), name=label, legendgroup=label,
                                 line=dict(color=color, width=1)), row=1, col=1)
        fig.add_trace(go.Scatter(x=r.lags_auto, y=r.r_ee, mode="lines+markers", name=label, legendgroup=label,
                                 showlegend=False, line=dict(color=color), marker=dict(size=3)), row=2, col=1)
        fig.add_trace(go.Scatter(x=r.lags_cross, y=r.r_eu, mode="lines+markers", name=label, legendgroup=label,
                                 showlegend=False, line=dict(color=color), marker=dict(size=3)), row=3, col=1)
        for row, b in ((2, r.bound_auto), (3, float(np.max(np.asarray(r.bound_cross))))):
            for sgn in (1, -1):
                fig.add_hline(y=sgn * b, line=dict(color=color, dash="dash", width=1), row=row, col=1)
    return style(fig, title, "ot-pe", height=460)
