"""Shared pytest configuration."""
import os

# keep BLAS single-threaded inside tests (no oversubscription on 2 cores); must be set before
# numpy is first imported to take effect
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

# the browser fixture factory (tests/browser_util.py): one Chromium per module, a fresh server and
# desk per test; imported here so that every test module can ask for them
from tests.browser_util import chromium, desk, server  # noqa: E402,F401

#: test modules of the app (a viser server, websocket clients, app/ views and layout): marked
#: ``app`` here, so that ``scripts/test.sh --quick`` (engines and boards) can leave them out
APP_MODULES = {"test_app", "test_app_kernels", "test_app_selection", "test_crash", "test_load", "test_layout",
               "test_views", "test_views_layout", "test_viser_compat", "test_app_experiment"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        mod = getattr(item, "module", None)
        name = mod.__name__.rsplit(".", 1)[-1] if mod is not None else ""
        if name in APP_MODULES or name.startswith("test_browser"):
            item.add_marker(pytest.mark.app)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)



class _TreeCPU:
    """CPU seconds used by this process and its descendants (the browser, server subprocesses):
    a test's cost independent of how loaded the machine is. A thread samples the descendants every
    0.2 s and keeps each one's last figure, so a process that exits during a test still counts."""

    def __init__(self):
        import threading

        import psutil

        self._me, self._seen, self._lock = psutil.Process(), {}, threading.Lock()
        threading.Thread(target=self._sample_forever, daemon=True).start()

    def _sample(self):
        import psutil

        seen = {}
        for proc in [self._me, *self._me.children(recursive=True)]:
            try:
                t = proc.cpu_times()
                seen[(proc.pid, proc.create_time())] = t.user + t.system
            except psutil.Error:   # gone meanwhile
                pass
        with self._lock:
            self._seen.update(seen)
            return dict(self._seen)

    def _sample_forever(self):
        import time

        while True:
            time.sleep(0.2)
            self._sample()

    def since(self, before):
        """(CPU seconds of this process, of its descendants) since the sample ``before``."""
        now, me = self._sample(), self._me.pid
        own = sum(v - before.get(k, 0.0) for k, v in now.items() if k[0] == me)
        return own, sum(v - before.get(k, 0.0) for k, v in now.items() if k[0] != me)

    def now(self):
        return self._sample()


if os.environ.get("IDENTBOARD_TEST_CPU"):
    # IDENTBOARD_TEST_CPU=FILE: one line per test, "<cpu s> <wall s> <node id> <cpu s of pytest's
    # process> <of its descendants (the browser, subprocesses)>" (issue 26: which tests cost the
    # suite's time, measured while other work loads the machine)
    import time as _time

    _CPU = _TreeCPU()

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(item, nextitem):
        c0, w0 = _CPU.now(), _time.perf_counter()
        yield
        own, sub = _CPU.since(c0)
        with open(os.environ["IDENTBOARD_TEST_CPU"], "a") as f:
            f.write(f"{own + sub:.2f} {_time.perf_counter() - w0:.2f} {item.nodeid} {own:.2f} {sub:.2f}\n")
