"""Helpers for python-control LTI objects used by every engine.

Conventions (ALGORITHMS §1.2): a polynomial in q^-1 is an array in ascending powers
(``[x0, x1, ..., xn]``, the ``lfilter`` order). Discrete-time models are python-control objects
with ``dt = Ts``; a SISO transfer function made here always has numerator and denominator padded
to equal length, so the same arrays read as descending powers of z and ascending powers of q^-1.
"""
from __future__ import annotations

import copyreg
import functools

import control
import numpy as np
from scipy import linalg, signal

from .checks import as_complex_array, as_float, as_int, as_real_array
from .data import DataError
from typing import Any
from .types import ArrayLike, BoolArray, ComplexArray, FloatArray, LTIModel

__all__ = [
    "tf_q", "q_coeffs", "as_ss", "check_lti", "dt_of", "is_stable", "stable_poles", "poles", "loop_ss",
    "lsim", "minreal", "minreal_abcd", "freqresp", "resolvent_response", "is_discrete",
    "is_stable_discrete", "is_stable_continuous", "unstable_poles", "ss_without_dummy_state",
    "poles_and_zeros", "default_omega", "N_OMEGA", "DECADES", "modal_model",
]

#: default relative tolerance for cancelling pole-zero pairs in reconstructed models
MINREAL_TOL = 1e-6


# -- pickling of StateSpace ------------------------------------------------------------------------
# python-control 0.10's StateSpace keeps two lambdas (its update and output functions) among its
# attributes, so it does not pickle: a process pool could not take a state-space model as an
# argument or return one. Registered here (every engine that makes LTI objects imports this
# module): every attribute travels as it is, the two functions are made again on arrival.
def _ss_update(sys: Any, t: Any, x: Any, u: Any, params: Any) -> Any:
    return sys.A @ np.atleast_1d(x) + sys.B @ np.atleast_1d(u)


def _ss_output(sys: Any, t: Any, x: Any, u: Any, params: Any) -> Any:
    return sys.C @ np.atleast_1d(x) + sys.D @ np.atleast_1d(u)


def _rebuild_statespace(cls: Any, state: dict[str, Any]) -> Any:
    obj = cls.__new__(cls)
    obj.__dict__.update(state)
    obj.updfcn = functools.partial(_ss_update, obj)
    obj.outfcn = functools.partial(_ss_output, obj)
    return obj


def _reduce_statespace(sys: Any) -> tuple[Any, ...]:
    state = {k: v for k, v in vars(sys).items() if k not in ("updfcn", "outfcn")}
    return _rebuild_statespace, (type(sys), state)


copyreg.pickle(control.StateSpace, _reduce_statespace)


def tf_q(b: ArrayLike, a: ArrayLike, Ts: float = 1.0) -> LTIModel:
    """Transfer function b(q^-1)/a(q^-1) from ascending q^-1 coefficient arrays.

    Parameters
    ----------
    b, a : array_like
        Numerator and denominator in ascending powers of q^-1; ``a[0]`` must be nonzero.
    Ts : float
        Sampling period.

    Returns
    -------
    control.TransferFunction
        ``b`` and ``a`` are padded to equal length before they are read as descending powers of
        z, which makes the two readings agree (python-control then strips leading zeros of the
        numerator; :func:`q_coeffs` pads them back).

    Examples
    --------
    >>> G = tf_q([0, 0.5], [1, -0.9], Ts=1.0)   # 0.5 q^-1 / (1 - 0.9 q^-1) = 0.5 / (z - 0.9)
    >>> round(float(G(1.0).real), 12)
    5.0
    """
    b = as_real_array("b", b, ndim=1, atleast_1d=True)
    a = as_real_array("a", a, ndim=1, atleast_1d=True)
    if a.size == 0 or a[0] == 0:
        raise DataError("a (the denominator in q^-1) must have a nonzero constant term a[0]")
    n = max(b.size, a.size)
    b = np.pad(b, (0, n - b.size))
    a = np.pad(a, (0, n - a.size))
    return control.tf(b / a[0], a / a[0], as_float("Ts", Ts, 0, strict_min=True))


def q_coeffs(sys: LTIModel) -> tuple[FloatArray, FloatArray]:
    """(b, a) of a SISO discrete-time model in ascending powers of q^-1, equal length, a[0] = 1.

    Inverse of :func:`tf_q` for proper models.
    """
    if not isinstance(sys, control.TransferFunction):
        sys = control.ss2tf(as_ss(sys))
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise DataError(f"a SISO model is needed here, got {sys.noutputs}x{sys.ninputs}")
    den = np.atleast_1d(np.asarray(sys.den[0][0], dtype=float))
    num = np.atleast_1d(np.asarray(sys.num[0][0], dtype=float))
    # strip leading zeros (descending z) to get true degrees
    num = np.trim_zeros(num, "f") if np.any(num) else np.zeros(1)
    den = np.trim_zeros(den, "f")
    if num.size > den.size:
        raise DataError("the model is improper (numerator degree above denominator degree)")
    num = np.concatenate([np.zeros(den.size - num.size), num])
    return num / den[0], den / den[0]


def _dt(sys):
    if not isinstance(sys, control.LTI):
        raise DataError(f"a python-control LTI model is needed, got {type(sys).__name__}")
    return sys.dt


def is_discrete(sys: LTIModel) -> bool:
    dt = _dt(sys)
    return dt is True or (dt is not None and dt > 0)


def dt_of(sys: LTIModel) -> float:
    """Sampling period of a model: 0.0 for continuous time, float for discrete (True -> 1.0)."""
    dt = _dt(sys)
    if dt is None or dt == 0:
        return 0.0
    if dt is True:
        return 1.0
    return float(dt)


def check_lti(name: str, sys: Any, Ts: float | None = None, discrete: bool | None = None,
              siso: bool = False) -> LTIModel:
    """Validate a python-control LTI argument.

    Parameters
    ----------
    name : str
        Argument name for the message.
    sys : control.LTI
    Ts : float, optional
        Required sampling period (compared with a relative tolerance of 1e-9).
    discrete : bool, optional
        Require discrete (True) or continuous (False) time.
    siso : bool
        Require one input and one output.
    """
    if not isinstance(sys, control.LTI) or isinstance(sys, control.FrequencyResponseData):
        raise DataError(f"{name} must be a python-control TransferFunction or StateSpace, got {type(sys).__name__}")
    if siso and (sys.ninputs != 1 or sys.noutputs != 1):
        raise DataError(f"{name} must be SISO, got {sys.noutputs} outputs x {sys.ninputs} inputs")
    if Ts is not None:
        Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    dt = dt_of(sys)
    if discrete is True and dt == 0:
        raise DataError(f"{name} must be a discrete-time model (dt > 0), got a continuous-time one")
    if discrete is False and dt != 0:
        raise DataError(f"{name} must be a continuous-time model, got dt = {dt}")
    if Ts is not None:
        if dt == 0:
            raise DataError(f"{name} is continuous-time but the data are sampled with Ts = {Ts}; "
                            "discretise it first (control.sample_system)")
        if sys.dt is not True and abs(dt - Ts) > 1e-9 * max(Ts, dt):
            raise DataError(f"{name} has sampling time {dt} but the data have Ts = {Ts}; they must be equal")
    mats = as_ss(sys)
    for m in (mats.A, mats.B, mats.C, mats.D):
        if not np.all(np.isfinite(m)):
            raise DataError(f"{name} has NaN or inf coefficients")
    return sys


def as_ss(sys: LTIModel) -> LTIModel:
    """State-space form of an LTI object (TransferFunction converted with a minimal realisation)."""
    if isinstance(sys, control.StateSpace):
        return sys
    if not isinstance(sys, control.TransferFunction):
        raise DataError(f"a python-control TransferFunction or StateSpace is needed, got {type(sys).__name__}")
    if sys.ninputs == 1 and sys.noutputs == 1:
        # scipy's tf2ss is reliable for SISO and needs no slycot
        num = np.atleast_1d(np.asarray(sys.num[0][0], dtype=float))
        den = np.atleast_1d(np.asarray(sys.den[0][0], dtype=float))
        den = np.trim_zeros(den, "f")
        num = np.trim_zeros(num, "f") if np.any(num) else np.zeros(1)
        if num.size > den.size:
            raise DataError("the model is improper (numerator degree above denominator degree)")
        if den.size == 1:  # static gain: no state (tf2ss would add a dummy one at 0)
            return control.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                              [[num[-1] / den[0]]], sys.dt)
        A, B, C, D = signal.tf2ss(num, den)
        return control.ss(A, B, C, D, sys.dt)
    return control.ss(sys)


def poles(sys: LTIModel) -> ComplexArray:
    """Poles as eigenvalues of the state matrix (hidden modes kept)."""
    A = as_ss(sys).A
    return np.linalg.eigvals(A) if A.size else np.zeros(0, complex)


def ss_without_dummy_state(sys: LTIModel) -> LTIModel:
    """State space of an LTI model without the dummy state that scipy's tf2ss gives a static gain
    (it would appear as a spurious closed-loop pole at 0)."""
    S = as_ss(sys)
    if (isinstance(sys, control.TransferFunction) and S.nstates > 0
            and all(np.trim_zeros(np.atleast_1d(np.asarray(d, float)), "f").size == 1 for row in sys.den for d in row)):
        D = np.asarray(S.D, float).reshape(sys.noutputs, sys.ninputs)
        return control.ss(np.zeros((0, 0)), np.zeros((0, sys.ninputs)), np.zeros((sys.noutputs, 0)), D, sys.dt)
    return S


def poles_and_zeros(model: LTIModel) -> tuple[ComplexArray, ComplexArray]:
    """``(poles, zeros)`` of a checked LTI model (``engines.evaluate.poles_zeros`` documents them).

    Poles are eigenvalues of the state matrix (hidden modes kept); zeros are the finite generalized
    eigenvalues of the Rosenbrock pencil for square systems (for a SISO transfer function: the
    roots of the numerator), and python-control's ``zeros`` otherwise.
    """
    S = ss_without_dummy_state(model)
    A, B, C, D = (np.asarray(x, float) for x in (S.A, S.B, S.C, S.D))
    n = A.shape[0]
    pol = np.linalg.eigvals(A) if n else np.zeros(0, complex)
    if isinstance(model, control.TransferFunction) and model.ninputs == 1 and model.noutputs == 1:
        num = np.trim_zeros(np.atleast_1d(np.asarray(model.num[0][0], float)), "f")
        zer = np.roots(num) if num.size > 1 else np.zeros(0, complex)
    elif B.shape[1] == C.shape[0]:
        if n == 0:
            zer = np.zeros(0, complex)
        else:
            k = B.shape[1]
            Mp = np.block([[A, B], [C, D]])
            Np = np.block([[np.eye(n), np.zeros((n, k))], [np.zeros((k, n)), np.zeros((k, k))]])
            ev = linalg.eigvals(Mp, Np)
            zer = ev[np.isfinite(ev) & (np.abs(ev) < 1e10)]
    else:
        zer = np.asarray(control.zeros(S), complex)
    return np.asarray(pol, complex), np.asarray(zer, complex)


#: number of points and decades of the default frequency grid (ALGORITHMS §2.9 view 1 proposal)
N_OMEGA = 200
DECADES = 3.0


def default_omega(models: Any, n: int = N_OMEGA) -> FloatArray:
    """Default frequency grid (rad/s): ``n`` log-spaced points over 3 decades up to the Nyquist
    frequency of the discrete-time models (the smallest one); for continuous-time models from a
    decade below the slowest to a decade above the fastest pole/zero.

    ``models`` is one model or a list of python-control models, ``FrequencyResponseData`` (their
    own grids) or estimates (anything with ``model`` and ``method``: its model is used). Also
    ``engines.evaluate.default_omega``.
    """
    lst = list(models) if isinstance(models, (list, tuple)) else [models]
    if not lst:
        raise DataError("models must contain at least one model")
    frd, ltis = [], []
    for i, mdl in enumerate(lst):
        if hasattr(mdl, "model") and hasattr(mdl, "method"):  # engines.estimate.Estimate
            mdl = mdl.model
        if isinstance(mdl, control.FrequencyResponseData):
            frd.append(mdl)
        else:
            ltis.append(check_lti(f"models[{i}]", mdl))
    n = as_int("n", n, 2, 100_000)
    nyq = [np.pi / dt_of(m) for m in ltis if is_discrete(m)]
    hi: float | None = min(nyq) if nyq else None
    lo: float | None = hi * 10 ** (-DECADES) if hi else None
    cont = [m for m in ltis if not is_discrete(m)]
    if cont:
        mags = []
        for m in cont:
            pol, zer = poles_and_zeros(m)
            mags.extend(np.abs(np.concatenate([pol, zer])).tolist())
        mags = [x for x in mags if x > 1e-12 and np.isfinite(x)]
        clo, chi = (min(mags) / 10, max(mags) * 10) if mags else (1e-2, 1e2)
        if hi is None:
            lo, hi = clo, chi
        else:
            lo = min(lo, clo) if lo is not None else clo
    if hi is None:  # only FRD models: their own grids are used
        lo, hi = min(float(m.omega.min()) for m in frd), max(float(m.omega.max()) for m in frd)
    if lo is None:
        lo = hi * 10 ** (-DECADES)
    return np.logspace(np.log10(lo), np.log10(hi), n)


#: The engines' one stability tolerance: a discrete-time pole is stable when ``|z| < 1 - 1e-9``;
#: a continuous-time one when ``Re s < -1e-9 |s|`` (relative damping above 1e-9, the same rule
#: through ``z = e^{sT}``). The margin is far above rounding (1e-16 times a condition number) and
#: keeps poles on the boundary — integrators, the maglev's marginal modes — unstable.
STABILITY_TOL = 1e-9
STABILITY_RADIUS = 1.0 - STABILITY_TOL


def stable_poles(p: ArrayLike, discrete: bool) -> BoolArray:
    """Which poles are stable under :data:`STABILITY_TOL` (boolean array).

    Examples
    --------
    >>> stable_poles([0.5, 1.0, 1 - 1e-12, -0.99], discrete=True).tolist()
    [True, False, False, True]
    >>> stable_poles([-1.0, 0.0, -1e-12 + 1j], discrete=False).tolist()
    [True, False, False]
    """
    if not isinstance(discrete, (bool, np.bool_)):
        raise DataError(f"discrete must be True or False, got {discrete!r}")
    p = np.ravel(as_complex_array("p", p))
    if discrete:
        return np.abs(p) < STABILITY_RADIUS
    return p.real < -STABILITY_TOL * np.abs(p)


def is_stable_discrete(p: ArrayLike) -> bool:
    """True if every discrete-time pole ``p`` is stable (:func:`stable_poles`; none: True).

    Examples
    --------
    >>> is_stable_discrete([0.5, -0.9]), is_stable_discrete([0.5, 1.0]), is_stable_discrete([])
    (True, False, True)
    """
    return bool(np.all(stable_poles(p, discrete=True)))


def is_stable_continuous(p: ArrayLike) -> bool:
    """True if every continuous-time pole ``p`` is stable (:func:`stable_poles`; none: True).

    Examples
    --------
    >>> is_stable_continuous([-1.0, -2 + 3j]), is_stable_continuous([-1.0, 0.0])
    (True, False)
    """
    return bool(np.all(stable_poles(p, discrete=False)))


def unstable_poles(p: ArrayLike, discrete: bool = True) -> ComplexArray:
    """The poles of ``p`` that are not stable (:func:`stable_poles`), for messages and splits.

    Examples
    --------
    >>> unstable_poles([0.5, 1.0, 2.0]).real.tolist()
    [1.0, 2.0]
    """
    p = np.ravel(as_complex_array("p", p))
    return p[~stable_poles(p, discrete)]


def is_stable(sys: LTIModel, margin: float | None = None) -> bool:
    """True if every pole is stable (:func:`stable_poles`); with ``margin`` instead: strictly
    inside the unit circle shrunk by ``margin`` (discrete) or left of ``-margin`` (continuous)."""
    p = poles(sys)
    if p.size == 0:
        return True
    if margin is None:
        return bool(np.all(stable_poles(p, is_discrete(sys))))
    margin = as_float("margin", margin)
    if is_discrete(sys):
        return bool(np.all(np.abs(p) < 1.0 - margin))
    return bool(np.all(p.real < -margin))


def loop_ss(plant: LTIModel, controller: LTIModel, with_noise: bool = False) -> LTIModel:
    """State-space model of the closed loop y = P u + v, u = r1 + C (r2 - y).

    Inputs are ``[r2, r1]`` (and ``v`` when ``with_noise``), outputs ``[y, u]``: the map
    T(P, C) of ALGORITHMS §1.1 (its blocks are T0, G0 / Q0, S0). Built as one interconnection,
    so unstable plants and unstable controllers are handled and hidden modes are kept.
    """
    P = as_ss(plant)
    C = as_ss(controller)
    if dt_of(P) != dt_of(C):
        raise DataError(f"plant (dt = {dt_of(P)}) and controller (dt = {dt_of(C)}) must have the same sampling time")
    p, m = P.noutputs, P.ninputs
    if C.ninputs != p or C.noutputs != m:
        raise DataError(f"controller must be {m}x{p} for a {p}x{m} plant, got {C.noutputs}x{C.ninputs}")
    Ag, Bg, Cg, Dg = (np.asarray(x, float) for x in (P.A, P.B, P.C, P.D))
    Ak, Bk, Ck, Dk = (np.asarray(x, float) for x in (C.A, C.B, C.C, C.D))
    ng, nk = Ag.shape[0], Ak.shape[0]
    Im, Ip = np.eye(m), np.eye(p)
    W = Im + Dk @ Dg
    if np.linalg.cond(W) > 1e12:
        raise DataError("the loop is not well posed: I + D_controller D_plant is singular")
    M = np.linalg.inv(W)
    # u = Ux x + Uw w,   w = [r2; r1; v]
    Ux = M @ np.hstack([-Dk @ Cg, Ck])
    Uw = M @ np.hstack([Dk, Im, -Dk])
    # y = Yx x + Yw w
    Yx = np.hstack([Cg, np.zeros((p, nk))]) + Dg @ Ux
    Yw = np.hstack([np.zeros((p, p)), np.zeros((p, m)), Ip]) + Dg @ Uw
    # e = r2 - y
    Ew = np.hstack([Ip, np.zeros((p, m)), np.zeros((p, p))]) - Yw
    A = np.block([[Ag + Bg @ Ux[:, :ng], Bg @ Ux[:, ng:]],
                  [-Bk @ Yx[:, :ng], Ak - Bk @ Yx[:, ng:]]])
    B = np.vstack([Bg @ Uw, Bk @ Ew])
    Cm = np.vstack([Yx, Ux])
    D = np.vstack([Yw, Uw])
    if not with_noise:
        B, D = B[:, : p + m], D[:, : p + m]
    A = A.reshape(ng + nk, ng + nk)
    B = B.reshape(ng + nk, D.shape[1])  # explicit width: a loop of static gains has no state
    Cm = Cm.reshape(p + m, ng + nk)
    return control.ss(A, B, Cm, D, P.dt)


def lsim(sys: LTIModel, U: ArrayLike, x0: ArrayLike | None = None) -> FloatArray:
    """Simulate a discrete-time LTI system on input samples U (N,) or (N, m); returns (N, p).

    SISO paths of low order are filtered with ``scipy.signal.lfilter`` (compiled); higher orders
    with a modal decomposition when the eigenvectors are well conditioned, and otherwise with a
    block recursion. Zero initial state unless ``x0`` is given.
    """
    if not is_discrete(sys):
        raise DataError("lsim here simulates discrete-time models; discretise continuous ones first")
    U = as_real_array("U", U, ndim=(1, 2), min_len=1)
    U2 = U.reshape(U.shape[0], -1)
    if isinstance(sys, control.TransferFunction) and x0 is None:
        # filter with the model's own coefficients: exact for any order (long FIR models included)
        if U2.shape[1] != sys.ninputs:
            raise DataError(f"input has {U2.shape[1]} channels but the model has {sys.ninputs} inputs")
        Y = np.zeros((U2.shape[0], sys.noutputs))
        for i in range(sys.noutputs):
            for j in range(sys.ninputs):
                num = np.atleast_1d(np.asarray(sys.num[i][j], float))
                den = np.trim_zeros(np.atleast_1d(np.asarray(sys.den[i][j], float)), "f")
                if num.size > den.size and np.any(num[: num.size - den.size]):
                    raise DataError("the model is improper (numerator degree above denominator degree)")
                n = max(num.size, den.size)
                num = np.pad(num, (n - num.size, 0))[-n:]
                den = np.pad(den, (n - den.size, 0))
                Y[:, i] += signal.lfilter(num, den, U2[:, j])
        return Y
    S = as_ss(sys)
    if U2.shape[1] != S.ninputs:
        raise DataError(f"input has {U2.shape[1]} channels but the model has {S.ninputs} inputs")
    A, B, C, D = (np.asarray(x, float) for x in (S.A, S.B, S.C, S.D))
    N, n = U2.shape[0], A.shape[0]
    Y = U2 @ D.T
    if n == 0:
        return Y
    X0 = np.zeros(n) if x0 is None else as_real_array("x0", x0, atleast_1d=True).ravel()
    if X0.size != n:
        raise DataError(f"x0 must have one value per state ({n}), got {X0.size}")
    if n <= 12 and x0 is None:
        # exact transfer-function filtering per input-output pair
        for j in range(S.ninputs):
            # one ss2tf per input: its rows are those of the per-pair calls (same arithmetic)
            num, den = signal.ss2tf(A, B[:, j:j + 1], C, np.zeros((S.noutputs, 1)))
            for i in range(S.noutputs):
                Y[:, i] += signal.lfilter(np.atleast_1d(num[i]), den, U2[:, j])
        return Y
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e8:
        Vi = np.linalg.inv(V)
        Bm = Vi @ B  # modal inputs
        Cm = C @ V
        drive = U2 @ Bm.T  # (N, n) complex
        # x_k(t+1) = lam_k x_k(t) + drive_k(t): first-order filters, one per mode
        z0 = Vi @ X0
        Xm = np.empty((N, n), complex)
        for k in range(n):  # loop over modes, not samples
            Xm[:, k] = _first_order(lam[k], drive[:, k], z0[k])
        return Y + (Xm @ Cm.T).real
    # ill-conditioned modal basis: plain recursion in blocks of the state (rare)
    X = np.empty((N, n))
    x = X0.copy()
    BU = U2 @ B.T
    for t in range(N):
        X[t] = x
        x = A @ x + BU[t]
    return Y + X @ C.T


def _first_order(lam, drive, x0):
    """x(t+1) = lam x(t) + drive(t), x(0) = x0; returns x(0..N-1)."""
    N = drive.shape[0]
    out = np.empty(N, complex)
    out[0] = x0
    if N > 1:
        out[1:] = signal.lfilter([1.0], [1.0, -lam], drive[:-1], zi=np.array([lam * x0]))[0]
    return out


def _orth(X: FloatArray, thr: float) -> FloatArray:
    if X.shape[1] == 0:
        return X
    U, sv, _ = np.linalg.svd(X, full_matrices=False)
    return U[:, sv > thr]


def _reachable(A: FloatArray, B: FloatArray, tol: float) -> FloatArray:
    """Orthonormal basis of the reachable subspace (block Krylov with re-orthogonalisation)."""
    n = A.shape[0]
    nA = max(float(np.linalg.norm(A, 2)), 1e-300)
    V = _orth(B, tol * max(float(np.linalg.norm(B, 2)), 1e-300))
    W = V
    while V.shape[1] < n and W.shape[1]:  # at most n passes
        X = A @ W
        for _ in range(2):
            X = X - V @ (V.T @ X)
        W = _orth(X, tol * nA)
        V = np.hstack([V, W])
    return V


def minreal_abcd(A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, tol: float = 1e-9
                 ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, int, int]:
    """Minimal realisation of (A, B, C, D) by orthogonal projection on the reachable, then the
    observable subspace; returns (A, B, C, D, order_before, order_after).

    Pure numpy: slycot's staircase routine (behind ``control.minreal``) crashed the process
    (LAPACK "illegal value", then a segmentation fault) on badly scaled realisations.
    """
    A, B, C, D = (np.asarray(x, float) for x in (A, B, C, D))
    n0 = A.shape[0]
    if n0 == 0:
        return A, B, C, D, 0, 0
    V = _reachable(A, B, tol)
    A, B, C = V.T @ A @ V, V.T @ B, C @ V
    if A.shape[0]:
        W = _reachable(A.T, C.T, tol)
        A, B, C = W.T @ A @ W, W.T @ B, C @ W
    return A, B, C, D, n0, A.shape[0]


def minreal(sys: LTIModel, tol: float = MINREAL_TOL) -> tuple[LTIModel, int, int]:
    """Minimal realisation with an explicit relative tolerance; returns (model, order_before, order_after).

    The result is a StateSpace (see :func:`minreal_abcd`).
    """
    tol = as_float("tol", tol, 0.0)
    S = as_ss(sys)
    A, B, C, D, before, after = minreal_abcd(S.A, S.B, S.C, S.D, tol)
    if after == 0:
        A, B, C = np.zeros((0, 0)), np.zeros((0, S.ninputs)), np.zeros((S.noutputs, 0))
    return control.ss(A, B, C, D, S.dt), before, after


@functools.lru_cache(maxsize=1)
def _zgees() -> Any:
    return linalg.get_lapack_funcs(("gees",), (np.zeros((1, 1), complex),))[0]


@functools.lru_cache(maxsize=64)
def _zgees_lwork(n: int) -> int:
    """The optimal workspace zgees reports for order n (what scipy.linalg.schur queries per call)."""
    return int(_zgees()(_no_sort, np.eye(n, dtype=complex), lwork=-1)[-2][0].real)


def _no_sort(x: Any, y: Any = None) -> None:
    return None


def _schur_complex(A: np.ndarray) -> tuple[ComplexArray, ComplexArray]:
    """``scipy.linalg.schur(A, output="complex")`` of a square matrix with n >= 1: the same LAPACK
    call (zgees with the queried optimal workspace, so the same numbers) without the wrapper's
    per-call argument handling and workspace query (half its time on small matrices)."""
    a = np.array(A, complex)                 # a copy: zgees overwrites it
    if not np.isfinite(a).all():
        raise ValueError("array must not contain infs or NaNs")
    T, _, _, Z, _, info = _zgees()(_no_sort, a, lwork=_zgees_lwork(a.shape[0]), overwrite_a=True, sort_t=0)
    if info < 0:
        raise ValueError(f"illegal value in {-info}-th argument of internal gees")
    if info > 0:
        raise np.linalg.LinAlgError("Schur form not found. Possibly ill-conditioned.")
    return T, Z


def resolvent_response(A: ArrayLike, B: ArrayLike, C: ArrayLike, D: ArrayLike, xi: ArrayLike) -> ComplexArray:
    """``C (xi I - A)^-1 B + D`` at every point of ``xi``; shape (p, m, K).

    A complex Schur form ``A = Z T Z^H`` (backward stable) turns every solve into a triangular
    one, done by back substitution vectorised over all points: O(n^2 m K) work, no eigenvector
    cancellation (accurate for wide bands and lightly damped modes), little memory.
    """
    A, B, C, D = (np.asarray(x) for x in (A, B, C, D))
    xi = np.atleast_1d(np.asarray(xi, complex))
    n = A.shape[0]
    if n == 0:
        return np.repeat(np.asarray(D, complex)[:, :, None], xi.size, axis=2)
    if A.ndim != 2 or A.shape[1] != n:
        raise ValueError("expected square matrix")
    T, Z = _schur_complex(A)
    W = Z.conj().T @ B.astype(complex)  # (n, m)
    m, K = W.shape[1], xi.size
    X = np.empty((n, m * K), complex)  # row i: state i at every (input, point)
    Wr, den = (np.repeat(W, K, axis=1), np.tile(xi, m)) if m > 1 else (W, xi)
    Dg = den[None, :] - T.diagonal()[:, None]   # xi - t_ii of every state, in one call
    for i in range(n - 1, -1, -1):  # loop over states, each step vectorised over the points
        r = T[i, i + 1:] @ X[i + 1:]
        r += Wr[i]
        np.divide(r, Dg[i], out=X[i])
    G = (C.astype(complex) @ Z) @ X  # (p, m K)
    return G.reshape(-1, m, K) + np.asarray(D, complex)[:, :, None]


def freqresp(sys: LTIModel, omega: ArrayLike) -> ComplexArray:
    """Complex frequency response of an LTI model, shape (p, m, K), at ``omega`` (rad/s)."""
    omega = as_real_array("omega", omega, ndim=1, min_len=1, atleast_1d=True)
    S = as_ss(sys)
    s = np.exp(1j * omega * dt_of(S)) if is_discrete(S) else 1j * omega
    return resolvent_response(S.A, S.B, S.C, S.D, s)


# the model of FREQID's modal parameters (engines.freqid.uncertainty) is built in the core:
# engines.estimate.uncertainty.model_of rebuilds FREQID estimates too
def _modal_abcd(spec, theta):
    nr, npair = spec["n_real"], spec["n_pairs"]
    n = nr + 2 * npair
    A = np.zeros((n, n))
    A[np.arange(nr), np.arange(nr)] = theta[:nr]
    sg, om = theta[nr:nr + 2 * npair:2], theta[nr + 1:nr + 2 * npair:2]
    j = nr + 2 * np.arange(npair)
    A[j, j], A[j + 1, j + 1], A[j, j + 1], A[j + 1, j] = sg, sg, om, -om
    B = np.zeros((n, 1))
    B[:nr, 0] = 1.0
    B[j, 0] = 1.0
    o = nr + 2 * npair
    return A, B, theta[o:o + n][None, :], theta[o + n:o + n + 1][None, :]


def modal_model(spec: dict[str, Any], theta: ArrayLike) -> LTIModel:
    """The SISO state-space model of modal parameters ``theta`` (layout of
    :func:`engines.freqid.uncertainty.modal_parametrisation`, which re-exports this function).

    Parameters
    ----------
    spec : dict
        From :func:`engines.freqid.uncertainty.modal_parametrisation` (``n_real``, ``n_pairs``, ``dt``).
    theta : array_like
        ``n_real + 2 n_pairs`` poles, as many ``C`` entries as states, ``D``.

    Returns
    -------
    control.StateSpace
    """
    if not isinstance(spec, dict) or not {"n_real", "n_pairs", "dt"} <= set(spec):
        raise DataError("spec must be the dict of modal_parametrisation (n_real, n_pairs, dt)")
    n = as_int("spec['n_real']", spec["n_real"], 0, 10_000) + 2 * as_int("spec['n_pairs']", spec["n_pairs"], 0, 5_000)
    theta = as_real_array("theta", theta, ndim=1)
    if theta.size != 2 * n + 1:
        raise DataError(f"theta must have {2 * n + 1} entries (poles, C, D) for this spec, got {theta.size}")
    if not np.all(np.isfinite(theta)):
        raise DataError("theta contains NaN or inf")
    A, B, C, D = _modal_abcd(spec, theta)
    return control.ss(A, B, C, D, spec["dt"])
