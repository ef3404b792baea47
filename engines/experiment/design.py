"""Least costly experiment: the shortest experiment whose predicted robust margin reaches a target.

The reference idea is Bombois, Scorletti, Gevers, Van den Hof & Hildebrand, "Least costly
identification experiment for control" (Automatica 2006): the cheapest experiment whose
identified uncertainty set still allows the control objective. Here the objective is the Holmberg
procedure's robust performance (:func:`engines.robust.design` reaching a margin above the target
for the ellipsoid of (11)) and the cost is the length N, searched in one dimension.

The ellipsoid of an N-sample experiment is the predicted one of :func:`predict` scaled with N
(``P ~ 1/(N - n)``), so the best controller for one N is the best for every N and its margin grows
like sqrt(N): one full :func:`~engines.robust.design` at a reference length gives the controller,
and the margin curve follows from :func:`~engines.robust.robust_margin` (monotone in N, a bisection
finds the shortest N). A real experiment's margin scatters around the prediction (the estimated
``V`` and ``theta`` vary); ``probability`` asks that the margin reaches the target with that
probability under the Gaussian approximation: ``m(N) - z_p sd(m(N)) >= target``, with ``sd`` from
the variance of the residual variance estimate and the margin's sensitivity to theta (the
controller re-placed with the same nominal poles for a perturbed theta).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats

from ..checks import MAX_SAMPLES, as_float, as_int
from ..data import DataError
from ..robust import RST, DRegion, data_filter, place, robust_margin
from .predict import Prediction, predict
from .run import run
from ..types import ArrayLike, FloatArray, LTIModel, StructureSpec

__all__ = ["shortest", "Shortest", "pilot_filter"]

#: the pilot run of :func:`pilot_filter`: length, seed
PILOT_N, PILOT_SEED = 2000, 12345


def pilot_filter(plant: LTIModel | tuple[ArrayLike, ArrayLike], noise: float | tuple[float, Any], controller: RST,
                 excitation: ArrayLike, N: int = PILOT_N, seed: int = PILOT_SEED, structure: str = "armax",
                 order: int = 2) -> FloatArray:
    """``A_c*`` of the data filter the Holmberg procedure's step 2 would estimate on this loop.

    One simulated pilot experiment (:func:`run`, ``N`` samples, ``seed``) and
    :func:`engines.robust.data_filter` with ``structure`` and ``order`` (the robust panel's
    defaults). A prediction with this filter is what the procedure will see; the ideal filter
    (the true ``A R + B S``, :func:`predict`'s ``filter=None``) is far more optimistic when the
    procedure estimates a low-order filter: on the maglev loop the least costly N found with it gave
    a margin >= 1 in 0 of 100 experiments that estimate their filter.

    Returns
    -------
    ndarray
        ``A_c*`` (the ``filter`` argument of :func:`predict` and :func:`shortest`).
    """
    N = as_int("N", N, 100, MAX_SAMPLES)
    pilot = run(plant, noise, controller, excitation, N, seed=seed)
    return np.asarray(data_filter(pilot, controller, structure, order).Ac, float)


@dataclass
class Shortest:
    """Result of :func:`shortest`.

    Attributes
    ----------
    N : int
        The shortest experiment length reaching the target (``N_max`` when none does).
    feasible : bool
        Whether the target is reached within ``N_max``.
    margin : float
        Predicted margin at ``N`` (the best controller for the predicted ellipsoid).
    margin_low : float
        Its lower ``probability`` quantile (``margin - z sd``).
    controller : RST
        The controller designed for the predicted ellipsoid.
    curve_N, curve_margin, curve_low : ndarray
        The predicted margin curve vs N (and its lower quantile) for the plot.
    prediction : Prediction
        The prediction at ``N``.
    """

    N: int
    feasible: bool
    margin: float
    margin_low: float
    controller: RST
    curve_N: np.ndarray
    curve_margin: np.ndarray
    curve_low: np.ndarray
    prediction: Prediction
    settings: dict = field(default_factory=dict)


def shortest(plant: LTIModel | tuple[ArrayLike, ArrayLike], noise: float | tuple[float, Any], controller: RST,
             excitation: ArrayLike, region: DRegion, structure: StructureSpec = "maglev", Rfix: ArrayLike = 1.0,
             Sfix: ArrayLike = 1.0, confidence: float = 0.99, target_margin: float = 1.0, probability: float = 0.99,
             N_min: int = 50, N_max: int = 100_000, filter: ArrayLike | str | None = "pilot",
             design_options: dict[str, Any] | None = None, n_curve: int = 40) -> Shortest:
    """Shortest experiment whose predicted Holmberg robust margin reaches ``target_margin``.

    Parameters
    ----------
    plant, noise, controller, excitation, structure :
        As :func:`predict` with ``method="holmberg"`` (``controller`` the RST in the loop during
        the experiment, ``excitation`` one period of Holmberg's reference).
    filter : array_like, (num, den), "pilot" or None
        The data filter of the prediction: "pilot" (default) the one the procedure's step 2 would
        estimate (:func:`pilot_filter`), None the ideal one (optimistic), or as :func:`predict`.
    region : DRegion
        Performance region of the new design.
    Rfix, Sfix : array_like
        Fixed factors of the new design.
    confidence : float
        Level of the ellipsoid (11).
    target_margin : float
        Required margin (> 0; 1 = robust performance).
    probability : float
        Required probability of reaching it under the prediction's spread (0.5: the predicted
        margin itself). That spread is conditioned on the data filter; an experiment that
        estimates its own filter (the procedure's step 2) spreads wider, so the share of
        experiments that reach the target is lower than ``probability``: on the maglev loop
        0.8 gave 72 %, 0.95 77 %, 0.99 (the default) at least 80 % (tests/test_experiment.py).
    N_min, N_max : int
        Search interval.
    design_options : dict, optional
        Passed to :func:`engines.robust.design` for the one full design (default: a full search,
        ``target=1e3, starts=2, maxfev=400``).
    n_curve : int
        Points of the margin curve.

    Returns
    -------
    Shortest
    """
    if not isinstance(region, DRegion):
        raise DataError(f"region must be a DRegion(omega_min, zeta_min), got {type(region).__name__}")
    if not isinstance(controller, RST):
        raise DataError(f"controller must be the RST controller of the experiment, got {type(controller).__name__}")
    target = as_float("target_margin", target_margin, 0.0, strict_min=True)
    prob = as_float("probability", probability, 0.0, 1.0, strict_min=True)
    if prob >= 1.0:
        raise DataError("probability must be below 1 (e.g. 0.99)")
    N_min = as_int("N_min", N_min, 20, MAX_SAMPLES)
    N_max = as_int("N_max", N_max, N_min, MAX_SAMPLES)
    n_curve = as_int("n_curve", n_curve, 2, 1000)
    confidence = as_float("confidence", confidence, 0.0, 1.0, strict_min=True)
    opts: dict[str, Any] = {"target": 1e3, "starts": 2, "maxfev": 400}
    if design_options is not None:
        if not isinstance(design_options, dict):
            raise DataError("design_options must be a dict of engines.robust.design keyword arguments")
        allowed = {"target", "n_grid", "n_check", "starts", "maxfev", "seed"}
        bad = sorted(map(str, set(design_options) - allowed))
        if bad:
            raise DataError(f"design_options: unknown keys {bad}; accepted: {sorted(allowed)}")
        opts.update(design_options)
    if isinstance(filter, str):
        if filter != "pilot":
            raise DataError(f"filter must be 'pilot', None, A_c* or (num, den), got {filter!r}")
        filter = pilot_filter(plant, noise, controller, excitation)
    pred_ref = predict(plant, noise, controller, excitation, N_max, structure, method="holmberg", filter=filter)
    from ..robust import design

    ell = pred_ref.ellipsoid(confidence)
    res = design(pred_ref.theta, ell, region, Rfix=Rfix, Sfix=Sfix, structure=pred_ref.structure, **opts)
    if res.controller is None:
        raise DataError("no admissible controller was found for the predicted ellipsoid: " + res.message)
    K = res.controller
    poles = res.poles
    z = float(stats.norm.ppf(prob))

    def evaluate(N: int) -> tuple[float, float, Prediction]:
        pr = pred_ref.at(N)
        e = pr.ellipsoid(confidence)
        m = robust_margin(K, pr.theta, e, region, pr.structure)
        if z == 0.0 or m == 0.0:
            return m, m, pr
        # residual-variance estimate: m ~ V^-1/2
        rel_v = 0.5 * np.sqrt(2.0 * pr._rho2 / pr._n_eff)
        # theta: the controller re-placed (same nominal poles) for theta +- sd along each axis
        g = np.zeros(pr.theta.size)
        sd = pr.std
        for i in range(pr.theta.size):
            vals = []
            for s in (1.0, -1.0):
                th = pr.theta.copy()
                th[i] += s * sd[i]
                try:
                    Ki = place(th, poles, pr.structure, Rfix=Rfix, Sfix=Sfix)
                    vals.append(robust_margin(Ki, th, e.P, region, pr.structure))
                except DataError:
                    vals.append(m)
            g[i] = (vals[0] - vals[1]) / (2.0 * sd[i]) if sd[i] > 0 else 0.0
        var = (m * rel_v) ** 2 + float(g @ pr.covariance @ g)
        return m, m - z * np.sqrt(var), pr

    def ok(N: int) -> bool:
        return evaluate(N)[1] >= target

    curve_N = np.unique(np.round(np.geomspace(N_min, N_max, n_curve)).astype(int))
    vals = [evaluate(int(n)) for n in curve_N]
    curve_m = np.array([v[0] for v in vals])
    curve_lo = np.array([v[1] for v in vals])
    if not ok(N_max):
        m, lo, pr = evaluate(N_max)
        return Shortest(N_max, False, m, lo, K, curve_N, curve_m, curve_lo, pr,
                        {"target_margin": target, "probability": prob, "region": region.to_dict()})
    lo_N, hi_N = N_min, N_max
    if ok(lo_N):
        hi_N = lo_N
    while hi_N - lo_N > 1:   # monotone in N: bisection on the integers
        mid = (lo_N + hi_N) // 2
        if ok(mid):
            hi_N = mid
        else:
            lo_N = mid
    m, lo, pr = evaluate(hi_N)
    return Shortest(hi_N, True, m, lo, K, curve_N, curve_m, curve_lo, pr,
                    {"target_margin": target, "probability": prob, "region": region.to_dict(),
                     "confidence": confidence, "design": {k: v for k, v in opts.items()}})
