"""FREQID: weighted frequency-response curve fitting ([FQ], [MFD]; ALGORITHMS §3).

Every name is importable from ``engines.freqid``; the code is in these modules:

===============  =========================================================================
module           what
===============  =========================================================================
``ls``           the fits: polynomial MFD least squares (SK iterations, Gauss-Newton) and
                 the partial-fraction basis (:func:`fit_ls`), the maximum-amplitude
                 (Chebyshev) fit (:func:`fit_max`), :func:`criterion`
``vf``           the partial-fraction (vector-fitting) kernels behind the ``partial_fraction``
                 basis: pole relocation, residues, pole swaps
``weights``      frequency weightings and the weighting editor ([FQ] §3.2)
``formats``      MVFR, FREQFUNC and VARYING data layouts ([FQ] §2.2)
``uncertainty``  Gauss-approximation parameter covariance of the least-squares fits
===============  =========================================================================
"""
from .ls import *  # noqa: F401,F403  (the public API, as listed in ls.__all__)
from .ls import __all__
