"""Open-loop model views shared by all tools: Bode (with measured frequency data), pole-zero,
impulse response (CLOSID views 6-7, FREQID's frequency-response and pole/zero windows,
ORTTOOL's Bode / poles + zeros / impulse views)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Mapping

import numpy as np
import plotly.graph_objects as go
from .plotly_compat import make_subplots

from engines import evaluate
from engines.data import FreqData
from engines.lti import is_discrete

from .common import MEASURED, curves, frequency_grid, is_frd, need, phase_deg, siso_response, style, unit_circle

if TYPE_CHECKING:  # names for the annotations only
    from engines.types import ArrayLike, FloatArray

    from .types import Curves


def bode(models: Curves = (), omega: ArrayLike | None = None, data: Curves = (),
         bounds: Mapping[str, tuple[FloatArray, FloatArray]] | None = None, title: str = "Bode diagram",
         omegas: Mapping[str, ArrayLike] | None = None) -> go.Figure:
    """Magnitude and phase of element (1,1) of each model, with measured responses as markers.

    Parameters
    ----------
    models : list of (label, color, LTI or FRD)
        Parametric models (drawn as lines on ``omega``) and ``control.FrequencyResponseData``
        (spectral estimates, drawn on their own grid).
    omega : array_like, optional
        Frequency grid in rad/s (default: 200 log-spaced points up to Nyquist).
    data : list of (label, color, FreqData)
        Measured frequency responses, drawn as markers (FREQID's data + models window).
    bounds : dict label -> (lower, upper) magnitudes on ``omega``, optional
        Uncertainty bounds drawn as a shaded band.
    omegas : dict label -> array_like, optional
        A model's own grid (its evaluation range, ``ModelItem.evaluation_grid``) instead of ``omega``.
    """
    cs = curves(models)
    ds = curves(data)
    need(cs or ds, "select at least one model or frequency-data set for the Bode view")
    objs = [c[2] for c in cs] + [d[2] for d in ds]
    omega = frequency_grid(objs) if omega is None else np.asarray(omega, float)
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08,
                        subplot_titles=("magnitude", "phase (deg)"))
    for label, color, fd in ds:
        w, H = siso_response(fd, omega)
        for row, y in ((1, np.abs(H)), (2, phase_deg(H))):
            fig.add_trace(go.Scatter(x=w, y=y, mode="markers", name=label, legendgroup=label,
                                     showlegend=row == 1, marker=dict(size=4, color=color or MEASURED)),
                          row=row, col=1)
    omegas = omegas or {}
    for label, color, sys in cs:
        w, H = siso_response(sys, np.asarray(omegas[label], float) if label in omegas else omega)
        mode = "markers+lines" if is_frd(sys) or isinstance(sys, FreqData) else "lines"
        dash = "dot" if is_frd(sys) else None
        if bounds and label in bounds:
            lo, hi = bounds[label]
            fig.add_trace(go.Scatter(x=np.concatenate([w, w[::-1]]), y=np.concatenate([hi, lo[::-1]]),
                                     fill="toself", fillcolor=color, opacity=0.2, line=dict(width=0),
                                     name=f"{label} bounds", legendgroup=label, showlegend=False), row=1, col=1)
        for row, y in ((1, np.abs(H)), (2, phase_deg(H))):
            fig.add_trace(go.Scatter(x=w, y=y, mode=mode, name=label, legendgroup=label, showlegend=row == 1,
                                     line=dict(color=color, dash=dash), marker=dict(size=3)), row=row, col=1)
    fig.update_xaxes(type="log")
    fig.update_yaxes(type="log", row=1, col=1)
    fig.update_xaxes(title_text="ω (rad/s)", row=2)
    return style(fig, title, "bode", height=400)


def pole_zero(models: Curves, title: str = "Poles (×) and zeros (○)",
              basis_poles: ArrayLike | None = None) -> go.Figure:
    """Poles × and zeros ○ of each model, unit circle for discrete-time models.

    ``basis_poles`` (ORTTOOL) are overlaid as grey diamonds.
    """
    cs = [c for c in curves(models) if not is_frd(c[2]) and not isinstance(c[2], FreqData)]
    need(cs, "the pole-zero view needs at least one parametric model")
    fig = go.Figure()
    if any(is_discrete(c[2]) for c in cs):
        unit_circle(fig)
    for label, color, sys in cs:
        pz = evaluate.poles_zeros(sys)
        p, z = pz.poles, pz.zeros
        fig.add_trace(go.Scatter(x=p.real, y=p.imag, mode="markers", name=f"{label} poles", legendgroup=label,
                                 marker=dict(symbol="x", size=10, color=color)))
        fig.add_trace(go.Scatter(x=z.real, y=z.imag, mode="markers", name=f"{label} zeros", legendgroup=label,
                                 marker=dict(symbol="circle-open", size=10, color=color, line=dict(width=2))))
    if basis_poles is not None:
        bp = np.asarray(basis_poles, complex)
        fig.add_trace(go.Scatter(x=bp.real, y=bp.imag, mode="markers", name="basis poles",
                                 marker=dict(symbol="diamond-open", size=12, color=MEASURED)))
    fig.update_xaxes(title_text="Re", zeroline=True)
    fig.update_yaxes(title_text="Im", scaleanchor="x", scaleratio=1, zeroline=True)
    return style(fig, title, "pz", height=400)


def impulse(models: Curves, n: int = 100, title: str = "Impulse response") -> go.Figure:
    """Impulse responses g(0..n-1) of discrete-time models (ORTTOOL's simulation + impulse view).

    Parameters
    ----------
    models : list of (label, color, LTI)
        Discrete-time parametric models (element (1,1) of a multivariable one).
    n : int
        Number of samples.
    title : str

    Returns
    -------
    plotly.graph_objects.Figure

    Examples
    --------
    >>> import figures
    >>> from engines.lti import tf_q
    >>> fig = figures.impulse(("G", None, tf_q([0, 0.5, 0.2], [1, -1.2, 0.5])), n=10)
    >>> len(fig.data[0].y), [round(float(g), 6) for g in fig.data[0].y[:3]]     # g = 0, 0.5, 0.2 + 1.2 * 0.5
    (10, [0.0, 0.5, 0.8])
    """
    cs = [c for c in curves(models) if not is_frd(c[2]) and not isinstance(c[2], FreqData)]
    need(cs, "the impulse-response view needs at least one parametric model")
    fig = go.Figure()
    for label, color, sys in cs:
        need(is_discrete(sys), f"{label}: impulse responses are shown for discrete-time models")
        ir = evaluate.impulse_response(sys, int(n))
        t, g = ir.t, (ir.h if np.ndim(ir.h) == 1 else ir.h[:, 0, 0])
        fig.add_trace(go.Scatter(x=t, y=g, mode="lines+markers", name=label, line=dict(color=color, shape="hv"),
                                 marker=dict(size=3)))
    fig.update_xaxes(title_text="t (s)")
    return style(fig, title, "impulse", height=360)
