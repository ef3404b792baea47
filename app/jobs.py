"""The tabs' actions on one bounded pool of threads, each tab's in order; the process's malloc arenas.

Each tab used to have its own worker thread. A thread that allocates gets a glibc malloc arena of
its own (up to 8 per core), and an arena keeps the pages it once touched: measured with
``bench.load``, that was about half of a tab's memory (22.9 MB per tab at 10 tabs, 12.5 MB with
``MALLOC_ARENA_MAX=2``). Here a tab's :class:`TabJobs` is a serial queue on a pool shared by every
tab (:func:`shared_pool`): a tab's jobs still run one at a time in the order they were submitted,
but the number of threads no longer grows with the tabs. :func:`limit_malloc_arenas` caps the
arenas of the whole server process (threads of viser, autosave, connects) and fixes its mmap
threshold (large transient buffers are unmapped when freed instead of fragmenting the heap).
"""
from __future__ import annotations

import concurrent.futures as cf
import ctypes
import ctypes.util
import os
import threading
from collections import deque
from typing import Any, Callable

__all__ = ["TabJobs", "limit_malloc_arenas", "shared_pool", "trim_memory", "POOL_THREADS", "MALLOC_ARENAS"]

#: threads of the shared pool. A tab's job may wait long on a worker process (a PEM fit, a robust
#: search): that many tabs can wait so before a quick click of another tab queues behind them. With
#: the arenas capped an idle thread costs little memory; the GIL bounds the Python work anyway
POOL_THREADS = 64
#: malloc arenas of the server process (glibc's default is 8 per core)
MALLOC_ARENAS = 2
#: allocations from this size (bytes) get their own mapping, unmapped when freed. glibc's default
#: threshold starts at 128 KiB but rises (up to 32 MiB) each time such a block is freed, after which
#: the large transient buffers of a tab's build (its batch's encoding, figures' JSON) come from the
#: heap and leave it fragmented: measured 7.4 -> 3.2 MB per tab at 20 tabs with a fixed threshold
MMAP_THRESHOLD = 128 * 1024
_M_ARENA_MAX = -8          # glibc's mallopt parameter numbers (malloc.h)
_M_MMAP_THRESHOLD = -3

_pool: cf.ThreadPoolExecutor | None = None
_pool_lock = threading.Lock()


def shared_pool() -> cf.ThreadPoolExecutor:
    """The process's pool for the tabs' jobs (started at the first call)."""
    global _pool
    with _pool_lock:
        if _pool is None:
            _pool = cf.ThreadPoolExecutor(max_workers=POOL_THREADS, thread_name_prefix="identboard-tab")
        return _pool


class TabJobs:
    """One tab's jobs: run one at a time, in order, on a shared pool.

    The part of ``ThreadPoolExecutor``'s interface the app uses (``submit``, ``shutdown``). After
    each job the tab goes to the back of the pool's queue (a tab with many queued jobs does not
    hold a thread while others wait).

    Parameters
    ----------
    pool : concurrent.futures.Executor, optional
        Where the jobs run (default :func:`shared_pool`).
    """

    def __init__(self, pool: cf.Executor | None = None) -> None:
        self._pool = pool if pool is not None else shared_pool()
        self._lock = threading.Lock()
        self._queue: deque[tuple[cf.Future[Any], Callable[..., Any], tuple[Any, ...], dict[str, Any]]] = deque()
        self._scheduled = False     # a _step of this tab is in the pool's queue or running
        self._shutdown = False

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kw: Any) -> cf.Future[Any]:
        """Queue ``fn(*args, **kw)`` after this tab's earlier jobs; its future."""
        fut: cf.Future[Any] = cf.Future()
        with self._lock:
            if self._shutdown:
                raise RuntimeError("cannot schedule new jobs after shutdown")
            self._queue.append((fut, fn, args, kw))
            if self._scheduled:
                return fut
            self._scheduled = True
        self._pool.submit(self._step)
        return fut

    def _step(self) -> None:
        with self._lock:
            if not self._queue:    # emptied by _cancel_queued meanwhile
                self._scheduled = False
                return
            fut, fn, args, kw = self._queue.popleft()
        if fut.set_running_or_notify_cancel():
            try:
                fut.set_result(fn(*args, **kw))
            except BaseException as exc:  # the future carries it, as ThreadPoolExecutor's would
                fut.set_exception(exc)
        with self._lock:
            if not self._queue:
                self._scheduled = False
                return
        try:
            self._pool.submit(self._step)
        except RuntimeError:  # the pool is shut down (the server stops): the rest cannot run
            self._cancel_queued()

    def _cancel_queued(self) -> None:
        with self._lock:
            queued, self._queue = list(self._queue), deque()
            self._scheduled = False
        for fut, *_ in queued:
            fut.cancel()

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Accept no more jobs; with ``cancel_futures`` drop the queued ones (the running one ends);
        with ``wait`` wait for the jobs already accepted."""
        with self._lock:
            self._shutdown = True
            pending = [f for f, *_ in self._queue]
        if cancel_futures:
            for f in pending:
                f.cancel()   # _step skips a cancelled future
        if wait:
            cf.wait(pending)


_LIBC: list[Any] = []


def _libc() -> Any:
    if not _LIBC:
        name = ctypes.util.find_library("c")
        _LIBC.append(ctypes.CDLL(name) if name else None)
    return _LIBC[0]


def limit_malloc_arenas(n: int = MALLOC_ARENAS, mmap_threshold: int = MMAP_THRESHOLD) -> bool:
    """Cap glibc's malloc arenas of this process at ``n`` and fix its mmap threshold (each unless
    ``MALLOC_ARENA_MAX`` / ``MALLOC_MMAP_THRESHOLD_`` is set: the user's choice wins). Arenas made
    before the call stay; call it before threads start. ``mmap_threshold=0`` keeps glibc's dynamic
    threshold. True when a setting was made (False on another C library, or when the user set
    both)."""
    try:
        libc = _libc()
        if libc is None or not hasattr(libc, "mallopt"):
            return False
        done = False
        if not os.environ.get("MALLOC_ARENA_MAX"):
            done = libc.mallopt(_M_ARENA_MAX, int(n)) == 1
        if mmap_threshold and not os.environ.get("MALLOC_MMAP_THRESHOLD_"):   # 0: glibc's own
            done = (libc.mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold)) == 1) or done
        return done
    except OSError:
        return False


def trim_memory() -> None:
    """Give the free pages of every arena back to the system (glibc ``malloc_trim``), e.g. when a
    tab closed; nothing on another C library."""
    try:
        libc = _libc()
        if libc is not None and hasattr(libc, "malloc_trim"):
            libc.malloc_trim(0)
    except OSError:
        pass
