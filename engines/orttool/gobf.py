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

import control
import numpy as np
from scipy import linalg, signal

from .. import reduce as _reduce
from ..checks import as_callable, as_choice, as_float, as_int, as_real_array
from ..data import DataError, TimeData
from ..estimate.structures import Estimate, nrmse_fit
from ..lti import freqresp
from collections.abc import Sequence
from typing import Any
from ..types import ArrayLike, Progress
from .bases import (MAX_POLE_RADIUS, _admissible_n, _cascade, _decay_length, _pair_up, _secs_for,
                    _section, _simulate, _simulate_decaying, _siso, arx_poles, basis,
                    basis_impulse_responses, basis_poles, inner, kautz, laguerre, stabilize_poles)

__all__ = [
    "basis", "inner", "laguerre", "kautz", "basis_poles", "arx_poles", "stabilize_poles", "fit",
    "initial_condition_test", "max_functions", "iterate", "frequency_uncertainty",
    "magnitude_bounds", "basis_impulse_responses",
]

#: default limits of the initial-condition projection test (ALGORITHMS §4.5, proposal)
IC_RANGE = (0.05, 0.95)
#: default relative singular-value threshold for initial-condition directions (ALGORITHMS §4.5)
IC_SV_TOL = 1e-3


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
    # long: checks, regressors, initial conditions, covariance: in order, shared data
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
