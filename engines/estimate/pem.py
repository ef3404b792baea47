"""The prediction-error structures ARMAX (``A z = B x + C e``), OE (``z = B/F x + e``) and BJ
(``z = B/F x + C/D e``): Levenberg–Marquardt on ``sum eps(t)^2`` with the Jacobian's normal
equations from lagged sums, Hannan–Rissanen and ARX starts, stability of C, D, F kept.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, signal

from ..checks import as_int
from ..data import DataError, TimeData
from ..lti import tf_q
from ..types import ArrayLike, JSONDict, Progress
from .arx import (_arx_core, _check_orders_vs_N, _progress, _reflect, _signals, _simulate,
                  _stable_poly)
from .lagged import _gram, _sumsq
from .result import Estimate, nrmse_fit

__all__ = ["ARMAX", "OE", "BJ"]


# --------------------------------------------------------------------------------------------
# prediction-error method for the general model  A z = B/F x + C/D e
# --------------------------------------------------------------------------------------------
class _PEM:
    """Residual, Jacobian products and Levenberg-Marquardt for ``A z = B/F x + C/D e`` (SISO).

    ``eps = D/C (A z - B/F x)`` with zero initial conditions, summed over all N samples. Parameter
    order: a, b, c, d, f (SITB). Jacobian columns (each a delayed copy of one filtered signal):
    ``d eps/d a_k = D/C z(t-k)``, ``d eps/d b_k = -D/(CF) x(t-nk-k+1)``, ``d eps/d c_k = -1/C eps(t-k)``,
    ``d eps/d d_k = 1/C v(t-k)`` with ``v = A z - B/F x``, ``d eps/d f_k = D/(CF) w(t-k)`` with ``w = B/F x``.
    """

    def __init__(self, x, z, na, nb, nc, nd, nf, nk):
        self.x, self.z = x, z
        self.n = (na, nb, nc, nd, nf)
        self.nk = nk
        self.N = z.shape[0]
        self.d = na + nb + nc + nd + nf
        self.zz = _sumsq(z)

    def polys(self, theta):
        na, nb, nc, nd, nf = self.n
        o = np.cumsum([0, na, nb, nc, nd, nf])
        one = np.ones(1)
        A = np.concatenate([one, theta[o[0]:o[1]]])
        # nb = 0 (ARMA): B is the zero polynomial, kept non-empty as in ARX (lfilter, tf_q need a coefficient)
        B = np.concatenate([np.zeros(self.nk if nb else max(self.nk, 1)), theta[o[1]:o[2]]])
        C = np.concatenate([one, theta[o[2]:o[3]]])
        D = np.concatenate([one, theta[o[3]:o[4]]])
        F = np.concatenate([one, theta[o[4]:o[5]]])
        return A, B, C, D, F

    def stable(self, theta):
        _, _, C, D, F = self.polys(theta)
        return _stable_poly(C) and _stable_poly(D) and _stable_poly(F)

    def residual(self, theta):
        A, B, C, D, F = self.polys(theta)
        w = signal.lfilter(B, F, self.x) if self.n[1] else np.zeros(self.N)
        v = (np.convolve(self.z, A)[:self.N] if A.size > 1 else self.z) - w
        eps = signal.lfilter(D, C, v) if (C.size > 1 or D.size > 1) else v
        return w, v, eps

    def loss(self, theta):
        eps = self.residual(theta)[2]
        return _sumsq(eps)

    def normal(self, theta):
        """(V, J^T eps, J^T J) at theta from lagged-product sums of the filtered signals."""
        na, nb, nc, nd, nf = self.n
        A, B, C, D, F = self.polys(theta)
        w, v, eps = self.residual(theta)
        CF = np.convolve(C, F)
        sigs = []
        if na:
            sigs.append((signal.lfilter(D, C, self.z), 1, na))
        if nb:
            sigs.append((-signal.lfilter(D, CF, self.x), self.nk, nb))
        if nc:
            sigs.append((-signal.lfilter([1.0], C, eps), 1, nc))
        if nd:
            sigs.append((signal.lfilter([1.0], C, v), 1, nd))
        if nf:
            sigs.append((signal.lfilter(D, CF, w), 1, nf))
        # sums over the whole record with zero initial conditions (start=None)
        G = _gram([(eps, 0, 1)] + sigs, None, self.N)
        return float(G[0, 0]), G[1:, 0], G[1:, 1:]

    def minimise(self, theta, maxiter, report, what):
        """Levenberg-Marquardt (Marquardt scaling, Nielsen's damping update from the gain ratio).

        Steps that destabilise C, D or F are rejected like steps that increase V. Stops when the
        step is below ``1e-7`` standard deviations of every parameter or ``1e-10`` relative, when
        no step decreases V any more, or after ``maxiter`` iterations.
        """
        V, g, H = self.normal(theta)
        if not (np.isfinite(V) and np.all(np.isfinite(g)) and np.all(np.isfinite(H))):
            raise DataError(f"{what}: the prediction errors overflow at the initial estimate; the data "
                            "are too large (scale them) or the initial model is unusable")
        mu, nu, it, status = 1e-3, 2.0, 0, "maximum number of iterations reached"
        tiny = 1e-30 * max(self.zz, 1e-300)
        I = np.eye(self.d)
        for it in range(1, maxiter + 1):
            if V <= tiny:
                status = "zero residual"
                break
            s = np.sqrt(np.diag(H))
            s[s == 0] = 1.0
            Hs = H / np.outer(s, s)
            gs = g / s
            try:  # parameter standard deviations at theta, the natural scale of a step
                sig = np.sqrt(np.abs(np.diag(linalg.inv(Hs))) * V / max(self.N - self.d, 1)) / s
            except (linalg.LinAlgError, ValueError):
                sig = np.zeros(self.d)
            accepted = tiny = False
            for _ in range(60):  # bounded damping increases
                try:
                    ds = -linalg.solve(Hs + mu * I, gs, assume_a="pos")
                except (linalg.LinAlgError, ValueError):
                    mu, nu = mu * nu, nu * 2.0
                    continue
                delta = ds / s
                if (np.linalg.norm(delta) <= 1e-13 * (1.0 + np.linalg.norm(theta))
                        or np.all(np.abs(delta) <= 1e-9 * sig)):
                    tiny = True  # the step is at rounding level: nothing left to gain
                    break
                cand = theta + delta
                if not np.all(np.isfinite(cand)) or not self.stable(cand):
                    mu, nu = mu * nu, nu * 2.0
                    continue
                Vc = self.loss(cand)
                if Vc < V:
                    accepted = True
                    break
                mu, nu = mu * nu, nu * 2.0
            if not accepted:
                status = "converged" if tiny else "stopped: no step decreases the criterion"
                break
            # quadratic line search along the step: a Gauss-Newton step that overshoots (the
            # criterion is curved more than J^T J says, e.g. under-modelled noise) makes the
            # iterates oscillate and converge slowly; one extra evaluation cures it
            slope = 2.0 * (g @ delta)
            curv = Vc - V - slope
            if slope < 0 and curv > 0:
                alpha = -slope / (2.0 * curv)
                if 0.05 < alpha < 0.9:
                    cand2 = theta + alpha * delta
                    if self.stable(cand2):
                        V2 = self.loss(cand2)
                        if V2 < Vc:
                            cand, Vc, delta, ds = cand2, V2, alpha * delta, alpha * ds
            # gain ratio: actual decrease over the decrease predicted by the linearised model
            pred = -(2.0 * (gs @ ds) + ds @ Hs @ ds)
            rho = (V - Vc) / pred if pred > 0 else 1.0
            mu, nu = max(mu * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), 1e-15), 2.0
            # relative decrease of V is no use as a test: near the optimum it reaches rounding
            # level while the parameters are still ~1e-8 off; test the step instead
            small = (np.linalg.norm(delta) <= 1e-10 * (1.0 + np.linalg.norm(theta))
                     or bool(np.all(np.abs(delta) <= 1e-7 * sig)))
            theta = cand
            V, g, H = self.normal(theta)
            report(min(0.1 + 0.9 * it / maxiter, 0.99), f"{what}: iteration {it}, V/N = {V / self.N:.6g}")
            if small:
                status = "converged"
                break
        return theta, V, H, it, status


def _hannan_rissanen(z, xs, na, nbs, nks, nc):
    """Initial A, B (per input), C for ``A z = B x + C e``: long ARX for e, then least squares."""
    N = z.shape[0]
    n_hi = int(min(max(2 * (na + nc) + 4, 10), max((N // 10) - sum(nbs), 1), 60))
    e = None
    try:
        th, _, _, _, _ = _arx_core(z, xs, n_hi, [n_hi] * len(xs), nks, "initialisation")
        Ahi = np.concatenate([[1.0], th[:n_hi]])
        e = signal.lfilter(Ahi, [1.0], z)
        o = n_hi
        for x, k in zip(xs, nks):
            e = e - signal.lfilter(np.concatenate([np.zeros(k), th[o:o + n_hi]]), [1.0], x)
            o += n_hi
        th, _, _, _, _ = _arx_core(z, xs + [e], na, list(nbs) + [nc], list(nks) + [1], "initialisation")
        return th[:na], th[na:na + sum(nbs)], _reflect(np.concatenate([[1.0], th[na + sum(nbs):]]))[1:]
    except DataError:
        # e.g. noise-free data: the long ARX is singular; start from the ARX of the model orders
        th, _, _, _, _ = _arx_core(z, xs, na, nbs, nks, "initialisation")
        return th[:na], th[na:], np.zeros(nc)


def _oe_init(x, z, nb, nf, nk):
    """B, F for ``z = B/F x + e``: ARX(nf, nb, nk), then one instrumental-variable step."""
    th, _, _, _, _ = _arx_core(z, [x], nf, [nb], [nk], "initialisation")
    F = _reflect(np.concatenate([[1.0], th[:nf]]))
    B = np.concatenate([np.zeros(nk), th[nf:]])
    if nf == 0:
        return th[nf:], F[1:]
    zh = signal.lfilter(B, F, x)
    start = max(nf, nk + nb - 1)
    Gx = _gram([(zh, 1, nf), (x, nk, nb)], start, z.shape[0], right=[(z, 0, nf + 1), (x, nk, nb)])
    sign = np.concatenate([-np.ones(nf), np.ones(nb)])
    Zp = Gx[:, 1:] * np.outer(sign, sign)
    Zz = Gx[:, 0] * sign
    try:
        sv = linalg.svdvals(Zp)
        if sv[-1] > 1e-10 * sv[0]:
            th_iv = linalg.solve(Zp, Zz)
            if np.all(np.isfinite(th_iv)):
                th = th_iv
    except (linalg.LinAlgError, ValueError):
        pass
    return th[nf:], _reflect(np.concatenate([[1.0], th[:nf]]))[1:]


def _pem_estimate(method, settings, orders, theta0, x, z, Ts, name, maxiter, report):
    """Run the PEM from theta0 and package the Estimate."""
    na, nb, nc, nd, nf, nk = orders
    pem = _PEM(x, z, na, nb, nc, nd, nf, nk)
    theta, V, H, it, status = pem.minimise(np.asarray(theta0, float), maxiter, report, method)
    d, N = theta.size, z.shape[0]
    lam = V / max(N - d, 1)
    s = np.sqrt(np.diag(H))
    s[s == 0] = 1.0
    Hs = H / np.outer(s, s)
    w = linalg.eigvalsh(Hs)
    identifiable = bool(w[0] > 1e-12 * w[-1])
    Hinv = (linalg.inv(Hs) if identifiable else linalg.pinv(Hs, rtol=1e-12)) / np.outer(s, s)
    A, B, C, D, F = pem.polys(theta)
    AF = np.convolve(A, F)
    model = tf_q(B, AF, Ts)
    zsim = _simulate([B], AF, [x])
    report(1.0, f"{method}: {status} after {it} iterations")
    return Estimate(
        model=model, method=method, settings=settings, parameters=theta, covariance=lam * Hinv,
        loss=V / N, fit=None if zsim is None else nrmse_fit(z, zsim),
        details={"A": A, "B": B, "C": C, "D": D, "F": F, "noise_model": tf_q(C, np.convolve(A, D), Ts),
                 "lambda": lam, "iterations": it, "status": status, "identifiable": identifiable},
        data_name=name,
    )


def _check_pem_orders(N, orders, what):
    na, nb, nc, nd, nf, nk = orders
    _check_orders_vs_N(N, na + nb + nc + nd + nf, max(na, nk + nb - 1, nc, nd, nf), what)


@dataclass(frozen=True)
class ARMAX:
    """ARMAX structure ``A z = B x + C e`` by prediction-error minimisation.

    Parameters
    ----------
    na, nb, nc : int
        Orders of A (poles), B (coefficients) and C (noise zeros). ``nb = 0`` gives the ARMA
        model ``A z = C e`` (the input is not used, ``model`` is zero, ``details["B"]`` is zero).
    nk : int
        Input delay in samples.
    maxiter : int
        Maximum number of Levenberg-Marquardt iterations.

    Notes
    -----
    Initialised by Hannan-Rissanen (long ARX for the innovations, then least squares of
    ``A z = B x + (C - 1) e_hat``), C reflected into the unit circle; then PEM (module docstring).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> rng = np.random.default_rng(0)
    >>> u, e = rng.standard_normal(2000), 0.1 * rng.standard_normal(2000)
    >>> y = lfilter([0, 1.0], [1, -0.7], u) + lfilter([1, 0.5], [1, -0.7], e)
    >>> est = ARMAX(1, 1, 1).fit(u, y)
    >>> bool(np.all(np.abs(est.parameters - [-0.7, 1.0, 0.5]) < 5 * est.std))
    True
    """

    na: int
    nb: int
    nc: int
    nk: int = 1
    maxiter: int = 100

    def __post_init__(self):
        for nm in ("na", "nb", "nc", "nk"):
            object.__setattr__(self, nm, as_int(nm, getattr(self, nm), 0))
        object.__setattr__(self, "maxiter", as_int("maxiter", self.maxiter, 1, 10_000))
        if self.na + self.nb == 0:
            raise DataError("ARMAX needs na + nb >= 1")

    @property
    def n_params(self) -> int:
        return self.na + self.nb + self.nc

    def settings(self) -> JSONDict:
        return {"structure": "ARMAX", "na": self.na, "nb": self.nb, "nc": self.nc, "nk": self.nk,
                "maxiter": self.maxiter}

    def fit(self, x: ArrayLike | TimeData, z: ArrayLike | None = None, Ts: float = 1.0,
            progress: Progress = None) -> Estimate:
        """Estimate the model; arguments as :meth:`ARX.fit` (SISO)."""
        report = _progress(progress)
        x, z, Ts, name = _signals(x, z, Ts)
        orders = (self.na, self.nb, self.nc, 0, 0, self.nk)
        _check_pem_orders(z.shape[0], orders, "ARMAX")
        report(0.0, "ARMAX: initialisation")
        a, b, c = _hannan_rissanen(z, [x], self.na, [self.nb], [self.nk], self.nc)
        return _pem_estimate("ARMAX", self.settings(), orders, np.concatenate([a, b, c]), x, z, Ts, name,
                             self.maxiter, report)


@dataclass(frozen=True)
class OE:
    """Output-error structure ``z = B/F x + e`` by prediction-error minimisation.

    Parameters
    ----------
    nb, nf : int
        Number of B coefficients and of poles (degree of F).
    nk : int
        Input delay in samples.
    maxiter : int
        Maximum number of Levenberg-Marquardt iterations.

    Notes
    -----
    Initialised by ARX(nf, nb, nk) and one instrumental-variable step (instruments: the input and
    the ARX model's simulated output), F reflected into the unit circle; then PEM.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> u = np.random.default_rng(0).standard_normal(1000)
    >>> y = lfilter([0, 0.5, 0.2], [1, -1.2, 0.5], u)
    >>> np.round(OE(2, 2).fit(u, y).parameters, 8)
    array([ 0.5,  0.2, -1.2,  0.5])
    """

    nb: int
    nf: int
    nk: int = 1
    maxiter: int = 100

    def __post_init__(self):
        object.__setattr__(self, "nb", as_int("nb", self.nb, 1))
        object.__setattr__(self, "nf", as_int("nf", self.nf, 0))
        object.__setattr__(self, "nk", as_int("nk", self.nk, 0))
        object.__setattr__(self, "maxiter", as_int("maxiter", self.maxiter, 1, 10_000))

    @property
    def n_params(self) -> int:
        return self.nb + self.nf

    def settings(self) -> JSONDict:
        return {"structure": "OE", "nb": self.nb, "nf": self.nf, "nk": self.nk, "maxiter": self.maxiter}

    def fit(self, x: ArrayLike | TimeData, z: ArrayLike | None = None, Ts: float = 1.0,
            progress: Progress = None) -> Estimate:
        """Estimate the model; arguments as :meth:`ARX.fit` (SISO)."""
        report = _progress(progress)
        x, z, Ts, name = _signals(x, z, Ts)
        orders = (0, self.nb, 0, 0, self.nf, self.nk)
        _check_pem_orders(z.shape[0], orders, "OE")
        report(0.0, "OE: initialisation")
        b, f = _oe_init(x, z, self.nb, self.nf, self.nk)
        return _pem_estimate("OE", self.settings(), orders, np.concatenate([b, f]), x, z, Ts, name,
                             self.maxiter, report)


@dataclass(frozen=True)
class BJ:
    """Box-Jenkins structure ``z = B/F x + C/D e`` by prediction-error minimisation.

    Parameters
    ----------
    nb, nc, nd, nf : int
        Orders of B (coefficients), C, D and F.
    nk : int
        Input delay in samples.
    maxiter : int
        Maximum number of Levenberg-Marquardt iterations.

    Notes
    -----
    Initialised by the OE initialisation plus a short OE PEM for B/F, then Hannan-Rissanen for the
    ARMA noise model ``D v = C e`` of the OE residual ``v``; then PEM on all parameters.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> rng = np.random.default_rng(0)
    >>> u, e = rng.standard_normal(3000), 0.2 * rng.standard_normal(3000)
    >>> y = lfilter([0, 1.0], [1, -0.6], u) + lfilter([1, 0.4], [1, -0.9], e)
    >>> est = BJ(1, 1, 1, 1).fit(u, y)
    >>> bool(np.all(np.abs(est.parameters - [1.0, 0.4, -0.9, -0.6]) < 5 * est.std))
    True
    """

    nb: int
    nc: int
    nd: int
    nf: int
    nk: int = 1
    maxiter: int = 100

    def __post_init__(self):
        object.__setattr__(self, "nb", as_int("nb", self.nb, 1))
        for nm in ("nc", "nd", "nf", "nk"):
            object.__setattr__(self, nm, as_int(nm, getattr(self, nm), 0))
        object.__setattr__(self, "maxiter", as_int("maxiter", self.maxiter, 1, 10_000))

    @property
    def n_params(self) -> int:
        return self.nb + self.nc + self.nd + self.nf

    def settings(self) -> JSONDict:
        return {"structure": "BJ", "nb": self.nb, "nc": self.nc, "nd": self.nd, "nf": self.nf, "nk": self.nk,
                "maxiter": self.maxiter}

    def fit(self, x: ArrayLike | TimeData, z: ArrayLike | None = None, Ts: float = 1.0,
            progress: Progress = None) -> Estimate:
        """Estimate the model; arguments as :meth:`ARX.fit` (SISO)."""
        report = _progress(progress)
        x, z, Ts, name = _signals(x, z, Ts)
        orders = (0, self.nb, self.nc, self.nd, self.nf, self.nk)
        _check_pem_orders(z.shape[0], orders, "BJ")
        report(0.0, "BJ: initialisation")
        b, f = _oe_init(x, z, self.nb, self.nf, self.nk)
        oe = _PEM(x, z, 0, self.nb, 0, 0, self.nf, self.nk)
        th = oe.minimise(np.concatenate([b, f]), min(20, self.maxiter), lambda *a: None, "BJ")[0]
        b, f = th[:self.nb], th[self.nb:]
        v = oe.residual(th)[2]
        c, d = np.zeros(self.nc), np.zeros(self.nd)
        if self.nc + self.nd:
            try:
                d, _, c = _hannan_rissanen(v, [], self.nd, [], [], self.nc)
                d = _reflect(np.concatenate([[1.0], d]))[1:]
            except DataError:
                pass
        return _pem_estimate("BJ", self.settings(), orders, np.concatenate([b, c, d, f]), x, z, Ts, name,
                             self.maxiter, report)
