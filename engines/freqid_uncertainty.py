"""Parameter covariance of FREQID least-squares fits (Gauss approximation at the optimum).

FREQID's ``fit_ls`` minimises ``J(theta) = sum |e_j(theta)|^2`` with the weighted errors
``e = S .* (W_out (G - P(theta)) W_in)``. If the weighted data errors are independent with a common
variance (e.g. relative errors with the default inverse weight, or equal absolute errors with
``weight="none"``), the estimate is asymptotically normal with covariance
``sigma^2 (J_r^T J_r)^-1`` (Ljung 1999, §9.4; Pintelon & Schoukens 2012, §9.11), ``J_r`` the
Jacobian of the real-stacked weighted errors and ``sigma^2 = J / (2 K - n_free)``.

Parametrisation: the final (minimal, SISO) model in real modal form, ``A`` block-diagonal with
real poles ``lambda`` and 2x2 blocks ``[[sigma, omega], [-omega, sigma]]`` of complex pairs, ``B``
normalised (1 per real mode, ``[1, 0]`` per pair: this removes the similarity directions), and
free ``C`` and ``D``: ``theta = [lambda..., (sigma, omega)..., C..., D]``. Poles and residues are
well conditioned where polynomial coefficients are not (high orders, the scaled variable of the
fit). The fit's structural zeros (no feedthrough for a delay or a strictly proper fit, fewer
numerator coefficients than the denominator) are linear constraints on the numerator
``A(xi^-1) H(xi^-1)`` (``H`` the Markov expansion in the fit's operator ``xi``); the covariance is
restricted to their tangent space (``N (N^T J_r^T J_r N)^-1 N^T``, ``N`` a null-space basis of the
constraints' Jacobian), so it has the fit's number of free parameters.

Only ``fit_ls`` gets a covariance: ``fit_max`` minimises the maximum weighted amplitude (a
Chebyshev fit, whose optimum is set by a few worst frequencies, not a sum of squares), for which
the Gauss approximation says nothing. Multivariable fits get none either (not done yet).
"""
from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import control
import numpy as np

from .data import DataError
from .types import ArrayLike, LTIModel
from .uncertainty import _gradient

if TYPE_CHECKING:
    from .estimate import Estimate

__all__ = ["modal_parametrisation", "modal_model"]

#: above this order the MFD coefficients (and their covariance) are numerically meaningless
_MAX_MFD = 30


def modal_parametrisation(model: LTIModel) -> dict[str, Any]:
    """Real modal parameters of a SISO state-space model (module docstring).

    Parameters
    ----------
    model : control.LTI
        SISO, proper, with distinct poles.

    Returns
    -------
    dict
        ``theta`` (1-D array), ``n_real``, ``n_pairs``, ``dt`` (what :func:`modal_model` needs).

    Examples
    --------
    >>> import control, numpy as np
    >>> from engines.lti import freqresp
    >>> G = control.tf([1.0, 2.0], [1.0, 0.4, 1.0])
    >>> m = modal_parametrisation(G)
    >>> bool(np.allclose(freqresp(modal_model(m, m["theta"]), [0.3, 2.0]), freqresp(G, [0.3, 2.0])))
    True
    """
    from .lti import check_lti

    check_lti("model", model, siso=True)
    with warnings.catch_warnings():  # scipy's "badly conditioned" note on the tf -> ss conversion
        warnings.simplefilter("ignore")
        try:
            ss = control.ss(model)
        except ValueError as exc:
            raise DataError(f"model has no state-space form (improper?): {exc}") from None
    A, B, C, D = (np.atleast_2d(np.asarray(M, float)) for M in (ss.A, ss.B, ss.C, ss.D))
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(C)) and np.all(np.isfinite(D))):
        raise DataError("model has non-finite coefficients")
    lam, V = np.linalg.eig(A) if A.size else (np.zeros(0), np.zeros((0, 0)))
    real = np.abs(lam.imag) <= 1e-12 * np.maximum(1.0, np.abs(lam))
    cols, reals, pairs = [], [], []
    for i in np.flatnonzero(real).tolist():  # one column per real mode
        cols.append(V[:, i].real[:, None])
        reals.append(lam[i].real)
    for i in np.flatnonzero(~real & (lam.imag > 0)).tolist():  # two columns per pair
        cols.append(np.column_stack([V[:, i].real, V[:, i].imag]))
        pairs.append((lam[i].real, lam[i].imag))
    if cols:
        T = np.hstack(cols)
        if np.linalg.cond(T) > 1e12:
            raise DataError("the model has (nearly) repeated poles; the modal parametrisation needs distinct poles")
        Bm, Cm = np.linalg.solve(T, B), C @ T
    else:
        Bm, Cm = np.zeros((0, 1)), np.zeros((1, 0))
    nr = len(reals)
    # normalise B: scale each real mode so that b = 1, rotate-and-scale each pair so that b = [1, 0]
    scale = np.ones(Bm.shape[0], complex)
    c = Cm[0].astype(complex)
    for i in range(nr):
        if Bm[i, 0] == 0:
            raise DataError("the model is not minimal (an uncontrollable mode)")
        c[i] = Cm[0, i] * Bm[i, 0]
    for k in range(len(pairs)):
        j = nr + 2 * k
        beta = Bm[j, 0] + 1j * Bm[j + 1, 0]  # the pair block commutes with multiplication by beta
        if beta == 0:
            raise DataError("the model is not minimal (an uncontrollable mode)")
        cz = (Cm[0, j] - 1j * Cm[0, j + 1]) * beta
        c[j], c[j + 1] = cz.real, -cz.imag
    theta = np.concatenate([np.asarray(reals, float), np.asarray(pairs, float).ravel(), c.real, D.ravel()])
    return {"theta": theta, "n_real": nr, "n_pairs": len(pairs), "dt": ss.dt}


def _modal_abcd(spec, theta):
    nr, npair = spec["n_real"], spec["n_pairs"]
    n = nr + 2 * npair
    A = np.zeros((n, n))
    A[np.arange(nr), np.arange(nr)] = theta[:nr]
    sg, om = theta[nr:nr + 2 * npair:2], theta[nr + 1:nr + 2 * npair:2]
    j = nr + 2 * np.arange(npair)
    A[j, j], A[j + 1, j + 1], A[j, j + 1], A[j + 1, j] = sg, sg, om, -om
    B = np.zeros((n, 1))
    B[:nr, 0] = 1.0
    B[j, 0] = 1.0
    o = nr + 2 * npair
    return A, B, theta[o:o + n][None, :], theta[o + n:o + n + 1][None, :]


def modal_model(spec: dict[str, Any], theta: ArrayLike) -> LTIModel:
    """The SISO state-space model of modal parameters ``theta`` (layout of :func:`modal_parametrisation`).

    Parameters
    ----------
    spec : dict
        From :func:`modal_parametrisation` (``n_real``, ``n_pairs``, ``dt``).
    theta : array_like
        ``n_real + 2 n_pairs`` poles, as many ``C`` entries as states, ``D``.

    Returns
    -------
    control.StateSpace
    """
    from .checks import as_int, as_real_array

    if not isinstance(spec, dict) or not {"n_real", "n_pairs", "dt"} <= set(spec):
        raise DataError("spec must be the dict of modal_parametrisation (n_real, n_pairs, dt)")
    n = as_int("spec['n_real']", spec["n_real"], 0, 10_000) + 2 * as_int("spec['n_pairs']", spec["n_pairs"], 0, 5_000)
    theta = as_real_array("theta", theta, ndim=1)
    if theta.size != 2 * n + 1:
        raise DataError(f"theta must have {2 * n + 1} entries (poles, C, D) for this spec, got {theta.size}")
    if not np.all(np.isfinite(theta)):
        raise DataError("theta contains NaN or inf")
    A, B, C, D = _modal_abcd(spec, theta)
    return control.ss(A, B, C, D, spec["dt"])


def _split(spec, theta):
    nr, npair = spec["n_real"], spec["n_pairs"]
    n = nr + 2 * npair
    o = nr + 2 * npair
    c = theta[o:o + n]
    return (theta[:nr], theta[nr:o:2], theta[nr + 1:o:2], c[:nr], c[nr::2][:npair], c[nr + 1::2][:npair],
            theta[o + n])


def _response(spec, theta, xi):
    """Frequency response ``P`` (K,) of the modal model and its Jacobian ``dP/dtheta`` (K, d), analytically.

    A real mode adds ``c / (xi - lambda)``, a pair ``(c1 s - c2 omega) / (s^2 + omega^2)`` with
    ``s = xi - sigma`` (``B = [1, 0]``).
    """
    lam, sg, om, cr, c1, c2, D = _split(spec, theta)
    q = 1.0 / (xi[:, None] - lam[None, :])
    s = xi[:, None] - sg[None, :]
    Dl = s ** 2 + om ** 2
    Nm = c1 * s - c2 * om
    P = D + q @ cr + np.sum(Nm / Dl, axis=1)
    nr, npair = lam.size, sg.size
    J = np.empty((xi.size, theta.size), complex)
    J[:, :nr] = cr * q ** 2
    J[:, nr:nr + 2 * npair:2] = (-c1 * Dl + 2 * s * Nm) / Dl ** 2
    J[:, nr + 1:nr + 2 * npair:2] = (-c2 * Dl - 2 * om * Nm) / Dl ** 2
    o = nr + 2 * npair
    J[:, o:o + nr] = q
    J[:, o + nr::2][:, :npair] = s / Dl
    J[:, o + nr + 1::2][:, :npair] = -om / Dl
    J[:, -1] = 1.0
    return P, J


def _polys(spec, theta, powers, delta_Ts):
    """Numerator coefficients ``A(xi^-1) H(xi^-1)`` at ``powers`` and the denominator ``A(xi^-1)``.

    From the modes (no matrix powers): ``h_0 = D``, ``h_k = sum c mu^(k-1)`` (real modes) and
    ``Re((c1 - i c2) mu^(k-1))`` with ``mu = sigma - i omega`` (pairs), in the fit's operator.
    """
    lam, sg, om, cr, c1, c2, D = _split(spec, theta)
    mu = np.concatenate([lam, sg - 1j * om]).astype(complex)
    gain = np.concatenate([cr, c1 - 1j * c2]).astype(complex)
    if delta_Ts:  # delta = (q - 1) / Ts: modes (mu - 1) / Ts, B / Ts
        mu, gain = (mu - 1) / delta_Ts, gain / delta_Ts
    kmax = max(powers) + 1
    h = np.empty(kmax)
    h[0] = D
    if kmax > 1:
        h[1:] = np.real(mu[None, :] ** np.arange(kmax - 1)[:, None] @ gain) if mu.size else 0.0
    roots = np.concatenate([mu[:lam.size], mu[lam.size:], np.conj(mu[lam.size:])])
    a = np.real(np.poly(roots)) if roots.size else np.ones(1)
    num = np.convolve(np.r_[a, np.zeros(max(0, kmax - a.size))], h)[:kmax]
    return num[list(powers)], a


def ls_covariance(pr: Any, model: LTIModel) -> dict[str, Any] | None:
    """Gauss-approximation covariance of a SISO ``fit_ls`` result in modal parameters.

    Parameters
    ----------
    pr : engines.freqid._Problem
        The fit's problem (data, weights, operator, MFD orders).
    model : control.LTI
        The fitted model.

    Returns
    -------
    spec : dict or None
        :func:`modal_parametrisation` of the model plus ``covariance`` (d, d), ``sigma2`` and
        ``n_free``; None when the fit is not SISO, has repeated poles, or has no residual degrees
        of freedom.
    """
    if not pr.siso:
        return None
    try:
        spec = modal_parametrisation(model)
    except (DataError, ValueError, np.linalg.LinAlgError):
        return None
    theta = spec["theta"]
    dt = spec["dt"]
    w = pr.data.omega
    xi = np.exp(1j * w * dt) if dt else 1j * w

    P, dP = _response(spec, theta, xi)
    E = pr.werr(P[:, None, None]).ravel()  # the fit's weighted errors (K, 1, 1) like pr.G
    e0 = np.concatenate([E.real, E.imag])
    # the weighted error is linear in P: its Jacobian is the weighting of dP (one column at a time)
    JE = np.column_stack([pr.werr(dP[:, k, None, None], minus=False).ravel() for k in range(theta.size)])
    Jr = np.vstack([JE.real, JE.imag])
    n = spec["n_real"] + 2 * spec["n_pairs"]
    zero = [k for k in range(n + 1) if k < pr.d or k >= pr.d + pr.b]
    delta_Ts = pr.Ts if pr.domain == "delta" else None
    Nb = np.eye(theta.size)

    def constraints(th):
        # structural zeros of the numerator, and of the denominator beyond the fit's order (the
        # delay chain's poles at 0 when d + b - 1 > a)
        num, a = _polys(spec, th, zero or [0], delta_Ts)
        return np.concatenate([num if zero else [], a[pr.a + 1:]])

    if zero or n > pr.a:
        Cj = -_gradient(constraints, theta)[1]
        _, s, Vt = np.linalg.svd(Cj)
        rank = int(np.sum(s > 1e-9 * max(s.max(), 1e-300)))
        Nb = Vt[rank:].T
    n_free = Nb.shape[1]
    dof = e0.size - n_free
    if dof <= 0 or n_free == 0:
        return None
    sigma2 = float(e0 @ e0) / dof
    Jn = Jr @ Nb
    cov = sigma2 * Nb @ np.linalg.pinv(Jn.T @ Jn, rcond=1e-12, hermitian=True) @ Nb.T
    cov = (cov + cov.T) / 2
    spec.update(covariance=cov, sigma2=sigma2, n_free=n_free, parameter_covariance=None)
    if pr.a <= n <= _MAX_MFD:
        # the same covariance in the fit's own parameters [b_d .. b_(d+b-1), a_1 .. a_na]
        def mfd(th):
            num, a = _polys(spec, th, range(pr.d, pr.d + pr.b), delta_Ts)
            return np.concatenate([num, a[1:pr.a + 1]])

        T = -_gradient(mfd, theta)[1]
        spec["parameter_covariance"] = T @ cov @ T.T
    return spec


def attach(est: Estimate, pr: Any) -> Estimate:
    """Give a SISO ``fit_ls`` estimate its covariance (in place; returns ``est``).

    ``details["modal"]``: the modal parameters, their covariance (what the bands use) and
    ``sigma2``; ``est.covariance``: the same in ``est.parameters`` when they are the unscaled
    MFD coefficients of a model of the fit's order (else None).
    """
    spec = ls_covariance(pr, est.model)
    if spec is not None:
        est.details["modal"] = spec
        if not est.details.get("parameters_scaled") and spec["parameter_covariance"] is not None \
                and est.parameters is not None and spec["parameter_covariance"].shape[0] == est.parameters.size:
            est.covariance = spec["parameter_covariance"]
    return est
