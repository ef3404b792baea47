"""One BLAS thread for the engines' small dense work (issue 25, "BLAS threads as users run it").

The engines' hot paths are many small dense products and factorisations (FREQID's fits and
their pole relocations, N4SID's projections, the PEM iterations). With BLAS as installed
(OpenBLAS: one thread per core) each of them wakes the BLAS thread pool; on a machine whose other
cores are busy (a classroom server, a second test worker) the threads wait for each other and a
fit takes 2-13x as long as with one thread. :func:`blas_limited` runs a call with the BLAS pools
limited through threadpoolctl (the library scikit-learn uses for the same purpose).

* **Where.** The public entry points dominated by small products carry ``@blas_limited()``:
  ``fit_ls`` (both bases: vector fitting is its partial-fraction basis), ``fit_max``, the FREQID
  covariance (``ls_covariance``, computed on first use of an estimate's covariance) and
  ``N4SID.fit`` (so CLOSID's methods with an N4SID stage too). ``bench/freqid.py`` and
  ``bench/estimate.py`` time both ways: with one core busy, threads cost fit_ls 1.4-19x and
  N4SID 2.3-6.8x (N = 1e4 ... 1e6), and no size of either was faster with threads on this
  machine; ARX (also at N = 1e6, whose products are large), ARMAX, OE, BJ and fit_max's linear
  programmes are unaffected (0.97-1.03x) and keep the installed threads.
* **Cost.** The first limited call of a process finds the loaded BLAS libraries once (about
  1 ms; a library loaded later is not limited); after that entering and leaving the outermost
  limited call costs some 30-200 us (two ``set_num_threads`` per library; the more the machine
  is loaded, the more), a nested one (``two_stage`` calling ``N4SID.fit``) a lock and a counter
  (5-25 us): apply it per public call, not per inner loop. Nothing is set when the libraries
  already run one thread (``OPENBLAS_NUM_THREADS=1``).
* **Process-global.** A BLAS library has one thread count for the whole process, not one per
  Python thread. The limit is therefore reference-counted: it is set when the first limited call
  of the process starts and the installed count comes back when the last one ends, so calls
  running concurrently in threads (the app runs engine calls on worker threads) never restore
  the count under each other. While any limited call runs, BLAS work of other threads of the
  process runs limited too.
* **Turning it off.** The environment variable ``IDENTBOARD_BLAS_THREADS`` (read at every
  call): unset or empty = one thread; a positive integer = that many; ``0``, ``off``, ``none``
  or ``installed`` = no limit (BLAS as installed).

Examples
--------
>>> from threadpoolctl import threadpool_info
>>> with blas_limited():
...     inside = {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}
>>> inside <= {1}
True
"""
from __future__ import annotations

import functools
import os
import threading
import warnings
from typing import Any, Callable, ParamSpec, TypeVar

__all__ = ["ENV_VAR", "blas_limited", "blas_limit", "active_depth"]

#: environment variable that sets (or turns off) the limit
ENV_VAR = "IDENTBOARD_BLAS_THREADS"
_OFF = ("0", "off", "none", "installed", "no", "false")

P = ParamSpec("P")
R = TypeVar("R")


def blas_limit() -> int | None:
    """The BLAS thread limit the environment asks for: ``None`` (no limit) or a thread count.

    Returns
    -------
    int or None
        From ``IDENTBOARD_BLAS_THREADS``: 1 when it is unset or empty, None when it says
        ``0`` / ``off`` / ``none`` / ``installed``; an unreadable value warns and gives 1.

    Examples
    --------
    >>> blas_limit() in (None, 1) or blas_limit() >= 1
    True
    """
    raw = os.environ.get(ENV_VAR, "").strip().lower()
    if not raw:
        return 1
    if raw in _OFF:
        return None
    try:
        n = int(raw)
    except ValueError:
        n = 0
    if n < 1:
        warnings.warn(f"{ENV_VAR}={raw!r} is not understood: give a positive thread count or 'off'; "
                      f"using one BLAS thread", RuntimeWarning, stacklevel=3)
        return 1
    return n


def _set(counts: list[tuple[Any, int]]) -> None:
    # threadpoolctl (3.8) lets only one "controlling" thread set a process-wide (pthreads)
    # OpenBLAS pool and silently ignores the others; here the thread that lifts the limit is
    # often not the one that set it, so the ownership is released around each change (this
    # module's lock serialises the changes)
    if not counts:
        return
    from threadpoolctl import OpenBLASController

    release = getattr(OpenBLASController, "clear_controlling_thread", None)
    for lib, n in counts:
        if release is not None:
            release(force=True)
        lib.set_num_threads(n)
    if release is not None:
        release(force=True)


class _Limit:
    """The reference-counted process-global limit (see the module docstring): how many limited
    calls run, the installed counts to restore (one entry per BLAS library), the libraries."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.depth = 0
        self.saved: list[tuple[Any, int]] = []   # (threadpoolctl library controller, installed count)
        self.libs: Any = None                     # the BLAS library controllers, found once (1 ms)

    def enter(self, n: int) -> None:
        with self.lock:
            if self.depth == 0:
                if self.libs is None:
                    from threadpoolctl import ThreadpoolController   # the scan of the loaded libraries

                    self.libs = ThreadpoolController().select(user_api="blas").lib_controllers
                # a limit: never more threads than installed; nothing to set (or restore) if the
                # libraries already run at most n (OPENBLAS_NUM_THREADS=1, an outer threadpoolctl limit)
                self.saved = [(lib, c) for lib in self.libs if (c := lib.num_threads) is not None and c > n]
                _set([(lib, n) for lib, _ in self.saved])
            self.depth += 1

    def leave(self) -> None:
        with self.lock:
            self.depth -= 1
            if self.depth == 0:
                _set(self.saved)
                self.saved = []


_LIMIT = _Limit()


def _reset_after_fork() -> None:
    # a child forked during a limited call would inherit a count that no call of its own ends,
    # and possibly a held lock; it keeps the thread counts it inherited
    global _LIMIT
    _LIMIT = _Limit()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_reset_after_fork)


class blas_limited:
    """Run a block or a function with the BLAS thread pools limited (one thread by default).

    A context manager and a decorator (``@blas_limited()``). Nested and concurrent uses share one
    process-global limit, set by the first to start and lifted by the last to end (see the module
    docstring); the limit is lifted when the block raises too. ``IDENTBOARD_BLAS_THREADS=off``
    turns it off.

    Examples
    --------
    >>> import numpy as np
    >>> @blas_limited()
    ... def gram(X):
    ...     return X.T @ X
    >>> gram(np.eye(2)).tolist()
    [[1.0, 0.0], [0.0, 1.0]]
    """

    def __init__(self) -> None:
        # per entry, whether it took part in the count (the environment may change in between)
        self._counted: list[bool] = []

    def __enter__(self) -> blas_limited:
        n = blas_limit()
        if n is not None:
            _LIMIT.enter(n)
        self._counted.append(n is not None)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._counted.pop():
            _LIMIT.leave()

    def __call__(self, func: Callable[P, R]) -> Callable[P, R]:
        # a fresh context per call: one decorated function may run in several threads at once
        @functools.wraps(func)
        def inner(*args: P.args, **kwargs: P.kwargs) -> R:
            with blas_limited():
                return func(*args, **kwargs)
        return inner


def active_depth() -> int:
    """How many limited calls are running in the process (0: BLAS as installed); for tests."""
    return _LIMIT.depth
