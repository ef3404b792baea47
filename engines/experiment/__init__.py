"""The lab: design an identification experiment, predict what it will give, run it (issue 28).

Every name is importable from ``engines.experiment``; the modules, by concept:

==============  ==========================================================================
module          what
==============  ==========================================================================
``signals``     excitation signals with exact amplitude limits: :func:`prbs`, :func:`rbs`,
                :func:`multisine` (Schroeder, random or minimum-crest phases),
                :func:`chirp`; :func:`crest_factor`, :func:`spectrum`
``predict``     :func:`predict`: the parameter covariance a method will give, from spectra
                (Ljung 1999 §9.3-9.4), for open-loop ARX/OE, the CLOSID indirect,
                dual-Youla and two-stage methods and the Holmberg filtered least squares;
                :class:`Prediction` with ``bode_band``, ``ellipsoid`` and ``margin``
``design``      :func:`shortest`: the least costly experiment length for a robust margin;
                :func:`pilot_filter`: the data filter the Holmberg procedure would estimate
``run``         :func:`run`: simulate the experiment, a ``TimeData`` with r1/r2, u, y
==============  ==========================================================================
"""
from .signals import Spectrum, chirp, crest_factor, multisine, prbs, rbs, spectrum
from .predict import METHODS, Prediction, predict
from .run import run
from .design import Shortest, pilot_filter, shortest

__all__ = ["prbs", "rbs", "multisine", "chirp", "crest_factor", "spectrum", "Spectrum",
           "predict", "Prediction", "METHODS", "run", "shortest", "Shortest", "pilot_filter"]
