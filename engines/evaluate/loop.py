"""Model evaluation as data: the seven CLOSID views (ALGORITHMS §2.9) and the FREQID / ORTTOOL views.

Nothing here plots. Every function returns arrays, python-control objects or a small dataclass with
clearly named fields, for the app's plotly views, notebooks and tests.

Closed-loop views (plant model G, controller C, loop ``y = G u + v``, ``u = r1 + C (r2 - y)``):

1. :func:`four_transfers` -- ``T`` (r2->y), ``GS`` (r1->y), ``CS`` (r2->u), ``S`` (r1->u),
2. :func:`closed_loop_poles`,
3. :func:`simulate_loop` -- noise-free simulation from the recorded r1, r2,
4. :func:`correlation_test` -- reference vs. simulation errors with a confidence band,
5. :func:`step_responses` of the four transfers,
6. :func:`bode` / :func:`frequency_response` of plant models,
7. :func:`poles_zeros`.

Generic views: :func:`impulse_response`, :func:`prediction_error`.

All closed-loop quantities come from one state-space interconnection (:func:`engines.lti.loop_ss`),
never from transfer-function algebra (pitfalls 7, 47, 48): hidden modes are kept and unstable plants
or controllers are handled.

Models may be given as python-control objects or as :class:`engines.estimate.Estimate` (its
``model`` is used).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
from scipy import linalg, signal, stats

from ..checks import as_choice, as_float, as_int, as_real_array
from ..data import DataError, FreqData, TimeData
from ..lti import (as_ss, check_lti, dt_of, freqresp, is_discrete, is_stable, is_stable_discrete, loop_ss, lsim, minreal,
                  q_coeffs, stable_poles, tf_q, unstable_poles)
# the default grid and the pole / zero numerics live in the core (engines.estimate uses them too)
from ..lti import DECADES, N_OMEGA, default_omega, poles_and_zeros, ss_without_dummy_state as _ss
from ..correlation import xcov
from ..poly import roots
from ..types import ArrayLike, ComplexArray, FloatArray, LTIModel

__all__ = [
    "four_transfers", "closed_loop_poles", "loop_is_stable", "signal_spectra", "simulate_loop", "correlation_test", "step_responses", "response_length",
    "bode", "frequency_response", "poles_zeros", "impulse_response", "prediction_error",
    "default_omega", "frequency_grid", "LoopSimulation", "CorrelationTest", "StepResponses", "Bode",
    "FrequencyResponse", "PoleZero", "ImpulseResponse", "PredictionError",
    "loop_magnitudes", "correlation_matrix", "LoopMagnitudes", "CorrelationMatrix",
    "rst_responses", "RSTResponses", "is_rst",
]

#: longest step / impulse response computed (time and memory bound)
MAX_RESPONSE_SAMPLES = 1_000_000


# --------------------------------------------------------------------------------------------
# result types
# --------------------------------------------------------------------------------------------
@dataclass
class LoopSimulation:
    """Noise-free loop simulation (CLOSID view 3); unpacks as ``y_hat, u_hat = sim``."""

    t: np.ndarray
    y_hat: np.ndarray
    u_hat: np.ndarray
    y: np.ndarray
    u: np.ndarray

    def __iter__(self):
        return iter((self.y_hat, self.u_hat))


@dataclass
class CorrelationTest:
    """Cross-covariances of the reference with the simulation errors (CLOSID view 4).

    Attributes
    ----------
    lags : ndarray of int, shape (2M+1,)
        ``-M .. M``.
    R_yr, R_ur : ndarray, shape (2M+1,)
        ``R(tau) = 1/N sum_t eps(t + tau) r(t)`` for ``eps = y - y_hat`` and ``eps = u - u_hat``.
    bound_yr, bound_ur : float
        Half-width of the confidence band ``z sqrt(P / N)``, ``P = sum_k R_eps(k) R_r(k)``.
    rho_yr, rho_ur : ndarray
        Normalised versions ``R / sqrt(R_eps(0) R_r(0))``.
    confidence : float
    reference : str
        Which reference signal was used: ``"r"`` (``r1 + C r2``), ``"Du r"`` (``D_u(q^-1) r``, see
        :func:`correlation_test`) or ``"u_hat"``.
    N : int
    """

    lags: np.ndarray
    R_yr: np.ndarray
    R_ur: np.ndarray
    bound_yr: float
    bound_ur: float
    rho_yr: np.ndarray
    rho_ur: np.ndarray
    confidence: float
    reference: str
    N: int
    r: np.ndarray | None = field(repr=False, default=None)

    @property
    def bound(self) -> tuple[float, float]:
        """(bound_yr, bound_ur)."""
        return self.bound_yr, self.bound_ur

    @property
    def outside_yr(self) -> float:
        """Fraction of lags where ``|R_yr|`` exceeds its bound."""
        return float(np.mean(np.abs(self.R_yr) > self.bound_yr))

    @property
    def outside_ur(self) -> float:
        """Fraction of lags where ``|R_ur|`` exceeds its bound."""
        return float(np.mean(np.abs(self.R_ur) > self.bound_ur))


@dataclass
class StepResponses:
    """Step responses of the four closed-loop transfers (CLOSID view 5).

    Each of ``T``, ``GS``, ``CS``, ``S`` has shape (n,) for a SISO loop, else (n, outputs, inputs).
    """

    t: np.ndarray
    T: np.ndarray
    GS: np.ndarray
    CS: np.ndarray
    S: np.ndarray

    def as_dict(self) -> dict[str, np.ndarray]:
        return {"T": self.T, "GS": self.GS, "CS": self.CS, "S": self.S}


@dataclass
class FrequencyResponse:
    """Complex frequency response of one model: ``H`` shape (K,) SISO or (p, m, K)."""

    name: str
    omega: np.ndarray
    H: np.ndarray
    Ts: float


@dataclass
class Bode:
    """Bode data of one model: ``magnitude`` (absolute) and ``phase`` (degrees, unwrapped along
    frequency), shape (K,) SISO or (p, m, K)."""

    name: str
    omega: np.ndarray
    magnitude: np.ndarray
    phase: np.ndarray
    Ts: float

    @property
    def magnitude_db(self) -> np.ndarray:
        with np.errstate(divide="ignore"):
            return 20 * np.log10(self.magnitude)


@dataclass
class PoleZero:
    """Poles (eigenvalues of the state matrix, hidden modes kept) and zeros of a model."""

    poles: np.ndarray
    zeros: np.ndarray
    Ts: float

    @property
    def is_stable(self) -> bool:
        if self.poles.size == 0:
            return True
        return bool(np.all(stable_poles(self.poles, discrete=self.Ts > 0)))


@dataclass
class ImpulseResponse:
    """Impulse response ``h`` (shape (n,) SISO or (n, p, m)) at times ``t``."""

    t: np.ndarray
    h: np.ndarray


@dataclass
class PredictionError:
    """One-step-ahead prediction (or simulation, without noise model) of the output.

    ``e = y - y_hat``; ``loss`` = mean of ``e**2`` (per output for MIMO); ``fit`` = NRMSE (%).
    """

    e: np.ndarray
    y_hat: np.ndarray
    loss: float | np.ndarray
    fit: float | np.ndarray
    kind: str


# --------------------------------------------------------------------------------------------
# argument helpers
# --------------------------------------------------------------------------------------------
def _model(name, model, Ts=None, discrete=None, siso=False):
    """Unwrap an Estimate and validate an LTI model."""
    if hasattr(model, "model") and hasattr(model, "method"):  # engines.estimate.Estimate
        model = model.model
    return check_lti(name, model, Ts=Ts, discrete=discrete, siso=siso)


def _loop_args(plant, controller, Ts=None, discrete=True):
    """Validate a plant/controller pair (``discrete=None``: continuous time accepted as well, both
    in the same domain)."""
    plant = _model("plant", plant, Ts=Ts, discrete=discrete)
    cont = dt_of(plant) == 0
    controller = _model("controller", controller, Ts=None if (cont or plant.dt is True) else dt_of(plant),
                        discrete=not cont)
    p, m = plant.noutputs, plant.ninputs
    if controller.ninputs != p or controller.noutputs != m:
        raise DataError(f"controller must be {m}x{p} for a {p}x{m} plant, got {controller.noutputs}x{controller.ninputs}")
    return _ss(plant), _ss(controller)


def _eig(A):
    A = np.asarray(A, float)
    return np.linalg.eigvals(A) if A.size else np.zeros(0, complex)


def _require_stable(L, what="closed loop"):
    lam = _eig(L.A)
    bad = unstable_poles(lam)
    if bad.size:
        raise DataError(f"the {what} is unstable: poles {', '.join(f'{z:.4g}' for z in bad)} have |z| >= 1; "
                        "its responses diverge (pass allow_unstable=True to compute them anyway)")


def _sub(L, rows, cols):
    return control.ss(L.A, np.asarray(L.B)[:, cols], np.asarray(L.C)[rows, :], np.asarray(L.D)[np.ix_(rows, cols)], L.dt)


def _name(model, i):
    if hasattr(model, "model") and hasattr(model, "method"):
        nm = model.method + (f" ({model.data_name})" if getattr(model, "data_name", "") else "")
        return nm
    nm = getattr(model, "name", None)
    return nm if isinstance(nm, str) and nm else f"model {i + 1}"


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


# --------------------------------------------------------------------------------------------
# 6. frequency responses, 7. poles and zeros
# --------------------------------------------------------------------------------------------
def _model_list(models):
    single = not isinstance(models, (list, tuple))
    lst = [models] if single else list(models)
    if not lst:
        raise DataError("models must contain at least one model")
    out = []
    for i, mdl in enumerate(lst):
        nm = _name(mdl, i)
        if hasattr(mdl, "model") and hasattr(mdl, "method"):
            mdl = mdl.model
        if isinstance(mdl, control.FrequencyResponseData):
            out.append((nm, mdl))
        else:
            out.append((nm, _model(f"models[{i}]", mdl)))
    return out, single


def frequency_grid(objs: Any, n: int = N_OMEGA) -> FloatArray:
    """Log-spaced grid (rad/s) for models and measured responses drawn together.

    The band is that of the measured data (``FreqData`` and ``control.FrequencyResponseData``:
    their positive frequencies) joined with :func:`default_omega` of the parametric models; it
    never goes past the Nyquist frequency ``pi / Ts`` of a discrete-time model (the smallest
    one), and spans at least one decade. Without any object: ``1e-3 .. pi`` rad/s.

    Parameters
    ----------
    objs : list
        python-control LTI models, ``Estimate`` objects (their ``model``), ``FreqData`` or
        ``control.FrequencyResponseData``, in any mix.
    n : int
        Number of points, 2 to 100000.

    Returns
    -------
    ndarray of float, shape (n,)
        Increasing frequencies in rad/s.

    Examples
    --------
    >>> import control, numpy as np
    >>> from engines.data import FreqData
    >>> G = control.tf([0.5], [1, -0.5], 0.1)            # Nyquist frequency pi / 0.1 = 31.4 rad/s
    >>> fd = FreqData(np.logspace(-1, 3, 50), np.ones(50))  # measured up to 1000 rad/s
    >>> w = frequency_grid([G, fd], n=100)                 # 3 decades of G, clipped at its Nyquist
    >>> round(float(w[0]), 4), round(float(w[-1]), 4), w.size
    (0.0314, 31.4159, 100)
    """
    n = as_int("n", n, 2, 100_000)
    lst = list(objs) if isinstance(objs, (list, tuple)) else [objs]
    lst = [o.model if hasattr(o, "model") and hasattr(o, "method") else o for o in lst]
    measured = [o for o in lst if isinstance(o, (FreqData, control.FrequencyResponseData))]
    models = [o for o in lst if not isinstance(o, (FreqData, control.FrequencyResponseData))]
    lo: float | None = None
    hi: float | None = None
    if models:
        w = default_omega(models, n=n)
        lo, hi = float(w[0]), float(w[-1])
    for o in measured:
        pos = np.asarray(o.omega, float)
        pos = pos[pos > 0]
        if pos.size:
            lo = float(pos.min()) if lo is None else min(lo, float(pos.min()))
            hi = float(pos.max()) if hi is None else max(hi, float(pos.max()))
    if lo is None or hi is None:
        return np.logspace(-3, np.log10(np.pi), n)
    nyq = [np.pi / dt_of(m) for m in models if is_discrete(m)]
    if nyq:  # never past the Nyquist frequency of a discrete model
        hi = min(hi, min(nyq))
    return np.logspace(np.log10(lo), np.log10(max(hi, lo * 10)), n)


def _omega_arg(omega, lst):
    if omega is None:
        return default_omega([m for _, m in lst])
    w = as_real_array("omega", omega, ndim=1, min_len=1, atleast_1d=True)
    if np.any(w < 0):
        raise DataError("omega must contain non-negative frequencies (rad/s)")
    return w


def frequency_response(models: Any, omega: ArrayLike | None = None) -> Any:
    """Complex frequency responses of one model or a list of models.

    Parameters
    ----------
    models : LTI, Estimate, control.FrequencyResponseData, or a list of them
        FRD models are returned on their own frequency grid.
    omega : array_like, optional
        Frequencies in rad/s (default :func:`default_omega`). Discrete-time models are evaluated at
        ``exp(i omega Ts)``.

    Returns
    -------
    FrequencyResponse or list of FrequencyResponse (as given)
    """
    lst, single = _model_list(models)
    w = _omega_arg(omega, lst)
    out = []
    for nm, mdl in lst:
        if isinstance(mdl, control.FrequencyResponseData):
            wm, H = np.asarray(mdl.omega, float), np.asarray(mdl.frdata, complex)
        else:
            wm, H = w, freqresp(mdl, w)
        if H.shape[0] == 1 and H.shape[1] == 1:
            H = H[0, 0]
        out.append(FrequencyResponse(nm, wm.copy(), H, dt_of(mdl) if not isinstance(mdl, control.FrequencyResponseData)
                                     else (float(mdl.dt) if mdl.dt not in (None, True) else 0.0)))
    return out[0] if single else out


def bode(models: Any, omega: ArrayLike | None = None) -> Any:
    """Bode data (magnitude, phase in degrees) of one model or a list of models (CLOSID view 6).

    Phases are unwrapped along frequency (continuity from the lowest frequency).

    Returns
    -------
    Bode or list of Bode (as given)

    Examples
    --------
    >>> G = control.tf([0, 1.0], [1, -0.5], 1.0)          # q^-1 / (1 - 0.5 q^-1) = 1 / (z - 0.5)
    >>> b = bode(G, [np.pi / 2])                           # z = i: 1 / (i - 0.5)
    >>> round(float(b.magnitude[0]), 6), round(float(b.phase[0]), 4)
    (0.894427, -116.5651)
    """
    fr = frequency_response(models, omega)
    lst = [fr] if isinstance(fr, FrequencyResponse) else fr
    out = [Bode(f.name, f.omega, np.abs(f.H), np.degrees(np.unwrap(np.angle(f.H), axis=-1)), f.Ts) for f in lst]
    return out[0] if isinstance(fr, FrequencyResponse) else out


def poles_zeros(model: LTIModel) -> PoleZero:
    """Poles and (invariant) zeros of a model (CLOSID view 7).

    Poles are eigenvalues of the state matrix (hidden modes kept); zeros are the finite generalized
    eigenvalues of the Rosenbrock pencil for square systems (for a SISO transfer function: the
    roots of the numerator), and python-control's ``zeros`` otherwise.

    Examples
    --------
    >>> G = control.tf([1.0, -0.5], [1.0, -0.2, -0.15], 1.0)    # (z - 0.5)/((z - 0.5)(z + 0.3))
    >>> pz = poles_zeros(G)
    >>> sorted(np.round(pz.poles.real, 6).tolist()), np.round(pz.zeros.real, 6).tolist()
    ([-0.3, 0.5], [0.5])
    """
    model = _model("model", model)
    pol, zer = poles_and_zeros(model)
    return PoleZero(pol, zer, dt_of(model))


# --------------------------------------------------------------------------------------------
# generic views for FREQID / ORTTOOL
# --------------------------------------------------------------------------------------------
def impulse_response(model: LTIModel, n: int = 100, Ts: float | None = None) -> ImpulseResponse:
    """Impulse response over ``n`` samples (discrete time: Markov parameters ``h(0..n-1)``).

    For a continuous-time model give ``Ts``: the impulse response is then sampled at ``k Ts``.

    Examples
    --------
    >>> G = control.tf([0, 1.0], [1, -0.5], 1.0)
    >>> impulse_response(G, 4).h.tolist()
    [0.0, 1.0, 0.5, 0.25]
    """
    model = _model("model", model)
    n = as_int("n", n, 1, MAX_RESPONSE_SAMPLES)
    p, m = model.noutputs, model.ninputs
    if is_discrete(model):
        h = np.empty((n, p, m))
        for j in range(m):
            U = np.zeros((n, m))
            U[0, j] = 1.0
            h[:, :, j] = lsim(model, U)
        t = np.arange(n) * dt_of(model)
    else:
        if Ts is None:
            raise DataError("model is continuous-time: give Ts (the sampling of the impulse response)")
        Ts = as_float("Ts", Ts, 0.0, strict_min=True)
        t = np.arange(n) * Ts
        # python-control needs at least two time points: simulate two, keep n
        res = control.impulse_response(as_ss(model), T=np.arange(max(n, 2)) * Ts)
        h = np.asarray(res.outputs, float).reshape(p, m, -1) if m > 1 or p > 1 else np.asarray(res.outputs, float).reshape(1, 1, -1)
        h = np.moveaxis(h, -1, 0)[:n]
    if not np.all(np.isfinite(h)):
        raise DataError("the impulse response overflowed (unstable model); reduce n")
    return ImpulseResponse(t, h[:, 0, 0] if p == m == 1 else h)


def prediction_error(model: Any, data: TimeData, noise_model: LTIModel | None = None) -> PredictionError:
    """Prediction errors of a model on a data set.

    Without ``noise_model``: simulation, ``y_hat = G u`` (output-error view). With a noise model
    ``H`` (SISO, biproper, minimum phase): the one-step-ahead predictor
    ``y_hat = H^-1 G u + (1 - H^-1) y``, so ``e = H^-1 (y - G u)``. The two filters ``H^-1`` and
    ``H^-1 G`` are formed as transfer functions with common factors cancelled (so an ARX model
    ``G = B/A``, ``H = 1/A`` gives ``e = A y - B u`` even for an unstable ``A``); both must be stable.

    Parameters
    ----------
    model : control.LTI or Estimate
        Discrete-time model G with the data's Ts.
    data : TimeData
    noise_model : control.LTI, optional

    Returns
    -------
    PredictionError
    """
    from ..estimate.structures import nrmse_fit

    if not isinstance(data, TimeData):
        raise DataError(f"data must be an engines.data.TimeData, got {type(data).__name__}")
    G = _model("model", model, Ts=data.Ts, discrete=True)
    if G.ninputs != data.nu or G.noutputs != data.ny:
        raise DataError(f"model is {G.noutputs}x{G.ninputs} but data {data.name!r} has {data.ny} output(s) and "
                        f"{data.nu} input(s)")
    N = data.N
    if noise_model is None:
        lam = _eig(as_ss(G).A)
        if not is_stable_discrete(lam):
            raise DataError("model is unstable: its simulation diverges; give a noise_model (predictor) or use "
                            "simulate_loop with the controller")
        yhat = lsim(G, data.u.reshape(N, -1)).reshape(data.y.shape)
        kind = "simulation"
    else:
        if G.ninputs != 1 or G.noutputs != 1:
            raise DataError("prediction with a noise model handles SISO models")
        H = _model("noise_model", noise_model, Ts=data.Ts, discrete=True, siso=True)
        b, a = q_coeffs(H)
        if b[0] == 0:
            raise DataError("noise_model must be biproper (nonzero direct term, ideally monic) to be inverted")
        tol = 1e-7
        Hinv = control.tf(a, b, dt_of(H) or True)
        Wu = control.minreal(control.tf(*q_coeffs(G), dt_of(G)) * Hinv, tol=tol, verbose=False)
        Hinv = control.minreal(Hinv, tol=tol, verbose=False)
        for nm, W in (("H^-1 (noise_model inverse)", Hinv), ("H^-1 G", Wu)):
            lam = np.roots(np.trim_zeros(np.asarray(W.den[0][0], float), "f"))
            if not is_stable_discrete(lam):
                raise DataError(f"the predictor filter {nm} is unstable (poles {np.round(lam, 4).tolist()}); "
                                "the noise model must be minimum phase and contain the unstable plant poles")
        yv, uv = data.y.reshape(-1), data.u.reshape(-1)
        e = (lsim(Hinv, yv) - lsim(Wu, uv))[:, 0]
        yhat = (yv - e).reshape(data.y.shape)
        kind = "one-step prediction"
    e = data.y - yhat
    E = e.reshape(N, -1)
    Y = data.y.reshape(N, -1)
    losses = np.mean(E**2, axis=0)
    fits = np.array([nrmse_fit(Y[:, i], yhat.reshape(N, -1)[:, i]) for i in range(Y.shape[1])])
    if Y.shape[1] == 1:
        return PredictionError(e, yhat, float(losses[0]), float(fits[0]), kind)
    return PredictionError(e, yhat, losses, fits, kind)


# --------------------------------------------------------------------------------------------
# multivariable closed-loop views (issue 15): the matrices the app draws
# --------------------------------------------------------------------------------------------
@dataclass
class LoopMagnitudes:
    """Element-wise magnitudes (and singular values) of ``T(G, C)`` for a p x m loop.

    ``magnitude`` has shape (p + m, p + m, K): rows ``y_1..y_p, u_1..u_m``, columns
    ``r2_1..r2_p, r1_1..r1_m`` (the blocks T, GS / CS, S of ALGORITHMS §1.1, view 1);
    ``singular_values`` maps each block name to shape (K, min(rows, cols)).
    """

    omega: np.ndarray
    magnitude: np.ndarray
    singular_values: dict
    row_names: list
    col_names: list
    p: int
    m: int


@dataclass
class CorrelationMatrix:
    """Correlation test per (error channel, reference channel) pair for a p x m loop.

    ``R`` (2M+1, p + m, n_r): cross-covariance of ``eps = (y - y_hat, u - u_hat)`` channel ``i``
    with reference channel ``k``; ``bound`` (p + m, n_r) the band half-widths
    ``z sqrt(P_ik / N)``, ``P_ik = sum_tau R_eps_i(tau) R_r_k(tau)``.
    """

    lags: np.ndarray
    R: np.ndarray
    bound: np.ndarray
    row_names: list
    ref_names: list
    confidence: float
    reference: str
    N: int

    @property
    def outside(self) -> np.ndarray:
        """Fraction of lags outside the band, per pair (p + m, n_r)."""
        return np.mean(np.abs(self.R) > self.bound[None], axis=0)


def _loop_names(p, m):
    rows = [f"y{i + 1}" for i in range(p)] + [f"u{j + 1}" for j in range(m)]
    cols = [f"r2_{i + 1}" for i in range(p)] + [f"r1_{j + 1}" for j in range(m)]
    return rows, cols


def loop_magnitudes(plant: LTIModel, controller: LTIModel, omega: ArrayLike | None = None) -> LoopMagnitudes:
    """Element-wise magnitudes and block singular values of the four closed-loop transfers.

    Works for any p x m loop (SISO included); the frequency responses come from the
    interconnection (hidden modes kept, unstable plants and controllers handled).

    Parameters
    ----------
    plant : control.LTI or Estimate
    controller : control.LTI
    omega : array_like, optional
        rad/s (default :func:`default_omega` of the plant).

    Returns
    -------
    LoopMagnitudes

    Examples
    --------
    >>> G = control.ss([[0.5]], [[1.0, 0.0]], [[1.0], [0.0]], np.zeros((2, 2)), 1.0)
    >>> K = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.eye(2) * 0.2, 1.0)
    >>> lm = loop_magnitudes(G, K, omega=[0.0])
    >>> lm.magnitude.shape, round(float(lm.magnitude[2, 2, 0]), 6)   # S_11 = 1 / (1 + 0.2 * 2)
    ((4, 4, 1), 0.714286)
    """
    plant, controller = _loop_args(plant, controller, discrete=None)
    w = _omega_arg(omega, [("plant", plant)])
    L = loop_ss(plant, controller)
    H = freqresp(L, w)
    if not np.all(np.isfinite(H)):
        raise DataError("the closed loop has a pole on the unit circle (or the imaginary axis) at a "
                        "frequency of omega: its response is infinite there; choose other frequencies")
    p, m = plant.noutputs, plant.ninputs
    blocks = {"T": H[:p, :p], "GS": H[:p, p:], "CS": H[p:, :p], "S": H[p:, p:]}
    sv = {k: np.linalg.svd(np.moveaxis(v, 2, 0), compute_uv=False) for k, v in blocks.items()}
    rows, cols = _loop_names(p, m)
    return LoopMagnitudes(w, np.abs(H), sv, rows, cols, p, m)


def correlation_matrix(plant: LTIModel, controller: LTIModel, data: TimeData, maxlag: int = 25,
                       confidence: float = 0.99) -> CorrelationMatrix:
    """Correlation test for a p x m loop: every simulation-error channel against every
    reference channel (CLOSID view 4 per pair).

    The errors are those of :func:`simulate_loop`; the reference is ``r = r1 + C r2``
    (m channels) formed with stable filters only: for an unstable controller ``d_u r`` with
    ``d_u`` the characteristic polynomial of the controller's unstable modes (the MIMO version of
    the ``"Du r"`` choice of :func:`correlation_test`; see :mod:`engines.closid.mimo`). The band
    accounts for coloured errors (pitfall 15).

    Returns
    -------
    CorrelationMatrix
    """
    from ..closid.mimo import MCtrl, MSig
    plant, controller, N, M, conf = _corr_args(plant, controller, data, maxlag, confidence, siso=False)
    sim = simulate_loop(plant, controller, data)
    p, m = plant.noutputs, plant.ninputs
    E = np.hstack([data.y.reshape(N, p) - sim.y_hat.reshape(N, p), data.u.reshape(N, m) - sim.u_hat.reshape(N, m)])
    sig = MSig(data)
    ctrl = MCtrl(controller, sig)
    r, L = ctrl.reference(sig)
    used = "r" if L.size == 1 else "Du r"
    E = E - E.mean(axis=0)
    r = r - r.mean(axis=0)
    nr = r.shape[1]
    R = np.empty((2 * M + 1, p + m, nr))
    bound = np.empty((p + m, nr))
    z = float(stats.norm.ppf(0.5 + conf / 2))
    Ree = [_xcov(E[:, i], E[:, i], M) for i in range(p + m)]
    for k in range(nr):   # loop over channel pairs (few), not samples
        Rrr = _xcov(r[:, k], r[:, k], M)
        for i in range(p + m):
            R[:, i, k] = _xcov(E[:, i], r[:, k], M)
            bound[i, k] = z * np.sqrt(max(float(np.sum(Ree[i] * Rrr)), 0.0) / N)
    rows, _ = _loop_names(p, m)
    return CorrelationMatrix(np.arange(-M, M + 1), R, bound, rows, [f"r{k + 1}" for k in range(nr)], conf, used, N)


# residual analysis, compare and the uncertainty bands live in their own modules (issue 16);
# re-exported here with the other evaluation views
from ..estimate.uncertainty import (BodeBands, PoleEllipses, StepBands, bode_bands, model_of,  # noqa: E402
                          pole_ellipses, step_bands)
from ..estimate.validation import Comparison, ResidualTest, compare, prediction_errors, residual_test  # noqa: E402

__all__ += ["residual_test", "compare", "prediction_errors", "bode_bands", "step_bands", "pole_ellipses",
            "model_of", "ResidualTest", "Comparison", "BodeBands", "StepBands", "PoleEllipses"]
