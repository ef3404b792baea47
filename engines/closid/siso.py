"""CLOSID: identification of a plant from data measured in closed loop.

Re-implements the five parametric methods and the non-parametric method of the Delft CLOSID
toolbox (Van den Hof, de Callafon & van Donkelaar 1996, [CL] in ALGORITHMS.md; the theory is in
[DY] Van den Hof & de Callafon, [AV] Gevers, Ljung & Van den Hof and [TM] van Donkelaar &
Van den Hof, all in the same volume). One function per method, under the paper's name:

* :func:`two_stage` -- x = S_hat r, z = y; plant G(theta) fitted directly.
* :func:`indirect` -- x = r, z = y, object R = G/(1 + C G); plant G = R / (1 - C R).
* :func:`tailor_made` -- x = r, z = y; plant G(theta) fitted through G/(1 + C G).
* :func:`coprime` -- x = r/(D_x + C N_x), z = (y, u), object (N, D); plant G = N / D.
* :func:`dual_youla` -- x = r/(D_x + C N_x), z = (y - G_x u)/(D_c + G_x N_c), object R;
  plant G = (N_x + D_c R)/(D_x - N_c R).
* :func:`spectral` -- x = r, z = (y, u); G = Phi_yr / Phi_ur.

Step 3 alone is available as :func:`indirect_plant` and :func:`dual_youla_plant`; the factors as
:func:`normalized_coprime`, :func:`polynomial_coprime`, :func:`deadbeat_auxiliary`.

Loop convention (ALGORITHMS §1.1): ``y = G u + v``, ``u = r1 + C (r2 - y)``, ``r = r1 + C r2``.

Multivariable data (``u`` (N, m), ``y`` (N, p)) go to :mod:`engines.closid.mimo` (state-space
algebra, normalised coprime factors by Riccati formulas, [DY] Prop. 3.1 objects for the indirect
method); the returned model is then a minimal p x m ``StateSpace``. The polynomial code of the method
modules is the SISO path. Tailor-made stays SISO.

Numerical choices where the papers are silent (all documented in the functions):

* Signals are never run through an unstable controller. With ``C = n_c / d_c`` (polynomials in
  q^-1, ``d_c(0) = 1``) the signal ``w = d_c r1 + n_c r2 = d_c r`` is an FIR combination; every
  filter that needs ``r`` is rewritten with ``w`` and the stable polynomial
  ``Lambda_x = d_c a_x + n_c b_x`` (ALGORITHMS §2.5). The indirect and two-stage methods, whose
  object is driven by ``r`` itself, prefilter ``x`` and ``z`` by the unstable factor ``d_u`` of
  ``d_c`` when ``r2`` is present (the object is unchanged; only the noise weighting changes).
* Coprime factors are triples ``(n, d, f)`` of q^-1 polynomials, ``N = n/f``, ``D = d/f``.
  Default: normalised coprime factors (Appendix A, :func:`normalized_coprime`).
* Default auxiliary model ``G_x``: zero when ``C`` is stable (dual-Youla then is the indirect
  method, [DY] Prop. 6.1), otherwise the *dead-beat auxiliary* (:func:`deadbeat_auxiliary`), the
  strictly proper model of the controller's order with ``d_c a_x + n_c b_x = 1``.
* Reconstructed plants are reduced by :func:`cancel_common_factors` (approximate polynomial GCD
  with relative tolerance ``tol``, default :data:`CANCEL_TOL`); orders before and after are in
  ``details``.

This module is the index of the API: every function is defined in the module of its method
(``two_stage_method``, ``indirect_method``, ``tailor_made_method``, ``coprime_method``,
``dual_youla_method``, ``spectral_method``), the factors in ``factors`` and the signals in
``signals``; all are importable from here and from :mod:`engines.closid`.
"""
from __future__ import annotations

from .mimo import OBJECTS, admissible_objects, normalized_lcf, normalized_rcf, stabilized_auxiliary
from .coprime_method import coprime
from .dual_youla_method import dual_youla, dual_youla_plant
from .factors import (CANCEL_MAX_DEGREE, CANCEL_TOL, CoprimeFactors, cancel_common_factors,
                      deadbeat_auxiliary, normalized_coprime, polynomial_coprime, stabilizes)
from .indirect_method import indirect, indirect_plant
from .signals import combined_excitation, construct_signals
from .spectral_method import spectral
from .tailor_made_method import tailor_made, theta_set_matrix
from .two_stage_method import two_stage

__all__ = [
    "two_stage", "indirect", "tailor_made", "coprime", "dual_youla", "spectral",
    "normalized_coprime", "polynomial_coprime", "CoprimeFactors", "deadbeat_auxiliary",
    "combined_excitation", "stabilizes", "cancel_common_factors", "theta_set_matrix",
    "indirect_plant", "dual_youla_plant", "CANCEL_TOL", "normalized_rcf", "normalized_lcf",
    "stabilized_auxiliary", "admissible_objects", "OBJECTS", "construct_signals",
]

