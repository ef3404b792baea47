"""Monte-Carlo study: the coprime-factor method with N4SID on issue 27's unstable 2x2 loop.

The loop of ``tests/test_subspace_unstable.py`` (``_mimo_loop``: plant poles 1.1 and
0.7 +- 0.3i, innovation noise sigma 0.5, a stable 2-state controller) is fitted by
``closid.coprime(data, controller, N4SID(5))`` at N and 10 N samples, seeds 0..S-1. Per seed two
errors, both relative to the truth on the grid of ``tests/test_mimo_unstable.py`` (30 points,
0.05 to 3 rad/sample):

* ``plant``: ``|P_hat - P_o| / |P_o|``, the test's ``_rel_err``;
* ``factors``: the identified object ``(N, D)`` against ``(P_o S_o, S_o)`` (the controller is
  stable, so the auxiliary model is zero and ``x = r``).

Printed: per N the RMS, median, mean and maximum of each error over the seeds, and the unstable
plant pole's mean and standard deviation (the plant error follows its error: with the pole at
distance 0.11 from ``e^{0.05i}`` the low end of the grid makes the plant error one scalar, which
is heavy-tailed at short records); then, per statistic, its ratio from N to 10 N over all seeds
and the fraction of bootstrap sets (``--boot`` draws of ``--test-seeds`` seeds per N, with
replacement; default 12 + 2, the test's) whose ratio lies in the issue's band 2.5-4.5, and the
fraction in which all of ``test_coprime_n4sid_unstable_plant_consistent``'s assertions hold. The
exit code is 0 whatever the figures (a study, not a test). BLAS is pinned to one thread before
numpy is imported.

Run: ``python -m bench.coprime_consistency`` (30 seeds at N = 2,000 and 20,000: about 2 minutes
on the 2-core development machine, most of it the 20,000-sample fits; the test's figures come
from ``--seeds 60 --seeds-long 40``, 3 minutes). ``--save FILE.npz`` keeps the per-seed errors
and ``--load FILE.npz`` prints the tables from them without fitting.
"""
from __future__ import annotations

from bench.timing import pin_threads

pin_threads()

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from engines import closid  # noqa: E402
from engines.estimate import N4SID  # noqa: E402
from engines.lti import freqresp  # noqa: E402
from tests.test_mimo_unstable import G0, KC, OBJ0, W  # noqa: E402  (the test's loop and truth)
from tests.test_subspace_unstable import _A, _mimo_loop  # noqa: E402

BAND = (2.5, 4.5)
STATS = {"rms": lambda e: float(np.sqrt(np.mean(np.square(e)))), "median": lambda e: float(np.median(e)),
         "mean": lambda e: float(np.mean(e))}


def run(N, seeds):
    """Per seed: plant error, factor error, the estimate's unstable pole (real part)."""
    out = np.empty((seeds, 3))
    for s in range(seeds):
        est = closid.coprime(_mimo_loop(N, s, sigma=0.5), KC, N4SID(5))
        Nh, Dh = est.details["object"]
        ND = np.concatenate([freqresp(Nh, W), freqresp(Dh, W)], axis=0)
        ev = np.linalg.eigvals(est.model.A)
        out[s] = (np.linalg.norm(freqresp(est.model, W) - G0) / np.linalg.norm(G0),
                  np.linalg.norm(ND - OBJ0) / np.linalg.norm(OBJ0), ev[np.argmax(ev.real)].real)
    return out


def table(res, N, boot, k_short, k_long, rng):
    """Print the per-N summary and the ratio / bootstrap table."""
    p_true = float(np.max(np.linalg.eigvals(_A).real))
    print(f"| N       | seeds | error   |    RMS |  median |   mean |    max | pole mean (true {p_true}) | pole std |")
    print("|---------|-------|---------|--------|---------|--------|--------|-----------------------|----------|")
    for n in (N, 10 * N):
        r = res[n]
        for j, what in ((0, "plant"), (1, "factors")):
            e = r[:, j]
            pole = f"{r[:, 2].mean():21.4f} | {r[:, 2].std():8.4f}" if j == 0 else f"{'':21} | {'':8}"
            print(f"| {n:7d} | {r.shape[0]:5d} | {what:7} | {STATS['rms'](e):6.4f} | {np.median(e):7.4f} | "
                  f"{e.mean():6.4f} | {e.max():6.4f} | {pole} |")
    print(f"\nratio N = {N} -> {10 * N}; bootstrap: {boot} sets of {k_short} + {k_long} seeds "
          f"(with replacement), fraction with the ratio in {BAND[0]}-{BAND[1]}, and above 1.5")
    print("| error   | statistic | ratio (all seeds) | in band | > 1.5 | 5-95 % of bootstrap ratios |")
    print("|---------|-----------|-------------------|---------|-------|----------------------------|")
    # the same draws for every row, so the joint fraction of the test's assertions is consistent
    ia = rng.integers(0, res[N].shape[0], (boot, k_short))
    ib = rng.integers(0, res[10 * N].shape[0], (boot, k_long))
    for j, what in ((0, "plant"), (1, "factors")):
        a, b = res[N][:, j], res[10 * N][:, j]
        for name, f in STATS.items():
            rat = np.array([f(a[i]) / f(b[k]) for i, k in zip(ia, ib)])
            inside = np.mean((rat > BAND[0]) & (rat < BAND[1]))
            lo, hi = np.quantile(rat, [0.05, 0.95])
            print(f"| {what:7} | {name:9} | {f(a) / f(b):17.2f} | {inside:7.1%} | {np.mean(rat > 1.5):5.1%} | "
                  f"{lo:12.2f} - {hi:<11.2f} |")
    rms = STATS["rms"]
    ok = [BAND[0] < rms(res[N][i, 1]) / rms(res[10 * N][k, 1]) < BAND[1]
          and rms(res[N][i, 0]) / rms(res[10 * N][k, 0]) > 1.5 and rms(res[10 * N][k, 0]) < 0.07
          for i, k in zip(ia, ib)]
    print(f"\nthe test's assertions (factor RMS ratio in the band, plant RMS ratio > 1.5, plant RMS at "
          f"{10 * N} < 0.07) all hold in {np.mean(ok):.1%} of the bootstrap sets")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--N", type=int, default=2000, help="the short record (the long one is 10 N)")
    ap.add_argument("--seeds", type=int, default=30, help="seeds at N")
    ap.add_argument("--seeds-long", type=int, default=30, help="seeds at 10 N")
    ap.add_argument("--test-seeds", type=int, nargs=2, default=(12, 2), metavar=("SHORT", "LONG"),
                    help="bootstrap set sizes at N and 10 N (the test's)")
    ap.add_argument("--boot", type=int, default=4000, help="bootstrap sets")
    ap.add_argument("--save", help="keep the per-seed errors in this .npz")
    ap.add_argument("--load", help="per-seed errors from a --save file (no fitting)")
    a = ap.parse_args(argv)
    if a.load:
        z = np.load(a.load)
        N = int(z["N"])
        res = {N: z["short"], 10 * N: z["long"]}
    else:
        N = a.N
        res = {}
        for n, s in ((N, a.seeds), (10 * N, a.seeds_long)):
            t0 = time.perf_counter()
            res[n] = run(n, s)
            print(f"N = {n}: {s} fits in {time.perf_counter() - t0:.0f} s")
        if a.save:
            np.savez(a.save, N=N, short=res[N], long=res[10 * N])
    table(res, N, a.boot, *a.test_seeds, np.random.default_rng(0))


if __name__ == "__main__":
    main()
