"""The open-loop estimators: what CLOSID and ORTTOOL delegated to Matlab's SITB.

Every name of ``structures`` is importable from ``engines.estimate``; the modules:

================  ========================================================================
module            what
================  ========================================================================
``structures``    :class:`Estimate` and the model structures ARX, ARMAX, OE, BJ, FIR with
                  their prediction-error (PEM) fits; :func:`spectral`
``subspace``      :class:`N4SID` (N4SID / MOESP, MIMO)
``select``        order scans (SITB ``arxstruc`` / ``selstruc``), also ``engines.select``
``validation``    prediction errors, residual tests, ``compare``
``uncertainty``   bands and ellipses from the parameter covariance (Gauss approximation)
================  ========================================================================
"""
from .structures import *  # noqa: F401,F403  (the public API, as listed in structures.__all__)
from .structures import __all__
