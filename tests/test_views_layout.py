"""Figure layout of the plot builders (issue 13, "Plots"): never taller than wide, the unit circle
kept in view with far poles/zeros on the edge, log axes ticked per decade, the mode bar off the title."""
import control
import numpy as np
import plotly.graph_objects as go
import pytest

import figures as views
from figures.common import PZ_MAX, PZ_MIN, figure_aspect

FAR = control.tf([0.05, -0.6], [1, -0.5, 0.06], 0.005)      # zero at 12, poles 0.2 and 0.3
NEAR = control.tf([1, -0.5], [1, -1.2, 0.5], 0.005)


def test_figure_aspect_is_never_taller_than_wide():
    assert figure_aspect(go.Figure(), default=0.7) == pytest.approx(0.7)
    assert figure_aspect(go.Figure(layout=dict(height=2000)), default=0.7) == 1.0       # a tall matrix: square
    assert figure_aspect(go.Figure(layout=dict(height=100)), default=0.7) == 0.5        # not a strip
    assert figure_aspect(go.Figure(layout=dict(height=100)), minimum=0.7) == pytest.approx(0.7)
    for fig in (views.bode([("m", "#d62728", NEAR)]), views.pole_zero([("m", "#d62728", NEAR)])):
        assert fig.layout.height <= views.common.PANEL_PLOT_W


def test_pole_zero_keeps_the_unit_circle_and_marks_a_far_zero_on_its_edge():
    fig = views.pole_zero([("far", "#d62728", FAR), ("near", "#1f77b4", NEAR)])
    (x0, x1), (y0, y1) = fig.layout.xaxis.range, fig.layout.yaxis.range
    assert x0 <= -1.1 and x1 >= 1.1 and y0 <= -1.1 and y1 >= 1.1 and x1 <= PZ_MAX
    zeros = next(t for t in fig.data if t.name == "far zeros")
    assert np.max(np.abs(zeros.x)) <= x1 and "12" in zeros.hovertext[0] and "outside" in zeros.hovertext[0]
    assert zeros.marker.symbol[0].endswith("-dot")
    poles = next(t for t in fig.data if t.name == "near poles")       # points inside keep their place
    assert np.allclose(np.sort(poles.x), np.sort(np.roots([1, -1.2, 0.5]).real))
    # without far points the view is the circle with its margin
    fig = views.pole_zero([("near", "#1f77b4", NEAR)])
    assert fig.layout.xaxis.range == (-PZ_MIN, PZ_MIN)


def test_closed_loop_poles_keep_the_unit_circle_too():
    fig = views.closed_loop_poles([("far", "#d62728", FAR)], control.tf([0.1], [1, -1], 0.005))
    assert fig.layout.xaxis.range[0] <= -1.1 and fig.layout.xaxis.range[1] >= 1.1


def test_log_axes_are_ticked_per_decade_as_powers_and_the_title_is_clear_of_the_mode_bar():
    fig = views.bode([("m", "#d62728", NEAR)])
    assert fig.layout.xaxis.type == "log" and fig.layout.xaxis.dtick == 1
    assert fig.layout.xaxis.exponentformat == "power"
    assert fig.layout.modebar.orientation == "v" and fig.layout.margin.r >= 30
    assert fig.layout.title.x <= 0.05 and fig.layout.title.xanchor == "left"
    # a legend entry per model, in its desk colour
    shown = [t for t in fig.data if t.showlegend is not False]
    assert [(t.name, t.line.color) for t in shown] == [("m", "#d62728")]
