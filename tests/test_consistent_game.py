"""The robust preset's consistent game: RK4, faults held per step, cost on the RK4 stages (issue 12).

Reference oracles: the closed loop augmented with the cost state ċ = S stepped by classical RK4
in plain NumPy (Hairer, Nørsett & Wanner I, Table 1.2); SciPy's DOP853 through ``replay`` (the
continuous ∫‖z‖² under the same held fault, integrated across its jumps); ``jax.hessian`` of
the step map and stage cost. The Newton step of this game against the dense solve is
tests/test_riccati.py's robust case (the paper's robot).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import EXAMPLES, joint_game

import minmaxpid as mmp
from minmaxpid._jax import jax, jnp
from minmaxpid.config import ConfigError, problem_from_dict
from minmaxpid.derivatives.rk4_adjoint import rk4_contracted_hessians, rk4_jacobians
from minmaxpid.derivatives.stage import stage_derivatives
from minmaxpid.discretize import rollout
from minmaxpid.evaluation.simulator import SimulatorOptions
from minmaxpid.metrics import cost_terms
from minmaxpid.objective import state_cost
from minmaxpid.synthesis import NewtonOptions, concavity_threshold, solve_saddle
from minmaxpid.synthesis.game import Game
from minmaxpid.validation import replay

# Well-damped gains of the paper's robot (K_P ≈ 67, K_D ≈ 37, K_I ≈ 5, 2, 1).
DAMPED = np.array([67.0, 66.0, 71.0, 37.0, 37.0, 28.0, 5.0, 2.0, 1.0])


def paper_robust(t_f: float, N: int) -> Game:
    problem = mmp.load_problem(EXAMPLES / "paper.toml").replace(horizon=mmp.Horizon(t_f, N))
    return Game.from_preset(problem, "robust")


def test_robust_preset_is_the_consistent_game_and_paper_keeps_ab4():
    problem = mmp.load_problem(EXAMPLES / "paper.toml").replace(horizon=mmp.Horizon(0.1, 20))
    robust, paper = Game.from_preset(problem, "robust"), Game.from_preset(problem, "paper")
    assert (robust.problem.scheme.name, robust.problem.quadrature) == ("rk4", "rk4")
    assert (paper.problem.scheme.name, paper.problem.quadrature) == ("ab4", "rectangle")
    # The measurement filter is the robust game's; the paper's loop has none.
    assert (robust.problem.filter_time, paper.problem.filter_time) == (problem.filter_time, 0.0)
    assert robust.problem.filter_time > 0 and robust.P0.shape == (15, 15)
    assert paper.problem.loop.n_x == 9


def test_rk4_objective_is_the_augmented_system_stepped_by_hand():
    """J = Σ c_i − μτΣ‖φ_i‖², (x, c) stepped by RK4 on Ẋ = [f; S] in NumPy, φ_i held."""
    N, t_f, mu = 40, 0.04, 2.0
    p = paper_robust(t_f, N).problem
    loop, k, tau, Q, R = p.loop, p.k0, t_f / N, p.weights.Q, p.weights.R
    phi = 0.05 * np.random.default_rng(3).standard_normal((N, loop.n_phi))
    rhs, pid = jax.jit(loop.rhs), jax.jit(loop.pid)

    def F(X, ph):
        x = X[:-1]
        u, q_hat = np.asarray(pid(x, k, ph)), x[:loop.n]
        return np.concatenate([np.asarray(rhs(x, k, ph)), [q_hat @ Q @ q_hat + u @ R @ u]])

    X = np.concatenate([p.x0, [0.0]])
    for i in range(N):
        k1 = F(X, phi[i])
        k2 = F(X + 0.5 * tau * k1, phi[i])
        k3 = F(X + 0.5 * tau * k2, phi[i])
        k4 = F(X + tau * k3, phi[i])
        X = X + tau / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert p.objective(phi=phi, mu=mu) == pytest.approx(X[-1] - mu * tau * np.sum(phi ** 2),
                                                        rel=1e-12)
    traj = p.simulate(phi=phi)
    np.testing.assert_allclose(traj.x[-1], X[:-1], rtol=1e-12, atol=1e-14)
    terms = cost_terms(traj, p.weights, "rk4", p.scheme)
    assert terms["position"] + terms["control"] == pytest.approx(X[-1], rel=1e-12)


def _held_on_knots(N: int, t_f: float, values: np.ndarray) -> np.ndarray:
    """φ_i = values[j] for t_i in the j-th of len(values) equal intervals: the same held,
    jumping fault for every N that the knots divide."""
    j = (np.arange(N) * len(values)) // N
    return values[j]


def test_consistency_order_under_held_jumping_faults():
    """|J_N − J_continuous| ~ τ^p under a fault that jumps: p ≥ 3.5 for the robust game (RK4,
    "rk4" quadrature), with and without the measurement filter, p ≈ 1 for the paper's AB4 with
    the left sum. Oracle: DOP853 (replay), the simulator's own NumPy form of the filtered law."""
    t_f, sizes = 0.4, np.array([200, 400, 800])
    rng = np.random.default_rng(7)
    n_phi = 6
    values = 0.3 * rng.standard_normal((8, n_phi))  # 8 jumps of O(0.3) on every channel
    delta = 0.05 * rng.standard_normal(9)
    slopes = {}
    for preset, T_f in (("robust", 0.0), ("paper", 0.0), ("robust filtered", 0.01)):
        errors, state_errors = [], []
        for N in sizes:
            base = mmp.load_problem(EXAMPLES / "paper.toml").replace(
                horizon=mmp.Horizon(t_f, int(N)), filter_time=T_f)
            p = Game.from_preset(base, preset.split()[0]).problem
            assert p.filter_time == T_f
            phi = _held_on_knots(int(N), t_f, values)
            d = np.concatenate([delta, 0.05 * rng.standard_normal(6)]) if T_f else delta
            r = replay(p, DAMPED, d, phi, mu=1.0,
                       options=SimulatorOptions(rtol=1e-13, atol=1e-15))
            assert r.status == "ok", r.reason
            errors.append(abs(r.J_discrete - r.J_continuous))
            state_errors.append(r.state_error)
        slopes[preset] = -np.polyfit(np.log2(sizes), np.log2(errors), 1)[0]
        slopes[preset + " states"] = -np.polyfit(np.log2(sizes), np.log2(state_errors), 1)[0]
    assert slopes["robust"] >= 3.5 and slopes["robust states"] >= 3.5, slopes
    # The measurement filter (state 5n) in both the game and the independent simulator.
    assert slopes["robust filtered"] >= 3.5 and slopes["robust filtered states"] >= 3.5, slopes
    assert slopes["paper"] < 2.0, slopes  # AB4 across jumps + the left sum: first order


@pytest.fixture(scope="module", params=[0.0, 0.03], ids=["unfiltered", "filtered"])
def small_rk4_game(request):
    """The linear joint on N = 10 in the consistent game, at a generic point; without and
    with the measurement filter (T_f = 0.03 s, state 5n)."""
    base = joint_game("robust")
    N = 10
    problem = base.problem.replace(horizon=mmp.Horizon(0.1, N), filter_time=request.param)
    game = Game(problem, np.eye(problem.loop.n_x), "robust")
    p = game.problem
    assert (p.scheme.name, p.quadrature) == ("rk4", "rk4")
    rng = np.random.default_rng(0)
    k = jnp.asarray(p.k0 * (1.0 + 0.1 * rng.standard_normal(p.loop.n_k)))
    delta = jnp.asarray(0.1 * rng.standard_normal(p.loop.n_x))
    phi = jnp.asarray(0.1 * rng.standard_normal((N, p.loop.n_phi)))
    args = (p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(game.P0_array), k, delta, phi)
    return game, args, 30.0


@pytest.mark.parametrize("method", ["structured", "generic", "adjoint"])
def test_stage_derivatives_match_autodiff(small_rk4_game, method):
    """Step map and L_i = c_i − τμ‖φ_i‖² with their w-derivatives vs jax.jacfwd / jax.hessian:
    the chain rule through the RK4 stages ("structured"), the whole-step lift ("generic"), and
    the sweep's forward Jacobians with the second-order adjoint's λ-contracted Hessian
    λ_{i+1}ᵀ∇²x_{i+1} + ∇²L_i ("adjoint", derivatives/rk4_adjoint.py) for a random λ."""
    game, (scheme, weights, x0, _, k, delta, phi), mu = small_rk4_game
    loop, N = scheme.loop, phi.shape[0]
    n_x, n_k = loop.n_x, loop.n_k
    s = rollout(scheme, x0 + delta, k, phi)
    lam = jnp.asarray(np.random.default_rng(5).standard_normal((N, n_x)))
    if method == "adjoint":
        L_a, L_w_a, A_a, cache = rk4_jacobians(scheme, weights, s, k, phi, mu)
        H_a = rk4_contracted_hessians(scheme, cache, lam, mu)
    else:
        d = stage_derivatives(scheme, weights, s, k, phi, mu, method)

    def step_cost(w):
        x, kk, p = w[:n_x], w[n_x:n_x + n_k], w[n_x + n_k:]
        x_next, c = scheme.step_and_cost(x, kk, p, lambda a, b, e: state_cost(loop, weights, a, b, e))
        return x_next, c - scheme.tau * mu * p @ p

    oracle = jax.jit(lambda w: (step_cost(w), jax.jacfwd(step_cost)(w), jax.hessian(step_cost)(w)))
    for i in (0, 1, N // 2, N - 1):
        (x1, L), (A, L_w), (A_ww, L_ww) = oracle(jnp.concatenate([s[i], k, phi[i]]))
        if method == "adjoint":
            pairs = ((L_a[i], L), (L_w_a[i], L_w), (A_a[i], A),
                     (H_a[i], jnp.einsum("a,abc->bc", lam[i], A_ww) + L_ww))
        else:
            pairs = ((d.L[i], L), (d.L_z[i], L_w), (d.L_zz[i], L_ww),
                     (d.full_z[i], A), (d.full_zz[i], A_ww))
        for ours, ref in pairs:
            scale = max(1.0, float(np.abs(ref).max()))
            np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(s[i + 1], x1, rtol=1e-14, atol=1e-15)


def test_grid_convergence_of_the_threshold_and_the_saddle():
    """The certified numbers do not move with N: the concavity threshold of fixed gains at
    N, 2N, 4N agrees to 0.5 % (measured 2e-4 relative here), and the saddle point of the linear
    joint at a fixed μ gives J* and gains at N and 2N within 1 %."""
    thresholds = [concavity_threshold(paper_robust(0.3, N).problem, DAMPED, P0=np.eye(15),
                                      rtol=1e-6) for N in (150, 300, 600)]  # with its filter
    spread = (max(thresholds) - min(thresholds)) / min(thresholds)
    assert spread < 5e-3, thresholds

    base = joint_game("robust")
    results = []
    for N in (200, 400):
        game = Game(base.problem.replace(horizon=mmp.Horizon(2.0, N)), base.P0, "robust")
        mu = 2.0 * concavity_threshold(game.problem, P0=game.P0)
        if not results:
            mu_fixed = mu
        res = solve_saddle(game, mu_fixed, options=NewtonOptions(tol=1e-7))
        assert res.status == "converged", res.reason
        results.append(res)
    a, b = results
    assert abs(a.J - b.J) <= 1e-2 * abs(b.J), (a.J, b.J)
    np.testing.assert_allclose(np.asarray(a.k), np.asarray(b.k), rtol=1e-2)


def test_rk4_quadrature_needs_the_rk4_scheme():
    data = {"robot": {"model": "cylindrical_3dof"},
            "task": {"q0": [0, 0, 0], "qd": ["pi/2", 0.2, 0.1]},
            "gains": {"K_P": [120, 100, 50], "K_D": [110, 50, 30], "K_I": [50, 50, 20]}}
    problem = problem_from_dict({**data, "horizon": {"scheme": "rk4", "quadrature": "rk4"}})
    assert (problem.scheme.name, problem.quadrature) == ("rk4", "rk4")
    with pytest.raises(ConfigError, match="quadrature") as info:
        problem_from_dict({**data, "horizon": {"quadrature": "rk4"}}, source="x.toml")
    assert "'rk4'" in str(info.value) and "ab4" in str(info.value)
    with pytest.raises(ValueError, match="needs scheme 'rk4', got scheme 'ab4'"):
        problem.replace(scheme_name="ab4")
