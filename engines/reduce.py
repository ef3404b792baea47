"""Model reduction, correct in discrete and continuous time.

ORTTOOL ([OT] §3.7, ALGORITHMS §4.8) offers four reduction methods: three based on balanced
realizations and one approximate-realization method; the paper does not name them. Here they are

* :func:`balanced_truncation` — square-root balanced truncation (Moore 1981, Laub et al. 1987);
* :func:`singular_perturbation` — balanced residualization (Liu & Anderson 1989), DC gain
  preserved (``G(1)`` in discrete time, ``G(0)`` in continuous time);
* :func:`frequency_weighted` — frequency-weighted balanced truncation (Enns 1984) with optional
  input and output weights; without weights it is balanced truncation;
* :func:`approximate_realization` — Ho–Kalman / Kung SVD realization from Markov parameters.

All four work on the *stable part* only: a model is first split additively into its stable and
its unstable (or marginally stable) part by an ordered real Schur form and a Sylvester equation;
the unstable part is kept unreduced and added back, so ``order`` counts the unstable states too.
Continuous-time stability is decided per eigenvalue by a relative margin (damping ratio above
``STABILITY_MARGIN``) and an absolute one at the eigenvalues' rounding level
(``ROUNDING_FACTOR * eps * ||A||_1``), not relative to the fastest pole: stiff models (poles over
12 decades) keep their slow stable modes in the stable part and get finite HSVs.
The Gramians are those of the model's own time domain (discrete or continuous Lyapunov
equations); python-control 0.10.2's ``balred`` tests stability with Re(λ) < 0 in both domains and
so returns discrete-time systems unreduced — nothing here relies on it.

Examples
--------
>>> import control, numpy as np
>>> G = control.ss(np.diag([0.9, 0.5, 0.1]), [[1], [1], [1]], [[1, 1, 1]], [[0]], 1.0)
>>> Gr = balanced_truncation(G, 1)
>>> Gr.nstates
1
"""
from __future__ import annotations

import control
import numpy as np
from scipy import linalg

from .checks import as_float, as_int, as_real_array
from .data import DataError
from .lti import STABILITY_TOL, as_ss, check_lti, dt_of, stable_poles
from typing import Any
from .types import ArrayLike, FloatArray, LTIModel

__all__ = [
    "hankel_singular_values", "balanced_truncation", "singular_perturbation",
    "frequency_weighted", "approximate_realization", "reduce", "stable_unstable_split",
    "bilinear", "METHODS",
]

#: names accepted by :func:`reduce` (and by ``orttool.iterate``)
METHODS = ("balanced_truncation", "singular_perturbation", "frequency_weighted",
           "approximate_realization")

#: eigenvalues closer than this to the stability boundary count as unstable (kept unreduced)
STABILITY_MARGIN = STABILITY_TOL  # the engines' one tolerance (engines.lti)
#: continuous time: real parts above -ROUNDING_FACTOR * eps * ||A||_1 count as on the boundary
ROUNDING_FACTOR = 100.0
#: Hankel singular values below this fraction of the largest count as zero (non-minimal states)
HSV_RTOL = 1e-11


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def _mats(sys):
    S = as_ss(sys)
    return tuple(np.array(x, dtype=float) for x in (S.A, S.B, S.C, S.D)), S


def _check_model(name, sys):
    check_lti(name, sys)
    (A, B, C, D), S = _mats(sys)
    return A, B, C, D, dt_of(S)


def _ct_stable(re, im, atol):
    """Continuous-time stability of an eigenvalue: relative and absolute margin.

    ``Re(lam) < -STABILITY_MARGIN |lam|`` (damping ratio above 1e-9, whatever the pole's speed)
    and ``Re(lam) < -atol`` with ``atol`` the rounding level of the eigenvalues
    (``ROUNDING_FACTOR * eps * ||A||_1``). A margin relative to the fastest pole (as before)
    declared a pole at -1e-3 unstable next to one at -1e6; this one separates poles over 12 and
    more decades and still sends integrators blurred by rounding to the unstable part.
    """
    return stable_poles(np.asarray(re) + 1j * np.asarray(im), discrete=False) & (re < -atol)


def _ct_atol(A):
    return ROUNDING_FACTOR * np.finfo(float).eps * (float(np.linalg.norm(A, 1)) if A.size else 0.0)


def _is_stable_eig(lam, discrete, A=None):
    if discrete:
        return stable_poles(lam, discrete=True)
    atol = _ct_atol(A) if A is not None else ROUNDING_FACTOR * np.finfo(float).eps * float(
        np.max(np.abs(lam), initial=0.0))
    return _ct_stable(lam.real, lam.imag, atol)


def stable_unstable_split(sys: LTIModel) -> tuple[LTIModel, LTIModel]:
    """Additive decomposition ``G = G_s + G_u`` into stable and unstable parts.

    Parameters
    ----------
    sys : control.LTI
        Discrete- or continuous-time model (MIMO allowed).

    Returns
    -------
    stable, unstable : control.StateSpace
        ``stable`` has all poles strictly inside the stability region (and carries the direct
        feedthrough ``D``); ``unstable`` holds the poles on or outside the boundary (D = 0).

    Examples
    --------
    >>> import control
    >>> Gs, Gu = stable_unstable_split(control.ss([[0.5, 1], [0, 2]], [[0], [1]], [[1, 0]], [[0]], 1))
    >>> Gs.nstates, Gu.nstates
    (1, 1)
    """
    A, B, C, D, dt = _check_model("sys", sys)
    (As, Bs, Cs), (Au, Bu, Cu) = _split(A, B, C, dt > 0)
    m, p = B.shape[1], C.shape[0]
    return (control.ss(As, Bs, Cs, D, dt),
            control.ss(Au, Bu, Cu, np.zeros((p, m)), dt))


def _split(A, B, C, discrete):
    """Stable part (with its A in real Schur form) and unstable part of (A, B, C)."""
    n = A.shape[0]
    m, p = B.shape[1], C.shape[0]
    empty = (np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)))
    if n == 0:
        return empty, empty
    if discrete:
        sort = lambda re, im: bool(stable_poles(complex(re, im), True)[0])  # noqa: E731
    else:
        atol = _ct_atol(A)
        sort = lambda re, im: bool(_ct_stable(re, im, atol)[0])  # noqa: E731
    T, Z, k = linalg.schur(A, output="real", sort=sort)
    Bt = Z.T @ B
    Ct = C @ Z
    if k == n:
        return (T, Bt, Ct), empty
    if k == 0:
        return empty, (T, Bt, Ct)
    A11, A12, A22 = T[:k, :k], T[:k, k:], T[k:, k:]
    # block-diagonalise: A11 X - X A22 = -A12  (unique: the two spectra are disjoint)
    X = linalg.solve_sylvester(A11, -A22, -A12)
    Bs = Bt[:k] - X @ Bt[k:]
    Bu = Bt[k:]
    Cs = Ct[:, :k]
    Cu = Ct[:, :k] @ X + Ct[:, k:]
    return (A11, Bs, Cs), (A22, Bu, Cu)


def _quasi_triangular(M, T):
    """M with the sparsity of the quasi-triangular T enforced (removes round-off fill)."""
    out = np.triu(M)
    sub = np.flatnonzero(np.diag(T, -1))
    out[sub + 1, sub] = M[sub + 1, sub]
    return out


def _schur_gramians(T, B, C, discrete):
    """Gramians of a stable (T, B, C) whose T is in real Schur form, by LAPACK trsyl.

    Discrete time is reduced to continuous time by the Cayley map
    ``T_c = (T + I)^-1 (T - I)``, ``B_c = sqrt(2) (T + I)^-1 B``, ``C_c = sqrt(2) C (T + I)^-1``,
    which keeps both Gramians and keeps T quasi-triangular, so one Schur form serves both
    Lyapunov equations (scipy's solvers would compute it twice more).
    """
    n = T.shape[0]
    if discrete:
        M = T + np.eye(n)
        lu = linalg.lu_factor(M)
        Tc = _quasi_triangular(linalg.lu_solve(lu, T - np.eye(n)), T)
        Bc = np.sqrt(2.0) * linalg.lu_solve(lu, B)
        Cc = np.sqrt(2.0) * linalg.lu_solve(lu, C.T, trans=1).T
    else:
        Tc, Bc, Cc = T, B, C
    P, sp, ip = linalg.lapack.dtrsyl(Tc, Tc, -Bc @ Bc.T, trana="N", tranb="T")
    Q, sq, iq = linalg.lapack.dtrsyl(Tc, Tc, -Cc.T @ Cc, trana="T", tranb="N")
    if ip < 0 or iq < 0 or not (np.all(np.isfinite(P)) and np.all(np.isfinite(Q))):
        return _gramians(T, B, C, discrete)  # fall back on scipy's solvers
    P, Q = P / sp, Q / sq
    return (P + P.T) / 2, (Q + Q.T) / 2


def _gramians(A, B, C, discrete):
    if discrete:
        P = linalg.solve_discrete_lyapunov(A, B @ B.T)
        Q = linalg.solve_discrete_lyapunov(A.T, C.T @ C)
    else:
        P = linalg.solve_continuous_lyapunov(A, -B @ B.T)
        Q = linalg.solve_continuous_lyapunov(A.T, -C.T @ C)
    return (P + P.T) / 2, (Q + Q.T) / 2


def _psd_factor(P):
    """L with P = L L^T for a (numerically) positive semidefinite P."""
    s, U = linalg.eigh(P)
    return U * np.sqrt(np.clip(s, 0.0, None))


def _balancing(P: FloatArray, Q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Square-root balancing: HSVs and the projections (Tl, Tr) with Tl Tr = I over the kept part."""
    Lc = _psd_factor(P)
    Lo = _psd_factor(Q)
    W, sig, Vh = linalg.svd(Lo.T @ Lc)
    return sig, Lc, Lo, W, Vh.T


def _projection(sig, Lc, Lo, W, V, r):
    s = 1.0 / np.sqrt(sig[:r])
    Tr = (Lc @ V[:, :r]) * s
    Tl = (s[:, None]) * (W[:, :r].T @ Lo.T)
    return Tl, Tr


def _minimal_count(sig):
    if sig.size == 0 or sig[0] <= 0:
        return 0
    return int(np.sum(sig > HSV_RTOL * sig[0]))


def _assemble(stable, unstable, D, dt):
    """State space of G_s (with D) + G_u (parallel connection, block-diagonal state)."""
    (As, Bs, Cs), (Au, Bu, Cu) = stable, unstable
    A = linalg.block_diag(As, Au) if As.size + Au.size else np.zeros((0, 0))
    B = np.vstack([Bs.reshape(-1, D.shape[1]), Bu.reshape(-1, D.shape[1])])
    C = np.hstack([Cs.reshape(D.shape[0], -1), Cu.reshape(D.shape[0], -1)])
    return control.ss(A, B, C, D, dt)


def _prepare(sys, order):
    A, B, C, D, dt = _check_model("sys", sys)
    n = A.shape[0]
    order = as_int("order", order, 0, max(n, 0))
    discrete = dt > 0
    stable, unstable = _split(A, B, C, discrete)
    nu = unstable[0].shape[0]
    if order < nu:
        raise DataError(f"order must be at least {nu}: the model has {nu} unstable (or marginally "
                        f"stable) poles, which are kept unreduced; got order = {order}")
    return stable, unstable, D, dt, discrete, order - nu


# --------------------------------------------------------------------------------------------
# public functions
# --------------------------------------------------------------------------------------------
def hankel_singular_values(sys: LTIModel) -> FloatArray:
    """Hankel singular values, largest first, in the model's own time domain.

    Parameters
    ----------
    sys : control.LTI
        Discrete- or continuous-time model (MIMO allowed).

    Returns
    -------
    ndarray
        One value per state. As in MATLAB's ``hsvd``, unstable (and marginally stable) modes come
        first with the value ``inf``; the others are the Hankel singular values of the stable
        part, ``sqrt(eig(P Q))`` with the discrete or continuous Gramians.

    Examples
    --------
    >>> import control, numpy as np
    >>> G = control.ss([[0.5]], [[1]], [[1]], [[0]], 1.0)     # 1/(z - 0.5)
    >>> float(hankel_singular_values(G)[0])                     # 1 / (1 - 0.25)
    1.3333333333333333
    """
    A, B, C, D, dt = _check_model("sys", sys)
    (As, Bs, Cs), (Au, _, _) = _split(A, B, C, dt > 0)
    if As.shape[0]:
        P, Q = _schur_gramians(As, Bs, Cs, dt > 0)
        sig = _balancing(P, Q)[0]
    else:
        sig = np.zeros(0)
    return np.concatenate([np.full(Au.shape[0], np.inf), sig])


def balanced_truncation(sys: LTIModel, order: int) -> LTIModel:
    """Balanced truncation (square-root method) to ``order`` states.

    Parameters
    ----------
    sys : control.LTI
        Discrete- or continuous-time model; unstable modes are kept unreduced.
    order : int
        Number of states of the result (including the unstable ones). If the stable part has
        fewer numerically nonzero Hankel singular values than asked for, the minimal order is
        returned instead.

    Returns
    -------
    control.StateSpace
        Balanced reduced model, same ``dt``. For stable models the H∞ error is at most
        ``2 * sum(discarded Hankel singular values)`` in both time domains.

    Examples
    --------
    >>> import control
    >>> G = control.drss(10, 1, 1); G.dt = 1.0
    >>> balanced_truncation(G, 4).nstates
    4
    """
    stable, unstable, D, dt, discrete, r = _prepare(sys, order)
    As, Bs, Cs = stable
    if As.shape[0]:
        P, Q = _schur_gramians(As, Bs, Cs, discrete)
        bal = _balancing(P, Q)
        r = min(r, _minimal_count(bal[0]))
        Tl, Tr = _projection(*bal, r)
        stable = (Tl @ As @ Tr, Tl @ Bs, Cs @ Tr)
    return _assemble(stable, unstable, D, dt)


def singular_perturbation(sys: LTIModel, order: int) -> LTIModel:
    """Balanced singular perturbation (residualization), DC gain preserved.

    The stable part is balanced; the states with the smallest Hankel singular values are set to
    their steady state instead of being discarded. Discrete time (ALGORITHMS §4.8):
    ``A_r = A11 + A12 (I - A22)^-1 A21``, ``B_r = B1 + A12 (I - A22)^-1 B2``,
    ``C_r = C1 + C2 (I - A22)^-1 A21``, ``D_r = D + C2 (I - A22)^-1 B2``;
    continuous time the same with ``(I - A22)`` replaced by ``-A22``.

    Parameters
    ----------
    sys : control.LTI
        Discrete- or continuous-time model; unstable modes are kept unreduced.
    order : int
        Number of states of the result (including the unstable ones).

    Returns
    -------
    control.StateSpace
        Reduced model whose gain at z = 1 (discrete) or s = 0 (continuous) equals the model's
        (exactly, up to the numerically non-minimal states, which are truncated).

    Examples
    --------
    >>> import control, numpy as np
    >>> G = control.ss(np.diag([0.9, 0.5, 0.1]), [[1], [1], [1]], [[1, 1, 1]], [[0]], 1.0)
    >>> Gr = singular_perturbation(G, 1)
    >>> bool(np.isclose(Gr(1.0).real, G(1.0).real))
    True
    """
    stable, unstable, D, dt, discrete, r = _prepare(sys, order)
    As, Bs, Cs = stable
    if As.shape[0]:
        P, Q = _schur_gramians(As, Bs, Cs, discrete)
        bal = _balancing(P, Q)
        nmin = _minimal_count(bal[0])
        r = min(r, nmin)
        Tl, Tr = _projection(*bal, nmin)
        Ab, Bb, Cb = Tl @ As @ Tr, Tl @ Bs, Cs @ Tr
        A11, A12, A21, A22 = Ab[:r, :r], Ab[:r, r:], Ab[r:, :r], Ab[r:, r:]
        B1, B2, C1, C2 = Bb[:r], Bb[r:], Cb[:, :r], Cb[:, r:]
        M = (np.eye(nmin - r) - A22) if discrete else -A22
        if M.size and np.linalg.cond(M) > 1e12:
            raise DataError("singular_perturbation: the residualized block is singular (a pole at "
                            "the DC point); use balanced_truncation instead")
        if M.size:
            X = np.linalg.solve(M, np.hstack([A21, B2]))
            XA, XB = X[:, :r], X[:, r:]
            stable = (A11 + A12 @ XA, B1 + A12 @ XB, C1 + C2 @ XA)
            D = D + C2 @ XB
        else:
            stable = (A11, B1, C1)
    return _assemble(stable, unstable, D, dt)


def frequency_weighted(sys: LTIModel, order: int, input_weight: LTIModel | None = None,
                       output_weight: LTIModel | None = None) -> LTIModel:
    """Frequency-weighted balanced truncation (Enns 1984).

    The controllability Gramian is taken from ``G W_i`` and the observability Gramian from
    ``W_o G`` (the ``G``-blocks of the Gramians of the series connections); the model is then
    balanced with these two and truncated. With one-sided weighting (only ``input_weight`` or
    only ``output_weight``) the reduced model is stable; with two-sided weighting Enns's method
    does not guarantee stability. Without weights this is :func:`balanced_truncation`.

    Parameters
    ----------
    sys : control.LTI
        Discrete- or continuous-time model (p outputs, m inputs); unstable modes kept unreduced.
    order : int
        Number of states of the result (including the unstable ones).
    input_weight : control.LTI, optional
        Stable m×m weight acting at the input (same time domain and ``dt`` as ``sys``).
    output_weight : control.LTI, optional
        Stable p×p weight acting at the output.

    Returns
    -------
    control.StateSpace
        The reduced model; the approximation error is small where the weights are large.

    Examples
    --------
    >>> import control
    >>> G = control.drss(8, 1, 1); G.dt = 1.0
    >>> W = control.ss([[0.9]], [[1]], [[0.1]], [[0]], 1.0)       # low-pass
    >>> frequency_weighted(G, 3, output_weight=W).nstates
    3
    """
    stable, unstable, D, dt, discrete, r = _prepare(sys, order)
    p, m = D.shape
    weights: list[tuple[Any, Any, Any, Any] | None] = []
    for nm, W, size in (("input_weight", input_weight, m), ("output_weight", output_weight, p)):
        if W is None:
            weights.append(None)
            continue
        check_lti(nm, W)
        if dt_of(W) != dt:
            raise DataError(f"{nm} must have the time domain of sys (dt = {dt}), got dt = {dt_of(W)}")
        if W.ninputs != size or W.noutputs != size:
            raise DataError(f"{nm} must be {size}x{size}, got {W.noutputs}x{W.ninputs}")
        (Aw, Bw, Cw, Dw), _ = _mats(W)
        if Aw.size and not np.all(_is_stable_eig(linalg.eigvals(Aw), discrete)):
            raise DataError(f"{nm} must be stable")
        weights.append((Aw, Bw, Cw, Dw))
    As, Bs, Cs = stable
    n = As.shape[0]
    if n:
        if weights[0] is None:
            P = _gramians(As, Bs, Cs, discrete)[0]
        else:  # G W_i: weight first, its output drives G
            Aw, Bw, Cw, Dw = weights[0]
            nw = Aw.shape[0]
            Aa = np.block([[As, Bs @ Cw], [np.zeros((nw, n)), Aw]])
            Ba = np.vstack([Bs @ Dw, Bw])
            P = _gramians(Aa, Ba, np.zeros((1, n + nw)), discrete)[0][:n, :n]
        if weights[1] is None:
            Q = _gramians(As, Bs, Cs, discrete)[1]
        else:  # W_o G
            Aw, Bw, Cw, Dw = weights[1]
            nw = Aw.shape[0]
            Aa = np.block([[As, np.zeros((n, nw))], [Bw @ Cs, Aw]])
            Ca = np.hstack([Dw @ Cs, Cw])
            Q = _gramians(Aa, np.zeros((n + nw, 1)), Ca, discrete)[1][:n, :n]
        bal = _balancing(P, Q)
        r = min(r, _minimal_count(bal[0]))
        Tl, Tr = _projection(*bal, r)
        stable = (Tl @ As @ Tr, Tl @ Bs, Cs @ Tr)
    return _assemble(stable, unstable, D, dt)


def bilinear(sys: LTIModel, alpha: float = 1.0, inverse: bool = False) -> LTIModel:
    """Norm-preserving bilinear (Cayley) map between continuous and discrete time.

    ``s = alpha (z - 1) / (z + 1)``, realised with ``sqrt(2 alpha)`` scalings so that Hankel
    singular values and the H∞ norm are preserved. ``inverse=False`` maps a continuous model to a
    discrete one (dt = 1), ``inverse=True`` maps a discrete model back to continuous time.

    Parameters
    ----------
    sys : control.LTI
    alpha : float
        Frequency scale (rad/s) mapped to z = i (a quarter of the sampling frequency).
    inverse : bool

    Returns
    -------
    control.StateSpace

    Examples
    --------
    >>> import control, numpy as np
    >>> G = control.ss([[-2.0]], [[1]], [[1]], [[0]])
    >>> Gd = bilinear(G, 2.0)
    >>> bool(np.allclose(hankel_singular_values(Gd), hankel_singular_values(G)))
    True
    """
    A, B, C, D, dt = _check_model("sys", sys)
    alpha = as_float("alpha", alpha, 0.0, strict_min=True)
    n = A.shape[0]
    I = np.eye(n)
    k = np.sqrt(2.0 * alpha)
    if not inverse:
        if dt != 0:
            raise DataError("bilinear: sys must be continuous-time (use inverse=True for discrete)")
        M = alpha * I - A
        if n and np.linalg.cond(M) > 1e13:
            raise DataError(f"bilinear: sys has a pole at s = alpha = {alpha}; choose another alpha")
        X = np.linalg.solve(M, np.hstack([I, B])) if n else np.zeros((0, n + B.shape[1]))
        Mi, MiB = X[:, :n], X[:, n:]
        return control.ss((alpha * I + A) @ Mi, k * MiB, k * C @ Mi, D + C @ MiB, 1.0)
    if dt == 0:
        raise DataError("bilinear(inverse=True): sys must be discrete-time")
    M = A + I
    if n and np.linalg.cond(M) > 1e13:
        raise DataError("bilinear(inverse=True): sys has a pole at z = -1, which has no continuous image")
    X = np.linalg.solve(M, np.hstack([I, B])) if n else np.zeros((0, n + B.shape[1]))
    Mi, MiB = X[:, :n], X[:, n:]
    return control.ss(alpha * (A - I) @ Mi, k * MiB, k * C @ Mi, D - C @ MiB, 0)


def _markov(A, B, C, D, K):
    """h[0] = D, h[k] = C A^(k-1) B for k = 1..K-1; shape (K, p, m)."""
    p, m = D.shape
    h = np.empty((K, p, m))
    h[0] = D
    X = B.copy()
    for k in range(1, K):  # loop over Markov parameters (a few hundred at most)
        h[k] = C @ X
        X = A @ X
    return h


def _n_markov(A, order, n_markov):
    """Number of Markov parameters: given, or enough for the impulse response to decay (≤ 400)."""
    if n_markov is not None:
        return as_int("n_markov", n_markov, 2 * order + 3, 20000)
    rho = float(np.max(np.abs(linalg.eigvals(A)))) if A.size else 0.0
    decay = int(np.ceil(np.log(1e-10) / np.log(rho))) if 0 < rho < 1 else 0
    return int(np.clip(decay, max(6 * order + 20, 60), 400))


def _kung(h, order):
    """Kung's SVD realization from Markov parameters h[0..K-1] (shape (K, p, m))."""
    K, p, m = h.shape
    rows = (K - 1) // 2 + 1
    cols = K - rows
    # block Hankel H[i, j] = h[i + j + 1], i < rows, j < cols (uses h[1..K-1])
    H = np.empty((rows * p, cols * m))
    for i in range(rows):  # loop over block rows
        H[i * p:(i + 1) * p] = np.concatenate([h[i + 1 + j] for j in range(cols)], axis=1)
    U, s, Vh = linalg.svd(H, full_matrices=False)
    r = min(order, _minimal_count(s))
    if r == 0:
        return np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)), h[0], s
    sq = np.sqrt(s[:r])
    O = U[:, :r] * sq
    Ctr = sq[:, None] * Vh[:r]
    # shift invariance of the extended observability matrix
    A = linalg.lstsq(O[:-p], O[p:])[0]
    return A, Ctr[:, :m], O[:p], h[0], s


def approximate_realization(sys: LTIModel | ArrayLike, order: int, n_markov: int | None = None,
                            Ts: float = 1.0) -> LTIModel:
    """Approximate realization (Ho–Kalman / Kung) from Markov parameters.

    A block Hankel matrix of the Markov parameters ``h(1..K-1)`` is decomposed by SVD; the
    leading ``order`` singular directions give the extended observability and controllability
    matrices, and ``A`` follows from the shift invariance of the former (Kung 1978). Exact for a
    system of McMillan degree ≤ ``order`` when ``K`` is large enough.

    Parameters
    ----------
    sys : control.LTI or array_like
        A model, or its impulse response: shape (K,) (SISO) or (K, p, m), with ``h[0] = D`` and
        ``h[k] = C A^(k-1) B``. For a continuous-time model the Markov parameters are taken of
        its bilinear image (:func:`bilinear`, ``alpha`` = geometric mean of the pole magnitudes),
        the realization is mapped back, so the result is again continuous-time.
    order : int
        Number of states of the result (including the unstable ones of a model, which are kept).
    n_markov : int, optional
        Number K of Markov parameters used (default: enough for the impulse response to decay
        to 1e-10 of its size, at least ``max(6 order + 20, 60)``, at most 400).
    Ts : float
        Sampling period of the result when ``sys`` is an impulse-response array.

    Returns
    -------
    control.StateSpace

    Examples
    --------
    >>> import numpy as np
    >>> h = np.r_[0.0, 0.5 ** np.arange(40)]             # 1 / (z - 0.5)
    >>> R = approximate_realization(h, 1)
    >>> np.round(R.A, 8)
    array([[0.5]])
    """
    if isinstance(sys, control.LTI):
        A, B, C, D, dt = _check_model("sys", sys)
        order = as_int("order", order, 0, A.shape[0])
        discrete = dt > 0
        stable, unstable = _split(A, B, C, discrete)
        nu = unstable[0].shape[0]
        if order < nu:
            raise DataError(f"order must be at least {nu} (the unstable poles are kept), got {order}")
        As, Bs, Cs = stable
        if not discrete:
            lam = linalg.eigvals(As) if As.size else np.ones(1)
            alpha = float(np.exp(np.mean(np.log(np.maximum(np.abs(lam), 1e-300)))))
            Gd = bilinear(control.ss(As, Bs, Cs, D, 0), alpha)
            (Ad, Bd, Cd, Dd), _ = _mats(Gd)
            K = _n_markov(Ad, order, n_markov)
            Ar, Br, Cr, Dr, _ = _kung(_markov(Ad, Bd, Cd, Dd, K), order - nu)
            back = bilinear(control.ss(Ar, Br, Cr, Dr, 1.0), alpha, inverse=True)
            (Ar, Br, Cr, Dr), _ = _mats(back)
            return _assemble((Ar, Br, Cr), unstable, Dr, 0.0)
        K = _n_markov(As, order, n_markov)
        Ar, Br, Cr, Dr, _ = _kung(_markov(As, Bs, Cs, D, K), order - nu)
        return _assemble((Ar, Br, Cr), unstable, Dr, dt)
    h = as_real_array("sys (impulse response)", sys, ndim=(1, 3), min_len=3)
    if h.ndim == 1:
        h = h[:, None, None]
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    order = as_int("order", order, 0, (h.shape[0] - 1) // 2)
    if n_markov is not None:
        h = h[: as_int("n_markov", n_markov, 3, h.shape[0])]
    Ar, Br, Cr, Dr, _ = _kung(h, order)
    return control.ss(Ar, Br, Cr, Dr, Ts)


def reduce(sys: LTIModel, order: int, method: str = "balanced_truncation", **options: Any) -> LTIModel:
    """Reduce ``sys`` to ``order`` states with one of :data:`METHODS`.

    Parameters
    ----------
    sys : control.LTI
    order : int
    method : str
        ``"balanced_truncation"``, ``"singular_perturbation"``, ``"frequency_weighted"`` or
        ``"approximate_realization"``.
    **options
        Passed to the method (e.g. ``output_weight`` for ``"frequency_weighted"``).

    Returns
    -------
    control.StateSpace

    Examples
    --------
    >>> import control
    >>> G = control.drss(6, 1, 1); G.dt = 1.0
    >>> reduce(G, 2, "singular_perturbation").nstates
    2
    """
    from .checks import as_choice

    method = as_choice("method", method, METHODS)
    fn = {"balanced_truncation": balanced_truncation, "singular_perturbation": singular_perturbation,
          "frequency_weighted": frequency_weighted,
          "approximate_realization": approximate_realization}[method]
    import inspect

    allowed = set(inspect.signature(fn).parameters) - {"sys", "order"}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise DataError(f"reduce: method {method!r} has no option {', '.join(unknown)}; "
                        f"accepted: {', '.join(sorted(allowed)) or 'none'}")
    return fn(sys, order, **options)
