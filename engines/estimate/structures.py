"""Open-loop estimators: what CLOSID and ORTTOOL delegated to Matlab's System Identification Toolbox.

Structures follow the SITB order conventions (DESIGN.md):

* ``A = 1 + a1 q^-1 + ... + a_na q^-na``
* ``B = b1 q^-nk + ... + b_nb q^-(nk+nb-1)``
* ``C = 1 + c1 q^-1 + ...``, ``D = 1 + d1 q^-1 + ...``, ``F = 1 + f1 q^-1 + ...``

and the general model ``A(q) z = B(q)/F(q) x + C(q)/D(q) e`` with ``e`` white:

========  ===========================  ==========================================
ARX       ``A z = B x + e``             linear least squares (normal equations)
FIR       ``z = B x + e``               linear least squares
ARMAX     ``A z = B x + C e``           prediction-error method (PEM)
OE        ``z = B/F x + e``             PEM
BJ        ``z = B/F x + C/D e``         PEM
N4SID     state space, innovation form  subspace (PO-MOESP) + least squares (engines.estimate.subspace)
========  ===========================  ==========================================

Each structure is a small frozen dataclass with ``.fit(x, z, Ts=1.0, progress=None) -> Estimate``;
``x`` is the input, ``z`` the output of the object to identify (for a plain open-loop fit u and y;
CLOSID passes its constructed signals). ``spectral`` gives a nonparametric frequency response.

How the numbers are obtained
----------------------------
* Least squares (ARX, FIR) never forms the N x d regressor: every entry of the normal equations is
  a sum of lagged products ``sum_t s_p(t - i) s_q(t - j)``. For each pair of signals only the first
  row and column are computed as dot products of shifted slices (in cache-sized chunks); the rest
  follows exactly from ``G[i, j] = G[i-1, j-1] + head - tail`` (one sample enters, one leaves the
  window). The scaled normal equations are solved by Cholesky when their condition number is below
  ``1e8`` (then the squared condition costs at most ~1e-8 relative accuracy); otherwise by a
  chunked QR of the scaled regressor (TSQR: QR of 8192-row blocks stacked onto the running R, never
  more than one block in memory), and DataError when the regressor's condition exceeds ``1e10``.
* PEM (ARMAX, OE, BJ) minimises ``sum eps(t)^2`` with zero initial conditions by Levenberg-Marquardt.
  Every column of the Jacobian is a delayed copy of one of five filtered signals (``lfilter``), so
  ``J^T J`` and ``J^T eps`` are computed with the same lagged-product sums (no N x d Jacobian,
  which is why this is a small LM of its own rather than ``scipy.optimize.least_squares``);
  Nielsen's damping update and a one-point quadratic line search along each accepted step (it
  stops the oscillation of Gauss-Newton on under-modelled noise). Steps that would make
  C, D or F unstable are rejected (the damping is raised); initial C, D, F are made stable by
  reflecting roots into the unit circle. Initialisation: ARX + one instrumental-variable step for
  ``B/F``; Hannan-Rissanen (long AR, then least squares with the estimated innovations) for
  ``C`` and ``D``. Covariance ``lambda (J^T J)^-1`` at the optimum, ``lambda = V / (N - d)``.
"""
from __future__ import annotations

import control
import numpy as np
from scipy import signal

from ..checks import as_choice, as_int, as_real_array
from ..data import DataError, TimeData
from ..correlation import default_lag
from ..types import ArrayLike, JSONDict, Progress, Structure
from .arx import ARX, FIR, _progress, _signals
from .lagged import _dots
from .pem import ARMAX, BJ, OE
from .result import Estimate, nrmse_fit

__all__ = [
    "Estimate", "ARX", "ARMAX", "OE", "BJ", "FIR", "N4SID", "spectral", "nrmse_fit",
    "structure_from_dict",
]


# --------------------------------------------------------------------------------------------
# nonparametric frequency response
# --------------------------------------------------------------------------------------------
def _xcorr(a, b, M):
    """``c[k] = sum_t a(t) b(t - k)`` for ``k = 0..M`` (dot products for few lags, else FFT)."""
    N = a.shape[0]
    if M <= 64:
        bp = np.concatenate([np.zeros(M), b])  # b(t - k) = bp(t - k + M), zero before the start
        return _dots(a, bp, [0] * (M + 1), list(range(M, -1, -1)), N)
    from scipy import fft

    n = fft.next_fast_len(N + M + 1, real=True)
    return fft.irfft(fft.rfft(a, n) * np.conj(fft.rfft(b, n)), n)[:M + 1]


def spectral(x: ArrayLike | TimeData, z: ArrayLike | None = None, Ts: float = 1.0, method: str = "blackman-tukey",
             lag: int | None = None, omega: ArrayLike | None = None, n_freq: int = 128, nperseg: int | None = None,
             progress: Progress = None) -> Estimate:
    """Nonparametric frequency response ``G = Phi_zx / Phi_x`` with coherence (SITB ``spa``).

    Parameters
    ----------
    x, z : array_like or TimeData
        Input and output samples (SISO), or a TimeData as ``x``.
    Ts : float
        Sampling period (> 0).
    method : {"blackman-tukey", "welch"}
        ``"blackman-tukey"`` (default, as SITB ``spa``): biased covariance estimates for lags
        ``|k| <= lag``, Hamming lag window ``w(k) = 0.54 + 0.46 cos(pi k / lag)``, Fourier sums at
        ``omega``. ``"welch"``: ``scipy.signal.csd`` / ``welch`` with a Hann window of ``nperseg``
        samples and 50 % overlap, on the FFT grid (``omega`` is then ignored).
    lag : int, optional
        Lag-window width M (Blackman-Tukey); default ``min(N // 10, round(10 N^(1/5)))``
        (:func:`engines.correlation.default_lag`: grows with N so that bias and variance both
        vanish, Ljung 1999 §6.4; SITB's fixed ``min(30, N // 10)`` leaves a bias that does not
        fall with N). An explicit ``lag`` is used as given.
    omega : array_like, optional
        Frequencies in rad/s in ``(0, pi/Ts]``; default ``n_freq`` points ``pi k / (n_freq Ts)``,
        ``k = 1..n_freq`` (up to Nyquist).
    n_freq : int
        Number of default frequencies.
    nperseg : int, optional
        Welch segment length; default ``min(256, N // 8)``.
    progress : callable, optional

    Returns
    -------
    Estimate
        ``model`` a ``control.FrequencyResponseData`` (rad/s, ``dt = Ts``); ``details`` holds
        ``coherence`` (``|Phi_zx|^2 / (Phi_x Phi_z)``), ``Phi_x``, ``Phi_z``, ``Phi_zx`` and ``std``,
        the asymptotic standard deviation of G, ``sqrt(sum w^2 / N * Phi_v / Phi_x)`` with
        ``Phi_v = Phi_z (1 - coherence)`` (Ljung 1999, §6.4; for Welch ``sum w^2`` is replaced
        by ``N / number of segments``).

    Notes
    -----
    Means are not removed (detrend the data first). ``Phi`` are two-sided spectra per sample
    (``Phi_x = sum_k R_x(k) e^{-i omega k Ts}``).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> u = np.random.default_rng(0).standard_normal(20000)
    >>> y = lfilter([0, 0.5], [1, -0.5], u)
    >>> est = spectral(u, y, lag=60)
    >>> bool(est.details["coherence"].min() > 0.99)
    True
    """
    report = _progress(progress)
    x, z, Ts, name = _signals(x, z, Ts)
    N = x.shape[0]
    method = as_choice("method", method, ("blackman-tukey", "welch"))
    if N < 20:
        raise DataError(f"spectral needs at least 20 samples, got N = {N}")
    report(0.0, "spectral: covariances")
    with np.errstate(over="ignore", invalid="ignore"):  # overflow shows as inf, checked below
        if method == "blackman-tukey":
            M = as_int("lag", default_lag(N) if lag is None else lag, 1, min(N - 1, 100_000))
            if omega is None:
                n_freq = as_int("n_freq", n_freq, 1, 100_000)
                w_rad = np.pi * np.arange(1, n_freq + 1) / n_freq
            else:
                w_rad = as_real_array("omega", np.atleast_1d(omega), ndim=1, min_len=1) * Ts
                if np.any(w_rad <= 0) or np.any(w_rad > np.pi * (1 + 1e-12)):
                    raise DataError(f"omega must lie in (0, pi/Ts] = (0, {np.pi / Ts:.6g}] rad/s")
            k = np.arange(M + 1)
            # biased covariances R(k) = 1/N sum_t a(t) b(t-k), k = 0..M
            Rxx = _xcorr(x, x, M) / N
            Rzz = _xcorr(z, z, M) / N
            Rzx_p = _xcorr(z, x, M) / N  # E z(t) x(t-k)
            Rzx_m = _xcorr(x, z, M) / N  # E z(t) x(t+k), i.e. lag -k
            win = 0.54 + 0.46 * np.cos(np.pi * k / M)
            cosm = np.cos(np.outer(w_rad, k))
            sinm = np.sin(np.outer(w_rad, k))
            wk = win.copy()
            wk[0] = 0.5  # the k = 0 term counted once in the two one-sided sums below
            Phi_x = 2 * cosm @ (wk * Rxx)
            Phi_z = 2 * cosm @ (wk * Rzz)
            Phi_zx = (cosm @ (wk * (Rzx_p + Rzx_m))) - 1j * (sinm @ (wk * (Rzx_p - Rzx_m)))
            cw = float(win[0] ** 2 + 2 * np.sum(win[1:] ** 2))
            settings = {"method": method, "lag": M, "n_freq": int(w_rad.size)}
        else:
            nper = as_int("nperseg", min(256, N // 8) if nperseg is None else nperseg, 8, N)
            f, Pxx = signal.welch(x, nperseg=nper, return_onesided=True, detrend=False)
            _, Pzz = signal.welch(z, nperseg=nper, return_onesided=True, detrend=False)
            _, Pxz = signal.csd(x, z, nperseg=nper, return_onesided=True, detrend=False)  # conj(X) Z
            keep = f > 0
            w_rad = 2 * np.pi * f[keep]
            # one-sided densities are doubled except at the Nyquist frequency: back to two-sided
            half = np.where(np.isclose(f[keep], 0.5), 1.0, 0.5)
            Phi_x, Phi_z, Phi_zx = Pxx[keep] * half, Pzz[keep] * half, Pxz[keep] * half
            nseg = max(1, 1 + (N - nper) // (nper // 2))
            cw = N / nseg
            settings = {"method": method, "nperseg": nper}
    if not (np.all(np.isfinite(Phi_x)) and np.all(np.isfinite(Phi_z)) and np.all(np.isfinite(Phi_zx))):
        raise DataError("spectral: the covariance sums overflow; the data are too large, scale them")
    if np.any(Phi_x <= 0):
        raise DataError("spectral: the input spectrum is zero at some frequency (the input is zero or "
                        "not exciting); use a richer input or fewer frequencies")
    G = Phi_zx / Phi_x
    coh = np.clip(np.abs(Phi_zx) ** 2 / (Phi_x * np.maximum(Phi_z, 1e-300)), 0.0, 1.0)
    Phi_v = np.maximum(Phi_z * (1 - coh), 0.0)
    std = np.sqrt(cw / N * Phi_v / Phi_x)
    om = w_rad / Ts
    model = control.FrequencyResponseData(G, om, dt=Ts)
    report(1.0, "spectral: done")
    return Estimate(model=model, method="spectral", settings=settings, details={
        "omega": om, "coherence": coh, "Phi_x": Phi_x, "Phi_z": Phi_z, "Phi_zx": Phi_zx, "std": std},
        data_name=name)


def structure_from_dict(d: JSONDict) -> Structure:
    """Rebuild a structure from its ``settings()`` dict (used by session files).

    Examples
    --------
    >>> structure_from_dict(OE(2, 2).settings())
    OE(nb=2, nf=2, nk=1, maxiter=100)
    """
    kinds = {"ARX": ARX, "ARMAX": ARMAX, "OE": OE, "BJ": BJ, "FIR": FIR, "N4SID": N4SID}
    if not isinstance(d, dict):
        raise DataError(f"a structure dict is needed, got {type(d).__name__}")
    d = dict(d)
    kind = d.pop("structure", None)
    if kind not in kinds:
        raise DataError(f"structure must be one of {', '.join(kinds)}, got {kind!r}")
    try:
        return kinds[kind](**d)
    except TypeError as exc:
        raise DataError(f"invalid {kind} settings {d}: {exc}") from None


# subspace state-space estimation lives in its own module (one module per concept); re-exported
# here so that every structure is importable from engines.estimate
from .subspace import N4SID  # noqa: E402
