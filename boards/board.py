"""Board: an ordered collection of items of one kind, with a selection."""
from __future__ import annotations

from engines.data import DataError

from .items import KINDS, Item
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any, ContextManager, Literal, TypeVar, overload

if TYPE_CHECKING:  # annotations only
    from collections.abc import Mapping
    from typing import Self

    import numpy as np

    from engines.estimate import Estimate
    from engines.types import Structure

    from .items import ControllerItem, DataItem, ModelItem
    from .journal import Entry, ItemArg
    from .session import State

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
    _I = TypeVar("_I", bound=Item)

    class SessionHost:
        """What the tool mixins of :class:`boards.session.Session` (tools_*, selection) use of it.

        For the type checker only (at run time the mixins derive from ``object``); Session
        implements every member.
        """

        boards: dict[str, Board]
        slots: dict[str, str | None]
        version: int
        log: list[str]
        name: str
        journal: list[Entry]
        last_created: list[Item]
        _pending: bool
        _batch: int
        _journal_base: list[ItemArg] | None
        _journal_slots: dict[str, str | None] | None
        _journal_depth: int
        _journal_results: list[tuple[int, Any]]

        @property
        def data(self) -> Board: ...
        @property
        def controllers(self) -> Board: ...
        @property
        def models(self) -> Board: ...
        def items(self) -> list[Item]: ...
        def transaction(self, what: str = "action") -> ContextManager[None]: ...
        def _log(self, message: str) -> None: ...
        def _changed(self, persist: bool = True) -> None: ...
        def to_state(self) -> State: ...
        @classmethod
        def from_state(cls, doc: dict[str, Any], arrays: Mapping[str, np.ndarray]) -> Self: ...
        def add(self, item: _I, select: bool = False) -> _I: ...
        def set_slot(self, slot: str, item_id: str | None) -> None: ...
        # the item of the kind asked for (DataItem for "data", ...)
        def _find_kind(self, item_id: str, kind: str, what: str) -> Any: ...
        def _data_arg(self, data_id: str | None, slot: str = "working_data") -> DataItem: ...
        @overload
        def _controller_arg(self, controller_id: str | Literal[False] | None, required: Literal[True] = True,
                            what: str = "this action") -> ControllerItem: ...
        @overload
        def _controller_arg(self, controller_id: str | Literal[False] | None, required: bool = True,
                            what: str = "this action") -> ControllerItem | None: ...
        def _controller_arg(self, controller_id: str | Literal[False] | None, required: bool = True,
                            what: str = "this action") -> ControllerItem | None: ...
        def _add_estimate(self, est: Estimate, name: str | None, origin: str, require_stable: bool,
                          what: str, default_name: str | None = None) -> ModelItem: ...
        def identify_closid(self, method: str, data_id: str | None = None,
                            controller_id: str | Literal[False] | None = None,
                            name: str | None = None, require_stable: bool = False, **options: Any) -> ModelItem: ...
        def identify_open_loop(self, structure: Structure | dict[str, Any], data_id: str | None = None,
                               name: str | None = None, require_stable: bool = False) -> ModelItem: ...
else:
    SessionHost = object
