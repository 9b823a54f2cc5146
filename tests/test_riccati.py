"""The O(N) Riccati Newton step against the dense reference (issue 3, item 2).

Reference: the full Hessian of J(k, δ, φ) over w = [k; δ; vec φ] by ``jax.hessian`` and a dense
symmetric indefinite (Bunch–Kaufman) solve, ``game.dense_newton_step``; the gradient by JAX
reverse mode. Small N only (the dense Hessian is O(N²)).
"""

from __future__ import annotations

import numpy as np
import pytest

from minmaxpid import Horizon, load_problem
from minmaxpid._jax import jnp
from minmaxpid.synthesis import riccati
from minmaxpid.synthesis.game import Game, dense_newton_step, game_gradient
from minmaxpid.synthesis.threshold import feasible_at

N_SMALL = 16


def _setup(config, preset, scheme, t_f, seed=0):
    problem = load_problem(config).replace(horizon=Horizon(t_f, N_SMALL), scheme_name=scheme)
    game = Game.from_preset(problem, preset)
    p = game.problem
    assert p.scheme.name == scheme
    rng = np.random.default_rng(seed)
    n_x = p.loop.n_x
    # A generic point, away from (k0, 0, 0), so that every costate-contracted term matters.
    k = jnp.asarray(p.k0 * (1.0 + 0.1 * rng.standard_normal(p.loop.n_k)))
    delta = jnp.asarray(0.1 * rng.standard_normal(n_x)) if game.with_delta else jnp.zeros(n_x)
    phi = jnp.asarray(0.1 * rng.standard_normal((N_SMALL, p.loop.n_phi)))
    args = (p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(game.P0_array), k, delta, phi)
    return game, args


CASES = [  # (config, preset, scheme, t_f): with and without the initial-state player
    # The robust preset is the consistent game: RK4 with its cost on the RK4 stages, whose
    # sweep takes the second-order adjoint path (derivatives/rk4_adjoint.py).
    ("examples/paper.toml", "robust", "rk4", 0.024),
    ("examples/paper.toml", "paper", "ab4", 0.024),
]
# The planar arm and AB4 with the initial-state player share these code paths; their step-map
# derivatives are checked against jax.hessian in tests/test_stage_derivatives.py and
# tests/test_quadrature.py (each extra case here costs ~30 s of compiling).


@pytest.fixture(scope="module", params=CASES, ids=lambda c: f"{c[0].split('/')[-1]}-{c[1]}-{c[2]}")
def case(request):
    config, preset, scheme, t_f = request.param
    game, args = _setup(config, preset, scheme, t_f)
    mu = 3.0e4
    sw = riccati.sweep(*args, mu)
    st0 = riccati.stage0(game.problem.loop.n_x, game.with_delta, sw, args[3], args[5], mu)
    return game, args, mu, sw, st0


def test_gradient_matches_reverse_mode(case):
    game, args, mu, sw, _ = case
    J, g_k, g_delta, g_phi = game_gradient(*args, mu)
    np.testing.assert_allclose(float(sw.J), float(J), rtol=1e-13)
    np.testing.assert_allclose(sw.g_k, g_k, rtol=1e-10, atol=1e-12 * float(jnp.abs(g_k).max()))
    np.testing.assert_allclose(sw.g_phi, g_phi, rtol=1e-10, atol=1e-12 * float(jnp.abs(g_phi).max()))
    if game.with_delta:
        np.testing.assert_allclose(sw.g_delta, g_delta, rtol=1e-10,
                                   atol=1e-12 * float(jnp.abs(g_delta).max()))


def test_newton_direction_matches_dense_solve(case):
    """The structured direction equals the dense one to 1e-8 relative (the issue's bar)."""
    game, args, mu, sw, st0 = case
    n_x = game.problem.loop.n_x
    d_k = -np.linalg.solve(np.asarray(st0.H_k), np.asarray(st0.g_k))
    d_delta, d_phi = riccati.direction(n_x, game.with_delta, sw, st0, jnp.asarray(d_k))
    r_k, r_delta, r_phi = dense_newton_step(*args, mu, game.with_delta)
    assert np.abs(d_k - r_k).max() <= 1e-8 * np.abs(r_k).max()
    assert np.abs(np.asarray(d_phi) - r_phi).max() <= 1e-8 * np.abs(r_phi).max()
    if game.with_delta:
        assert np.abs(np.asarray(d_delta) - r_delta).max() <= 1e-8 * np.abs(r_delta).max()


def test_fixed_gain_direction_matches_dense_block_solve(case):
    """d_k = 0: the maximiser's Newton step is the dense solve of the (δ, φ) block alone."""
    import scipy.linalg

    from minmaxpid.synthesis.game import dense_hessian
    game, args, mu, sw, st0 = case
    n_k, n_x = game.problem.loop.n_k, game.problem.loop.n_x
    d_delta, d_phi = riccati.direction(n_x, game.with_delta, sw, st0, jnp.zeros(n_k))
    g, H = (np.asarray(a) for a in dense_hessian(*args, mu, game.with_delta))
    ref = scipy.linalg.solve(H[n_k:, n_k:], -g[n_k:], assume_a="sym")
    ours = np.concatenate([np.asarray(d_delta), np.asarray(d_phi).ravel()]) if game.with_delta \
        else np.asarray(d_phi).ravel()
    assert np.abs(ours - ref).max() <= 1e-8 * np.abs(ref).max()


def test_factored_block_solve_matches_the_dense_block_at_another_mu(case):
    """x = −H(σ)⁻¹b with the block factorised once at σ ≠ μ (the sweep's) and solved for two
    right-hand sides: the dense (δ, φ) block of jax.hessian of J at σ, scipy's symmetric solve."""
    import scipy.linalg

    from minmaxpid.synthesis.game import dense_hessian
    game, args, mu, sw, _ = case
    p = game.problem
    n_k, n_x, tau = p.loop.n_k, p.loop.n_x, p.horizon.tau
    sigma = 1.7 * mu
    _, H = (np.asarray(a) for a in dense_hessian(*args, sigma, game.with_delta))
    fac = riccati.factor_block(n_x, sw, args[3], tau, mu, sigma)
    rng = np.random.default_rng(11)
    for _ in range(2):
        b_d = rng.standard_normal(n_x) if game.with_delta else np.zeros(n_x)
        b_f = rng.standard_normal((N_SMALL, p.loop.n_phi))
        x_d, x_f = riccati.solve_factored(n_x, game.with_delta, sw, fac, jnp.asarray(b_d),
                                          jnp.asarray(b_f))
        b = np.concatenate([b_d, b_f.ravel()]) if game.with_delta else b_f.ravel()
        ref = scipy.linalg.solve(H[n_k:, n_k:], -b, assume_a="sym")
        ours = np.concatenate([np.asarray(x_d), np.asarray(x_f).ravel()]) if game.with_delta \
            else np.asarray(x_f).ravel()
        assert np.abs(ours - ref).max() <= 1e-8 * np.abs(ref).max()
    pivot, s0 = riccati.pivots_at(n_x, sw, args[3], tau, mu, sigma)
    assert float(fac.pivot) == float(pivot)
    if game.with_delta:
        assert float(np.linalg.eigvalsh(np.asarray(fac.S))[-1]) == pytest.approx(float(s0),
                                                                                 rel=1e-12)


def test_pivots_and_stage0_decide_concavity_like_the_dense_hessian(case):
    """μ is concave-feasible (pivots ≺ 0, S ≺ 0) exactly when the dense (δ, φ) block is ≺ 0.

    Sylvester: with the states eliminated, the Riccati pivots are the successive Schur
    complements of the dense block, so both tests agree for every μ (checked on a μ grid that
    straddles the threshold)."""
    from minmaxpid.synthesis.game import dense_hessian
    from minmaxpid.synthesis.threshold import threshold_at
    game, args, mu, sw, _ = case
    n_k = game.problem.loop.n_k
    mu_c = threshold_at(game, sw, mu, rtol=1e-6)
    for factor in (0.5, 0.9, 0.99, 1.01, 1.1, 2.0):
        m = factor * mu_c
        _, H = dense_hessian(*args, m, game.with_delta)
        dense_concave = bool(np.linalg.eigvalsh(np.asarray(H)[n_k:, n_k:]).max() < 0)
        assert feasible_at(game, sw, mu, m) == dense_concave, factor


def test_reduced_hessian_is_the_schur_complement(case):
    """H_k = H_kk − H_k,(δφ) H_(δφ)⁻¹ H_(δφ),k of the dense Hessian (the Hessian of max J in k)."""
    from minmaxpid.synthesis.game import dense_hessian
    game, args, mu, sw, st0 = case
    n_k = game.problem.loop.n_k
    _, H = dense_hessian(*args, mu, game.with_delta)
    H = np.asarray(H)
    schur = H[:n_k, :n_k] - H[:n_k, n_k:] @ np.linalg.solve(H[n_k:, n_k:], H[n_k:, :n_k])
    np.testing.assert_allclose(np.asarray(st0.H_k), schur, rtol=1e-8,
                               atol=1e-8 * np.abs(schur).max())
