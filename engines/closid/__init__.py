"""CLOSID: identification of a plant from data measured in closed loop ([CL], ALGORITHMS §2).

Every name is importable from ``engines.closid`` (and, as before, from ``engines.closid.siso``);
the code is in these modules, one per method of the paper:

========================  ==============================================  ===================
module                    what                                            paper
========================  ==============================================  ===================
``two_stage_method``      :func:`two_stage`                               [CL] §4.1, [AV] §4.4
``indirect_method``       :func:`indirect`, :func:`indirect_plant`        [CL] §4.2, [DY] §3-4
``tailor_made_method``    :func:`tailor_made`, :func:`theta_set_matrix`   [CL] §4.3, [TM]
``coprime_method``        :func:`coprime`                                 [CL] §4.4, [AV] §4.2
``dual_youla_method``     :func:`dual_youla`, :func:`dual_youla_plant`    [CL] §4.5, [DY] §5-7
``spectral_method``       :func:`spectral`                                [CL] §3
``factors``               coprime factorisations, dead-beat auxiliary,    ALGORITHMS App. A
                          :func:`stabilizes`, :func:`cancel_common_factors`
``signals``               the closed-loop data and controller, the        ALGORITHMS §1.1
                          reference, :func:`combined_excitation`,
                          :func:`construct_signals`
``common``                argument checks and fit helpers of the methods
``siso``                  the index of the SISO API (re-exports; the
                          package docstring of the methods)
``mimo``                  the multivariable (p x m) state-space side:     [DY] Prop. 3.1
                          [DY] Prop. 3.1 objects, the methods
``mimo_algebra``          state-space algebra, Riccati normalized         ALGORITHMS App. A
                          coprime factors, stabilized auxiliary systems
========================  ==============================================  ===================

The method modules are named ``*_method`` so that no module has the name of the function it holds
(``engines.closid.indirect`` is the function).
"""
from .siso import *  # noqa: F401,F403  (the public API, as listed in siso.__all__)
from .siso import __all__
