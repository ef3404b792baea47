"""The result types of the evaluation views: small dataclasses with clearly named fields.

Those of the RST loop (:class:`RSTResponses`, in :mod:`.loop`) and of the multivariable loop
(:class:`LoopMagnitudes`, :class:`CorrelationMatrix`, in :mod:`.loop_mimo`) stay with their views.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..lti import stable_poles

__all__ = ["LoopSimulation", "CorrelationTest", "StepResponses", "FrequencyResponse", "Bode",
           "PoleZero", "ImpulseResponse", "PredictionError"]


# --------------------------------------------------------------------------------------------
# result types
# --------------------------------------------------------------------------------------------
@dataclass
class LoopSimulation:
    """Noise-free loop simulation (CLOSID view 3); unpacks as ``y_hat, u_hat = sim``."""

    t: np.ndarray
    y_hat: np.ndarray
    u_hat: np.ndarray
    y: np.ndarray
    u: np.ndarray

    def __iter__(self):
        return iter((self.y_hat, self.u_hat))


@dataclass
class CorrelationTest:
    """Cross-covariances of the reference with the simulation errors (CLOSID view 4).

    Attributes
    ----------
    lags : ndarray of int, shape (2M+1,)
        ``-M .. M``.
    R_yr, R_ur : ndarray, shape (2M+1,)
        ``R(tau) = 1/N sum_t eps(t + tau) r(t)`` for ``eps = y - y_hat`` and ``eps = u - u_hat``.
    bound_yr, bound_ur : float
        Half-width of the confidence band ``z sqrt(P / N)``, ``P = sum_k R_eps(k) R_r(k)``.
    rho_yr, rho_ur : ndarray
        Normalised versions ``R / sqrt(R_eps(0) R_r(0))``.
    confidence : float
    reference : str
        Which reference signal was used: ``"r"`` (``r1 + C r2``), ``"Du r"`` (``D_u(q^-1) r``, see
        :func:`correlation_test`) or ``"u_hat"``.
    N : int
    """

    lags: np.ndarray
    R_yr: np.ndarray
    R_ur: np.ndarray
    bound_yr: float
    bound_ur: float
    rho_yr: np.ndarray
    rho_ur: np.ndarray
    confidence: float
    reference: str
    N: int
    r: np.ndarray | None = field(repr=False, default=None)

    @property
    def bound(self) -> tuple[float, float]:
        """(bound_yr, bound_ur)."""
        return self.bound_yr, self.bound_ur

    @property
    def outside_yr(self) -> float:
        """Fraction of lags where ``|R_yr|`` exceeds its bound."""
        return float(np.mean(np.abs(self.R_yr) > self.bound_yr))

    @property
    def outside_ur(self) -> float:
        """Fraction of lags where ``|R_ur|`` exceeds its bound."""
        return float(np.mean(np.abs(self.R_ur) > self.bound_ur))


@dataclass
class StepResponses:
    """Step responses of the four closed-loop transfers (CLOSID view 5).

    Each of ``T``, ``GS``, ``CS``, ``S`` has shape (n,) for a SISO loop, else (n, outputs, inputs).
    """

    t: np.ndarray
    T: np.ndarray
    GS: np.ndarray
    CS: np.ndarray
    S: np.ndarray

    def as_dict(self) -> dict[str, np.ndarray]:
        return {"T": self.T, "GS": self.GS, "CS": self.CS, "S": self.S}


@dataclass
class FrequencyResponse:
    """Complex frequency response of one model: ``H`` shape (K,) SISO or (p, m, K)."""

    name: str
    omega: np.ndarray
    H: np.ndarray
    Ts: float


@dataclass
class Bode:
    """Bode data of one model: ``magnitude`` (absolute) and ``phase`` (degrees, unwrapped along
    frequency), shape (K,) SISO or (p, m, K)."""

    name: str
    omega: np.ndarray
    magnitude: np.ndarray
    phase: np.ndarray
    Ts: float

    @property
    def magnitude_db(self) -> np.ndarray:
        with np.errstate(divide="ignore"):
            return 20 * np.log10(self.magnitude)


@dataclass
class PoleZero:
    """Poles (eigenvalues of the state matrix, hidden modes kept) and zeros of a model."""

    poles: np.ndarray
    zeros: np.ndarray
    Ts: float

    @property
    def is_stable(self) -> bool:
        if self.poles.size == 0:
            return True
        return bool(np.all(stable_poles(self.poles, discrete=self.Ts > 0)))


@dataclass
class ImpulseResponse:
    """Impulse response ``h`` (shape (n,) SISO or (n, p, m)) at times ``t``."""

    t: np.ndarray
    h: np.ndarray


@dataclass
class PredictionError:
    """One-step-ahead prediction (or simulation, without noise model) of the output.

    ``e = y - y_hat``; ``loss`` = mean of ``e**2`` (per output for MIMO); ``fit`` = NRMSE (%).
    """

    e: np.ndarray
    y_hat: np.ndarray
    loss: float | np.ndarray
    fit: float | np.ndarray
    kind: str

