"""ORTTOOL: identification with generalized orthonormal basis functions.

Heuberger & Van den Hof, "ORTTOOL – a Matlab toolbox for system identification with generalized
orthonormal basis functions" ([OT], seed 003 near line 6073); math in ALGORITHMS §4.

A SISO model is the expansion ([OT] eq. 1)

    H(z) = alpha_0 + sum_{k=1..n} alpha_k f_k(z),

where the f_k are the scalar entries of ``V_k(z) = V_1(z) G_b(z)^(k-1)`` ([OT] eq. 3),
``V_1(z) = (zI - A)^-1 B`` and ``(A, B, C, D)`` a balanced realization of the inner function
(Blaschke product, [OT] eq. 6) ``G_b(z) = prod_i (1 - conj(a_i) z) / (z - a_i)`` built from the
chosen stable poles ``a_i``. All poles 0 give the pulse (FIR) basis, one real pole the Laguerre
basis, one complex pair a Kautz basis.

Where to find each part of the paper:

* basis construction ([OT] §2)                      -> :func:`basis`, :func:`inner`,
  :func:`laguerre`, :func:`kautz`
* least-squares estimate ([OT] §1, eq. 1–2)          -> :func:`fit`
* maximum number of functions ([OT] §3.3)            -> :func:`max_functions`
* initial conditions, SVD and projection ([OT] §3.4) -> :func:`fit` (``initial_conditions``),
  :func:`initial_condition_test`
* uncertainty, third-order prewhitening ([OT] §3.5)  -> :func:`fit` (``covariance``),
  :func:`frequency_uncertainty`
* iterations ([OT] §3.6)                             -> :func:`iterate`
* model reduction ([OT] §3.7)                        -> :mod:`engines.reduce`
* ARX initial guess ([OT] §4.6), "Ident" basis       -> :func:`arx_poles`, :func:`basis_poles`

Realization (ALGORITHMS §4.2 step 4): the inner function is realised as a cascade of first-order
orthogonal sections (real poles) and balanced second-order sections (complex pairs); a series
connection of systems with orthogonal system matrices has an orthogonal system matrix, so this is
a balanced realization of G_b, and the generator of V_1..V_r is the same cascade repeated r times.
Its state matrix is block lower triangular by sections, so keeping the first n states gives an
exact n-th order generator whenever n does not split a complex pair, and the regressors are
computed section by section with ``scipy.signal.lfilter`` (no loop over samples).
"""
from __future__ import annotations

import numbers

import control
import numpy as np
from scipy import linalg, signal

from .. import reduce as _reduce
from ..checks import as_callable, as_choice, as_float, as_int, as_real_array
from ..data import DataError, TimeData
from ..estimate.structures import ARX, Estimate, nrmse_fit
from ..lti import check_lti, dt_of, freqresp
from collections.abc import Sequence
from typing import Any
from ..types import ArrayLike, ComplexArray, FloatArray, LTIModel, Progress

__all__ = [
    "basis", "inner", "laguerre", "kautz", "basis_poles", "arx_poles", "stabilize_poles",
    "fit", "initial_condition_test", "max_functions", "iterate", "frequency_uncertainty",
    "magnitude_bounds", "basis_impulse_responses",
]

#: poles this close to conjugate (relative) are treated as an exact conjugate pair
PAIR_TOL = 1e-8
#: default limits of the initial-condition projection test (ALGORITHMS §4.5, proposal)
IC_RANGE = (0.05, 0.95)
#: default relative singular-value threshold for initial-condition directions (ALGORITHMS §4.5)
IC_SV_TOL = 1e-3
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


def _ic_selection(initial_conditions, n):
    if isinstance(initial_conditions, str):
        return as_choice("initial_conditions", initial_conditions, ("auto", "none", "all"))
    try:
        idx = np.asarray(initial_conditions)
    except Exception:
        idx = None
    if idx is None or idx.dtype.kind not in "iu" or idx.ndim != 1:
        raise DataError("initial_conditions must be 'auto', 'none', 'all' or a list of indices "
                        f"0..{n - 1}, got {initial_conditions!r}")
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise DataError(f"initial_conditions indices must be in 0..{n - 1}, got {idx.tolist()}")
    return sorted(set(int(i) for i in idx))


def _projection_test(Ru, Rx):
    """c_j = ||P_{R_u} r_j|| / ||r_j|| per initial-condition column (ALGORITHMS §4.5)."""
    Q, _ = linalg.qr(Ru, mode="economic")
    norms = np.linalg.norm(Rx, axis=0)
    proj = np.linalg.norm(Q.T @ Rx, axis=0)
    return np.divide(proj, norms, out=np.zeros_like(norms), where=norms > 0)


def initial_condition_test(data: TimeData, poles: Any, n: int, alpha0: bool = True,
                           ic_range: tuple[float, float] = IC_RANGE, sv_tol: float = IC_SV_TOL) -> dict[str, Any]:
    """Which initial conditions matter ([OT] §3.4, ALGORITHMS §4.5).

    The regression is split as ``R = [R_u | R_x]`` with ``R_x(t, :) = (A^t B)^T`` (the basis
    impulse responses advanced by one sample, which span every free response of a system with
    the basis poles). Mutual importance: singular values of ``R_x``. Importance for the
    estimates: the projection ``c_j = ||P_{R_u} r_j|| / ||r_j||`` of each column on the range of
    ``R_u``; a column is selected when ``ic_range[0] < c_j < ic_range[1]``.

    Parameters
    ----------
    data : TimeData
    poles : array_like, control.LTI or Estimate
    n : int
    alpha0 : bool
        Whether the direct term is part of ``R_u``.
    ic_range : (float, float)
    sv_tol : float
        Relative threshold on the singular values of ``R_x`` (reported as ``n_significant``).

    Returns
    -------
    dict
        ``singular_values`` (of R_x, largest first), ``n_significant``, ``projection`` (c_j),
        ``projection_complement`` (``sqrt(1 - c_j^2)``, the reading of [OT]), ``selected``
        (indices), ``ic_range``.

    Examples
    --------
    >>> import numpy as np
    >>> u = np.random.default_rng(0).standard_normal(60)
    >>> t = initial_condition_test(TimeData(u, u), [0.9], 3)
    >>> len(t["projection"])
    3
    """
    u, y, Ts, _ = _siso(data)
    sections, secs, n = _secs_for(poles, n, Ts)
    X = _simulate(secs, u)
    Ru = np.column_stack([u, X]) if alpha0 else X
    return _ic_test(Ru, _free_regressors(secs, u.shape[0]), ic_range, sv_tol)


def _free_regressors(secs, N):
    d = np.zeros(N + 1)
    d[0] = 1.0
    return _simulate_decaying(secs, d)[1:]


def _ic_test(Ru, Rx, ic_range, sv_tol):
    rng = as_real_array("ic_range", ic_range, ndim=1)
    if rng.size != 2:
        raise DataError(f"ic_range must be (low, high) in [0, 1], got {rng.size} values")
    lo, hi = (as_float("ic_range[0]", rng[0], 0, 1), as_float("ic_range[1]", rng[1], 0, 1))
    if lo >= hi:
        raise DataError(f"ic_range must be (low, high) with low < high, got {tuple(ic_range)}")
    sv_tol = as_float("sv_tol", sv_tol, 0.0, 1.0)
    c = _projection_test(Ru, Rx)
    sv = linalg.svdvals(Rx)
    return {
        "singular_values": sv,
        "n_significant": int(np.sum(sv > sv_tol * sv[0])) if sv.size and sv[0] > 0 else 0,
        "projection": c,
        "projection_complement": np.sqrt(np.clip(1.0 - c * c, 0.0, None)),
        "selected": [int(j) for j in np.flatnonzero((c > lo) & (c < hi))],
        "ic_range": (lo, hi),
    }


def _ar_yule_walker(e, order=3):
    """AR(order) prewhitening polynomial L = [1, l1, .., l_order] by Yule–Walker (L minimum phase)."""
    N = e.shape[0]
    if N <= 4 * order:
        return np.array([1.0])
    e = e - e.mean()
    r = np.array([e[: N - k] @ e[k:] for k in range(order + 1)]) / N
    if r[0] <= 0:
        return np.array([1.0])
    phi = linalg.solve_toeplitz(r[:order], r[1:order + 1])
    return np.concatenate([[1.0], -phi])


def _solve(Phi, y, what):
    scale = np.sqrt(np.sum(Phi * Phi, axis=0))
    if np.any(scale == 0):
        raise DataError(f"{what}: a regressor is identically zero (zero input, or basis functions "
                        "that have not started within the data); lower n or give more data")
    Q, R = linalg.qr(Phi / scale, mode="economic")
    d = np.abs(np.diag(R))
    if d.min() < 1e-12 * d.max():
        raise DataError(f"{what}: the regression is singular (condition > 1e12); the input is not "
                        "exciting enough for n functions, or n is above max_functions()")
    theta = linalg.solve_triangular(R, Q.T @ y) / scale
    Rinv = linalg.solve_triangular(R, np.eye(R.shape[0]))
    return theta, (Rinv @ Rinv.T) / np.outer(scale, scale)


def fit(data: TimeData, poles: Any, n: int, initial_conditions: str | Sequence[int] = "auto", alpha0: bool = True,
        covariance: str = "sandwich", ic_range: tuple[float, float] = IC_RANGE, sv_tol: float = IC_SV_TOL,
        progress: Progress = None) -> Estimate:
    """Least-squares estimate of the expansion coefficients ([OT] eq. 1–2, ALGORITHMS §4.3).

    Parameters
    ----------
    data : TimeData
        SISO open-loop data u, y.
    poles : array_like, control.LTI or Estimate
        Basis poles (see :func:`basis_poles`).
    n : int
        Number of basis functions = state dimension of the model.
    initial_conditions : {"auto", "none", "all"} or list of int
        Initial-condition regressors ``R_x`` (ALGORITHMS §4.5): "none" — none; "all" — all n;
        "auto" — those passing the projection test of :func:`initial_condition_test`; a list —
        these columns (the user's choice in [OT] Fig. 4). The chosen columns are replaced by
        their significant SVD directions (``sigma_i / sigma_1 > sv_tol``).
    alpha0 : bool
        Estimate the direct term alpha_0 (default True; False for strictly proper models).
    covariance : {"sandwich", "prewhitened", "white"}
        Parameter covariance with the third-order prewhitening filter L of the residual
        ([OT] §3.5; L by Yule–Walker, so 1/L is stable). "sandwich" (default): covariance of the
        LS estimate under AR(3) residuals, ``(R'R)^-1 R' S R (R'R)^-1`` with S the AR(3)
        covariance (computed by filtering R with 1/L); "prewhitened": ``s_w^2 ((L R)'(L R))^-1``
        (ALGORITHMS §4.6 main proposal, the covariance of the prewhitened LS estimate);
        "white": ``s_e^2 (R'R)^-1``.
    ic_range : (float, float)
        Projection limits of the "auto" selection.
    sv_tol : float
        Relative singular-value threshold for initial-condition directions.
    progress : callable, optional
        ``progress(fraction, message)``.

    Returns
    -------
    Estimate
        ``model``: ``control.StateSpace`` (A, B, alpha', alpha_0) of order n, dt = Ts;
        ``parameters``: ``[alpha_0, alpha_1..alpha_n]`` (alpha_0 = 0 with zero variance when
        ``alpha0=False``); ``covariance``: their covariance (the initial-condition parameters are
        estimated jointly but their uncertainty is not reported, [OT] §4.3); ``loss``: mean
        squared residual; ``fit``: NRMSE (%) of ``H u`` plus the estimated free response.
        ``details``: ``basis_poles``, ``initial_conditions`` (the test
        of :func:`initial_condition_test` plus ``used``, ``n_directions``, ``coefficients``),
        ``free_response``, ``prediction_error``, ``prewhitening_filter``, ``lambda`` (residual
        variance), ``lambda_prewhitened``, ``fit_without_ic``.

    Examples
    --------
    >>> import numpy as np, control
    >>> from engines.lti import lsim
    >>> u = np.random.default_rng(0).standard_normal(300)
    >>> G = control.tf([0.5], [1, -0.8], 1.0)
    >>> est = fit(TimeData(u, lsim(G, u)[:, 0]), [0.8], 3, initial_conditions="none")
    >>> bool(np.allclose(est.parameters[2:], 0, atol=1e-10))   # alpha_k = 0 for k > 1
    True
    """
    u, y, Ts, name = _siso(data)
    progress = as_callable("progress", progress)
    sections, secs, n = _secs_for(poles, n, Ts)
    ic = _ic_selection(initial_conditions, n)
    alpha0 = bool(alpha0)
    covariance = as_choice("covariance", covariance, ("sandwich", "prewhitened", "white"))
    N = u.shape[0]
    n_alpha = n + int(alpha0)
    if N <= n_alpha:
        raise DataError(f"fit: {n_alpha} parameters need more than {n_alpha} samples, got N = {N}")
    if progress:
        progress(0.0, "basis regressors")
    X = _simulate(secs, u)
    Ru = np.column_stack([u, X]) if alpha0 else X
    test = None
    used: list[int] = []
    Rdir = np.zeros((N, 0))
    Vdir = np.zeros((0, 0))
    if ic != "none":
        if progress:
            progress(0.3, "initial-condition test")
        Rx = _free_regressors(secs, N)
        test = _ic_test(Ru, Rx, ic_range, sv_tol)
        used = list(range(n)) if ic == "all" else (test["selected"] if ic == "auto" else ic)
        if used:
            Ux, sx, Vxh = linalg.svd(Rx[:, used], full_matrices=False)
            k = int(np.sum(sx > sv_tol * sx[0])) if sx[0] > 0 else 0
            Vdir = Vxh[:k].T
            Rdir = Rx[:, used] @ Vdir
        if N <= n_alpha + Rdir.shape[1]:
            raise DataError(f"fit: {n_alpha + Rdir.shape[1]} parameters (with initial conditions) need "
                            f"more than that many samples, got N = {N}")
    if progress:
        progress(0.5, "least squares")
    Phi = np.column_stack([Ru, Rdir])
    theta, M = _solve(Phi, y, "orttool.fit")
    yhat = Phi @ theta
    e = y - yhat
    npar = theta.size
    L = _ar_yule_walker(e, 3)
    w = signal.lfilter(L, [1.0], e)
    lam_w = float(w @ w / max(N - npar, 1))
    lam_e = float(e @ e / max(N - npar, 1))
    if progress:
        progress(0.8, "covariance")
    if covariance == "white":
        cov = lam_e * M
    elif covariance == "prewhitened":
        PL = signal.lfilter(L, [1.0], Phi, axis=0)
        cov = lam_w * np.linalg.pinv(PL.T @ PL)
    else:
        # S = s_w^2 H H' with H the (causal) Toeplitz operator of 1/L, so R' S R = s_w^2 F'F with
        # F = H' R: R filtered by 1/L backwards in time
        F = signal.lfilter([1.0], L, Phi[::-1], axis=0)[::-1]
        cov = lam_w * (M @ (F.T @ F) @ M)
    alpha = np.concatenate([[theta[0]] if alpha0 else [0.0], theta[int(alpha0):n_alpha]])
    cov_alpha = np.zeros((n + 1, n + 1))
    cov_alpha[1 - int(alpha0):, 1 - int(alpha0):] = cov[:n_alpha, :n_alpha]
    A, B, _, _ = _cascade(secs)
    model = control.ss(A, B, alpha[1:][None, :], [[alpha[0]]], Ts)
    free = Rdir @ theta[n_alpha:]
    ic_details = {"mode": ic if isinstance(ic, str) else "indices", "used": used,
                  "n_directions": int(Rdir.shape[1]),
                  "coefficients": Vdir @ theta[n_alpha:] if used else np.zeros(0)}
    if test is not None:
        ic_details.update(test)
    if progress:
        progress(1.0, "done")
    return Estimate(
        model=model, method="orttool.fit",
        settings={"poles": [[float(p.real), float(p.imag)] for p in basis_poles(poles, Ts)],
                  "n": n, "initial_conditions": ic if isinstance(ic, str) else list(ic),
                  "alpha0": alpha0, "covariance": covariance, "ic_range": list(ic_range),
                  "sv_tol": float(sv_tol)},
        parameters=alpha, covariance=cov_alpha,
        loss=float(e @ e / N), fit=nrmse_fit(y, yhat),
        details={"basis_poles": np.array(
                     [s for a in sections for s in ((a,) if a.imag == 0 else (a, np.conj(a)))]),
                 "initial_conditions": ic_details, "free_response": free,
                 "prediction_error": e, "prewhitening_filter": L, "lambda": lam_e,
                 "lambda_prewhitened": lam_w, "fit_without_ic": nrmse_fit(y, y - e - free)},
        data_name=name,
    )


def max_functions(data: TimeData | int, poles: Any, eps: float = 0.01, initial_conditions: bool = False) -> int:
    """Largest number of basis functions usable with the data ([OT] §3.3, ALGORITHMS §4.4).

    Every basis function has unit l2 norm; function k is admitted when its energy within the
    data window, ``E_k = sum_{t=1..N} g_k(t)^2``, is at least ``1 - eps`` (it has died out), and
    the number of estimated parameters (``n + 1``, plus ``n`` with initial conditions) must stay
    at most N/2 (a well overdetermined problem). The count never splits a complex pair.

    Parameters
    ----------
    data : TimeData or int
        The data (or just their length N).
    poles : array_like, control.LTI or Estimate
    eps : float
        Allowed energy outside the window (default 0.01).
    initial_conditions : bool
        Count n initial-condition parameters as well.

    Returns
    -------
    int
        The maximum n (0 if not even the first function fits).

    Examples
    --------
    >>> max_functions(100, [0.0])            # FIR: n + 1 <= N/2
    49
    >>> max_functions(100, [0.9])            # slow Laguerre functions die out late
    4
    """
    if isinstance(data, TimeData):
        N, Ts = data.N, data.Ts
    else:
        N, Ts = as_int("data (number of samples)", data, 2, 50_000_000), None
    eps = as_float("eps", eps, 0.0, 1.0, strict_min=True)
    sections = _pair_up(basis_poles(poles, Ts), "poles")
    cap = (N // 2 - 1) // 2 if initial_conditions else N // 2 - 1
    cap = min(cap, 500)
    if cap < 1:
        return 0
    # energies of the functions, section by section until one has not died out; the signals
    # are filtered only over their support M (see _simulate_decaying)
    tol = 1e-22
    w = np.zeros(N + 1)
    w[0] = 1.0
    n, M = 0, 1
    while True:
        for a in sections:
            step = 1 if a.imag == 0 else 2
            if n + step > cap:
                return n
            sec = _section(a)
            M = min(N + 1, M + _decay_length(a, tol))
            g = _simulate([(a, sec)], w[:M])
            if np.any(np.sum(g[1:] ** 2, axis=0) < 1.0 - eps):
                return n
            w[:M] = g @ sec[2].ravel() + sec[3][0, 0] * w[:M]
            n += step


def iterate(data: TimeData, poles: Any, n: int, iterations: int, reduce_to: int, method: str = "balanced_truncation",
            initial_conditions: str | Sequence[int] = "none", alpha0: bool = True, max_radius: float = MAX_POLE_RADIUS,
            progress: Progress = None) -> list[Estimate]:
    """Iterative basis improvement ([OT] §3.6, ALGORITHMS §4.7).

    Each step estimates a model with n functions, reduces it to ``reduce_to`` states and uses
    the poles of the reduced model (stabilized, :func:`stabilize_poles`) as the basis poles of
    the next step. There is no convergence guarantee (it is a heuristic).

    Parameters
    ----------
    data : TimeData
    poles : array_like, control.LTI or Estimate
        Initial basis poles.
    n : int
        Number of functions per step. If the new poles would make n split a complex pair, the
        step uses n - 1 (recorded in its settings).
    iterations : int
        Number of basis updates (1..100); ``iterations + 1`` estimates are made.
    reduce_to : int
        Order of the reduced models = number of poles of the next basis.
    method : str
        Reduction method, one of :data:`engines.reduce.METHODS`.
    initial_conditions, alpha0 :
        As in :func:`fit`.
    max_radius : float
        Clip radius for the new poles.
    progress : callable, optional

    Returns
    -------
    list of Estimate
        Every step's estimate; ``details["reduced"]`` holds its reduced model and
        ``details["next_poles"]`` the poles handed to the next step.

    Examples
    --------
    >>> import numpy as np, control
    >>> from engines.lti import lsim
    >>> u = np.random.default_rng(0).standard_normal(400)
    >>> y = lsim(control.tf([0.3, 0], [1, -1.2, 0.5], 1.0), u)[:, 0]
    >>> steps = iterate(TimeData(u, y), [0.2], 6, 2, 2)
    >>> len(steps)
    3
    """
    _siso(data)
    progress = as_callable("progress", progress)
    iterations = as_int("iterations", iterations, 0, 100)
    n = as_int("n", n, 1)
    reduce_to = as_int("reduce_to", reduce_to, 1, n)
    method = as_choice("method", method, _reduce.METHODS)
    current = basis_poles(poles, data.Ts)
    steps = []
    for k in range(iterations + 1):  # bounded loop over iterations
        sections = _pair_up(current, "poles")
        nk = _admissible_n(sections, n)
        if nk < 1:
            raise DataError(f"iterate: n = {n} is too small for the basis poles {current}")
        sub = None
        if progress:
            sub = (lambda f, msg, k=k: progress((k + f) / (iterations + 1), f"step {k}: {msg}"))
        est = fit(data, current, nk, initial_conditions=initial_conditions, alpha0=alpha0,
                  progress=sub)
        red = _reduce.reduce(est.model, min(reduce_to, est.model.nstates), method)
        p = np.linalg.eigvals(np.asarray(red.A)) if red.nstates else np.zeros(0)
        nxt = stabilize_poles(p, max_radius) if p.size else current
        est.method = "orttool.iterate"
        est.settings.update({"step": k, "iterations": iterations, "reduce_to": reduce_to,
                             "method": method, "n_requested": n})
        est.details.update({"reduced": red, "next_poles": nxt})
        steps.append(est)
        current = nxt
    return steps


def frequency_uncertainty(estimate: Estimate, omega: ArrayLike, level: float = 1.0) -> dict[str, Any]:
    """Frequency response of an ORTTOOL estimate and its standard deviation (linear propagation).

    ``H(e^{iωT}) = alpha_0 + sum alpha_k f_k(e^{iωT})`` is linear in the parameters, so with
    the Jacobian ``J`` (one column per parameter) ``cov(Re H, Im H)`` follows exactly from the
    parameter covariance (ALGORITHMS §4.6).

    Parameters
    ----------
    estimate : Estimate
        Result of :func:`fit` (or one step of :func:`iterate`).
    omega : array_like
        Frequencies in rad/s.
    level : float
        Multiplier of the standard deviations (e.g. 3 for ±3σ bands).

    Returns
    -------
    dict
        ``H`` (complex, (K,)), ``std_abs`` (of |H|; also under ``std``), ``std_phase`` (rad),
        ``std_real``, ``std_imag`` — all multiplied by ``level``.

    Examples
    --------
    >>> import numpy as np
    >>> u = np.random.default_rng(1).standard_normal(200)
    >>> est = fit(TimeData(u, u + 0.1 * np.random.default_rng(2).standard_normal(200)), [0.5], 2)
    >>> out = frequency_uncertainty(est, [0.1, 1.0])
    >>> out["H"].shape
    (2,)
    """
    if not isinstance(estimate, Estimate) or not str(estimate.method).startswith("orttool"):
        raise DataError("estimate must be an Estimate returned by orttool.fit or orttool.iterate")
    if estimate.covariance is None or estimate.parameters is None:
        raise DataError("estimate has no parameter covariance (it was stored without one); refit it with orttool.fit")
    omega = as_real_array("omega", omega, ndim=1, min_len=1, atleast_1d=True)
    level = as_float("level", level, 0.0)
    S = estimate.model
    n = S.nstates
    Vn = control.ss(S.A, S.B, np.eye(n), np.zeros((n, 1)), S.dt)
    F = freqresp(Vn, omega)[:, 0, :].T  # (K, n): f_k(e^{iωT})
    J = np.column_stack([np.ones(omega.size), F])
    H = J @ estimate.parameters
    C = estimate.covariance
    Jr, Ji = J.real, J.imag
    vr = np.einsum("kp,pq,kq->k", Jr, C, Jr)
    vi = np.einsum("kp,pq,kq->k", Ji, C, Ji)
    cri = np.einsum("kp,pq,kq->k", Jr, C, Ji)
    a = np.abs(H)
    safe = np.where(a > 0, a, 1.0)
    c, s = H.real / safe, H.imag / safe
    vabs = c * c * vr + s * s * vi + 2 * c * s * cri
    vph = (s * s * vr + c * c * vi - 2 * c * s * cri) / safe ** 2
    sq = lambda v: level * np.sqrt(np.clip(v, 0.0, None))  # noqa: E731
    sd_abs = sq(vabs)
    return {"H": H, "std_abs": sd_abs, "std": sd_abs, "std_phase": sq(vph), "std_real": sq(vr),
            "std_imag": sq(vi)}


def magnitude_bounds(estimate: Estimate, omega: ArrayLike, level: float = 3.0) -> dict[str, Any]:
    """Bounds of ``|H|`` of an ORTTOOL estimate: ``|H| -/+ level * std(|H|)`` (ORTTOOL's Bode view).

    The standard deviation is that of :func:`frequency_uncertainty`; the lower bound is kept
    above zero (``1e-300``) so that it can be drawn on a logarithmic axis.

    Parameters
    ----------
    estimate : Estimate
        Result of :func:`fit` (or one step of :func:`iterate`), with its parameter covariance.
    omega : array_like
        Frequencies in rad/s.
    level : float
        Number of standard deviations (3: the ±3σ band).

    Returns
    -------
    dict
        ``omega`` (K,), ``H`` (complex, (K,)), ``lower`` and ``upper`` (of ``|H|``, (K,)).

    Raises
    ------
    DataError
        For an estimate that is not ORTTOOL's or has no covariance, or bad ``omega`` / ``level``.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(3)
    >>> u = rng.standard_normal(300)
    >>> y = np.convolve(u, [0.0, 0.8, 0.3])[:300] + 0.05 * rng.standard_normal(300)
    >>> b = magnitude_bounds(fit(TimeData(u, y), [0.4], 3), np.logspace(-2, 0, 5))
    >>> bool(np.all(b["lower"] < np.abs(b["H"]))), bool(np.all(np.abs(b["H"]) < b["upper"]))
    (True, True)
    """
    res = frequency_uncertainty(estimate, omega, level=level)
    H = np.ravel(res["H"])
    a, sd = np.abs(H), np.ravel(res["std_abs"])
    return {"omega": as_real_array("omega", omega, ndim=1, min_len=1, atleast_1d=True), "H": H,
            "lower": np.maximum(a - sd, 1e-300), "upper": a + sd}
