"""FREQID: weighted frequency-response curve fitting ([FQ], [MFD]; ALGORITHMS §3).

Every name is importable from ``engines.freqid``; the code is in these modules:

====================  ====================================================================
module                what
====================  ====================================================================
``ls``                the least-squares fit of [MFD] (:func:`fit_ls`) in either basis, and
                      :func:`criterion`
``max_amplitude``     the maximum-amplitude (Chebyshev) fit of Hakvoort & Van den Hof 1994
                      (:func:`fit_max`; ALGORITHMS §3.8)
``sk``                Sanathanan–Koerner iterations and Gauss–Newton on the polynomial MFD
                      ([MFD] eq. 20–22; ALGORITHMS §3.4)
``partial_fraction``  the least squares in the partial-fraction basis (vector fitting) and the
                      assembly of its model (TF or modal state space)
``problem``           the set-up shared by the fits (data, weights, orders), the scaled
                      least-squares solve, the realisation of a polynomial MFD
``vf``                the partial-fraction (vector-fitting) kernels behind the
                      ``partial_fraction`` basis: pole relocation, residues, pole swaps
``weights``           frequency weightings and the weighting editor ([FQ] §3.2)
``formats``           MVFR, FREQFUNC and VARYING data layouts ([FQ] §2.2)
``uncertainty``       Gauss-approximation parameter covariance of the least-squares fits
====================  ====================================================================
"""
from .ls import *  # noqa: F401,F403  (the public API, as listed in ls.__all__)
from .ls import __all__
