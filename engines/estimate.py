"""Open-loop estimators: what CLOSID and ORTTOOL delegated to Matlab's System Identification Toolbox.

Structures follow the SITB order conventions (DESIGN.md):

* ``A = 1 + a1 q^-1 + ... + a_na q^-na``
* ``B = b1 q^-nk + ... + b_nb q^-(nk+nb-1)``
* ``C = 1 + c1 q^-1 + ...``, ``D = 1 + d1 q^-1 + ...``, ``F = 1 + f1 q^-1 + ...``

Each structure is a small frozen dataclass with ``.fit(x, z, Ts=1.0) -> Estimate``; ``x`` is the
input, ``z`` the output of the object to identify (for a plain open-loop fit u and y; CLOSID
passes its constructed signals).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import linalg

from .checks import as_float, as_int, as_real_array
from .data import DataError, TimeData
from .lti import lsim, tf_q

__all__ = ["Estimate", "ARX", "ARMAX", "OE", "BJ", "FIR", "spectral", "nrmse_fit", "structure_from_dict"]


@dataclass
class Estimate:
    """Result of every estimation in identboard.

    Attributes
    ----------
    model : control.LTI or control.FrequencyResponseData
        The identified model (for CLOSID methods: the plant).
    method : str
        Short name of the method, e.g. ``"ARX"`` or ``"closid.indirect"``.
    settings : dict
        Orders and options the method was called with (JSON-serialisable values).
    parameters : ndarray or None
        Estimated parameter vector (SITB order: a, b, c, d, f).
    covariance : ndarray or None
        Covariance matrix of ``parameters``.
    loss : float or None
        Value of the criterion at the estimate (mean squared prediction error for PEM).
    fit : float or None
        NRMSE fit (%) of the simulated output to the measured output.
    details : dict
        Intermediate objects (polynomials, constructed signals, identified closed-loop object...).
    data_name : str
        Name of the data set the estimate came from.
    """

    model: Any
    method: str
    settings: dict = field(default_factory=dict)
    parameters: np.ndarray | None = None
    covariance: np.ndarray | None = None
    loss: float | None = None
    fit: float | None = None
    details: dict = field(default_factory=dict)
    data_name: str = ""

    @property
    def std(self):
        """Standard deviations of the parameters (None without covariance)."""
        if self.covariance is None:
            return None
        return np.sqrt(np.clip(np.diag(self.covariance), 0, None))


def nrmse_fit(z, zhat):
    """NRMSE fit in percent: ``100 (1 - ||z - zhat|| / ||z - mean(z)||)``."""
    z = np.asarray(z, float)
    zhat = np.asarray(zhat, float)
    den = np.linalg.norm(z - z.mean(axis=0))
    if den == 0:
        return 0.0 if np.linalg.norm(z - zhat) > 0 else 100.0
    return float(100.0 * (1.0 - np.linalg.norm(z - zhat) / den))


# --------------------------------------------------------------------------------------------
# argument handling shared by the structures
# --------------------------------------------------------------------------------------------
def _signals(x, z, Ts):
    """Accept (x, z) arrays or a TimeData as x; return 1-D x, z, Ts and the data name."""
    name = ""
    if isinstance(x, TimeData):
        if z is not None:
            raise DataError("give either a TimeData as x, or the arrays x and z, not both")
        data = x
        x, z, Ts, name = data.u, data.y, data.Ts, data.name
    x = as_real_array("x", x, ndim=(1, 2))
    z = as_real_array("z", z, ndim=(1, 2))
    if x.ndim == 2 and x.shape[1] == 1:
        x = x[:, 0]
    if z.ndim == 2 and z.shape[1] == 1:
        z = z[:, 0]
    if x.ndim != 1 or z.ndim != 1:
        raise DataError(f"x and z must be single signals (SISO) here, got shapes {x.shape} and {z.shape}")
    if x.shape[0] != z.shape[0]:
        raise DataError(f"x has {x.shape[0]} samples but z has {z.shape[0]}; they must have equal length")
    Ts = as_float("Ts", Ts, 0.0, strict_min=True)
    return x, z, Ts, name


def _lagmatrix(s, lags):
    """Matrix whose columns are s delayed by each lag in ``lags`` (zeros before the start)."""
    N = s.shape[0]
    out = np.zeros((N, len(lags)))
    for j, L in enumerate(lags):  # loop over lags (few), not samples
        if L < N:
            out[L:, j] = s[: N - L]
    return out


def _solve_ls(Phi, Y, what):
    """Least squares by QR with a conditioning check; returns theta, residual, R factor."""
    if not np.all(np.isfinite(Phi)):
        raise DataError(f"{what}: the regression contains NaN or inf")
    scale = np.sqrt(np.sum(Phi * Phi, axis=0))
    if np.any(scale == 0):
        raise DataError(f"{what}: the regression is singular (a regressor is identically zero; "
                        "the input may be zero or the orders too high)")
    Q, R = linalg.qr(Phi / scale, mode="economic")
    d = np.abs(np.diag(R))
    if d.min() < 1e-10 * d.max():
        raise DataError(f"{what}: the regression is singular (condition > 1e10); the data are not "
                        "exciting enough for these orders, lower them or use a richer input")
    theta_s = linalg.solve_triangular(R, Q.T @ Y)
    return theta_s / scale, R, scale


def _check_orders_vs_N(N, n_par, start, what):
    if N - start <= n_par:
        raise DataError(f"{what}: {n_par} parameters need more than {n_par + start} samples, got N = {N}; "
                        "lower the orders or give more data")


@dataclass(frozen=True)
class ARX:
    """ARX structure ``A(q) z = B(q) x + e`` estimated by linear least squares.

    Parameters
    ----------
    na : int
        Number of poles (degree of A).
    nb : int
        Number of B coefficients.
    nk : int
        Input delay in samples.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> u = np.random.default_rng(0).standard_normal(500)
    >>> y = lfilter([0, 0.5], [1, -0.8], u)
    >>> est = ARX(1, 1, 1).fit(u, y)
    >>> np.round(est.parameters, 6)
    array([-0.8,  0.5])
    """

    na: int
    nb: int
    nk: int = 1

    def __post_init__(self):
        object.__setattr__(self, "na", as_int("na", self.na, 0))
        object.__setattr__(self, "nb", as_int("nb", self.nb, 0))
        object.__setattr__(self, "nk", as_int("nk", self.nk, 0))
        if self.na + self.nb == 0:
            raise DataError("ARX needs na + nb >= 1")

    @property
    def n_params(self):
        return self.na + self.nb

    def settings(self):
        return {"structure": "ARX", "na": self.na, "nb": self.nb, "nk": self.nk}

    def fit(self, x, z=None, Ts=1.0, progress=None):
        x, z, Ts, name = _signals(x, z, Ts)
        na, nb, nk = self.na, self.nb, self.nk
        start = max(na, nk + nb - 1, 0)
        _check_orders_vs_N(x.shape[0], self.n_params, start, "ARX")
        Phi = np.hstack([-_lagmatrix(z, range(1, na + 1)), _lagmatrix(x, range(nk, nk + nb))])[start:]
        Y = z[start:]
        theta, R, scale = _solve_ls(Phi, Y, "ARX")
        resid = Y - Phi @ theta
        dof = max(Y.shape[0] - theta.size, 1)
        lam = float(resid @ resid / dof)
        Rinv = linalg.solve_triangular(R, np.eye(R.shape[0]))
        cov = lam * (Rinv @ Rinv.T) / np.outer(scale, scale)
        A = np.concatenate([[1.0], theta[:na]])
        B = np.concatenate([np.zeros(nk), theta[na:]])
        model = tf_q(B, A, Ts)
        zsim = lsim(model, x)[:, 0] if _stable_poly(A) else None
        return Estimate(
            model=model, method="ARX", settings=self.settings(), parameters=theta, covariance=cov,
            loss=float(resid @ resid / Y.shape[0]), fit=None if zsim is None else nrmse_fit(z, zsim),
            details={"A": A, "B": B, "noise_model": tf_q([1.0], A, Ts), "lambda": lam},
            data_name=name,
        )


@dataclass(frozen=True)
class FIR:
    """FIR structure ``z = B(q) x + e`` (``B = b0 q^-nk + ... + b_{nb-1} q^-(nk+nb-1)``)."""

    nb: int
    nk: int = 0

    def __post_init__(self):
        object.__setattr__(self, "nb", as_int("nb", self.nb, 1))
        object.__setattr__(self, "nk", as_int("nk", self.nk, 0))

    @property
    def n_params(self):
        return self.nb

    def settings(self):
        return {"structure": "FIR", "nb": self.nb, "nk": self.nk}

    def fit(self, x, z=None, Ts=1.0, progress=None):
        est = ARX(0, self.nb, self.nk).fit(x, z, Ts, progress)
        est.method = "FIR"
        est.settings = self.settings()
        est.details["noise_model"] = tf_q([1.0], [1.0], est.model.dt)
        return est


def _stable_poly(a):
    a = np.trim_zeros(np.asarray(a, float), "b")
    return a.size <= 1 or bool(np.all(np.abs(np.roots(a)) < 1.0))


@dataclass(frozen=True)
class ARMAX:
    """ARMAX structure ``A z = B x + C e`` by prediction-error minimisation."""

    na: int
    nb: int
    nc: int
    nk: int = 1

    def fit(self, x, z=None, Ts=1.0, progress=None):
        raise NotImplementedError("ARMAX is being written")


@dataclass(frozen=True)
class OE:
    """Output-error structure ``z = B/F x + e`` by prediction-error minimisation."""

    nb: int
    nf: int
    nk: int = 1

    def fit(self, x, z=None, Ts=1.0, progress=None):
        raise NotImplementedError("OE is being written")


@dataclass(frozen=True)
class BJ:
    """Box-Jenkins structure ``z = B/F x + C/D e`` by prediction-error minimisation."""

    nb: int
    nc: int
    nd: int
    nf: int
    nk: int = 1

    def fit(self, x, z=None, Ts=1.0, progress=None):
        raise NotImplementedError("BJ is being written")


def spectral(x, z=None, Ts=1.0, **kw):
    """Nonparametric frequency response with coherence (being written)."""
    raise NotImplementedError("spectral is being written")


def structure_from_dict(d):
    """Rebuild a structure from its ``settings()`` dict (used by session files)."""
    kinds = {"ARX": ARX, "ARMAX": ARMAX, "OE": OE, "BJ": BJ, "FIR": FIR}
    d = dict(d)
    kind = d.pop("structure", None)
    if kind not in kinds:
        raise DataError(f"structure must be one of {', '.join(kinds)}, got {kind!r}")
    return kinds[kind](**d)
