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
