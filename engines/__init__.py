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

estimate     the SITB-like open-loop estimators: structures (result, arx, pem, lagged: ARX,
             ARMAX, OE, BJ, FIR), subspace (N4SID), select (order scans; also
             ``engines.select``), validation, uncertainty
closid       closed-loop identification (CLOSID): one module per method (two_stage_method,
             indirect_method, tailor_made_method, coprime_method, dual_youla_method,
             spectral_method), factors, signals, common, siso (the index), mimo, mimo_algebra
freqid       frequency-response curve fitting (FREQID): ls (fit_ls), max_amplitude (fit_max), sk,
             partial_fraction, problem, vf, vf_fit, vf_realise, weights, formats, uncertainty
orttool      generalized orthonormal basis functions (ORTTOOL): bases, gobf
robust       the Holmberg-Valentinotti-Bonvin identification-for-control procedure, by step

Shared on top of them:

simulate     signal generators and loop simulation
reduce       model reduction, correct in discrete and continuous time
evaluate     the CLOSID / FREQID / ORTTOOL evaluation views, as data: loop (the closed-loop
             views, ALGORITHMS §2.9), loop_mimo, responses (frequency-domain, impulse and
             prediction-error views), results (their dataclasses), common
mimo         element-wise numbers of p x m models for the matrix views
scenarios    the demo plants and experiments
"""
from .data import DataError, FreqData, TimeData

__all__ = ["DataError", "FreqData", "TimeData"]
