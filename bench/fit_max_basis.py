"""Study: ``engines.freqid.fit_max``'s bases at high order (partial fraction against polynomial).

The maximum-amplitude fit solves a linear programme per iteration in the basis of the
denominator; in the monomial (polynomial) basis the programme is ill-conditioned at high order and
its HiGHS solves are slow. This study fits the same noisy modal responses (lightly damped pairs,
1 % complex noise; the data of ``tests/test_freqid.py``'s ``_noisy_modal``) with both bases and
the least-squares fit ``fit_ls`` at orders 24, 30 and 40, and prints each one's maximum error
over the grid, its iterations and its time (one run each: an accuracy study, times indicative).

Measured on the 2-core development machine (2026-12-25): at order 40 (160 frequencies) the
partial-fraction basis reaches a maximum error of 0.0112 in 6.5 s, the polynomial 0.0685 in 47 s;
at orders 24 and 30 the two agree to 1e-4 relative. The test suite keeps the order-40
partial-fraction fit (against least squares) and the order-24 comparison of the bases, and leaves
the 47-second polynomial fit to this study (issue 26: the suite's time).

Run: ``python -m bench.fit_max_basis`` (about a minute and a half).
"""
from __future__ import annotations

from bench.timing import pin_threads

pin_threads()

import time  # noqa: E402


from engines.freqid import criterion, fit_ls, fit_max  # noqa: E402
from tests.test_freqid import _noisy_modal  # noqa: E402  (the test's own data: the study and the test agree)


def main():
    print(f"{'order':>5} {'K':>4} | {'basis':<16} {'max error':>10} {'iter':>5} {'time s':>7}")
    for n, K in [(24, 100), (30, 120), (40, 160)]:
        data, _ = _noisy_modal(n, K, 0.01, 41)
        for basis in ("partial_fraction", "polynomial"):
            t = time.perf_counter()
            est = fit_max(data, n, n, weight="none", basis=basis)
            dt = time.perf_counter() - t
            print(f"{n:>5} {K:>4} | {basis:<16} {criterion(data, est.model, weight='none', kind='max'):>10.6f} "
                  f"{len(est.details['history']):>5} {dt:>7.1f}")
        ls = fit_ls(data, n, n, weight="none")
        print(f"{n:>5} {K:>4} | {'fit_ls':<16} {criterion(data, ls.model, weight='none', kind='max'):>10.6f}")


if __name__ == "__main__":
    main()
