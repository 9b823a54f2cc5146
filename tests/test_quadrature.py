"""The optional 4th-order quadrature of the running cost (issue 6, item 2; docs/quadrature.md).

Reference oracles: the closed loop augmented with the cost state ċ = S, integrated by hand in
NumPy (RK4 start-up for x, Simpson's 3/8 for c, then AB4 for both); SciPy's DOP853
(``simulate_scenarios``) for the continuous ∫‖z‖²; ``jax.grad``/``jax.hessian`` of the stage
cost and the dense Newton step (``dense_newton_step``) for the derivatives.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import joint_game

import minmaxpid as mmp
from minmaxpid._jax import jax, jnp
from minmaxpid.config import ConfigError, problem_from_dict
from minmaxpid.derivatives.stage import stage_derivatives
from minmaxpid.discretize import Trajectory, make_scheme, quadrature_weights, rollout
from minmaxpid.evaluation.faults import Fault, Scenario
from minmaxpid.evaluation.simulator import SimulatorOptions, simulate_scenarios
from minmaxpid.metrics import cost_terms
from minmaxpid.objective import Weights, state_cost
from minmaxpid.synthesis import NewtonOptions, concavity_threshold, riccati, solve_saddle
from minmaxpid.synthesis.game import Game, dense_newton_step, game_gradient

AB4 = np.array([55.0, -59.0, 37.0, -9.0]) / 24.0  # HNW I, Table III.1.1
SIMPSON38 = np.array([1.0, 3.0, 3.0, 1.0]) * 3.0 / 8.0  # HNW I, §II.1


@dataclasses.dataclass(frozen=True)
class SmoothFault(Fault):
    """φ_c(t) = a sin⁴(ωt): flat to third order at t = 0, so that the RK4 start-up (φ held over
    a step) keeps 4th order (as in tests/test_simulator.py)."""

    amplitude: float = 0.05
    omega: float = 6.0
    kind = "smooth"

    def signal(self, t):
        return self.amplitude * np.sin(self.omega * np.asarray(t)) ** 4


def hand_weights(N: int) -> np.ndarray:
    """w_i written out: (0, 55, −4, 33)/24, ones, (33, −4, 55)/24 (N ≥ 7)."""
    return np.concatenate([[0.0, 55.0, -4.0, 33.0], np.full(N - 7, 24.0), [33.0, -4.0, 55.0]]) / 24


def test_weights_are_simpson_then_ab4():
    for N in (7, 8, 20):
        np.testing.assert_allclose(quadrature_weights(N, "ab4"), hand_weights(N), rtol=0, atol=1e-15)
        assert quadrature_weights(N, "ab4").sum() == pytest.approx(N, rel=1e-15)
    np.testing.assert_array_equal(quadrature_weights(9, "rectangle"), np.ones(9))


def test_ab4_objective_is_the_cost_state_integrated_by_hand():
    """J("ab4") = c_N − μτΣ‖φ_i‖², c the cost state of Ẋ = [f; S] stepped in plain NumPy."""
    N, t_f, mu = 500, 0.5, 2.0  # the convergence test's problem: its objective is compiled once
    problem = mmp.load_problem("examples/paper.toml").replace(horizon=mmp.Horizon(t_f, N),
                                                               quadrature="ab4")
    loop, k, tau = problem.loop, problem.k0, t_f / N
    Q, R = problem.weights.Q, problem.weights.R
    phi = 0.05 * np.random.default_rng(3).standard_normal((N, loop.n_phi))
    rhs, pid = jax.jit(loop.rhs), jax.jit(loop.pid)

    def F(x, p):  # Ẋ = [f(x, k, φ); S(x, k, φ)], S = q̂ᵀQq̂ + uᵀRu
        u, q_hat = np.asarray(pid(x, k, p)), x[:loop.n]
        return np.asarray(rhs(x, k, p)), q_hat @ Q @ q_hat + u @ R @ u

    x = [np.asarray(problem.x0)]
    for i in range(3):  # RK4 start-up of x, φ_i held
        k1 = F(x[i], phi[i])[0]
        k2 = F(x[i] + 0.5 * tau * k1, phi[i])[0]
        k3 = F(x[i] + 0.5 * tau * k2, phi[i])[0]
        k4 = F(x[i] + tau * k3, phi[i])[0]
        x.append(x[i] + tau / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    hist = [F(x[i], phi[i]) for i in range(4)]
    c = tau * SIMPSON38 @ np.array([h[1] for h in hist])  # c_3 on [t_0, t_3]
    for i in range(3, N):  # AB4 on X = [x; c]
        if i > 3:
            hist.append(F(x[i], phi[i]))
        f = [hist[i - j] for j in range(4)]
        x.append(x[i] + tau * sum(b * fj[0] for b, fj in zip(AB4, f)))
        c += tau * sum(b * fj[1] for b, fj in zip(AB4, f))
    assert problem.objective(phi=phi, mu=mu) == pytest.approx(c - mu * tau * np.sum(phi ** 2),
                                                              rel=1e-12)
    # The reports' parts of J, on the hand-stepped trajectory (u_i from the same control law).
    x = np.array(x)
    u = np.array([np.asarray(pid(xi, k, p)) for xi, p in zip(x, np.vstack([phi, phi[-1:]]))])
    traj = Trajectory(t=np.arange(N + 1) * tau, x=x, u=u, tau=u, phi=phi, q_d=loop.q_d,
                      scheme="ab4")
    terms = cost_terms(traj, problem.weights, quadrature="ab4")
    assert terms["position"] + terms["control"] == pytest.approx(c, rel=1e-12)


@pytest.mark.parametrize("faults", [(), (SmoothFault(0), SmoothFault(4, amplitude=0.5))],
                         ids=["phi=0", "smooth fault"])
def test_convergence_order_against_the_continuous_energy(faults):
    """|J_N(μ = 0) − ∫‖z‖²| ~ τ^p: p ≈ 1 for the left sum (55), p ≈ 4 for "ab4" (DOP853 oracle)."""
    paper = mmp.load_problem("examples/paper.toml")
    t_f, sizes = 0.5, np.array([500, 1000, 2000])  # N = 250 leaves AB4's stability region
    exact = simulate_scenarios(paper.replace(horizon=mmp.Horizon(t_f, sizes[0])), paper.k0,
                               [Scenario("s", "smooth", faults)],
                               options=SimulatorOptions(rtol=1e-13, atol=1e-15))[0].energy["z"]
    slopes = {}
    for quadrature in ("rectangle", "ab4"):
        errors = []
        for N in sizes:
            problem = paper.replace(horizon=mmp.Horizon(t_f, int(N)), quadrature=quadrature)
            phi = np.zeros((N, problem.loop.n_phi))
            for f in faults:
                phi[:, f.channel] = f.signal(np.arange(N) * t_f / N)  # φ_i = φ(t_i)
            errors.append(abs(problem.objective(phi=phi, mu=0.0) - exact))
        slopes[quadrature] = -np.polyfit(np.log2(sizes), np.log2(errors), 1)[0]
    # Measured: 1.03 and 3.74 in both cases (docs/quadrature.md). The fault moves ∫‖z‖² by 17
    # (123.3 → 140.0), far more than these errors, so sampling it wrongly could not pass.
    assert 0.8 < slopes["rectangle"] < 1.3, slopes
    assert slopes["ab4"] >= 3.5, slopes


@pytest.fixture(scope="module")
def small_ab4_game():
    """The linear joint of tests/helpers.py on N = 12, "ab4" quadrature, at a generic point."""
    base = joint_game("robust")
    N = 12
    game = Game(base.problem.replace(horizon=mmp.Horizon(0.12, N), quadrature="ab4"), base.P0)
    p = game.problem
    rng = np.random.default_rng(0)
    k = jnp.asarray(p.k0 * (1.0 + 0.1 * rng.standard_normal(p.loop.n_k)))
    delta = jnp.asarray(0.1 * rng.standard_normal(p.loop.n_x))
    phi = jnp.asarray(0.1 * rng.standard_normal((N, p.loop.n_phi)))
    args = (p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(game.P0_array), k, delta, phi)
    return game, args, 30.0


@pytest.mark.parametrize("method", ["structured", "generic"])
def test_stage_derivatives_match_autodiff(small_ab4_game, method):
    """L_i = τ(w_i S_i − μ‖φ_i‖²) and its z-derivatives vs jax.grad / jax.hessian."""
    game, (scheme, weights, x0, _, k, delta, phi), mu = small_ab4_game
    loop, N = scheme.loop, phi.shape[0]
    n_x, n_k = loop.n_x, loop.n_k
    s = rollout(scheme, x0 + delta, k, phi)
    d = stage_derivatives(scheme, weights, s, k, phi, mu, method)

    def cost(z, w_i):
        x, kk, p = z[:n_x], z[n_x:n_x + n_k], z[n_x + n_k:]
        return scheme.tau * (w_i * state_cost(loop, weights, x, kk, p) - mu * p @ p)

    oracle = jax.jit(lambda z, w_i: (cost(z, w_i), jax.grad(cost)(z, w_i),
                                     jax.hessian(cost)(z, w_i)))
    x, w = scheme.state(s), hand_weights(N)
    for i in (0, 1, 2, 5, N - 2, N - 1):
        ref = oracle(jnp.concatenate([x[i], k, phi[i]]), w[i])
        for ours, r in zip((d.L[i], d.L_z[i], d.L_zz[i]), ref):
            scale = max(1.0, float(np.abs(r).max()))
            np.testing.assert_allclose(ours, r, rtol=0, atol=1e-12 * scale)


def test_riccati_step_matches_the_dense_newton_step(small_ab4_game):
    """Gradient vs reverse mode, Newton direction vs the dense solve of jax.hessian (1e-8)."""
    game, args, mu = small_ab4_game
    n_x = game.problem.loop.n_x
    sw = riccati.sweep(*args, mu)
    J, g_k, g_delta, g_phi = game_gradient(*args, mu)
    np.testing.assert_allclose(float(sw.J), float(J), rtol=1e-13)
    for ours, ref in ((sw.g_k, g_k), (sw.g_delta, g_delta), (sw.g_phi, g_phi)):
        np.testing.assert_allclose(ours, ref, rtol=1e-10, atol=1e-12 * float(jnp.abs(ref).max()))
    st0 = riccati.stage0(n_x, True, sw, args[3], args[5], mu)
    d_k = -np.linalg.solve(np.asarray(st0.H_k), np.asarray(st0.g_k))
    d_delta, d_phi = riccati.direction(n_x, True, sw, st0, jnp.asarray(d_k))
    r_k, r_delta, r_phi = dense_newton_step(*args, mu, True)
    for ours, ref in ((d_k, r_k), (d_delta, r_delta), (d_phi, r_phi)):
        assert np.abs(np.asarray(ours) - ref).max() <= 1e-8 * np.abs(ref).max()


def test_saddle_solve_converges_with_ab4_quadrature(small_ab4_game):
    game = small_ab4_game[0]  # N = 12: its compiled sweep is the Riccati test's
    mu = 2.0 * concavity_threshold(game.problem, P0=game.P0)
    res = solve_saddle(game, mu, options=NewtonOptions(tol=1e-8))
    assert res.status == "converged", res.reason
    c = res.checks
    assert c["min_pivot"] > 0 and c["stage0_max_eig"] < 0 and c["min_eig_reduced_hessian"] > 0
    p = game.problem
    J = game_gradient(p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(game.P0_array),
                      res.k, res.delta, res.phi, res.mu)[0]
    assert float(abs(J - res.J)) <= 1e-12 * abs(res.J)


def test_option_is_validated_and_read_from_the_config():
    data = {"robot": {"model": "cylindrical_3dof"},
            "task": {"q0": [0, 0, 0], "qd": ["pi/2", 0.2, 0.1]},
            "gains": {"K_P": [120, 100, 50], "K_D": [110, 50, 30], "K_I": [50, 50, 20]}}
    assert problem_from_dict(data).scheme.quadrature == "rectangle"  # the paper's (55)
    for value in ("rectangle", "ab4"):
        problem = problem_from_dict({**data, "horizon": {"quadrature": value}})
        assert problem.quadrature == problem.scheme.quadrature == value
    for bad in ("simpson", 4):
        with pytest.raises(ConfigError, match=r"\[horizon\] quadrature must be one of") as info:
            problem_from_dict({**data, "horizon": {"quadrature": bad}}, source="x.toml")
        assert repr(bad) in str(info.value) and str(info.value).startswith("x.toml")
    problem = problem_from_dict(data)
    with pytest.raises(ValueError, match="quadrature must be one of .* got 'trapezoid'"):
        problem.replace(quadrature="trapezoid")
    with pytest.raises(ValueError, match="quadrature"):
        make_scheme("rk4", problem.loop, 1e-3, quadrature="midpoint")
    # A static field: the two quadratures are different compiled objectives, not a stale cache.
    # (N = 500, t_f = 0.5 s: compiled already by the convergence test.)
    J = {q: problem.replace(horizon=mmp.Horizon(0.5, 500), quadrature=q).objective()
         for q in ("rectangle", "ab4")}
    assert J["rectangle"] != J["ab4"]
