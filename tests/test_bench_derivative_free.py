"""bench/bench_derivative_free.py's drivers: every derivative-free method stops within its
wall-time budget, starts from the given point inside the box and finds the minimum of a function whose
minimiser is known (a shifted quadratic in log k: minimum 1 at θ = log 2)."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("nevergrad")
SPEC = importlib.util.spec_from_file_location(
    "bench_derivative_free", Path(__file__).resolve().parents[1] / "bench/bench_derivative_free.py")
bench = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(bench)


BUDGET = 3.0  # s per method: CMA-ES needs ~1 s to start (pycma), each method then 100s of steps


def shifted_quadratic(theta):
    return 1.0 + float(np.sum((theta - math.log(2.0)) ** 2))


@pytest.mark.parametrize("name", list(bench.METHODS))
def test_method_meets_its_budget_and_finds_a_known_minimum(name):
    objective = bench.Objective(shifted_quadratic, budget_s=BUDGET)
    bench.METHODS[name](objective, np.zeros(3), 0)
    import time
    elapsed = time.perf_counter() - objective.t0
    # No evaluation starts past the budget, and the method returns promptly once refused (the
    # whole run's time is not asserted: a loaded machine stalls it; measured 4.2 s against 3 s
    # with four test processes on two cores). A method that stops by itself first is fine.
    assert objective.evaluations > 0 and objective.last_start < BUDGET, (name, objective.last_start)
    if objective.refused_at is not None:
        assert elapsed - objective.refused_at < 1.0, (name, elapsed, objective.refused_at)
    # The value at the start is 1 + 3 (log 2)² = 2.44; every method must get well below it.
    assert objective.best < 1.05, (name, objective.best, objective.evaluations)
    assert np.all(np.abs(objective.best_theta) <= bench.BOX + 1e-12)


def test_objective_refuses_to_evaluate_past_its_budget():
    objective = bench.Objective(shifted_quadratic, budget_s=0.0)
    with pytest.raises(bench.OutOfBudget):
        objective(np.zeros(2))
    assert objective.evaluations == 0
