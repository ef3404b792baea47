"""FREQID problem set-up shared by the fits: the data, weights and orders of one fit (``_Problem``),
the column-scaled least-squares solve, and the realisation of a polynomial MFD as a minimal,
balanced state space in the true variable ([MFD] §3; ALGORITHMS §3.3, §3.6).
"""
from __future__ import annotations

import functools
import math

import numpy as np
from scipy import linalg, signal

import control

from ..checks import as_choice, as_int
from ..data import DataError, FreqData
from ..estimate.structures import Estimate
from ..lti import minreal_abcd, resolvent_response, stable_poles, tf_q
from .weights import weight_array


# relative rank threshold of the column-scaled QR solves (basic solution below it)
_RANK_RTOL = 1e-14
#: largest (weighted) response magnitude fit_max accepts: its errors are squared (1e150**2 < 1.8e308)
_MAX_PEAK = 1e150
#: widest frequency span (largest over smallest positive omega) the fits accept
_MAX_SPAN = 1e60
# J below this fraction of the weighted data energy is a fit to rounding level (relative error ~1e-12)
_EXACT = 1e-24
# MIMO fits with a denominator degree na above this go to the partial-fraction basis by default
# (a common-denominator MFD with na shared poles); below it the general polynomial MFD is fitted
_PF_MIMO_ORDER = 8
_EPS = float(np.finfo(float).eps)


# ============================================================================================
# problem set-up
# ============================================================================================
class _Problem:
    """Internal form of a fit: left MFD of (possibly transposed) data in the scaled variable.

    A right MFD of G is fitted as the left MFD of G^T (the Schur-weighted Frobenius criterion is
    invariant under transposition), so the numerics exist once.
    """

    def __init__(self, data, na, nb, d, weight, mfd, domain, structure=None, clip=1e-6,
                 w_out=None, w_in=None):
        # long: the argument checks and set-up of a fit, in the order their errors are reported
        if not isinstance(data, FreqData):
            raise DataError(f"data must be an engines.data.FreqData, got {type(data).__name__}")
        wp0 = data.omega[data.omega > 0]
        if wp0.size and not wp0.max() <= _MAX_SPAN * wp0.min():
            raise DataError(f"data: omega spans {np.log10(wp0.max() / wp0.min()):.0f} decades "
                            f"({wp0.min():.3g} to {wp0.max():.3g}); the fits' bases (powers of xi, "
                            f"poles across the band) overflow float64 beyond {np.log10(_MAX_SPAN):.0f}: "
                            "fit the band in pieces or drop the outlying frequencies")
        self.data = data
        self.mfd = as_choice("mfd", mfd, ("left", "right"))
        if domain is None:
            domain = "continuous" if data.Ts is None else "discrete"
        self.domain = as_choice("domain", domain, ("discrete", "continuous", "delta"))
        if self.domain in ("discrete", "delta") and data.Ts is None:
            raise DataError(f"domain={self.domain!r} needs sampled data: the FreqData has Ts=None; "
                            "give FreqData(..., Ts=...) or use domain='continuous'")
        self.Ts = data.Ts if self.domain != "continuous" else None
        p0, m0 = data.shape
        self.siso = (p0, m0) == (1, 1)        # = data.is_siso
        na = as_int("na", na, 0)
        nb = as_int("nb", nb, 0)
        d = as_int("d", d, 0)
        if self.siso:
            if nb > na:
                raise DataError(f"nb (number of zeros, {nb}) must not exceed na (number of poles, {na}): "
                                "the model must be proper")
            if d and self.domain != "discrete":
                raise DataError("d (extra delays) is for discrete-time SISO fits; in continuous time "
                                "the relative degree is na - nb, lower nb to raise it")
            self.a, self.b, self.d = na, nb + 1, na - nb + d
        else:
            if nb < 1:
                raise DataError(f"nb (number of B coefficients of the MFD) must be at least 1, got {nb}")
            self.a, self.b, self.d = na, nb, d
        self.orders = {"na": na, "nb": nb, "d": d}
        self.eta = max(self.a, self.d + self.b - 1)
        S = weight_array(data, weight, clip=clip)  # (p, m, K) real
        G3 = data.H3
        if self.mfd == "right":
            G3 = np.transpose(G3, (1, 0, 2))
            S = np.transpose(S, (1, 0, 2))
        self.G = np.ascontiguousarray(np.transpose(G3, (2, 0, 1)))  # (K, p', m')
        self.S = np.ascontiguousarray(np.transpose(S, (2, 0, 1)))
        # input/output weighting ([MFD] eq. 3): E = S .* (W_out E_a W_in); for the transposed
        # (right MFD) problem W_out' = W_in^T and W_in' = W_out^T
        Wo = _io_weight("w_out", w_out, p0, data.K)
        Wi = _io_weight("w_in", w_in, m0, data.K)
        if self.mfd == "right":
            Wo, Wi = (None if Wi is None else Wi.transpose(0, 2, 1),
                      None if Wo is None else Wo.transpose(0, 2, 1))
        self.Wo, self.Wi = Wo, Wi
        self.p, self.m = self.G.shape[1:]
        self.K = data.K
        self.nc = self.m * self.b + self.p * self.a
        self.npar_full = self.p * self.nc
        self.free = self._structure(structure)
        self.npar = int(np.count_nonzero(self.free))
        if 2 * self.K * self.p * self.m < self.npar:
            raise DataError(f"too few frequencies: {self.npar} real parameters need at least "
                            f"{-(-self.npar // (2 * self.p * self.m))} frequencies for a "
                            f"{data.shape[0]}x{data.shape[1]} response, got K = {self.K}; "
                            "lower the orders or give more data")
        w = data.omega
        # array methods and ufunc reductions instead of np.any / np.mean: the same reductions
        # without the module functions' dispatch (a few us each on a fit of a few ms)
        pos = w > 0
        self.w_pos = w[pos]      # the positive frequencies (for the bands of the fits)
        wp = self.w_pos if self.w_pos.size else np.ones(1)
        if self.domain == "continuous":
            xi: np.ndarray = 1j * w
            # frequency scaling s -> s / xi0 (geometric mean of the band): keeps the powers of xi^-1
            # symmetric around 1 and the realisation well scaled (ALGORITHMS §3.6); w = 0 is
            # left out of the mean
            self.xi0 = float(np.exp(np.add.reduce(np.log(wp)) / wp.size))   # = np.mean
        elif self.domain == "discrete":
            xi = np.exp(1j * w * float(self.Ts))  # type: ignore[arg-type]  # Ts is set in discrete time
            self.xi0 = 1.0
        else:
            Ts = float(self.Ts)  # type: ignore[arg-type]  # Ts is set for the delta operator
            xi = (np.exp(1j * w * Ts) - 1.0) / Ts
            self.xi0 = float(np.exp(np.mean(np.log(np.abs((np.exp(1j * wp * Ts) - 1.0) / Ts)))))
        self.xi_true = xi
        self.xi = xi / self.xi0
        # xi = 0 (w = 0 in continuous time or with the delta operator): the partial-fraction basis
        # can be evaluated there, the powers xi^-k of the polynomial MFD cannot
        self.has_origin = bool((xi == 0).any())
        self.SG = self.werr(self.G, minus=False)   # weighted data S .* (W_out G W_in)
        self.J0 = float(np.add.reduce(np.abs(self.SG) ** 2, axis=None))   # = np.sum
        if self.J0 == 0:
            raise DataError("the weighted data are identically zero (zero response or zero weight); "
                            "nothing to fit")

    @functools.cached_property
    def Z(self):
        """(K, eta+1): xi^-k of the polynomial MFD; computed on first use (the partial-fraction
        basis does not need it)."""
        k = np.arange(self.eta + 1)
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.xi[:, None] ** (-k[None, :])

    # -- structure -----------------------------------------------------------------------------
    def _structure(self, structure):
        if structure is None:
            return np.ones(self.p * self.nc, bool)
        arr = np.asarray(structure)
        want = (self.data.shape[0], self.nc) if self.mfd == "left" else (self.nc, self.data.shape[1])
        if arr.shape != want or arr.dtype.kind not in "biu":
            raise DataError(f"structure must be a boolean array of the parameter matrix's shape "
                            f"{want} (True = free entry), got shape {arr.shape}")
        free = arr.astype(bool)
        if self.mfd == "right":
            free = free.T
        return free.flatten(order="F")

    # -- theta <-> polynomial coefficients -----------------------------------------------------
    def split(self, theta):
        """theta (p, nc) -> B (b, p, m), A (a, p, p) coefficient stacks (scaled variable)."""
        p, m, b, a = self.p, self.m, self.b, self.a
        Bk = theta[:, : m * b].reshape(p, b, m).transpose(1, 0, 2)
        Ak = theta[:, m * b:].reshape(p, a, p).transpose(1, 0, 2)
        return Bk, Ak

    def theta_of(self, vec):
        full = np.zeros(self.npar_full)
        full[self.free] = vec
        return full.reshape(self.p, self.nc, order="F")

    def polys(self, theta):
        """A(xi^-1) (K, p, p) and B(xi^-1) (K, p, m) at the data points."""
        Bk, Ak = self.split(theta)
        Bx = np.einsum("kq,qij->kij", self.Z[:, self.d:self.d + self.b], Bk)
        Ax = np.einsum("kq,qij->kij", self.Z[:, 1:self.a + 1], Ak) + np.eye(self.p)[None]
        return Ax, Bx

    def response(self, theta):
        Ax, Bx = self.polys(theta)
        if self.p == 1:
            with np.errstate(all="ignore"):
                Ainv = 1.0 / Ax
            P = Ainv * Bx
        else:
            try:
                Ainv = np.linalg.inv(Ax)
            except np.linalg.LinAlgError:
                return None, None
            P = Ainv @ Bx
        if not np.all(np.isfinite(P)):
            return None, None
        return P, Ainv

    def io(self, X):
        """W_out X W_in (batched; identity weights skipped)."""
        if self.Wo is not None:
            X = self.Wo @ X
        if self.Wi is not None:
            X = X @ self.Wi
        return X

    def werr(self, P, minus=True):
        """Weighted error S .* (W_out (G - P) W_in), (K, p, m); with minus=False: of P itself."""
        return self.S * self.io(self.G - P if minus else P)

    def J(self, P):
        if P is None:
            return np.inf
        return float(np.sum(np.abs(self.werr(P)) ** 2))

    # -- regression matrices ([MFD] eq. 20-22, Schur weighting) ------------------------------
    def regressor(self, X, Ainv, cols=None):
        """Complex matrix diag(vec S)[Phi(X)^T kron Ainv] for all frequencies, (K*m*p, npar).

        Phi(X) = [I xi^-d; ...; I xi^-(d+b-1); -X xi^-1; ...; -X xi^-a] (sign of ALGORITHMS §3.4).
        With X = G and Ainv = A_prev^-1 this is the SK regressor; with X = P(theta) and
        Ainv = A(theta)^-1 it is minus the Jacobian of the weighted error (Gauss-Newton).
        """
        K, p, m, b, a = self.K, self.p, self.m, self.b, self.a
        Phi = np.empty((K, self.nc, m), complex)
        eye = np.eye(m)
        Phi[:, : m * b, :] = (self.Z[:, self.d:self.d + b, None, None] * eye).reshape(K, m * b, m)
        if a:
            Phi[:, m * b:, :] = -(self.Z[:, 1:a + 1, None, None] * X[:, None, :, :]).reshape(K, p * a, m)
        if self.Wi is not None:
            Phi = Phi @ self.Wi                       # [(Phi W_in)^T kron (W_out Ainv)], eq. 20
        WA = Ainv if self.Wo is None else self.Wo @ Ainv
        # M[k, l, i, c, r] = S[k, i, l] * Phi[k, c, l] * WA[k, i, r]; rows i + p l, cols r + p c
        M = (self.S.transpose(0, 2, 1)[:, :, :, None, None]
             * Phi.transpose(0, 2, 1)[:, :, None, :, None]
             * WA[:, None, :, None, :])
        M = M.reshape(K * m * p, self.nc * p)
        return M[:, self.free] if cols is None else M[:, cols]

    def target(self, Ainv):
        T = self.S * self.io(Ainv @ self.G if self.p > 1 else Ainv * self.G)
        return T.transpose(0, 2, 1).reshape(-1)


def _io_weight(name, W, n, K):
    """Validate an input/output weighting: (n, n, K) or (n, n) array -> (K, n, n) complex or None."""
    if W is None:
        return None
    from ..checks import as_complex_array

    W = as_complex_array(name, W)
    if W.shape == (n, n):
        W = np.repeat(W[:, :, None], K, axis=2)
    if W.shape != (n, n, K):
        raise DataError(f"{name} must have shape ({n}, {n}, {K}) (one {n}x{n} matrix per frequency) "
                        f"or ({n}, {n}), got {W.shape}")
    return np.ascontiguousarray(np.transpose(W, (2, 0, 1)))


def _ri(M):
    """Stack real and imaginary parts (parameters are real, [MFD] eq. 17; pitfall 19)."""
    return np.concatenate([M.real, M.imag], axis=0)


def _lstsq(M, y, damping=0.0):
    """Column-scaled least squares by QR with column pivoting ([MFD] §4.1).

    Returns the solution, the condition number of the scaled matrix and its numerical rank.
    Raises DataError when M or y holds non-finite entries: finite data whose magnitudes, frequency
    powers and orders together overflow float64 (e.g. |H| = 1e300 with 7 continuous-time poles).
    """
    # the sum is finite whenever every entry is (one pass); only an inf/NaN sum needs the full check
    if not (math.isfinite(float(np.sum(M))) and math.isfinite(float(np.sum(y)))) and \
            not (np.isfinite(M).all() and np.isfinite(y).all()):
        raise DataError("data: the fit's regression matrix overflows float64 (non-finite entries) for "
                        "these response magnitudes, frequencies and orders; scale H and omega nearer "
                        "to 1 (e.g. frequencies in units of the band's centre) or lower na and nb")
    scale = np.sqrt(np.sum(M * M, axis=0))
    scale[scale == 0] = 1.0
    Ms = M / scale
    if damping > 0:
        Ms = np.vstack([Ms, np.sqrt(damping) * np.eye(Ms.shape[1])])
        y = np.concatenate([y, np.zeros(Ms.shape[1])])
    # tall regressions (2 p m K rows): a blocked QR without pivoting first (Q^T y without forming
    # Q), then the rank-revealing pivoted QR on the small triangular factor
    if Ms.shape[0] > 2 * Ms.shape[1]:
        qy, R0 = linalg.qr_multiply(Ms, y[None, :], mode="right")
        Ms, y = R0, qy[0]
    qty, R, piv = linalg.qr_multiply(Ms, y[None, :], mode="right", pivoting=True)
    qty = qty[0]
    dR = np.abs(np.diag(R))
    if dR.size == 0 or dR[0] == 0:
        return np.zeros(M.shape[1]), np.inf, 0
    rank = int(np.sum(dR > _RANK_RTOL * dR[0]))
    z = qty[:rank]
    xs = np.zeros(M.shape[1])
    xs[piv[:rank]] = linalg.solve_triangular(R[:rank, :rank], z, check_finite=False)
    cond = float(dR[0] / dR[rank - 1]) if rank else np.inf
    return xs / scale, cond, rank


# ============================================================================================
# realisation, stability, model assembly
# ============================================================================================
def _observer_form(pr, theta):
    """Block observer form of the left MFD in the scaled variable (ALGORITHMS §3.9)."""
    p, m, eta = pr.p, pr.m, pr.eta
    Bk, Ak = pr.split(theta)
    Bf = np.zeros((eta + 1, p, m))
    Bf[pr.d:pr.d + pr.b] = Bk
    Af = np.zeros((eta + 1, p, p))
    Af[0] = np.eye(p)
    Af[1:pr.a + 1] = Ak
    n = p * eta
    A = np.zeros((n, n))
    A[:, :p] = -Af[1:].reshape(n, p)                # block row k - 1: -A_k
    A[np.arange(n - p), np.arange(p, n)] = 1.0      # identity blocks right of the diagonal
    B = (Bf[1:] - Af[1:] @ Bf[0]).reshape(n, m)     # block row k - 1: B_k - A_k B_0
    C = np.zeros((p, n))
    if n:
        C[:, :p] = np.eye(p)
    return A, B, C, Bf[0].copy()


def _to_true_domain(pr, A, B, C, D):
    """State space in the scaled variable -> model in s (continuous) or z (discrete/delta)."""
    if pr.domain == "continuous":
        return pr.xi0 * A, pr.xi0 * B, C, D
    if pr.domain == "discrete":
        return A, B, C, D
    T = pr.Ts  # delta operator: delta x = A_d x + B_d u  ->  x(k+1) = (I + T A_d) x + T B_d u
    Ad, Bd = pr.xi0 * A, pr.xi0 * B
    return np.eye(A.shape[0]) + T * Ad, T * Bd, C, D


def _model_xi(pr):
    """The variable of the final model at the data frequencies (s = i w or z = e^{i w T}); the
    problem's own array except for the delta operator (do not modify it)."""
    if pr.domain == "delta":
        return np.exp(1j * pr.data.omega * pr.Ts)
    return pr.xi_true


def _is_stable_eigs(lam, discrete):
    if lam.size == 0:
        return True
    return bool(np.all(stable_poles(lam, discrete)))


def _reflect(pr, A, B, C, D):
    """Reflect unstable poles into the stability region and re-fit B, D on the true criterion.

    Real modal form of A (one block per real pole / complex pair), unstable eigenvalues mirrored
    (continuous: -conj(lambda); discrete: 1 / conj(lambda)); C is kept and B, D are re-estimated by
    linear least squares on the weighted error (the optimal input map for the new poles).
    """
    discrete = pr.domain != "continuous"
    lam, V = np.linalg.eig(A)
    bad = ~stable_poles(lam, discrete)
    if not bad.any():
        return A, B, C, D, 0
    new = lam.copy()
    if discrete:
        new[bad] = 1.0 / np.conj(lam[bad])
        on = bad & (np.abs(np.abs(lam) - 1.0) < 1e-9)
        new[on] = lam[on] * (1 - 1e-6)
    else:
        new[bad] = -np.conj(lam[bad])
        on = bad & ~stable_poles(new, discrete=False)
        new[on] = new[on] - 1e-6 * np.maximum(1.0, np.abs(lam[on]))
    # complex modal coordinates: x = V z; A_z = diag(new), C_z = C V; fit B_z, D (complex B_z is
    # constrained to conjugate symmetry by fitting in the real modal basis below)
    Tr, blocks = _real_modal(lam, V)
    n = A.shape[0]
    Ar = np.zeros((n, n))
    i = 0
    for lam_b, kind in blocks:  # loop over modes
        nl = new[np.argmin(np.abs(lam - lam_b))]
        if kind == 1:
            Ar[i, i] = nl.real
            i += 1
        else:
            Ar[i:i + 2, i:i + 2] = [[nl.real, nl.imag], [-nl.imag, nl.real]]
            i += 2
    Cr = C @ Tr
    Bn, Dn = _refit_BD(pr, Ar, Cr, D)
    return Ar, Bn, Cr, Dn, int(bad.sum())


def _real_modal(lam, V):
    """Real transformation to block-diagonal modal form (1x1 real and 2x2 complex-pair blocks)."""
    n = lam.size
    cols, blocks = [], []
    used = np.zeros(n, bool)
    for k in np.argsort(-np.abs(lam.imag)):  # loop over modes
        if used[k]:
            continue
        if abs(lam[k].imag) <= 1e-12 * max(1.0, abs(lam[k])):
            cols.append(V[:, k].real)
            blocks.append((lam[k], 1))
            used[k] = True
        else:
            j = np.argmin(np.abs(lam - np.conj(lam[k])) + used * 1e300 + (np.arange(n) == k) * 1e300)
            v = V[:, k] if lam[k].imag > 0 else V[:, j]
            lk = lam[k] if lam[k].imag > 0 else lam[j]
            cols += [v.real, v.imag]
            blocks.append((lk, 2))
            used[k] = used[j] = True
    Tr = np.column_stack(cols) if cols else np.zeros((n, 0))
    return Tr, blocks


def _refit_BD(pr, A, C, D0):
    """Linear LS for B and D of C (xi I - A)^-1 B + D on the weighted error."""
    xi = _model_xi(pr)
    K, p, m = pr.K, pr.p, pr.m
    n = A.shape[0]
    # F_k = C (xi_k I - A)^-1 by batched solves (accurate on wide bands)
    Mx = xi[:, None, None] * np.eye(n) - A
    F = np.transpose(np.linalg.solve(np.transpose(Mx, (0, 2, 1)),
                                     np.broadcast_to(C.T.astype(complex), (K, n, p))), (0, 2, 1))
    F = np.concatenate([F, np.broadcast_to(np.eye(p), (K, p, p))], axis=2)  # [F, I] -> [B; D]
    if pr.Wo is not None:
        F = pr.Wo @ F
    Wi = np.broadcast_to(np.eye(m), (K, m, m)) if pr.Wi is None else pr.Wi
    nn = n + p
    # vec(W_out F X W_in) = (W_in^T kron W_out F) vec X; rows i + p l, cols r + nn c
    M = (pr.S.transpose(0, 2, 1)[:, :, :, None, None]
         * Wi.transpose(0, 2, 1)[:, :, None, :, None]
         * F[:, None, :, None, :]).reshape(K * m * p, m * nn)
    y = pr.SG.transpose(0, 2, 1).reshape(-1)
    vec, _, _ = _lstsq(_ri(M), _ri(y))
    BD = vec.reshape(nn, m, order="F")
    return BD[:n], BD[n:]


def _assemble(pr, theta, stable, method, settings, details):
    """Realise theta, optionally reflect unstable poles, minimal realisation, Estimate."""
    # long: realise, reflect, minimal realisation, details: in order, shared matrices
    A, B, C, D = _observer_form(pr, theta)
    xi_m = _model_xi(pr)
    discrete = pr.domain != "continuous"
    stab = {"requested": stable}
    dt = pr.Ts if discrete else 0
    if A.shape[0]:
        # diagonal similarity that balances A: the observer form in powers of xi^-1 is badly scaled
        A, Tb = linalg.matrix_balance(A, permute=False)
        B, C = B / np.diag(Tb)[:, None], C * np.diag(Tb)[None, :]
    # minimal realisation in the scaled variable (well-scaled matrices), then to s / z
    Am, Bm, Cm, Dm, n0, n1 = minreal_abcd(A, B, C, D)
    A, B, C, D = _to_true_domain(pr, A, B, C, D)
    Am, Bm, Cm, Dm = _to_true_domain(pr, Am, Bm, Cm, Dm)
    if stable == "reflect":
        # on the minimal realisation: hidden modes of the MFD realisation are not poles
        if n1:
            Am, Bm, Cm, Dm, nref = _reflect(pr, Am, Bm, Cm, Dm)
        else:
            nref = 0
        stab["reflected_poles"] = nref
        if nref:
            A, B, C, D = Am, Bm, Cm, Dm
    if pr.mfd == "right":  # the fit was the left MFD of G^T
        A, B, C, D = A.T, C.T, B.T, D.T
        Am, Bm, Cm, Dm = Am.T, Cm.T, Bm.T, Dm.T
    sys_min = control.ss(Am, Bm, Cm, Dm, dt)
    details["order_before_minreal"] = n0
    details["order"] = n1
    if pr.siso and pr.domain != "delta":
        if stable == "reflect" and stab.get("reflected_poles"):
            num, den = signal.ss2tf(A, B, C, D)
            num, den = num[0], den
        else:
            Bk, Ak = pr.split(theta)
            sc = pr.xi0 ** np.arange(pr.eta + 1)  # undo the frequency scaling
            num = np.zeros(pr.eta + 1)
            num[pr.d:pr.d + pr.b] = Bk[:, 0, 0]
            den = np.zeros(pr.eta + 1)
            den[0] = 1.0
            den[1:pr.a + 1] = Ak[:, 0, 0]
            num, den = num * sc, den * sc
        model = tf_q(num, den, pr.Ts) if discrete else control.tf(num, den, 0)
        details["num"], details["den"] = np.asarray(num), np.asarray(den)
    else:
        model = sys_min
    details["ss"] = (A, B, C, D)
    if stab.get("reflected_poles"):
        P = resolvent_response(A, B, C, D, xi_m)  # (p, m, K)
    else:  # the polynomial evaluation in the scaled variable: exact and cheap
        P = pr.response(theta)[0]
        P = np.transpose(P, (2, 1, 0) if pr.mfd == "right" else (1, 2, 0))
    G = pr.data.H3
    P_int = np.transpose(P, (2, 0, 1) if pr.mfd == "left" else (2, 1, 0))  # problem orientation
    E = pr.werr(P_int)
    lam = np.linalg.eigvals(Am) if Am.shape[0] else np.zeros(0)  # poles of the minimal model
    stab["stable"] = _is_stable_eigs(lam, discrete)
    details["stability"] = stab
    details["poles"] = lam
    details["max_weighted_error"] = float(np.abs(E).max())
    details["rms_error"] = _rms(G - P)
    loss = float(np.sum(np.abs(E) ** 2))
    fit = float(100.0 * (1.0 - np.linalg.norm(G - P) / np.linalg.norm(G)))
    Bk, Ak = pr.split(theta)
    A_full = np.concatenate([np.eye(pr.p)[None], Ak])                    # k = 0 .. a
    B_full = np.concatenate([np.zeros((pr.d, pr.p, pr.m)), Bk])            # k = 0 .. d + b - 1
    if pr.mfd == "right":
        A_full, B_full = A_full.transpose(0, 2, 1), B_full.transpose(0, 2, 1)
    details["mfd_scaled"] = {"A": A_full, "B": B_full, "xi_scale": pr.xi0,
                             "form": f"{pr.mfd} MFD: A_k, B_k coefficients of (xi / xi_scale)^-k, "
                                     "k = 0, 1, ... (A_0 = I)"}
    sc = pr.xi0 ** np.arange(pr.eta + 1)
    if pr.domain in ("continuous", "delta"):
        Bk = Bk * sc[pr.d:pr.d + pr.b, None, None]
        Ak = Ak * sc[1:pr.a + 1, None, None]
    if pr.mfd == "right":
        Bk, Ak = Bk.transpose(0, 2, 1), Ak.transpose(0, 2, 1)
    details["A"], details["B"] = Ak, Bk
    details["xi_scale"] = pr.xi0
    details["eta"] = pr.eta
    # parameters: vec(theta) of [MFD] eq. 11 (right MFD: vec(theta_r)) in the unscaled variable
    cols = np.arange(pr.nc)
    powers = np.where(cols < pr.m * pr.b, pr.d + cols // pr.m, 1 + (cols - pr.m * pr.b) // pr.p)
    theta_u = theta * (pr.xi0 ** powers)[None, :] if pr.domain in ("continuous", "delta") else theta
    params = theta_u.flatten(order="F") if pr.mfd == "left" else theta_u.T.flatten(order="F")
    return Estimate(model=model, method=method, settings=settings, parameters=params,
                    loss=loss, fit=fit, details=details, data_name=pr.data.name)


def _rms(x):
    # the root mean square |x| by one BLAS dot product (np.mean of np.abs(x)**2 costs four calls)
    return math.sqrt(np.vdot(x, x).real / x.size)     # math.sqrt: the same IEEE root, no ufunc call


def _weight_name(weight):
    if isinstance(weight, str):
        return weight.lower()
    return "array"


def _scalar_poles(pr, theta):
    """Poles (in the scaled model variable) of a one-row MFD: roots of xi^a A(xi^-1)."""
    a_coef = theta[0, pr.m * pr.b:]
    return np.roots(np.concatenate([[1.0], a_coef])) if a_coef.size else np.zeros(0, complex)


def _stable_roots(pr, r):
    """Boolean mask: roots (scaled variable) inside the stability region of the domain."""
    if pr.domain == "continuous":
        return stable_poles(r, discrete=False)
    # delta operator: z = 1 + Ts xi0 r
    return stable_poles(r if pr.domain == "discrete" else 1 + pr.Ts * pr.xi0 * r, discrete=True)


def _reflect_scalar(pr, theta):
    """Reflect the unstable roots of a scalar denominator and re-fit B by linear least squares."""
    r = _scalar_poles(pr, theta)
    bad = ~_stable_roots(pr, r)
    if not bad.any():
        return theta, 0
    if pr.domain == "continuous":
        r[bad] = -np.conj(r[bad])
        on = bad & ~stable_poles(r, discrete=False)   # mirrored onto the boundary: pulled inside
        r[on] -= 1e-6 * np.maximum(1.0, np.abs(r[on]))
    else:
        z = r if pr.domain == "discrete" else 1 + pr.Ts * pr.xi0 * r
        z[bad] = (1 - 1e-6) / np.conj(z[bad])   # a margin beyond engines.lti.STABILITY_TOL
        r = z if pr.domain == "discrete" else (z - 1) / (pr.Ts * pr.xi0)
    a_new = np.real(np.poly(r))[1:]
    th = theta.copy()
    th[0, pr.m * pr.b:] = a_new
    Ax = 1.0 + pr.Z[:, 1:pr.a + 1] @ a_new
    Ainv = (1.0 / Ax)[:, None, None]
    idx = np.arange(pr.npar_full)
    bcols = np.flatnonzero(pr.free & (idx < pr.m * pr.b))
    M = pr.regressor(pr.G, Ainv, cols=bcols)
    vec, _, _ = _lstsq(_ri(M), _ri(pr.SG.transpose(0, 2, 1).reshape(-1)))
    full = th.flatten(order="F")
    full[bcols] = vec
    return full.reshape(pr.p, pr.nc, order="F"), int(bad.sum())


def _model_xi_of(data, settings):
    if settings["domain"] == "continuous":
        return 1j * data.omega
    return np.exp(1j * data.omega * settings["Ts"])
