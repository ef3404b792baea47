"""FREQID: weighted frequency-response curve fitting ([FQ], [MFD]; ALGORITHMS §3).

Two criteria, as in the FREQID toolbox of de Callafon & Van den Hof (1996):

* :func:`fit_ls` — the **least-squares** curve fit of de Callafon, de Roover & Van den Hof,
  "Multivariable least squares frequency domain identification using polynomial matrix fraction
  descriptions" ([MFD]): a left or right polynomial MFD in ``xi^-1`` with monic ``A``, estimated by
  Sanathanan–Koerner (SK) iterations from a Levy start (Kronecker form of the Schur-weighted
  equation error, [MFD] eq. 20–22), keeping the best iterate on the true criterion ``J`` ([MFD]
  eq. 5), optionally refined by Gauss–Newton (Levenberg–Marquardt) on ``J``.
* :func:`fit_max` — the **maximum-amplitude** curve fit (Hakvoort & Van den Hof 1994, only outlined
  in [FQ]; ALGORITHMS §3.8 proposal): SK-type iterations of linear programs (HiGHS) that minimise
  the weighted Chebyshev error, optionally with a linear constraint that keeps the denominator
  stable; at high orders and with ``w = 0`` in the partial-fraction basis (``basis="auto"`` for
  ``na > 8``): the least-squares vector fit as start, Lawson iterations (Lawson 1961: the LS weight
  multiplied by the error modulus, the poles relocated under it) and sequential LPs in the poles
  and residues with a trust region.

Weights (``"inverse"`` of the data = relative error, the FREQID default; ``"none"``; or any array
of the data's shape, applied element-wise) and the weighting-editor operations live in
:mod:`engines.freqid.weights`; the MVFR / FREQFUNC / VARYING layouts in :mod:`engines.freqid.formats`.
All public names are importable from here. :func:`fit_ls` also takes the input/output weighting
``W_out E W_in`` of [MFD] eq. 3 and structural zero patterns of ``theta`` ([MFD] §4.2).

Two bases for the least-squares iterations (``fit_ls(..., basis=)``)
----------------------------------------------------------------------
* ``"partial_fraction"`` (default for SISO fits, for MIMO fits with ``na > 8``, with ``w = 0`` in
  continuous time and for ``stable="enforce"``; :mod:`engines.freqid.vf`): the SK/Levy iteration
  done as **vector fitting** — pole relocation in the partial-fraction basis ``1/(xi - a_k)`` on
  the current poles with the relaxed normalisation of Gustavsen (2006), complex pairs in real form
  (Gustavsen & Semlyen 1999), the weighted equation error of FREQID ([MFD] eq. 20 with the Schur
  weight), several starts (complex poles log- and linearly spread over the band, real poles; the
  others are tried when the first does not converge to a good fit), then **Levenberg–Marquardt on
  the true criterion** ``J`` over the poles with the residues projected out (variable projection,
  Golub & Pereyra 1973; Kaufman 1975). The basis stays conditioned at order 100 on bands of many
  decades, where the powers ``xi^-k`` do not (the MFD polynomials of degree 30 at GHz frequencies
  overflow in ``s``). MIMO: the poles are **shared by all elements** (the fast QR solve of
  Deschrijver et al. 2008), i.e. the left (= right) MFD with the common denominator
  ``A(xi^-1) = a(xi^-1) I`` of degree ``na`` ([MFD] §4.2 structure); the model is realised with
  the numerical rank of every residue matrix (Gilbert), so its order is the McMillan degree.
  With noise every residue matrix is of full rank: the rank-one SVD terms whose weighted energy
  is below 100 times the local noise variance per parameter are dropped and the fixed-rank
  residues re-fitted by alternating least squares (:func:`engines.freqid.vf.truncate_ranks`,
  ``details["rank_truncation"]``).
  The orders keep their meaning: ``na`` poles; the relative degree ``na - nb`` (SISO) or ``d``
  (MIMO) is imposed by a feed-through only for relative degree 0 and by linear constraints on
  the residues for relative degree >= 2; ``d`` extra delays multiply the basis in discrete time.
  MIMO ``nb`` is not used there (every residue matrix is free: the numerator of the common-
  denominator MFD has full degree), and ``mfd="left"`` and ``"right"`` give the same model.
* ``"polynomial"`` (MIMO default for ``na <= 8``; required for ``structure``, ``w_out``, ``w_in``):
  the general left/right polynomial MFD of [MFD] with SK iterations in powers of ``xi^-1`` and
  Gauss–Newton, as described below.

``est.model`` is always the fitted model to rounding: a TransferFunction only when its
polynomials reproduce the fit to 1e-10 relative at every data point, otherwise the modal real
state space (1x1 / 2x2 blocks, continuous time in ``s``); ``details["mfd_scaled"]`` keeps the MFD
polynomials in the scaled variable ``xi / xi_scale`` with ``xi_scale``.

References: B. Gustavsen, A. Semlyen, IEEE Trans. Power Delivery 14(3):1052-1061, 1999;
B. Gustavsen, IEEE Trans. Power Delivery 21(3):1587-1592, 2006; D. Deschrijver, M. Mrozowski,
T. Dhaene, D. De Zutter, IEEE Microwave Wireless Compon. Lett. 18(6):383-385, 2008;
G. Golub, V. Pereyra, SIAM J. Numer. Anal. 10(2):413-432, 1973; L. Kaufman, BIT 15:49-57, 1975.

Numerics of the polynomial basis (ALGORITHMS §3.6, pitfalls 19–22): real/imaginary stacking, frequency scaling of the
continuous-time (and delta) variable, column scaling, a blocked QR followed by a rank-revealing
pivoted QR for every least-squares step; models are realised in block observer form in the scaled
variable, balanced, reduced to a minimal realisation and only then mapped to ``s`` / ``z``.

Orders
------
SISO: ``na`` poles and ``nb`` zeros (degrees of the monic denominator and of the numerator in
``s`` or ``z``, as Matlab's ``invfreqs``/``tfest``), ``nb <= na``; ``d`` adds ``d`` pure delays
(discrete time only). In MFD terms ([MFD] eq. 9–10) this is ``a = na``, ``b = nb + 1``,
``d_mfd = na - nb + d``.

MIMO: the MFD degrees of [MFD] §3.1 directly: ``na = a`` (number of matrix coefficients of the
monic ``A``), ``nb = b`` (number of matrix coefficients of ``B``), ``d`` leading zero coefficients
of ``B`` (``d >= 1``: strictly proper; for the shift operator ``d`` delays). The McMillan degree is
at most ``p * max(a, d + b - 1)`` (left) or ``m * max(a, d + b - 1)`` (right).
"""
from __future__ import annotations

import numpy as np
from typing import Any

import control

from ..checks import as_callable, as_choice, as_float, as_int
from ..data import DataError, FreqData
from ..estimate.structures import Estimate
from ..lti import resolvent_response
from ..threads import blas_limited
from ..types import ArrayLike, LTIModel, Progress
from . import uncertainty as _fq_unc
from .weights import (inverse_weight, smooth, integrate, differentiate, shape,
                             weight_array)
from .formats import (from_mvfr, to_mvfr, from_freqfunc, to_freqfunc, from_varying,
                        to_varying)
from .max_amplitude import fit_max
from .partial_fraction import _assemble_pf, _fit_pf
from .problem import (_EXACT, _PF_MIMO_ORDER, _Problem, _assemble, _reflect_scalar, _scalar_poles,
                      _stable_roots, _weight_name)
from .sk import _gauss_newton, _sk, _sk_best, _spread_gn

__all__ = [
    "fit_ls", "fit_max", "criterion", "inverse_weight", "smooth", "integrate", "differentiate",
    "shape", "from_mvfr", "to_mvfr", "from_freqfunc", "to_freqfunc", "from_varying", "to_varying",
    "DataError",
]


# ============================================================================================
# public API
# ============================================================================================
@blas_limited()   # small dense products: one BLAS thread (engines.threads)
def fit_ls(data: FreqData, na: int, nb: int, weight: Any = "inverse", mfd: str = "left", domain: str | None = None,
           d: int = 0, iterations: int = 100, tol: float = 1e-10, refine: int = 30, stable: bool | str | None = None,
           structure: Any = None, w_out: ArrayLike | None = None, w_in: ArrayLike | None = None,
           progress: Progress = None, basis: str = "auto") -> Estimate:
    """Weighted least-squares fit of a polynomial MFD to a frequency response ([MFD], [FQ] §3.1).

    Minimises ``J = sum_j ||S(w_j) .* (W_out(w_j) (G(w_j) - P(xi_j)) W_in(w_j))||_F^2``
    ([MFD] eq. 3-6; FREQID's GUI uses the Schur weight ``S`` only, ``W_out = W_in = I``) over real
    parameters by Sanathanan–Koerner iterations started with Levy's equation-error fit (each a
    column-scaled QR least-squares solve of the Kronecker form [MFD] eq. 20-22), keeping the best
    iterate on the true ``J``, then optionally Gauss–Newton / Levenberg–Marquardt steps on ``J``.
    Unless the fit is exact, SK is also started from lightly damped poles spread over the band
    (the vector-fitting start), Gauss–Newton also from those poles (scalar denominators), and the
    best result on ``J`` is kept; ``details["sk_start"]`` says which start won.

    Parameters
    ----------
    data : FreqData
        Measured response, SISO ``(K,)`` or ``(p, m, K)``, on any frequency grid (rad/s).
    na, nb : int
        Orders. SISO: number of poles and of zeros (``nb <= na``). MIMO: MFD degrees ``a`` and
        ``b`` of [MFD] §3.1 (see the module docstring).
    weight : "inverse", "none", array_like or FreqData
        Schur (element-wise) weight: ``"inverse"`` = ``1 / |G|`` (relative error, FREQID's default;
        clipped at ``1e-6 max |G_ij|``, exact zeros refused), ``"none"`` = absolute error, or a real
        non-negative array of the data's shape (complex values: their modulus is used).
    mfd : "left" or "right"
        ``A^-1 B`` (denominator at the output) or ``B A^-1`` (at the input).
    domain : "discrete", "continuous", "delta" or None
        Model variable ``z = e^{i w T}``, ``s = i w`` or ``delta = (z - 1) / T``; default: discrete
        if the data have ``Ts``, else continuous.
    d : int
        SISO discrete: extra pure delays. MIMO: number of leading zero coefficients of ``B``.
    iterations : int
        Maximum number of SK iterations (the first is the Levy fit), or of pole relocations from
        the best start in the partial-fraction basis (as vector fitting's 100: at order 100 on
        noisy data the relocation may need 80 to carry a misplaced pole pair into place; it stops
        much earlier when it converges).
    tol : float
        Stop when the relative change of ``J`` falls below ``tol``.
    refine : int
        Maximum number of Gauss–Newton steps on the true criterion after SK (0: none).
    stable : None, "reflect" or "enforce"
        ``"reflect"``: mirror unstable poles of the fit into the stability region and re-fit the
        numerator (residues; polynomial basis: the input and feed-through matrices), then
        stability-guarded Gauss–Newton / LM steps (``refine > 0``); in the partial-fraction basis
        the result is also compared with the ``"enforce"`` fit and the better one kept.
        ``"enforce"`` (partial-fraction basis): poles flipped after every relocation and LM steps
        restricted to stable poles. Reported in ``details["stability"]``.
    structure : bool array, optional
        Free entries of the parameter matrix ``theta`` ([MFD] eq. 11; ``(p, m b + p a)`` for the
        left, ``(p b + m a, m)`` for the right MFD); ``False`` entries are fixed to zero
        (structural indices, [MFD] §4.2).
    w_out, w_in : array_like, optional
        Input/output weighting ([MFD] eq. 3, 18-20): complex ``(p, p, K)`` and ``(m, m, K)``
        arrays (or one constant ``(p, p)`` / ``(m, m)`` matrix); combine with ``weight="none"``
        for a pure input/output weighting.
    progress : callable, optional
        ``progress(fraction, message)``.
    basis : "auto", "partial_fraction" or "polynomial"
        Basis of the iterations (see the module docstring); ``details["basis"]`` says which ran.

    Returns
    -------
    Estimate
        ``model``: a python-control ``TransferFunction`` (SISO, when its polynomials reproduce the
        fit to 1e-10) or a ``StateSpace`` (MIMO; modal real form in the partial-fraction basis;
        SISO delta-operator fits: their shift-operator polynomial coefficients cluster and
        lose the accuracy the delta operator was chosen for);
        ``loss`` = ``J``; ``fit`` = ``100 (1 - ||G - P||_F / ||G||_F)``; ``details``:
        ``history`` (J per SK iteration / pole relocation), ``gn_history`` (Gauss–Newton / LM), ``sk_best_iteration``, ``cond``
        (condition numbers of the scaled SK regressions), ``A``, ``B`` (coefficient stacks in
        ``xi^-1``; None if they overflow), ``mfd_scaled`` (the same in the scaled variable, with
        ``xi_scale``), ``ss``, ``poles``, ``stability``, ``order``, ``max_weighted_error``; in the
        partial-fraction basis also ``mcmillan_degree``, ``residue_ranks``, ``poles_scaled``, ``pole_swaps`` and
        (MIMO) ``rank_truncation`` (``J_before``, ``J_after``, ``dropped_terms``,
        ``noise_variance``, ``kappa``).
        SISO fits: ``details["modal"]`` (modal parameters and their Gauss-approximation covariance,
        what the confidence bands use) and ``covariance`` of ``parameters``
        (:mod:`engines.freqid.uncertainty`), computed when ``covariance`` or ``details`` is first
        read (:meth:`engines.estimate.Estimate.defer`: at ten frequencies it costs a sixth of
        the fit).

    Examples
    --------
    >>> import numpy as np, control
    >>> from engines.data import FreqData
    >>> w = np.logspace(-1, 1, 50)
    >>> G = control.tf([1.0], [1.0, 0.4, 1.0])
    >>> est = fit_ls(FreqData(w, G(1j * w)), na=2, nb=0)
    >>> np.allclose(est.model.den[0][0], [1.0, 0.4, 1.0])
    True
    """
    iterations = as_int("iterations", iterations, 1, 1000)
    refine = as_int("refine", refine, 0, 1000)
    tol = as_float("tol", tol, 0.0)
    if stable is not None:
        stable = as_choice("stable", stable, ("reflect", "enforce"))
    basis = as_choice("basis", basis, ("auto", "partial_fraction", "polynomial"))
    progress = as_callable("progress", progress)
    pr = _Problem(data, na, nb, d, weight, mfd, domain, structure, w_out=w_out, w_in=w_in)
    pf_ok = structure is None and w_out is None and w_in is None
    basis = _ls_basis(pr, basis, stable, pf_ok)
    settings = {"na": pr.orders["na"], "nb": pr.orders["nb"], "d": pr.orders["d"],
                "weight": _weight_name(weight), "mfd": pr.mfd, "domain": pr.domain,
                "Ts": pr.Ts, "iterations": iterations, "tol": tol, "refine": refine,
                "stable": stable, "structure": structure is not None,
                "io_weighting": w_out is not None or w_in is not None, "basis": basis}
    if basis == "partial_fraction":
        details, res, spec, abcd, dd = _fit_pf(pr, iterations, tol, refine, stable, progress)
        est = _assemble_pf(pr, details, res, spec, abcd, dd, "freqid.ls", settings, stable)
    else:
        args = (data, na, nb, d, mfd, domain, structure, w_out, w_in)
        est = _fit_polynomial(pr, args, weight, pf_ok, iterations, tol, refine, stable, settings, progress)
    _fq_unc.defer(est, pr)  # Gauss-approximation covariance on first use (engines.freqid.uncertainty)
    if progress is not None:
        progress(1.0, f"done: J = {est.loss:.6g}")
    return est


def _ls_basis(pr, basis, stable, pf_ok):
    """The basis of the fit: ``"auto"`` resolved, and the choice checked against the problem (the
    partial-fraction basis takes no structure and no I/O weighting: ``pf_ok``; the polynomial one
    no w = 0 and no ``stable="enforce"``)."""
    if basis == "auto":
        basis = ("partial_fraction" if pf_ok and (pr.siso or pr.a > _PF_MIMO_ORDER
                                                  or stable == "enforce" or pr.has_origin)
                 else "polynomial")
    if basis == "partial_fraction" and not pf_ok:
        raise DataError("basis='partial_fraction' does not take structure, w_out or w_in (they are "
                        "parameters of the polynomial MFD); use basis='polynomial' or 'auto'")
    if basis == "polynomial":
        if pr.has_origin:
            raise DataError("omega contains 0, where the polynomial MFD in xi^-1 cannot be "
                            "evaluated; use basis='partial_fraction' (or 'auto') or drop w = 0")
        if stable == "enforce":
            raise DataError("stable='enforce' works in the partial-fraction basis; use "
                            "basis='partial_fraction' (or 'auto'), or stable='reflect'")
    return basis


def _fit_polynomial(pr, args, weight, pf_ok, iterations, tol, refine, stable, settings, progress):
    """The fit in the polynomial basis: SK (:func:`_sk_starts`), Gauss-Newton on ``J``, Gauss-Newton
    from other starts (:func:`_rescue_starts`), the reflection of unstable roots, the model.
    ``args`` are fit_ls's ``(data, na, nb, d, mfd, domain, structure, w_out, w_in)``."""
    weight_is_none = isinstance(weight, str) and weight.lower() == "none"
    frac = 0.8 if refine else 1.0
    theta, J, hist, conds, start, best_it = _sk_starts(pr, args, weight_is_none, iterations, tol,
                                                       progress, frac)
    gn_hist = []
    if refine and J > _EXACT * pr.J0:
        theta, J, gn_hist = _gauss_newton(pr, theta, J, refine, tol, progress, frac, 1.0)
    # Gauss-Newton from other starts (rescues fits of noisy lightly damped modes); only when the
    # fit is not already within 0.1 % relative weighted error, to keep near-exact fits cheap.
    rescue = refine and J > 1e-6 * pr.J0
    if rescue:
        theta, J, gn_hist, start = _rescue_starts(pr, args, weight_is_none and pf_ok, refine, tol,
                                                  theta, J, gn_hist, start)
    nref = None
    if stable == "reflect" and pr.p == 1:
        # scalar denominator (SISO, one-output left / one-input right MFD): reflect its roots,
        # re-fit B, then Gauss-Newton steps that are accepted only while the model stays stable
        theta, nref = _reflect_scalar(pr, theta)
        if nref and refine:
            P0, _ = pr.response(theta)
            theta, J, gn2 = _gauss_newton(pr, theta, pr.J(P0), refine, tol, guard=lambda th: bool(
                np.all(_stable_roots(pr, _scalar_poles(pr, th)))))
            gn_hist = gn_hist + gn2
    details = {"history": hist, "gn_history": gn_hist, "sk_best_iteration": best_it, "sk_start": start,
               "cond": conds, "J_sk": float(hist[best_it]), "mfd_orders": {"a": pr.a, "b": pr.b, "d": pr.d}}
    est = _assemble(pr, theta, None if nref is not None else stable, "freqid.ls", settings, details)
    if nref is not None:
        est.details["stability"]["requested"] = "reflect"
        est.details["stability"]["reflected_poles"] = nref
    return est


def _sk_starts(pr, args, weight_is_none, iterations, tol, progress, frac):
    """SK from the Levy start and from spread poles (:func:`_sk_best`) and, for a weighted fit that
    is not exact, from the unweighted fit's denominator; the best on the true ``J``.
    Returns ``theta, J, history, conds, start, best SK iteration``."""
    data, na, nb, d, mfd, domain, structure, w_out, w_in = args
    theta, J, hist, conds, start = _sk_best(pr, iterations, tol, progress, 0.0,
                                            frac / (1 if weight_is_none else 2))
    best_it = int(np.argmin(hist))
    if not weight_is_none and J > _EXACT * pr.J0:
        # A strong weight (e.g. the inverse of data with a deep anti-resonance) can trap SK far
        # from the minimum; a second SK run started from the unweighted fit's denominator often
        # escapes (demo FRF: J 138 -> 0.27). Keep whichever is best on the true criterion.
        pr_u = _Problem(data, na, nb, d, "none", mfd, domain, structure, w_out=w_out, w_in=w_in)
        theta_u, _, _, _, _ = _sk_best(pr_u, iterations, tol)
        P_u, Ainv_u = pr.response(theta_u)
        if Ainv_u is not None:
            theta2, J2, hist2, conds2 = _sk(pr, iterations, tol, progress, frac / 2, frac, Ainv0=Ainv_u)
            J_u = pr.J(P_u)
            if J_u < min(J, J2):
                theta2, J2 = theta_u, J_u
            if J2 < J:
                theta, J, start = theta2, J2, "unweighted fit"
            hist, conds = hist + hist2, conds + conds2
    return theta, J, hist, conds, start, best_it


def _rescue_starts(pr, args, relative_too, refine, tol, theta, J, gn_hist, start):
    """Gauss-Newton from spread poles and, for an unweighted fit without structure or I/O
    weighting (``relative_too``), from the relative fit's spread-pole solution; a start replaces
    ``theta, J, gn_hist, start`` when it is better on ``J``. These runs stop at a looser
    tolerance: they only have to beat the SK start."""
    data, na, nb, d, mfd, domain = args[:6]
    tol_alt = max(tol, 1e-6)
    alt = _spread_gn(pr, 5 * refine, tol_alt)
    if alt is not None and alt[1] < J:
        theta, J, gn_hist = alt
        start = "spread poles + Gauss-Newton"
    if relative_too:
        # the mirror of the unweighted retry of _sk_starts: the relative (inverse-weighted) fit of
        # noisy lightly damped modes is often found when the absolute one is not (two-mode
        # FRF, 10 % noise: J 1220 -> 15); Gauss-Newton on the absolute J from there
        try:
            pr_i = _Problem(data, na, nb, d, "inverse", mfd, domain)
        except DataError:
            pr_i = None
        if pr_i is not None:
            alt = _spread_gn(pr_i, 5 * refine, tol_alt)
            if alt is not None:
                P_i, _ = pr.response(alt[0])
                J_i = pr.J(P_i)
                if np.isfinite(J_i) and J_i < J:
                    th_i, J_i, h_i = _gauss_newton(pr, alt[0], J_i, 5 * refine, tol_alt)
                    if J_i < J:
                        theta, J, gn_hist = th_i, J_i, h_i
                        start = "relative fit + Gauss-Newton"
    return theta, J, gn_hist, start


def criterion(data: FreqData, model: LTIModel, weight: Any = "inverse", kind: str = "ls") -> float:
    """Weighted error of a model on frequency data: ``"ls"`` -> J (sum of squares), ``"max"`` ->
    maximum element-wise weighted amplitude.

    Examples
    --------
    >>> import numpy as np, control
    >>> from engines.data import FreqData
    >>> w = np.logspace(-1, 1, 20); G = control.tf([1.0], [1.0, 1.0])
    >>> float(criterion(FreqData(w, G(1j * w)), G)) < 1e-20
    True
    """
    from ..lti import check_lti, dt_of

    if not isinstance(data, FreqData):
        raise DataError(f"data must be an engines.data.FreqData, got {type(data).__name__}")
    check_lti("model", model)
    kind = as_choice("kind", kind, ("ls", "max"))
    S = weight_array(data, weight)
    dt = dt_of(model)
    xi = np.exp(1j * data.omega * dt) if dt else 1j * data.omega
    if isinstance(model, control.TransferFunction) and model.ninputs == 1 and model.noutputs == 1:
        P = np.asarray(model(xi), complex).reshape(1, 1, -1)
    else:
        ss = control.ss(model)
        P = resolvent_response(ss.A, ss.B, ss.C, ss.D, xi)
    if P.shape[:2] != data.shape:
        raise DataError(f"model is {P.shape[0]}x{P.shape[1]} but the data are {data.shape[0]}x{data.shape[1]}")
    E = S * (data.H3 - P)
    return float(np.sum(np.abs(E) ** 2)) if kind == "ls" else float(np.abs(E).max())
