"""Lagged-product sums behind the least-squares and PEM fits (see :mod:`engines.estimate.structures`,
"How the numbers are obtained"): chunked dot products of shifted slices, Gram matrices of lagged
signals filled by the recursion ``G[i, j] = G[i-1, j-1] + head - tail``, and the chunked QR (TSQR)
of the scaled regressor. The N x d regressor is never formed.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import linalg


def _sqdist(a, b):
    """``||a - b||^2`` for a 1-D array ``a`` and an array or scalar ``b``, in cache-sized chunks
    (no N-length temporary: large fresh arrays cost page faults)."""
    N = a.shape[0]
    buf = np.empty(min(N, _CHUNK))
    scalar = np.ndim(b) == 0
    out = 0.0
    for c0 in range(0, N, buf.size):  # loop over chunks
        c1 = min(c0 + buf.size, N)
        t = buf[: c1 - c0]
        np.subtract(a[c0:c1], b if scalar else b[c0:c1], out=t)
        out += float(np.dot(t, t))
    return out


# --------------------------------------------------------------------------------------------
# sums of lagged products (the normal equations without the regressor)
# --------------------------------------------------------------------------------------------
#: samples per chunk in the lagged-product sums: two slices of this length stay in L2 cache, and
#: OpenBLAS runs a dot product of fewer than 10000 elements on one thread (longer ones start
#: threads, which costs ~100x on a loaded 2-core machine)
_CHUNK = 8192


def _dots(a, b, offs_a, offs_b, lens):
    """``[sum_{k<n} a[oa + k] * b[ob + k] for oa, ob, n in zip(offs_a, offs_b, lens)]``.

    ``lens`` is one length for all or one per entry. Done chunk by chunk so that all shifted
    slices of one chunk are read from cache (and each BLAS call stays single-threaded).
    """
    K = len(offs_a)
    lens = [lens] * K if np.ndim(lens) == 0 else list(lens)
    out = np.zeros(K)
    for c0 in range(0, max(lens, default=0), _CHUNK):  # loop over chunks, not samples
        for k in range(K):  # loop over lags
            L = min(_CHUNK, lens[k] - c0)
            if L > 0:
                oa = offs_a[k] + c0
                ob = offs_b[k] + c0
                out[k] += np.dot(a[oa:oa + L], b[ob:ob + L])
    return out


def _sumsq(a):
    """``sum a^2`` of a 1-D array, chunked (single-threaded BLAS)."""
    return float(_dots(a, a, [0], [0], a.shape[0])[0])


def _block(a, La, na, b, Lb, nb, start, N, sym=False):
    """``G[i, j] = sum_t a(t - La - i) b(t - Lb - j)``, i < na, j < nb.

    The sum runs over ``t = start .. N-1`` (needs ``start >= La + na - 1, Lb + nb - 1``), or, with
    ``start=None``, over ``t = 0 .. N-1`` with the signals zero before the record.
    First row and column by dot products; the rest from the exact window-shift recursion
    ``G[i, j] = G[i-1, j-1] + a(start-La-i) b(start-Lb-j) - a(N-La-i) b(N-Lb-j)`` (the head term
    vanishes with zero pre-history). ``sym``: a is b with the same lags (G symmetric).
    """
    G = np.empty((na, nb))
    if na == 0 or nb == 0:
        return G
    js = np.arange(nb)
    i1 = np.arange(1, na)
    if start is None:
        t0 = np.maximum(La, Lb + js)  # first sample with both factors inside the record
        G[0] = _dots(a, b, (t0 - La).tolist(), (t0 - Lb - js).tolist(), (N - t0).tolist())
        if na > 1 and not sym:
            t0 = np.maximum(La + i1, Lb)
            G[1:, 0] = _dots(a, b, (t0 - La - i1).tolist(), (t0 - Lb).tolist(), (N - t0).tolist())
    else:
        M = N - start
        G[0] = _dots(a, b, [start - La] * nb, (start - Lb - js).tolist(), M)
        if na > 1 and not sym:
            G[1:, 0] = _dots(a, b, (start - La - i1).tolist(), [start - Lb] * (na - 1), M)
    if na > 1 and sym:
        G[1:, 0] = G[0, 1:na]
    if na > 1 and nb > 1:
        j1 = np.arange(1, nb)
        ta, tb = a[N - La - i1], b[N - Lb - j1]
        if start is None:
            ha, hb = np.zeros(na - 1), np.zeros(nb - 1)
        else:
            ha, hb = a[start - La - i1], b[start - Lb - j1]
        for r, i in enumerate(i1):  # loop over lags
            G[i, 1:] = G[i - 1, :-1] + ha[r] * hb - ta[r] * tb
    return G


def _gram(left, start, N, right=None):
    """Matrix of lagged-product sums between column blocks.

    Each block is ``(s, L, n)``: the columns ``s(t - L), ..., s(t - L - n + 1)``; sums run over
    ``t = start .. N-1`` and need ``start >= L + n - 1`` for every block, or with ``start=None``
    over the whole record with zero pre-history. With ``right=None`` the symmetric Gram matrix of
    ``left`` is returned.
    """
    sym = right is None
    right = left if sym else right
    ol = np.cumsum([0] + [blk[2] for blk in left])
    orr = np.cumsum([0] + [blk[2] for blk in right])
    G = np.zeros((ol[-1], orr[-1]))
    with np.errstate(over="ignore", invalid="ignore"):  # overflow shows as inf; callers check
        _fill_gram(G, left, right, ol, orr, sym, start, N)
    return G


def _fill_gram(G, left, right, ol, orr, sym, start, N):
    for p, (a, La, na) in enumerate(left):
        for q, (b, Lb, nb) in enumerate(right):
            if sym and q < p:
                continue
            blk = _block(a, La, na, b, Lb, nb, start, N, sym=sym and p == q)
            G[ol[p]:ol[p + 1], orr[q]:orr[q + 1]] = blk
            if sym and q != p:
                G[orr[q]:orr[q + 1], ol[p]:ol[p + 1]] = blk.T


def _tsqr_arx(zs, xs, na, nbs, nks, start, colnorm):
    """R factor of the scaled matrix [phi, z_1..z_p] by chunked QR (one chunk in memory at a time)."""
    N = zs[0].shape[0]
    cols = [(z, L, -1.0) for z in zs for L in range(1, na + 1)]
    cols += [(x, k + j, 1.0) for x, n, k in zip(xs, nbs, nks) for j in range(n)]
    cols += [(z, 0, 1.0) for z in zs]
    scale = np.concatenate([colnorm, [max(math.sqrt(_sumsq(z[start:])), 1e-300) for z in zs]])
    R = np.zeros((0, len(cols)))
    step = max(_CHUNK, 4 * len(cols))
    for c0 in range(start, N, step):  # chunks of rows
        c1 = min(c0 + step, N)
        P = np.empty((c1 - c0, len(cols)))
        for j, (s, L, sg) in enumerate(cols):  # loop over columns
            P[:, j] = sg * s[c0 - L:c1 - L]
        R = linalg.qr(np.vstack([R, P / scale]), mode="r")[0][: len(cols)]
    return R, scale
