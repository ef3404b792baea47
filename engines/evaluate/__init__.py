"""Model evaluation as data: the seven CLOSID views (ALGORITHMS §2.9) and the FREQID / ORTTOOL views.

Nothing here plots. Every function returns arrays, python-control objects or a small dataclass with
clearly named fields, for the app's plotly views, notebooks and tests. Every public name is
importable from this package.

Modules
-------
loop         the closed-loop views of CLOSID (ALGORITHMS §2.9): 1. four_transfers,
             2. closed_loop_poles / loop_is_stable, 3. simulate_loop, 4. correlation_test,
             5. step_responses (response_length); signal_spectra; the RST loop (is_rst,
             rst_responses)
loop_mimo    the multivariable loop views: loop_magnitudes, correlation_matrix
responses    6. frequency_grid, frequency_response, bode, 7. poles_zeros; impulse_response,
             prediction_error (FREQID / ORTTOOL)
results      the result dataclasses of the views (LoopSimulation, ..., PredictionError)
common       argument helpers shared by the views (MAX_RESPONSE_SAMPLES)

Re-exported here with the other evaluation views: ``default_omega`` (:mod:`engines.lti`), the
residual test, ``compare`` and ``prediction_errors`` (:mod:`engines.estimate.validation`) and the
uncertainty bands (:mod:`engines.estimate.uncertainty`).

Models may be given as python-control objects or as :class:`engines.estimate.Estimate` (its
``model`` is used).
"""
from __future__ import annotations

from ..estimate.uncertainty import (BodeBands, PoleEllipses, StepBands, bode_bands, model_of, pole_ellipses,
                                    step_bands)
from ..estimate.validation import Comparison, ResidualTest, compare, prediction_errors, residual_test
from ..lti import default_omega
from .common import MAX_RESPONSE_SAMPLES  # noqa: F401  (not in __all__; read as evaluate.MAX_RESPONSE_SAMPLES)
from .loop import *  # noqa: F403
from .loop_mimo import *  # noqa: F403
from .responses import *  # noqa: F403
from .results import *  # noqa: F403

__all__ = [
    "four_transfers", "closed_loop_poles", "loop_is_stable", "signal_spectra", "simulate_loop", "correlation_test", "step_responses", "response_length",
    "bode", "frequency_response", "poles_zeros", "impulse_response", "prediction_error",
    "default_omega", "frequency_grid", "LoopSimulation", "CorrelationTest", "StepResponses", "Bode",
    "FrequencyResponse", "PoleZero", "ImpulseResponse", "PredictionError",
    "loop_magnitudes", "correlation_matrix", "LoopMagnitudes", "CorrelationMatrix",
    "rst_responses", "RSTResponses", "is_rst",
]
__all__ += ["residual_test", "compare", "prediction_errors", "bode_bands", "step_bands", "pole_ellipses",
            "model_of", "ResidualTest", "Comparison", "BodeBands", "StepBands", "PoleEllipses"]
