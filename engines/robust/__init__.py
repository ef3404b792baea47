"""The Holmberg–Valentinotti–Bonvin identification-for-control procedure (ALGORITHMS §5).

From one closed-loop experiment with a stabilising RST controller to a controller with robust
performance [HVB = Holmberg, Valentinotti & Bonvin, "An identification-for-control procedure with
robust performance", 2000]. Each step of the paper's §4 has one function here, under its name (a package: ``rst``
(controllers and plant parametrisations), ``estimation`` (steps 2-5), ``region`` (step 6 and the
robust margin), ``design`` (step 7), ``internal_model`` (steps 8-9); every name is importable from
``engines.robust``):

======  ===========================================  =========================================
step    paper                                        here
======  ===========================================  =========================================
2       data filter F* = (1 - q^-1)/A_c* (8)         :func:`data_filter`
3       filtered least squares (9), tailor-made §5.3 :func:`filtered_ls`
4       a-priori validation, dominant poles §2.3      :func:`validate`, :func:`compare_poles`
5       uncertainty ellipsoid (10)-(11)               :func:`ellipsoid`
6       performance region D, kappa(omega) §2.5.1     :class:`DRegion`
7       pole placement with fixed factors §2.5.2,     :func:`diophantine`, :func:`place`,
        robust synthesis §2.5.3                       :func:`robust_margin`, :func:`design`
8-9     internal-model extension (12)-(13)            :func:`internal_model`
======  ===========================================  =========================================

Conventions (ALGORITHMS §1.2-1.3): polynomials in q^-1 are arrays in ascending powers; the
controller is ``R u = -S y + T r``; as a python-control controller it is ``C = S/R`` in negative
feedback with the Holmberg reference entering as ``r1 = (T/R) r`` (``T r = R r1 + S r2``).
The plant model is ``A(theta) y = B_d(theta) u + eps``, *affine* in ``theta``; the general
``(na, nb, d)`` parametrization and the paper's tailor-made maglev one (14) are both
:class:`PlantStructure` objects.

The paper's own robust synthesis ("pole projection", Holmberg & Valentinotti 1997) is not
published. Here the robust test is the exact zero-exclusion margin of ALGORITHMS §5.6
(:func:`robust_margin`, > 1 means robust performance for every plant of the ellipsoid) and the
synthesis (:func:`design`) is a search over the nominal closed-loop poles that maximises it.
"""
from __future__ import annotations

from .rst import closed_loop_poly, PlantStructure, RST, SKIP, unmodeled_response, as_rst
from .estimation import compare_poles, data_filter, DataFilter, Ellipsoid, ellipsoid, ellipsoid_from_covariance, filtered_ls, FilteredLS, validate, Validation
from .region import boundary_poles, DRegion, margin_profile, robust_margin, sample_check, SampleCheck
from .design import Design, design, diophantine, place
from .internal_model import (HVB_EU_REDUCTION, internal_model, InternalModel, paper_reduction_text,
                             unmodeled_comparison, UnmodeledComparison)

__all__ = [
    "RST",
    "as_rst",
    "PlantStructure",
    "closed_loop_poly",
    "unmodeled_response",
    "DataFilter",
    "data_filter",
    "FilteredLS",
    "filtered_ls",
    "Validation",
    "validate",
    "compare_poles",
    "Ellipsoid",
    "ellipsoid",
    "ellipsoid_from_covariance",
    "boundary_poles",
    "DRegion",
    "diophantine",
    "place",
    "robust_margin",
    "margin_profile",
    "SampleCheck",
    "sample_check",
    "Design",
    "design",
    "InternalModel",
    "internal_model", "HVB_EU_REDUCTION", "paper_reduction_text",
    "UnmodeledComparison",
    "unmodeled_comparison",
    "as_rst",
]
