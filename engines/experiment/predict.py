"""Prediction, before the experiment, of the parameter covariance an identification method will give.

Asymptotic theory of prediction-error / least-squares estimates (Ljung 1999, §9.3-9.4): with
``psi = -d eps / d theta`` at the limit estimate ``theta*``,

    sqrt(N) (theta_N - theta*) -> N(0, P),   P = R^-1 Q R^-1,   R = E psi psi',

``Q = lim 1/N E [sum_t psi(t) eps(t)] [sum_s psi(s) eps(s)]'``. For white ``eps`` uncorrelated with
past ``psi`` (the system in the model set with a correct noise model) ``Q = lambda R`` and
``P = lambda R^-1`` -- the textbook form; output-error objects of the CLOSID methods and the
Holmberg filtered least squares have coloured errors, so the general form is used throughout.

Everything is computed from spectra, never by simulating. Each signal of the experiment (u, y,
the CLOSID signals x and z, the regressors) is a linear filter of the excitation (deterministic:
the lines of one period of the reference, :func:`~engines.experiment.signals.spectrum`) and of
the white Gaussian noise ``e`` (variance ``lambda``). A signal is carried as its line amplitudes
``D_k`` and its noise transfer ``E(e^{jw})`` on a dense uniform frequency grid (midpoint rule,
spectrally accurate for these periodic integrands) plus the line frequencies. Then, with the
one-sided line weights ``w_k`` (1 at 0 and Nyquist, else 2),

* ``E a b = sum_k w_k Re(D_a conj D_b) + (lambda / pi) int_0^pi Re(E_a conj E_b) dw``,
* ``Q`` has the terms of a deterministic signal times a Gaussian one (``lambda sum_k w_k Re(...)``)
  and the fourth-moment terms of two Gaussian factors (Isserlis; ``lambda^2 / pi int ...``).

Methods: ``"open"`` (open loop, ARX or OE), the CLOSID methods ``"indirect"``, ``"dual_youla"``,
``"two_stage"`` (their object fitted with ARX or OE, the same signals as :mod:`engines.closid`),
and ``"holmberg"`` (the filtered least squares of :func:`engines.robust.filtered_ls` with a given
data filter). Least squares (ARX, Holmberg) need not have the system in the model set: their
``theta*`` is solved from the spectra. OE needs the true object in the model set (``theta*`` =
the true object's coefficients).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import control
import numpy as np
from scipy import stats

from ..checks import MAX_SAMPLES, as_choice, as_float, as_int, as_real_array
from ..data import DataError
from ..estimate import ARX, OE
from ..estimate.uncertainty import BodeBands
from ..lti import check_lti, q_coeffs, stable_poles
from ..poly import pmul, padd, roots, is_stable_poly, trim
from ..robust import (RST, DRegion, Ellipsoid, PlantStructure, design, ellipsoid_from_covariance,
                      robust_margin)
from ..closid import cancel_common_factors, deadbeat_auxiliary, normalized_coprime, polynomial_coprime
from .signals import Spectrum, _dft_lines
from ..types import ArrayLike, ComplexArray, FloatArray, LTIModel, StructureSpec

__all__ = ["predict", "Prediction", "METHODS", "GRID"]

#: the methods :func:`predict` knows
METHODS = ("open", "indirect", "dual_youla", "two_stage", "holmberg")
#: default number of points of the dense frequency grid on (0, pi)
GRID = 4096
#: samples the Holmberg filtered LS drops at the start (engines.robust's default)
_HOLMBERG_SKIP = 10


# --------------------------------------------------------------------------------------------
# linear signals: line amplitudes and noise transfer
# --------------------------------------------------------------------------------------------
class _Freq:
    """The frequencies: dense midpoint grid on (0, pi) and the excitation lines (rad/sample)."""

    def __init__(self, lines: np.ndarray, weights: np.ndarray, M: int):
        self.M = M
        self.dense = np.pi * (np.arange(M) + 0.5) / M
        self.lines = lines
        self.weights = weights
        self.all = np.concatenate([self.dense, lines])
        self.zi_all = np.exp(-1j * self.all)
        self.zi_lines = np.exp(-1j * lines)

    def poly(self, p: np.ndarray, lines_only: bool = False) -> ComplexArray:
        """p(e^{-jw}) (ascending q^-1 coefficients) on all frequencies (or the lines only)."""
        zi = self.zi_lines if lines_only else self.zi_all
        out = np.zeros(zi.shape, complex)
        for c in np.asarray(p, float)[::-1]:
            out = out * zi + c
        return out


class _Lin:
    """A signal: line amplitudes D (K,) and noise transfer E (M + K,) from e."""

    __slots__ = ("D", "E")

    def __init__(self, D: ComplexArray, E: ComplexArray):
        self.D, self.E = D, E

    def __add__(self, o: _Lin) -> _Lin:
        return _Lin(self.D + o.D, self.E + o.E)

    def __sub__(self, o: _Lin) -> _Lin:
        return _Lin(self.D - o.D, self.E - o.E)

    def scale(self, c: float) -> _Lin:
        return _Lin(c * self.D, c * self.E)

    def filt(self, f: _Freq, num: ArrayLike, den: ArrayLike = (1.0,)) -> _Lin:
        Hall = f.poly(np.atleast_1d(np.asarray(num, float))) / f.poly(np.atleast_1d(np.asarray(den, float)))
        return _Lin(self.D * Hall[f.M:], self.E * Hall)

    def resp(self, f: _Freq, H: ComplexArray) -> _Lin:
        return _Lin(self.D * H[f.M:], self.E * H)


def _moments(sig: list[_Lin], f: _Freq, lam: float) -> FloatArray:
    """E s_i s_j for the signals (n x n)."""
    D = np.array([s.D for s in sig])
    E = np.array([s.E[: f.M] for s in sig])
    det = ((D * f.weights) @ D.conj().T).real
    sto = lam * (E @ E.conj().T).real / f.M
    return det + sto


def _Q(psi: list[_Lin], eps: _Lin, f: _Freq, lam: float) -> FloatArray:
    """lim 1/N cov(sum_t psi(t) eps(t)) for Gaussian noise and deterministic excitation."""
    M, w = f.M, f.weights
    D = np.array([s.D for s in psi])
    El = np.array([s.E[M:] for s in psi])
    Ed = np.array([s.E[:M] for s in psi])
    De, Eel, Eed = eps.D, eps.E[M:], eps.E[:M]
    # deterministic x Gaussian terms: lambda sum_k w_k Re(a_k conj(b_k) conj(C_k) D_k)
    t1 = ((D * (w * np.abs(Eel) ** 2)) @ D.conj().T).real
    t2 = ((D * (w * np.conj(De) * np.conj(Eel))) @ El.T).real
    t4 = ((El.conj() * (w * np.abs(De) ** 2)) @ El.T).real
    det = lam * (t1 + t2 + t2.T + t4)
    # Gaussian x Gaussian (Isserlis): lambda^2 / pi int_0^pi Re(...)
    s5 = ((Ed * np.abs(Eed) ** 2) @ Ed.conj().T).real
    s6 = ((Ed * np.conj(Eed) ** 2) @ Ed.T).real
    sto = lam ** 2 * (s5 + s6) / M
    Q = det + sto
    return 0.5 * (Q + Q.T)


# --------------------------------------------------------------------------------------------
# arguments
# --------------------------------------------------------------------------------------------
def _plant(plant: Any) -> tuple[np.ndarray, np.ndarray, float | None]:
    if isinstance(plant, control.LTI):
        check_lti("plant", plant, discrete=True, siso=True)
        b, a = q_coeffs(plant)
        return b, a, (1.0 if plant.dt is True else float(plant.dt))
    if isinstance(plant, (tuple, list)) and len(plant) == 2:
        b = as_real_array("plant numerator", plant[0], ndim=1, min_len=1, atleast_1d=True)
        a = as_real_array("plant denominator", plant[1], ndim=1, min_len=1, atleast_1d=True)
        if a[0] == 0:
            raise DataError("plant: the denominator (ascending q^-1) must have a nonzero constant term")
        if b[0] != 0:
            raise DataError("plant must be strictly proper (numerator b[0] = 0): the loop needs a delay")
        return b / a[0], a / a[0], None
    raise DataError("plant must be a discrete SISO python-control model or a (b, a) pair of ascending "
                    f"q^-1 coefficient arrays, got {type(plant).__name__}")


def _noise(noise: Any, Ts: float | None) -> tuple[float, np.ndarray, np.ndarray]:
    """(lambda, c, d): v = (c/d) e with E e^2 = lambda."""
    if isinstance(noise, (int, float, np.integer, np.floating)) and not isinstance(noise, bool):
        s = as_float("noise", noise, 0.0, strict_min=True)
        return s * s, np.ones(1), np.ones(1)
    if isinstance(noise, (tuple, list)) and len(noise) == 2:
        s = as_float("noise[0] (standard deviation of e)", noise[0], 0.0, strict_min=True)
        H = noise[1]
        if isinstance(H, control.LTI):
            check_lti("noise[1] (noise model H)", H, Ts=Ts, discrete=True, siso=True)
            c, d = q_coeffs(H)
        elif isinstance(H, (tuple, list)) and len(H) == 2:
            c = as_real_array("noise model numerator", H[0], ndim=1, min_len=1, atleast_1d=True)
            d = as_real_array("noise model denominator", H[1], ndim=1, min_len=1, atleast_1d=True)
            if d[0] == 0:
                raise DataError("noise model: the denominator must have a nonzero constant term")
        else:
            raise DataError("noise[1] must be the noise model H: a SISO discrete LTI or (c, d) q^-1 arrays")
        if not is_stable_poly(d):
            raise DataError("the noise model H must be stable (roots of its denominator inside the unit circle)")
        if not np.any(c):
            raise DataError("the noise model H is zero")
        return s * s, np.asarray(c, float), np.asarray(d, float)
    raise DataError("noise must be the standard deviation of white e (v = e) or (std, H) with a stable "
                    f"noise model H (v = H e); got {type(noise).__name__}")


def _controller(controller: Any, Ts: float | None) -> tuple[str, np.ndarray, np.ndarray, RST | None]:
    """(kind, nc, dc, rst): C = nc/dc; kind 'none', 'lti' or 'rst'."""
    if controller is None:
        return "none", np.zeros(1), np.ones(1), None
    if isinstance(controller, RST):
        return "rst", np.asarray(controller.S, float), np.asarray(controller.R, float), controller
    if isinstance(controller, control.LTI):
        check_lti("controller", controller, Ts=Ts, discrete=True, siso=True)
        nc, dc = q_coeffs(controller)
        return "lti", nc, dc, None
    raise DataError("controller must be None (open loop), an RST controller or a discrete SISO python-control "
                    f"model, got {type(controller).__name__}")


def _excitation_lines(excitation: Any) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, int]:
    """{channel: line amplitudes}, line frequencies (rad/sample), weights, period."""
    if isinstance(excitation, dict):
        bad = set(excitation) - {"r1", "r2"}
        if bad or not excitation:
            raise DataError(f"excitation dict keys must be 'r1' and/or 'r2', got {sorted(map(str, excitation))}")
        items = {k: v for k, v in excitation.items() if v is not None}
        if not items:
            raise DataError("excitation: give r1 and/or r2 (signal arrays of one period)")
    else:
        items = {"r": excitation}
    out: dict[str, np.ndarray] = {}
    period = None
    lines = weights = None
    for k, v in items.items():
        if isinstance(v, Spectrum):
            if len(items) > 1:
                raise DataError("excitation: with r1 and r2 give both as signal arrays (their phases matter)")
            om = v.omega * v.Ts
            out[k] = np.asarray(v.coefficients, complex)
            P = v.period
            wts = np.where((v.index == 0) | (2 * v.index == P), 1.0, 2.0)
            return out, om, wts, P
        x = as_real_array(f"excitation{'' if k == 'r' else '[' + repr(k) + ']'}", v, ndim=1, min_len=2)
        if x.size > MAX_SAMPLES or not np.all(np.isfinite(x)):
            raise DataError("excitation must be a finite signal array (one period)")
        if period is not None and x.size != period:
            raise DataError(f"excitation r1 and r2 must have the same length (one common period), got {period} "
                            f"and {x.size}")
        period = x.size
        om, X, wts = _dft_lines(x)
        out[k] = X
        lines, weights = om, wts
    assert lines is not None and weights is not None and period is not None
    # keep only the lines that carry power in some channel
    pw = sum(np.abs(X) ** 2 for X in out.values())
    keep = pw > 1e-20 * max(float(np.max(pw)), 1e-300)
    if not np.any(keep):
        raise DataError("the excitation is identically zero: nothing excites the loop")
    return {k: X[keep] for k, X in out.items()}, lines[keep], weights[keep], period


def _polyval_at(p: np.ndarray, w: np.ndarray) -> ComplexArray:
    zi = np.exp(-1j * w)
    out = np.zeros(w.shape, complex)
    for c in p[::-1]:
        out = out * zi + c
    return out


# --------------------------------------------------------------------------------------------
# the result
# --------------------------------------------------------------------------------------------
@dataclass
class Prediction:
    """What an identification experiment will give, predicted from spectra (:func:`predict`).

    Attributes
    ----------
    theta : ndarray
        The limit estimate theta* (order of the structure's parameters: ARX ``a, b``; OE ``b, f``;
        Holmberg the :class:`~engines.robust.PlantStructure` names).
    covariance : ndarray
        Predicted covariance of the estimate from ``N`` samples, ``R^-1 Q R^-1 / N``.
    reported_covariance : ndarray
        What the estimator itself will report on average: ``V (N R)^-1`` scaled as the
        least-squares formula of the method (ARX, Holmberg eq. (11) without chi^2); for OE the
        same as ``covariance``.
    N : int
        Experiment length (samples).
    method : str
    names : tuple of str
    information : ndarray
        ``R = E psi psi'`` per sample.
    residual_variance : float
        ``E eps(t, theta*)^2`` (V of the Holmberg procedure, ``lambda`` of ARX).
    Ts : float
    settings : dict
    """

    theta: np.ndarray
    covariance: np.ndarray
    reported_covariance: np.ndarray
    N: int
    method: str
    names: tuple
    information: np.ndarray
    residual_variance: float
    Ts: float
    settings: dict = field(default_factory=dict)
    plant_response: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = field(default=None, repr=False)
    structure: Any = field(default=None, repr=False)
    _Q: np.ndarray | None = field(default=None, repr=False)
    _n_eff: int = 0
    #: sum_tau rho_eps(tau)^2 of the Gaussian part of eps: var(V_hat)/V^2 = 2 x this / N
    _rho2: float = 0.0
    _ls: bool = False

    @property
    def std(self) -> FloatArray:
        """Predicted standard deviations of the parameters."""
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))

    def at(self, N: int) -> Prediction:
        """The same experiment with ``N`` samples (the covariance scales as 1/N).

        Examples
        --------
        >>> from engines.lti import tf_q
        >>> from engines.estimate import ARX
        >>> from engines.experiment import prbs
        >>> p = predict(tf_q([0, 0.5], [1, -0.8]), 0.1, None, prbs(n_bits=7), 1000, ARX(1, 1))
        >>> round(float(p.covariance[0, 0] / p.at(4000).covariance[0, 0]), 2)
        4.0
        """
        N = as_int("N", N, 2, MAX_SAMPLES)
        out = Prediction(**{k: getattr(self, k) for k in self.__dataclass_fields__})
        n_eff = max(N - (self.N - self._n_eff), self.theta.size + 2)
        scale = self._n_eff / n_eff
        out.N, out._n_eff = N, n_eff
        out.covariance = self.covariance * scale
        k = self.theta.size
        # least squares report V / (n_eff - k) R^-1; OE its covariance
        out.reported_covariance = (self.reported_covariance * (self._n_eff - k) / (n_eff - k) if self._ls
                                   else self.reported_covariance * scale)
        out.settings = dict(self.settings, N=N)
        return out

    def ellipsoid(self, confidence: float = 0.99) -> Ellipsoid:
        """Predicted uncertainty ellipsoid ``(theta - theta*)' P^-1 (theta - theta*) <= 1``.

        ``P = chi2_{n, confidence} x reported_covariance``: the ellipsoid the method's own
        step will draw from the data (for Holmberg [HVB] (11)); the spread of the estimate
        itself is ``covariance``.
        """
        confidence = as_float("confidence", confidence, 0.0, 1.0, strict_min=True)
        if confidence >= 1.0:
            raise DataError("confidence must be below 1 (e.g. 0.99 or 0.90)")
        k = self.theta.size
        chi2 = float(stats.chi2.ppf(confidence, k))
        st = self.structure if isinstance(self.structure, PlantStructure) else None
        P = chi2 * self.reported_covariance
        return Ellipsoid(center=self.theta.copy(), P=0.5 * (P + P.T), confidence=confidence, chi2=chi2, structure=st)

    def bode_band(self, omega: ArrayLike | None = None, confidence: float = 0.95) -> BodeBands:
        """Predicted confidence band of the plant model's frequency response (Gauss approximation).

        Parameters
        ----------
        omega : array_like, optional
            Frequencies in rad/s (default 200 log-spaced up to Nyquist).
        confidence : float
            Two-sided level of the band (normal quantile of the magnitude and phase).

        Returns
        -------
        engines.estimate.uncertainty.BodeBands
        """
        if self.plant_response is None:
            raise DataError("this prediction has no plant model map")
        if omega is None:
            w = np.logspace(-3, np.log10(np.pi), 200) / self.Ts
        else:
            w = as_real_array("omega", omega, ndim=1, min_len=1, atleast_1d=True)
            if np.any(w < 0) or not np.all(np.isfinite(w)):
                raise DataError("omega must be finite frequencies >= 0 (rad/s)")
            if w.size > 100_000:
                raise DataError(f"omega has {w.size} frequencies; at most 100000 are accepted")
        confidence = as_float("confidence", confidence, 0.0, 1.0, strict_min=True)
        if confidence >= 1.0:
            raise DataError("confidence must be below 1 (e.g. 0.95)")
        wd = w * self.Ts
        H = self.plant_response(self.theta, wd)
        J = np.empty((self.theta.size, w.size), complex)
        for i in range(self.theta.size):
            h = 1e-6 * max(abs(self.theta[i]), 1e-3)
            t = self.theta.copy()
            t[i] += h
            J[i] = (self.plant_response(t, wd) - H) / h
        mag = np.abs(H)
        dmag = (np.conj(H) * J).real / np.maximum(mag, 1e-300)
        dph = (np.conj(H) * J).imag / np.maximum(mag, 1e-300) ** 2
        C = self.covariance
        smag = np.sqrt(np.clip(np.einsum("ik,ij,jk->k", dmag, C, dmag), 0, None))
        sph = np.degrees(np.sqrt(np.clip(np.einsum("ik,ij,jk->k", dph, C, dph), 0, None)))
        z = float(stats.norm.ppf(0.5 + confidence / 2))
        ph = np.degrees(np.unwrap(np.angle(H)))
        return BodeBands(omega=w, H=H, magnitude=mag, phase=ph, magnitude_low=mag - z * smag,
                         magnitude_high=mag + z * smag, phase_low=ph - z * sph, phase_high=ph + z * sph,
                         std_magnitude=smag, std_phase=sph, confidence=confidence)

    def margin(self, region: DRegion, Rfix: ArrayLike = 1.0, Sfix: ArrayLike = 1.0, confidence: float = 0.99,
               controller: RST | LTIModel | None = None, **design_options: Any) -> float:
        """Holmberg procedure: the robust margin reached with the predicted ellipsoid.

        With ``controller`` given, its :func:`~engines.robust.robust_margin` for the predicted
        ellipsoid of level ``confidence``; otherwise the margin of the controller that
        :func:`~engines.robust.design` finds for it (``design_options`` go to ``design``).
        """
        if self.method != "holmberg":
            raise DataError("margin() needs a prediction of the Holmberg procedure (method='holmberg')")
        if not isinstance(region, DRegion):
            raise DataError(f"region must be a DRegion(omega_min, zeta_min), got {type(region).__name__}")
        ell = self.ellipsoid(confidence)
        if controller is not None:
            return robust_margin(controller, self.theta, ell, region, self.structure)
        return design(self.theta, ell, region, Rfix=Rfix, Sfix=Sfix, structure=self.structure,
                      **design_options).margin


# --------------------------------------------------------------------------------------------
# predict
# --------------------------------------------------------------------------------------------
def _structure_arg(method: str, structure: Any) -> Any:
    if method == "holmberg":
        from ..robust import PlantStructure as _PS
        if isinstance(structure, _PS):
            return structure
        if isinstance(structure, (str, tuple, list, dict)):
            return _PS.from_dict(structure)  # type: ignore[arg-type]
        raise DataError("structure of the Holmberg method must be 'maglev', (na, nb, d) or a PlantStructure")
    if isinstance(structure, (ARX, OE)):
        if isinstance(structure, ARX) and (isinstance(structure.nb, tuple) or isinstance(structure.nk, tuple)):
            raise DataError("structure: predict handles single-input ARX(na, nb, nk)")
        return structure
    raise DataError(f"structure must be engines.estimate.ARX or OE for method {method!r}, got "
                    f"{type(structure).__name__}")


def predict(plant: LTIModel | tuple[ArrayLike, ArrayLike], noise: float | tuple[float, Any],
            controller: RST | LTIModel | None, excitation: ArrayLike | Spectrum | dict[str, ArrayLike], N: int,
            structure: ARX | OE | StructureSpec, method: str | None = None, auxiliary: str | LTIModel | None = None,
            factors: str = "normalized", filter: ArrayLike | tuple[ArrayLike, ArrayLike] | None = None,
            skip: int = _HOLMBERG_SKIP, grid: int = GRID) -> Prediction:
    """Predict the covariance of the parameters an identification experiment will give.

    Parameters
    ----------
    plant : control.LTI or (b, a)
        The true plant (discrete SISO; ``(b, a)`` ascending q^-1 arrays, e.g.
        :func:`engines.scenarios.maglev_plant`).
    noise : float or (float, H)
        Standard deviation of the white noise ``e``; with a stable noise model ``H`` (LTI or
        ``(c, d)``) the output disturbance is ``v = H e``, otherwise ``v = e``.
    controller : None, RST or control.LTI
        None: open loop (``u`` is the excitation). An LTI controller ``C`` in the loop
        ``u = r1 + C (r2 - y)``; an :class:`~engines.robust.RST` ``R u = -S y + T r``.
    excitation : array_like, Spectrum or dict
        One period of the reference (periodic: the prediction uses its DFT lines): the plant input
        in open loop, ``r1`` with an LTI controller, Holmberg's ``r`` with an RST controller (``r1
        = (T/R) r``); or ``{"r1": ..., "r2": ...}`` (arrays of one common period).
    N : int
        Experiment length in samples.
    structure : ARX, OE, or a PlantStructure spec
        Model structure of the identified object (ARX / OE of :mod:`engines.estimate`); for
        ``"holmberg"`` the plant parametrisation ("maglev", ``(na, nb, d)``, PlantStructure).
    method : {"open", "indirect", "dual_youla", "two_stage", "holmberg"}, optional
        Default ``"open"`` without controller, ``"holmberg"`` for an RST controller, else
        ``"indirect"``.
    auxiliary, factors :
        Dual-Youla auxiliary model and factorisation, as :func:`engines.closid.dual_youla`
        (defaults identical: ``G_x = 0`` for a stable controller, else the dead-beat model;
        normalised factors).
    filter : array_like or (num, den), optional
        Holmberg data filter ``F*``: ``A_c*`` (then ``F* = (1 - q^-1)/A_c*``) or ``(num, den)``;
        default ``A_c*`` = the true closed-loop polynomial ``A R + B S``.
    skip : int
        Holmberg: start-up samples dropped from the sums.
    grid : int
        Points of the dense frequency grid on (0, pi).

    Returns
    -------
    Prediction

    Examples
    --------
    >>> from engines.lti import tf_q
    >>> from engines.estimate import ARX
    >>> from engines.experiment import prbs
    >>> G = tf_q([0, 0.5], [1, -0.8])
    >>> p = predict(G, (0.1, ([1.0], [1, -0.8])), None, prbs(n_bits=7), 1000, ARX(1, 1))   # ARX system
    >>> np.round(p.theta, 6).tolist(), p.method
    ([-0.8, 0.5], 'open')
    >>> np.round(p.std / np.sqrt(np.diag(p.reported_covariance)), 2).tolist()   # white residuals
    [1.0, 1.0]
    """
    b, a, Ts = _plant(plant)
    Ts_plant = Ts
    Ts = 1.0 if Ts is None else Ts
    lam, hc, hd = _noise(noise, Ts_plant)
    kind, nc, dc, rst = _controller(controller, Ts_plant)
    if kind == "rst" and Ts_plant is None:
        Ts = 1.0
    N = as_int("N", N, 10, MAX_SAMPLES)
    grid = as_int("grid", grid, 64, 1_000_000)
    if method is None:
        method = "open" if kind == "none" else ("holmberg" if kind == "rst" else "indirect")
    method = as_choice("method", method, METHODS)
    if (method == "open") != (kind == "none"):
        raise DataError("method 'open' is the open-loop experiment (controller None); closed-loop methods need a "
                        f"controller (got method {method!r} with {'no' if kind == 'none' else 'a'} controller)")
    structure = _structure_arg(method, structure)
    chans, lines, weights, period = _excitation_lines(excitation)
    f = _Freq(lines, weights, grid)
    # Delft channels: Holmberg's r enters as r1 = (T/R) r; open loop: u = r1
    if "r" in chans:
        X = chans.pop("r")
        if kind == "rst":
            assert rst is not None
            Rl = _polyval_at(np.asarray(rst.R, float), lines)
            if np.any(np.abs(Rl) < 1e-12):
                raise DataError("the excitation has a line where R(e^{jw}) = 0 (e.g. a mean with an integrator "
                                "in R); remove the mean of the reference")
            X = X * _polyval_at(np.asarray(rst.T, float), lines) / Rl
        chans["r1"] = X
    K = lines.size
    zero_E = np.zeros(f.all.size, complex)
    r1 = _Lin(chans.get("r1", np.zeros(K, complex)), zero_E)
    r2 = _Lin(chans.get("r2", np.zeros(K, complex)), zero_E)
    if kind == "none" and "r2" in chans:
        raise DataError("excitation r2 (a set-point) needs a controller; in open loop give the input signal")
    Acl = padd(pmul(a, dc), pmul(b, nc))
    if not is_stable_poly(Acl):
        what = "plant is unstable (open loop)" if kind == "none" else "closed loop is unstable"
        raise DataError(f"the {what}: poles {np.round(roots(Acl), 4).tolist()}; the experiment cannot be run")
    e = _Lin(np.zeros(K, complex), np.ones(f.all.size, complex))
    # y = (b dc r1 + b nc r2)/Acl + a dc H/Acl e,  u = (a dc r1 + a nc r2)/Acl - a nc H/Acl e
    y = r1.filt(f, pmul(b, dc), Acl) + r2.filt(f, pmul(b, nc), Acl) + e.filt(f, pmul(a, dc, hc), pmul(Acl, hd))
    u = r1.filt(f, pmul(a, dc), Acl) + r2.filt(f, pmul(a, nc), Acl) - e.filt(f, pmul(a, nc, hc), pmul(Acl, hd))
    settings: dict[str, Any] = {"method": method, "N": N, "noise_std": float(np.sqrt(lam)), "grid": grid,
                                "period": period}
    obj: tuple[np.ndarray, np.ndarray] | None = None
    plant_map: Callable[[np.ndarray, np.ndarray], np.ndarray]
    n_drop = 0
    if method == "holmberg":
        return _holmberg(b, a, nc, dc, rst, controller, y, u, f, lam, N, structure, filter, skip, Ts, settings)
    if method == "open":
        x, z = u, y
        obj = (b, a)
        plant_map = None  # type: ignore[assignment]
    elif method == "indirect":
        rts = roots(dc)
        unst = ~stable_poles(rts, discrete=True)
        du = np.real(np.poly(rts[unst])) if np.any(unst) else np.ones(1)
        ds = np.real(np.poly(rts[~unst])) if np.any(~unst) else np.ones(1)
        if "r2" in chans:
            x = r1.filt(f, du) + r2.filt(f, nc, ds)
            z = y.filt(f, du)
        else:
            x, z = r1, y
        obj = (pmul(b, dc), Acl)
    elif method == "dual_youla":
        from ..lti import tf_q
        Csys = tf_q(nc, dc, Ts)
        stable_c = is_stable_poly(dc)
        aux = auxiliary if auxiliary is not None else ("zero" if stable_c else "deadbeat")
        if isinstance(aux, str):
            aux = as_choice("auxiliary", aux, ("zero", "deadbeat"))
            if aux == "zero":
                if not stable_c:
                    raise DataError("auxiliary='zero' needs a stable controller; use 'deadbeat' or give a model")
                Gx = tf_q([0.0], [1.0], Ts)
            else:
                Gx = deadbeat_auxiliary(Csys)
        else:
            check_lti("auxiliary", aux, Ts=Ts, discrete=True, siso=True)
            Gx = aux
        factors = as_choice("factors", factors, ("normalized", "polynomial", "unit"))

        def fac(sys: LTIModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            if factors == "normalized":
                F = normalized_coprime(sys)
                return F.n, F.d, F.f
            if factors == "polynomial":
                F = polynomial_coprime(sys)
                return F.n, F.d, F.f
            n_, d_ = q_coeffs(sys)
            if not is_stable_poly(d_):
                raise DataError("factors='unit' (N = G, D = 1) needs a stable model")
            return n_, d_, d_.copy()

        ncf, dcf, fc = fac(Csys)
        bx, ax, fx = fac(Gx)
        Lam = padd(pmul(dcf, ax), pmul(ncf, bx))
        if not is_stable_poly(Lam):
            raise DataError("the auxiliary model G_x is not stabilised by the controller; choose another G_x")
        x = (r1.filt(f, dcf) + r2.filt(f, ncf)).filt(f, fx, Lam)
        z = (y.filt(f, ax) - u.filt(f, bx)).filt(f, fc, Lam)
        obj = (pmul(fc, padd(pmul(ax, b), -pmul(bx, a))), pmul(fx, padd(pmul(a, dcf), pmul(b, ncf))))
        settings.update(factors=factors, auxiliary={"num": q_coeffs(Gx)[0].tolist(), "den": q_coeffs(Gx)[1].tolist()})
        fcl, ncl, dcl, bxl, axl, fxl = fc, ncf, dcf, bx, ax, fx

        def plant_map(theta: np.ndarray, w: np.ndarray) -> np.ndarray:
            beta, alpha = _obj_polys(structure, theta)
            P = lambda p: _polyval_at(np.asarray(p, float), w)  # noqa: E731
            num = P(fcl) * P(bxl) * P(alpha) + P(fxl) * P(dcl) * P(beta)
            den = P(fcl) * P(axl) * P(alpha) - P(fxl) * P(ncl) * P(beta)
            return num / den
    else:  # two_stage: x = S_o r (the stage-1 sensitivity taken as exact), z = y
        x = _Lin(u.D, zero_E)
        z = y
        obj = (b, a)
    if method in ("open", "two_stage"):
        def plant_map(theta: np.ndarray, w: np.ndarray) -> np.ndarray:
            beta, alpha = _obj_polys(structure, theta)
            return _polyval_at(beta, w) / _polyval_at(alpha, w)
    elif method == "indirect":
        ncl, dcl = nc, dc

        def plant_map(theta: np.ndarray, w: np.ndarray) -> np.ndarray:
            beta, alpha = _obj_polys(structure, theta)
            P = lambda p: _polyval_at(np.asarray(p, float), w)  # noqa: E731
            return P(beta) * P(dcl) / (P(alpha) * P(dcl) - P(beta) * P(ncl))
    settings["structure"] = structure.settings()
    theta, psi, eps, names = _object_regression(structure, x, z, f, lam, obj)
    n_drop = max(structure.na if isinstance(structure, ARX) else 0, _max_lag(structure))
    return _finish(theta, psi, eps, f, lam, N, N - n_drop, method, names, Ts, settings, plant_map, structure,
                   ls=isinstance(structure, ARX))


def _max_lag(structure: ARX | OE) -> int:
    if isinstance(structure, ARX):
        return max(structure.na, int(structure.nk) + int(structure.nb) - 1)
    return 0


def _obj_polys(structure: ARX | OE, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(numerator, denominator) of the object model for parameters theta."""
    if isinstance(structure, ARX):
        na, nb, nk = structure.na, int(structure.nb), int(structure.nk)
        return np.concatenate([np.zeros(nk), theta[na:na + nb]]), np.concatenate([[1.0], theta[:na]])
    nb, nf, nk = structure.nb, structure.nf, structure.nk
    return np.concatenate([np.zeros(nk), theta[:nb]]), np.concatenate([[1.0], theta[nb:nb + nf]])


def _shift(f: _Freq, s: _Lin, k: int) -> _Lin:
    return s.filt(f, np.eye(1, k + 1, k)[0])


def _object_regression(structure: ARX | OE, x: _Lin, z: _Lin, f: _Freq, lam: float,
                       obj: tuple[np.ndarray, np.ndarray] | None) -> tuple[np.ndarray, list[_Lin], _Lin, tuple]:
    """theta*, psi, eps(theta*) of the object fit x -> z."""
    if isinstance(structure, ARX):
        na, nb, nk = structure.na, int(structure.nb), int(structure.nk)
        phi = [_shift(f, z, i).scale(-1.0) for i in range(1, na + 1)] + [_shift(f, x, nk + j) for j in range(nb)]
        names = tuple(f"a{i}" for i in range(1, na + 1)) + tuple(f"b{j + nk}" for j in range(nb))
        R = _moments(phi, f, lam)
        rz = _cross(phi, z, f, lam)
        theta = _solve(R, rz, "ARX")
        eps = z
        for t, p in zip(theta, phi):
            eps = eps - p.scale(t)
        return theta, phi, eps, names
    assert obj is not None
    nb, nf, nk = structure.nb, structure.nf, structure.nk
    num, den = obj
    L = max(len(num), len(den))
    num_, den_, _, _ = cancel_common_factors(np.pad(num, (0, L - len(num))), np.pad(den, (0, L - len(den))), 1e-8)
    num_, den_ = trim(num_), trim(den_)
    lead = int(np.argmax(np.abs(num_) > 1e-12 * max(np.abs(num_).max(), 1e-300))) if np.any(num_) else 0
    if lead < nk:
        raise DataError(f"the true object has a delay of {lead} samples but the structure's nk is {nk}: it is not "
                        "in the model set; lower nk")
    bcoef = num_[nk:]
    if bcoef.size > nb or den_.size - 1 > nf:
        raise DataError(f"the true object has {np.count_nonzero(bcoef)} numerator coefficients from delay {nk} "
                        f"(nb >= {bcoef.size} needed) and {den_.size - 1} poles (nf >= {den_.size - 1} needed); "
                        f"OE({nb}, {nf}, {nk}) does not contain it (the prediction needs it in the model set)")
    theta = np.concatenate([np.pad(bcoef, (0, nb - bcoef.size)), np.pad(den_[1:], (0, nf - den_.size + 1))])
    B, F = _obj_polys(structure, theta)
    xf = x.filt(f, [1.0], F)
    yhat = x.filt(f, B, F)
    psi = [_shift(f, xf, nk + j) for j in range(nb)] + [_shift(f, yhat.filt(f, [1.0], F), i).scale(-1.0)
                                                        for i in range(1, nf + 1)]
    names = tuple(f"b{j + nk}" for j in range(nb)) + tuple(f"f{i}" for i in range(1, nf + 1))
    return theta, psi, z - yhat, names


def _cross(phi: list[_Lin], z: _Lin, f: _Freq, lam: float) -> FloatArray:
    D = np.array([s.D for s in phi])
    E = np.array([s.E[: f.M] for s in phi])
    return ((D * f.weights) @ z.D.conj()).real + lam * (E @ z.E[: f.M].conj()).real / f.M


def _solve(R: np.ndarray, r: np.ndarray, what: str) -> FloatArray:
    sc = np.sqrt(np.clip(np.diag(R), 0, None))
    if np.any(sc <= 0) or np.linalg.cond(R / np.outer(sc, sc)) > 1e12:
        raise DataError(f"{what}: the predicted information matrix is singular: the excitation does not excite "
                        "every parameter (too few lines for the order?) or the structure is over-parametrised")
    return np.linalg.solve(R, r)


def _finish(theta: np.ndarray, psi: list[_Lin], eps: _Lin, f: _Freq, lam: float, N: int, n_eff: int, method: str,
            names: tuple, Ts: float, settings: dict, plant_map: Any, structure: Any, ls: bool) -> Prediction:
    R = _moments(psi, f, lam)
    sc = np.sqrt(np.clip(np.diag(R), 0, None))
    if np.any(sc <= 0) or np.linalg.cond(R / np.outer(sc, sc)) > 1e12:
        raise DataError(f"{method}: the predicted information matrix is singular: the excitation does not excite "
                        "every parameter (too few lines for the order?) or the structure is over-parametrised "
                        "(the true object has fewer poles/zeros)")
    Q = _Q(psi, eps, f, lam)
    Ri = np.linalg.inv(R)
    n_eff = max(n_eff, theta.size + 2)
    P = Ri @ Q @ Ri / n_eff
    V = float(_moments([eps], f, lam)[0, 0])
    rho2 = float(lam ** 2 * np.mean(np.abs(eps.E[: f.M]) ** 4) / max(V, 1e-300) ** 2)
    k = theta.size
    rep = V * Ri / (n_eff - k) if ls else P
    return Prediction(theta=theta, covariance=0.5 * (P + P.T), reported_covariance=0.5 * (rep + rep.T), N=N,
                      method=method, names=names, information=R, residual_variance=V, Ts=Ts, settings=settings,
                      plant_response=plant_map, structure=structure, _Q=Q, _n_eff=n_eff, _rho2=rho2, _ls=ls)


def _holmberg(b: np.ndarray, a: np.ndarray, nc: np.ndarray, dc: np.ndarray, rst: RST | None, controller: Any,
              y: _Lin, u: _Lin, f: _Freq, lam: float, N: int, structure: PlantStructure, filt: Any, skip: int,
              Ts: float, settings: dict) -> Prediction:
    if rst is None:
        raise DataError("method 'holmberg' needs an RST controller (engines.robust.RST)")
    if filt is None:
        num, den = np.array([1.0, -1.0]), padd(pmul(a, dc), pmul(b, nc))
    elif isinstance(filt, tuple) and len(filt) == 2:
        num = as_real_array("filter numerator", filt[0], ndim=1, min_len=1, atleast_1d=True)
        den = as_real_array("filter denominator", filt[1], ndim=1, min_len=1, atleast_1d=True)
    else:
        den_attr = getattr(filt, "den", None)
        if den_attr is not None:
            num, den = np.asarray(filt.num, float), np.asarray(den_attr, float)
        else:
            num = np.array([1.0, -1.0])
            den = as_real_array("filter (A_c*)", filt, ndim=1, min_len=1, atleast_1d=True)
    if den[0] == 0 or not is_stable_poly(den):
        raise DataError("the data filter's denominator must be stable with a nonzero constant term")
    skip = as_int("skip", skip, 0, N // 2)
    yF, uF = y.filt(f, num, den), u.filt(f, num, den)
    z = yF.filt(f, structure.A0) - uF.filt(f, structure.B0)
    phi = [(yF.filt(f, structure.dA[k]) - uF.filt(f, structure.dB[k])).scale(-1.0) for k in range(structure.n)]
    R = _moments(phi, f, lam)
    theta = _solve(R, _cross(phi, z, f, lam), "holmberg")
    eps = z
    for t, p in zip(theta, phi):
        eps = eps - p.scale(t)
    start = max(skip, structure.dA.shape[1] - 1, structure.dB.shape[1] - 1)
    settings.update(structure=structure.to_dict(), filter={"num": np.asarray(num).tolist(),
                                                           "den": np.asarray(den).tolist()}, skip=skip)

    def plant_map(theta: np.ndarray, w: np.ndarray) -> np.ndarray:
        A, B = structure.polys(theta)
        return _polyval_at(B, w) / _polyval_at(A, w)

    pred = _finish(theta, phi, eps, f, lam, N, N - start, "holmberg", tuple(structure.names), Ts, settings,
                   plant_map, structure, ls=True)
    # [HVB] (11) uses N/(N-n) V [sum phi phi']^-1 with N the samples in the sums
    n_eff, k = pred._n_eff, theta.size
    rep = n_eff / (n_eff - k) * pred.residual_variance * np.linalg.inv(R) / n_eff
    pred.reported_covariance = 0.5 * (rep + rep.T)
    return pred
