"""ORTTOOL's steps as session actions ([OT] §4: the frames of the ORTTOOL window).

Each step is one method of :class:`~boards.session.Session` (mixed in from here): it runs in a
transaction (a ``DataError`` leaves the session unchanged), writes one line to the session log
naming its arguments (ORTTOOL's log file), and is recorded in the journal, so that a script made
with :meth:`Session.to_script` replays it. The ORTTOOL panel only reads its widgets, calls one of
these, and draws the result.

* :meth:`orttool_range` — data frame: a sample range, means removed, as a new data set;
* :meth:`orttool_basis_poles` — basis frame: poles typed, Laguerre, Kautz, from a model or from
  an ARX fit of the data (the "initial guess" of [OT] §4.6);
* :meth:`orttool_max_functions` — order frame: the largest n the data allow;
* :meth:`orttool_initial_conditions` — the projection test of [OT] §3.5;
* :meth:`~boards.session.Session.fit_orttool` — Run;
* :meth:`orttool_iterate` — the iteration frame ([OT] §3.6): the last model goes on the board;
* :meth:`hankel_singular_values` and :meth:`reduce_model` — the reduction frame, with the four
  methods of :mod:`engines.reduce` (the singular values are a read-only analysis,
  :func:`boards.journal.analysis`: computed, not journaled).
"""
from __future__ import annotations

import numpy as np

from engines.data import DataError

from .board import SessionHost, short_repr, unique_name
from .journal import action, analysis
from typing import Any, TYPE_CHECKING
from engines.types import ArrayLike, ComplexArray, FloatArray, Progress

if TYPE_CHECKING:  # annotations only
    from .items import DataItem, ModelItem

__all__ = ["OrttoolTools", "BASIS_SOURCES", "REDUCTION_METHODS", "REDUCTION_SHORT"]

#: where the basis poles come from (the "basis" frame)
BASIS_SOURCES = ("poles", "laguerre", "kautz", "model", "arx")
#: engines.reduce methods and the short names used in model names ("… red. BT 2")
REDUCTION_METHODS = ("balanced_truncation", "singular_perturbation", "frequency_weighted", "approximate_realization")
REDUCTION_SHORT = {"balanced_truncation": "BT", "singular_perturbation": "SP", "frequency_weighted": "FW",
                   "approximate_realization": "AR"}


class OrttoolTools(SessionHost):
    """The ORTTOOL steps (mixed into :class:`~boards.session.Session`)."""

    @action
    def orttool_range(self, data_id: str | None = None, start: int = 0, stop: int | None = None,
                      remove_means: bool = True, name: str | None = None) -> DataItem:
        """Samples ``start:stop`` of a data set (means removed) as a new data set (no slot changes: the
        ORTTOOL panel chooses it as its own data)."""
        from .items import DataItem

        it = self._data_arg(data_id)
        start = int(start)
        stop = None if stop in (None, 0) else int(stop)
        with self.transaction("orttool range"):
            d = it.data.select(start, stop)
            if remove_means:
                d = d.remove_means()
            rng = f"samples {start}..{stop or it.data.N}" + (", means removed" if remove_means else "")
            new = self.add(DataItem(d, name=name or f"{it.name} ({rng})", origin=f"range of '{it.name}': {rng}"))
            self._log(f"orttool_range '{it.name}' start={start} stop={stop} remove_means={bool(remove_means)} "
                      f"-> '{new.name}' ({new.id})")
        return new

    @action
    def orttool_basis_poles(self, source: str, value: ArrayLike | None = None, data_id: str | None = None,
                            model_id: str | None = None, order: int = 3) -> ComplexArray:
        """The basis poles from one of :data:`BASIS_SOURCES`.

        Parameters
        ----------
        source : {"poles", "laguerre", "kautz", "model", "arx"}
        value : array_like or float or complex
            The poles ("poles"), the real Laguerre pole ("laguerre") or one complex pole of the
            Kautz pair ("kautz"; its conjugate is added).
        data_id : str, optional
            For "arx": the data (default: working data); also gives Ts for a continuous model.
        model_id : str
            For "model": the model whose poles define the basis.
        order : int
            For "arx": the ARX order k of ``ARX(k, k, 1)``.

        Returns
        -------
        ndarray of complex
        """
        from engines import orttool
        if source not in BASIS_SOURCES:
            raise DataError(f"the basis source must be one of {', '.join(map(repr, BASIS_SOURCES))}, got {source!r}")
        with self.transaction("orttool basis"):
            if source == "poles":
                p = orttool.basis_poles(value, name="the basis poles")
            elif source == "laguerre":
                a = np.asarray(value)
                if a.size != 1 or np.iscomplexobj(a) and a.imag.any():
                    raise DataError(f"the Laguerre pole must be one real number in (-1, 1), got {value!r}")
                p = orttool.basis_poles([float(np.real(a).ravel()[0])], name="the Laguerre pole")
            elif source == "kautz":
                z = np.asarray(value, complex).ravel()
                if z.size != 1 or z[0].imag == 0:
                    raise DataError("Kautz: give one complex pole, e.g. 0.7+0.3j (its conjugate is added)")
                p = orttool.basis_poles([z[0], np.conj(z[0])], name="the Kautz pole pair")
            elif source == "model":
                if model_id is None:
                    raise DataError("choose the model whose poles define the basis")
                m = self._find_kind(model_id, "model", "the basis model")
                Ts = self._data_arg(data_id).data.Ts if data_id is not None else None
                p = orttool.basis_poles(m.model, Ts=Ts, name=f"model '{m.name}'")
            else:
                d = self._data_arg(data_id)
                p = orttool.arx_poles(d.data, int(order))
            self._log(f"orttool_basis_poles {source} value={short_repr(value, 80)} data={data_id} model={model_id} "
                      f"order={order} -> {short_repr(np.round(p, 4).tolist(), 80)}")
            self._pending = True
        return p

    @action
    def orttool_max_functions(self, data_id: str | None = None, poles: ArrayLike | None = None) -> int:
        """The largest number of basis functions the data allow (ORTTOOL's "max")."""
        from engines.orttool import max_functions

        d = self._data_arg(data_id)
        with self.transaction("orttool max functions"):
            n = int(max_functions(d.data, poles))
            self._log(f"orttool_max_functions '{d.name}' poles={short_repr(poles, 80)} -> {n}")
            self._pending = True
        return n

    @action
    def orttool_initial_conditions(self, data_id: str | None = None, poles: ArrayLike | None = None,
                                   n: int | None = None) -> dict[str, Any]:
        """The projection test for the initial conditions ([OT] §3.5): ``engines.orttool.initial_condition_test``."""
        from engines.orttool import initial_condition_test

        d = self._data_arg(data_id)
        with self.transaction("orttool initial conditions"):
            t = self._engine(initial_condition_test, d.data, poles, n)  # n None: DataError there
            self._log(f"orttool_initial_conditions '{d.name}' poles={short_repr(poles, 80)} n={n} "
                      f"-> selected {list(map(int, t['selected']))}")
            self._pending = True
        return t

    @action
    def orttool_iterate(self, data_id: str | None = None, poles: ArrayLike | None = None, n: int | None = None,
                        iterations: int = 3, reduce_to: int = 3, method: str = "balanced_truncation",
                        name: str | None = None, progress: Progress = None) -> ModelItem:
        """Iterative basis improvement ([OT] §3.6); the last estimate goes on the model board.

        Its poles are the basis of the next Run ("basis from a model"); ``details["steps"]`` is
        the number of estimates made.
        """
        from engines.orttool import iterate

        d = self._data_arg(data_id)
        with self.transaction("orttool iterate"):
            # n None: DataError in iterate, naming n
            steps = self._engine(iterate, d.data, poles, n, iterations, reduce_to,
                                 method=method, progress=progress)
            last = steps[-1]
            last.details = dict(last.details or {}, steps=len(steps))
            item = self._add_estimate(last, name or self._unique_model_name(f"orttool iter. {iterations}x n={n}"),
                                      f"orttool.iterate ({iterations} updates, reduced to {reduce_to} by {method}) "
                                      f"from data '{d.name}'", False, "orttool.iterate")
            self._log(f"orttool_iterate '{d.name}' poles={short_repr(poles, 80)} n={n} iterations={iterations} "
                      f"reduce_to={reduce_to} method={method} -> '{item.name}' ({item.id})")
        return item

    @analysis
    def hankel_singular_values(self, model_id: str) -> FloatArray:
        """The Hankel singular values of a model (``engines.reduce``; unstable modes as inf)."""
        from engines.reduce import hankel_singular_values

        m = self._find_kind(model_id, "model", "the model")
        return hankel_singular_values(m.model)

    @action
    def reduce_model(self, model_id: str, order: int, method: str = "balanced_truncation", name: str | None = None,
                     **options: Any) -> ModelItem:
        """A reduced model (one of :data:`REDUCTION_METHODS`) on the model board, named "… red. BT 2"."""
        from engines.estimate import Estimate
        from engines.reduce import reduce

        m = self._find_kind(model_id, "model", "the model")
        if method not in REDUCTION_METHODS:
            raise DataError(f"the reduction method must be one of {', '.join(map(repr, REDUCTION_METHODS))}, "
                            f"got {method!r}")
        with self.transaction("reduce"):
            red = self._engine(reduce, m.model, int(order), method=method, **options)
            est = Estimate(model=red, method=f"reduce.{method}", settings={"order": int(order), "method": method},
                           data_name=getattr(m.estimate, "data_name", ""))
            nm = name or self._unique_model_name(f"{m.name} red. {REDUCTION_SHORT[method]} {int(order)}")
            item = self._add_estimate(est, nm, f"reduced by {method} to {int(order)} states from '{m.name}'",
                                      False, "reduce")
            self._log(f"reduce_model '{m.name}' ({m.id}) order={int(order)} method={method} "
                      f"options={short_repr(options, 80)} -> '{item.name}' ({item.id})")
        return item

    def _unique_model_name(self, base):
        return unique_name(self.models, base)
