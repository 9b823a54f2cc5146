"""Trajectory metrics: the cost split of eq. (55) against the objective itself."""

import numpy as np

from minmaxpid.config import load_problem
from minmaxpid.metrics import cost_terms
from minmaxpid.objective import Weights
from minmaxpid.problem import Horizon


def test_cost_terms_add_up_to_the_objective_at_zero_fault():
    problem = load_problem("examples/paper.toml").replace(
        horizon=Horizon(0.2, 200), weights=Weights(np.diag([1.0, 2.0, 3.0]), 0.5 * np.eye(3)))
    terms = cost_terms(problem.simulate(), problem.weights)
    # Reference: J(k0, φ = 0) of eq. (55) from the objective (independent code path, JAX).
    np.testing.assert_allclose(terms["position"] + terms["control"], problem.objective(),
                               rtol=1e-12)
    assert terms["position"] > 0 and terms["control"] > 0
