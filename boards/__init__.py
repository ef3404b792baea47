"""identboard boards: the workbench's data layer (items, boards, session, import/export, icons).

Uses the engines; knows nothing of viser, so all of it runs and is tested headless.

Modules
-------
items    DataItem, FrequencyItem, ControllerItem, ModelItem (with info text and icons)
board    Board: ordered items of one kind with a selection
session  Session: boards, slots, action log, tool actions, session files (.idb), autosave
io       import/export: CSV, .npz, .mat, [num; den], [A B; C D], MVFR / FREQFUNC / VARYING
icons    small Bode-amplitude / signal icons drawn with numpy + PIL
store    JSON + array encoding used by session files (never pickle)
demo     the deterministic demo session (assets/make_demo.py writes assets/demo.idb)
"""
from engines.data import DataError

from . import io
from .board import Board
from .items import ControllerItem, DataItem, FrequencyItem, Item, ModelItem
from .session import Session

__all__ = ["Session", "Board", "Item", "DataItem", "FrequencyItem", "ControllerItem", "ModelItem",
           "DataError", "io"]
