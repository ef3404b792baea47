"""ORTTOOL's generalized orthonormal bases ([OT] eq. 1-6; ALGORITHMS §4.2, §4.10): the inner function
(Blaschke product) from the basis poles as a cascade of balanced first- and second-order sections,
the basis functions and their impulse responses, Laguerre and Kautz bases, and the basis poles from
an ARX model, clipped to :data:`MAX_POLE_RADIUS`.
"""
from __future__ import annotations

import numbers

import control
import numpy as np
from scipy import linalg, signal

from ..checks import as_float, as_int
from ..data import DataError, TimeData
from ..estimate.structures import ARX, Estimate
from ..lti import check_lti, dt_of
from typing import Any
from ..types import ArrayLike, ComplexArray, FloatArray, LTIModel

__all__ = [
    "basis", "inner", "laguerre", "kautz", "basis_poles", "arx_poles", "stabilize_poles",
    "basis_impulse_responses",
]

#: poles this close to conjugate (relative) are treated as an exact conjugate pair
PAIR_TOL = 1e-8
#: radius to which iterated / ARX poles are clipped (ALGORITHMS §4.7, pitfall 32)
MAX_POLE_RADIUS = 0.995


# --------------------------------------------------------------------------------------------
# poles and sections
# --------------------------------------------------------------------------------------------
def _pair_up(p, name, require_stable=True):
    """Group poles into sections: real poles and exact complex-conjugate pairs (order kept)."""
    p = np.asarray(p, dtype=complex).ravel()
    if p.size == 0:
        raise DataError(f"{name} must contain at least one pole")
    if not np.all(np.isfinite(p)):
        raise DataError(f"{name} contains NaN or inf")
    used = np.zeros(p.size, bool)
    sections = []
    for i, a in enumerate(p):
        if used[i]:
            continue
        used[i] = True
        scale = max(1.0, abs(a))
        if abs(a.imag) <= PAIR_TOL * scale:
            sections.append(complex(a.real, 0.0))
            continue
        cand = np.flatnonzero(~used)
        if cand.size:
            d = np.abs(p[cand] - np.conj(a))
            j = cand[np.argmin(d)]
            if d.min() <= 1e3 * PAIR_TOL * scale:
                used[j] = True
                b = (a + np.conj(p[j])) / 2  # exact conjugate pair
                sections.append(complex(b.real, abs(b.imag)))
                continue
        raise DataError(f"{name}: the complex pole {a:.6g} has no complex-conjugate partner; complex "
                        "poles must come in conjugate pairs (real coefficients)")
    if require_stable:
        bad = [a for a in sections if abs(a) >= 1.0]
        if bad:
            raise DataError(f"{name} must be stable discrete-time poles (|a| < 1), got {bad[0]:.6g}; "
                            "use stabilize_poles() to reflect and clip them")
    return sections


def _section(a):
    """Balanced realization (orthogonal system matrix) of the inner section of pole(s) a."""
    if a.imag == 0.0:
        r = a.real
        s = np.sqrt(1.0 - r * r)
        # (1 - a z)/(z - a): the orthogonal matrix [[a, s], [s, -a]] (ALGORITHMS §4.2 step 4)
        return np.array([[r]]), np.array([[s]]), np.array([[s]]), np.array([[-r]])
    d = np.array([1.0, -2.0 * a.real, abs(a) ** 2])
    A, B, C, D = signal.tf2ss(d[::-1], d)
    # input-normalise (ALGORITHMS §4.2 step 3); for an inner function this is balanced
    P = linalg.solve_discrete_lyapunov(A, B @ B.T)
    L = linalg.cholesky((P + P.T) / 2, lower=True)
    Ab = linalg.solve_triangular(L, A @ L, lower=True)
    Bb = linalg.solve_triangular(L, B, lower=True)
    return Ab, Bb, C @ L, D


def _section_list(sections, n):
    """Sequence of section realizations for n functions (G_b repeated), or DataError on a split."""
    nb = sum(1 if a.imag == 0 else 2 for a in sections)
    out, states = [], 0
    while states < n:
        for a in sections:
            if states >= n:
                break
            out.append((a, _section(a)))
            states += 1 if a.imag == 0 else 2
    if states != n:
        raise DataError(f"n = {n} would split a complex-conjugate basis pole pair (the basis has "
                        f"{nb} functions per repetition); use n = {n - 1} or n = {n + 1}")
    return out


def _admissible_n(sections, n):
    """Largest n' <= n that does not split a complex pair."""
    states, last = 0, 0
    while states < n:
        for a in sections:
            step = 1 if a.imag == 0 else 2
            if states + step > n:
                return last
            states += step
            last = states
    return last


def _cascade(secs):
    """State-space (A, B) of the cascade of sections, and (Cw, Dw) of its final all-pass output."""
    n = sum(s[1][0].shape[0] for s in secs)
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    Cw = np.zeros((1, n))
    Dw = np.ones((1, 1))
    i = 0
    for _, (As, Bs, Cs, Ds) in secs:  # loop over sections
        k = As.shape[0]
        A[i:i + k, :i] = Bs @ Cw[:, :i]
        A[i:i + k, i:i + k] = As
        B[i:i + k] = Bs @ Dw
        Cw = np.hstack([Ds @ Cw[:, :i], Cs, np.zeros((1, n - i - k))])
        Dw = Ds @ Dw
        i += k
    return A, B, Cw, Dw


def _simulate(secs, u):
    """Basis regressors: column k is f_k(q) u, computed section by section with lfilter."""
    u = np.asarray(u, float)
    n = sum(s[1][0].shape[0] for s in secs)
    X = np.empty((u.shape[0], n))
    w = u
    i = 0
    for a, (As, Bs, Cs, Ds) in secs:  # loop over sections, not samples
        if As.shape[0] == 1:
            x = signal.lfilter([0.0, Bs[0, 0]], [1.0, -As[0, 0]], w)
            X[:, i] = x
            w = Cs[0, 0] * x + Ds[0, 0] * w
            i += 1
        else:
            den = np.array([1.0, -2.0 * a.real, abs(a) ** 2])
            xs = []
            for j in range(2):
                num, _ = signal.ss2tf(As, Bs, np.eye(2)[j:j + 1], np.zeros((1, 1)))
                xs.append(signal.lfilter(np.atleast_1d(num[0]), den, w))
            X[:, i], X[:, i + 1] = xs
            w = Cs[0, 0] * xs[0] + Cs[0, 1] * xs[1] + Ds[0, 0] * w
            i += 2
    return X


def _decay_length(a, tol):
    """Samples after which a section's free response is below tol (relative)."""
    r = abs(a)
    if r < 1e-300:
        return 3
    return int(np.ceil(np.log(tol * (1.0 - r)) / np.log(r))) + 3


def _simulate_decaying(secs, w, tol=1e-22):
    """Like :func:`_simulate` for an input that dies out (an impulse): each section is filtered
    only over the support where its output is above ``tol`` relative, then padded with zeros.

    Filtering a decayed signal for its whole length runs into subnormal numbers, which are
    stuck at the smallest subnormal in the recursion and make lfilter ~20x slower.
    """
    w = np.asarray(w, float)
    L = w.shape[0]
    n = sum(s[1][0].shape[0] for s in secs)
    X = np.zeros((L, n))
    i = 0
    for a, sec in secs:  # loop over sections
        k = sec[0].shape[0]
        big = np.flatnonzero(np.abs(w) > tol * np.max(np.abs(w), initial=0.0))
        if big.size == 0:
            break
        M = min(L, int(big[-1]) + 1 + _decay_length(a, tol))
        x = _simulate([(a, sec)], w[:M])
        X[:M, i:i + k] = x
        wn = np.zeros(L)
        wn[:M] = x @ sec[2].ravel() + sec[3][0, 0] * w[:M]
        w = wn
        i += k
    return X


def basis_poles(source: Any, Ts: float | None = None, name: str = "poles") -> ComplexArray:
    """Convert a basis source to an array of discrete-time poles.

    Parameters
    ----------
    source : array_like, control.LTI or Estimate
        Pole values (complex ones in conjugate pairs), a model (its poles — the "Ident" basis
        source of [OT] §3.2; a continuous-time model's poles are mapped by ``z = exp(s Ts)``, a
        discrete-time model must have the sampling time ``Ts`` when it is given), or
        an :class:`~engines.estimate.Estimate` (the poles of its model; "Iterate").
    Ts : float, optional
        Sampling period, needed only for continuous-time models.
    name : str
        Argument name for error messages.

    Returns
    -------
    ndarray of complex
        The poles, one per basis function of a repetition of G_b.

    Examples
    --------
    >>> import control
    >>> basis_poles(control.tf([1], [1, -0.5], 1.0))
    array([0.5+0.j])
    """
    if isinstance(source, Estimate):
        source = source.model
    if isinstance(source, control.LTI) and not isinstance(source, control.FrequencyResponseData):
        check_lti(name, source, siso=False)
        if Ts is not None and dt_of(source) != 0:
            check_lti(name, source, Ts=as_float("Ts", Ts, 0.0, strict_min=True))
        p = np.asarray(control.poles(source), complex) if _nstates(source) else np.zeros(0, complex)
        if dt_of(source) == 0:
            if Ts is None:
                raise DataError(f"{name} is a continuous-time model; give Ts to map its poles z = exp(s Ts)")
            p = np.exp(p * as_float("Ts", Ts, 0.0, strict_min=True))
        if p.size == 0:
            raise DataError(f"{name} is a static model (no poles); it cannot define a basis")
        return p
    if isinstance(source, (numbers.Number, np.number)):
        source = [source]
    try:
        p = np.asarray(source)
    except Exception as exc:
        raise DataError(f"{name} must be an array of poles, a model or an Estimate ({exc})") from None
    if p.dtype == object or p.dtype.kind not in "biufc":
        raise DataError(f"{name} must be an array of (complex) poles, a model or an Estimate, "
                        f"got {type(source).__name__}")
    if p.size > 500:  # before the copy below: a huge array is refused without work
        raise DataError(f"{name} has {p.size} poles; at most 500 are accepted")
    p = p.astype(complex).ravel()
    if p.size == 0:
        raise DataError(f"{name} must contain at least one pole")
    return p


def _nstates(sys):
    try:
        return control.ss(sys).nstates if not isinstance(sys, control.StateSpace) else sys.nstates
    except Exception:
        return len(control.poles(sys))


def stabilize_poles(poles: ArrayLike, max_radius: float = MAX_POLE_RADIUS) -> ComplexArray:
    """Make poles usable as a basis: reflect unstable ones (a -> 1/conj(a)), clip the radius.

    ALGORITHMS §4.7 / pitfall 32: poles from a reduced or ARX model may be unstable or lie on
    the unit circle; conjugate pairs stay exact.

    Parameters
    ----------
    poles : array_like
    max_radius : float
        Largest admitted |a| (default 0.995).

    Returns
    -------
    ndarray of complex

    Examples
    --------
    >>> stabilize_poles([2.0, 1.0])
    array([0.5  +0.j, 0.995+0.j])
    """
    p = basis_poles(poles)
    r = as_float("max_radius", max_radius, 0.0, 1.0, strict_min=True)
    if r >= 1.0:
        raise DataError("max_radius must be below 1")
    mag = np.abs(p)
    out = np.where(mag > 1.0, 1.0 / np.conj(np.where(mag > 0, p, 1.0)), p)
    mag = np.abs(out)
    out = np.where(mag > r, out * (r / np.where(mag > 0, mag, 1.0)), out)
    secs = _pair_up(out, "poles", require_stable=False)
    return np.array([s for a in secs for s in ((a,) if a.imag == 0 else (a, np.conj(a)))])


def arx_poles(data: TimeData, order: int, max_radius: float = MAX_POLE_RADIUS) -> ComplexArray:
    """ARX initial guess for the basis poles ([OT] §4.6).

    Estimates ``ARX(order, order, 1)`` (ALGORITHMS §4.10) and returns its poles, stabilized
    with :func:`stabilize_poles`. (For the ARX estimate itself, fit ``estimate.ARX`` directly;
    an Estimate is accepted as a basis source by :func:`basis_poles` as well.)

    Parameters
    ----------
    data : TimeData
        SISO data.
    order : int
        ARX order (na = nb = order).
    max_radius : float

    Returns
    -------
    ndarray of complex
        ``order`` poles.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> u = np.random.default_rng(0).standard_normal(400)
    >>> p = arx_poles(TimeData(u, lfilter([0, 1], [1, -0.7], u)), 1)
    >>> np.round(p.real, 6)
    array([0.7])
    """
    _siso(data)
    order = as_int("order", order, 1, 100)
    est = ARX(order, order, 1).fit(data)
    A = est.details["A"]
    p = np.roots(A) if A.size > 1 else np.zeros(0)
    if p.size == 0:
        raise DataError("the ARX model has no poles")
    return stabilize_poles(p, max_radius)


# --------------------------------------------------------------------------------------------
# the basis
# --------------------------------------------------------------------------------------------
def _secs_for(poles, n, Ts=None):
    p = basis_poles(poles, Ts)
    sections = _pair_up(p, "poles")
    n = as_int("n", n, 1)
    return sections, _section_list(sections, n), n


def inner(poles: Any, Ts: float = 1.0) -> LTIModel:
    """Balanced realization of the inner function (Blaschke product) with the given poles.

    ``G_b(z) = prod_i (1 - conj(a_i) z)/(z - a_i)`` ([OT] eq. 6 with the + sign), realized as a
    cascade of orthogonal sections: its system matrix ``[[A, B], [C, D]]`` is orthogonal.

    Parameters
    ----------
    poles : array_like, control.LTI or Estimate
        Stable poles; complex ones in conjugate pairs.
    Ts : float

    Returns
    -------
    control.StateSpace

    Examples
    --------
    >>> import numpy as np
    >>> Gb = inner([0.5, 0.3 + 0.4j, 0.3 - 0.4j])
    >>> bool(np.allclose(abs(Gb(np.exp(0.7j))), 1.0))
    True
    """
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    sections = _pair_up(basis_poles(poles, Ts), "poles")
    nb = sum(1 if a.imag == 0 else 2 for a in sections)
    A, B, Cw, Dw = _cascade(_section_list(sections, nb))
    return control.ss(A, B, Cw, Dw, Ts)


def basis(poles: Any, n: int | None = None, Ts: float = 1.0) -> LTIModel:
    """The orthonormal basis generated by the poles: state space of ``V_1 G_b^(k-1)``, stacked.

    Parameters
    ----------
    poles : array_like, control.LTI or Estimate
        Stable discrete-time poles (complex ones in conjugate pairs, repeated poles allowed).
        All zero gives the pulse (FIR) basis.
    n : int, optional
        Number of basis functions (default: one repetition, ``len(poles)``). The poles are
        repeated periodically (``V_1, V_2 = V_1 G_b, ...``); ``n`` must not split a complex pair.
    Ts : float
        Sampling period.

    Returns
    -------
    control.StateSpace
        n states, one input, n outputs (``C = I``, ``D = 0``): output k is ``f_k(q) u``, so the
        impulse responses of the outputs are orthonormal in l2.

    Examples
    --------
    >>> import numpy as np
    >>> V = basis([0.8, 0.6 + 0.3j, 0.6 - 0.3j], 6)
    >>> g = basis_impulse_responses([0.8, 0.6 + 0.3j, 0.6 - 0.3j], 6, 400)
    >>> bool(np.allclose(g.T @ g, np.eye(6)))
    True
    """
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    if n is None:
        n = sum(1 if a.imag == 0 else 2 for a in _pair_up(basis_poles(poles, Ts), "poles"))
    _, secs, n = _secs_for(poles, n, Ts)
    A, B, _, _ = _cascade(secs)
    return control.ss(A, B, np.eye(n), np.zeros((n, 1)), Ts)


def laguerre(a: float, n: int, Ts: float = 1.0) -> LTIModel:
    """Laguerre basis ``sqrt(1-a^2) (1 - a z)^(k-1) / (z - a)^k``, k = 1..n ([OT] §2).

    Examples
    --------
    >>> V = laguerre(0.5, 3)
    >>> V.nstates, V.noutputs
    (3, 3)
    """
    a = as_float("a", a, -1.0, 1.0)
    if abs(a) >= 1:
        raise DataError(f"a must satisfy |a| < 1 (a stable real pole), got {a}")
    return basis([a], n, Ts)


def kautz(pole_pair: complex | ArrayLike, n: int, Ts: float = 1.0) -> LTIModel:
    """Kautz basis of one complex pole pair (Wahlberg 1994), up to a rotation in each block.

    Parameters
    ----------
    pole_pair : complex or array_like of two conjugate poles
    n : int
        Even number of functions.

    Examples
    --------
    >>> kautz(0.6 + 0.5j, 4).nstates
    4
    """
    p = basis_poles(pole_pair, name="pole_pair")
    if p.size == 1:
        if abs(p[0].imag) == 0:
            raise DataError("pole_pair must be a complex pole (Kautz); use laguerre() for a real one")
        p = np.array([p[0], np.conj(p[0])])
    secs = _pair_up(p, "pole_pair")
    if len(secs) != 1 or secs[0].imag == 0:
        raise DataError("pole_pair must be one complex-conjugate pair")
    return basis(p, n, Ts)


def basis_impulse_responses(poles: Any, n: int, length: int) -> FloatArray:
    """Impulse responses ``g_k(t)``, t = 1..length, of the first n basis functions; shape (length, n).

    Examples
    --------
    >>> g = basis_impulse_responses([0.0], 3, 5)        # FIR: pulses
    >>> g.astype(int).tolist()
    [[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0], [0, 0, 0]]
    """
    length = as_int("length", length, 1, 50_000_000)
    _, secs, n = _secs_for(poles, n)
    d = np.zeros(length + 1)
    d[0] = 1.0
    return _simulate_decaying(secs, d)[1:]


# --------------------------------------------------------------------------------------------
# estimation
# --------------------------------------------------------------------------------------------
def _siso(data):
    if not isinstance(data, TimeData):
        raise DataError(f"data must be an engines.data.TimeData, got {type(data).__name__}")
    if not data.is_siso:
        raise DataError(f"ORTTOOL estimates SISO models; data has {data.ny} outputs and {data.nu} inputs")
    return np.asarray(data.u, float).ravel(), np.asarray(data.y, float).ravel(), data.Ts, data.name
