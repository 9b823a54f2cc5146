"""The concavity wall's gradient: dm/dk for the top generalised eigenvalues at a concave maximum.

    threshold_gradient(game, mu, pt, v) -> [n_k]
    threshold_gradients(game, mu, pt, vs) -> [count, n_k]

The wall solve's other derivatives come with the maximum: ∇V = ∂_kJ at w* (envelope theorem;
the sweep's reduced gradient), ∇²V = the reduced Hessian H_k of the same sweep. ∇m by
Hellmann–Feynman at a generalised eigenvector v (vᵀMv = 1), with the maximum moving:

    dm/dk = ∂_k s + xᵀ ∂_k∇_w J_0,   s(k, w) = vᵀ∇²_w J_0(k, w) v,   x = −H⁻¹∇_w s,

where dw*/dk = −H⁻¹∂_k∇_w J gives the second term; ∇s by forward over forward
over reverse mode, x by one O(N) solve with the Riccati factorisation at the maximum. Checked
against central differences of m in tests/test_constrained.py.

Several eigenvalues at once (the wall's cluster, :mod:`.constrained`): the directions are one
batch of tangents through the same primal pass, 1.5–2.2× faster than one call each (paper's
robot, N = 500, four directions: 0.39–0.58 s against 0.85 s).
"""

from __future__ import annotations

from functools import partial

import numpy as np

from .._jax import jax, jnp
from . import riccati
from .certified import _mixed_derivative
from .game import Game, game_objective


@partial(jax.jit, static_argnums=(1,))
def _curvature_gradient(scheme, weights, x_bar0, P0, k, delta, phi, v_delta, v_phi):
    """The gradient in (k, δ, φ) of s = vᵀ∇²_w J_0(k, w)v: the second derivative along v of
    ∇J_0 (forward over forward over reverse; it compiles in about half the time of reverse over
    forward over forward and runs twice as fast)."""
    def grad_along(e):
        return jax.grad(lambda k_, d_, f_: game_objective(scheme, weights, x_bar0, P0, k_, d_, f_,
                                                          0.0), argnums=(0, 1, 2))(
            k, delta + e * v_delta, phi + e * v_phi)

    def slope(e):
        return jax.jvp(grad_along, (e,), (1.0,))[1]
    return jax.jvp(slope, (0.0,), (1.0,))[1]


def threshold_gradient(game: Game, mu: float, pt, v):
    """dm/dk [n_k] at a concave maximum pt of μ with its top direction v (vᵀMv = 1)."""
    p = game.problem
    n_x, tau = p.loop.n_x, p.horizon.tau
    P0 = jnp.asarray(game.P0_array)
    args = (p.scheme, p.weights, jnp.asarray(p.x0), P0, pt.k, pt.delta, pt.phi)
    s_k, s_d, s_f = _curvature_gradient(*args, *v)
    if not game.with_delta:
        s_d = jnp.zeros_like(s_d)
    x_d, x_f = riccati.solve_block(n_x, game.with_delta, pt.sweep, P0, tau, mu, mu, s_d, s_f)
    return np.asarray(s_k) + np.asarray(_mixed_derivative(*args, x_d, x_f))


@partial(jax.jit, static_argnums=(1,))
def _curvature_gradients(scheme, weights, x_bar0, P0, k, delta, phi, V_delta, V_phi):
    """:func:`_curvature_gradient` for a batch of directions [count, …] (the primal work shared)."""
    return jax.vmap(lambda a, b: _curvature_gradient(scheme, weights, x_bar0, P0, k, delta, phi,
                                                     a, b))(V_delta, V_phi)


@partial(jax.jit, static_argnums=(1,))
def _mixed_derivatives(scheme, weights, x_bar0, P0, k, delta, phi, X_delta, X_phi):
    return jax.vmap(lambda a, b: _mixed_derivative(scheme, weights, x_bar0, P0, k, delta, phi,
                                                   a, b))(X_delta, X_phi)


def threshold_gradients(game: Game, mu: float, pt, vs) -> np.ndarray:
    """dm_i/dk [count, n_k] for the eigenvalues of a cluster with directions vs (one batch)."""
    p = game.problem
    n_x, tau = p.loop.n_x, p.horizon.tau
    P0 = jnp.asarray(game.P0_array)
    args = (p.scheme, p.weights, jnp.asarray(p.x0), P0, pt.k, pt.delta, pt.phi)
    V_d, V_f = jnp.stack([v[0] for v in vs]), jnp.stack([v[1] for v in vs])
    s_k, s_d, s_f = _curvature_gradients(*args, V_d, V_f)
    if not game.with_delta:
        s_d = jnp.zeros_like(s_d)
    fac = riccati.factor_block(n_x, pt.sweep, P0, tau, mu, mu)  # one factorisation, count solves
    xs = [riccati.solve_factored(n_x, game.with_delta, pt.sweep, fac, s_d[i], s_f[i])
          for i in range(len(vs))]
    X_d, X_f = jnp.stack([x[0] for x in xs]), jnp.stack([x[1] for x in xs])
    return np.asarray(s_k) + np.asarray(_mixed_derivatives(*args, X_d, X_f))


__all__ = ["threshold_gradient", "threshold_gradients"]
