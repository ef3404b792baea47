"""The frequency-domain and generic evaluation views (CLOSID views 6 and 7, FREQID, ORTTOOL), as data.

:func:`frequency_grid` (the grid shared by data and models), :func:`frequency_response` and
:func:`bode` of plant models, :func:`poles_zeros`, :func:`impulse_response` and
:func:`prediction_error` (one step ahead, or simulation without a noise model).
"""
from __future__ import annotations

from typing import Any

import control
import numpy as np

from ..checks import as_float, as_int, as_real_array
from ..data import DataError, FreqData, TimeData
from ..lti import as_ss, dt_of, freqresp, is_discrete, is_stable_discrete, lsim, q_coeffs
from ..lti import N_OMEGA, default_omega, poles_and_zeros
from ..types import ArrayLike, FloatArray, LTIModel
from .common import MAX_RESPONSE_SAMPLES, _eig, _model, _name
from .results import Bode, FrequencyResponse, ImpulseResponse, PoleZero, PredictionError

__all__ = ["bode", "frequency_response", "poles_zeros", "impulse_response", "prediction_error",
           "frequency_grid"]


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
