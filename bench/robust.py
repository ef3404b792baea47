"""Speed of the robust-performance test and of the robust design on the maglev case (not a test).

    python -m bench.robust

Setup: the simulated maglev experiment (engines.scenarios, seed 0), steps 2-5 (ARMAX filter,
tailor-made filtered LS, 99 % ellipse), region D(0.05, 0.7) and the step-7 design with integral
action. Prints

* the exact zero-exclusion margin ``robust_margin`` (2,000 boundary points + refinement) next to
  a brute-force check that samples 10,000 plants from the ellipse (batched companion
  eigenvalues, and a plain loop of ``numpy.roots``), as time ratios;
* a brute-force estimate of the margin itself (bisection on the ellipse scale, 10,000 boundary
  plants per step) against the exact value;
* the time of ``design`` for the slow (99 %, D(0.05, 0.7), R_fix = 1 - q^-1) and the fast
  (90 %, D(0.2, 0.7), R_fix = 1 - 0.96 q^-1, S_fix = 1 + q^-1) specifications of [HVB] §6.
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from engines.robust import (  # noqa: E402
    DRegion, Ellipsoid, closed_loop_poly, data_filter, design, ellipsoid, filtered_ls, robust_margin,
    sample_check,
)
from engines.scenarios import maglev_experiment  # noqa: E402
from bench.timing import best_of  # noqa: E402




def _loop_check(K, thetas, D):
    """Naive brute force: one numpy.roots call per sampled plant."""
    bad = 0
    for th in thetas:
        bad += not np.all(D.contains(np.roots(closed_loop_poly(th, K))))
    return bad


def _brute_margin(K, ell, D, n=10_000, steps=20):
    """Largest ellipse scale with no sampled boundary plant outside D (bisection)."""
    lo, hi = 0.0, 4.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        sc = sample_check(K, Ellipsoid(ell.center, ell.P * mid * mid, structure=ell.structure), D, n=n,
                          surface_fraction=1.0, seed=1)
        lo, hi = (mid, hi) if sc.all_inside else (lo, mid)
    return lo


def main():
    data, info = maglev_experiment(seed=0)
    K0 = info["controller"]
    F = data_filter(data, K0, "armax", 2)
    ls = filtered_ls(data, K0, F, "maglev")
    e99, e90 = ellipsoid(ls, 0.99), ellipsoid(ls, 0.90)
    D1, D2 = DRegion(0.05, 0.7), DRegion(0.2, 0.7)
    print(f"maglev seed 0: theta-hat = {np.round(ls.theta, 4).tolist()}, N = {ls.N}")

    t_slow, slow = best_of(lambda: design(ls.theta, e99, D1, Rfix=[1, -1]), 3)
    K = slow.controller
    t_mu, mu = best_of(lambda: robust_margin(K, ls.theta, e99, D1, n=2000), 20)
    t_sc, sc = best_of(lambda: sample_check(K, e99, D1, n=10_000, seed=0), 5)
    thetas = sc.thetas
    t_loop, bad = best_of(lambda: _loop_check(K, thetas, D1), 1)
    t_bm, mu_b = best_of(lambda: _brute_margin(K, e99, D1), 1)
    print("\nrobust-performance test of the slow design (99 % ellipse, D(0.05, 0.7))")
    print(f"{'method':52s} {'time':>10s} {'ratio':>8s}  result")
    print(f"{'robust_margin, 2,000 boundary points + refinement':52s} {t_mu * 1e3:8.2f}ms {1.0:8.1f}  mu = {mu:.4f}")
    print(f"{'brute force, 10,000 plants, batched eigenvalues':52s} {t_sc * 1e3:8.2f}ms {t_sc / t_mu:8.1f}  "
          f"{sc.n_outside} outside D")
    print(f"{'brute force, 10,000 plants, loop of numpy.roots':52s} {t_loop * 1e3:8.2f}ms {t_loop / t_mu:8.1f}  "
          f"{bad} outside D")
    print(f"{'brute-force margin (bisection, 20 x 10,000 plants)':52s} {t_bm * 1e3:8.2f}ms {t_bm / t_mu:8.1f}  "
          f"mu ~ {mu_b:.4f} (exact {mu:.4f}, rel. diff {abs(mu_b - mu) / mu:.1e})")

    t_fast, fast = best_of(lambda: design(ls.theta, e90, D2, Rfix=[1, -0.96], Sfix=[1, 1]), 1)
    print("\nstep-7 design (Nelder-Mead search over the nominal poles, exact margin as objective)")
    for label, t, res in (("slow: 99 %, D(0.05, 0.7), R_fix = 1 - q^-1", t_slow, slow),
                          ("fast: 90 %, D(0.2, 0.7), R_fix = 1 - 0.96 q^-1, S_fix = 1 + q^-1", t_fast, fast)):
        print(f"{label:64s} {t:7.2f}s  margin {res.margin:.3f}  {res.evaluations} evaluations  "
              f"({t / max(res.evaluations, 1) * 1e3:.2f} ms each); poles {np.round(res.poles, 4).tolist()}")
        chk = sample_check(res.controller, e99 if res is slow else e90, D1 if res is slow else D2, n=10_000)
        print(f"{'':64s} brute-force check: {chk.n_outside} of 10,000 sampled plants outside D")


if __name__ == "__main__":
    main()
