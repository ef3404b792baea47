"""Timing helper shared by the benchmarks."""
from __future__ import annotations

import time


def best_of(fn, repeat=3):
    """Run ``fn`` ``repeat`` times; return (best wall time in seconds, last result).

    The best of a few runs is the least noisy figure on a shared machine.
    """
    best, out = float("inf"), None
    for _ in range(max(1, int(repeat))):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out
