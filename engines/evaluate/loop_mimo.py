"""The multivariable closed-loop views (issue 15): the matrices the app draws for a p x m loop.

:func:`loop_magnitudes` -- element-wise magnitudes and block singular values of ``T(G, C)``;
:func:`correlation_matrix` -- the correlation test per (error channel, reference channel) pair.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from ..data import DataError, TimeData
from ..lti import freqresp, loop_ss
from ..correlation import xcov as _xcov
from ..types import ArrayLike, LTIModel
from .common import _loop_args
from .loop import _corr_args, simulate_loop
from .responses import _omega_arg

__all__ = ["loop_magnitudes", "correlation_matrix", "LoopMagnitudes", "CorrelationMatrix"]


# --------------------------------------------------------------------------------------------
# multivariable closed-loop views (issue 15): the matrices the app draws
# --------------------------------------------------------------------------------------------
@dataclass
class LoopMagnitudes:
    """Element-wise magnitudes (and singular values) of ``T(G, C)`` for a p x m loop.

    ``magnitude`` has shape (p + m, p + m, K): rows ``y_1..y_p, u_1..u_m``, columns
    ``r2_1..r2_p, r1_1..r1_m`` (the blocks T, GS / CS, S of ALGORITHMS §1.1, view 1);
    ``singular_values`` maps each block name to shape (K, min(rows, cols)).
    """

    omega: np.ndarray
    magnitude: np.ndarray
    singular_values: dict
    row_names: list
    col_names: list
    p: int
    m: int


@dataclass
class CorrelationMatrix:
    """Correlation test per (error channel, reference channel) pair for a p x m loop.

    ``R`` (2M+1, p + m, n_r): cross-covariance of ``eps = (y - y_hat, u - u_hat)`` channel ``i``
    with reference channel ``k``; ``bound`` (p + m, n_r) the band half-widths
    ``z sqrt(P_ik / N)``, ``P_ik = sum_tau R_eps_i(tau) R_r_k(tau)``.
    """

    lags: np.ndarray
    R: np.ndarray
    bound: np.ndarray
    row_names: list
    ref_names: list
    confidence: float
    reference: str
    N: int

    @property
    def outside(self) -> np.ndarray:
        """Fraction of lags outside the band, per pair (p + m, n_r)."""
        return np.mean(np.abs(self.R) > self.bound[None], axis=0)


def _loop_names(p, m):
    rows = [f"y{i + 1}" for i in range(p)] + [f"u{j + 1}" for j in range(m)]
    cols = [f"r2_{i + 1}" for i in range(p)] + [f"r1_{j + 1}" for j in range(m)]
    return rows, cols


def loop_magnitudes(plant: LTIModel, controller: LTIModel, omega: ArrayLike | None = None) -> LoopMagnitudes:
    """Element-wise magnitudes and block singular values of the four closed-loop transfers.

    Works for any p x m loop (SISO included); the frequency responses come from the
    interconnection (hidden modes kept, unstable plants and controllers handled).

    Parameters
    ----------
    plant : control.LTI or Estimate
    controller : control.LTI
    omega : array_like, optional
        rad/s (default :func:`default_omega` of the plant).

    Returns
    -------
    LoopMagnitudes

    Examples
    --------
    >>> import control
    >>> G = control.ss([[0.5]], [[1.0, 0.0]], [[1.0], [0.0]], np.zeros((2, 2)), 1.0)
    >>> K = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.eye(2) * 0.2, 1.0)
    >>> lm = loop_magnitudes(G, K, omega=[0.0])
    >>> lm.magnitude.shape, round(float(lm.magnitude[2, 2, 0]), 6)   # S_11 = 1 / (1 + 0.2 * 2)
    ((4, 4, 1), 0.714286)
    """
    plant, controller = _loop_args(plant, controller, discrete=None)
    w = _omega_arg(omega, [("plant", plant)])
    L = loop_ss(plant, controller)
    H = freqresp(L, w)
    if not np.all(np.isfinite(H)):
        raise DataError("the closed loop has a pole on the unit circle (or the imaginary axis) at a "
                        "frequency of omega: its response is infinite there; choose other frequencies")
    p, m = plant.noutputs, plant.ninputs
    blocks = {"T": H[:p, :p], "GS": H[:p, p:], "CS": H[p:, :p], "S": H[p:, p:]}
    sv = {k: np.linalg.svd(np.moveaxis(v, 2, 0), compute_uv=False) for k, v in blocks.items()}
    rows, cols = _loop_names(p, m)
    return LoopMagnitudes(w, np.abs(H), sv, rows, cols, p, m)


def correlation_matrix(plant: LTIModel, controller: LTIModel, data: TimeData, maxlag: int = 25,
                       confidence: float = 0.99) -> CorrelationMatrix:
    """Correlation test for a p x m loop: every simulation-error channel against every
    reference channel (CLOSID view 4 per pair).

    The errors are those of :func:`simulate_loop`; the reference is ``r = r1 + C r2``
    (m channels) formed with stable filters only: for an unstable controller ``d_u r`` with
    ``d_u`` the characteristic polynomial of the controller's unstable modes (the MIMO version of
    the ``"Du r"`` choice of :func:`correlation_test`; see :mod:`engines.closid.mimo`). The band
    accounts for coloured errors (pitfall 15).

    Returns
    -------
    CorrelationMatrix
    """
    from ..closid.mimo import MCtrl, MSig
    plant, controller, N, M, conf = _corr_args(plant, controller, data, maxlag, confidence, siso=False)
    sim = simulate_loop(plant, controller, data)
    p, m = plant.noutputs, plant.ninputs
    E = np.hstack([data.y.reshape(N, p) - sim.y_hat.reshape(N, p), data.u.reshape(N, m) - sim.u_hat.reshape(N, m)])
    sig = MSig(data)
    ctrl = MCtrl(controller, sig)
    r, L = ctrl.reference(sig)
    used = "r" if L.size == 1 else "Du r"
    E = E - E.mean(axis=0)
    r = r - r.mean(axis=0)
    nr = r.shape[1]
    R = np.empty((2 * M + 1, p + m, nr))
    bound = np.empty((p + m, nr))
    z = float(stats.norm.ppf(0.5 + conf / 2))
    Ree = [_xcov(E[:, i], E[:, i], M) for i in range(p + m)]
    for k in range(nr):   # loop over channel pairs (few), not samples
        Rrr = _xcov(r[:, k], r[:, k], M)
        for i in range(p + m):
            R[:, i, k] = _xcov(E[:, i], r[:, k], M)
            bound[i, k] = z * np.sqrt(max(float(np.sum(Ree[i] * Rrr)), 0.0) / N)
    rows, _ = _loop_names(p, m)
    return CorrelationMatrix(np.arange(-M, M + 1), R, bound, rows, [f"r{k + 1}" for k in range(nr)], conf, used, N)
