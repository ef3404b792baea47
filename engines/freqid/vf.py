"""Pole relocation in a partial-fraction basis for FREQID's least-squares fit (vector fitting).

The polynomial MFD of [MFD] is iterated in powers of ``xi^-1``; at order 30 and beyond (or on
wide bands) that basis is numerically rank deficient even after frequency and column scaling. This
module does the iterations in the basis of partial fractions ``1 / (xi - a_k)`` on the current
poles instead, which stays conditioned at order 100 as long as the poles stay distinct:

* **Relaxed vector fitting** (Gustavsen & Semlyen, "Rational approximation of frequency domain
  responses by vector fitting", IEEE Trans. Power Delivery 14(3), 1999; Gustavsen, "Improving the
  pole relocating properties of vector fitting", IEEE Trans. Power Delivery 21(3), 2006): with the
  scaling function ``sigma = sum c~_k phi_k + d~`` and the relaxation row
  ``Re sum_k sigma(xi_k) = K``, the new poles are the zeros of ``sigma``, computed as the
  eigenvalues of ``A - b c~^T / d~`` of its real state-space form. Complex pairs are stacked in
  the real form ``phi = 1/(xi-a) + 1/(xi-a*)``, ``i/(xi-a) - i/(xi-a*)`` (Gustavsen & Semlyen
  1999, appendix), so every unknown is real.
* **Shared poles across MIMO elements** with the QR-based fast solve of Deschrijver, Mrozowski,
  Dhaene & De Zutter, "Macromodeling of multiport systems using a fast implementation of the
  vector fitting method", IEEE MWCL 18(6), 2008: one QR per element eliminates the residue
  unknowns, only the ``n + 1`` unknowns of ``sigma`` are solved jointly.
* The **weights** are FREQID's Schur weights ``S_ij(w_k)``, so the relocation minimises the same
  weighted equation error as SK, linearised at the current poles (SK and VF have the same fixed
  points in exact arithmetic; only the basis differs).
* **Several starts** (complex poles log- and linearly spread over the band with damping 1 %, and
  real poles log-spread; Gustavsen & Semlyen 1999 §4): all are relocated a few times, the best on
  the true criterion is continued.
* Then **Levenberg–Marquardt on the true criterion** ``J`` over the poles only, the residues
  being eliminated (variable projection, Golub & Pereyra 1973) with Kaufman's Jacobian
  approximation (Kaufman, BIT 15, 1975); the real parameters are the real poles and the
  real/imaginary parts of the upper complex poles.
* **Stability**: ``flip`` mirrors unstable poles into the stability region (continuous:
  ``-conj(a)``; discrete: ``1 / conj(a)``; delta: the disc of ``z = 1 + T delta``); residues are
  always re-fitted after a flip. ``enforce`` flips after every relocation and rejects
  Levenberg–Marquardt steps that leave the stability region.

* **LM seeds on noisy data**: when the relocation ends fluctuating (cycling between pole sets,
  as on noisy measured resonators), two LM steps from each of a few distinct relocation iterates
  rank their basins (a relocation iterate's own J does not), and the best is continued.
* **Greedy pole swaps** (continuous time): poles the fit left parked outside the band (a real
  pole beyond a factor 3 of the band's edges, taken with the next real one farthest out, or a
  complex pair) are moved, when the error peaks at one frequency (20 times its mean: an
  unfitted mode), as one lightly damped pair to that frequency, and LM runs from there; the swap
  is kept when J drops. Placing new degrees of freedom where the error is largest is AAA's rule
  for its support points (Nakatsukasa, Sete &
  Trefethen, "The AAA algorithm for rational approximation", SIAM J. Sci. Comput. 40(3), 2018);
  vector fitting has no such move and needs tens of relocations across a plateau of J to bring a
  pair split into two real poles back into the band, if it does at all.
* **Iterative refinement** of the residues of fits exact to rounding (one residue fit of the
  residual, added): the last digits of the least-squares solve.

Stopping the relocation (``_run``): a fixed point, patience with the best J (steps that move a
pole by more than 1 % count a quarter, a steady drift within 1 % of the best J nothing, while J
fluctuates on noisy data),
smooth convergence on data without visible noise, linear convergence (pole steps and decreases
of J shrinking at one rate, the predicted rest of the descent below a tenth of the tolerance: LM
finishes faster), the rounding level (where a gain below 10 % is no progress). A further start
more than 10 times behind the primary start's J at the same step is dropped. (Choice: a J that
rises at one rate above the best iterate is *not* a reason to stop: on one of six order-100
noisy seeds it rose for three steps and then fell to half.)

How the numbers are obtained (speed: ``python -m bench.freqid``). Every least-squares problem is
real-valued in the **row-interleaved** form of its complex design (``Re`` and ``Im`` of each
frequency in turn), which is the complex array's own memory, built in Fortran order so that
LAPACK factors it in place; only R is formed (``geqrf``, :func:`engines.optimize.qr_r`), the
residue fit reads its solution and residual off R of ``[M | y]``, and the variable-projection
Jacobian is projected by the semi-normal equations ``M R^-1 R^-T M^T`` (no Q). Small solves call
LAPACK directly (``trtrs``, ``geev``, ``gelsy``): at 10–200 frequencies a relocation step is then
0.15 ms instead of 0.3–0.6 ms, at 10,000 frequencies 22 ms instead of 52–63 ms (the stacked copies
cost as much as the QR). Relocation hands over to LM as soon as J converges smoothly on data without
visible noise, and LM stops before a trial when the Gauss–Newton step predicts less than its
tolerance, or when J converges linearly with a small predicted rest; a rejected LM trial is
followed by one a quarter as long (the damping read off the step's SVD). The relocation's QR of
``[W Phi | -W G sigma-basis]`` contains the residue fit at its input poles (the numerator columns
come first, sigma's constant column is ``-W G``): on small problems it is kept for the best poles
and LM starts from it without a residue fit of its own.

The relative degree of FREQID's orders (``na - nb`` for SISO, ``d`` for MIMO MFDs) is kept: a
feed-through column only for relative degree 0, and for relative degree ``r >= 2`` the linear
constraints ``sum_k r_k a_k^j = 0``, ``j = 0..r-2`` (the first Markov parameters vanish) on the
residues by a null-space basis. Pure delays (discrete time) multiply the basis by ``xi^-d``.

All computations are in the scaled variable ``xi / xi0`` of :class:`engines.freqid._Problem`.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np
from scipy import linalg

from ..lti import stable_poles
from ..optimize import levenberg_marquardt, qr_r
from ..types import ArrayLike, BoolArray, ComplexArray, FloatArray

__all__: list[str] = []  # internal module: FREQID's public names live in engines.freqid

_LM_MU0 = 1e-8
# damping reduction after an accepted step (3 rather than 10: fewer rejected trials, each of
# which costs a residue fit)
_LM_MU_DOWN = 3.0
# LM stops when a step improves J by less than this (relative): far below any visible change
_LM_TOL = 1e-7
# ... or when its last _LM_WINDOW steps together improved J by less than this (relative): slow
# linear convergence at the noise floor (RMS error then within 0.5 % of the limit). Two steps
# since the relocation hands over on quiet data only below a gain of _VF_TOL_QUIET (with 1e-3
# there, three were needed: delay_short.s1p came out at 1.0000005 of vector fitting's RMS)
_LM_WINDOW, _LM_WINDOW_TOL = 2, 1e-2
# ... or when J converges linearly with a predicted rest below this (relative; RMS error within
# 0.05 % of the limit: ind.s2p, K = 10, 5 steps instead of 7)
_LM_REST = 1e-3
# a rejected LM trial is followed by one whose step is this fraction as long (see
# engines.optimize.levenberg_marquardt's shrink: from a converged relocation the first trials at
# 1e-8 ... 1e-5 damping were rejected in turn, their steps all about as long)
_LM_SHRINK = 0.25
# ... or when J is below this fraction of the weighted data energy (exact to rounding)
_LM_EXACT = 1e-20
# poles are kept within this factor of the largest |xi| (see bounded)
_POLE_BOUND = 1e3
# relocations keep their residue fit (the QR factors) for LM's start up to this many entries in a
# design (2K x nn): a residue fit is a large part of the cost of small problems only
_KEEP_SIZE = 100_000


@dataclass
class Poles:
    """Poles in the scaled variable: real ones and the upper members of complex pairs."""

    real: np.ndarray
    cplx: np.ndarray
    # the residue fit at these poles from the QR of the relocation that evaluated them (small
    # problems; see relocate): (spec, per element (Md, Rd, rhs), the design before N, N)
    fit: Any = field(default=None, repr=False, compare=False)

    @property
    def n(self) -> int:
        return self.real.size + 2 * self.cplx.size

    def all(self) -> ComplexArray:
        return np.concatenate([self.real.astype(complex), self.cplx, np.conj(self.cplx)])

    def theta(self) -> FloatArray:
        return np.concatenate([self.real.real, self.cplx.real, self.cplx.imag])

    def with_theta(self, th: FloatArray) -> Poles:
        nr, nc = self.real.size, self.cplx.size
        return Poles(th[:nr].copy(), th[nr:nr + nc] + 1j * th[nr + nc:])


@dataclass
class Spec:
    """The fitting problem in the scaled variable (elements e = 0..E-1 of the response)."""

    xi: np.ndarray          # (K,) scaled model variable at the data points
    G: np.ndarray           # (K, E) data
    W: np.ndarray           # (K, E) real non-negative weights
    rd: int                 # relative degree of the rational part (0: feed-through)
    delay: np.ndarray       # (K,) factor xi^-d of the discrete-time pure delays (ones if none)
    region: str             # "continuous", "discrete" or "delta"
    Tsc: float = 0.0        # delta: T * xi0 (stability disc |1 + Tsc a| < 1)
    band: tuple = (1e-1, 1e1)
    extra: dict = field(default_factory=dict)


# ---------------------------------------------------------------------------------------------
# basis, residues, criterion
# ---------------------------------------------------------------------------------------------
def basis(xi: ComplexArray, poles: Poles, ones: bool = False) -> FloatArray:
    """Real-form partial-fraction basis (K, n): real poles, then per pair phi1, phi2; with
    ``ones`` a last column of ones (the constant of sigma and of a biproper numerator)."""
    K = xi.size
    nr, nc = poles.real.size, poles.cplx.size
    # built column by column in a (n, K) array, returned as its transpose: the stacked real
    # designs (_stacked) copy columns, contiguous then
    Phi = np.empty((nr + 2 * nc + int(ones), K), complex)
    if ones:
        Phi[-1] = 1.0
    # 1 / (xi - p) for the real poles, the upper and the lower members at once (called at every
    # relocation and LM trial: few array operations)
    D = np.subtract.outer(np.concatenate([poles.real, poles.cplx, poles.cplx.conj()]), xi)
    np.divide(-1.0, D, out=D)   # (np.reciprocal rounds differently)
    Phi[:nr] = D[:nr]
    if nc:
        u, v = D[nr:nr + nc], D[nr + nc:]
        np.add(u, v, out=Phi[nr:nr + nc])
        np.multiply(np.subtract(u, v), 1j, out=Phi[nr + nc:nr + 2 * nc])
    return Phi.T


def _constraints(poles, rd):
    """Rows L (rd-1, n) with L c = 0 <=> the first rd-1 Markov parameters of sum c phi vanish."""
    if rd < 2:
        return None
    j = np.arange(rd - 1)[:, None]
    cols = [poles.real.real[None, :] ** j]
    if poles.cplx.size:
        pj = poles.cplx[None, :] ** j
        cols += [2.0 * pj.real, -2.0 * pj.imag]
    return np.hstack(cols)


def _design(spec, poles, Phi=None):
    """Numerator design (K, nn) complex and the null-space map N (n_free -> nn) or None.

    ``Phi`` (the plain basis on ``poles``) is reused when the caller has it already.
    """
    if Phi is None:
        Phi = basis(spec.xi, poles, ones=spec.rd == 0)
    elif spec.rd == 0:
        Phi = np.hstack([Phi, np.ones((spec.xi.size, 1))])
    if spec.extra.get("has_delay", True):
        Phi = Phi * spec.delay[:, None]
    L = _constraints(poles, spec.rd)
    N = None
    if L is not None and L.shape[0]:
        N = linalg.null_space(L / np.maximum(np.abs(L).max(axis=1, keepdims=True), 1e-300))
    return Phi, N


def _stacked(*blocks):
    """Real form of the complex column blocks: a (2K, c) Fortran array whose rows are ``Re`` and
    ``Im`` of each frequency in turn (row-interleaved). A block is a (K, c_i) array or a pair
    ``(v, B)`` for the row-scaled block ``v[:, None] * B`` (formed in place).

    A row permutation of ``[Re; Im]`` changes neither the least-squares solution nor R, and the
    interleaved form is the complex array's own memory (``view(float)``): one copy per block,
    and LAPACK's QR then works on it in place (at K = 10,000 the copies of the stacked form cost
    as much as the QR itself). Residual vectors that go with it: :func:`_real`.
    """
    mats = [b[1] if isinstance(b, tuple) else b for b in blocks]
    K = mats[0].shape[0]
    T = np.empty((sum(m.shape[1] for m in mats), K), complex)
    j = 0
    for b, m in zip(blocks, mats):   # loop over the (two or three) column blocks
        c = m.shape[1]
        if isinstance(b, tuple):
            np.multiply(m.T, b[0], out=T[j:j + c])
        else:
            T[j:j + c] = m.T
        j += c
    return T.view(float).T


def _real(z):
    """Row-interleaved real form of a complex vector (K,): ``[Re z_0, Im z_0, Re z_1, ...]``."""
    return np.ascontiguousarray(z, complex).view(float)


_TRTRS, _GEEV, _GELSY, _GELSY_LWORK = linalg.get_lapack_funcs(
    ("trtrs", "geev", "gelsy", "gelsy_lwork"), (np.zeros(1),))
_gelsy_lwork = functools.lru_cache(maxsize=64)(   # workspace sizes by shape (bounded)
    lambda m, n, rcond: int(_GELSY_LWORK(m, n, 1, rcond)[0]))


def _trsolve(R, y, trans=0):
    """``R x = y`` (``trans=1``: ``R^T x = y``), R upper triangular: LAPACK trtrs directly
    (scipy's solve_triangular costs tens of microseconds of checks on these small systems)."""
    x, info = _TRTRS(R, y, lower=0, trans=trans)
    if info != 0:
        raise np.linalg.LinAlgError(f"trtrs: singular triangular factor (info {info})")
    return x


def _eigvals(A):
    """Eigenvalues of a small real matrix (LAPACK geev, no eigenvectors)."""
    if A.shape[0] == 0:
        return np.zeros(0, complex)
    wr, wi, _, _, info = _GEEV(A, compute_vl=0, compute_vr=0)
    if info != 0:
        return np.full(A.shape[0], np.nan + 0j)
    return wr + 1j * wi


def _column_norms(R):
    """Norms of the columns of R (= of the design's columns), zeros replaced by 1."""
    sc = np.sqrt(np.einsum("ij,ij->j", R, R))
    sc[sc == 0] = 1.0
    return sc


def _regularity(R, sc):
    """How regular the square upper-triangular R is on the column-normalised scale: the smallest
    ``|R_jj| / ||R_j||`` relative to the largest (1 for an empty R; ``sc`` the column norms).
    The factors below come from QRs without column scaling (Householder QR is column-wise
    backward stable: scaling would not change R beyond rounding), so ranks are judged here."""
    dR = np.abs(R.diagonal()) / sc
    if not dR.size:
        return 1.0
    return float(dR.min()) / max(float(dR.max()), 1e-300)


def _solve_upper(R, y, ratio=None):
    """``R x = y`` for the upper-triangular R of a least-squares problem; minimum norm where R
    is (numerically) singular (``ratio``: its :func:`_regularity` if known)."""
    if R.shape[0] < R.shape[1]:   # fewer real equations than unknowns
        return _lsq(R, y)
    if ratio is None:
        ratio = _regularity(R, _column_norms(R))
    if ratio > 1e-13:
        return _trsolve(R, y)
    # (near-)coincident poles: minimum-norm solution of the column-scaled problem
    sc = _column_norms(R)
    return _lsq(R / sc, y, 1e-13) / sc


def _ri(M):
    return np.concatenate([M.real, M.imag], axis=0)


def _sse(spec: Spec, P: ComplexArray) -> float:
    """J of the model response ``P`` (K, E): the weighted squared error ``sum |W (G - P)|^2``."""
    r = (spec.W * (spec.G - P)).ravel()
    return float(np.vdot(r, r).real)


def residues(spec: Spec, poles: Poles, want_q: bool = False) -> tuple[Any, ...]:
    """Weighted LS residues for given poles, per element.

    Returns ``C`` (E, nn) coefficients (the last column is the feed-through for rd = 0), the model
    response (K, E), ``J`` and, with ``want_q``, per element the triple (weighted real design ``M``,
    its R factor, R's :func:`_regularity`) that the variable-projection Jacobian projects with
    (semi-normal equations: ``M R^-1 R^-T M^T``, no Q is formed).
    """
    kept = poles.fit if poles.fit is not None and poles.fit[0] is spec else None
    if kept is not None:   # the relocation at these poles made the QR already
        _, factors, Phi, N = kept
    else:
        Phi, N = _design(spec, poles)
        factors = _residue_factors(spec, Phi if N is None else Phi @ N, want_q)
    C = np.zeros((spec.G.shape[1], Phi.shape[1]))
    Qs: list[tuple[np.ndarray, np.ndarray, float]] = []
    for e, (Md, Rd, rhs) in enumerate(factors):  # loop over the (few) response elements
        nd = Rd.shape[1]
        ratio = _regularity(Rd, _column_norms(Rd)) if Rd.shape[0] == nd else 0.0
        x = _solve_upper(Rd, rhs, ratio)
        C[e] = x if N is None else N @ x
        if want_q:
            Qs.append((Md, Rd, ratio))
    P = Phi @ C.T
    J = _sse(spec, P)
    if not math.isfinite(J):
        J = np.inf
    return (C, P, J, Qs) if want_q else (C, P, J)


def _residue_factors(spec: Spec, D: ComplexArray, want_md: bool) -> list[tuple[Any, Any, Any]]:
    """Per element the weighted real design ``W D`` (with ``want_md``, else None), the R factor of
    its QR and ``Q^T W G``: the residue fit's least-squares problem in triangular form (the form
    :func:`relocate` also leaves in ``Poles.fit``)."""
    nd = D.shape[1]
    out = []
    for e in range(spec.G.shape[1]):  # loop over the (few) response elements
        w = spec.W[:, e]
        M = _stacked((w, D), (w * spec.G[:, e])[:, None])
        Md = M[:, :nd].copy() if want_md else None   # the QR below overwrites M
        R = qr_r(M, overwrite=True)
        out.append((Md, R[:nd, :nd], R[:nd, nd]))
    return out


def basis_response(spec: Spec, poles: Poles, C: FloatArray) -> ComplexArray:
    """Model response (K, E) of residues ``C`` (E, nn) on ``poles`` (feed-through, delays)."""
    return _design(spec, poles)[0] @ C.T


def reweighted(spec: Spec, factor: FloatArray) -> Spec:
    """The problem with its weights multiplied by ``factor`` (K,) (e.g. Lawson's weights)."""
    # values cached in extra depend on the weights: the new problem starts without them
    extra = {k: v for k, v in spec.extra.items() if k not in ("relax_scale", "noise_floor")}
    return replace(spec, W=spec.W * factor[:, None], extra=extra)


# ---------------------------------------------------------------------------------------------
# pole relocation (relaxed VF) and stability
# ---------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=64)   # bounded: one entry per pole structure met
def _sigma_index(nr, nc):
    """The flat positions of _sigma_ss's A and its b (read-only, shared between calls)."""
    n = nr + 2 * nc
    # state order matches the basis order: phi1 of all pairs, then phi2 of all pairs; the
    # flat positions of the diagonal (real poles, phi1, phi2) and of the pairs' couplings
    ir, i1 = np.arange(nr), nr + np.arange(nc)
    i2 = i1 + nc
    b = np.zeros(n)
    b[:nr] = 1.0
    b[i1] = 2.0
    b.flags.writeable = False
    flat = np.concatenate([ir * (n + 1), i1 * (n + 1), i2 * (n + 1), i1 * n + i2, i2 * n + i1])
    return flat, b


def _sigma_ss(poles):
    """Real state-space (A, b) with c^T (xi I - A)^-1 b = sum c_k phi_k (Gustavsen's real form).

    ``b`` is shared between calls of one pole structure: read it, do not write it.
    """
    nr, nc = poles.real.size, poles.cplx.size
    n = nr + 2 * nc
    flat, b = _sigma_index(nr, nc)   # built once per structure (called at every relocation)
    A = np.zeros((n, n))
    re, im = poles.cplx.real, poles.cplx.imag
    A.flat[flat] = np.concatenate([poles.real.real, re, re, im, -im])   # one scatter
    return A, b


def _split_masks(wr: FloatArray, wi: FloatArray, tol: float = 1e-9) -> tuple[BoolArray, BoolArray, BoolArray]:
    """Masks of the real (``|Im| <= tol |lam|``), upper and lower members of eigenvalues
    ``wr + i wi``."""
    isreal = np.abs(wi) <= tol * np.maximum(np.hypot(wr, wi), 1e-300)
    notreal = ~isreal
    return isreal, notreal & (wi > 0), notreal & (wi < 0)


def split_poles(lam: ArrayLike, tol: float = 1e-9) -> Poles:
    """Eigenvalues -> Poles (pairs by their upper member); near-real ones are made real."""
    lam = np.asarray(lam, complex)
    isreal, upper, lower = _split_masks(lam.real, lam.imag, tol)
    real = np.sort(lam[isreal].real)
    up = lam[upper]
    lo = lam[lower]
    if up.size != lo.size:  # an unpaired member (rounding): pair by conjugating
        allc = np.concatenate([up, np.conj(lo)])
        allc = np.sort_complex(allc)
        up = allc[::2]
        if allc.size % 2:
            real = np.sort(np.concatenate([real, [allc[-1].real]]))
    return Poles(real, np.sort_complex(up))


def relocate(spec: Spec, poles: Poles, keep: bool = False) -> tuple[Poles | None, float]:
    """One relaxed vector-fitting step: (the zeros of the scaling function sigma, J at ``poles``).

    With ``keep`` (and a small problem: at most _KEEP_SIZE entries in a design) the residue fit
    at ``poles`` that this step's QR contains is stored in ``poles.fit``, for :func:`residues`.
    """
    Ps = basis(spec.xi, poles, ones=True)      # sigma's basis: partial fractions and 1
    n = Ps.shape[1] - 1
    N = None
    if spec.rd == 0 and not spec.extra.get("has_delay", True):
        Phi = Pn = Ps                            # the numerator's basis is the same
    else:
        Phi, N = _design(spec, poles, Ps[:, :n])
        Pn = Phi if N is None else Phi @ N
    nn = Pn.shape[1]
    K, E = spec.G.shape
    keep = keep and 2 * K * nn <= _KEEP_SIZE
    factors = []
    rows = []
    J = 0.0
    for e in range(E):  # loop over elements: QR eliminates the residues of each (fast VF)
        w = spec.W[:, e]
        M = _stacked((w, Pn), (-w * spec.G[:, e], Ps))
        Md = M[:, :nn].copy() if keep else None   # the QR below overwrites M
        R = qr_r(M, overwrite=True)
        if keep:
            # sigma's last basis function is 1: its column is -W G, so the residue fit's
            # right-hand side is the negated last column (the QR of the numerator columns is the
            # one residues() makes)
            factors.append((Md, R[:nn, :nn].copy(), -R[:nn, -1]))
        rows.append(R[nn:nn + n + 1, nn:])
        # the last column is -W G: its part orthogonal to the numerator columns is the residual
        # of the residue fit at the current poles, so J comes for free
        r = R[nn:, -1]
        J += float(r @ r)
    # relaxation (Gustavsen 2006, eq. 9): Re sum_k sigma(xi_k) = K, weighted like the data rows
    if "relax_scale" not in spec.extra:
        spec.extra["relax_scale"] = float(np.sqrt(np.sum(np.abs(spec.W * spec.G) ** 2))) / K
    scale = spec.extra["relax_scale"]
    rows.append(scale * Ps.real.sum(axis=0)[None, :])
    Mx = np.concatenate(rows, axis=0)
    y = np.zeros(Mx.shape[0])
    y[-1] = scale * K
    csc = np.sqrt(np.sum(Mx * Mx, axis=0))
    csc[csc == 0] = 1.0
    x = _lsq(Mx / csc, y) / csc
    ct, dt = x[:n], float(x[n])
    if not math.isfinite(dt) or abs(dt) < 1e-8 * max(1.0, float(np.abs(ct).max(initial=0.0))):
        # the relaxed solution is degenerate: fall back to the non-relaxed sigma (d~ = 1)
        R2 = Mx[:-1]
        x = _lsq(R2[:, :n] / csc[:n], -R2[:, n]) / csc[:n]
        ct, dt = x, 1.0
    if keep:
        poles.fit = (spec, factors, Phi, N)
    A, b = _sigma_ss(poles)
    A -= b[:, None] * (ct / dt)
    if not A.size:
        return Poles(np.zeros(0), np.zeros(0, complex)), J
    wr, wi, _, _, info = _GEEV(A, compute_vl=0, compute_vr=0)
    if info != 0 or not math.isfinite(float(np.add.reduce(wr) + np.add.reduce(wi))):
        return None, J
    # geev returns exact conjugate pairs (wi = +-b): split_poles' rule needs no pairing here
    isreal, up, _ = _split_masks(wr, wi)
    real, cplx = wr[isreal], wr[up] + 1j * wi[up]   # fresh arrays: sorted in place
    real.sort()
    cplx.sort()
    return Poles(real, cplx), J


def stable_mask(spec: Spec, lam: ComplexArray) -> BoolArray:
    lam = np.asarray(lam, complex)
    if spec.region == "continuous":
        return stable_poles(lam, discrete=False)
    # delta operator: z = 1 + Ts lambda
    return stable_poles(lam if spec.region == "discrete" else 1 + spec.Tsc * lam, discrete=True)


def bounded(spec: Spec, poles: Poles) -> bool:
    """True if no pole is further than _POLE_BOUND times the largest |xi| from the origin.

    A pole far outside the band only adds a constant (or a ramp) there: with a forbidden
    feed-through (relative degree >= 1) the descent would otherwise push a pole to infinity with an
    infinite residue to emulate one, and the realisation would lose every digit.
    """
    if "pole_bound" not in spec.extra:   # checked at every relocation and LM trial
        spec.extra["pole_bound"] = _POLE_BOUND * max(1.0, float(np.abs(spec.xi).max()))
    lim = spec.extra["pole_bound"]
    # a pair's members have one modulus: the upper members suffice (a NaN is not bounded)
    return bool(np.abs(poles.real).max(initial=0.0) <= lim and np.abs(poles.cplx).max(initial=0.0) <= lim)


def is_stable(spec: Spec, poles: Poles) -> bool:
    # a pair's members are both stable or both not: the upper members suffice
    return bool(np.all(stable_mask(spec, poles.real)) and np.all(stable_mask(spec, poles.cplx)))


def flip(spec: Spec, poles: Poles) -> tuple[Poles, int]:
    """Mirror unstable poles into the stability region; returns (poles, number flipped)."""
    if is_stable(spec, poles):
        return poles, 0
    if spec.region == "continuous":   # mirror: the real part negative (just left of 0 if it is 0)
        bad_r, bad_c = ~stable_mask(spec, poles.real), ~stable_mask(spec, poles.cplx)
        r = np.where(bad_r, -poles.real, poles.real)
        c = np.where(bad_c, -poles.cplx.conj(), poles.cplx)
        for x, bad in ((r, bad_r), (c, bad_c)):   # (two arrays) on the axis: pulled just inside
            on = bad & ~stable_mask(spec, x)
            if on.any():
                x[on] -= 1e-6 * np.maximum(np.abs(x[on]), 1e-6)
        return Poles(r, c), int(np.count_nonzero(bad_r)) + 2 * int(np.count_nonzero(bad_c))

    def fl(x):   # discrete time or delta operator: reflected into the unit disc
        x = np.asarray(x, complex).copy()
        bad = ~stable_mask(spec, x)
        if not bad.any():
            return x, 0
        z = x if spec.region == "discrete" else 1 + spec.Tsc * x
        zb = z[bad]
        zb = np.where(np.abs(zb) > 1, 1.0 / np.conj(zb), zb)
        # on the boundary: pulled just inside
        zb = np.where(np.abs(zb) >= 1 - 1e-9, zb * (1 - 1e-6) / np.abs(zb), zb)
        z[bad] = zb
        x = z if spec.region == "discrete" else (z - 1) / spec.Tsc
        return x, int(bad.sum())

    r, n1 = fl(poles.real)
    c, n2 = fl(poles.cplx)
    return Poles(r.real, c), n1 + 2 * n2


# ---------------------------------------------------------------------------------------------
# starts
# ---------------------------------------------------------------------------------------------
def starts(spec: Spec, n: int) -> list[tuple[str, Poles]]:
    """Starting pole sets (name, Poles): complex log- and linear-spread, real log-spread."""
    return [_start(spec, n, k) for k in range(_N_STARTS)]


_N_STARTS = 3


def _start(spec: Spec, n: int, k: int) -> tuple[str, Poles]:
    """The ``k``-th of :func:`starts` (made only when needed: the first start usually wins)."""
    lo, hi = spec.band
    npair = n // 2
    odd = n % 2
    if spec.extra.get("linear_grid") and k < 2:
        k = 1 - k   # linearly spaced data: linear spread first (as skrf)
    cp: np.ndarray
    rp: np.ndarray
    if k == 2:
        name, cp, rp = "log-spread real", np.zeros(0), (-np.geomspace(lo, hi, n) if n else np.zeros(0))
    else:
        if k == 0:
            name, beta = "log-spread complex", np.geomspace(lo, hi, npair) if npair else np.zeros(0)
        else:
            name, beta = "linear-spread complex", np.linspace(lo, hi, npair + 1)[1:] if npair else np.zeros(0)
        cp = beta * (-0.01 + 1j)
        rp = np.array([-np.sqrt(lo * hi)]) if odd else np.zeros(0)
    return name, _to_region(spec, Poles(rp.astype(float), cp.astype(complex)))


def _to_region(spec, poles_s):
    """Map start poles given in continuous-time scaled units to the model's variable."""
    if spec.region == "continuous":
        return poles_s
    T = spec.extra["T_unit"]   # sampling period in scaled units: z = exp(s T)
    r = np.exp(poles_s.real * T)
    c = np.exp(poles_s.cplx * T)
    if spec.region == "delta":
        r = (r - 1) / spec.Tsc
        c = (c - 1) / spec.Tsc
    return Poles(r.real, c)


# ---------------------------------------------------------------------------------------------
# Levenberg-Marquardt by variable projection
# ---------------------------------------------------------------------------------------------
def _dmodel(spec, poles, C):
    """d(model_e)/d theta (K, E, ntheta) complex, at residues C (E, nn).

    Built as an (E, ntheta, K) array and returned as its transposed view: the Jacobian's real
    stacked form (:func:`_stacked`) copies columns, contiguous then.
    """
    xi = spec.xi
    nr, nc = poles.real.size, poles.cplx.size
    K, E = spec.G.shape
    D = np.empty((E, nr + 2 * nc, K), complex)
    if nr:
        D[:, :nr] = C[:, :nr, None] / ((xi[None, :] - poles.real[:, None]) ** 2)[None]
    if nc:
        r = C[:, nr:nr + nc] + 1j * C[:, nr + nc:nr + 2 * nc]   # (E, nc)
        u2 = 1.0 / (xi[None, :] - poles.cplx[:, None]) ** 2     # (nc, K)
        v2 = 1.0 / (xi[None, :] - np.conj(poles.cplx)[:, None]) ** 2
        t1 = r[:, :, None] * u2[None]
        t2 = np.conj(r)[:, :, None] * v2[None]
        np.add(t1, t2, out=D[:, nr:nr + nc])
        np.multiply(np.subtract(t1, t2), 1j, out=D[:, nr + nc:])
    if spec.extra.get("has_delay", True):
        D *= spec.delay
    return np.transpose(D, (2, 0, 1))


def _project_out(M, R, X, ratio):
    """``X - M M^+ X``: the part of ``X`` orthogonal to the columns of ``M`` (R its QR factor,
    ``ratio`` its :func:`_regularity`, 0 if R has fewer rows than columns).

    By the semi-normal equations ``M^+ X = R^-1 R^-T M^T X`` (no Q is formed); where R is
    (numerically) singular or has fewer rows than columns, by a least-squares solve.
    """
    nd = R.shape[1]
    if nd and ratio > 1e-10:
        return X - M @ _trsolve(R, _trsolve(R, M.T @ X, trans=1))
    if not nd:
        return X
    return X - M @ np.linalg.lstsq(M, X, rcond=None)[0]


def _lsq(M, y, rcond=None):
    """Minimum-norm least-squares solution of a small dense ``M x = y`` (LAPACK gelsy: QR with
    column pivoting, rank from ``rcond``, default ``eps max(M.shape)`` as numpy's lstsq).

    numpy's lstsq (an SVD behind several checks) costs 20-80 us even at 10 x 10, more than the
    rest of a relocation step of a small problem.
    """
    m, n = M.shape
    if rcond is None:
        rcond = np.finfo(float).eps * max(m, n)
    b = np.zeros((max(m, n), 1))
    b[:m, 0] = y
    _, x, _, _, info = _GELSY(M, b, np.zeros(n, np.int32), rcond, _gelsy_lwork(m, n, rcond))
    if info != 0:
        raise np.linalg.LinAlgError(f"gelsy failed (info {info})")
    return x[:n, 0]


def lm(spec: Spec, poles: Poles, iterations: int, tol: float, guard: Callable | None = None,
       progress: Callable | None = None) -> tuple[Poles, float, list, Any, Any]:
    """Levenberg-Marquardt on J over the poles (residues projected out).

    Returns poles, J, the history of J and the residues ``C`` and response ``P`` at the final
    poles. The residual is the weighted error of the residue fit on the trial poles (variable
    projection), its Jacobian Kaufman's ``P_perp dPhi c``; the steps are those of
    :func:`engines.optimize.levenberg_marquardt` (``guard`` rejects trial poles). It stops
    without a trial when the Gauss-Newton step predicts less than ``tol`` (relative): a
    relocation that converged costs one residue fit and one Jacobian here.
    """
    cache: dict = {}
    E = spec.G.shape[1]

    def fitted(th):
        key = th.tobytes()
        if key not in cache:   # the current point and the last trial (accepted: its Jacobian next)
            if len(cache) >= 2:
                cache.pop(next(iter(cache)))
            q = poles.with_theta(th)
            cache[key] = (q,) + residues(spec, q, want_q=True)
        return cache[key]

    th0 = poles.theta()
    # the start's residue fit (from the relocation's QR when it kept it: poles.fit)
    cache[th0.tobytes()] = (poles,) + residues(spec, poles, want_q=True)

    def resjac(th, jac=True):
        q, C, P, J, Qs = fitted(th)
        r = _real((spec.W * (spec.G - P)).T.ravel())   # element by element, rows as _stacked
        if not jac:
            return r, None
        dM = _dmodel(spec, q, C)                      # (K, E, nt)
        blocks = []
        for e in range(E):  # loop over elements (projection per element)
            Je = _stacked((spec.W[:, e], dM[:, e, :]))
            Me, Re, ratio = Qs[e]
            blocks.append(_project_out(Me, Re, Je, ratio))   # Kaufman: P_perp dPhi c
        return r, blocks[0] if E == 1 else np.vstack(blocks)

    res = levenberg_marquardt(
        resjac, th0, iterations, tol=tol,
        floor=_LM_EXACT * spec.extra.get("J0", 1.0),
        feasible=None if guard is None else (lambda th: guard(poles.with_theta(th))),
        window=_LM_WINDOW, window_tol=_LM_WINDOW_TOL, rest_tol=_LM_REST, shrink=_LM_SHRINK,
        mu0=_LM_MU0, mu_down=_LM_MU_DOWN,
        max_tries=10, gn_tol=tol, final_jac=False,
        progress=None if progress is None else (lambda it, V: progress(it - 1, V)))
    q, C, P, J, _ = fitted(res.x)
    return q, J, res.history, C, P
