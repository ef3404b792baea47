"""Board: an ordered collection of items of one kind, with a selection."""
from __future__ import annotations

from engines.data import DataError

from .items import KINDS, Item
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # annotations only
    from .journal import Entry, ItemArg
    from .session import Session

__all__ = ["Board"]


class Board:
    """Ordered items of one kind (data, frequency, controller or model) and their selection.

    Parameters
    ----------
    kind : {"data", "frequency", "controller", "model"}
    on_change : callable, optional
        Called as ``on_change(board, message)`` after every change (the session uses it to log,
        bump its version and autosave).

    Examples
    --------
    >>> import numpy as np
    >>> from engines.data import TimeData
    >>> from boards.items import DataItem
    >>> b = Board("data")
    >>> it = b.add(DataItem(TimeData(np.ones(5), np.zeros(5), name="d")))
    >>> b.copy(it.id).name
    'd (copy)'
    """

    def __init__(self, kind: str, on_change: Callable[[Board, str], object] | None = None) -> None:
        if kind not in KINDS:
            raise DataError(f"kind must be one of {', '.join(map(repr, KINDS))}, got {kind!r}")
        self.kind = kind
        self.items: list[Item] = []
        self.selected: list[str] = []
        self.on_change = on_change

    # -- lookup ------------------------------------------------------------------------------
    def __len__(self):
        return len(self.items)

    def __iter__(self):
        return iter(self.items)

    def __contains__(self, item_id):
        return any(it.id == item_id for it in self.items)

    def get(self, item_id: str) -> Item:
        """The item with this id (DataError if it is not on this board)."""
        for it in self.items:
            if it.id == item_id:
                return it
        raise DataError(f"no item with id {item_id!r} on the {self.kind} board")

    def index(self, item_id: str) -> int:
        for i, it in enumerate(self.items):
            if it.id == item_id:
                return i
        raise DataError(f"no item with id {item_id!r} on the {self.kind} board")

    def by_name(self, name: str) -> Item:
        """The first item with this name (DataError if none)."""
        for it in self.items:
            if it.name == name:
                return it
        raise DataError(f"no item named {name!r} on the {self.kind} board")

    # -- changes -----------------------------------------------------------------------------
    def _changed(self, message):
        if self.on_change is not None:
            self.on_change(self, message)

    def add(self, item: Item, index: int | None = None) -> Item:
        """Append ``item`` (or insert it at ``index``); returns it."""
        if not isinstance(item, Item):
            raise DataError(f"item must be a boards Item, got {type(item).__name__}")
        if item.kind != self.kind:
            raise DataError(f"a {item.kind} item cannot go on the {self.kind} board")
        if item.id in self:
            raise DataError(f"an item with id {item.id!r} is already on the {self.kind} board")
        if index is None:
            self.items.append(item)
        else:
            self.items.insert(max(0, min(int(index), len(self.items))), item)
        self._changed(f"add {self.kind} '{item.name}' ({item.id})")
        return item

    def select(self, item_id: str, add: bool = False) -> None:
        """Select one item; with ``add=True`` toggle it in or out of a multi-selection."""
        self.get(item_id)
        if add:
            if item_id in self.selected:
                self.selected.remove(item_id)
            else:
                self.selected.append(item_id)
        else:
            self.selected = [item_id]
        self._changed(None)

    def clear_selection(self) -> None:
        if self.selected:
            self.selected = []
            self._changed(None)

    def copy(self, item_id: str) -> Item:
        """Copy an item (new id, name "… (copy)"), placed right after the original."""
        src = self.get(item_id)
        new = src.copy()
        self.items.insert(self.index(item_id) + 1, new)
        self._changed(f"copy {self.kind} '{src.name}' ({src.id}) -> '{new.name}' ({new.id})")
        return new

    def rename(self, item_id: str, name: str) -> None:
        it = self.get(item_id)
        if not isinstance(name, str) or not name.strip():
            raise DataError(f"name must be a non-empty string, got {name!r}")
        if len(name) > 200:
            raise DataError(f"name has {len(name)} characters; at most 200 are accepted")
        old = it.name
        it.name = name
        self._changed(f"rename {self.kind} '{old}' ({item_id}) -> '{name}'")

    def delete(self, item_id: str) -> Item:
        it = self.get(item_id)
        self.items.remove(it)
        if item_id in self.selected:
            self.selected.remove(item_id)
        self._changed(f"delete {self.kind} '{it.name}' ({item_id})")
        return it

    def move(self, item_id: str, index: int) -> None:
        """Move an item to position ``index``."""
        it = self.get(item_id)
        self.items.remove(it)
        self.items.insert(max(0, min(int(index), len(self.items))), it)
        self._changed(f"move {self.kind} '{it.name}' to position {index}")

    def info(self, item_id: str) -> str:
        """Markdown description of an item (see :meth:`boards.items.Item.info`)."""
        return self.get(item_id).info()

    def __repr__(self):
        return f"Board({self.kind!r}, {len(self.items)} items)"


def unique_name(board: Board, base: str) -> str:
    """``base``, or ``base 2``, ``base 3``, … : the first name not yet on ``board``."""
    names = {it.name for it in board.items}
    if base not in names:
        return base
    k = 2
    while f"{base} {k}" in names:
        k += 1
    return f"{base} {k}"


def short_repr(obj: object, limit: int = 120) -> str:
    """``repr(obj)`` cut to ``limit`` characters, for log lines (a dict's progress callback left out)."""
    if isinstance(obj, dict):
        obj = {k: v for k, v in obj.items() if k != "progress"}
    txt = repr(obj)
    return txt if len(txt) <= limit else txt[: limit - 1] + "…"


if TYPE_CHECKING:
    _session: Session  # only its members' types are read (below); never a value

    class SessionHost:
        """What the tool mixins of :class:`boards.session.Session` (tools_*, selection, undo) use of it.

        For the type checker only (at run time the mixins derive from ``object``). The methods are
        Session's own, named here once: each attribute assigned in ``__init__`` takes the type of
        Session's bound method, so its signature (overloads, defaults, return) is written only in
        Session and a mixin calling it wrongly is a mypy error (tests/test_typecheck.py). Why not
        simpler: the mixins cannot derive from Session even for mypy (Session derives from them, a
        cycle), ``self: Session`` in a mixin is rejected (not a supertype of the mixin), a class
        attribute ``add = Session.add`` would be bound to the mixin's ``self`` (not a Session), and a
        Protocol would repeat the signatures. The data attributes and properties are declared with
        their types, which Session's assignments must match.
        """

        boards: dict[str, Board]
        slots: dict[str, str | None]
        version: int
        log: list[str]
        name: str
        journal: list[Entry]
        _pending: bool
        _batch: int
        _journal_base: list[ItemArg] | None
        _journal_slots: dict[str, str | None] | None
        _journal_results: list[tuple[int, Any]]
        hidden_plants: dict[str, Any]   # id -> boards.tools_experiment.HiddenPlant
        tool_choices: dict[str, str]

        @property
        def data(self) -> Board: ...
        @property
        def controllers(self) -> Board: ...
        @property
        def models(self) -> Board: ...

        def __init__(self) -> None:
            self.transaction = _session.transaction
            self._engine = _session._engine
            self._log = _session._log
            self._changed = _session._changed
            self.to_state = _session.to_state
            self.from_state = _session.from_state
            self.add = _session.add
            self._find_kind = _session._find_kind
            self._data_arg = _session._data_arg
            self._controller_arg = _session._controller_arg
            self._add_estimate = _session._add_estimate
            self.identify_closid = _session.identify_closid
            self.identify_open_loop = _session.identify_open_loop
else:
    SessionHost = object
