"""The constrained saddle point at a fixed μ (issue 13, item 3): KKT at an active constraint, the
threshold's gradient against central differences, the top eigenvalue against a dense solve.

References: central differences of m(k) and V(k) (each a fresh maximiser solve); the generalised
eigenvalues of the dense Hessian in (δ, φ) by ``jax.hessian`` and ``scipy.linalg.eigh``; a
derivative-free check that no feasible gain set nearby does better.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from helpers import joint_game

from minmaxpid import Gains, Horizon, LagrangianRobot, Problem, Task
from minmaxpid._jax import jnp
from minmaxpid.constraints import PoleConstraints, feasible_gains
from minmaxpid.synthesis import Game
from minmaxpid.synthesis.certified import certified_threshold, maximum_from_above
from minmaxpid.synthesis.constrained import _Evaluator, constrained_saddle
from minmaxpid.synthesis.wall_gradient import (_curvature_gradient, threshold_gradient,
                                                threshold_gradients)
from minmaxpid.synthesis.lanczos import _shift, cluster_wall, top_eigenpair, top_eigenpairs
from minmaxpid.synthesis.game import dense_hessian
from minmaxpid.synthesis.saddle import NewtonOptions


def _maximum(game, k, mu_factor=1.05, rtol=1e-5):
    ct = certified_threshold(game, k, rtol=rtol)
    assert ct.converged, ct.reason
    mu = mu_factor * ct.mu_c
    ev = _Evaluator(game, mu, NewtonOptions(tol=1e-8), (jnp.asarray(ct.delta), jnp.asarray(ct.phi)))
    return mu, ev


def test_top_eigenpair_matches_the_dense_generalised_eigenproblem():
    game = joint_game("robust")
    k = np.asarray(game.problem.k0)
    mu, ev = _maximum(game, k)
    pt, m, v = ev(k)
    p = game.problem
    P0 = jnp.asarray(game.P0_array)
    _, H = dense_hessian(p.scheme, p.weights, jnp.asarray(p.x0), P0, jnp.asarray(k), pt.delta,
                         pt.phi, 0.0, True)
    n_k, n_x = p.loop.n_k, p.loop.n_x
    H = np.asarray(H)[n_k:, n_k:]
    M = np.zeros_like(H)
    M[:n_x, :n_x] = 2.0 * np.asarray(P0)
    M[n_x:, n_x:] = 2.0 * p.horizon.tau * np.eye(H.shape[0] - n_x)
    top = scipy.linalg.eigh(H, M, eigvals_only=True)[-1]
    assert m == pytest.approx(top, rel=1e-9)
    # From a poor start too (a warm start from other gains, the way the solver uses it).
    m2, _, _ = top_eigenpair(game, pt.sweep, mu, (v[0][::-1], v[1][::-1]))
    assert m2 == pytest.approx(top, rel=1e-9)
    # The wall's cluster: the top four, each with its own direction (M-orthonormal). The
    # second is isolated; from the third on the spectrum accumulates (10⁻⁷ apart), where the
    # members only need to mark the edge.
    ms, vs, _ = top_eigenpairs(game, pt.sweep, mu, v, count=4)
    dense = scipy.linalg.eigh(H, M, eigvals_only=True)[::-1]
    assert ms[0] == pytest.approx(dense[0], rel=1e-9)
    assert ms[1] == pytest.approx(dense[1], rel=1e-7)
    assert np.all(ms <= dense[:4] * (1 + 1e-12))  # Ritz values are lower bounds
    assert np.all(ms[2:] >= dense[3] * (1 - 1e-3))  # within the accumulation's edge
    V = np.stack([np.concatenate([np.asarray(a), np.asarray(b).ravel()]) for a, b in vs], axis=1)
    assert np.allclose(V.T @ M @ V, np.eye(4), atol=1e-8)
    # Shifted towards a guess of λ_1 (the wall solve passes the last evaluation's): σ stays
    # above λ_1 (the dense one), a guess too low is caught by the pivots at σ, and the pairs are
    # the same ones in no more steps.
    _, _, plain = top_eigenpairs(game, pt.sweep, mu, v, count=4)
    for guess in (dense[0], dense[0] - 0.5 * (mu - dense[0])):
        sigma, _ = _shift(game, pt.sweep, mu, guess)
        assert dense[0] < sigma < mu
        ms_s, _, steps = top_eigenpairs(game, pt.sweep, mu, v, count=4, guess=guess)
        assert ms_s[0] == pytest.approx(dense[0], rel=1e-9)
        assert ms_s[1] == pytest.approx(dense[1], rel=1e-7)
        assert np.all(ms_s <= dense[:4] * (1 + 1e-12))
        assert steps <= plain
    assert _shift(game, pt.sweep, mu, None)[0] == mu and _shift(game, pt.sweep, mu, 2 * mu)[0] == mu
    # Their gradients in one batch equal one call per direction.
    batch = threshold_gradients(game, mu, pt, vs)
    single = np.stack([threshold_gradient(game, mu, pt, v_i) for v_i in vs])
    assert np.allclose(batch, single, rtol=1e-10, atol=1e-12 * np.abs(single).max())


def _varying_inertia_joint():
    """One revolute joint whose inertia varies with its angle, J(q) = 0.1 + 0.4 sin²q kg·m² (a
    crank driving a slider, simplified), no gravity: the cheapest loop whose ∇²J_0 depends on the
    maximum (with constant inertia and gravity compensated, a one-joint loop is linear)."""
    robot = LagrangianRobot(lambda q, dq: 0.5 * (0.1 + 0.4 * jnp.sin(q[0]) ** 2) * dq[0] ** 2,
                            lambda q: 0.0 * q[0], 1, name="varying_inertia")
    return Problem(robot, Task([0.0], [1.0]), Gains([20.0], [4.0], [5.0]),
                   horizon=Horizon(2.0, 200))


def test_threshold_gradient_matches_central_differences():
    """Just above the certified threshold of a nonlinear loop, where ∇²J_0 depends on the
    maximum and the maximum moves fast with the gains, so that the maximum's motion (the
    xᵀ∂_k∇_w J_0 term) matters: the test asserts that dropping it is off by far more than the
    tolerance (there it is 3/4 of the gradient)."""
    problem = _varying_inertia_joint()
    game = Game.from_preset(problem, "robust")
    k = np.asarray(problem.k0)
    mu, ev = _maximum(game, k, mu_factor=1.005)
    pt, m, v = ev(k)
    g = threshold_gradient(game, mu, pt, v)
    g_V = np.asarray(pt.stage0.g_k)
    # The derivative along one direction in log k that moves every gain (K_P up, K_D down, K_I
    # up): the neighbours' maxima are re-solved to round-off, so two of them check the whole
    # formula at a third of the cost of all 2·n_k. The step is 1e-4 relative: at 1e-5 the change
    # of ∇_w J is below the Newton tolerance for some gains, the ascent takes no step (one sweep)
    # and the difference quotient misses the maximum's motion altogether.
    d = k * np.array([1.0, -1.0, 1.0]) / np.sqrt(3.0)  # dk for a unit step in log k
    h = 1e-4
    ev.tol = 0.0
    vals = []
    for s in (1.0, -1.0):
        ev.warm, ev.v = (pt.delta, pt.phi), v
        q = ev(k + s * h * d)
        assert q is not None and q[0].sweeps >= 2  # the maximum moved
        vals.append((q[1], float(q[0].checks["J"])))
    fd_m = (vals[0][0] - vals[1][0]) / (2 * h)
    fd_V = (vals[0][1] - vals[1][1]) / (2 * h)
    tol = 1e-5 * abs(fd_m)
    assert float(np.dot(g, d)) == pytest.approx(fd_m, rel=0, abs=tol)
    assert float(np.dot(g_V, d)) == pytest.approx(fd_V, rel=0, abs=1e-5 * abs(fd_V))
    # Without the maximum's motion the gradient is only the partial derivative ∂_k s.
    p = game.problem
    s_k, _, _ = _curvature_gradient(p.scheme, p.weights, jnp.asarray(p.x0),
                                    jnp.asarray(game.P0_array), pt.k, pt.delta, pt.phi, *v)
    assert abs(float(np.dot(np.asarray(s_k), d)) - fd_m) > 30 * tol


def test_kkt_multipliers_charge_each_constraint_for_its_distance():
    """The KKT check's multipliers minimise ‖∇V − Σλ∇c‖² + ‖λ∘c‖² over λ ≥ 0. One candidate: the
    closed form λ = aᵀg / (aᵀa + c²). Two candidates that could each balance ∇V: the near one
    takes it, the far one (100× the distance) next to nothing; a constraint pointing the wrong
    way gets λ = 0."""
    from minmaxpid.synthesis.constrained import _kkt
    a = np.array([1.0, -2.0, 0.5])
    g = 0.3 * a + np.array([0.0, 0.0, 1e-3])
    lam, stat, comp = _kkt(g, [("near", 0.05, a)], V=2.0)
    want = float(a @ g) / (float(a @ a) + 0.05 ** 2)
    assert lam["near"] == pytest.approx(want, rel=1e-12)
    assert stat == pytest.approx(float(np.max(np.abs(g - want * a))) / 2.0, rel=1e-9)
    assert comp == pytest.approx(want * 0.05 / 2.0, rel=1e-12)
    lam, stat, comp = _kkt(g, [("near", 0.01, a), ("far", 1.0, a), ("against", 0.0, -a)], V=2.0)
    assert lam["near"] > 0.29 and lam.get("far", 0.0) < 1e-3 * lam["near"]
    assert "against" not in lam and comp <= 0.01 * 0.3 / 2.0 * 1.01


def test_kkt_with_an_active_pole_constraint():
    """min_decay = 0.5 binds (the unconstrained optimum drives K_I toward 0, a slow pole): the
    result is a KKT point with λ > 0 on min_decay, the decay on its bound, and no feasible gain
    set within 2 % does better (a random search)."""
    base = joint_game("robust")
    pc = PoleConstraints(min_decay=0.5)
    game = Game(base.problem.replace(constraints=pc), base.P0, base.preset)
    loop = game.problem.loop
    k0, margins = feasible_gains(loop, np.asarray(game.problem.k0), pc)
    assert margins.ok
    ct = certified_threshold(game, k0)
    mu = 1.3 * ct.mu_c
    r = constrained_saddle(game, mu, (k0, ct.delta, ct.phi))
    assert r.status == "converged", r.reason
    assert r.active == ("min_decay",) and r.multipliers["min_decay"] > 0.0
    assert r.kkt["stationarity"] <= 1e-3 and r.kkt["wall"] > 0.0
    # On its bound, from inside: the barrier method's last weight ρ = 1e-6 (in units of V)
    # keeps it ρ/λ away, here a few 1e-5 of the bound.
    assert pc.margins(loop, r.k).decay == pytest.approx(0.5, abs=1e-4)
    assert pc.margins(loop, r.k).decay_margin > 0.0  # never violated
    ev = _Evaluator(game, mu, NewtonOptions(tol=1e-8), (jnp.asarray(r.delta), jnp.asarray(r.phi)))
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(12):
        kk = r.k * np.exp(0.02 * rng.uniform(-1, 1, r.k.size))
        if pc.margins(loop, kk).ok:
            got = ev(kk)
            if got is not None:
                checked += 1
                assert float(got[0].checks["J"]) >= r.J - 1e-7 * abs(r.J)
    assert checked >= 3  # the search did compare against feasible neighbours


def test_an_interior_saddle_point_has_no_active_constraint():
    game = joint_game("robust")
    k = np.asarray(game.problem.k0)
    ct = certified_threshold(game, k)
    r = constrained_saddle(game, 3.0 * ct.mu_c, (k, ct.delta, ct.phi),
                           options=NewtonOptions(tol=1e-7))  # J ≈ 0.05 here: a tight tolerance
    assert r.status == "converged" and r.method == "newton", r.reason
    assert r.kkt["stationarity"] <= 1e-3 and r.kkt["complementarity"] <= 1e-3
    assert "concavity wall" not in r.active and r.point_threshold < (1 - 1e-3) * r.mu


def test_the_maximum_from_above_is_the_maximum_there_and_none_below_mu_c():
    """The fallback start of a constrained saddle point: the maximum at μ reached by stepping μ
    down from 2μ. On the linear joint J is quadratic in w = (δ, φ), so the reference is one
    dense solve of ∇_w J = 0 (``jax.hessian`` of the whole J, the (δ, φ) block). Below μ_c
    there is no concave maximum to reach, and it says so (None)."""
    game = joint_game("robust")
    p = game.problem
    k = np.asarray(p.k0)
    ct = certified_threshold(game, k)
    mu = 1.5 * ct.mu_c
    got = maximum_from_above(game, NewtonOptions(), 1e-9, k, mu)
    assert got is not None
    n_k, n_x = p.loop.n_k, p.loop.n_x
    zero_d, zero_f = np.zeros(n_x), np.zeros_like(np.asarray(ct.phi))
    g, H = dense_hessian(p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(game.P0_array),
                         jnp.asarray(k), jnp.asarray(zero_d), jnp.asarray(zero_f), mu, True)
    w = np.linalg.solve(np.asarray(H)[n_k:, n_k:], -np.asarray(g)[n_k:])
    w_got = np.concatenate([np.asarray(got.delta), np.asarray(got.phi).ravel()])
    assert np.max(np.abs(w_got - w)) <= 1e-6 * np.max(np.abs(w))
    assert maximum_from_above(game, NewtonOptions(), 1e-9, k, 0.9 * ct.mu_c) is None


def test_bad_input_is_refused():
    game = joint_game("robust")
    k = np.asarray(game.problem.k0)
    for mu in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="mu must be"):
            constrained_saddle(game, mu)
    with pytest.raises(ValueError, match="margin must be"):
        constrained_saddle(game, 2.0, margin=0.5)
    with pytest.raises(ValueError, match="start gains"):
        constrained_saddle(game, 2.0, (k[:2], None, None))


def test_stability_margin_is_the_routh_boundary_of_a_pid_joint():
    """The constrained saddle's stability constraint on the linear joint m q̈ = u with PID:
    the characteristic polynomial m s³ + K_D s² + K_P s + K_I (numpy.roots, an independent
    oracle) and its Routh boundary K_P K_D = m K_I, where the margin changes sign."""
    from minmaxpid.discretize.stability import stability_margin
    g = joint_game()
    p = g.problem
    assert not p.loop.filtered
    m = 2.0  # joint_game's mass
    K_P, K_D = 100.0, 30.0
    for K_I in (20.0, 800.0):
        oracle = -max(np.roots([m, K_D, K_P, K_I]).real)
        assert stability_margin(p, [K_P, K_D, K_I]) == pytest.approx(oracle, rel=1e-9)
    edge = K_P * K_D / m
    assert stability_margin(p, [K_P, K_D, edge * (1 - 1e-3)]) > 0.0
    assert stability_margin(p, [K_P, K_D, edge * (1 + 1e-3)]) < 0.0


def test_a_wall_solve_that_cannot_start_returns_the_start_with_its_check(monkeypatch):
    """The barrier method refuses a start on a constraint (ValueError): the constrained saddle
    returns the start's own point with the independent KKT check, never an exception."""
    import minmaxpid.synthesis.constrained as constrained_mod
    base = joint_game("robust")
    pc = PoleConstraints(min_decay=0.5)
    game = Game(base.problem.replace(constraints=pc), base.P0, base.preset)
    k0, _ = feasible_gains(game.problem.loop, np.asarray(game.problem.k0), pc)
    ct = certified_threshold(game, k0)

    def refuse(*args, **kwargs):
        raise ValueError("barrier_newton: the start has no value or a constraint c ≤ 0")
    monkeypatch.setattr(constrained_mod, "barrier_newton", refuse)
    r = constrained_saddle(game, 1.3 * ct.mu_c, (k0, ct.delta, ct.phi))
    assert r.status == "not converged" and "could not start" in r.reason, r.reason
    # The wall solve's start (the better of the start and Newton's last point), checked: the
    # decay floor does not bind there, so it is no KKT point.
    assert np.isfinite(r.J) and r.kkt["stationarity"] > 1e-3 and r.path == ()


def test_cluster_wall_is_smooth_and_blind_to_far_members():
    """The wall's members (lanczos.cluster_wall) against central differences, for members
    inside, across and beyond the cluster's window; a far member's noise does not reach it."""
    mu, wall_at = 2.0, 0.999

    def ms(t):  # four smooth "eigenvalues" in two variables, falling at t = 0
        return np.array([1.5 + 0.1 * t[0], 1.45 + 0.05 * t[1] ** 2 + 0.02 * t[0],
                         1.1 + 0.3 * t[0] * t[1], 0.4 + t[1]])

    def grads(t):
        return np.array([[0.1, 0.0], [0.02, 0.1 * t[1]], [0.3 * t[1], 0.3 * t[0]], [0.0, 1.0]])

    for t in (np.array([0.0, 0.0]), np.array([0.3, -0.7]), np.array([-0.2, 0.4])):
        c, dc = cluster_wall(ms(t), grads(t), mu, wall_at)
        assert np.all(c >= c[0] - 1e-15) and np.all(c <= wall_at - ms(t) / mu + 1e-15)
        h = 1e-6
        fd = np.stack([(cluster_wall(ms(t + h * e), None, mu, wall_at)[0]
                        - cluster_wall(ms(t - h * e), None, mu, wall_at)[0]) / (2 * h)
                       for e in np.eye(2)], axis=1)
        assert np.allclose(dc, fd, rtol=1e-6, atol=1e-8)
    # Inside the window a member is itself; beyond twice the window it is the top one.
    c, _ = cluster_wall([1.5, 1.49, 1.3, 0.1], None, mu, wall_at)
    assert c[1] == pytest.approx(wall_at - 1.49 / mu) and c[3] == c[0]
    noisy = cluster_wall([1.5, 1.49, 1.3, 0.1 + 1e-3], None, mu, wall_at)[0]
    assert noisy[3] == c[3]
