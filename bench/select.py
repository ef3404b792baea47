"""Order scans (engines.select.scan), side by side (not a test).

1. ARX scan of a grid of orders: the scan (one matrix of lagged sums for every candidate) vs
   fitting each candidate separately with ``ARX.fit`` (which also simulates the model for its fit
   and builds the python-control model; measured on the 4x4x4 sub-grid and scaled per candidate)
   vs SIPPY's ARX (at N = 1e5 on the 3x3x3 sub-grid, identboard's scan timed on the same; then
   extrapolated linearly in candidates and N, stated as such).
2. OE scan in-process vs a 2-worker ``ProcessPoolExecutor`` vs a 2-worker Dask ``LocalCluster``
   (processes), the same table in all three (checked).

    python -m bench.select                 # N = 1e6 ARX scan 10x10x10, OE 4x4 grid at N = 2e5
    python -m bench.select --quick         # smaller sizes

BLAS is pinned to one thread (environment, before numpy is imported); times are the best of a
few interleaved runs.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402
from scipy.signal import lfilter  # noqa: E402

from bench.timing import best_of  # noqa: E402
from engines.data import TimeData  # noqa: E402
from engines.estimate.structures import ARX  # noqa: E402
from engines.estimate.select import scan  # noqa: E402

B0, A0 = [0, 1.0, 0.5], [1, -1.5, 0.7]


def _data(N, seed=0, arx=True):
    rng = np.random.default_rng(seed)
    u, e = rng.standard_normal(N), 0.3 * rng.standard_normal(N)
    y = lfilter(B0, A0, u) + (lfilter([1], A0, e) if arx else e)
    return TimeData(u, y, name=f"N={N}")


def _separately(d, na, nb, nk):
    out = []
    for a in na:
        for b in nb:
            for k in nk:
                out.append(ARX(a, b, k).fit(d).loss)
    return out


def _sippy_grid(d, na, nb, nk):
    from sippy_unipi import system_identification

    for a in na:
        for b in nb:
            for k in nk:
                with contextlib.redirect_stdout(io.StringIO()):
                    system_identification(d.y, d.u, "ARX", ARX_orders=[a, b, k - 1])


def arx_part(N, grid, sippy_N, sippy_grid, repeat):
    d = _data(N)
    na = nb = nk = range(1, grid + 1)
    n_cand = grid ** 3
    t_scan, sc = best_of(lambda: scan(d, "ARX", na=na, nb=nb, nk=nk), repeat)
    # fitting every candidate separately takes minutes at this size: once, on the sub-grid of
    # na, nb, nk <= sep_grid, extrapolated per candidate (each ARX.fit costs about the same)
    g = range(1, min(grid, 4) + 1)
    t_sep_sub, _ = best_of(lambda: _separately(d, g, g, g), 1)
    t_sep = t_sep_sub / len(g) ** 3 * n_cand
    b = sc.table[sc.best_index]
    print(f"ARX scan {grid}x{grid}x{grid} = {n_cand} candidates, N = {N:.0e}: scan {t_scan:.3f} s; "
          f"ARX.fit of each candidate {t_sep:.1f} s (measured on the {len(g)}^3 sub-grid: {t_sep_sub:.2f} s, "
          f"scaled per candidate; {t_sep / t_scan:.0f}x the scan); "
          f"best na={b['na']} nb={b['nb']} nk={b['nk']}")
    import importlib.util

    if importlib.util.find_spec("sippy_unipi") is None:
        print("SIPPY not installed (pip install 'identboard[bench]'): skipped")
        return
    ds = _data(sippy_N)
    g = range(1, sippy_grid + 1)
    n_s = sippy_grid ** 3
    t_sip, _ = best_of(lambda: _sippy_grid(ds, g, g, g), 1)
    t_scan_s, _ = best_of(lambda: scan(ds, "ARX", na=g, nb=g, nk=g), repeat)
    per_sip = t_sip / n_s
    per_scan_full = t_scan / n_cand
    print(f"SIPPY ARX on the {sippy_grid}^3 = {n_s} sub-grid, N = {sippy_N:.0e}: {t_sip:.2f} s "
          f"({per_sip * 1e3:.1f} ms per candidate); identboard scan of the same sub-grid and N: "
          f"{t_scan_s:.4f} s ({t_sip / t_scan_s:.0f}x faster)")
    est_full = per_sip * n_cand * (N / sippy_N)
    print(f"  SIPPY extrapolated to the full grid at N = {N:.0e} (linear in candidates and N): "
          f"~{est_full:.0f} s, {est_full / t_scan:.0f}x the scan ({per_scan_full * 1e3:.2f} ms per candidate)")


def oe_part(N, grid, repeat):
    from concurrent.futures import ProcessPoolExecutor

    d = _data(N, arx=False)
    orders = dict(nb=range(1, grid + 1), nf=range(1, grid + 1), nk=1)
    times = {"in-process": None, "process pool (2)": None, "Dask LocalCluster (2)": None}
    tables = {}
    with contextlib.ExitStack() as stack:
        pool = stack.enter_context(ProcessPoolExecutor(2))
        client = None
        try:
            import distributed

            cluster = stack.enter_context(distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                                                   dashboard_address=None))
            client = stack.enter_context(distributed.Client(cluster))
        except ImportError:
            times.pop("Dask LocalCluster (2)")
        ex = {"in-process": None, "process pool (2)": pool, "Dask LocalCluster (2)": client}
        scan(d, "OE", nb=1, nf=1, nk=1, executor=pool)  # start the workers before timing
        if client is not None:
            scan(d, "OE", nb=1, nf=1, nk=1, executor=client)
        for _ in range(repeat):  # interleaved
            for k in times:
                t, sc = best_of(lambda: scan(d, "OE", executor=ex[k], **orders), 1)
                times[k] = t if times[k] is None else min(times[k], t)
                tables[k] = sc.table
    same = all(tables[k] == tables["in-process"] for k in tables)
    base = times["in-process"]
    print(f"OE scan {grid}x{grid} = {grid * grid} candidates, N = {N:.0e} (identical tables: {same}):")
    for k, t in times.items():
        print(f"  {k:24s} {t:7.2f} s   speed-up {base / t:4.2f}x")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    if a.quick:
        arx_part(100_000, 6, 20_000, 2, a.repeat)
        oe_part(5000, 3, a.repeat)
    else:
        arx_part(1_000_000, 10, 100_000, 3, a.repeat)
        oe_part(200_000, 4, a.repeat)


if __name__ == "__main__":
    main()
