"""Simulated experiments used by the demo session, the tests and the benchmarks.

``maglev_experiment`` is the closed-loop experiment of Holmberg, Valentinotti & Bonvin (2000),
§6.1, simulated: the magnetic suspension model (14) with the paper's estimate as the truth, a
small unmodelled pole, coloured output noise, the initial controller eta_i and a square-wave
reference of amplitude 1.5 (units of 1e-4 m) over 5 s (ALGORITHMS §5.10 item 11, §5.11).
``engines.simulate.maglev_experiment`` re-exports it.

``mimo_experiment`` is the multivariable closed-loop experiment of issue 15: a 2 x 2 plant with
one unstable pole, a diagonal PI controller (integrators: an unstable controller), coloured
output noise and references on both inputs (r1) and both set-points (r2).

``lab_plants`` is the lab's scenario library (issue 28): the plants an experiment
(:func:`engines.experiment.run`) can run on, each a :class:`LabPlant` with its noise, sampling
period, default controller and excitation band — maglev, the Åström system, a flexible two-mode
servo, an element of the wafer stepper and the 2 x 2 MIMO loop.
"""
from __future__ import annotations

import functools

import numpy as np
from scipy import signal

from .checks import as_float, as_int, as_real_array
from .data import DataError, TimeData
from .lti import tf_q
from .poly import is_stable_poly, roots
from .robust.rst import RST, as_rst
from dataclasses import dataclass
from typing import Any, TYPE_CHECKING
from .types import ArrayLike, FloatArray, LTIModel, Seed

if TYPE_CHECKING:  # annotations only
    from .data import FreqData

__all__ = ["MAGLEV_THETA", "MAGLEV_THETA2", "MAGLEV_ETA_I", "MAGLEV_TS", "maglev_controller",
           "maglev_plant", "maglev_experiment", "mimo_plant", "mimo_controller", "mimo_experiment"]

#: [HVB] (15): (beta, gamma) estimated from the first experiment, per sample at MAGLEV_TS
MAGLEV_THETA = (2.0203, 0.9217)
#: [HVB] §6.5: (beta, gamma) re-estimated from the second experiment
MAGLEV_THETA2 = (2.0308, 1.2366)
#: [HVB] §6.1: eta_i = (r1, s0, s1, t0)
MAGLEV_ETA_I = (-0.11, 0.1344, -0.091, 0.0499)
#: sampling period of the simulation (not given in the paper; ALGORITHMS §5.11: 5 ms)
MAGLEV_TS = 0.005


#: the reference r1 = (T/R) r is used when no root of R lies OUTSIDE the unit circle: roots on it
#: (R's integrator) are allowed on purpose (T/R of the zero-mean square wave stays bounded), so
#: this is not the engines' stability test (engines.lti.STABILITY_RADIUS); 1e-12 is rounding
R_ROOT_BOUND = 1.0 + 1e-12


def maglev_controller() -> RST:
    """The paper's initial PD-like controller eta_i as an RST (R = 1 - 0.11 q^-1, S = 0.1344 - 0.091 q^-1, T = 0.0499)."""
    r1, s0, s1, t0 = MAGLEV_ETA_I
    return RST([1.0, r1], [s0, s1], [t0])


def _theta_at(theta, Ts):
    """(beta, gamma) of (14) for sampling period Ts from the values per MAGLEV_TS sample.

    beta = 2 cosh(sqrt(a) h), gamma = (b/a)(cosh(sqrt(a) h) - 1) (ALGORITHMS §5.8).
    """
    theta = as_real_array("theta", theta, ndim=1)
    if theta.size != 2:
        raise DataError(f"theta must be (beta, gamma), got {theta.size} values")
    beta, gamma = theta
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    if Ts == MAGLEV_TS:
        return float(beta), float(gamma)
    if beta <= 2.0:
        raise DataError("beta must exceed 2 (an unstable pole pair e^{+-sqrt(a) h}) to re-sample the plant")
    ch = beta / 2.0
    sa = np.arccosh(ch) / MAGLEV_TS
    ba = gamma / (ch - 1.0)
    ch2 = np.cosh(sa * Ts)
    return float(2.0 * ch2), float(ba * (ch2 - 1.0))


def maglev_plant(theta: ArrayLike = MAGLEV_THETA, unmodelled_pole: float = 0.1,
                 Ts: float = MAGLEV_TS) -> tuple[FloatArray, FloatArray]:
    """True plant: (14) times the unit-static-gain lag ``(1 - p)/(1 - p q^-1)``.

    Returns
    -------
    (B0, A0) : ndarray
        Numerator and denominator in ascending powers of q^-1.
    """
    beta, gamma = _theta_at(theta, Ts)
    p = as_float("unmodelled_pole", unmodelled_pole, 0.0)
    if p >= 1.0:
        raise DataError(f"unmodelled_pole must lie in [0, 1), got {p}")
    A = np.convolve([1.0, -beta, 1.0], [1.0, -p])
    B = np.convolve([0.0, gamma, gamma], [1.0 - p])
    return B, A


def maglev_experiment(seed: Seed = 0, controller: RST | LTIModel | None = None, N: int = 1000, Ts: float = MAGLEV_TS,
                      noise_std: float = 0.15, theta: ArrayLike = MAGLEV_THETA, unmodelled_pole: float = 0.1,
                      noise_pole: float = 0.5, amplitude: float = 1.5, period: float = 1.0,
                      name: str | None = None) -> tuple[TimeData, dict[str, Any]]:
    """Simulated closed-loop experiment on the magnetic suspension ([HVB] §5-6).

    The loop is ``A0 y = B0 u + A0 v`` (true plant B0/A0 = (14) x a small lag ``(1-p)/(1-p q^-1)``,
    output noise v), ``R u = -S y + T r``. It is simulated exactly with the closed-loop
    polynomial ``A_c0 = A0 R + B0 S``: ``y = (B0 T r + A0 R v)/A_c0``, ``u = (A0 T r - A0 S v)/A_c0``
    (zero initial state), which also handles controllers with integrators or unstable R.

    Parameters
    ----------
    seed : int
        Seed of the noise (``numpy.random.default_rng``).
    controller : RST or control.LTI, optional
        The controller in the loop; default the paper's eta_i. An LTI C = S/R gets T = S(1).
    N : int
        Number of samples (default 1000 = 5 s at 5 ms).
    Ts : float
        Sampling period; the plant is re-sampled from (14) at 5 ms (the paper gives no period;
        ALGORITHMS §5.11). eta_i is a per-sample design for 5 ms.
    noise_std : float
        Standard deviation of the coloured output noise v (units of y, 1e-4 m).
    theta : (beta, gamma)
        True parameters of (14) per 5 ms sample (default: the paper's estimate (15)).
    unmodelled_pole : float
        Pole p in [0, 1) of the unmodelled unit-gain lag (0: no unmodelled dynamics).
    noise_pole : float
        v = noise_std * sqrt(1 - c^2) / (1 - c q^-1) e with e white, unit variance (so STD(v) = noise_std).
    amplitude, period : float
        Square-wave reference r = +-amplitude (units of y) with this period in seconds.
    name : str, optional

    Returns
    -------
    data : TimeData
        u, y and the Delft reference ``r1 = (T/R) r`` (``r2`` = (T/S) r instead when R has roots
        outside the unit circle and S has not), Ts and a name.
    info : dict
        ``r`` (Holmberg's reference), ``controller`` (RST), ``theta`` (true (beta, gamma) at Ts),
        ``plant`` (true plant, python-control TF), ``model`` ((14) without the lag),
        ``v`` (output noise), ``Ac0`` (true closed-loop polynomial), ``stable`` (bool), ``settings``.

    Examples
    --------
    >>> data, info = maglev_experiment(seed=1)
    >>> data.N, data.Ts, info["stable"]
    (1000, 0.005, True)
    """
    seed = as_int("seed", seed, 0, 2 ** 32 - 1)
    N = as_int("N", N, 10, 10_000_000)
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    noise_std = as_float("noise_std", noise_std, 0.0)
    theta = as_real_array("theta", theta, ndim=1)
    if theta.size != 2:
        raise DataError(f"theta must be (beta, gamma), got {theta.size} values")
    p = as_float("unmodelled_pole", unmodelled_pole, 0.0, 1.0)
    if p >= 1.0:
        raise DataError("unmodelled_pole must be below 1 (a stable lag)")
    c = as_float("noise_pole", noise_pole, -1.0, 1.0)
    if abs(c) >= 1.0:
        raise DataError("noise_pole must lie strictly between -1 and 1")
    amplitude = as_float("amplitude", amplitude, 0.0)
    period = as_float("period", period, 0.0, strict_min=True)
    if period < 2 * Ts:
        raise DataError(f"period must be at least two samples (2 Ts = {2 * Ts}), got {period}")
    rst = maglev_controller() if controller is None else as_rst("controller", controller, Ts)
    B0, A0 = maglev_plant(tuple(theta), p, Ts)
    Ac0 = np.trim_zeros(np.polyadd(np.convolve(A0, rst.R)[::-1], np.convolve(B0, rst.S)[::-1])[::-1], "b")
    stable = is_stable_poly(Ac0)
    t = np.arange(N) * Ts
    # +-amplitude, starting with the up-step at t = 0
    r = amplitude * np.where(np.floor(2.0 * t / period) % 2 == 0, 1.0, -1.0)
    rng = np.random.default_rng(seed)
    e = rng.standard_normal(N)
    v = noise_std * np.sqrt(1.0 - c * c) * signal.lfilter([1.0], [1.0, -c], e)
    if stable:
        T = rst.T
        y = signal.lfilter(np.convolve(B0, T), Ac0, r) + signal.lfilter(np.convolve(A0, rst.R), Ac0, v)
        u = signal.lfilter(np.convolve(A0, T), Ac0, r) - signal.lfilter(np.convolve(A0, rst.S), Ac0, v)
    else:
        raise DataError("the controller does not stabilise the simulated maglev plant "
                        f"(closed-loop poles {np.round(roots(Ac0), 4).tolist()})")
    r1 = r2 = None
    if np.all(np.abs(roots(rst.R)) <= R_ROOT_BOUND):
        r1 = signal.lfilter(rst.T, rst.R, r)
    elif is_stable_poly(rst.S):
        r2 = signal.lfilter(rst.T, rst.S, r)
    if name is None:
        name = f"maglev seed {seed}"
    data = TimeData(u, y, r1=r1, r2=r2, Ts=Ts, name=name)
    beta, gamma = _theta_at(tuple(theta), Ts)
    info = {
        "r": r,
        "controller": rst,
        "theta": (beta, gamma),
        "plant": tf_q(B0, A0, Ts),
        "model": tf_q([0.0, gamma, gamma], [1.0, -beta, 1.0], Ts),
        "v": v,
        "Ac0": Ac0,
        "stable": stable,
        "settings": {"seed": seed, "N": N, "Ts": Ts, "noise_std": noise_std, "theta": theta.tolist(),
                     "unmodelled_pole": p, "noise_pole": c, "amplitude": amplitude, "period": period,
                     "controller": rst.to_dict()},
    }
    return data, info


#: sampling period of the MIMO demo experiment
MIMO_TS = 0.05


def mimo_plant(Ts: float = MIMO_TS) -> LTIModel:
    """The 2 x 2 plant of the MIMO demo: poles 1.2 (unstable) and 0.6, coupled channels.

    ``x(t+1) = [[1.2, 0.3], [0, 0.6]] x + [[1, 0.2], [0.1, 1]] u``, ``y = [[1, 0], [0.3, 1]] x``.
    """
    import control

    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    return control.ss([[1.2, 0.3], [0.0, 0.6]], [[1.0, 0.2], [0.1, 1.0]], [[1.0, 0.0], [0.3, 1.0]],
                      np.zeros((2, 2)), Ts)


def mimo_controller(Ts: float = MIMO_TS) -> LTIModel:
    """Diagonal PI controller of the MIMO demo: ``(0.7 - 0.5 q^-1)/(1 - q^-1)`` on channel 1,
    ``(0.5 - 0.3 q^-1)/(1 - q^-1)`` on channel 2 (closed-loop poles within |z| < 0.77)."""
    import control

    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    # each PI as x(t+1) = x + e, u = k_i x + k_p e with k_p = b0, k_i = b0 + b1
    return control.ss(np.eye(2), np.eye(2), np.diag([0.2, 0.2]), np.diag([0.7, 0.5]), Ts)


def mimo_experiment(seed: Seed = 0, N: int = 4000, noise_std: float = 0.05, noise_pole: float = 0.8,
                    Ts: float = MIMO_TS, name: str | None = None) -> tuple[TimeData, dict[str, Any]]:
    """Simulated 2 x 2 closed-loop experiment (issue 15 demo): ``y = P u + v``,
    ``u = r1 + C (r2 - y)`` with :func:`mimo_plant`, :func:`mimo_controller`.

    ``r1``: independent random binary signals (+-1) on both inputs; ``r2``: random binary
    set-points (+-1) held for 25 samples on both outputs; ``v``: independent first-order coloured
    noise per output, ``v = noise_std sqrt(1 - c^2) / (1 - c q^-1) e`` (STD(v) = noise_std).
    Simulated as one interconnection (the controller's integrators need no special care).

    Parameters
    ----------
    seed : int
    N : int
    noise_std : float
    noise_pole : float
        ``c`` in (-1, 1).
    Ts : float
    name : str, optional

    Returns
    -------
    data : TimeData
        u (N, 2), y (N, 2), r1 (N, 2), r2 (N, 2).
    info : dict
        ``plant``, ``controller``, ``v``, ``settings``.

    Examples
    --------
    >>> data, info = mimo_experiment(seed=1, N=500)
    >>> data.nu, data.ny, data.r1.shape, data.r2.shape
    (2, 2, (500, 2), (500, 2))
    """
    from .lti import loop_ss, lsim

    seed = as_int("seed", seed, 0, 2 ** 32 - 1)
    N = as_int("N", N, 10, 10_000_000)
    noise_std = as_float("noise_std", noise_std, 0.0)
    c = as_float("noise_pole", noise_pole, -1.0, 1.0)
    if abs(c) >= 1.0:
        raise DataError("noise_pole must lie strictly between -1 and 1")
    P, C = mimo_plant(Ts), mimo_controller(Ts)
    rng = np.random.default_rng(seed)
    r1 = np.sign(rng.standard_normal((N, 2)))
    hold = 25
    r2 = np.repeat(np.sign(rng.standard_normal((N // hold + 1, 2))), hold, axis=0)[:N]
    v = noise_std * np.sqrt(1.0 - c * c) * signal.lfilter([1.0], [1.0, -c], rng.standard_normal((N, 2)), axis=0)
    Y = lsim(loop_ss(P, C, with_noise=True), np.hstack([r2, r1, v]))
    data = TimeData(Y[:, 2:], Y[:, :2], r1=r1, r2=r2, Ts=float(Ts), name=name or f"MIMO loop seed {seed}")
    return data, {"plant": P, "controller": C, "v": v,
                  "settings": {"seed": seed, "N": N, "noise_std": noise_std, "noise_pole": c, "Ts": float(Ts)}}


# ============================================================================================
# MIMO frequency response at wafer-stepper scale (FREQID; [MFD] §5)
# ============================================================================================
__all__ += ["wafer_stepper_modes", "wafer_stepper_frf"]

#: natural frequencies (Hz) and damping ratios of the eight modes of :func:`wafer_stepper_modes`:
#: a suspension mode of the stage and seven flexible modes of the frame and the lens mount
WAFER_MODES_HZ = (3.0, 62.0, 118.0, 185.0, 310.0, 470.0, 720.0, 1150.0)
WAFER_DAMPING = (0.05, 0.015, 0.01, 0.02, 0.008, 0.012, 0.01, 0.015)


def _wafer_mode_data(seed):
    """Per mode: natural frequency (rad/s), damping, output shape c (3,), input shape b (3,) with
    the modal gain included in b."""
    rng = np.random.default_rng(seed)
    wk = 2 * np.pi * np.asarray(WAFER_MODES_HZ)
    z = np.asarray(WAFER_DAMPING)
    c = rng.uniform(-1.0, 1.0, (wk.size, 3))
    b = rng.uniform(-1.0, 1.0, (wk.size, 3))
    c[0], b[0] = [1.0, 0.8, 0.6], [1.0, 0.7, 0.9]
    # peak of a mode: |c b| / (2 zeta); the flexible ones at 5-30 % of the static gain
    gain = np.concatenate([[1.0], rng.uniform(0.05, 0.3, wk.size - 1) * 2 * z[1:]])
    return wk, z, c, b * gain[:, None]


def wafer_stepper_modes(seed: Seed = 0) -> LTIModel:
    """The true 3x3 model: eight lightly damped modes shared by all channels (16 states).

    ``G(s) = sum_k c_k b_k^T w_k^2 / (s^2 + 2 zeta_k w_k s + w_k^2)`` (force to position, relative
    degree 2 in every element), with mode shapes ``c_k``, ``b_k`` drawn with a fixed seed and the
    modal gains chosen so that every mode shows in the response (static gain of the suspension mode
    1, flexible modes 5 % to 30 % of it at their peak). Modal real state space.

    Examples
    --------
    >>> G = wafer_stepper_modes()
    >>> G.nstates, G.ninputs, G.noutputs
    (16, 3, 3)
    """
    import control
    from scipy.linalg import block_diag

    wk, z, c, b = _wafer_mode_data(as_int("seed", seed, 0))
    A = block_diag(*[np.array([[0.0, 1.0], [-w ** 2, -2 * zz * w]]) for w, zz in zip(wk, z)])
    B = np.zeros((2 * wk.size, 3))
    B[1::2] = b * (wk ** 2)[:, None]
    C = np.zeros((3, 2 * wk.size))
    C[:, 0::2] = c.T
    return control.ss(A, B, C, np.zeros((3, 3)))


def wafer_stepper_frf(seed: Seed = 0, K: int = 300, noise: float = 0.01, f_min: float = 1.0,
                      f_max: float = 2000.0) -> FreqData:
    """Measured-like 3x3 frequency response of :func:`wafer_stepper_modes`.

    ``K`` log-spaced frequencies from ``f_min`` to ``f_max`` Hz (as a swept-sine / multisine
    measurement); complex Gaussian noise of relative size ``noise`` on every element (the H1
    estimator's error is roughly proportional to the response) plus a floor of ``noise / 100`` of
    the largest element, so anti-resonances are noisier than peaks.

    Returns
    -------
    FreqData
        ``name = "wafer stepper 3x3"``, continuous time.

    Examples
    --------
    >>> d = wafer_stepper_frf(K=50)
    >>> d.shape, d.K
    ((3, 3), 50)
    """
    from .data import FreqData

    seed = as_int("seed", seed, 0)
    K = as_int("K", K, 10, 100_000)
    noise = as_float("noise", noise, 0.0, 1.0)
    f_min = as_float("f_min", f_min, 0.0, strict_min=True)
    f_max = as_float("f_max", f_max, f_min, strict_min=True)
    w = 2 * np.pi * np.geomspace(f_min, f_max, K)
    wk, z, c, b = _wafer_mode_data(seed)
    s = 1j * w
    # elementwise sum over the modes (no BLAS: the same bits whatever the thread count)
    g = (wk ** 2)[:, None] / (s[None, :] ** 2 + (2 * z * wk)[:, None] * s[None, :] + (wk ** 2)[:, None])
    H = np.sum(c.T[:, None, :, None] * b.T[None, :, :, None] * g[None, None], axis=2)
    rng = np.random.default_rng(seed + 1)
    e = (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)) / np.sqrt(2)
    floor = noise / 100 * np.abs(H).max()
    H = H + e * (noise * np.abs(H) + floor)
    return FreqData(w, H, name="wafer stepper 3x3")


# ============================================================================================
# the lab's plants (issue 28): one registry of the plants an experiment can run on
# ============================================================================================
__all__ += ["LabPlant", "lab_plants", "LAB_PLANTS", "astrom_plant", "flexible_plant", "wafer_stepper_element",
            "ASTROM_TS", "FLEXIBLE_TS", "WAFER_TS"]

#: the keys of :func:`lab_plants`, in its order (known without building the plants)
LAB_PLANTS = ("maglev", "astrom", "flexible", "wafer stepper", "mimo")
#: sampling period of the Åström system (the book's unit step)
ASTROM_TS = 1.0
#: 250 Hz: Nyquist 125 Hz, five times the flexible plant's higher mode (23 Hz)
FLEXIBLE_TS = 1.0 / 250.0
#: 2.5 kHz: Nyquist 1.25 kHz, above the wafer stepper's highest mode (1.15 kHz). Not faster: the
#: lab's plants are (b, a) polynomials, and at 5 kHz the 16 poles crowd so close to z = 1 that
#: the polynomial's response loses all its digits at low frequency (137 % off the state space's
#: around the 3 Hz mode, against 1e-6 at 2.5 kHz; tests/test_lab_plants.py)
WAFER_TS = 1.0 / 2500.0


@dataclass(frozen=True, eq=False)
class LabPlant:
    """A plant of the lab's scenario library (:func:`lab_plants`).

    Attributes
    ----------
    key : str
        Its key in :func:`lab_plants` (what a session's ``plant`` argument names).
    name : str
        What a user sees ("scenario: <name>").
    plant : control.LTI
        The true plant: discrete, strictly proper, sampling period ``Ts`` (SISO a transfer
        function; the MIMO loop a p x m state space).
    noise : float or (float, (c, d))
        The disturbance at the output: the standard deviation of white ``e`` (``v = e``), or with
        a stable noise model ``H = c/d`` (ascending q^-1; ``v = H e``, per output channel).
    Ts : float
        Sampling period (s).
    description : str
        One paragraph: what the plant is and where it comes from.
    controller : RST, control.LTI or None
        A controller that stabilises the loop (the experiment's default when the plant needs
        one); None: a stable plant, open loop by default.
    band : (float, float) or None
        Default excitation band (rad/s) for band-limited signals; None: up to Nyquist.
    structure : str, tuple or None
        Holmberg plant structure (:class:`engines.robust.PlantStructure` spec) of the procedure on
        this plant ("maglev": (14) without the unmodelled lag); None: the true orders.
    """

    key: str
    name: str
    plant: LTIModel
    noise: float | tuple[float, tuple[tuple[float, ...], tuple[float, ...]]]
    Ts: float
    description: str
    controller: RST | LTIModel | None = None
    band: tuple[float, float] | None = None
    structure: str | tuple[int, int, int] | None = None

    @property
    def siso(self) -> bool:
        """One input and one output (what :func:`engines.experiment.predict` handles)."""
        return bool(self.plant.ninputs == 1 and self.plant.noutputs == 1)


def astrom_plant() -> tuple[FloatArray, FloatArray, FloatArray]:
    """The Åström system: ``y(t) - 1.5 y(t-1) + 0.7 y(t-2) = u(t-1) + 0.5 u(t-2) + e(t) - e(t-1) + 0.2 e(t-2)``.

    The ARMAX example of Ljung's *System Identification: Theory for the User* and of the System
    Identification Toolbox's demos (``iddemo1``: ``m0 = idpoly([1 -1.5 0.7], [0 1 0.5],
    [1 -1 0.2])`` driven by ``e = randn(...)``, unit variance), Ts = 1.

    Returns
    -------
    (B, A, C) : ndarray
        Ascending powers of q^-1: ``A y = B u + C e``.
    """
    return np.array([0.0, 1.0, 0.5]), np.array([1.0, -1.5, 0.7]), np.array([1.0, -1.0, 0.2])


def _zoh_tf(A: ArrayLike, B: ArrayLike, C: ArrayLike, Ts: float) -> LTIModel:
    """The zero-order-hold discretisation of a SISO continuous state space, as b/a in q^-1."""
    from .lti import q_coeffs

    import control

    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, np.zeros((1, 1))), Ts, method="zoh")
    b, a = q_coeffs(control.ss(Ad, Bd, Cd, Dd, Ts))
    return tf_q(b, a, Ts)


def flexible_plant(Ts: float = FLEXIBLE_TS) -> LTIModel:
    """The demo's flexible servo (:func:`boards.demo.flexible_frf`), discretised with a zero-order hold.

    ``G(s) = w1^2/(s^2 + 2 z1 w1 s + w1^2) - 0.5 w2^2/(s^2 + 2 z2 w2 s + w2^2)``, modes at 5 Hz
    (zeta 0.02) and 23 Hz (zeta 0.015), static gain 0.5; default 250 Hz.

    Examples
    --------
    >>> G = flexible_plant()
    >>> G.dt, round(float(G.dcgain()), 9)
    (0.004, 0.5)
    """
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    w1, z1, w2, z2 = 2 * np.pi * 5, 0.02, 2 * np.pi * 23, 0.015
    A = np.zeros((4, 4))
    A[0, 1] = A[2, 3] = 1.0
    A[1, :2] = [-w1 ** 2, -2 * z1 * w1]
    A[3, 2:] = [-w2 ** 2, -2 * z2 * w2]
    B = np.array([[0.0], [w1 ** 2], [0.0], [-0.5 * w2 ** 2]])
    return _zoh_tf(A, B, np.array([[1.0, 0.0, 1.0, 0.0]]), Ts)


def wafer_stepper_element(i: int = 0, j: int = 0, Ts: float = WAFER_TS, seed: Seed = 0) -> LTIModel:
    """Element (i, j) of :func:`wafer_stepper_modes` (all eight modes) with a zero-order hold.

    Default the (1, 1) element at 2.5 kHz (see :data:`WAFER_TS` for why not faster).

    Examples
    --------
    >>> G = wafer_stepper_element()
    >>> len(G.den[0][0]) - 1, G.dt
    (16, 0.0004)
    """
    i, j = as_int("i", i, 0, 2), as_int("j", j, 0, 2)
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    G = wafer_stepper_modes(seed)
    A, B, C = (np.asarray(x, float) for x in (G.A, G.B, G.C))
    return _zoh_tf(A, B[:, j:j + 1], C[i:i + 1], Ts)


@functools.lru_cache(maxsize=1)   # built once (the wafer stepper's ZOH takes some ms); bounded
def _lab_registry() -> dict[str, LabPlant]:
    B0, A0 = maglev_plant()
    Ba, Aa, Ca = astrom_plant()
    c = 0.8  # the MIMO demo's noise pole; STD(v) = 0.05 as in mimo_experiment
    plants = [
        LabPlant("maglev", "maglev (Holmberg)", tf_q(B0, A0, MAGLEV_TS),
                 # maglev_experiment's disturbance: STD 0.15 through the pole 0.5
                 (float(0.15 * np.sqrt(0.75)), ((1.0,), (1.0, -0.5))), MAGLEV_TS,
                 "The magnetic suspension of Holmberg, Valentinotti & Bonvin (2000) §6.1 (its estimate (15) "
                 "times a small unmodelled lag, unstable), Ts = 5 ms, coloured output noise; the paper's "
                 "controller eta_i stabilises it.", controller=maglev_controller(), structure="maglev"),
        LabPlant("astrom", "Åström system", tf_q(Ba, Aa, ASTROM_TS),
                 (1.0, (tuple(Ca.tolist()), tuple(Aa.tolist()))), ASTROM_TS,
                 "The ARMAX system of Ljung's book and the SITB demos: y(t) - 1.5 y(t-1) + 0.7 y(t-2) = "
                 "u(t-1) + 0.5 u(t-2) + e(t) - e(t-1) + 0.2 e(t-2), unit noise variance, Ts = 1; stable."),
        LabPlant("flexible", "flexible (two modes)", flexible_plant(), 0.005, FLEXIBLE_TS,
                 "The demo's flexible servo: modes at 5 Hz (zeta 0.02) and 23 Hz (zeta 0.015), static gain "
                 "0.5, zero-order hold at 250 Hz, white output noise 1 % of the static gain; stable.",
                 band=(2 * np.pi * 0.5, 2 * np.pi * 60.0)),
        LabPlant("wafer stepper", "wafer stepper (1,1)", wafer_stepper_element(), 1e-3, WAFER_TS,
                 "Element (1,1) of the wafer-stepper stage (eight lightly damped modes from 3 Hz to 1.15 kHz, "
                 "16th order), zero-order hold at 2.5 kHz, white output noise 0.1 % of the static gain; stable.",
                 band=(2 * np.pi * 1.0, 2 * np.pi * 1200.0)),
        LabPlant("mimo", "MIMO loop 2x2", mimo_plant(), (float(0.05 * np.sqrt(1.0 - c * c)), ((1.0,), (1.0, -c))),
                 MIMO_TS, "The 2 x 2 plant of the MIMO demo (poles 1.2, unstable, and 0.6; coupled channels), "
                 "Ts = 0.05 s, coloured output noise per channel; its diagonal PI controller stabilises it. "
                 "Experiments run on it; the prediction is for SISO plants.", controller=mimo_controller()),
    ]
    assert tuple(p.key for p in plants) == LAB_PLANTS
    return {p.key: p for p in plants}


def lab_plants() -> dict[str, LabPlant]:
    """The lab's scenario library: key -> :class:`LabPlant`.

    ``"maglev"`` (Holmberg's magnetic suspension, unstable, with its controller eta_i),
    ``"astrom"`` (the Åström ARMAX system), ``"flexible"`` (the demo's two-mode servo at 250 Hz),
    ``"wafer stepper"`` (element (1,1) of the wafer stepper at 2.5 kHz) and ``"mimo"`` (the 2 x 2
    loop with its PI controller; MIMO: run only). Built once; the dict is a fresh copy.

    Examples
    --------
    >>> list(lab_plants())
    ['maglev', 'astrom', 'flexible', 'wafer stepper', 'mimo']
    >>> lab_plants()["astrom"].noise
    (1.0, ((1.0, -1.0, 0.2), (1.0, -1.5, 0.7)))
    """
    return dict(_lab_registry())
