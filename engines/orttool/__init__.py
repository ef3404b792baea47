"""ORTTOOL: identification with generalized orthonormal basis functions ([ORT], ALGORITHMS §4).

Every name is importable from ``engines.orttool``; the code is in two modules:

=========  ==========================================================================================
module     what
=========  ==========================================================================================
``bases``  the bases (ALGORITHMS §4.2): inner function, Laguerre, Kautz and generalized bases, their
           impulse responses, basis poles from an ARX model (§4.10) and their clipping
``gobf``   the estimation with a basis: the linear-regression fit (§4.3), the initial-condition
           test (§4.5), the maximum number of functions (§4.4), the iteration on the basis poles
           (§4.7) and the frequency-domain uncertainty (§4.6)
=========  ==========================================================================================
"""
from .gobf import *  # noqa: F401,F403  (the public API, as listed in gobf.__all__)
from .gobf import __all__
