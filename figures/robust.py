"""Robust-design panel plots: the uncertainty ellipse (HVB Fig. 3a), the D-region with the
closed-loop poles for the ellipse boundary (Fig. 3b), and pole comparison (step 4)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np
import plotly.graph_objects as go

from .common import MEASURED, need, style, unit_circle

if TYPE_CHECKING:  # names for the annotations only
    from engines.robust import DRegion, Ellipsoid, UnmodeledComparison
    from engines.types import ArrayLike, FloatArray


def uncertainty_ellipse(ell: Ellipsoid, names: Sequence[str] = ("β", "γ"),
                        others: Sequence[tuple[str, Sequence[float] | FloatArray]] = (),
                        title: str = "Parameter uncertainty ellipse", n: int = 200) -> go.Figure:
    """HVB Fig. 3a: the confidence ellipse of θ = (β, γ) (an ``engines.robust.Ellipsoid``; its
    ``boundary`` gives the outline) with its centre; ``others`` are extra (label, θ) points, e.g.
    a second experiment's estimate.

    Parameters
    ----------
    ell : Ellipsoid
        A 2-parameter ellipsoid (``engines.robust.ellipsoid``, ``ellipsoid_from_covariance``, or
        ``Ellipsoid.project`` of a larger one).
    names : (str, str)
        The axes' parameter names.
    others : sequence of (label, theta)
        Extra points.
    title : str
    n : int
        Points of the outline.

    Returns
    -------
    plotly.graph_objects.Figure

    Examples
    --------
    >>> import figures
    >>> from engines.robust import ellipsoid_from_covariance
    >>> ell = ellipsoid_from_covariance([2.0, 0.9], [[1e-4, 0.0], [0.0, 4e-4]], 0.99)
    >>> fig = figures.uncertainty_ellipse(ell, others=[("second", [2.01, 0.9])])
    >>> [t.name for t in fig.data]
    ['ellipse', 'θ̂', 'second']
    >>> np.allclose(fig.data[0].x[:-1], ell.boundary(200)[:, 0])
    True
    """
    need(hasattr(ell, "boundary") and np.size(ell.center) == 2,
         "the ellipse plot needs a 2-parameter ellipsoid (engines.robust.Ellipsoid)")
    E = ell.boundary(n)
    E = np.vstack([E, E[:1]])  # closed outline
    c = np.asarray(ell.center, float)
    fig = go.Figure()
    fig.add_trace(go.Scatter(x=E[:, 0], y=E[:, 1], mode="lines", name="ellipse", fill="toself",
                             fillcolor="rgba(31,119,180,0.12)", line=dict(color="#1f77b4")))
    fig.add_trace(go.Scatter(x=[c[0]], y=[c[1]], mode="markers", name="θ̂",
                             marker=dict(symbol="cross", size=10, color="#1f77b4")))
    for label, th in others:
        fig.add_trace(go.Scatter(x=[th[0]], y=[th[1]], mode="markers", name=label,
                                 marker=dict(symbol="x", size=10)))
    fig.update_xaxes(title_text=names[0])
    fig.update_yaxes(title_text=names[1])
    return style(fig, title, "ellipse", height=360)


def d_region(region: DRegion, boundary_poles: ArrayLike = (), nominal: ArrayLike = (),
             others: Sequence[tuple[str, ArrayLike]] = (), title: str = "D-region and closed-loop poles") -> go.Figure:
    """HVB Fig. 3b: the boundary of the region (an ``engines.robust.DRegion``: ``boundary``), the
    closed-loop poles for θ on the ellipse boundary (small dots; ``engines.robust.boundary_poles``)
    and the nominal / designed poles (crosses).

    Parameters
    ----------
    region : DRegion
    boundary_poles : array_like, optional
        Closed-loop poles for θ on the ellipse boundary (any shape; flattened).
    nominal : array_like, optional
        The nominal closed-loop poles.
    others : sequence of (label, poles)
        Extra pole sets (e.g. a new design's).
    title : str

    Returns
    -------
    plotly.graph_objects.Figure

    Examples
    --------
    >>> import figures
    >>> from engines.robust import DRegion, boundary_poles, ellipsoid_from_covariance
    >>> from engines.scenarios import MAGLEV_THETA, maglev_controller
    >>> ell = ellipsoid_from_covariance(MAGLEV_THETA, [[1e-4, 0.0], [0.0, 4e-4]], 0.99)
    >>> bp = boundary_poles(ell, maglev_controller(), n=40)           # 40 plants x 3 poles
    >>> fig = figures.d_region(DRegion(0.05, 0.7), boundary_poles=bp)
    >>> [t.name for t in fig.data], len(fig.data[2].x)
    (['unit circle', '∂D (ω_min=0.05, ζ_min=0.7)', 'poles on the ellipse boundary'], 120)
    """
    need(hasattr(region, "boundary"), "the D-region plot needs an engines.robust.DRegion")
    zz = region.boundary(800, full=True)
    zz = np.concatenate([zz, zz[:1]])
    fig = go.Figure()
    unit_circle(fig)
    fig.add_trace(go.Scatter(x=zz.real, y=zz.imag, mode="lines",
                             name=f"∂D (ω_min={region.omega_min:g}, ζ_min={region.zeta_min:g})",
                             line=dict(color="#2ca02c")))
    bp = np.asarray(boundary_poles, complex).ravel() if np.size(boundary_poles) else np.zeros(0)
    if bp.size:
        fig.add_trace(go.Scatter(x=bp.real, y=bp.imag, mode="markers", name="poles on the ellipse boundary",
                                 marker=dict(size=3, color=MEASURED)))
    nom = np.asarray(nominal, complex).ravel()
    if nom.size:
        fig.add_trace(go.Scatter(x=nom.real, y=nom.imag, mode="markers", name="nominal poles",
                                 marker=dict(symbol="x", size=11, color="#d62728")))
    for label, p in others:
        p = np.asarray(p, complex).ravel()
        fig.add_trace(go.Scatter(x=p.real, y=p.imag, mode="markers", name=label,
                                 marker=dict(symbol="circle-open", size=10)))
    fig.update_xaxes(title_text="Re", range=[-1.1, 1.1])
    fig.update_yaxes(title_text="Im", scaleanchor="x", scaleratio=1, range=[-1.1, 1.1])
    return style(fig, title, "dregion", height=400)


def pole_comparison(model_poles: ArrayLike, filter_poles: ArrayLike,
                    title: str = "Step 4: closed-loop poles, model vs. data filter") -> go.Figure:
    """A-priori validation: λ(A_c(θ̂, η_i)) against λ(A_c*) of the data filter.

    Parameters
    ----------
    model_poles : array_like
        Closed-loop poles of the model with the controller (``engines.robust.Validation``).
    filter_poles : array_like
        Poles of the data filter.
    title : str

    Returns
    -------
    plotly.graph_objects.Figure

    Examples
    --------
    >>> import figures
    >>> from engines.robust import closed_loop_poly
    >>> from engines.scenarios import MAGLEV_THETA, maglev_controller
    >>> p = np.roots(closed_loop_poly(MAGLEV_THETA, maglev_controller()))
    >>> fig = figures.pole_comparison(p, 0.99 * p)
    >>> [t.name for t in fig.data], np.allclose(fig.data[1].x, p.real)
    (['unit circle', 'λ(A_c(θ̂, η_i))', 'λ(A_c*) (filter)'], True)
    """
    fig = go.Figure()
    unit_circle(fig)
    a = np.asarray(model_poles, complex).ravel()
    b = np.asarray(filter_poles, complex).ravel()
    fig.add_trace(go.Scatter(x=a.real, y=a.imag, mode="markers", name="λ(A_c(θ̂, η_i))",
                             marker=dict(symbol="x", size=11, color="#d62728")))
    fig.add_trace(go.Scatter(x=b.real, y=b.imag, mode="markers", name="λ(A_c*) (filter)",
                             marker=dict(symbol="circle-open", size=11, color="#1f77b4", line=dict(width=2))))
    fig.update_xaxes(title_text="Re")
    fig.update_yaxes(title_text="Im", scaleanchor="x", scaleratio=1)
    return style(fig, title, "polecmp", height=360)


def unmodeled_responses(comparison: UnmodeledComparison, before: str = "robust controller", after: str = "Q-controller",
                        kind: str = "simulated",
                        title: str = "Step 9: unmodeled response e_u of both controllers on the same reference"
                        ) -> go.Figure:
    """[HVB] §6.5: e_u = y − y_m of the controller in the loop and of the internal-model controller
    (``engines.robust.UnmodeledComparison``), with STD(e_u) of each in the legend.

    Parameters
    ----------
    comparison : UnmodeledComparison
        What ``engines.robust.unmodeled_comparison`` returned.
    before, after : str
        Names of the two controllers.
    kind : str
        "simulated" or "measured" (in the title).
    title : str
        The kind and the reduction are appended.

    Returns
    -------
    plotly.graph_objects.Figure

    Examples
    --------
    >>> import figures
    >>> from engines.robust import UnmodeledComparison
    >>> c = UnmodeledComparison(t=0.005 * np.arange(4), e_before=np.array([1.0, -1, 1, -1]),
    ...                         e_after=np.array([0.5, -0.5, 0.5, -0.5]), std_before=1.0, std_after=0.5,
    ...                         reduction=0.5)
    >>> fig = figures.unmodeled_responses(c)
    >>> [t.name for t in fig.data]
    ['robust controller: STD(e_u) = 1', 'Q-controller: STD(e_u) = 0.5']
    >>> fig.layout.title.text.endswith("(simulated; 50.0 % lower)")
    True
    """
    c = comparison
    need(np.size(c.e_before) == np.size(c.t) and np.size(c.e_after) == np.size(c.t),
         "the comparison's e_u and time vectors must have the same length")
    fig = go.Figure()
    fig.add_trace(go.Scatter(x=c.t, y=c.e_before, mode="lines", name=f"{before}: STD(e_u) = {c.std_before:.4g}",
                             line=dict(color="#7f7f7f", width=1.2)))
    fig.add_trace(go.Scatter(x=c.t, y=c.e_after, mode="lines", name=f"{after}: STD(e_u) = {c.std_after:.4g}",
                             line=dict(color="#d62728", width=1.2)))
    fig.update_xaxes(title_text="time (s)")
    fig.update_yaxes(title_text="e_u")
    return style(fig, f"{title} ({kind}; {100 * c.reduction:.1f} % lower)", "eu", height=340)
