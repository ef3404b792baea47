"""identboard's figures: every view of the desk as a function returning a plotly figure.

The desk draws with these functions, a notebook or a script calls them the same way, and the
session's report (``Session.report``) embeds them. They take engine objects —
:class:`engines.estimate.Estimate`, python-control models, :class:`engines.data.TimeData` and
:class:`~engines.data.FreqData`, RST controllers, the results of the scans and the robust procedure
— or the board items holding them, and return a ``plotly.graph_objects.Figure`` (shown inline in
Jupyter, ``fig.show()``, ``fig.write_html(...)``).

Examples
--------
>>> import figures
>>> from engines.estimate import ARX, OE
>>> from engines.scenarios import maglev_experiment
>>> d, _truth = maglev_experiment(seed=1, N=600)
>>> m = OE(2, 2, 1).fit(d)
>>> fig = figures.bode([m, ARX(2, 2, 1).fit(d)], bands=True)          # SITB's bode(m) with its confidence band
>>> fig = figures.residual_test(m, d)          # resid(data, m)
>>> fig = figures.compare(m, d)                # compare(data, m)
>>> type(fig).__name__
'Figure'

Modules
-------
views : the evaluation views from engine objects (:func:`view` is the desk's evaluation panel)
models, closid, closid_mimo, selection, data, freqid, orttool, robust, experiment :
    the builders, one module per tool, taking ``(label, colour, object)`` curves
common : layout, colours, frequency grids
"""
from . import closid, closid_mimo, common, data, experiment, freqid, models, orttool, robust, selection, views
from .closid import signals
from .experiment import margin_curve, prediction_band, prediction_ellipse
from .freqid import bode_matrix, criterion, pole_zero_matrix, weight
from .models import impulse
from .orttool import initial_conditions, prediction_error, simulation
from .robust import d_region, pole_comparison, uncertainty_ellipse, unmodeled_responses
from .views import (EVALUATION_VIEWS, bode, closed_loop_poles, closed_loop_transfers, coefficients, compare,
                    correlation_test, freqid_fit, hankel, io_simulation, loop, pole_zero, residual_test, scan,
                    spectra, step_responses, time_series, view)

__all__ = [
    "EVALUATION_VIEWS", "view",
    # models
    "bode", "pole_zero", "impulse", "bode_matrix", "pole_zero_matrix",
    # closed loop (CLOSID)
    "closed_loop_transfers", "closed_loop_poles", "io_simulation", "correlation_test", "step_responses",
    "signals", "loop",
    # validation and selection
    "residual_test", "compare", "scan",
    # data
    "time_series", "spectra",
    # FREQID
    "freqid_fit", "weight", "criterion",
    # ORTTOOL
    "coefficients", "initial_conditions", "simulation", "prediction_error", "hankel",
    # robust procedure and the lab
    "uncertainty_ellipse", "d_region", "pole_comparison", "unmodeled_responses",
    "prediction_band", "prediction_ellipse", "margin_curve",
    # modules
    "closid", "closid_mimo", "common", "data", "experiment", "freqid", "models", "orttool", "robust",
    "selection", "views",
]
