"""Closed-loop evaluation views for multivariable (p x m) models (issue 15).

Matrices of small plots: the four closed-loop transfers as one (p + m) x (p + m) grid of
element-wise magnitudes (rows y_1..y_p, u_1..u_m; columns r2_1..r2_p, r1_1..r1_m), the step
responses in the same grid, the correlation test per (error channel, reference channel) pair,
and the constructed CLOSID signals one channel per row. Every number comes from
``engines.evaluate`` / ``engines.closid``; this module only draws.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
import plotly.graph_objects as go
from .plotly_compat import make_subplots

from engines import evaluate
from .common import frequency_grid, need, style

if TYPE_CHECKING:  # names for the annotations only
    from engines.data import TimeData
    from engines.types import ArrayLike, FloatArray, LTIModel

    from .types import Curve

# beyond this many rows/columns the grid becomes unreadable in a panel
MAX_GRID = 8


def is_mimo(sys: LTIModel) -> bool:
    """True for a model with more than one input or output."""
    return hasattr(sys, "ninputs") and sys.ninputs * sys.noutputs > 1


def _grid(rows: int, cols: int, titles: Sequence[str], shared_x: bool = True) -> go.Figure:
    need(rows <= MAX_GRID and cols <= MAX_GRID, f"the loop has {rows} x {cols} channels; the matrix view "
                                                f"draws at most {MAX_GRID} x {MAX_GRID}")
    return make_subplots(rows=rows, cols=cols, subplot_titles=titles, shared_xaxes=shared_x,
                         # room for the next column's log tick labels (10⁻⁴ is ≈ 30 px wide)
                         horizontal_spacing=min(0.1, 0.3 / max(cols, 1)), vertical_spacing=0.06)


def _titles(rows: Sequence[str], cols: Sequence[str]) -> list[str]:
    return [f"{c} → {r}" for r in rows for c in cols]


def closed_loop_transfers(cs: Sequence[Curve], controller: LTIModel, omega: ArrayLike | None = None) -> go.Figure:
    """|T(P̂, C)| element by element for p x m models ``cs`` = [(label, color, sys)]."""
    omega = frequency_grid([c[2] for c in cs]) if omega is None else np.asarray(omega, float)
    res = [(label, color, evaluate.loop_magnitudes(sys, controller, omega)) for label, color, sys in cs]
    lm0 = res[0][2]
    n = lm0.p + lm0.m
    fig = _grid(n, n, _titles(lm0.row_names, lm0.col_names))
    for label, color, lm in res:
        need(lm.p + lm.m == n, "all models must have the same number of inputs and outputs")
        for i in range(n):
            for j in range(n):
                fig.add_trace(go.Scatter(x=lm.omega, y=lm.magnitude[i, j], name=label, legendgroup=label,
                                         showlegend=i == 0 and j == 0, line=dict(color=color, width=1.5)),
                              row=i + 1, col=j + 1)
    fig.update_xaxes(type="log")
    fig.update_yaxes(type="log")
    return style(fig, f"Closed-loop transfers |T(P̂, C)| ({lm0.p} outputs, {lm0.m} inputs; blocks T, GS / CS, S)",
                 "cl-transfers-mimo", height=150 * n + 110)   # >= 120 px per row


def step_responses(cs: Sequence[Curve], controller: LTIModel, n: int | None = None) -> go.Figure:
    """Step responses of every channel of T(P̂, C), in the layout of :func:`closed_loop_transfers`."""
    res = []
    for label, color, sys in cs:
        k = 200 if n is None else int(n)
        res.append((label, color, evaluate.step_responses(sys, controller, n=k)))
    st0 = res[0][2]
    p, m = st0.T.shape[1], st0.S.shape[1]
    rows = [f"y{i + 1}" for i in range(p)] + [f"u{j + 1}" for j in range(m)]
    cols = [f"r2_{i + 1}" for i in range(p)] + [f"r1_{j + 1}" for j in range(m)]
    fig = _grid(p + m, p + m, _titles(rows, cols))
    for label, color, st in res:
        Y = np.block([[st.T, st.GS], [st.CS, st.S]])          # (n, p+m, p+m)
        for i in range(p + m):
            for j in range(p + m):
                fig.add_trace(go.Scatter(x=st.t, y=Y[:, i, j], name=label, legendgroup=label,
                                         showlegend=i == 0 and j == 0, line=dict(color=color, shape="hv", width=1.5)),
                              row=i + 1, col=j + 1)
    return style(fig, "Closed-loop step responses per channel", "cl-steps-mimo", height=150 * (p + m) + 110)


def correlation_test(cs: Sequence[Curve], controller: LTIModel, data: TimeData, maxlag: int = 25,
                     confidence: float = 0.99) -> go.Figure:
    """Cross-covariance of every simulation-error channel with every reference channel."""
    res = [(label, color, evaluate.correlation_matrix(sys, controller, data, maxlag, confidence))
           for label, color, sys in cs]
    c0 = res[0][2]
    nrow, ncol = len(c0.row_names), len(c0.ref_names)
    fig = _grid(nrow, ncol, [f"R(ε_{r}, {k})(τ)" for r in c0.row_names for k in c0.ref_names])
    for label, color, cm in res:
        for i in range(nrow):
            for k in range(ncol):
                fig.add_trace(go.Scatter(x=cm.lags, y=cm.R[:, i, k], mode="lines", name=label, legendgroup=label,
                                         showlegend=i == 0 and k == 0, line=dict(color=color, width=1.5)),
                              row=i + 1, col=k + 1)
                b = float(cm.bound[i, k])
                fig.add_trace(go.Scatter(x=[cm.lags[0], cm.lags[-1], None, cm.lags[0], cm.lags[-1]],
                                         y=[b, b, None, -b, -b], mode="lines", showlegend=False, hoverinfo="skip",
                                         legendgroup=label, line=dict(color=color, dash="dash", width=1)),
                              row=i + 1, col=k + 1)
    ref = "d_u r (unstable C)" if c0.reference == "Du r" else "r = r1 + C r2"
    return style(fig, f"Correlation test per pair ({int(round(confidence * 100))} % band; reference {ref})",
                 "corr-mimo", height=150 * nrow + 110)


def signals(x: FloatArray | Sequence[Any], z: FloatArray | Sequence[Any], Ts: float = 1.0, x_name: str = "x",
            z_name: str = "z", title: str = "Constructed signals") -> go.Figure:
    """The CLOSID step-1 plot for several channels: one row per channel of x, then of z."""
    x2 = np.asarray(x, float).reshape(len(x), -1)
    z2 = np.asarray(z, float).reshape(len(z), -1)
    need(x2.shape[0] == z2.shape[0], "x and z must have equal length")
    nx, nz = x2.shape[1], z2.shape[1]
    need(nx + nz <= 2 * MAX_GRID, f"{nx + nz} channels are too many to draw")
    t = np.arange(x2.shape[0]) * Ts
    names = [f"{x_name}[{k + 1}]" for k in range(nx)] + [f"{z_name}[{k + 1}]" for k in range(nz)]
    fig = make_subplots(rows=nx + nz, cols=1, shared_xaxes=True, subplot_titles=names, vertical_spacing=0.03)
    for k in range(nx + nz):
        v = x2[:, k] if k < nx else z2[:, k - nx]
        fig.add_trace(go.Scatter(x=t, y=v, name=names[k], line=dict(width=1, color="#1f77b4" if k < nx else "#d62728"),
                                 showlegend=False), row=k + 1, col=1)
    fig.update_xaxes(title_text="t (s)", row=nx + nz)
    return style(fig, title, "closid-signals-mimo", height=90 * (nx + nz) + 80)


def io_simulation(cs: Sequence[Curve], controller: LTIModel, data: TimeData) -> go.Figure:
    """Noise-free loop simulation per channel (y_1..y_p, u_1..u_m) over the measured signals."""
    from .common import MEASURED
    sims = [(label, color, evaluate.simulate_loop(sys, controller, data)) for label, color, sys in cs]
    N = data.N
    Ym = np.hstack([np.asarray(data.y).reshape(N, -1), np.asarray(data.u).reshape(N, -1)])
    p = np.asarray(data.y).reshape(N, -1).shape[1]
    n = Ym.shape[1]
    names = [f"y{i + 1}" for i in range(p)] + [f"u{j + 1}" for j in range(n - p)]
    fig = make_subplots(rows=n, cols=1, shared_xaxes=True, subplot_titles=names, vertical_spacing=0.03)
    for k in range(n):
        fig.add_trace(go.Scatter(x=data.t, y=Ym[:, k], name="measured", legendgroup="m", showlegend=k == 0,
                                 line=dict(color=MEASURED, width=1)), row=k + 1, col=1)
    for label, color, sim in sims:
        Yh = np.hstack([sim.y_hat.reshape(N, -1), sim.u_hat.reshape(N, -1)])
        for k in range(n):
            fig.add_trace(go.Scatter(x=data.t, y=Yh[:, k], name=label, legendgroup=label, showlegend=k == 0,
                                     line=dict(color=color, width=1)), row=k + 1, col=1)
    fig.update_xaxes(title_text="t (s)", row=n)
    return style(fig, f"Input/output simulation over {data.name or 'data'}", "io-sim-mimo", height=135 * n + 110)
