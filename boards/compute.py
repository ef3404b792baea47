"""Where a session action's engine call runs: inline, on a local process pool, or on a Dask cluster.

Every session action that calls an engine whose work can take more than a few tens of
milliseconds goes through one hook, ``Session._engine(fn, *args, **kw)``, which hands the call to
the session's :class:`Compute`. The session state, the checks of the arguments and the building
of the items stay in the calling process; only the pure engine call travels (its arguments and
its result are the picklable objects the engines take and return).

* :data:`INLINE` (the default of every session): the call runs here, as a plain call.
* A small call runs here even with a pool (:func:`call_work`, :data:`INLINE_WORK`): a direct
  (one least-squares solve, not iterative) engine call whose data size N x parameters is at most
  ``Compute.inline_work``. Measured on the demo: CLOSID indirect ARX(2,2,1) on the maglev data
  (N = 1000, work 4 000) costs 5 ms of CPU, orttool.fit n = 10 at N = 5000 (work 50 000) 10 ms,
  while the trip to a worker and back is about 50 ms of latency. ``inline_work=0`` forces the pool.
* ``Compute(workers=N)``: a spawn ``ProcessPoolExecutor`` of N processes, started at the first
  call (spawn, not fork: the server process runs threads).
* ``Compute(dask=ADDRESS)``: the Dask scheduler there (connected at once, DataError if nobody
  answers). When the cluster goes away, the Compute falls back to a local pool, says so in
  :attr:`Compute.notice` (the app's status line shows it) and runs the call again there.

Progress and cancel: an engine takes ``progress(fraction, text)``, which may return False or
raise to stop. Across processes the worker gets a stand-in that sends each call to the calling
process (a ``multiprocessing.Manager`` queue for the local pool, ``distributed.Queue`` for Dask)
and waits for the answer; a relay thread here calls the real callback and sends back what it
returned, or that it raised. The engine sees the same answers as inline, and an exception the
callback raised reaches the session unchanged (same object).

Fault model (:meth:`boards.session.Session.transaction`): a worker that dies during a call (a
kill, a crash in native code, out of memory) is not bad input, but it is not a bug of the
session's code either: nothing in the session went wrong, the same action may well work when
tried again. It is raised as :class:`WorkerStopped`, a ``DataError``, so that the app shows its
message as a notification ("the computation's worker stopped (…); the session is unchanged")
instead of an internal error; the transaction rolls the session back as for every exception, and
the pool is recreated so that the next action works.
"""
from __future__ import annotations

import logging
import multiprocessing
import os
import pickle
import queue as _queue
import threading
import time
import uuid
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

import engines.lti  # noqa: F401  (registers the pickling of StateSpace models, in workers too)
from engines.data import DataError
from engines.types import ExecutorLike

__all__ = ["Compute", "INLINE", "INLINE_WORK", "WorkerStopped", "call_work", "default_workers", "engine_pid"]

_T = TypeVar("_T")
log = logging.getLogger("identboard")

#: seconds a worker waits for the answer of a progress call before it goes on (the caller is gone)
PROGRESS_REPLY_TIMEOUT = 120.0


#: largest N x parameters of a direct engine call that runs in the web process even with a pool
#: (measured: 10 ms of CPU or less for every direct call at this size, see the module's docstring)
INLINE_WORK = 50_000
#: CLOSID methods that are one solve with a direct structure (two_stage makes two fits and a
#: simulation: 37 ms on the demo; tailor_made and spectral iterate or scan frequencies)
_DIRECT_CLOSID = ("indirect", "coprime", "dual_youla")


def _samples(data: Any) -> int | None:
    """N x outputs of time-domain data (engines' IdData), None for anything else."""
    try:
        return int(data.N) * max(1, int(data.ny))
    except (AttributeError, TypeError, ValueError):
        return None


def _direct_params(structure: Any) -> int | None:
    """Parameters of an ARX or FIR structure (their fit is one linear least-squares solve; the
    other structures iterate: PEM, subspace), None for any other."""
    from engines.estimate import ARX, FIR

    if not isinstance(structure, (ARX, FIR)):
        return None
    try:
        return int(structure.n_params)
    except (AttributeError, TypeError, ValueError):
        return None


def call_work(fn: Callable[..., Any], args: tuple[Any, ...], kw: dict[str, Any]) -> int | None:
    """The work of a direct engine call: N (samples x outputs) times its number of parameters.

    None for a call that is not known to be direct (iterative fits, scans, robust steps, frequency
    fits...): those always go to the pool. Known direct calls: an ARX or FIR structure's ``fit``
    (open loop), CLOSID indirect / coprime / dual-Youla with an ARX or FIR structure, and
    ``orttool.fit`` (n basis functions per input).
    """
    if not args:
        return None
    n = _samples(args[0])
    if n is None:
        return None
    owner = getattr(fn, "__self__", None)
    if owner is not None and getattr(fn, "__name__", "") == "fit":
        p = _direct_params(owner)
        return None if p is None else n * p
    module, name = getattr(fn, "__module__", "") or "", getattr(fn, "__name__", "")
    if module.startswith("engines.closid.") and name in _DIRECT_CLOSID:
        p = _direct_params(kw.get("structure"))
        return None if p is None else n * p
    if module.startswith("engines.orttool.") and name == "fit":
        basis: Any = args[2] if len(args) > 2 else kw.get("n")
        try:
            return n * int(basis) * max(1, int(args[0].nu))
        except (AttributeError, TypeError, ValueError):
            return None
    return None


def default_workers() -> int:
    """One worker per core this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _worker_init(parent: int | None = None) -> None:
    """Start of a local pool's worker (importing this module registered StateSpace pickling): a
    watch that ends the worker when the server process is gone (a kill -9 of the server leaves no
    worker waiting forever on its queue). ``parent``: the server's pid, given by the server (the
    imports before this call may outlast a killed server)."""
    global _watching
    if _watching or parent is None:
        return
    _watching = True
    # the toolboxes now, once per worker, not in the first action each worker happens to take
    import engines.closid, engines.estimate, engines.freqid, engines.orttool, engines.robust  # noqa: F401, E401

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(0)
    threading.Thread(target=watch, name="identboard-parent-watch", daemon=True).start()


_watching = False


def _call_pickled(blob: bytes) -> Any:
    """In a local pool's worker: unpickle the call and make it. Unpickled here, not by the pool, so
    that an argument that cannot be rebuilt is an exception of this call (a bug to report), not a
    worker that dies reading it and breaks the pool."""
    fn, args, kw = pickle.loads(blob)
    return fn(*args, **kw)


def engine_pid() -> int:
    """The process id of the process that runs it (tests: where an engine call ran)."""
    return os.getpid()


class WorkerStopped(DataError):
    """The process running an action's engine call stopped before it answered (the session is unchanged)."""


class _ProgressRaised(Exception):
    """Raised in the worker where the real progress callback raised in the calling process."""


class _RemoteProgress:
    """The progress callback a worker calls: each call goes to the caller and waits for its answer."""

    def __init__(self, requests: Any, replies: Any) -> None:
        self.requests = requests
        self.replies = replies

    def __call__(self, fraction: float, text: str = "") -> object:
        self.requests.put((float(fraction), str(text)))
        try:
            kind, value = self.replies.get(timeout=PROGRESS_REPLY_TIMEOUT)
        except Exception:  # the caller stopped listening (timeout, queue gone): go on without progress
            return None
        if kind == "raise":
            raise _ProgressRaised(value)
        return value


def _dask_queue_name() -> str:
    return f"identboard-progress-{uuid.uuid4().hex}"


class _DaskRemoteProgress(_RemoteProgress):
    """As :class:`_RemoteProgress` with ``distributed.Queue`` named queues (made in the worker)."""

    def __init__(self, req_name: str, rep_name: str) -> None:  # noqa: D107  (names only travel)
        self.req_name, self.rep_name = req_name, rep_name
        self._made = False

    def __call__(self, fraction: float, text: str = "") -> object:
        if not self._made:
            from distributed import Queue

            super().__init__(Queue(self.req_name), Queue(self.rep_name))
            self._made = True
        return super().__call__(fraction, text)

    def __getstate__(self) -> dict[str, Any]:
        return {"req_name": self.req_name, "rep_name": self.rep_name, "_made": False}


class _Relay:
    """The thread in the calling process that answers a worker's progress calls."""

    def __init__(self, progress: Callable[..., object], requests: Any, replies: Any, poll: bool = False) -> None:
        self.progress, self.requests, self.replies = progress, requests, replies
        # poll: look at the queue's size before a get (a distributed.Queue's get that times out logs
        # an error on the scheduler)
        self.poll = poll
        self.raised: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="identboard-progress-relay", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                if self.poll and not self.requests.qsize():
                    self._stop.wait(0.02)
                    continue
                fraction, text = self.requests.get(timeout=0.05)
            except (_queue.Empty, TimeoutError):
                continue
            except Exception:  # the queue went away with its manager or cluster: nothing more comes
                return
            if self.raised is not None:   # already stopping: keep saying so
                self.replies.put(("raise", "stopped"))
                continue
            try:
                answer = self.progress(fraction, text)
            except BaseException as exc:  # the callback's way to cancel: the worker raises, we re-raise exc
                self.raised = exc
                self.replies.put(("raise", f"{type(exc).__name__}: {exc}"))
                continue
            self.replies.put(("value", answer if isinstance(answer, (bool, type(None))) else None))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


def _is_dask(ex: Any) -> bool:
    return type(ex).__module__.startswith("distributed") and hasattr(ex, "scatter")


def _dask_lost(exc: BaseException) -> bool:
    """True for the errors of a Dask cluster that went away (scheduler or connection gone)."""
    names = {c.__name__ for c in type(exc).__mro__}
    return bool(names & {"CommClosedError", "OSError", "TimeoutError", "CancelledError", "FutureCancelledError"})


class Compute:
    """Runs the engine calls of session actions (and gives the executor for scans).

    Parameters
    ----------
    workers : int
        Processes of the local pool; 0 runs every call in this process.
    dask : str, optional
        Address of a Dask scheduler (e.g. ``tcp://10.0.0.5:8786``) for every call; connected at
        once (DataError if nobody answers). ``workers`` is then the size of the local pool it falls
        back to if the cluster goes away (at least 1).
    actions : bool
        False: :meth:`run` calls in this process even with a pool, which then serves only
        :meth:`executor` (the order scans' candidates); what a program embedding the app gets
        unless it asks for workers.
    inline_work : int
        A direct call whose work (:func:`call_work`, N x parameters) is at most this runs in this
        process even with a pool or a cluster; 0 sends every call to the pool.

    Attributes
    ----------
    notice : str or None
        The last change of where calls run (the Dask fallback), for the status line.
    generation : int
        Incremented with every notice (a tab shows a notice once).
    """

    def __init__(self, workers: int = 0, dask: str | None = None, actions: bool = True,
                 inline_work: int = INLINE_WORK) -> None:
        if not isinstance(workers, int) or isinstance(workers, bool) or workers < 0:
            raise DataError(f"workers must be a whole number >= 0 (0: in this process), got {workers!r}")
        if not isinstance(inline_work, int) or isinstance(inline_work, bool) or inline_work < 0:
            raise DataError(f"inline_work must be a whole number >= 0 (0: every call on the pool), got {inline_work!r}")
        self.inline_work = inline_work
        self.workers = workers
        self.actions = bool(actions)
        self.address = dask
        self.notice: str | None = None
        self.generation = 0
        self._lock = threading.Lock()
        self._pool: ProcessPoolExecutor | None = None
        self._dask: Any = None
        self._manager: Any = None
        if dask is not None:
            from engines.estimate.select import dask_client

            self._dask = dask_client(dask)
            self.workers = max(1, workers)

    # -- where calls run ------------------------------------------------------------------------
    @property
    def inline(self) -> bool:
        """True when :meth:`run` calls in this process."""
        return not self.actions or (self.workers == 0 and self._dask is None)

    def executor(self) -> ExecutorLike:
        """The current executor (Dask client or local pool, started now if needed); None if inline."""
        with self._lock:
            if self._dask is not None:
                return self._dask
            if self.workers == 0:
                return None
            if self._pool is None:
                # spawn, not fork: the server process runs threads (viser, the tabs' workers)
                self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                                 initializer=_worker_init, initargs=(os.getpid(),))
            return self._pool

    def describe(self) -> str:
        """Where calls run, in words (the panels say it)."""
        if self._dask is not None:
            return f"Dask scheduler {self.address}"
        if self.workers == 0:
            return "this process"
        return f"local process pool ({self.workers} worker{'s' if self.workers != 1 else ''})"

    def _say(self, text: str) -> None:
        self.notice = text
        self.generation += 1
        log.warning("%s", text)

    def _pool_broken(self, pool: Any) -> None:
        """Forget a broken local pool (the next call starts a new one)."""
        with self._lock:
            if self._pool is pool:
                self._pool = None
        try:
            pool.shutdown(wait=False, cancel_futures=True)
        except Exception:  # a broken pool may refuse even this; it is dropped anyway
            pass

    def _dask_gone(self, client: Any) -> None:
        """The cluster went away: every later call (and scan) runs on the local pool."""
        with self._lock:
            if self._dask is not client:
                return
            self._dask = None
        try:
            client.close(timeout=2)
        except Exception:  # the connection is gone already
            pass
        self._say(f"the Dask cluster {self.address} went away: actions and scans now run on the local "
                  f"process pool ({self.workers} worker{'s' if self.workers != 1 else ''})")

    def _manager_queues(self) -> tuple[Any, Any]:
        with self._lock:
            if self._manager is None:
                self._manager = multiprocessing.get_context("spawn").Manager()
            m = self._manager
        return m.Queue(), m.Queue()

    # -- running ----------------------------------------------------------------------------------
    def run(self, fn: Callable[..., _T], *args: Any, **kw: Any) -> _T:
        """``fn(*args, **kw)``: here when inline, otherwise on the executor, waiting for the result.

        A ``progress`` keyword that is callable is relayed (see the module's docstring). Raises
        what ``fn`` raises (a DataError refusal, a bug's exception), the exception the progress
        callback raised, or :class:`WorkerStopped` when the worker died.
        """
        if not self.actions or self.small(fn, args, kw):
            return fn(*args, **kw)
        ex = self.executor()
        if ex is None:
            return fn(*args, **kw)
        if _is_dask(ex) and getattr(ex, "status", "running") != "running":
            # the client lost its scheduler (it is reconnecting, or gave up): do not wait for it
            self._dask_gone(ex)
            return self.run(fn, *args, **kw)
        try:
            return self._submit(ex, fn, args, kw)
        except WorkerStopped:
            raise
        except BaseException as exc:
            if _is_dask(ex) and (_dask_lost(exc) or getattr(ex, "status", "running") != "running"):
                self._dask_gone(ex)
                return self.run(fn, *args, **kw)  # the call is pure: run it again on the local pool
            raise

    def small(self, fn: Callable[..., Any], args: tuple[Any, ...], kw: dict[str, Any]) -> bool:
        """True when the call runs here although there is a pool: a direct call whose work is at
        most :attr:`inline_work` (the round trip would cost more than the call)."""
        if self.inline_work <= 0:
            return False
        work = call_work(fn, args, kw)
        return work is not None and work <= self.inline_work

    def _submit(self, ex: Any, fn: Callable[..., _T], args: tuple[Any, ...], kw: dict[str, Any]) -> _T:
        progress = kw.get("progress")
        relay = None
        if callable(progress):
            if _is_dask(ex):
                from distributed import Queue

                rq, pq = _dask_queue_name(), _dask_queue_name()
                requests, replies = Queue(rq, client=ex), Queue(pq, client=ex)
                kw = dict(kw, progress=_DaskRemoteProgress(rq, pq))
            else:
                requests, replies = self._manager_queues()
                kw = dict(kw, progress=_RemoteProgress(requests, replies))
            relay = _Relay(progress, requests, replies, poll=_is_dask(ex))
        try:
            if _is_dask(ex):
                # pure=False: the same call twice is two calls (no result cache between tabs)
                fut = ex.submit(fn, *args, pure=False, **kw)
            else:
                fut = ex.submit(_call_pickled, pickle.dumps((fn, args, kw), protocol=pickle.HIGHEST_PROTOCOL))
            return fut.result()
        except _ProgressRaised:
            if relay is not None and relay.raised is not None:
                raise relay.raised from None
            raise
        except BrokenProcessPool as exc:
            self._pool_broken(ex)
            raise WorkerStopped(f"the computation's worker stopped ({exc or 'the process died'}); "
                                "the session is unchanged. Try again: a new worker has been started") from None
        except BaseException as exc:
            if relay is not None and relay.raised is not None and type(exc).__name__ == "_ProgressRaised":
                raise relay.raised from None   # Dask re-raises a copy of the worker's exception
            if type(exc).__name__ == "KilledWorker":
                raise WorkerStopped(f"the computation's worker stopped ({exc}); the session is unchanged. "
                                    "Try again") from None
            raise
        finally:
            if relay is not None:
                relay.close()

    def shutdown(self) -> None:
        """Stop the pool, the manager and the Dask connection (the server stops)."""
        with self._lock:
            pool, self._pool = self._pool, None
            client, self._dask = self._dask, None
            manager, self._manager = self._manager, None
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
        if client is not None:
            client.close()
        if manager is not None:
            manager.shutdown()


class _Inline(Compute):
    """The default of every session: calls run in the calling process."""

    def run(self, fn: Callable[..., _T], *args: Any, **kw: Any) -> _T:
        return fn(*args, **kw)


#: calls run in the calling process (the default of every session)
INLINE: Compute = _Inline(0)
