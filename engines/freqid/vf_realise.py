"""Realisation of a partial-fraction fit (see :mod:`engines.freqid.vf`): the modal real state space
with the numerical rank of every residue matrix (Gilbert), and for MIMO noisy data the residue
ranks the data support (:func:`truncate_ranks`, :func:`refit_low_rank`).
"""
from __future__ import annotations

import functools
from typing import Any

import numpy as np
from scipy import linalg

from ..types import FloatArray
from .vf import Poles, Spec, _design, _ri, _sse

__all__: list[str] = []  # internal module: FREQID's public names live in engines.freqid


# ---------------------------------------------------------------------------------------------
# realisation
# ---------------------------------------------------------------------------------------------
def realise(poles: Poles, C: FloatArray, p: int, m: int, rd: int,
            rank_tol: float = 1e-11) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, list[int]]:
    """Minimal real modal state space (scaled variable) of ``sum_k R_k phi_k + D``.

    ``C`` is (E = p m, nn) with element e = i m + j. Each residue matrix is realised with its
    numerical rank (Gilbert's realisation: SVD ``R = U S V^H``), so the state dimension is the
    McMillan degree of the shared-pole model. Returns A, B, C, D and the list of ranks.
    """
    nr, nc = poles.real.size, poles.cplx.size
    Cm = C.reshape(p, m, -1)
    D = Cm[:, :, nr + 2 * nc] if rd == 0 else np.zeros((p, m))
    if p * m == 1:
        return _realise_siso(poles, C[0], D)
    As, Bs, Cs, ranks = [], [], [], []
    svmax = 0.0
    mats = []
    for k in range(nr):  # loop over modes (not frequencies)
        R = Cm[:, :, k]
        mats.append(("r", poles.real[k].real, R))
    for k in range(nc):
        R = Cm[:, :, nr + k] + 1j * Cm[:, :, nr + nc + k]
        mats.append(("c", poles.cplx[k], R))
    svds = [np.linalg.svd(R) for _, _, R in mats]
    if svds:
        svmax = max(float(s[1].max(initial=0.0)) for s in svds)
    for (kind, a, R), (U, s, Vh) in zip(mats, svds):
        r = int(np.sum(s > rank_tol * max(svmax, 1e-300))) if p * m > 1 else int(s[0] > 0)
        ranks.append(r)
        if r == 0:
            continue
        sq = np.sqrt(s[:r])
        Cc = U[:, :r] * sq
        Bc = sq[:, None] * Vh[:r]
        if kind == "r":
            As.append(a * np.eye(r))
            Bs.append(Bc.real)
            Cs.append(Cc.real)
        else:
            I = np.eye(r)
            As.append(np.block([[a.real * I, -a.imag * I], [a.imag * I, a.real * I]]))
            Bs.append(np.vstack([Bc.real, Bc.imag]))
            Cs.append(np.hstack([2 * Cc.real, -2 * Cc.imag]))
    if As:
        A = linalg.block_diag(*As)
        B = np.vstack(Bs)
        Cr = np.hstack(Cs)
    else:
        A, B, Cr = np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0))
    return A, B, Cr, D, ranks


def _realise_siso(poles, c, D):
    """:func:`realise` for one element, vectorised: the same states (Gilbert's realisation of
    the scalar residue ``r = |r| e^{i phi}``: ``b = sqrt|r|``, ``c = e^{i phi} sqrt|r|``), no SVD
    per pole."""
    nr, nc = poles.real.size, poles.cplx.size
    rr = c[:nr]
    rc = c[nr:nr + nc] + 1j * c[nr + nc:nr + 2 * nc]
    kr, kc = rr != 0, rc != 0
    ar, ac = poles.real.real, poles.cplx
    if not (kr.all() and kc.all()):   # poles without residue are not realised
        rr, ar, rc, ac = rr[kr], ar[kr], rc[kc], ac[kc]
    nr2, nc2 = rr.size, rc.size
    n = nr2 + 2 * nc2
    flat, j = _modal_index(nr2, nc2)   # built once per structure: A's flat positions, the pairs' rows
    A = np.zeros((n, n))
    A.flat[flat] = np.concatenate([ar, ac.real, ac.real, -ac.imag, ac.imag])   # one scatter
    B = np.zeros((n, 1))
    Cr = np.zeros((1, n))
    sr = np.sqrt(np.abs(rr))
    B[:nr2, 0] = sr
    Cr[0, :nr2] = np.sign(rr) * sr
    sq = np.sqrt(np.abs(rc))
    B[j, 0] = sq
    cc = rc / np.where(sq == 0, 1.0, sq)
    Cr[0, j] = 2 * cc.real
    Cr[0, j + 1] = -2 * cc.imag
    ranks = [int(v) for v in kr] + [int(v) for v in kc]
    return A, B, Cr, D, ranks


@functools.lru_cache(maxsize=64)   # bounded: one entry per pole structure met
def _modal_index(nr2, nc2):
    """_realise_siso's flat positions in A and the pairs' rows (n_real, n_pairs)."""
    n = nr2 + 2 * nc2
    i = np.arange(nr2)
    j = nr2 + 2 * np.arange(nc2)
    return np.concatenate([i * (n + 1), j * (n + 1), (j + 1) * (n + 1), j * n + j + 1, (j + 1) * n + j]), j


# ---------------------------------------------------------------------------------------------
# residue ranks the data support (MIMO)
# ---------------------------------------------------------------------------------------------
# a rank-one term of a residue matrix is kept when dropping it would raise J by more than this
# many times the local noise variance per real parameter of the term (see truncate_ranks):
# measured on the 3x3 wafer stepper with 1 % noise (engines.scenarios.wafer_stepper_frf),
# terms fitted to noise alone give 0.2-2.4, the spurious second directions of its rank-one
# modes 1.6-63 (they also absorb the bias of the pole estimates), the modes themselves 20-4000
RANK_KAPPA = 100.0


def _residue_matrices(poles, C, p, m):
    """Per pole (real ones, then upper pair members): (kind, pole, complex p x m residue matrix)."""
    nr, nc = poles.real.size, poles.cplx.size
    Cm = C.reshape(p, m, -1)
    out = [("r", poles.real[k], Cm[:, :, k].astype(complex)) for k in range(nr)]
    out += [("c", poles.cplx[k], Cm[:, :, nr + k] + 1j * Cm[:, :, nr + nc + k]) for k in range(nc)]
    return out


def truncate_ranks(spec: Spec, poles: Poles, C: FloatArray, p: int, m: int, npar: int,
                   kappa: float = RANK_KAPPA) -> tuple[FloatArray, Any, float, list[int], dict[str, Any]]:
    """Residue matrices truncated to the rank the data support; returns (C, P, J, ranks, info).

    Each residue matrix ``R_k = sum_i s_i u_i v_i^H`` (SVD) of the shared-pole fit is, with noise,
    of full rank ``min(p, m)`` although the system's are often rank one (one mode shape per
    mode), and the realisation's order (the McMillan degree) is the sum of the ranks. The rank-one
    term ``i`` of pole ``k`` is dropped when its weighted response energy
    ``dJ_ki = sum_w ||S .* (s_i u_i v_i^H phi_k(w))||_F^2`` (a complex pair counts both members)
    is below ``kappa`` times its number of real parameters ``q = 2 (p + m - 1)`` (``p + m - 1``
    for a real pole) times the noise variance per real residual *where the term lives*:
    ``s2_ki`` = the mean residual power per real residual, weighted over frequency by the
    term's own energy profile and corrected by ``2 K p m / (2 K p m - npar)`` for the fitted
    parameters (the weighted residuals are heteroscedastic: the inverse weight amplifies the
    noise at anti-resonances, away from the modes). A term fitted to noise alone has
    ``dJ ~ q s2_ki``. ``kappa`` = :data:`RANK_KAPPA` (100: ten times the noise in amplitude,
    see its comment for the measured spread). At least one term per pole is kept (a pole without
    residue is no pole); the feed-through is not changed, the poles neither (no refit).
    """
    K = spec.xi.size
    E = p * m
    Cw = C.copy()
    nr, nc = poles.real.size, poles.cplx.size
    P0 = _design(spec, poles)[0] @ C.T
    J = _sse(spec, P0)
    dof = max(2 * K * E - npar, 1)
    s2 = J / dof
    # residual power per frequency and real residual, corrected for the fitted parameters
    pw = np.sum(np.abs(spec.W * (spec.G - P0)) ** 2, axis=1) / (2 * E) * (2 * K * E / dof)
    mats = _residue_matrices(poles, C, p, m)
    ranks, dropped = [], 0
    W2 = (spec.W ** 2).reshape(K, p, m)
    for k, (kind, a, R) in enumerate(mats):   # loop over poles (not frequencies)
        U, s, Vh = np.linalg.svd(R)
        if kind == "r":
            phi = 1.0 / (spec.xi - a) * spec.delay
            q = p + m - 1
        else:
            # the pair's contribution: r/(xi - a) + conj(r)/(xi - conj(a)); per term its response
            u1 = spec.delay / (spec.xi - a)
            u2 = spec.delay / (spec.xi - np.conj(a))
            q = 2 * (p + m - 1)
        dJ = np.empty(s.size)
        s2k = np.empty(s.size)
        for i in range(s.size):   # loop over the (few) singular values
            T = s[i] * np.outer(U[:, i], Vh[i])
            if kind == "r":
                resp = phi[:, None, None] * T.real[None]
            else:
                resp = u1[:, None, None] * T[None] + u2[:, None, None] * np.conj(T)[None]
            prof = np.sum(W2 * np.abs(resp) ** 2, axis=(1, 2))   # where the term lives
            dJ[i] = float(prof.sum())
            # the noise variance where the term lives (weighted residuals are heteroscedastic:
            # the inverse weight amplifies the noise at anti-resonances, away from the modes)
            s2k[i] = float(prof @ pw) / max(dJ[i], 1e-300)
        keep = dJ > kappa * q * s2k
        keep[0] = True
        r = int(keep.sum())
        ranks.append(r)
        dropped += s.size - r
        Rt = (U[:, keep] * s[keep]) @ Vh[keep]
        Rt = Rt.reshape(-1)
        if kind == "r":
            Cw[:, k] = Rt.real
        else:
            j = k - nr
            Cw[:, nr + j] = Rt.real
            Cw[:, nr + nc + j] = Rt.imag
    P = _design(spec, poles)[0] @ Cw.T
    Jt = _sse(spec, P)
    return Cw, P, Jt, ranks, {"J_before": J, "noise_variance": s2, "dropped_terms": dropped,
                              "kappa": kappa}


def _solve_right_factors(spec, G3, W3, mats, A_list, feed):
    """Least-squares right factors B_k (m x r_k) of R_k = A_k B_k^T for fixed A_k, and D.

    Column j of the response is ``sum_k (u1_k A_k + u2_k conj A_k) Re b + i (u1_k A_k - u2_k
    conj A_k) Im b`` (complex pairs; ``b = B_k[j]``), ``phi_k A_k b`` for real poles: linear in
    the real unknowns, one small weighted LS per input column j.
    """
    K, p, m = G3.shape
    cols = []
    for (kind, a, _), A in zip(mats, A_list):   # loop over poles: the design's column blocks
        if kind == "r":
            cols.append(((spec.delay / (spec.xi - a))[:, None, None] * A.real[None]))
        else:
            u1 = (spec.delay / (spec.xi - a))[:, None, None]
            u2 = (spec.delay / (spec.xi - np.conj(a)))[:, None, None]
            cols += [u1 * A[None] + u2 * np.conj(A)[None], 1j * (u1 * A[None] - u2 * np.conj(A)[None])]
    if feed:
        cols.append(np.broadcast_to(np.eye(p), (K, p, p)).astype(complex))
    M = np.concatenate(cols, axis=2)            # (K, p, nu)
    out = []
    for j in range(m):   # loop over input columns (each a small LS)
        Mj = _ri((W3[:, :, j, None] * M).reshape(K * p, -1))
        yj = _ri((W3[:, :, j] * G3[:, :, j]).reshape(-1))
        sc = np.sqrt(np.sum(Mj * Mj, axis=0))
        sc[sc == 0] = 1.0
        out.append(np.linalg.lstsq(Mj / sc, yj, rcond=None)[0] / sc)
    X = np.array(out)                           # (m, nu)
    B_list, i = [], 0
    for (kind, _, _), A in zip(mats, A_list):
        r = A.shape[1]
        if kind == "r":
            B_list.append(X[:, i:i + r].astype(complex))
            i += r
        else:
            B_list.append(X[:, i:i + r] + 1j * X[:, i + r:i + 2 * r])
            i += 2 * r
    D = X[:, i:i + p].T if feed else None       # (p, m)
    return B_list, D


def refit_low_rank(spec: Spec, poles: Poles, C: FloatArray, p: int, m: int, ranks: list[int],
                   sweeps: int = 3) -> Any:
    """Alternating least squares for residues of fixed ranks: R_k = A_k B_k^T (A_k p x r_k).

    Starts from the truncated SVD of every residue matrix (``C`` as returned by
    :func:`truncate_ranks`), then alternates the linear LS for all B_k (fixed A_k) and for all
    A_k (fixed B_k, on the transposed problem); each half-step cannot raise J. Returns (C, P, J).
    """
    K = spec.xi.size
    G3 = spec.G.reshape(K, p, m)
    W3 = spec.W.reshape(K, p, m)
    nr, nc = poles.real.size, poles.cplx.size
    feed = spec.rd == 0
    mats = _residue_matrices(poles, C, p, m)
    A_list, B_list = [], []
    for (kind, a, R), r in zip(mats, ranks):
        U, s, Vh = np.linalg.svd(R)
        A_list.append(U[:, :r] * np.sqrt(s[:r]))
        B_list.append((np.sqrt(s[:r])[:, None] * Vh[:r]).T)

    def assemble(A_list, B_list, D):
        Cn = np.zeros_like(C)
        for k, ((kind, _, _), A, B) in enumerate(zip(mats, A_list, B_list)):
            R = (A @ B.T).reshape(-1)
            if kind == "r":
                Cn[:, k] = R.real
            else:
                Cn[:, nr + k - nr] = R.real
                Cn[:, nr + nc + k - nr] = R.imag
        if feed:
            Cn[:, -1] = (C[:, -1] if D is None else D.reshape(-1))
        P = _design(spec, poles)[0] @ Cn.T
        return Cn, P, _sse(spec, P)

    best = assemble(A_list, B_list, None)
    for _ in range(sweeps):   # bounded number of alternations
        B_list, D = _solve_right_factors(spec, G3, W3, mats, A_list, feed)
        At, Dt = _solve_right_factors(spec, G3.transpose(0, 2, 1), W3.transpose(0, 2, 1), mats,
                                      B_list, feed)
        A_list, D = At, (Dt.T if feed else None)
        cand = assemble(A_list, B_list, D)
        if not np.isfinite(cand[2]) or cand[2] >= best[2]:
            break
        best = cand
    return best
