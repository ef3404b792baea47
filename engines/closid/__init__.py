"""CLOSID: identification of a plant from data measured in closed loop ([CL], ALGORITHMS §2).

Every name is importable from ``engines.closid``; the code is in two modules:

==================  ===================================================  =================
module              methods                                              paper
==================  ===================================================  =================
``siso``            :func:`two_stage`, :func:`indirect`,                 [CL] §3-§5, [DY]
                    :func:`tailor_made`, :func:`coprime`,
                    :func:`dual_youla`, :func:`spectral`, the coprime
                    factorisations and the closed-loop signals
``mimo``            the multivariable (p x m) state-space side: [DY]     [DY] Prop. 3.1
                    Prop. 3.1 objects, Riccati normalized coprime
                    factors, stabilized auxiliary systems
==================  ===================================================  =================
"""
from .siso import *  # noqa: F401,F403  (the public API, as listed in siso.__all__)
from .siso import __all__
