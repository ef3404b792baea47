"""Uncertainty of identified models from their parameter covariance (Gauss approximation).

For an estimate with parameters ``theta`` and covariance ``P`` a response ``g(theta)`` (frequency
response, step response, poles) has, to first order, covariance ``J P J^T`` with ``J = dg/dtheta``
at the estimate (Ljung 1999, §9.4: the "Gauss approximation formula", what SITB's ``bode(sys, 'sd')``,
``step`` and ``pzmap`` confidence regions use). ``J`` is computed by forward differences of the
model rebuilt from perturbed parameters (:func:`model_of`), one model per parameter, with a step
of ``1e-6`` of each parameter's size: the responses are smooth in ``theta``, so the error of the
difference is ~1e-6 relative, far below the band widths.

Supported: the open-loop structures (ARX and FIR with several inputs and outputs too, ARMAX, OE,
BJ), N4SID,
ORTTOOL fits (``orttool.fit``), and CLOSID's two-stage, indirect, dual-Youla and tailor-made
estimates through their object (``G = R / (1 - C R)`` for the indirect method,
``G = (N_x + D_c R) / (D_x - N_c R)`` for dual-Youla, ``G = N / D`` of the common-denominator
object of the coprime-factor method, with the object's parameters and covariance), and SISO
FREQID least-squares fits (``freqid.fit_ls``) through the real modal parameters and covariance of
``details["modal"]`` (:mod:`engines.freqid.uncertainty`; ``fit_max`` has none). Other estimates
raise DataError saying so.

CLOSID objects are fitted to reference-driven data whose errors are the loop-filtered noise, so
their covariances are not the textbook ``lambda R^-1`` when the structure has no noise model:
output-error (OE, FIR) objects of the indirect and dual-Youla methods and the coprime-factor
object get :func:`sandwich_covariance` (Ljung 1999, Thm 9.1), the two-stage plant the covariance
of the joint two-step estimator with the sensitivity (stage-1) error propagated
(:func:`two_stage_covariance`).

Bands: magnitude ``|G| -+ z sd(|G|)``, phase ``arg G -+ z sd(arg G)`` with
``d|G| = Re(conj(G) dG) / |G|``, ``d arg G = Im(conj(G) dG) / |G|^2`` and ``z`` the two-sided
normal quantile of ``confidence``; step responses ``s -+ z sd(s)``; poles: the 2x2 covariance of
``(Re p, Im p)`` of each pole and its ellipse of level ``confidence`` (chi-square with 2 degrees
of freedom; for a real pole of a real model only ``Re p`` varies: an interval).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import control
import numpy as np
from scipy import stats

from ..checks import as_float, as_int, as_real_array
from ..correlation import sandwich_covariance  # public here too (defined in the core: N4SID uses it)
from ..data import DataError
from ..types import ArrayLike, FloatArray, LTIModel

if TYPE_CHECKING:
    from .structures import Estimate

__all__ = ["model_of", "bode_bands", "step_bands", "pole_ellipses", "sandwich_covariance", "BodeBands",
           "StepBands", "PoleEllipses"]

_REL_STEP = 1e-6


@dataclass
class BodeBands:
    """Confidence bands of a frequency response; arrays shaped like the response ((K,) or (p, m, K)).

    ``phase`` in degrees (unwrapped along frequency); ``std_magnitude`` and ``std_phase`` (degrees)
    are the Gauss-approximation standard deviations.
    """

    omega: np.ndarray
    H: np.ndarray
    magnitude: np.ndarray
    phase: np.ndarray
    magnitude_low: np.ndarray
    magnitude_high: np.ndarray
    phase_low: np.ndarray
    phase_high: np.ndarray
    std_magnitude: np.ndarray
    std_phase: np.ndarray
    confidence: float


@dataclass
class StepBands:
    """Step response ``y`` (shape (n,) or (n, p, m)) at times ``t`` with ``low``/``high`` bands and ``std``."""

    t: np.ndarray
    y: np.ndarray
    low: np.ndarray
    high: np.ndarray
    std: np.ndarray
    confidence: float


@dataclass
class PoleEllipses:
    """Poles and their confidence ellipses.

    ``covariances`` (n, 2, 2) of ``(Re p, Im p)``; ``ellipses`` (n, 2, n_points) points
    ``(Re, Im)`` of each ellipse (a segment for a real pole); ``scale`` the chi-square radius.
    """

    poles: np.ndarray
    covariances: np.ndarray
    ellipses: np.ndarray
    confidence: float
    scale: float


# --------------------------------------------------------------------------------------------
# the model as a function of the parameters
# --------------------------------------------------------------------------------------------
def _orders(settings, *names, default_nk=1):
    return [settings.get(n, default_nk if n == "nk" else 0) for n in names]


def _poly_model(est, theta):
    from .arx import _tf_miso

    s, Ts = est.settings, est.model.dt
    kind = est.method
    if kind in ("ARX", "FIR"):
        na = s.get("na", 0)
        nb, nk = s["nb"], s.get("nk", 1 if kind == "ARX" else 0)
        m = est.model.ninputs
        nbs = list(nb) if isinstance(nb, (list, tuple)) else [nb] * m
        nks = list(nk) if isinstance(nk, (list, tuple)) else [nk] * m
        A = np.r_[1.0, theta[:na]]
        Bs, o = [], na
        for n, k in zip(nbs, nks):
            Bs.append(np.r_[np.zeros(k if n else max(k, 1)), theta[o:o + n]])
            o += n
        return _tf_miso(Bs, A, Ts)
    na, nb, nc, nd, nf, nk = _orders(s, "na", "nb", "nc", "nd", "nf", "nk")
    o = np.cumsum([0, na, nb, nc, nd, nf])
    A = np.r_[1.0, theta[o[0]:o[1]]]
    B = np.r_[np.zeros(nk if nb else max(nk, 1)), theta[o[1]:o[2]]]
    F = np.r_[1.0, theta[o[4]:o[5]]]
    return _tf_miso([B], np.convolve(A, F), Ts)


def _mimo_arx_model(est, theta):
    """Several outputs: ``parameters`` stacked per output row i, ``A_i1..A_ip (1..na), B_i1..B_im``."""
    from .arx import left_mfd_ss

    Apm0, Bpm0 = np.asarray(est.details["A"]), np.asarray(est.details["B"])
    p, m = Bpm0.shape[0], Bpm0.shape[1]
    s = est.settings
    na = s.get("na", 0)
    nb, nk = s["nb"], s.get("nk", 1 if est.method == "ARX" else 0)
    nbs = list(nb) if isinstance(nb, (list, tuple)) else [nb] * m
    nks = list(nk) if isinstance(nk, (list, tuple)) else [nk] * m
    rows = theta.reshape(p, -1)
    Apm, Bpm = np.zeros_like(Apm0), np.zeros_like(Bpm0)
    Apm[:, :, 0] = np.eye(p)
    for i in range(p):  # output rows
        for j in range(p):
            Apm[i, j, 1:] = rows[i, j * na:(j + 1) * na]
        o = p * na
        for j, (n, k) in enumerate(zip(nbs, nks)):
            Bpm[i, j, k:k + n] = rows[i, o:o + n]
            o += n
    return left_mfd_ss(Apm, Bpm, est.model.dt)


def model_of(estimate: Estimate, theta: ArrayLike) -> LTIModel:
    """The estimate's model rebuilt from a parameter vector ``theta`` (same layout as ``parameters``).

    Parameters
    ----------
    estimate : Estimate
        One of the supported estimates (module docstring).
    theta : array_like
        Parameter vector.

    Returns
    -------
    control.LTI

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> from engines.estimate import OE
    >>> u = np.random.default_rng(0).standard_normal(300)
    >>> est = OE(1, 1).fit(u, lfilter([0, 0.5], [1, -0.8], u))
    >>> model_of(est, [1.0, -0.5]).dcgain().item()
    2.0
    """
    from .structures import Estimate

    if not isinstance(estimate, Estimate):
        raise DataError(f"estimate must be an engines.estimate.Estimate, got {type(estimate).__name__}")
    theta0, cov0 = _band_parameters(estimate)
    if theta0 is None or cov0 is None:
        raise DataError(f"the {estimate.method} estimate has no parameter covariance, so it has no "
                        "confidence bands")
    theta = as_real_array("theta", theta, ndim=1)
    if theta.size != np.size(theta0):
        raise DataError(f"theta has {theta.size} entries but the estimate has {np.size(theta0)} "
                        "parameters")
    m = estimate.method
    if m == "freqid.ls":
        from ..lti import modal_model

        sc = estimate.details.get("ss_covariance")
        if sc is not None:   # a multivariable fit: entries of its state space
            from .subspace import _unpack

            A, B, C, D, _ = _unpack(theta, sc["n"], sc["m"], sc["p"], sc["feedthrough"], False)
            return control.ss(A, B, C, D, sc["dt"] or 0)
        return modal_model(estimate.details["modal"], theta)
    if m in ("ARX", "FIR", "ARMAX", "OE", "BJ"):
        if np.ndim(estimate.details.get("A", 0)) == 3:  # a MIMO ARX keeps its (p, p, na+1) A
            return _mimo_arx_model(estimate, theta)
        return _poly_model(estimate, theta)
    if m == "N4SID":
        from .subspace import _unpack

        M = estimate.model
        n, p, q = M.nstates, M.noutputs, M.ninputs
        s = estimate.settings
        A, B, C, D, _ = _unpack(theta, n, q, p, s["feedthrough"], estimate.details["kalman"] == "estimated")
        return control.ss(A, B, C, D, M.dt)
    if m == "orttool.fit":
        M = estimate.model
        return control.ss(M.A, M.B, theta[1:][None, :], [[theta[0]]], M.dt)
    if m == "closid.two_stage":
        return model_of(estimate.details["object_estimate"], theta)
    if m == "closid.tailor_made":
        from ..lti import tf_q
        s = estimate.settings
        nf, nk = s["nf"], s["nk"]
        return tf_q(np.r_[np.zeros(nk), theta[nf:]], np.r_[1.0, theta[:nf]], estimate.model.dt)
    if m == "closid.indirect":
        from ..lti import q_coeffs, tf_q
        from ..poly import padd, pmul

        R = model_of(estimate.details["object_estimate"], theta)
        br, ar = q_coeffs(R)
        c = estimate.settings["controller"]
        nc, dc = np.asarray(c["num"], float), np.asarray(c["den"], float)
        # G = R / (1 - C R) = b_R d_c / (a_R d_c - b_R n_c)
        return tf_q(pmul(br, dc), padd(pmul(ar, dc), -pmul(br, nc)), estimate.model.dt)
    if m == "closid.dual_youla":
        from ..lti import q_coeffs, tf_q
        from ..poly import padd, pmul

        beta, alpha = q_coeffs(model_of(estimate.details["object_estimate"], theta))
        Fc, Fx = estimate.details["controller_factors"], estimate.details["auxiliary_factors"]
        # G = (N_x + D_c R) / (D_x - N_c R) with N = n/f, D = d/f and R = beta/alpha ([DY] eq. 18)
        num = padd(pmul(Fc.f, Fx.n, alpha), pmul(Fx.f, Fc.d, beta))
        den = padd(pmul(Fc.f, Fx.d, alpha), -pmul(Fx.f, Fc.n, beta))
        return tf_q(num, den, estimate.model.dt)
    if m == "closid.coprime":
        from ..lti import tf_q

        st = estimate.settings["structure"]
        kind = st.get("structure")
        if kind not in ("ARX", "OE", "FIR"):
            raise DataError(f"confidence bands of coprime estimates with a {kind} object are not available")
        nf = {"ARX": st.get("na", 0), "OE": st.get("nf", 0), "FIR": 0}[kind]
        nb, nk = st["nb"], st.get("nk", 0 if kind == "FIR" else 1)
        sy, su = estimate.details["scales"]
        # theta = [f, b, c] of y/sy = b/f x, u/su = c/f x; G = N / D = (sy b) / (su c)
        return tf_q(np.r_[np.zeros(nk), theta[nf:nf + nb]] * sy, theta[nf + nb:] * su, estimate.model.dt)
    raise DataError(f"confidence bands of {m} estimates are not available")


def _band_parameters(estimate):
    """``(theta, covariance)`` the bands use: the estimate's, or a FREQID fit's modal ones."""
    modal = estimate.details.get("modal") if estimate.method == "freqid.ls" else None
    if modal is None and estimate.method == "freqid.ls":
        modal = estimate.details.get("ss_covariance")
    if modal is not None:
        return modal["theta"], modal["covariance"]
    return estimate.parameters, estimate.covariance


def _check(estimate):
    """DataError unless the estimate is supported and has a covariance (model_of checks both)."""
    from .structures import Estimate

    theta = _band_parameters(estimate)[0] if isinstance(estimate, Estimate) else None
    model_of(estimate, theta if theta is not None else [])


def _jacobian(estimate, fn):
    """Value of ``fn(model)`` (an array) at the estimate and its forward-difference Jacobian (..., d)."""
    theta, cov = _band_parameters(estimate)
    theta = np.asarray(theta, float).ravel()
    g0 = np.asarray(fn(model_of(estimate, theta)))
    J = np.zeros(g0.shape + (theta.size,), dtype=g0.dtype)
    cov = np.asarray(cov, float)
    sd = np.sqrt(np.clip(np.diag(cov), 0, None))
    for k in range(theta.size):  # one model per parameter
        if sd[k] == 0:
            continue  # a parameter without variance contributes nothing
        h = _REL_STEP * max(abs(theta[k]), sd[k])
        th = theta.copy()
        th[k] += h
        J[..., k] = (np.asarray(fn(model_of(estimate, th))) - g0) / h
    return g0, J, cov


def _quad(J, cov):
    """``diag(J cov J^T)`` over the last axis of J (real)."""
    return np.clip(np.einsum("...k,kl,...l->...", J, cov, J), 0, None)


def _z(confidence):
    conf = as_float("confidence", confidence, 0.0, 1.0)
    if not 0 < conf < 1:
        raise DataError(f"confidence must lie strictly between 0 and 1, got {conf}")
    return conf, float(stats.norm.ppf(0.5 + conf / 2))


def bode_bands(estimate: Estimate, omega: ArrayLike | None = None, confidence: float = 0.95) -> BodeBands:
    """Magnitude and phase confidence bands of an estimate's frequency response.

    Parameters
    ----------
    estimate : Estimate
        With ``parameters`` and ``covariance`` (module docstring for the supported methods).
    omega : array_like, optional
        Frequencies in rad/s (default: the evaluation views' grid).
    confidence : float
        Two-sided level in (0, 1).

    Returns
    -------
    BodeBands

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> from engines.estimate import ARX
    >>> rng = np.random.default_rng(0)
    >>> u, e = rng.standard_normal(1000), 0.1 * rng.standard_normal(1000)
    >>> est = ARX(1, 1).fit(u, lfilter([0, 0.5], [1, -0.8], u) + lfilter([1], [1, -0.8], e))
    >>> b = bode_bands(est, [0.1, 1.0])
    >>> bool(np.all(b.magnitude_low < b.magnitude) and np.all(b.magnitude < b.magnitude_high))
    True
    """
    from ..lti import default_omega, freqresp

    conf, z = _z(confidence)
    _check(estimate)
    if omega is None:
        omega = default_omega([estimate.model])
    w = as_real_array("omega", np.atleast_1d(omega), ndim=1, min_len=1)
    if np.any(w <= 0) or (estimate.model.dt and np.any(w > np.pi / estimate.model.dt * (1 + 1e-12))):
        raise DataError("omega must be positive (and at most pi/Ts for a discrete-time model)")
    siso = estimate.model.ninputs == 1 and estimate.model.noutputs == 1

    def resp(M):
        H = freqresp(M, w)
        return H[0, 0] if siso else H

    H, J, cov = _jacobian(estimate, resp)
    mag = np.abs(H)
    safe = np.where(mag > 0, mag, 1.0)
    Jm = np.real(np.conj(H)[..., None] * J) / safe[..., None]
    Jp = np.imag(np.conj(H)[..., None] * J) / (safe ** 2)[..., None]
    sm = np.sqrt(_quad(Jm, cov))
    sp = np.degrees(np.sqrt(_quad(Jp, cov)))
    phase = np.degrees(np.unwrap(np.angle(H), axis=-1))
    return BodeBands(w, H, mag, phase, np.clip(mag - z * sm, 0, None), mag + z * sm, phase - z * sp, phase + z * sp,
                     sm, sp, conf)


def step_bands(estimate: Estimate, n: int = 100, confidence: float = 0.95) -> StepBands:
    """Step response of an estimate's model with confidence bands (``n`` samples).

    Returns
    -------
    StepBands

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> from engines.estimate import OE
    >>> rng = np.random.default_rng(1)
    >>> u = rng.standard_normal(800)
    >>> est = OE(1, 1).fit(u, lfilter([0, 0.5], [1, -0.8], u) + 0.1 * rng.standard_normal(800))
    >>> s = step_bands(est, 60)
    >>> bool(s.low[-1] < 2.5 < s.high[-1])   # the true steady state 0.5 / 0.2
    True
    """
    from ..lti import lsim

    conf, z = _z(confidence)
    n = as_int("n", n, 2, 1_000_000)
    _check(estimate)
    M0 = estimate.model
    if not M0.dt:
        raise DataError("step_bands needs a discrete-time model")
    m, p = M0.ninputs, M0.noutputs

    def step(M):
        out = np.empty((n, p, m))
        for j in range(m):
            U = np.zeros((n, m))
            U[:, j] = 1.0
            out[:, :, j] = lsim(M, U)
        return out[:, 0, 0] if m == p == 1 else out

    y, J, cov = _jacobian(estimate, step)
    sd = np.sqrt(_quad(J, cov))
    return StepBands(np.arange(n) * M0.dt, y, y - z * sd, y + z * sd, sd, conf)


def pole_ellipses(estimate: Estimate, confidence: float = 0.95, n_points: int = 64) -> PoleEllipses:
    """Poles of an estimate's model with confidence ellipses of ``(Re p, Im p)``.

    Each pole of the nominal model is followed to the nearest pole of every perturbed model, which
    gives its derivative w.r.t. each parameter.

    Returns
    -------
    PoleEllipses

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> from engines.estimate import ARX
    >>> rng = np.random.default_rng(2)
    >>> u, e = rng.standard_normal(2000), 0.1 * rng.standard_normal(2000)
    >>> est = ARX(2, 1).fit(u, lfilter([0, 1.0], [1, -1.2, 0.5], u) + lfilter([1], [1, -1.2, 0.5], e))
    >>> pe = pole_ellipses(est)
    >>> pe.poles.size, pe.ellipses.shape
    (2, (2, 2, 64))
    """
    from ..lti import poles as lti_poles

    conf = _z(confidence)[0]
    n_points = as_int("n_points", n_points, 4, 10_000)
    _check(estimate)
    p0 = np.sort_complex(np.asarray(lti_poles(estimate.model), complex))

    def follow(M):
        q = np.asarray(lti_poles(M), complex)
        if q.size == 0:
            return np.zeros((p0.size, 2))
        idx = np.argmin(np.abs(q[None, :] - p0[:, None]), axis=1)
        return np.column_stack([q[idx].real, q[idx].imag])

    _, J, cov = _jacobian(estimate, follow)
    C2 = np.einsum("nik,kl,njl->nij", J, cov, J)  # (n, 2, 2)
    scale = float(np.sqrt(stats.chi2.ppf(conf, 2)))
    t = np.linspace(0, 2 * np.pi, n_points)
    circle = np.vstack([np.cos(t), np.sin(t)])
    ell = np.empty((p0.size, 2, n_points))
    for i in range(p0.size):  # loop over poles (2x2 eigen-decompositions)
        w, V = np.linalg.eigh((C2[i] + C2[i].T) / 2)
        ell[i] = np.array([[p0[i].real], [p0[i].imag]]) + scale * (V * np.sqrt(np.clip(w, 0, None))) @ circle
    return PoleEllipses(p0, C2, ell, conf, scale)


# --------------------------------------------------------------------------------------------
# covariances that stay valid when the noise model is wrong (CLOSID objects)
# --------------------------------------------------------------------------------------------
_OUTPUT_ERROR = ("OE", "FIR")


def _pe_orders(est):
    s = est.settings
    if est.method == "FIR":
        return 0, s["nb"], 0, 0, 0, s.get("nk", 0)
    return tuple(_orders(s, "na", "nb", "nc", "nd", "nf", "nk"))


def _siso_poly(est):
    """True for a SISO polynomial estimate (the structures of engines.estimate's PEM)."""
    return (est is not None and est.method in ("ARX", "FIR", "ARMAX", "OE", "BJ") and est.parameters is not None
            and np.ndim(est.details.get("A")) != 3 and est.model.ninputs == 1 and est.model.noutputs == 1)


def _pe_residual(est, theta, x, z):
    from .pem import _PEM

    return _PEM(np.asarray(x, float), np.asarray(z, float), *_pe_orders(est)).residual(theta)[2]


def _gradient(fn, theta, linear=False):
    """``fn(theta)`` (N,) or (N, k) and ``-d fn / d theta`` (..., d) by central differences
    (forward differences, exact up to rounding, when ``fn`` is affine in ``theta``)."""
    theta = np.asarray(theta, float)
    e0 = np.asarray(fn(theta))
    psi = np.empty(e0.shape + (theta.size,))
    for k, h in enumerate(1e-6 * np.maximum(np.abs(theta), 1e-3)):  # one residual per parameter
        tp, tm = theta.copy(), theta.copy()
        tp[k] += h
        tm[k] -= 0 if linear else h
        psi[..., k] = ((e0 if linear else np.asarray(fn(tm))) - np.asarray(fn(tp))) / (h if linear else 2 * h)
    return e0, psi


def _pe_gradient(est, x, z):
    """Residuals ``eps`` (N,) and gradients ``psi = -d eps / d theta`` (N, d) of a SISO PEM fit."""
    return _gradient(lambda th: _pe_residual(est, th, x, z), est.parameters, linear=est.method in ("ARX", "FIR"))


def object_covariance(est: Estimate, x: ArrayLike, z: ArrayLike) -> np.ndarray | None:
    """Covariance of an output-error (OE, FIR) object fit ``x -> z`` robust to coloured errors.

    CLOSID objects are driven by the reference, but their errors are the loop-filtered noise
    (e.g. ``S H e`` for the indirect method), never white: the output-error estimate stays
    consistent, but ``lambda R^-1`` is not its covariance. Other structures model the noise and
    keep their covariance (returned unchanged); so do estimates without one.
    """
    if not _siso_poly(est) or est.method not in _OUTPUT_ERROR or est.covariance is None:
        return est.covariance
    eps, psi = _pe_gradient(est, x, z)
    return sandwich_covariance(psi, eps)


def two_stage_covariance(stage1: Estimate, r: ArrayLike, u: ArrayLike, stage2: Estimate, x: ArrayLike,
                         z: ArrayLike) -> FloatArray | None:
    """Covariance of the two-stage plant parameters with the stage-1 (sensitivity) error propagated.

    The two stages are one M-estimator (Newey & McFadden 1994, Handbook of Econometrics IV,
    §6 "two-step estimators"; the closed-loop case: Forssell & Ljung 1999, Automatica 35, §6):
    stage 1 solves ``sum psi_1 eps_1 = 0`` for ``eta`` (``r -> u``), stage 2
    ``sum psi_2 eps_2(theta, x(eta)) = 0`` for ``theta`` (``x = S(eta) r -> z``). Linearised,
    ``R_2 dtheta = sum psi_2 eps_2 + K R_1^-1 sum psi_1 eps_1`` with ``K = sum psi_2 (d eps_2/d eta)^T``,
    so ``theta`` is driven by two error channels, ``(psi_2, eps_2)`` and
    ``(psi_1 R_1^-1 K^T, eps_1)``, whose coloured and mutually correlated errors
    (``S H e`` and ``-C S H e``) enter through :func:`sandwich_covariance`. ``d eps_2 / d eta``
    by central differences of the simulated input.

    Returns ``None`` unless both stages are SISO polynomial estimates (then the caller keeps the
    stage-2 covariance).
    """
    from ..lti import q_coeffs
    from scipy.signal import lfilter

    if not (_siso_poly(stage1) and _siso_poly(stage2)) or stage1.covariance is None or stage2.covariance is None:
        return None
    e1, psi1 = _pe_gradient(stage1, r, u)
    e2, psi2 = _pe_gradient(stage2, x, z)
    eta, theta = np.asarray(stage1.parameters, float), np.asarray(stage2.parameters, float)

    def eps2(et):
        b, a = q_coeffs(model_of(stage1, et))
        return _pe_residual(stage2, theta, lfilter(b, a, r), z)

    D = -_gradient(eps2, eta, linear=stage1.method == "FIR")[1]  # x is linear in FIR taps
    R1, R2 = psi1.T @ psi1, psi2.T @ psi2
    K = psi2.T @ D
    chan1 = psi1 @ np.linalg.pinv(R1, rcond=1e-13, hermitian=True) @ K.T
    return sandwich_covariance(np.stack([psi2, chan1], axis=1), np.column_stack([e2, e1]), R=R2)


def coprime_covariance(theta: ArrayLike, nf: int, nb: int, nk: int, x: ArrayLike, ys: ArrayLike,
                       us: ArrayLike) -> FloatArray:
    """Covariance of the coprime-factor object ``ys = b/f x``, ``us = c/f x`` (output-error fit).

    ``theta = [f_1..f_nf, b, c]`` as :func:`engines.closid.coprime` fits it (scaled channels); the
    two channels' errors ``S H e`` and ``-C S H e`` are coloured and correlated, so the covariance
    is :func:`sandwich_covariance` of both channels, not ``lambda (J^T J)^-1``.
    """
    from scipy.signal import lfilter

    def res(th):
        f = np.r_[1.0, th[:nf]]
        b = np.r_[np.zeros(nk), th[nf:nf + nb]]
        return np.column_stack([ys - lfilter(b, f, x), us - lfilter(th[nf + nb:], f, x)])

    e, psi = _gradient(res, theta)
    return sandwich_covariance(psi, e)
