"""Test configuration: float64 JAX (the project's standard) and fixed random seeds."""

import os
import random

# The suite compiles far more than it computes (small N, many problems), so the XLA flags below
# trade run-time speed for compile time: backend optimisation level 0 (tests/test_riccati.py,
# 131 s -> 90 s), LLVM without its expensive passes and XLA:CPU without its fusion emitters
# (the dense Newton check of tests/test_riccati.py 40-51 s -> 27-29 s, the bisection fixture of
# tests/test_bisection.py 41 s -> 32 s). None of them turns fast math on, but they change the
# last bits of results (bench/bench_xla_flags.py); the tests' tolerances (many at 1e-12) check
# that the results still agree with their references. Set before JAX starts, so subprocesses of
# the CLI tests inherit them; a user's own XLA_FLAGS win.
os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0 "
                      "--xla_llvm_disable_expensive_passes=true "
                      "--xla_cpu_use_fusion_emitters=false")

# No persistent compilation cache in the suite (the command line turns one on): every run
# compiles afresh, as on CI, and nothing is written to the user's home. tests/test_cache.py
# tests the cache in subprocesses of its own.
os.environ["MINMAXPID_JAX_CACHE"] = "off"

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import minmaxpid._jax  # noqa: E402,F401  (enables float64 before any array is made)


@pytest.fixture(autouse=True)
def _fixed_seeds():
    # Tests draw from explicit generators; seeding the global ones too keeps any stray draw stable.
    random.seed(0)
    np.random.seed(0)
    yield


# With `-n 2`, xdist's default "load" schedule splits a module's tests between the workers, and
# each worker then builds that module's shared fixtures again: the real `tune` of
# tests/test_cli_tune.py and the compiled games of tests/test_riccati.py cost minutes each.
# "loadgroup" keeps the tests that share a module-scoped fixture on one worker and still hands
# every other test out one by one. The workers re-parse the command line before xdist fills in
# its default, so the controller tells them through their workerinput.
def pytest_cmdline_main(config):  # runs after xdist's own (tryfirst), before the session
    if getattr(config.option, "dist", "no") == "load":
        config.option.dist = "loadgroup"
    if getattr(config, "workerinput", {}).get("minmaxpid_loadgroup"):
        config.option.loadgroup = True


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):  # xdist's hook, on the controller, for each worker
    node.workerinput["minmaxpid_loadgroup"] = node.config.getvalue("dist") == "loadgroup"


def pytest_configure(config):  # known without xdist too (`-p no:xdist`)
    config.addinivalue_line("markers", "xdist_group(name): run these tests on one xdist worker")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("xdist_group") is not None:  # the module's own choice
            continue
        info = getattr(item, "_fixtureinfo", None)
        defs = info.name2fixturedefs.values() if info is not None else ()
        # tmp_path_factory is session-scoped but cheap: it does not tie a test to a worker.
        if any(d[-1].scope in ("module", "class", "package") for d in defs):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
