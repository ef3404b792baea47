"""Sample cross-covariances: the one helper behind the correlation test, the residual test and the
spectral methods (Blackman-Tukey lag windows), and the default lag-window width of those methods.

``R_ab(tau) = 1/N sum_t a(t + tau) b(t)`` for ``tau = -M..M`` (ALGORITHMS §2.6, §2.9): a few lags by
one dot product each (cheaper than a transform of length 2N), many by ``scipy.signal.correlate``
with FFTs.
"""
from __future__ import annotations

import numpy as np
from scipy import signal

from .checks import as_int, as_real_array
from .types import ArrayLike, FloatArray

__all__ = ["xcov", "default_lag", "sandwich_covariance"]

#: up to this many lags (2M + 1) the lags are dot products; beyond, FFTs
DIRECT_LAGS = 65


def xcov(a: ArrayLike, b: ArrayLike, maxlag: int, remove_means: bool = False) -> FloatArray:
    """``R_ab(tau) = 1/N sum_t a(t + tau) b(t)``, ``tau = -maxlag..maxlag``.

    Parameters
    ----------
    a, b : array_like, shape (N,)
    maxlag : int
        M, at most N - 1.
    remove_means : bool
        Subtract the sample means first.

    Returns
    -------
    ndarray, shape (2M + 1,)

    Examples
    --------
    >>> xcov([1.0, 2.0, 3.0], [1.0, 0.0, 0.0], 1).tolist()     # R(-1) = a(0) b(1) / 3, ...
    [0.0, 0.3333333333333333, 0.6666666666666666]
    """
    a = as_real_array("a", a, ndim=1, min_len=1)
    b = as_real_array("b", b, ndim=1, min_len=1)
    if a.shape != b.shape:
        from .data import DataError

        raise DataError(f"a and b must have the same length, got {a.size} and {b.size}")
    N = a.size
    M = as_int("maxlag", maxlag, 0, N - 1)
    if remove_means:
        a, b = a - a.mean(), b - b.mean()
    if 2 * M + 1 <= DIRECT_LAGS:
        pos = [a[t:] @ b[: N - t] for t in range(M + 1)]       # a loop over lags, not samples
        neg = [a[: N - t] @ b[t:] for t in range(M, 0, -1)]
        return np.array(neg + pos) / N
    full = signal.correlate(a, b, mode="full", method="fft")
    return full[N - 1 - M: N + M] / N


def default_lag(N: int) -> int:
    """Default Blackman-Tukey lag-window width ``M = min(N // 10, round(10 N^(1/5)))``.

    The one default of every Blackman-Tukey estimate (:func:`engines.estimate.spectral`,
    :func:`engines.closid.spectral`, SISO and MIMO); an explicit ``lag`` bypasses it.

    Why this rule: for a Hamming (or Parzen) lag window of width M the bias of the estimate is
    proportional to ``1/M^2`` (``pi^2 / (2 M^2)`` times ``G''/2 + G' Phi_u' / Phi_u``) and its variance to
    ``M / N`` (``0.75 M / N * Phi_v / Phi_u``), Ljung 1999, §6.4 (Table 6.1). The mean-square error
    ``c1 / M^4 + c2 M / N`` is smallest for ``M ∝ N^(1/5)``; then bias and standard deviation both
    fall like ``N^(-2/5)``, about 2.5x per ten times more data, so the estimate is consistent. A
    fixed width (the SITB ``spa`` default ``min(30, N // 10)``) leaves the bias at its value for
    M = 30: the error levels off as N grows (median relative error on the closed-loop maglev plant,
    noise-free: 0.076, 0.080, 0.096 at N = 2k, 20k, 200k with M = 30; 0.064, 0.028, 0.0045 with
    this rule; tests/test_spectral_default.py). The price is a larger variance where the noise
    dominates at moderate N (up to ~1.4x the error of M = 30 there), which the falling bias
    repays as N grows.

    The constant 10 makes the rule meet ``N // 10`` at N ≈ 316, where the old default reached 30:
    below that both rules give ``N // 10`` (at least ten samples per lag), above it the width keeps
    growing (M = 46, 72, 115, 182 at N = 2,000, 20,000, 200,000, 2,000,000), so results at moderate
    N stay close to the old ones. The frequency resolution is about ``2 pi / M`` rad/sample: a
    resonance narrower than that (a pole of radius r with ``1 - r`` below about ``pi / M``) needs
    a larger explicit ``lag``.

    Parameters
    ----------
    N : int
        Number of samples (>= 0).

    Returns
    -------
    int
        M; 0 for N < 10 (too few samples for a lag window: the callers refuse).

    Examples
    --------
    >>> [default_lag(N) for N in (100, 300, 2_000, 20_000, 200_000)]
    [10, 30, 46, 72, 115]
    """
    N = as_int("N", N, 0, 2 ** 62)
    return min(N // 10, int(round(10.0 * N ** 0.2)))


def _parzen(M):
    """Parzen lag window ``w(0..M)``: its transform is non-negative, so the estimate stays PSD."""
    x = np.arange(M + 1) / (M + 1)
    return np.where(x <= 0.5, 1 - 6 * x ** 2 + 6 * x ** 3, 2 * (1 - x) ** 3)


def sandwich_covariance(psi: ArrayLike, v: ArrayLike, maxlag: int | None = None,
                        R: ArrayLike | None = None) -> FloatArray:
    """Parameter covariance ``R^-1 Q R^-1`` of a prediction-error estimate whose errors are coloured.

    For ``sum_t sum_i psi_i(t) v_i(t) = R (theta_hat - theta)`` (the linearised normal equations
    with gradients ``psi_i`` independent of the errors ``v_i``, as for output-error fits of
    open-loop or closed-loop objects driven by a reference), the covariance of the score is
    ``N Q`` with ``Q = sum_tau sum_ij R_psi_i psi_j(tau) R_v_i v_j(tau)`` (Ljung 1999, Thm 9.1 and
    eq. 9.42: ``P = R^-1 Q R^-1``); the error covariances are estimated from the residuals and
    weighted by a Parzen lag window of length ``maxlag`` (non-negative spectral window, so ``Q``
    is positive semi-definite). With white errors this is ``lambda R^-1``, the usual formula.

    Parameters
    ----------
    psi : array_like, shape (N, d) or (N, k, d)
        Gradients of the predictions (one row per sample; ``k`` error channels).
    v : array_like, shape (N,) or (N, k)
        Errors (residuals) of the channels.
    maxlag : int, optional
        Lag window length; default ``min(N // 10, 60)``.
    R : array_like, shape (d, d), optional
        ``sum_t sum_i psi_i psi_i^T`` unless given (e.g. a two-stage fit passes its stage-2 matrix).

    Returns
    -------
    ndarray, shape (d, d)

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> x, e = rng.standard_normal(4000), rng.standard_normal(4000)
    >>> P = sandwich_covariance(x[:, None], e, 20)          # white errors: lambda / sum x^2
    >>> bool(abs(P[0, 0] * (x @ x) - 1) < 0.1)
    True
    """
    from .data import DataError

    psi = as_real_array("psi", psi)
    if psi.ndim == 2:
        psi = psi[:, None, :]
    if psi.ndim != 3 or psi.shape[0] < 2 or psi.shape[2] < 1:
        raise DataError(f"psi must have shape (N, d) or (N, k, d) with N >= 2, got {psi.shape}")
    N, k, d = psi.shape
    v = as_real_array("v", v)
    if v.size != N * k:
        raise DataError(f"v must have shape (N,) or (N, k) = ({N}, {k}) like psi, got {v.shape}")
    v = v.reshape(N, k)
    M = min(N // 10, 60) if maxlag is None else as_int("maxlag", maxlag, 0, N - 1)
    if R is None:
        R = np.einsum("tid,tie->de", psi, psi)
    R = as_real_array("R", R, ndim=2)
    if R.shape != (d, d):
        raise DataError(f"R must be ({d}, {d}), got {R.shape}")
    w = _parzen(M)
    Q = np.zeros((d, d))
    flat = psi.reshape(N, k * d)
    for tau in range(M + 1):  # a loop over lags, not samples
        Gp = (flat[tau:].T @ flat[:N - tau]).reshape(k, d, k, d) / N
        Gv = (v[tau:].T @ v[:N - tau]) / N
        T = np.einsum("idje,ij->de", Gp, Gv)
        Q += w[tau] * (T if tau == 0 else T + T.T)
    Ri = np.linalg.pinv((R + R.T) / 2, rcond=1e-13, hermitian=True)
    P = Ri @ (N * Q) @ Ri
    return (P + P.T) / 2
