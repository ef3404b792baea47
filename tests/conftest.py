"""Shared pytest configuration."""
import os

import numpy as np
import pytest

# keep BLAS single-threaded inside tests: deterministic timing, no oversubscription on 2 cores
os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
