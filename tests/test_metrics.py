"""Trajectory metrics: the cost split of eq. (55) against the objective itself."""

import numpy as np
import pytest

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


def test_high_frequency_share_of_known_mixtures():
    """Share above 1/(8τ) of a mixture of a 5 Hz and a 300 Hz sinusoid (τ = 1 ms, whole periods
    on 2 s): their energies a²T/2 give the share in closed form; a decaying exponential has
    none up to leakage, the grid's alternation ±1 has all of it."""
    from minmaxpid.metrics import high_frequency_share

    tau, N = 1e-3, 2000
    t = (np.arange(N) + 0.5) * tau
    a_lo, a_hi = 1.0, 0.2
    mix = a_lo * np.sin(2 * np.pi * 5 * t) + a_hi * np.sin(2 * np.pi * 300 * t)
    expected = a_hi ** 2 / (a_lo ** 2 + a_hi ** 2)
    out = high_frequency_share(np.c_[mix, np.exp(-3 * t), (-1.0) ** np.arange(N)], tau)
    assert out["cutoff_hz"] == 125.0
    assert abs(out["by_channel"][0] - expected) < 0.01 * expected, out
    assert out["by_channel"][1] < 1e-6 and out["by_channel"][2] > 0.999, out
    assert high_frequency_share(np.zeros((N, 2)), tau)["share"] == 0.0
    with pytest.raises(ValueError, match="phi must have shape"):
        high_frequency_share(np.zeros(5), tau)
