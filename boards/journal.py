"""The session's journal: every action, with its arguments, in the order it happened.

Each public :class:`~boards.session.Session` method that changes the session is decorated with
:func:`action`. A call that succeeds appends one :class:`Entry` (the method's name, its
arguments as given — item ids, structures, arrays, file contents — and the ids of the items it
created); a call that fails (any exception, rolled back by the session's transaction) leaves no
entry. A method that only computes something from the session (a residual test, the bands of a
model) is marked :func:`analysis` instead: it is not an action and leaves no trace. Actions
called from inside another action are not recorded: replaying the outer one does
them again. The journal is what :meth:`Session.to_script` turns into a Python script
(:mod:`boards.script`), and it is kept in session files.

The items that were on the boards before the first recorded action (the demo's, or those of a
session file without a journal) are the journal's *base*: their names, colours and descriptions
at that moment, and — for the ones deleted since — the whole item, so that a script can rebuild
them and replay the actions done on them, then the delete.
"""
from __future__ import annotations

import dataclasses
import functools
import inspect
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, TypeVar, cast

import numpy as np

from engines.data import DataError

if TYPE_CHECKING:  # annotations only
    from .items import Item
    from .session import Session
    from .store import Packer, Unpacker

_F = TypeVar("_F", bound=Callable[..., Any])

__all__ = ["Entry", "ItemArg", "ResultRef", "action", "analysis", "record_base", "encode_journal",
           "decode_journal"]

#: arguments that say how to run, not what to compute (a script replays without them)
_NOT_RECORDED = ("progress", "executor")
#: how many recent action results an argument can refer to (``ResultRef``)
_RESULTS_KEPT = 64


@dataclasses.dataclass
class Entry:
    """One recorded action: ``op(*args, **kwargs)`` created the items ``created`` (ids).

    ``unstorable`` names an argument that could not be kept in a session file (the script then
    says so instead of replaying a different call)."""

    op: str
    args: list[Any]
    kwargs: dict[str, Any]
    created: list[str]
    unstorable: str = ""
    returns_created: bool = False
    created_kinds: list[str] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class ItemArg:
    """An item as it was when an action took it (or when the journal began): the item object and
    its name, colour and description at that moment (they may change later)."""

    item: Item
    name: str
    color: str
    description: str

    @classmethod
    def of(cls, item: Item) -> ItemArg:
        return cls(item, item.name, item.color, item.description)

    def as_it_was(self) -> Item:
        """A copy of the item with the name, colour and description of that moment (same id)."""
        import copy

        it = copy.copy(self.item)
        it.name, it.description = self.name, self.description
        it.color = self.color
        return it


#: (args, kwargs) of an action call
_Args = tuple[tuple[Any, ...], dict[str, Any]]


def _import_file_args(args: tuple[Any, ...], kwargs: dict[str, Any]) -> _Args:
    """import_file: a path is recorded as its bytes (the file may be gone when the script runs)."""
    src = args[0] if args else kwargs.get("path_or_bytes")
    rest = dict(kwargs)
    rest.pop("path_or_bytes", None)
    if isinstance(src, (str, Path)) or hasattr(src, "read"):
        from .io import _read_source

        data, fname, _ext = _read_source(src, rest.get("filename"))  # its DataError for a bad path
        rest["filename"] = rest.get("filename") or Path(fname).name
        src = data
    if not isinstance(src, (bytes, bytearray)):
        return tuple(args), dict(kwargs)  # import_file refuses it with its own message
    return (bytes(src), *args[1:]), rest


_PREPARE: dict[str, Callable[[tuple[Any, ...], dict[str, Any]], _Args]] = {"import_file": _import_file_args}


def _hidden_plant_entry(session: Session, entry: Entry, created: list[Item]) -> Entry | None:
    """add_hidden_plant is not recorded: its argument is the model that must not leave the server."""
    return None


def _experiment_entry(session: Session, entry: Entry, created: list[Item]) -> Entry | None:
    """An experiment on a hidden plant is recorded as the data it made (a script adds them)."""
    if entry.kwargs.get("plant") in getattr(session, "hidden_plants", {}) and len(created) == 1:
        return Entry("add", [ItemArg.of(created[0])], {}, [created[0].id], "", True, [created[0].kind])
    return entry


#: how some actions are recorded: (session, entry, created items) -> the entry to keep, or None
_RECORD: dict[str, Callable[[Session, Entry, list[Item]], Entry | None]] = {
    "add_hidden_plant": _hidden_plant_entry, "run_experiment": _experiment_entry}


@dataclasses.dataclass(frozen=True)
class ResultRef:
    """An argument that is the result of an earlier action (journal entry ``index``), e.g. the Scan
    that ``keep_candidate`` takes from ``scan_orders``; a script binds that result to a name."""

    index: int


def record_base(session: Session) -> None:
    """Remember the items now on the boards as the journal's base (if no base is kept yet)."""
    if session._journal_base is None:
        session._journal_base = [ItemArg.of(it) for it in session.items()]
        session._journal_slots = dict(session.slots)


def _capture(v, results=()):
    """Items in the arguments become ItemArgs (their state at this moment), results of earlier
    actions ResultRefs."""
    from .items import Item

    for index, r in results:
        if v is r:
            return ResultRef(index)
    if isinstance(v, Item):
        return ItemArg.of(v)
    if isinstance(v, list):
        return [_capture(x, results) for x in v]
    if isinstance(v, tuple):
        return tuple(_capture(x, results) for x in v)
    if isinstance(v, dict):
        return {k: _capture(x, results) for k, x in v.items()}
    return v


# -- in session files ------------------------------------------------------------------------------
def _enc(v, packer, live):
    if isinstance(v, ItemArg):
        st = None if v.item.id in live else v.item.to_state(packer)
        return {"__itemarg__": {"id": v.item.id, "name": v.name, "color": v.color,
                                "description": v.description, "state": st}}
    if isinstance(v, (bytes, bytearray)):
        return {"__bytes__": packer.put(np.frombuffer(bytes(v), dtype=np.uint8))}
    if isinstance(v, ResultRef):
        return {"__result__": int(v.index)}
    if isinstance(v, range):
        return {"__range__": [v.start, v.stop, v.step]}
    if isinstance(v, list):
        return [_enc(x, packer, live) for x in v]
    if isinstance(v, tuple):
        return {"__tuple__": [_enc(x, packer, live) for x in v]}
    if isinstance(v, dict) and all(isinstance(k, str) for k in v):
        return {"__dict__": {k: _enc(x, packer, live) for k, x in v.items()}}
    return packer.value(v)


def encode_journal(session: Session, packer: Packer) -> dict[str, Any]:
    """JSON-able journal (arrays into ``packer``); items still on a board are stored by id."""
    from .store import _Unstorable

    live = {it.id for it in session.items()}
    entries = []
    for e in session.journal:
        try:
            entries.append({"op": e.op, "args": _enc(list(e.args), packer, live),
                            "kwargs": _enc(dict(e.kwargs), packer, live), "created": list(e.created),
                            "returns_created": e.returns_created, "kinds": list(e.created_kinds)})
        except (_Unstorable, DataError) as exc:
            entries.append({"op": e.op, "args": [], "kwargs": {"__dict__": {}}, "created": list(e.created),
                            "unstorable": str(exc) or "an argument", "kinds": list(e.created_kinds)})
    base = None if session._journal_base is None else [_enc(b, packer, live) for b in session._journal_base]
    return {"base": base, "slots": session._journal_slots, "entries": entries}


def _dec(v, unp, byid):
    from .items import item_from_state

    if isinstance(v, list):
        return [_dec(x, unp, byid) for x in v]
    if isinstance(v, dict) and len(v) == 1:
        (tag, x), = v.items()
        if tag == "__itemarg__":
            item = item_from_state(x["state"], unp) if x.get("state") is not None else byid.get(x.get("id"))
            if item is None:
                raise DataError(f"session file is damaged: the journal names unknown item {x.get('id')!r}")
            return ItemArg(item, str(x["name"]), str(x["color"]), str(x["description"]))
        if tag == "__bytes__":
            return np.asarray(unp.get(x), dtype=np.uint8).tobytes()
        if tag == "__result__":
            return ResultRef(int(x))
        if tag == "__range__":
            return range(*(int(k) for k in x))
        if tag == "__tuple__":
            return tuple(_dec(e, unp, byid) for e in x)
        if tag == "__dict__":
            return {k: _dec(e, unp, byid) for k, e in x.items()}
    return unp.value(v)


def decode_journal(doc: Any, unp: Unpacker, session: Session) -> None:
    """Restore ``session.journal`` and its base from :func:`encode_journal` output (or None)."""
    if doc is None:
        return
    if not isinstance(doc, dict):
        raise DataError("session file is damaged: the journal is not an object")
    byid = {it.id: it for it in session.items()}
    try:
        base = doc.get("base")
        session._journal_base = None if base is None else [_dec(b, unp, byid) for b in base]
        slots = doc.get("slots")
        session._journal_slots = None if slots is None else {str(k): (None if v is None else str(v))
                                                             for k, v in slots.items()}
        session.journal = [Entry(str(e["op"]), list(_dec(e["args"], unp, byid)), dict(_dec(e["kwargs"], unp, byid)),
                                 [str(i) for i in e["created"]], str(e.get("unstorable", "")),
                                 bool(e.get("returns_created", False)), [str(k) for k in e.get("kinds", [])])
                           for e in doc.get("entries", [])]
    except (KeyError, TypeError, AttributeError, ValueError) as exc:
        if isinstance(exc, DataError):
            raise
        raise DataError(f"session file is damaged: the journal cannot be read ({type(exc).__name__}: {exc})") from None


def action(fn: _F) -> _F:
    """Record a successful call of the session method ``fn`` in ``session.journal``.

    The callable arguments (a ``progress`` callback) are not recorded; ``session.last_created``
    holds the items the call created (a script binds them to names).
    """
    sig = inspect.signature(fn)
    prepare = _PREPARE.get(fn.__name__)
    record = _RECORD.get(fn.__name__)

    @functools.wraps(fn)
    def wrapper(self: Session, *args: Any, **kwargs: Any) -> Any:
        if self._journal_depth:
            return fn(self, *args, **kwargs)
        if prepare is not None:
            args, kwargs = prepare(args, kwargs)
        before = {it.id for it in self.items()}
        # the state before the action, for undo (boards.undo): pushed only if the action succeeds
        undo_before = self._undo_capture() if hasattr(self, "_undo_capture") else None
        # one transaction around the call and its entry: the change is notified (and autosaved)
        # with the entry in the journal, and a failed call leaves neither
        with self.transaction(fn.__name__):
            record_base(self)
            self._journal_depth += 1
            try:
                result = fn(self, *args, **kwargs)
            finally:
                self._journal_depth -= 1
            created = [it for it in self.items() if it.id not in before]
            made = _entry(sig, self, fn.__name__, args, kwargs, result, created)
            entry = made if record is None else record(self, made, created)
            if entry is not None:
                self.journal.append(entry)
            self._pending = True
        self.last_created = created
        if undo_before is not None:
            self._undo_push(fn.__name__, undo_before)
        if record is None and result is not None and not (created and getattr(result, "id", None) == created[0].id):
            self._journal_results = (self._journal_results + [(len(self.journal) - 1, result)])[-_RESULTS_KEPT:]
        return result

    wrapper.__journaled__ = True  # type: ignore[attr-defined]  # the mark boards.script and the tests look for
    # the wrapper passes its arguments through: the method keeps its signature for the type checker
    return cast(_F, wrapper)


def analysis(fn: _F) -> _F:
    """Mark the session method ``fn`` as a read-only analysis (the opposite of :func:`action`).

    An analysis computes a result from items of the session and changes nothing: no journal
    entry (a script need not replay it), no log line, no autosave request, no undo step, no
    change notification. The evaluation views call analyses on every redraw; were they actions,
    every redraw would grow the journal and the exported script. ``fn`` checks its arguments
    like any action (a ``DataError`` for bad input) and must not change the session.
    """
    fn.__analysis__ = True  # type: ignore[attr-defined]  # the mark boards.script and the tests look for
    return fn


def _entry(sig, session, op, args, kwargs, result, created):
    bound = sig.bind(session, *args, **kwargs)
    pos, kw = [], {}
    for name, p in sig.parameters.items():
        if name == "self" or name not in bound.arguments:
            continue
        v = bound.arguments[name]
        if p.kind is inspect.Parameter.VAR_KEYWORD:
            kw.update({k: x for k, x in v.items() if not callable(x) and k not in _NOT_RECORDED})
        elif p.kind is inspect.Parameter.VAR_POSITIONAL:
            pos.extend(v)
        elif not callable(v) and name not in _NOT_RECORDED:
            kw[name] = v
    returns = bool(created) and getattr(result, "id", None) == created[0].id
    res = getattr(session, "_journal_results", [])
    return Entry(op, _capture(pos, res), _capture(kw, res), [it.id for it in created], "", returns,
                 [it.kind for it in created])
