"""The objective J(k, φ; μ) of eqs. (55)–(56) (docs/formulation.md §4) and its autodiff gradient."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from minmaxpid._jax import jax, jnp
from minmaxpid.discretize import make_scheme, simulate
from minmaxpid.loop import Gains
from minmaxpid.objective import Weights, objective, objective_and_gradient
from minmaxpid.problem import Horizon, Problem, Task
from minmaxpid.robots.cylindrical import CylindricalRobot

K0 = Gains([120.0, 100.0, 50.0], [110.0, 50.0, 30.0], [50.0, 50.0, 20.0])  # eq. (98)
TASK = Task([0.0, 0.0, 0.0], [np.pi / 2, 0.2, 0.1])


@pytest.fixture(scope="module")
def small():
    problem = Problem(CylindricalRobot(), TASK, K0, horizon=Horizon(0.1, 100))
    rng = np.random.default_rng(1)
    phi = 0.05 * rng.standard_normal((100, problem.loop.n_phi))
    return problem, phi


def test_sum_runs_over_stages_0_to_N_minus_1(small):
    problem, phi = small
    traj = simulate(problem.scheme, problem.x0, problem.k0, phi)
    tau = problem.horizon.tau
    # Eq. (55)–(56) with Q = R = I, written out from the trajectory's q̂_i and u_i, i < N.
    expected = tau * np.sum(np.sum(traj.q_hat[:-1] ** 2, 1) + np.sum(traj.u[:-1] ** 2, 1)
                            - 3.0 * np.sum(phi ** 2, 1))
    J = objective(problem.scheme, problem.weights, problem.x0, problem.k0, phi, 3.0)
    np.testing.assert_allclose(J, expected, rtol=1e-13)


def test_objective_is_affine_in_mu(small):
    problem, phi = small
    args = (problem.scheme, problem.weights, problem.x0, problem.k0, phi)
    J0, J5 = objective(*args, 0.0), objective(*args, 5.0)
    # ∂J/∂μ = −τ Σ ‖φ_i‖² exactly (eq. 56).
    np.testing.assert_allclose(J0 - J5, 5.0 * problem.horizon.tau * np.sum(phi ** 2),
                               rtol=0, atol=1e-13 * abs(J0))


def test_weights_enter_as_q_hat_Q_q_hat_plus_u_R_u(small):
    problem, phi = small
    weights = Weights(np.diag([2.0, 0.0, 0.0]), np.zeros((3, 3)))
    traj = simulate(problem.scheme, problem.x0, problem.k0, phi)
    J = objective(problem.scheme, weights, problem.x0, problem.k0, phi, 0.0)
    np.testing.assert_allclose(J, 2.0 * problem.horizon.tau * np.sum(traj.q_hat[:-1, 0] ** 2),
                               rtol=1e-13)


def test_gradient_matches_central_differences(small):
    problem, phi = small
    mu = 2.0
    J, g_k, g_phi = objective_and_gradient(problem.scheme, problem.weights, problem.x0,
                                           problem.k0, phi, mu)
    f = jax.jit(lambda k, p: objective(problem.scheme, problem.weights, problem.x0, k, p, mu))
    k0 = np.asarray(problem.k0)
    # Reference: central differences, h = 1e-5 relative (truncation ~h², rounding ~eps/h).
    for j in range(k0.shape[0]):
        h = 1e-5 * k0[j]
        e = np.zeros_like(k0)
        e[j] = h
        fd = (f(k0 + e, phi) - f(k0 - e, phi)) / (2 * h)
        np.testing.assert_allclose(g_k[j], fd, rtol=1e-6, atol=1e-9)
    for (i, c) in [(0, 0), (3, 2), (50, 4), (99, 5)]:
        h = 1e-6
        e = np.zeros_like(phi)
        e[i, c] = h
        fd = (f(k0, phi + e) - f(k0, phi - e)) / (2 * h)
        np.testing.assert_allclose(g_phi[i, c], fd, rtol=1e-6, atol=1e-10)


def test_discrete_J_converges_to_the_continuous_integral_at_first_order():
    """Left-rectangle (55) on a 4th-order trajectory: first-order convergence to ∫ F dt."""
    problem = Problem(CylindricalRobot(), TASK, K0, horizon=Horizon(0.5, 1000))
    k = jnp.asarray(problem.k0)
    phi0 = jnp.zeros(problem.loop.n_phi)

    @jax.jit
    def augmented(x):
        xdot, u = problem.loop(x[:-1], k, phi0)
        q_hat = x[: problem.n]
        return jnp.concatenate([xdot, (q_hat @ q_hat + u @ u)[None]])

    # Reference: the running cost integrated as an extra state by DOP853 (independent quadrature).
    sol = solve_ivp(lambda t, x: np.asarray(augmented(jnp.asarray(x))), (0.0, 0.5),
                    np.concatenate([problem.x0, [0.0]]), method="DOP853", rtol=1e-12, atol=1e-12)
    J_cont = sol.y[-1, -1]
    errors = []
    for N in (1000, 2000, 4000):
        scheme = make_scheme("ab4", problem.loop, 0.5 / N)
        J = objective(scheme, problem.weights, problem.x0, problem.k0,
                      np.zeros((N, problem.loop.n_phi)), 0.0)
        errors.append(abs(float(J) - J_cont))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    np.testing.assert_allclose(ratios, 2.0, rtol=0.05)  # halving τ halves the error
