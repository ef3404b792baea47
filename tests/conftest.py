"""Shared pytest configuration."""
import os

# keep BLAS single-threaded inside tests (no oversubscription on 2 cores); must be set before
# numpy is first imported to take effect
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
