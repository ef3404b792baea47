"""What the app's callbacks do, without viser: one method per user action, each one Session call.

The viser callbacks (desk gestures, side-panel buttons, tool panels) call these methods and
nothing else, so the whole behaviour of the app is testable without a browser
(tests/test_app.py). A failing action raises ``engines.data.DataError`` and leaves the session
unchanged (the session guarantees it); the UI turns the error into a notification.
"""
from __future__ import annotations

import inspect
import os
import tempfile
import threading
from collections import deque
from typing import TYPE_CHECKING, Any, Callable, Collection, Literal, Sequence, TypeAlias, TypeVar

from boards.io import MAX_FILE_BYTES as MAX_UPLOAD  # also enforced while an upload arrives (app.client)
from boards.session import TOOL_INPUTS, ZONES
from engines.data import DataError
from engines.types import ArrayLike, ExecutorLike, LTIModel, Progress

if TYPE_CHECKING:  # names for the annotations only
    from boards.items import ControllerItem, DataItem, FrequencyItem, Item, ModelItem
    from boards.session import Session
    from boards.tools_robust import RobustEstimate, RobustInternalModel
    from engines.data import FreqData
    from engines.estimate.select import Scan
    from engines.estimate.validation import Comparison, ResidualTest
    from engines.robust import RST, SampleCheck

_T = TypeVar("_T")
#: a controller argument of the tools: an item id, False for "(none)" (no controller), None for the slot's
ControllerId: TypeAlias = "str | Literal[False] | None"

CLOSID_METHODS = {"two-stage": "two_stage", "indirect": "indirect", "tailor-made": "tailor_made",
                  "coprime factor": "coprime", "dual-Youla": "dual_youla", "spectral": "spectral"}


def _accepts(fn: Callable[..., Any], name: str) -> bool:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return False
    if name in sig.parameters:
        return True
    # a **options that is forwarded to the engine also takes it (the engines all accept progress)
    return any(p.kind is inspect.Parameter.VAR_KEYWORD for p in sig.parameters.values())


class Actions:
    """The user actions on one session.

    Parameters
    ----------
    session : boards.session.Session
    session_factory : callable() -> Session, optional
        Makes the session for "reset to demo" (default ``Session.demo``).
    autosave_dir : str, optional
        Directory the session autosaves to; kept when the session is replaced (load / reset).
    """

    def __init__(self, session: Session, session_factory: Callable[[], Session] | None = None,
                 autosave_dir: str | None = None) -> None:
        self.session = session
        self.session_factory = session_factory
        self.autosave_dir = autosave_dir
        self.messages: deque[str] = deque(maxlen=8)        # the status line's last messages
        self.on_replace: list[Callable[[Session], object]] = []   # callables(session) after load / reset
        self.lock = threading.RLock()           # one action at a time per session
        self.evaluate_ids: list[str] = []       # items dropped on "evaluation views"
        self._compute_generation = session.compute.generation   # notices of boards.compute already shown

    # -- helpers --------------------------------------------------------------------------------
    def _status(self, msg: str) -> str:
        if msg:
            self.messages.append(str(msg))
        return msg

    def _call(self, fn: Callable[..., _T], *args: Any, progress: Progress = None, **kw: Any) -> _T:
        if progress is not None and _accepts(fn, "progress"):
            kw["progress"] = progress
        with self.lock:
            try:
                return fn(*args, **kw)
            finally:
                self._compute_notice()

    def _compute_notice(self) -> None:
        """Say on the status line, once per tab, that the work moved (a Dask cluster went away)."""
        comp = self.session.compute
        if comp.generation != self._compute_generation:
            self._compute_generation = comp.generation
            if comp.notice:
                self._status(comp.notice)

    def tool(self, step: str, *args: Any, progress: Progress = None, **kw: Any) -> Any:
        """One step of a tool panel: the session method ``step`` (e.g. ``"orttool_iterate"``)."""
        return self._call(getattr(self.session, step), *args, progress=progress, **kw)

    def item(self, item_id: str) -> Item:
        return self.session.find(item_id)

    def selected_ids(self, kinds: Collection[str] | None = None) -> list[str]:
        out: list[str] = []
        for kind, board in self.session.boards.items():
            if kinds is None or kind in kinds:
                out.extend(board.selected)
        return out

    # -- desk gestures and their button twins -----------------------------------------------------
    def select(self, item_id: str, add: bool = True) -> Item:
        item = self.item(item_id)
        with self.lock:
            self.session.boards[item.kind].select(item_id, add=add)
        return item

    def clear_selection(self) -> None:
        with self.lock:
            for b in self.session.boards.values():
                b.clear_selection()

    def drop(self, item_id: str, zone: str) -> str:
        """A drag & drop of an item onto a zone (or a board) of the desk."""
        if zone not in ZONES:
            raise DataError(f"zone must be one of {', '.join(ZONES)}, got {zone!r}")
        if zone in TOOL_INPUTS:
            # a tool's own input (its panel chooses the item): no session change, no slot filled
            msg = self._call(self.session.tool_input, item_id, zone)
            item = self.item(item_id)
            if zone == "evaluate" and item.kind in ("model", "frequency"):
                with self.lock:  # the views overlay what is selected (and dropped)
                    board = self.session.boards[item.kind]
                    if item_id not in board.selected:
                        board.select(item_id, add=True)
                if item_id not in self.evaluate_ids:
                    self.evaluate_ids.append(item_id)
            return self._status(msg)
        return self._status(self._call(self.session.drop, item_id, zone))

    def put_selected_into(self, zone: str) -> str:
        """Button twin of a drag: every selected item goes into ``zone``."""
        ids = self.selected_ids()
        if not ids:
            raise DataError("nothing is selected: click an icon first, then choose where to put it")
        msgs = [self.drop(i, zone) for i in ids]
        return "; ".join(m for m in msgs if m)

    def rename(self, item_id: str, name: str) -> str:
        self._call(self.session.rename, item_id, name)  # journaled and undoable (not the board's rename)
        return self._status(f"renamed to {name}")

    # -- undo / redo (boards.undo) -------------------------------------------------------------------
    def undo(self) -> str:
        label = self._call(self.session.undo)
        self.evaluate_ids = [i for i in self.evaluate_ids if self._exists(i)]
        return self._status(f"undone: {label.replace('_', ' ')}")

    def redo(self) -> str:
        label = self._call(self.session.redo)
        return self._status(f"redone: {label.replace('_', ' ')}")

    # -- import / export --------------------------------------------------------------------------
    def upload(self, filename: str, content: bytes | bytearray, kind: str | None = None, ts_data: float | None = None,
               ts_frequency: float | None = None, **options: Any) -> Item:
        """Import an uploaded file onto its board.

        ``ts_data`` is the sampling time for a time-data file and ``ts_frequency`` for a frequency
        file (each None: the file's own time base); the one that fits the file's kind is used.
        """
        if not isinstance(content, (bytes, bytearray)) or len(content) == 0:
            raise DataError(f"the uploaded file {filename!r} is empty")
        if len(content) > MAX_UPLOAD:
            raise DataError(f"the uploaded file is {len(content) / 1e6:.0f} MB; at most {MAX_UPLOAD // 2**20} MB are accepted")
        if ts_data is not None or ts_frequency is not None:
            target = kind or self.session.guess_kind(bytes(content), filename)
            ts = {"data": ts_data, "frequency": ts_frequency}.get(target)
            if ts is not None:
                options["Ts"] = ts
        item = self._call(self.session.import_file, bytes(content), filename, kind=kind, **options)
        self._status(f"imported {filename} as {item.kind} item {item.name!r}")
        return item

    def import_lti(self, text: str, form: str = "numden", nstates: int | None = None, Ts: float | None = 1.0,
                   kind: str = "controller", name: str | None = None) -> ControllerItem | ModelItem:
        kw: dict[str, Any] = {} if not name else {"name": name}
        item = self._call(self.session.import_lti, text, form=form, nstates=nstates, Ts=Ts, kind=kind, **kw)
        self._status(f"imported {kind} {item.name!r}")
        return item

    def export_item(self, item_id: str, fmt: str) -> tuple[str, bytes]:
        filename, content = self._call(self.session.export_item, item_id, fmt)
        self._status(f"exported {filename}")
        return filename, content

    def session_script(self) -> bytes:
        """The session as a Python script that replays it (arrays embedded: one file to download)."""
        with self.lock:
            return self.session.to_script().encode()

    def session_report(self) -> bytes:
        """The session as one self-contained HTML report (``Session.report``; the script's arrays embedded)."""
        with self.lock:
            return self.session.report().encode()

    def session_bytes(self) -> bytes:
        """The session file (.idb) as bytes, for the download button (hidden plants' models withheld)."""
        with self.lock:
            return self.session.to_bytes(public=True)

    def load_session(self, filename: str, content: bytes) -> str:
        from boards.session import Session

        if not content:
            raise DataError(f"the session file {filename!r} is empty")
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "upload.idb")
            with open(path, "wb") as f:
                f.write(content)
            new = Session.load(path)  # raises DataError on a bad file: the old session stays
        self._replace_contents(new, "load session")
        return self._status(f"loaded session {filename}")

    def reset_demo(self) -> str:
        from boards.session import Session

        new = (self.session_factory or Session.demo)()
        self._replace_contents(new, "reset to demo")
        return self._status("reset to the demo session (undo brings your work back)")

    def _replace_contents(self, new: Session, label: str) -> None:
        """Reset / load: the session takes ``new``'s contents in place, as one undoable step (its
        autosave directory, listeners and undo history stay)."""
        with self.lock:
            self.session.replace_with(new, label=label)
            self.evaluate_ids = []
        for cb in list(self.on_replace):
            cb(self.session)

    def _replace(self, new: Session, autosave_dir: str | None = None) -> None:
        """Another session object takes over (the sessions menu opens another session, autosaved
        to ``autosave_dir``)."""
        with self.lock:
            if autosave_dir:
                self.autosave_dir = autosave_dir
            if self.autosave_dir:
                # the old session's pending writes go first; then it writes nothing more, so it
                # can never overwrite its successor's file
                self.session.disable_autosave()
                if new.autosave_dir != os.path.abspath(self.autosave_dir):
                    new.enable_autosave(self.autosave_dir)
            new.compute = self.session.compute   # the server's pool (boards.compute), not saved in files
            self.session = new
            self.evaluate_ids = []
        for cb in list(self.on_replace):
            cb(new)

    # -- the tools ----------------------------------------------------------------------------------
    def closid(self, method: str, data_id: str | None = None, controller_id: ControllerId = None,
               progress: Progress = None, **options: Any) -> ModelItem:
        method = CLOSID_METHODS.get(method, method)
        item = self._call(self.session.identify_closid, method, data_id=data_id, controller_id=controller_id,
                          progress=progress, **options)
        self._status(f"CLOSID {method}: model {item.name!r} on the model board")
        return item

    def freqid(self, freq_id: str | None, na: int, nb: int, method: str = "ls", progress: Progress = None,
               **options: Any) -> ModelItem:
        item = self._call(self.session.fit_freqid, freq_id, na, nb, method=method, progress=progress, **options)
        self._status(f"FREQID {method}: model {item.name!r} on the model board")
        return item

    def orttool(self, data_id: str | None = None, poles: ArrayLike | None = None, n: int | None = None,
                progress: Progress = None, **options: Any) -> ModelItem:
        item = self._call(self.session.fit_orttool, data_id=data_id, poles=poles, n=n, progress=progress, **options)
        self._status(f"ORTTOOL: model {item.name!r} on the model board")
        return item

    def robust(self, data_id: str | None = None, controller_id: str | None = None, progress: Progress = None,
               **options: Any) -> ControllerItem:
        item = self._call(self.session.design_robust, data_id=data_id, controller_id=controller_id,
                          progress=progress, **options)
        self._status(f"robust design: controller {item.name!r} on the controller board")
        return item

    # -- order scans and validation (issue 16) -----------------------------------------------------------
    #: where scans run: callable() -> None, a concurrent.futures.Executor or a dask Client (set by the app)
    batch_executor: Callable[[], ExecutorLike] | None = None

    def _executor(self) -> ExecutorLike:
        return None if self.batch_executor is None else self.batch_executor()

    def scan_orders(self, family: str, data_id: str | None = None, criterion: str = "mdl",
                    validation_id: str | None = None, progress: Progress = None, **orders: Any) -> Scan:
        sc = self._call(self.session.scan_orders, family, data_id=data_id, criterion=criterion,
                        validation_id=validation_id, executor=self._executor(), progress=progress, **orders)
        self._status(f"{sc.family} scan: best row {sc.best_index}{' (cancelled)' if sc.cancelled else ''}")
        return sc

    def scan_closid_object(self, method: str, family: str, data_id: str | None = None,
                           controller_id: ControllerId = None, criterion: str = "mdl", progress: Progress = None,
                           **orders: Any) -> Scan:
        method = CLOSID_METHODS.get(method, method)
        sc = self._call(self.session.scan_closid_object, method, family, data_id=data_id,
                        controller_id=controller_id, criterion=criterion, executor=self._executor(),
                        progress=progress, **orders)
        self._status(f"CLOSID {method} object scan: best row {sc.best_index}")
        return sc

    def keep_candidate(self, scan: Scan, index: int, name: str | None = None) -> ModelItem:
        item = self._call(self.session.keep_candidate, scan, index, name=name)
        self._status(f"candidate {index} kept: model {item.name!r} on the model board")
        return item

    def split_data(self, data_id: str | None = None, fraction: float = 0.5) -> tuple[DataItem, DataItem]:
        est, val = self._call(self.session.split_data, data_id, fraction=fraction)
        self._status(f"split: {est.name!r} (working data) and {val.name!r} (validation data)")
        return est, val

    def model_uncertainty(self, model_id: str, omega: ArrayLike | None = None,
                          confidence: float = 0.95) -> dict[str, Any]:
        return self._call(self.session.model_uncertainty, model_id, omega=omega, confidence=confidence)

    def residual_analysis(self, model_id: str, data_id: str | None = None, lags: int = 25,
                          confidence: float = 0.99) -> ResidualTest:
        return self._call(self.session.residual_analysis, model_id, data_id=data_id, lags=lags, confidence=confidence)

    def compare_models(self, model_ids: Sequence[str], data_id: str | None = None) -> Comparison:
        return self._call(self.session.compare_models, model_ids, data_id=data_id)

    # -- what the evaluation views show -------------------------------------------------------------
    def evaluation_items(self) -> list[Item]:
        """Models (and data) to evaluate: the selected ones, else those dropped on the zone."""
        ids = self.selected_ids(("model",)) or [i for i in self.evaluate_ids if self._exists(i)]
        return [self.item(i) for i in ids]

    def _exists(self, item_id: str) -> bool:
        try:
            self.item(item_id)
            return True
        except DataError:
            return False

    def slot_item(self, slot: str) -> Item | None:
        iid = self.session.slots.get(slot)
        return None if iid is None else self.item(iid)


    # -- tool steps with a status line ------------------------------------------------------------
    def add_weight(self, fd: FreqData, name: str = "weight") -> FrequencyItem:
        """Put an edited weighting on the frequency board (FREQID's weight editor)."""
        from boards.board import unique_name
        from boards.items import FrequencyItem

        name = unique_name(self.session.frequency, name)   # each saved weight keeps its own name
        return self._call(self.session.add, FrequencyItem(fd, is_weight=True, name=name, origin="weight editor"))

    def describe(self, item_id: str, text: str) -> str:
        """Set the description of an item (FREQID asks for it before the model goes on the board)."""
        self._call(self.session.describe, item_id, text)
        return self._status("description set")

    def add_controller(self, controller: RST | LTIModel, Ts: float | None, name: str | None, origin: str,
                       description: str = "") -> ControllerItem:
        """Robust panel, the copy: the designed controller goes on the controller board."""
        item = self._call(self.session.add_controller, controller, Ts=Ts, name=name, origin=origin,
                          description=description)
        self._status(f"controller {item.name!r} on the controller board")
        return item

    def robust_sample_check(self, model_id: str, controller: str | RST | LTIModel, **kw: Any) -> SampleCheck:
        """Robust panel, after step 7: the sampled-plant check, on the batch executor (pool or Dask)."""
        chk = self._call(self.session.robust_sample_check, model_id, controller, executor=self._executor(), **kw)
        self._status(f"sample check: {chk.n_outside} of {chk.n} sampled plants outside D")
        return chk

    def robust_second_experiment(self, controller_id: str, data_id: str | None = None, **kw: Any) -> DataItem:
        """Robust panel, step 8: simulate the second experiment on the scenario's plant."""
        item = self._call(self.session.robust_second_experiment, controller_id, data_id=data_id, **kw)
        self._status(f"second experiment {item.name!r} on the data board")
        return item

    def robust_reestimate(self, data_id: str, controller_id: str, **kw: Any) -> RobustEstimate:
        """Robust panel, step 8: steps 2-4 on the second experiment (the plant goes on the model board)."""
        res = self._call(self.session.robust_reestimate, data_id, controller_id, **kw)
        self._status(f"plant {res.item.name!r} re-estimated on the model board")
        return res

    def robust_internal_model(self, data_id: str, controller_id: str, model_id: str,
                              **kw: Any) -> RobustInternalModel:
        """Robust panel, step 9: the internal-model controller on the controller board."""
        res = self._call(self.session.robust_internal_model, data_id, controller_id, model_id, **kw)
        self._status(f"controller {res.item.name!r} on the controller board")
        return res
