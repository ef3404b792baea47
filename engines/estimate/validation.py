"""One-step prediction errors of an estimate on data (the residuals behind order scans, ``resid``, ``compare``).

Re-exported through :mod:`engines.evaluate` with the residual test and ``compare``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, signal, stats

from .. import display as dsp
from ..data import DataError, TimeData
from typing import Any, TYPE_CHECKING
from ..types import FloatArray

if TYPE_CHECKING:  # annotations only
    from .structures import Estimate

__all__ = ["prediction_errors", "unstable_prediction", "residual_test", "compare", "ResidualTest", "Comparison"]

#: open-loop polynomial structures whose details hold A, B, C, D, F
_POLY = ("ARX", "ARMAX", "OE", "BJ", "FIR")


def _data_arrays(data, est):
    if not isinstance(data, TimeData):
        raise DataError(f"data must be an engines.data.TimeData, got {type(data).__name__}")
    model = est.model
    nu, ny = getattr(model, "ninputs", None), getattr(model, "noutputs", None)
    if nu is not None and (nu != data.nu or ny != data.ny):
        raise DataError(f"the estimate is {ny}x{nu} but data {data.name!r} have {data.ny} output(s) and "
                        f"{data.nu} input(s)")
    return data.u.reshape(data.N, -1), data.y.reshape(data.N, -1)


def prediction_errors(estimate: Estimate, data: TimeData) -> FloatArray:
    """One-step-ahead prediction errors ``e(t) = y(t) - y_hat(t | t-1)`` of an estimate on data.

    Zero initial conditions. Polynomial structures use their polynomials
    (``e = D/C (A y - B/F u)``; for ARX ``A y - B u``, which needs no stable ``A``); N4SID its
    innovation-form predictor (``A - K C``); estimates without a noise model (OE, FIR, ORTTOOL,
    FREQID...) their simulation error ``y - G u``.

    Parameters
    ----------
    estimate : Estimate
        An estimate whose ``model`` is a discrete-time LTI model with the data's dimensions.
    data : TimeData

    Returns
    -------
    ndarray
        (N,) for one output, (N, p) for several.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> from engines.data import TimeData
    >>> from engines.estimate import ARX
    >>> rng = np.random.default_rng(0)
    >>> u, e = rng.standard_normal(500), 0.1 * rng.standard_normal(500)
    >>> y = lfilter([0, 0.5], [1, -0.8], u) + lfilter([1], [1, -0.8], e)
    >>> d = TimeData(u, y)
    >>> bool(np.allclose(prediction_errors(ARX(1, 1).fit(d), d)[1:], e[1:], atol=0.05))
    True
    """
    from .structures import Estimate
    from ..lti import lsim

    if not isinstance(estimate, Estimate):
        raise DataError(f"estimate must be an engines.estimate.Estimate, got {type(estimate).__name__}")
    U, Y = _data_arrays(data, estimate)
    det = estimate.details or {}
    with np.errstate(over="ignore", invalid="ignore"):
        if estimate.method == "N4SID" and "K" in det:
            from .subspace import _prediction_errors
            m = estimate.model
            # mypy cannot count the starred generator (5 matrices)
            E = _prediction_errors(*(np.asarray(v, float) for v in (m.A, m.B, m.C, m.D, det["K"])),  # type: ignore[call-arg]
                                   U, Y)
        elif estimate.method in _POLY and np.ndim(det.get("A", 0)) == 1 and Y.shape[1] == 1:
            A, C, D, F = (np.atleast_1d(np.asarray(det[k], float)) for k in "ACDF")
            Bm = np.atleast_2d(np.asarray(det["B"], float))
            v = np.convolve(Y[:, 0], A)[:data.N]
            for j in range(U.shape[1]):
                if np.any(Bm[j]):
                    v = v - signal.lfilter(Bm[j], F, U[:, j])
            E = (signal.lfilter(D, C, v) if C.size > 1 or D.size > 1 else v)[:, None]
        elif estimate.method in ("ARX", "FIR") and np.ndim(det.get("A", 0)) == 3:  # MIMO ARX: A(q) y - B(q) u
            Apm, Bpm = np.asarray(det["A"], float), np.asarray(det["B"], float)
            E = np.zeros_like(Y)
            for i in range(Y.shape[1]):
                for j in range(Y.shape[1]):
                    E[:, i] += signal.lfilter(Apm[i, j], [1.0], Y[:, j])
                for j in range(U.shape[1]):
                    E[:, i] -= signal.lfilter(Bpm[i, j], [1.0], U[:, j])
        else:
            E = Y - lsim(estimate.model, U)
    if not np.all(np.isfinite(E)):
        raise DataError("the predictor of this estimate diverges on these data (unstable predictor)")
    return E[:, 0] if Y.shape[1] == 1 else E


def _own_predictor_bounded(estimate: Estimate) -> bool:
    """True if :func:`prediction_errors` filters the data with a stable predictor of the estimate's
    own noise model (ARX / FIR equation errors, N4SID with a stable ``A - K C``, a polynomial
    model whose ``C`` and ``F`` are stable); False when it would fall back to the simulation."""
    from ..lti import is_stable_discrete

    det = estimate.details or {}
    if estimate.method in ("ARX", "FIR") and "A" in det:
        return True
    if estimate.method == "N4SID" and "K" in det:
        m = estimate.model
        K = np.asarray(det["K"], float)
        return is_stable_discrete(np.linalg.eigvals(np.asarray(m.A, float) - K @ np.asarray(m.C, float)))
    if estimate.method in _POLY and np.ndim(det.get("A", 0)) == 1:
        return all(is_stable_discrete(np.roots(np.atleast_1d(np.asarray(det[k], float)))) for k in "CF")
    return False


def unstable_prediction(model: Any, U: FloatArray, Y: FloatArray) -> FloatArray:
    """One-step-ahead prediction ``y_hat(t | t-1)`` of a model whose simulation diverges.

    A model without a noise model has its simulation as predictor, which diverges when the model
    is unstable. The prediction here gives it a noise model whose predictor is stable, the one
    SITB's ``compare`` relies on for unstable models: SISO, the equation-error (ARX) form of
    ``G = B/A``, ``y_hat = (1 - A) y + B u`` (A monic in q^-1: a finite filter of past data, the
    dead-beat observer); MIMO, the innovations form ``x+ = A x + B u + K (y - C x - D u)`` with ``K``
    the steady-state Kalman gain for unit state and output noise (``A - K C`` stable whenever
    ``(A, C)`` is detectable).

    Parameters
    ----------
    model : control.LTI
        Discrete time, the data's dimensions.
    U, Y : ndarray
        (N, m) inputs and (N, p) outputs.

    Returns
    -------
    ndarray
        (N, p), zero initial conditions.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> from engines.lti import tf_q
    >>> u = np.random.default_rng(0).standard_normal((300, 1))
    >>> y = lfilter([0, 0.5], [1, -1.2], u[:, 0])[:, None]     # unstable: pole 1.2
    >>> yp = unstable_prediction(tf_q([0, 0.5], [1, -1.2], 1.0), u, y)
    >>> bool(np.allclose(yp, y))
    True
    """
    import control

    from ..checks import as_real_array
    from ..lti import as_ss, check_lti, lsim, q_coeffs

    model = check_lti("model", model, discrete=True)
    U2 = as_real_array("U", U, ndim=2, min_len=1)
    Y2 = as_real_array("Y", Y, ndim=2, min_len=1)
    if U2.shape != (Y2.shape[0], model.ninputs) or Y2.shape[1] != model.noutputs:
        raise DataError(f"U and Y must be (N, {model.ninputs}) inputs and (N, {model.noutputs}) outputs of the "
                        f"model, got {U2.shape} and {Y2.shape}")
    if model.ninputs == 1 and model.noutputs == 1:
        b, a = q_coeffs(model)
        return (Y2[:, 0] - signal.lfilter(a, [1.0], Y2[:, 0]) + signal.lfilter(b, [1.0], U2[:, 0]))[:, None]
    S = as_ss(model)
    A, B, C, D = (np.asarray(v, float) for v in (S.A, S.B, S.C, S.D))
    try:
        P = linalg.solve_discrete_are(A.T, C.T, np.eye(A.shape[0]), np.eye(C.shape[0]))
    except (linalg.LinAlgError, ValueError) as exc:
        raise DataError("no stable one-step predictor for this unstable model (its unstable modes are "
                        f"not observable from the outputs: {exc})") from None
    K = A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + np.eye(C.shape[0]))
    pred = control.ss(A - K @ C, np.hstack([B - K @ D, K]), C, np.hstack([D, np.zeros((C.shape[0],) * 2)]),
                      S.dt)
    return lsim(pred, np.hstack([U2, Y2]))


@dataclass
class ResidualTest:
    """Residual analysis of an estimate on data (SITB ``resid``).

    Attributes
    ----------
    e : ndarray
        The one-step prediction errors, (N,) or (N, p).
    lags_auto : ndarray
        ``0 .. M``.
    r_ee : ndarray
        Normalised autocorrelation ``R_e(tau) / R_e(0)``, (M+1,) or (p, M+1).
    bound_auto : float
        ``z / sqrt(N)``: the band of a white sequence.
    lags_cross : ndarray
        ``-M .. M`` (negative lags: the input reacts to past errors, i.e. feedback).
    r_eu : ndarray
        Normalised cross-correlation ``R_eu(tau) / sqrt(R_e(0) R_u(0))`` with
        ``R_eu(tau) = 1/N sum_t e(t + tau) u(t)``, (2M+1,) or (p, m, 2M+1).
    bound_cross : ndarray
        Band of ``r_eu`` for an error independent of the input, ``z sqrt(sum_k R_e(k) R_u(k) / N) /
        sqrt(R_e(0) R_u(0))``, one value per output/input pair (a float for SISO).
    r_er, bound_r : ndarray or None
        The same with the reference (``r1``, else ``r2``) when the data have one (closed loop).
    whiteness, whiteness_limit : float or ndarray
        Portmanteau statistic ``N sum_{tau=1}^{M} r_ee(tau)^2`` (per output) and the
        ``chi2(M)`` quantile of level ``confidence``.
    independence, independence_limit : float or ndarray
        ``N R^T (R_e(0) T_u)^-1 R`` with ``R = [R_eu(0..M)]`` and ``T_u`` the Toeplitz matrix of
        the input's covariances (Ljung 1999, §16.6), per output/input pair, and the ``chi2(M+1)``
        quantile.
    white, independent, passed : bool
        ``whiteness < limit`` for every output; ``independence < limit`` for every pair; both.
    confidence : float
    N : int
    """

    e: np.ndarray
    lags_auto: np.ndarray
    r_ee: np.ndarray
    bound_auto: float
    lags_cross: np.ndarray
    r_eu: np.ndarray
    bound_cross: object
    r_er: object
    bound_r: object
    whiteness: object
    whiteness_limit: float
    independence: object
    independence_limit: float
    white: bool
    independent: bool
    passed: bool
    confidence: float
    N: int

    def _repr_html_(self) -> str:
        """The two verdicts for Jupyter, each with its statistic and threshold."""
        M = int(self.lags_auto[-1])
        rows = [("whiteness", "white" if self.white else "not white"),
                ("whiteness statistic", f"{dsp.nums(self.whiteness)} (limit {dsp.num(self.whiteness_limit)}, "
                                        f"chi2({M}) quantile)"),
                ("independence", "independent of the input" if self.independent else "correlated with the input"),
                ("independence statistic", f"{dsp.nums(self.independence)} (limit "
                                           f"{dsp.num(self.independence_limit)}, chi2({M + 1}) quantile)"),
                ("result", "passed" if self.passed else "failed"),
                ("confidence", dsp.num(self.confidence)), ("samples N", self.N), ("lags M", M)]
        return dsp.block("Residual test", dsp.kv_table(rows))


def _cross(e, s, M, z):
    """Normalised cross-correlations of each error column with each signal column, bands, statistic."""
    from ..correlation import xcov as _xcov

    p, m, N = e.shape[1], s.shape[1], e.shape[0]
    r = np.zeros((p, m, 2 * M + 1))
    bound = np.zeros((p, m))
    stat = np.zeros((p, m))
    for i in range(p):  # loop over output/input pairs
        Re = _xcov(e[:, i], e[:, i], M)
        for j in range(m):
            Rs = _xcov(s[:, j], s[:, j], M)
            Res = _xcov(e[:, i], s[:, j], M)
            d = np.sqrt(Re[M] * Rs[M])
            if d <= 0:
                continue
            r[i, j] = Res / d
            bound[i, j] = z * np.sqrt(max(float(np.sum(Re * Rs)), 0.0) / N) / d
            T = linalg.toeplitz(Rs[M:])
            try:
                stat[i, j] = N * float(Res[M:] @ linalg.solve(Re[M] * T, Res[M:], assume_a="pos"))
            except (linalg.LinAlgError, ValueError):
                stat[i, j] = np.inf
    return r, bound, stat


def residual_test(estimate: Estimate, data: TimeData, lags: int = 25, confidence: float = 0.99) -> ResidualTest:
    """Whiteness of the prediction errors and their independence of the input (and reference).

    Parameters
    ----------
    estimate : Estimate
    data : TimeData
        Usually validation data; with ``r1`` or ``r2`` (closed loop) the cross-correlation with
        the reference is reported too.
    lags : int
        M, the largest lag.
    confidence : float
        Level of the bands and of the chi-square tests, in (0, 1).

    Returns
    -------
    ResidualTest

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> from engines.data import TimeData
    >>> from engines.estimate import ARX
    >>> rng = np.random.default_rng(0)
    >>> u, e = rng.standard_normal(2000), 0.1 * rng.standard_normal(2000)
    >>> d = TimeData(u, lfilter([0, 1.0], [1, -0.9], u) + lfilter([1], [1, -0.9], e))
    >>> residual_test(ARX(1, 1).fit(d), d).passed
    True
    """
    from ..checks import as_float, as_int
    from ..correlation import xcov as _xcov

    E = prediction_errors(estimate, data)
    N = data.N
    M = as_int("lags", lags, 1, max(1, N // 4))
    conf = as_float("confidence", confidence, 0.0, 1.0)
    if not 0 < conf < 1:
        raise DataError(f"confidence must lie strictly between 0 and 1, got {conf}")
    z = float(stats.norm.ppf(0.5 + conf / 2))
    e2 = E.reshape(N, -1)
    e2 = e2 - e2.mean(axis=0)
    U = data.u.reshape(N, -1)
    U = U - U.mean(axis=0)
    p = e2.shape[1]
    r_ee = np.zeros((p, M + 1))
    for i in range(p):  # loop over outputs
        R = _xcov(e2[:, i], e2[:, i], M)[M:]
        r_ee[i] = R / R[0] if R[0] > 0 else 0.0
    white_stat = N * np.sum(r_ee[:, 1:] ** 2, axis=1)
    white_lim = float(stats.chi2.ppf(conf, M))
    r_eu, b_u, ind_stat = _cross(e2, U, M, z)
    ind_lim = float(stats.chi2.ppf(conf, M + 1))
    r_er = b_r = None
    ref = data.r1 if data.r1 is not None else data.r2
    if ref is not None:
        Rr = ref.reshape(N, -1)
        r_er, b_r, _ = _cross(e2, Rr - Rr.mean(axis=0), M, z)
    siso = p == 1 and U.shape[1] == 1

    def sq(a):
        return None if a is None else (a[0, 0] if siso and a.ndim == 3 else
                                       float(a[0, 0]) if siso and a.ndim == 2 else a)

    white = bool(np.all(white_stat < white_lim))
    indep = bool(np.all(ind_stat < ind_lim))
    return ResidualTest(
        e=E, lags_auto=np.arange(M + 1), r_ee=r_ee[0] if p == 1 else r_ee, bound_auto=z / np.sqrt(N),
        lags_cross=np.arange(-M, M + 1), r_eu=sq(r_eu), bound_cross=sq(b_u), r_er=sq(r_er), bound_r=sq(b_r),
        whiteness=float(white_stat[0]) if p == 1 else white_stat, whiteness_limit=white_lim,
        independence=sq(ind_stat), independence_limit=ind_lim, white=white, independent=indep,
        passed=white and indep, confidence=conf, N=N)


@dataclass
class Comparison:
    """Measured output and each model's simulated and one-step predicted output (SITB ``compare``).

    ``simulated[name]`` / ``predicted[name]`` have the shape of ``y``; ``fit_simulated[name]`` /
    ``fit_predicted[name]`` are NRMSE fits (%), the mean over outputs for several; a model whose
    simulation diverges has ``None`` there (its entry in ``errors`` says why).
    """

    t: np.ndarray
    y: np.ndarray
    simulated: dict
    predicted: dict
    fit_simulated: dict
    fit_predicted: dict
    errors: dict


def compare(models: Any, data: TimeData) -> Comparison:
    """Simulated and one-step predicted outputs of several models on one data set, with fits.

    Parameters
    ----------
    models : Estimate, control.LTI, list of them, or dict name -> model
        LTI models are simulated only (their prediction is their simulation).
    data : TimeData

    Returns
    -------
    Comparison

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> from engines.data import TimeData
    >>> from engines.estimate import ARX, OE
    >>> u = np.random.default_rng(0).standard_normal(500)
    >>> d = TimeData(u, lfilter([0, 0.5], [1, -0.8], u), name="d")
    >>> c = compare({"arx": ARX(1, 1).fit(d), "oe": OE(1, 1).fit(d)}, d)
    >>> round(c.fit_simulated["arx"], 6), round(c.fit_predicted["oe"], 6)
    (100.0, 100.0)
    """
    from .structures import Estimate, nrmse_fit
    from ..lti import check_lti, is_stable, lsim

    if not isinstance(data, TimeData):
        raise DataError(f"data must be an engines.data.TimeData, got {type(data).__name__}")
    if isinstance(models, dict):
        items = list(models.items())
    else:
        lst = models if isinstance(models, (list, tuple)) else [models]
        items = [(getattr(m, "method", None) or f"model {i + 1}", m) for i, m in enumerate(lst)]
        seen: dict[str, int] = {}
        for k, (nm, m) in enumerate(items):  # unique names
            seen[nm] = seen.get(nm, 0) + 1
            if seen[nm] > 1:
                items[k] = (f"{nm} ({seen[nm]})", m)
    if not items:
        raise DataError("models is empty; give at least one model")
    N = data.N
    U = data.u.reshape(N, -1)
    Y = data.y.reshape(N, -1)
    sim: dict[str, FloatArray | None] = {}
    pred: dict[str, FloatArray | None] = {}
    fs: dict[str, float | None] = {}
    fp: dict[str, float | None] = {}
    errs: dict[str, str] = {}

    def fit(Yh):
        return float(np.mean([nrmse_fit(Y[:, i], Yh[:, i]) for i in range(Y.shape[1])]))

    for name, m in items:
        est = m if isinstance(m, Estimate) else None
        G = check_lti(f"models[{name!r}]", est.model if est else m, Ts=data.Ts, discrete=True)
        if G.ninputs != U.shape[1] or G.noutputs != Y.shape[1]:
            raise DataError(f"models[{name!r}] is {G.noutputs}x{G.ninputs} but data {data.name!r} have "
                            f"{Y.shape[1]} output(s) and {U.shape[1]} input(s)")
        if is_stable(G):
            Ys = lsim(G, U)
            sim[name], fs[name] = Ys.reshape(data.y.shape), fit(Ys)
        else:
            sim[name] = fs[name] = None
            errs[name] = "the simulation diverges (unstable model)"
            if not (est is not None and _own_predictor_bounded(est)):
                # the estimate's predictor is its simulation (no noise model): SITB's compare shows
                # an unstable model's one-step prediction instead, with a bounded predictor
                try:
                    Yp = unstable_prediction(G, U, Y)
                    pred[name], fp[name] = Yp.reshape(data.y.shape), fit(Yp)
                    errs[name] += ": its one-step prediction is shown"
                except DataError as exc:
                    pred[name] = fp[name] = None
                    errs[name] += f"; {exc}"
                continue
        if est is not None:
            try:
                Yp = Y - prediction_errors(est, data).reshape(N, -1)
                pred[name], fp[name] = Yp.reshape(data.y.shape), fit(Yp)
            except DataError as exc:
                pred[name] = fp[name] = None
                errs[name] = str(exc)
        else:
            pred[name], fp[name] = sim[name], fs[name]
    return Comparison(data.t, data.y, sim, pred, fs, fp, errs)
