"""AB4 (eq. 54) and RK4: convergence order, start-up, stability region and the step check."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from minmaxpid._jax import jax, jnp
from minmaxpid.discretize import AB4, RK4, UnstableStepError, make_scheme, rollout, simulate
from minmaxpid.discretize.stability import ab4_root_modulus, max_stable_step, scheme_stable
from minmaxpid.loop import Gains
from minmaxpid.problem import Horizon, Problem, Task
from minmaxpid.robots.cylindrical import CylindricalRobot

# The paper's experiment, eq. (98) and Section 6.1.
K0 = Gains([120.0, 100.0, 50.0], [110.0, 50.0, 30.0], [50.0, 50.0, 20.0])
TASK = Task([0.0, 0.0, 0.0], [np.pi / 2, 0.2, 0.1])


def paper_problem(N=2000, t_f=2.0, gains=K0):
    return Problem(CylindricalRobot(), TASK, gains, horizon=Horizon(t_f, N))


def reference_final_state(problem, phi_const, t_f):
    """x(t_f) by SciPy DOP853 at rtol = atol = 1e-13 (independent integrator)."""
    rhs = jax.jit(lambda x: problem.loop.rhs(x, jnp.asarray(problem.k0), jnp.asarray(phi_const)))
    sol = solve_ivp(lambda t, x: np.asarray(rhs(jnp.asarray(x))), (0.0, t_f), problem.x0,
                    method="DOP853", rtol=1e-13, atol=1e-13)
    assert sol.success
    return sol.y[:, -1]


def empirical_order(problem, name, Ns, phi_const, t_f):
    x_ref = reference_final_state(problem, phi_const, t_f)
    errors = []
    for N in Ns:
        scheme = make_scheme(name, problem.loop, t_f / N)
        traj = simulate(scheme, problem.x0, problem.k0, np.tile(phi_const, (N, 1)))
        errors.append(np.abs(traj.x[-1] - x_ref).max())
    slope = -np.polyfit(np.log(Ns), np.log(errors), 1)[0]
    return slope, errors


# φ = 0, and a constant bias on every channel (smooth, so the order is the scheme's).
FAULTS = {"no fault": np.zeros(6), "constant bias": np.array([0.01, -0.02, 0.005, 0.1, 0.05, -0.1])}


@pytest.mark.parametrize("fault", FAULTS, ids=list(FAULTS))
@pytest.mark.parametrize("name, Ns", [("ab4", [800, 1600, 3200, 6400]), ("rk4", [100, 200, 400, 800])])
def test_empirical_order_is_four(name, Ns, fault):
    problem = paper_problem()
    slope, errors = empirical_order(problem, name, Ns, FAULTS[fault], t_f=0.5)
    assert errors[-1] < errors[0]
    assert abs(slope - 4.0) <= 0.3, (slope, errors)


def test_ab4_startup_is_rk4_and_fills_history():
    problem = paper_problem(N=50, t_f=0.05)
    loop, tau = problem.loop, problem.horizon.tau
    rng = np.random.default_rng(0)
    phi = jnp.asarray(0.01 * rng.standard_normal((50, loop.n_phi)))
    k = jnp.asarray(problem.k0)
    s = rollout(AB4(loop, tau), jnp.asarray(problem.x0), k, phi)
    x_rk4 = rollout(RK4(loop, tau), jnp.asarray(problem.x0), k, phi)
    nx = loop.n_x
    # Stages 0–2 are RK4 steps (docs/formulation.md §3).
    np.testing.assert_allclose(s[:4, :nx], x_rk4[:4], rtol=0, atol=1e-15)
    # At i = 3 the history is [f_2; f_1; f_0] with f_i = f(x_i, k, φ_i) (eq. 54).
    f = [loop.rhs(s[i, :nx], k, phi[i]) for i in range(3)]
    np.testing.assert_allclose(s[3, nx:], np.concatenate([f[2], f[1], f[0]]), rtol=1e-14, atol=1e-14)
    # One AB4 step by hand from i = 3.
    f3 = loop.rhs(s[3, :nx], k, phi[3])
    x4 = s[3, :nx] + tau / 24 * (55 * f3 - 59 * f[2] + 37 * f[1] - 9 * f[0])
    np.testing.assert_allclose(s[4, :nx], x4, rtol=1e-14, atol=1e-14)


def test_stability_region_real_axis():
    # HNW I, §III.3: AB4's real-axis interval is (−0.3, 0); RK4's is (−2.785, 0).
    assert scheme_stable("ab4", -0.29) and not scheme_stable("ab4", -0.31)
    assert scheme_stable("rk4", -2.78) and not scheme_stable("rk4", -2.79)
    # At z = −0.3 a root of the AB4 polynomial sits on the unit circle (ζ = −1).
    assert abs(ab4_root_modulus(-0.3) - 1.0) < 1e-9


def test_check_step_refuses_the_papers_tau_and_instability_is_real():
    # At N = 1000 (τ = 2 ms, the paper's stated τ) the fast joint-1 mode has τλ ≈ −0.33.
    with pytest.raises(UnstableStepError, match=r"τ = t_f/N = 0.002 s .* increase N to at least (\d+)"):
        paper_problem(N=1000).check_stability()
    # Well outside the region (τλ ≈ −0.55) the discrete loop really diverges ...
    far = paper_problem(N=600)
    with pytest.raises(UnstableStepError):
        far.check_stability()
    traj = simulate(far.scheme, far.x0, far.k0, n_steps=600)
    assert not np.all(np.abs(traj.x[-1]) < 1e3)
    # ... and at the default N = 2000 it is accepted and stays bounded.
    stable = paper_problem(N=2000)
    stable.check_stability()
    traj = simulate(stable.scheme, stable.x0, stable.k0, n_steps=2000)
    assert np.all(np.abs(traj.x) < 10.0)


def test_suggested_N_is_stable():
    unstable = paper_problem(N=1000)
    with pytest.raises(UnstableStepError) as info:
        unstable.check_stability()
    n_min = int(str(info.value).split("at least ")[1].split(" ")[0])
    assert 1000 < n_min < 2000
    paper_problem(N=n_min).check_stability()
    eigs = np.concatenate(list(paper_problem(N=n_min).check_stability().values()))
    assert max_stable_step("ab4", eigs, 1.0) >= 2.0 / n_min


def test_unstable_continuous_loop_is_refused():
    # M q̈ = −K_P q − K_D q̇ − K_I ∫q is unstable when K_P K_D < M K_I (Routh–Hurwitz).
    greedy = Gains([120.0, 100.0, 1.0], [110.0, 50.0, 1.0], [50.0, 50.0, 20.0])
    with pytest.raises(UnstableStepError, match="unstable with these gains"):
        paper_problem(gains=greedy).check_stability()


def test_unknown_scheme_is_refused():
    with pytest.raises(ValueError, match="scheme must be one of"):
        Problem(CylindricalRobot(), TASK, K0, scheme_name="euler")


def test_ab4_and_rk4_never_share_compiled_code():
    """JAX compares custom pytree nodes by their static fields only: the scheme's name is one,
    so a jit cache cannot hand RK4 the program compiled for AB4 (seen once, order-dependent)."""
    problem = paper_problem(N=400, t_f=0.4)
    ab4, rk4 = make_scheme("ab4", problem.loop, 1e-3), make_scheme("rk4", problem.loop, 1e-3)
    assert jax.tree_util.tree_structure(ab4) != jax.tree_util.tree_structure(rk4)
    phi = np.zeros((400, 6))
    x_ab4 = simulate(ab4, problem.x0, problem.k0, phi).x[-1]
    x_rk4 = simulate(rk4, problem.x0, problem.k0, phi).x[-1]
    assert np.abs(x_ab4 - x_rk4).max() > 1e-9  # two schemes, two answers (both ~1e-7 accurate)


def test_a_step_too_long_for_the_measurement_filter_is_refused():
    """The filter's pole −1/T_f is checked like the robot's: RK4 is stable for τ/T_f < 2.785
    (its real-axis limit); τ/T_f = 4 is refused and really diverges, τ/T_f = 0.5 is accepted."""
    T_f = 0.005
    fast = Problem(CylindricalRobot(), TASK, K0, horizon=Horizon(0.2, 10), scheme_name="rk4",
                   filter_time=T_f)
    assert fast.loop.n_x == 15
    with pytest.raises(UnstableStepError, match="increase N"):
        fast.check_stability()
    traj = simulate(fast.scheme, fast.x0, fast.k0, n_steps=10)
    assert not np.all(np.abs(traj.x[-1]) < 1e2)
    fine = fast.replace(horizon=Horizon(0.2, 80))
    fine.check_stability()
    assert np.all(np.abs(simulate(fine.scheme, fine.x0, fine.k0, n_steps=80).x) < 10.0)
