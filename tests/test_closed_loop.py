"""The faulty closed loop (7)–(8), (13)–(16), gains and the small SPD solve."""

import numpy as np
import pytest

from minmaxpid._jax import jnp
from minmaxpid.discretize import simulate
from minmaxpid.loop import ClosedLoop, FaultModel, Gains
from minmaxpid.loop.spd_solve import spd_solve
from minmaxpid.problem import Horizon, Problem, Task
from minmaxpid.robots import CylindricalRobot

ROBOT = CylindricalRobot()
QD = np.array([np.pi / 2, 0.2, 0.1])


def numpy_closed_loop(robot, q_d, F_p, F_v, x, k, phi):
    """Eqs. (13)–(16) written out in NumPy from M, C(q, q̇)q̇ (the reference)."""
    n = robot.n
    q_hat, dq, v = x[:n], x[n:2 * n], x[2 * n:]
    K_P, K_D, K_I = k[:n], k[n:2 * n], k[2 * n:]
    phi_p, phi_v = phi[:F_p.shape[1]], phi[F_p.shape[1]:]
    q = q_hat + q_d
    u = -K_P * (q_hat + F_p @ phi_p) - K_D * (dq + F_v @ phi_v) - K_I * v          # (13)
    M = np.asarray(robot.M(jnp.asarray(q)))
    ddq = np.linalg.solve(M, u - np.asarray(robot.Cqd(jnp.asarray(q), jnp.asarray(dq))))  # (15)
    return np.concatenate([dq, ddq, q_hat + F_p @ phi_p]), u                      # (16)


@pytest.mark.parametrize("F_p, F_v", [
    (np.eye(3), np.eye(3)),
    (np.array([[1.0, 0.0], [0.5, 1.0], [0.0, -2.0]]), np.array([[0.3], [0.0], [1.0]])),
])
def test_loop_matches_the_equations(F_p, F_v):
    loop = ClosedLoop(ROBOT, QD, FaultModel(F_p, F_v))
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.standard_normal(9)
        k = rng.uniform(1.0, 100.0, 9)
        phi = rng.standard_normal(loop.n_phi)
        xdot, u = loop(jnp.asarray(x), jnp.asarray(k), jnp.asarray(phi))
        xdot_ref, u_ref = numpy_closed_loop(ROBOT, QD, F_p, F_v, x, k, phi)
        np.testing.assert_allclose(xdot, xdot_ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(u, u_ref, rtol=1e-13, atol=1e-13)
        # Eq. (11): the actuators add gravity compensation g(q) to the PID torque.
        tau = loop.applied_torque(jnp.asarray(x), jnp.asarray(k), jnp.asarray(phi))
        g = ROBOT.g(jnp.asarray(x[:3] + QD))
        np.testing.assert_allclose(tau - g, u_ref, rtol=1e-13, atol=1e-12)
        # Eqs. (7)–(8): the readings the controller sees.
        q_bar, dq_bar = loop.faults.measured(jnp.asarray(x[:3] + QD), jnp.asarray(x[3:6]),
                                             jnp.asarray(phi))
        np.testing.assert_allclose(q_bar, x[:3] + QD + F_p @ phi[:F_p.shape[1]], rtol=1e-14)
        np.testing.assert_allclose(dq_bar, x[3:6] + F_v @ phi[F_p.shape[1]:], rtol=1e-14)


def test_constant_position_bias_is_followed_by_the_integral_action():
    """With integral action a constant bias b on the position reading drives q̂ → −F_p b
    (docs/formulation.md §10: the floor of the L2-gain with Q = I)."""
    gains = Gains([120.0, 100.0, 50.0], [30.0, 60.0, 20.0], [200.0, 150.0, 100.0])
    problem = Problem(ROBOT, Task([0.0, 0.0, 0.0], QD), gains, horizon=Horizon(20.0, 20000))
    problem.check_stability()
    b = np.array([0.01, -0.02, 0.005])
    phi = np.tile(np.concatenate([b, np.zeros(3)]), (20000, 1))
    traj = simulate(problem.scheme, problem.x0, problem.k0, phi)
    np.testing.assert_allclose(traj.q_hat[-1], -b, atol=1e-6)
    np.testing.assert_allclose(traj.dq[-1], 0.0, atol=1e-6)


@pytest.mark.parametrize("n", [1, 2, 3, 6, 9])
def test_spd_solve_matches_lapack(n):
    rng = np.random.default_rng(n)
    A = rng.standard_normal((n, n))
    M = A @ A.T + n * np.eye(n)
    b = rng.standard_normal(n)
    np.testing.assert_allclose(spd_solve(jnp.asarray(M), jnp.asarray(b)), np.linalg.solve(M, b),
                               rtol=1e-12, atol=1e-12)


def test_gains_validation_names_the_parameter():
    with pytest.raises(ValueError, match=r"K_D must be positive .*diag\(110, -1, 30\)"):
        Gains([120, 100, 50], [110, -1, 30], [50, 50, 20])
    with pytest.raises(ValueError, match=r"K_I must be 3 numbers"):
        Gains([120, 100, 50], [110, 50, 30], [50, 50])
    with pytest.raises(ValueError, match=r"K_P must be finite"):
        Gains([np.nan, 100, 50], [110, 50, 30], [50, 50, 20])
    with pytest.raises(ValueError, match=r"K_P must be diagonal"):
        Gains([[1.0, 2.0], [0.0, 1.0]], [1, 1], [1, 1])
    k = np.arange(1.0, 10.0)
    np.testing.assert_array_equal(Gains.from_vector(k).vector(), k)


def test_fault_model_validation_names_the_parameter():
    with pytest.raises(ValueError, match=r"F_p must be a number or a matrix with 3 rows"):
        FaultModel.from_spec(3, F_p=[[1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match=r"F_v must be finite"):
        FaultModel.from_spec(3, F_v=float("inf"))
    with pytest.raises(ValueError, match=r"qd must have 3 entries"):
        ClosedLoop(ROBOT, [0.0, 1.0], FaultModel.from_spec(3))
