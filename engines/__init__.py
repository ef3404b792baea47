"""identboard engines: pure numerics for identification for control.

Layout
------
The core, used by every toolbox:

data         TimeData, FreqData, DataError
checks       argument checks shared by every engine (uniform DataError messages)
types        the type names of the public API
lti          helpers for python-control objects (q^-1 polynomials, interconnections, stability)
poly         polynomials in q^-1 (roots, products, stability)
optimize     Levenberg-Marquardt and the other minimisers
correlation  auto- and cross-covariances

The toolboxes, one package each (every public name is importable from the package):

estimate     the SITB-like open-loop estimators: structures and PEM (ARX, ARMAX, OE, BJ, FIR),
             subspace (N4SID), select (order scans; also ``engines.select``), validation,
             uncertainty
closid       closed-loop identification (CLOSID): siso, mimo
freqid       frequency-response curve fitting (FREQID): ls (fit_ls, fit_max), vf, weights,
             formats, uncertainty
orttool      generalized orthonormal basis functions (ORTTOOL): gobf
robust       the Holmberg-Valentinotti-Bonvin identification-for-control procedure, by step

Shared on top of them:

simulate     signal generators and loop simulation
reduce       model reduction, correct in discrete and continuous time
evaluate     the CLOSID / FREQID / ORTTOOL evaluation views, as data
mimo         element-wise numbers of p x m models for the matrix views
scenarios    the demo plants and experiments
"""
from .data import DataError, FreqData, TimeData

__all__ = ["DataError", "FreqData", "TimeData"]
