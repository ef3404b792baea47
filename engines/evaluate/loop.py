"""The closed-loop evaluation views of CLOSID (ALGORITHMS §2.9), as data.

Loop: plant model G, controller C, ``y = G u + v``, ``u = r1 + C (r2 - y)``:

1. :func:`four_transfers` -- ``T`` (r2->y), ``GS`` (r1->y), ``CS`` (r2->u), ``S`` (r1->u),
2. :func:`closed_loop_poles` (and :func:`loop_is_stable`),
3. :func:`simulate_loop` -- noise-free simulation from the recorded r1, r2,
4. :func:`correlation_test` -- reference vs. simulation errors with a confidence band,
5. :func:`step_responses` of the four transfers (length: :func:`response_length`).

Views 6 and 7 (Bode, poles and zeros) are in :mod:`engines.evaluate.responses`, the multivariable
matrices in :mod:`engines.evaluate.loop_mimo`. Also here: :func:`signal_spectra` of a data set and
the two-degree-of-freedom RST loop (:func:`is_rst`, :func:`rst_responses`).

All closed-loop quantities come from one state-space interconnection (:func:`engines.lti.loop_ss`),
never from transfer-function algebra (pitfalls 7, 47, 48): hidden modes are kept and unstable plants
or controllers are handled.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from scipy import signal, stats

from ..checks import as_choice, as_float, as_int, as_real_array
from ..data import DataError, TimeData
from ..lti import (as_ss, check_lti, dt_of, is_stable, loop_ss, lsim, minreal, q_coeffs, stable_poles, tf_q,
                  unstable_poles)
from ..correlation import xcov
from ..poly import roots
from ..types import ArrayLike, ComplexArray, LTIModel
from .common import MAX_RESPONSE_SAMPLES, _eig, _loop_args, _model, _require_stable, _sub
from .results import CorrelationTest, LoopSimulation, StepResponses

__all__ = [
    "four_transfers", "closed_loop_poles", "loop_is_stable", "signal_spectra", "simulate_loop", "correlation_test",
    "step_responses", "response_length", "rst_responses", "RSTResponses", "is_rst",
]


# --------------------------------------------------------------------------------------------
# 1. four closed-loop transfers, 2. closed-loop poles
# --------------------------------------------------------------------------------------------
def four_transfers(plant: LTIModel, controller: LTIModel, minimal: bool = False,
                   tol: float | None = None) -> dict[str, LTIModel]:
    """The four closed-loop transfers ``T(G, C)`` of ALGORITHMS §1.1, as state-space models.

    Parameters
    ----------
    plant : control.LTI or Estimate
        Plant model G (p x m), discrete time (or continuous time, e.g. a FREQID fit).
    controller : control.LTI
        Controller C (m x p), in the same time domain with the same sampling time.
    minimal : bool
        Return minimal realisations (:func:`engines.lti.minreal`); by default every block keeps
        the full interconnection state (order(G) + order(C)), hidden modes included.
    tol : float, optional
        Relative tolerance of the minimal realisation.

    Returns
    -------
    dict
        ``"T"``: r2 -> y, ``G C (1 + C G)^-1``; ``"GS"``: r1 -> y, ``G (1 + C G)^-1``;
        ``"CS"``: r2 -> u, ``(1 + C G)^-1 C``; ``"S"``: r1 -> u, ``(1 + C G)^-1``.

    Examples
    --------
    >>> G = control.tf([0, 0.5], [1, -0.9], 1.0)
    >>> C = control.tf([0.4], [1], 1.0)
    >>> tr = four_transfers(G, C)
    >>> round(float(tr["S"](1.0).real), 6)                  # 1 / (1 + 0.4 * 5)
    0.333333
    """
    plant, controller = _loop_args(plant, controller, discrete=None)
    L = loop_ss(plant, controller)
    p, m = plant.noutputs, plant.ninputs
    y, u = list(range(p)), list(range(p, p + m))
    r2, r1 = list(range(p)), list(range(p, p + m))
    out = {"T": _sub(L, y, r2), "GS": _sub(L, y, r1), "CS": _sub(L, u, r2), "S": _sub(L, u, r1)}
    if minimal:
        kw = {} if tol is None else {"tol": as_float("tol", tol, 0.0, strict_min=True)}
        out = {k: minreal(v, **kw)[0] for k, v in out.items()}
    return out


def closed_loop_poles(plant: LTIModel, controller: LTIModel) -> ComplexArray:
    """Poles of the closed loop: eigenvalues of the interconnection's state matrix.

    Hidden (cancelled) modes are kept, so an unstable pole-zero cancellation between plant and
    controller shows up as an unstable closed-loop pole (ALGORITHMS §2.9 view 2). For SISO
    ``G = B/A``, ``C = n_c/d_c`` they are the roots of ``A d_c + B n_c``. Discrete or continuous
    time (plant and controller in the same domain).

    Returns
    -------
    ndarray of complex, sorted by decreasing modulus.

    Examples
    --------
    >>> G = control.tf([0, 0.5], [1, -0.9], 1.0)
    >>> np.round(closed_loop_poles(G, control.tf([0.4], [1], 1.0)).real, 6).tolist()
    [0.7]
    """
    plant, controller = _loop_args(plant, controller, discrete=None)
    lam = _eig(loop_ss(plant, controller).A)
    return lam[np.argsort(-np.abs(lam), kind="stable")]


def loop_is_stable(plant: LTIModel, controller: LTIModel) -> bool:
    """Whether the interconnection of plant and controller is internally stable (hidden modes
    kept): ``engines.lti.is_stable`` of the loop, the one stability test of the engines.

    Examples
    --------
    >>> G = control.tf([0, 0.5], [1, -0.9], 1.0)
    >>> loop_is_stable(G, control.tf([0.4], [1], 1.0)), loop_is_stable(G, control.tf([5.0], [1], 1.0))
    (True, False)
    """
    plant, controller = _loop_args(plant, controller)
    return bool(is_stable(loop_ss(plant, controller)))


def signal_spectra(data: TimeData, nperseg: int = 256) -> dict[str, Any]:
    """Welch power spectral densities of every signal of a data set (the data views' spectra).

    Returns
    -------
    dict
        signal name (``"u"``, ``"y"``, ``"r1"``, ``"r2"``) -> ``(omega, Phi)``: ``omega`` in rad/s
        (0 excluded), ``Phi`` (K, channels) one-sided densities per rad/s.

    Examples
    --------
    >>> d = TimeData(np.random.default_rng(0).standard_normal(4096), np.zeros(4096), Ts=0.5)
    >>> w, P = signal_spectra(d)["u"]
    >>> round(float(w[-1]), 4), 0.8 < float(P.mean()) * 2 * np.pi / (2 * 0.5) < 1.2  # white: sigma^2 Ts / pi
    (6.2832, True)
    """
    from scipy import signal as sps

    if not isinstance(data, TimeData):
        raise DataError(f"data must be an engines.data.TimeData, got {type(data).__name__}")
    nperseg = as_int("nperseg", nperseg, 8, 1 << 20)
    out = {}
    for nm, sig in data.signals().items():
        x = np.asarray(sig, float).reshape(data.N, -1)
        f, P = sps.welch(x, fs=1.0 / data.Ts, nperseg=min(nperseg, data.N), axis=0)
        out[nm] = (2 * np.pi * f[1:], P[1:] / (2 * np.pi))
    return out


# --------------------------------------------------------------------------------------------
# 3. simulation, 4. correlation test
# --------------------------------------------------------------------------------------------
def _data_arg(data, plant):
    if not isinstance(data, TimeData):
        raise DataError(f"data must be an engines.data.TimeData, got {type(data).__name__}")
    if data.r1 is None and data.r2 is None:
        raise DataError(f"data {data.name!r} has neither r1 nor r2; the loop views need the recorded references")
    if data.nu != plant.ninputs or data.ny != plant.noutputs:
        raise DataError(f"data {data.name!r} has {data.nu} input(s) and {data.ny} output(s) but the plant is "
                        f"{plant.noutputs}x{plant.ninputs}")
    return data


def simulate_loop(plant: LTIModel, controller: LTIModel, data: TimeData,
                  allow_unstable: bool = False) -> LoopSimulation:
    """Noise-free simulation of the loop driven by the recorded references (CLOSID view 3).

    ``y_hat = G S r``, ``u_hat = S r`` with ``S = (1 + C G)^-1``, ``r = r1 + C r2``, computed by
    simulating the interconnection with inputs ``r2``, ``r1`` (never forming ``C r2``).

    Parameters
    ----------
    plant : control.LTI or Estimate
        Plant model, discrete time with the data's Ts.
    controller : control.LTI
    data : TimeData
        With r1 and/or r2.
    allow_unstable : bool
        Simulate an unstable closed loop anyway (otherwise DataError).

    Returns
    -------
    LoopSimulation
        ``t, y_hat, u_hat`` plus the measured ``y, u``; unpacks as ``y_hat, u_hat``.
    """
    if not isinstance(data, TimeData):
        raise DataError(f"data must be an engines.data.TimeData, got {type(data).__name__}")
    plant, controller = _loop_args(plant, controller, Ts=data.Ts)
    _data_arg(data, plant)
    L = loop_ss(plant, controller)
    if not allow_unstable:
        _require_stable(L)
    N, p, m = data.N, plant.noutputs, plant.ninputs
    r2 = np.zeros((N, p)) if data.r2 is None else data.r2.reshape(N, p)
    r1 = np.zeros((N, m)) if data.r1 is None else data.r1.reshape(N, m)
    Y = lsim(L, np.hstack([r2, r1]))
    if not np.all(np.isfinite(Y)):
        raise DataError("the loop simulation diverged to inf/NaN")
    return LoopSimulation(data.t, Y[:, :p].reshape(data.y.shape), Y[:, p:].reshape(data.u.shape), data.y, data.u)


def _split_unstable(a):
    """a(q^-1) = d_u(q^-1) d_s(q^-1), monic factors with the roots |z| >= 1 in d_u."""
    at = np.trim_zeros(np.asarray(a, float), "b")
    lam = roots(at)
    unst = ~stable_poles(lam, discrete=True)
    du = np.real(np.poly(lam[unst])) if unst.any() else np.ones(1)
    ds = np.real(np.poly(lam[~unst])) * at[0] if (~unst).any() else at[:1].copy()
    return du, ds


def _xcov(a, b, M):
    """1/N sum_t a(t + tau) b(t), tau = -M..M (means already removed): :func:`engines.correlation.xcov`."""
    return xcov(a, b, M)


def _corr_args(plant, controller, data, maxlag, confidence, siso):
    """Shared argument checks of the correlation tests: (plant, controller, N, M, confidence)."""
    if not isinstance(data, TimeData):
        raise DataError(f"data must be an engines.data.TimeData, got {type(data).__name__}")
    plant, controller = _loop_args(plant, controller, Ts=data.Ts)
    if siso and not (plant.ninputs == plant.noutputs == 1):
        raise DataError(f"correlation_test handles SISO loops (as CLOSID's view), got a {plant.noutputs}x"
                        f"{plant.ninputs} plant; use correlation_matrix for multivariable loops")
    _data_arg(data, plant)
    N = data.N
    M = as_int("maxlag", maxlag, 1, max(1, N // 2))
    conf = as_float("confidence", confidence, 0.0, 1.0)
    if not 0 < conf < 1:
        raise DataError(f"confidence must lie strictly between 0 and 1, got {conf}")
    return plant, controller, N, M, conf


def correlation_test(plant: LTIModel, controller: LTIModel, data: TimeData, maxlag: int = 25,
                     confidence: float = 0.99, reference: str = "auto") -> CorrelationTest:
    """Correlation between the reference and the simulation errors (CLOSID view 4).

    With ``y_hat, u_hat`` from :func:`simulate_loop`, computes the cross-covariances
    ``R_yr(tau)``, ``R_ur(tau)`` of ``eps_y = y - y_hat`` and ``eps_u = u - u_hat`` with the
    reference, ``tau = -M..M``, after mean removal, and the band ``+- z sqrt(P/N)`` with
    ``P = sum_{k=-M}^{M} R_eps(k) R_r(k)`` (ALGORITHMS §2.9, pitfall 15: the errors are coloured,
    ``S v``, so the white-noise band would be wrong). For a correct model the errors are ``S0 v``
    and ``-C S0 v``, uncorrelated with the reference; a wrong model leaves reference information in
    them.

    Reference signal (``reference="auto"``): ``r = r1 + C r2`` requires filtering ``r2`` through
    ``C``, which diverges (or, for an integrator, drifts) when ``C`` is unstable (pitfall 7). Write
    ``C = n_c / (D_u D_s)`` with ``D_u`` the monic polynomial of the controller poles with
    ``|z| >= 1`` and ``D_s`` the stable rest. The test then uses

        ``r_f = D_u(q^-1) r = D_u r1 + (n_c / D_s) r2``,

    exact (no approximation, no unstable filter: an FIR filter on r1 and a stable filter on r2).
    For a stable controller ``D_u = 1`` and ``r_f = r``; for an integrating controller ``D_u`` is
    the difference ``1 - q^-1``. Since ``D_u`` depends on the controller only, an error that is
    independent of ``r`` is independent of ``r_f``: the test keeps its meaning. The used choice is
    reported in ``CorrelationTest.reference``. ``reference="r"`` forces ``r1 + C r2`` (filtered
    through ``C`` as it is), ``"u_hat"`` uses the model's noise-free input ``S r`` instead.

    Parameters
    ----------
    plant : control.LTI or Estimate
        SISO discrete-time plant model.
    controller : control.LTI
        SISO discrete-time controller.
    data : TimeData
        Measured u, y with r1 and/or r2.
    maxlag : int
        M, the largest lag (1 .. N/2).
    confidence : float
        Two-sided confidence level of the band, in (0, 1).
    reference : {"auto", "r", "u_hat"}

    Returns
    -------
    CorrelationTest
    """
    plant, controller, N, M, conf = _corr_args(plant, controller, data, maxlag, confidence, siso=True)
    reference = as_choice("reference", reference, ("auto", "r", "u_hat"))
    sim = simulate_loop(plant, controller, data)
    ey = data.y - sim.y_hat
    eu = data.u - sim.u_hat
    r1 = np.zeros(N) if data.r1 is None else data.r1
    used = "r"
    if reference == "u_hat":
        rr, used = sim.u_hat.copy(), "u_hat"
    elif data.r2 is None or not np.any(data.r2):
        rr = r1.copy()
    else:
        nc, dc = q_coeffs(controller)
        du, ds = _split_unstable(dc)
        if reference == "r" or du.size == 1:
            rr = r1 + signal.lfilter(nc, dc, data.r2)
        else:
            # r_f = D_u r1 + (n_c / D_s) r2: FIR on r1, stable filter on r2
            rr = signal.lfilter(du, [1.0], r1) + signal.lfilter(nc, ds, data.r2)
            used = "Du r"
    if not np.all(np.isfinite(rr)):
        raise DataError("the reference r1 + C r2 overflowed (unstable controller); use reference='auto'")
    rr = rr - rr.mean()
    ey = ey - ey.mean()
    eu = eu - eu.mean()
    lags = np.arange(-M, M + 1)
    Ryr = _xcov(ey, rr, M)
    Rur = _xcov(eu, rr, M)
    Rrr = _xcov(rr, rr, M)
    Ryy = _xcov(ey, ey, M)
    Ruu = _xcov(eu, eu, M)
    z = float(stats.norm.ppf(0.5 + conf / 2))
    Py = max(float(np.sum(Ryy * Rrr)), 0.0)
    Pu = max(float(np.sum(Ruu * Rrr)), 0.0)
    by, bu = z * np.sqrt(Py / N), z * np.sqrt(Pu / N)

    def _rho(R, Ree):
        d = np.sqrt(Ree[M] * Rrr[M])
        return R / d if d > 0 else np.zeros_like(R)

    return CorrelationTest(lags, Ryr, Rur, by, bu, _rho(Ryr, Ryy), _rho(Rur, Ruu), conf, used, N, rr)


# --------------------------------------------------------------------------------------------
# 5. step responses
# --------------------------------------------------------------------------------------------
def response_length(sys: LTIModel, lo: int = 20, hi: int = 2000) -> int:
    """Samples for a step or impulse response to settle: five time constants of the slowest stable
    pole (``5 / -ln|p|``), clipped to ``[lo, hi]``; 200 when no pole decays.

    Examples
    --------
    >>> response_length(control.tf([1], [1, -0.9], 1.0))      # 5 / -ln 0.9 = 47.5
    47
    """
    check_lti("sys", sys, siso=False, discrete=True)
    lo = as_int("lo", lo, 1, MAX_RESPONSE_SAMPLES)
    hi = as_int("hi", hi, lo, MAX_RESPONSE_SAMPLES)
    ss = as_ss(sys)
    p = np.abs(_eig(np.asarray(ss.A, float))) if ss.nstates else np.zeros(0)
    decaying = p[(p > 0) & (p < 1)]
    if decaying.size == 0:
        return int(np.clip(200, lo, hi))
    return int(np.clip(5 * (-1 / np.log(decaying.max())), lo, hi))


def step_responses(plant: LTIModel, controller: LTIModel, n: int | None = 100,
                   allow_unstable: bool = False) -> StepResponses:
    """Step responses of the four closed-loop transfers over ``n`` samples (CLOSID view 5);
    ``n=None``: :func:`response_length` of the loop.

    Computed by simulating the interconnection with a unit step on r2 (for T, CS) or r1 (for GS, S)
    from zero state.

    Returns
    -------
    StepResponses
        ``t`` (seconds) and ``T, GS, CS, S``: shape (n,) SISO, else (n, outputs, inputs).

    Examples
    --------
    >>> G = control.tf([0, 0.5], [1, -0.9], 1.0)
    >>> s = step_responses(G, control.tf([0.4], [1], 1.0), 3)
    >>> np.round(s.T, 3).tolist()
    [0.0, 0.2, 0.34]
    """
    plant, controller = _loop_args(plant, controller)
    L = loop_ss(plant, controller)
    n = response_length(L) if n is None else as_int("n", n, 1, MAX_RESPONSE_SAMPLES)
    if not allow_unstable:
        _require_stable(L)
    p, m = plant.noutputs, plant.ninputs
    nin = p + m
    Y = np.empty((n, p + m, nin))
    for j in range(nin):  # one simulation per input channel
        U = np.zeros((n, nin))
        U[:, j] = 1.0
        Y[:, :, j] = lsim(L, U)
    if not np.all(np.isfinite(Y)):
        raise DataError("the step responses diverged to inf/NaN (unstable closed loop); reduce n")
    blocks = {"T": Y[:, :p, :p], "GS": Y[:, :p, p:], "CS": Y[:, p:, :p], "S": Y[:, p:, p:]}
    if p == 1 and m == 1:
        blocks = {k: v[:, 0, 0] for k, v in blocks.items()}
    return StepResponses(np.arange(n) * dt_of(plant), **blocks)


# --------------------------------------------------------------------------------------------
# RST controllers: the two-degree-of-freedom loop
# --------------------------------------------------------------------------------------------
def is_rst(controller: Any) -> bool:
    """Whether ``controller`` is an RST controller (has polynomials ``R``, ``S``, ``T``)."""
    return all(hasattr(controller, k) for k in ("R", "S", "T")) and not isinstance(controller, control.LTI)


@dataclass
class RSTResponses:
    """The loop of an RST controller ``R u = T r - S y`` around a SISO plant ``B/A``.

    ``ry`` and ``ru`` are the step responses of the reference transfers ``B T / (A R + B S)``
    (r -> y) and ``A T / (A R + B S)`` (r -> u) over ``t``; ``feedback`` holds the four transfers
    of the feedback part ``C = S/R`` (:class:`StepResponses`); ``poles`` are the roots of
    ``A R + B S``; with ``omega`` given, ``magnitude_ry`` and ``magnitude_ru`` are ``|.|`` there.
    """

    t: np.ndarray
    ry: np.ndarray
    ru: np.ndarray
    poles: np.ndarray
    feedback: StepResponses
    omega: np.ndarray | None = None
    magnitude_ry: np.ndarray | None = None
    magnitude_ru: np.ndarray | None = None


def _qpoly_at(p, zinv):
    # sum p_k z^-k at every point at once (Horner in z^-1)
    return np.polyval(np.asarray(p, float)[::-1], zinv)


def rst_responses(plant: LTIModel, controller: Any, n: int | None = None, omega: ArrayLike | None = None,
                  allow_unstable: bool = False) -> RSTResponses:
    """Step and frequency responses of the two-degree-of-freedom RST loop ([HVB] eq. 1).

    Parameters
    ----------
    plant : control.LTI or Estimate
        Discrete-time SISO plant model ``B/A``.
    controller : RST
        Any object with polynomials ``R`` (monic), ``S``, ``T`` in q^-1 (``engines.robust.RST``);
        the loop is ``R u = T r - S y``.
    n : int, optional
        Number of samples; default :func:`response_length` of the feedback loop (as
        :func:`step_responses`, so that both share one time axis).
    omega : array_like, optional
        Frequencies (rad/s) for the magnitudes of the reference transfers.
    allow_unstable : bool
        Compute the responses of an unstable loop anyway.

    Returns
    -------
    RSTResponses

    Examples
    --------
    >>> from engines.robust import RST
    >>> G = control.tf([0, 0.5], [1, -0.9], 1.0)
    >>> r = rst_responses(G, RST([1.0], [0.4], [0.2]), n=3)
    >>> np.round(r.ry, 3).tolist()                        # B T / (A R + B S) = 0.1 q^-1 / (1 - 0.7 q^-1)
    [0.0, 0.1, 0.17]
    """
    if not is_rst(controller):
        raise DataError(f"controller must be an RST controller (polynomials R, S, T), got {type(controller).__name__}")
    plant = _model("plant", plant, discrete=True, siso=True)
    Ts = dt_of(plant)
    R, S, T = (np.atleast_1d(np.asarray(getattr(controller, k), float)) for k in ("R", "S", "T"))
    if R.ndim != 1 or S.ndim != 1 or T.ndim != 1 or R[0] == 0:
        raise DataError("controller: R, S, T must be 1-D polynomials in q^-1 with R[0] != 0")
    fb = step_responses(plant, tf_q(S, R, Ts), n=n, allow_unstable=True)
    B, A = q_coeffs(plant)
    Ac = np.polyadd(np.convolve(A, R)[::-1], np.convolve(B, S)[::-1])[::-1]
    Ac = np.trim_zeros(Ac, "b")
    poles = roots(Ac) if Ac.size > 1 else np.zeros(0, complex)
    bad = unstable_poles(poles)
    if bad.size and not allow_unstable:
        raise DataError(f"the RST loop is unstable: roots {', '.join(f'{z:.4g}' for z in bad)} of A R + B S have "
                        "|z| >= 1; its responses diverge (pass allow_unstable=True to compute them anyway)")
    step = np.ones(fb.t.size)
    ry = signal.lfilter(np.convolve(B, T), Ac, step)
    ru = signal.lfilter(np.convolve(A, T), Ac, step)
    out = RSTResponses(fb.t, ry, ru, poles, fb)
    if omega is not None:
        w = as_real_array("omega", omega, ndim=1)
        zinv = np.exp(-1j * w * Ts)
        den = _qpoly_at(Ac, zinv)
        out.omega = w
        out.magnitude_ry = np.abs(_qpoly_at(np.convolve(B, T), zinv) / den)
        out.magnitude_ru = np.abs(_qpoly_at(np.convolve(A, T), zinv) / den)
    return out
