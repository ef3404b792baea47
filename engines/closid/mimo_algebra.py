"""State-space algebra of the multivariable CLOSID side ([DY] §3, Prop. 3.1): series, parallel and
feedback interconnections of ``(A, B, C, D)`` quadruples, simulation, and the normalized right and
left coprime factors and stabilized auxiliary systems by Riccati formulas (ALGORITHMS Appendix A).
"""
from __future__ import annotations

import control
import numpy as np
from scipy import linalg, signal

from ..data import DataError
from ..lti import as_ss, check_lti, is_stable_discrete, poles
from ..types import ArrayLike, FloatArray, LTIModel

__all__ = ["normalized_rcf", "normalized_lcf", "stabilized_auxiliary"]

_RANK_TOL = 1e-9


# ============================================================================================
# small state-space algebra (explicit formulas: python-control's interconnections add checks
# and conversions we do not want for systems without states)
# ============================================================================================
def _abcd(sys: LTIModel) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    S = as_ss(sys)
    A, B, C, D = (np.atleast_2d(np.asarray(a, float)) for a in (S.A, S.B, S.C, S.D))
    return A, B, C, D  # a fixed 4-tuple, so that _mk(*_abcd(S), Ts) type-checks


def _mk(A, B, C, D, Ts):
    D = np.atleast_2d(np.asarray(D, float))
    p, m = D.shape
    n = np.asarray(A).size and np.asarray(A).shape[0]
    A = np.asarray(A, float).reshape(n, n)
    B = np.asarray(B, float).reshape(n, m)
    C = np.asarray(C, float).reshape(p, n)
    return control.ss(A, B, C, D, Ts)


def _series(first, second):
    """``second * first``: the input goes through ``first`` first."""
    A1, B1, C1, D1 = _abcd(first)
    A2, B2, C2, D2 = _abcd(second)
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A1, np.zeros((n1, n2))], [B2 @ C1, A2]])
    return _mk(A, np.vstack([B1, B2 @ D1]), np.hstack([D2 @ C1, C2]), D2 @ D1, first.dt)


def _parallel(G1, G2, sign=1.0):
    """``G1 + sign * G2``."""
    A1, B1, C1, D1 = _abcd(G1)
    A2, B2, C2, D2 = _abcd(G2)
    return _mk(linalg.block_diag(A1, A2), np.vstack([B1, B2]), np.hstack([C1, sign * C2]),
               D1 + sign * D2, G1.dt)


def _hstack(G1, G2):
    """``[G1, G2]`` (inputs side by side, outputs added)."""
    A1, B1, C1, D1 = _abcd(G1)
    A2, B2, C2, D2 = _abcd(G2)
    return _mk(linalg.block_diag(A1, A2), linalg.block_diag(B1, B2), np.hstack([C1, C2]),
               np.hstack([D1, D2]), G1.dt)


def _vstack(G1, G2):
    """``[G1; G2]`` (one input, outputs stacked)."""
    A1, B1, C1, D1 = _abcd(G1)
    A2, B2, C2, D2 = _abcd(G2)
    return _mk(linalg.block_diag(A1, A2), np.vstack([B1, B2]), linalg.block_diag(C1, C2),
               np.vstack([D1, D2]), G1.dt)


def _feedback_pos(G, K):
    """``G (I - K G)^-1``: y = G e, e = w + K y."""
    A1, B1, C1, D1 = _abcd(G)
    A2, B2, C2, D2 = _abcd(K)
    W = np.eye(D1.shape[1]) - D2 @ D1
    if np.linalg.cond(W) > 1e12:
        raise DataError("the reconstruction is not well posed (I - C(inf) G(inf) is singular)")
    E = np.linalg.inv(W)
    Ex = E @ np.hstack([D2 @ C1, C2])          # e = Ex [x1; x2] + E w
    Yx = np.hstack([C1, np.zeros((C1.shape[0], A2.shape[0]))]) + D1 @ Ex
    A = linalg.block_diag(A1, A2) + np.vstack([B1 @ Ex, B2 @ Yx])
    B = np.vstack([B1 @ E, B2 @ D1 @ E])
    return _mk(A, B, Yx, D1 @ E, G.dt)


def _static(Dm, Ts):
    Dm = np.atleast_2d(np.asarray(Dm, float))
    return _mk(np.zeros((0, 0)), np.zeros((0, Dm.shape[1])), np.zeros((Dm.shape[0], 0)), Dm, Ts)


def _pinv_ss(sys, Dplus):
    """``(A - B D+ C, B D+, -D+ C, D+)``: an inverse (left, right or two-sided, as ``D+`` is for
    ``D``) of ``sys`` (the hidden modes cancel exactly with zero initial states)."""
    A, B, C, D = _abcd(sys)
    return _mk(A - B @ Dplus @ C, B @ Dplus, -Dplus @ C, Dplus, sys.dt)


def _inverse(sys, what):
    A, B, C, D = _abcd(sys)
    if D.shape[0] != D.shape[1] or np.linalg.matrix_rank(D, _RANK_TOL * max(np.abs(D).max(), 1e-300)) < D.shape[0]:
        raise DataError(f"{what} has a singular direct feedthrough D, so its inverse is not proper")
    return _pinv_ss(sys, np.linalg.inv(D))


def _x_over_y(stacked, p):
    """``X Y^-1`` from ``stacked = [X; Y]`` (X the first p outputs, Y square)."""
    A, B, C, D = _abcd(stacked)
    Cx, Cy, Dx, Dy = C[:p], C[p:], D[:p], D[p:]
    if np.linalg.matrix_rank(Dy, _RANK_TOL * max(np.abs(Dy).max(), 1e-300)) < Dy.shape[0]:
        raise DataError("the identified denominator factor has a singular feedthrough, so the "
                        "plant N D^-1 is improper")
    Di = np.linalg.inv(Dy)
    return _mk(A - B @ Di @ Cy, B @ Di, Cx - Dx @ Di @ Cy, Dx @ Di, stacked.dt)


def _transpose(sys):
    A, B, C, D = _abcd(sys)
    return _mk(A.T, C.T, B.T, D.T, sys.dt)


def simulate(sys: LTIModel, U: ArrayLike) -> FloatArray:
    """Zero-state response of a state-space model to ``U`` (N, m), accurate for the large
    non-minimal (repeated-eigenvalue) filter realisations built here.

    Real Schur form ``A = Q T Q'`` (orthogonal, so no ill-conditioned modal basis), then the
    quasi-triangular recursion from the last state up: each 1x1 or 2x2 diagonal block is one
    ``lfilter`` driven by the input and the states already computed (work O(n^2 N), no loop
    over samples).
    """
    A, B, C, D = _abcd(sys)
    U = np.asarray(U, float)  # first: a list has no .shape
    U = U.reshape(U.shape[0], -1)
    Y = U @ D.T
    n = A.shape[0]
    if n == 0:
        return Y
    T, Q = linalg.schur(A, output="real")
    G = U @ (Q.T @ B).T                     # drive of the transformed states, (N, n)
    X = np.zeros((U.shape[0], n))
    k = n - 1
    while k >= 0:   # loop over the (few) diagonal blocks, not samples
        two = k > 0 and abs(T[k, k - 1]) > 0
        lo = k - 1 if two else k
        g = G[:, lo:k + 1] + X[:, k + 1:] @ T[lo:k + 1, k + 1:].T
        if two:
            a, b, c, d = T[lo, lo], T[lo, k], T[k, lo], T[k, k]
            den = [1.0, -(a + d), a * d - b * c]
            X[:, lo] = signal.lfilter([0, 1, -d], den, g[:, 0]) + signal.lfilter([0, 0, b], den, g[:, 1])
            X[:, k] = signal.lfilter([0, 1, -a], den, g[:, 1]) + signal.lfilter([0, 0, c], den, g[:, 0])
        else:
            X[:, k] = signal.lfilter([0, 1], [1, -T[k, k]], g[:, 0])
        k = lo - 1
    return Y + X @ (C @ Q).T


def _stable_ss(sys):
    p = poles(sys)
    return is_stable_discrete(p)


def _ts(sys):
    return 1.0 if sys.dt is True else float(sys.dt)


# ============================================================================================
# coprime factorisations (Riccati formulas)
# ============================================================================================
def _rcf_gain(A, B, C, D):
    """Gain F and W = H^-1/2 of the normalised right coprime factorisation of (A, B, C, D)."""
    m = B.shape[1]
    R = np.eye(m) + D.T @ D
    if A.shape[0] == 0:
        return np.zeros((m, 0)), _inv_sqrt(R)
    try:
        X = linalg.solve_discrete_are(A, B, C.T @ C, R, s=C.T @ D)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DataError(f"no normalised coprime factorisation: the Riccati equation has no "
                        f"stabilising solution ({exc}); the model has an unstable mode that is not "
                        "reachable from its input or not visible in its output") from None
    H = R + B.T @ X @ B
    F = -np.linalg.solve(H, B.T @ X @ A + D.T @ C)
    if A.size and not is_stable_discrete(np.linalg.eigvals(A + B @ F)):
        raise DataError("no normalised coprime factorisation: the Riccati solution does not "
                        "stabilise the model (an unstable mode is not reachable)")
    return F, _inv_sqrt(H)


def _inv_sqrt(H):
    w, V = np.linalg.eigh((H + H.T) / 2)
    return (V / np.sqrt(w)) @ V.T


def normalized_rcf(sys: LTIModel) -> tuple[LTIModel, LTIModel]:
    """Normalised right coprime factorisation ``sys = N M^-1`` of a discrete p x m model.

    With the stabilising solution ``X`` of the discrete Riccati equation
    ``X = A'XA - (A'XB + C'D) H^-1 (B'XA + D'C) + C'C``, ``H = I + D'D + B'XB``,
    ``F = -H^-1 (B'XA + D'C)`` and ``W = H^-1/2``:
    ``M = (A + BF, BW, F, W)``, ``N = (A + BF, BW, C + DF, DW)``; then
    ``M~ M + N~ N = I`` on the unit circle and ``M``, ``N`` are stable.

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        Discrete-time, proper, any number of inputs and outputs, stable or not.

    Returns
    -------
    N, M : control.StateSpace
        ``N`` p x m, ``M`` m x m.

    Examples
    --------
    >>> import control, numpy as np
    >>> from engines.lti import freqresp
    >>> G = control.ss([[1.5, 0], [0, 0.5]], np.eye(2), [[1, 1], [0, 1]], np.zeros((2, 2)), 1.0)
    >>> N, M = normalized_rcf(G)
    >>> w = np.linspace(0.1, 3, 4)
    >>> Nw, Mw = freqresp(N, w), freqresp(M, w)
    >>> I = np.einsum('ijk,ilk->jlk', Nw.conj(), Nw) + np.einsum('ijk,ilk->jlk', Mw.conj(), Mw)
    >>> bool(np.allclose(I, np.eye(2)[:, :, None]))
    True
    """
    check_lti("sys", sys, discrete=True)
    A, B, C, D = _abcd(sys)
    F, W = _rcf_gain(A, B, C, D)
    Ts = _ts(sys)
    M = _mk(A + B @ F, B @ W, F, W, Ts)
    N = _mk(A + B @ F, B @ W, C + D @ F, D @ W, Ts)
    return N, M


def normalized_lcf(sys: LTIModel) -> tuple[LTIModel, LTIModel]:
    """Normalised left coprime factorisation ``sys = M~^-1 N~`` (the transposed right one).

    Returns
    -------
    Mt, Nt : control.StateSpace
        ``Mt`` p x p, ``Nt`` p x m, stable, ``M~ M~* + N~ N~* = I`` on the unit circle.

    Examples
    --------
    >>> import control, numpy as np
    >>> G = control.ss([[1.2]], [[1.0, 0.5]], [[1.0], [2.0]], np.zeros((2, 2)), 1.0)
    >>> Mt, Nt = normalized_lcf(G)
    >>> Mt.noutputs, Mt.ninputs, Nt.noutputs, Nt.ninputs
    (2, 2, 2, 2)
    """
    check_lti("sys", sys, discrete=True)
    N, M = normalized_rcf(_transpose(as_ss(sys)))
    return _transpose(M), _transpose(N)


def stabilized_auxiliary(controller: LTIModel) -> LTIModel:
    """A model ``G_x`` (p x m) stabilised by the m x p ``controller``.

    Zero (no states) for a stable controller; otherwise the observer-based compensator of the
    controller, ``G_x = (A_c + B_c F + L C_c + L D_c F, L, F, 0)``, with ``F`` the gain of the
    normalised right and ``L`` that of the normalised left coprime factorisation of ``C``. The
    loop has the poles ``eig(A_c + B_c F)`` and ``eig(A_c + L C_c)`` (separation principle).

    Parameters
    ----------
    controller : control.StateSpace or control.TransferFunction
        Discrete-time, m outputs and p inputs.

    Returns
    -------
    control.StateSpace

    Examples
    --------
    >>> import control, numpy as np
    >>> from engines.lti import loop_ss, is_stable
    >>> C = control.ss([[1.0, 0], [0, 1.0]], np.eye(2), np.diag([0.2, 0.3]), np.diag([0.5, 0.4]), 1.0)
    >>> Gx = stabilized_auxiliary(C)                 # integrating 2x2 controller
    >>> bool(is_stable(loop_ss(Gx, C)))
    True
    """
    check_lti("controller", controller, discrete=True)
    A, B, C, D = _abcd(controller)
    Ts = _ts(controller)
    m, p = D.shape
    if _stable_ss(controller):
        return _static(np.zeros((p, m)), Ts)
    F, _ = _rcf_gain(A, B, C, D)
    Lt, _ = _rcf_gain(A.T, C.T, B.T, D.T)
    L = Lt.T
    Gx = _mk(A + B @ F + L @ C + L @ D @ F, L, F, np.zeros((p, m)), Ts)
    return Gx
