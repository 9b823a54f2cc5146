"""Grid continuation (:mod:`minmaxpid.synthesis.grid`): the searches on a coarse grid, μ* on the
problem's own.

References: a dense scan of the threshold over one gain on the fine grid (the Riccati threshold at
w = 0, exact for the linear joint, as in tests/test_certified.py), the grid rule's own arithmetic
(τ_c·max|λ| from the loop's eigenvalues, computed here with numpy), and the fine grid's Riccati
pivots of the certificate.
"""

import dataclasses

import numpy as np
import pytest

from helpers import EXAMPLES, LINEAR_JOINT, joint_game
from minmaxpid import Horizon, load_problem
from minmaxpid.config import ConfigError, problem_from_dict
from minmaxpid.discretize.stability import loop_eigenvalues
from minmaxpid.synthesis import Game, SynthesisOptions, concavity_threshold, synthesize
from minmaxpid.synthesis.grid import MAX_STEP_RHO, MIN_FINE, coarse_steps, hold, on_grid, \
    refine_smallest_mu
from minmaxpid.synthesis.smallest_mu import smallest_mu

pytestmark = LINEAR_JOINT


def _paper(N: int) -> Game:
    p = load_problem(EXAMPLES / "paper.toml")
    return Game.from_preset(p.replace(horizon=Horizon(2.0, N)), "robust")


def test_the_rule_picks_the_coarsest_grid_that_resolves_the_loop():
    g = _paper(2000)
    p = g.problem
    rho = np.max(np.abs(np.asarray(loop_eigenvalues(p.loop, np.zeros(p.loop.n_x), p.k0))))
    N_c = coarse_steps(g)
    # The coarsest of N/8, N/4, N/2 whose step resolves the fastest pole (here the 5 ms filter's).
    expected = next((2000 // r for r in (8, 4, 2) if 2.0 * r / 2000 * rho <= MAX_STEP_RHO), None)
    assert N_c == expected == 500
    assert coarse_steps(_paper(MIN_FINE // 2)) is None  # a short grid keeps one compilation
    assert coarse_steps(g, 0) is None and coarse_steps(g, 1000) == 1000
    for bad in (300, 2000, 3):  # not a divisor, N itself, too few steps
        with pytest.raises(ValueError, match=f"coarse_N .*got {bad}"):
            coarse_steps(g, bad)
    with pytest.raises(ValueError, match="coarse_N = 100 is too coarse"):  # τ_c·200/s = 4
        coarse_steps(g, 100)


def test_hold_repeats_each_coarse_step():
    phi = np.arange(12.0).reshape(6, 2)
    held = hold(phi, 18)
    assert held.shape == (18, 2)
    np.testing.assert_array_equal(held[np.arange(18)], phi[np.arange(18) // 3])
    with pytest.raises(ValueError, match="not a multiple"):
        hold(phi, 20)


def test_the_config_key_and_its_bad_values():
    data = {"robot": {"model": "cylindrical_3dof"},
            "task": {"q0": [0, 0, 0], "qd": ["pi/2", 0.2, 0.1]},
            "gains": {"K_P": [120, 100, 50], "K_D": [110, 50, 30], "K_I": [50, 50, 20]}}
    assert problem_from_dict(data).solver.coarse_N is None  # "auto"
    assert problem_from_dict({**data, "solver": {"coarse_N": 0}}).solver.coarse_N == 0
    assert problem_from_dict({**data, "solver": {"coarse_N": 500}}).solver.coarse_N == 500
    for bad in (-1, 2, "fast", 1.5, True):
        with pytest.raises(ConfigError, match="coarse_N") as err:
            problem_from_dict({**data, "solver": {"coarse_N": bad}}, source="x.toml")
        assert "x.toml" in str(err.value) and repr(bad) in str(err.value)
    with pytest.raises(ValueError, match="coarse_N"):
        SynthesisOptions(coarse_N=-4)
    # Against the horizon, when the file is read (before any compilation).
    with pytest.raises(ConfigError, match=r"coarse_N must divide N = 1000 .*got 300") as err:
        problem_from_dict({**data, "horizon": {"N": 1000}, "solver": {"coarse_N": 300}},
                          source="x.toml")
    assert "x.toml" in str(err.value) and "[solver]" in str(err.value)
    # The same for a problem built in Python, and the coarse game drops the key of its own.
    g = _paper(1000)
    with pytest.raises(ValueError, match="coarse_N must divide N = 1000 .*got 300"):
        g.problem.replace(solver=dataclasses.replace(g.problem.solver, coarse_N=300))
    fine = g.problem.replace(solver=dataclasses.replace(g.problem.solver, coarse_N=500))
    assert on_grid(Game(fine, g.P0, g.preset), 500).problem.solver.coarse_N == 0


def test_mu_star_carried_from_a_coarse_grid_matches_the_fine_scan():
    """K_D of the linear joint free: μ* searched on N/2 steps and polished on N equals the
    minimum of a dense scan on N (the coarse minimiser alone is the start, not the answer)."""
    g = joint_game()
    p = g.problem
    N = p.horizon.N
    k0 = p.k0
    grid = k0[1] * np.exp(np.linspace(-1.5, 1.5, 31))
    scan = []
    for kd in grid:
        scan.append(concavity_threshold(p, np.r_[k0[0], kd, k0[2]], P0=g.P0, rtol=1e-7))
    j = int(np.argmin(scan))
    assert 0 < j < len(grid) - 1, "the scan's minimum must be interior"
    coarse = smallest_mu(on_grid(g, N // 2), k0, free=[1], rtol=1e-7)
    assert coarse.threshold.phi.shape[0] == N // 2 and coarse.curvature.shape == (3, 3)
    fine = refine_smallest_mu(g, coarse, free=[1], rtol=1e-7, steps=4)
    assert fine.status == "converged", fine.reason
    assert fine.threshold.phi.shape[0] == N  # certified on the problem's own grid
    np.testing.assert_allclose(fine.k[[0, 2]], k0[[0, 2]], rtol=1e-12)
    assert grid[j - 1] <= fine.k[1] <= grid[j + 1]
    assert min(scan) * (1.0 - 1e-3) <= fine.mu <= min(scan) * (1.0 + 1e-6)
    assert fine.mu <= fine.mu_start  # never worse than the coarse minimiser on the fine grid


def test_synthesize_searches_on_the_coarse_grid_and_certifies_on_its_own():
    g = joint_game()
    N = g.problem.horizon.N
    options = dataclasses.replace(SynthesisOptions.from_problem(g.problem), coarse_N=N // 2,
                                  descent_iterations=3, certify_iterations=2, curve_points=0,
                                  max_bisection_steps=2)
    res = synthesize(g.problem, game=g, options=options)
    grid = res.initial["coarse_grid"]
    assert grid["N"] == N // 2 and grid["rule"] == "requested"
    assert res.initial["descent"]["N"] == N // 2
    assert np.isfinite(res.initial["descent"]["threshold_on_problem_grid"])
    assert np.isfinite(grid["smallest_mu"]["mu"])
    s = res.smallest
    assert s.threshold is not None and s.threshold.phi.shape[0] == N, s.reason
    assert f"on N = {N}" in s.reason
    assert s.mu <= s.mu_start
    proof = res.certificate
    assert proof["concave"] and len(proof["pivots"]) == N and proof["min_pivot"] > 0.0
    # result.json and report.md say which numbers come from the coarse grid.
    import json

    from minmaxpid.report.outputs import json_ready
    from minmaxpid.report.synthesis import responses, synthesis_record
    from minmaxpid.report.synthesis_md import tune_markdown
    record = json.loads(json.dumps(json_ready(synthesis_record(res, responses(res)))))
    assert record["initial"]["coarse_grid"]["N"] == N // 2
    assert set(record["initial"]["coarse_grid"]["smallest_mu"]["gains"]) == {"K_P", "K_D", "K_I"}
    text = tune_markdown(record)
    assert f"coarse grid of N = {N // 2} steps" in text
    assert "polished and certified on this grid" in text
