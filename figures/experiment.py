"""Experiment panel plots (the lab, issue 28): the predicted band and the least-costly margin curve.

Both draw what :mod:`boards.tools_experiment` returned; for a hidden plant the prediction has no
band of ``|G|`` (it would show the plant), only the band's relative width, which is drawn instead.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import plotly.graph_objects as go

from .common import need, style
from .robust import uncertainty_ellipse


def prediction_band(pred: Any, title: str = "Predicted band of the plant model") -> go.Figure:
    """``|G|`` with its predicted confidence band, or (hidden plant) the band's relative half width
    in percent; ``pred`` is a :class:`boards.tools_experiment.ExperimentPrediction`.

    Parameters
    ----------
    pred : ExperimentPrediction
        What ``Session.predict_experiment`` returned.
    title : str
        The method and N are appended.

    Returns
    -------
    plotly.graph_objects.Figure

    Examples
    --------
    >>> import figures
    >>> from boards import Session
    >>> pred = Session().predict_experiment("maglev", controller_id="scenario", N=400)
    >>> fig = figures.prediction_band(pred)
    >>> [t.name for t in fig.data]
    ['95% band', '95% band (low)', '|G| (limit model)']
    >>> np.allclose(fig.data[0].y, pred.band.magnitude_high)
    True
    """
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
        top = float(np.max(np.asarray(b.magnitude_high)))
        if top > 0 and np.isfinite(top):
            # a zero at Nyquist (the maglev plant's q^-1 + q^-2) sends |G| to 1e-12 there: show the
            # four decades below the peak, where the band is read
            fig.update_yaxes(range=[np.log10(top) - 4.0, np.log10(top) + 0.3])
    else:
        fig.add_trace(go.Scatter(x=w, y=100 * np.asarray(pred.relative_band, float), mode="lines",
                                 name=f"{level} band half width", line=dict(color="#1f77b4")))
        fig.update_yaxes(title_text="± % of |G|", type="log")
    fig.update_xaxes(title_text="ω (rad/s)", type="log")
    return style(fig, f"{title} ({pred.method}, N = {pred.N})", "experiment-band", height=300)


def prediction_ellipse(pred: Any, axes: tuple[int, int] = (0, 1)) -> go.Figure:
    """The predicted 99 % uncertainty ellipsoid of the prediction ``pred`` (an
    :class:`boards.tools_experiment.ExperimentPrediction` of a plant that is not hidden), projected
    on the parameters ``axes``: the ellipse the method's own step would draw from the data, around
    the parameters' limit values (for the maglev scenario HVB Fig. 3a's (β, γ), before the experiment).

    Parameters
    ----------
    pred : ExperimentPrediction
        What ``Session.predict_experiment`` returned for a plant that is not hidden.
    axes : (int, int)
        The two parameters the ellipsoid is projected on.

    Returns
    -------
    plotly.graph_objects.Figure
        :func:`figures.robust.uncertainty_ellipse` of the projection, its centre named "limit value θ*".

    Examples
    --------
    >>> import figures
    >>> from boards import Session
    >>> pred = Session().predict_experiment("maglev", controller_id="scenario", N=400)
    >>> fig = figures.prediction_ellipse(pred)
    >>> [t.name for t in fig.data], pred.names
    (['ellipse', 'limit value θ*'], ('beta', 'gamma'))
    >>> np.allclose([fig.data[1].x[0], fig.data[1].y[0]], pred.ellipsoid.center)
    True
    """
    ell: Any = getattr(pred, "ellipsoid", None)
    need(ell is not None, "the ellipse needs the prediction of a plant that is not hidden")
    i, j = axes
    n = np.size(ell.center)
    need(n >= 2 and 0 <= i < n and 0 <= j < n and i != j, f"the ellipse needs two of the {n} parameters")
    sub = ell.project(i, j)
    names = tuple(pred.names) if len(pred.names) == n else tuple(f"θ{k + 1}" for k in range(n))
    what = "" if n == 2 else f", projected on ({names[i]}, {names[j]}) of {n} parameters"
    fig = uncertainty_ellipse(sub, names=(names[i], names[j]),
                              title=f"Predicted {ell.confidence:.0%} ellipse ({pred.method}, N = {pred.N}{what})")
    fig.data[1].name = "limit value θ*"
    fig.layout.uirevision = "experiment-ellipse"   # its own zoom, apart from the robust panel's ellipse
    return fig


def margin_curve(lc: Any, title: str = "Least costly experiment: predicted margin vs N") -> go.Figure:
    """The predicted robust margin (and its lower quantile) against the length N, the target and
    the shortest N found; ``lc`` is a :class:`boards.tools_experiment.LeastCostly`.

    Parameters
    ----------
    lc : LeastCostly
        What ``Session.least_costly_experiment`` returned.
    title : str

    Returns
    -------
    plotly.graph_objects.Figure

    Examples
    --------
    >>> import figures
    >>> from boards.tools_experiment import LeastCostly
    >>> lc = LeastCostly(N=200, feasible=True, margin=1.1, margin_low=1.02, curve_N=np.array([50, 100, 200, 400]),
    ...                  curve_margin=np.array([0.6, 0.9, 1.1, 1.3]), curve_low=np.array([0.5, 0.8, 1.02, 1.2]),
    ...                  target_margin=1.0)
    >>> fig = figures.margin_curve(lc)
    >>> [t.name for t in fig.data]
    ['predicted margin', 'lower quantile', 'target', 'N = 200']
    >>> list(fig.data[3].x), list(fig.data[3].y)
    ([200], [1.1])
    """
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
