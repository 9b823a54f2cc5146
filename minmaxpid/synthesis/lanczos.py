"""The top generalised eigenpair of the maximiser's Hessian at a concave maximum, by Lanczos.

    top_eigenpair(game, sweep, mu, start=None) -> (m, (v_δ, v_φ), steps)

m = λ_max(∇²_w J_0, M), M = 2P0 ⊕ 2τI, is the point threshold: the maximiser's problem at μ is
concave at this maximum iff m < μ. Used by the constrained saddle point (:mod:`.constrained`)
for the concavity wall and its gradient, which need m and its eigenvector to 10⁻¹⁰.
"""

from __future__ import annotations

import math

import numpy as np

from .._jax import jnp
from . import riccati
from .certified import _start_vector
from .game import Game


def top_eigenpair(game: Game, sw, mu: float, start=None, *, tol: float = 1e-10,
                  max_steps: int = 40):
    """m = λ_max(∇²J_0, M) at a concave maximum of μ and its eigenvector, by Lanczos.

    Lanczos in the M-inner product on A = (μM − ∇²J_0)⁻¹M (self-adjoint and positive definite there;
    one O(N) solve per step, full reorthogonalisation), whose top eigenvalue is 1/(μ − λ_max).
    Inverse iteration (:func:`.certified._point_threshold`) converges like the gap ratio
    (μ − λ_1)/(μ − λ_2), which is close to 1 away from the wall: its m and direction are then
    too rough for a gradient; Lanczos converges with the square root of it. The Ritz value is a
    lower bound of the top eigenvalue, so m is a lower bound too.

    Returns (m, (v_δ, v_φ) with vᵀMv = 1, steps).
    """
    p = game.problem
    n_x, tau, N, n_phi = p.loop.n_x, p.horizon.tau, p.horizon.N, p.loop.n_phi
    P0 = np.asarray(game.P0_array)
    P0j = jnp.asarray(P0)

    def split(x):
        return x[:n_x], x[n_x:].reshape(N, n_phi)

    def m_apply(x):  # M x
        d, f = split(x)
        return np.concatenate([2.0 * (P0 @ d) if game.with_delta else np.zeros(n_x),
                               2.0 * tau * f.ravel()])

    def a_apply(x):  # (μM − ∇²J_0)⁻¹ M x
        b = m_apply(x)
        d, f = riccati.solve_block(n_x, game.with_delta, sw, P0j, tau, mu, mu,
                                   jnp.asarray(b[:n_x]), jnp.asarray(b[n_x:].reshape(N, n_phi)))
        return np.concatenate([np.asarray(d) if game.with_delta else np.zeros(n_x),
                               np.asarray(f).ravel()])

    if start is None:
        start = _start_vector(game)
    q = np.concatenate([np.asarray(start[0]), np.asarray(start[1]).ravel()])
    if not game.with_delta:
        q[:n_x] = 0.0
    basis, m_basis, alphas, betas = [], [], [], []  # q_i and M q_i
    q = q / math.sqrt(q @ m_apply(q))
    theta = y = None
    for j in range(max_steps):
        basis.append(q)
        m_basis.append(m_apply(q))
        z = a_apply(q)
        alphas.append(float(z @ m_basis[-1]))
        Q, MQ = np.stack(basis, axis=1), np.stack(m_basis, axis=1)
        for _ in range(2):  # full reorthogonalisation in the M-inner product, twice
            z = z - Q @ (MQ.T @ z)
        beta = math.sqrt(max(float(z @ m_apply(z)), 0.0))
        T = np.diag(alphas) + np.diag(betas, 1) + np.diag(betas, -1)
        vals, vecs = np.linalg.eigh(T)
        theta, y = vals[-1], vecs[:, -1]
        if not theta > 0.0:
            raise ValueError(f"the Hessian at μ = {mu:.6g} is not negative definite")
        if beta * abs(y[-1]) <= tol * theta or beta == 0.0:
            break
        betas.append(beta)
        q = z / beta
    v = np.stack(basis, axis=1) @ y
    v = v / math.sqrt(v @ m_apply(v))
    d, f = split(v)
    return mu - 1.0 / theta, (jnp.asarray(d), jnp.asarray(f)), j + 1


__all__ = ["top_eigenpair"]
