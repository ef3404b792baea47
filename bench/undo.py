"""Cost of undo (boards.undo): time of a step's capture, of an undo, and memory of 60 steps, on the
demo session and on a large one (the demo plus a 1e6-sample data set and 40 models).

    PYTHONPATH=. python -m bench.undo
"""
import time
import tracemalloc

import numpy as np

from boards.items import DataItem
from boards.session import Session
from engines.data import TimeData
from engines.estimate import ARX


def large():
    s = Session.demo()
    rng = np.random.default_rng(0)
    s.add(DataItem(TimeData(rng.standard_normal(1_000_000), rng.standard_normal(1_000_000), Ts=1e-3, name="big")))
    d = s.data.by_name("maglev experiment").id
    for k in range(40):
        s.identify_open_loop(ARX(1 + k % 4, 1 + k % 3, 1), data_id=d)
    return s


def measure(name, s):
    d = s.data.items[0].id
    t0 = time.perf_counter()
    s.to_state()
    t_state = time.perf_counter() - t0
    tracemalloc.start()
    m0 = tracemalloc.get_traced_memory()[0]
    t0 = time.perf_counter()
    for k in range(60):
        s.rename(d, f"name {k}")
    t_action = (time.perf_counter() - t0) / 60
    m1 = tracemalloc.get_traced_memory()[0]
    t0 = time.perf_counter()
    for _ in range(60):
        s.undo()
    t_undo = (time.perf_counter() - t0) / 60
    tracemalloc.stop()
    arrays = sum(a.nbytes for a in s.to_state()[1].values()) / 1e6
    print(f"{name}: {len(s.items())} items, arrays {arrays:.1f} MB; to_state {t_state * 1e3:.2f} ms; "
          f"rename with its undo step {t_action * 1e3:.2f} ms; undo {t_undo * 1e3:.2f} ms; "
          f"60 steps hold {(m1 - m0) / 1e6:.2f} MB")


if __name__ == "__main__":
    measure("demo", Session.demo())
    measure("large", large())
