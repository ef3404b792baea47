"""CLOSID non-parametric (spectral) method ([CL] §5; ALGORITHMS §2.6): ``x = r``, ``z = (y, u)``;
``G = Phi_yr / Phi_ur`` from windowed cross-covariances.
"""
from __future__ import annotations

import control
import numpy as np

from ..checks import as_int
from ..data import DataError, TimeData
from ..correlation import xcov
from ..estimate.structures import Estimate
from . import mimo as _mimo
from ..types import LTIModel, Progress
from .common import _progress
from .signals import _Ctrl, _Sig, _is_mimo, _reference, _the_reference

__all__ = ["spectral"]


# ============================================================================================
# 6. non-parametric (spectral) method  [CL §3]
# ============================================================================================
def _xcovs(b, signals, M):
    """R_ab(tau) = 1/N sum_t a(t + tau) b(t), tau = -M..M, for each a in ``signals`` (means
    removed): :func:`engines.correlation.xcov`."""
    return [xcov(a, b, M, remove_means=True) for a in signals]


def spectral(data: TimeData, controller: LTIModel | None = None, lag: int | None = None, n_freq: int = 128,
             period: int | None = None, progress: Progress = None) -> Estimate:
    """Non-parametric method: ``G = Phi_yr / Phi_ur`` from spectral estimates of ``r -> (y, u)``.

    Default Blackman-Tukey estimate with a Hamming lag window of ``lag`` lags at ``n_freq``
    frequencies ``pi k / n_freq`` (k = 1..n_freq, rad/sample). The default ``lag`` grows with N,
    ``min(N // 10, round(10 N^(1/5)))`` (:func:`engines.correlation.default_lag`, Ljung 1999 §6.4:
    bias and variance balanced, so the error keeps falling as N grows; 46, 72, 115 lags at
    N = 2k, 20k, 200k); the SITB ``spa`` default ``min(30, N // 10)`` stops improving beyond a few
    thousand samples. An explicit ``lag`` is used as given. With ``period=P`` the data are taken as periodic with period P
    (e.g. a multisine): the last whole periods are averaged in the DFT domain and the quotient is
    formed at the excited DFT lines; on noise-free steady-state data this is exact.

    The reference: ``r = r1 + C r2`` when a controller is given (via :func:`combined_excitation`;
    a prefilter of r does not change the quotient), else ``r1`` or ``r2`` alone, or ``r1 + r2``
    when both are present (any external signal uncorrelated with the noise serves).

    Multivariable data: ``x`` is all present references side by side and
    ``G = Phi_yx Phi_ux^+`` (needs ``Phi_ux`` of rank m at every frequency, so at least m
    reference channels; no controller needed). With ``period`` the per-line cross-spectra are
    averaged over the periods; a single periodic experiment (the same signal in every period)
    excites only one input direction per line, so it is refused (use the Blackman-Tukey
    estimate, or periods with different, e.g. orthogonal, multisines per block).

    Parameters
    ----------
    data : TimeData
    controller : control.LTI, optional
    lag : int, optional
        Lag-window width M (1 .. N - 1); default :func:`engines.correlation.default_lag`.
    n_freq : int
    period : int, optional
    progress : callable, optional

    Returns
    -------
    Estimate
        ``model`` a ``control.FrequencyResponseData`` (omega in rad/s, ``dt`` = Ts); ``details``:
        ``x`` (r), ``z`` (N x 2), ``omega``, ``Phi_yr``, ``Phi_ur``, ``Phi_rr``, ``object``
        (dict of the closed-loop estimates ``r->y`` and ``r->u``), ``plant_formula``.
    """
    cb = _progress(progress)
    if _is_mimo(data):
        msig = _mimo.MSig(data)
        if controller is not None:
            _mimo.MCtrl(controller, msig)
        return _mimo.spectral(msig, lag, n_freq, period, cb, _xcovs)
    sig = _Sig(data)
    if controller is not None:
        r, _ = _reference(sig, _Ctrl(controller, sig.Ts))
    elif sig.r1 is not None and sig.r2 is not None:
        r = sig.r1 + sig.r2
    else:
        r = _the_reference(sig).copy()
    u, y, N = sig.u, sig.y, sig.N
    if period is None:
        M, K, wn, win, E = _mimo.lag_window(N, lag, n_freq)
        cb(0.3, "cross-covariances")
        Ryr, Rur, Rrr = _xcovs(r, (y, u, r), M)
        Pyr = E @ (win * Ryr)
        Pur = E @ (win * Rur)
        Prr = (E @ (win * Rrr)).real
        settings = {"method": "blackman-tukey", "lag": M, "n_freq": K}
    else:
        P = as_int("period", period, 2, N)
        K = N // P
        if K < 1:
            raise DataError(f"period {P} is longer than the data (N = {N})")
        keep = K - 1 if K >= 2 else K  # drop the first whole period as transient when possible
        seg = slice(N - keep * P, N)
        Rf = np.fft.rfft(r[seg].reshape(keep, P), axis=1)
        Yf = np.fft.rfft(y[seg].reshape(keep, P), axis=1)
        Uf = np.fft.rfft(u[seg].reshape(keep, P), axis=1)
        Prr_all = np.mean(np.abs(Rf) ** 2, 0)
        lines = np.flatnonzero(Prr_all > 1e-10 * Prr_all.max())
        lines = lines[lines > 0]
        if lines.size == 0:
            raise DataError("spectral: the reference excites no frequency line in the period")
        Pyr = np.mean(Yf * np.conj(Rf), 0)[lines]
        Pur = np.mean(Uf * np.conj(Rf), 0)[lines]
        Prr = Prr_all[lines]
        wn = 2 * np.pi * lines / P
        settings = {"method": "periodic", "period": P, "periods_used": keep}
    if np.any(np.abs(Pur) == 0):
        raise DataError("spectral: the input is not excited by the reference at some frequency")
    H = Pyr / Pur
    omega = wn / sig.Ts
    model = control.FrequencyResponseData(H, omega, dt=sig.Ts)
    cb(1.0, "done")
    return Estimate(
        model=model, method="closid.spectral", settings=settings, data_name=sig.name,
        details={"x": r, "z": np.column_stack([y, u]), "omega": omega, "Phi_yr": Pyr, "Phi_ur": Pur,
                 "Phi_rr": Prr, "object": {"r_to_y": Pyr / Prr, "r_to_u": Pur / Prr},
                 "plant_formula": "G = Phi_yr / Phi_ur",
                 "steps": ("construct x = r, z = (y, u)", "spectral estimates Phi_yr, Phi_ur",
                           "plant G = Phi_yr / Phi_ur")},
    )
