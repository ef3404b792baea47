"""The seven CLOSID model-evaluation views (ALGORITHMS §2.9) and the plots of the CLOSID panel.

Every builder is a pure function: models (+ controller, data) in, ``plotly.graph_objects.Figure``
out. Several models are overlaid, each in its colour; measured data is grey. The numbers drawn are
those of ``engines.evaluate`` (the views compute nothing themselves).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Sequence

import numpy as np
import plotly.graph_objects as go
from .plotly_compat import make_subplots

from engines import evaluate
from engines.data import DataError, TimeData

from . import closid_mimo as _mimo
from .common import MEASURED, curves, frequency_grid, need, style, unit_circle

if TYPE_CHECKING:  # names for the annotations only
    from engines.robust import RST
    from engines.types import ArrayLike, FloatArray, LTIModel

    from .types import Curve, Curves

# the 2 x 2 layout of T(P, C): rows y, u; columns r2, r1 (ALGORITHMS §1.1)
BLOCKS = (("T: r2 → y", 0, 0), ("G S: r1 → y", 0, 1), ("C S: r2 → u", 1, 0), ("S: r1 → u", 1, 1))
# an RST controller R u = T r - S y: the four blocks are those of its feedback part S/R, and a third
# row shows the reference transfers of the 2-DOF loop
RST_BLOCKS = ("r → y (T/R 2-DOF):<br>B T/(A R + B S)", "r → u (T/R 2-DOF):<br>A T/(A R + B S)")  # two lines: a column is ≈ 190 px


def _titles(rst: RST | None) -> list[str]:
    if rst is None:
        return [b[0] for b in BLOCKS]
    return [f"{b[0]} (S/R feedback)" for b in BLOCKS] + list(RST_BLOCKS)


def _lti_only(cs: Sequence[Curve], what: str) -> list[Curve]:
    out = [c for c in cs if hasattr(c[2], "A") or hasattr(c[2], "num") or hasattr(c[2], "num_array")]
    need(out, f"{what} needs at least one parametric model (transfer function or state space)")
    return out


def _any_mimo(cs: Sequence[Curve]) -> bool:
    """Multivariable models (or a multivariable controller) go to the matrix views."""
    return any(_mimo.is_mimo(c[2]) for c in cs)


def closed_loop_transfers(models: Curves, controller: LTIModel, omega: ArrayLike | None = None,
                          rst: RST | None = None) -> go.Figure:
    """View 1: amplitudes of the four closed-loop transfers T(P̂, C), laid out 2 × 2.

    With ``rst`` (the RST controller whose feedback part is ``controller``), a third row shows the
    reference transfers of the 2-DOF loop (``engines.evaluate.rst_responses``)."""
    cs = _lti_only(curves(models), "the closed-loop transfer view")
    if _any_mimo(cs):
        return _mimo.closed_loop_transfers(cs, controller, omega)
    omega = frequency_grid([c[2] for c in cs]) if omega is None else np.asarray(omega, float)
    rows = 2 if rst is None else 3
    fig = make_subplots(rows=rows, cols=2, subplot_titles=_titles(rst), shared_xaxes=True, vertical_spacing=0.1)
    for label, color, sys in cs:
        lm = evaluate.loop_magnitudes(sys, controller, omega)   # rows y, u; columns r2, r1
        for k, (title, i, j) in enumerate(BLOCKS):
            fig.add_trace(go.Scatter(x=lm.omega, y=lm.magnitude[i, j], name=label, legendgroup=label,
                                     showlegend=k == 0, line=dict(color=color)), row=i + 1, col=j + 1)
        if rst is not None:
            rr = evaluate.rst_responses(sys, rst, n=2, omega=lm.omega, allow_unstable=True)
            for j, mag in enumerate((rr.magnitude_ry, rr.magnitude_ru)):
                fig.add_trace(go.Scatter(x=rr.omega, y=mag, name=label, legendgroup=label, showlegend=False,
                                         line=dict(color=color, dash="dot")), row=3, col=j + 1)
    fig.update_xaxes(type="log")
    fig.update_yaxes(type="log")
    fig.update_xaxes(title_text="ω (rad/s)", row=rows)
    title = "Closed-loop transfer functions |T(P̂, C)|" + ("" if rst is None else " — RST: S/R feedback and T/R 2-DOF")
    return style(fig, title, "cl-transfers", height=400 if rst is None else 560)


def closed_loop_poles(models: Curves, controller: LTIModel) -> go.Figure:
    """View 2: poles of the interconnection (hidden modes kept) with the unit circle."""
    cs = _lti_only(curves(models), "the closed-loop pole view")
    fig = go.Figure()
    unit_circle(fig)
    for label, color, sys in cs:
        p = evaluate.closed_loop_poles(sys, controller)
        stable = evaluate.loop_is_stable(sys, controller)
        fig.add_trace(go.Scatter(x=p.real, y=p.imag, mode="markers", name=f"{label} ({'stable' if stable else 'UNSTABLE'})",
                                 marker=dict(symbol="x", size=10, color=color)))
    fig.update_xaxes(title_text="Re", zeroline=True)
    fig.update_yaxes(title_text="Im", scaleanchor="x", scaleratio=1, zeroline=True)
    return style(fig, "Closed-loop poles", "cl-poles", height=400)


def _refs(data: TimeData) -> tuple[FloatArray, FloatArray]:
    need(isinstance(data, TimeData), "this view needs a time-domain data set (TimeData)")
    need(data.is_siso, "the CLOSID views handle SISO data")
    need(data.r1 is not None or data.r2 is not None, f"data set {data.name!r} has no reference r1 or r2")
    r2 = np.zeros(data.N) if data.r2 is None else np.ravel(data.r2)
    r1 = np.zeros(data.N) if data.r1 is None else np.ravel(data.r1)
    return r2, r1


def simulate(plant: LTIModel, controller: LTIModel, data: TimeData) -> tuple[FloatArray, FloatArray]:
    """Noise-free loop simulation driven by the recorded r1, r2 (``engines.evaluate.simulate_loop``):
    returns (ŷ, û). A model whose loop with ``controller`` is unstable is refused (DataError naming
    the poles): its simulation only diverges, and the view says so instead of drawing it."""
    _refs(data)
    sim = evaluate.simulate_loop(plant, controller, data)
    return np.ravel(sim.y_hat), np.ravel(sim.u_hat)


def _each_model(cs: Sequence[Curve], compute: Any, what: str) -> tuple[list[tuple[Curve, Any]], list[tuple[Curve, str]]]:
    """``compute(model)`` for each curve: the results, and the models it refused with the reason
    (an unstable loop, a diverging simulation). One such model does not take the view from the
    others; if every model is refused, the view is (DataError naming each)."""
    done, refused = [], []
    for c in cs:
        try:
            done.append((c, compute(c[2])))
        except DataError as e:
            refused.append((c, str(e).split(" (pass ")[0]))
    if not done:
        raise DataError(f"{what}: " + "; ".join(f"'{c[0]}': {why}" for c, why in refused))
    return done, refused


def _mark_refused(fig: go.Figure, refused: Sequence[tuple[Curve, str]]) -> None:
    """A legend entry for each model a view could not draw, saying why (no silent drop)."""
    for (label, color, _), why in refused:
        fig.add_trace(go.Scatter(x=[None], y=[None], mode="lines", name=f"{label} (not drawn: {why[:70]})",
                                 line=dict(color=color, dash="dot")), row=1, col=1)


def io_simulation(models: Curves, controller: LTIModel, data: TimeData) -> go.Figure:
    """View 3: simulated y, u of the loop with each model over the measured y, u."""
    cs = _lti_only(curves(models), "the simulation view")
    if _any_mimo(cs):
        return _mimo.io_simulation(cs, controller, data)
    t = data.t if isinstance(data, TimeData) else None
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, subplot_titles=("output y", "input u"),
                        vertical_spacing=0.1)
    _refs(data)
    fig.add_trace(go.Scatter(x=t, y=np.ravel(data.y), name="measured", legendgroup="m",
                             line=dict(color=MEASURED, width=1)), row=1, col=1)
    fig.add_trace(go.Scatter(x=t, y=np.ravel(data.u), name="measured", legendgroup="m", showlegend=False,
                             line=dict(color=MEASURED, width=1)), row=2, col=1)
    done, refused = _each_model(cs, lambda sys: simulate(sys, controller, data), "the i/o simulation")
    for (label, color, _sys), (yh, uh) in done:
        fig.add_trace(go.Scatter(x=t, y=yh, name=label, legendgroup=label, line=dict(color=color)), row=1, col=1)
        fig.add_trace(go.Scatter(x=t, y=uh, name=label, legendgroup=label, showlegend=False,
                                 line=dict(color=color)), row=2, col=1)
    _mark_refused(fig, refused)
    fig.update_xaxes(title_text="t (s)", row=2)
    return style(fig, f"Input/output simulation over {data.name or 'data'}", "io-sim", height=380)


def correlation(plant: LTIModel, controller: LTIModel, data: TimeData, maxlag: int = 25,
                confidence: float = 0.99) -> dict[str, Any]:
    """``engines.evaluate.correlation_test`` as the view draws it: a dict with ``lags``, ``Ry``,
    ``Ru``, ``band_y``, ``band_u``."""
    res = evaluate.correlation_test(plant, controller, data, maxlag=maxlag, confidence=confidence)
    return {"lags": np.asarray(res.lags), "Ry": np.asarray(res.R_yr), "Ru": np.asarray(res.R_ur),
            "band_y": float(res.bound_yr), "band_u": float(res.bound_ur)}


def correlation_test(models: Curves, controller: LTIModel, data: TimeData, maxlag: int = 25,
                     confidence: float = 0.99) -> go.Figure:
    """View 4: cross-covariance of r with ε_y (top) and ε_u (bottom), with the confidence band."""
    cs = _lti_only(curves(models), "the correlation test")
    if _any_mimo(cs):
        return _mimo.correlation_test(cs, controller, data, maxlag, confidence)
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.1,
                        subplot_titles=("R(ε_y, r)(τ)", "R(ε_u, r)(τ)"))
    done, refused = _each_model(cs, lambda sys: correlation(sys, controller, data, maxlag, confidence),
                                "the correlation test")
    for (label, color, _sys), res in done:
        lags = np.asarray(res["lags"])
        for row, key in ((1, "y"), (2, "u")):
            fig.add_trace(go.Scatter(x=lags, y=res["R" + key], mode="lines+markers", name=label,
                                     legendgroup=label, showlegend=row == 1,
                                     line=dict(color=color), marker=dict(size=4)), row=row, col=1)
            b = float(res["band_" + key])
            for sgn in (1, -1):
                fig.add_trace(go.Scatter(x=[lags[0], lags[-1]], y=[sgn * b, sgn * b], mode="lines",
                                         name=f"{int(confidence * 100)} % band", legendgroup=label + "band",
                                         showlegend=False, line=dict(color=color, dash="dash", width=1)),
                              row=row, col=1)
    _mark_refused(fig, refused)
    fig.update_xaxes(title_text="lag τ (samples)", row=2)
    return style(fig, f"Correlation test ({int(round(confidence * 100))} % band)", "corr", height=380)


def step_responses(models: Curves, controller: LTIModel, n: int | None = None, rst: RST | None = None) -> go.Figure:
    """View 5: step responses of the four closed-loop transfers (layout of view 1).

    With ``rst`` (the RST controller whose feedback part is ``controller``), a third row shows the
    step responses of the 2-DOF loop from the reference r (``engines.evaluate.rst_responses``)."""
    cs = _lti_only(curves(models), "the step-response view")
    if _any_mimo(cs):
        return _mimo.step_responses(cs, controller, n)
    rows = 2 if rst is None else 3
    fig = make_subplots(rows=rows, cols=2, subplot_titles=_titles(rst), shared_xaxes=True, vertical_spacing=0.1)
    for label, color, sys in cs:
        if rst is None:
            res = evaluate.step_responses(sys, controller, n=n, allow_unstable=True)
        else:
            rr = evaluate.rst_responses(sys, rst, n=n, allow_unstable=True)
            res = rr.feedback
            for j, y in enumerate((rr.ry, rr.ru)):
                fig.add_trace(go.Scatter(x=rr.t, y=y, name=label, legendgroup=label, showlegend=False,
                                         meta=RST_BLOCKS[j], line=dict(color=color, shape="hv", dash="dot")),
                              row=3, col=j + 1)
        st = res.as_dict()
        for k, (title, i, j) in enumerate(BLOCKS):
            fig.add_trace(go.Scatter(x=res.t, y=st[title.split(":")[0].replace(" ", "")], name=label,
                                     legendgroup=label, showlegend=k == 0, meta=title,
                                     line=dict(color=color, shape="hv")), row=i + 1, col=j + 1)
    fig.update_xaxes(title_text="t (s)", row=rows)
    title = "Closed-loop step responses" + ("" if rst is None else " — RST: S/R feedback and T/R 2-DOF")
    return style(fig, title, "cl-steps", height=380 if rst is None else 560)


def signals(x: ArrayLike, z: ArrayLike, Ts: float = 1.0, x_name: str = "x", z_name: str = "z",
            title: str = "Constructed signals") -> go.Figure:
    """The CLOSID step-1 plot: the constructed input x and output z of the object to identify.

    Parameters
    ----------
    x, z : array_like, shape (N,) or (N, k)
        The constructed input and output (one trace per column), of equal length.
    Ts : float
        Sampling period of the time axis (s).
    x_name, z_name : str
        Names of the signals (subplot titles and trace names).
    title : str

    Returns
    -------
    plotly.graph_objects.Figure
        The input (top) and the output (bottom).

    Examples
    --------
    >>> import figures
    >>> x = np.sin(np.arange(50) / 5)
    >>> fig = figures.signals(x, np.column_stack([x, 2 * x]), Ts=0.1)
    >>> [t.name for t in fig.data], round(float(fig.data[0].x[-1]), 6)
    (['x', 'z1', 'z2'], 4.9)
    """
    x = np.asarray(x, float)
    z = np.asarray(z, float)
    need(x.shape[0] == z.shape[0], "x and z must have equal length")
    x2 = x.reshape(x.shape[0], -1)
    z2 = z.reshape(z.shape[0], -1)
    t = np.arange(x.shape[0]) * Ts
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, subplot_titles=(f"input {x_name}", f"output {z_name}"),
                        vertical_spacing=0.1)
    for k in range(x2.shape[1]):
        fig.add_trace(go.Scatter(x=t, y=x2[:, k], name=f"{x_name}{k + 1 if x2.shape[1] > 1 else ''}",
                                 line=dict(width=1)), row=1, col=1)
    for k in range(z2.shape[1]):
        fig.add_trace(go.Scatter(x=t, y=z2[:, k], name=f"{z_name}{k + 1 if z2.shape[1] > 1 else ''}",
                                 line=dict(width=1)), row=2, col=1)
    fig.update_xaxes(title_text="t (s)", row=2)
    return style(fig, title, "closid-signals", height=380)
