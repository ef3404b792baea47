"""FREQID maximum-amplitude criterion (Hakvoort & Van den Hof 1994, outlined in [FQ]; ALGORITHMS §3.8).

:func:`fit_max` minimises the weighted Chebyshev error by SK-type iterations of linear programs
(HiGHS), optionally keeping the denominator stable; at high orders in the partial-fraction basis it
starts from the least-squares vector fit, runs Lawson iterations and sequential LPs in the poles and
residues with a trust region (see :mod:`engines.freqid.ls` for the whole description).
"""
from __future__ import annotations

import numpy as np
from typing import Any
from scipy import linalg

import control

from ..checks import as_callable, as_choice, as_float, as_int
from ..data import DataError, FreqData
from ..estimate.structures import Estimate
from ..lti import minreal_abcd, resolvent_response
from ..threads import blas_limited
from ..types import Progress
from . import vf as _vf
from . import vf_fit as _vf_fit
from . import vf_realise as _vf_realise
from .weights import weight_array
from .partial_fraction import _assemble_pf, _delay_chain, _pf_spec
from .problem import (_EXACT, _MAX_PEAK, _PF_MIMO_ORDER, _Problem, _assemble, _is_stable_eigs,
                      _model_xi_of, _reflect_scalar, _stable_roots, _weight_name)
from .sk import _sk, _spread_start

__all__ = ["fit_max"]


# ============================================================================================
# maximum amplitude (Hakvoort & Van den Hof 1994; ALGORITHMS §3.8 proposal)
# ============================================================================================
def _max_siso(pr, iterations, refine, tol, stable, n_sides, margin, progress, p0, p1):
    """Weighted Chebyshev fit of one SISO element: SK-type LPs, then sequential LPs on the true error.

    Phase 1 (SK-LP, ALGORITHMS §3.8): with ``A_prev`` fixed, ``min tau`` s.t.
    ``|S (A G - B)| / |A_prev| <= tau`` (polygon form), ``A_prev`` <- ``A``.
    Phase 2 (refinement, proposal): the SK fixed point is not the minimax point, so the true error
    ``S (G - B/A)`` is linearised at the current parameters and ``min tau`` s.t.
    ``|e + J delta| <= tau``, ``|delta| <= rho`` (trust region in column-scaled variables) is solved;
    steps are accepted only if the true maximum error drops.
    """
    # long: SK-LP and sequential-LP phases share LP rows, trust region and best state
    a, b, d = pr.a, pr.b, pr.d
    G = pr.G[:, 0, 0]
    S = pr.S[:, 0, 0]
    Zb = pr.Z[:, d:d + b]            # xi^-k, k = d..d+b-1
    Za = pr.Z[:, 1:a + 1]            # xi^-k, k = 1..a

    def resp(vec):
        Ax = 1.0 + Za @ vec[b:]
        with np.errstate(all="ignore"):
            return (Zb @ vec[:b]) / Ax, Ax

    def true_max(vec):
        P, _ = resp(vec)
        val = float(np.abs(S * (G - P)).max())
        return val if np.isfinite(val) else np.inf

    if stable and a:
        # stability boundary grid (scaled variable): Re(Abar(xi) / Abar_ref(xi)) >= margin
        if pr.domain == "discrete":
            xg = np.exp(1j * np.linspace(0, np.pi, 1024))
        elif pr.domain == "delta":
            xg = (np.exp(1j * np.linspace(0, np.pi, 1024)) - 1.0) / pr.Ts / pr.xi0
        else:
            wlo, whi = pr.data.omega[0] / pr.xi0, pr.data.omega[-1] / pr.xi0
            xg = 1j * np.concatenate([[0.0], np.logspace(np.log10(wlo) - 3, np.log10(whi) + 3, 1024)])
        pw = xg[:, None] ** (a - np.arange(1, a + 1))[None, :]   # Abar = xi^a + sum a_k xi^(a-k)

    def stab_rows(a_ref):
        """Rows R, rhs r with R a <= r  <=>  Re(Abar / Abar_ref) >= margin on the grid."""
        Abr = xg ** a + pw @ a_ref
        return -(pw / Abr[:, None]).real, (xg ** a / Abr).real - margin

    def lp(rows, e0, extra=None, radius=None):
        """min tau s.t. Re(rot (e0 + rows x)) <= tau cos(pi/n); extra = (R, r) on the a-part."""
        return _cheb_lp(rows, e0, n_sides, radius, extra, slice(b, rows.shape[1]))

    # start: the LS (SK) fit, with its poles reflected when stability is asked for
    theta0, J0, _, _ = _sk(pr, 20, 1e-10, None)
    vec0 = theta0[0].copy()
    if stable and a:
        vec0 = _stabilise_den(pr, vec0)
    best = true_max(vec0)
    if J0 > _EXACT * pr.J0:
        # also the SK fit from lightly damped poles spread over the band (see _spread_start):
        # with noise on lightly damped modes the Levy-started SK can end near P = 0 (max error 1
        # with the inverse weight), from which the LPs do not recover; the better start on the
        # max error is kept
        Ainv0 = _spread_start(pr)
        if Ainv0 is not None:
            try:
                theta1 = _sk(pr, 20, 1e-10, None, Ainv0=Ainv0)[0]
            except DataError:
                theta1 = None
            if theta1 is not None:
                vec1 = theta1[0].copy()
                if stable and a:
                    vec1 = _stabilise_den(pr, vec1)
                val1 = true_max(vec1)
                if val1 < best:
                    vec0, best = vec1, val1
    best_vec = vec0.copy()
    hist = [best]
    n_total = iterations + refine
    a_prev = vec0[b:]
    stale = 0
    for t in range(iterations):  # phase 1: SK-type LP iterations
        w = S / np.abs(1.0 + Za @ a_prev)
        rows = w[:, None] * np.hstack([-Zb, G[:, None] * Za])
        extra = stab_rows(a_prev) if stable and a else None
        vec = lp(rows, w * G, extra)
        if vec is None:
            break
        val = true_max(vec)
        hist.append(val)
        ok = (not (stable and a)) or _den_stable(pr, vec[b:])
        if ok and val < best * (1 - tol):
            best_vec, best, stale = vec.copy(), val, 0
        else:
            stale += 1
        if progress is not None:
            progress(p0 + (p1 - p0) * (t + 1) / n_total,
                     f"max-amplitude SK-LP iteration {t + 1}: max weighted error = {val:.6g}")
        if stale >= 3 or not ok:
            break
        a_prev = vec[b:]
    vec = best_vec
    radius = None
    for it in range(refine):  # phase 2: sequential LP on the linearised true error
        P, Ax = resp(vec)
        e = S * (G - P)
        J = np.hstack([-(S / Ax)[:, None] * Zb, (S * P / Ax)[:, None] * Za])
        if radius is None:
            radius = radius0 = best * np.sqrt(pr.K)
        extra = None
        if stable and a:
            R, r = stab_rows(vec[b:])
            extra = (R, r - R @ vec[b:])
        dv = lp(J, e, extra, radius)
        if dv is None:
            radius /= 4.0
        else:
            trial = vec + dv
            val = true_max(trial)
            ok = (not (stable and a)) or _den_stable(pr, trial[b:])
            if ok and val < best:
                rel = (best - val) / best
                vec, best = trial, val
                hist.append(val)
                radius = min(2.0 * radius, radius0)
                if rel < tol:
                    break
            else:
                radius /= 4.0
        if progress is not None:
            progress(p0 + (p1 - p0) * (iterations + it + 1) / n_total,
                     f"max-amplitude refinement {it + 1}: max weighted error = {best:.6g}")
        if radius < 1e-12 * best * np.sqrt(pr.K):
            break
    return vec, best, hist


def _lp_generate(A_ub, b_ub, box, max_rounds=50):
    """min x[-1] s.t. A_ub x <= b_ub, |x[:-1]| <= box, x[-1] >= 0, by constraint generation.

    The max-amplitude LPs have few variables and thousands of rows, of which only about as many
    as there are variables are active: solving on a growing subset of rows (HiGHS) and adding the
    most violated ones is an order of magnitude faster than one solve with all rows.
    """
    from scipy.optimize import linprog

    n_rows, nx = A_ub.shape
    c = np.zeros(nx)
    c[-1] = 1.0
    bounds = [(-box, box)] * (nx - 1) + [(0, None)]
    step = max(1, n_rows // (20 * nx))
    active = np.zeros(n_rows, bool)
    active[::step] = True
    scale = max(1.0, float(np.abs(b_ub).max()))
    x = None
    for _ in range(max_rounds):  # bounded: every round adds at least one row
        res = linprog(c, A_ub=A_ub[active], b_ub=b_ub[active], bounds=bounds, method="highs")
        if res.status != 0:
            return None
        x = res.x
        viol = A_ub @ x - b_ub
        viol[active] = -np.inf
        if viol.max() <= 1e-10 * scale:
            return x
        new = np.argsort(viol)[-4 * nx:]
        new = new[viol[new] > 0]
        active[new] = True
    return x


def _den_stable(pr, a_coef):
    """True if the SISO denominator 1 + sum a_k xi^-k has all roots in the stability region."""
    if a_coef.size == 0:
        return True
    return bool(np.all(_stable_roots(pr, np.roots(np.concatenate([[1.0], a_coef])))))


def _stabilise_den(pr, vec):
    """SISO parameter vector [b, a] with unstable poles reflected and b re-fitted."""
    th, _ = _reflect_scalar(pr, vec[None, :].copy())
    return th[0]


# ============================================================================================
# maximum amplitude in the partial-fraction basis (high orders, w = 0)
# ============================================================================================
# Lawson iterations stop after this many steps without a better maximum error
_LAWSON_PATIENCE = 3


def _cheb_lp(rows, e0, n_sides, radius=None, extra=None, extra_cols=None):
    """``min tau`` s.t. ``Re(rot_k (e0 + rows x)) <= tau cos(pi / n_sides)`` for all rotations.

    The regular polygon with ``n_sides`` sides inscribed in the disc ``|e0 + rows x| <= tau``
    (ALGORITHMS §3.8); ``rows`` complex (K, nv); columns scaled to unit norm, the box
    ``|x_scaled| <= radius`` is the trust region. ``extra = (R, r)``: more rows ``R x[extra_cols]
    <= r`` (the stability constraint). Returns x (unscaled) or None if the LP fails.
    """
    rot = np.exp(-2j * np.pi * np.arange(n_sides) / n_sides)
    cosf = np.cos(np.pi / n_sides)
    nv = rows.shape[1]
    sc = np.sqrt(np.sum(np.abs(rows) ** 2, axis=0))
    sc[sc == 0] = 1.0
    rs = rows / sc
    A_ub = np.hstack([(rot[:, None, None] * rs[None]).real.reshape(-1, nv),
                      -cosf * np.ones((n_sides * rows.shape[0], 1))])
    b_ub = -(rot[:, None] * e0[None]).real.reshape(-1)
    if extra is not None:
        R, r = extra
        Rx = np.zeros((R.shape[0], nv + 1))
        Rx[:, extra_cols] = R / sc[extra_cols]
        A_ub = np.vstack([A_ub, Rx])
        b_ub = np.concatenate([b_ub, r])
    x = _lp_generate(A_ub, b_ub, 1e8 if radius is None else radius)
    return None if x is None else x[:-1] / sc


def _max_pf(pr, iterations, refine, tol, stable, n_sides, progress, p0, p1):
    """Weighted Chebyshev fit of one SISO element in the partial-fraction basis.

    1. start: the least-squares vector fit (:func:`engines.freqid.vf.fit`, stable if asked);
    2. **Lawson iterations** (Lawson 1961; as in AAA-Lawson, Nakatsukasa & Trefethen 2020): the
       least-squares weight is multiplied by the current error modulus, ``w <- w |e| / mean``,
       and the poles relocated / residues re-fitted under that weight; the weighted LS optimum
       moves towards the minimax one. The best iterate on the true maximum error is kept;
    3. **sequential LPs** on the true error linearised in all parameters (poles: real parts and
       real/imaginary parts of the upper pair members; residues), with a trust region; a step
       counts only if the true maximum error drops (and the poles stay stable if asked).

    Returns (VFResult, Spec, number of delays, history of the maximum error).
    """
    # long: start, Lawson and sequential LPs (marked below) share the running best
    spec, n, dd = _pf_spec(pr)
    enforce = "enforce" if stable else None
    guard_ok = (lambda q: _vf.bounded(spec, q) and (not stable or _vf.is_stable(spec, q)))  # noqa: E731
    res = _vf_fit.fit(spec, n, 20, 10, 1e-10, enforce)
    n_total = max(iterations + refine, 1)

    def true_err(P):
        e = spec.W[:, 0] * (spec.G[:, 0] - P[:, 0])
        val = float(np.abs(e).max())
        return (val if np.isfinite(val) else np.inf), e

    poles, C = res.poles, res.C
    P = _vf.basis_response(spec, poles, C)
    best, e = true_err(P)
    hist = [best]
    # -- Lawson iterations -------------------------------------------------------------------
    lw = np.ones(spec.xi.size)
    cur = poles
    stale = 0
    floor = _EXACT * pr.J0
    for t in range(iterations):
        if best ** 2 <= floor:
            break
        lw = lw * np.abs(e)
        mean = lw.mean()
        if not np.isfinite(mean) or mean <= 0:
            break
        lw = lw / mean
        spec_l = _vf.reweighted(spec, np.sqrt(lw))
        new, _ = _vf.relocate(spec_l, cur)
        if new is not None and new.n == cur.n and enforce:
            new = _vf.flip(spec_l, new)[0]
        if new is None or new.n != cur.n or not guard_ok(new):
            new = cur                                   # keep the poles, re-weight the residues
        C_t, _, _ = _vf.residues(spec_l, new)
        P_t = _vf.basis_response(spec, new, C_t)
        val, e = true_err(P_t)
        hist.append(val)
        cur = new
        if val < best * (1 - tol):
            poles, C, best, stale = new, C_t, val, 0
        else:
            stale += 1
        if progress is not None:
            progress(p0 + (p1 - p0) * (t + 1) / n_total,
                     f"max-amplitude Lawson iteration {t + 1}: max weighted error = {val:.6g}")
        if stale >= _LAWSON_PATIENCE:
            break
    # -- sequential LPs on all parameters -----------------------------------------------------
    Phi, N = _vf._design(spec, poles)
    x = C[0] if N is None else N.T @ C[0]
    P = Phi @ (x if N is None else N @ x)
    radius: float | None = None
    radius0 = 0.0  # set with the first radius
    nt = poles.theta().size
    for it in range(refine):
        if best ** 2 <= floor:
            break
        e = spec.W[:, 0] * (spec.G[:, 0] - P)
        Cfull = (x if N is None else N @ x)[None, :]
        dM = _vf._dmodel(spec, poles, Cfull)[:, 0, :]
        D = Phi if N is None else Phi @ N
        rows = -spec.W[:, 0, None] * np.hstack([dM, D])
        if radius is None:
            radius = radius0 = float(best * np.sqrt(spec.xi.size))
        dv = _cheb_lp(rows, e, n_sides, radius)
        accepted = False
        if dv is not None and np.all(np.isfinite(dv)):
            trial = poles.with_theta(poles.theta() + dv[:nt])
            if guard_ok(trial):
                Phi2, N2 = _vf._design(spec, trial)
                c2 = x + dv[nt:]
                if N is not None:     # the residue constraints move with the poles: project
                    c2 = N2.T @ (N @ c2)
                P2 = Phi2 @ (c2 if N2 is None else N2 @ c2)
                val = true_err(P2[:, None])[0]
                if val < best:
                    rel = (best - val) / best
                    poles, Phi, N, x, P, best = trial, Phi2, N2, c2, P2, val
                    hist.append(val)
                    radius = min(2.0 * radius, radius0)
                    accepted = True
                    if rel < tol:
                        break
        if not accepted:
            radius /= 4.0
        if progress is not None:
            progress(p0 + (p1 - p0) * (iterations + it + 1) / n_total,
                     f"max-amplitude refinement {it + 1}: max weighted error = {best:.6g}")
        if radius < 1e-12 * radius0:
            break
    C = (x if N is None else N @ x)[None, :]
    P = Phi @ C.T
    J = _vf._sse(spec, P)
    out = _vf_fit.VFResult(poles, C, P, J, res.history, res.lm_history, res.start, res.flipped)
    return out, spec, dd, hist


@blas_limited()   # small dense products: one BLAS thread (engines.threads)
def fit_max(data: FreqData, na: int, nb: int, weight: Any = "inverse", domain: str | None = None, d: int = 0,
            iterations: int = 30, refine: int = 30, tol: float = 1e-6, stable: bool = False, n_sides: int = 32,
            margin: float = 1e-3, progress: Progress = None, basis: str = "auto") -> Estimate:
    """Weighted maximum-amplitude (Chebyshev) curve fit ([FQ] §3; Hakvoort & Van den Hof 1994).

    Minimises ``max_{i,j,k} |S_ij(w_k) (G_ij(w_k) - P_ij(xi_k))|`` by SK-type iterations: with the
    previous denominator ``A_prev`` fixed, ``min tau`` subject to
    ``|S (A G - B)| <= tau |A_prev|`` at every frequency is a linear program once the disc is
    replaced by an inscribed regular polygon with ``n_sides`` sides (ALGORITHMS §3.8); solved with
    ``scipy.optimize.linprog`` (HiGHS). Started from the least-squares (SK) fit; the best iterate
    on the true maximum error is kept.

    MIMO data are fitted element-wise: every element gets its own ``na``/``nb`` SISO fit (a
    diagonal-MFD special case), assembled into one minimal state-space model.

    Parameters
    ----------
    data : FreqData
    na, nb : int
        Number of poles and zeros of each (element) transfer function, ``nb <= na``.
    weight : "inverse", "none", array_like or FreqData
        As in :func:`fit_ls`.
    domain : "discrete", "continuous", "delta" or None
    d : int
        Extra delays (discrete time).
    iterations : int
        Maximum number of SK-type LP iterations (they stop after 3 without improvement).
    refine : int
        Maximum number of sequential-LP steps on the linearised true error (trust region).
    tol : float
        Relative improvement below which an iterate does not count as better.
    stable : bool
        Add the linear stability constraint ``Re(A(xi) / A_prev(xi)) >= margin`` on a dense grid of
        the stability boundary (ALGORITHMS §3.8): with a stable ``A_prev`` the curve ``A/A_prev``
        cannot wind around 0, so ``A`` keeps all its roots in the stability region. The start is
        made stable by reflecting the poles of the least-squares fit.
    n_sides : int
        Sides of the regular polygon inscribed in each error disc (each LP solution's true maximum
        error is within a factor ``1 / cos(pi / n_sides)`` of the optimum of that LP's disc
        problem).
    margin : float
        Positivity margin of the stability constraint (polynomial basis).
    progress : callable, optional
    basis : "auto", "partial_fraction" or "polynomial"
        ``"polynomial"``: the SK-type LPs above in powers of ``xi^-1``, then sequential LPs on the
        linearised true error. ``"partial_fraction"`` (``"auto"`` for ``na > 8`` and for data with
        ``w = 0`` in continuous time / with the delta operator, where ``xi^-1`` cannot be
        evaluated): the least-squares vector fit as start, Lawson iterations (the LS weight
        multiplied by the error modulus, poles relocated under it) and sequential LPs in the
        poles and residues; conditioned at order 100. ``stable=True`` there starts from the
        stability-enforced vector fit and rejects steps that leave the stability region.

    Returns
    -------
    Estimate
        ``loss`` = the maximum weighted error; ``details["history"]`` its value per iteration
        (first entry: the start), ``details["stability"]``.

    Examples
    --------
    >>> import numpy as np, control
    >>> from engines.data import FreqData
    >>> w = np.logspace(-1, 1, 60)
    >>> G = control.tf([1.0], [1.0, 0.4, 1.0])
    >>> est = fit_max(FreqData(w, G(1j * w)), na=2, nb=0)
    >>> est.loss < 1e-6
    True
    """
    iterations = as_int("iterations", iterations, 0, 1000)
    refine = as_int("refine", refine, 0, 1000)
    tol = as_float("tol", tol, 0.0)
    n_sides = as_int("n_sides", n_sides, 4, 1024)
    margin = as_float("margin", margin, 0.0, 0.5)
    if stable is None:
        stable = False
    if not isinstance(stable, (bool, np.bool_)):
        raise DataError(f"stable must be True or False, got {stable!r}")
    progress = as_callable("progress", progress)
    if not isinstance(data, FreqData):
        raise DataError(f"data must be an engines.data.FreqData, got {type(data).__name__}")
    basis = as_choice("basis", basis, ("auto", "partial_fraction", "polynomial"))
    if domain is not None:
        domain = as_choice("domain", domain, ("discrete", "continuous", "delta"))
    S_all, basis = _max_weight_and_basis(data, weight, domain, basis, na)
    p, m = data.shape
    ests, hists = [], []
    for i in range(p):          # loop over elements (element-wise MIMO fit)
        for j in range(m):
            e, hist = _max_element(data, S_all, i, j, (na, nb, d, domain), _weight_name(weight), iterations,
                                   refine, tol, stable, n_sides, margin, basis, progress)
            ests.append(e)
            hists.append(hist)
    if p * m == 1:
        est = ests[0]
        est.loss = est.details["max_weighted_error"]
        return est
    return _join_elements(data, S_all, ests, hists, stable)


def _max_weight_and_basis(data, weight, domain, basis, na):
    """fit_max's weight array (checked once for all elements, and the weighted response within
    what the Chebyshev steps can square) and its basis, ``"auto"`` resolved."""
    S_all = weight_array(data, weight)  # checks the weight once for all elements
    # the Chebyshev steps square errors and differentiate them in the poles: beyond 1e150 that
    # overflows float64 (a Python float's ** raises, linprog refuses an inf constraint)
    peak = max(float(np.abs(data.H3).max(initial=0.0)), float(np.abs(S_all * data.H3).max(initial=0.0)))
    if not peak <= _MAX_PEAK:
        raise DataError(f"data: the (weighted) response reaches {peak:.3g}, beyond the {_MAX_PEAK:.0e} "
                        "that the maximum-amplitude fit can square without overflow; scale H (and the "
                        "weight) nearer to 1")
    origin = ((domain in ("continuous", "delta") or (domain is None and data.Ts is None))
              and data.omega[0] == 0)
    if basis == "auto":
        basis = "partial_fraction" if origin or as_int("na", na, 0) > _PF_MIMO_ORDER else "polynomial"
    if basis == "polynomial" and origin:
        raise DataError("omega contains 0, where the polynomial MFD in xi^-1 cannot be evaluated "
                        "(continuous time / delta operator); use basis='partial_fraction' (or "
                        "'auto') or drop w = 0")
    return S_all, basis


def _max_element(data, S_all, i, j, orders, weight_name, iterations, refine, tol, stable, n_sides, margin,
                 basis, progress):
    """The Chebyshev fit of element ``(i, j)`` (its Estimate and maximum-error history); ``orders``
    are ``(na, nb, d, domain)``."""
    na, nb, d, domain = orders
    p, m = data.shape
    sub = FreqData(data.omega, data.H3[i, j], Ts=data.Ts, name=data.name)
    pr = _Problem(sub, na, nb, d, S_all[i, j], "left", domain)
    k0 = (i * m + j) / (p * m)
    settings = {"na": pr.orders["na"], "nb": pr.orders["nb"], "d": pr.orders["d"],
                "weight": weight_name, "domain": pr.domain, "Ts": pr.Ts,
                "iterations": iterations, "refine": refine, "tol": tol, "stable": bool(stable),
                "n_sides": n_sides, "basis": basis}
    if basis == "partial_fraction":
        res, spec, dd, hist = _max_pf(pr, iterations, refine, tol, stable, n_sides, progress,
                                      k0, k0 + 1 / (p * m))
        A, B, C, D, ranks = _vf_realise.realise(res.poles, res.C, 1, 1, spec.rd)
        det = {"history": hist, "basis": basis, "sk_start": res.start,
               "lm_history": [float(v) for v in res.lm_history],
               "poles_scaled": res.poles.all(), "residue_ranks": ranks}
        e = _assemble_pf(pr, det, res, spec, _delay_chain(A, B, C, D, dd), dd, "freqid.max",
                         settings, "enforce" if stable else None)
        e.details["history"] = hist
    else:
        vec, best, hist = _max_siso(pr, iterations, refine, tol, stable, n_sides, margin,
                                    progress, k0, k0 + 1 / (p * m))
        e = _assemble(pr, vec[None, :], None, "freqid.max", settings, {"history": hist})
    e.details["stability"]["requested"] = "constrain" if stable else None
    return e, hist


def _join_elements(data, S_all, ests, hists, stable):
    """One Estimate of the element fits of a MIMO fit_max: their block-diagonal state space
    ``y_i = sum_j P_ij u_j`` reduced to a minimal realisation (unless that loses modes)."""
    p, m = data.shape
    # assemble the element models into one state space: y_i = sum_j P_ij u_j
    blocks = []
    for idx, e in enumerate(ests):
        i, j = divmod(idx, m)
        A, B, C, D = e.details["ss"]
        Bf = np.zeros((A.shape[0], m))
        Bf[:, j:j + 1] = B
        Cf = np.zeros((p, A.shape[0]))
        Cf[i:i + 1, :] = C
        Df = np.zeros((p, m))
        Df[i, j] = D[0, 0]
        blocks.append((A, Bf, Cf, Df))
    A = linalg.block_diag(*[blk[0] for blk in blocks])
    B = np.vstack([blk[1] for blk in blocks])
    C = np.hstack([blk[2] for blk in blocks])
    D = np.sum([blk[3] for blk in blocks], axis=0)
    dt = ests[0].settings["Ts"] or 0
    xi_data = _model_xi_of(data, ests[0].settings)
    Pfull = resolvent_response(A, B, C, D, xi_data)
    Am, Bm, Cm, Dm, n0, n1 = minreal_abcd(A, B, C, D)
    Pm = resolvent_response(Am, Bm, Cm, Dm, xi_data) if n1 else np.broadcast_to(Dm[:, :, None], Pfull.shape)
    if not np.linalg.norm(Pm - Pfull) <= 1e-8 * max(np.linalg.norm(Pfull), np.finfo(float).tiny):
        # the joint minimal realisation lost modes: its tolerance is relative to the whole
        # realisation, and one element with a very fast pole (e.g. a first-order element fitted
        # with na = 2: a pole near -1e18) swamps the others. Keep the block-diagonal realisation
        # of the (individually minimal) elements instead, so the model is the one that was fitted.
        Am, Bm, Cm, Dm, n1, Pm = A, B, C, D, n0, Pfull
    sys_min = control.ss(Am, Bm, Cm, Dm, dt)
    E = S_all * (data.H3 - Pm)
    lam = np.linalg.eigvals(Am) if n1 else np.zeros(0)
    discrete = ests[0].settings["domain"] != "continuous"
    # overall maximum error per iteration index (elements iterate independently; the last value of
    # an element that stopped early is carried on)
    L = max(len(h) for h in hists)
    overall = np.max([np.concatenate([h, np.full(L - len(h), h[-1])]) for h in hists], axis=0)
    details = {"history": [float(v) for v in overall], "element_histories": hists, "elements": ests, "ss": (A, B, C, D), "order_before_minreal": n0,
               "order": n1, "poles": lam, "max_weighted_error": float(np.abs(E).max()),
               "stability": {"requested": "constrain" if stable else None,
                             "stable": _is_stable_eigs(lam, discrete)}}
    return Estimate(model=sys_min, method="freqid.max", settings=ests[0].settings,
                    parameters=np.concatenate([e.parameters for e in ests]),
                    loss=float(np.abs(E).max()),
                    fit=float(100.0 * (1.0 - np.linalg.norm(data.H3 - Pm) / np.linalg.norm(data.H3))),
                    details=details, data_name=data.name)
