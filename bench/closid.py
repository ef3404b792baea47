"""Benchmark of engines.closid: each CLOSID method on N = 10^5 samples, low orders.

Prints the time per method and, as a ratio, against the open-loop estimate it delegates to (the
same structure fitted once to the method's own x -> z signals). Run:

    python -m bench.closid [N]

Not part of the test run; times are noisy, compare the ratios of one run.

    python -m bench.closid mimo [N]

runs the multivariable methods (issue 15) on a 2 x 2 and a 3 x 3 loop (one unstable plant pole,
diagonal PI controllers, coloured noise, r1 on every input): each method against the open-loop
estimate(s) it delegates to on its own x -> z signals, method and reference interleaved, best of
5, BLAS pinned to one thread.
"""
from __future__ import annotations

import os
import sys
import time
import warnings

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")   # before numpy is imported: one BLAS thread, comparable ratios

import numpy as np

from engines import closid as cl
from engines import estimate as est
from engines.correlation import default_lag
from engines.data import TimeData
from engines.lti import freqresp, loop_ss, lsim, tf_q
from bench.timing import best_of




def main(N=100_000):
    warnings.simplefilter("ignore")
    rng = np.random.default_rng(0)
    plant = tf_q([0, 0.9217, 0.9217], [1, -2.0203, 1])     # maglev, ALGORITHMS §5.8
    C = tf_q([0.1344, -0.091], [1, -0.11])
    PI = tf_q([0.3, -0.2], [1, -1.0])
    stable_plant = tf_q([0, 0.5, 0.3], [1, -1.2, 0.5])
    r1 = rng.standard_normal(N)
    v = np.convolve(rng.standard_normal(N + 200) * 0.3, 0.9 ** np.arange(200))[200:N + 200]

    def data(G, K):
        yu = lsim(loop_ss(G, K, with_noise=True), np.column_stack([0 * r1, r1, v]))
        return TimeData(yu[:, 1], yu[:, 0], r1=r1, name="bench")

    d = data(plant, C)
    dpi = data(stable_plant, PI)
    w = np.linspace(0.05, 3, 20)
    rows = []

    def add(name, method, ref_name, ref, true):
        tm, e = best_of(method)
        tr, _ = best_of(ref)
        if hasattr(e.model, "frdata"):  # FRD: compare on its own grid, where the plant is not tiny
            om = e.model.omega
            H, T = np.asarray(e.model.frdata).reshape(-1), freqresp(true, om)[0, 0]
            err = float(np.median(np.abs(H - T) / np.abs(T)))
        else:
            err = np.max(np.abs(freqresp(e.model, w)[0, 0] - freqresp(true, w)[0, 0]) / np.abs(freqresp(true, w)[0, 0]))
        rows.append((name, tm, ref_name, tr, tm / tr, err))

    # indirect: OE of r -> y
    add("indirect OE(3,3,1)", lambda: cl.indirect(d, C, est.OE(3, 3, 1)),
        "OE(3,3,1) r->y", lambda: est.OE(3, 3, 1).fit(r1, d.y), plant)
    add("indirect ARX(3,3,1)", lambda: cl.indirect(d, C, est.ARX(3, 3, 1)),
        "ARX(3,3,1) r->y", lambda: est.ARX(3, 3, 1).fit(r1, d.y), plant)
    # two-stage: FIR(40) + OE(2,2,1) (stable plant: OE cannot follow the unstable maglev)
    e2 = cl.two_stage(dpi, est.OE(2, 2, 1))
    x2 = e2.details["x"]
    add("two_stage FIR(40)+OE(2,2,1)", lambda: cl.two_stage(dpi, est.OE(2, 2, 1)),
        "FIR(40) r->u + OE(2,2,1) x->y",
        lambda: (est.FIR(40, 0).fit(r1, dpi.u), est.OE(2, 2, 1).fit(x2, dpi.y)), stable_plant)
    # tailor-made: own PEM; reference = a direct OE of the same size (u -> y)
    add("tailor_made(2,2)", lambda: cl.tailor_made(d, C, 2, 2),
        "OE(2,2,1) u->y (direct)", lambda: est.OE(2, 2, 1).fit(d.u, d.y), plant)
    add("tailor_made(2,2) PI", lambda: cl.tailor_made(dpi, PI, 2, 2),
        "OE(2,2,1) u->y (direct)", lambda: est.OE(2, 2, 1).fit(dpi.u, dpi.y), stable_plant)
    # dual-Youla: OE of x -> z (normalised factors)
    ed = cl.dual_youla(d, C, est.OE(3, 3, 1))
    add("dual_youla OE(3,3,1)", lambda: cl.dual_youla(d, C, est.OE(3, 3, 1)),
        "OE(3,3,1) x->z", lambda: est.OE(3, 3, 1).fit(ed.details["x"], ed.details["z"]), plant)
    edp = cl.dual_youla(dpi, PI, est.OE(4, 4, 1))
    add("dual_youla OE(4,4,1) PI", lambda: cl.dual_youla(dpi, PI, est.OE(4, 4, 1)),
        "OE(4,4,1) x->z", lambda: est.OE(4, 4, 1).fit(edp.details["x"], edp.details["z"]), stable_plant)
    # coprime: own common-denominator SIMO fit; reference = OE of the same order on one channel
    ec = cl.coprime(d, C, est.OE(3, 3, 1))
    add("coprime OE(3,3,1)", lambda: cl.coprime(d, C, est.OE(3, 3, 1)),
        "OE(3,3,1) x->y (one channel)", lambda: est.OE(3, 3, 1).fit(ec.details["x"], d.y), plant)
    add("coprime ARX(3,3,1)", lambda: cl.coprime(d, C, est.ARX(3, 3, 1)),
        "ARX(3,3,1) x->y (one channel)", lambda: est.ARX(3, 3, 1).fit(ec.details["x"], d.y), plant)
    # spectral
    add(f"spectral (B-T, M = {default_lag(N)})", lambda: cl.spectral(d),
        "estimate.spectral r->y", lambda: est.spectral(r1, d.y), plant)

    print(f"CLOSID methods, N = {N}, maglev loop (and a PI loop), coloured noise; best of 3")
    print("rel. err: max over 20 frequencies of |G_hat - G|/|G| (spectral: median over its grid)")
    print(f"{'method':32s} {'time':>8s}   {'reference (open-loop estimate)':34s} {'time':>8s} {'ratio':>6s}  {'rel. err':>12s}")
    for name, tm, rn, tr, ratio, err in rows:
        print(f"{name:32s} {tm * 1e3:7.1f}ms   {rn:34s} {tr * 1e3:7.1f}ms {ratio:6.2f}  {err:12.3g}")


def _interleaved(fa, fb, repeat=5):
    """Best times of ``fa`` and ``fb`` run alternately (drifts of a shared machine hit both)."""
    ta = tb = float("inf")
    ra = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        ra = fa()
        ta = min(ta, time.perf_counter() - t0)
        t0 = time.perf_counter()
        fb()
        tb = min(tb, time.perf_counter() - t0)
    return ta, tb, ra


def mimo_loop(n, N, seed=0):
    """n x n plant with one unstable pole (1.1), diagonal PI controller, coloured noise, r1 on all inputs."""
    import control

    A = np.diag(np.r_[1.1, np.linspace(0.6, 0.4, n - 1)]) + np.diag(np.full(n - 1, 0.2), 1)
    B = np.eye(n) + 0.2 * np.roll(np.eye(n), 1, axis=1)
    P = control.ss(A, B, np.eye(n) + 0.1 * np.roll(np.eye(n), -1, axis=1), np.zeros((n, n)), 1.0)
    K = control.ss(np.eye(n), np.eye(n), 0.25 * np.eye(n), 0.7 * np.eye(n), 1.0)
    rng = np.random.default_rng(seed)
    r1 = rng.standard_normal((N, n))
    from scipy.signal import lfilter
    v = lfilter([1.0], [1.0, -0.9], 0.05 * rng.standard_normal((N, n)), axis=0)
    yu = lsim(loop_ss(P, K, with_noise=True), np.hstack([np.zeros((N, n)), r1, v]))
    return TimeData(yu[:, n:], yu[:, :n], r1=r1, name=f"bench {n}x{n}"), P, K


def mimo(N=100_000):
    from engines.closid.mimo import fit_rows

    warnings.simplefilter("ignore")
    print(f"MIMO CLOSID methods, N = {N}, n x n loops (unstable pole, diagonal PI, coloured noise, r1); "
          "interleaved best of 5, one BLAS thread")
    print(f"{'loop':5s} {'method':30s} {'time':>9s}   {'reference (open-loop on x -> z)':36s} {'time':>9s} "
          f"{'ratio':>6s} {'rel.err':>8s}")
    for n in (2, 3):
        d, P, K = mimo_loop(n, N)
        na_obj = 2 if n == 2 else 2        # object order n_P + n_C = 2n: left MFD degree 2
        w = np.linspace(0.05, 3, 20)

        def err(G):
            if hasattr(G, "frdata"):
                H = np.moveaxis(np.asarray(G.frdata), 2, 0)
                T = np.moveaxis(freqresp(P, G.omega), 2, 0)
                return float(np.median(np.abs(H - T).max(axis=(1, 2)) / np.abs(T).max(axis=(1, 2))))
            return float(np.abs(freqresp(G, w) - freqresp(P, w)).max() / np.abs(freqresp(P, w)).max())

        cases = []
        s_gs = est.ARX(na_obj, na_obj, 1)
        e = cl.indirect(d, K, s_gs, object="GS")
        cases.append((f"indirect GS ARX({na_obj},{na_obj},1)", lambda: cl.indirect(d, K, s_gs, object="GS"),
                      "ARX r -> y", lambda x=e.details["x"], z=e.details["z"]: s_gs.fit(x, z)))
        s_s = est.ARX(na_obj, na_obj + 1, 0)
        e = cl.indirect(d, K, s_s, object="S")
        cases.append((f"indirect S ARX({na_obj},{na_obj + 1},0)", lambda: cl.indirect(d, K, s_s, object="S"),
                      "ARX r -> u", lambda x=e.details["x"], z=e.details["z"]: s_s.fit(x, z)))
        sens, st2 = est.FIR(40, 0), est.ARX(1, 1, 1)
        e = cl.two_stage(d, st2, sensitivity=sens)
        cases.append(("two_stage FIR(40)+ARX(1,1,1)", lambda: cl.two_stage(d, st2, sensitivity=sens),
                      "FIR r -> u + ARX x -> y",
                      lambda x=e.details["x"]: (sens.fit(d.r1, d.u), st2.fit(x, d.y))))
        s_dy = est.ARX(3, 3, 1)
        e = cl.dual_youla(d, K, s_dy)
        cases.append(("dual_youla ARX(3,3,1)", lambda: cl.dual_youla(d, K, s_dy),
                      "ARX x -> z", lambda x=e.details["x"], z=e.details["z"]: s_dy.fit(x, z)))
        s_cp = est.ARX(3 * n, 3 * n + 1, 0)
        e = cl.coprime(d, K, s_cp)
        zs = e.details["z"] / e.details["scales"]
        cases.append((f"coprime ARX({3 * n},{3 * n + 1},0) rows", lambda: cl.coprime(d, K, s_cp),
                      "ARX x -> (y, u), per row", lambda x=e.details["x"]: fit_rows(s_cp, x, zs, 1.0, "ref")))
        cases.append((f"spectral (B-T, M = {default_lag(N)})", lambda: cl.spectral(d),
                      "estimate.spectral r1_1 -> y_1", lambda: est.spectral(d.r1[:, 0], d.y[:, 0])))
        for name, fm, rname, fr in cases:
            tm, tr, e = _interleaved(fm, fr)
            print(f"{n}x{n}   {name:30s} {tm * 1e3:8.1f}ms   {rname:36s} {tr * 1e3:8.1f}ms {tm / tr:6.2f} "
                  f"{err(e.model):8.3g}")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "mimo":
        mimo(int(float(sys.argv[2])) if len(sys.argv) > 2 else 100_000)
    else:
        main(int(float(sys.argv[1])) if len(sys.argv) > 1 else 100_000)
