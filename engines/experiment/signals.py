"""Excitation signals for identification experiments, their crest factor and their spectrum.

Every generator returns a plain float array whose amplitude limit is exact: ``max |x| ==
amplitude`` (binary signals take exactly the values ``+- amplitude``). Periodic kinds (PRBS,
multisine) are built on the DFT grid of their period, so one period has a line spectrum that is
exactly zero off the chosen lines; :func:`spectrum` returns those lines and their powers.

The register and the Schroeder construction are those of :mod:`engines.simulate` (reused, not
copied); this module adds the amplitude-limited forms, the crest-factor minimisation of
Van der Ouderaa, Schoukens & Renneboog (1988), a band-limited random binary signal (the ``rbs``
of Matlab's ``idinput``) and a swept sine.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal as _signal

from ..checks import MAX_SAMPLES, as_choice, as_float, as_int, as_real_array
from ..data import DataError
from .. import simulate as _sim
from ..types import ArrayLike, FloatArray, ComplexArray, Seed

__all__ = ["prbs", "rbs", "multisine", "chirp", "crest_factor", "spectrum", "Spectrum"]

#: default iterations of the clipping algorithm of ``multisine(..., phases="min_crest")``
MIN_CREST_ITERATIONS = 200


def _amp(amplitude: object) -> float:
    a = as_float("amplitude", amplitude, 0.0, strict_min=True)
    return a


def prbs(N: int | None = None, n_bits: int = 10, clock: int = 1, amplitude: float = 1.0,
         seed: Seed = None) -> FloatArray:
    """Maximum-length pseudo-random binary sequence with values exactly ``+- amplitude``.

    Period ``clock * (2**n_bits - 1)`` samples (the register of :func:`engines.simulate.prbs`,
    feedback taps of a primitive polynomial). Over one period the sequence has
    ``2**(n_bits - 1)`` samples at ``+amplitude`` (for ``clock = 1``) and its circular
    autocorrelation is ``amplitude**2`` at lag 0 and ``-amplitude**2 / (2**n_bits - 1)`` at every
    other lag.

    Parameters
    ----------
    N : int, optional
        Number of samples; default one period.
    n_bits : int
        Register length, 2 to 30.
    clock : int
        Samples per register step (>= 1): a low-pass PRBS for ``clock > 1``.
    amplitude : float
        The signal takes the values ``+- amplitude`` (> 0).
    seed : None, int or numpy.random.Generator
        Picks the nonzero initial register state; None starts from all ones.

    Returns
    -------
    ndarray, shape (N,)

    Examples
    --------
    >>> x = prbs(n_bits=4, amplitude=2.0)
    >>> x.size, sorted(set(x.tolist()))
    (15, [-2.0, 2.0])
    """
    n_bits = as_int("n_bits", n_bits, 2, 30)
    clock = as_int("clock", clock, 1, MAX_SAMPLES)
    period = clock * (2 ** n_bits - 1)
    N = period if N is None else as_int("N", N, 1, MAX_SAMPLES)
    return _sim.prbs(N, nbits=n_bits, clock=clock, amplitude=_amp(amplitude), seed=seed)


def rbs(N: int, band: tuple[float, float] = (0.0, np.pi), amplitude: float = 1.0, Ts: float = 1.0,
        seed: Seed = None) -> FloatArray:
    """Band-limited random binary signal (Matlab ``idinput(..., 'rbs', band)``).

    White Gaussian noise is band-passed by zeroing its DFT outside ``band`` (rad/s), then the
    sign is taken: the values are exactly ``+- amplitude``; most of the power stays in the band
    (the sign adds some outside it).

    Parameters
    ----------
    N : int
        Number of samples (>= 2).
    band : (float, float)
        Pass band ``(w_low, w_high)`` in rad/s, ``0 <= w_low < w_high <= pi/Ts``.
    amplitude : float
    Ts : float
        Sampling period (s).
    seed : None, int or numpy.random.Generator

    Returns
    -------
    ndarray, shape (N,)

    Examples
    --------
    >>> x = rbs(500, band=(0.0, 0.5), seed=1)
    >>> sorted(set(x.tolist()))
    [-1.0, 1.0]
    """
    N = as_int("N", N, 2, MAX_SAMPLES)
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    b = as_real_array("band", band, ndim=1)
    nyq = np.pi / Ts
    if b.size != 2 or not (0.0 <= b[0] < b[1] <= nyq * (1 + 1e-12)):
        raise DataError(f"band must be (w_low, w_high) in rad/s with 0 <= w_low < w_high <= pi/Ts = {nyq:g}, "
                        f"got {band!r}")
    a = _amp(amplitude)
    rng = _sim.as_rng(seed)
    w = np.fft.rfftfreq(N, d=Ts) * 2 * np.pi
    keep = (w >= b[0] - 1e-12 * nyq) & (w <= b[1] + 1e-12 * nyq)
    if not np.any(keep[1:]):
        raise DataError(f"band [{b[0]:g}, {b[1]:g}] rad/s contains no DFT line of an {N}-sample record "
                        f"(spacing {2 * np.pi / (N * Ts):g} rad/s); widen the band or lengthen N")
    X = np.fft.rfft(rng.standard_normal(N))
    X[~keep] = 0.0
    X[0] = 0.0  # zero mean before the sign: a balanced binary signal
    x = np.fft.irfft(X, n=N)
    # exact zeros (probability zero, but a constant band could give them) go to +amplitude
    return np.where(x >= 0.0, a, -a)


def _peak(x: np.ndarray, a: float) -> FloatArray:
    """x scaled to peak exactly a (the scaling alone may miss it by an ulp)."""
    j = int(np.argmax(np.abs(x)))
    out = np.clip(x * (a / abs(x[j])), -a, a)
    out[j] = np.copysign(a, x[j])
    return out


def _lines(N: int, Ts: float, band: object, lines: object) -> np.ndarray:
    """DFT line indices k (1 <= k < N/2) from a band (rad/s) or explicit line indices."""
    kmax = (N - 1) // 2
    dw = 2 * np.pi / (N * Ts)
    if (band is None) == (lines is None):
        raise DataError("give exactly one of band (w_low, w_high) in rad/s or lines (DFT line indices k, "
                        "frequencies 2 pi k / (N Ts))")
    if band is not None:
        lo_hi = as_real_array("band", band, ndim=1)
        if lo_hi.size != 2 or not 0 <= lo_hi[0] <= lo_hi[1]:
            raise DataError(f"band must be (w_low, w_high) with 0 <= w_low <= w_high (rad/s), got {band!r}")
        grid = np.arange(1, kmax + 1)
        inband = (grid * dw >= lo_hi[0] * (1 - 1e-9)) & (grid * dw <= lo_hi[1] * (1 + 1e-9))
        if not np.any(inband):
            raise DataError(f"the band [{lo_hi[0]:g}, {lo_hi[1]:g}] rad/s holds no DFT line of a {N}-sample period "
                            f"(lines every {dw:g} rad/s up to {kmax * dw:g}); widen it or lengthen the period")
        return grid[inband]
    k_arr = as_real_array("lines", lines, ndim=1, min_len=1, atleast_1d=True)
    if np.any(k_arr != np.round(k_arr)) or np.any(k_arr < 1) or np.any(k_arr > kmax):
        raise DataError(f"lines must be integers from 1 to {kmax} (DFT lines below Nyquist of an "
                        f"{N}-sample period), got {k_arr.tolist()[:10]}")
    k = np.unique(k_arr.astype(int))
    if k.size != k_arr.size:
        raise DataError("lines must be distinct")
    return k


def _from_lines(P: int, k: np.ndarray, mag: np.ndarray, phi: np.ndarray) -> FloatArray:
    X = np.zeros(P // 2 + 1, complex)
    X[k] = mag * np.exp(1j * phi) * P / 2
    return np.fft.irfft(X, n=P)


def _min_crest(P: int, k: np.ndarray, mag: np.ndarray, phi0: np.ndarray, iterations: int) -> np.ndarray:
    """Iterative clipping (Van der Ouderaa, Schoukens & Renneboog 1988): clip the time signal,
    keep the phases of its spectrum on the lines, restore the amplitudes; keep the best phases."""
    phi = phi0.copy()
    best_phi, best_cf = phi.copy(), np.inf
    for it in range(iterations):
        x = _from_lines(P, k, mag, phi)
        peak = np.max(np.abs(x))
        cf = peak / np.sqrt(np.mean(x * x))
        if cf < best_cf - 1e-12:
            best_cf, best_phi = cf, phi.copy()
        # clip level: from 0.9 of the peak towards 0.7 of it as the iteration proceeds (deeper
        # clipping moves the phases further; the shallow end refines)
        level = peak * (0.9 - 0.2 * it / max(iterations - 1, 1))
        X = np.fft.rfft(np.clip(x, -level, level))
        phi = np.angle(X[k])
    return best_phi


def multisine(N: int, Ts: float = 1.0, band: tuple[float, float] | None = None, lines: ArrayLike | None = None,
              amplitude: float = 1.0, phases: str | ArrayLike = "schroeder", weights: ArrayLike | None = None,
              period: int | None = None, seed: Seed = None, iterations: int = MIN_CREST_ITERATIONS) -> FloatArray:
    """Periodic multisine on the DFT grid, scaled so that its peak is exactly ``amplitude``.

    ``x(t) = c sum_k w_k cos(2 pi k t / P + phi_k)`` over one period of ``P`` samples, repeated to
    ``N`` samples; ``c`` makes ``max |x| = amplitude``. The spectrum of a period is zero off the
    chosen lines.

    Parameters
    ----------
    N : int
        Number of samples (the period, unless ``period`` is given).
    Ts : float
        Sampling period (s).
    band : (float, float), optional
        Every grid line ``2 pi k / (P Ts)`` with ``band[0] <= w <= band[1]`` (rad/s).
    lines : array_like of int, optional
        Instead of ``band``: the line indices ``k`` (1 <= k < P/2).
    amplitude : float
        Peak value of the signal (> 0).
    phases : {"schroeder", "random", "min_crest"} or array_like
        Schroeder phases ``-pi k (k - 1) / K``; uniform random phases (``seed``); ``min_crest``:
        Schroeder phases improved by iterative clipping (Van der Ouderaa, Schoukens & Renneboog
        1988), the lowest crest factor found in ``iterations`` steps; or the phases (rad).
    weights : array_like, optional
        Relative amplitude of each line (default flat).
    period : int, optional
        Period in samples (>= 3, default ``N``).
    seed : None, int or numpy.random.Generator
        For random phases.
    iterations : int
        Clipping iterations of ``min_crest``.

    Returns
    -------
    ndarray, shape (N,)

    Examples
    --------
    >>> x = multisine(256, band=(0.2, 1.0), amplitude=0.5, phases="min_crest")
    >>> float(np.max(np.abs(x)))
    0.5
    >>> s = spectrum(x)
    >>> bool(np.all((s.omega >= 0.2) & (s.omega <= 1.0)))
    True
    """
    N = as_int("N", N, 3, MAX_SAMPLES)
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    P = N if period is None else as_int("period", period, 3, MAX_SAMPLES)
    k = _lines(P, Ts, band, lines)
    K = k.size
    if weights is None:
        mag = np.ones(K)
    else:
        mag = as_real_array("weights", weights, ndim=(0, 1))
        mag = np.full(K, float(mag)) if mag.ndim == 0 else mag
        if mag.size != K or np.any(mag < 0) or not np.any(mag > 0):
            raise DataError(f"weights must be {K} non-negative values (one per line), not all zero; got {mag.size}")
    iterations = as_int("iterations", iterations, 1, 100_000)
    if isinstance(phases, str):
        kind = as_choice("phases", phases, ("schroeder", "random", "min_crest"))
        j = np.arange(1, K + 1)
        schroeder = -np.pi * j * (j - 1) / K
        if kind == "random":
            phi = _sim.as_rng(seed).uniform(0, 2 * np.pi, K)
        elif kind == "schroeder":
            phi = schroeder
        else:
            phi = _min_crest(P, k, mag, schroeder, iterations)
    else:
        phi = as_real_array("phases", phases, ndim=1)
        if phi.size != K:
            raise DataError(f"phases must have one value per line ({K}), got {phi.size}")
    one = _from_lines(P, k, mag, phi)
    return np.resize(_peak(one, _amp(amplitude)), N)


def chirp(N: int, Ts: float = 1.0, band: tuple[float, float] = (0.0, np.pi), amplitude: float = 1.0,
          method: str = "linear") -> FloatArray:
    """Swept sine from ``band[0]`` to ``band[1]`` rad/s over ``N`` samples, ``|x| <= amplitude``.

    Parameters
    ----------
    N : int
    Ts : float
    band : (float, float)
        Start and end frequency (rad/s), ``0 <= w < pi/Ts``; ``w0 > 0`` for ``"logarithmic"``.
    amplitude : float
        Peak (reached at t = 0: the sweep starts at a crest).
    method : {"linear", "logarithmic"}

    Examples
    --------
    >>> x = chirp(200, band=(0.05, 2.0), amplitude=3.0)
    >>> float(x[0]), bool(np.max(np.abs(x)) <= 3.0)
    (3.0, True)
    """
    N = as_int("N", N, 2, MAX_SAMPLES)
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    method = as_choice("method", method, ("linear", "logarithmic"))
    b = as_real_array("band", band, ndim=1)
    nyq = np.pi / Ts
    if b.size != 2 or not (0.0 <= b[0] <= nyq and 0.0 <= b[1] <= nyq):
        raise DataError(f"band must be (w_start, w_end) in rad/s within [0, pi/Ts = {nyq:g}], got {band!r}")
    if method == "logarithmic" and (b[0] <= 0 or b[1] <= 0):
        raise DataError("a logarithmic chirp needs band frequencies > 0")
    t = np.arange(N) * Ts
    T = max((N - 1) * Ts, Ts)
    f0, f1 = b / (2 * np.pi)
    if method == "logarithmic" and f0 == f1:
        x = np.cos(2 * np.pi * f0 * t)
    else:
        x = _signal.chirp(t, f0=f0, t1=T, f1=f1, method=method)
    return _peak(x, _amp(amplitude))


def crest_factor(x: ArrayLike) -> float:
    """Crest factor ``max |x| / rms(x)`` (1 for a binary signal, sqrt(2) for one sine).

    Examples
    --------
    >>> round(crest_factor(np.cos(2 * np.pi * np.arange(100) / 10)), 6)
    1.414214
    """
    v = as_real_array("x", x, ndim=1, min_len=1)
    if not np.all(np.isfinite(v)):
        raise DataError("x must be finite")
    rms = float(np.sqrt(np.mean(v * v)))
    if rms == 0.0:
        raise DataError("x is identically zero: its crest factor is undefined")
    return float(np.max(np.abs(v)) / rms)


@dataclass
class Spectrum:
    """Line spectrum of a periodic signal (:func:`spectrum`).

    Attributes
    ----------
    omega : ndarray
        Frequencies of the lines carrying power, rad/s, in [0, pi/Ts].
    power : ndarray
        Power of each line: the mean square of its sinusoid (``a**2 / 2`` for ``a cos(w t + phi)``;
        the squared mean for the line at 0); ``power.sum()`` is the mean square of the signal.
    coefficients : ndarray
        Complex DFT coefficients ``X_k / P`` of those lines (one-sided), for cross-spectra.
    index : ndarray
        DFT line indices k (``omega = 2 pi k / (period Ts)``).
    period : int
        Period in samples the lines refer to.
    Ts : float
    """

    omega: np.ndarray
    power: np.ndarray
    coefficients: np.ndarray
    index: np.ndarray
    period: int
    Ts: float

    @property
    def mean_square(self) -> float:
        return float(self.power.sum())


def spectrum(x: ArrayLike, Ts: float = 1.0, period: int | None = None, tol: float = 1e-10) -> Spectrum:
    """Lines and powers of a periodic signal (one period averaged over the whole periods present).

    Parameters
    ----------
    x : array_like, shape (N,)
    Ts : float
    period : int, optional
        Period in samples; default ``len(x)`` (the record taken as one period).
    tol : float
        Lines whose power is below ``tol`` times the largest are left out.

    Returns
    -------
    Spectrum

    Examples
    --------
    >>> s = spectrum(np.cos(2 * np.pi * 3 * np.arange(32) / 32))
    >>> s.index.tolist(), np.round(s.power, 12).tolist()
    ([3], [0.5])
    """
    v = as_real_array("x", x, ndim=1, min_len=2)
    if not np.all(np.isfinite(v)):
        raise DataError("x must be finite")
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    P = v.size if period is None else as_int("period", period, 2, v.size)
    tol = as_float("tol", tol, 0.0, 1.0)
    n = v.size // P
    one = v[: n * P].reshape(n, P).mean(axis=0)
    X = np.fft.rfft(one) / P
    w = np.full(X.size, 2.0)
    w[0] = 1.0
    if P % 2 == 0:
        w[-1] = 1.0
    pw = w * np.abs(X) ** 2
    keep = np.flatnonzero(pw > tol * max(pw.max(), 1e-300)) if pw.max() > 0 else np.zeros(0, int)
    return Spectrum(omega=2 * np.pi * keep / (P * Ts), power=pw[keep], coefficients=X[keep], index=keep,
                    period=P, Ts=Ts)


def _dft_lines(x: np.ndarray) -> tuple[np.ndarray, ComplexArray, np.ndarray]:
    """(omega rad/sample, X_k/P, weights) of every one-sided line of one period (internal)."""
    P = x.size
    X = np.fft.rfft(x) / P
    w = np.full(X.size, 2.0)
    w[0] = 1.0
    if P % 2 == 0:
        w[-1] = 1.0
    return 2 * np.pi * np.arange(X.size) / P, X, w
