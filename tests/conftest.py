"""Test configuration: float64 JAX (the project's standard) and fixed random seeds."""

import os
import random

# The suite compiles far more than it computes (small N, many problems): XLA's backend
# optimisation level 0 cuts its wall time by about a third (measured on tests/test_riccati.py,
# 131 s -> 90 s) and leaves results unchanged (no fast-math either way). Set before JAX starts,
# so subprocesses of the CLI tests inherit it; a user's own XLA_FLAGS win.
os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import minmaxpid._jax  # noqa: E402,F401  (enables float64 before any array is made)


@pytest.fixture(autouse=True)
def _fixed_seeds():
    # Tests draw from explicit generators; seeding the global ones too keeps any stray draw stable.
    random.seed(0)
    np.random.seed(0)
    yield
