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
pole by more than 1 % count a quarter, a steady drift nothing, while J fluctuates on noisy data),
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
from ..optimize import _linear_rest, levenberg_marquardt, qr_r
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
# a pole further than this factor outside the band is parked there (see _parked); at most this
# many swaps, each kept when it lowers J by more than this (relative), and tried only when the
# smoothed residual energy peaks at this many times its mean (an unfitted mode; see _swap: on
# two order-100 noisy fits with a missed mode 28 and 67, on measured networks 2-10)
_PARKED, _SWAPS, _SWAP_GAIN, _SWAP_PEAK = 3.0, 2, 1e-4, 20.0
# fits with J below this fraction of the weighted data energy (relative RMS error 1e-12) get a
# step of iterative refinement of their residues (see _polish)
_POLISH = 1e-24
# LM also runs from the second-best relocation result when its J is within this factor
_RUNNER_UP = 1.5
# relocation stops after two steps that improve J by less than this (relative); LM polishes
_VF_TOL = 1e-3
# ... on data without visible noise (J below _QUIET times the noise-floor estimate) after one
# step that improves J by less than this: the relocation converges linearly there, a relocation
# costs less than an LM step and gains more (delay_short.s1p: 8e-4, then about 1e-4 per step;
# LM 2e-6 per step), and LM then needs fewer steps (see _LM_WINDOW). (1e-4: wr1p5,line.s2p one
# relocation more for 3e-5, 7 % of its time; 3e-4: delay_short.s1p 4 % slower)
_VF_TOL_QUIET = 2e-4
# ... after this many such steps (VF's J fluctuates at the noise level while the poles still improve)
_VF_PATIENCE = 4
# a relocation step that moves a pole by more than this (relative) is a moving step; a moving
# step without progress counts this much towards the patience (see _run)
_MOVING, _MOVING_STALE = 1e-2, 0.25
# J below this fraction of the weighted data energy (relative RMS error 1e-8): rounding level
# (of Touchstone files' 9 digits, and far below any measurement's noise); LM takes at most this
# many steps from there (short.s2p, K = 10: 11 steps from 5e-17 to 7e-18 of the data energy,
# the last 8 of them for a factor 1.3; each of the first steps gains a few percent of J on the
# print rounding, and one is not always enough to match vector fitting's fit of it: short.s2p
# S21 1.011 times its RMS after one step, 0.991 after two)
_ROUNDING, _LM_ROUNDING_STEPS = 1e-16, 2
# ... and a relocation step that improves J by less than this (relative) is one without progress
_ROUNDING_TOL = 0.1
# steady pole drift keeps the relocation going (see _drifting)
_DRIFT_WINDOW, _DRIFT_STEP, _DRIFT_RATIO = 5, 1e-4, 0.7
# J below this fraction of the noise-floor estimate: data without visible noise (see _run)
_QUIET = 1e-2
# linear convergence of the relocation: pole steps that shrink by at most this factor (see
# _contracting), successive decreases of J likewise, at one rate (the two ratios within this
# factor of each other), and the predicted rest of the descent below this fraction of the
# relocation's tolerance (see _limit)
_GEOM, _GEOM_SPREAD, _GEOM_REST = 0.8, 2.0, 0.1
# J above this fraction of the noise-floor estimate: a noise-limited fit (LM seeds below)
_NOISY = 0.1
# noisy data, fluctuating relocation: LM seeds (iterates within this factor of the best J, at
# most this many), two LM steps each, the best continued (see _seeds)
_POOL_RANGE, _POOL_MAX, _POOL_STEPS = 1.2, 6, 2
# ... only when the seeds' J spread over more than this factor (distinct basins)
_POOL_SPREAD = 1.05
# a further start more than this factor behind the primary one's J at the same step is dropped
# (order 100, K = 10,000: 50-5000x after one step, 4 relocations of 0.2 s each for nothing)
_ABANDON = 10.0
# relocations from each further start before it is continued (if better) or dropped, and the
# budget of every start before the winner is continued to convergence (see _relocate_all)
_VF_PRE, _VF_FIRST = 3, 20
# poles are kept within this factor of the largest |xi| (see bounded)
_POLE_BOUND = 1e3
# relocations keep their residue fit (the QR factors) for LM's start up to this many entries in a
# design (2K x nn): a residue fit is a large part of the cost of small problems only
_KEEP_SIZE = 100_000
# other starts are tried unless the primary one converged to J below this fraction of the
# weighted data energy (relative RMS error 0.1 %)
_GOOD_FIT = 1e-6
# ... or below this factor times the noise floor estimate (RMS within 1.2x the noise)
_FLOOR_FACTOR = 1.44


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


# ---------------------------------------------------------------------------------------------
# driver
# ---------------------------------------------------------------------------------------------
@dataclass
class VFResult:
    poles: Poles
    C: np.ndarray
    P: np.ndarray
    J: float
    history: list
    lm_history: list
    start: str
    flipped: int = 0
    swaps: int = 0


def _run(spec, poles, iterations, tol, enforce, hist, pool=None, state=None, lead=None):
    """Relocate up to ``iterations`` times; the best iterate on J (its poles), its J, whether
    the relocation converged (a fixed point, ``_VF_PATIENCE`` steps that improve the best J by
    less than the relative ``tol``, or an exact fit) rather than ran out of steps or failed, and
    whether it settled (converged other than by patience: J did not fluctuate). Every iterate
    (J, poles) is appended to ``pool`` if given. ``state`` (a dict) carries a run that stopped
    at its step limit over to a later call (``poles`` is then ignored): the continuation goes on
    where it stopped, with its patience and its pole trail. ``lead`` (the J of the primary
    start's run, step by step) abandons a further start that, from its second step on, is more
    than _ABANDON times the primary start's J at the same step (it fails; not continued).
    """
    J0 = spec.extra.get("J0", 1.0)
    best_p, best_J = poles, np.inf
    stale = 0.0
    J_prev = np.inf
    converged = settled = False
    trail: list = []   # the last _DRIFT_WINDOW + 1 pole sets (upper members)
    own: list = []     # this run's J (cycles repeat them)
    steps: list = []   # this run's pole steps (largest relative move)
    if state:
        poles, best_p, best_J, stale, J_prev, trail, own, steps = (
            state[k] for k in ("next", "best_p", "best_J", "stale", "J_prev", "trail", "own", "steps"))
    cur = _upper(poles)                         # upper members of the current poles
    for it in range(iterations + 1):
        new, J = relocate(spec, poles, keep=True)   # J of the current poles
        J = J if math.isfinite(J) else np.inf
        hist.append(J)
        if pool is not None and math.isfinite(J):
            pool.append((J, poles))
        # a step without progress counts fully while the poles stand still or cycle (J
        # repeats), a quarter while they still move (a misplaced pair is being relocated: J
        # stays flat while it jumps between real and complex, then drops), nothing while they
        # drift steadily; at the rounding level fully (the poles only wander there)
        noisy = J > _ROUNDING * J0
        cycling = any(abs(J - Jr) <= 1e-9 * J for Jr in own[-8:])
        own.append(J)
        # the next poles (flipped when stability is enforced: an unstable pole flipped back and
        # forth would look like a moving one)
        nxt = None if new is None else (flip(spec, new)[0] if enforce else new)
        up = None if nxt is None else _upper(nxt)
        steps.append(np.inf if up is None else _pole_distance(up, cur))
        drifting = up is not None and _drifting(trail, up, steps)
        moving = noisy and not cycling and steps[-1] > _MOVING
        # poles that converge to a fixed point (steps shrinking geometrically) are not carrying
        # a pair across a ridge: no allowance for moving or drifting then
        contracting = _contracting(steps)
        limit = _limit(own)
        # the quiet-data tolerance while the poles converge linearly (on noisy data the floor
        # estimate can be far above J too: high orders, sparsely sampled resonances; there the
        # poles wander and J fluctuates, and the patience rule decides)
        tq = min(tol, _VF_TOL_QUIET) if (noisy and contracting and J < _QUIET * _floor(spec)) else tol
        geometric = contracting and limit is not None and abs(J - limit) <= _GEOM_REST * tq * J

        # at the rounding level a gain below a tenth is a gain on the data's last digits
        if J < best_J * (1 - (tq if noisy else _ROUNDING_TOL)) and not geometric:
            stale = 0
        elif not (drifting and noisy and not cycling and not contracting):
            stale += 1 if contracting else (_MOVING_STALE if moving else 1)
        # a new best by less than _VF_TOL_QUIET on data without visible noise (J far below the
        # noise-floor estimate): the relocation converges linearly there and LM on J finishes
        # (line.s2p S21: 5 relocations instead of 9). On noisy data the patience rule stays: J
        # fluctuates and a later step may still find a better basin.
        # The same in linear convergence (J and the poles converge geometrically, the rest of
        # the descent below tol: wr1p5,line.s2p, a real pole outside the band creeping in, 14
        # relocations instead of 6), and at the rounding level (the data's own precision: the
        # poles only wander there) after any step without progress.
        smooth = stale and (not noisy or (J < best_J and (J < _QUIET * _floor(spec) or geometric)))
        if J < best_J:
            if best_p is not poles:
                best_p.fit = None   # the residue fit is kept for the best poles only
            best_p, best_J = poles, J
        else:
            poles.fit = None
        # a fixed point (J unchanged to 1e-9) ends the relocation at once; fluctuating J (noisy
        # data, poles still moving) gets _VF_PATIENCE more steps
        fixed = abs(J - J_prev) <= 1e-9 * J
        J_prev = J
        settled = fixed or smooth or J <= 1e-28 * J0
        converged = settled or stale >= _VF_PATIENCE
        failed = new is None or new.n != poles.n or not bounded(spec, new)
        k = len(own) - 1
        if lead is not None and 1 <= k < len(lead) and J > _ABANDON * lead[k]:
            failed = True   # far behind the primary start at the same step
        if new is None or failed or converged or it == iterations:
            if state is not None:
                state.update(next=None if (failed or converged) else nxt, best_p=best_p,
                             best_J=best_J, stale=stale, J_prev=J_prev, trail=trail, own=own,
                             steps=steps)
            break
        poles, cur = nxt, up
    return best_p, best_J, converged, settled


def _contracting(steps):
    """Whether the poles converge linearly to a fixed point: the last three pole steps (of the
    run's ``steps``) each at most ``_GEOM`` times the one before.

    A misplaced pole pair carried across a plateau of J (see :func:`_drifting`) moves by steps
    that do not shrink.
    """
    if len(steps) < 3:
        return False
    a, b, c = steps[-3:]   # plain floats: called at every relocation
    return bool(math.isfinite(a + b + c) and b <= _GEOM * a and c <= _GEOM * b)


def _limit(own):
    """The J a linearly converging relocation tends to (``own``: the run's J up to the current
    one), or None: the last three changes of J of one sign, each at most ``_GEOM`` times the one
    before and their ratios within ``_GEOM_SPREAD`` of each other (the first steps from a start
    fall by orders of magnitude: no rate yet); the limit adds the geometric rest
    ``d rho / (1 - rho)`` (:func:`engines.optimize._linear_rest`, either direction).
    """
    if len(own) < 4:
        return None
    x = own[-4:]
    sign = 1.0 if x[-1] <= x[0] else -1.0
    rest = _linear_rest([sign * v for v in x], _GEOM, _GEOM_SPREAD)
    return None if not math.isfinite(rest) else float(x[-1] - sign * rest)


def _floor(spec):
    """:func:`noise_floor` of the problem, computed once."""
    if "noise_floor" not in spec.extra:
        spec.extra["noise_floor"] = noise_floor(spec)
    return spec.extra["noise_floor"]


def _upper(poles):
    return np.concatenate([poles.real.astype(complex), poles.cplx])


def _pole_distance(a, b):
    """Largest distance of a pole of ``a`` to its nearest pole of ``b``, relative to that pole."""
    if a.size == 0 or b.size == 0:
        return 0.0 if a.size == b.size else np.inf
    d = np.abs(np.subtract.outer(a, b))   # (called at every relocation: few array operations)
    d /= np.maximum(np.abs(b), 1e-300)
    return float(d.min(axis=1).max())


def _drifting(trail, up, steps):
    """Whether the poles move steadily (append ``up``, the upper members of the new poles, to
    ``trail``, the recent pole sets; ``steps``: the run's pole steps, the step to ``up`` last).

    On a plateau of J vector fitting often still moves a pole pair, step by step in one direction,
    across a low ridge of J into a better basin (order 100 with 1 % noise: J stays 1.65 times
    its final value for 40 relocations, then drops; LM on J stops on the near side of the ridge).
    Steady: over the last _DRIFT_WINDOW steps each moved a pole by more than _DRIFT_STEP
    (relative) and the net displacement is at least _DRIFT_RATIO of the path (jitter and cycles
    on noisy data go back and forth).
    """
    trail.append(up)
    if len(trail) > _DRIFT_WINDOW + 1:
        del trail[0]
    if len(trail) <= _DRIFT_WINDOW:
        return False
    # the steps between the trail's pole sets are the run's last steps
    last = steps[-_DRIFT_WINDOW:]
    if min(last) <= _DRIFT_STEP or not math.isfinite(sum(last)):
        return False
    return _pole_distance(trail[-1], trail[0]) >= _DRIFT_RATIO * sum(last)


def noise_floor(spec: Spec) -> float:
    """Rough J of the measurement noise: weighted second differences along the frequency axis.

    For white noise of variance s^2 on a smooth response ``|G_{k+1} - 2 G_k + G_{k-1}|^2`` has
    mean ``6 s^2``; curvature of the response only adds to it, so on sparsely sampled resonances
    this overestimates the noise (then no further starts are tried once the fit is near it).
    """
    if spec.G.shape[0] < 5:
        return 0.0
    d2 = spec.G[2:] - 2 * spec.G[1:-1] + spec.G[:-2]
    return float(spec.G.shape[0] * np.sum(np.mean(np.abs(spec.W[1:-1] * d2) ** 2, axis=0)) / 6)


def _relocate_all(spec, n, iterations, enforce, hist):
    """Relocation from the primary start for up to ``_VF_FIRST`` steps, then from the other
    starts for a few steps each (continued to the same budget if one of them is better), until
    one converged to a good fit; the best is then continued to convergence within
    ``iterations``. (A start that converges slowly to a poor minimum, e.g. linearly spread poles
    on modes log-spread over a linear grid, is overtaken at ``_VF_FIRST``; a long relocation
    that carries a misplaced pole into place is only done for the winner.)

    Returns the candidates [(J, start name, poles)], best first, and the pool of relocation
    iterates [(J, poles)] to seed LM from when the best relocation fluctuated on noisy data
    (empty otherwise; see :func:`_seeds`).
    """
    J0 = spec.extra.get("J0", 1.0)
    name, p0 = _start(spec, n, 0)
    pool: list = []
    first = min(iterations, _VF_FIRST)
    states: dict[str, dict] = {name: {}}
    p, J, conv, settled = _run(spec, flip(spec, p0)[0] if enforce else p0, first, _VF_TOL, enforce,
                               hist, pool, states[name])
    lead = list(states[name]["own"])   # the primary start's J, step by step
    out = [(J, name, p)]
    n_pre = min(_VF_PRE, first)
    good = max(_GOOD_FIT * J0, _FLOOR_FACTOR * _floor(spec))
    for k in range(1, _N_STARTS):
        if out[0][0] <= 1e-28 * J0 or (conv and out[0][0] <= good):
            break   # the best start converged to a good fit: no stall to escape from
        name, p0 = _start(spec, n, k)
        states[name] = {}
        p, J, c, st = _run(spec, flip(spec, p0)[0] if enforce else p0, n_pre, _VF_TOL, enforce, hist,
                           pool, states[name], lead)
        if J < out[0][0] and not c and first > n_pre and states[name].get("next") is not None:
            p, J, c, st = _run(spec, None, first - n_pre, _VF_TOL, enforce, hist, pool, states[name])
        if J < out[0][0]:
            conv, settled = c, st
        out.append((J, name, p))
        out.sort(key=lambda c: c[0])
    J, name, p = out[0]
    if not conv and iterations > first and states[name].get("next") is not None:
        # the winner goes on where it stopped, to convergence
        p, J, conv, settled = _run(spec, None, iterations - first, _VF_TOL, enforce, hist, pool,
                                   states[name])
        out[0] = (J, name, p)
    if settled or out[0][0] < _NOISY * _floor(spec):
        pool = []
    return out, pool


def _seeds(pool, J_best):
    """Distinct relocation iterates within _POOL_RANGE of the best J, at most _POOL_MAX, best first.

    On noisy data the relocation ends fluctuating (or cycling) between pole sets whose J says
    little about the minimum of J their LM descent reaches: on ro,3.s1p (order 11) LM from the
    best iterate ends 7 % above vector fitting's J, from the ninth best 18 % below it; two LM
    steps from each already rank them as their full descents do.
    """
    out: list = []
    for J, p in sorted(pool, key=lambda t: t[0]):   # loop over the (few dozen) iterates
        if J > _POOL_RANGE * J_best or len(out) >= _POOL_MAX:
            break
        if not out or all(abs(J - q[0]) > 1e-9 * J for q in out):   # cycles repeat pole sets
            out.append((J, p))
    return out


def fit(spec: Spec, n: int, iterations: int = 20, refine: int = 10, tol: float = 1e-10, stable: str | None = None,
        progress: Callable | None = None) -> VFResult:
    """Vector fitting with several starts, then LM on J; ``stable`` None, "reflect" or "enforce".

    ``"reflect"``: the unconstrained fit; if it has unstable poles, they are flipped, the residues
    re-fitted and (``refine > 0``) LM continued with stable poles only; that result is compared
    with the ``"enforce"`` fit (poles flipped after every relocation) and the better on J is kept.
    A fit that left poles parked outside the band gets them moved to its largest residual
    (see _swap); a fit exact to rounding one step of iterative refinement of its residues (see
    _polish).
    """
    res = _fit(spec, n, iterations, refine, tol, stable, progress)
    if refine:
        res = _swap(spec, res, stable, refine, tol)
    return _polish(spec, res)


def _parked(spec: Spec, poles: Poles) -> tuple[np.ndarray, np.ndarray]:
    """Poles parked outside the band (continuous time): the real poles, farthest from the band
    first, when the farthest lies more than a factor _PARKED outside the data's band (where a
    pole only shapes the response's slope or constant), and the complex pairs outside it,
    farthest first. Arrays of indices into ``poles.real`` and ``poles.cplx``."""
    lo, hi = spec.band
    mid = np.sqrt(lo * hi)

    def order(x):
        a = np.abs(x)
        idx = np.argsort(-np.abs(np.log(np.maximum(a, 1e-300) / mid)))
        return idx, (a[idx] < lo / _PARKED) | (a[idx] > hi * _PARKED)
    ir, out_r = order(poles.real)
    ic, out_c = order(poles.cplx)
    return (ir if out_r.size and out_r[0] else ir[:0]), ic[out_c]


def _residual_peak(spec: Spec, P: ComplexArray, n: int) -> tuple[float, float, float]:
    """Frequency (scaled, continuous time) of the largest weighted residual energy, smoothed
    over about a quarter of the mean pole spacing, a damping ratio from its half-power width
    (at least 1e-3), and the peak's height relative to the mean of the smoothed energy."""
    e = np.sum(np.abs(spec.W * (spec.G - P)) ** 2, axis=1)
    # np.convolve's 'same' is as long as the longer input: the window must not outgrow the data
    L = min(max(3, spec.G.shape[0] // max(4 * n, 1)), e.size)
    es = np.convolve(e, np.ones(L) / L, mode="same")
    k = int(np.argmax(es))
    height = float(es[k] / max(float(es.mean()), 1e-300))
    below = np.flatnonzero(es <= es[k] / 2)
    lo = below[below < k].max(initial=0)
    hi = below[below > k].min(initial=es.size - 1)
    w = spec.xi.imag
    return float(w[k]), float(max(abs(w[hi] - w[lo]) / (2 * abs(w[k])), 1e-3)), height


def _feasible(spec: Spec, stable: bool) -> Callable[[Poles], bool]:
    """What LM steps must keep: stable and bounded poles (``stable``), or bounded ones."""
    if stable:
        return lambda q: is_stable(spec, q) and bounded(spec, q)
    return lambda q: bounded(spec, q)


def _swap(spec: Spec, res: VFResult, stable: str | None, refine: int, tol: float) -> VFResult:
    """Greedy pole swaps: while the fit keeps poles parked outside the band (a real one, taken
    with the next real one farthest out, or a complex pair; see _parked) and its error peaks at
    one frequency (``_SWAP_PEAK`` times the mean), move them, as one lightly damped pair, to the
    largest residual (see _residual_peak) and run LM from there; kept when J drops (at most
    _SWAPS times).

    Vector fitting's relocation can end with a pair split into two real poles pushed out of the
    band (order 100, mechanical band, 1 % noise: one at 3e-3 and one at 1e3 times the band's
    centre) while a resonance stays unfitted; the relocation would need 80 more steps across a
    plateau of J to bring them in (vector fitting's own did not within 100 at 10,000
    frequencies: J 1.55 times ours after the swap). Greedy placement at the largest error is
    AAA's rule for its support points (Nakatsukasa, Sete & Trefethen 2018).
    """
    J0 = spec.extra.get("J0", 1.0)
    if spec.region != "continuous" or not (res.J > _ROUNDING * J0) or not np.isfinite(res.J):
        return res
    chk = _feasible(spec, stable is not None and is_stable(spec, res.poles))
    for _ in range(_SWAPS):   # loop over (at most two) swaps, each an LM run
        ir, ic = _parked(spec, res.poles)
        if ir.size >= 2:
            real, cplx = np.delete(res.poles.real, ir[:2]), res.poles.cplx
        elif ic.size:
            real, cplx = res.poles.real, np.delete(res.poles.cplx, ic[:1])
        else:
            break
        w, z, height = _residual_peak(spec, res.P, res.poles.n)
        if height < _SWAP_PEAK:   # the error is spread: no unfitted mode to move poles to
            break
        q = Poles(np.sort(real), np.sort_complex(np.append(cplx, w * (-z + 1j))))
        if not chk(q):
            break
        q, J, h, C, P = lm(spec, q, refine, max(tol, _LM_TOL), chk)
        if not J < res.J * (1 - _SWAP_GAIN):
            break
        res = replace(res, poles=q, C=C, P=P, J=J, lm_history=list(res.lm_history) + list(h),
                      swaps=res.swaps + 1)
    return res


def _polish(spec: Spec, res: VFResult) -> VFResult:
    """One step of iterative refinement of the residues of a fit exact to rounding (J at most
    _POLISH of the data energy): the residue fit of the residual, added (kept if J drops).

    The least-squares solve leaves a residual of a few units in the last place of the residues;
    the refinement step takes the last digits (tee.s3p S11, a constant 1/3: RMS error 4.5e-16
    -> 3.4e-18, vector fitting's 3.0e-16).
    """
    J0 = spec.extra.get("J0", 1.0)
    if not (0 < res.J <= _POLISH * J0):
        return res
    dC = residues(replace(spec, G=spec.G - res.P), res.poles)[0]
    C = res.C + dC
    P = basis_response(spec, res.poles, C)
    J = _sse(spec, P)
    return replace(res, C=C, P=P, J=J) if J < res.J else res


def _fit(spec, n, iterations, refine, tol, stable, progress):
    J0 = spec.extra.get("J0", 1.0)
    guard = _feasible(spec, True)
    hist: list = []
    check = functools.partial(_feasible, spec)

    def finish_one(poles, start, use_guard, flipped=0, J=None):
        lm_hist: list = []
        if refine and (J is None or J > _LM_EXACT * J0):
            # at the rounding level of the data LM's gains are gains on the data's last digits
            steps = refine if J is None or J > _ROUNDING * J0 else min(refine, _LM_ROUNDING_STEPS)
            poles, J, lm_hist, C, P = lm(spec, poles, steps, max(tol, _LM_TOL), check(use_guard), progress)
        else:
            C, P, J = residues(spec, poles)
        return VFResult(poles, C, P, J, hist, lm_hist, start, flipped)

    def finish(relocated, use_guard, suffix="", flip_first=False, flipped=0):
        """LM from the best relocation result, and from the runner-up when several starts ran
        (the best VF fixed point is not always in the basin of the best minimum of J); when the
        relocation fluctuated on noisy data, from the best of short LM descents from several of
        its iterates (see _seeds)."""
        cands, pool = relocated
        best = None
        # the runner-up only when its relocation J is close to the best one's
        near = [c for c in cands[1:2] if c[0] <= _RUNNER_UP * cands[0][0]]
        seeds = _seeds(pool, cands[0][0]) if refine > _POOL_STEPS else []
        # iterates within a few percent of each other fluctuate about one minimum: no seeding
        if len(seeds) > 1 and seeds[-1][0] > _POOL_SPREAD * seeds[0][0]:
            chk = check(use_guard)
            trial = []
            for J, poles in seeds:   # loop over the (few) seeds: two LM steps each
                q = flip(spec, poles)[0] if flip_first else poles
                if use_guard and not guard(q):
                    continue
                trial.append(lm(spec, q, _POOL_STEPS, max(tol, _LM_TOL), chk))
            if trial:
                q, J, h = min(trial, key=lambda t: t[1])[:3]
                r = finish_one(q, cands[0][1] + " (best of LM from relocation iterates)" + suffix,
                               use_guard, flipped, J)
                r.lm_history = list(h) + list(r.lm_history)
                return r
        for J, start, poles in (cands[:1] + near) if refine else cands[:1]:
            if flip_first:
                poles, nf = flip(spec, poles)
                J = J if nf == 0 else None
            r = finish_one(poles, start + suffix, use_guard, flipped, J)
            if best is None or r.J < best.J:
                best = r
        return best

    cands = _relocate_all(spec, n, iterations, stable == "enforce", hist)
    if stable is None:
        free = finish(cands, False)
        if is_stable(spec, free.poles) or not refine:
            return free
        # an unstable optimum is often a poor local one (the relocation wandered into the right
        # half-plane): the relocation with flipped poles is one more start for the free fit
        alt = finish(_relocate_all(spec, n, iterations, True, hist), False,
                     " (flipped at every iteration)", True)
        return alt if alt.J < free.J else free
    if stable == "enforce":
        return finish(cands, True, flip_first=True)
    free = finish(cands, False)
    if is_stable(spec, free.poles):
        return free
    flipped, nflip = flip(spec, free.poles)
    res = finish_one(flipped, free.start + ", flipped", True, nflip)
    if not refine:   # mirror only (and re-fit the residues)
        return res
    res_e = finish(_relocate_all(spec, n, iterations, True, hist), True,
                   " (flipped at every iteration)", True, nflip)
    return res if res.J <= res_e.J else res_e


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
