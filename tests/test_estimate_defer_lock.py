"""A deferred estimate has its own lock (issue 26, no hidden shared state): two threads reading
one fresh estimate compute its deferred part once, and a slow completion of one estimate does not
block reading another. Events, not wall time, order the threads."""
from __future__ import annotations

import copy
import pickle
import threading

import numpy as np

from engines.estimate import Estimate

WAIT = 30.0   # a bound against a hung test only; no assertion depends on it


def _estimate():
    return Estimate(model=None, method="test", parameters=np.zeros(1))


def test_two_readers_of_one_estimate_compute_once():
    est, calls, entered, release = _estimate(), [], threading.Event(), threading.Event()

    def complete(e):
        calls.append(1)
        entered.set()
        assert release.wait(WAIT)
        e.covariance = np.eye(1)

    est.defer(complete)
    out = []
    threads = [threading.Thread(target=lambda: out.append(est.covariance)) for _ in range(2)]
    threads[0].start()
    assert entered.wait(WAIT)          # the first reader is inside complete
    threads[1].start()                 # the second reader must wait for it, not compute again
    release.set()
    for t in threads:
        t.join(WAIT)
    assert calls == [1]
    assert len(out) == 2 and all(np.array_equal(c, np.eye(1)) for c in out)


def test_a_slow_completion_does_not_block_another_estimate():
    a, b = _estimate(), _estimate()
    entered, release = threading.Event(), threading.Event()

    def slow(e):
        entered.set()
        assert release.wait(WAIT)
        e.covariance = np.eye(1)

    a.defer(slow)
    b.defer(lambda e: setattr(e, "covariance", 2 * np.eye(1)))
    t = threading.Thread(target=lambda: a.covariance)
    t.start()
    try:
        assert entered.wait(WAIT)
        got = []
        reader = threading.Thread(target=lambda: got.append(b.covariance))
        reader.start()
        reader.join(WAIT)
        # B was read while A's completion is still running (it has not been released)
        assert not release.is_set() and got and np.array_equal(got[0], 2 * np.eye(1))
    finally:
        release.set()
        t.join(WAIT)


def test_the_lock_is_not_state():
    est = _estimate()
    est.defer(lambda e: setattr(e, "covariance", np.eye(1)))
    state = est.__getstate__()
    assert "_lock" not in state and "_pending" not in state
    for twin in (copy.copy(est), copy.deepcopy(est), pickle.loads(pickle.dumps(est))):
        assert twin == est and np.array_equal(twin.covariance, np.eye(1))
        assert twin.__dict__.get("_lock") is not est.__dict__.get("_lock")
    other = _estimate()
    other.defer(lambda e: setattr(e, "covariance", np.eye(1)))
    assert other.__dict__["_lock"] is not est.__dict__["_lock"]   # one lock per estimate
    assert other == est                     # the lock takes no part in equality
