"""The open-loop estimators: what CLOSID and ORTTOOL delegated to Matlab's SITB.

Every name of ``structures`` is importable from ``engines.estimate``; the modules:

================  ========================================================================
module            what
================  ========================================================================
``structures``    the model structures ARX, ARMAX, OE, BJ, FIR, N4SID in one place (re-exported
                  from the modules below), :func:`spectral`, :func:`structure_from_dict`
``result``        :class:`Estimate` (covariance computed on first use) and :func:`nrmse_fit`
``arx``           the linear least-squares structures ARX and FIR
``pem``           the prediction-error (PEM) structures ARMAX, OE and BJ
``lagged``        the lagged-product sums (normal equations without the regressor, TSQR)
``subspace``      :class:`N4SID` (N4SID / MOESP, MIMO)
``select``        order scans (SITB ``arxstruc`` / ``selstruc``), also ``engines.select``
``validation``    prediction errors, residual tests, ``compare``
``uncertainty``   bands and ellipses from the parameter covariance (Gauss approximation)
================  ========================================================================
"""
from .structures import *  # noqa: F401,F403  (the public API, as listed in structures.__all__)
from .structures import __all__
