"""Signal generators and loop simulation.

Signal generators (all return plain float arrays and take a ``seed`` where randomness is used):

* :func:`prbs` -- pseudo-random binary sequence of a maximum-length shift register,
* :func:`random_binary` -- random binary (telegraph) signal,
* :func:`multisine` -- sum of sinusoids on the DFT grid (Schroeder, random or zero phases),
* :func:`square_wave` -- square wave with the period in samples or seconds,
* :func:`white_noise`, :func:`coloured_noise` -- Gaussian noise, white or through a stable filter.

Simulation:

* :func:`closed_loop` -- the loop ``y = G u + H e``, ``u = r1 + C (r2 - y)`` (ALGORITHMS §1.1),
  simulated as ONE state-space interconnection (:func:`engines.lti.loop_ss`), so an unstable plant
  stabilised by the controller and an unstable (e.g. integrating) controller both simulate exactly;
* :func:`open_loop` -- ``y = G u + H e``;
* :func:`maglev_experiment` -- thin wrapper of :func:`engines.scenarios.maglev_experiment`.

Seeds: ``seed`` may be ``None`` (fresh entropy), an ``int`` or a :class:`numpy.random.Generator`
(used as it is, so one generator can drive several calls).

Noise interface of the simulators: ``noise`` is either the standard deviation of a white Gaussian
``e`` (drawn with ``seed``) or the samples of ``e`` themselves (N,) or (N, p); ``noise_model`` is an
optional stable discrete LTI ``H`` (SISO: applied to every output channel; or p x p), so that the
disturbance added to the output is ``v = H e``. Without ``noise_model``, ``v = e``.
"""
from __future__ import annotations


import control
import numpy as np
from scipy import signal

from .checks import MAX_SAMPLES, as_choice, as_float, as_int, as_real_array, as_rng
from .data import DataError, TimeData
# marginal poles (an integrator in the loop) do not settle: unstable, as engines.lti decides
from .lti import as_ss, check_lti, dt_of, is_stable_discrete, loop_ss, lsim, poles, ss_without_dummy_state, unstable_poles
from typing import Any
from .types import ArrayLike, FloatArray, LTIModel, Seed

__all__ = [
    "prbs", "random_binary", "multisine", "square_wave", "white_noise", "coloured_noise",
    "closed_loop", "open_loop", "maglev_experiment", "as_rng",
]


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def _N(N):
    return as_int("N", N, 1, MAX_SAMPLES)


# --------------------------------------------------------------------------------------------
# signal generators
# --------------------------------------------------------------------------------------------
def prbs(N: int, nbits: int = 10, clock: int = 1, amplitude: float = 1.0, offset: float = 0.0, seed: Seed = None,
         period: int | None = None) -> FloatArray:
    """Pseudo-random binary sequence from a maximum-length linear feedback shift register.

    The register has ``nbits`` cells (period ``2**nbits - 1`` register steps) and feedback taps of
    a primitive polynomial (those of :func:`scipy.signal.max_len_seq`); every register value is
    held for ``clock`` samples, so the signal is periodic with ``clock * (2**nbits - 1)`` samples.

    Parameters
    ----------
    N : int
        Number of samples.
    nbits : int
        Register length, 2 to 30.
    clock : int
        Clock divider: samples per register step (>= 1).
    amplitude, offset : float
        The signal takes the values ``offset +- amplitude``.
    seed : None, int or numpy.random.Generator
        Picks the (nonzero) initial register state; None starts from all ones (deterministic).
    period : int, optional
        Alternative to ``nbits``: the register period ``2**n - 1`` (e.g. 1023).

    Returns
    -------
    ndarray, shape (N,)

    Examples
    --------
    >>> u = prbs(14, nbits=3)
    >>> u[:7].tolist() == u[7:].tolist()      # period 2**3 - 1 = 7
    True
    """
    N = _N(N)
    if period is not None:
        period = as_int("period", period, 3, 2**30 - 1)
        n = int(round(np.log2(period + 1)))
        if 2**n - 1 != period:
            raise DataError(f"period must be 2**n - 1 for a maximum-length register (3, 7, 15, ..., 1023, ...), got {period}")
        nbits = n
    nbits = as_int("nbits", nbits, 2, 30)
    clock = as_int("clock", clock, 1, MAX_SAMPLES)
    amplitude = as_float("amplitude", amplitude)
    offset = as_float("offset", offset)
    if seed is None:
        state = np.ones(nbits, dtype=np.int8)
    else:
        rng = as_rng(seed)
        # uniform over the 2**nbits - 1 nonzero states
        k = int(rng.integers(1, 2**nbits))
        state = np.array([(k >> i) & 1 for i in range(nbits)], dtype=np.int8)
    steps = -(-N // clock)
    bits = signal.max_len_seq(nbits, state=state, length=steps)[0]
    seq = np.repeat(bits.astype(float), clock)[:N]
    return offset + amplitude * (2.0 * seq - 1.0)


def random_binary(N: int, amplitude: float = 1.0, clock: int = 1, offset: float = 0.0, seed: Seed = None) -> FloatArray:
    """Random binary signal: independent equiprobable values ``offset +- amplitude``.

    Each value is held for ``clock`` samples (a low-pass binary signal for ``clock > 1``).

    Examples
    --------
    >>> u = random_binary(100, seed=1)
    >>> sorted(set(u.tolist()))
    [-1.0, 1.0]
    """
    N = _N(N)
    amplitude = as_float("amplitude", amplitude)
    offset = as_float("offset", offset)
    clock = as_int("clock", clock, 1, MAX_SAMPLES)
    rng = as_rng(seed)
    steps = -(-N // clock)
    s = rng.integers(0, 2, size=steps) * 2.0 - 1.0
    return offset + amplitude * np.repeat(s, clock)[:N]


def multisine(N: int, frequencies: ArrayLike | None = None, band: tuple[float, float] | None = None, Ts: float = 1.0,
              amplitude: float | ArrayLike = 1.0, phases: str | ArrayLike = "schroeder", seed: Seed = None,
              period: int | None = None, rms: float | None = None) -> FloatArray:
    """Multisine ``sum_k a_k cos(w_k t + phi_k)`` with exact spectral lines.

    The frequencies lie on the DFT grid of the period: ``w_k = 2 pi k / (period Ts)`` rad/s
    (given ``frequencies`` are rounded to the nearest grid line), so one period of the signal has
    a discrete spectrum that is exactly zero off the chosen lines. The signal repeats with
    ``period`` samples (default ``N``).

    Parameters
    ----------
    N : int
        Number of samples.
    frequencies : array_like, optional
        Frequencies in rad/s, in (0, pi/Ts) (rounded to the grid; two on one line is an error).
    band : (float, float), optional
        Instead of ``frequencies``: every grid line with ``band[0] <= w <= band[1]`` (rad/s).
    Ts : float
        Sampling period in seconds.
    amplitude : float or array_like
        Amplitude of each sinusoid (scalar or one per line).
    phases : {"schroeder", "random", "zero"} or array_like
        Schroeder phases ``phi_k = -pi k (k - 1) / K`` (low crest factor), uniform random phases
        drawn with ``seed``, zero phases, or the phases themselves (radians, one per line).
    seed : None, int or numpy.random.Generator
        Used for random phases only.
    period : int, optional
        Period in samples (>= 3); default ``N``.
    rms : float, optional
        If given, the signal is scaled to this RMS value (over one period) after construction.

    Returns
    -------
    ndarray, shape (N,)

    Examples
    --------
    >>> u = multisine(64, band=(0.3, 1.0))
    >>> U = np.fft.rfft(u) / 64
    >>> np.flatnonzero(np.abs(U) > 1e-9).tolist()     # grid lines k with 2 pi k / 64 in [0.3, 1]
    [4, 5, 6, 7, 8, 9, 10]
    """
    N = _N(N)
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    P = N if period is None else as_int("period", period, 3, MAX_SAMPLES)
    if P < 3:
        raise DataError(f"the period of a multisine must be at least 3 samples, got {P}")
    dw = 2 * np.pi / (P * Ts)
    kmax = (P - 1) // 2  # strictly below Nyquist: no line at pi/Ts (it would be a pure +-1 sequence)
    if (frequencies is None) == (band is None):
        raise DataError("give exactly one of frequencies (rad/s) or band (w_low, w_high) in rad/s")
    if band is not None:
        b = as_real_array("band", band, ndim=1)
        if b.size != 2 or not 0 <= b[0] <= b[1]:
            raise DataError(f"band must be (w_low, w_high) with 0 <= w_low <= w_high (rad/s), got {band!r}")
        k = np.arange(max(1, int(np.ceil(b[0] / dw - 1e-9))), min(kmax, int(np.floor(b[1] / dw + 1e-9))) + 1)
        if k.size == 0:
            raise DataError(f"no DFT grid line (spacing {dw:g} rad/s, up to {kmax * dw:g}) lies in the band "
                            f"[{b[0]:g}, {b[1]:g}] rad/s; widen the band or lengthen the period")
    else:
        f = as_real_array("frequencies", frequencies, ndim=1, min_len=1, atleast_1d=True)
        k = np.rint(f / dw).astype(int)
        if np.any(k < 1) or np.any(k > kmax):
            raise DataError(f"frequencies must lie between the grid spacing {dw:g} and {kmax * dw:g} rad/s "
                            f"(below Nyquist {np.pi / Ts:g}); got {f.min():g} .. {f.max():g}")
        if np.unique(k).size != k.size:
            raise DataError(f"two frequencies fall on the same grid line (spacing 2 pi/(period Ts) = {dw:g} rad/s); "
                            "use distinct lines or a longer period")
        k = np.sort(k)
    K = k.size
    a = as_real_array("amplitude", amplitude, ndim=(0, 1))
    if a.ndim == 0:
        a = np.full(K, float(a))
    if a.size != K:
        raise DataError(f"amplitude must be a scalar or have one value per line ({K}), got {a.size}")
    if isinstance(phases, str):
        kind = as_choice("phases", phases, ("schroeder", "random", "zero"))
        if kind == "schroeder":
            j = np.arange(1, K + 1)
            phi = -np.pi * j * (j - 1) / K
        elif kind == "random":
            phi = as_rng(seed).uniform(0, 2 * np.pi, K)
        else:
            phi = np.zeros(K)
    else:
        phi = as_real_array("phases", phases, ndim=1)
        if phi.size != K:
            raise DataError(f"phases must have one value per line ({K}), got {phi.size}")
    # exact construction by inverse real FFT of the line spectrum (O(P log P), no sample loop)
    X = np.zeros(P // 2 + 1, complex)
    X[k] = a * np.exp(1j * phi) * P / 2
    one = np.fft.irfft(X, n=P)
    if rms is not None:
        rms = as_float("rms", rms, 0.0)
        cur = np.sqrt(np.mean(one**2))
        one = one * (rms / cur) if cur > 0 else one
    return np.resize(one, N)


def square_wave(N: int, period: float | None = None, amplitude: float = 1.0, Ts: float = 1.0,
                period_s: float | None = None, offset: float = 0.0, duty: float = 0.5) -> FloatArray:
    """Square wave ``offset + amplitude`` during the first ``duty`` part of each period, else
    ``offset - amplitude``.

    Parameters
    ----------
    N : int
        Number of samples.
    period : float, optional
        Period in samples (need not be an integer; >= 2).
    Ts : float
        Sampling period (used with ``period_s``).
    period_s : float, optional
        Period in seconds instead of samples (``period = period_s / Ts``).
    amplitude, offset : float
    duty : float
        Fraction of the period at the high level, in (0, 1).

    Examples
    --------
    >>> square_wave(8, period=4).tolist()
    [1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0, -1.0]
    """
    N = _N(N)
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    if (period is None) == (period_s is None):
        raise DataError("give exactly one of period (samples) or period_s (seconds)")
    if period_s is not None:
        period = as_float("period_s", period_s, 0.0, strict_min=True) / Ts
    period = as_float("period", period)
    if period < 2:
        raise DataError(f"the square-wave period must be at least 2 samples, got {period:g}")
    duty = as_float("duty", duty, 0.0, 1.0)
    if not 0 < duty < 1:
        raise DataError(f"duty must lie strictly between 0 and 1, got {duty}")
    amplitude = as_float("amplitude", amplitude)
    offset = as_float("offset", offset)
    # phase computed in exact integer-friendly arithmetic (t / period), small guard against rounding
    ph = np.mod(np.arange(N) / period + 1e-12, 1.0)
    return offset + amplitude * np.where(ph < duty, 1.0, -1.0)


def white_noise(N: int, std: float = 1.0, channels: int = 1, seed: Seed = None) -> FloatArray:
    """White Gaussian noise with standard deviation ``std``; shape (N,) or (N, channels)."""
    N = _N(N)
    std = as_float("std", std, 0.0)
    channels = as_int("channels", channels, 1, 1000)
    e = as_rng(seed).standard_normal((N, channels)) * std
    return e[:, 0] if channels == 1 else e


def _filter_arg(name, filt, Ts=None):
    """(b, a) tuple or stable SISO LTI -> (b, a) ascending q^-1 arrays; checks stability."""
    if isinstance(filt, control.LTI):
        check_lti(name, filt, Ts=Ts, discrete=True, siso=True)
        from .lti import q_coeffs
        b, a = q_coeffs(filt)
    elif isinstance(filt, (tuple, list)) and len(filt) == 2:
        b = as_real_array(f"{name}[0] (numerator)", np.atleast_1d(filt[0]), ndim=1, min_len=1)
        a = as_real_array(f"{name}[1] (denominator)", np.atleast_1d(filt[1]), ndim=1, min_len=1)
        if a[0] == 0:
            raise DataError(f"{name}: the denominator must have a nonzero constant term (q^-1 ascending)")
    else:
        raise DataError(f"{name} must be a SISO discrete python-control model or a (b, a) pair of "
                        f"ascending q^-1 coefficient arrays, got {type(filt).__name__}")
    at = np.trim_zeros(a, "b")
    r = np.roots(at) if at.size > 1 else np.zeros(0)
    if not is_stable_discrete(r):
        raise DataError(f"{name} must be stable; its poles {np.round(r, 4).tolist()} include |z| >= 1")
    return b, a


def coloured_noise(N: int, filter: tuple[ArrayLike, ArrayLike] | LTIModel, std: float = 1.0, channels: int = 1,
                   seed: Seed = None) -> FloatArray:
    """Coloured Gaussian noise ``v = F e``: white ``e`` (std ``std``) through a stable filter ``F``.

    Parameters
    ----------
    N : int
    filter : (b, a) or control.LTI
        Stable filter: ascending q^-1 coefficient arrays ``(b, a)`` (the ``lfilter`` convention) or
        a SISO discrete-time python-control model.
    std : float
        Standard deviation of the white input ``e``.
    channels : int
        Number of independent channels (each filtered by ``F``).
    seed : None, int or numpy.random.Generator

    Examples
    --------
    >>> v = coloured_noise(5, ([1.0], [1.0, -0.9]), seed=0)
    >>> e = white_noise(5, seed=0)
    >>> bool(np.allclose(v, signal.lfilter([1.0], [1.0, -0.9], e)))
    True
    """
    b, a = _filter_arg("filter", filter)
    e = white_noise(N, std, channels, seed)
    return signal.lfilter(b, a, e, axis=0)


# --------------------------------------------------------------------------------------------
# simulation
# --------------------------------------------------------------------------------------------
def _noise_signal(noise, noise_model, seed, N, p, Ts):
    """The output disturbance v = H e as an (N, p) array (zeros without noise)."""
    if noise is None:
        if noise_model is not None:
            raise DataError("noise_model is given but noise is None; give noise (std or samples of e)")
        return np.zeros((N, p))
    try:
        scalar = np.ndim(noise) == 0
    except ValueError:  # ragged sequences
        raise DataError("noise must be a standard deviation or an array of samples of e") from None
    if scalar:
        std = as_float("noise", noise, 0.0)
        e = as_rng(seed).standard_normal((N, p)) * std
    else:
        e = as_real_array("noise", noise, ndim=(1, 2))
        if e.shape[0] != N or (e.ndim == 2 and e.shape[1] != p) or (e.ndim == 1 and p != 1):
            raise DataError(f"noise samples must have shape ({N},{' ' + str(p) if p > 1 else ''}) "
                            f"(N samples x {p} outputs), got {e.shape}")
        e = e.reshape(N, p)
    if noise_model is None:
        return e
    check_lti("noise_model", noise_model, Ts=Ts, discrete=True)
    H = noise_model
    if H.ninputs == 1 and H.noutputs == 1:
        pH = poles(H)
        if not is_stable_discrete(pH):
            raise DataError(f"noise_model must be stable; its poles {np.round(pH, 4).tolist()} include |z| >= 1")
        return np.column_stack([lsim(H, e[:, i]) for i in range(p)]).reshape(N, p)
    if H.ninputs != p or H.noutputs != p:
        raise DataError(f"noise_model must be SISO or {p}x{p} (one input and output per plant output), "
                        f"got {H.noutputs}x{H.ninputs}")
    pH = poles(H)
    if not is_stable_discrete(pH):
        raise DataError(f"noise_model must be stable; its poles {np.round(pH, 4).tolist()} include |z| >= 1")
    return lsim(H, e).reshape(N, p)


def _signal_arg(name, x, width, N=None):
    if x is None:
        return None
    arr = as_real_array(name, x, ndim=(1, 2))
    if arr.ndim == 1:
        if width != 1:
            raise DataError(f"{name} must have shape (N, {width}) for this loop, got {arr.shape}")
        arr = arr.reshape(-1, 1)
    if arr.shape[1] != width:
        raise DataError(f"{name} must have {width} column(s), got shape {arr.shape}")
    if N is not None and arr.shape[0] != N:
        raise DataError(f"{name} has {arr.shape[0]} samples, expected {N} (all signals must have equal length)")
    if arr.shape[0] < 2:
        raise DataError(f"{name} must have at least 2 samples, got {arr.shape[0]}")
    return arr


def _Ts_arg(Ts, plant):
    dt = dt_of(plant)
    if Ts is None:
        return dt
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    if plant.dt is not True and abs(Ts - dt) > 1e-9 * max(Ts, dt):
        raise DataError(f"Ts = {Ts} differs from the sampling time {dt} of the plant; they must be equal")
    return Ts


def _out(arr, ref):
    """Flatten (N, 1) to (N,) when the reference signal was one-dimensional/SISO."""
    return arr[:, 0] if ref == 1 else arr


def closed_loop(plant: LTIModel, controller: LTIModel, r1: ArrayLike | None = None, r2: ArrayLike | None = None,
                noise: float | ArrayLike | None = None, noise_model: LTIModel | None = None, seed: Seed = None,
                N: int | None = None, Ts: float | None = None, allow_unstable: bool = False, name: str = "closed loop",
                return_noise: bool = False) -> Any:
    """Simulate the loop ``y = G u + H e``, ``u = r1 + C (r2 - y)`` (negative feedback).

    The loop is simulated as one state-space interconnection (:func:`engines.lti.loop_ss` with
    the disturbance input, then :func:`engines.lti.lsim`), never by filtering signals through the
    plant or the controller alone: an unstable plant stabilised by ``C`` and an unstable controller
    (e.g. with an integrator) simulate exactly, from zero initial state.

    Parameters
    ----------
    plant : control.LTI
        Discrete-time plant G (p x m).
    controller : control.LTI
        Discrete-time controller C (m x p), same sampling time as the plant.
    r1 : array_like, shape (N,) or (N, m), optional
        Reference added at the plant input (controller output).
    r2 : array_like, shape (N,) or (N, p), optional
        Set-point in front of the controller.
    noise : float or array_like, optional
        White noise ``e``: its standard deviation (drawn with ``seed``) or its samples (N,) / (N, p).
    noise_model : control.LTI, optional
        Stable discrete-time ``H`` (SISO, applied per output, or p x p); ``v = H e``. Default 1.
    seed : None, int or numpy.random.Generator
        For ``noise`` given as a standard deviation.
    N : int, optional
        Number of samples when neither r1 nor r2 is given (noise-driven loop).
    Ts : float, optional
        Must equal the plant's sampling time if given (default: the plant's).
    allow_unstable : bool
        Simulate an unstable closed loop anyway (otherwise DataError naming the unstable poles).
    name : str
        Name of the returned data set.
    return_noise : bool
        Also return the output disturbance ``v`` (same shape as ``y``).

    Returns
    -------
    TimeData
        u, y and the given references (r1 / r2 only when given). ``(data, v)`` with ``return_noise``.

    Examples
    --------
    >>> G = control.tf([0, 0.5], [1, -0.9], 1.0)        # 0.5 q^-1 / (1 - 0.9 q^-1)
    >>> d = closed_loop(G, control.tf([0.4], [1], 1.0), r2=np.ones(3))
    >>> np.round(d.y, 3).tolist()                        # y(t) = 0.7 y(t-1) + 0.2 r2(t-1)
    [0.0, 0.2, 0.34]
    """
    check_lti("plant", plant, discrete=True)
    Ts = _Ts_arg(Ts, plant)
    check_lti("controller", controller, Ts=Ts, discrete=True)
    p, m = plant.noutputs, plant.ninputs
    if controller.ninputs != p or controller.noutputs != m:
        raise DataError(f"controller must be {m}x{p} (m inputs of the plant x p outputs) for a {p}x{m} plant, "
                        f"got {controller.noutputs}x{controller.ninputs}")
    R1 = _signal_arg("r1", r1, m)
    R2 = _signal_arg("r2", r2, p, None if R1 is None else R1.shape[0])
    if R1 is not None or R2 is not None:
        Nr = (R1 if R1 is not None else R2).shape[0]
        if N is not None and as_int("N", N, 2, MAX_SAMPLES) != Nr:
            raise DataError(f"N = {N} differs from the {Nr} samples of the references; leave N out or make them agree")
        N = Nr
    elif N is not None:
        N = as_int("N", N, 2, MAX_SAMPLES)
    elif noise is not None and np.ndim(noise) > 0:
        N = np.shape(noise)[0]
    else:
        raise DataError("give r1 and/or r2 (or N, or noise samples) to fix the number of samples")
    if N < 2:
        raise DataError(f"at least 2 samples are needed, got {N}")
    allow_unstable = bool(allow_unstable)
    L = loop_ss(ss_without_dummy_state(plant), ss_without_dummy_state(controller), with_noise=True)
    if not allow_unstable:
        _require_stable_loop(L)
    v = _noise_signal(noise, noise_model, seed, N, p, Ts)
    W = np.hstack([np.zeros((N, p)) if R2 is None else R2, np.zeros((N, m)) if R1 is None else R1, v])
    Y = lsim(L, W)
    y, u = Y[:, :p], Y[:, p:]
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(u))):
        raise DataError("the simulated loop diverged to inf/NaN (unstable closed loop); shorten N or stabilise the loop")
    # r1 / r2 are not None when R1 / R2 are not
    oned_u = m == 1 and (R1 is None or np.ndim(r1) == 1)  # type: ignore[arg-type]
    oned_y = p == 1 and (R2 is None or np.ndim(r2) == 1)  # type: ignore[arg-type]
    data = TimeData(_out(u, 1 if oned_u else 0), _out(y, 1 if oned_y else 0),
                    r1=None if R1 is None else _out(R1, 1 if oned_u else 0),
                    r2=None if R2 is None else _out(R2, 1 if oned_y else 0), Ts=Ts, name=name)
    if return_noise:
        return data, _out(v, 1 if oned_y else 0)
    return data


def _require_stable_loop(L):
    lam = np.linalg.eigvals(np.asarray(L.A, float)) if L.nstates else np.zeros(0)
    bad = unstable_poles(lam)
    if bad.size:
        raise DataError("the closed loop is unstable: poles "
                        f"{', '.join(f'{z:.4g}' for z in bad)} have |z| >= 1 (all closed-loop poles: "
                        f"{', '.join(f'{z:.4g}' for z in lam)}); pass allow_unstable=True to simulate anyway")


def open_loop(plant: LTIModel, u: ArrayLike, noise: float | ArrayLike | None = None,
              noise_model: LTIModel | None = None, seed: Seed = None, Ts: float | None = None,
              allow_unstable: bool = False, name: str = "open loop", return_noise: bool = False) -> Any:
    """Simulate ``y = G u + H e`` from zero initial state.

    Parameters
    ----------
    plant : control.LTI
        Discrete-time model G (p x m).
    u : array_like, shape (N,) or (N, m)
        Input samples.
    noise, noise_model, seed :
        As in :func:`closed_loop`.
    Ts : float, optional
        Must equal the plant's sampling time if given.
    allow_unstable : bool
        Simulate an unstable plant anyway (otherwise DataError naming the unstable poles).
    name : str
    return_noise : bool
        Also return ``v = H e``.

    Returns
    -------
    TimeData
        ``(data, v)`` with ``return_noise``.

    Examples
    --------
    >>> G = control.tf([0, 1.0], [1, -0.5], 1.0)
    >>> open_loop(G, np.ones(4)).y.tolist()
    [0.0, 1.0, 1.5, 1.75]
    """
    check_lti("plant", plant, discrete=True)
    Ts = _Ts_arg(Ts, plant)
    p, m = plant.noutputs, plant.ninputs
    if u is None:
        raise DataError("u is required (an array of input samples, N or N x m)")
    U = _signal_arg("u", u, m)
    N = U.shape[0]
    if not allow_unstable:
        lam = poles(plant)
        bad = unstable_poles(lam)
        if bad.size:
            raise DataError(f"the plant is unstable (poles {', '.join(f'{z:.4g}' for z in bad)} have |z| >= 1); "
                            "simulate it in closed loop, or pass allow_unstable=True")
    v = _noise_signal(noise, noise_model, seed, N, p, Ts)
    y = lsim(plant, U) + v
    if not np.all(np.isfinite(y)):
        raise DataError("the simulated output diverged to inf/NaN (unstable plant); shorten u")
    oned_u = m == 1 and np.ndim(u) == 1
    oned_y = p == 1 and oned_u
    data = TimeData(_out(U, 1 if oned_u else 0), _out(y, 1 if oned_y else 0), Ts=Ts, name=name)
    if return_noise:
        return data, _out(v, 1 if oned_y else 0)
    return data


def maglev_experiment(*args: Any, **kwargs: Any) -> tuple[TimeData, dict[str, Any]]:
    """The magnetic-suspension closed-loop experiment of [HVB] (ALGORITHMS §5.10 item 11).

    Thin wrapper: the scenario itself lives in :func:`engines.scenarios.maglev_experiment`; see
    its docstring for the arguments and the returned object.
    """
    from .scenarios import maglev_experiment as f

    return f(*args, **kwargs)
