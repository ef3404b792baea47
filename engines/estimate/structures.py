"""Open-loop estimators: what CLOSID and ORTTOOL delegated to Matlab's System Identification Toolbox.

Structures follow the SITB order conventions (DESIGN.md):

* ``A = 1 + a1 q^-1 + ... + a_na q^-na``
* ``B = b1 q^-nk + ... + b_nb q^-(nk+nb-1)``
* ``C = 1 + c1 q^-1 + ...``, ``D = 1 + d1 q^-1 + ...``, ``F = 1 + f1 q^-1 + ...``

and the general model ``A(q) z = B(q)/F(q) x + C(q)/D(q) e`` with ``e`` white:

========  ===========================  ==========================================
ARX       ``A z = B x + e``             linear least squares (normal equations)
FIR       ``z = B x + e``               linear least squares
ARMAX     ``A z = B x + C e``           prediction-error method (PEM)
OE        ``z = B/F x + e``             PEM
BJ        ``z = B/F x + C/D e``         PEM
N4SID     state space, innovation form  subspace (PO-MOESP) + least squares (engines.estimate.subspace)
========  ===========================  ==========================================

Each structure is a small frozen dataclass with ``.fit(x, z, Ts=1.0, progress=None) -> Estimate``;
``x`` is the input, ``z`` the output of the object to identify (for a plain open-loop fit u and y;
CLOSID passes its constructed signals). ``spectral`` gives a nonparametric frequency response.

How the numbers are obtained
----------------------------
* Least squares (ARX, FIR) never forms the N x d regressor: every entry of the normal equations is
  a sum of lagged products ``sum_t s_p(t - i) s_q(t - j)``. For each pair of signals only the first
  row and column are computed as dot products of shifted slices (in cache-sized chunks); the rest
  follows exactly from ``G[i, j] = G[i-1, j-1] + head - tail`` (one sample enters, one leaves the
  window). The scaled normal equations are solved by Cholesky when their condition number is below
  ``1e8`` (then the squared condition costs at most ~1e-8 relative accuracy); otherwise by a
  chunked QR of the scaled regressor (TSQR: QR of 8192-row blocks stacked onto the running R, never
  more than one block in memory), and DataError when the regressor's condition exceeds ``1e10``.
* PEM (ARMAX, OE, BJ) minimises ``sum eps(t)^2`` with zero initial conditions by Levenberg-Marquardt.
  Every column of the Jacobian is a delayed copy of one of five filtered signals (``lfilter``), so
  ``J^T J`` and ``J^T eps`` are computed with the same lagged-product sums (no N x d Jacobian,
  which is why this is a small LM of its own rather than ``scipy.optimize.least_squares``);
  Nielsen's damping update and a one-point quadratic line search along each accepted step (it
  stops the oscillation of Gauss-Newton on under-modelled noise). Steps that would make
  C, D or F unstable are rejected (the damping is raised); initial C, D, F are made stable by
  reflecting roots into the unit circle. Initialisation: ARX + one instrumental-variable step for
  ``B/F``; Hannan-Rissanen (long AR, then least squares with the estimated innovations) for
  ``C`` and ``D``. Covariance ``lambda (J^T J)^-1`` at the optimum, ``lambda = V / (N - d)``.
"""
from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
from scipy import linalg, signal

from ..checks import MAX_SAMPLES, as_callable, as_choice, as_float, as_int, as_real_array
from ..data import DataError, TimeData
from ..poly import is_stable_poly
from ..lti import is_stable_discrete, lsim, tf_q
from ..types import ArrayLike, FloatArray, JSONDict, Progress, Structure

__all__ = ["Estimate", "ARX", "ARMAX", "OE", "BJ", "FIR", "N4SID", "spectral", "nrmse_fit", "structure_from_dict"]


@dataclass
class Estimate:
    """Result of every estimation in identboard.

    Attributes
    ----------
    model : control.LTI or control.FrequencyResponseData
        The identified model (for CLOSID methods: the plant).
    method : str
        Short name of the method, e.g. ``"ARX"`` or ``"closid.indirect"``.
    settings : dict
        Orders and options the method was called with (JSON-serialisable values).
    parameters : ndarray or None
        Estimated parameter vector (SITB order: a, b, c, d, f).
    covariance : ndarray or None
        Covariance matrix of ``parameters``.
    loss : float or None
        Value of the criterion at the estimate (mean squared prediction error for PEM).
    fit : float or None
        NRMSE fit (%) of the simulated output to the measured output.
    details : dict
        Intermediate objects (polynomials, constructed signals, identified closed-loop object...).
    data_name : str
        Name of the data set the estimate came from.

    Notes
    -----
    An engine may leave part of ``covariance`` and ``details`` to be computed on first use
    (:meth:`defer`: FREQID's Gauss-approximation covariance costs as much as a small fit and
    scripts fitting many models often never read it); reading either attribute, ``repr``,
    comparison, ``dataclasses.replace``, copies, pickles and session files all see the complete
    values.
    """

    model: Any
    method: str
    settings: dict = field(default_factory=dict)
    parameters: np.ndarray | None = None
    covariance: np.ndarray | None = None
    loss: float | None = None
    fit: float | None = None
    details: dict = field(default_factory=dict)
    data_name: str = ""

    @property
    def std(self) -> FloatArray | None:
        """Standard deviations of the parameters (None without covariance)."""
        if self.covariance is None:
            return None
        return np.sqrt(np.clip(np.diag(self.covariance), 0, None))

    def defer(self, complete: Callable[[Estimate], None]) -> None:
        """Have ``complete(self)`` fill in ``covariance`` and/or ``details`` entries when either is
        first read (once; it reads and sets them like any caller)."""
        # one lock per estimate (not a field: no pickle, copy, replace or comparison sees it), set
        # before the pending function so a reader that sees the one finds the other
        self.__dict__["_lock"] = threading.RLock()
        self.__dict__["_pending"] = complete

    def complete(self) -> Estimate:
        """Compute what :meth:`defer` left for later now (nothing if nothing is pending); returns
        the estimate. For callers that want the cost in a known place, e.g. a worker thread."""
        self._complete()
        return self

    def __getstate__(self) -> dict:
        # pickling and copying see the complete values (a pending function need not pickle)
        self._complete()
        return {k: v for k, v in self.__dict__.items() if k not in ("_pending", "_lock")}

    def _complete(self) -> None:
        if self.__dict__.get("_pending") is None:
            return
        with self.__dict__["_lock"]:   # two threads reading it: one computes, the other waits
            complete = self.__dict__.get("_pending")
            if complete is None or complete is _RUNNING:   # done, or read from inside complete
                return
            self.__dict__["_pending"] = _RUNNING
            try:
                complete(self)
            finally:
                del self.__dict__["_pending"]


_RUNNING = object()


def _deferred_field(name: str) -> property:
    """A dataclass field read through :meth:`Estimate._complete` (the value lives in __dict__)."""
    key = "_" + name

    def get(self: Estimate) -> Any:
        self._complete()
        return self.__dict__[key]

    def put(self: Estimate, value: Any) -> None:
        self.__dict__[key] = value
    return property(get, put, doc=f"See the class docstring ({name}).")


# after the dataclass has made __init__, __eq__ and __repr__, which go through the attributes
Estimate.covariance = _deferred_field("covariance")  # type: ignore[assignment]
Estimate.details = _deferred_field("details")  # type: ignore[assignment]


def nrmse_fit(z: ArrayLike, zhat: ArrayLike) -> float:
    """NRMSE fit in percent: ``100 (1 - ||z - zhat|| / ||z - mean(z)||)``.

    Examples
    --------
    >>> nrmse_fit([0.0, 2.0], [0.5, 1.5])
    50.0
    """
    z = np.asarray(z, float)
    zhat = np.asarray(zhat, float)
    if z.ndim == 1 and zhat.shape == z.shape:
        num = math.sqrt(_sqdist(z, zhat))
        den = math.sqrt(_sqdist(z, z.mean()))
    else:
        num = float(np.linalg.norm(z - zhat))
        den = float(np.linalg.norm(z - z.mean(axis=0)))
    if den == 0:
        return 0.0 if num > 0 else 100.0
    return float(100.0 * (1.0 - num / den))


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
# argument handling shared by the structures
# --------------------------------------------------------------------------------------------
def _signals(x: ArrayLike | TimeData, z: ArrayLike | None, Ts: float, multi_input: bool = False,
             multi_output: bool = False) -> tuple[FloatArray, FloatArray, float, str]:
    """Accept (x, z) arrays or a TimeData as x; return x (N,) or (N, m), z (N,), Ts and the data name."""
    name = ""
    if isinstance(x, TimeData):
        if z is not None:
            raise DataError("give either a TimeData as x, or the arrays x and z, not both")
        data = x
        x, z, Ts, name = data.u, data.y, data.Ts, data.name
    x = _real_signal("x", x)
    z = _real_signal("z", z)
    if x.ndim == 2 and x.shape[1] == 1:
        x = x[:, 0]
    if z.ndim == 2 and z.shape[1] == 1:
        z = z[:, 0]
    if z.ndim != 1 and not multi_output:
        raise DataError(f"z must be a single output signal here, got shape {z.shape}")
    if z.ndim == 2 and z.shape[1] == 0:
        raise DataError(f"z has no channels (shape {z.shape})")
    if x.ndim != 1 and not multi_input:
        raise DataError(f"x must be a single input signal (SISO) for this structure, got shape {x.shape}")
    if x.ndim == 2 and x.shape[1] == 0:
        raise DataError(f"x has no channels (shape {x.shape})")
    if x.shape[0] != z.shape[0]:
        raise DataError(f"x has {x.shape[0]} samples but z has {z.shape[0]}; they must have equal length")
    if z.shape[0] < 2:
        raise DataError(f"at least 2 samples are needed, got {z.shape[0]}")
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    return x, z, Ts, name


def _real_signal(name: str, v: ArrayLike | None) -> FloatArray:
    """``as_real_array(name, v, ndim=(1, 2))`` without its copy for the common valid case.

    A float64 array whose sum is finite contains no NaN/inf (they propagate into the sum), so it
    is used as it is (the engines never write into their inputs); anything else, including a sum
    that overflows, goes through the full check and its message.
    """
    # the size test comes first: summing (or copying) an absurdly large array is work before the check
    if (isinstance(v, np.ndarray) and v.dtype == np.float64 and v.ndim in (1, 2) and 0 < v.size <= MAX_SAMPLES
            and np.isfinite(np.add.reduce(v, axis=None))):
        return v
    return as_real_array(name, v, ndim=(1, 2))


def _check_orders_vs_N(N, n_par, start, what):
    if N - start <= n_par:
        raise DataError(f"{what}: {n_par} parameters need more than {n_par + start} samples, got N = {N}; "
                        "lower the orders or give more data")


def _order_seq(name, value, minimum):
    """An order given as an int or as a sequence of ints (one per input)."""
    if isinstance(value, np.ndarray) and value.ndim == 0:  # np.array(2) is one order, not a sequence
        return as_int(name, value.item(), minimum)
    if isinstance(value, (list, tuple, np.ndarray)):
        vals = tuple(as_int(f"{name}[{i}]", v, minimum) for i, v in enumerate(value))
        if not vals:
            raise DataError(f"{name} must be an integer or a non-empty sequence of integers (one per input)")
        return vals
    return as_int(name, value, minimum)


def _per_input(name, value, m):
    if isinstance(value, tuple):
        if len(value) != m:
            raise DataError(f"{name} has {len(value)} entries but the data have {m} input(s); give one per input")
        return list(value)
    return [value] * m


def _jsonable(v):
    return list(v) if isinstance(v, tuple) else v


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


# --------------------------------------------------------------------------------------------
# linear least squares: ARX / FIR core
# --------------------------------------------------------------------------------------------
#: condition number of the scaled normal equations up to which Cholesky is trusted
_COND_CHOL = 1e8
#: condition number of the scaled regressor above which the regression is called singular
_COND_MAX = 1e10


def _arx_blocks(zs, xs, na, nbs, nks):
    """Blocks of every output (lags 0..na) and input (lags nk..nk+nb-1) and the first equation."""
    blocks = [(z, 0, na + 1) for z in zs] + [(x, k, n) for x, n, k in zip(xs, nbs, nks) if n > 0]
    start = max([na] + [k + n - 1 for n, k in zip(nbs, nks) if n > 0])
    return blocks, start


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


def _ls_solve(G, r, what, tsqr=None):
    """Solve the normal equations ``G theta = r`` (r: d x p); returns theta, G^-1, E^T E or None.

    Scaled to unit diagonal; Cholesky when well conditioned, otherwise ``tsqr()`` (a callable
    returning the R factor of the scaled regressor with the p output columns last and the scales)
    when given; then the residual cross-products ``E^T E`` come with it.
    """
    d = G.shape[0]
    if not (np.all(np.isfinite(G)) and np.all(np.isfinite(r))):
        raise DataError(f"{what}: the sums of products overflow; the data are too large, scale them")
    dg = np.diag(G)
    if np.any(dg <= 0):
        raise DataError(f"{what}: the regression is singular (a regressor is identically zero; "
                        "the input may be zero or the orders too high)")
    s = np.sqrt(dg)
    Gs = G / np.outer(s, s)
    w = linalg.eigvalsh(Gs)
    if w[0] > 0 and w[-1] / w[0] <= _COND_CHOL:
        cf = linalg.cho_factor(Gs)
        theta = linalg.cho_solve(cf, r / s[:, None]) / s[:, None]
        Ginv = linalg.cho_solve(cf, np.eye(d)) / np.outer(s, s)
        return theta, Ginv, None
    if tsqr is None:
        raise DataError(f"{what}: the regression is singular or nearly so (condition of the normal "
                        f"equations {w[-1] / max(w[0], 1e-300):.3g}); the data are not exciting enough "
                        "for these orders: lower them or use a richer input")
    R, scale = tsqr()
    R11 = R[:d, :d]
    sv = linalg.svdvals(R11)
    if sv[-1] <= sv[0] / _COND_MAX:
        raise DataError(f"{what}: the regression is singular (condition > {_COND_MAX:.0e}); the data are not "
                        "exciting enough for these orders: lower them or use a richer input")
    theta_s = linalg.solve_triangular(R11, R[:d, d:])
    Ri = linalg.solve_triangular(R11, np.eye(d))
    sc, so = scale[:d], scale[d:]
    R22 = R[d:, d:] * so
    return theta_s * so / sc[:, None], (Ri @ Ri.T) / np.outer(sc, sc), R22.T @ R22


def _arx_core(z, xs, na, nbs, nks, what="ARX"):
    """Least-squares ARX ``A z = B x + e`` with several inputs and (for 2-D z) several outputs.

    Common regressor ``phi = [-z_1(t-1..na), ..., -z_p(t-1..na), x_1(t-nk_1..), ...]`` for every
    output. Returns theta (d,) or (d, p), G^-1 = (Phi^T Phi)^-1, the residual sum of squares (float)
    or the p x p cross-products E^T E, the number of equations and the solver used.
    """
    zs = [z] if z.ndim == 1 else [z[:, i] for i in range(z.shape[1])]
    p = len(zs)
    N = zs[0].shape[0]
    blocks, start = _arx_blocks(zs, xs, na, nbs, nks)
    d = p * na + sum(nbs)
    _check_orders_vs_N(N, d, start, what)
    M = _gram(blocks, start, N)
    # indices in M: output i has its lag 0 at i (na + 1); regressors are everything else
    out_idx = np.arange(p) * (na + 1)
    reg_idx = np.concatenate([i * (na + 1) + np.arange(1, na + 1) for i in range(p)] +
                             [p * (na + 1) + np.arange(sum(nbs))]).astype(int)
    sign = np.concatenate([-np.ones(p * na), np.ones(sum(nbs))])
    G = M[np.ix_(reg_idx, reg_idx)] * np.outer(sign, sign)
    r = M[np.ix_(reg_idx, out_idx)] * sign[:, None]
    ZZ = M[np.ix_(out_idx, out_idx)]
    colnorm = np.sqrt(np.clip(np.diag(G), 1e-300, None))
    theta, Ginv, EE = _ls_solve(G, r, what, lambda: _tsqr_arx(zs, xs, na, nbs, nks, start, colnorm))
    solver = "tsqr" if EE is not None else "cholesky"
    if EE is None:
        # E^T E = Z^T Z - theta^T r at the LS solution has absolute error ~ eps z^T z: recompute it
        # from the residuals (FIR filtering) when that error would matter
        EE = ZZ - theta.T @ r
        EE = (EE + EE.T) / 2
        if np.any(np.diag(EE) < 1e-6 * np.diag(ZZ)):
            res = []
            for i in range(p):
                e = zs[i].copy()
                for j in range(p):
                    e += np.convolve(zs[j], np.r_[0.0, theta[j * na:(j + 1) * na, i]])[:N]
                o = p * na
                for x, n, k in zip(xs, nbs, nks):
                    if n:
                        e -= np.convolve(x, np.r_[np.zeros(k), theta[o:o + n, i]])[:N]
                    o += n
                res.append(e[start:])
            EE = np.array([[float(_dots(a, b, [0], [0], N - start)[0]) for b in res] for a in res])
    if z.ndim == 1:
        return theta[:, 0], Ginv, float(max(EE[0, 0], 0.0)), N - start, solver
    return theta, Ginv, EE, N - start, solver


def _stable_poly(a):
    return is_stable_poly(np.asarray(a, float))


def _reflect(p, rmax=0.999):
    """Monic polynomial with roots outside (or near) the unit circle reflected to radius <= rmax."""
    p = np.asarray(p, float)
    if p.size <= 1 or _stable_poly(p) and np.all(np.abs(np.roots(p)) <= rmax):
        return p
    r = np.roots(p)
    r = np.where(np.abs(r) > 1, 1 / np.conj(r), r)
    big = np.abs(r) > rmax
    r[big] = rmax * r[big] / np.abs(r[big])
    return np.real(np.poly(r))


def _simulate(Bs, A, xs):
    """Noise-free output sum_i B_i/A x_i (None when A is unstable)."""
    if not _stable_poly(A):
        return None
    out = signal.lfilter(Bs[0], A, xs[0])
    for B, x in zip(Bs[1:], xs[1:]):
        out += signal.lfilter(B, A, x)
    return out


def _tf_miso(Bs, den, Ts):
    """1 x m transfer function B_i / den from ascending q^-1 arrays (padded to equal length)."""
    if len(Bs) == 1:
        return tf_q(Bs[0], den, Ts)
    nums, dens = [], []
    for B in Bs:
        n = max(len(B), len(den))
        nums.append(np.pad(np.asarray(B, float), (0, n - len(B))))
        dens.append(np.pad(np.asarray(den, float), (0, n - len(den))))
    return control.tf([nums], [dens], Ts)


def _progress(progress):
    cb = as_callable("progress", progress)
    return cb if cb is not None else (lambda f, msg: None)


# --------------------------------------------------------------------------------------------
# ARX and FIR
# --------------------------------------------------------------------------------------------
def _trivial():
    return {"C": np.ones(1), "D": np.ones(1), "F": np.ones(1)}


@dataclass(frozen=True)
class ARX:
    """ARX structure ``A(q) z = B(q) x + e`` estimated by linear least squares.

    Parameters
    ----------
    na : int
        Number of poles (degree of A).
    nb : int or sequence of int
        Number of B coefficients (one entry per input for several inputs; an int is used for
        every input).
    nk : int or sequence of int
        Input delay in samples (one entry per input for several inputs).

    Notes
    -----
    The equations run over ``t = max(na, nk + nb - 1) .. N-1`` (no assumption on the data before
    the record). Normal equations from lagged-product sums (module docstring); covariance
    ``lambda (Phi^T Phi)^-1`` with ``lambda = SSR / (N_eq - d)``. With several inputs ``x`` is
    ``(N, m)``; ``parameters`` are ``a, b_1, ..., b_m`` and ``details["B"]`` has one row per input.

    With several outputs (``z`` of shape ``(N, p)``) the model is the left matrix fraction
    ``A(q) z = B(q) x + e`` with ``A = I + A_1 q^-1 + ... + A_na q^-na`` (full p x p matrices,
    degree ``na`` for every entry) and ``B_ij`` of ``nb_j`` coefficients from delay ``nk_j``. All
    outputs share one regressor, so one factorisation solves all rows. ``parameters`` are stacked
    per output row ``i``: ``A_i1(1..na), ..., A_ip(1..na), B_i1, ..., B_im``; ``covariance`` is
    ``Lambda kron (Phi^T Phi)^-1`` with ``Lambda`` (``details["lambda"]``) the p x p innovation
    covariance; ``model`` and ``noise_model`` (``A^-1``) are state-space (observer form);
    ``details["A"]`` is (p, p, na+1), ``details["B"]`` (p, m, max nk+nb); ``fit`` is the mean of
    ``details["fit_per_output"]``.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> u = np.random.default_rng(0).standard_normal(500)
    >>> y = lfilter([0, 0.5], [1, -0.8], u)
    >>> est = ARX(1, 1, 1).fit(u, y)
    >>> np.round(est.parameters, 6)
    array([-0.8,  0.5])
    """

    na: int
    nb: Any
    nk: Any = 1

    def __post_init__(self):
        object.__setattr__(self, "na", as_int("na", self.na, 0))
        object.__setattr__(self, "nb", _order_seq("nb", self.nb, 0))
        object.__setattr__(self, "nk", _order_seq("nk", self.nk, 0))
        nbs = self.nb if isinstance(self.nb, tuple) else (self.nb,)
        if isinstance(self.nb, tuple) and isinstance(self.nk, tuple) and len(self.nb) != len(self.nk):
            raise DataError(f"nb has {len(self.nb)} entries but nk has {len(self.nk)}; give one per input")
        if self.na + sum(nbs) == 0:
            raise DataError("ARX needs na + nb >= 1")

    @property
    def n_params(self) -> int:
        return self.na + (sum(self.nb) if isinstance(self.nb, tuple) else self.nb)

    def settings(self) -> JSONDict:
        return {"structure": "ARX", "na": self.na, "nb": _jsonable(self.nb), "nk": _jsonable(self.nk)}

    def fit(self, x: ArrayLike | TimeData, z: ArrayLike | None = None, Ts: float = 1.0,
            progress: Progress = None) -> Estimate:
        """Estimate the model from input ``x`` (N,) or (N, m) and output ``z`` (N,) or (N, p).

        Parameters
        ----------
        x : array_like or TimeData
            Input samples, or a TimeData (then ``z`` must be None and Ts is taken from it).
        z : array_like
            Output samples.
        Ts : float
            Sampling period (> 0).
        progress : callable, optional
            ``progress(fraction, message)``.

        Returns
        -------
        Estimate
        """
        report = _progress(progress)
        x, z, Ts, name = _signals(x, z, Ts, multi_input=True, multi_output=True)
        xs = [x] if x.ndim == 1 else [x[:, i] for i in range(x.shape[1])]
        m = len(xs)
        nbs = _per_input("nb", self.nb, m)
        nks = _per_input("nk", self.nk, m)
        na = self.na
        report(0.0, "ARX: normal equations")
        if z.ndim == 2:
            est = self._fit_mimo(xs, z, Ts, name, nbs, nks)
            report(1.0, "ARX: done")
            return est
        theta, Ginv, ssr, neq, solver = _arx_core(z, xs, na, nbs, nks, "ARX")
        d = theta.size
        lam = ssr / max(neq - d, 1)
        A = np.concatenate([[1.0], theta[:na]])
        Bs, o = [], na
        for n, k in zip(nbs, nks):
            Bs.append(np.concatenate([np.zeros(k if n else max(k, 1)), theta[o:o + n]]))
            o += n
        model = _tf_miso(Bs, A, Ts)
        zsim = _simulate(Bs, A, xs)
        if m == 1:
            Bd = Bs[0]
        else:
            L = max(len(B) for B in Bs)
            Bd = np.array([np.pad(B, (0, L - len(B))) for B in Bs])
        report(1.0, "ARX: done")
        return Estimate(
            model=model, method="ARX", settings=self.settings(), parameters=theta, covariance=lam * Ginv,
            loss=ssr / neq, fit=None if zsim is None else nrmse_fit(z, zsim),
            details={"A": A, "B": Bd, **_trivial(), "noise_model": tf_q([1.0], A, Ts), "lambda": lam,
                     "solver": solver},
            data_name=name,
        )


    def _fit_mimo(self, xs, Z, Ts, name, nbs, nks):
        """p outputs: one least-squares problem with a common regressor, solved for all outputs."""
        na, p, m = self.na, Z.shape[1], len(xs)
        theta, Ginv, EE, neq, solver = _arx_core(Z, xs, na, nbs, nks, "ARX")
        d = theta.shape[0]
        Lam = EE / max(neq - d, 1)
        Apm = np.zeros((p, p, na + 1))
        Apm[:, :, 0] = np.eye(p)
        for j in range(p):
            Apm[:, j, 1:] = theta[j * na:(j + 1) * na].T
        Lb = max([1] + [k + n for n, k in zip(nbs, nks) if n])
        Bpm = np.zeros((p, m, Lb))
        o = p * na
        for i, (n, k) in enumerate(zip(nbs, nks)):
            Bpm[:, i, k:k + n] = theta[o:o + n].T
            o += n
        model = _left_mfd_ss(Apm, Bpm, Ts)
        noise = _left_mfd_ss(Apm, np.eye(p)[:, :, None], Ts)
        fits = None
        if model.nstates == 0 or is_stable_discrete(np.linalg.eigvals(model.A)):
            Zs = lsim(model, np.column_stack(xs))
            fits = [nrmse_fit(Z[:, i], Zs[:, i]) for i in range(p)]
        return Estimate(
            model=model, method="ARX", settings=self.settings(), parameters=theta.T.ravel(),
            covariance=np.kron(Lam, Ginv), loss=float(np.trace(EE)) / (neq * p),
            fit=None if fits is None else float(np.mean(fits)),
            details={"A": Apm, "B": Bpm, **_trivial(), "noise_model": noise, "lambda": Lam,
                     "solver": solver, "fit_per_output": fits},
            data_name=name,
        )


def _left_mfd_ss(Apm, Bpm, Ts):
    """State space (observer form) of ``A(q)^-1 B(q)`` for polynomial matrices in q^-1.

    ``Apm`` (p, p, na+1) with ``A_0 = I``, ``Bpm`` (p, m, nb+1); states ``p * n``, ``n`` the
    largest degree; ``y = x_1 + B_0 u``, ``x_i(t+1) = x_{i+1}(t) - A_i y(t) + B_i u(t)``.
    """
    p, m = Apm.shape[0], Bpm.shape[1]
    n = max(Apm.shape[2], Bpm.shape[2]) - 1
    Ak = np.zeros((n + 1, p, p))
    Bk = np.zeros((n + 1, p, m))
    Ak[:Apm.shape[2]] = np.moveaxis(Apm, 2, 0)
    Bk[:Bpm.shape[2]] = np.moveaxis(Bpm, 2, 0)
    D = Bk[0]
    if n == 0:
        return control.ss(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)), D, Ts)
    A = np.zeros((p * n, p * n))
    B = np.zeros((p * n, m))
    for i in range(n):  # loop over degrees
        A[i * p:(i + 1) * p, :p] = -Ak[i + 1]
        if i + 1 < n:
            A[i * p:(i + 1) * p, (i + 1) * p:(i + 2) * p] = np.eye(p)
        B[i * p:(i + 1) * p] = Bk[i + 1] - Ak[i + 1] @ D
    C = np.zeros((p, p * n))
    C[:, :p] = np.eye(p)
    return control.ss(A, B, C, D, Ts)


@dataclass(frozen=True)
class FIR:
    """FIR structure ``z = B(q) x + e`` (``B = b0 q^-nk + ... + b_{nb-1} q^-(nk+nb-1)``).

    Least squares as :class:`ARX` with ``na = 0``; ``nb`` and ``nk`` may be sequences (several inputs).

    Examples
    --------
    >>> import numpy as np
    >>> u = np.random.default_rng(1).standard_normal(300)
    >>> y = np.convolve(u, [0.0, 1.0, 0.5])[:300]
    >>> np.round(FIR(3, 0).fit(u, y).parameters, 8)
    array([0. , 1. , 0.5])
    """

    nb: Any
    nk: Any = 0

    def __post_init__(self):
        object.__setattr__(self, "nb", _order_seq("nb", self.nb, 1))
        object.__setattr__(self, "nk", _order_seq("nk", self.nk, 0))

    @property
    def n_params(self) -> int:
        return sum(self.nb) if isinstance(self.nb, tuple) else self.nb

    def settings(self) -> JSONDict:
        return {"structure": "FIR", "nb": _jsonable(self.nb), "nk": _jsonable(self.nk)}

    def fit(self, x: ArrayLike | TimeData, z: ArrayLike | None = None, Ts: float = 1.0,
            progress: Progress = None) -> Estimate:
        """Estimate the FIR model; arguments as :meth:`ARX.fit`."""
        est = ARX(0, self.nb, self.nk).fit(x, z, Ts, progress)
        est.method = "FIR"
        est.settings = self.settings()
        p = est.model.noutputs
        est.details["noise_model"] = (tf_q([1.0], [1.0], est.model.dt) if p == 1 else
                                      control.ss(np.zeros((0, 0)), np.zeros((0, p)), np.zeros((p, 0)),
                                                 np.eye(p), est.model.dt))
        return est


# --------------------------------------------------------------------------------------------
# prediction-error method for the general model  A z = B/F x + C/D e
# --------------------------------------------------------------------------------------------
class _PEM:
    """Residual, Jacobian products and Levenberg-Marquardt for ``A z = B/F x + C/D e`` (SISO).

    ``eps = D/C (A z - B/F x)`` with zero initial conditions, summed over all N samples. Parameter
    order: a, b, c, d, f (SITB). Jacobian columns (each a delayed copy of one filtered signal):
    ``d eps/d a_k = D/C z(t-k)``, ``d eps/d b_k = -D/(CF) x(t-nk-k+1)``, ``d eps/d c_k = -1/C eps(t-k)``,
    ``d eps/d d_k = 1/C v(t-k)`` with ``v = A z - B/F x``, ``d eps/d f_k = D/(CF) w(t-k)`` with ``w = B/F x``.
    """

    def __init__(self, x, z, na, nb, nc, nd, nf, nk):
        self.x, self.z = x, z
        self.n = (na, nb, nc, nd, nf)
        self.nk = nk
        self.N = z.shape[0]
        self.d = na + nb + nc + nd + nf
        self.zz = _sumsq(z)

    def polys(self, theta):
        na, nb, nc, nd, nf = self.n
        o = np.cumsum([0, na, nb, nc, nd, nf])
        one = np.ones(1)
        A = np.concatenate([one, theta[o[0]:o[1]]])
        # nb = 0 (ARMA): B is the zero polynomial, kept non-empty as in ARX (lfilter, tf_q need a coefficient)
        B = np.concatenate([np.zeros(self.nk if nb else max(self.nk, 1)), theta[o[1]:o[2]]])
        C = np.concatenate([one, theta[o[2]:o[3]]])
        D = np.concatenate([one, theta[o[3]:o[4]]])
        F = np.concatenate([one, theta[o[4]:o[5]]])
        return A, B, C, D, F

    def stable(self, theta):
        _, _, C, D, F = self.polys(theta)
        return _stable_poly(C) and _stable_poly(D) and _stable_poly(F)

    def residual(self, theta):
        A, B, C, D, F = self.polys(theta)
        w = signal.lfilter(B, F, self.x) if self.n[1] else np.zeros(self.N)
        v = (np.convolve(self.z, A)[:self.N] if A.size > 1 else self.z) - w
        eps = signal.lfilter(D, C, v) if (C.size > 1 or D.size > 1) else v
        return w, v, eps

    def loss(self, theta):
        eps = self.residual(theta)[2]
        return _sumsq(eps)

    def normal(self, theta):
        """(V, J^T eps, J^T J) at theta from lagged-product sums of the filtered signals."""
        na, nb, nc, nd, nf = self.n
        A, B, C, D, F = self.polys(theta)
        w, v, eps = self.residual(theta)
        CF = np.convolve(C, F)
        sigs = []
        if na:
            sigs.append((signal.lfilter(D, C, self.z), 1, na))
        if nb:
            sigs.append((-signal.lfilter(D, CF, self.x), self.nk, nb))
        if nc:
            sigs.append((-signal.lfilter([1.0], C, eps), 1, nc))
        if nd:
            sigs.append((signal.lfilter([1.0], C, v), 1, nd))
        if nf:
            sigs.append((signal.lfilter(D, CF, w), 1, nf))
        # sums over the whole record with zero initial conditions (start=None)
        G = _gram([(eps, 0, 1)] + sigs, None, self.N)
        return float(G[0, 0]), G[1:, 0], G[1:, 1:]

    def minimise(self, theta, maxiter, report, what):
        """Levenberg-Marquardt (Marquardt scaling, Nielsen's damping update from the gain ratio).

        Steps that destabilise C, D or F are rejected like steps that increase V. Stops when the
        step is below ``1e-7`` standard deviations of every parameter or ``1e-10`` relative, when
        no step decreases V any more, or after ``maxiter`` iterations.
        """
        V, g, H = self.normal(theta)
        if not (np.isfinite(V) and np.all(np.isfinite(g)) and np.all(np.isfinite(H))):
            raise DataError(f"{what}: the prediction errors overflow at the initial estimate; the data "
                            "are too large (scale them) or the initial model is unusable")
        mu, nu, it, status = 1e-3, 2.0, 0, "maximum number of iterations reached"
        tiny = 1e-30 * max(self.zz, 1e-300)
        I = np.eye(self.d)
        for it in range(1, maxiter + 1):
            if V <= tiny:
                status = "zero residual"
                break
            s = np.sqrt(np.diag(H))
            s[s == 0] = 1.0
            Hs = H / np.outer(s, s)
            gs = g / s
            try:  # parameter standard deviations at theta, the natural scale of a step
                sig = np.sqrt(np.abs(np.diag(linalg.inv(Hs))) * V / max(self.N - self.d, 1)) / s
            except (linalg.LinAlgError, ValueError):
                sig = np.zeros(self.d)
            accepted = tiny = False
            for _ in range(60):  # bounded damping increases
                try:
                    ds = -linalg.solve(Hs + mu * I, gs, assume_a="pos")
                except (linalg.LinAlgError, ValueError):
                    mu, nu = mu * nu, nu * 2.0
                    continue
                delta = ds / s
                if (np.linalg.norm(delta) <= 1e-13 * (1.0 + np.linalg.norm(theta))
                        or np.all(np.abs(delta) <= 1e-9 * sig)):
                    tiny = True  # the step is at rounding level: nothing left to gain
                    break
                cand = theta + delta
                if not np.all(np.isfinite(cand)) or not self.stable(cand):
                    mu, nu = mu * nu, nu * 2.0
                    continue
                Vc = self.loss(cand)
                if Vc < V:
                    accepted = True
                    break
                mu, nu = mu * nu, nu * 2.0
            if not accepted:
                status = "converged" if tiny else "stopped: no step decreases the criterion"
                break
            # quadratic line search along the step: a Gauss-Newton step that overshoots (the
            # criterion is curved more than J^T J says, e.g. under-modelled noise) makes the
            # iterates oscillate and converge slowly; one extra evaluation cures it
            slope = 2.0 * (g @ delta)
            curv = Vc - V - slope
            if slope < 0 and curv > 0:
                alpha = -slope / (2.0 * curv)
                if 0.05 < alpha < 0.9:
                    cand2 = theta + alpha * delta
                    if self.stable(cand2):
                        V2 = self.loss(cand2)
                        if V2 < Vc:
                            cand, Vc, delta, ds = cand2, V2, alpha * delta, alpha * ds
            # gain ratio: actual decrease over the decrease predicted by the linearised model
            pred = -(2.0 * (gs @ ds) + ds @ Hs @ ds)
            rho = (V - Vc) / pred if pred > 0 else 1.0
            mu, nu = max(mu * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), 1e-15), 2.0
            # relative decrease of V is no use as a test: near the optimum it reaches rounding
            # level while the parameters are still ~1e-8 off; test the step instead
            small = (np.linalg.norm(delta) <= 1e-10 * (1.0 + np.linalg.norm(theta))
                     or bool(np.all(np.abs(delta) <= 1e-7 * sig)))
            theta = cand
            V, g, H = self.normal(theta)
            report(min(0.1 + 0.9 * it / maxiter, 0.99), f"{what}: iteration {it}, V/N = {V / self.N:.6g}")
            if small:
                status = "converged"
                break
        return theta, V, H, it, status


def _hannan_rissanen(z, xs, na, nbs, nks, nc):
    """Initial A, B (per input), C for ``A z = B x + C e``: long ARX for e, then least squares."""
    N = z.shape[0]
    n_hi = int(min(max(2 * (na + nc) + 4, 10), max((N // 10) - sum(nbs), 1), 60))
    e = None
    try:
        th, _, _, _, _ = _arx_core(z, xs, n_hi, [n_hi] * len(xs), nks, "initialisation")
        Ahi = np.concatenate([[1.0], th[:n_hi]])
        e = signal.lfilter(Ahi, [1.0], z)
        o = n_hi
        for x, k in zip(xs, nks):
            e = e - signal.lfilter(np.concatenate([np.zeros(k), th[o:o + n_hi]]), [1.0], x)
            o += n_hi
        th, _, _, _, _ = _arx_core(z, xs + [e], na, list(nbs) + [nc], list(nks) + [1], "initialisation")
        return th[:na], th[na:na + sum(nbs)], _reflect(np.concatenate([[1.0], th[na + sum(nbs):]]))[1:]
    except DataError:
        # e.g. noise-free data: the long ARX is singular; start from the ARX of the model orders
        th, _, _, _, _ = _arx_core(z, xs, na, nbs, nks, "initialisation")
        return th[:na], th[na:], np.zeros(nc)


def _oe_init(x, z, nb, nf, nk):
    """B, F for ``z = B/F x + e``: ARX(nf, nb, nk), then one instrumental-variable step."""
    th, _, _, _, _ = _arx_core(z, [x], nf, [nb], [nk], "initialisation")
    F = _reflect(np.concatenate([[1.0], th[:nf]]))
    B = np.concatenate([np.zeros(nk), th[nf:]])
    if nf == 0:
        return th[nf:], F[1:]
    zh = signal.lfilter(B, F, x)
    start = max(nf, nk + nb - 1)
    Gx = _gram([(zh, 1, nf), (x, nk, nb)], start, z.shape[0], right=[(z, 0, nf + 1), (x, nk, nb)])
    sign = np.concatenate([-np.ones(nf), np.ones(nb)])
    Zp = Gx[:, 1:] * np.outer(sign, sign)
    Zz = Gx[:, 0] * sign
    try:
        sv = linalg.svdvals(Zp)
        if sv[-1] > 1e-10 * sv[0]:
            th_iv = linalg.solve(Zp, Zz)
            if np.all(np.isfinite(th_iv)):
                th = th_iv
    except (linalg.LinAlgError, ValueError):
        pass
    return th[nf:], _reflect(np.concatenate([[1.0], th[:nf]]))[1:]


def _pem_estimate(method, settings, orders, theta0, x, z, Ts, name, maxiter, report):
    """Run the PEM from theta0 and package the Estimate."""
    na, nb, nc, nd, nf, nk = orders
    pem = _PEM(x, z, na, nb, nc, nd, nf, nk)
    theta, V, H, it, status = pem.minimise(np.asarray(theta0, float), maxiter, report, method)
    d, N = theta.size, z.shape[0]
    lam = V / max(N - d, 1)
    s = np.sqrt(np.diag(H))
    s[s == 0] = 1.0
    Hs = H / np.outer(s, s)
    w = linalg.eigvalsh(Hs)
    identifiable = bool(w[0] > 1e-12 * w[-1])
    Hinv = (linalg.inv(Hs) if identifiable else linalg.pinv(Hs, rtol=1e-12)) / np.outer(s, s)
    A, B, C, D, F = pem.polys(theta)
    AF = np.convolve(A, F)
    model = tf_q(B, AF, Ts)
    zsim = _simulate([B], AF, [x])
    report(1.0, f"{method}: {status} after {it} iterations")
    return Estimate(
        model=model, method=method, settings=settings, parameters=theta, covariance=lam * Hinv,
        loss=V / N, fit=None if zsim is None else nrmse_fit(z, zsim),
        details={"A": A, "B": B, "C": C, "D": D, "F": F, "noise_model": tf_q(C, np.convolve(A, D), Ts),
                 "lambda": lam, "iterations": it, "status": status, "identifiable": identifiable},
        data_name=name,
    )


def _check_pem_orders(N, orders, what):
    na, nb, nc, nd, nf, nk = orders
    _check_orders_vs_N(N, na + nb + nc + nd + nf, max(na, nk + nb - 1, nc, nd, nf), what)


@dataclass(frozen=True)
class ARMAX:
    """ARMAX structure ``A z = B x + C e`` by prediction-error minimisation.

    Parameters
    ----------
    na, nb, nc : int
        Orders of A (poles), B (coefficients) and C (noise zeros). ``nb = 0`` gives the ARMA
        model ``A z = C e`` (the input is not used, ``model`` is zero, ``details["B"]`` is zero).
    nk : int
        Input delay in samples.
    maxiter : int
        Maximum number of Levenberg-Marquardt iterations.

    Notes
    -----
    Initialised by Hannan-Rissanen (long ARX for the innovations, then least squares of
    ``A z = B x + (C - 1) e_hat``), C reflected into the unit circle; then PEM (module docstring).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> rng = np.random.default_rng(0)
    >>> u, e = rng.standard_normal(2000), 0.1 * rng.standard_normal(2000)
    >>> y = lfilter([0, 1.0], [1, -0.7], u) + lfilter([1, 0.5], [1, -0.7], e)
    >>> est = ARMAX(1, 1, 1).fit(u, y)
    >>> bool(np.all(np.abs(est.parameters - [-0.7, 1.0, 0.5]) < 5 * est.std))
    True
    """

    na: int
    nb: int
    nc: int
    nk: int = 1
    maxiter: int = 100

    def __post_init__(self):
        for nm in ("na", "nb", "nc", "nk"):
            object.__setattr__(self, nm, as_int(nm, getattr(self, nm), 0))
        object.__setattr__(self, "maxiter", as_int("maxiter", self.maxiter, 1, 10_000))
        if self.na + self.nb == 0:
            raise DataError("ARMAX needs na + nb >= 1")

    @property
    def n_params(self) -> int:
        return self.na + self.nb + self.nc

    def settings(self) -> JSONDict:
        return {"structure": "ARMAX", "na": self.na, "nb": self.nb, "nc": self.nc, "nk": self.nk,
                "maxiter": self.maxiter}

    def fit(self, x: ArrayLike | TimeData, z: ArrayLike | None = None, Ts: float = 1.0,
            progress: Progress = None) -> Estimate:
        """Estimate the model; arguments as :meth:`ARX.fit` (SISO)."""
        report = _progress(progress)
        x, z, Ts, name = _signals(x, z, Ts)
        orders = (self.na, self.nb, self.nc, 0, 0, self.nk)
        _check_pem_orders(z.shape[0], orders, "ARMAX")
        report(0.0, "ARMAX: initialisation")
        a, b, c = _hannan_rissanen(z, [x], self.na, [self.nb], [self.nk], self.nc)
        return _pem_estimate("ARMAX", self.settings(), orders, np.concatenate([a, b, c]), x, z, Ts, name,
                             self.maxiter, report)


@dataclass(frozen=True)
class OE:
    """Output-error structure ``z = B/F x + e`` by prediction-error minimisation.

    Parameters
    ----------
    nb, nf : int
        Number of B coefficients and of poles (degree of F).
    nk : int
        Input delay in samples.
    maxiter : int
        Maximum number of Levenberg-Marquardt iterations.

    Notes
    -----
    Initialised by ARX(nf, nb, nk) and one instrumental-variable step (instruments: the input and
    the ARX model's simulated output), F reflected into the unit circle; then PEM.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> u = np.random.default_rng(0).standard_normal(1000)
    >>> y = lfilter([0, 0.5, 0.2], [1, -1.2, 0.5], u)
    >>> np.round(OE(2, 2).fit(u, y).parameters, 8)
    array([ 0.5,  0.2, -1.2,  0.5])
    """

    nb: int
    nf: int
    nk: int = 1
    maxiter: int = 100

    def __post_init__(self):
        object.__setattr__(self, "nb", as_int("nb", self.nb, 1))
        object.__setattr__(self, "nf", as_int("nf", self.nf, 0))
        object.__setattr__(self, "nk", as_int("nk", self.nk, 0))
        object.__setattr__(self, "maxiter", as_int("maxiter", self.maxiter, 1, 10_000))

    @property
    def n_params(self) -> int:
        return self.nb + self.nf

    def settings(self) -> JSONDict:
        return {"structure": "OE", "nb": self.nb, "nf": self.nf, "nk": self.nk, "maxiter": self.maxiter}

    def fit(self, x: ArrayLike | TimeData, z: ArrayLike | None = None, Ts: float = 1.0,
            progress: Progress = None) -> Estimate:
        """Estimate the model; arguments as :meth:`ARX.fit` (SISO)."""
        report = _progress(progress)
        x, z, Ts, name = _signals(x, z, Ts)
        orders = (0, self.nb, 0, 0, self.nf, self.nk)
        _check_pem_orders(z.shape[0], orders, "OE")
        report(0.0, "OE: initialisation")
        b, f = _oe_init(x, z, self.nb, self.nf, self.nk)
        return _pem_estimate("OE", self.settings(), orders, np.concatenate([b, f]), x, z, Ts, name,
                             self.maxiter, report)


@dataclass(frozen=True)
class BJ:
    """Box-Jenkins structure ``z = B/F x + C/D e`` by prediction-error minimisation.

    Parameters
    ----------
    nb, nc, nd, nf : int
        Orders of B (coefficients), C, D and F.
    nk : int
        Input delay in samples.
    maxiter : int
        Maximum number of Levenberg-Marquardt iterations.

    Notes
    -----
    Initialised by the OE initialisation plus a short OE PEM for B/F, then Hannan-Rissanen for the
    ARMA noise model ``D v = C e`` of the OE residual ``v``; then PEM on all parameters.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> rng = np.random.default_rng(0)
    >>> u, e = rng.standard_normal(3000), 0.2 * rng.standard_normal(3000)
    >>> y = lfilter([0, 1.0], [1, -0.6], u) + lfilter([1, 0.4], [1, -0.9], e)
    >>> est = BJ(1, 1, 1, 1).fit(u, y)
    >>> bool(np.all(np.abs(est.parameters - [1.0, 0.4, -0.9, -0.6]) < 5 * est.std))
    True
    """

    nb: int
    nc: int
    nd: int
    nf: int
    nk: int = 1
    maxiter: int = 100

    def __post_init__(self):
        object.__setattr__(self, "nb", as_int("nb", self.nb, 1))
        for nm in ("nc", "nd", "nf", "nk"):
            object.__setattr__(self, nm, as_int(nm, getattr(self, nm), 0))
        object.__setattr__(self, "maxiter", as_int("maxiter", self.maxiter, 1, 10_000))

    @property
    def n_params(self) -> int:
        return self.nb + self.nc + self.nd + self.nf

    def settings(self) -> JSONDict:
        return {"structure": "BJ", "nb": self.nb, "nc": self.nc, "nd": self.nd, "nf": self.nf, "nk": self.nk,
                "maxiter": self.maxiter}

    def fit(self, x: ArrayLike | TimeData, z: ArrayLike | None = None, Ts: float = 1.0,
            progress: Progress = None) -> Estimate:
        """Estimate the model; arguments as :meth:`ARX.fit` (SISO)."""
        report = _progress(progress)
        x, z, Ts, name = _signals(x, z, Ts)
        orders = (0, self.nb, self.nc, self.nd, self.nf, self.nk)
        _check_pem_orders(z.shape[0], orders, "BJ")
        report(0.0, "BJ: initialisation")
        b, f = _oe_init(x, z, self.nb, self.nf, self.nk)
        oe = _PEM(x, z, 0, self.nb, 0, 0, self.nf, self.nk)
        th = oe.minimise(np.concatenate([b, f]), min(20, self.maxiter), lambda *a: None, "BJ")[0]
        b, f = th[:self.nb], th[self.nb:]
        v = oe.residual(th)[2]
        c, d = np.zeros(self.nc), np.zeros(self.nd)
        if self.nc + self.nd:
            try:
                d, _, c = _hannan_rissanen(v, [], self.nd, [], [], self.nc)
                d = _reflect(np.concatenate([[1.0], d]))[1:]
            except DataError:
                pass
        return _pem_estimate("BJ", self.settings(), orders, np.concatenate([b, c, d, f]), x, z, Ts, name,
                             self.maxiter, report)


# --------------------------------------------------------------------------------------------
# nonparametric frequency response
# --------------------------------------------------------------------------------------------
def _xcorr(a, b, M):
    """``c[k] = sum_t a(t) b(t - k)`` for ``k = 0..M`` (dot products for few lags, else FFT)."""
    N = a.shape[0]
    if M <= 64:
        bp = np.concatenate([np.zeros(M), b])  # b(t - k) = bp(t - k + M), zero before the start
        return _dots(a, bp, [0] * (M + 1), list(range(M, -1, -1)), N)
    from scipy import fft

    n = fft.next_fast_len(N + M + 1, real=True)
    return fft.irfft(fft.rfft(a, n) * np.conj(fft.rfft(b, n)), n)[:M + 1]


def spectral(x: ArrayLike | TimeData, z: ArrayLike | None = None, Ts: float = 1.0, method: str = "blackman-tukey",
             lag: int | None = None, omega: ArrayLike | None = None, n_freq: int = 128, nperseg: int | None = None,
             progress: Progress = None) -> Estimate:
    """Nonparametric frequency response ``G = Phi_zx / Phi_x`` with coherence (SITB ``spa``).

    Parameters
    ----------
    x, z : array_like or TimeData
        Input and output samples (SISO), or a TimeData as ``x``.
    Ts : float
        Sampling period (> 0).
    method : {"blackman-tukey", "welch"}
        ``"blackman-tukey"`` (default, as SITB ``spa``): biased covariance estimates for lags
        ``|k| <= lag``, Hamming lag window ``w(k) = 0.54 + 0.46 cos(pi k / lag)``, Fourier sums at
        ``omega``. ``"welch"``: ``scipy.signal.csd`` / ``welch`` with a Hann window of ``nperseg``
        samples and 50 % overlap, on the FFT grid (``omega`` is then ignored).
    lag : int, optional
        Lag-window width M (Blackman-Tukey); default ``min(30, N // 10)`` (SITB).
    omega : array_like, optional
        Frequencies in rad/s in ``(0, pi/Ts]``; default ``n_freq`` points ``pi k / (n_freq Ts)``,
        ``k = 1..n_freq`` (up to Nyquist).
    n_freq : int
        Number of default frequencies.
    nperseg : int, optional
        Welch segment length; default ``min(256, N // 8)``.
    progress : callable, optional

    Returns
    -------
    Estimate
        ``model`` a ``control.FrequencyResponseData`` (rad/s, ``dt = Ts``); ``details`` holds
        ``coherence`` (``|Phi_zx|^2 / (Phi_x Phi_z)``), ``Phi_x``, ``Phi_z``, ``Phi_zx`` and ``std``,
        the asymptotic standard deviation of G, ``sqrt(sum w^2 / N * Phi_v / Phi_x)`` with
        ``Phi_v = Phi_z (1 - coherence)`` (Ljung 1999, §6.4; for Welch ``sum w^2`` is replaced
        by ``N / number of segments``).

    Notes
    -----
    Means are not removed (detrend the data first). ``Phi`` are two-sided spectra per sample
    (``Phi_x = sum_k R_x(k) e^{-i omega k Ts}``).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> u = np.random.default_rng(0).standard_normal(20000)
    >>> y = lfilter([0, 0.5], [1, -0.5], u)
    >>> est = spectral(u, y, lag=60)
    >>> bool(est.details["coherence"].min() > 0.99)
    True
    """
    report = _progress(progress)
    x, z, Ts, name = _signals(x, z, Ts)
    N = x.shape[0]
    method = as_choice("method", method, ("blackman-tukey", "welch"))
    if N < 20:
        raise DataError(f"spectral needs at least 20 samples, got N = {N}")
    report(0.0, "spectral: covariances")
    with np.errstate(over="ignore", invalid="ignore"):  # overflow shows as inf, checked below
        if method == "blackman-tukey":
            M = as_int("lag", min(30, N // 10) if lag is None else lag, 1, min(N - 1, 100_000))
            if omega is None:
                n_freq = as_int("n_freq", n_freq, 1, 100_000)
                w_rad = np.pi * np.arange(1, n_freq + 1) / n_freq
            else:
                w_rad = as_real_array("omega", np.atleast_1d(omega), ndim=1, min_len=1) * Ts
                if np.any(w_rad <= 0) or np.any(w_rad > np.pi * (1 + 1e-12)):
                    raise DataError(f"omega must lie in (0, pi/Ts] = (0, {np.pi / Ts:.6g}] rad/s")
            k = np.arange(M + 1)
            # biased covariances R(k) = 1/N sum_t a(t) b(t-k), k = 0..M
            Rxx = _xcorr(x, x, M) / N
            Rzz = _xcorr(z, z, M) / N
            Rzx_p = _xcorr(z, x, M) / N  # E z(t) x(t-k)
            Rzx_m = _xcorr(x, z, M) / N  # E z(t) x(t+k), i.e. lag -k
            win = 0.54 + 0.46 * np.cos(np.pi * k / M)
            cosm = np.cos(np.outer(w_rad, k))
            sinm = np.sin(np.outer(w_rad, k))
            wk = win.copy()
            wk[0] = 0.5  # the k = 0 term counted once in the two one-sided sums below
            Phi_x = 2 * cosm @ (wk * Rxx)
            Phi_z = 2 * cosm @ (wk * Rzz)
            Phi_zx = (cosm @ (wk * (Rzx_p + Rzx_m))) - 1j * (sinm @ (wk * (Rzx_p - Rzx_m)))
            cw = float(win[0] ** 2 + 2 * np.sum(win[1:] ** 2))
            settings = {"method": method, "lag": M, "n_freq": int(w_rad.size)}
        else:
            nper = as_int("nperseg", min(256, N // 8) if nperseg is None else nperseg, 8, N)
            f, Pxx = signal.welch(x, nperseg=nper, return_onesided=True, detrend=False)
            _, Pzz = signal.welch(z, nperseg=nper, return_onesided=True, detrend=False)
            _, Pxz = signal.csd(x, z, nperseg=nper, return_onesided=True, detrend=False)  # conj(X) Z
            keep = f > 0
            w_rad = 2 * np.pi * f[keep]
            # one-sided densities are doubled except at the Nyquist frequency: back to two-sided
            half = np.where(np.isclose(f[keep], 0.5), 1.0, 0.5)
            Phi_x, Phi_z, Phi_zx = Pxx[keep] * half, Pzz[keep] * half, Pxz[keep] * half
            nseg = max(1, 1 + (N - nper) // (nper // 2))
            cw = N / nseg
            settings = {"method": method, "nperseg": nper}
    if not (np.all(np.isfinite(Phi_x)) and np.all(np.isfinite(Phi_z)) and np.all(np.isfinite(Phi_zx))):
        raise DataError("spectral: the covariance sums overflow; the data are too large, scale them")
    if np.any(Phi_x <= 0):
        raise DataError("spectral: the input spectrum is zero at some frequency (the input is zero or "
                        "not exciting); use a richer input or fewer frequencies")
    G = Phi_zx / Phi_x
    coh = np.clip(np.abs(Phi_zx) ** 2 / (Phi_x * np.maximum(Phi_z, 1e-300)), 0.0, 1.0)
    Phi_v = np.maximum(Phi_z * (1 - coh), 0.0)
    std = np.sqrt(cw / N * Phi_v / Phi_x)
    om = w_rad / Ts
    model = control.FrequencyResponseData(G, om, dt=Ts)
    report(1.0, "spectral: done")
    return Estimate(model=model, method="spectral", settings=settings, details={
        "omega": om, "coherence": coh, "Phi_x": Phi_x, "Phi_z": Phi_z, "Phi_zx": Phi_zx, "std": std},
        data_name=name)


def structure_from_dict(d: JSONDict) -> Structure:
    """Rebuild a structure from its ``settings()`` dict (used by session files).

    Examples
    --------
    >>> structure_from_dict(OE(2, 2).settings())
    OE(nb=2, nf=2, nk=1, maxiter=100)
    """
    kinds = {"ARX": ARX, "ARMAX": ARMAX, "OE": OE, "BJ": BJ, "FIR": FIR, "N4SID": N4SID}
    if not isinstance(d, dict):
        raise DataError(f"a structure dict is needed, got {type(d).__name__}")
    d = dict(d)
    kind = d.pop("structure", None)
    if kind not in kinds:
        raise DataError(f"structure must be one of {', '.join(kinds)}, got {kind!r}")
    try:
        return kinds[kind](**d)
    except TypeError as exc:
        raise DataError(f"invalid {kind} settings {d}: {exc}") from None


# subspace state-space estimation lives in its own module (one module per concept); re-exported
# here so that every structure is importable from engines.estimate
from .subspace import N4SID  # noqa: E402
