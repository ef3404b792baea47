"""Autosave: atomic session files written in the background, coalesced.

A change of the session (a new item, a rename, a slot, ...) asks :class:`Autosaver` to write the
session's state. The state is captured on the caller's thread — cheap: a JSON-able document and
references to the (never modified) arrays — and serialised and written on one background thread:

* at most one write is in flight; changes that arrive meanwhile are coalesced and the latest state
  wins (a burst of clicks costs one more write, not one each);
* every write is atomic (temporary file in the same directory, flush, fsync, rename), so a kill at
  any moment leaves the previous or the new file, never a torn one;
* :meth:`Autosaver.flush` waits until everything requested so far is on disk: once it returns
  (or once :attr:`Autosaver.written` has reached a change's sequence number), a SIGKILL loses
  nothing of that change;
* pending writes are flushed at interpreter exit;
* the writer thread ends after :data:`IDLE_EXIT` s without a request and the next request starts
  another: a classroom server with 200 open tabs holds no thread per idle session.

Selection is not a session change (the app calls no autosave for it), so a click on an icon of a
100 MB session writes nothing; see ``bench/autosave.py`` for the click latency before and after.
"""
from __future__ import annotations

import atexit
import contextlib
import os
import tempfile
import threading
import weakref
from pathlib import Path
from typing import Any, Callable

__all__ = ["Autosaver", "atomic_write", "IDLE_EXIT"]

#: seconds an idle writer thread waits for the next request before it ends
IDLE_EXIT = 5.0


def atomic_write(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` (bytes) to ``path`` atomically: temporary file, fsync, rename."""
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    with contextlib.suppress(OSError):  # make the rename itself durable
        dfd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)


_LIVE: weakref.WeakSet[Autosaver] = weakref.WeakSet()


@atexit.register
def _flush_all_at_exit() -> None:
    for saver in list(_LIVE):
        saver.flush(timeout=120)


class Autosaver:
    """One background writer for one file.

    Parameters
    ----------
    path : path
        The file written (atomically) on every request.
    serialize : callable
        ``serialize(state) -> bytes``, run on the writer thread.

    Attributes
    ----------
    requested, written : int
        Sequence number of the latest request, and of the latest state on disk.
    error : str or None
        The error of the last write (e.g. a full disk), None after a good write.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> saver = Autosaver(d / "x.bin", serialize=bytes)
    >>> seq = saver.request(b"hello")
    >>> saver.flush()
    True
    >>> (d / "x.bin").read_bytes(), saver.written == seq
    (b'hello', True)
    """

    def __init__(self, path: str | os.PathLike[str], serialize: Callable[[Any], bytes]) -> None:
        self.path = Path(path)
        self.serialize = serialize
        self.requested = 0
        self.written = 0
        self.error: str | None = None
        self._state: Any = None
        self._has_state = False
        self._busy = False
        self._stopped = False
        self._cv = threading.Condition()
        self._thread: threading.Thread | None = None
        _LIVE.add(self)

    def request(self, state: Any) -> int:
        """Ask for ``state`` to be written; returns its sequence number (see :attr:`written`)."""
        with self._cv:
            if self._stopped:
                return self.requested
            self.requested += 1
            self._state, self._has_state = state, True
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name=f"autosave {self.path.parent.name}",
                                                daemon=True)
                self._thread.start()
            self._cv.notify_all()
            return self.requested

    def flush(self, timeout: float | None = None) -> bool:
        """Wait until every requested state is on disk (or failed); False on time-out."""
        with self._cv:
            return self._cv.wait_for(lambda: not self._has_state and not self._busy, timeout)

    def stop(self, timeout: float | None = None) -> None:
        """Drop what is pending, wait for the write in flight, and write nothing more."""
        with self._cv:
            self._stopped = True
            self._state, self._has_state = None, False
            self._cv.notify_all()
            self._cv.wait_for(lambda: not self._busy, timeout)

    def _run(self) -> None:
        while True:
            with self._cv:
                self._cv.wait_for(lambda: self._has_state or self._stopped, IDLE_EXIT)
                if not self._has_state:  # stopped, or idle: request() starts a new writer
                    self._thread = None
                    return
                state, seq = self._state, self.requested
                self._state, self._has_state, self._busy = None, False, True
            error = None
            try:
                atomic_write(self.path, self.serialize(state))
            except Exception as exc:  # a full disk must not break the workbench; the app can show it
                error = f"{type(exc).__name__}: {exc}" if not isinstance(exc, OSError) else str(exc)
            with self._cv:
                self._busy = False
                self.error = error
                if error is None:
                    self.written = max(self.written, seq)
                self._cv.notify_all()
