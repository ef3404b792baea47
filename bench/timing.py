"""Timing helpers shared by the benchmarks.

Threads as users run them (issue 25): a timing is reported **as installed** (BLAS with the
threads it starts with, OpenBLAS: one per core; the engines limit themselves where that pays,
:mod:`engines.threads`) and **pinned** (every BLAS / OpenMP pool of the process at one thread,
set around the call through threadpoolctl, so both run in the same process, interleaved):
:func:`pinned`, :func:`limit_off` (the engines' own limit turned off: BLAS as installed
everywhere, what the engines did before the limit) and :func:`installed_and_pinned`.
:func:`busy_core` keeps one core busy in a background process (a loaded server, a second test
worker), the condition under which threaded BLAS loses.

``pin_threads()`` sets the BLAS / OpenMP thread counts to one through the environment; it must
run before numpy is imported (the benchmarks that report pinned figures only call it first
thing).
"""
from __future__ import annotations

import contextlib
import functools
import os
import subprocess
import sys
import time

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
                "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


def pin_threads():
    """One BLAS / OpenMP thread (call before numpy is imported); returns the variables set."""
    for v in _THREAD_VARS:
        os.environ[v] = "1"
    return {v: os.environ[v] for v in _THREAD_VARS}


def best_of(fn, repeat=3):
    """Run ``fn`` ``repeat`` times; return (best wall time in seconds, last result).

    The best of a few runs is the least noisy figure on a shared machine.
    """
    best, out = float("inf"), None
    for _ in range(max(1, int(repeat))):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def interleaved(fns, repeat=3, settle=0.0):
    """Run the functions in turn (a, b, a, b, ...) ``repeat`` times; best time and last result of each.

    Interleaving exposes every contender to the same machine load, so the ratios of the best
    times are stable even when the absolute times drift (shared machine). ``settle`` seconds of
    (untimed) sleep before each run let the BLAS worker threads of a threaded run go idle: OpenBLAS's
    spin for a while after a call and would slow the next run down.
    """
    best = [float("inf")] * len(fns)
    out = [None] * len(fns)
    for _ in range(max(1, int(repeat))):
        for k, fn in enumerate(fns):
            if settle:
                time.sleep(settle)
            t0 = time.perf_counter()
            out[k] = fn()
            best[k] = min(best[k], time.perf_counter() - t0)
    return best, out


_CONTROLLER = None


def _controller():
    global _CONTROLLER
    if _CONTROLLER is None:
        from threadpoolctl import ThreadpoolController   # scans the loaded libraries once (1 ms)

        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER


def pinned(fn):
    """``fn`` run with every BLAS / OpenMP pool of the process at one thread (restored after)."""
    @functools.wraps(fn)
    def run(*args, **kwargs):
        with _controller().limit(limits=1):
            return fn(*args, **kwargs)
    return run


def limit_off(fn):
    """``fn`` run with the engines' BLAS limit turned off (``IDENTBOARD_BLAS_THREADS=off``):
    BLAS as installed everywhere, as the engines ran before :mod:`engines.threads`."""
    from engines.threads import ENV_VAR

    @functools.wraps(fn)
    def run(*args, **kwargs):
        old = os.environ.get(ENV_VAR)
        os.environ[ENV_VAR] = "off"
        try:
            return fn(*args, **kwargs)
        finally:
            if old is None:
                os.environ.pop(ENV_VAR, None)
            else:
                os.environ[ENV_VAR] = old
    return run


def installed_and_pinned(fns, repeat=3, settle=0.0):
    """:func:`interleaved` over each function as installed and :func:`pinned` (``settle``: there).

    Returns
    -------
    (t_installed, t_pinned, out)
        Best times (lists, one per function, seconds) and the last result of each run as installed.
    """
    best, out = interleaved([g for fn in fns for g in (fn, pinned(fn))], repeat, settle)
    return best[0::2], best[1::2], out[0::2]


def blas_threads():
    """The thread counts of the loaded BLAS libraries, e.g. ``"openblas 2"`` (for the headers)."""
    from threadpoolctl import threadpool_info

    libs = [lib for lib in threadpool_info() if lib["user_api"] == "blas"]
    return ", ".join(sorted({f"{lib['internal_api']} {lib['num_threads']}" for lib in libs})) or "none found"


@contextlib.contextmanager
def busy_core(busy=True):
    """Keep one core busy (a background Python process spinning) inside the block; no-op if not ``busy``."""
    if not busy:
        yield None
        return
    proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.2)   # let it reach the CPU before the first timed run
        yield proc
    finally:
        proc.kill()
        proc.wait()
