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

import functools
import math

import warnings

import numpy as np
from typing import Any
from scipy import linalg, signal

import control

from ..checks import as_callable, as_choice, as_float, as_int
from ..data import DataError, FreqData
from ..estimate.structures import Estimate
from ..lti import minreal_abcd, resolvent_response, stable_poles, tf_q
from ..optimize import levenberg_marquardt
from ..poly import _factor_products
from ..types import ArrayLike, LTIModel, Progress
from . import vf as _vf
from . import uncertainty as _fq_unc
from .weights import (inverse_weight, smooth, integrate, differentiate, shape,
                             weight_array)
from .formats import (from_mvfr, to_mvfr, from_freqfunc, to_freqfunc, from_varying,
                        to_varying)

__all__ = [
    "fit_ls", "fit_max", "criterion", "inverse_weight", "smooth", "integrate", "differentiate",
    "shape", "from_mvfr", "to_mvfr", "from_freqfunc", "to_freqfunc", "from_varying",
    "to_varying", "DataError",
]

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
_EPS = float(np.finfo(float).eps)
# python-control's tolerance for making near-real poles real (statesp._common_den / tf2ss)
_IMAG_TOL = 2 * np.sqrt(_EPS)
_TINY = float(np.finfo(float).tiny)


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
# least squares: SK iterations + Gauss-Newton  ([MFD] §4)
# ============================================================================================
def _sk(pr, iterations, tol, progress, p0=0.0, p1=1.0, Ainv0=None):
    """Sanathanan-Koerner iterations from a Levy start; returns best theta, J, history, conds."""
    if Ainv0 is None:
        Ainv = np.broadcast_to(np.eye(pr.p), (pr.K, pr.p, pr.p)).copy()  # Levy: A_prev = I
    else:
        Ainv = Ainv0
    hist, conds = [], []
    best_theta, best_J = None, np.inf
    J_prev = np.inf
    stale = 0
    for t in range(iterations):
        M = pr.regressor(pr.G, Ainv)
        y = pr.target(Ainv)
        vec, cond, rank = _lstsq(_ri(M), _ri(y))
        theta = pr.theta_of(vec)
        P, Ainv_new = pr.response(theta)
        J = pr.J(P)
        hist.append(J)
        conds.append(cond)
        if J < best_J:
            best_theta, best_J, stale = theta, J, 0
        else:
            stale += 1  # SK may wander (no convergence guarantee): stop after 5 non-improving steps
        if progress is not None:
            progress(p0 + (p1 - p0) * (t + 1) / iterations, f"SK iteration {t + 1}: J = {J:.6g}")
        if Ainv_new is None:
            break  # A(xi^-1) singular at a data point: no further SK weighting possible
        if (J <= _EXACT * pr.J0 or stale >= 5
                or (np.isfinite(J_prev) and abs(J_prev - J) <= tol * J_prev)):
            break
        J_prev = J
        Ainv = Ainv_new
    if best_theta is None:
        raise DataError("the SK iteration failed (the fitted denominator is singular at the data "
                        "frequencies); lower the orders or change the weighting")
    return best_theta, best_J, hist, conds


def _spread_start(pr):
    """A_prev^-1 (K, p, p) for an SK start from lightly damped poles spread over the band.

    The vector-fitting start (Gustavsen & Semlyen 1999): ``na // 2`` complex pairs
    ``-w_k / 100 +- i w_k`` with ``w_k`` log-spaced inside the data band (plus one real pole at the
    band's geometric mean for odd ``na``), mapped to the model variable, times the identity.
    Levy's start weights the equation error by ``|A(xi)|``, which with noise on lightly damped
    modes can leave SK wandering far from the minimum (found on a two-mode continuous-time FRF
    with 2 % noise: fit 2 % from Levy, 99 % from this start).
    """
    n = pr.a
    w = pr.data.omega
    w = w[w > 0]
    if n == 0 or w.size == 0:
        return None
    if pr.domain != "continuous":
        w = w[w < np.pi / pr.Ts]
        if w.size == 0:
            return None
    lo, hi = float(w.min()), float(w.max())
    wk = np.geomspace(lo, hi, n // 2 + 2)[1:-1] if n >= 2 else np.empty(0)
    sl = [x * (-0.01 + 1j) for x in wk] + [x * (-0.01 - 1j) for x in wk]
    if n % 2:
        sl.append(-np.sqrt(lo * hi) + 0j)
    s = np.asarray(sl[:n])
    if pr.domain == "continuous":
        poles = s
    else:
        z = np.exp(s * pr.Ts)
        poles = z if pr.domain == "discrete" else (z - 1.0) / pr.Ts
    poles = poles / pr.xi0
    A0 = np.prod(1.0 - poles[None, :] / pr.xi[:, None], axis=1)  # monic in xi^-1
    if not np.all(np.isfinite(A0)) or np.any(A0 == 0):
        return None
    return (1.0 / A0)[:, None, None] * np.eye(pr.p)[None]


def _sk_best(pr, iterations, tol, progress=None, p0=0.0, p1=1.0):
    """SK from Levy's start and, unless that is exact, from :func:`_spread_start`; the best on J."""
    pm = p0 + (p1 - p0) / 2
    theta, J, hist, conds = _sk(pr, iterations, tol, progress, p0, pm)
    start = "levy"
    if J > _EXACT * pr.J0:
        Ainv0 = _spread_start(pr)
        if Ainv0 is not None:
            try:
                theta2, J2, hist2, conds2 = _sk(pr, iterations, tol, progress, pm, p1, Ainv0=Ainv0)
            except DataError:
                theta2, J2, hist2, conds2 = None, np.inf, [], []
            if J2 < J:
                theta, J, start = theta2, J2, "spread poles"
            hist, conds = hist + hist2, conds + conds2
    return theta, J, hist, conds, start


def _spread_gn(pr, iterations, tol):
    """Gauss-Newton on J from the spread-pole denominator of :func:`_spread_start` and its
    least-squares numerator (scalar denominator, no structure or input/output weighting only).

    With strong noise (~10 % relative) on lightly damped modes both SK runs can wander; a
    Gauss-Newton descent from well-placed poles does not depend on the SK fixed point (two-mode
    FRF, 10 % noise, inverse weight: J 177 from SK, 4.0 = the noise level from here).
    Returns (theta, J, history) or None.
    """
    if pr.p != 1 or pr.m != 1 or not pr.free.all() or pr.Wo is not None or pr.Wi is not None:
        return None
    Ainv0 = _spread_start(pr)
    if Ainv0 is None:
        return None
    Ainv0 = Ainv0[:, 0, 0]
    S = pr.S[:, 0, 0]
    Zb = pr.Z[:, pr.d:pr.d + pr.b]
    beta = _lstsq(_ri((S * Ainv0)[:, None] * Zb), _ri(S * pr.G[:, 0, 0]))[0]
    alpha = _lstsq(_ri(pr.Z[:, 1:pr.a + 1]), _ri(1.0 / Ainv0 - 1.0))[0]
    theta = pr.theta_of(np.concatenate([beta, alpha]))
    P, _ = pr.response(theta)
    J = pr.J(P)
    if not np.isfinite(J):
        return None
    return _gauss_newton(pr, theta, J, iterations, tol)


def _gauss_newton(pr, theta, J, iterations, tol, progress=None, p0=0.0, p1=1.0, guard=None):
    """Levenberg-Marquardt on the true weighted criterion J (analytic Jacobian;
    :func:`engines.optimize.levenberg_marquardt`).

    ``guard(theta) -> bool`` rejects trial steps (used to stay in the stable region).
    """
    cache: dict = {}

    def resjac(vec, jac=True):
        key = vec.tobytes()
        if key not in cache:    # the accepted trial's response is reused for its Jacobian
            cache.clear()
            cache[key] = pr.response(pr.theta_of(vec))
        P, Ainv = cache[key]
        if P is None:
            return np.array([np.inf]), None
        e = _ri(pr.werr(P).transpose(0, 2, 1).reshape(-1))
        # d(weighted error)/d theta = -regressor: the prediction's derivative, as the LM wants
        return e, (_ri(pr.regressor(P, Ainv)) if jac else None)

    def prog(it, V):
        progress(p0 + (p1 - p0) * it / iterations, f"Gauss-Newton step {it}: J = {V:.6g}")

    res = levenberg_marquardt(
        resjac, theta.flatten(order="F")[pr.free], iterations, tol=tol, floor=_EXACT * pr.J0,
        feasible=None if guard is None else (lambda v: guard(pr.theta_of(v))),
        mu0=1e-6, max_tries=8, progress=prog if progress is not None else None)
    return pr.theta_of(res.x), res.cost, res.history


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
    res = _vf.fit(spec, n, iterations, refine, tol, stable, cb)
    rank_info = None
    if pr.p * pr.m > 1 and n:
        # the residue ranks the data support: noise makes every residue matrix full rank
        C, P, J, rk, rank_info = _vf.truncate_ranks(spec, res.poles, res.C, pr.p, pr.m,
                                                    n + res.C.size)
        if rank_info["dropped_terms"]:
            C, P, J = _vf.refit_low_rank(spec, res.poles, C, pr.p, pr.m, rk)
        rank_info["J_after"] = J
        res = _vf.VFResult(res.poles, C, P, J, res.history, res.lm_history, res.start, res.flipped,
                           res.swaps)
    A, B, C, D, ranks = _vf.realise(res.poles, res.C, pr.p, pr.m, spec.rd)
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
    All products ``prod_{j != k} f_j`` (and ``a``) come from :func:`engines.poly._factor_products`.
    Returns ``a`` (n + 1,) and the numerators (E, n + 1), descending powers of xi (= ascending
    powers of xi^-1).
    """
    nr, nc = poles.real.size, poles.cplx.size
    n, nf = nr + 2 * nc, nr + nc
    C = np.asarray(C, float)
    cr, ci = poles.cplx.real, poles.cplx.imag
    # the factors' coefficients as python floats (the same float64 operations as on arrays;
    # _factor_products loops over them one by one)
    crl, cil = cr.tolist(), ci.tolist()
    lin = [-r for r in poles.real.real.tolist()] + [-2.0 * c for c in crl]
    quad = [0.0] * nr + [c * c + d * d for c, d in zip(crl, cil)]
    # columns 0..nf-1: prod_{j != k} f_j, column nf: a; monic, from the top (degree n - 1 or n - 2)
    Pr = _factor_products(lin, quad, n)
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


# ============================================================================================
# public API
# ============================================================================================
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
    settings = {"na": pr.orders["na"], "nb": pr.orders["nb"], "d": pr.orders["d"],
                "weight": _weight_name(weight), "mfd": pr.mfd, "domain": pr.domain,
                "Ts": pr.Ts, "iterations": iterations, "tol": tol, "refine": refine,
                "stable": stable, "structure": structure is not None,
                "io_weighting": w_out is not None or w_in is not None, "basis": basis}
    if basis == "partial_fraction":
        details, res, spec, abcd, dd = _fit_pf(pr, iterations, tol, refine, stable, progress)
        est = _assemble_pf(pr, details, res, spec, abcd, dd, "freqid.ls", settings, stable)
        _fq_unc.defer(est, pr)  # Gauss-approximation covariance on first use (engines.freqid.uncertainty)
        if progress is not None:
            progress(1.0, f"done: J = {est.loss:.6g}")
        return est
    weight_is_none = isinstance(weight, str) and weight.lower() == "none"
    frac = 0.8 if refine else 1.0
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
    gn_hist = []
    if refine and J > _EXACT * pr.J0:
        theta, J, gn_hist = _gauss_newton(pr, theta, J, refine, tol, progress, frac, 1.0)
    # Gauss-Newton from other starts (rescues fits of noisy lightly damped modes); only when the
    # fit is not already within 0.1 % relative weighted error, to keep near-exact fits cheap.
    # They stop at a looser tolerance: they only have to beat the SK start.
    rescue = refine and J > 1e-6 * pr.J0
    tol_alt = max(tol, 1e-6)
    if rescue:
        alt = _spread_gn(pr, 5 * refine, tol_alt)
        if alt is not None and alt[1] < J:
            theta, J, gn_hist = alt
            start = "spread poles + Gauss-Newton"
        if weight_is_none and structure is None and w_out is None and w_in is None:
            # the mirror of the unweighted retry above: the relative (inverse-weighted) fit of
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
    _fq_unc.defer(est, pr)  # Gauss-approximation covariance on first use (engines.freqid.uncertainty)
    if progress is not None:
        progress(1.0, f"done: J = {est.loss:.6g}")
    return est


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
    spec, n, dd = _pf_spec(pr)
    enforce = "enforce" if stable else None
    guard_ok = (lambda q: _vf.bounded(spec, q) and (not stable or _vf.is_stable(spec, q)))  # noqa: E731
    res = _vf.fit(spec, n, 20, 10, 1e-10, enforce)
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
    out = _vf.VFResult(poles, C, P, J, res.history, res.lm_history, res.start, res.flipped)
    return out, spec, dd, hist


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
    p, m = data.shape
    ests, hists = [], []
    for i in range(p):          # loop over elements (element-wise MIMO fit)
        for j in range(m):
            sub = FreqData(data.omega, data.H3[i, j], Ts=data.Ts, name=data.name)
            pr = _Problem(sub, na, nb, d, S_all[i, j], "left", domain)
            k0 = (i * m + j) / (p * m)
            settings = {"na": pr.orders["na"], "nb": pr.orders["nb"], "d": pr.orders["d"],
                        "weight": _weight_name(weight), "domain": pr.domain, "Ts": pr.Ts,
                        "iterations": iterations, "refine": refine, "tol": tol, "stable": bool(stable),
                        "n_sides": n_sides, "basis": basis}
            if basis == "partial_fraction":
                res, spec, dd, hist = _max_pf(pr, iterations, refine, tol, stable, n_sides, progress,
                                              k0, k0 + 1 / (p * m))
                A, B, C, D, ranks = _vf.realise(res.poles, res.C, 1, 1, spec.rd)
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
            ests.append(e)
            hists.append(hist)
    if p * m == 1:
        est = ests[0]
        est.loss = est.details["max_weighted_error"]
        return est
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


def _model_xi_of(data, settings):
    if settings["domain"] == "continuous":
        return 1j * data.omega
    return np.exp(1j * data.omega * settings["Ts"])
