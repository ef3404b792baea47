"""Monte-Carlo coverage of the 95 % uncertainty bands of CLOSID and FREQID estimates (not a test).

For each method the fraction of (run, frequency / time / pole) where the 95 % band (Bode
magnitude, phase, step response, pole ellipse) contains the true plant; the target is 0.90-0.99.
The set-ups are those of tests/test_uncertainty.py (``CASES``), with more runs.

    python -m bench.band_coverage            # 200 runs per method
    python -m bench.band_coverage --runs 60 --only two_stage coprime
"""
from __future__ import annotations

import argparse
import os
import time

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

from tests.test_uncertainty import CASES, _coverage  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--only", nargs="*", default=None)
    a = ap.parse_args(argv)
    print(f"{'method':<14}{'magnitude':>10}{'phase':>8}{'step':>8}{'poles':>8}{'s/run':>8}")
    for name, case in CASES.items():
        if a.only and name not in a.only:
            continue
        t0 = time.perf_counter()
        c = _coverage(case["make"], case["fit"], a.runs, **case.get("truth", {}))
        dt = (time.perf_counter() - t0) / a.runs
        print(f"{name:<14}" + "".join(f"{v:8.3f}" if v is not None else "       -" for v in c)
              + f"{dt:8.3f}", flush=True)


if __name__ == "__main__":
    main()
