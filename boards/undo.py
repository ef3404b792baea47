"""Undo and redo of session changes: a bounded stack of serialized session states.

Every journaled action (:func:`boards.journal.action`) captures the session's state
(:meth:`Session.to_state`: a JSON-able document and *references* to the never-modified arrays)
just before it runs, and pushes it on the undo stack once it succeeded. :meth:`UndoMixin.undo`
puts that state back, in place (same Session object, listeners and autosave), so the session is
byte-identical (:meth:`Session.to_bytes`) to what it was before the action — its journal
included, so the exported script after an undo rebuilds the undone state (undo truncates the
journal; redo puts the entries back). A new change after an undo clears the redo stack.

Selection is not a change: it is not a step, but it is part of the state a step restores.
Replacing the whole session (reset to the demo, loading a session file) is one step too
(:meth:`UndoMixin.replace_with`).

Cost (``bench/undo.py``): a step holds the state document; the arrays are shared with the live
session, so 100 steps of a session with 1e6-sample data cost the documents only.
"""
from __future__ import annotations

import dataclasses
from collections import deque
from typing import TYPE_CHECKING, Any

from engines.data import DataError

from .board import SessionHost

if TYPE_CHECKING:  # annotations only
    from .session import Session, State as _State

    _Captured = tuple[_State, list[tuple[int, Any]]]

__all__ = ["UNDO_DEPTH", "UndoMixin"]

#: how many changes can be undone
UNDO_DEPTH = 100


@dataclasses.dataclass
class _Step:
    label: str       # the action that this step undoes (or redoes)
    state: _State  # (doc, arrays) of Session.to_state()
    results: list[tuple[int, Any]]  # session._journal_results then (results a later ResultRef may name)


class UndoMixin(SessionHost):
    """Undo/redo for :class:`boards.session.Session` (expects ``to_state``/``from_state``)."""

    _undo_depth = UNDO_DEPTH

    def _undo_init(self) -> None:
        self._undo: deque[_Step] = deque(maxlen=self._undo_depth)
        self._redo: list[_Step] = []
        # (version, state): to_state() of an unchanged session is reused
        self._state_cache: tuple[int, _State] | None = None

    # -- state capture ------------------------------------------------------------------------------
    def _state_now(self) -> _State:
        """``to_state()``, reused while nothing changed (``version`` counts every change, selection
        included); outside a transaction only, where the version is up to date."""
        c = self._state_cache
        if c is not None and c[0] == self.version and not self._batch:
            return c[1]
        st = self.to_state()
        if not self._batch:
            self._state_cache = (self.version, st)
        return st

    def _undo_capture(self) -> _Captured:
        return self._state_now(), list(self._journal_results)

    def _undo_push(self, label: str, captured: _Captured) -> None:
        """After a successful action: one step, unless it changed no contents — an action that
        only computes a result a later action takes (``scan_orders``, ``orttool_basis_poles``)
        adds a log line and a journal entry, nothing else, and a no-op (``set_slot`` to the item
        already there) not even that; neither may take an undo click nor clear the redo stack.
        (Read-only analyses such as ``residual_analysis`` are no actions, so never get here.)"""
        state, results = captured
        if _same_contents(state, self._state_now()):
            return
        self._undo.append(_Step(label, state, results))
        self._redo.clear()

    # -- the user's commands -------------------------------------------------------------------------
    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    @property
    def undo_label(self) -> str:
        """The action the next undo takes back ("" if none)."""
        return self._undo[-1].label if self._undo else ""

    @property
    def redo_label(self) -> str:
        return self._redo[-1].label if self._redo else ""

    def undo(self) -> str:
        """Take back the last change; returns its label. DataError if there is nothing to undo.

        Not journaled itself: the journal goes back with the state (see the module docstring).
        """
        if not self._undo:
            raise DataError("nothing to undo")
        return self._step(self._undo, self._redo)

    def redo(self) -> str:
        """Do again the last undone change; returns its label. DataError if there is none."""
        if not self._redo:
            raise DataError("nothing to redo")
        return self._step(self._redo, self._undo)

    def _step(self, source: deque[_Step] | list[_Step], target: deque[_Step] | list[_Step]) -> str:
        """Put back the last state of ``source`` and push the present one on ``target`` (undo: from
        the undo stack to the redo stack; redo: the other way round); returns the step's label."""
        step = source.pop()
        target.append(_Step(step.label, self._state_now(), list(self._journal_results)))
        self._apply_state(step)
        return step.label

    def replace_with(self, other: Session, label: str = "replace session") -> None:
        """Make this session a copy of ``other`` (reset to the demo, a loaded file) as one undoable step.

        The journal becomes ``other``'s, so the script of the session rebuilds ``other``.
        """
        if not isinstance(other, type(self)):
            raise DataError(f"other must be a Session, got {type(other).__name__}")
        before = self._undo_capture()
        self._apply_state(_Step(label, other.to_state(), []))
        self._undo_push(label, before)

    def clear_history(self) -> None:
        self._undo.clear()
        self._redo.clear()

    # -- putting a state back --------------------------------------------------------------------------
    def _apply_state(self, step: _Step) -> None:
        doc, arrays = step.state
        other = self.from_state(doc, arrays)  # a classmethod: a new Session, this one untouched
        for k, b in other.boards.items():
            self.boards[k].items = b.items
            self.boards[k].selected = b.selected
        self.slots = other.slots
        self.log = other.log
        self.name = other.name
        self.tool_choices = other.tool_choices
        self.hidden_plants = other.hidden_plants
        self.journal = other.journal
        self._journal_base, self._journal_slots = other._journal_base, other._journal_slots
        self._journal_results = list(step.results)
        self._changed()


_NOT_CONTENTS = ("log", "journal")


def _same_contents(a, b):
    """Whether two states have the same items, boards, selection, slots and name (log and journal
    aside). Arrays are compared by identity: an item's arrays never change, a new item has new ones."""
    (da, aa), (db, ab) = a, b
    if {k: v for k, v in da.items() if k not in _NOT_CONTENTS} != {k: v for k, v in db.items() if k not in _NOT_CONTENTS}:
        return False
    ka = {k for k in aa if not k.startswith("j")}
    return ka == {k for k in ab if not k.startswith("j")} and all(aa[k] is ab[k] for k in ka)
