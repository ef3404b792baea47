"""CLOSID's polynomial algebra ([CL], [DY]; ALGORITHMS §2, Appendix A): coprime factorisations of
SISO models in q^-1 (normalized, polynomial, unit), the dead-beat auxiliary model, the stability
test of a loop, and the cancellation of common factors of reconstructed plants.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..checks import as_choice, as_float, as_real_array
from ..data import DataError
from ..lti import check_lti, loop_ss, poles, q_coeffs, tf_q
from ..poly import is_stable_poly
from ..poly import padd as _padd
from ..poly import pmul as _pmul
from ..poly import trim as _ptrim
from ..types import ArrayLike, FloatArray, LTIModel

__all__ = [
    "normalized_coprime", "polynomial_coprime", "CoprimeFactors", "deadbeat_auxiliary",
    "stabilizes", "cancel_common_factors", "CANCEL_TOL",
]

#: relative tolerance for cancelling common pole-zero pairs in reconstructed plant models
CANCEL_TOL = 1e-6
#: largest degree of a reconstructed plant whose common factors are cancelled (work ~ degree^4)
CANCEL_MAX_DEGREE = 80
#: the coprime factorisations offered by coprime(), dual_youla() and dual_youla_plant()
_FACTORS = ("normalized", "polynomial", "unit")


# ============================================================================================
# polynomial helpers (ascending powers of q^-1)
# ============================================================================================
def _pstable(p, radius=None):
    """Stable causal denominator: nonzero constant term, all roots inside ``radius``."""
    return is_stable_poly(p, radius, causal=True)


# ============================================================================================
# coprime factorisations
# ============================================================================================
@dataclass(frozen=True)
class CoprimeFactors:
    """Right coprime factors ``N = n / f``, ``D = d / f`` of a SISO model ``G = N / D``.

    ``n``, ``d``, ``f`` are polynomials in q^-1 (ascending powers, equal length); ``f`` is stable.

    Attributes
    ----------
    n, d, f : ndarray
    Ts : float
    kind : str
        ``"normalized"``, ``"polynomial"`` or ``"unit"`` (``N = G``, ``D = 1``).
    """

    n: np.ndarray
    d: np.ndarray
    f: np.ndarray
    Ts: float
    kind: str

    @property
    def N(self) -> LTIModel:
        """The numerator factor as a transfer function."""
        return tf_q(self.n, self.f, self.Ts)

    @property
    def D(self) -> LTIModel:
        """The denominator factor as a transfer function."""
        return tf_q(self.d, self.f, self.Ts)


def normalized_coprime(sys: LTIModel) -> CoprimeFactors:
    """Normalised right coprime factorisation of a SISO discrete-time model (ALGORITHMS App. A).

    Finds stable ``N = n/f``, ``D = d/f`` with ``G = N/D`` and ``|N|^2 + |D|^2 = 1`` on the unit
    circle, by spectral factorisation of ``n n~ + d d~``.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        Proper SISO discrete-time model (stable or unstable).

    Returns
    -------
    CoprimeFactors
        With ``kind = "normalized"``; ``f`` has a positive constant term.

    Raises
    ------
    DataError
        If the model is not SISO discrete-time proper, or ``n`` and ``d`` share a zero on the unit
        circle (then no normalised factorisation exists).

    Examples
    --------
    >>> import numpy as np
    >>> from engines.lti import tf_q, freqresp
    >>> F = normalized_coprime(tf_q([0, 1], [1, -2.0]))      # unstable 1/(z - 2)
    >>> w = np.linspace(0, np.pi, 5)
    >>> bool(np.allclose(abs(freqresp(F.N, w))**2 + abs(freqresp(F.D, w))**2, 1))
    True
    """
    check_lti("sys", sys, discrete=True, siso=True)
    n, d = q_coeffs(sys)
    Ts = _ts(sys)
    k = d.size - 1
    if k == 0:
        f = np.array([np.hypot(n[0], d[0])])
        return CoprimeFactors(n, d, f, Ts, "normalized")
    # equal-length arrays: read as descending powers of z (ALGORITHMS §1.2); c is palindromic,
    # leading zeros are roots at infinity whose partners np.roots returns as zeros at 0
    c = np.convolve(n, n[::-1]) + np.convolve(d, d[::-1])
    ct = np.trim_zeros(c, "f")
    roots = np.roots(ct) if ct.size > 1 else np.zeros(0, complex)
    roots = roots[np.argsort(np.abs(roots))]
    if roots.size < k or np.abs(roots[k - 1]) >= 1 - 1e-7:
        raise DataError("sys: numerator and denominator share a zero on (or numerically at) the "
                        "unit circle; no normalised coprime factorisation exists")
    stable = roots[:k]
    f0 = np.real(np.poly(stable))
    f = f0 * np.hypot(n.sum(), d.sum()) / abs(f0.sum())
    if not _pstable(f):
        raise DataError("sys: the spectral factor is not stable (factors close to the unit circle)")
    return CoprimeFactors(n, d, f, Ts, "normalized")


def polynomial_coprime(sys: LTIModel) -> CoprimeFactors:
    """Polynomial (FIR, hence stable) coprime factors ``N = b``, ``D = a`` of ``G = b/a``.

    The pair is coprime over RH_inf iff ``b`` and ``a`` have no common zero in ``|z| >= 1``
    (ALGORITHMS §2.5). ``a(0) = 1``.
    """
    check_lti("sys", sys, discrete=True, siso=True)
    n, d = q_coeffs(sys)
    return CoprimeFactors(n, d, np.ones(1), _ts(sys), "polynomial")


def _unit_coprime(sys):
    n, d = q_coeffs(sys)
    if not _pstable(d):
        raise DataError("factors='unit' (N = G, D = 1) needs a stable model")
    return CoprimeFactors(n, d, d.copy(), _ts(sys), "unit")


def _factor(sys, kind):
    return {"normalized": normalized_coprime, "polynomial": polynomial_coprime,
            "unit": _unit_coprime}[kind](sys)


def deadbeat_auxiliary(controller: LTIModel) -> LTIModel:
    """A model stabilised by ``controller``: strictly proper ``G_x = b_x/a_x`` with
    ``d_c a_x + n_c b_x = 1`` (all closed-loop poles at the origin).

    Used as the default auxiliary model of :func:`coprime` and :func:`dual_youla` when the
    controller is unstable (then ``G_x = 0`` is not stabilised by it). The order equals the
    controller's order.

    Parameters
    ----------
    controller : control.TransferFunction or control.StateSpace
        SISO discrete-time controller.

    Returns
    -------
    control.TransferFunction

    Raises
    ------
    DataError
        If the Diophantine equation has no solution (``n_c`` and ``d_c`` not coprime).
    """
    check_lti("controller", controller, discrete=True, siso=True)
    nc, dc = q_coeffs(controller)
    nc = _ptrim(nc)
    dc = _ptrim(dc)
    k = max(dc.size, nc.size) - 1
    Ts = _ts(controller)
    if k == 0:
        return tf_q([0.0], [1.0], Ts)
    if not np.any(nc):
        raise DataError("controller is zero; no model is stabilised by it unless it is stable")
    # unknowns a_1..a_k, b_1..b_k; coefficients of d_c a_x + n_c b_x at q^-1 .. q^-(2k)
    L = 2 * k + 1
    M = np.zeros((L, 2 * k))
    rhs = np.zeros(L)
    rhs[: dc.size] -= dc  # the "1" of a_x times d_c moves to the right-hand side
    rhs[0] += 1.0
    for j in range(1, k + 1):
        M[j: j + dc.size, j - 1] += dc
        M[j: j + nc.size, k + j - 1] += nc
    sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    if np.linalg.norm(M @ sol - rhs) > 1e-8 * max(1.0, float(np.linalg.norm(rhs))):
        raise DataError("controller: d_c a + n_c b = 1 has no solution (numerator and denominator "
                        "of the controller are not coprime); give an auxiliary model")
    a = np.concatenate([[1.0], sol[:k]])
    b = np.concatenate([[0.0], sol[k:]])
    return tf_q(b, a, Ts)


def stabilizes(controller: LTIModel, plant: LTIModel) -> bool:
    """True if ``controller`` internally stabilises ``plant`` (poles of T(P, C), hidden modes kept)."""
    p = poles(loop_ss(plant, controller))
    return bool(p.size == 0 or np.abs(p).max() < 1.0)


def _ts(sys):
    return 1.0 if sys.dt is True else float(sys.dt)


def _check_tol(tol):
    return as_float("tol", tol, 0.0, 1e-1)


def _convmat(p, n):
    """Matrix T with T @ v == np.convolve(p, v) for len(v) == n."""
    T = np.zeros((p.size + n - 1, n))
    for j in range(n):  # loop over the (few) coefficients
        T[j: j + p.size, j] = p
    return T


def cancel_common_factors(num: ArrayLike, den: ArrayLike,
                          tol: float = CANCEL_TOL) -> tuple[FloatArray, FloatArray, int, int]:
    """Cancel the approximate common factors of ``num/den`` (equal-length q^-1 arrays).

    The arrays are read as polynomials in z (descending powers, ALGORITHMS §1.2), so delays
    (roots at z = 0) take part. A common factor of degree k exists, to relative tolerance
    ``tol``, when the Sylvester-type matrix of ``num v = den u`` (``deg v = deg den - k``) has
    ``sigma_min <= tol * sigma_max`` after scaling both polynomials to unit norm; the largest such
    k is taken and the reduced pair ``(u, v)`` is its null vector. In words: a common factor is
    cancelled when a relative perturbation of about ``tol`` of the coefficients makes it exact.

    Returns
    -------
    b, a : ndarray
        Reduced numerator and denominator, equal length, ascending q^-1, ``a[0] = 1``.
    order_before, order_after : int
    """
    num = as_real_array("num", num, ndim=1, min_len=1, atleast_1d=True)
    den = as_real_array("den", den, ndim=1, min_len=1, atleast_1d=True)
    tol = _check_tol(tol)
    L = max(num.size, den.size)
    if L - 1 > CANCEL_MAX_DEGREE:
        # the search below costs up to n SVDs of 2n x 2n matrices: bound the work up front
        raise DataError(f"the reconstructed plant has degree {L - 1}; common factors can be cancelled up to "
                        f"degree {CANCEL_MAX_DEGREE}; use lower model orders")
    if den[0] == 0:
        raise DataError("den must have a nonzero constant term den[0] (a proper plant)")
    num, den = np.pad(num, (0, L - num.size)), np.pad(den, (0, L - den.size))
    if not np.any(num):
        return np.zeros(1), np.ones(1), L - 1, 0
    p = np.trim_zeros(num, "f")                 # descending z: leading zeros lower the degree
    q = den
    sp, sq = np.abs(p).max(), np.abs(q).max()   # scale first: the norms of 1e200 coefficients overflow
    p, q = p / sp, q / sq
    gain = (sp / sq) * (np.linalg.norm(p) / np.linalg.norm(q))  # the scaling below changes num/den by this
    p = p / np.linalg.norm(p)
    q = q / np.linalg.norm(q)
    m, n = p.size - 1, q.size - 1
    u, v = p, q
    for k in range(min(m, n), 0, -1):
        T = np.hstack([_convmat(p, n - k + 1), -_convmat(q, m - k + 1)])
        try:
            U, s, Vt = np.linalg.svd(T)
        except np.linalg.LinAlgError:
            raise DataError("num and den are too badly scaled to find their common factors") from None
        if s[-1] <= tol * s[0]:
            vec = Vt[-1]
            v, u = vec[: n - k + 1], vec[n - k + 1:]
            break
    if abs(v[0]) <= 1e-12 * np.abs(v).max():
        return num / den[0], den / den[0], n, n  # would become improper: keep as is
    b = gain * np.concatenate([np.zeros(v.size - u.size), u]) / v[0]
    return b, v / v[0], n, v.size - 1


def _reduce(num, den, Ts, tol):
    """Plant num/den (q^-1) with common factors cancelled to relative tolerance ``tol``."""
    num = np.asarray(num, float)
    den = np.asarray(den, float)
    n = max(num.size, den.size)
    num, den = np.pad(num, (0, n - num.size)), np.pad(den, (0, n - den.size))
    scale = max(np.abs(den).max(), 1e-300)
    if abs(den[0]) <= 1e-10 * scale:
        raise DataError("the reconstructed plant is improper (its denominator has no constant term, "
                        "e.g. 1 - C(inf) R(inf) = 0); use a strictly proper object structure (nk >= 1)")
    b, a, before, after = cancel_common_factors(num, den, tol)
    return tf_q(b, a, Ts), before, after


def _poly_of(model):
    """(beta, alpha) of an identified SISO object, alpha(0) = 1."""
    return q_coeffs(model)


# ============================================================================================
# auxiliary model handling shared by coprime and dual-Youla
# ============================================================================================
def _auxiliary(auxiliary, ctrl, Ts, factors):
    if auxiliary is None:
        auxiliary = "zero" if ctrl.stable else "deadbeat"
    if isinstance(auxiliary, str):
        kind = as_choice("auxiliary", auxiliary, ("zero", "deadbeat"))
        if kind == "zero":
            if not ctrl.stable:
                raise DataError("auxiliary='zero' needs a stable controller (G_x = 0 must be "
                                "stabilised by C); use 'deadbeat' or give a model")
            Gx = tf_q([0.0], [1.0], Ts)
        else:
            Gx = deadbeat_auxiliary(ctrl.sys)
    else:
        check_lti("auxiliary", auxiliary, Ts=Ts, discrete=True, siso=True)
        Gx = auxiliary
    Fx = _factor(Gx, factors)
    Lam = _padd(_pmul(ctrl.dc, Fx.d), _pmul(ctrl.nc, Fx.n))
    if not _pstable(Lam):
        raise DataError("the auxiliary model G_x is not stabilised by the controller (roots of "
                        "d_c a_x + n_c b_x on or outside the unit circle); choose another G_x")
    return tf_q(*q_coeffs(Gx), Ts), Fx, Lam
