"""Autosave and kill-safety of session files.

A save interrupted at any point — an exception in the middle, or the process killed with SIGKILL
while the temporary file is half written, or at random moments during a stream of changes —
must leave the previous session loadable.
"""
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from boards import Session
from boards.items import DataItem
from boards.session import AUTOSAVE_NAME
from engines.data import TimeData
from engines.estimate import ARX

ROOT = Path(__file__).resolve().parent.parent


def _data(name, N=200, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(N)
    return DataItem(TimeData(u, np.convolve(u, [0, 0.5, 0.3])[:N] + 0.01 * rng.standard_normal(N), Ts=0.1, name=name))


def test_autosave_on_every_change(tmp_path):
    s = Session()
    s.enable_autosave(tmp_path)
    f = tmp_path / AUTOSAVE_NAME
    assert Session.load(f) == s
    steps = [
        lambda: s.add(_data("a")),
        lambda: s.add(_data("b", seed=1)),
        lambda: s.rename(s.data.items[1].id, "b2"),
        lambda: s.set_slot("validation_data", s.data.items[1].id),
        lambda: s.identify_open_loop(ARX(2, 2, 1)),
        lambda: s.copy(s.models.items[0].id),
        lambda: s.set_color(s.models.items[0].id, "#123456"),
        lambda: s.describe(s.models.items[0].id, "first model"),
        lambda: s.delete(s.data.items[1].id),
    ]
    for step in steps:
        v = s.version
        step()
        assert s.version == v + 1
        assert s.flush_autosave(30)
        assert Session.load(f) == s  # once flushed, the file on disk is the current session
    assert Session.restore(tmp_path) == s
    assert not list(tmp_path.glob("*.tmp"))


def test_selection_clicks_do_not_write_the_session_file(tmp_path):
    s = Session()
    s.add(_data("a"))
    s.add(_data("b", seed=1))
    s.enable_autosave(tmp_path)
    f = tmp_path / AUTOSAVE_NAME
    before, mtime = f.read_bytes(), f.stat().st_mtime_ns
    requested = s._autosaver.requested
    v = s.version
    for it in s.data.items * 5:
        s.select(it.id)
        s.select(it.id, add=True)
    s.data.clear_selection()
    assert s.version > v  # the desk is told (it redraws the selection) ...
    assert s.flush_autosave(30)
    assert s._autosaver.requested == requested  # ... but nothing is written
    assert f.read_bytes() == before and f.stat().st_mtime_ns == mtime
    s.rename(s.data.items[0].id, "a2")  # a real change is written, with the selection of that moment
    assert s.flush_autosave(30) and Session.load(f) == s


def test_writes_are_coalesced_one_in_flight_latest_wins(tmp_path, monkeypatch):
    import threading

    import boards.session as bs

    s = Session()
    s.enable_autosave(tmp_path)
    real = bs._state_bytes
    active, peak, calls, lock = [0], [0], [0], threading.Lock()
    # the writes are held until the burst is over: if a change waited for a write, the burst could
    # not end while the first write is held, and that write would be let go only by the timeout
    released, held_too_long = threading.Event(), []

    def slow(state):
        with lock:
            active[0] += 1
            calls[0] += 1
            peak[0] = max(peak[0], active[0])
        if not released.wait(30):
            held_too_long.append(calls[0])
        try:
            return real(state)
        finally:
            with lock:
                active[0] -= 1

    s._autosaver.serialize = slow
    for k in range(40):
        s.add(_data(f"d{k}", N=50, seed=k))
    during_burst = calls[0]
    released.set()
    assert s.flush_autosave(60)
    assert not held_too_long             # the changes did not wait for the writes
    assert during_burst <= 1             # while one write is in flight no other starts ...
    assert peak[0] == 1                  # ... never two writes at once
    assert calls[0] < 40                 # a burst of changes costs far fewer writes
    assert Session.load(tmp_path / AUTOSAVE_NAME) == s  # the latest state won
    assert s._autosaver.written == s._autosaver.requested


def test_an_idle_writer_thread_ends_and_the_next_change_starts_one(tmp_path, monkeypatch):
    """Issue 25: a tab left open holds no writer thread; a change after the pause is still saved."""
    import threading

    import boards.autosave as ba

    monkeypatch.setattr(ba, "IDLE_EXIT", 0.2)
    s = Session()
    s.enable_autosave(tmp_path)
    s.add(_data("first"))
    assert s.flush_autosave(30)
    name = s._autosaver._thread.name if s._autosaver._thread is not None else None
    deadline = time.monotonic() + 30
    while s._autosaver._thread is not None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert s._autosaver._thread is None
    assert name is None or name not in {t.name for t in threading.enumerate()}
    s.add(_data("after the pause"))
    assert s.flush_autosave(30)
    assert [it.name for it in Session.load(tmp_path / AUTOSAVE_NAME).boards["data"].items][-2:] == [
        "first", "after the pause"]


def test_a_replaced_session_never_overwrites_its_successor(tmp_path):
    old = Session()
    old.enable_autosave(tmp_path)
    for k in range(10):
        old.add(_data(f"old{k}", N=20_000, seed=k))
    new = Session()
    new.add(_data("new"))
    old.disable_autosave()   # what the app does before the new session takes the directory
    new.enable_autosave(tmp_path)
    old.add(_data("late", seed=99))  # a straggler on the old session is not written anywhere
    assert new.flush_autosave(30)
    assert [it.name for it in Session.load(tmp_path / AUTOSAVE_NAME).items()] == ["new"]


def test_failed_write_keeps_previous_file(tmp_path, monkeypatch):
    s = Session()
    s.add(_data("kept"))
    s.enable_autosave(tmp_path)
    good = (tmp_path / AUTOSAVE_NAME).read_bytes()

    def broken_replace(a, b):
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(os, "replace", broken_replace)
    s.add(_data("lost", seed=2))  # the change itself succeeds; the autosave reports the error
    assert s.flush_autosave(30)
    assert "disk full" in s.autosave_error
    assert (tmp_path / AUTOSAVE_NAME).read_bytes() == good
    assert not list(tmp_path.glob("*.tmp"))  # the temporary file was removed
    monkeypatch.undo()
    s.rename(s.data.items[0].id, "kept2")
    assert s.flush_autosave(30)
    assert s.autosave_error is None and Session.load(tmp_path / AUTOSAVE_NAME) == s


def test_explicit_save_interrupted_by_exception(tmp_path, monkeypatch):
    s = Session()
    s.add(_data("one"))
    p = s.save(tmp_path / "x.idb")
    s.add(_data("two", seed=3))

    def boom(fd):
        raise KeyboardInterrupt  # e.g. Ctrl-C between writing and renaming

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(KeyboardInterrupt):
        s.save(p)
    monkeypatch.undo()
    back = Session.load(p)
    assert [it.name for it in back.items()] == ["one"]


CHILD = textwrap.dedent(r"""
    import os, sys, time
    import numpy as np
    sys.path.insert(0, {root!r})
    import boards.autosave as bs
    from boards import Session
    from boards.items import DataItem
    from engines.data import TimeData

    mode, directory = sys.argv[1], sys.argv[2]
    rng = np.random.default_rng(0)

    def item(k, N):
        u = rng.standard_normal(N)
        return DataItem(TimeData(u, u + 0.1, Ts=0.01, name=f"item {{k}}"))

    s = Session.restore(directory)
    s.enable_autosave(directory)
    if mode == "pause":
        s.add(item(0, 1000))
        s.flush_autosave()
        print("SAVED 1", flush=True)
        real_fdopen = os.fdopen

        class HalfWriter:
            def __init__(self, fh):
                self.fh = fh
            def __enter__(self):
                return self
            def __exit__(self, *a):
                return self.fh.__exit__(*a)
            def write(self, data):
                self.fh.write(data[: len(data) // 2])
                self.fh.flush()
                print("MIDWRITE", flush=True)
                time.sleep(60)
            def __getattr__(self, k):
                return getattr(self.fh, k)

        bs.os.fdopen = lambda fd, mode="r": HalfWriter(real_fdopen(fd, mode))
        s.add(item(1, 1000))   # killed in the middle of this autosave
    else:
        k = len(s.data)
        while True:
            s.add(item(k, 50_000))   # ~ 0.8 MB per item, so every autosave takes a while
            if k % 3 == 0:           # every third change waits for its write: from then on it is safe
                s.flush_autosave()
                print(f"SAVED {{len(s.data)}}", flush=True)
            k += 1
""")


def _child(tmp_path, mode):
    script = tmp_path / "child.py"
    script.write_text(CHILD.format(root=str(ROOT)))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, str(script), mode, str(tmp_path / "auto")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _wait_line(proc, prefix, timeout=60):
    t0 = time.time()
    lines = []
    while time.time() - t0 < timeout:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line.strip())
        if line.startswith(prefix):
            return lines
    proc.kill()
    raise AssertionError(f"child never printed {prefix!r}; stdout {lines}, stderr {proc.stderr.read()[-2000:]}")


def test_kill_in_the_middle_of_a_write(tmp_path):
    proc = _child(tmp_path, "pause")
    try:
        _wait_line(proc, "MIDWRITE")
        tmps = list((tmp_path / "auto").glob("*.tmp"))
        assert len(tmps) == 1 and tmps[0].stat().st_size > 0  # a half-written temporary file
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        proc.stdout.close()
        proc.stderr.close()
    s = Session.load(tmp_path / "auto" / AUTOSAVE_NAME)  # the last good session
    assert [it.name for it in s.items()] == ["item 0"]
    s2 = Session.restore(tmp_path / "auto")
    s2.enable_autosave(tmp_path / "auto")  # cleans the stale temporary file
    assert not list((tmp_path / "auto").glob("*.tmp"))


@pytest.mark.slow   # Monte-Carlo / subprocess runs: in the full run, not in --quick
def test_kill_at_random_moments(tmp_path):
    """SIGKILL at several moments during a stream of autosaves; each time the file loads."""
    count = 0
    for delay in (0.0, 0.13, 0.29, 0.41, 0.67):
        proc = _child(tmp_path, "loop")
        try:
            lines = _wait_line(proc, "SAVED")  # at least one flushed save of this run
            count = max(count, int(lines[-1].split()[1]))
            time.sleep(delay)
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait(10)
            proc.stdout.close()
            proc.stderr.close()
        s = Session.load(tmp_path / "auto" / AUTOSAVE_NAME)
        n = len(s.data)
        assert n >= count  # nothing whose write had returned is lost
        assert [it.name for it in s.data.items] == [f"item {k}" for k in range(n)]
        count = n
        assert all(it.data.N == 50_000 for it in s.data.items)
        count = n
