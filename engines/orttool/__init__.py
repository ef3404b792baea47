"""ORTTOOL: identification with generalized orthonormal basis functions ([ORT], ALGORITHMS §4).

Every name is importable from ``engines.orttool``; the code is in ``gobf`` (the bases: Laguerre,
Kautz, generalized; the linear-regression fit, its iteration on the basis poles, the initial-
condition test and the frequency-domain uncertainty).
"""
from .gobf import *  # noqa: F401,F403  (the public API, as listed in gobf.__all__)
from .gobf import __all__
