"""Benchmark of engines.closid: each CLOSID method on N = 10^5 samples, low orders.

Prints the time per method and, as a ratio, against the open-loop estimate it delegates to (the
same structure fitted once to the method's own x -> z signals). Run:

    python -m bench.closid [N]

Not part of the test run; times are noisy, compare the ratios of one run.
"""
from __future__ import annotations

import sys
import warnings

import numpy as np

from engines import closid as cl
from engines import estimate as est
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
    add("spectral (Blackman-Tukey)", lambda: cl.spectral(d),
        "estimate.spectral r->y", lambda: est.spectral(r1, d.y), plant)

    print(f"CLOSID methods, N = {N}, maglev loop (and a PI loop), coloured noise; best of 3")
    print("rel. err: max over 20 frequencies of |G_hat - G|/|G| (spectral: median over its grid)")
    print(f"{'method':32s} {'time':>8s}   {'reference (open-loop estimate)':34s} {'time':>8s} {'ratio':>6s}  {'rel. err':>12s}")
    for name, tm, rn, tr, ratio, err in rows:
        print(f"{name:32s} {tm * 1e3:7.1f}ms   {rn:34s} {tr * 1e3:7.1f}ms {ratio:6.2f}  {err:12.3g}")


if __name__ == "__main__":
    main(int(float(sys.argv[1])) if len(sys.argv) > 1 else 100_000)
