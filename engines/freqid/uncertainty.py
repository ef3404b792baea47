"""Parameter covariance of FREQID least-squares fits (Gauss approximation at the optimum).

FREQID's ``fit_ls`` minimises ``J(theta) = sum |e_j(theta)|^2`` with the weighted errors
``e = S .* (W_out (G - P(theta)) W_in)``. If the weighted data errors are independent with a common
variance (e.g. relative errors with the default inverse weight, or equal absolute errors with
``weight="none"``), the estimate is asymptotically normal with covariance
``sigma^2 (J_r^T J_r)^-1`` (Ljung 1999, §9.4; Pintelon & Schoukens 2012, §9.11), ``J_r`` the
Jacobian of the real-stacked weighted errors and ``sigma^2 = J / (2 K - n_free)``.

Parametrisation: the final (minimal, SISO) model in real modal form, ``A`` block-diagonal with
real poles ``lambda`` and 2x2 blocks ``[[sigma, omega], [-omega, sigma]]`` of complex pairs, ``B``
normalised (1 per real mode, ``[1, 0]`` per pair: this removes the similarity directions), and
free ``C`` and ``D``: ``theta = [lambda..., (sigma, omega)..., C..., D]``. Poles and residues are
well conditioned where polynomial coefficients are not (high orders, the scaled variable of the
fit). The fit's structural zeros (no feedthrough for a delay or a strictly proper fit, fewer
numerator coefficients than the denominator) are linear constraints on the numerator
``A(xi^-1) H(xi^-1)`` (``H`` the Markov expansion in the fit's operator ``xi``); the covariance is
restricted to their tangent space (``N (N^T J_r^T J_r N)^-1 N^T``, ``N`` a null-space basis of the
constraints' Jacobian), so it has the fit's number of free parameters.

Numerics: the modal form comes from the fit's own real state space (``details["ss"]``; no
conversion of a high-order TransferFunction), read off directly when it is already block-diagonal
(partial-fraction fits). The response Jacobian, the constraints' Jacobian and the map to the MFD
coefficients are analytic (derivatives of the Markov parameters ``h_k = sum g mu^(k-1)`` and of
the products of the denominator's factors), not finite differences. The normal equations are
solved with the parameters scaled to unit Jacobian columns: in s at GHz poles and residues are
~1e10 and ``D`` ~1, and the unscaled matrix (condition ~1e300) would lose all but ``D`` to the
pseudo-inverse's cut-off. The MFD-coefficient covariance is None where it overflows (order 20 at
GHz: coefficients ~1e200).

Only ``fit_ls`` gets a covariance: ``fit_max`` minimises the maximum weighted amplitude (a
Chebyshev fit, whose optimum is set by a few worst frequencies, not a sum of squares), for which
the Gauss approximation says nothing.

Multivariable fits (:func:`mimo_ls_covariance`): the same Gauss approximation in the entries of
the fitted model's real state space ``(A, B, C, D)`` (``D`` only when it is not zero), with the
``n^2`` similarity directions projected out as for N4SID (the identifiable complement has
``n (m + p) (+ p m)`` parameters, those of the order-n systems around the fit); the response
Jacobian is analytic (``dP/dA_ij = C R e_i e_j^T R B``, ``R = (xi I - A)^-1``).
``details["ss_covariance"]`` holds it and the bands use it; ``est.covariance`` (of the MFD
coefficients) stays None.
"""
from __future__ import annotations

import functools
import warnings
from typing import TYPE_CHECKING, Any

import control
import numpy as np

from ..data import DataError
from ..lti import modal_model  # re-exported: the model of modal parameters lives in the core
from ..poly import factor_products
from ..threads import blas_limited
from ..types import ArrayLike, LTIModel

if TYPE_CHECKING:
    from ..estimate.structures import Estimate

__all__ = ["modal_parametrisation", "modal_model"]

#: above this order the MFD coefficients (and their covariance) are numerically meaningless
_MAX_MFD = 30


def modal_parametrisation(model: LTIModel) -> dict[str, Any]:
    """Real modal parameters of a SISO state-space model (module docstring).

    Parameters
    ----------
    model : control.LTI
        SISO, proper, with distinct poles.

    Returns
    -------
    dict
        ``theta`` (1-D array), ``n_real``, ``n_pairs``, ``dt`` (what :func:`modal_model` needs).

    Examples
    --------
    >>> import control, numpy as np
    >>> from engines.lti import freqresp
    >>> G = control.tf([1.0, 2.0], [1.0, 0.4, 1.0])
    >>> m = modal_parametrisation(G)
    >>> bool(np.allclose(freqresp(modal_model(m, m["theta"]), [0.3, 2.0]), freqresp(G, [0.3, 2.0])))
    True
    """
    from ..lti import check_lti

    check_lti("model", model, siso=True)
    with warnings.catch_warnings():  # scipy's "badly conditioned" note on the tf -> ss conversion
        warnings.simplefilter("ignore")
        try:
            ss = control.ss(model)
        except ValueError as exc:
            raise DataError(f"model has no state-space form (improper?): {exc}") from None
    return _modal_from_abcd(ss.A, ss.B, ss.C, ss.D, ss.dt)


def _blocks(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """A block-diagonal real modal form: 1x1 blocks and 2x2 blocks ``[[s, b], [c, s]]`` with
    ``b c < 0`` (eigenvalues ``s +- i w``, ``w = sqrt(-b c)``).

    Returns the states of the real modes, the first states of the pairs, the diagonal of ``A``,
    the pairs' ``w`` and the entries ``t = w / b`` of the diagonal similarity ``diag(t)`` (1 but
    at the pairs' second states) to the blocks ``[[s, w], [-w, s]]`` (``diag(t)^-1 A diag(t)``);
    or None when ``A`` is not of that form.
    """
    n = A.shape[0]
    if n < 2:
        return np.arange(n), np.zeros(0, int), A.diagonal(), np.zeros(0), np.zeros(0)
    dg, sub, sup = A.diagonal(), A.diagonal(-1), A.diagonal(1)
    ip = sub.nonzero()[0]                            # a 2x2 block on states (j, j + 1)
    bc = sup[ip] * sub[ip]
    w = np.sqrt(np.abs(bc))
    cnt = np.count_nonzero   # (no ufunc reductions: the checks run on every covariance)
    # blocks not adjacent, the superdiagonal nonzero only in them (bc < 0, tested below, makes it
    # nonzero there), no entry off the three diagonals; the blocks' diagonals equal, bc < 0, and
    # no real-pole-like pairs (w below the eig path's test: they take the eig path too)
    if cnt(ip[1:] == ip[:-1] + 1) or cnt(sup) != ip.size or cnt(A) != cnt(dg) + 2 * ip.size \
            or cnt((dg[ip] != dg[ip + 1]) | (bc >= 0) | (w <= 1e-12 * np.maximum(1.0, np.hypot(dg[ip], w)))):
        return None
    inpair = np.zeros(n, bool)
    inpair[ip] = inpair[ip + 1] = True
    return (~inpair).nonzero()[0], ip, dg, w, w / sup[ip]


def _modal_from_abcd(A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, dt: Any) -> dict[str, Any]:
    """:func:`modal_parametrisation` of the real SISO state space ``(A, B, C, D)`` with sampling ``dt``.

    Modes in a canonical order (real poles ascending, pairs by frequency then damping), so that
    any realisation of the same model gives the same ``theta``.
    """
    A, B, C, D = (np.atleast_2d(np.asarray(M, float)) for M in (A, B, C, D))
    if not np.isfinite(np.concatenate([A.ravel(), B.ravel(), C.ravel(), D.ravel()])).all():
        raise DataError("model has non-finite coefficients")
    blocks = _blocks(A)
    if blocks is not None:
        # already in real modal form (the partial-fraction fits): no eig, a diagonal similarity
        # (t at the pairs' second states) read off at the modes' states
        ir, ip, dg, pw, tp = blocks
        lr, ps = dg[ir], dg[ip]
        o_r, o_p = np.argsort(lr, kind="stable"), np.lexsort((ps, pw))
        ir, ip, lr, ps, pw, tp = ir[o_r], ip[o_p], lr[o_r], ps[o_p], pw[o_p], tp[o_p]
        b, c = B[:, 0], C[0]
        br, cr = b[ir], c[ir]
        b1, b2, c1, c2 = b[ip], b[ip + 1] / tp, c[ip], c[ip + 1] * tp
    else:
        lam, V = np.linalg.eig(A) if A.size else (np.zeros(0, complex), np.zeros((0, 0), complex))
        real = np.abs(lam.imag) <= 1e-12 * np.maximum(1.0, np.abs(lam))
        ir = np.flatnonzero(real)
        ir = ir[np.argsort(lam[ir].real, kind="stable")]
        ip = np.flatnonzero(~real & (lam.imag > 0))
        ip = ip[np.lexsort((lam[ip].real, lam[ip].imag))]
        nr, npair = ir.size, ip.size
        if nr + 2 * npair != A.shape[0]:  # unpaired complex eigenvalues: A is not real
            raise DataError("the model has (nearly) repeated poles; the modal parametrisation needs distinct poles")
        lr, ps, pw = lam[ir].real, lam[ip].real, lam[ip].imag
        # one column per real mode, two (real and imaginary parts) per pair
        T = np.empty((A.shape[0], nr + 2 * npair))
        T[:, :nr] = V[:, ir].real
        T[:, nr::2], T[:, nr + 1::2] = V[:, ip].real, V[:, ip].imag
        if T.size:
            if np.linalg.cond(T) > 1e12:
                raise DataError("the model has (nearly) repeated poles; the modal parametrisation needs distinct poles")
            Bm, Cm = np.linalg.solve(T, B)[:, 0], (C @ T)[0]
        else:
            Bm, Cm = np.zeros(0), np.zeros(0)
        br, cr = Bm[:nr], Cm[:nr]
        b1, b2, c1, c2 = Bm[nr::2], Bm[nr + 1::2], Cm[nr::2], Cm[nr + 1::2]
    nr, npair = ir.size, ip.size
    n = nr + 2 * npair
    # normalise B: scale each real mode so that b = 1, rotate-and-scale each pair so that b = [1, 0]
    # (the pair block commutes with multiplication by beta = b1 + i b2)
    beta = b1 + 1j * b2
    if not (br.all() and beta.all()):
        raise DataError("the model is not minimal (an uncontrollable mode)")
    cz = (c1 - 1j * c2) * beta
    theta = np.empty(2 * n + 1)           # poles (lambda..., (sigma, omega)...), C, D
    theta[:nr], theta[nr:n:2], theta[nr + 1:n:2] = lr, ps, pw
    theta[n:n + nr], theta[n + nr:2 * n:2], theta[n + nr + 1:2 * n:2] = cr * br, cz.real, -cz.imag
    theta[-1] = D[0, 0]
    return {"theta": theta, "n_real": int(nr), "n_pairs": int(npair), "dt": dt}


def _split(spec, theta):
    nr, npair = spec["n_real"], spec["n_pairs"]
    n = nr + 2 * npair
    o = nr + 2 * npair
    c = theta[o:o + n]
    return (theta[:nr], theta[nr:o:2], theta[nr + 1:o:2], c[:nr], c[nr::2][:npair], c[nr + 1::2][:npair],
            theta[o + n])


def _response(spec, theta, xi):
    """Frequency response ``P`` (K,) of the modal model and its Jacobian ``dP/dtheta`` (K, d), analytically
    (the transposed view of a C-ordered (d, K) array: one contiguous row per parameter).

    A real mode adds ``c / (xi - lambda)``, a pair ``(c1 s - c2 omega) / (s^2 + omega^2)`` with
    ``s = xi - sigma`` (``B = [1, 0]``).
    """
    lam, sg, om, cr, c1, c2, D = _split(spec, theta)
    nr, npair = lam.size, sg.size
    o = nr + 2 * npair
    # built as (parameters, K): every (mode, frequency) array and every row of Jt is contiguous,
    # which numpy loops over fast (a (K, modes) view strided across J would be K short loops);
    # the (modes, K) arrays are formed in place in Jt's rows, one scratch array besides (on many
    # frequencies every temporary is megabytes of fresh memory)
    Jt = np.empty((theta.size, xi.size), complex)
    q, dr = Jt[o:o + nr], Jt[:nr]           # dP/dc and dP/dlambda of the real modes
    np.subtract(xi, lam[:, None], out=q)
    np.divide(1.0, q, out=q)
    np.multiply(cr[:, None], q, out=dr)
    dr *= q                                 # c / (xi - lambda)^2
    ds, dw = Jt[nr:o:2], Jt[nr + 1:o:2]     # dP/dsigma, dP/domega of the pairs
    dc1, dc2 = Jt[o + nr:2 * o:2], Jt[o + nr + 1:2 * o:2]   # dP/dc1, dP/dc2
    s, iD = ds, dw                          # s = xi - sigma, 1 / (s^2 + omega^2) first
    np.subtract(xi, sg[:, None], out=s)
    np.multiply(s, s, out=iD)               # no complex powers: they are slow
    iD += (om * om)[:, None]
    np.divide(1.0, iD, out=iD)
    np.multiply(s, iD, out=dc1)
    np.multiply(-om[:, None], iD, out=dc2)
    NiD = c1[:, None] * dc1                 # (c1 s - c2 omega) / (s^2 + omega^2)
    NiD += np.multiply(c2[:, None], dc2, out=ds)          # s is made again below
    P = D + cr @ q + NiD.sum(axis=0)
    np.subtract(xi, sg[:, None], out=s)     # ds = (2 s NiD - c1) iD (over s)
    s *= NiD
    s *= 2.0
    s -= c1[:, None]
    s *= iD
    NiD *= (-2.0 * om)[:, None]             # dw = (-2 omega NiD - c2) iD (over iD)
    NiD -= c2[:, None]
    iD *= NiD
    Jt[-1] = 1.0
    return P, Jt.T


@functools.lru_cache(maxsize=64)
def _toeplitz_index(rows: int, cols: int, size: int) -> np.ndarray:
    k = np.arange(rows)[:, None] - np.arange(cols)[None, :]
    idx = np.where((k >= 0) & (k < size), k, size)
    idx.flags.writeable = False
    return idx


def _toeplitz(v: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """Lower-triangular Toeplitz matrix ``M[k, j] = v[k - j]``: ``conv(v, x)[:rows] = M @ x[:cols]``."""
    return np.concatenate([v, [0.0]])[_toeplitz_index(rows, cols, v.size)]


def _poly_jacobian(spec: dict[str, Any], theta: np.ndarray, kmax: int,
                   delta_Ts: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Numerator ``A(xi^-1) H(xi^-1)`` (powers ``0 .. kmax-1``), denominator ``A(xi^-1)`` (n + 1)
    and their analytic derivatives w.r.t. the modal parameters, (kmax, d) and (n + 1, d).

    From the modes (no matrix powers): ``h_0 = D``, ``h_k = Re(sum g mu^(k-1))`` with ``mu`` the
    pole (``sigma - i omega`` for a pair) and ``g`` its gain (``c`` or ``c1 - i c2``), in the fit's
    operator (delta: ``(mu - 1) / Ts``, ``g / Ts``). ``A`` is the product of the factors
    ``1 - lambda x`` and ``1 - 2 sigma x + (sigma^2 + omega^2) x^2`` (``x = xi^-1``); the derivative
    of ``A`` w.r.t. a factor's parameter is that factor's derivative times the product of the others.
    ``num = conv(A, h)``, so ``d num = conv(dA, h) + conv(A, dh)`` (Toeplitz products).
    """
    lam, sg, om, cr, c1, c2, D = _split(spec, theta)
    nr, npair = lam.size, sg.size
    n, d = nr + 2 * npair, theta.size
    f = 1.0 / delta_Ts if delta_Ts else 1.0  # d(operator pole) / d(pole), likewise for the gains
    mu = np.concatenate([lam, sg - 1j * om])         # complex (the dtype of the pairs' part)
    g = np.concatenate([cr, c1 - 1j * c2])
    if delta_Ts:
        mu, g = (mu - 1) * f, g * f
    # Markov parameters and their derivatives (rows k = 1 .. kmax-1)
    j = np.arange(max(kmax - 1, 0))
    Mp = mu[None, :] ** j[:, None]                   # mu^(k-1)
    h = np.empty(kmax)
    h[0] = D
    h[1:] = (Mp @ g).real
    gM = np.zeros_like(Mp)                           # d h / d pole: f g d mu^(k-1) / d mu
    gM[1:] = (f * j[1:, None]) * Mp[:-1] * g         # (no mu^-1: poles at 0)
    Dh = np.zeros((kmax, d))
    Dh[0, -1] = 1.0
    # a real mode: the real part; a pair (d mu/d omega = d g/d c2 = -i): the real and imaginary
    # parts, interleaved as (sigma, omega) and (c1, c2) are in theta (the complex array's float view)
    Dh[1:, :nr] = gM[:, :nr].real
    Dh[1:, nr:n] = gM[:, nr:].view(float)
    Dh[1:, n:n + nr] = f * Mp[:, :nr].real
    Dh[1:, n + nr:2 * n] = f * Mp[:, nr:].view(float)
    # denominator: the products of all factors but one (engines.poly.factor_products)
    st, omf = mu[nr:].real, -mu[nr:].imag
    lin = np.concatenate([-mu[:nr].real, -2 * st])
    quad = np.concatenate([np.zeros(nr), st ** 2 + omf ** 2])
    nf = nr + npair
    R = factor_products(lin, quad, n)   # column i: all factors but the i-th; the last: all
    a = R[:, -1].copy()
    Da = np.zeros((n + 1, d))
    Rp = R[:, nr:nf]
    Da[1:, :nr] = -f * R[:-1, :nr]
    Da[1:, nr:n:2] = -2 * f * Rp[:-1]
    Da[2:, nr:n:2] += 2 * f * st * Rp[:-2]
    Da[2:, nr + 1:n:2] = 2 * f * omf * Rp[:-2]
    Ta = _toeplitz(a, kmax, kmax)
    num = Ta @ h
    dnum = Ta @ Dh + _toeplitz(h, kmax, n + 1) @ Da
    return num, a, dnum, Da


def _unit_rows(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``M`` with rows scaled to a largest entry of 1 (zero rows kept) and the scales (the 2-norm
    would overflow on entries above 1e154)."""
    r = np.abs(M).max(axis=1, initial=0.0)
    r = np.where(r > 0, r, 1.0)
    return M / r[:, None], r


@blas_limited()   # small dense products: one BLAS thread (engines.threads)
def ls_covariance(pr: Any, model: LTIModel, abcd: tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike] | None = None
                  ) -> dict[str, Any] | None:
    """Gauss-approximation covariance of a SISO ``fit_ls`` result in modal parameters.

    Parameters
    ----------
    pr : engines.freqid._Problem
        The fit's problem (data, weights, operator, MFD orders).
    model : control.LTI
        The fitted model.
    abcd : tuple of array_like, optional
        A minimal real state-space realisation ``(A, B, C, D)`` of ``model`` (in s or z, sampling
        ``model.dt``), e.g. the fit's ``details["ss"]``: the modal form is taken from it, without
        converting ``model`` (slow, and lossy for a TransferFunction of high order).

    Returns
    -------
    spec : dict or None
        :func:`modal_parametrisation` of the model plus ``covariance`` (d, d), ``sigma2``,
        ``n_free`` and ``parameter_covariance`` (of the MFD coefficients; None above order 30 or
        where they or their covariance overflow); None when the fit is not SISO, has repeated
        poles, or has no residual degrees of freedom.
    """
    if not pr.siso:
        return None
    try:
        spec = modal_parametrisation(model) if abcd is None else _modal_from_abcd(*abcd, model.dt)
    except (DataError, ValueError, np.linalg.LinAlgError):
        return None
    theta = spec["theta"]
    dt = spec["dt"]
    w = pr.data.omega
    xi = np.exp(1j * w * dt) if dt else 1j * w

    P, dP = _response(spec, theta, xi)
    E = pr.werr(P[:, None, None]).ravel()  # the fit's weighted errors (K, 1, 1) like pr.G
    # SISO: the weighting is one complex factor per frequency and the weighted error is linear in
    # P, so its Jacobian is that factor times dP (one weighting call for all columns); formed in
    # place in dP's (parameters, K) rows
    JEt = np.ascontiguousarray(dP.T)         # (_response's own layout: no copy)
    JEt *= pr.werr(np.ones((pr.K, 1, 1)), minus=False)[:, 0, 0]
    # normal matrix of the real-stacked Jacobian [Re; Im] (real parameters), Re(JE^H JE): the
    # product of the rows' float view (re, im interleaved) with itself, no copy, half the work
    # of the complex product
    Jv = JEt.view(float)
    M = Jv @ Jv.T
    # parameters scaled to unit Jacobian columns: poles and residues in s at GHz are ~1e10, D ~1,
    # and unscaled normal equations (condition 1e300) would lose all but D to the rank cut-off
    sc = np.sqrt(M.diagonal())
    sc = np.where(sc > 0, sc, 1.0)
    M = M / (sc[:, None] * sc)
    n = spec["n_real"] + 2 * spec["n_pairs"]
    # structural zeros of the numerator, and of the denominator beyond the fit's order (the
    # delay chain's poles at 0 when d + b - 1 > a)
    zero = list(range(min(pr.d, n + 1))) + list(range(pr.d + pr.b, n + 1))
    mfd = pr.a <= n <= _MAX_MFD  # the covariance of the fit's own parameters too
    if zero or n > pr.a or mfd:
        kmax = max(zero + ([pr.d + pr.b - 1] if mfd else []) + [0]) + 1
        delta_Ts = pr.Ts if pr.domain == "delta" else None
        with np.errstate(all="ignore"):  # high powers of GHz poles overflow: checked below
            _, _, dnum, da = _poly_jacobian(spec, theta, kmax, delta_Ts)
    if zero or n > pr.a:
        Cj = np.concatenate([dnum[zero], da[pr.a + 1:]]) / sc
        if not np.all(np.isfinite(Cj)):
            return None
        # rows of unit size too: the null space is the same, the rank decision no longer depends
        # on the powers of the frequency scale in each constraint
        _, s, Vt = np.linalg.svd(_unit_rows(Cj)[0])
        rank = int(np.sum(s > 1e-9 * max(s.max(), 1e-300)))
        Nb = Vt[rank:].T
        M = Nb.T @ M @ Nb
    else:
        Nb = None
    n_free = M.shape[0]
    dof = 2 * E.size - n_free    # real residuals: real and imaginary parts
    if dof <= 0 or n_free == 0:
        return None
    sigma2 = float(np.vdot(E, E).real) / dof
    # pseudo-inverse of the (scaled) normal matrix, eigenvalues below 1e-12 of the largest dropped
    ev, V = np.linalg.eigh(M)
    keep = ev > 1e-12 * max(ev[-1], 1e-300)
    VN = V[:, keep] if Nb is None else Nb @ V[:, keep]             # back to all parameters
    W = VN * (np.sqrt(sigma2 / ev[keep]) / sc[:, None])           # and to their units: cov = W W^T
    cov = W @ W.T
    spec.update(covariance=cov, sigma2=sigma2, n_free=n_free, parameter_covariance=None)
    if mfd:
        # the same covariance in the fit's own parameters [b_d .. b_(d+b-1), a_1 .. a_na]
        T = np.concatenate([dnum[pr.d:pr.d + pr.b], da[1:pr.a + 1]])
        if np.isfinite(T).all():
            Tn, r = _unit_rows(T)  # scaled rows: no overflow in the products unless in the result
            TW = Tn @ W
            with np.errstate(over="ignore", invalid="ignore"):
                pc = (TW @ TW.T) * (r[:, None] * r)
            if np.isfinite(pc).all():
                spec["parameter_covariance"] = pc
    return spec


def _similarity_complement(A: np.ndarray, B: np.ndarray, C: np.ndarray, feed: bool) -> np.ndarray:
    """Orthonormal basis of the parameter directions (entries of A, B, C, (D) row by row) that
    are not changes of state coordinates ``T = I + E`` (``dA = E A - A E``, ``dB = E B``,
    ``dC = -C E``)."""
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    I = np.eye(n)
    # row-major vec: vec(E A) = (I kron A^T) vec(E), vec(A E) = (A kron I) vec(E), ...
    T = np.vstack([np.kron(I, A.T) - np.kron(A, I), np.kron(I, B.T), -np.kron(C, I)]
                  + ([np.zeros((p * m, n * n))] if feed else []))
    Qf, _ = np.linalg.qr(T, mode="complete")
    rank = np.linalg.matrix_rank(T)
    return Qf[:, rank:]


@blas_limited()
def mimo_ls_covariance(pr: Any, abcd: tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike], dt: Any
                       ) -> dict[str, Any] | None:
    """Gauss-approximation covariance of a multivariable ``fit_ls`` result in its state space.

    Parameters
    ----------
    pr : engines.freqid._Problem
        The fit's problem (data, weights).
    abcd : tuple of array_like
        The fitted model's real state space ``(A, B, C, D)`` (in s, or z with sampling ``dt``).
    dt : float or None
        The model's sampling time (0 or None: continuous time).

    Returns
    -------
    dict or None
        ``theta`` (entries of A, B, C, (D) row by row), ``covariance`` (rank ``n_free``: the
        similarity directions have zero variance), ``sigma2``, ``n_free``, ``n``, ``m``, ``p``,
        ``feedthrough``, ``dt``; None without residual degrees of freedom or for a static model.
    """
    A, B, C, D = (np.atleast_2d(np.asarray(x, float)) for x in abcd)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if n == 0:
        return None
    feed = bool(getattr(pr, "d", 0) == 0 and np.any(D != 0))   # d >= 1: no direct term by construction
    w = pr.data.omega
    xi = np.exp(1j * w * dt) if dt else 1j * w
    R = np.linalg.inv(xi[:, None, None] * np.eye(n) - A)          # (K, n, n) resolvents
    CR, RB = C @ R, R @ B                                           # (K, p, n), (K, n, m)
    P = CR @ B + D
    E = pr.werr(P).ravel()
    cols = [np.einsum("kpi,kjm->kpmij", CR, RB).reshape(pr.K, p, m, n * n),        # A
            np.einsum("kpi,jm->kpmij", CR, np.eye(m)).reshape(pr.K, p, m, n * m),   # B
            np.einsum("pi,kjm->kpmij", np.eye(p), RB).reshape(pr.K, p, m, p * n)]   # C
    if feed:
        cols.append(np.broadcast_to(np.eye(p * m).reshape(p, m, p * m), (pr.K, p, m, p * m)))
    dP = np.concatenate(cols, axis=3)
    d = dP.shape[3]
    JE = np.stack([pr.werr(dP[..., k], minus=False).ravel() for k in range(d)], axis=1)
    Jr = np.vstack([JE.real, JE.imag])
    Q = _similarity_complement(A, B, C, feed)
    Jq = Jr @ Q
    sc = np.linalg.norm(Jq, axis=0)
    sc = np.where(sc > 0, sc, 1.0)
    M = (Jq / sc).T @ (Jq / sc)
    ev, V = np.linalg.eigh(M)
    keep = ev > 1e-12 * max(ev[-1], 1e-300)
    n_free = int(np.sum(keep))
    dof = 2 * E.size - n_free
    if dof <= 0 or n_free == 0:
        return None
    sigma2 = float(np.vdot(E, E).real) / dof
    W = Q @ ((V[:, keep] * np.sqrt(sigma2 / ev[keep])) / sc[:, None])
    theta = np.concatenate([A.ravel(), B.ravel(), C.ravel()] + ([D.ravel()] if feed else []))
    return {"theta": theta, "covariance": W @ W.T,
            "sigma2": sigma2, "n_free": n_free, "n": n, "m": m, "p": p, "feedthrough": feed, "dt": dt}


def attach(est: Estimate, pr: Any) -> Estimate:
    """Give a SISO ``fit_ls`` estimate its covariance (in place; returns ``est``).

    ``details["modal"]``: the modal parameters, their covariance (what the bands use) and
    ``sigma2``; ``est.covariance``: the same in ``est.parameters`` when they are the unscaled
    MFD coefficients of a model of the fit's order (else None). The modal form comes from the
    fit's own real state space ``details["ss"]`` when it is minimal (of the model's order).
    """
    est.__dict__.pop("_pending", None)   # a deferred one (see defer) is computed now, from pr
    _complete(est, pr, est.model, est.details)
    return est


def defer(est: Estimate, pr: Any) -> Estimate:
    """:func:`attach` on first use of ``est.covariance`` or ``est.details`` (see
    :meth:`engines.estimate.Estimate.defer`); the model and details of now are used. Returns
    ``est``."""
    model, details = est.model, est.__dict__["_details"]
    est.defer(lambda e: _complete(e, pr, model, details))
    return est


def _complete(est, pr, model, details):
    if not pr.siso:
        abcd = details.get("ss")
        if not (isinstance(abcd, tuple) and len(abcd) == 4):
            from ..lti import as_ss
            S = as_ss(model)
            abcd = (S.A, S.B, S.C, S.D)
        spec = mimo_ls_covariance(pr, abcd, model.dt)
        if spec is not None:
            est.details["ss_covariance"] = spec
        return est
    abcd = details.get("ss")
    if not (isinstance(abcd, tuple) and len(abcd) == 4 and np.shape(abcd[0]) == (details.get("order"),) * 2):
        abcd = None
    spec = ls_covariance(pr, model, abcd)
    if spec is not None:
        est.details["modal"] = spec
        if not est.details.get("parameters_scaled") and spec["parameter_covariance"] is not None \
                and est.parameters is not None and spec["parameter_covariance"].shape[0] == est.parameters.size:
            est.covariance = spec["parameter_covariance"]
    return est
