"""Tests of engines.select.scan: order selection rates, the lagged-sum ARX scan against plain least
squares, identical tables on every executor, validation, cancel, bad input."""
import math
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest
from scipy.signal import lfilter

from engines.estimate import select as select
from engines.data import DataError, TimeData
from engines.estimate import ARX, OE
from engines.estimate.select import scan

B0, A0 = [0, 1.0, 0.5], [1, -1.5, 0.7]   # ARX(2, 2, 1) / OE(2, 2, 1) true polynomials


def arx_data(seed, N=1000, sigma=0.3):
    rng = np.random.default_rng(seed)
    u, e = rng.standard_normal(N), sigma * rng.standard_normal(N)
    return TimeData(u, lfilter(B0, A0, u) + lfilter([1], A0, e), name=f"arx{seed}")


def oe_data(seed, N=1000, sigma=0.3):
    rng = np.random.default_rng(seed)
    u, e = rng.standard_normal(N), sigma * rng.standard_normal(N)
    return TimeData(u, lfilter(B0, A0, u) + e, name=f"oe{seed}")


def _orders(est, names):
    return tuple(est.settings[k] for k in names)


# --------------------------------------------------------------------------------------------
# selection rates (measured: ARX MDL 39/40, AIC 25/40; OE MDL 20/20, AIC 15/20)
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("criterion, min_rate", [("mdl", 0.9), ("aic", 0.5)])
def test_arx_true_orders_chosen_in_most_seeds(criterion, min_rate):
    hits = [_orders(scan(arx_data(s), "ARX", criterion, na=range(1, 5), nb=range(1, 5), nk=range(0, 3)).best,
                    ("na", "nb", "nk")) == (2, 2, 1) for s in range(40)]
    assert np.mean(hits) >= min_rate, np.mean(hits)


@pytest.mark.slow   # Monte-Carlo / subprocess runs: in the full run, not in --quick
@pytest.mark.parametrize("criterion, min_rate", [("mdl", 0.9), ("aic", 0.6)])
def test_oe_true_orders_chosen_in_most_seeds(criterion, min_rate):
    hits = [_orders(scan(oe_data(s), "OE", criterion, nb=range(1, 4), nf=range(1, 4), nk=range(1, 3)).best,
                    ("nb", "nf", "nk")) == (2, 2, 1) for s in range(20)]
    assert np.mean(hits) >= min_rate, np.mean(hits)


def test_mdl_is_stricter_than_aic():
    """With many parameters MDL's penalty d log(N)/N exceeds AIC's 2d/N: never a larger model."""
    for s in range(10):
        d = arx_data(s)
        a = scan(d, "ARX", "aic", na=range(1, 6), nb=range(1, 6), nk=1).best
        m = scan(d, "ARX", "mdl", na=range(1, 6), nb=range(1, 6), nk=1).best
        assert m.settings["na"] + m.settings["nb"] <= a.settings["na"] + a.settings["nb"]


# --------------------------------------------------------------------------------------------
# the lagged-sum ARX scan is exact least squares on the common equations
# --------------------------------------------------------------------------------------------
def _dense_arx_loss(u, y, na, nb, nk, start):
    rows = range(start, y.size)
    Phi = np.array([[-y[t - i] for i in range(1, na + 1)] + [u[t - nk - j] for j in range(nb)] for t in rows])
    z = y[start:]
    th = np.linalg.lstsq(Phi, z, rcond=None)[0]
    return np.sum((z - Phi @ th) ** 2) / z.size, th


def test_arx_scan_rows_equal_dense_least_squares():
    d = arx_data(3, N=400)
    s = scan(d, "ARX", "aic", na=range(0, 4), nb=range(0, 3), nk=range(1, 3))
    start = max(3, 2 + 2 - 1)
    assert len(s.table) == 4 * 3 * 2
    for r in s.table:
        if r["na"] + r["nb"] == 0:
            assert r["error"] and r["loss"] is None
            continue
        V, th = _dense_arx_loss(d.u, d.y, r["na"], r["nb"], r["nk"], start)
        assert r["error"] is None
        assert math.isclose(r["loss"], V, rel_tol=1e-9)
        N, k = d.N - start, r["na"] + r["nb"]
        assert math.isclose(r["criterion"], math.log(V) + 2 * k / N, rel_tol=1e-9)
        assert r["n_parameters"] == k
        assert r["stable"] == bool(np.all(np.abs(np.roots(np.r_[1.0, th[:r["na"]]])) < 1))
    # a one-candidate scan is the structure's own fit
    one = scan(d, "ARX", na=2, nb=2, nk=1)
    assert math.isclose(one.table[0]["loss"], ARX(2, 2, 1).fit(d).loss, rel_tol=1e-10)
    assert one.best.settings == ARX(2, 2, 1).settings()


def test_fir_scan_and_validation_loss():
    est_d, val_d = arx_data(4, 800), arx_data(5, 800)
    s = scan(est_d, "FIR", "validation", validation=val_d, nb=range(1, 30, 4), nk=1)
    assert s.order_names == ("nb", "nk") and "na" not in s.table[0]
    start = 1 + 29 - 1  # the common equations of every candidate
    for r in s.table:
        _, th = _dense_arx_loss(est_d.u, est_d.y, 0, r["nb"], 1, start)
        # validation loss from the sums = one-step prediction errors of that fit on the common range
        e = val_d.y - lfilter(np.r_[0.0, th], [1.0], val_d.u)
        assert math.isclose(r["criterion"], np.mean(e[start:] ** 2), rel_tol=1e-9)
    # longer FIR models approximate the IIR system better on validation data, up to a point
    crit = [r["criterion"] for r in s.table]
    assert crit[0] > min(crit) and s.best_index > 0


def test_pem_scan_fit_on_validation_and_plot_data():
    d, v = oe_data(1, 600), oe_data(2, 600)
    s = scan(d, "OE", "validation", validation=v, nb=range(1, 3), nf=range(1, 3), nk=1)
    assert _orders(s.best, ("nb", "nf", "nk")) == (2, 2, 1)
    row = s.table[s.best_index]
    assert list(row) == ["nb", "nf", "nk", "n_parameters", "loss", "criterion", "fit", "stable", "error"]
    e = v.y - lfilter(*[np.r_[0, s.best.details["B"][1:]], s.best.details["F"]], v.u)
    assert math.isclose(row["criterion"], np.mean(e ** 2), rel_tol=1e-9)
    assert row["fit"] > 90 and row["stable"] is True
    pdata = s.plot_data()
    assert pdata["best"] == s.best_index and len(pdata["labels"]) == 4
    assert set(pdata["front_n"]) == {2.0, 3.0, 4.0}
    assert s.structure(s.best_index) == OE(2, 2, 1)


def test_n4sid_scan_picks_the_order():
    from tests.test_subspace import _noisy
    u, y = _noisy(11, 3000)[4:]
    s = scan(TimeData(u, y), "N4SID", "mdl", nx=range(1, 7))
    assert s.best.settings["nx"] == 4
    assert [r["n_parameters"] for r in s.table] == [6 * n + 0 for n in range(1, 7)]


# --------------------------------------------------------------------------------------------
# executors: identical tables
# --------------------------------------------------------------------------------------------
def _tables_equal(a, b):
    return a.table == b.table and a.best_index == b.best_index


def test_same_table_in_process_on_threads_and_process_pool():
    d = oe_data(7, 500)
    ref = scan(d, "OE", nb=range(1, 4), nf=range(1, 3), nk=1)
    with ThreadPoolExecutor(2) as ex:
        assert _tables_equal(ref, scan(d, "OE", nb=range(1, 4), nf=range(1, 3), nk=1, executor=ex))
    arx_ref = scan(d, "ARX", na=range(1, 4), nb=range(1, 4), nk=range(0, 2))
    with ProcessPoolExecutor(2) as ex:
        assert _tables_equal(ref, scan(d, "OE", nb=range(1, 4), nf=range(1, 3), nk=1, executor=ex))
        assert _tables_equal(arx_ref, scan(d, "ARX", na=range(1, 4), nb=range(1, 4), nk=range(0, 2), executor=ex))


def test_same_table_on_a_dask_local_cluster():
    distributed = pytest.importorskip("distributed")
    d, v = oe_data(8, 500), oe_data(9, 500)
    ref = scan(d, "OE", "validation", validation=v, nb=range(1, 3), nf=range(1, 3), nk=1)
    arx_ref = scan(d, "ARX", na=range(1, 4), nb=range(1, 4), nk=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        got = scan(d, "OE", "validation", validation=v, nb=range(1, 3), nf=range(1, 3), nk=1, executor=client)
        assert _tables_equal(ref, got)
        assert np.array_equal(ref.best.parameters, got.best.parameters)
        assert _tables_equal(arx_ref, scan(d, "ARX", na=range(1, 4), nb=range(1, 4), nk=1, executor=client))
        # the address string works too (a client of our own, closed afterwards)
        assert _tables_equal(arx_ref, scan(d, "ARX", na=range(1, 4), nb=range(1, 4), nk=1,
                                           executor=cluster.scheduler_address))


def test_dead_scheduler_address_is_a_data_error(monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(select, "DASK_TIMEOUT", 1.0)
    with pytest.raises(DataError, match="no Dask scheduler answers"):
        scan(arx_data(0, 200), "ARX", na=1, nb=1, executor="tcp://127.0.0.1:9")


# --------------------------------------------------------------------------------------------
# failures, cancel, bad input
# --------------------------------------------------------------------------------------------
def test_failing_candidates_reported_in_their_rows():
    # a sinusoid excites two parameters only: FIR models with more than two are singular
    t = np.arange(400)
    u = np.sin(0.3 * t)
    d = TimeData(u, lfilter([0, 1.0], [1, -0.5], u) + 0.01 * np.random.default_rng(0).standard_normal(400))
    s = scan(d, "FIR", nb=range(1, 6), nk=1)
    errs = [r["error"] for r in s.table]
    assert errs[0] is None and errs[1] is None
    assert all(e and "singular" in e for e in errs[2:])
    assert all(r["loss"] is None and r["criterion"] is None for r in s.table[2:])
    assert s.best_index in (0, 1)
    # PEM candidates fail in their rows too (here: N4SID orders the data do not show)
    s = scan(TimeData(np.random.default_rng(1).standard_normal(600),
                      lfilter([0, 1.0], [1, -0.5], np.random.default_rng(1).standard_normal(600))),
             "N4SID", nx=range(1, 4))
    assert s.table[0]["error"] is None and "nonzero" in s.table[2]["error"]


def test_cancel_keeps_the_finished_rows():
    calls = []

    def progress(frac, msg):
        calls.append(frac)
        return False  # stop after the first report

    s = scan(oe_data(3, 300), "OE", nb=range(1, 4), nf=range(1, 4), nk=1, progress=progress)
    assert s.cancelled and len(calls) == 1
    n_done = sum(r["error"] is None for r in s.table)
    assert 1 <= n_done < 9
    assert all(r["error"] in (None, "cancelled") for r in s.table)
    assert s.best is not None and s.table[s.best_index]["error"] is None


def test_progress_reaches_one():
    seen = []
    scan(arx_data(0, 300), "ARX", na=range(1, 3), nb=range(1, 3), progress=lambda f, m: seen.append(f))
    assert seen[-1] == 1.0 and all(0 < f <= 1 for f in seen)


@pytest.mark.parametrize("kw, msg", [
    (dict(family="ARX", na=range(1, 1), nb=2), "na is an empty range"),
    (dict(family="ARX", na=[], nb=2), "na is an empty range"),
    (dict(family="ARX", nb=2), "need a range for na"),
    (dict(family="OE", nb=2, nf=2, na=1), "unknown: na"),
    (dict(family="ARX", na=range(-1, 2), nb=2), "na must be an integer"),
    (dict(family="ARX", na="2", nb=2), "na must be an integer or a range"),
    (dict(family="ARX", na=range(1, 3), nb=range(1, 200)), "orders above what the data allow"),
    (dict(family="OE", nb=2, nf=range(1, 300)), "orders above what the data allow"),
    (dict(family="N4SID", nx=range(1, 80)), "orders above what the data allow"),
    (dict(family="N4SID", nx=range(1, 12), horizon=5), "orders above what the data allow"),
    (dict(family="XYZ", na=1), "family must be one of"),
    (dict(family="ARX", na=1, nb=1, criterion="bic"), "criterion must be one of"),
    (dict(family="ARX", na=1, nb=1, criterion="validation"), "needs validation data"),
    (dict(family="ARX", na=1, nb=1, executor=3), "executor must be"),
    (dict(family="ARX", na=1, nb=1, progress=3), "progress must be callable"),
    (dict(family="ARX", na=range(400), nb=range(400)), "at most"),
])
def test_bad_input_is_a_data_error(kw, msg):
    with pytest.raises(DataError, match=msg):
        scan(arx_data(0, 300), **kw)


def test_bad_data_arguments():
    with pytest.raises(DataError, match="data must be"):
        scan(np.zeros(10), "ARX", na=1, nb=1)
    mimo = TimeData(np.zeros((300, 2)), np.zeros(300))
    with pytest.raises(DataError, match="validation has"):
        scan(arx_data(0, 300), "ARX", na=1, nb=1, validation=mimo)
    with pytest.raises(DataError, match="every candidate"):
        scan(TimeData(np.zeros(300), np.ones(300)), "ARX", na=0, nb=range(1, 3))


def test_robust_sample_check_on_executors_is_identical():
    from engines import robust, scenarios
    data, info = scenarios.maglev_experiment(seed=0, N=600)
    K = info["controller"]
    F = robust.data_filter(data, K, "armax", 2)
    ls = robust.filtered_ls(data, K, F, "maglev")
    ell = robust.ellipsoid(ls, 0.99)
    D = robust.DRegion(0.05, 0.7)
    ref = robust.sample_check(K, ell, D, n=3000, seed=4)
    with ProcessPoolExecutor(2) as ex:
        got = robust.sample_check(K, ell, D, n=3000, seed=4, executor=ex)
    assert np.array_equal(ref.poles, got.poles) and ref.n_outside == got.n_outside
    assert ref.worst_depth == got.worst_depth
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        got = robust.sample_check(K, ell, D, n=3000, seed=4, executor=client)
    assert np.array_equal(ref.poles, got.poles) and ref.worst_depth == got.worst_depth
    with pytest.raises(DataError, match="executor must be"):
        robust.sample_check(K, ell, D, n=10, executor=3)


class _Counted:
    """Pickled with the data: counts how often the data travel to a worker process."""
    n = 0

    def __reduce__(self):
        _Counted.n += 1
        return (int, (0,))


def test_data_travel_once_per_worker(monkeypatch):
    packed = select._pack
    monkeypatch.setattr(select, "_pack", lambda d: None if d is None else packed(d) + (_Counted(),))
    _Counted.n = 0
    with ProcessPoolExecutor(2) as ex:
        s = scan(oe_data(2, 300), "OE", nb=range(1, 4), nf=range(1, 4), nk=1, executor=ex)
    assert len(s.table) == 9 and all(r["error"] is None for r in s.table)
    assert _Counted.n == 2  # two workers, nine candidates: the data were sent twice


def _counts(seen, total):
    return [int(m.split(": ")[1].split(" of ")[0]) for _f, m in seen if f" of {total} " in m]


def test_progress_per_candidate_on_a_thread_pool(monkeypatch):
    """Issue 30 item 8: on a pool of two workers the progress went 0 -> 50 % -> done (one report
    per worker's chunk); now it counts the candidates as the workers finish them."""
    import time

    run = select._run_candidates

    def slow(*a):   # candidates that take longer than the scan's 0.2 s look at the counts
        time.sleep(0.25)
        return run(*a)
    monkeypatch.setattr(select, "_run_candidates", slow)
    seen = []
    with ThreadPoolExecutor(2) as ex:
        s = scan(oe_data(4, 300), "OE", nb=range(1, 4), nf=range(1, 4), nk=1, executor=ex,
                 progress=lambda f, m: seen.append((f, m)))
    counts = _counts(seen, 9)
    assert not s.cancelled and counts[-1] == 9 and counts == sorted(counts)
    assert len(set(counts)) >= 4, counts   # the two chunks' ends alone gave two


def test_progress_counts_on_a_process_pool():
    """The same counts from worker processes (shared memory): every candidate counted, in order."""
    seen = []
    with ProcessPoolExecutor(2) as ex:
        s = scan(oe_data(4, 300), "OE", nb=range(1, 4), nf=range(1, 4), nk=1, executor=ex,
                 progress=lambda f, m: seen.append((f, m)))
    counts = _counts(seen, 9)
    assert not s.cancelled and counts and counts[-1] == 9 and counts == sorted(counts)
    assert all(r["error"] is None for r in s.table)


def test_cancel_on_a_pool_stops_the_workers_and_keeps_finished_rows():
    calls = []

    def progress(frac, msg):
        calls.append(frac)
        return False   # stop at the first report

    with ThreadPoolExecutor(2) as ex:
        s = scan(oe_data(3, 300), "OE", nb=range(1, 5), nf=range(1, 5), nk=1, executor=ex, progress=progress)
    assert s.cancelled and len(calls) == 1
    assert all(r["error"] in (None, "cancelled") for r in s.table)
    assert sum(r["error"] == "cancelled" for r in s.table) >= 1
