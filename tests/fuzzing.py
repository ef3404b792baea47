"""The guard shared by the fuzz tests: a call may succeed or raise DataError with a message,
under a memory cap and a generous hang guard; anything else fails the test and shows the inputs.
How long the calls take is measured by ``bench/fuzz_timing.py``, not asserted here (a loaded
machine must not fail a test)."""
from __future__ import annotations

import contextlib
import resource
import signal
import threading

import numpy as np
from hypothesis import HealthCheck, Phase

from engines.data import DataError

#: hang guard (seconds): a call still running after this is taken to hang. Far above any call's
#: time on a loaded machine, so it never fails a slow-but-working call (bench/fuzz_timing.py times them)
CALL_LIMIT_S = 300.0
#: no single call may allocate more than this (an absurd size must be refused, not tried)
CALL_MEMORY_BYTES = 2 << 30
#: hypothesis settings: fixed seed, no database, no shrinking (the guard's message already shows
#: the failing input, and shrinking slow calls could take minutes)
FUZZ = dict(deadline=None, derandomize=True, database=None, print_blob=False,
            phases=[Phase.explicit, Phase.generate],
            suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                   HealthCheck.filter_too_much])


def short(v, n=200):
    """A one-line description of an argument for failure messages."""
    if isinstance(v, (bytes, bytearray)):
        s = f"bytes(len={len(v)}, head={bytes(v[:60])!r})"
    elif isinstance(v, np.ndarray):
        s = f"ndarray(shape={v.shape}, dtype={v.dtype}, strides={v.strides})"
    else:
        try:
            s = repr(v)
        except Exception:  # pragma: no cover - exotic objects
            s = object.__repr__(v)
    s = " ".join(s.split())
    return s if len(s) <= n else s[:n] + "..."


def name_of(fn):
    return getattr(fn, "__qualname__", None) or getattr(fn, "__name__", None) or repr(fn)


@contextlib.contextmanager
def address_space_cap(extra_bytes=1 << 30):
    """Cap this process's address space at its current size + ``extra_bytes`` (a huge copy or a
    runaway read then raises MemoryError at once instead of filling the machine's memory)."""
    with open("/proc/self/status") as fh:
        vm = next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmSize"))
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = vm + extra_bytes if hard == resource.RLIM_INFINITY else min(vm + extra_bytes, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


class Hang(BaseException):
    """Raised into a call that outlived its hang guard (a BaseException: the code under test may
    not swallow it with ``except Exception``)."""


@contextlib.contextmanager
def hang_guard(seconds=CALL_LIMIT_S, what="the call"):
    """Fail with :class:`AssertionError` if the block runs longer than ``seconds`` (SIGALRM; in the
    main thread only, elsewhere no guard). A hang guard, not a speed assertion."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def alarm(_signum, _frame):
        raise Hang(f"{what} still running after {seconds:.0f} s (hang guard)")
    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    except Hang as exc:
        raise AssertionError(str(exc)) from None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def guard(fn, *args, **kwargs):
    """Call ``fn``; return its result or the DataError. Anything else, or a hang, fails the test."""
    try:
        with hang_guard(CALL_LIMIT_S, name_of(fn)), address_space_cap(CALL_MEMORY_BYTES):
            out = fn(*args, **kwargs)
    except DataError as exc:
        assert str(exc).strip(), f"{name_of(fn)} raised DataError without a message"
        out = exc
    except Exception as exc:
        shown = ", ".join([short(a) for a in args] + [f"{k}={short(v)}" for k, v in kwargs.items()])
        raise AssertionError(f"{name_of(fn)}({shown}) raised {type(exc).__name__}: {exc}") from exc
    return out
