"""FREQID panel plots: the weight editor, the SK iteration criterion (ALGORITHMS §3.4, §3.7) and
the MIMO matrix views (p x m Bode magnitudes with data and models, per-element pole-zero maps;
the numbers come from :mod:`engines.mimo`)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Iterable, Mapping, Sequence

import numpy as np
import plotly.graph_objects as go

from engines.data import FreqData

from .common import MEASURED, need, style

if TYPE_CHECKING:  # names for the annotations only
    from engines.types import ArrayLike

    from .types import Curve, Curves


def weight(w: FreqData, intervals: Sequence[tuple[float, float]] = (), data: FreqData | None = None,
           title: str = "Weighting function") -> go.Figure:
    """Amplitude of a weighting function (FreqData), with the editor's interval markers.

    Parameters
    ----------
    w : FreqData
        The weight (element (1,1) is drawn).
    intervals : sequence of (omega_lo, omega_hi)
        Frequency intervals selected in the editor (drawn as shaded bands).
    data : FreqData, optional
        The measured response the weight belongs to, drawn faintly for orientation.
    title : str

    Returns
    -------
    plotly.graph_objects.Figure

    Examples
    --------
    >>> import figures
    >>> w = np.logspace(-2, 0, 20)
    >>> W = FreqData(w, 1 / (1 + 1j * w / 0.1))
    >>> fig = figures.weight(W, intervals=[(0.05, 0.2)])
    >>> [t.name for t in fig.data], np.allclose(fig.data[0].y, np.abs(W.H3[0, 0]))
    (['|weight|'], True)
    >>> len(fig.layout.shapes)                  # the interval's band and its two edges
    3
    """
    need(isinstance(w, FreqData), "the weight editor needs a frequency-data weight (FreqData)")
    fig = go.Figure()
    if data is not None:
        fig.add_trace(go.Scatter(x=data.omega, y=np.abs(data.H3[0, 0]), mode="lines", name="|data|",
                                 line=dict(color=MEASURED, width=1, dash="dot")))
    fig.add_trace(go.Scatter(x=w.omega, y=np.abs(w.H3[0, 0]), mode="lines+markers", name="|weight|",
                             line=dict(color="#d62728"), marker=dict(size=3)))
    for k, (lo, hi) in enumerate(intervals):
        need(float(lo) > 0 and float(hi) > 0, "the editor's interval must lie at positive frequencies")
        # plotly's rule on a log axis: a shape's x0/x1 are data (ω; plotly.js maps them with d2r),
        # an annotation's x is log10(ω) (issue 30 item 2: log10 shapes drew the band a decade off)
        fig.add_vrect(x0=float(lo), x1=float(hi), fillcolor="#ff7f0e", opacity=0.15, line_width=0)
        fig.add_annotation(x=float(np.log10(float(lo))), xref="x", y=1.0, yref="paper", yanchor="top",
                           xanchor="left", text=f"interval {k + 1}", showarrow=False)
        for x in (lo, hi):
            fig.add_vline(x=float(x), line=dict(color="#ff7f0e", width=1, dash="dash"))
    fig.update_xaxes(type="log", title_text="ω (rad/s)")
    fig.update_yaxes(type="log")
    return style(fig, title, "weight", height=340)


def criterion(values: ArrayLike, title: str = "SK iterations: criterion per iteration") -> go.Figure:
    """The criterion J after each Sanathanan–Koerner / max-amplitude iteration (log scale).

    Parameters
    ----------
    values : array_like
        J after iterations 1, 2, ...
    title : str

    Returns
    -------
    plotly.graph_objects.Figure

    Examples
    --------
    >>> import figures
    >>> fig = figures.criterion([3.0, 1.2, 1.01, 1.0])
    >>> [int(k) for k in fig.data[0].x], fig.layout.yaxis.type
    ([1, 2, 3, 4], 'log')
    """
    v = np.asarray(values, float).ravel()
    fig = go.Figure(go.Scatter(x=np.arange(1, v.size + 1), y=v, mode="lines+markers", name="J",
                               line=dict(color="#1f77b4")))
    # at most about ten labelled iterations: one per iteration overprints beyond ≈ 15
    step = 1 if v.size <= 12 else int(next(f * 10 ** k for k in range(6) for f in (1, 2, 5) if v.size / (f * 10 ** k) <= 10))
    fig.update_xaxes(title_text="iteration", dtick=step, tick0=0 if step > 1 else 1)
    fig.update_yaxes(type="log" if v.size and np.all(v > 0) else "linear", title_text="J")
    return style(fig, title, "sk", height=300)


# --------------------------------------------------------------------------------------------
# MIMO: matrix of Bode magnitude plots ([MFD] §5, the wafer stepper's 3 x 3 fit)
# --------------------------------------------------------------------------------------------
def _grid(p: int, m: int, titles: Sequence[str], vertical: float = 0.06, horizontal: float = 0.1) -> go.Figure:
    from .plotly_compat import make_subplots

    return make_subplots(rows=p, cols=m, shared_xaxes=True, subplot_titles=titles,
                         vertical_spacing=min(vertical, 0.3 / max(p, 1)),
                         # room for the next column's y tick labels (10⁻⁴ is ≈ 30 px wide)
                         horizontal_spacing=min(horizontal, 0.3 / max(m, 1)))


def _mimo_shape(cs: Sequence[Curve], ds: Sequence[Curve]) -> tuple[int, int]:
    from engines.lti import as_ss

    shapes = {d[2].shape for d in ds}
    for _, _, sys in cs:
        S = as_ss(sys)
        shapes.add((S.noutputs, S.ninputs))
    need(len(shapes) == 1, f"the matrix views need models and data of one size, got {sorted(shapes)}")
    return shapes.pop()


def bode_matrix(models: Curves = (), data: Curves = (), omega: ArrayLike | None = None,
                fits: Mapping[str, ArrayLike] | None = None, mcmillan: Mapping[str, int] | None = None,
                title: str = "Frequency response matrix: |G_ij| of data and models") -> go.Figure:
    """p x m matrix of Bode magnitude plots: measured data as grey markers, models as lines.

    Parameters
    ----------
    models : list of (label, color, LTI)
    data : list of (label, color, FreqData)
    omega : array_like, optional
        Model grid (rad/s); default: the first data set's frequencies, else a grid around the poles.
    fits : dict label -> (p, m) array, optional
        Fit per element in percent (``engines.mimo.element_fit``), shown in the subplot titles
        (for the first model that has them).
    mcmillan : dict label -> int, optional
        McMillan degrees, shown in the title.
    title : str

    Returns
    -------
    plotly.graph_objects.Figure
        One subplot per element G_ij.

    Examples
    --------
    >>> import figures
    >>> from engines.scenarios import mimo_plant
    >>> fig = figures.bode_matrix([("P", None, mimo_plant())], mcmillan={"P": 2})
    >>> [a.text for a in fig.layout.annotations], len(fig.data)
    (['G11', 'G12', 'G21', 'G22'], 4)
    >>> fig.layout.title.text.replace("<br>", " ").endswith("McMillan degree P: 2")     # a long title wraps
    True
    """
    from engines.mimo import element_response

    from .common import curves, frequency_grid

    cs = curves(models)
    ds = curves(data)
    need(cs or ds, "select at least one model or frequency-data set for the matrix Bode view")
    p, m = _mimo_shape(cs, ds)
    if omega is None:
        omega = ds[0][2].omega if ds else frequency_grid([c[2] for c in cs])
    omega = np.asarray(omega, float)
    fit = None
    if fits:
        fit = next((np.asarray(fits[c[0]]) for c in cs if c[0] in fits), None)
    titles = []
    for i in range(p):
        for j in range(m):
            t = f"G{i + 1}{j + 1}"
            if fit is not None:
                t += f" · fit {fit[i, j]:.1f} %"
            titles.append(t)
    fig = _grid(p, m, titles)
    for label, color, fd in ds:
        for i in range(p):
            for j in range(m):
                fig.add_trace(go.Scatter(x=fd.omega, y=np.abs(fd.H3[i, j]), mode="markers", name=label,
                                         legendgroup=label, showlegend=(i, j) == (0, 0),
                                         marker=dict(size=3, color=color or MEASURED)), row=i + 1, col=j + 1)
    for label, color, sys in cs:
        P = element_response(sys, omega)
        for i in range(p):
            for j in range(m):
                fig.add_trace(go.Scatter(x=omega, y=np.abs(P[i, j]), mode="lines", name=label,
                                         legendgroup=label, showlegend=(i, j) == (0, 0),
                                         line=dict(color=color, width=1.5)), row=i + 1, col=j + 1)
    fig.update_xaxes(type="log")
    fig.update_yaxes(type="log")
    for j in range(m):
        fig.update_xaxes(title_text="ω (rad/s)", row=p, col=j + 1)
    if mcmillan:
        title += " · McMillan degree " + ", ".join(f"{k}: {v}" for k, v in mcmillan.items())
    fig.update_annotations(font_size=10)
    return style(fig, title, "bode-matrix", height=max(360, 190 * p + 80))


def pole_zero_matrix(models: Curves, title: str = "Poles (×) and zeros (○) per element G_ij") -> go.Figure:
    """p x m matrix of pole-zero maps of the elements' minimal realisations.

    Parameters
    ----------
    models : list of (label, color, LTI)
    title : str

    Returns
    -------
    plotly.graph_objects.Figure
        One subplot per element: unit circle (discrete time), poles, zeros.

    Examples
    --------
    >>> import figures
    >>> from engines.scenarios import mimo_plant
    >>> fig = figures.pole_zero_matrix([("P", None, mimo_plant())])
    >>> len(fig.data), [t.name for t in fig.data][:3]              # 4 elements x 3 traces
    (12, ['unit circle', 'P poles', 'P zeros'])
    """
    from engines.lti import is_discrete
    from engines.mimo import element_poles_zeros

    from .common import curves, is_frd, unit_circle

    cs = [c for c in curves(models) if not is_frd(c[2]) and not isinstance(c[2], FreqData)]
    need(cs, "the pole-zero view needs at least one parametric model")
    p, m = _mimo_shape(cs, [])
    fig = _grid(p, m, [f"G{i + 1}{j + 1}" for i in range(p) for j in range(m)], vertical=0.08)
    disc = any(is_discrete(c[2]) for c in cs)
    for label, color, sys in cs:
        pz = element_poles_zeros(sys)
        for i in range(p):
            for j in range(m):
                if disc and label == cs[0][0]:
                    unit_circle(fig, row=i + 1, col=j + 1)
                poles, zeros = pz[i][j]
                first = (i, j) == (0, 0)
                fig.add_trace(go.Scatter(x=poles.real, y=poles.imag, mode="markers", name=f"{label} poles",
                                         legendgroup=label, showlegend=first,
                                         marker=dict(symbol="x", size=7, color=color)), row=i + 1, col=j + 1)
                fig.add_trace(go.Scatter(x=zeros.real, y=zeros.imag, mode="markers", name=f"{label} zeros",
                                         legendgroup=label, showlegend=first,
                                         marker=dict(symbol="circle-open", size=7, color=color,
                                                     line=dict(width=1.5))), row=i + 1, col=j + 1)
    fig.update_annotations(font_size=10)
    return style(fig, title, "pz-matrix", height=max(360, 190 * p + 80))


def is_mimo(objs: Iterable[object]) -> bool:
    """True if any model or frequency-data set has more than one input or output."""
    from engines.lti import as_ss

    for o in objs:
        if isinstance(o, FreqData):
            if o.shape != (1, 1):
                return True
        elif hasattr(o, "ninputs") and not type(o).__name__ == "FrequencyResponseData":
            S = as_ss(o)
            if (S.noutputs, S.ninputs) != (1, 1):
                return True
    return False
