"""How long the refusals and the largest allowed calls of the fuzz tests take (issue 26, item 8).

The tests check *that* a huge input, an over-limit work request or an oversized upload is refused
before any work (address-space cap, tripwires on the parsers, counted simulations and SVDs); how
*long* that takes is a property of the machine, so it is measured here and not asserted in the
test run. Each case is run ``--repeat`` times; the best time is printed next to the bound the
tests used to assert (a case over its bound is marked ``SLOW``: a check that moved behind work).

    python -m bench.fuzz_timing [--repeat 3] [--only SUBSTRING]

Exit status 1 if a case is over its bound (so a CI job on a quiet machine could run it).
"""
from __future__ import annotations

import argparse
import io
import sys

from bench.timing import best_of, pin_threads

pin_threads()

#: the bounds (seconds) the tests asserted before issue 26 moved the timing here
BOUNDS = {"huge input": 2.0, "work bound": 5.0, "upload limit": 3.0, "file size": 2.0, "largest allowed": 20.0}


def _cases():
    """(group, name, call) of every timed case, taken from the fuzz tests themselves."""
    import numpy as np

    from boards import Session
    from boards import io as bio
    from engines import closid, evaluate
    from tests import test_fuzz_boards as fb
    from tests import test_fuzz_engines as fe
    from tests.fuzzing import address_space_cap

    def capped(call):
        def run():
            with address_space_cap():
                try:
                    call()
                except Exception as exc:   # the refusal (DataError) is the expected outcome
                    return exc
        return run

    for name, call in fe.HUGE_CASES:
        yield "huge input", name, capped(call)
    for name, call in sorted(fe.OVER_LIMIT.items()):
        yield "work bound", name, capped(call)
    for case, make in sorted(fb.LIMIT_CASES.items()):
        data = make()
        ext = "mat" if case.startswith("mat") else "npz"
        yield "upload limit", f"{case} (load_time_data)", capped(lambda d=data, e=ext: bio.load_time_data(d, filename=f"x.{e}"))
        yield "upload limit", f"{case} (import_file)", capped(lambda d=data, e=ext: Session().import_file(d, filename=f"x.{e}"))
    big = b"u,y\n" + b"1,2\n" * (bio.MAX_FILE_BYTES // 4 + 1)
    for fn in (bio.load_time_data, bio.load_frequency_data, bio.load_lti):
        yield "file size", f"{fn.__name__} (bytes)", capped(lambda fn=fn: fn(big, filename="big.csv"))
        yield "file size", f"{fn.__name__} (file object)", capped(lambda fn=fn: fn(io.BytesIO(big), filename="big.csv"))
    n, deg = evaluate.MAX_RESPONSE_SAMPLES, closid.siso.CANCEL_MAX_DEGREE
    yield "largest allowed", "step_responses n=max", lambda: evaluate.step_responses(fe.G, fe.C, n=n)
    yield "largest allowed", "impulse_response n=max", lambda: evaluate.impulse_response(fe.G, n=n)
    yield "largest allowed", "cancel_common_factors degree=max", lambda: closid.cancel_common_factors(
        np.r_[1.0, np.full(deg, 0.1)], np.r_[1.0, np.full(deg, 0.05)])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per case; the best is shown (default 3)")
    ap.add_argument("--only", default="", help="only the cases whose group or name contains this text")
    args = ap.parse_args(argv)
    slow = 0
    print(f"{'group':16s} {'case':48s} {'best s':>8s} {'bound s':>8s}")
    for group, name, run in _cases():
        if args.only and args.only not in group and args.only not in name:
            continue
        t, _ = best_of(run, args.repeat)
        over = t > BOUNDS[group]
        slow += over
        print(f"{group:16s} {name[:48]:48s} {t:8.3f} {BOUNDS[group]:8.1f}{'  SLOW' if over else ''}")
    print(f"{slow} case(s) over their bound")
    return 1 if slow else 0


if __name__ == "__main__":
    sys.exit(main())
