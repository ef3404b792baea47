"""Sample cross-covariances: the one helper behind the correlation test, the residual test and the
spectral methods (Blackman-Tukey lag windows).

``R_ab(tau) = 1/N sum_t a(t + tau) b(t)`` for ``tau = -M..M`` (ALGORITHMS §2.6, §2.9): a few lags by
one dot product each (cheaper than a transform of length 2N), many by ``scipy.signal.correlate``
with FFTs.
"""
from __future__ import annotations

import numpy as np
from scipy import signal

from .checks import as_int, as_real_array
from .types import ArrayLike, FloatArray

__all__ = ["xcov"]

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
