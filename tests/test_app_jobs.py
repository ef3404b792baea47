"""The tabs' job queues on one shared pool (app.jobs, issue 25 "memory per tab"): a tab's jobs run
one at a time and in order, tabs share a bounded number of threads, a busy tab does not hold back
the others, a shut-down queue drops what is queued; the malloc arena limit and trim are safe calls."""
from __future__ import annotations

import concurrent.futures as cf
import threading

import pytest

from app.jobs import TabJobs, limit_malloc_arenas, trim_memory


@pytest.fixture
def pool():
    p = cf.ThreadPoolExecutor(max_workers=2)
    yield p
    p.shutdown(wait=True)


def test_a_tabs_jobs_run_in_order_one_at_a_time(pool):
    jobs = TabJobs(pool)
    seen, running, overlap = [], [0], []
    lock = threading.Lock()

    def job(k):
        with lock:
            running[0] += 1
            overlap.append(running[0])
        seen.append(k)
        with lock:
            running[0] -= 1
        return k * k
    futs = [jobs.submit(job, k) for k in range(50)]
    assert [f.result(10) for f in futs] == [k * k for k in range(50)]
    assert seen == list(range(50)) and max(overlap) == 1


def test_tabs_share_the_threads_and_a_busy_tab_does_not_block_the_others(pool):
    gate = threading.Event()
    busy, other = TabJobs(pool), TabJobs(pool)
    first = busy.submit(gate.wait, 10)
    queued = [busy.submit(lambda: threading.current_thread().name) for _ in range(3)]
    # the busy tab's first job holds one thread; the other tab's job runs on the second
    assert other.submit(lambda: 42).result(10) == 42
    assert not any(f.done() for f in queued)
    gate.set()
    assert first.result(10) is True
    names = {f.result(10) for f in queued}
    names.add(other.submit(lambda: threading.current_thread().name).result(10))
    assert len(names) <= 2      # no thread of its own per tab: the pool's two


def test_an_exception_reaches_the_future_and_the_queue_goes_on(pool):
    jobs = TabJobs(pool)
    bad = jobs.submit(lambda: 1 / 0)
    good = jobs.submit(lambda: "next")
    with pytest.raises(ZeroDivisionError):
        bad.result(10)
    assert good.result(10) == "next"


def test_shutdown_cancels_the_queued_jobs_and_refuses_new_ones(pool):
    gate = threading.Event()
    jobs = TabJobs(pool)
    running = jobs.submit(gate.wait, 10)
    queued = jobs.submit(lambda: "never")
    jobs.shutdown(wait=False, cancel_futures=True)
    assert queued.cancelled()
    with pytest.raises(RuntimeError, match="after shutdown"):
        jobs.submit(lambda: None)
    gate.set()
    assert running.result(10) is True   # the running job ends normally


def test_malloc_calls_are_safe(monkeypatch):
    monkeypatch.setenv("MALLOC_ARENA_MAX", "4")
    monkeypatch.setenv("MALLOC_MMAP_THRESHOLD_", "131072")
    assert limit_malloc_arenas(2) is False    # the user's settings win
    trim_memory()
