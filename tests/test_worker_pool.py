"""Session actions' engine calls on a worker pool (boards.compute; issue 25 "Engine work leaves the
web process"): the same results bit for bit as in the process, the call really runs in another
process, progress and cancel cross the process boundary, a worker that dies leaves the session
unchanged and the next action works, and a Dask cluster gives the same results and, once gone,
leaves the work to the local pool."""
from __future__ import annotations

import os

import numpy as np
import pytest

from boards.compute import INLINE, INLINE_WORK, Compute, WorkerStopped, call_work
from boards.session import Session
from engines.data import DataError
from engines.estimate import ARX, Estimate


class PidStructure:
    """A structure whose fit says which process ran it (pickled by name: the worker imports this module)."""

    def fit(self, data):
        import control

        return Estimate(model=control.tf([1.0], [1.0, -0.5], data.Ts), method=f"pid {os.getpid()}",
                        settings={}, parameters=np.zeros(1))


class DyingStructure:
    """A fit whose process dies in the middle (as a kill or a crash in native code would)."""

    def fit(self, data):
        os._exit(3)


class Stop(Exception):
    """The user's cancel, raised by the progress callback."""


class PidARX(ARX):
    """An ARX structure (a direct call: small ones run inline) whose fit says which process ran it."""

    def fit(self, data):
        est = super().fit(data)
        est.method = f"pid {os.getpid()}"
        return est


@pytest.fixture(scope="module")
def pool():
    # one spawn pool for the module (its start costs about a second); inline_work=0: every call
    # goes to the pool, small ones too (what these tests compare with the inline call)
    comp = Compute(workers=1, inline_work=0)
    yield comp
    comp.shutdown()


@pytest.fixture(scope="module")
def demo_bytes():
    return Session.demo().to_bytes()


def _session(raw, compute=INLINE):
    s = Session.from_bytes(raw)   # the same ids in every copy
    s.compute = compute
    return s


def _ids(s):
    return {it.name: it.id for it in s.items()}


def _equal_estimates(a, b):
    assert a.method == b.method
    for x, y in ((a.parameters, b.parameters), (a.covariance, b.covariance)):
        assert (x is None) == (y is None)
        if x is not None:
            assert np.array_equal(np.asarray(x), np.asarray(y))
    assert (a.loss is None and b.loss is None) or np.array_equal(a.loss, b.loss)
    ma, mb = a.model, b.model
    for attr in ("A", "B", "C", "D"):
        if hasattr(ma, attr):
            assert np.array_equal(getattr(ma, attr), getattr(mb, attr)), attr
    if hasattr(ma, "num"):
        for na, nb in zip(np.ravel(ma.num, order="K"), np.ravel(mb.num, order="K")):
            assert np.array_equal(na, nb)
        for da, db in zip(np.ravel(ma.den, order="K"), np.ravel(mb.den, order="K")):
            assert np.array_equal(da, db)
    assert ma.dt == mb.dt


# one action of each tool: (session -> the action's estimate)
def _closid(s):
    return s.identify_closid("indirect", structure=ARX(2, 2, 1)).estimate


def _open_loop(s):
    return s.identify_open_loop(ARX(3, 3, 1)).estimate


def _freqid(s):
    return s.fit_freqid(na=4, nb=3).estimate


def _orttool(s):
    return s.fit_orttool(poles=[0.8, 0.8], n=4).estimate


def _robust(s):
    return s.robust_estimate().item.estimate


def _reduction(s):
    m = s.fit_orttool(poles=[0.8], n=5)
    return s.reduce_model(m.id, 2).estimate


@pytest.mark.parametrize("action", [_closid, _open_loop, _freqid, _orttool, _robust, _reduction],
                         ids=["closid", "open_loop", "freqid", "orttool", "robust", "reduction"])
def test_pooled_result_is_the_inline_result_bit_for_bit(pool, demo_bytes, action):
    here = action(_session(demo_bytes))
    there = action(_session(demo_bytes, pool))
    _equal_estimates(here, there)


def test_robust_design_step_pooled_equals_inline(pool, demo_bytes):
    results = []
    for comp in (INLINE, pool):
        s = _session(demo_bytes, comp)
        m = s.robust_estimate().item
        results.append(s.robust_design_step(m.id, starts=2, maxfev=200, seed=0))
    a, b = results
    assert np.array_equal(a.design.poles, b.design.poles)
    assert a.design.margin == b.design.margin
    assert np.array_equal(a.boundary_poles, b.boundary_poles)


def test_the_engine_call_runs_in_a_worker_process(pool, demo_bytes):
    s = _session(demo_bytes, pool)
    item = s.identify_open_loop(PidStructure())
    pid = int(item.estimate.method.split()[1])
    assert pid != os.getpid()
    # inline, the same action runs here (what makes the test above able to fail)
    assert _session(demo_bytes).identify_open_loop(PidStructure()).estimate.method == f"pid {os.getpid()}"


def _pid(item):
    return int(item.estimate.method.split()[1])


def test_a_small_direct_call_runs_here_and_a_large_one_in_a_worker(pool, demo_bytes):
    comp = Compute(workers=1)     # the default rule: small direct calls inline
    try:
        s = _session(demo_bytes, comp)
        small = s.identify_open_loop(PidARX(2, 2, 1))      # N = 1000 x 4 parameters
        assert call_work(PidARX(2, 2, 1).fit, (_data(s),), {}) == 4000
        assert _pid(small) == os.getpid()
        big = s.run_experiment("maglev", "scenario", N=INLINE_WORK // 4 + 1, seed=1)
        large = s.identify_open_loop(PidARX(2, 2, 1), data_id=big.id)   # just over INLINE_WORK
        assert _pid(large) != os.getpid()
    finally:
        comp.shutdown()
    # the forced pool (inline_work=0) sends the small call to a worker too
    assert _pid(_session(demo_bytes, pool).identify_open_loop(PidARX(2, 2, 1))) != os.getpid()


def test_only_direct_calls_have_a_work():
    from engines import closid, orttool
    from engines.estimate import OE

    s = Session.demo()
    d = _data(s)
    assert call_work(ARX(2, 2, 1).fit, (d,), {}) == d.N * 4
    assert call_work(closid.indirect, (d, None), {"structure": ARX(2, 2, 1)}) == d.N * 4
    assert call_work(orttool.fit, (d, [0.8], 5), {}) == d.N * 5
    assert call_work(OE(2, 2, 1).fit, (d,), {}) is None                     # iterative (PEM)
    assert call_work(closid.indirect, (d, None), {"structure": OE(2, 2, 1)}) is None
    assert call_work(closid.two_stage, (d,), {"structure": ARX(2, 2, 1)}) is None
    assert call_work(PidStructure().fit, (d,), {}) is None
    with pytest.raises(DataError, match="inline_work must be a whole number >= 0"):
        Compute(workers=1, inline_work=-1)


def _data(s):
    return next(it for it in s.items() if it.name == "maglev experiment").data


def test_progress_arrives_from_a_pooled_call(pool, demo_bytes):
    here, there = [], []
    _session(demo_bytes).orttool_iterate(poles=[0.8], n=4, iterations=2, progress=lambda f, t="": here.append((f, t)))
    _session(demo_bytes, pool).orttool_iterate(poles=[0.8], n=4, iterations=2,
                                               progress=lambda f, t="": there.append((f, t)))
    assert len(there) >= 3 and there == here


def test_a_progress_callback_that_raises_cancels_the_pooled_action(pool, demo_bytes):
    s = _session(demo_bytes, pool)
    before = s.to_bytes()
    calls = []
    stop = Stop("cancelled by the user")

    def progress(f, t=""):
        calls.append(f)
        if len(calls) == 2:
            raise stop
    with pytest.raises(Stop) as info:
        s.orttool_iterate(poles=[0.8], n=4, iterations=3, progress=progress)
    assert info.value is stop          # the callback's own exception, as inline
    assert len(calls) == 2             # the engine stopped at the raise
    assert s.to_bytes() == before


def test_a_refusal_in_the_worker_is_the_same_refusal(pool, demo_bytes):
    msgs = []
    for comp in (INLINE, pool):
        s = _session(demo_bytes, comp)
        with pytest.raises(DataError) as info:
            s.fit_orttool(poles=[0.8], n=10_000)
        msgs.append(str(info.value))
    assert msgs[0] == msgs[1]


def test_a_worker_that_dies_leaves_the_session_unchanged_and_the_next_action_works(pool, demo_bytes):
    s = _session(demo_bytes, pool)
    s.identify_open_loop(ARX(2, 2, 1))   # the pool is up
    before = s.to_bytes()
    with pytest.raises(WorkerStopped, match=r"the computation's worker stopped \(.*\); the session is unchanged"):
        s.identify_open_loop(DyingStructure())
    assert s.to_bytes() == before
    assert isinstance(WorkerStopped("x"), DataError)   # the app shows it as a notification
    item = s.identify_open_loop(PidStructure())        # a new worker takes the next action
    assert int(item.estimate.method.split()[1]) != os.getpid()
    _equal_estimates(s.identify_open_loop(ARX(2, 2, 1)).estimate,
                     _session(demo_bytes).identify_open_loop(ARX(2, 2, 1)).estimate)


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    c = distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None)
    yield c
    c.close()


@pytest.mark.slow   # a cluster, its worker and the fallback pool start: their imports dominate (~15-30 s loaded)
def test_dask_gives_the_local_pools_results_and_a_closed_cluster_falls_back(pool, demo_bytes, cluster):
    from app.actions import Actions

    comp = Compute(workers=1, dask=cluster.scheduler_address)
    try:
        s = _session(demo_bytes, comp)
        acts = Actions(s)
        local = _freqid(_session(demo_bytes, pool))
        _equal_estimates(_freqid(s), local)
        pid = int(s.identify_open_loop(PidStructure()).estimate.method.split()[1])
        assert pid != os.getpid()
        seen = []
        s.orttool_iterate(poles=[0.8], n=4, iterations=2, progress=lambda f, t="": seen.append(f))
        assert len(seen) >= 3
        assert comp.describe().startswith("Dask")
        cluster.close()
        # the cluster went away: the action runs on the local pool, and the status line says so
        item = acts.freqid(None, 4, 3)
        _equal_estimates(item.estimate, local)
        assert comp.describe().startswith("local process pool")
        assert any("went away" in m for m in acts.messages)
    finally:
        comp.shutdown()


def test_bands_and_experiment_pooled_equal_inline(pool, demo_bytes):
    out = []
    for comp in (INLINE, pool):
        s = _session(demo_bytes, comp)
        m = s.identify_open_loop(ARX(2, 2, 1))
        bands = s.model_uncertainty(m.id)
        pred = s.predict_experiment("maglev", "scenario", N=500)
        data = s.run_experiment("maglev", "scenario", N=300, seed=1).data
        out.append((bands["bode"], pred, data))
    (b1, p1, d1), (b2, p2, d2) = out
    for attr in ("magnitude", "magnitude_low", "magnitude_high"):
        assert np.array_equal(getattr(b1, attr), getattr(b2, attr)), attr
    assert np.array_equal(p1.relative_band, p2.relative_band) and np.array_equal(p1.std, p2.std)
    assert np.array_equal(d1.u, d2.u) and np.array_equal(d1.y, d2.y)
