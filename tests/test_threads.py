"""The BLAS thread limit of the engines (engines/threads.py, issue 25): active inside a limited
engine call, restored after it (also when it raises), shared by nested and concurrent calls, off
with ``IDENTBOARD_BLAS_THREADS=off``."""
from __future__ import annotations

import threading

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

import engines.estimate.subspace as subspace
import engines.freqid.ls as ls
from engines import threads
from engines.data import FreqData
from engines.estimate.structures import N4SID
from engines.freqid.ls import fit_ls


def _blas_threads() -> set[int]:
    return {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}


@pytest.fixture
def two_threads(monkeypatch):
    """BLAS at two threads around the test (so that a limit to one can be seen), the limit on."""
    monkeypatch.delenv(threads.ENV_VAR, raising=False)
    with threadpool_limits(2, "blas"):
        if _blas_threads() != {2}:
            pytest.skip(f"the BLAS libraries here cannot run two threads ({_blas_threads()})")
        yield
    assert threads.active_depth() == 0


def _freq_data():
    w = np.logspace(-1, 1, 40)
    s = 1j * w
    return FreqData(w, 1.0 / (s ** 2 + 0.4 * s + 1.0))


def _spy(monkeypatch, module, name, seen, fail=False):
    """Replace ``module.name`` by a wrapper that records the BLAS thread counts (and may raise)."""
    inner = getattr(module, name)

    def spy(*args, **kwargs):
        seen.append(_blas_threads())
        if fail:
            raise RuntimeError("inner failure")
        return inner(*args, **kwargs)

    monkeypatch.setattr(module, name, spy)


def test_fit_ls_runs_limited_and_restores(two_threads, monkeypatch):
    seen: list[set[int]] = []
    _spy(monkeypatch, ls, "_ls_basis", seen)
    fit_ls(_freq_data(), 2, 0)
    assert seen == [{1}]
    assert _blas_threads() == {2}


def test_limit_restored_when_the_call_raises(two_threads, monkeypatch):
    seen: list[set[int]] = []
    _spy(monkeypatch, ls, "_ls_basis", seen, fail=True)
    with pytest.raises(RuntimeError, match="inner failure"):
        fit_ls(_freq_data(), 2, 0)
    assert seen == [{1}]
    assert _blas_threads() == {2}
    assert threads.active_depth() == 0


def test_n4sid_runs_limited(two_threads, monkeypatch):
    seen: list[set[int]] = []
    _spy(monkeypatch, subspace, "_long_arx", seen)
    rng = np.random.default_rng(0)
    u = rng.standard_normal(600)
    y = np.convolve(u, 0.8 ** np.arange(30))[:600] + 0.1 * rng.standard_normal(600)
    N4SID(1).fit(u, y)
    # one long ARX per fit at a horizon (the default horizon may refit: engines.estimate.subspace)
    assert seen and all(s == {1} for s in seen), seen
    assert _blas_threads() == {2}


def test_env_var_turns_the_limit_off(two_threads, monkeypatch):
    seen: list[set[int]] = []
    _spy(monkeypatch, ls, "_ls_basis", seen)
    monkeypatch.setenv(threads.ENV_VAR, "off")
    fit_ls(_freq_data(), 2, 0)
    assert seen == [{2}]
    monkeypatch.setenv(threads.ENV_VAR, "2")
    assert threads.blas_limit() == 2
    monkeypatch.setenv(threads.ENV_VAR, "many")
    with pytest.warns(RuntimeWarning, match="IDENTBOARD_BLAS_THREADS"):
        assert threads.blas_limit() == 1


def test_nested_and_concurrent_calls_share_one_limit(two_threads):
    # thread a enters, b enters, a leaves while b is still inside: b must stay limited, and the
    # installed count must come back only when b leaves (a per-call save/restore would give a
    # two-thread b and then leave the process at one thread)
    a_in, b_in, a_out = threading.Event(), threading.Event(), threading.Event()
    seen: dict[str, set[int]] = {}

    def a():
        with threads.blas_limited():
            with threads.blas_limited():   # nested: no change, no restore on the inner exit
                pass
            seen["a nested"] = _blas_threads()
            a_in.set()
            b_in.wait(10)
        a_out.set()

    def b():
        a_in.wait(10)
        with threads.blas_limited():
            b_in.set()
            a_out.wait(10)
            seen["b after a left"] = _blas_threads()

    ts = [threading.Thread(target=a), threading.Thread(target=b)]
    for t in ts:
        t.start()
    for t in ts:
        t.join(20)
    assert seen == {"a nested": {1}, "b after a left": {1}}
    assert _blas_threads() == {2}
    assert threads.active_depth() == 0
