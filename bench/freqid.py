"""Side-by-side benchmark: engines.freqid.fit_ls against scikit-rf's VectorFitting.

Continuous-time rational fits with the **same number of poles** and the absolute (unweighted)
error for both (VectorFitting minimises the absolute error; ``fit_ls(..., weight="none")``), both
biproper (VectorFitting's constant term; ``nb = na``), both **stable** (VectorFitting flips
unstable poles at every iteration; ``fit_ls(..., stable="enforce")`` does the same).

Cases
-----
1. every measured network that scikit-rf ships (``skrf/data/*.s?p``): elements S11 and S21 (S11
   for one-ports), each fitted at the order that ``VectorFitting.auto_fit()`` picks for it
   (chosen once, untimed); VectorFitting then runs with that number of real and complex poles;
2. synthetic responses: orders 20, 40, 60, 100 x 1,000 and 10,000 frequencies x a GHz band
   (0.1-20 GHz, linear grid) and a mechanical band (1-1000 Hz, log grid); lightly damped pairs
   (damping 0.5-5 %) log-spread over the band, random residues, 1 % complex noise.

Per case: RMS error of each (over frequencies, |G - P|), the ratio ours / VF (<= 1: ours as
accurate or better), best wall time of interleaved runs (VF, ours, VF, ours, ...; one untimed
run of each first; 15 runs for cases under 0.1 s, else 2-3), the ratio
ours / VF (<= 1: ours as fast or faster), and whether each model is stable. BLAS is pinned to one
thread before numpy is imported.

Run: ``python -m bench.freqid`` (a few minutes; ``--quick`` for the measured networks and the
order-20 synthetic cases only; further words select the cases whose name contains one of them,
e.g. ``python -m bench.freqid ind.s2p "synthetic 40"``).
"""
from __future__ import annotations

from bench.timing import interleaved, pin_threads

pin_threads()

import os  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from engines.data import FreqData  # noqa: E402
from engines.freqid.ls import fit_ls  # noqa: E402
from engines.lti import freqresp  # noqa: E402


def _rms(x):
    return float(np.sqrt(np.mean(np.abs(x) ** 2)))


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
    if time.perf_counter() - t0 < 0.1:
        repeat = max(repeat, 15)
    (tv, to), (vf, est) = interleaved([run_vf, run_ours], repeat)
    rv = _rms(vf.get_model_response(0, 0, f) - H)
    ro = _rms(freqresp(est.model, w)[0, 0] - H)
    sv = bool(np.all(vf.poles.real < 0))
    so = bool(est.details["stability"]["stable"])
    row = (name, f.size, n, rv, ro / rv if rv > 0 else np.nan, 1e3 * tv, to / tv, so, sv)
    print(f"| {row[0]:<34} | {row[1]:>6} | {row[2]:>4} | {row[3]:9.3g} | {row[4]:9.6f} | "
          f"{row[5]:9.1f} | {row[6]:6.2f} | {'yes' if so else 'NO'} / {'yes' if sv else 'NO'} |", flush=True)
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


def main(quick=False, only=None):
    import skrf

    print(f"fit_ls (engines.freqid, stable='enforce') vs scikit-rf {skrf.__version__} VectorFitting; "
          f"one BLAS thread; interleaved runs, best time")
    print("| case | K | order | RMS VF | RMS ours/VF | t VF (ms) | t ours/VF | stable ours / VF |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    folder = os.path.join(os.path.dirname(skrf.__file__), "data")
    for fn in sorted(os.listdir(folder)):
        ext = os.path.splitext(fn)[1]
        if not (len(ext) == 4 and ext[1] == "s" and ext[3] == "p"):
            continue
        net = skrf.Network(os.path.join(folder, fn))
        elements = [(0, 0)] if net.nports == 1 else [(0, 0), (1, 0)]
        for i, j in elements:
            sub = skrf.Network(frequency=net.frequency, s=net.s[:, i:i + 1, j:j + 1])
            if only and not any(o in f"{fn} S{i + 1}{j + 1}" for o in only):
                continue
            try:
                nr, nc = _vf_order(skrf, sub)
            except Exception as exc:   # VectorFitting itself fails on some networks
                print(f"| {fn} S{i + 1}{j + 1} | {sub.f.size} | - | VectorFitting.auto_fit failed: "
                      f"{type(exc).__name__}: {exc} | | | | |", flush=True)
                continue
            rows.append(compare(skrf, f"{fn} S{i + 1}{j + 1}", sub.f, sub.s[:, 0, 0], nr, nc, 3))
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
    # equal to 1e-9 counts as equal: both at the same minimum, the rest is evaluation rounding
    print(f"\n{len(rows)} cases: RMS ours/VF median {np.nanmedian(r):.3f}, max {np.nanmax(r):.6f}, "
          f"<= 1 (to 1e-9) in {int(np.sum(r <= 1.0 + 1e-9))}; time ours/VF median {np.median(t):.2f}, "
          f"max {t.max():.2f}, <= 1 in {int(np.sum(t <= 1.0))}; ours stable in {sum(row[7] for row in rows)}")
    return rows


if __name__ == "__main__":
    args = sys.argv[1:]
    main(quick="--quick" in args, only=[a for a in args if not a.startswith("--")] or None)
