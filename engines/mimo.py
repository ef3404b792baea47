"""Element-wise numbers of MIMO models for the matrix views: responses, fits, poles and zeros.

A p x m model is shown as a p x m matrix of plots (FREQID's MIMO result window, [MFD] §5: the
wafer stepper's 3 x 3 Bode magnitudes with data and model overlaid). The numbers behind those
plots are computed here (the app's views only draw them):

* :func:`element_fit` — the model's response at the data frequencies, the fit per element
  ``100 (1 - ||G_ij - P_ij|| / ||G_ij||)`` and the McMillan degree of the model (the order of its
  minimal realisation);
* :func:`element_response` — the response matrix on a frequency grid;
* :func:`element_poles_zeros` — poles and zeros of every element's minimal realisation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from .checks import as_float, as_real_array
from .data import DataError, FreqData
from .lti import as_ss, check_lti, dt_of, minreal_abcd, resolvent_response
from .types import ArrayLike, ComplexArray, FloatArray, LTIModel

__all__ = ["ElementFit", "element_fit", "element_response", "element_poles_zeros", "mcmillan_degree"]


@dataclass
class ElementFit:
    """Per-element comparison of a model with frequency data.

    Attributes
    ----------
    omega : ndarray (K,)
        The data frequencies (rad/s).
    data, model : ndarray (p, m, K)
        Measured and modelled responses.
    fit : ndarray (p, m)
        ``100 (1 - ||G_ij - P_ij||_2 / ||G_ij||_2)`` per element (percent; 100 = exact).
    mcmillan : int
        McMillan degree of the model (order of its minimal realisation).
    """

    omega: np.ndarray
    data: np.ndarray
    model: np.ndarray
    fit: np.ndarray
    mcmillan: int


def _xi(sys, omega):
    dt = dt_of(sys)
    return np.exp(1j * omega * dt) if dt else 1j * omega


def _abcd(sys: LTIModel) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    S = as_ss(sys)
    return np.asarray(S.A, float), np.asarray(S.B, float), np.asarray(S.C, float), np.asarray(S.D, float)


def element_response(sys: LTIModel, omega: ArrayLike) -> ComplexArray:
    """Frequency response matrix ``(p, m, K)`` of a model at ``omega`` (rad/s).

    Examples
    --------
    >>> import control, numpy as np
    >>> element_response(control.ss(-1.0, [[1.0, 2.0]], [[1.0]], [[0.0, 0.0]]), [0.0]).real.ravel()
    array([1., 2.])
    """
    check_lti("sys", sys)
    omega = as_real_array("omega", omega, ndim=1, min_len=1, atleast_1d=True)
    A, B, C, D = _abcd(sys)
    return resolvent_response(A, B, C, D, _xi(sys, omega))


def mcmillan_degree(sys: LTIModel, tol: float = 1e-9) -> int:
    """Order of a minimal realisation of ``sys`` (the McMillan degree).

    Examples
    --------
    >>> import control, numpy as np
    >>> mcmillan_degree(control.ss(np.diag([-1.0, -1.0]), np.eye(2), np.eye(2), np.zeros((2, 2))))
    2
    >>> mcmillan_degree(control.ss(np.diag([-1.0, -1.0]), np.ones((2, 1)), np.ones((1, 2)), 0))
    1
    """
    check_lti("sys", sys)
    tol = as_float("tol", tol, 0.0, strict_min=True)
    return int(minreal_abcd(*_abcd(sys), tol=tol)[5])


def element_fit(data: FreqData, sys: LTIModel) -> ElementFit:
    """Per-element fit of ``sys`` to the frequency data ``data`` and the model's McMillan degree.

    Parameters
    ----------
    data : FreqData
        Measured ``p x m`` response.
    sys : control.LTI
        Model with ``p`` outputs and ``m`` inputs (discrete models are evaluated at
        ``exp(i w Ts)``).

    Returns
    -------
    ElementFit

    Examples
    --------
    >>> import control, numpy as np
    >>> from engines.data import FreqData
    >>> G = control.ss(-1.0, [[1.0, 2.0]], [[1.0], [3.0]], np.zeros((2, 2)))
    >>> w = np.logspace(-1, 1, 20)
    >>> r = element_fit(FreqData(w, element_response(G, w)), G)
    >>> r.fit.shape, float(r.fit.min()) > 99.999, r.mcmillan
    ((2, 2), True, 1)
    """
    if not isinstance(data, FreqData):
        raise DataError(f"data must be an engines.data.FreqData, got {type(data).__name__}")
    check_lti("sys", sys)
    S = as_ss(sys)
    if (S.noutputs, S.ninputs) != data.shape:
        raise DataError(f"sys is {S.noutputs}x{S.ninputs} but the data are {data.shape[0]}x{data.shape[1]}; "
                        "give a model with as many outputs and inputs as the data")
    P = element_response(sys, data.omega)
    G = data.H3
    with np.errstate(divide="ignore", invalid="ignore"):
        nrm = np.linalg.norm(G, axis=2)
        fit = 100.0 * (1.0 - np.linalg.norm(G - P, axis=2) / nrm)
    fit = np.where(nrm > 0, fit, np.where(np.linalg.norm(P, axis=2) == 0, 100.0, -np.inf))
    return ElementFit(np.asarray(data.omega), G, P, fit, mcmillan_degree(sys))


def _zeros(A, B, C, D):
    """Finite zeros of a SISO (A, B, C, D): generalized eigenvalues of the Rosenbrock pencil."""
    n = A.shape[0]
    if n == 0:
        return np.zeros(0, complex)
    M = np.block([[A, B], [C, D]])
    N = np.zeros_like(M)
    N[:n, :n] = np.eye(n)
    with np.errstate(all="ignore"):
        ev = linalg.eigvals(M, N)
    ev = ev[np.isfinite(ev)]
    scale = max(1.0, float(np.abs(linalg.eigvals(A)).max()))
    return ev[np.abs(ev) < 1e8 * scale]


def element_poles_zeros(sys: LTIModel) -> list[list[tuple[ComplexArray, ComplexArray]]]:
    """Poles and zeros of the minimal realisation of every element ``G_ij``.

    Returns
    -------
    list of lists of (poles, zeros)
        ``out[i][j] = (poles, zeros)`` complex arrays.

    Examples
    --------
    >>> import control, numpy as np
    >>> G = control.ss(np.diag([-1.0, -2.0]), np.eye(2), np.eye(2), np.zeros((2, 2)))
    >>> pz = element_poles_zeros(G)
    >>> pz[0][0][0].real.tolist(), pz[0][1][0].size
    ([-1.0], 0)
    """
    check_lti("sys", sys)
    A, B, C, D = _abcd(sys)
    p, m = D.shape
    out = []
    for i in range(p):          # loop over the elements (each a small SISO computation)
        row = []
        for j in range(m):
            Ai, Bi, Ci, Di, _, n1 = minreal_abcd(A, B[:, j:j + 1], C[i:i + 1], D[i:i + 1, j:j + 1])
            poles = linalg.eigvals(Ai) if n1 else np.zeros(0, complex)
            row.append((poles, _zeros(Ai, Bi, Ci, Di)))
        out.append(row)
    return out
