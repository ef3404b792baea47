"""The Holmberg–Valentinotti–Bonvin procedure as session actions ([HVB] §4, ALGORITHMS §5.1).

Each step is one method of :class:`~boards.session.Session` (mixed in from here), in a
transaction, logged, and recorded in the journal (so a script replays it); the robust panel only
reads its widgets, calls one of these and draws the result. The procedure's state lives on the
boards, not in the panel: steps 2–4 put the plant model θ̂ (with its least-squares covariance and
parametrisation) on the model board, steps 5–7 start from that model, the copy puts the designed
controller on the controller board.

* :meth:`robust_estimate` — steps 2–4: data filter, filtered least squares, pole comparison;
* :meth:`robust_ellipsoid` — step 5: the uncertainty ellipsoid (11) of a plant model (a read-only
  analysis, :func:`boards.journal.analysis`: computed, not journaled);
* :meth:`robust_design_step` — steps 6–7: D-region, fixed factors, the robust design (not yet on
  the board), with the closed-loop poles for the ellipse boundary (Fig. 3b);
* :meth:`robust_sample_check` — the brute-force check of a design on sampled plants (batch work:
  on the app's process pool or Dask cluster);
* :meth:`add_controller` — the copy of a designed controller to the controller board;
* :meth:`design_robust` — steps 2–7 in one call (headless use);
* :meth:`robust_second_experiment`, :meth:`robust_reestimate`, :meth:`robust_internal_model` —
  the optional steps 8–9 ([HVB] §3, §6.5).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from engines.data import DataError
from engines.estimate import Estimate

from .board import SessionHost, short_repr as _short, unique_name as _unique
from .items import ControllerItem, DataItem, ModelItem
from .journal import action, analysis
from engines.types import ArrayLike, ExecutorLike, LTIModel, Progress, Seed, StructureSpec
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotations only
    from engines.robust.estimation import Ellipsoid
    from engines.robust.region import SampleCheck
    from engines.robust.rst import RST

__all__ = ["RobustTools", "RobustEstimate", "RobustReestimate", "RobustInternalModel", "RobustDesignStep"]


@dataclass
class RobustEstimate:
    """Result of :meth:`Session.robust_estimate` and :meth:`Session.robust_reestimate` (steps 2-4)."""

    item: Any
    filter: Any
    ls: Any
    validation: Any


RobustReestimate = RobustEstimate


@dataclass
class RobustDesignStep:
    """Result of :meth:`Session.robust_design_step` (steps 5-7).

    ``design`` is the engine's ``Design`` (controller, poles, margin, feasible, message);
    ``boundary_poles`` the closed-loop poles for the ellipse boundary ([HVB] Fig. 3b; empty for
    more than two parameters)."""

    design: Any
    ellipsoid: Any
    region: Any
    boundary_poles: Any
    model_id: str


@dataclass
class RobustInternalModel:
    """Result of :meth:`Session.robust_internal_model` (Holmberg step 9)."""

    item: Any
    result: Any
    comparison: Any
    kind: str
    data_item: Any = None
    #: "" or why the result is to be read with care (θ̂2 failed step 8's check of steps 2-4)
    caveat: str = ""


def _reestimate_caveat(model):
    """What step 9 must say when its plant model θ̂2 failed the step-4 check in step 8 (the paper
    then repeats step 2 with another structure or order; step 9 runs, but says so)."""
    det = (model.estimate.details or {}) if model.estimate is not None else {}
    if det.get("validation_close") is not False:
        return ""
    delta = det.get("validation_delta")
    at = f" (delta = {delta:.3g})" if isinstance(delta, (int, float)) else ""
    return (f"caution: the plant model '{model.name}' failed step 8's pole comparison{at}: its dominant closed-loop "
            "poles differ from the data filter's, and step 8 says to repeat step 2 with another model structure "
            "or order; step 9 ran on it as asked, so θ̂_Q and the STD(e_u) figures rest on that model")


def _maglev(**kw):
    from engines.scenarios import maglev_experiment

    return maglev_experiment(**kw)


#: simulated scenarios that step 8 can re-run (DataItem.scenario["function"])
_SCENARIOS = {"maglev_experiment": _maglev}


def _scenario_of(item):
    sc = getattr(item, "scenario", None)
    if not sc or sc.get("function") not in _SCENARIOS:
        raise DataError(f"'{item.name}' is not a simulated scenario (it has no scenario to re-run): import the "
                        "second experiment, made with the robust controller in the loop, and choose it as data")
    return sc



def _filtered_ls_estimate(data, controller, filter_structure, filter_order, parametrization):
    """Steps 2-3 on ``data`` with ``controller`` in the loop: the data filter, the filtered least
    squares, and the plant model as an Estimate with the LS covariance (what steps 5-7 start from)."""
    from engines import robust
    filt = robust.data_filter(data, controller, structure=filter_structure, order=filter_order)
    ls = robust.filtered_ls(data, controller, filt, parametrization=parametrization)
    cov = ls.covariance   # the LS covariance ((11) without the chi^2 quantile)
    est = Estimate(model=ls.model(data.Ts), method="robust.filtered_ls",
                   settings={"filter_structure": filter_structure, "filter_order": filter_order,
                             "parametrization": parametrization if isinstance(parametrization, (str, tuple))
                             else repr(parametrization)},
                   parameters=np.asarray(ls.theta, float), covariance=cov, loss=float(ls.V),
                   data_name=data.name,
                   details={"filter_poles": np.asarray(filt.poles), "closed_loop_poles": np.asarray(ls.poles),
                            "N": int(ls.N)})
    return filt, ls, est


# The engine parts of the actions below, one function each so that a worker runs all of an
# action's engine work in one call (boards.compute); module-level so that they pickle by name.
def _design_chain(data, controller, filter_structure, filter_order, parametrization, confidence, omega_min,
                  zeta_min, Rfix, Sfix, options, progress=None):
    """Steps 2, 3, 5, 6, 7: (filter, LS, estimate, ellipsoid, region, design)."""
    from engines import robust
    filt, ls, est = _filtered_ls_estimate(data, controller, filter_structure, filter_order, parametrization)
    ell = robust.ellipsoid_from_covariance(ls.theta, est.covariance, confidence, ls.structure)
    region = robust.DRegion(omega_min, zeta_min)
    if progress is not None:
        options = dict(options, progress=progress)
    res = robust.design(ls.theta, ell, region, Rfix=Rfix, Sfix=Sfix, structure=ls.structure, **options)
    return filt, ls, est, ell, region, res


def _estimate_validate(data, controller, filter_structure, filter_order, parametrization):
    """Steps 2-4: (filter, LS, estimate, validation)."""
    from engines import robust
    filt, ls, est = _filtered_ls_estimate(data, controller, filter_structure, filter_order, parametrization)
    return filt, ls, est, robust.validate(ls, filt)


def _design_step(theta, cov, confidence, structure, omega_min, zeta_min, Rfix, Sfix, progress=None, **options):
    """Steps 5-7: (ellipsoid, region, design, boundary poles)."""
    from engines import robust
    ell = robust.ellipsoid_from_covariance(theta, cov, confidence, structure)
    region = robust.DRegion(omega_min, zeta_min)
    res = robust.design(theta, ell, region, Rfix=Rfix, Sfix=Sfix, structure=ell.structure or structure,
                        progress=progress, **options)
    bp = (robust.boundary_poles(ell, res.controller, n=120)
          if res.controller is not None and theta.size == 2 else np.zeros((0, 0), complex))
    return ell, region, res, bp


class RobustTools(SessionHost):
    """The Holmberg procedure's steps (mixed into :class:`~boards.session.Session`)."""

    @action
    def design_robust(self, data_id: str | None = None, controller_id: str | None = None, name: str | None = None,
                      filter_structure: str = "armax", filter_order: int = 2, parametrization: StructureSpec = "maglev",
                      confidence: float = 0.99, omega_min: float = 0.05, zeta_min: float = 0.7,
                      Rfix: ArrayLike = (1.0, -1.0), Sfix: ArrayLike = 1.0, require_feasible: bool = False,
                      add_model: bool = True, **options: Any) -> ControllerItem:
        """The Holmberg procedure (steps 2, 3, 5, 6, 7) from one closed-loop experiment.

        Data filter (``engines.robust.data_filter``), filtered least squares
        (``filtered_ls``), uncertainty ellipsoid (``ellipsoid``), performance region
        ``DRegion(omega_min, zeta_min)`` and robust RST design (``design``). The new RST
        controller goes on the controller board (its description gives the robust margin); with
        ``add_model`` the filtered-LS plant model (with the parameter covariance) goes on the model
        board as well.

        Parameters
        ----------
        data_id, controller_id : str, optional
            The experiment and the controller used in it (default: the slots).
        Rfix, Sfix : array_like
            Fixed controller factors in q^-1 (default: the paper's slow design, an integrator
            ``Rfix = 1 - q^-1`` and ``Sfix = 1``).
        require_feasible : bool
            Refuse (DataError, session unchanged) a design whose robust margin is not above 1.
        **options
            Passed to ``engines.robust.design`` (``target``, ``starts``, ``maxfev``, ``seed``, …).
        """
        d = self._data_arg(data_id)
        c = self._controller_arg(controller_id)
        with self.transaction("robust.design"):
            filt, ls, est, ell, region, res = self._engine(
                _design_chain, d.data, c.controller, filter_structure, filter_order, parametrization, confidence,
                omega_min, zeta_min, Rfix, Sfix, {k: v for k, v in options.items() if k != "progress"},
                progress=options.get("progress"))
            if res.controller is None:
                raise DataError(f"robust.design found no controller: {res.message}")
            if require_feasible and not res.feasible:
                raise DataError(f"the robust design is not feasible (margin {res.margin:.4g} <= 1): {res.message}")
            Ts = d.data.Ts
            if add_model:
                est.settings.update({"confidence": confidence, "omega_min": omega_min, "zeta_min": zeta_min,
                                     "Rfix": np.atleast_1d(np.asarray(Rfix, float)),
                                     "Sfix": np.atleast_1d(np.asarray(Sfix, float))})
                est.details["confidence"] = confidence
                mitem = ModelItem(est, name=_unique(self.models, "robust plant"),
                                  origin=f"estimated by robust.filtered_ls from data '{d.name}' with controller '{c.name}'")
                self.add(mitem)
            desc = (f"robust margin {res.margin:.4g} ({'robust' if res.feasible else 'NOT robust'} for the "
                    f"{100 * confidence:g} % ellipsoid), D-region omega_min = {omega_min}, zeta_min = {zeta_min}; "
                    f"nominal poles {', '.join(f'{z:.4g}' for z in np.asarray(res.poles))}. {res.message}")
            item = ControllerItem(res.controller, Ts=Ts, name=name or _unique(self.controllers, "robust RST"),
                                  origin=f"designed by robust.design from data '{d.name}' with controller '{c.name}'",
                                  description=desc)
            self.add(item)
            self._log(f"design_robust data='{d.name}' controller='{c.name}' confidence={confidence} "
                      f"omega_min={omega_min} zeta_min={zeta_min} options={_short(options)} -> '{item.name}' "
                      f"({item.id}), margin {res.margin:.4g}")
        return item

    # -- Holmberg steps 8-9 ([HVB] §3, §4, §6.5; ALGORITHMS §5.7) ---------------------------------
    @action
    def robust_second_experiment(self, controller_id: str, data_id: str | None = None, seed: Seed = None,
                                 name: str | None = None) -> DataItem:
        """Step 8 for simulated data: run the scenario's experiment again with ``controller_id`` in the loop.

        The first experiment (``data_id``, default the working data) must carry the scenario that
        made it (``DataItem.scenario``, e.g. the demo's ``engines.scenarios.maglev_experiment``):
        the same plant, noise level and reference, another noise seed (default: the first
        experiment's + 1). Measured data have no scenario: import the second experiment instead.
        The new data set (origin "simulated ...") goes on the data board, with its scenario.
        """
        d = self._data_arg(data_id)
        c = self._controller_arg(controller_id)
        sc = _scenario_of(d)
        kw = dict(sc["settings"])
        kw.pop("controller", None)
        kw["seed"] = int(kw.get("seed", 0)) + 1 if seed is None else seed
        with self.transaction("robust.second_experiment"):
            data, info = self._engine(_SCENARIOS[sc["function"]], controller=c.controller, **kw)
            nm = name or _unique(self.data, f"second experiment ({c.name})")
            data = data.replace(name=nm)
            item = DataItem(data, name=nm, scenario={"function": sc["function"], "settings": info["settings"]},
                            origin=f"simulated: engines.scenarios.{sc['function']}(seed={kw['seed']}) — the plant "
                                   f"of '{d.name}' with controller '{c.name}' in the loop ([HVB] step 8)",
                            description=f"Second experiment of the Holmberg procedure, simulated on the scenario's "
                                        f"own plant with '{c.name}' in the loop (same reference as '{d.name}').")
            self.add(item)
            self._log(f"robust_second_experiment data='{d.name}' controller='{c.name}' seed={kw['seed']} "
                      f"-> '{item.name}' ({item.id})")
        return item

    def _steps_2_4(self, op, data_id, controller_id, filter_structure, filter_order, parametrization, name,
                   default_name, note):
        d = self._data_arg(data_id)
        c = self._controller_arg(controller_id)
        with self.transaction("robust steps 2-4"):
            filt, ls, est, val = self._engine(_estimate_validate, d.data, c.controller, filter_structure,
                                              filter_order, parametrization)
            est.details.update({"validation_delta": float(val.delta), "validation_close": bool(val.close),
                                "controller": c.name})
            item = ModelItem(est, name=name or _unique(self.models, f"{default_name} on {d.name}"),
                             origin=f"estimated by robust.filtered_ls from data '{d.name}' with controller "
                                    f"'{c.name}'{note}",
                             description=f"step 4: {'close' if val.close else 'NOT close'} — {val.message}")
            self.add(item)
            self._log(f"{op} data='{d.name}' controller='{c.name}' filter={filter_structure}"
                      f"({filter_order}) parametrization={parametrization!r} -> '{item.name}' ({item.id}), "
                      f"theta={np.round(ls.theta, 6).tolist()}")
        return RobustEstimate(item=item, filter=filt, ls=ls, validation=val)

    @action
    def robust_estimate(self, data_id: str | None = None, controller_id: str | None = None,
                        filter_structure: str = "armax", filter_order: int = 2,
                        parametrization: StructureSpec = "maglev", name: str | None = None) -> RobustEstimate:
        """Steps 2-4: data filter, filtered least squares, pole comparison ([HVB] §4).

        The plant model θ̂ goes on the model board (``method="robust.filtered_ls"``, its
        least-squares covariance, the parametrisation in its settings, the closed-loop and filter
        poles in its details): steps 5-7 start from it.

        Returns
        -------
        RobustEstimate
            ``item`` (the model), ``filter``, ``ls`` and ``validation`` (the step-4 comparison).
        """
        return self._steps_2_4("robust_estimate", data_id, controller_id, filter_structure, filter_order,
                               parametrization, name, "robust plant θ̂", " ([HVB] steps 2-4)")

    @action
    def robust_reestimate(self, data_id: str, controller_id: str, filter_structure: str = "armax",
                          filter_order: int = 2, parametrization: StructureSpec = "maglev",
                          name: str | None = None) -> RobustEstimate:
        """Step 8, steps 2-4 on the second experiment (as :meth:`robust_estimate`; the model is θ̂2)."""
        return self._steps_2_4("robust_reestimate", data_id, controller_id, filter_structure, filter_order,
                               parametrization, name, "plant θ̂2", " ([HVB] step 8)")

    def _plant_model(self, model_id):
        m = self._find_kind(model_id, "model", "the plant model")
        est = m.estimate
        if est is None or est.parameters is None or est.covariance is None:
            raise DataError(f"model '{m.name}' has no parameters with a covariance; estimate the plant with "
                            "steps 2-4 of the robust procedure first")
        structure = (est.settings or {}).get("parametrization", "maglev")
        return m, np.asarray(est.parameters, float), np.asarray(est.covariance, float), (
            tuple(structure) if isinstance(structure, list) else structure)

    @analysis
    def robust_ellipsoid(self, model_id: str, confidence: float = 0.99) -> Ellipsoid:
        """Step 5: the uncertainty ellipsoid (11) of a plant model from steps 2-4 (``engines.robust``)."""
        from engines import robust
        _m, theta, cov, structure = self._plant_model(model_id)
        return robust.ellipsoid_from_covariance(theta, cov, confidence, structure)

    @action
    def robust_design_step(self, model_id: str, confidence: float = 0.99, omega_min: float = 0.05,
                           zeta_min: float = 0.7, Rfix: ArrayLike = (1.0, -1.0), Sfix: ArrayLike = 1.0,
                           progress: Progress = None, **options: Any) -> RobustDesignStep:
        """Steps 5-7: ellipsoid, D-region ``DRegion(omega_min, zeta_min)``, fixed factors, robust design.

        The controller is not put on the board (that is :meth:`add_controller`, the panel's copy);
        ``**options`` go to ``engines.robust.design``.
        """
        m, theta, cov, structure = self._plant_model(model_id)
        with self.transaction("robust steps 5-7"):
            ell, region, res, bp = self._engine(_design_step, theta, cov, confidence, structure, omega_min,
                                                zeta_min, Rfix, Sfix, progress=progress, **options)
            self._log(f"robust_design_step model='{m.name}' ({m.id}) confidence={confidence} omega_min={omega_min} "
                      f"zeta_min={zeta_min} Rfix={np.atleast_1d(Rfix).tolist()} Sfix={np.atleast_1d(Sfix).tolist()} "
                      f"options={_short(options)} -> margin {res.margin:.4g} "
                      f"({'feasible' if res.feasible else 'not feasible'})")
            self._pending = True
        return RobustDesignStep(design=res, ellipsoid=ell, region=region, boundary_poles=bp, model_id=m.id)

    @action
    def robust_sample_check(self, model_id: str, controller: str | RST | LTIModel, confidence: float = 0.99,
                            omega_min: float = 0.05, zeta_min: float = 0.7, n: int = 10_000, seed: Seed = 0,
                            executor: ExecutorLike = None) -> SampleCheck:
        """Brute-force confirmation of a design: ``n`` plants sampled in the ellipsoid of a plant
        model (steps 2-4), closed with ``controller`` (an RST, e.g. step 7's design, or the id of
        a controller on the board): how many have poles outside ``DRegion(omega_min, zeta_min)``.

        ``executor`` (a process pool or a Dask client; the app passes its batch executor) runs the
        pole computations; the samples are drawn here, so the result does not depend on it.
        """
        from engines import robust
        m, theta, cov, structure = self._plant_model(model_id)
        if isinstance(controller, str):
            controller = self._find_kind(controller, "controller", "the controller").controller
        with self.transaction("robust sample check"):
            ell = robust.ellipsoid_from_covariance(theta, cov, confidence, structure)
            chk = robust.sample_check(controller, ell, robust.DRegion(omega_min, zeta_min), n=n, seed=seed,
                                      executor=executor)
            self._log(f"robust_sample_check model='{m.name}' ({m.id}) confidence={confidence} "
                      f"omega_min={omega_min} zeta_min={zeta_min} n={n} seed={seed} -> {chk.n_outside} of "
                      f"{chk.n} outside D")
            self._pending = True
        return chk

    @action
    def add_controller(self, controller: RST | LTIModel, Ts: float | None = None, name: str | None = None,
                       origin: str = "", description: str = "") -> ControllerItem:
        """Put a controller (e.g. the robust design of step 7) on the controller board: the copy step."""
        with self.transaction("add controller"):
            item = self.add(ControllerItem(controller, Ts=Ts, name=name or _unique(self.controllers, "controller"),
                                           origin=origin, description=description))
            self._log(f"add_controller '{item.name}' ({item.id}) origin={origin!r}")
        return item

    @action
    def robust_internal_model(self, data_id: str, controller_id: str, model_id: str, deg_q: int = 1,
                              Rfix: ArrayLike = 1.0, Sfix: ArrayLike = (1.0, 1.0), name: str | None = None,
                              skip: int = 20) -> RobustInternalModel:
        """Step 9: ``deg Q``, ``R_fix``, ``S_fix``, theta_Q from (13), the controller (12) on the board.

        ``data_id`` is the second experiment, ``controller_id`` the controller in its loop (the
        particular solution: R_fix must divide its R and S_fix its S), ``model_id`` the plant
        re-estimated from it (:meth:`robust_reestimate`). Defaults: the paper's ``R_fix = 1``,
        ``S_fix = 1 + q^-1``, ``deg Q = 1`` (``dim theta_Q = 2``, its 18.66 % case on the real process).

        STD(e_u) before/after: when the second experiment is simulated (it has a scenario), the
        experiment is repeated with the new controller on the same reference and noise and both
        e_u are measured (``engines.robust.unmodeled_comparison``, the paper's a-posteriori
        check); the repeated experiment goes on the data board. Otherwise the comparison is the
        in-sample prediction of (13). The nominal closed-loop poles of theta2 are checked to be
        unchanged (DataError if they moved by more than 1e-9).

        Returns
        -------
        RobustInternalModel
            ``item`` (the controller), ``result`` (``engines.robust.InternalModel``),
            ``comparison`` (``UnmodeledComparison``), ``kind`` ("simulated" or "predicted (13)"),
            ``data_item`` (the repeated experiment or None).
        """
        d = self._data_arg(data_id)
        c = self._controller_arg(controller_id)
        m = self._find_kind(model_id, "model", "the plant model")
        from engines import poly, robust
        structure = (m.estimate.settings or {}).get("parametrization", "maglev")
        if isinstance(structure, list):
            structure = tuple(structure)
        theta2 = m.estimate.parameters
        if theta2 is None:
            raise DataError(f"model '{m.name}' has no parameters; re-estimate the plant from the second experiment "
                            "(steps 2-4) first")
        caveat = _reestimate_caveat(m)
        rst = robust.as_rst("controller", c.controller, d.data.Ts)
        for what, fixed, pol in (("R_fix", Rfix, rst.R), ("S_fix", Sfix, rst.S)):
            f = np.atleast_1d(np.asarray(fixed, float))
            if poly.pdiv_exact(pol, f / (f[0] if what == "R_fix" else 1.0)) is None:
                raise DataError(f"{what} = {f.tolist()} does not divide {what[0]} of '{c.name}' "
                                f"({np.round(pol, 6).tolist()}): the controller in the loop must be the particular "
                                f"solution of (12); choose {what} among its factors (or 1), or redesign step 7 "
                                f"with {what} = {f.tolist()} (step 9 used the second experiment '{d.name}', the "
                                f"controller '{c.name}' and the plant model '{m.name}': are they the ones meant?)")
        with self.transaction("robust.internal_model"):
            im = self._engine(robust.internal_model, d.data, rst, theta2, deg_q=deg_q, Rfix=Rfix, Sfix=Sfix,
                              structure=structure, skip=skip)
            if not im.pole_shift <= 1e-9:
                raise DataError(f"the nominal closed-loop poles moved by {im.pole_shift:.3g} (> 1e-9): numerical "
                                "trouble in the Q-parametrisation")
            new_rst = im.controller
            data_item = None
            if isinstance(d, DataItem) and d.scenario is not None and d.scenario.get("function") in _SCENARIOS:
                sc = d.scenario
                kw = dict(sc["settings"])
                kw.pop("controller", None)
                data3, info3 = self._engine(_SCENARIOS[sc["function"]], controller=new_rst, **kw)
                cmp = self._engine(robust.unmodeled_comparison, d.data, data3, rst, new_rst, theta2,
                                   structure=structure, skip=skip)
                kind = "simulated"
            else:
                data3 = None
                assert im.e_before is not None and im.e_after is not None  # internal_model() fills them
                cmp = robust.UnmodeledComparison(
                    t=d.data.t[im.start:], e_before=im.e_before, e_after=im.e_after, std_before=im.std_before,
                    std_after=im.std_after, reduction=1.0 - im.std_after / im.std_before if im.std_before else 0.0)
                kind = "predicted (13)"
            th = ", ".join(f"{q:.4g} ± {sd:.2g}" for q, sd in zip(im.theta_Q, im.std))  # type: ignore[arg-type]
            nm = name or _unique(self.controllers, "Q-controller")
            desc = (f"internal-model controller (12), deg Q = {deg_q}, R_fix = {np.atleast_1d(Rfix).tolist()}, "
                    f"S_fix = {np.atleast_1d(Sfix).tolist()}; θ̂_Q = ({th}); STD(e_u) {cmp.std_before:.4g} -> "
                    f"{cmp.std_after:.4g} ({100 * cmp.reduction:.1f} % lower, {kind}); nominal closed-loop poles "
                    f"unchanged (max shift {im.pole_shift:.1e})" + (f". {caveat}" if caveat else ""))
            item = ControllerItem(new_rst, Ts=d.data.Ts, name=nm, description=desc,
                                  origin=f"internal-model step 9 from data '{d.name}', controller '{c.name}', "
                                         f"model '{m.name}'")
            self.add(item)
            if data3 is not None:
                dn = _unique(self.data, f"experiment with {nm} (simulated)")
                data_item = DataItem(data3.replace(name=dn), name=dn,
                                     scenario={"function": sc["function"], "settings": info3["settings"]},
                                     origin=f"simulated: engines.scenarios.{sc['function']}(seed={kw.get('seed')}) with "
                                            f"'{nm}' in the loop — same reference and noise as '{d.name}'")
                self.add(data_item)
            self._log(f"robust_internal_model data='{d.name}' controller='{c.name}' model='{m.name}' deg_q={deg_q} "
                      f"Rfix={np.atleast_1d(Rfix).tolist()} Sfix={np.atleast_1d(Sfix).tolist()} -> '{item.name}' "
                      f"({item.id}), STD(e_u) {cmp.std_before:.4g} -> {cmp.std_after:.4g} ({kind})"
                      + (f"; {caveat}" if caveat else ""))
        return RobustInternalModel(item=item, result=im, comparison=cmp, kind=kind, data_item=data_item,
                                   caveat=caveat)

