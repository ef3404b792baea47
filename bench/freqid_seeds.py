"""Seed study: engines.freqid.fit_ls against scikit-rf's VectorFitting on hard synthetic cases.

An accuracy study for the stopping rules of the pole relocation in ``engines.freqid.vf``: a change
to them must not make the fit worse than VectorFitting's. The cases are the synthetic responses
of ``bench.freqid`` (lightly damped pairs log-spread over the band, random residues, 1 % complex
noise; ``bench.freqid.synthetic``) at orders 40, 60, 100 x a GHz band (0.1-20 GHz, linear grid)
and a mechanical band (1-1000 Hz, log grid) x seeds 0..S-1, K frequencies. Each case draws its
data from ``np.random.default_rng([2027, n, K, len(band), seed])``, so a case's data do not depend
on which others run.

Per case, ONE run of each (accuracy, not speed: no repeats): VectorFitting with ``n // 2`` complex
pairs and no real poles, linearly or logarithmically spread start poles as ``bench.freqid``
decides from the grid, and ``fit_ls(FreqData(w, H), n, n, weight="none", stable="enforce")``.
Columns: RMS error of each (over frequencies, |G - P|), the ratio ours / VF (<= 1: ours as
accurate or better), the wall time of each run (one run, indicative only), whether each model is
stable, VectorFitting's number of relocations (``len(vf.delta_max_history)``), the lengths of
fit_ls's ``details["history"]`` (relocations, all starts together) and ``details["gn_history"]``
(Levenberg-Marquardt steps), and ``details["sk_start"]`` (the start that won). Then a summary:
number of cases, ratio <= 1 (to 1e-9) count, median and max ratio, the worst three cases. The
exit code is 0 whatever the ratios (a study, not a test). BLAS is pinned to one thread before
numpy is imported.

Run: ``python -m bench.freqid_seeds`` (36 cases; about a minute on the 2-core development
machine: 60 s wall, of which VectorFitting 36 s and fit_ls 23 s, most of it in the order-100
cases). ``--seeds N`` (default 6) and ``--K N`` (default 1000) change the grid; further words
select the cases whose name (e.g. ``100 mech. Hz seed 3``) contains one of them:
``python -m bench.freqid_seeds 100 mech`` runs the order-100 cases and the mechanical-band
cases, ``python -m bench.freqid_seeds "100 mech"`` only the order-100 mechanical-band ones.
"""
from __future__ import annotations

from bench.timing import pin_threads

pin_threads()

import argparse  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from bench.freqid import _linear, _rms, synthetic  # noqa: E402
from engines.data import FreqData  # noqa: E402
from engines.freqid.ls import fit_ls  # noqa: E402
from engines.lti import freqresp  # noqa: E402

ORDERS = (40, 60, 100)
BANDS = ("GHz", "mech. Hz")


def case(skrf, n, K, band, seed):
    """Fit one synthetic case with VectorFitting and fit_ls; print its table row and return it."""
    from skrf.vectorFitting import VectorFitting

    rng = np.random.default_rng([2027, n, K, len(band), seed])
    f, H = synthetic(n, K, band, rng, noise=0.01)
    w = 2 * np.pi * f
    net = skrf.Network(frequency=skrf.Frequency.from_f(f, unit="hz"), s=H.reshape(-1, 1, 1))

    t0 = time.perf_counter()
    vf = VectorFitting(net)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # VectorFitting warns on every non-converged fit
        vf.vector_fit(n_poles_real=0, n_poles_cmplx=n // 2,
                      init_pole_spacing="lin" if _linear(f) else "log")
    tv = time.perf_counter() - t0
    t0 = time.perf_counter()
    est = fit_ls(FreqData(w, H), n, n, weight="none", stable="enforce")
    to = time.perf_counter() - t0

    rv = _rms(vf.get_model_response(0, 0, f) - H)
    ro = _rms(freqresp(est.model, w)[0, 0] - H)
    row = {"name": f"{n} {band} seed {seed}", "K": K, "n": n, "rms_vf": rv, "rms_ours": ro,
           "ratio": ro / rv if rv > 0 else np.nan, "t_vf": tv, "t_ours": to,
           "stable_vf": bool(np.all(vf.poles.real < 0)),
           "stable_ours": bool(est.details["stability"]["stable"]),
           "vf_its": len(vf.delta_max_history), "sk_its": len(est.details["history"]),
           "lm_its": len(est.details["gn_history"]), "start": str(est.details["sk_start"])}
    print(f"| {row['name']:<22} | {K:>5} | {n:>3} | {rv:9.4g} | {ro:9.4g} | {row['ratio']:9.6f} | "
          f"{tv:7.2f} | {to:7.2f} | {'yes' if row['stable_ours'] else 'NO'} / "
          f"{'yes' if row['stable_vf'] else 'NO'} | {row['vf_its']:>3} | {row['sk_its']:>3} | "
          f"{row['lm_its']:>3} | {row['start']} |", flush=True)
    return row


def main(seeds=6, K=1000, only=None):
    """Run the study (cases filtered by ``only``, a list of substrings of the case names)."""
    import skrf

    print(f"fit_ls (engines.freqid, weight='none', stable='enforce') vs scikit-rf {skrf.__version__} "
          f"VectorFitting; synthetic, 1 % noise, {seeds} seeds; one BLAS thread; one run each")
    print("| case | K | order | RMS VF | RMS ours | ours/VF | t VF (s) | t ours (s) | stable ours / VF "
          "| VF reloc. | ours reloc. (all starts) | ours LM | ours start |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    t_all = time.perf_counter()
    for n in ORDERS:
        for band in BANDS:
            for seed in range(seeds):
                if only and not any(o in f"{n} {band} seed {seed}" for o in only):
                    continue
                rows.append(case(skrf, n, K, band, seed))
    t_all = time.perf_counter() - t_all
    if not rows:
        print("\nno case matches", only)
        return rows
    r = np.array([row["ratio"] for row in rows], float)
    # equal to 1e-9 counts as equal: both at the same minimum, the rest is evaluation rounding
    print(f"\n{len(rows)} cases: RMS ours/VF <= 1 (to 1e-9) in {int(np.sum(r <= 1.0 + 1e-9))}, "
          f"median {np.nanmedian(r):.6f}, max {np.nanmax(r):.6f}; ours stable in "
          f"{sum(row['stable_ours'] for row in rows)}, VF stable in "
          f"{sum(row['stable_vf'] for row in rows)}; "
          f"time ours {sum(row['t_ours'] for row in rows):.1f} s, VF {sum(row['t_vf'] for row in rows):.1f} s, "
          f"study {t_all:.1f} s")
    worst = sorted(rows, key=lambda row: -np.nan_to_num(row["ratio"], nan=np.inf))[:3]
    print("worst: " + "; ".join(f"{row['name']} {row['ratio']:.6f} (relocations ours {row['sk_its']}, "
                                f"LM {row['lm_its']}, start {row['start']}; VF {row['vf_its']})"
                                for row in worst))
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(prog="python -m bench.freqid_seeds",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("only", nargs="*", help="run only the cases whose name contains one of these")
    ap.add_argument("--seeds", type=int, default=6, help="seeds 0..N-1 per order and band (6)")
    ap.add_argument("--K", type=int, default=1000, help="number of frequencies (1000)")
    a = ap.parse_args()
    main(seeds=a.seeds, K=a.K, only=a.only or None)
