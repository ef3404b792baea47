"""Subspace state-space estimation (SITB ``n4sid``): the N4SID / MOESP family, MIMO.

Model (innovation form, discrete time, ``e`` white with covariance ``Lambda``)::

    x(t+1) = A x(t) + B u(t) + K e(t)
    y(t)   = C x(t) + D u(t) + e(t)

How the numbers are obtained
----------------------------
1. **A and C** by PO-MOESP (Verhaegen 1994; the MOESP member of the N4SID family, Van Overschee
   & De Moor 1996 ch. 4 show that N4SID, MOESP and CVA differ only by the weights around one SVD):
   block Hankel matrices of past inputs/outputs ``W_p = [U_p; Y_p]`` and future inputs/outputs
   ``U_f, Y_f`` with ``f`` block rows each (``horizon``); the LQ factorisation
   ``[U_f; W_p; Y_f] = L Q^T`` (computed as a QR of the transposed Hankel matrix in chunks of
   rows, one chunk in memory at a time); the SVD of the block ``L_32`` gives the extended
   observability matrix ``Gamma_f = U_1 S_1^(1/2)``; ``C`` is its first block row and ``A`` the
   least-squares solution of the shift equation ``Gamma_f[:-p] A = Gamma_f[p:]``. Using the past
   outputs as instruments makes this consistent for innovation-form noise and any persistently
   exciting open-loop input. Inputs and outputs are scaled to unit RMS for this step only (the SVD
   is not scale invariant).
   On noisy data the default (``method="auto"``) takes A and C instead from the predictor
   states of the long ARX model of step 2 (PBSID, Chiuso 2007): ``Gamma_f K_p z_p(t)`` from its
   Markov parameters, its SVD gives the states, and least squares on them ``C`` and ``A``. This
   is consistent under feedback too (PO-MOESP is not: on an unstable plant in closed loop its
   pole was 0.09 off at every N); noise-free data keep PO-MOESP, which is exact there.
2. **B, D, x0 and K** by one linear least-squares problem given ``A, C``: the output is linear in
   them, ``y(t) = C A^t x0 + sum_k C A^(t-1-k) (B u(k) + K e(k)) + D u(t) + e(t)``, with the
   innovations ``e`` replaced by the residuals of a long ARX model (as Hannan-Rissanen does for
   ARMAX). Every regressor column is the response of ``(A - L C, e_l, C)`` to one signal
   (``lti.lsim``): the equations are written for an observer with a gain ``L`` that makes
   ``A - L C`` stable (zero for a stable A), so an unstable A (a plant under feedback) is never
   simulated over the record. For noise-free data (long-ARX residuals at rounding level, or a singular long
   ARX) ``K = 0``; ``K`` is also dropped (``details["kalman"]`` says why) when ``A - K C`` would
   be unstable.
3. **Covariance**: the Gauss approximation of the prediction-error criterion at the estimate,
   ``(sum_t psi(t) Lambda^-1 psi(t)^T)^-1`` with ``psi`` the gradient of the one-step predictor
   of the innovation form w.r.t. all entries of ``A, B, C, (D), (K)`` (forward differences of the
   predictor, one simulation per parameter). The full parameterisation is redundant by the
   ``nx^2`` similarity directions ``T = I + E``; their tangent vectors (``dA = E A - A E``,
   ``dB = E B``, ``dC = -C E``, ``dK = E K``) are projected out explicitly, so the covariance is
   the inverse on the identifiable complement (rank ``n_params``) and the covariance of every
   similarity-invariant quantity (frequency response, poles) is exact to first order. This is the
   covariance the PEM estimate would have; the subspace estimate is not efficient in general, so
   for it this is an approximation (good for white inputs and moderate noise). Without ``K``
   (``kalman=False``, or with instruments) the errors are coloured and the covariance is the
   sandwich ``R^-1 Q R^-1`` of :func:`engines.correlation.sandwich_covariance` with the
   same gradients (95 % band coverage 0.84 -> 0.96 on a 2x2 system with coloured noise).

Order selection: with ``nx="auto"`` the order is the largest gap ``s_k / s_(k+1)`` among the
first ``max_order`` singular values of ``L_32`` (``details["singular_values"]`` holds them all, for
a plot like SITB's order-selection view).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import linalg

from ..checks import as_int
from ..data import DataError
from ..correlation import sandwich_covariance
from ..lti import is_stable_discrete, lsim, stable_poles
from ..threads import blas_limited
from ..types import ArrayLike, FloatArray, JSONDict, Progress
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotations only
    from ..data import TimeData
    from .structures import Estimate

__all__ = ["N4SID"]

#: rows of the transposed Hankel matrix per QR chunk
_ROWS = 4096
#: the ways A and C are found (see N4SID's ``method``)
_METHODS = ("auto", "pbsid", "po-moesp", "pi-moesp")
#: largest default horizon (and long-ARX order) chosen from the data
_AIC_MAX = 30
#: a default horizon spans the pilot estimate's slowest mode until it has decayed to this fraction
_MEMORY_DECAY = 0.1
#: at most this many refits at a longer default horizon
_MEMORY_FITS = 3
#: PI-MOESP's past horizon in future horizons (past inputs are its only instruments)
_PI_PAST = 1


def _estimate_helpers():
    # engines.estimate re-exports N4SID: import its helpers lazily (no import cycle)
    from . import arx as E  # _progress, _signals, _arx_core; Estimate and nrmse_fit as arx imports them
    return E


@dataclass(frozen=True)
class N4SID:
    """Subspace state-space structure (PO-MOESP for A, C; least squares for B, D, x0, K).

    Parameters
    ----------
    nx : int or "auto"
        Number of states; ``"auto"`` picks it from the singular values (largest gap among the
        first ``max_order``).
    horizon : int, optional
        Number of block rows ``f`` of the past and future Hankel matrices. Default: from the
        data, the order (at most 30) of a long ARX model of ``y`` on past ``u, y`` chosen by AIC,
        but at least ``max(10, ceil(nx / p) + 2)`` for ``p`` outputs (``10`` with ``nx="auto"``)
        and at most what N allows; then, while the estimate's slowest stable mode of ``A`` or of
        the predictor ``A - K C`` (modulus ``rho``) needs more (``rho^f > 0.1``), refitted at that
        longer horizon (at most 3 times, at most 30): a slow weakly excited mode, e.g. controller
        poles near closed-loop poles in an indirect ``r -> y`` object, is cut off by the AIC order
        and pulled towards the fast poles by a short horizon. On noise-free data the lower bound.
        ``settings["horizon"]`` holds the one used, ``details["aic_order"]`` the ARX order and
        ``details["memory_horizon"]`` the last estimate's ``f``. Needs ``(f - 1) p >= nx``.
    feedthrough : bool
        Estimate ``D`` (default False: ``D = 0``, a delay of at least one sample, as ``nk = 1``
        in the polynomial structures and SITB ``n4sid``'s default).
    kalman : bool
        Estimate the Kalman gain ``K`` of the innovation form (default True); False gives an
        output-error model (``K = 0``).
    max_order : int
        Largest order considered by ``nx="auto"``.
    method : {"auto", "pbsid", "po-moesp", "pi-moesp"}
        How A and C are found. ``"pbsid"``: from the predictor states of a long ARX model,
        consistent for innovation-form noise in open *and* closed loop (an unstable plant under
        feedback). ``"po-moesp"``: past inputs and outputs as instruments, consistent for
        innovation-form noise in open loop only. ``"pi-moesp"``: past inputs alone as instruments,
        consistent in open loop for *any* output noise independent of the input (the second stage
        of the two-stage method, whose noise ``S_o H e`` has the closed-loop poles), biased under
        feedback. ``"auto"`` (default): ``"po-moesp"`` on noise-free data (exact, the long ARX is
        singular there), ``"pbsid"`` otherwise; with ``fit(..., instruments=r)`` "auto" is
        ``"pi-moesp"`` with the past instruments added. ``details["subspace"]`` names the one used.

    Notes
    -----
    See the module docstring. ``parameters`` are the entries of ``A, B, C, (D), (K)`` row by row;
    ``covariance`` their covariance (rank ``n_params``: the similarity directions have zero
    variance). ``details``: ``K``, ``x0``, ``noise_model`` (``ss(A, K, C, I)``), ``lambda`` (the
    innovation covariance), ``singular_values``, ``horizon``, ``kalman`` (how K was obtained),
    ``fit_per_output``.

    Examples
    --------
    >>> import numpy as np, control
    >>> from engines.lti import lsim
    >>> G = control.ss([[0.8, 0.2], [-0.2, 0.8]], [[1.0], [0.0]], [[1.0, 0.5]], [[0.0]], 1.0)
    >>> u = np.random.default_rng(0).standard_normal(2000)
    >>> y = lsim(G, u)[:, 0]
    >>> est = N4SID("auto").fit(u, y)
    >>> est.settings["nx"]
    2
    >>> bool(np.allclose(np.sort_complex(np.linalg.eigvals(est.model.A)), [0.8 - 0.2j, 0.8 + 0.2j]))
    True
    """

    nx: Any = "auto"
    horizon: Any = None
    feedthrough: bool = False
    kalman: bool = True
    max_order: int = 10
    method: str = "auto"

    def __post_init__(self):
        if isinstance(self.nx, str):
            if self.nx.lower() != "auto":
                raise DataError(f"nx must be a positive integer or 'auto', got {self.nx!r}")
            object.__setattr__(self, "nx", "auto")
        else:
            object.__setattr__(self, "nx", as_int("nx", self.nx, 1, 200))
        if self.horizon is not None:
            object.__setattr__(self, "horizon", as_int("horizon", self.horizon, 2, 200))
        for nm in ("feedthrough", "kalman"):
            v = getattr(self, nm)
            if not isinstance(v, (bool, np.bool_)):
                raise DataError(f"{nm} must be True or False, got {v!r}")
            object.__setattr__(self, nm, bool(v))
        object.__setattr__(self, "max_order", as_int("max_order", self.max_order, 1, 200))
        if not isinstance(self.method, str) or self.method.lower() not in _METHODS:
            raise DataError(f"method must be one of {', '.join(map(repr, _METHODS))}, got {self.method!r}")
        object.__setattr__(self, "method", self.method.lower())

    def n_parameters(self, m: int, p: int) -> int:
        """Number of identifiable parameters for ``m`` inputs and ``p`` outputs (nx given)."""
        n = self.nx if self.nx != "auto" else 0
        return n * (m + p) + (p * m if self.feedthrough else 0) + (n * p if self.kalman else 0)

    @property
    def n_params(self) -> int:
        """Identifiable parameters for one input and one output (as the SISO structures)."""
        return self.n_parameters(1, 1)

    def settings(self) -> JSONDict:
        return {"structure": "N4SID", "nx": self.nx, "horizon": self.horizon, "feedthrough": self.feedthrough,
                "kalman": self.kalman, "max_order": self.max_order, "method": self.method}

    @staticmethod
    def _instruments(instruments, N):
        """The instruments as an (N, q) array scaled to unit RMS per channel."""
        Z = np.asarray(instruments, dtype=float)
        if Z.ndim not in (1, 2) or Z.shape[0] != N:
            raise DataError(f"instruments must be an array of N = {N} rows (one column per signal), got "
                            f"shape {Z.shape}")
        Z = Z.reshape(N, -1)
        sz = np.sqrt(np.mean(Z ** 2, axis=0))
        if not np.all(np.isfinite(sz)) or np.any(sz == 0):
            raise DataError("instruments: a channel is identically zero or not finite; give signals that "
                            "excite the loop (e.g. the reference)")
        return Z / sz

    def _horizon(self, p):
        if self.horizon is not None:
            return self.horizon
        return 10 if self.nx == "auto" else max(10, math.ceil(self.nx / p) + 2)

    @blas_limited()   # small dense products: one BLAS thread (engines.threads)
    def fit(self, x: ArrayLike | TimeData, z: ArrayLike | None = None, Ts: float = 1.0,
            progress: Progress = None, instruments: ArrayLike | None = None) -> Estimate:
        """Estimate the state-space model; arguments as :meth:`engines.estimate.ARX.fit` (MIMO).

        Parameters
        ----------
        instruments : array (N,) or (N, q), optional
            Signals independent of the noise that drive the input (the reference of a closed
            loop whose noise-free input is ``x``, as in the two-stage method's stage 2). A and C
            then come from PI-MOESP with the past inputs *and* past instruments as instruments,
            consistent for any output noise independent of them; ``B, D, x0`` by least squares
            without a noise model (``K = 0``: an ``nx``-state innovation form cannot describe
            such noise). Past inputs alone see an unstable plant mode badly when the input
            ``x = S r`` has a zero at that pole (it does under feedback): its singular value
            sank into the noise below N = 200,000 on issue 27's 2x2 loop, with past
            references it stands 5x clear at N = 2,000. Needs ``method`` "auto" or "pi-moesp".

        Returns
        -------
        Estimate
            ``model`` a ``control.StateSpace`` with ``dt = Ts``; ``settings`` name the order used.
        """
        E = _estimate_helpers()
        report = E._progress(progress)
        x, z, Ts, name = E._signals(x, z, Ts, multi_input=True, multi_output=True)
        # x, z are the arrays of _signals (lazily imported, so untyped here)
        U = x.reshape(x.shape[0], -1)  # type: ignore[union-attr]
        Y = z.reshape(z.shape[0], -1)  # type: ignore[union-attr]
        N, m = U.shape
        p = Y.shape[1]
        f = self._horizon(p)
        J = N - 2 * f + 1
        Zi = None if instruments is None else self._instruments(instruments, N)
        rows = 2 * f * (m + p) + (0 if Zi is None else f * Zi.shape[1])
        if J < rows:
            raise DataError(f"N4SID with horizon {f} and {m} input(s), {p} output(s) needs at least "
                            f"{rows + 2 * f - 1} samples, got N = {N}; give more data or a smaller horizon")
        su = np.sqrt(np.mean(U ** 2, axis=0))
        sy = np.sqrt(np.mean(Y ** 2, axis=0))
        if np.any(su == 0) or np.any(sy == 0):
            raise DataError("N4SID: an input or output channel is identically zero; remove it or use a "
                            "richer experiment")
        if not (np.all(np.isfinite(su)) and np.all(np.isfinite(sy))):
            raise DataError("N4SID: the signals overflow when squared; scale the data")
        aic_order, f_max = None, f
        if self.horizon is None and Zi is None:
            # the data's memory: the AIC order of a long ARX model (slow or nearly cancelling
            # dynamics need more lags than the fixed default sees), within what N allows
            aic_order = _arx_order_aic(U / su, Y / sy, _AIC_MAX, self.feedthrough)
            if aic_order is not None:
                f_max = max(f, (N + 1) // (2 * (m + p) + (0 if Zi is None else Zi.shape[1]) + 2))
                f = int(min(max(f, aic_order), _AIC_MAX, f_max))
        est, cov_at = self._fit_at(U, Y, f, Zi, su, sy, Ts, name, report, E)
        f_mem = None
        if aic_order is not None:
            # the pilot's memory: a slow mode (or a slow predictor, e.g. controller poles near
            # closed-loop poles in an r -> y object) whose weak part the AIC order cuts off; a short
            # horizon pulls such a mode towards the fast ones, so the horizon grows in steps
            for _ in range(_MEMORY_FITS):
                f_mem = _memory_horizon(est, f_max)
                if f_mem <= f:
                    break
                try:
                    est, cov_at = self._fit_at(U, Y, f_mem, Zi, su, sy, Ts, name, report, E)
                except DataError:
                    break   # e.g. no stable predictor at the longer horizon: keep the pilot
                f = f_mem
        est.details.update(aic_order=aic_order, memory_horizon=f_mem)
        report(0.8, "N4SID: covariance")
        A, B, C, D, K, Lam, kalman, Lo = cov_at
        est.parameters, est.covariance = _covariance(A, B, C, D, K, U, Y, Lam, self.feedthrough, kalman, Lo)
        report(1.0, "N4SID: done")
        return est

    def _fit_at(self, U, Y, f, Zi, su, sy, Ts, name, report, E):
        """The fit at horizon ``f`` (steps 1-3 of the module docstring)."""
        N, m = U.shape
        p = Y.shape[1]
        order = int(min(max(2 * f, 2 * (self.nx if self.nx != "auto" else self.max_order) + 2, 20),
                        max(N // (10 * (p + m)), 1)))
        report(0.0, "N4SID: long ARX model (innovations, predictor)")
        # with instruments the noise is not modelled: the long ARX (innovations) is not needed
        arx = None if Zi is not None else _long_arx(U, Y, max(order, f + 1), E, self.feedthrough)
        how_ac = self.method
        if Zi is not None:
            if how_ac not in ("auto", "pi-moesp"):
                raise DataError(f"N4SID: instruments need method 'auto' or 'pi-moesp' (past inputs and "
                                f"instruments as instruments), got method {self.method!r}")
            how_ac = "pi-moesp"
        elif how_ac == "auto":
            # noise-free data: PO-MOESP is exact (open or closed loop) and the long ARX is singular
            how_ac = "po-moesp" if arx is None else "pbsid"
        if how_ac == "pbsid" and arx is None:
            raise DataError("N4SID: method 'pbsid' needs noisy data (the long ARX model is singular on "
                            "noise-free data); use method 'auto' or 'po-moesp'")
        ehat = None if arx is None else arx[1]
        if how_ac == "pbsid" and arx is not None:
            report(0.1, "N4SID: predictor states from the long ARX model")
            Mx = _predictor_state_basis(U, Y, arx[0], f, sy)
            w, V = linalg.eigh(Mx.T @ Mx)
            s = np.sqrt(np.clip(w[::-1], 0.0, None) / Mx.shape[0])
            V = V[:, ::-1]
        else:
            report(0.1, "N4SID: LQ factorisation of the Hankel matrices")
            fp = f if how_ac == "po-moesp" else _PI_PAST * f
            L = _lq_hankel(U / su, Y / sy, f, with_past_outputs=how_ac == "po-moesp", past=fp, inst=Zi)
            r_f = f * m
            q = 0 if Zi is None else Zi.shape[1]
            r_w = r_f + fp * (m + q + (p if how_ac == "po-moesp" else 0))
            Us, s, _ = linalg.svd(L[r_w:, r_f:r_w], full_matrices=False)
        n_max = (f - 1) * p
        if self.nx == "auto":
            kmax = min(self.max_order, n_max, s.size - 1)
            if kmax < 1:
                raise DataError(f"N4SID: horizon {f} leaves no order to choose from; use a larger horizon")
            sf = np.maximum(s, s[0] * 1e-15) if s[0] > 0 else np.ones_like(s)
            n = int(np.argmax(sf[:kmax] / sf[1:kmax + 1])) + 1
        else:
            n = self.nx
            if n > n_max:
                raise DataError(f"N4SID: nx = {n} needs a horizon of at least {math.ceil(n / p) + 1} "
                                f"(got {f}); give a larger horizon")
        if s[0] == 0 or s[n - 1] <= 1e-13 * s[0]:
            raise DataError(f"N4SID: only {int(np.sum(s > 1e-13 * s[0]))} singular values are nonzero, "
                            f"fewer than nx = {n}; lower nx (the data do not show {n} states)")
        if how_ac != "pbsid":
            report(0.3, f"N4SID: order {n}, A and C from the observability matrix")
            Gam = Us[:, :n] * np.sqrt(s[:n])
            A = linalg.lstsq(Gam[:-p], Gam[p:])[0]
            C = sy[:, None] * Gam[:p]
        else:
            report(0.3, f"N4SID: order {n}, A and C from the predictor states")
            A, C = _a_c_from_states(Mx @ V[:, :n], U[-Mx.shape[0]:] / su, Y[-Mx.shape[0]:] / sy, self.feedthrough)
            C = sy[:, None] * C
        use_k = self.kalman and Zi is None
        B, D, K, x0, eps, how, Lo = _input_and_noise(A, C, U, Y, n, self.feedthrough,
                                                     ehat if use_k else None, report, sy)
        if not self.kalman:
            how = "not estimated (kalman=False)"
        elif Zi is not None:
            how = "not estimated (instruments: the noise is not modelled)"
        Lam = eps.T @ eps / N
        model = control.ss(A, B, C, D, Ts)
        noise = control.ss(A, K, C, np.eye(p), Ts)
        fits = None
        if is_stable_discrete(np.linalg.eigvals(A)):
            Ys = lsim(model, U)
            fits = [E.nrmse_fit(Y[:, i], Ys[:, i]) for i in range(p)]
        settings = {**self.settings(), "nx": n, "horizon": f}
        return E.Estimate(
            model=model, method="N4SID", settings=settings, parameters=None, covariance=None,
            loss=float(np.trace(Lam)) / p, fit=None if fits is None else float(np.mean(fits)),
            details={"K": K, "x0": x0, "noise_model": noise, "lambda": Lam if p > 1 else float(Lam[0, 0]),
                     "singular_values": s, "horizon": f,
                     "subspace": how_ac + ("" if Zi is None else " (with instruments)"), "kalman": how, "nx_requested": self.nx,
                     "fit_per_output": fits},
            data_name=name,
        ), (A, B, C, D, K, Lam, how == "estimated", Lo)


def _lq_hankel(U, Y, f, with_past_outputs=True, past=None, inst=None):
    """Lower-triangular L of ``[U_f; U_p; Z_p; Y_p; Y_f] = L Q^T`` (future block rows of f samples,
    past ones of ``past``, default f; ``Z_p`` past instruments ``inst``, absent for None); without
    past outputs (PI-MOESP) of ``[U_f; U_p; Z_p; Y_f]``."""
    N, m = U.shape
    p = Y.shape[1]
    fp = f if past is None else past
    J = N - f - fp + 1
    wu = sliding_window_view(U, f + fp, axis=0)  # (J, m, f + fp): wu[t, c, k] = U[t + k, c]
    wy = sliding_window_view(Y, f + fp, axis=0)
    q = 0 if inst is None else inst.shape[1]
    wz = None if inst is None else sliding_window_view(inst, f + fp, axis=0)
    ncol = (f + fp) * (m + p) + fp * q
    R = np.zeros((0, ncol))
    for c0 in range(0, J, _ROWS):  # chunks of Hankel columns
        c1 = min(c0 + _ROWS, J)
        bu = np.swapaxes(wu[c0:c1], 1, 2)  # (rows, f + fp, m), time-major inside a block row
        by = np.swapaxes(wy[c0:c1], 1, 2)
        bz = [] if wz is None else [np.swapaxes(wz[c0:c1], 1, 2)[:, :fp].reshape(c1 - c0, -1)]
        P = np.concatenate([bu[:, fp:].reshape(c1 - c0, -1), bu[:, :fp].reshape(c1 - c0, -1), *bz,
                            by[:, :fp].reshape(c1 - c0, -1), by[:, fp:].reshape(c1 - c0, -1)], axis=1)
        R = linalg.qr(np.vstack([R, P]), mode="r")[0][:ncol]
    if not with_past_outputs:
        # P^T P = R^T R, so the R factor of a column subset is that of the same columns of R
        o = (f + fp) * m + fp * q
        keep = np.r_[0:o, o + fp * p:ncol]
        R = linalg.qr(R[:, keep], mode="r")[0]
    return R.T


def _responses(A, C, s):
    """(N, p, n): column l is the output of ``x(t+1) = A x + e_l s(t), y = C x`` (zero start)."""
    n = A.shape[0]
    out = np.empty((s.shape[0], C.shape[0], n))
    for l in range(n):  # loop over states
        out[:, :, l] = lsim(control.ss(A, np.eye(n)[:, [l]], C, np.zeros((C.shape[0], 1)), 1.0), s)
    return out


def _free_responses(A, C, N):
    """(N, p, n): ``C A^t e_l``, as the response of ``(A, A e_l, C, C e_l)`` to a unit pulse."""
    n, p = A.shape[0], C.shape[0]
    pulse = np.zeros(N)
    pulse[0] = 1.0
    out = np.empty((N, p, n))
    for l in range(n):  # loop over states
        out[:, :, l] = lsim(control.ss(A, A[:, [l]], C, C[:, [l]], 1.0), pulse)
    return out


def _memory_horizon(est, f_max):
    """The horizon that spans the memory of a pilot estimate: ``f`` with ``rho^f <= _MEMORY_DECAY``
    for ``rho`` the slowest stable eigenvalue of ``A`` and of the predictor ``A - K C``, within
    ``_AIC_MAX`` and ``f_max``."""
    A = np.asarray(est.model.A)
    eig = np.r_[np.linalg.eigvals(A), np.linalg.eigvals(A - est.details["K"] @ np.asarray(est.model.C))]
    eig = eig[stable_poles(eig, discrete=True)]
    rho = float(np.max(np.abs(eig), initial=0.0))
    f = 1 if rho == 0 else math.ceil(math.log(_MEMORY_DECAY) / math.log(rho))
    return int(min(f, _AIC_MAX, f_max))


def _arx_order_aic(U, Y, qmax, feedthrough):
    """The number of lags ``q <= qmax`` of the ARX model ``y(t) = sum_k Xi_k [u; y](t - k) (+ D u(t))``
    minimising AIC ``N log det Sigma_q + 2 q (m + p) p``, or None for noise-free data.

    All orders from one Cholesky factor: with the regressors ordered by lag, the residual
    covariance of the first q lags is ``Y^T Y - R_qy^T R_qy`` (``R`` the factor of the Gram of
    ``[Phi, Y]``), so the scan costs one Gram matrix."""
    N, m = U.shape
    p = Y.shape[1]
    qmax = int(min(qmax, max((N // 4) // (m + p) - 1, 1)))
    W = np.hstack([U, Y])
    lead = m if feedthrough else 0
    d = lead + qmax * (m + p)
    G = np.zeros((d + p, d + p))
    for c0 in range(qmax, N, _ROWS):  # Gram of [u(t) (if D), z(t-1), .., z(t-qmax), y(t)] in chunks
        c1 = min(c0 + _ROWS, N)
        cols = ([U[c0:c1]] if feedthrough else []) + [W[c0 - k:c1 - k] for k in range(1, qmax + 1)] + [Y[c0:c1]]
        P = np.hstack(cols)
        G += P.T @ P
    Ne = N - qmax
    try:
        R = linalg.cholesky(G + 1e-13 * np.trace(G) / G.shape[0] * np.eye(G.shape[0]), lower=False)
    except linalg.LinAlgError:
        return None
    Yy = G[d:, d:]
    best, q_best = np.inf, None
    for q in range(1, qmax + 1):
        k = lead + q * (m + p)
        Rq = R[:k, d:]
        Sig = (Yy - Rq.T @ Rq) / Ne
        sign, logdet = np.linalg.slogdet(Sig)
        if sign <= 0 or np.any(np.diag(Sig) < 1e-10 * np.diag(Yy) / Ne):
            return None  # residuals at rounding level: noise-free data
        aic = Ne * logdet + 2 * q * (m + p) * p
        if aic < best:
            best, q_best = aic, q
    return q_best


def _long_arx(U, Y, order, E, feedthrough=False):
    """A long ARX (VARX) model: its predictor Markov parameters and residuals (the innovations), or
    None for noise-free data (residuals at rounding level, or a singular regression).

    ``Xi[k - 1]`` (p x (m + p)) maps ``[u(t - k); y(t - k)]`` to the prediction of ``y(t)``
    (``k = 1 .. order``). Without feedthrough the ARX has no ``u(t)`` term: under feedback ``u(t)``
    depends on ``e(t)`` (a controller with a direct term), and regressing on it would bias the
    innovations."""
    N, m = U.shape
    p = Y.shape[1]
    nk = 0 if feedthrough else 1
    xs = [U[:, j] for j in range(m)]
    Z = Y[:, 0] if p == 1 else Y
    try:
        theta, _, EE, neq, _ = E._arx_core(Z, xs, order, [order + 1 - nk] * m, [nk] * m, "N4SID noise model")
    except DataError:
        return None
    ssr = np.atleast_2d(EE)
    if np.all(np.diag(ssr) < 1e-20 * np.sum(Y ** 2, axis=0)):
        return None
    th = theta.reshape(theta.shape[0], -1)
    Xi = np.zeros((order, p, m + p))
    for j in range(p):  # coefficients of -y_j(t - k) in A(q)
        Xi[:, :, m + j] = -th[j * order:(j + 1) * order, :]
    o = p * order
    Dd = np.zeros((p, m))
    for j in range(m):  # coefficients of u_j(t - k), k = nk .. order
        b = th[o:o + order + 1 - nk, :]
        if nk == 0:
            Dd[:, j] = b[0]
            b = b[1:]
        Xi[:, :, j] = b
        o += order + 1 - nk
    from scipy.signal import lfilter
    e = Y - U @ Dd.T
    W = np.hstack([U, Y])
    for i in range(p):  # residual of output equation i
        for c in range(m + p):
            e[:, i] -= lfilter(np.r_[0.0, Xi[:, i, c]], [1.0], W[:, c])
    e[:order] = 0.0  # the first equations see the unknown pre-history
    return Xi, e


def _predictor_state_basis(U, Y, Xi, f, sy):
    """(J, f p): row t holds ``sum_(j >= 1) Xi[i + j] z(t - j)`` for ``i = 0 .. f - 1`` (PBSID's
    ``Gamma_f K_p z_p(t)``, the predictor states seen through f future outputs), outputs scaled by
    ``sy``; rows ``t = order .. N - 1`` (a full past)."""
    order, p, mp = Xi.shape
    W = np.hstack([U, Y])
    N = W.shape[0]
    from scipy.signal import lfilter
    M = np.zeros((N - order, f * p))
    for i in range(f):  # future step i sees the Markov parameters i + 1 .. order
        for c in range(p):
            acc = np.zeros(N)
            for ch in range(mp):
                acc += lfilter(np.r_[0.0, Xi[i:, c, ch]], [1.0], W[:, ch])
            M[:, i * p + c] = acc[order:] / sy[c]
    return M


def _a_c_from_states(X, U, Y, feedthrough):
    """A and C (scaled coordinates) by least squares on the estimated states:
    ``y(t) = C x(t) (+ D u(t)) + e(t)``, then ``x(t + 1) = A x(t) + B u(t) + K e(t)``."""
    n = X.shape[1]
    R1 = np.hstack([X, U]) if feedthrough else X
    th = linalg.lstsq(R1, Y)[0]
    C = th[:n].T
    e = Y - R1 @ th
    R2 = np.hstack([X[:-1], U[:-1], e[:-1]])
    A = linalg.lstsq(R2, X[1:])[0][:n].T
    return A, C


def _observer_gain(A, C, sy):
    """A gain ``L`` with ``A - L C`` stable: zero for a stable ``A``, else the steady-state Kalman
    gain for unit state and output noise (in the unit-RMS output scaling, so it does not depend on
    the units of y). Simulating an unstable ``A`` over the record overflows; its observer does not."""
    n, p = A.shape[0], C.shape[0]
    if is_stable_discrete(np.linalg.eigvals(A)):
        return np.zeros((n, p))
    Cs = C / sy[:, None]
    try:
        P = linalg.solve_discrete_are(A.T, Cs.T, np.eye(n), np.eye(p))
        L = A @ P @ Cs.T @ linalg.inv(Cs @ P @ Cs.T + np.eye(p))
    except (linalg.LinAlgError, ValueError):
        L = None
    if L is None or not np.all(np.isfinite(L)) or not is_stable_discrete(np.linalg.eigvals(A - L @ Cs)):
        raise DataError("N4SID: the estimated A is unstable and (A, C) is not detectable, so no stable "
                        "predictor exists for B, D and x0; try another order or horizon")
    return L / sy[None, :]


def _input_and_noise(A, C, U, Y, n, feedthrough, ehat, report, sy):
    """B, D, K, x0 by least squares given A, C; returns them, the residuals, how K was found and the
    observer gain ``L`` used for the predictor when ``K = 0``.

    The regression is written for the observer ``x(t+1) = (A - L C) x + (B - L D) u + L (y - e)
    + K e`` (``e`` the long-ARX innovations, zero for noise-free data), which is the innovation form
    rearranged, so it is linear in ``x0, B, D, K`` for any ``L``; with ``A - L C`` stable no regressor
    grows over the record even when ``A`` is unstable (a plant under feedback)."""
    N, m = U.shape
    p = Y.shape[1]
    how = "estimated" if ehat is not None else "zero (the data are noise-free)"
    report(0.6, "N4SID: B, D, x0 and K by least squares")
    L = _observer_gain(A, C, sy)
    Ab = A - L @ C
    ye = Y if ehat is None else Y - ehat
    target = ye - lsim(control.ss(Ab, L, C, np.zeros((p, p)), 1.0), ye) if np.any(L) else ye
    Bc = [_responses(Ab, C, U[:, j]) for j in range(m)]  # B[:, j]
    cols = [_free_responses(Ab, C, N)] + Bc
    if feedthrough:
        Dc = np.zeros((N, p, p * m))
        for i in range(p):  # D[i, j] enters output i directly and the observer state through -L[:, i]
            for j in range(m):
                Dc[:, i, i * m + j] = U[:, j]
                Dc[:, :, i * m + j] -= Bc[j] @ L[:, i]
        cols.append(Dc)
    if ehat is not None:
        cols += [_responses(Ab, C, ehat[:, j]) for j in range(p)]  # K[:, j]
    Phi = np.concatenate(cols, axis=2).reshape(N * p, -1)
    if not np.all(np.isfinite(Phi)) or np.abs(Phi).max() > 1e100:
        raise DataError("N4SID: the regressors of B, D and x0 overflow on this record (the estimated "
                        "observer is nearly unstable); try another order or horizon")
    sc = np.linalg.norm(Phi, axis=0)
    sc[sc == 0] = 1.0
    sol, _, rank, sv = linalg.lstsq(Phi / sc, target.reshape(-1))
    sol = sol / sc
    if rank < Phi.shape[1] and ehat is None:
        raise DataError("N4SID: B (and D, x0) are not identifiable from these data (singular regression); "
                        "the input is not exciting enough or nx is too high")
    x0 = sol[:n]
    o = n
    B = sol[o:o + n * m].reshape(m, n).T
    o += n * m
    D = np.zeros((p, m))
    if feedthrough:
        D = sol[o:o + p * m].reshape(p, m)
        o += p * m
    K = np.zeros((n, p))
    if ehat is not None:
        K = sol[o:o + n * p].reshape(p, n).T
        if not is_stable_discrete(np.linalg.eigvals(A - K @ C)):
            # an unstable predictor is no innovation model: keep B, D, x0 without the noise part
            B, D, K, x0, eps, _, L = _input_and_noise(A, C, U, Y, n, feedthrough, None, report, sy)
            return B, D, K, x0, eps, "zero (the estimated predictor A - K C was unstable)", L
    eps = _prediction_errors(A, B, C, D, K if ehat is not None else L, U, Y, x0)
    return B, D, K, x0, eps, how, L


def _prediction_errors(A, B, C, D, K, U, Y, x0=None):
    """One-step prediction errors of the innovation form (predictor ``A - K C``); with ``K = 0`` and
    an unstable ``A`` pass the observer gain as ``K`` (the residuals are then those of the observer,
    the simulation of ``A`` alone would diverge)."""
    pred = control.ss(A - K @ C, np.hstack([B - K @ D, K]), C, np.hstack([D, np.zeros((C.shape[0], K.shape[1]))]),
                      1.0)
    W = np.hstack([U, Y])
    Yh = lsim(pred, W) if x0 is None or not np.any(x0) else lsim(pred, W, x0=x0)
    return Y - Yh


def _pack(A, B, C, D, K, feedthrough, kalman):
    parts = [A.ravel(), B.ravel(), C.ravel()]
    if feedthrough:
        parts.append(D.ravel())
    if kalman:
        parts.append(K.ravel())
    return np.concatenate(parts)


def _unpack(theta, n, m, p, feedthrough, kalman):
    o = 0
    out = []
    for shape, use in (((n, n), True), ((n, m), True), ((p, n), True), ((p, m), feedthrough), ((n, p), kalman)):
        if use:
            k = shape[0] * shape[1]
            out.append(theta[o:o + k].reshape(shape))
            o += k
        else:
            out.append(np.zeros(shape))
    return out


def similarity_tangents(A: FloatArray, B: FloatArray, C: FloatArray, K: FloatArray, feedthrough: bool,
                        kalman: bool) -> FloatArray:
    """(d, n^2): tangent vectors of ``(A, B, C, D, K) -> (T A T^-1, T B, C T^-1, D, T K)`` at T = I."""
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    cols = []
    for i in range(n):
        for j in range(n):
            Em = np.zeros((n, n))
            Em[i, j] = 1.0
            cols.append(_pack(Em @ A - A @ Em, Em @ B, -C @ Em, np.zeros((p, m)), Em @ K, feedthrough, kalman))
    return np.array(cols).T


def identifiable_basis(A: FloatArray, B: FloatArray, C: FloatArray, K: FloatArray, feedthrough: bool,
                       kalman: bool) -> FloatArray:
    """Orthonormal basis (d, d - n^2) of the complement of the similarity directions."""
    T = similarity_tangents(A, B, C, K, feedthrough, kalman)
    Q, _ = linalg.qr(T, mode="full")
    return Q[:, T.shape[1]:]


def _covariance(A, B, C, D, K, U, Y, Lam, feedthrough, kalman, observer=None):
    """Parameters and their Gauss-approximation covariance (similarity directions projected out).

    Without ``K`` (``kalman`` False) the predictor uses the fixed ``observer`` gain (zero for a
    stable A), as the least squares of B, D did."""
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    theta = _pack(A, B, C, D, K, feedthrough, kalman)
    N = Y.shape[0]
    Lo = np.zeros_like(K) if observer is None else observer
    eps0 = _prediction_errors(A, B, C, D, K if kalman else Lo, U, Y)
    d = theta.size
    Psi = np.empty((N, p, d))
    for k in range(d):  # one predictor simulation per parameter
        h = 1e-7 * max(1.0, abs(theta[k]))
        th = theta.copy()
        th[k] += h
        Ak, Bk, Ck, Dk, Kk = _unpack(th, n, m, p, feedthrough, kalman)
        Psi[:, :, k] = -(_prediction_errors(Ak, Bk, Ck, Dk, Kk if kalman else Lo, U, Y) - eps0) / h
    try:
        Li = linalg.inv(np.atleast_2d(Lam))
    except (linalg.LinAlgError, ValueError):
        return theta, None
    if not np.all(np.isfinite(Li)) or np.any(np.diag(Lam) <= 0):
        return theta, None
    Lc = linalg.cholesky(Li, lower=True)  # Lambda^-1 = Lc Lc^T: weight the gradients by Lc^T
    Pw = np.tensordot(Psi, Lc, axes=([1], [0])).transpose(0, 2, 1).reshape(N * p, d)
    H = Pw.T @ Pw
    Q = identifiable_basis(A, B, C, K, feedthrough, kalman)
    Hq = Q.T @ H @ Q
    sq = np.sqrt(np.abs(np.diag(Hq)))
    sq[sq == 0] = 1.0
    if not kalman:
        # no noise model: the output (or observer) errors are coloured, so the Gauss formula
        # (white errors) is too narrow (band coverage 0.84 at 95 % on a 2x2 system, 0.65 in one
        # element): the sandwich R^-1 Q R^-1 (Ljung 1999 eq. 9.42) with the same gradients
        Pq = Pw.reshape(N, p, d) @ (Q / sq)
        P = sandwich_covariance(Pq, eps0 @ Lc)
        cov = Q @ (P / np.outer(sq, sq)) @ Q.T
        return theta, (cov + cov.T) / 2
    Hs = Hq / np.outer(sq, sq)
    try:
        w = linalg.eigvalsh(Hs)
        # an over-specified order leaves directions the data do not determine: pseudo-inverse
        Hi = linalg.inv(Hs) if w[0] > 1e-12 * w[-1] else linalg.pinv(Hs, rtol=1e-12)
    except (linalg.LinAlgError, ValueError):
        return theta, None
    cov = Q @ (Hi / np.outer(sq, sq)) @ Q.T
    return theta, (cov + cov.T) / 2
