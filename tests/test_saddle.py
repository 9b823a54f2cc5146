"""The saddle-point solver at fixed μ (issue 3, item 3): statuses, checks, quadratic convergence.

Independent checks: the gradient at the returned point by JAX reverse mode (not the solver's
Riccati gradient); the maximum in φ by perturbing φ* (J must fall); concavity and the reduced
Hessian from the dense ``jax.hessian`` where N is small enough (it is not here: the Riccati/dense
agreement is tests/test_riccati.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import joint_game

from minmaxpid._jax import jnp
from minmaxpid.synthesis import NewtonOptions, concavity_threshold, solve_saddle
from minmaxpid.synthesis.game import game_gradient, game_objective

TOL = 1e-8


@pytest.fixture(scope="module")
def game():
    return joint_game("robust")


@pytest.fixture(scope="module")
def mu_c0(game):
    return concavity_threshold(game.problem, P0=game.P0)


@pytest.fixture(scope="module")
def saddle(game, mu_c0):
    return solve_saddle(game, 2.0 * mu_c0, options=NewtonOptions(tol=TOL))


def _args(game):
    p = game.problem
    return p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(game.P0_array)


def test_converges_with_every_check(saddle):
    assert saddle.status == "converged", saddle.reason
    c = saddle.checks
    assert c["grad_inf"] <= TOL
    assert c["min_pivot"] > 0 and c["stage0_max_eig"] < 0 and c["min_eig_reduced_hessian"] > 0
    assert np.all(saddle.k > 0)


def test_gradient_vanishes_by_reverse_mode(game, saddle):
    """Reference gradient: JAX reverse mode, in the function-space scale of the stop test (51)."""
    J, g_k, g_delta, g_phi = game_gradient(*_args(game), saddle.k, saddle.delta, saddle.phi,
                                           saddle.mu)
    tau = game.problem.horizon.tau
    assert float(abs(J - saddle.J)) <= 1e-12 * abs(saddle.J)
    free = np.ones(g_k.shape, bool)
    free[saddle.checks["active_bounds"]] = False
    scaled = max(float(np.abs(np.asarray(g_k)[free]).max()), float(jnp.abs(g_delta).max()),
                 float(jnp.abs(g_phi).max()) / tau)
    assert scaled <= 2 * TOL
    # A gain held at its lower bound must be pushed there by its gradient (KKT sign).
    k0 = game.problem.k0
    for j in saddle.checks["active_bounds"]:
        assert saddle.k[j] == pytest.approx(1e-3 * k0[j]) and float(g_k[j]) > 0


def test_faults_and_initial_error_are_at_a_maximum(game, saddle):
    rng = np.random.default_rng(1)
    for _ in range(3):
        v_phi = rng.standard_normal(saddle.phi.shape)
        v_delta = rng.standard_normal(saddle.delta.shape)
        for eps in (1e-2, 1e-3):
            J = float(game_objective(*_args(game), saddle.k, saddle.delta + eps * v_delta,
                                     saddle.phi + eps * v_phi, saddle.mu))
            assert J < saddle.J


def test_gains_are_at_a_minimum_of_the_max(game, saddle):
    """J*(k* + εe) > J*(k*): re-solve the maximiser at perturbed gains (the max over φ, δ)."""
    from minmaxpid.synthesis.saddle import _Game
    G = _Game(game, saddle.mu, NewtonOptions(tol=TOL))
    rng = np.random.default_rng(2)
    free = np.ones(saddle.k.shape, bool)
    free[saddle.checks["active_bounds"]] = False  # gains held at a bound may lower J* outwards
    for _ in range(2):
        e = rng.standard_normal(saddle.k.shape) * saddle.k * 1e-2 * free
        pt = G.inner(jnp.asarray(saddle.k + e), jnp.asarray(saddle.delta), jnp.asarray(saddle.phi),
                     TOL)
        assert pt.failure is None
        assert pt.checks["J"] > saddle.J


def test_gradient_falls_quadratically_near_the_solution(saddle):
    """Newton's hallmark: on full Newton steps (no trust region, α = 1) log g_{j+1} / log g_j ≥
    1.5 (2 in exact arithmetic), until the maximiser's inner tolerance (tol/10) is reached."""
    h = saddle.history
    pairs = [(a.grad_inf, b.grad_inf) for a, b in zip(h[:-1], h[1:])
             if a.direction == "newton" and a.alpha == 1.0 and b.grad_inf > TOL]
    assert pairs, [(x.direction, x.alpha, x.grad_inf) for x in h]
    for a, b in pairs:
        assert np.log(b) / np.log(a) > 1.5, (a, b)


def test_lost_concavity_is_detected_at_once(game, mu_c0):
    res = solve_saddle(game, 0.5 * mu_c0)
    assert res.status == "lost concavity"
    assert res.iterations == 1
    assert "not concave" in res.reason and "μ too small" in res.reason
    assert not res.concave


def test_max_iterations_is_a_status(game, mu_c0):
    res = solve_saddle(game, 2.0 * mu_c0, options=NewtonOptions(tol=TOL, max_iterations=1))
    assert res.status == "max iterations"
    assert "1 iterations" in res.reason


@pytest.mark.parametrize("mu", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_mu_is_refused(game, mu):
    with pytest.raises(ValueError, match="mu must be a finite positive number"):
        solve_saddle(game, mu)


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="tol"):
        NewtonOptions(tol=0.0)
    with pytest.raises(ValueError, match="max_iterations"):
        NewtonOptions(max_iterations=0)


def test_a_solve_crawling_along_the_concavity_wall_stops_when_blocked():
    """Just above the initial gains' μ_c (1.001 μ_c on the linear joint) the line search's longer
    trials lose concavity and the steps shrink to α ≈ 10⁻³ (iteration 2) and 5·10⁻⁴
    (iteration 4), with 0.03 between. ``blocked=1`` stops at the first such step, at the point
    the solve without it reaches there, with the reason; ``blocked=2`` needs two in a row and so
    runs as the solve without it."""
    from minmaxpid.synthesis.certified import certified_threshold
    from minmaxpid.synthesis.saddle import BLOCKED_ALPHA

    game = joint_game("robust")
    k = np.asarray(game.problem.k0)
    ct = certified_threshold(game, k, rtol=1e-5)
    start, mu = (k, ct.delta, ct.phi), 1.001 * ct.mu_c
    free = solve_saddle(game, mu, start)
    crawl = [h.iteration for h in free.history
             if h.alpha is not None and 0 < h.alpha <= BLOCKED_ALPHA and "not concave" in h.note]
    assert crawl and all(b - a > 1 for a, b in zip(crawl, crawl[1:]))  # none two in a row
    one = solve_saddle(game, mu, start, blocked=1)
    assert one.status == "line search failed" and "blocked by the concavity wall" in one.reason
    stop = crawl[0] + 1
    assert len(one.history) == stop + 1 and one.J == free.history[stop].J
    assert [h.J for h in one.history[:stop]] == [h.J for h in free.history[:stop]]
    two = solve_saddle(game, mu, start, blocked=2)
    assert two.status == free.status and two.J == free.J and np.array_equal(two.k, free.k)


@pytest.mark.parametrize("with_delta", [True, False])
def test_line_search_slope_is_the_directional_derivative(game, saddle, with_delta):
    """The maximiser's merit (forward mode) against reverse mode and a central difference."""
    from minmaxpid.synthesis.game import value_and_slope as _value_and_slope
    args = _args(game)
    rng = np.random.default_rng(3)
    d_delta = jnp.asarray(rng.standard_normal(saddle.delta.shape))
    d_phi = jnp.asarray(rng.standard_normal(saddle.phi.shape))
    # Off the maximum, where the slope is not zero.
    k, mu = saddle.k, saddle.mu
    delta, phi = saddle.delta + 0.1 * d_delta, saddle.phi + 0.1 * d_phi
    J, slope = _value_and_slope(args[0], args[1], with_delta, *args[2:], k, delta, phi, mu,
                                d_delta, d_phi)
    J_ref, _, g_delta, g_phi = game_gradient(*args, k, delta, phi, mu)
    ref = float(jnp.sum(g_phi * d_phi) + (g_delta @ d_delta if with_delta else 0.0))
    assert float(J) == pytest.approx(float(J_ref), rel=1e-13)
    assert abs(ref) > 1e-6
    assert float(slope) == pytest.approx(ref, rel=1e-10)
    h = 1e-5
    dd = d_delta if with_delta else 0.0 * d_delta
    fd = (float(game_objective(*args, k, delta + h * dd, phi + h * d_phi, mu))
          - float(game_objective(*args, k, delta - h * dd, phi - h * d_phi, mu))) / (2 * h)
    assert float(slope) == pytest.approx(fd, rel=1e-6)
