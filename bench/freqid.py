"""Side-by-side benchmark: engines.freqid.fit_ls against scikit-rf's VectorFitting.

Continuous-time rational fits with the **same number of poles** and the absolute (unweighted)
error for both (VectorFitting minimises the absolute error; ``fit_ls(..., weight="none")``), both
biproper (VectorFitting's constant term; ``nb = na``), both **stable** (VectorFitting flips
unstable poles at every iteration; ``fit_ls(..., stable="enforce")`` does the same).

Cases
-----
1. every measured network that scikit-rf ships (``skrf/data/*.s?p``) and the four public measured
   networks of ``shared/data/networks/`` beside the repository (an attenuator, a step attenuator,
   a PCB stripline of 7,000 points, a cable; ``IDENTBOARD_NETWORKS`` names another folder; issue
   27 item 7): elements S11 and S21 (S11 for one-ports), each fitted at the order that
   ``VectorFitting.auto_fit()`` picks for it (chosen once, untimed); VectorFitting then runs with
   that number of real and complex poles; likewise the further public networks of
   ``bench/networks_extra`` (the 190 GHz transmitter's S21 of scikit-rf's documentation; its
   README names the source);
2. a synthetic narrow-passband filter (:func:`bandpass`, 1,001 points, 21 poles: the stand-in for
   issue 27's surface-acoustic-wave filter) and synthetic responses: orders 20, 40, 60, 100 x
   1,000 and 10,000 frequencies x a GHz band
   (0.1-20 GHz, linear grid) and a mechanical band (1-1000 Hz, log grid); lightly damped pairs
   (damping 0.5-5 %) log-spread over the band, random residues, 1 % complex noise.

Per case: RMS error of each (over frequencies, |G - P|), the ratio ours / VF (<= 1: ours as
accurate or better), best wall time of interleaved runs (VF, ours, VF pinned, ours pinned, ...;
one untimed run of each first; 15 runs for cases under 0.1 s, one for those over 10 s, else 2-3)
**as installed** (BLAS with its own threads; fit_ls limits itself to one, engines.threads) and
**pinned** (one BLAS thread for both, bench.timing.pinned), the ratios ours / VF (<= 1: ours as
fast or faster) both ways, ours as installed / pinned, and whether each model is stable. (Our
run as installed follows VectorFitting's, whose BLAS threads may still spin: if anything, it
is timed at a disadvantage.)

Run: ``python -m bench.freqid`` (a few minutes; ``--quick`` for the measured networks and the
order-20 synthetic cases only; ``--busy`` with one core kept busy by a background process;
further words select the cases whose name contains one of them, e.g.
``python -m bench.freqid ind.s2p "synthetic 40"``).

``python -m bench.freqid --threads``: the figure of issue 25, fit_ls on the measured networks
with one core busy, in three ways interleaved in one process: as installed (the engines' limit
on), with the limit off (``IDENTBOARD_BLAS_THREADS=off``: BLAS threads as installed everywhere,
the engines before the limit) and pinned; best of 7 (of 2 for cases over a second), 0.2 s
between runs for the BLAS threads of the one before to go idle.
"""
from __future__ import annotations

import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from bench.timing import blas_threads, busy_core, installed_and_pinned, interleaved, limit_off, pinned
from engines.data import FreqData
from engines.freqid.ls import fit_ls
from engines.lti import freqresp


def networks_folder():
    """The folder of the public measured networks (issue 27 item 7), or None if it is absent.

    ``IDENTBOARD_NETWORKS`` if set, else ``shared/data/networks`` beside the repository (a clone
    with shared/ beside it, or a worktree one level further down).
    """
    env = os.environ.get("IDENTBOARD_NETWORKS")
    root = Path(__file__).resolve().parents[1]
    for folder in ([Path(env)] if env else [root.parent / "shared" / "data" / "networks",
                                            root.parent.parent / "shared" / "data" / "networks"]):
        if folder.is_dir():
            return folder
    return None


def measured_networks(skrf):
    """(name, path) of every measured network of the bench: scikit-rf's, the shared ones, then
    those of ``bench/networks_extra``."""
    folder = os.path.join(os.path.dirname(skrf.__file__), "data")
    out = [(fn, os.path.join(folder, fn)) for fn in sorted(os.listdir(folder))]
    shared = networks_folder()
    if shared is not None:
        out += [(fn, str(shared / fn)) for fn in sorted(os.listdir(shared))]
    # the repository's own further public networks (bench/networks_extra/README.md)
    extra = Path(__file__).resolve().parent / "networks_extra"
    if extra.is_dir():
        out += [(fn, str(extra / fn)) for fn in sorted(os.listdir(extra))]
    return [(fn, p) for fn, p in out
            if len(os.path.splitext(fn)[1]) == 4 and os.path.splitext(fn)[1][1] == "s"
            and os.path.splitext(fn)[1][3] == "p"]


def elements(skrf, path):
    """The one-port elements of a network the bench fits: S11 and S21 (S11 of a one-port)."""
    net = skrf.Network(path)
    ij = [(0, 0)] if net.nports == 1 else [(0, 0), (1, 0)]
    return [(f"S{i + 1}{j + 1}", skrf.Network(frequency=net.frequency, s=net.s[:, i:i + 1, j:j + 1]))
            for i, j in ij]


def _rms(x):
    return float(np.sqrt(np.mean(np.abs(x) ** 2)))


def measured_cases(skrf, only=None):
    """(name, one-port network, (n_real, n_complex) of VectorFitting.auto_fit or its exception)
    of every measured element, those whose name contains a word of ``only`` if given."""
    for fn, path in measured_networks(skrf):
        for el, sub in elements(skrf, path):
            if only and not any(o in f"{fn} {el}" for o in only):
                continue
            try:
                order = _vf_order(skrf, sub)
            except Exception as exc:   # VectorFitting itself fails on some networks
                order = exc
            yield f"{fn} {el}", sub, order


def _vf_order(skrf, net):
    """(n_real, n_complex) that VectorFitting.auto_fit chooses for a one-port network."""
    from skrf.vectorFitting import VectorFitting

    vf = VectorFitting(net)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vf.auto_fit()
    return int(np.sum(vf.poles.imag == 0)), int(np.sum(vf.poles.imag > 0))


def _linear(f):
    d = np.diff(f)
    return bool(d.max() <= 3 * d.min())


def compare(skrf, name, f, H, n_real, n_cmplx, repeat):
    """One row of the table: VectorFitting and fit_ls on the same one-port response."""
    from skrf.vectorFitting import VectorFitting

    net = skrf.Network(frequency=skrf.Frequency.from_f(f, unit="hz"), s=H.reshape(-1, 1, 1))
    n = n_real + 2 * n_cmplx
    w = 2 * np.pi * f
    data = FreqData(w, H)
    spacing = "lin" if _linear(f) else "log"

    def run_vf():
        vf = VectorFitting(net)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            vf.vector_fit(n_poles_real=n_real, n_poles_cmplx=n_cmplx, init_pole_spacing=spacing)
        return vf

    def run_ours():
        return fit_ls(data, n, n, weight="none", stable="enforce")

    # short cases get more interleaved runs (best of 3 of a 3 ms fit is mostly noise); the
    # first run of each (module caches, LAPACK workspace queries) is not timed
    t0 = time.perf_counter()
    run_vf()
    run_ours()
    t_first = time.perf_counter() - t0
    if t_first < 0.1:
        repeat = max(repeat, 15)
    elif t_first > 10:   # the 7,000-point stripline: VectorFitting takes a minute as installed
        repeat = 1
    (tv, to), (tvp, top), (vf, est) = installed_and_pinned([run_vf, run_ours], repeat)
    rv = _rms(vf.get_model_response(0, 0, f) - H)
    ro = _rms(freqresp(est.model, w)[0, 0] - H)
    sv = bool(np.all(vf.poles.real < 0))
    so = bool(est.details["stability"]["stable"])
    row = (name, f.size, n, rv, ro / rv if rv > 0 else np.nan, 1e3 * tv, to / tv, so, sv, 1e3 * tvp, top / tvp,
           to / top)
    print(f"| {row[0]:<34} | {row[1]:>6} | {row[2]:>4} | {row[3]:9.3g} | {row[4]:9.6f} | "
          f"{row[5]:9.1f} | {row[6]:6.2f} | {row[9]:9.1f} | {row[10]:6.2f} | {row[11]:5.2f} | "
          f"{'yes' if so else 'NO'} / {'yes' if sv else 'NO'} |", flush=True)
    return row


def synthetic(n, K, band, rng, noise=0.01):
    """Lightly damped pairs log-spread over the band plus a constant; 1 % complex noise."""
    if band == "GHz":
        f = np.linspace(0.1e9, 20e9, K)
    else:
        f = np.geomspace(1.0, 1000.0, K)
    npair = n // 2
    fn = np.geomspace(f[0] * 1.5, f[-1] / 1.2, npair) * np.exp(rng.uniform(-0.03, 0.03, npair))
    wn = 2 * np.pi * fn
    z = rng.uniform(0.005, 0.05, npair)
    p = -z * wn + 1j * wn * np.sqrt(1 - z ** 2)
    r = (rng.normal(size=npair) + 1j * rng.normal(size=npair)) * wn * z
    s = 2j * np.pi * f
    H0 = (r / (s[:, None] - p) + np.conj(r) / (s[:, None] - np.conj(p))).sum(1) + 0.1
    e = (rng.standard_normal(K) + 1j * rng.standard_normal(K)) / np.sqrt(2)
    return f, H0 + noise * _rms(H0) * e


def bandpass(K=1001, order=6, fraction=0.05, span=0.1, noise=0.01, seed=27):
    """A coupled-resonator band-pass (Chebyshev, 0.5 dB ripple, ``order`` resonators: twice as
    many poles) centred at 1 GHz, passband ``fraction`` of the centre, ``K`` points over
    ``1 GHz (1 +- span)``, 1 % complex noise: the stand-in for the surface-acoustic-wave filter's
    narrow-passband S21 of issue 27 item 7 (fitted, as that one, at 21 poles: the poles beyond
    the filter's 12 fit noise, where stable="enforce" cost RMS against VectorFitting)."""
    from scipy import signal

    w0 = 2 * np.pi * 1e9
    z, p, k = signal.cheby1(order, 0.5, [w0 * (1 - fraction / 2), w0 * (1 + fraction / 2)],
                            btype="bandpass", analog=True, output="zpk")
    f = np.linspace(1e9 * (1 - span), 1e9 * (1 + span), K)
    s = 2j * np.pi * f
    H0 = k * np.prod(s[:, None] - z, axis=1) / np.prod(s[:, None] - p, axis=1)
    rng = np.random.default_rng(seed)
    e = (rng.standard_normal(K) + 1j * rng.standard_normal(K)) / np.sqrt(2)
    return f, H0 + noise * _rms(H0) * e


def main(quick=False, only=None, busy=False):
    import skrf

    print(f"fit_ls (engines.freqid, stable='enforce') vs scikit-rf {skrf.__version__} VectorFitting; "
          f"interleaved runs, best time; BLAS as installed: {blas_threads()}, pinned: 1"
          f"{'; one core busy' if busy else ''}")
    print("| case | K | order | RMS VF | RMS ours/VF | t VF (ms) | t ours/VF | t VF pinned (ms) | "
          "t ours/VF pinned | t ours installed/pinned | stable ours / VF |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    with busy_core(busy):
        for name, sub, order in measured_cases(skrf, only):
            if isinstance(order, Exception):   # VectorFitting itself fails on some networks
                print(f"| {name} | {sub.f.size} | - | VectorFitting.auto_fit failed: "
                      f"{type(order).__name__}: {order} | | | | | | | |", flush=True)
                continue
            rows.append(compare(skrf, name, sub.f, sub.s[:, 0, 0], *order, 3))
        if not only or any(o in "synthetic band-pass" for o in only):
            f, H = bandpass()
            rows.append(compare(skrf, "synthetic band-pass, 1 % noise", f, H, 1, 10, 3))
        for n in (20, 40, 60, 100):
            for K in (1000, 10_000):
                for band in ("GHz", "mech. Hz"):
                    if (quick and n > 20) or (only and not any(o in f"synthetic {n} {K} {band}" for o in only)):
                        continue
                    # one generator per case: a case's data do not depend on which others run
                    rng = np.random.default_rng([2026, n, K, len(band)])
                    f, H = synthetic(n, K, band, rng)
                    rows.append(compare(skrf, f"synthetic {band}, 1 % noise", f, H, 0, n // 2,
                                        2 if K * n >= 200_000 else 3))
    r = np.array([row[4] for row in rows], float)
    t = np.array([row[6] for row in rows], float)
    tp = np.array([row[10] for row in rows], float)
    # equal to 1e-9 counts as equal: both at the same minimum, the rest is evaluation rounding
    print(f"\n{len(rows)} cases: RMS ours/VF median {np.nanmedian(r):.3f}, max {np.nanmax(r):.6f}, "
          f"<= 1 (to 1e-9) in {int(np.sum(r <= 1.0 + 1e-9))}; time ours/VF as installed median "
          f"{np.median(t):.2f}, max {t.max():.2f}, <= 1 in {int(np.sum(t <= 1.0))}; pinned median "
          f"{np.median(tp):.2f}, max {tp.max():.2f}, <= 1 in {int(np.sum(tp <= 1.0))}; "
          f"ours stable in {sum(row[7] for row in rows)}")
    return rows


def threads(only=None, repeat=7):
    """The figure of issue 25: fit_ls on the measured networks, one core busy, three ways."""
    import skrf

    print(f"fit_ls (weight='none', stable='enforce', VectorFitting's order) on the measured networks, "
          f"one core busy; BLAS as installed: {blas_threads()}; interleaved, best of {repeat}")
    print("| case | K | order | installed (ms) | limit off (ms) | pinned (ms) | installed / pinned | "
          "limit off / pinned |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    with busy_core():
        for name, sub, order in measured_cases(skrf, only):
            if isinstance(order, Exception):   # VectorFitting's own failures: no order to compare at
                continue
            n = order[0] + 2 * order[1]
            data = FreqData(2 * np.pi * sub.f, sub.s[:, 0, 0])

            def run():
                return fit_ls(data, n, n, weight="none", stable="enforce")

            fns = [run, limit_off(run), pinned(run)]
            t0 = time.perf_counter()
            for g in fns:
                g()
            # the slow cases (the 7,000-point stripline: half a minute with the limit off) twice
            (ti, to, tp), _ = interleaved(fns, repeat if time.perf_counter() - t0 < 3 else 2, settle=0.2)
            rows.append((ti / tp, to / tp))
            print(f"| {name} | {sub.f.size} | {n} | {1e3 * ti:.1f} | {1e3 * to:.1f} | {1e3 * tp:.1f} | "
                  f"{ti / tp:.2f} | {to / tp:.2f} |", flush=True)
    a = np.array(rows)
    print(f"\n{len(rows)} cases: installed / pinned median {np.median(a[:, 0]):.2f}, max {a[:, 0].max():.2f}; "
          f"limit off / pinned median {np.median(a[:, 1]):.2f}, max {a[:, 1].max():.2f}")
    return rows


if __name__ == "__main__":
    args = sys.argv[1:]
    words = [a for a in args if not a.startswith("--")] or None
    if "--threads" in args:
        threads(only=words)
    else:
        main(quick="--quick" in args, only=words, busy="--busy" in args)
