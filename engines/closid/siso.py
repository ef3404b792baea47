"""CLOSID: identification of a plant from data measured in closed loop.

Re-implements the five parametric methods and the non-parametric method of the Delft CLOSID
toolbox (Van den Hof, de Callafon & van Donkelaar 1996, [CL] in ALGORITHMS.md; the theory is in
[DY] Van den Hof & de Callafon, [AV] Gevers, Ljung & Van den Hof and [TM] van Donkelaar &
Van den Hof, all in the same volume). One function per method, under the paper's name:

* :func:`two_stage` -- x = S_hat r, z = y; plant G(theta) fitted directly.
* :func:`indirect` -- x = r, z = y, object R = G/(1 + C G); plant G = R / (1 - C R).
* :func:`tailor_made` -- x = r, z = y; plant G(theta) fitted through G/(1 + C G).
* :func:`coprime` -- x = r/(D_x + C N_x), z = (y, u), object (N, D); plant G = N / D.
* :func:`dual_youla` -- x = r/(D_x + C N_x), z = (y - G_x u)/(D_c + G_x N_c), object R;
  plant G = (N_x + D_c R)/(D_x - N_c R).
* :func:`spectral` -- x = r, z = (y, u); G = Phi_yr / Phi_ur.

Step 3 alone is available as :func:`indirect_plant` and :func:`dual_youla_plant`; the factors as
:func:`normalized_coprime`, :func:`polynomial_coprime`, :func:`deadbeat_auxiliary`.

Loop convention (ALGORITHMS §1.1): ``y = G u + v``, ``u = r1 + C (r2 - y)``, ``r = r1 + C r2``.

Multivariable data (``u`` (N, m), ``y`` (N, p)) go to :mod:`engines.closid.mimo` (state-space
algebra, normalised coprime factors by Riccati formulas, [DY] Prop. 3.1 objects for the indirect
method); the returned model is then a minimal p x m ``StateSpace``. The polynomial code below is
the SISO path; its results are unchanged. Tailor-made stays SISO.

Numerical choices where the papers are silent (all documented in the functions):

* Signals are never run through an unstable controller. With ``C = n_c / d_c`` (polynomials in
  q^-1, ``d_c(0) = 1``) the signal ``w = d_c r1 + n_c r2 = d_c r`` is an FIR combination; every
  filter that needs ``r`` is rewritten with ``w`` and the stable polynomial
  ``Lambda_x = d_c a_x + n_c b_x`` (ALGORITHMS §2.5). The indirect and two-stage methods, whose
  object is driven by ``r`` itself, prefilter ``x`` and ``z`` by the unstable factor ``d_u`` of
  ``d_c`` when ``r2`` is present (the object is unchanged; only the noise weighting changes).
* Coprime factors are triples ``(n, d, f)`` of q^-1 polynomials, ``N = n/f``, ``D = d/f``.
  Default: normalised coprime factors (Appendix A, :func:`normalized_coprime`).
* Default auxiliary model ``G_x``: zero when ``C`` is stable (dual-Youla then is the indirect
  method, [DY] Prop. 6.1), otherwise the *dead-beat auxiliary* (:func:`deadbeat_auxiliary`), the
  strictly proper model of the controller's order with ``d_c a_x + n_c b_x = 1``.
* Reconstructed plants are reduced by :func:`cancel_common_factors` (approximate polynomial GCD
  with relative tolerance ``tol``, default :data:`CANCEL_TOL`); orders before and after are in
  ``details``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from scipy import signal

from ..checks import as_callable, as_choice, as_float, as_int, as_real_array
from ..data import DataError, TimeData
from ..correlation import xcov
from ..estimate.structures import ARMAX, ARX, BJ, FIR, N4SID, OE, Estimate, nrmse_fit
from ..optimize import levenberg_marquardt
from ..lti import check_lti, is_stable, loop_ss, poles, q_coeffs, stable_poles, tf_q
from ..poly import is_stable_poly
from ..poly import padd as _padd
from ..poly import pmul as _pmul
from ..poly import roots as _proots
from ..poly import trim as _ptrim
from . import mimo as _mimo
from ..estimate import uncertainty as _unc
from .mimo import OBJECTS, admissible_objects, normalized_lcf, normalized_rcf, stabilized_auxiliary
from ..types import ArrayLike, FloatArray, LTIModel, Progress, Structure

__all__ = [
    "two_stage", "indirect", "tailor_made", "coprime", "dual_youla", "spectral",
    "normalized_coprime", "polynomial_coprime", "CoprimeFactors", "deadbeat_auxiliary",
    "combined_excitation", "stabilizes", "cancel_common_factors", "theta_set_matrix",
    "indirect_plant", "dual_youla_plant", "CANCEL_TOL",
    "normalized_rcf", "normalized_lcf", "stabilized_auxiliary", "admissible_objects", "OBJECTS",
    "construct_signals",
]

#: relative tolerance for cancelling common pole-zero pairs in reconstructed plant models
CANCEL_TOL = 1e-6
#: largest degree of a reconstructed plant whose common factors are cancelled (work ~ degree^4)
CANCEL_MAX_DEGREE = 80
_STRUCTURES = (ARX, ARMAX, OE, BJ, FIR, N4SID)
#: the coprime factorisations offered by coprime(), dual_youla() and dual_youla_plant()
_FACTORS = ("normalized", "polynomial", "unit")


# ============================================================================================
# polynomial helpers (ascending powers of q^-1)
# ============================================================================================
def _pstable(p, radius=None):
    """Stable causal denominator: nonzero constant term, all roots inside ``radius``."""
    return is_stable_poly(p, radius, causal=True)


def _shift(s, k):
    """s delayed by k samples (zeros in front)."""
    if k == 0:
        return s
    out = np.zeros_like(s)
    if k < s.shape[0]:
        out[k:] = s[: s.shape[0] - k]
    return out


def _lags(s, lags):
    return np.column_stack([_shift(s, k) for k in lags]) if len(lags) else np.zeros((s.shape[0], 0))


def _filt(b, a, x):
    return signal.lfilter(np.asarray(b, float), np.asarray(a, float), x)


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


# ============================================================================================
# argument handling
# ============================================================================================
def _ts(sys):
    return 1.0 if sys.dt is True else float(sys.dt)


class _Sig:
    """Validated SISO closed-loop data."""

    def __init__(self, data):
        if not isinstance(data, TimeData):
            raise DataError(f"data must be an engines.data.TimeData, got {type(data).__name__}")
        if not data.is_siso:
            raise DataError(f"data must be SISO (one u, one y) for CLOSID, got {data.nu} inputs "
                            f"and {data.ny} outputs")
        if data.r1 is None and data.r2 is None:
            raise DataError("data has no reference signal: closed-loop identification needs r1 "
                            "and/or r2 (the external excitation); add them to the TimeData")
        flat = (lambda a: None if a is None else np.asarray(a, float).reshape(-1))
        self.u, self.y = np.asarray(data.u, float).reshape(-1), np.asarray(data.y, float).reshape(-1)
        self.r1, self.r2 = flat(data.r1), flat(data.r2)
        self.Ts, self.name, self.N = float(data.Ts), data.name, data.N
        if not any(np.any(r != 0) for r in (self.r1, self.r2) if r is not None):
            raise DataError("the reference signals of data are identically zero: the loop is not "
                            "excited externally, so no closed-loop method can identify the plant")


class _Ctrl:
    """Validated controller C = n_c / d_c (q^-1 polynomials, equal length, d_c(0) = 1)."""

    def __init__(self, controller, Ts):
        check_lti("controller", controller, Ts=Ts, discrete=True, siso=True)
        try:
            nc, dc = q_coeffs(controller)
        except DataError as exc:
            raise DataError(f"controller: {exc}") from None
        self.sys = tf_q(nc, dc, Ts)
        self.nc, self.dc = nc, dc
        roots = _proots(dc)
        unst = ~stable_poles(roots, discrete=True)
        self.stable = not np.any(unst)
        self.du = np.real(np.poly(roots[unst])) if np.any(unst) else np.ones(1)
        self.ds = np.real(np.poly(roots[~unst])) if np.any(~unst) else np.ones(1)

    def w(self, sig):
        """w = d_c r1 + n_c r2 = d_c r: an FIR combination, safe for any controller."""
        out = np.zeros(sig.N)
        if sig.r1 is not None:
            out += _filt(self.dc, [1.0], sig.r1)
        if sig.r2 is not None:
            out += _filt(self.nc, [1.0], sig.r2)
        return out

    def settings(self):
        return {"num": self.nc.tolist(), "den": self.dc.tolist()}


def combined_excitation(data: TimeData, controller: LTIModel | None = None) -> tuple[FloatArray, FloatArray]:
    """The combined excitation ``r = r1 + C r2`` and the prefilter it needs.

    Returns ``(r_L, L)`` with ``r_L = L r`` and ``L`` an FIR polynomial in q^-1: ``L = 1`` when only
    ``r1`` is present or ``C`` is stable; otherwise ``L = d_u``, the factor of the controller
    denominator with the roots on or outside the unit circle, so that
    ``r_L = d_u r1 + (n_c / d_s) r2`` needs only stable filters ([CL] pitfall: never run ``r2``
    through an unstable controller). Objects identified from ``r`` are unchanged when their input
    and output are both filtered by ``L``.

    With no controller: ``r1`` if only r1 is present, ``r2`` if only r2 is present (a valid
    external excitation for the methods that do not need ``C``); both present needs ``controller``.

    Parameters
    ----------
    data : TimeData
    controller : control.LTI, optional

    Returns
    -------
    r_L : ndarray, shape (N,)
    L : ndarray
        FIR prefilter in ascending powers of q^-1.
    """
    sig = _Sig(data)
    if controller is None:
        if sig.r1 is not None and sig.r2 is not None:
            raise DataError("data has both r1 and r2: give the controller to form r = r1 + C r2")
        return _the_reference(sig).copy(), np.ones(1)
    ctrl = _Ctrl(controller, sig.Ts)
    return _reference(sig, ctrl)


def _the_reference(sig):
    """The one reference present (_Sig ensures there is one)."""
    r = sig.r1 if sig.r1 is not None else sig.r2
    assert r is not None  # for mypy: _Sig refuses data without r1 and r2
    return r


def _reference(sig, ctrl):
    if sig.r2 is None:
        return _the_reference(sig).copy(), np.ones(1)
    rL = _filt(ctrl.nc, ctrl.ds, sig.r2)
    if sig.r1 is not None:
        rL += _filt(ctrl.du, [1.0], sig.r1)
    return rL, ctrl.du


def _is_mimo(data):
    return isinstance(data, TimeData) and not data.is_siso


def _is_mimo_lti(R):
    return (isinstance(R, control.LTI) and not isinstance(R, control.FrequencyResponseData)
            and R.ninputs * R.noutputs > 1)


def _mimo_structure(name, s):
    """MIMO structures: the MIMO ARX (left MFD) and FIR, or any object with ``.fit(x, z, Ts)``
    returning an Estimate with a p x m state-space model (e.g. a subspace estimator)."""
    if isinstance(s, (ARMAX, OE, BJ)):
        raise DataError(f"{name}: {type(s).__name__} is single-input single-output; for multivariable "
                        "data use ARX (left matrix fraction), FIR or a MIMO state-space structure")
    if not callable(getattr(s, "fit", None)):
        raise DataError(f"{name} must be a structure with .fit(x, z, Ts) (ARX, FIR from engines.estimate or "
                        f"a MIMO state-space estimator), got {type(s).__name__}")
    return s


def _check_structure(name, s, allowed=_STRUCTURES):
    if not isinstance(s, allowed):
        raise DataError(f"{name} must be one of the structures {', '.join(c.__name__ for c in allowed)}"
                        f" from engines.estimate, got {type(s).__name__}")
    return s


def _struct_settings(s):
    try:
        return s.settings()
    except Exception:  # structures without settings() yet
        return {"structure": type(s).__name__, **dataclasses.asdict(s)}


def _progress(progress):
    cb = as_callable("progress", progress)
    return cb if cb is not None else (lambda f, m: None)


def _check_tol(tol):
    return as_float("tol", tol, 0.0, 1e-1)


def _factor_method_args(data, controller, structure, factors, tol, progress):
    """Argument checks shared by coprime() and dual_youla(), in this order: progress, data,
    controller, structure, factors, tol. Returns (callback, signals, controller, factors, tol)."""
    cb = _progress(progress)
    sig = _Sig(data)
    ctrl = _Ctrl(controller, sig.Ts)
    _check_structure("structure", structure)
    factors = as_choice("factors", factors, _FACTORS)
    tol = _check_tol(tol)
    return cb, sig, ctrl, factors, tol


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


def _plant_noise_model(obj, structure, num, den, Ts, tol):
    """Plant noise model H = K * num/den from the object's noise model K (ARX/ARMAX/BJ only:
    OE and FIR do not model the noise). None when there is none."""
    if not isinstance(structure, (ARX, ARMAX, BJ)):
        return None
    K = obj.details.get("noise_model")
    if K is None:
        return None
    kb, ka = q_coeffs(K)
    try:
        return _reduce(_pmul(kb, num), _pmul(ka, den), Ts, tol)[0]
    except DataError:
        return None


def _fit_object(structure, x, z, Ts, what):
    try:
        return structure.fit(x, z, Ts=Ts)
    except DataError as exc:
        raise DataError(f"{what}: {exc}") from None


# ============================================================================================
# 1. two-stage method  [CL §4.1; AV §4.4]
# ============================================================================================
def two_stage(data: TimeData, structure: Structure, sensitivity: Structure = FIR(40, 0),
              controller: LTIModel | None = None, progress: Progress = None) -> Estimate:
    """Two-stage method: estimate the sensitivity, simulate the noise-free input, fit the plant.

    Stage 1 fits ``sensitivity`` to ``r -> u`` (``S_o = 1/(1 + C G_o)``); ``x = S_hat r`` is the
    simulated noise-free input; stage 2 fits ``structure`` to ``x -> y`` and returns it as the
    plant. No controller knowledge is needed when only r1 (or only r2) excites the loop; with
    only r2 stage 1 identifies ``r2 -> u`` (= ``C S_o``), which serves equally ([AV] §4.4).

    Multivariable data (p x m): stage 1 fits the map from all present references, side by side,
    to ``u`` (the m x m sensitivity for r1, ``(I + C P)^-1 C`` for r2, both blocks for both), so
    no controller is needed and ``r2`` is never run through ``C``; the plant is a minimal p x m
    state space. Structures: ARX (left MFD), FIR or any MIMO state-space structure.

    Parameters
    ----------
    data : TimeData
        With u, y and r1 and/or r2.
    structure : ARX, OE, ARMAX, BJ or FIR
        Plant model structure (stage 2). With OE the plant model is always stable: [CL] warns the
        method cannot return an unstable model of an unstable plant.
    sensitivity : structure, optional
        Stage-1 structure; default a 40-tap FIR (the quick-start of ALGORITHMS §2.1).
    controller : control.LTI, optional
        Needed only when both r1 and r2 are present (to form ``r = r1 + C r2``).
    progress : callable, optional

    Returns
    -------
    Estimate
        ``model`` the plant; ``details`` holds ``x``, ``z``, ``sensitivity`` (the stage-1 Estimate),
        ``object`` (= the plant), ``plant_formula``, ``prefilter``.

    Examples
    --------
    >>> import numpy as np
    >>> from engines.lti import tf_q, loop_ss, lsim
    >>> from engines.data import TimeData
    >>> from engines.estimate import ARX
    >>> G = tf_q([0, 0.5, 0.3], [1, -1.2, 0.5]); C = tf_q([0.3, -0.2], [1, -1.0])
    >>> r1 = np.random.default_rng(1).standard_normal(400)
    >>> yu = lsim(loop_ss(G, C), np.column_stack([0 * r1, r1]))
    >>> est = two_stage(TimeData(yu[:, 1], yu[:, 0], r1=r1), ARX(2, 2), sensitivity=ARX(3, 4, 0))
    >>> np.round(est.parameters, 6)
    array([-1.2,  0.5,  0.5,  0.3])
    """
    cb = _progress(progress)
    if _is_mimo(data):
        msig = _mimo.MSig(data)
        _mimo_structure("structure", structure)
        _mimo_structure("sensitivity", sensitivity)
        mctrl = None if controller is None else _mimo.MCtrl(controller, msig)
        return _mimo.two_stage(msig, structure, sensitivity, cb, _struct_settings(structure),
                               _struct_settings(sensitivity), mctrl)
    sig = _Sig(data)
    _check_structure("structure", structure)
    _check_structure("sensitivity", sensitivity)
    if controller is None:
        r, L = combined_excitation(data)
    else:
        r, L = _reference(sig, _Ctrl(controller, sig.Ts))
    uL, yL = _filt(L, [1.0], sig.u), _filt(L, [1.0], sig.y)
    cb(0.05, "stage 1: sensitivity r -> u")
    S_est = _fit_object(sensitivity, r, uL, sig.Ts, "stage 1 (sensitivity)")
    sb, sa = q_coeffs(S_est.model)
    if not _pstable(sa):
        rad = float(np.abs(_proots(sa)).max())
        raise DataError(_mimo.sensitivity_unstable_message(type(sensitivity).__name__, rad))
    x = _filt(sb, sa, r)  # noise-free simulated input, zero initial state
    cb(0.5, "stage 2: plant x -> y")
    est = _fit_object(structure, x, yL, sig.Ts, "stage 2 (plant)")
    G = est.model
    # the stage-1 error propagated into the plant parameters (uncertainty.two_stage_covariance)
    cov = _unc.two_stage_covariance(S_est, r, uL, est, x, yL)
    cb(1.0, "done")
    return Estimate(
        model=G, method="closid.two_stage",
        settings={"structure": _struct_settings(structure), "sensitivity": _struct_settings(sensitivity),
                  "controller": None if controller is None else _Ctrl(controller, sig.Ts).settings()},
        parameters=est.parameters, covariance=est.covariance if cov is None else cov, loss=est.loss, fit=est.fit,
        details={"x": x, "z": yL, "r": r, "prefilter": L, "sensitivity": S_est, "object": G,
                 "object_estimate": est, "plant_formula": "G = G(theta)  (x = S_hat r, z = y)",
                 "steps": ("stage 1: identify S: r -> u; construct x = S_hat r, z = y",
                           "identify G: x -> z", "plant G = G(theta_hat)")},
        data_name=sig.name,
    )


# ============================================================================================
# 2. indirect method  [CL §4.2; DY §3-4]
# ============================================================================================
def _indirect_plant(R, ctrl, Ts, tol):
    beta, alpha = _poly_of(R)
    num = _pmul(beta, ctrl.dc)
    den = _padd(_pmul(alpha, ctrl.dc), -_pmul(beta, ctrl.nc))
    return _reduce(num, den, Ts, tol)


def indirect_plant(R: LTIModel, controller: LTIModel, tol: float = CANCEL_TOL,
                   object: str | None = None) -> tuple[LTIModel, int, int]:
    """Step 3 of the indirect method: ``G = R / (1 - C R)`` ([DY] eq. 8), common factors cancelled.

    Multivariable ``R`` (or ``object`` other than "GS"): the [DY] Prop. 3.1 reconstruction of
    the object ``object`` as a minimal state space (see :func:`indirect`).

    Parameters
    ----------
    R : control.LTI
        Closed-loop object ``r -> y`` (SISO, discrete).
    controller : control.LTI
        Same sampling time as ``R``.
    tol : float

    Returns
    -------
    G : control.TransferFunction
    order_before, order_after : int
    """
    if object is not None:
        object = as_choice("object", object, OBJECTS)
    if object not in (None, "GS") or _is_mimo_lti(R):
        return _mimo.plant_from_object("indirect", R, controller, None, _check_tol(tol), object or "GS")
    check_lti("R", R, discrete=True, siso=True)
    ctrl = _Ctrl(controller, _ts(R))
    return _indirect_plant(R, ctrl, _ts(R), _check_tol(tol))


def indirect(data: TimeData, controller: LTIModel, structure: Structure, tol: float = CANCEL_TOL,
             progress: Progress = None, object: str | None = None) -> Estimate:
    """Indirect method: identify ``R_o = G_o / (1 + C G_o)`` from ``r -> y``, then
    ``G = R / (1 - C R)``.

    With ``R_hat = beta/alpha`` and ``C = n_c/d_c`` the plant is
    ``G = beta d_c / (alpha d_c - beta n_c)``, reduced with tolerance ``tol``; its order is
    generically order(R) + order(C) before reduction [DY §3.1]. If ``C`` is stable, the model is
    stabilised by ``C`` iff ``R_hat`` is stable [DY Cor. 4.2].

    ``object`` chooses which closed-loop transfer is identified ([DY] Prop. 3.1, see
    :mod:`engines.closid.mimo`): ``"GS"`` (r1 -> y, the default when r1 is present; no condition),
    ``"S"`` (r1 -> u; p <= m and a left inverse of C), ``"T"`` (r2 -> y, the default with only r2
    when its condition holds; p >= m and a right inverse of C) or ``"CS"`` (r2 -> u; p = m and C
    invertible). A failing condition is refused with a DataError that names the objects that work.
    SISO data with ``object`` None or ``"GS"`` take the polynomial path below (unchanged); the
    other objects, and all multivariable data, the state-space path (minimal StateSpace model;
    a transfer function again for SISO data).

    Parameters
    ----------
    data : TimeData
        With y and r1 and/or r2.
    controller : control.LTI
        The controller that closed the loop (discrete, ``dt`` = data Ts; stable or unstable).
    structure : ARX, OE, ARMAX, BJ or FIR
        Structure of the closed-loop object ``R``.
    tol : float
        Relative tolerance for cancelling common factors.
    progress : callable, optional
    object : {"GS", "S", "T", "CS"}, optional

    Returns
    -------
    Estimate
        ``parameters``/``covariance``/``loss``/``fit`` are those of the object fit; ``details``:
        ``x``, ``z``, ``object`` (R_hat), ``object_estimate``, ``plant_formula``, ``prefilter``,
        ``order_before``, ``order_after``, ``stabilized`` (closed-loop poles of the reconstructed
        loop inside the unit circle); on the state-space path also ``object_name``,
        ``admissible_objects``, ``stabilized_guaranteed`` and ``stability_reason`` ([DY] Prop. 4.1,
        Cor. 4.2, 4.3), ``closed_loop_radius``.
    """
    cb = _progress(progress)
    if object is not None:
        object = as_choice("object", object, OBJECTS)
    if _is_mimo(data) or object not in (None, "GS"):
        return _mimo_indirect(data, controller, structure, tol, cb, object)
    sig = _Sig(data)
    ctrl = _Ctrl(controller, sig.Ts)
    _check_structure("structure", structure)
    tol = _check_tol(tol)
    x, L = _reference(sig, ctrl)
    z = _filt(L, [1.0], sig.y)
    cb(0.1, "identify R = G/(1+CG): r -> y")
    obj = _fit_object(structure, x, z, sig.Ts, "indirect (object r -> y)")
    cb(0.9, "plant G = R/(1 - C R)")
    G, n0, n1 = _indirect_plant(obj.model, ctrl, sig.Ts, tol)
    # v = (1 + C G) K e: H = K (d_c a + n_c b) / (d_c a) for G = b/a   ([DY] §3, derived)
    gb, ga = q_coeffs(G)
    H = _plant_noise_model(obj, structure, _padd(_pmul(ctrl.dc, ga), _pmul(ctrl.nc, gb)),
                           _pmul(ctrl.dc, ga), sig.Ts, tol)
    return Estimate(
        model=G, method="closid.indirect",
        settings={"structure": _struct_settings(structure), "controller": ctrl.settings(), "tol": tol},
        parameters=obj.parameters, covariance=_unc.object_covariance(obj, x, z), loss=obj.loss, fit=obj.fit,
        details={"x": x, "z": z, "prefilter": L, "object": obj.model, "object_estimate": obj,
                 "plant_formula": "G = R / (1 - C R)", "order_before": n0, "order_after": n1,
                 "stabilized": stabilizes(ctrl.sys, G), "object_stable": is_stable(obj.model),
                 # [DY] Cor. 4.2a: a stable C stabilises G iff R is stable; no a-priori result otherwise
                 "stabilized_guaranteed": bool(ctrl.stable and is_stable(obj.model)),
                 "noise_model": H,
                 "steps": ("construct x = r (r1 + C r2), z = y", "identify R: x -> z",
                           "plant G = R / (1 - C R)")},
        data_name=sig.name,
    )


def construct_signals(data: TimeData, controller: LTIModel | None = None, method: str = "indirect",
                      object: str | None = None, auxiliary: str | LTIModel | None = None) -> dict[str, Any]:
    """Step 1 of a method for multivariable data: the object's input ``x`` and output ``z``.

    The same signals the method builds (and reports in ``details``) before identifying its
    object, for display before step 2.

    Parameters
    ----------
    data : TimeData
        Multivariable (p x m) closed-loop data.
    controller : control.LTI, optional
        Needed by indirect, coprime and dual-Youla.
    method : {"indirect", "two_stage", "coprime", "dual_youla", "spectral"}
    object : {"GS", "S", "T", "CS"}, optional
        Indirect only (see :func:`indirect`).
    auxiliary : control.LTI or str, optional
        Coprime / dual-Youla only.

    Returns
    -------
    dict
        ``x`` (N, .), ``z`` (N, .), ``x_name``, ``z_name``, ``object`` (its name).

    Examples
    --------
    >>> from engines.scenarios import mimo_experiment
    >>> d, info = mimo_experiment(seed=0, N=200)
    >>> s = construct_signals(d, info["controller"], "indirect", object="GS")
    >>> s["x"].shape, s["z"].shape, s["object"]
    ((200, 2), (200, 2), 'GS')
    """
    if not _is_mimo(data):
        raise DataError("construct_signals is for multivariable data; SISO data: combined_excitation or the "
                        "method's details")
    if object is not None:
        object = as_choice("object", object, OBJECTS)
    method = as_choice("method", method, ("indirect", "two_stage", "coprime", "dual_youla", "spectral"))
    return _mimo.construct(data, controller, method, object, auxiliary)


def _mimo_indirect(data, controller, structure, tol, cb, obj):
    msig = _mimo.MSig(data)
    ctrl = _mimo.MCtrl(controller, msig)
    _mimo_structure("structure", structure)
    tol = _check_tol(tol)
    est = _mimo.indirect(msig, ctrl, structure, obj, tol, cb, _struct_settings(structure))
    return _siso_back(est, data)


def _siso_back(est, data):
    """SISO data on the state-space path: the plant as a q^-1 transfer function like the SISO code."""
    if data.is_siso:
        est.model = _mimo.to_siso_tf(est.model)
    return est


# ============================================================================================
# 3. tailor-made parametrisation  [CL §4.3; TM]
# ============================================================================================
def _tm_polys(theta, nf, nb, nk):
    A = np.concatenate([[1.0], theta[:nf]])
    B = np.concatenate([np.zeros(nk), theta[nf:]])
    return A, B


def theta_set_matrix(controller: LTIModel, nb: int, nf: int, nk: int = 1) -> tuple[FloatArray, FloatArray]:
    """The matrix ``S`` of the affine map ``theta_cl = S theta + rho`` ([TM] eq. 8-9).

    ``D_c A + N_c B = 1 + [q^-1 ... q^-n] (S theta + rho)`` with ``theta = [a; b]``. Full row rank
    of ``S`` implies a connected stability set Theta ([TM] Lemma 4.3).

    Returns
    -------
    S : ndarray, shape (n, nf + nb)
    rho : ndarray, shape (n,)
    """
    check_lti("controller", controller, discrete=True, siso=True)
    nb, nf, nk = as_int("nb", nb, 0), as_int("nf", nf, 0), as_int("nk", nk, 0)
    nc, dc = q_coeffs(controller)
    # true degrees: q_coeffs pads to equal length
    dc = _ptrim(dc)
    nc = _ptrim(nc)
    n = max(nf + dc.size - 1, nk + nb - 1 + nc.size - 1, 1)
    S = np.zeros((n + 1, nf + nb))
    for j in range(1, nf + 1):
        S[j: j + dc.size, j - 1] = dc
    for j in range(nb):
        k = nk + j
        S[k: k + nc.size, nf + j] = nc
    rho = np.zeros(n + 1)
    rho[: dc.size] = dc
    # row 0 (constant term) only carries n_0 b_1 when nk = 0; [TM] assumes nk >= 1
    return S[1:], rho[1:]


def _lm(theta0, resjac, feasible, max_iter, cb=None, frac=(0.0, 1.0)):
    """Levenberg-Marquardt on sum(e^2) with a feasibility guard (:mod:`engines.optimize`).

    ``resjac(theta, jac=True) -> (e, J)`` with J = d(prediction)/d(theta) (so de/dtheta = -J),
    or its normal equations ``(J^T J, J^T e)``; with ``jac=False`` J may be None.
    """
    size = [1]

    def rj(theta, jac=True):   # records the number of residuals for the progress message
        e, J = resjac(theta, jac)
        size[0] = max(1, np.size(e))
        return e, J

    def prog(it, V):
        cb(frac[0] + (frac[1] - frac[0]) * it / max_iter, f"iteration {it}, loss {V / size[0]:.4g}")

    r = levenberg_marquardt(rj, theta0, max_iter, tol=1e-12, feasible=feasible,
                            step_tol=1e-10, mu0=1e-4, mu_up=4.0, mu_down=5.0, max_tries=30,
                            progress=prog if cb is not None else None)
    return r.x, r.residual, r.jac, r.cost, r.nit


def _tm_predict(theta, w, dc, nc, nf, nb, nk, jac=True):
    """Tailor-made predictor yhat = B/Lambda w and its Jacobian d yhat / d theta ([TM] eq. 10-11)."""
    A, B = _tm_polys(theta, nf, nb, nk)
    Lam = _padd(_pmul(dc, A), _pmul(nc, B))
    yhat = _filt(B, Lam, w)
    if not jac:
        return yhat, None
    sa = _filt(dc, Lam, yhat)                            # d_c yhat / Lambda
    sb = _filt([1.0], Lam, w - _filt(nc, [1.0], yhat))   # (w - n_c yhat) / Lambda
    J = np.empty((w.shape[0], nf + nb))
    for k in range(1, nf + 1):  # loop over parameters, not samples
        J[:, k - 1] = -_shift(sa, k)
    for j in range(nb):
        J[:, nf + j] = _shift(sb, nk + j)
    return yhat, J


def tailor_made(data: TimeData, controller: LTIModel, nb: int, nf: int, nk: int = 1,
                init: LTIModel | ArrayLike | None = None, max_iter: int = 100,
                progress: Progress = None) -> Estimate:
    """Tailor-made parametrisation: fit the plant ``G = B/A`` through the closed-loop output error.

    Minimises ``V_N = 1/N sum (y - D_c B / (D_c A + N_c B) r)^2`` over ``theta = [a_1..a_nf,
    b_1..b_nb]`` ([TM] eq. 1, 5; the ``a``-first ordering of [TM] §4) by Levenberg-Marquardt with the
    analytic gradient of [TM] eq. 10-11, restricted to the stability set Theta (closed-loop roots
    inside the unit circle; steps leaving Theta are rejected and shortened). The predictor is run
    as ``B / Lambda(theta) w`` with ``w = d_c r1 + n_c r2`` and ``Lambda = d_c A + n_c B``, so it
    is safe for unstable controllers.

    Starts (ALGORITHMS §2.3): the direct ARX(nf, nb, nk) estimate from u -> y; ``A = 1, B = 0``
    when ``C`` is stable; one point per stability interval of the ray ``(A_arx, s B_arx)``,
    ``s`` in [1e-3, 1e3] (these reach the separate components of a disconnected Theta); and
    ``init``. Every start gets 8 iterations; the best (and up to two other distinct candidates
    with a loss within a factor 2) are iterated to convergence; the lowest loss wins. All starts
    are reported in ``details["starts"]`` (a start in the wrong component of a disconnected Theta
    ends on the stability boundary, [TM] Sim. 1).

    Parameters
    ----------
    data : TimeData
        With y (and u for the ARX start), r1 and/or r2.
    controller : control.LTI
    nb, nf, nk : int
        ``B = b_1 q^-nk + ... + b_nb q^-(nk+nb-1)``, ``A = 1 + a_1 q^-1 + ... + a_nf q^-nf``.
    init : control.LTI or array_like or list of these, optional
        Extra initial plant model(s) or parameter vector(s) ``[a; b]``.
    max_iter : int
        Iterations of a start that is finished (bounded, at most 10000).
    progress : callable, optional

    Returns
    -------
    Estimate
        ``details``: ``x`` (r, or ``d_u r`` when r2 drives an unstable C; see
        :func:`combined_excitation`), ``prefilter``, ``w`` (the predictor's input), ``z`` (y), ``object``
        (``G/(1 + C G)`` at the estimate), ``closed_loop_denominator``, ``starts``,
        ``theta_set_rank``, ``theta_set_connected`` (True if [TM] Lemma 4.3 guarantees it),
        ``plant_formula``.
    """
    cb = _progress(progress)
    sig = _Sig(data)
    ctrl = _Ctrl(controller, sig.Ts)
    nb = as_int("nb", nb, 1)
    nf = as_int("nf", nf, 0)
    nk = as_int("nk", nk, 0)
    max_iter = as_int("max_iter", max_iter, 1, 10_000)
    p = nf + nb
    n_cl = max(nf + ctrl.dc.size - 1, nk + nb - 1 + ctrl.nc.size - 1)
    if sig.N <= 2 * p + n_cl + 1:
        raise DataError(f"tailor_made: {p} parameters need more than {2 * p + n_cl + 1} samples, "
                        f"got N = {sig.N}; lower nb/nf or give more data")
    w = ctrl.w(sig)
    y = sig.y
    dc, nc = ctrl.dc, ctrl.nc

    def lam(theta):
        A, B = _tm_polys(theta, nf, nb, nk)
        return A, B, _padd(_pmul(dc, A), _pmul(nc, B))

    def feasible(theta):
        return bool(np.all(np.isfinite(theta))) and _pstable(lam(theta)[2])

    def resjac(theta, jac=True):
        yhat, J = _tm_predict(theta, w, dc, nc, nf, nb, nk, jac)
        return y - yhat, J

    # ---- starts ----------------------------------------------------------------------------
    starts = []
    try:
        arx = ARX(nf, nb, nk).fit(sig.u, sig.y, Ts=sig.Ts)
        th_arx = None if arx.parameters is None else arx.parameters.copy()
    except DataError:
        th_arx = None
    if th_arx is not None:
        starts.append(("direct ARX", th_arx))
        scales = np.logspace(-3, 3, 61)
        ok = np.array([feasible(np.concatenate([th_arx[:nf], s * th_arx[nf:]])) for s in scales])
        # one start per stability interval along the ray (middle of the interval)
        idx = np.flatnonzero(ok)
        if idx.size:
            groups = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
            for g in groups[:6]:
                s = scales[g[len(g) // 2]]
                starts.append((f"ARX gain x{s:.3g}", np.concatenate([th_arx[:nf], s * th_arx[nf:]])))
    if ctrl.stable:
        starts.append(("zero plant", np.zeros(p)))
    if init is not None:
        for i, it in enumerate(init if isinstance(init, (list, tuple)) else [init]):
            if isinstance(it, control.LTI):
                check_lti(f"init[{i}]", it, Ts=sig.Ts, discrete=True, siso=True)
                b0, a0 = q_coeffs(it)
                th = np.concatenate([np.pad(a0[1:], (0, max(0, nf - a0.size + 1)))[:nf],
                                     np.pad(b0[nk:], (0, max(0, nb - b0.size + nk)))[:nb]])
            else:
                th = as_real_array(f"init[{i}]", it, ndim=1)
                if th.size != p:
                    raise DataError(f"init[{i}] must have nf + nb = {p} entries [a; b], got {th.size}")
            starts.append((f"init {i}", th))
    starts = [(lbl, th) for lbl, th in starts if feasible(th)]
    if not starts:
        raise DataError("tailor_made: no initial model is stabilised by the controller (no start in "
                        "the stability set Theta); give one with init=")
    # ---- optimise from each start -------------------------------------------------------------
    # a few iterations from every start, then the best ones to convergence: starts that end in
    # the same component converge to the same point, so only distinct candidates are finished
    results = []
    for i, (lbl, th0) in enumerate(starts):
        th, e, J, V, nit = _lm(th0, resjac, feasible, min(8, max_iter))
        results.append({"label": lbl, "theta0": th0, "theta": th, "loss": V / sig.N, "iterations": nit,
                        "_e": e, "_J": J})
        cb(0.5 * (i + 1) / len(starts), f"start {i + 1}/{len(starts)}: loss {V / sig.N:.4g}")
    order = sorted(range(len(results)), key=lambda i: results[i]["loss"])
    finish = [order[0]] + [i for i in order[1:3] if results[i]["loss"] < 2 * results[order[0]]["loss"]
                           and np.linalg.norm(results[i]["theta"] - results[order[0]]["theta"])
                           > 1e-3 * (1 + np.linalg.norm(results[order[0]]["theta"]))]
    for n, i in enumerate(finish):
        r = results[i]
        th, e, J, V, nit = _lm(r["theta"], resjac, feasible, max_iter, cb,
                               (0.5 + 0.5 * n / len(finish), 0.5 + 0.5 * (n + 1) / len(finish)))
        r.update(theta=th, loss=V / sig.N, iterations=r["iterations"] + nit, _e=e, _J=J)
    best = min(results, key=lambda r: r["loss"])
    th, e, J = best["theta"], best["_e"], best["_J"]
    A, B, Lam = lam(th)
    lam0 = float(e @ e) / max(sig.N - p, 1)
    try:
        cov = lam0 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        cov = None
    S, _ = theta_set_matrix(ctrl.sys, nb, nf, nk)
    rank = int(np.linalg.matrix_rank(S))
    x, L = _reference(sig, ctrl)  # r (prefiltered by d_u when r2 drives an unstable C), for display
    G = tf_q(B, A, sig.Ts)
    cb(1.0, "done")
    return Estimate(
        model=G, method="closid.tailor_made",
        settings={"nb": nb, "nf": nf, "nk": nk, "controller": ctrl.settings(), "max_iter": max_iter},
        parameters=th, covariance=cov, loss=best["loss"], fit=nrmse_fit(y, y - e),
        details={"x": x, "prefilter": L, "w": w, "z": y, "object": tf_q(_pmul(dc, B), Lam, sig.Ts),
                 "closed_loop_denominator": Lam, "A": A, "B": B,
                 "starts": [{k: v for k, v in r.items() if not k.startswith("_")} for r in results],
                 "theta_set_rank": rank, "theta_set_connected": rank == S.shape[0],
                 "plant_formula": "G = B(theta)/A(theta), fitted via y = D_c B/(D_c A + N_c B) r",
                 "steps": ("construct x = r, z = y", "minimise |y - G(theta)/(1 + C G(theta)) r|^2",
                           "plant G = G(theta_hat)")},
        data_name=sig.name,
    )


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


# ============================================================================================
# 4. coprime-factor method  [CL §4.4; AV §4.2]
# ============================================================================================
def _simo_fit(structure, x, ys, us):
    """Common-denominator one-input two-output fit: ys = b/f x, us = c/f x (+ errors).

    Returns (b, c, f, theta, cov, loss, e_y, e_u). ``c`` has as many coefficients as ``f``
    (biproper D), ``b`` those of the structure.
    """
    N = x.shape[0]
    if isinstance(structure, N4SID):
        return _simo_fit_n4sid(structure, x, ys, us)
    if isinstance(structure, FIR):
        nf, nb, nk = 0, structure.nb, structure.nk
        ncc = nb + nk
    elif isinstance(structure, (ARX, OE)):
        nf = structure.na if isinstance(structure, ARX) else structure.nf
        nb, nk = structure.nb, structure.nk
        ncc = nf + 1
    else:
        raise DataError("coprime: structure must be ARX, OE or FIR (a common-denominator one-input "
                        f"two-output model); got {type(structure).__name__}")
    p = nf + nb + ncc
    if N <= p + max(nf, nk + nb, ncc) + 1:
        raise DataError(f"coprime: {p} parameters need more samples than N = {N}; lower the orders")
    lb = list(range(nk, nk + nb))
    lc = list(range(0, ncc))
    la = list(range(1, nf + 1))

    def blocks(ylag, ulag, xf):
        # the y rows have no c columns and the u rows no b columns: keep the two blocks apart
        n = xf.shape[0]
        Jy = np.empty((n, nf + nb), order="F")
        Ju = np.empty((n, nf + ncc), order="F")
        for j, k in enumerate(la):
            Jy[:, j] = -_shift(ylag, k)
            Ju[:, j] = -_shift(ulag, k)
        for j, k in enumerate(lb):
            Jy[:, nf + j] = _shift(xf, k)
        for j, k in enumerate(lc):
            Ju[:, nf + j] = _shift(xf, k)
        return Jy, Ju

    iy = np.r_[0:nf, nf:nf + nb]
    iu = np.r_[0:nf, nf + nb:p]

    def normal(Jy, Ju, ey, eu):
        """(J^T J, J^T e) of the stacked problem, formed blockwise (about 3x fewer flops)."""
        H = np.zeros((p, p))
        g = np.zeros(p)
        H[np.ix_(iy, iy)] += Jy.T @ Jy
        H[np.ix_(iu, iu)] += Ju.T @ Ju
        g[iy] += Jy.T @ ey
        g[iu] += Ju.T @ eu
        return H, g

    def linear(xf, yf, uf):
        Jy, Ju = blocks(yf, uf, xf)
        H, g = normal(Jy, Ju, yf, uf)
        sc = np.sqrt(np.diag(H))
        if np.any(sc == 0):
            raise DataError("coprime: the regression is singular (an excitation is zero or the orders "
                            "are too high)")
        Hs = H / np.outer(sc, sc)
        if np.linalg.cond(Hs) > 1e14:
            raise DataError("coprime: the regression is singular (condition > 1e14); the orders are "
                            "too high for the excitation (e.g. a denominator order above the object's)")
        th = np.linalg.solve(Hs, g / sc) / sc
        e = np.concatenate([yf - Jy @ th[iy], uf - Ju @ th[iu]])
        return th, (H, normal(Jy, Ju, e[: xf.shape[0]], e[xf.shape[0]:])[1]), e

    def split(th):
        f = np.concatenate([[1.0], th[:nf]])
        b = np.concatenate([np.zeros(nk), th[nf:nf + nb]])
        c = th[nf + nb:]
        return b, c, f

    def make_resjac(xx, yy, uu):
        n = xx.shape[0]

        def resjac(t, jac=True):
            b, c, f = split(t)
            yh, uh = _filt(b, f, xx), _filt(c, f, xx)
            e = np.concatenate([yy - yh, uu - uh])
            if not jac:
                return e, None
            Jy, Ju = blocks(_filt(1, f, yh), _filt(1, f, uh), _filt(1, f, xx))
            return e, normal(Jy, Ju, e[:n], e[n:])

        return resjac

    if isinstance(structure, OE):
        # starts are generated and compared on a leading segment (all of the data up to 20000
        # samples, else max(20000, N/10)); the best is then refined on all the data
        Ns = N if N <= 20_000 else max(20_000, N // 10)
        xs_, ys_, us_ = x[:Ns], ys[:Ns], us[:Ns]
        th = linear(xs_, ys_, us_)[0]
        starts = [th] if _pstable(split(th)[2]) else []
        # Steiglitz-McBride iterations (filter by 1/f), each iterate is a start
        for _ in range(5):
            f = split(th)[2]
            if not _pstable(f):
                break
            th_new = linear(_filt(1, f, xs_), _filt(1, f, ys_), _filt(1, f, us_))[0]
            if not _pstable(split(th_new)[2]):
                break
            starts.append(th_new)
            conv = np.linalg.norm(th_new - th) <= 1e-8 * (1 + np.linalg.norm(th))
            th = th_new
            if conv:
                break
        # f = 1 with least-squares numerators (always feasible)
        Jy, Ju = blocks(np.zeros(Ns), np.zeros(Ns), xs_)
        th0 = np.zeros(p)
        th0[nf:nf + nb] = np.linalg.lstsq(Jy[:, nf:], ys_, rcond=None)[0]
        th0[nf + nb:] = np.linalg.lstsq(Ju[:, nf:], us_, rcond=None)[0]
        starts.append(th0)
        feas = (lambda t: _pstable(split(t)[2]))
        # a few iterations from every start, then the best one to convergence on all the data
        rj_s = make_resjac(xs_, ys_, us_)
        trial = [_lm(t0, rj_s, feas, 10) for t0 in starts]
        th = min(trial, key=lambda r: r[3])[0]
        th, e, J, V, _ = _lm(th, make_resjac(x, ys, us), feas, 100)
    else:
        th, J, e = linear(x, ys, us)
    lam = float(e @ e) / max(2 * N - p, 1)
    try:
        cov = lam * np.linalg.inv(J[0] if isinstance(J, tuple) else J.T @ J)
    except np.linalg.LinAlgError:
        cov = None
    b, c, f = split(th)
    return b, c, f, th, cov, float(e @ e) / (2 * N), e[:N], e[N:]


def _simo_fit_n4sid(structure, x, ys, us):
    """The common-denominator fit of :func:`_simo_fit` by a one-input two-output subspace model.

    ``b/f`` and ``c/f`` are the two channels of the state-space object with ``f = det(zI - A)``
    and ``C_i adj(zI - A) B + D_i f = det(zI - A + B C_i) - f + D_i f`` (determinant lemma). The
    object ``D`` is biproper, so the model gets a feedthrough. No parameter covariance.
    """
    if not structure.feedthrough:
        structure = dataclasses.replace(structure, feedthrough=True)
    est = structure.fit(x, np.column_stack([ys, us]), 1.0)
    A, B, Cm, D = (np.atleast_2d(np.asarray(M, float)) for M in (est.model.A, est.model.B, est.model.C,
                                                                  est.model.D))
    f = np.real(np.poly(A)) if A.size else np.ones(1)
    b, c = (np.real(np.poly(A - B @ Cm[i:i + 1])) - f + D[i, 0] * f if A.size else D[i, 0] * f for i in (0, 1))
    ey, eu = ys - _filt(b, f, x), us - _filt(c, f, x)
    N = x.shape[0]
    return b, c, f, est.parameters, None, float(ey @ ey + eu @ eu) / (2 * N), ey, eu


def coprime(data: TimeData, controller: LTIModel, structure: Structure, auxiliary: str | LTIModel | None = None,
            factors: str = "normalized", tol: float = CANCEL_TOL, progress: Progress = None) -> Estimate:
    """Coprime-factor method: identify ``(N_o, D_o)`` from ``x -> (y, u)``, then ``G = N / D``.

    ``x = r / (D_x + C N_x)`` (the corrected [CL] Table 1 signal, ALGORITHMS pitfall 6), computed
    as ``x = f_x w / Lambda_x`` with ``w = d_c r1 + n_c r2`` and ``Lambda_x = d_c a_x + n_c b_x``
    for the auxiliary factors ``N_x = b_x/f_x``, ``D_x = a_x/f_x``. The object
    ``(N_o, D_o) = (G_o S_o, S_o) (D_x + C N_x)`` is fitted with a common denominator ``f``:
    ``N = b/f``, ``D = c/f`` (``c`` biproper, as many coefficients as ``f``), after scaling ``y``
    and ``u`` to unit RMS (the trace criterion weights both channels equally, pitfall 16). ARX:
    joint least squares; FIR: ``f = 1``; OE: starts from the joint ARX estimate, its
    Steiglitz-McBride iterates (filtering by ``1/f``) and ``f = 1``, each refined by 10
    Levenberg-Marquardt steps on a leading segment (``max(20000, N/10)`` samples), the best one
    then to convergence on all data (a single Steiglitz-McBride start can stop in a poor local
    minimum with coloured noise).
    Plant ``G = b / c`` (common factors cancelled with ``tol``): its order is that of the
    common-denominator model, as [CL] states.

    Multivariable data: normalised factors of ``C`` and ``G_x`` (Riccati formulas,
    :func:`normalized_rcf`), ``x = Lambda^-1 (D~_c r1 + N~_c r2)``, the (p + m) x m object fitted
    after scaling every channel of ``(y, u)`` to unit RMS (ARX/FIR: one MISO fit per channel,
    see :func:`engines.closid.mimo.fit_rows`), plant ``P = N D^-1`` as a minimal state space;
    default ``G_x``: zero for a stable ``C``, else :func:`stabilized_auxiliary`.

    Parameters
    ----------
    data : TimeData
        With u, y and r1 and/or r2.
    controller : control.LTI
    structure : ARX, OE, FIR or N4SID
        Orders of the common-denominator model: ``ARX(na, nb, nk)``/``OE(nb, nf, nk)`` give the
        denominator order and the ``N`` numerator; ``N4SID(nx)`` fits the one-input two-output
        object as a state-space model (``f = det(zI - A)``, with a feedthrough).
    auxiliary : control.LTI or {"zero", "deadbeat"}, optional
        ``G_x``, stabilised by ``C``. Default ``"zero"`` for a stable ``C`` (then ``x = r``: the
        joint input/output method) and ``"deadbeat"`` (:func:`deadbeat_auxiliary`) otherwise. A
        good preliminary plant model makes the identified factors nearly normalised.
    factors : {"normalized", "polynomial", "unit"}
        Factorisation of ``G_x``.
    tol : float
    progress : callable, optional

    Returns
    -------
    Estimate
        ``details``: ``x``, ``z`` (N x 2: y, u), ``object`` (tuple N_hat, D_hat), ``auxiliary``,
        ``auxiliary_factors``, ``Lambda_x``, ``plant_formula``, ``order_before``, ``order_after``,
        ``stabilized``, ``scales``.
    """
    if _is_mimo(data):
        return _mimo_factor_method(_mimo.coprime, data, controller, structure, auxiliary, factors, tol,
                                   progress)
    cb, sig, ctrl, factors, tol = _factor_method_args(data, controller, structure, factors, tol, progress)
    Gx, Fx, Lam = _auxiliary(auxiliary, ctrl, sig.Ts, factors)
    x = _filt(Fx.f, Lam, ctrl.w(sig))
    sy, su = np.sqrt(np.mean(sig.y ** 2)), np.sqrt(np.mean(sig.u ** 2))
    if sy == 0 or su == 0:
        raise DataError("coprime: y or u is identically zero")
    cb(0.1, "identify (N, D): x -> (y, u)")
    b, c, f, th, cov, loss, ey, eu = _simo_fit(structure, x, sig.y / sy, sig.u / su)
    if cov is not None and isinstance(structure, (OE, FIR)):  # coloured, correlated channel errors
        nf = 0 if isinstance(structure, FIR) else structure.nf
        cov = _unc.coprime_covariance(th, nf, structure.nb, structure.nk, x, sig.y / sy, sig.u / su)
    b, c = b * sy, c * su
    cb(0.9, "plant G = N/D")
    if abs(c[0]) <= 1e-10 * max(np.abs(c).max(), 1e-300):
        raise DataError("coprime: the identified D has no direct feedthrough, so N/D is improper")
    G, n0, n1 = _reduce(b, c, sig.Ts, tol)
    Nh, Dh = tf_q(b, f, sig.Ts), tf_q(c, f, sig.Ts)
    fit = nrmse_fit(np.column_stack([sig.y / sy, sig.u / su]),
                    np.column_stack([sig.y / sy - ey, sig.u / su - eu]))
    return Estimate(
        model=G, method="closid.coprime",
        settings={"structure": _struct_settings(structure), "controller": ctrl.settings(),
                  "factors": factors, "tol": tol,
                  "auxiliary": {"num": q_coeffs(Gx)[0].tolist(), "den": q_coeffs(Gx)[1].tolist()}},
        parameters=th, covariance=cov, loss=loss, fit=fit,
        details={"x": x, "z": np.column_stack([sig.y, sig.u]), "object": (Nh, Dh),
                 "N": Nh, "D": Dh, "auxiliary": Gx, "auxiliary_factors": Fx, "Lambda_x": Lam,
                 "plant_formula": "G = N / D", "order_before": n0, "order_after": n1,
                 "stabilized": stabilizes(ctrl.sys, G), "scales": (sy, su),
                 "steps": ("construct x = (D_x + C N_x)^-1 r, z = (y, u)",
                           "identify (N, D): x -> (y, u), common denominator", "plant G = N / D")},
        data_name=sig.name,
    )


def _mimo_factor_method(method, data, controller, structure, auxiliary, factors, tol, progress):
    """coprime() / dual_youla() for p x m data: normalised factors (Riccati formulas)."""
    cb = _progress(progress)
    msig = _mimo.MSig(data)
    ctrl = _mimo.MCtrl(controller, msig)
    _mimo_structure("structure", structure)
    if as_choice("factors", factors, _FACTORS) != "normalized":
        raise DataError(f"factors={factors!r} is SISO only (polynomial factors); multivariable data use "
                        "factors='normalized' (the Riccati state-space formulas)")
    return method(msig, ctrl, structure, auxiliary, _check_tol(tol), cb, _struct_settings(structure))


# ============================================================================================
# 5. dual-Youla method  [CL §4.5; DY §5-7; AV §4.3]
# ============================================================================================
def _dual_youla_plant(R, Fc, Fx, Ts, tol):
    beta, alpha = _poly_of(R)
    num = _padd(_pmul(Fc.f, Fx.n, alpha), _pmul(Fx.f, Fc.d, beta))
    den = _padd(_pmul(Fc.f, Fx.d, alpha), -_pmul(Fx.f, Fc.n, beta))
    return _reduce(num, den, Ts, tol)


def dual_youla_plant(R: LTIModel, controller: LTIModel, auxiliary: str | LTIModel | None = None,
                     factors: str = "normalized", tol: float = CANCEL_TOL) -> tuple[LTIModel, int, int]:
    """Step 3 of the dual-Youla method: ``G = (N_x + D_c R) / (D_x - N_c R)`` ([DY] eq. 18).

    Multivariable ``R`` (p x m): normalised factors, a minimal p x m state space.

    Arguments ``auxiliary`` and ``factors`` as in :func:`dual_youla`. For every stable ``R`` the
    result is stabilised by ``controller`` [DY Prop. 5.1].

    Returns
    -------
    G : control.TransferFunction
    order_before, order_after : int
    """
    if _is_mimo_lti(R):
        if as_choice("factors", factors, _FACTORS) != "normalized":
            raise DataError("factors: multivariable R needs factors='normalized'")
        return _mimo.plant_from_object("dual_youla", R, controller, auxiliary, _check_tol(tol))
    check_lti("R", R, discrete=True, siso=True)
    Ts = _ts(R)
    ctrl = _Ctrl(controller, Ts)
    factors = as_choice("factors", factors, _FACTORS)
    Fc = _factor(ctrl.sys, factors)
    _, Fx, _ = _auxiliary(auxiliary, ctrl, Ts, factors)
    return _dual_youla_plant(R, Fc, Fx, Ts, _check_tol(tol))


def dual_youla(data: TimeData, controller: LTIModel, structure: Structure, auxiliary: str | LTIModel | None = None,
               factors: str = "normalized", tol: float = CANCEL_TOL, progress: Progress = None) -> Estimate:
    """Dual-Youla method: identify the dual-Youla parameter ``R_o``, then
    ``G = (N_x + D_c R) / (D_x - N_c R)``.

    With ``C = N_c/D_c``, ``N_c = n_c/f_c``, ``D_c = d_c/f_c`` and ``G_x = N_x/D_x``,
    ``N_x = b_x/f_x``, ``D_x = a_x/f_x`` (stable coprime factors) and
    ``Lambda_x = d_c a_x + n_c b_x`` (stable iff ``C`` stabilises ``G_x``) the signals of [DY]
    eq. 14-17 become

    ``x = (D_x + C N_x)^-1 r = f_x (d_c r1 + n_c r2) / Lambda_x``,
    ``z = (D_c + G_x N_c)^-1 (y - G_x u) = f_c (a_x y - b_x u) / Lambda_x``,

    and with ``R_hat = beta/alpha`` the plant (18) is
    ``G = (f_c b_x alpha + f_x d_c beta) / (f_c a_x alpha - f_x n_c beta)``, common factors
    cancelled with ``tol``. Every stable ``R_hat`` gives a plant stabilised by ``C`` (also for
    unstable controllers) [DY Prop. 5.1].

    Multivariable data (p x m): normalised right and left coprime factors of ``C`` and ``G_x`` by
    the Riccati formulas (:func:`normalized_rcf`, :func:`normalized_lcf`), signals in the stable
    left-factor form of :mod:`engines.closid.mimo`, ``P = (N_x + D_c R)(D_x - N_c R)^-1`` as a
    minimal state space; default ``G_x``: zero for a stable ``C``, else
    :func:`stabilized_auxiliary`; ``factors`` must be ``"normalized"``. ``details`` then also has
    ``factors``, ``stabilized_guaranteed`` (= object stable, Prop. 5.1) and ``closed_loop_radius``.

    Parameters
    ----------
    data : TimeData
        With u, y and r1 and/or r2.
    controller : control.LTI
    structure : ARX, OE, ARMAX, BJ or FIR
        Structure of ``R``.
    auxiliary : control.LTI or {"zero", "deadbeat"}, optional
        ``G_x``; default ``"zero"`` for a stable ``C``, ``"deadbeat"`` otherwise (see :func:`coprime`).
        Since ``R_o`` is proportional to ``G_o - G_x``, a good preliminary model makes ``R_o`` small.
    factors : {"normalized", "polynomial", "unit"}
        Factorisation used for both ``C`` and ``G_x``: normalised (Appendix A, the default),
        polynomial (``f = 1``), or ``"unit"`` (``N = G``, ``D = 1``; stable systems only — with
        ``G_x = 0`` this is [DY] Prop. 6.1, i.e. exactly the indirect method).
    tol : float
    progress : callable, optional

    Returns
    -------
    Estimate
        ``details``: ``x``, ``z``, ``object`` (R_hat), ``object_estimate``, ``auxiliary``,
        ``auxiliary_factors``, ``controller_factors``, ``Lambda_x``, ``plant_formula``,
        ``order_before``, ``order_after``, ``stabilized``, ``object_stable``.
    """
    if _is_mimo(data):
        return _mimo_factor_method(_mimo.dual_youla, data, controller, structure, auxiliary, factors, tol,
                                   progress)
    cb, sig, ctrl, factors, tol = _factor_method_args(data, controller, structure, factors, tol, progress)
    Fc = _factor(ctrl.sys, factors)
    Gx, Fx, Lam = _auxiliary(auxiliary, ctrl, sig.Ts, factors)
    # Fc.n, Fc.d equal ctrl.nc, ctrl.dc (both from q_coeffs of the same model)
    nc, dc, fc = Fc.n, Fc.d, Fc.f
    bx, ax, fx = Fx.n, Fx.d, Fx.f
    x = _filt(fx, Lam, ctrl.w(sig))
    z = _filt(fc, Lam, _filt(ax, [1.0], sig.y) - _filt(bx, [1.0], sig.u))
    cb(0.1, "identify the dual-Youla parameter R: x -> z")
    obj = _fit_object(structure, x, z, sig.Ts, "dual-Youla (object x -> z)")
    cb(0.9, "plant G = (N_x + D_c R)/(D_x - N_c R)")
    G, n0, n1 = _dual_youla_plant(obj.model, Fc, Fx, sig.Ts, tol)
    # [AV] eq. 34: H = K D_c (1 + C G) = K (d_c a + n_c b) / (f_c a) for G = b/a
    gb, ga = q_coeffs(G)
    H = _plant_noise_model(obj, structure, _padd(_pmul(dc, ga), _pmul(nc, gb)), _pmul(fc, ga),
                           sig.Ts, tol)
    return Estimate(
        model=G, method="closid.dual_youla",
        settings={"structure": _struct_settings(structure), "controller": ctrl.settings(),
                  "factors": factors, "tol": tol,
                  "auxiliary": {"num": q_coeffs(Gx)[0].tolist(), "den": q_coeffs(Gx)[1].tolist()}},
        parameters=obj.parameters, covariance=_unc.object_covariance(obj, x, z), loss=obj.loss, fit=obj.fit,
        details={"x": x, "z": z, "object": obj.model, "object_estimate": obj, "auxiliary": Gx,
                 "auxiliary_factors": Fx, "controller_factors": Fc, "Lambda_x": Lam,
                 "plant_formula": "G = (N_x + D_c R) / (D_x - N_c R)", "order_before": n0,
                 "order_after": n1, "stabilized": stabilizes(ctrl.sys, G),
                 "object_stable": is_stable(obj.model), "noise_model": H,
                 "steps": ("construct x = (D_x + C N_x)^-1 r, z = (D_c + G_x N_c)^-1 (y - G_x u)",
                           "identify the dual-Youla parameter R: x -> z",
                           "plant G = (N_x + D_c R) / (D_x - N_c R)")},
        data_name=sig.name,
    )


# ============================================================================================
# 6. non-parametric (spectral) method  [CL §3]
# ============================================================================================
def _xcovs(b, signals, M):
    """R_ab(tau) = 1/N sum_t a(t + tau) b(t), tau = -M..M, for each a in ``signals`` (means
    removed): :func:`engines.correlation.xcov`."""
    return [xcov(a, b, M, remove_means=True) for a in signals]


def spectral(data: TimeData, controller: LTIModel | None = None, lag: int | None = None, n_freq: int = 128,
             period: int | None = None, progress: Progress = None) -> Estimate:
    """Non-parametric method: ``G = Phi_yr / Phi_ur`` from spectral estimates of ``r -> (y, u)``.

    Default Blackman-Tukey estimate with a Hamming lag window of ``lag`` lags (default
    ``min(30, N // 10)``, the SITB ``spa`` default) at ``n_freq`` frequencies ``pi k / n_freq``
    (k = 1..n_freq, rad/sample). With ``period=P`` the data are taken as periodic with period P
    (e.g. a multisine): the last whole periods are averaged in the DFT domain and the quotient is
    formed at the excited DFT lines; on noise-free steady-state data this is exact.

    The reference: ``r = r1 + C r2`` when a controller is given (via :func:`combined_excitation`;
    a prefilter of r does not change the quotient), else ``r1`` or ``r2`` alone, or ``r1 + r2``
    when both are present (any external signal uncorrelated with the noise serves).

    Multivariable data: ``x`` is all present references side by side and
    ``G = Phi_yx Phi_ux^+`` (needs ``Phi_ux`` of rank m at every frequency, so at least m
    reference channels; no controller needed). With ``period`` the per-line cross-spectra are
    averaged over the periods; a single periodic experiment (the same signal in every period)
    excites only one input direction per line, so it is refused (use the Blackman-Tukey
    estimate, or periods with different, e.g. orthogonal, multisines per block).

    Parameters
    ----------
    data : TimeData
    controller : control.LTI, optional
    lag : int, optional
    n_freq : int
    period : int, optional
    progress : callable, optional

    Returns
    -------
    Estimate
        ``model`` a ``control.FrequencyResponseData`` (omega in rad/s, ``dt`` = Ts); ``details``:
        ``x`` (r), ``z`` (N x 2), ``omega``, ``Phi_yr``, ``Phi_ur``, ``Phi_rr``, ``object``
        (dict of the closed-loop estimates ``r->y`` and ``r->u``), ``plant_formula``.
    """
    cb = _progress(progress)
    if _is_mimo(data):
        msig = _mimo.MSig(data)
        if controller is not None:
            _mimo.MCtrl(controller, msig)
        return _mimo.spectral(msig, lag, n_freq, period, cb, _xcovs)
    sig = _Sig(data)
    if controller is not None:
        r, _ = _reference(sig, _Ctrl(controller, sig.Ts))
    elif sig.r1 is not None and sig.r2 is not None:
        r = sig.r1 + sig.r2
    else:
        r = _the_reference(sig).copy()
    u, y, N = sig.u, sig.y, sig.N
    if period is None:
        M, K, wn, win, E = _mimo.lag_window(N, lag, n_freq)
        cb(0.3, "cross-covariances")
        Ryr, Rur, Rrr = _xcovs(r, (y, u, r), M)
        Pyr = E @ (win * Ryr)
        Pur = E @ (win * Rur)
        Prr = (E @ (win * Rrr)).real
        settings = {"method": "blackman-tukey", "lag": M, "n_freq": K}
    else:
        P = as_int("period", period, 2, N)
        K = N // P
        if K < 1:
            raise DataError(f"period {P} is longer than the data (N = {N})")
        keep = K - 1 if K >= 2 else K  # drop the first whole period as transient when possible
        seg = slice(N - keep * P, N)
        Rf = np.fft.rfft(r[seg].reshape(keep, P), axis=1)
        Yf = np.fft.rfft(y[seg].reshape(keep, P), axis=1)
        Uf = np.fft.rfft(u[seg].reshape(keep, P), axis=1)
        Prr_all = np.mean(np.abs(Rf) ** 2, 0)
        lines = np.flatnonzero(Prr_all > 1e-10 * Prr_all.max())
        lines = lines[lines > 0]
        if lines.size == 0:
            raise DataError("spectral: the reference excites no frequency line in the period")
        Pyr = np.mean(Yf * np.conj(Rf), 0)[lines]
        Pur = np.mean(Uf * np.conj(Rf), 0)[lines]
        Prr = Prr_all[lines]
        wn = 2 * np.pi * lines / P
        settings = {"method": "periodic", "period": P, "periods_used": keep}
    if np.any(np.abs(Pur) == 0):
        raise DataError("spectral: the input is not excited by the reference at some frequency")
    H = Pyr / Pur
    omega = wn / sig.Ts
    model = control.FrequencyResponseData(H, omega, dt=sig.Ts)
    cb(1.0, "done")
    return Estimate(
        model=model, method="closid.spectral", settings=settings, data_name=sig.name,
        details={"x": r, "z": np.column_stack([y, u]), "omega": omega, "Phi_yr": Pyr, "Phi_ur": Pur,
                 "Phi_rr": Prr, "object": {"r_to_y": Pyr / Prr, "r_to_u": Pur / Prr},
                 "plant_formula": "G = Phi_yr / Phi_ur",
                 "steps": ("construct x = r, z = (y, u)", "spectral estimates Phi_yr, Phi_ur",
                           "plant G = Phi_yr / Phi_ur")},
    )
