"""FREQID least squares in the partial-fraction basis ([FQ], [MFD] with vector fitting; ALGORITHMS §3):
the problem in the form of :mod:`engines.freqid.vf`, its fit, and the assembly of the model — a
transfer function only when its polynomials reproduce the fit, otherwise the modal real state space.
"""
from __future__ import annotations

import functools
import math

import warnings

import numpy as np
from scipy import linalg

import control

from ..data import DataError
from ..estimate.structures import Estimate
from ..lti import resolvent_response, tf_q
from ..poly import factor_products
from . import vf as _vf
from . import vf_fit as _vf_fit
from . import vf_realise as _vf_realise
from .problem import _EPS, _is_stable_eigs, _model_xi, _observer_form, _rms, _to_true_domain


# SISO partial-fraction fits of relative degree >= 2 up to this order may be realised in observer form
_PF_OBSERVER_ORDER = 20
# TF check on more than 4x this many frequencies: realisations first evaluated on this many
_TF_SUBSET = 64
# continuous-time models of order >= 3 whose poles' geometric mean modulus is at least this
# (rad/s) are not offered as a TF: the controller companion form of s-polynomials graded by powers
# of 1e7 and beyond does not reproduce them (none of 4,000 random models of order 3-13 with poles
# there did to 1e-9; at 1e6 one of 6,000, the largest scale that did), so the check that would
# reject it is skipped (at GHz 0.23 ms, 8 % of a ten-frequency fit's time). Only degenerate fits
# pass there, e.g. an ideal short's constant -1 as -den/den: their state space is exact too.
_TF_MAX_SCALE, _TF_MIN_ORDER = 1e8, 3
# python-control's tolerance for making near-real poles real (statesp._common_den / tf2ss)
_IMAG_TOL = 2 * np.sqrt(_EPS)
_TINY = float(np.finfo(float).tiny)


# ============================================================================================
# least squares in the partial-fraction basis (vector fitting + variable-projection LM)
# ============================================================================================
def _pf_spec(pr):
    """The problem in the form of :mod:`engines.freqid.vf` (scaled variable, elements flattened)."""
    K = pr.K
    wp = pr.w_pos
    if pr.siso:
        n = pr.orders["na"]
        rd = pr.orders["na"] - pr.orders["nb"]
        dd = pr.orders["d"]
    else:
        # the MFD with the common denominator A(xi^-1) = a(xi^-1) I of degree na: na shared poles
        n = pr.a
        rd = pr.d
        dd = 0
    delay = pr.xi ** (-dd) if dd else np.ones(K, complex)
    extra = {"J0": pr.J0, "has_delay": bool(dd)}
    if wp.size > 2:   # linearly rather than logarithmically spaced frequencies
        dw = wp[1:] - wp[:-1]   # = np.diff
        extra["linear_grid"] = bool(dw.max() <= 3 * dw.min())
    if pr.domain == "continuous":
        band = (wp.min() / pr.xi0, wp.max() / pr.xi0) if wp.size else (0.1, 10.0)
        Tsc = 0.0
    else:
        nyq = np.pi / pr.Ts
        wq = wp[wp < 0.98 * nyq] if wp.size else wp
        band = (wq.min(), wq.max()) if wq.size > 1 else (0.05 * nyq, 0.9 * nyq)
        extra["T_unit"] = pr.Ts
        Tsc = pr.Ts * pr.xi0
    if band[1] <= band[0] * 1.0001:
        band = (band[0] / 3, band[0] * 3)
    spec = _vf.Spec(xi=pr.xi, G=pr.G.reshape(K, -1), W=pr.S.reshape(K, -1), rd=rd, delay=delay,
                    region=pr.domain, Tsc=Tsc, band=band, extra=extra)
    return spec, n, dd


def _delay_chain(A, B, C, D, dd):
    """Series connection x(k+1) = ... of dd unit delays at the input (SISO): z^-dd G(z)."""
    if not dd:
        return A, B, C, D
    m = B.shape[1]
    nd = dd * m
    Sd = np.zeros((nd, nd))
    Sd[m:, :-m] = np.eye(nd - m)             # shift register
    Bd = np.zeros((nd, m))
    Bd[:m] = np.eye(m)
    Cd = np.zeros((m, nd))
    Cd[:, -m:] = np.eye(m)
    n = A.shape[0]
    A2 = np.block([[A, B @ Cd], [np.zeros((nd, n)), Sd]])
    B2 = np.vstack([np.zeros((n, m)), Bd])
    C2 = np.hstack([C, D @ Cd])
    return A2, B2, C2, np.zeros_like(D)


def _fit_pf(pr, iterations, tol, refine, stable, progress):
    """fit_ls in the partial-fraction basis: (details, VFResult, Spec, (A, B, C, D) in the scaled
    variable, number of pure delays)."""
    spec, n, dd = _pf_spec(pr)
    def lm_progress(it, J):
        progress(min(0.95, 0.5 + 0.45 * (it + 1) / max(refine, 1)),
                 f"Levenberg-Marquardt step {it + 1}: J = {J:.6g}")

    cb = None
    if progress is not None:
        cb = lm_progress
        progress(0.05, f"vector fitting: {n} poles, {_vf._N_STARTS} starts")
    res = _vf_fit.fit(spec, n, iterations, refine, tol, stable, cb)
    rank_info = None
    if pr.p * pr.m > 1 and n:
        # the residue ranks the data support: noise makes every residue matrix full rank
        C, P, J, rk, rank_info = _vf_realise.truncate_ranks(spec, res.poles, res.C, pr.p, pr.m,
                                                    n + res.C.size)
        if rank_info["dropped_terms"]:
            C, P, J = _vf_realise.refit_low_rank(spec, res.poles, C, pr.p, pr.m, rk)
        rank_info["J_after"] = J
        res = _vf_fit.VFResult(res.poles, C, P, J, res.history, res.lm_history, res.start, res.flipped,
                           res.swaps)
    A, B, C, D, ranks = _vf_realise.realise(res.poles, res.C, pr.p, pr.m, spec.rd)
    A, B, C, D = _delay_chain(A, B, C, D, dd)
    hist = [float(j) for j in res.history]
    ha = np.array(hist)       # one conversion for argmin and min
    details = {"history": hist, "gn_history": [float(j) for j in res.lm_history],
               "sk_best_iteration": int(ha.argmin()), "sk_start": res.start, "cond": [],
               "J_sk": float(ha.min()), "basis": "partial_fraction",
               "mfd_orders": {"a": pr.a, "b": pr.b, "d": pr.d},
               "residue_ranks": ranks, "shared_poles": n, "rank_truncation": rank_info,
               "poles_scaled": res.poles.all(), "pole_swaps": int(res.swaps)}
    return details, res, spec, (A, B, C, D), dd


def _pf_numerators(poles, C, rd):
    """Common denominator and numerators of ``sum_k c_k phi_k (+ D)`` for every element.

    ``a(xi) = prod_k f_k(xi)`` over the real factors ``f_k = xi - r`` and
    ``f_k = xi^2 - 2 Re(a) xi + |a|^2`` of the poles; element e's numerator is
    ``D a + sum_k n_k(xi) prod_{j != k} f_j(xi)`` with the factor's own numerator ``n_k`` (``c``
    for a real pole, ``2 c1 xi - 2 c1 Re a - 2 c2 Im a`` for a pair in Gustavsen's real basis).
    All products ``prod_{j != k} f_j`` (and ``a``) come from :func:`engines.poly.factor_products`.
    Returns ``a`` (n + 1,) and the numerators (E, n + 1), descending powers of xi (= ascending
    powers of xi^-1).
    """
    nr, nc = poles.real.size, poles.cplx.size
    n, nf = nr + 2 * nc, nr + nc
    C = np.asarray(C, float)
    cr, ci = poles.cplx.real, poles.cplx.imag
    # the factors' coefficients as python floats (the same float64 operations as on arrays;
    # factor_products loops over them one by one)
    crl, cil = cr.tolist(), ci.tolist()
    lin = [-r for r in poles.real.real.tolist()] + [-2.0 * c for c in crl]
    quad = [0.0] * nr + [c * c + d * d for c, d in zip(crl, cil)]
    # columns 0..nf-1: prod_{j != k} f_j, column nf: a; monic, from the top (degree n - 1 or n - 2)
    Pr = factor_products(lin, quad, n)
    a = Pr[:, nf].copy()
    num = (C[:, n, None] * a[None, :]) if rd == 0 else np.zeros((C.shape[0], n + 1))
    # the numerators end with the constant term: the products shifted by the factor's degree
    if nr:
        num[:, 1:] += C[:, :nr] @ Pr[:-1, :nr].T
    if nc:
        c1, c2 = C[:, nr:nr + nc], C[:, nr + nc:nr + 2 * nc]
        Op = Pr[:, nr:nf]
        num[:, 1:] += (2.0 * c1) @ Op[:-1].T                                # 2 c1 xi * O_k
        num[:, 2:] += (-2.0 * c1 * cr - 2.0 * c2 * ci) @ Op[:-2].T
    return a, num


def _pf_polynomials(pr, res, spec, dd):
    """Common-denominator MFD ``A = a(xi^-1) I``, ``B(xi^-1)`` in the scaled variable.

    ``a`` is monic with the shared poles as roots; ``B_ij`` the numerator of element ij's partial
    fractions over ``a`` (:func:`_pf_numerators`). Stacks ``(n + 1, p, p)`` and
    ``(n + 1 + dd, p, m)`` in ascending powers of ``xi^-1`` of the scaled variable.
    """
    n = res.poles.n
    a, num = _pf_numerators(res.poles, res.C, spec.rd)
    Bs = np.zeros((n + 1 + dd, pr.p, pr.m))
    Bs[dd:] = num.T.reshape(n + 1, pr.p, pr.m)           # element e = i m + j
    # A = a I; one output: a itself (a * 1.0 is a, exactly)
    Ast = a.reshape(n + 1, 1, 1) if pr.p == 1 else a[:, None, None] * np.eye(pr.p)[None]
    return Ast, Bs


def _trim_leading(c):
    """``np.trim_zeros(c, "f")`` (exact zeros) without its overhead."""
    nz = np.flatnonzero(c)
    return c[nz[0]:] if nz.size else c[:0]


def _normalize_num(num, den):
    """``scipy.signal.normalize`` of a SISO (num, den): divide by ``den[0]``, drop the leading
    numerator coefficients of modulus <= 1e-14 (at least one kept), as ``tf2ss`` / ``tf2zpk`` do."""
    d0 = den[0]
    num, den = num / d0, den / d0
    small = np.abs(num) <= 1e-14
    lz = int(small.argmin()) if not small.all() else num.size - 1
    return num[lz:], den


def _tf_scipy_abcd(num, den):
    """(A, B, C, D) of :func:`engines.lti.as_ss` for the SISO TF ``num / den`` (descending powers).

    The arithmetic of ``scipy.signal.tf2ss`` (controller companion form) without its call
    overhead; python-control's ``control.ss`` without slycot makes the same matrices.
    """
    nz = num.nonzero()[0]
    if nz.size:
        num, den = num[nz[0]:], _trim_leading(den)
    else:
        num, den = np.zeros(1), np.ones(1)   # python-control: 0 / 1
    if den.size == 1:        # static gain: no state
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[num[-1] / den[0]]])
    num, den = _normalize_num(num, den)
    if num.size < den.size:
        num = np.concatenate([np.zeros(den.size - num.size), num])
    n = den.size - 1
    A = np.zeros((n, n))
    A[0] = -den[1:]
    A.ravel()[n::n + 1] = 1.0               # the subdiagonal
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = (num[1:] - num[0] * den[1:])[None, :]
    return A, B, C, np.array([[num[0]]])


def _tf_slycot_abcd(num, den):
    """(A, B, C, D) of python-control's ``control.ss(tf)`` with slycot for the SISO TF num / den.

    python-control 0.10 rebuilds the polynomials from their roots (``_common_den``: scipy's
    ``tf2zpk``, near-real poles made real, ``np.poly``) and realises them with slycot's
    ``td04ad`` (minimal realisation); the same steps without building the python-control objects.
    """
    from slycot import td04ad  # type: ignore[import-untyped]

    eps = _EPS
    imag_tol = _IMAG_TOL
    nt = _trim_leading(num)               # python-control keeps the exact leading zeros off
    nt = nt if nt.size else np.zeros(1)
    dt_ = _trim_leading(den) if nt.any() else np.ones(1)   # python-control: 0 / 1
    if np.abs(nt).max() <= eps:
        z: np.ndarray = np.zeros(0, complex)
        p, k = _roots(dt_), 0.0
    else:
        b, a = _normalize_num(nt, dt_)
        k = b[0]
        z, p = _roots(b / b[0]), _roots(a)
    poles = [c.real if abs(c.imag) < imag_tol else c for c in p]   # loop over poles
    nd = len(poles)
    den_c = np.zeros((1, nd + 1))
    num_c = np.zeros((1, 1, nd + 1))
    if nd == 0:
        den_c[0, 0] = 1.0
        num_c[0, 0, 0] = k
    else:
        den_c[0] = np.poly(poles).real
        numpoly = k * np.atleast_1d(np.poly(list(z)))
        num_c[0, 0, nd + 1 - numpoly.size:] = numpoly.real
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = td04ad("C", 1, 1, np.array([nd]), den_c, num_c, tol=0)
    s = out[0]
    return out[1][:s, :s], out[2][:s, :1], out[3][:1, :s], out[4]


def _roots(p):
    """``np.roots`` of a 1-D float array: the same companion matrix and ``np.linalg.eigvals`` call
    (so the same roots, in the same order) without the wrapper's overhead (30 us of 50 at degree 4)."""
    nz = np.flatnonzero(p)
    if not nz.size:
        return np.array([])
    trailing = p.size - int(nz[-1]) - 1          # roots at 0
    p = p[int(nz[0]):int(nz[-1]) + 1]
    N = p.size
    if N > 1:
        A = np.zeros((N - 1, N - 1), p.dtype)
        A.ravel()[N - 1::N] = 1.0                # the subdiagonal
        A[0, :] = -p[1:] / p[0]
        r = np.linalg.eigvals(A)
    else:
        r = np.array([])
    return np.concatenate([r, np.zeros(trailing, r.dtype)])


@functools.lru_cache(maxsize=1)
def _slycot_available():
    # cached: a failed import is retried (and costs a file-system search) on every call
    try:
        import slycot  # noqa: F401
    except ImportError:
        return False
    return True


def _companion_hopeless(pr, poles):
    """Continuous time, order at least _TF_MIN_ORDER and the poles' geometric mean modulus (rad/s)
    at least _TF_MAX_SCALE: the companion form of the TF cannot reproduce the fit (see there)."""
    if pr.domain != "continuous" or poles.n < _TF_MIN_ORDER:
        return False
    # a pair's members have one modulus: the upper members count twice
    with np.errstate(divide="ignore", invalid="ignore"):
        lr = np.log(np.abs(poles.real))
        lc = np.log(np.abs(poles.cplx))
    mean = (float(lr.sum()) + 2 * float(lc.sum())) / poles.n   # -inf (a pole at 0): not hopeless
    return bool(math.isfinite(mean) and pr.xi0 * math.exp(mean) >= _TF_MAX_SCALE)


def _tf_reproduces(num, den, xi_m, ref, dev_ok):
    """Do the TF ``num / den`` (descending powers of the model variable) and the state-space forms
    python-control and identboard make of it reproduce the modal response ``ref`` at ``xi_m``?

    Three tests, cheapest first, each stopping the decision when it fails: the TF's own (Horner)
    evaluation to 1e-10 relative, then the realisations of :func:`engines.lti.as_ss` (scipy's
    companion form) and of ``control.ss`` (slycot's when installed, else the same companion
    form) evaluated as the views evaluate models (:func:`engines.lti.resolvent_response`) to 1e-9
    relative; every one also within ``dev_ok``. Returns (accepted, the stage that failed or None).
    """
    aref = np.maximum(np.abs(ref), _TINY)
    # the tests compare maxima: NaN propagates into a maximum and inf exceeds every threshold,
    # so one comparison also rejects non-finite responses
    with np.errstate(all="ignore"):
        Ptf = _polyval_ratio(num, den, xi_m)   # what TransferFunction.__call__ does
        if not ((np.abs(Ptf - ref) / aref).max() <= 1e-10 and dev_ok(Ptf)):
            return False, "polynomials"
        convs = [("as_ss", _tf_scipy_abcd)]
        if _slycot_available():
            convs.append(("control.ss", _tf_slycot_abcd))
        K = xi_m.size
        # on many points a realisation is first evaluated on a subset: the test is a maximum over
        # the points, so an error above the threshold there (with a margin far above the rounding
        # of a re-evaluation) rejects for certain; else every point is evaluated
        sub = np.unique(np.linspace(0, K - 1, _TF_SUBSET).astype(int)) if K > 4 * _TF_SUBSET else None
        for name, conv in convs:
            try:
                S = conv(num, den)
                if sub is not None:
                    Ps = resolvent_response(S[0], S[1], S[2], S[3], xi_m[sub])[0, 0]
                    if not (np.abs(Ps - ref[sub]) / aref[sub]).max() <= 1e-9 * (1 + 1e-3):
                        return False, name
                Pss = resolvent_response(S[0], S[1], S[2], S[3], xi_m)[0, 0]
            except (ValueError, np.linalg.LinAlgError, DataError):
                return False, name
            if not ((np.abs(Pss - ref) / aref).max() <= 1e-9 and dev_ok(Pss)):
                return False, name
    return True, None


def _polyval_ratio(num, den, x):
    """``np.polyval(num, x) / np.polyval(den, x)``, both by one Horner loop when of equal length
    (the same operations as np.polyval, so the same numbers)."""
    if num.size != den.size:
        return np.polyval(num, x) / np.polyval(den, x)
    K = x.size
    # numerator and denominator side by side in one flat array: each Horner update is one ufunc
    # call on contiguous operands, without broadcasting (half the time of a (2, K) layout)
    xx = np.concatenate([x, x])
    cs = np.empty((num.size, 2 * K))
    cs[:, :K] = num[:, None]
    cs[:, K:] = den[:, None]
    y = np.zeros(2 * K, complex)
    for c in cs:   # loop over coefficients, both polynomials at once
        y *= xx
        y += c
    return y[:K] / y[K:]


def _true_poles(pr, lam):
    """Poles in the scaled variable -> eigenvalues of the model's A (see :func:`_to_true_domain`)."""
    if pr.domain == "continuous":
        return pr.xi0 * lam
    if pr.domain == "discrete":
        return lam
    return 1.0 + pr.Ts * pr.xi0 * lam


def _pf_model_poles(pr, res, ranks, dd, scaled=None):
    """Eigenvalues of the realised model from the fitted poles: every pole as often as the rank of
    its residue matrix (Gilbert's realisation), then the ``dd`` delays at z = 0. ``scaled``:
    ``res.poles.all()`` when already made (not modified; a copy is returned)."""
    poles = res.poles
    nr = poles.real.size
    if all(r == 1 for r in ranks):          # SISO fits: every pole once
        lam = poles.all() if scaled is None or pr.domain == "discrete" else scaled
    else:
        rr = np.asarray(ranks[:nr], int)
        rc = np.asarray(ranks[nr:], int)
        lam = np.concatenate([np.repeat(poles.real.astype(complex), rr),
                              np.repeat(poles.cplx, rc), np.repeat(np.conj(poles.cplx), rc)])
    lam = _true_poles(pr, lam)
    if dd:
        lam = np.concatenate([lam, np.zeros(dd * pr.m, complex)])
    return lam


def _balance(A):
    """``scipy.linalg.matrix_balance(A, permute=False)`` of a real square matrix as (balanced A,
    the diagonal of the scaling): the same LAPACK call (dgebal) without the wrapper's overhead."""
    if not np.isfinite(A).all():
        raise ValueError("array must not contain infs or NaNs")
    Ab, _, _, scale, info = linalg.lapack.dgebal(A, scale=1, permute=0)
    if info < 0:
        raise ValueError(f"illegal value in argument {-info} of dgebal")
    return Ab, scale


def _assemble_pf(pr, details, res, spec, abcd, dd, method, settings, stable):
    """Estimate of a partial-fraction fit: modal real state space; TF only when exact enough."""
    # long: one decision (TF or modal form), its checks in order on shared arrays
    A, B, C, D = abcd                      # scaled variable, problem orientation
    discrete = pr.domain != "continuous"
    dt = pr.Ts if discrete else 0
    K = pr.K
    Ast, Bst = _pf_polynomials(pr, res, spec, dd)            # scaled, problem orientation
    n_all = res.poles.n
    ranks = details.get("residue_ranks") or [1] * (res.poles.real.size + res.poles.cplx.size)
    # the modal model's response: the fit's own (basis) response for one element, which the
    # modal realisation reproduces to rounding (tests/test_freqid.py checks it); MIMO realisations
    # drop residue directions below the rank tolerance, so they are evaluated
    P_int = None
    if pr.siso and np.shape(res.P) == (K, 1):
        P_int = np.asarray(res.P, complex).reshape(K, 1, 1)
    observer = False
    if pr.siso and spec.rd >= 2 and n_all <= _PF_OBSERVER_ORDER:
        # relative degree >= 2: in modal form C B = C A B = ... = 0 hold only to rounding, which
        # far above the poles is a relative error of eps * sum|r_k| / |G|; the observer form of
        # the (low-order, well-scaled) polynomials has those zeros structurally. Used when it
        # fits the data as well as the modal form.
        theta = np.concatenate([Bst[pr.d:pr.d + pr.b, 0, 0], Ast[1:, 0, 0]])[None, :]
        Ao, Bo, Co, Do = _observer_form(pr, theta)
        if Ao.shape[0]:
            Ao, tb = _balance(Ao)
            Bo, Co = Bo / tb[:, None], Co * tb[None, :]
        if P_int is None:
            P_int = np.transpose(resolvent_response(A, B, C, D, pr.xi), (2, 0, 1))
        Jm = pr.J(P_int)
        Po = np.transpose(resolvent_response(Ao, Bo, Co, Do, pr.xi), (2, 0, 1))
        Jo = pr.J(Po)
        if np.isfinite(Jo) and Jo <= Jm * (1 + 1e-6) + 1e-18 * pr.J0:
            A, B, C, D = Ao, Bo, Co, Do
            P_int = Po
            observer = True
            details["realisation"] = "observer form"
    At, Bt, Ct, Dt = _to_true_domain(pr, A, B, C, D)
    if pr.mfd == "right":
        At, Bt, Ct, Dt = At.T, Ct.T, Bt.T, Dt.T
    xi_m = _model_xi(pr)
    if P_int is None:
        P = resolvent_response(At, Bt, Ct, Dt, xi_m)         # (p, m, K), data orientation
        P_int = np.transpose(P, (2, 0, 1) if pr.mfd == "left" else (2, 1, 0))
    else:
        P = P_int.transpose((1, 2, 0) if pr.mfd == "left" else (2, 1, 0))
    L = Bst.shape[0]
    with np.errstate(all="ignore"):
        sc = pr.xi0 ** np.arange(L) if pr.domain in ("continuous", "delta") else np.ones(L)
        Au = Ast * sc[:Ast.shape[0], None, None]
        Bu = Bst * sc[:, None, None]
    if pr.mfd == "right":
        Ast, Bst, Au, Bu = (x.transpose(0, 2, 1) for x in (Ast, Bst, Au, Bu))
    finite = bool(np.isfinite(Au).all() and np.isfinite(Bu).all())
    model = None
    G = pr.data.H3
    if pr.siso and pr.domain != "delta" and finite:
        num = Bu[:, 0, 0]
        den = (Au[:, 0, 0].copy() if L == Au.shape[0]
               else np.concatenate([Au[:, 0, 0], np.zeros(L - Au.shape[0])]))
        details["num"], details["den"] = np.asarray(num), np.asarray(den)
        ref = P[0, 0]
        Gd = G[0, 0]
        # the TF's rounding must not show in the fit: its deviation from the modal form at most a
        # tenth of the fit's own error, or a few units of rounding of the response (fits to the
        # rounding level, e.g. measured shorts, keep the modal form: 2e-14 instead of 7e-17)
        dev_tol = max(0.1 * _rms(ref - Gd), 8 * _EPS * _rms(Gd))
        dev_ok = lambda Pc: bool(_rms(Pc - ref) <= dev_tol)   # noqa: E731
        # the views and python-control convert a TF to state space: that form must be the fit
        # too (at GHz the companion form of s-polynomials loses every digit)
        if _companion_hopeless(pr, res.poles):
            ok, details["tf_check"] = False, "not tried: poles beyond the companion form's range"
        else:
            ok, failed = _tf_reproduces(num, den, xi_m, ref, dev_ok)
            details["tf_check"] = "passed" if ok else f"{failed} differ from the fit"
        if ok:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                model = tf_q(num, den, pr.Ts) if discrete else control.tf(num, den, 0)
    if model is None:
        # the polynomial form would lose digits or overflow: the modal real form is the model
        model = control.ss(At, Bt, Ct, Dt, dt)
    details["ss"] = (At, Bt, Ct, Dt)
    details.setdefault("realisation", "modal real form")
    details["model_form"] = "tf" if isinstance(model, control.TransferFunction) else "ss"
    details["order"] = details["order_before_minreal"] = At.shape[0]
    details["mcmillan_degree"] = At.shape[0]
    details["A"], details["B"] = (Au, Bu) if finite else (None, None)
    details["mfd_scaled"] = {"A": Ast, "B": Bst, "xi_scale": pr.xi0,
                             "form": "common denominator A = a(xi^-1) I: A_k, B_k coefficients of "
                                     "(xi / xi_scale)^-k, k = 0, 1, ... (A_0 = I)"}
    details["xi_scale"] = pr.xi0
    details["eta"] = pr.eta
    # the modal form's poles are the fitted ones, each as often as its residue's rank (no
    # eigenvalue problem); the observer form's eigenvalues are those of its polynomials, which
    # differ from the fitted poles by their rounding
    if observer:
        lam = np.linalg.eigvals(At) if At.shape[0] else np.zeros(0, complex)
    else:
        lam = _pf_model_poles(pr, res, ranks, dd, details.get("poles_scaled"))
    stab = {"requested": stable, "stable": _is_stable_eigs(lam, discrete)}
    if stable in ("reflect", "enforce"):
        stab["reflected_poles"] = int(res.flipped)
    details["stability"] = stab
    details["poles"] = lam
    E = pr.werr(P_int)
    R = G - P
    eR, eG = np.vdot(R, R).real, np.vdot(G, G).real     # squared norms (one BLAS call each)
    details["max_weighted_error"] = float(np.abs(E).max())
    details["rms_error"] = float(np.sqrt(eR / R.size))
    loss = float(np.vdot(E, E).real)
    fit = float(100.0 * (1.0 - np.sqrt(eR / eG)))
    Ap, Bp = (Au, Bu) if finite else (Ast, Bst)      # unscaled, unless they overflow
    params = np.concatenate([Bp[pr.d:pr.d + pr.b, 0, 0] if pr.siso else Bp.ravel(), Ap[1:, 0, 0]])
    details["parameters_scaled"] = not finite
    return Estimate(model=model, method=method, settings=settings, parameters=params, loss=loss,
                    fit=fit, details=details, data_name=pr.data.name)
