"""Views of structure selection and validation: the order-scan plot (like SITB ``arxstruc`` /
``selstruc``), the residual test (``resid``), compare, pole ellipses on the pole-zero view.
Each draws what an engine computed (engines.select / engines.estimate.validation / engines.estimate.uncertainty)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
import plotly.graph_objects as go
from .plotly_compat import make_subplots

from .common import need, style

if TYPE_CHECKING:  # names for the annotations only
    from engines.estimate.uncertainty import PoleEllipses
    from engines.estimate.validation import Comparison, ResidualTest


def scan(plot_data: Mapping[str, Any], title: str | None = None) -> go.Figure:
    """Criterion of every candidate vs its number of parameters; the best per count joined; the chosen one marked.

    ``plot_data`` is :meth:`engines.select.Scan.plot_data`; hover shows the row number (the
    candidate to keep) and the orders.
    """
    pd = plot_data
    need(len(pd["index"]) > 0, "no candidate of the scan succeeded")
    crit = pd["criterion_name"]
    fig = go.Figure()
    text = [f"row {i}: {lab}" for i, lab in zip(pd["index"], pd["labels"])]
    fig.add_trace(go.Scatter(x=pd["n_parameters"], y=pd["criterion"], mode="markers", name="candidates",
                             text=text, hoverinfo="text+y", marker=dict(size=7, color="#1f77b4", opacity=0.6)))
    fig.add_trace(go.Scatter(x=pd["front_n"], y=pd["front_criterion"], mode="lines+markers",
                             name="best per number of parameters", line=dict(color="#ff7f0e"),
                             text=[f"row {i}" for i in pd["front_index"]], hoverinfo="text+y"))
    if pd["best"] is not None:
        j = int(np.flatnonzero(pd["index"] == pd["best"])[0])
        fig.add_trace(go.Scatter(x=[pd["n_parameters"][j]], y=[pd["criterion"][j]], mode="markers",
                                 name=f"chosen: row {pd['best']} ({pd['labels'][j]})",
                                 marker=dict(size=14, color="#d62728", symbol="star")))
    fig.update_xaxes(title_text="number of parameters")
    fig.update_yaxes(title_text={"validation": "validation loss", "fpe": "FPE"}.get(crit, f"{crit.upper()}"))
    return style(fig, title or f"{pd['family']} order scan: {crit} vs number of parameters", "scan", height=380)


def residual_tests(results: Sequence[tuple[str, str | None, ResidualTest]],
                   title: str = "Residual test: autocorrelation of e and cross-correlation with u") -> go.Figure:
    """One or more residual tests ``[(label, color, ResidualTest)]`` (SISO element), with their bands."""
    need(results, "select a model and a data set for the residual test")
    fig = make_subplots(rows=2, cols=1, vertical_spacing=0.14,
                        subplot_titles=("autocorrelation of the residuals r_ee(τ)",
                                        "cross-correlation residuals / input r_eu(τ)"))
    for label, color, rt in results:
        r_ee = np.atleast_2d(rt.r_ee)[0]
        r_eu = rt.r_eu if np.ndim(rt.r_eu) == 1 else rt.r_eu[0, 0]
        bound_cross = np.asarray(rt.bound_cross)   # a float (SISO) or one per output/input pair
        b_eu = float(bound_cross) if bound_cross.ndim == 0 else float(bound_cross[0, 0])
        verdict = "passed" if rt.passed else ("not white" if not rt.white else "correlated with u")
        name = f"{label} ({verdict})"
        fig.add_trace(go.Bar(x=rt.lags_auto[1:], y=r_ee[1:], name=name, marker_color=color, legendgroup=label),
                      row=1, col=1)
        fig.add_trace(go.Bar(x=rt.lags_cross, y=r_eu, name=name, marker_color=color, legendgroup=label,
                             showlegend=False), row=2, col=1)
        for row, b, lags in ((1, rt.bound_auto, rt.lags_auto[1:]), (2, b_eu, rt.lags_cross)):
            for sgn in (1, -1):
                fig.add_trace(go.Scatter(x=[lags[0], lags[-1]], y=[sgn * b, sgn * b], mode="lines",
                                         line=dict(color=color, dash="dash", width=1), showlegend=False,
                                         hoverinfo="skip", legendgroup=label), row=row, col=1)
    fig.update_xaxes(title_text="lag τ (samples)", row=2)
    return style(fig, title, "resid", height=400)


def add_pole_ellipses(fig: go.Figure, ellipses: Sequence[tuple[str, str | None, PoleEllipses]]) -> go.Figure:
    """Draw confidence ellipses ``[(label, color, PoleEllipses)]`` on a pole-zero figure (in place)."""
    for label, color, pe in ellipses:
        for i in range(pe.poles.size):
            e = pe.ellipses[i]
            fig.add_trace(go.Scatter(x=e[0], y=e[1], mode="lines", line=dict(color=color, width=1),
                                     name=f"{label} {int(round(pe.confidence * 100))} % regions",
                                     legendgroup=f"{label} ellipses", showlegend=i == 0, hoverinfo="skip"))
    return fig


def comparison(cmp: Comparison, title: str = "Compare: measured and simulated outputs") -> go.Figure:
    """Measured output and each model's simulation (output 1), fits in the legend.

    A model whose simulation diverges (unstable) is drawn with its one-step prediction
    (``Comparison.predicted``, what SITB's ``compare`` offers), said in its legend entry; a model
    with neither keeps a legend entry naming why, and a note under the title."""
    fig = go.Figure()
    y = np.asarray(cmp.y).reshape(len(cmp.t), -1)[:, 0]
    fig.add_trace(go.Scatter(x=cmp.t, y=y, mode="lines", name="measured", line=dict(color="#444")))
    missing = []
    for name, ys in cmp.simulated.items():
        yp = cmp.predicted.get(name)
        if ys is not None:
            curve, label = ys, f"{name}: fit {cmp.fit_simulated[name]:.1f} %"
        elif yp is not None:
            curve, label = yp, f"{name} (1-step prediction: unstable model): fit {cmp.fit_predicted[name]:.1f} %"
        else:
            missing.append(name)
            # an entry without points: the legend still names the model and why it has no curve
            fig.add_trace(go.Scatter(x=[None], y=[None], mode="lines", line=dict(dash="dot"),
                                     name=f"{name}: not shown ({cmp.errors.get(name, 'no output')})"))
            continue
        fig.add_trace(go.Scatter(x=cmp.t, y=np.asarray(curve).reshape(len(cmp.t), -1)[:, 0], mode="lines",
                                 name=label, line=dict(dash=None if ys is not None else "dash")))
    fig.update_xaxes(title_text="t (s)")
    fig = style(fig, title, "compare", height=340)
    if missing:
        fig.add_annotation(text="not drawn: " + ", ".join(missing), xref="paper", yref="paper", x=0, y=1.0,
                           xanchor="left", yanchor="bottom", showarrow=False, font=dict(size=10, color="#d62728"))
    return fig
