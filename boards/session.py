"""Session: the four boards, the slots, the action log, session files and autosave.

Every tool action is a method of :class:`Session`: it checks its arguments, calls one engine,
and puts the result on the right board — or raises and leaves the session exactly as it was
(every action runs in a transaction that restores the boards, slots, selection, log and journal
on any exception, and only a successful action becomes an undo step). A refusal of bad input is an :class:`engines.data.DataError`; any
other exception is a bug and reaches the caller unchanged (same type, same traceback).
Read-only analyses (residual test, comparison, bands, Hankel singular values, ellipsoid) are
plain methods marked :func:`boards.journal.analysis`: no journal line, no log line, no autosave,
no undo step, no change notification.

Session files (``.idb``) are zip archives holding ``session.json`` (format name and version,
items' metadata, board order, selection, slots, log) and ``arrays.npz`` (every array, loaded with
``allow_pickle=False``). Nothing is pickled. Estimates keep model, method, settings, parameters,
covariance, loss, fit, data name and the storable part of ``details`` (arrays, numbers, strings,
lists/dicts of those, python-control models, data sets, estimator structures); other detail
entries are dropped and listed in the model's info ("not stored in session files").
"""
from __future__ import annotations

import contextlib
import copy
import datetime as _dt
import functools
import io
import json
import zipfile
import zlib
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Self, TypeVar, overload

import control
import numpy as np
from PIL import Image

from engines import display as dsp
from engines.data import DataError, FreqData
from engines.estimate import Estimate

from . import io as bio
from . import theta as btheta
from .autosave import Autosaver, atomic_write as _atomic_write
from .compute import INLINE, Compute
from .journal import action, decode_journal, encode_journal
from .tools_closid import ClosidTools
from .tools_experiment import ExperimentTools, HiddenPlant
from .tools_freqid import FreqidTools
from .tools_orttool import OrttoolTools
from .tools_robust import RobustTools
from .undo import UndoMixin
from .board import Board, short_repr as _short, unique_name as _unique
from .items import KINDS, ControllerItem, DataItem, FrequencyItem, Item, ModelItem, item_from_state
from .selection import SelectionActions
from .store import DETERMINISTIC_DATE, Packer, Unpacker, _arrays_equal, read_npz, write_npz

if TYPE_CHECKING:  # annotations only
    import os

    from engines.types import ArrayLike, Source, Structure

    from .journal import Entry, ItemArg

_I = TypeVar("_I", bound=Item)
_R = TypeVar("_R")
#: (doc, arrays) of Session.to_state()
State = tuple[dict[str, Any], dict[str, np.ndarray]]

__all__ = ["Session", "FORMAT_NAME", "FORMAT_VERSION", "SLOTS", "ZONES", "MAX_SESSION_BYTES"]

FORMAT_NAME = "identboard-session"
#: version of the session file format written by this code; files of other versions are refused
FORMAT_VERSION = 2  # 2: ModelItem.omega_range, DataItem.scenario, hidden_plants (optional keys)
#: oldest format version this code reads (older files are refused with a clear message)
OLDEST_READABLE = 1
MAX_SESSION_BYTES = 200 * 1024 * 1024
MAX_JSON_BYTES = 20 * 1024 * 1024
AUTOSAVE_NAME = "session.idb"

#: slot -> kind of item it holds
SLOTS = {"working_data": "data", "validation_data": "data", "current_controller": "controller",
         "working_frequency": "frequency"}
ZONES = ("working_data", "validation_data", "current_controller", "closid", "freqid", "orttool", "robust",
         "experiment", "evaluate", "bin") + KINDS
CLOSID_METHODS = ("two_stage", "indirect", "tailor_made", "coprime", "dual_youla", "spectral")
#: tool zone -> (its name for the user, the kinds of item it takes as input)
TOOL_INPUTS = {"closid": ("CLOSID", ("data", "controller")), "orttool": ("ORTTOOL", ("data",)),
               "robust": ("robust design", ("data", "controller", "model")), "freqid": ("FREQID", ("frequency",)),
               "evaluate": ("the evaluation views", ("model", "controller", "data", "frequency")),
               "experiment": ("the lab", ("model", "controller"))}
TOOL_KIND_WORDS = {"data": "data set", "controller": "controller", "model": "model", "frequency": "frequency data"}


def structure_label(structure: Any) -> str:
    """A structure as a short name: ``ARX(3,3,1)``, ``OE(2,2,1)``, ``N4SID(3)``."""
    try:
        d = dict(structure.settings())
    except Exception:
        return type(structure).__name__
    kind = d.pop("structure", type(structure).__name__)
    keys = [k for k in ("na", "nb", "nc", "nd", "nf", "nk", "nx") if k in d]
    return f"{kind}({','.join(str(d[k]) for k in keys)})"


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()


class Session(ClosidTools, FreqidTools, OrttoolTools, RobustTools, ExperimentTools, SelectionActions, UndoMixin):
    """The user's workbench state.

    Attributes
    ----------
    data, frequency, controllers, models : Board
        The four boards; ``boards`` maps kind ("data", "frequency", "controller", "model") to them.
    slots : dict
        ``"working_data"``, ``"validation_data"``, ``"current_controller"`` (and
        ``"working_frequency"``) -> item id or None.
    log : list of str
        One line per action, like ORTTOOL's log file.
    version : int
        Incremented on every change (the app redraws when it changes).
    listeners : list of callables
        Called as ``listener(session)`` after every change.
    name : str
        The session's name ("" until the user names it; :meth:`set_name`).
    hidden_plants : dict
        id -> :class:`~boards.tools_experiment.HiddenPlant`: plants for exercises, on no board
        (:meth:`add_hidden_plant`, :mod:`boards.tools_experiment`).

    Undo/redo: :meth:`undo`, :meth:`redo` (:mod:`boards.undo`).

    Examples
    --------
    >>> import numpy as np
    >>> from engines.data import TimeData
    >>> s = Session()
    >>> it = s.add(DataItem(TimeData(np.ones(5), np.zeros(5), name="d")))
    >>> s.slots["working_data"] == it.id
    True
    """

    def __init__(self) -> None:
        self.boards = {k: Board(k, on_change=self._on_board_change) for k in KINDS}
        self.slots: dict[str, str | None] = {k: None for k in SLOTS}
        self.log: list[str] = []
        self.version = 0
        self.listeners: list[Callable[[Session], object]] = []
        self.autosave_dir: str | None = None
        self._autosaver: Autosaver | None = None
        self._autosave_error: str | None = None
        self._batch = 0
        self._pending = False
        self.journal: list[Entry] = []       # one per action, for to_script()
        self.last_created: list[Item] = []   # the items the last action created
        # the items before the first action (boards.journal)
        self._journal_base: list[ItemArg] | None = None
        self._journal_slots: dict[str, str | None] | None = None
        self._journal_depth = 0
        # (entry index, result) of recent actions (boards.journal.ResultRef)
        self._journal_results: list[tuple[int, Any]] = []
        self.name = ""
        self.hidden_plants: dict[str, HiddenPlant] = {}
        # "tool.chooser" -> item id: the item the user last chose in a tool panel's chooser, so the
        # tool offers it again after a reload (set_tool_choice); saved with the session
        self.tool_choices: dict[str, str] = {}
        # where the actions' engine calls run (boards.compute; the app sets its pool); not saved
        self.compute: Compute = INLINE
        self._undo_init()

    # -- boards -----------------------------------------------------------------------------
    @property
    def data(self) -> Board:
        return self.boards["data"]

    @property
    def frequency(self) -> Board:
        return self.boards["frequency"]

    @property
    def controllers(self) -> Board:
        return self.boards["controller"]

    @property
    def models(self) -> Board:
        return self.boards["model"]

    def items(self) -> list[Item]:
        """All items, board by board."""
        return [it for k in KINDS for it in self.boards[k].items]

    def find(self, item_id: str) -> Item:
        """The item with this id on any board (DataError if unknown)."""
        if not isinstance(item_id, str):
            raise DataError(f"an item id must be a string, got {type(item_id).__name__}")
        for b in self.boards.values():
            for it in b.items:
                if it.id == item_id:
                    return it
        raise DataError(f"no item with id {item_id!r} in the session")

    def _find_kind(self, item_id: str, kind: str, what: str) -> Any:
        it = self.find(item_id)
        if it.kind != kind:
            raise DataError(f"{what} must be a {kind} item, but '{it.name}' is a {it.kind} item")
        return it

    # -- change notification -----------------------------------------------------------------
    def _on_board_change(self, board: Board | None, message: str | None) -> None:
        if message:
            self._log(message)
        if board is not None and message and message.startswith("delete"):
            ids = {it.id for b in self.boards.values() for it in b.items}
            for k, v in self.slots.items():
                if v is not None and v not in ids:
                    self.slots[k] = None
        # a board change without a message is a selection: redrawn, but not a session change to save
        self._changed(persist=bool(message))

    def _log(self, message: str) -> None:
        self.log.append(f"{_now()}  {message}")

    def _changed(self, persist: bool = True) -> None:
        if self._batch:
            self._pending = True
            return
        self.version += 1
        if persist and self._autosaver is not None:
            # the state is captured here (cheap: JSON-able values and references to arrays that are
            # never modified); serialising and writing it happens on the autosave thread
            self._autosaver.request(self._state_now())
        for cb in list(self.listeners):
            cb(self)

    @property
    def autosave_error(self) -> str | None:
        """The error of the last autosave write (e.g. a full disk), or None."""
        if self._autosaver is not None and self._autosaver.error is not None:
            return self._autosaver.error
        return self._autosave_error

    def flush_autosave(self, timeout: float | None = None) -> bool:
        """Wait until every change so far is in the autosave file; False on time-out.

        Autosaves are written in the background (:mod:`boards.autosave`); once this returns,
        a kill of the process loses nothing of the changes made before the call.
        """
        return True if self._autosaver is None else self._autosaver.flush(timeout)

    def _snapshot(self) -> tuple[Any, ...]:
        return ({k: (list(b.items), list(b.selected)) for k, b in self.boards.items()},
                {it.id: (it.name, it.color, it.description) for it in self.items()},
                dict(self.slots), list(self.log), self.version,
                (len(self.journal), self._journal_base, self._journal_slots), self.name, dict(self.hidden_plants))

    def _restore(self, snap: tuple[Any, ...]) -> None:
        boards, meta, slots, log, version, (n_journal, base, base_slots), self.name, self.hidden_plants = snap
        del self.journal[n_journal:]
        self._journal_base, self._journal_slots = base, base_slots
        for k, (items, sel) in boards.items():
            self.boards[k].items = items
            self.boards[k].selected = sel
        for it in self.items():
            if it.id in meta:
                it.name, color, it.description = meta[it.id]
                if it.color != color:
                    it.color = color
        self.slots = slots
        self.log = log
        self.version = version

    def _engine(self, fn: Callable[..., _R], *args: Any, **kw: Any) -> _R:
        """``fn(*args, **kw)``, an action's engine call, where :attr:`compute` runs it (:mod:`boards.compute`).

        Only pure engine calls go through here (arguments and result picklable): the session's
        state, the checks and the items stay in this process. Inline by default.
        """
        return self.compute.run(fn, *args, **kw)

    @contextlib.contextmanager
    def transaction(self, what: str = "action") -> Iterator[None]:
        """Group changes: one notification at the end, and a full rollback on any exception.

        The exception is re-raised as it came, type and traceback unchanged: a ``DataError`` is a
        refusal the caller shows to the user; anything else is a bug, and turning it into a
        refusal would hide it (the app reports it as an internal error, :mod:`app.faults`).
        ``what`` names the group (kept for callers and readers; errors do not carry it).
        """
        snap = self._snapshot()
        self._batch += 1
        try:
            yield
        except BaseException:
            self._batch -= 1
            self._pending = False
            self._restore(snap)
            raise
        self._batch -= 1
        if self._batch == 0 and self._pending:
            self._pending = False
            self._changed()

    # -- simple edits (also reachable through the boards) -------------------------------------
    @action
    def add(self, item: _I, select: bool = False) -> _I:
        """Put an item on its board; fills empty slots of its kind (first data -> working data).

        A name already on that board is made unique (" 2", " 3", ...: :func:`boards.board.unique_name`).
        """
        if not isinstance(item, Item):
            raise DataError(f"item must be a boards Item, got {type(item).__name__}")
        with self.transaction("add"):
            # names tell items apart: a name already on the board gets " 2", " 3", ... (as the
            # tools' default names do), whichever path the item came by (import, tool, typed name)
            item.name = _unique(self.boards[item.kind], item.name)
            self.boards[item.kind].add(item)
            for slot in ("working_data", "current_controller", "working_frequency"):
                if SLOTS[slot] == item.kind and self.slots[slot] is None:
                    self.slots[slot] = item.id
            if select:
                self.boards[item.kind].select(item.id)
        return item

    @action
    def set_slot(self, slot: str, item_id: str | None) -> None:
        """Put an item (or None) into a slot; checks the kind."""
        if slot not in SLOTS:
            raise DataError(f"slot must be one of {', '.join(map(repr, SLOTS))}, got {slot!r}")
        if item_id is not None:
            self._find_kind(item_id, SLOTS[slot], slot.replace("_", " "))
        if self.slots[slot] == item_id:
            return
        self.slots[slot] = item_id
        label = "nothing" if item_id is None else f"'{self.find(item_id).name}' ({item_id})"
        self._log(f"set {slot.replace('_', ' ')} to {label}")
        self._changed()

    def select(self, item_id: str, add: bool = False) -> None:
        it = self.find(item_id)
        self.boards[it.kind].select(item_id, add=add)

    @action
    def rename(self, item_id: str, name: str) -> None:
        it = self.find(item_id)
        self.boards[it.kind].rename(item_id, name)

    @action
    def copy(self, item_id: str) -> Item:
        it = self.find(item_id)
        return self.boards[it.kind].copy(item_id)

    @action
    def delete(self, item_id: str) -> Item:
        it = self.find(item_id)
        return self.boards[it.kind].delete(item_id)

    @action
    def set_color(self, item_id: str, color: str) -> None:
        it = self.find(item_id)
        with self.transaction("set colour"):
            it.color = color
            self._log(f"colour of '{it.name}' ({it.id}) -> {it.color}")
            self._pending = True

    @action
    def describe(self, item_id: str, text: str) -> None:
        """Set the description of an item."""
        it = self.find(item_id)
        if not isinstance(text, str) or len(text) > 10_000:
            raise DataError("the description must be a string of at most 10000 characters")
        if it.description == text:
            return
        it.description = text
        self._log(f"description of '{it.name}' ({it.id}) set")
        self._changed()

    @action
    def set_evaluation_range(self, item_id: str, omega_range: tuple[float, float] | None) -> ModelItem:
        """Set (or clear with None) the frequency range in which a model is evaluated (rad/s)."""
        it = self._find_kind(item_id, "model", "the model")
        with self.transaction("set evaluation range"):
            it.set_range(omega_range)
            self._log(f"evaluation range of '{it.name}' ({it.id}) -> {it.omega_range}")
            self._changed()
        return it

    @action
    def set_name(self, name: str) -> None:
        """Name the session (shown in the app's sessions menu)."""
        self.name = _check_session_name(name)
        self._log(f"session named {self.name!r}")
        self._changed()

    def set_tool_choice(self, key: str, item_id: str | None) -> None:
        """Remember (or with None forget) the item the user chose in a tool's chooser ``key``
        ("robust.8 · second experiment (data board)"): a tool's default after a reload.

        Not an action (no journal entry, no undo step, no redraw): a view setting, saved with the
        session and autosaved.
        """
        if not isinstance(key, str) or not key or len(key) > 200:
            raise DataError(f"key must be a non-empty string of at most 200 characters, got {key!r}")
        if item_id is not None:
            self.find(item_id)
        if self.tool_choices.get(key) == item_id:
            return
        if item_id is None:
            self.tool_choices.pop(key, None)
        else:
            self.tool_choices[key] = item_id
        self.version += 1   # a new state for the autosave (its cache is by version)
        if self._autosaver is not None and not self._batch:
            self._autosaver.request(self._state_now())

    def tool_choice(self, key: str) -> str | None:
        """The item id :meth:`set_tool_choice` kept for ``key``, if that item is still on a board."""
        iid = self.tool_choices.get(key)
        if iid is None:
            return None
        try:
            self.find(iid)
        except DataError:
            return None
        return iid

    def info(self, item_id: str) -> str:
        return self.find(item_id).info()

    def autosave(self) -> None:
        """Save to the autosave directory now, synchronously (no-op without :meth:`enable_autosave`)."""
        if self.autosave_dir is not None:
            self.flush_autosave()
            self.save(Path(self.autosave_dir) / AUTOSAVE_NAME)

    # -- import / export ---------------------------------------------------------------------
    @action
    def import_file(self, path_or_bytes: Source, filename: str | None = None, kind: str | None = None,
                    name: str | None = None, **options: Any) -> Item:
        """Import a file onto the board of its kind.

        Parameters
        ----------
        path_or_bytes : path or bytes
        filename : str, optional
            File name (needed with bytes; gives the extension and the default item name).
        kind : {"data", "frequency", "controller", "model"}, optional
            Guessed from the content when omitted: u and y -> data, a frequency column / vector
            or a VARYING/FREQFUNC matrix -> frequency, otherwise a model (``kind`` variable of
            exported files is honoured).
        **options
            Passed to :func:`boards.io.load_time_data`, :func:`~boards.io.load_frequency_data`
            or :func:`~boards.io.load_lti`.
        """
        data, fname, ext = bio._read_source(path_or_bytes, filename)
        if kind is None:
            kind = _guess_kind(data, fname, ext)
        if kind not in KINDS:
            raise DataError(f"kind must be one of {', '.join(map(repr, KINDS))}, got {kind!r}")
        display = Path(fname).name
        with self.transaction(f"import {display}"):
            origin = f"imported from file {display}"
            item: Item
            if kind == "data":
                item = DataItem(bio.load_time_data(data, filename=fname, **options), name=name, origin=origin)
            elif kind == "frequency":
                is_weight = bool(options.pop("is_weight", False))
                item = FrequencyItem(bio.load_frequency_data(data, filename=fname, **options),
                                     is_weight=is_weight, name=name, origin=origin)
            elif kind == "model" and _is_theta(data, fname, ext, options):
                options.pop("form", None)
                est = btheta.load_theta(data, filename=fname, variable=options.pop("variable", None))
                item = ModelItem(est, name=name or Path(fname).stem, origin=f"{origin} (THETA matrix, {est.method})")
            else:
                obj, Ts = _load_lti_or_rst(data, fname, ext, **options)
                nm = name or Path(fname).stem
                if kind == "controller":
                    item = ControllerItem(obj, Ts=Ts, name=nm, origin=origin)
                else:
                    if _is_rst_obj(obj):
                        obj = ControllerItem(obj, Ts=Ts).lti
                    item = ModelItem(Estimate(model=obj, method="imported", data_name=""), name=nm, origin=origin)
            self.add(item)
            self._log(f"import_file {display} as {kind} -> '{item.name}' ({item.id})")
        return item

    @staticmethod
    def guess_kind(path_or_bytes: Source, filename: str | None = None) -> str:
        """The board a file would be imported onto when no kind is given ("data", "frequency", ...)."""
        data, fname, ext = bio._read_source(path_or_bytes, filename)
        return _guess_kind(data, fname, ext)

    @action
    def import_lti(self, matrix_or_text: Any, form: str = "numden", nstates: int | None = None, Ts: float | None = 1.0,
                   kind: str = "controller", name: str | None = None) -> ControllerItem | ModelItem:
        """Import a model or controller typed as a matrix ``[num; den]`` or ``[A B; C D]``."""
        if kind not in ("controller", "model"):
            raise DataError(f"kind must be 'controller' or 'model', got {kind!r}")
        item: ControllerItem | ModelItem
        with self.transaction("import_lti"):
            if form == "theta":
                if kind != "model":
                    raise DataError("a THETA matrix is a model: import it with kind='model'")
                est = btheta.load_theta(matrix_or_text)
                item = self.add(ModelItem(est, name=name or "model", origin=f"typed in as a THETA matrix ({est.method})"))
                self._log(f"import_lti form=theta -> model '{item.name}' ({item.id})")
                return item
            sys = bio.load_lti(matrix_or_text, form=form, nstates=nstates, Ts=Ts)
            if isinstance(sys, control.FrequencyResponseData):
                raise DataError("import_lti needs a parametric model, not frequency response data")
            nm = name or ("controller" if kind == "controller" else "model")
            origin = f"typed in as {'[num; den]' if form == 'numden' else '[A B; C D]'}"
            if kind == "controller":
                item = ControllerItem(sys, name=nm, origin=origin)
            else:
                item = ModelItem(Estimate(model=sys, method="imported"), name=nm, origin=origin)
            self.add(item)
            self._log(f"import_lti form={form} nstates={nstates} Ts={Ts} -> {kind} '{item.name}' ({item.id})")
        return item

    def export_item(self, item_id: str, fmt: str) -> tuple[str, bytes]:
        """(filename, bytes) of an item exported as "mat", "npz" or "csv", or a model as a THETA
        matrix: "theta" (.mat, variable ``theta``) or "theta_txt" (text)."""
        it = self.find(item_id)
        safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in it.name).strip("_") or it.kind
        if fmt in ("theta", "theta_txt"):
            if it.kind != "model":
                raise DataError(f"only models have a THETA form; '{it.name}' is a {it.kind}")
            assert isinstance(it, ModelItem)  # the kind says so
            ext = "mat" if fmt == "theta" else "txt"
            return f"{safe}_theta.{ext}", btheta.theta_bytes(it.estimate, ext, name=it.name, created=it.created)
        data = bio.item_bytes(it, fmt)
        return f"{safe}.{fmt}", data

    # -- actions -----------------------------------------------------------------------------
    def _data_arg(self, data_id: str | None, slot: str = "working_data") -> DataItem:
        if data_id is None:
            data_id = self.slots[slot]
            if data_id is None:
                raise DataError(f"no data given and the {slot.replace('_', ' ')} slot is empty; "
                                "drop a data set on it or pass data_id")
        return self._find_kind(data_id, "data", "the data")

    @overload
    def _controller_arg(self, controller_id: str | Literal[False] | None, required: Literal[True] = True,
                        what: str = "this action") -> ControllerItem: ...
    @overload
    def _controller_arg(self, controller_id: str | Literal[False] | None, required: bool = True,
                        what: str = "this action") -> ControllerItem | None: ...

    def _controller_arg(self, controller_id: str | Literal[False] | None, required: bool = True,
                        what: str = "this action") -> ControllerItem | None:
        # False: the user chose "(none)" -- no controller, and no fall-back to the slot
        if controller_id is False:
            if required:
                raise DataError(f"{what} needs the controller that was in the loop during the experiment: choose "
                                "one in the controller field (it says '(none)')")
            return None
        if controller_id is None:
            controller_id = self.slots["current_controller"]
            if controller_id is None:
                if required:
                    raise DataError("no controller given and the current controller slot is empty; "
                                    "drop a controller on it or pass controller_id")
                return None
        return self._find_kind(controller_id, "controller", "the controller")

    def _add_estimate(self, est: Estimate, name: str | None, origin: str, require_stable: bool, what: str,
                      default_name: str | None = None) -> ModelItem:
        if not isinstance(est, Estimate):
            raise DataError(f"{what} returned {type(est).__name__}, not an Estimate")
        m = est.model
        if require_stable and not isinstance(m, control.FrequencyResponseData):
            from engines.lti import is_stable, poles

            if not is_stable(m):
                bad = np.max(np.abs(poles(m))) if m.dt else np.max(poles(m).real)
                raise DataError(f"{what} gave an unstable model (largest pole {'modulus' if m.dt else 'real part'} "
                                f"{bad:.4g}) and require_stable=True; the session is unchanged")
        item = ModelItem(est, name=name or _unique(self.models, default_name or est.method), origin=origin)
        self.add(item)
        return item

    @action
    def identify_closid(self, method: str, data_id: str | None = None,
                        controller_id: str | Literal[False] | None = None, name: str | None = None,
                        require_stable: bool = False, **options: Any) -> ModelItem:
        """Closed-loop identification with one CLOSID method; the model goes on the model board.

        Parameters
        ----------
        method : {"two_stage", "indirect", "tailor_made", "coprime", "dual_youla", "spectral"}
        data_id, controller_id : str, optional
            Default: the working data and the current controller slots. ``controller_id=False``
            means no controller (the panel's "(none)"): two-stage and spectral run without one,
            the other methods refuse.
        name : str, optional
        require_stable : bool
            Refuse (DataError, session unchanged) an unstable model.
        **options
            Passed to the engine, e.g. ``structure=ARX(2, 2, 1)`` (or its settings dict),
            ``nb=2, nf=2`` for tailor_made, ``auxiliary=``, and for the indirect method
            ``object="GS" | "S" | "T" | "CS"`` (which closed-loop transfer is identified, [DY]
            Prop. 3.1; multivariable data give a p x m state-space model).
        """
        if method not in CLOSID_METHODS:
            raise DataError(f"method must be one of {', '.join(map(repr, CLOSID_METHODS))}, got {method!r}")
        d = self._data_arg(data_id)
        c = self._controller_arg(controller_id, required=method not in ("two_stage", "spectral"),
                                 what=f"the {method.replace('_', '-')} method")
        from engines import closid
        opts = _structure_opt(options)
        if method in ("two_stage", "indirect", "coprime", "dual_youla") and "structure" not in opts:
            raise DataError(f"closid.{method} needs a model structure: structure=ARX(na, nb, nk) (or OE, ARMAX, "
                            "BJ, FIR, or their settings dict)")
        if method == "tailor_made" and not {"nb", "nf"} <= set(opts):
            raise DataError("closid.tailor_made needs the orders nb and nf of the plant model B/F")
        fn = getattr(closid, method)
        _engine_options(fn, opts, f"closid.{method}", passed=("data", "controller"))
        with self.transaction(f"closid.{method}"):
            if method in ("two_stage", "spectral"):
                # two-stage needs the controller only when both r1 and r2 are present
                est = self._engine(fn, d.data, controller=None if c is None else c.lti, **opts)
            else:
                assert c is not None  # required for these methods
                est = self._engine(fn, d.data, c.lti, **opts)
            with_c = f" with controller '{c.name}'" if c is not None else ""
            origin = f"estimated by closid.{method} from data '{d.name}'{with_c}"
            label = method.replace("_", "-") + (f" {structure_label(opts['structure'])}" if "structure" in opts else "")
            if method == "tailor_made":
                label += f" B/F({opts['nb']},{opts['nf']},{opts.get('nk', 1)})"
            item = self._add_estimate(est, name, origin, require_stable, f"closid.{method}",
                                      default_name=f"{label} on {d.name}")
            self._log(f"identify_closid {method} data='{d.name}'{with_c.replace(' with controller ', ' controller=')} "
                      f"options={_short(opts)} -> '{item.name}' ({item.id})")
        return item

    @action
    def identify_open_loop(self, structure: Structure | dict[str, Any], data_id: str | None = None,
                           name: str | None = None, require_stable: bool = False) -> ModelItem:
        """Open-loop estimate (ARX, FIR, ARMAX, OE, BJ of engines.estimate) from u to y."""
        from engines.estimate import structure_from_dict

        d = self._data_arg(data_id)
        if isinstance(structure, dict):
            structure = structure_from_dict(structure)
        if not hasattr(structure, "fit"):
            raise DataError(f"structure must be an estimator structure such as ARX(2, 2, 1), got {structure!r}")
        with self.transaction("identify_open_loop"):
            est = self._engine(structure.fit, d.data)
            origin = f"estimated by {est.method} (open loop) from data '{d.name}'"
            item = self._add_estimate(est, name, origin, require_stable, est.method,
                                      default_name=f"{structure_label(structure)} on {d.name}")
            self._log(f"identify_open_loop {_short(structure)} data='{d.name}' -> '{item.name}' ({item.id})")
        return item

    @action
    def fit_freqid(self, freq_id: str | None = None, na: int = 2, nb: int = 2, method: str = "ls",
                   name: str | None = None, require_stable: bool = False, description: str = "",
                   omega_range: tuple[float, float] | None = None, **options: Any) -> ModelItem:
        """FREQID curve fit of a frequency response (fit_ls or fit_max); model to the model board.

        ``name``, ``description`` and ``omega_range`` (the frequency range, rad/s, in which the
        model is evaluated) are what FREQID's model dialog asks before the model goes on the
        board ([FQ] §3.1); the range is kept on the model item (``ModelItem.omega_range``).
        For multivariable data the estimate's ``details`` also hold ``element_fit`` (the fit per
        element in percent, p x m, ``engines.mimo.element_fit``) and ``mcmillan`` (the model's
        McMillan degree), what the FREQID panel shows.
        """
        if method not in ("ls", "max"):
            raise DataError(f"method must be 'ls' or 'max', got {method!r}")
        if freq_id is None:
            freq_id = self.slots["working_frequency"]
            if freq_id is None:
                raise DataError("no frequency data given and none is selected; pass freq_id")
        f = self._find_kind(freq_id, "frequency", "the frequency data")
        from engines import freqid
        fn = freqid.fit_ls if method == "ls" else freqid.fit_max
        _engine_options(fn, {k: v for k, v in options.items() if k != "weight_id"}, f"freqid.fit_{method}",
                        passed=("data", "na", "nb"))
        with self.transaction(f"freqid.fit_{method}"):
            w = options.pop("weight_id", None)
            if w is not None:
                options["weight"] = self._find_kind(w, "frequency", "the weighting").data
            est = self._engine(_freqid_fit, fn, f.data, na, nb, **options)
            origin = f"estimated by freqid.fit_{method} from frequency data '{f.name}'"
            item = self._add_estimate(est, name, origin, require_stable, f"freqid.fit_{method}",
                                      default_name=f"freqid {'LS' if method == 'ls' else 'max'} {na}/{nb} on {f.name}")
            if omega_range is not None:
                item.set_range(omega_range)
            if description:
                item.description = _check_description(description)
            self._log(f"fit_freqid {method} data='{f.name}' na={na} nb={nb} options={_short(options)} "
                      f"omega_range={None if item.omega_range is None else [round(x, 6) for x in item.omega_range]} "
                      f"-> '{item.name}' ({item.id})")
        return item

    @action
    def fit_orttool(self, data_id: str | None = None, poles: ArrayLike | None = None, n: int | None = None,
                    name: str | None = None, require_stable: bool = False, **options: Any) -> ModelItem:
        """ORTTOOL fit with generalized orthonormal basis functions; model to the model board."""
        d = self._data_arg(data_id)
        if poles is None or n is None:
            raise DataError("fit_orttool needs the basis poles and the number of basis functions n")
        from engines import orttool
        _engine_options(orttool.fit, options, "orttool.fit", passed=("data", "poles", "n"))
        with self.transaction("orttool.fit"):
            est = self._engine(orttool.fit, d.data, poles, n, **options)
            origin = f"estimated by orttool.fit from data '{d.name}'"
            item = self._add_estimate(est, name, origin, require_stable, "orttool.fit",
                                      default_name=f"orttool n={n} on {d.name}")
            self._log(f"fit_orttool data='{d.name}' poles={_short(poles)} n={n} options={_short(options)} "
                      f"-> '{item.name}' ({item.id})")
        return item

    @action
    def frequency_response(self, item_id: str, omega: ArrayLike | None = None,
                           name: str | None = None) -> FrequencyItem:
        """Frequency response of a model or controller as a new frequency-data item."""
        it = self.find(item_id)
        if it.kind not in ("model", "controller"):
            raise DataError(f"'{it.name}' is a {it.kind} item; only models and controllers have a frequency response")
        sys = bio.to_control(it)
        from engines.lti import dt_of, freqresp

        from .items import _omega_grid

        with self.transaction("frequency_response"):
            if isinstance(sys, control.FrequencyResponseData):
                w = np.asarray(sys.omega, float)
                H = np.asarray(sys.frdata if hasattr(sys, "frdata") else sys.fresp)
            else:
                w = _omega_grid(sys, 300) if omega is None else np.asarray(omega, float)
                H = freqresp(sys, w)
            Ts = dt_of(sys) or None
            name = name or _unique(self.frequency, f"{it.name} (response)")
            fd = FreqData(w, H if H.shape[:2] != (1, 1) else H[0, 0], Ts=Ts, name=name)
            item = FrequencyItem(fd, origin=f"frequency response of {it.kind} '{it.name}' ({it.id})")
            self.add(item)
            self._log(f"frequency_response of '{it.name}' ({it.id}) -> '{item.name}' ({item.id})")
        return item

    # -- drag & drop -------------------------------------------------------------------------
    def tool_input(self, item_id: str, zone: str) -> str:
        """What a drop of ``item_id`` on a tool's zone means, as a message; changes nothing.

        A drop on a tool sets that tool's own input (the app's tool panel chooses the item); it
        never fills a slot, so no tool changes what the others use. DataError for an item the
        tool does not take.
        """
        it = self.find(item_id)
        if zone not in TOOL_INPUTS:
            raise DataError(f"zone must be one of {', '.join(map(repr, TOOL_INPUTS))}, got {zone!r}")
        tool, takes = TOOL_INPUTS[zone]
        if it.kind not in takes:
            hint = ("; convert a model with a drop on the frequency board first" if zone == "freqid" else "")
            raise DataError(f"{tool} takes {' or '.join(TOOL_KIND_WORDS[k] for k in takes)}, not a {it.kind} "
                            f"item{hint}")
        if zone == "evaluate" and it.kind in ("model", "frequency"):
            return f"{tool}: '{it.name}' added (overlaid on the views)"
        if zone == "experiment" and it.kind == "model":
            if item_id not in self.experiment_plants():
                raise DataError(f"the lab runs experiments on a discrete single-input single-output parametric "
                                f"model; '{it.name}' is not one")
            return f"{tool}: model '{it.name}' is the plant of the experiment now"
        return f"{tool}: {TOOL_KIND_WORDS[it.kind]} '{it.name}' is its input now"

    @action
    def drop(self, item_id: str, zone: str) -> str:
        """The one entry point for a drag & drop; returns a message for the status line.

        Zones: the slots ("working_data", "validation_data", "current_controller"), the tools
        ("closid", "freqid", "orttool", "robust", "experiment": put the item into the tool's input slot;
        the lab takes a model as the true plant and a controller for the loop),
        "evaluate" (add a model/controller to the evaluation selection; data become the validation
        data), "bin" (delete), or a
        board kind (copy onto that board; a model dropped on "frequency" gives its frequency
        response, a model on "controller" becomes a controller and vice versa).
        """
        it = self.find(item_id)
        if not isinstance(zone, str) or zone not in ZONES:
            raise DataError(f"zone must be one of {', '.join(map(repr, ZONES))}, got {zone!r}")
        k = it.kind
        if zone in SLOTS:
            if SLOTS[zone] != k:
                raise DataError(f"a {k} item cannot go into the {zone.replace('_', ' ')} slot "
                                f"(it takes {SLOTS[zone]} items)")
            self.set_slot(zone, item_id)
            return f"'{it.name}' is now the {zone.replace('_', ' ')}"
        if zone in TOOL_INPUTS:
            msg = self.tool_input(item_id, zone)
            if zone == "evaluate" and k in ("model", "frequency"):
                board = self.boards[k]   # the views overlay the selected models and frequency data
                if item_id not in board.selected:
                    board.select(item_id, add=True)
            return msg
        if zone == "bin":
            self.delete(item_id)
            return f"'{it.name}' deleted"
        # a board
        if zone == k:
            new = self.copy(item_id)
            return f"copied to '{new.name}'"
        if k == "model" and zone == "frequency":
            new = self.frequency_response(item_id)
            return f"frequency response '{new.name}' made"
        if k == "model" and zone == "controller":
            assert isinstance(it, ModelItem)  # the kind says so
            m = it.model
            with self.transaction("model to controller"):
                new = ControllerItem(m, name=f"{it.name} (controller)", origin=f"copied from model '{it.name}' ({it.id})")
                self.add(new)
            return f"'{new.name}' added to the controllers"
        if k == "controller" and zone == "model":
            assert isinstance(it, ControllerItem)  # the kind says so
            with self.transaction("controller to model"):
                new = ModelItem(Estimate(model=it.lti, method="copied"), name=f"{it.name} (model)",
                                origin=f"copied from controller '{it.name}' ({it.id})")
                self.add(new)
            return f"'{new.name}' added to the models"
        if k == "controller" and zone == "frequency":
            new = self.frequency_response(item_id)
            return f"frequency response '{new.name}' made"
        raise DataError(f"a {k} item cannot be dropped on the {zone} board")

    # -- files -------------------------------------------------------------------------------
    def to_state(self, public: bool = False) -> State:
        """(JSON-able dict, dict of arrays) describing the whole session.

        ``public``: the form that may leave the server (the file a browser downloads): hidden
        plants are listed by id and name, their models withheld.
        """
        packer = Packer(prefix="a")
        items = [it.to_state(packer) for it in self.items()]
        doc = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "items": items,
            "boards": {k: {"order": [it.id for it in b.items], "selected": list(b.selected)}
                       for k, b in self.boards.items()},
            "slots": dict(self.slots),
            "log": list(self.log),
            "journal": encode_journal(self, Packer(packer.arrays, prefix="j")),
        }
        if self.name:  # only when named: files of unnamed sessions stay as they were
            doc["name"] = self.name
        if self.tool_choices:  # likewise only when there are some
            doc["tool_choices"] = dict(sorted(self.tool_choices.items()))
        if self.hidden_plants:
            hp = Packer(packer.arrays, prefix="h")
            doc["hidden_plants"] = [_encode_hidden(p, hp, public) for p in self.hidden_plants.values()]
        return doc, packer.arrays

    @classmethod
    def from_state(cls, doc: dict[str, Any], arrays: Mapping[str, np.ndarray]) -> Self:
        if not isinstance(doc, dict):
            raise DataError("session file is damaged: session.json is not an object")
        fmt = doc.get("format")
        if fmt != FORMAT_NAME:
            raise DataError(f"not an identboard session file (format {fmt!r}, expected {FORMAT_NAME!r})")
        ver = doc.get("version")
        if not isinstance(ver, int) or isinstance(ver, bool):
            raise DataError(f"session file has no valid format version (got {ver!r})")
        if ver > FORMAT_VERSION:
            raise DataError(f"session file has format version {ver}, written by a newer identboard; "
                            f"this one reads versions {OLDEST_READABLE} to {FORMAT_VERSION} — please upgrade")
        if ver < OLDEST_READABLE:
            raise DataError(f"session file has format version {ver}, which is older than the oldest version this "
                            f"identboard reads ({OLDEST_READABLE}); it cannot be loaded")
        unp = Unpacker(arrays)
        s = cls()
        try:
            byid = {}
            for st in doc["items"]:
                it = item_from_state(st, unp)
                if it.id in byid:
                    raise DataError(f"session file is damaged: item id {it.id!r} appears twice")
                byid[it.id] = it
            for k in KINDS:
                b = doc["boards"][k]
                for iid in b["order"]:
                    if iid not in byid or byid[iid].kind != k:
                        raise DataError(f"session file is damaged: board {k!r} lists unknown item {iid!r}")
                    s.boards[k].items.append(byid[iid])
                sel = [i for i in b.get("selected", []) if i in s.boards[k]]
                s.boards[k].selected = sel
            for k in SLOTS:
                v = doc.get("slots", {}).get(k)
                if v is not None and (v not in byid or byid[v].kind != SLOTS[k]):
                    raise DataError(f"session file is damaged: slot {k!r} holds unknown item {v!r}")
                s.slots[k] = v
            log = doc.get("log", [])
            if not isinstance(log, list) or not all(isinstance(x, str) for x in log):
                raise DataError("session file is damaged: the log is not a list of lines")
            s.log = list(log)
            s.name = _check_session_name(doc.get("name", ""), what="session file is damaged: the session name")
            choices = doc.get("tool_choices", {})
            if not isinstance(choices, dict) or not all(isinstance(k, str) and isinstance(v, str)
                                                        for k, v in choices.items()):
                raise DataError("session file is damaged: tool_choices is not an object of item ids")
            # a choice of an item deleted since is dropped, not an error
            s.tool_choices = {k: v for k, v in choices.items() if v in byid}
            decode_journal(doc.get("journal"), unp, s)
            for st in doc.get("hidden_plants", []):
                p = _decode_hidden(st, unp)
                if p is not None:
                    s.hidden_plants[p.id] = p
        except (KeyError, TypeError, AttributeError, IndexError, ValueError) as exc:
            if isinstance(exc, DataError):
                raise
            # a well-formed zip with a tampered session.json: wrong types anywhere in the tree
            raise DataError(f"session file is damaged ({type(exc).__name__}: {exc})") from None
        return s

    def to_bytes(self, public: bool = False) -> bytes:
        """The session file (.idb) as bytes; identical sessions give identical bytes.

        ``public``: the file for a browser's download, hidden plants' models withheld (:meth:`to_state`).
        """
        return _state_bytes(self.to_state(public=public))

    @classmethod
    def from_bytes(cls, data: bytes, name: str = "session file") -> Self:
        return cls.from_state(*_decode_idb(data, name))

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Save the session to ``path`` (an .idb file), atomically.

        The file is written to a temporary file in the same directory, flushed to disk and renamed
        over ``path``, so a crash or kill at any moment leaves either the old or the new file.
        """
        path = Path(path)
        data = self.to_bytes()
        _atomic_write(path, data)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Self:
        """Load a session saved with :meth:`save` (DataError for a bad or unreadable file)."""
        path = Path(path)
        if not path.is_file():
            raise DataError(f"session file {str(path)!r} does not exist")
        size = path.stat().st_size
        if size > MAX_SESSION_BYTES:
            raise DataError(f"session file {path.name!r} has {size} bytes; files over {MAX_SESSION_BYTES} bytes are refused")
        return cls.from_bytes(path.read_bytes(), name=f"session file {path.name!r}")

    def enable_autosave(self, directory: str | os.PathLike[str]) -> None:
        """Save the session to ``directory``/session.idb now, and after every change in the background.

        The first save is synchronous. Later ones are written by :class:`boards.autosave.Autosaver`:
        atomically, at most one in flight, coalesced; :meth:`flush_autosave` waits for them.
        Selection changes are not written (they are not session changes).
        """
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        self.disable_autosave()
        for stale in d.glob(f".{AUTOSAVE_NAME}.*.tmp"):  # left by a killed writer
            with contextlib.suppress(OSError):
                stale.unlink()
        self.save(d / AUTOSAVE_NAME)
        self.autosave_dir = str(d)
        self._autosaver = Autosaver(d / AUTOSAVE_NAME, serialize=_state_bytes)

    def disable_autosave(self, flush: bool = True) -> None:
        """Stop autosaving; with ``flush`` (default) the changes made so far are written first."""
        saver, self._autosaver, self.autosave_dir = self._autosaver, None, None
        if saver is not None:
            if flush:
                saver.flush()
            saver.stop()

    @classmethod
    def restore(cls, directory: str | os.PathLike[str]) -> Self:
        """The session autosaved in ``directory``, or a new empty session if there is none."""
        p = Path(directory) / AUTOSAVE_NAME
        return cls.load(p) if p.is_file() else cls()

    @classmethod
    def demo(cls) -> Session:
        """The demo session: ``assets/demo.idb`` if present, else built (see boards.demo).

        Every new tab of the app starts from it: the file is decoded once (while it is unchanged)
        and each session gets its own copy of the document and the arrays (reading the arrays was
        5 of the 7 ms a demo session took, ~8 % of the web process's CPU for a tab's connect).
        """
        p = Path(__file__).resolve().parent.parent / "assets" / "demo.idb"
        if p.is_file():
            st = p.stat()
            doc, arrays = _decoded_session_file(str(p), st.st_mtime_ns, st.st_size)
            return cls.from_state(copy.deepcopy(doc), {k: v.copy() for k, v in arrays.items()})
        from .demo import build_demo

        return build_demo()

    # -- script ----------------------------------------------------------------------------------
    def start_journal(self) -> None:
        """Forget the recorded actions: the items now on the boards are the base of :meth:`to_script`."""
        self.journal = []
        self._journal_base = None
        self._journal_slots = None

    @overload
    def to_script(self, path: None = None) -> str: ...
    @overload
    def to_script(self, path: str | Path) -> list[Path]: ...

    def to_script(self, path: str | Path | None = None) -> str | list[Path]:
        """The session as a Python script that replays it (see :mod:`boards.script`).

        Without ``path`` the script text is returned, with the session's arrays embedded. With
        ``path`` the script is written there (and, when the arrays are large, ``path`` with suffix
        ``.npz`` beside it); the list of written paths is returned.

        Examples
        --------
        >>> import numpy as np
        >>> from engines.data import TimeData
        >>> from engines.estimate import ARX
        >>> s = Session()
        >>> d = s.add(DataItem(TimeData(np.arange(40.0) % 7, np.arange(40.0) % 5, name="d")))
        >>> m = s.identify_open_loop(ARX(1, 1, 1))
        >>> print([ln for ln in s.to_script().splitlines() if ln.startswith("m1")][0])
        m1 = s.identify_open_loop(ARX(na=1, nb=1, nk=1))
        """
        from .script import to_script, write_script

        if path is None:
            return to_script(self)[0]
        return write_script(self, path)

    @overload
    def report(self, path: None = None, title: str | None = None) -> str: ...
    @overload
    def report(self, path: str | Path, title: str | None = None) -> list[Path]: ...

    def report(self, path: str | Path | None = None, title: str | None = None) -> str | list[Path]:
        """The session as one self-contained HTML report (see :mod:`boards.report`).

        Without ``path`` the HTML text is returned (the script's arrays embedded in its appendix);
        with ``path`` it is written there (and the arrays, when large, to ``path`` with suffix
        ``.npz``); the list of written paths is returned. It changes nothing in the session.

        Examples
        --------
        >>> s = Session.demo()
        >>> "Table of contents" in s.report()
        True
        """
        from .report import report_html, write_report

        if path is None:
            return report_html(self, title=title)[0]
        return write_report(self, path, title=title)

    # -- comparison --------------------------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Session):
            return NotImplemented
        da, aa = self.to_state()
        db, ab = other.to_state()
        return da == db and _arrays_equal(aa, ab)

    __hash__ = object.__hash__

    def __repr__(self) -> str:
        return "Session(" + ", ".join(f"{k}: {len(b)}" for k, b in self.boards.items()) + ")"

    def _repr_html_(self) -> str:
        """The session in Jupyter: each board's items (icon, name, kind, the slots they fill) and
        the slots. Hidden plants are not shown (they are the exercise's secret)."""
        slot_of: dict[str, list[str]] = {}
        for slot, item_id in self.slots.items():
            if item_id is not None:
                slot_of.setdefault(item_id, []).append(slot.replace("_", " "))
        parts: list[Any] = []
        for kind, board in self.boards.items():
            rows = [(_thumbnail(it), it.name, _kind_word(it), ", ".join(slot_of.get(it.id, [])))
                    for it in board.items[:dsp.MAX_ROWS]]
            parts.append(dsp.HTML(f"<div>{dsp.esc(kind)} board: {len(board)} item{'s' * (len(board) != 1)}</div>"))
            if rows:
                parts.append(dsp.table(rows, ("", "name", "kind", "slot"), more=len(board) - len(rows)))
        names = {it.id: it.name for it in self.items()}
        parts.append(dsp.details("slots", dsp.kv_table(
            (slot.replace("_", " "), "—" if i is None else names.get(i, i)) for slot, i in self.slots.items())))
        return dsp.block(f"Session {self.name}".rstrip(), *parts)


# ============================================================================================
# helpers
# ============================================================================================
#: size (pixels) of the icons in a session's rich display (the desk's 128 x 96, scaled by 3/8)
THUMBNAIL = (48, 36)


def _freqid_fit(fn: Callable[..., Estimate], data: FreqData, na: int, nb: int, **options: Any) -> Estimate:
    """The engine part of :meth:`Session.fit_freqid` (one call, so that a worker runs all of it)."""
    est = fn(data, na, nb, **options).complete()   # the covariance in the action, not on a later view
    if data.shape != (1, 1):   # multivariable: the fit per element and the McMillan degree
        from engines.mimo import element_fit

        r = element_fit(data, est.model)
        est.details = dict(est.details or {}, element_fit=r.fit, mcmillan=int(r.mcmillan))
    return est


def _thumbnail(item: Item) -> dsp.HTML:
    """The item's icon, downscaled to :data:`THUMBNAIL`, as an ``<img>`` (base64 PNG)."""
    img = Image.fromarray(np.asarray(item.icon_rgb(), dtype=np.uint8), "RGB").resize(THUMBNAIL, Image.Resampling.LANCZOS)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return dsp.image(buf.getvalue(), *THUMBNAIL, alt=item.name)


def _kind_word(item: Item) -> str:
    if isinstance(item, FrequencyItem) and item.is_weight:
        return "weighting"
    return TOOL_KIND_WORDS.get(item.kind, item.kind)



def _decode_idb(data: bytes, name: str) -> tuple[Any, dict[str, np.ndarray]]:
    """(session.json's document, the arrays) of a session file's bytes, checked: sizes, the
    archive's members, damage (DataError naming ``name``). A document of an unreadable format
    version comes with no arrays: :meth:`Session.from_state` refuses it before they are read."""
    if len(data) > MAX_SESSION_BYTES:
        raise DataError(f"{name} has {len(data)} bytes; session files over {MAX_SESSION_BYTES} bytes are refused")
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except (zipfile.BadZipFile, ValueError) as exc:
        raise DataError(f"{name} is not an identboard session (not a zip archive: {exc})") from None
    with zf:
        names = set(zf.namelist())
        if "session.json" not in names or "arrays.npz" not in names:
            raise DataError(f"{name} is not an identboard session (session.json or arrays.npz is missing)")
        ij, ia = zf.getinfo("session.json"), zf.getinfo("arrays.npz")
        if ij.file_size > MAX_JSON_BYTES:
            raise DataError(f"{name}: session.json has {ij.file_size} bytes; at most {MAX_JSON_BYTES} are accepted")
        if ia.file_size > MAX_SESSION_BYTES:
            raise DataError(f"{name}: arrays.npz has {ia.file_size} bytes; at most {MAX_SESSION_BYTES} are accepted")
        try:
            doc = json.loads(zf.read("session.json").decode("utf-8"))
            araw = zf.read("arrays.npz")
        except (zipfile.BadZipFile, UnicodeDecodeError, json.JSONDecodeError, OSError, EOFError,
                zlib.error, RecursionError, ValueError) as exc:
            raise DataError(f"{name} is damaged ({type(exc).__name__}: {exc})") from None
    if isinstance(doc, dict) and doc.get("format") == FORMAT_NAME and isinstance(doc.get("version"), int) \
            and not OLDEST_READABLE <= doc["version"] <= FORMAT_VERSION:
        return doc, {}  # from_state raises the version message before reading arrays
    return doc, read_npz(araw, what=f"{name} (arrays.npz)")


@functools.lru_cache(maxsize=2)
def _decoded_session_file(path: str, mtime_ns: int, size: int) -> tuple[Any, dict[str, np.ndarray]]:
    """:func:`_decode_idb` of a session file, once per version of the file (``mtime_ns`` and
    ``size`` are in the key), the arrays read-only: :meth:`Session.demo`'s shared template (each
    session gets copies)."""
    doc, arrays = _decode_idb(Path(path).read_bytes(), name=f"session file {Path(path).name!r}")
    for a in arrays.values():
        a.flags.writeable = False
    return doc, arrays


def _state_bytes(state: State) -> bytes:
    """The .idb bytes of a session state ``(doc, arrays)`` (see :meth:`Session.to_state`)."""
    doc, arrays = state
    text = json.dumps(doc, indent=1, ensure_ascii=False, allow_nan=False).encode()
    abuf = io.BytesIO()
    write_npz(abuf, arrays)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        # JSON compresses well; the arrays (mostly noisy floats) hardly do, and deflating them
        # would make every autosave of a large session slow, so they are stored as they are
        for nm, payload, how in (("session.json", text, zipfile.ZIP_DEFLATED),
                                 ("arrays.npz", abuf.getvalue(), zipfile.ZIP_STORED)):
            info = zipfile.ZipInfo(nm, date_time=DETERMINISTIC_DATE)
            info.compress_type = how
            zf.writestr(info, payload)
    return out.getvalue()


def _encode_hidden(p: HiddenPlant, packer: Packer, public: bool) -> dict[str, Any]:
    out: dict[str, Any] = {"id": p.id, "name": p.name, "hidden": True}
    if public:
        out["withheld"] = True
        return out
    from .store import encode_lti

    out["model"] = encode_lti(p.model, packer.put)
    out["noise_std"] = p.noise_std
    out["noise_model"] = None if p.noise_model is None else encode_lti(p.noise_model, packer.put)
    return out


def _decode_hidden(st: Any, unp: Unpacker) -> HiddenPlant | None:
    """A hidden plant of a session file; None for one whose model was withheld (a downloaded file)."""
    from .store import decode_lti

    if not isinstance(st, dict) or st.get("hidden") is not True or not isinstance(st.get("id"), str):
        raise DataError("session file is damaged: a hidden plant entry has no id or no hidden flag")
    if st.get("withheld"):
        return None
    H = st.get("noise_model")
    return HiddenPlant(st["id"], str(st["name"]), decode_lti(st["model"], unp.get), float(st.get("noise_std", 0.0)),
                       None if H is None else decode_lti(H, unp.get))


def _guess_kind(data, fname, ext):
    if ext in bio._TEXT_EXT:
        header, meta = _sniff_header(bio._text(data, fname))
        if meta.get("kind") in KINDS:
            return meta["kind"]
        if header is None:
            return "model"  # a bare matrix ([num; den] etc.): parsed by load_lti
        low = {h.strip().lower().split("(")[0].strip() for h in header}
        if low & {"omega", "w", "frequency", "freq", "hz", "f", "f_hz", "freq_hz", "frequency_hz"}:
            return "frequency"
        return "data"
    if ext in ("mat", "npz"):
        var = bio.read_variables(data, fname, ext)
        kind = var.get("kind")
        if isinstance(kind, str) and kind in KINDS:
            return kind
        if "u" in var and "y" in var:
            return "data"
        names = set(var)
        if names & {"omega", "w", "freq", "frequency"}:
            return "frequency"
        for v in var.values():
            M = np.asarray(v) if not isinstance(v, str) else None
            if M is not None and M.ndim == 2 and M.shape[0] >= 2 and M.shape[1] >= 2 and M.dtype.kind in "fc" \
                    and np.isinf(M[-1, -1].real) and M[-1, -1].real > 0:
                return "frequency"
        return "model"
    raise DataError(f"file {fname!r}: unknown file type .{ext}; use .csv, .txt, .npz or .mat")


def _sniff_header(text):
    """(header fields or None, metadata) from the first lines of a text table, without parsing it all."""
    meta = {}
    for ln in text.splitlines():
        st = ln.strip()
        if not st:
            continue
        if st.startswith("#") or st.startswith("%"):
            m = bio._META.match(st.replace("%", "#", 1))
            if m:
                meta[m.group(1).lower()] = m.group(2)
            continue
        st = st.replace("[", " ").replace("]", " ")
        delim = "," if "," in st else (";" if ";" in st else ("\t" if "\t" in st else None))
        fields = [f.strip().strip('"').strip("'") for f in (st.split(delim) if delim else st.split())]
        return (fields if any(bio._not_number(f) for f in fields if f) else None), meta
    return None, meta


def _load_lti_or_rst(data, fname, ext, **options):
    if ext in ("mat", "npz"):
        var = bio.read_variables(data, fname, ext)
        if all(k in var for k in ("R", "S", "T")) and not options.get("form"):
            Ts = options.get("Ts")
            if Ts is None:
                for key in ("Ts", "ts", "dt"):
                    if key in var and not isinstance(var[key], str):
                        Ts = bio._scalar(fname, key, var[key])
                        break
            return bio.load_rst(data, filename=fname, Ts=Ts), Ts
    sys = bio.load_lti(data, filename=fname, **options)
    return sys, None


MAX_NAME = 200


def _check_session_name(name, what="the session name"):
    if not isinstance(name, str) or len(name.strip()) > MAX_NAME or "\n" in name:
        raise DataError(f"{what} must be one line of text of at most {MAX_NAME} characters, got {_short(name)}")
    return name.strip()


def _check_description(text):
    if not isinstance(text, str) or len(text) > 10_000:
        raise DataError("the description must be a string of at most 10000 characters")
    return text


def _is_theta(data, fname, ext, options):
    """A THETA matrix: asked for (form='theta'), a .mat/.npz variable named theta, or '# form = theta'."""
    if options.get("form") == "theta":
        return True
    if options.get("form"):
        return False
    if ext in ("mat", "npz"):
        return any(k in bio.read_variables(data, fname, ext) for k in btheta.THETA_VARIABLES)
    if ext in bio._TEXT_EXT:
        return _sniff_header(bio._text(data, fname))[1].get("form", "").strip().lower() == "theta"
    return False


def _is_rst_obj(obj):
    from .store import _is_rst

    return _is_rst(obj)


def _engine_options(fn: Callable[..., Any], options: Mapping[str, Any], what: str,
                    passed: tuple[str, ...] = ()) -> None:
    """Refuse (DataError) options that the engine function ``fn`` does not take.

    An unknown keyword is bad input to the action, not a bug: without this check it would reach
    the engine as a TypeError. ``passed`` are the parameters the action itself fills in.
    """
    import inspect

    params = inspect.signature(fn).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    takes = [k for k, p in params.items() if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
             and k not in passed]
    unknown = [k for k in options if k not in takes]
    if unknown:
        raise DataError(f"{what} has no option {', '.join(map(repr, unknown))}; it takes "
                        f"{', '.join(takes) or 'no options'}")


def _structure_opt(options):
    opts = dict(options)
    s = opts.get("structure")
    if isinstance(s, dict):
        from engines.estimate import structure_from_dict

        opts["structure"] = structure_from_dict(s)
    return opts


