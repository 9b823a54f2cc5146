"""Hyper-dual stage derivatives (eq. 72) of the step map (54) and stage cost (56) vs JAX autodiff.

Reference oracles: ``jax.jacfwd``/``jax.hessian`` of the scheme's own step functions and of
the stage cost — an independent differentiation of the same code. Tolerance 1e-12 relative
to the largest entry (the issue's requirement).
"""

import numpy as np
import pytest

from minmaxpid._jax import jax, jnp
from minmaxpid.derivatives.stage import contracted_step_hessian, stage_derivatives, step_jacobians
from minmaxpid.discretize import rollout
from minmaxpid.loop import Gains
from minmaxpid.objective import Weights, stage_cost
from minmaxpid.problem import Horizon, Problem, Task
from minmaxpid.robots import CylindricalRobot, Planar2LinkRobot

RTOL = 1e-12

CASES = {
    "cylindrical-ab4": (CylindricalRobot(), Task([0.0, 0.0, 0.0], [np.pi / 2, 0.2, 0.1]),
                        Gains([120.0, 100.0, 50.0], [110.0, 50.0, 30.0], [50.0, 50.0, 20.0]), "ab4"),
    "cylindrical-rk4": (CylindricalRobot(), Task([0.1, -0.1, 0.2], [np.pi / 2, 0.2, 0.1]),
                        Gains([120.0, 100.0, 50.0], [110.0, 50.0, 30.0], [50.0, 50.0, 20.0]), "rk4"),
    "planar-ab4": (Planar2LinkRobot(), Task([-np.pi / 2, 0.0], [-np.pi / 4, np.pi / 2]),
                   Gains([300.0, 60.0], [45.0, 9.0], [700.0, 140.0]), "ab4"),
}


def close(actual, reference):
    scale = max(1.0, float(np.abs(reference).max()))
    np.testing.assert_allclose(actual, reference, rtol=0, atol=RTOL * scale)


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    robot, task, gains, scheme = CASES[request.param]
    weights = Weights(np.diag(np.linspace(1.0, 2.0, robot.n)), 1e-2 * np.eye(robot.n))
    problem = Problem(robot, task, gains, horizon=Horizon(0.012, 12), weights=weights,
                      scheme_name=scheme)
    rng = np.random.default_rng(7)
    phi = jnp.asarray(0.05 * rng.standard_normal((12, problem.loop.n_phi)))
    k = jnp.asarray(problem.k0)
    s = rollout(problem.scheme, jnp.asarray(problem.x0), k, phi)
    mu = 3.0
    d = stage_derivatives(problem.scheme, problem.weights, s, k, phi, mu)
    return problem, s, k, phi, mu, d


def step_of_w(problem, i):
    scheme = problem.scheme
    n_s, n_k = scheme.n_s, problem.loop.n_k
    step = scheme.startup_step if i < scheme.n_startup else scheme.step
    return lambda w: step(w[:n_s], w[n_s:n_s + n_k], w[n_s + n_k:])


@pytest.fixture(scope="module")
def oracles(case):
    """jax.jacfwd and jax.hessian of λᵀφ̂ for the start-up and the main step, compiled once."""
    problem = case[0]
    out = {}
    for kind, i in (("startup", 0), ("main", problem.scheme.n_startup)):
        F = step_of_w(problem, i)
        out[kind] = (jax.jit(jax.jacfwd(F)), jax.jit(jax.hessian(lambda w, lam, F=F: lam @ F(w))))
    return out


@pytest.mark.parametrize("i", [0, 2, 3, 11])
def test_step_jacobian_and_contracted_hessian(case, oracles, i):
    problem, s, k, phi, mu, d = case
    jac, hess = oracles["startup" if i < problem.scheme.n_startup else "main"]
    w = jnp.concatenate([s[i], k, phi[i]])
    close(step_jacobians(problem.scheme, d)[i], jac(w))
    lam = jnp.asarray(np.random.default_rng(i).standard_normal((phi.shape[0], problem.scheme.n_s)))
    H = contracted_step_hessian(problem.scheme, d, lam)[i]
    close(H, hess(w, lam[i]))


def test_loop_and_stage_cost_derivatives(case):
    problem, s, k, phi, mu, d = case
    loop, tau = problem.loop, problem.horizon.tau
    n_x, n_k = loop.n_x, loop.n_k
    x = problem.scheme.state(s)

    def rhs(z):
        return loop.rhs(z[:n_x], z[n_x:n_x + n_k], z[n_x + n_k:])

    def cost(z):
        return tau * stage_cost(loop, problem.weights, z[:n_x], z[n_x:n_x + n_k], z[n_x + n_k:], mu)

    oracles = jax.jit(lambda z: (rhs(z), jax.jacfwd(rhs)(z), jax.hessian(rhs)(z),
                                 cost(z), jax.grad(cost)(z), jax.hessian(cost)(z)))
    for i in (0, 5, 11):
        f, f_z, f_zz, L, L_z, L_zz = oracles(jnp.concatenate([x[i], k, phi[i]]))
        close(d.f[i], f)
        close(d.f_z[i], f_z)
        close(d.f_zz[i], f_zz)
        close(d.L[i], L)
        close(d.L_z[i], L_z)
        close(d.L_zz[i], L_zz)


def test_second_derivatives_match_central_differences(case):
    """A third, independent check: central differences of the autodiff gradient (h = 1e-6)."""
    problem, s, k, phi, mu, d = case
    i = 5
    w = jnp.concatenate([s[i], k, phi[i]])
    F = step_of_w(problem, i)
    lam = jnp.asarray(np.random.default_rng(i).standard_normal((phi.shape[0], problem.scheme.n_s)))
    H = np.asarray(contracted_step_hessian(problem.scheme, d, lam)[i])
    grad = jax.jit(jax.grad(lambda w: lam[i] @ F(w)))
    h = 1e-6
    cols = np.arange(0, w.shape[0], 5)
    E = np.zeros((cols.size, w.shape[0]))
    E[np.arange(cols.size), cols] = h
    fd = (jax.vmap(grad)(w + E) - jax.vmap(grad)(w - E)) / (2 * h)
    np.testing.assert_allclose(H[cols], fd, rtol=0, atol=1e-5 * max(1.0, np.abs(H).max()))


def test_structured_and_generic_lifting_agree(case):
    problem, s, k, phi, mu, d = case
    g = stage_derivatives(problem.scheme, problem.weights, s, k, phi, mu, "generic")
    for name in ("f", "f_z", "f_zz", "L", "L_z", "L_zz"):
        close(getattr(d, name), getattr(g, name))


@pytest.mark.parametrize("robot", [CylindricalRobot(), Planar2LinkRobot()], ids=["cyl", "planar"])
def test_robot_node_derivatives_vs_jax(robot):
    """The robot node's structured hyper-dual derivatives (only the pairs on which a = M⁻¹(u − Cq̇)
    can curve; S written out) against jax.jacfwd/jax.hessian of the node itself."""
    from minmaxpid.derivatives.rk4_adjoint import robot_node, robot_node_derivatives
    task = Task(np.zeros(robot.n), np.linspace(0.3, 0.9, robot.n))
    problem = Problem(robot, task, Gains(np.full(robot.n, 50.0), np.full(robot.n, 20.0),
                                         np.full(robot.n, 5.0)), horizon=Horizon(0.012, 12),
                      weights=Weights(np.diag(np.linspace(1.0, 2.0, robot.n)),
                                      1e-2 * np.eye(robot.n)))
    node = robot_node(problem.loop, problem.weights)
    for y in np.random.default_rng(5).normal(scale=0.5, size=(3, 3 * robot.n)):
        y = jnp.asarray(y)
        got = robot_node_derivatives(problem.loop, problem.weights, y)
        for g, want in zip(got, (node(y), jax.jacfwd(node)(y), jax.hessian(node)(y))):
            close(g, want)
