"""Session actions of structure selection and model validation (issue 16): order scans (open loop
and the CLOSID object), keeping a scanned candidate, estimation/validation split, uncertainty
bands, residual test and compare.

:class:`SelectionActions` is a mixin of :class:`boards.session.Session`; its actions use the
session's transaction, log and item lookup like every other action. Bands, residual test and
compare are read-only analyses (:func:`boards.journal.analysis`): not journaled, not logged.
"""
from __future__ import annotations

import numpy as np

from engines.data import DataError, TimeData

from .items import DataItem
from .board import SessionHost
from .journal import action, analysis
from collections.abc import Sequence
from typing import Any, TYPE_CHECKING, Literal
from engines.types import ArrayLike, ExecutorLike, Progress

if TYPE_CHECKING:  # annotations only
    from .items import ModelItem
    from engines.estimate.select import Scan
    from engines.estimate.validation import Comparison, ResidualTest

#: CLOSID methods whose step 2 identifies an object with an open-loop structure (x -> z)
CLOSID_SCAN_METHODS = ("two_stage", "indirect", "coprime", "dual_youla")


def _orders_text(orders):
    out = []
    for k, v in orders.items():
        if isinstance(v, range):
            v = f"{v.start}..{v.stop - 1}" if v.step == 1 else f"range({v.start}, {v.stop}, {v.step})"
        out.append(f"{k}={v}")
    return " ".join(out)


class SelectionActions(SessionHost):
    """Mixin: order scans, candidates, data split, bands, residual test, compare."""

    # -- estimation / validation split -------------------------------------------------------------
    @action
    def split_data(self, data_id: str | None = None, fraction: float = 0.5, names: Sequence[str] | None = None,
                   set_slots: bool = True) -> tuple[DataItem, DataItem]:
        """Split a data set into an estimation part (the first ``fraction``) and a validation part.

        Both parts go on the data board; with ``set_slots`` they fill the working data and
        validation data slots. Returns ``(estimation_item, validation_item)``.
        """
        from engines.checks import as_float

        d = self._data_arg(data_id)
        frac = as_float("fraction", fraction, 0.0, 1.0)
        N = d.data.N
        k = int(round(frac * N))
        if k < 2 or N - k < 2:
            raise DataError(f"fraction = {frac} leaves {k} and {N - k} samples; each part needs at least 2 "
                            f"(the data have {N})")
        n_est, n_val = names or (f"{d.name} (estimation)", f"{d.name} (validation)")
        with self.transaction("split_data"):
            parts = []
            for nm, (a, b) in ((n_est, (0, k)), (n_val, (k, N))):
                td = d.data.select(a, b).replace(name=nm)
                parts.append(DataItem(td, name=nm, origin=f"samples {a}..{b - 1} of data '{d.name}' ({d.id})"))
                self.add(parts[-1])
            if set_slots:
                self.slots["working_data"] = parts[0].id
                self.slots["validation_data"] = parts[1].id
            self._log(f"split_data '{d.name}' ({d.id}) fraction={frac} -> '{parts[0].name}' ({parts[0].id}), "
                      f"'{parts[1].name}' ({parts[1].id})")
        return parts[0], parts[1]

    # -- order scans -------------------------------------------------------------------------------
    def _validation_arg(self, validation_id, criterion):
        if validation_id is None:
            if criterion != "validation":
                return None
            validation_id = self.slots["validation_data"]
            if validation_id is None:
                raise DataError("criterion 'validation' needs validation data: fill the validation data slot "
                                "(or split the data) or pass validation_id")
        return self._find_kind(validation_id, "data", "the validation data")

    @action
    def scan_orders(self, family: str, data_id: str | None = None, criterion: str = "mdl",
                    validation_id: str | None = None, executor: ExecutorLike = None, progress: Progress = None,
                    **orders: Any) -> Scan:
        """Open-loop order scan (``engines.select.scan``) on a data set; nothing is added to the boards.

        The returned Scan's ``meta`` holds the data ids (for :meth:`keep_candidate`).
        """
        from engines.estimate.select import scan

        d = self._data_arg(data_id)
        v = self._validation_arg(validation_id, criterion)
        with self.transaction("scan_orders"):
            sc = scan(d.data, family, criterion=criterion, validation=None if v is None else v.data,
                      executor=executor, progress=progress, **orders)
            sc.meta.update({"data_id": d.id, "validation_id": None if v is None else v.id, "kind": "open_loop"})
            self._log(f"scan_orders {sc.family} {_orders_text(orders)} criterion={sc.criterion} data='{d.name}'"
                      f"{'' if v is None else f' validation={v.name!r}'} -> best row {sc.best_index}"
                      f"{' (cancelled)' if sc.cancelled else ''}")
        return sc

    @action
    def keep_candidate(self, scan: Scan, index: int, name: str | None = None,
                       require_stable: bool = False) -> ModelItem:
        """Fit the scan's candidate ``index`` (its row) on the scan's data and put the model on the board.

        For a CLOSID object scan the candidate becomes the method's structure (one CLOSID run).
        """
        from engines.estimate.select import Scan

        if not isinstance(scan, Scan):
            raise DataError(f"scan must be an engines.select.Scan, got {type(scan).__name__}")
        structure = scan.structure(index)
        meta = scan.meta
        if meta.get("kind") == "closid":
            return self.identify_closid(meta["method"], data_id=meta["data_id"], controller_id=meta["controller_id"],
                                        name=name, require_stable=require_stable, structure=structure,
                                        **meta.get("options", {}))
        return self.identify_open_loop(structure, data_id=meta.get("data_id"), name=name,
                                       require_stable=require_stable)

    @action
    def scan_closid_object(self, method: str, family: str, data_id: str | None = None,
                           controller_id: str | Literal[False] | None = None,
                           criterion: str = "mdl", executor: ExecutorLike = None, progress: Progress = None,
                           **orders: Any) -> Scan:
        """Order scan of the closed-loop object of a CLOSID method (its step 2).

        The method's signals ``x, z`` (step 1: for the two-stage method after its stage 1) are
        constructed by one run of the method with a small ARX object; the scan then fits the
        candidates to ``x -> z``. ``sensitivity`` / ``auxiliary`` options may be given with the
        orders and are used for the construction and when a candidate is kept.
        """
        from engines import closid
        from engines.estimate import ARX
        from engines.estimate.select import scan

        if method not in CLOSID_SCAN_METHODS:
            raise DataError(f"closid.{method} has no open-loop object to scan; scans exist for "
                            f"{', '.join(CLOSID_SCAN_METHODS)}")
        options = {k: orders.pop(k) for k in ("sensitivity", "auxiliary") if k in orders}
        d = self._data_arg(data_id)
        c = self._controller_arg(controller_id, required=method != "two_stage",
                                 what=f"the {method.replace('_', '-')} method")
        with self.transaction(f"scan_closid_object {method}"):
            fn = getattr(closid, method)
            probe = ARX(1, 1, 1)
            if method == "two_stage":
                est = self._engine(fn, d.data, probe, controller=None if c is None else c.lti, **options)
            else:
                assert c is not None  # required for these methods
                est = self._engine(fn, d.data, c.lti, probe, **options)
            x, z = est.details["x"], np.asarray(est.details["z"])
            sig = TimeData(x, z, Ts=d.data.Ts, name=f"{d.name}: object signals of closid.{method}")
            sc = scan(sig, family, criterion=criterion, executor=executor, progress=progress, **orders)
            sc.meta.update({"kind": "closid", "method": method, "data_id": d.id,
                            "controller_id": False if c is None else c.id, "options": options})
            self._log(f"scan_closid_object {method} {sc.family} {_orders_text(orders)} criterion={sc.criterion} "
                      f"data='{d.name}'{'' if c is None else f' controller={c.name!r}'} -> best row {sc.best_index}"
                      f"{' (cancelled)' if sc.cancelled else ''}")
        return sc

    # -- validation views ----------------------------------------------------------------------------
    def _model_estimate(self, model_id):
        it = self._find_kind(model_id, "model", "the model")
        est = getattr(it, "estimate", None)
        if est is None:
            raise DataError(f"model '{it.name}' was not estimated here (imported): it has no parameter "
                            "covariance and no residuals")
        return it, est

    @analysis
    def model_uncertainty(self, model_id: str, omega: ArrayLike | None = None, confidence: float = 0.95,
                          n_step: int = 100) -> dict[str, Any]:
        """Bode bands, step bands and pole ellipses of a model with a parameter covariance.

        Returns a dict ``{"bode": BodeBands, "step": StepBands, "poles": PoleEllipses}``; an entry
        is None when that band is not available for this estimate (``"errors"`` says why).
        """
        from engines.estimate.uncertainty import bode_bands, pole_ellipses, step_bands

        it, est = self._model_estimate(model_id)
        out: dict[str, Any] = {}  # the bands by key, None where unavailable, and "errors"
        errs: dict[str, str] = {}
        for key, fn, kw in (("bode", bode_bands, {"omega": omega}), ("step", step_bands, {"n": n_step}),
                            ("poles", pole_ellipses, {})):
            try:
                out[key] = self._engine(fn, est, confidence=confidence, **kw)
            except DataError as exc:  # this band is not available for this estimate: the others may be
                out[key], errs[key] = None, str(exc)
        if all(v is None for v in out.values()):
            raise DataError(f"model '{it.name}': {errs['bode']}")
        out["errors"] = errs
        return out

    @analysis
    def residual_analysis(self, model_id: str, data_id: str | None = None, lags: int = 25,
                          confidence: float = 0.99) -> ResidualTest:
        """Residual test of a model on data (default: the validation data, else the working data)."""
        from engines.estimate.validation import residual_test

        it, est = self._model_estimate(model_id)
        if data_id is None and self.slots["validation_data"] is not None:
            data_id = self.slots["validation_data"]
        d = self._data_arg(data_id)
        return self._engine(residual_test, est, d.data, lags=lags, confidence=confidence)

    @analysis
    def compare_models(self, model_ids: Sequence[str], data_id: str | None = None) -> Comparison:
        """Simulated / predicted outputs and fits of models on data (default: validation, else working)."""
        from engines.estimate.validation import compare

        if isinstance(model_ids, str):
            model_ids = [model_ids]
        items = [self._find_kind(m, "model", "the model") for m in model_ids]
        if data_id is None and self.slots["validation_data"] is not None:
            data_id = self.slots["validation_data"]
        d = self._data_arg(data_id)
        models = {it.name: (it.estimate if getattr(it, "estimate", None) is not None else it.model)
                  for it in items}
        if len(models) != len(items):
            raise DataError("the models to compare must have different names")
        return self._engine(compare, models, d.data)
