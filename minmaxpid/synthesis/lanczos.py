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


def top_eigenpairs(game: Game, sw, mu: float, start=None, *, count: int = 1,
                   tol: float = 1e-10, rest_tol: float = 1e-6, max_steps: int = 60):
    """The top ``count`` generalised eigenpairs (m_i, v_i) at a concave maximum of μ, by Lanczos.

    Lanczos in the M-inner product on A = (μM − ∇²J_0)⁻¹M (self-adjoint and positive definite there;
    one O(N) solve per step, full reorthogonalisation), whose top eigenvalues are 1/(μ − λ_i).
    Inverse iteration (:func:`.certified._point_threshold`) converges like the gap ratio
    (μ − λ_1)/(μ − λ_2), which is close to 1 away from the wall: its m and direction are then
    too rough for a gradient; Lanczos converges with the square root of it. Ritz values are lower
    bounds of the eigenvalues they approximate, so each m_i is a lower bound too.

    Why several. At the best gains on the wall the top eigenvalues coalesce (measured on the
    paper's robot at 2.5 μ*, N = 500: the top four within 0.1 %), so m = m_1 is a maximum of
    several smooth branches and not differentiable there; the wall is then one constraint per
    member of the cluster (:mod:`.constrained`). Below the isolated top eigenvalues the spectrum
    accumulates (on the linear joint at N = 400: from the third on, 10⁻⁷ apart, towards the
    loop's H∞ norm), where single eigenpairs are ill-determined and what matters is the edge:
    members after the first are converged to ``rest_tol`` only, or as far as ``max_steps`` go
    (there, 2·10⁻⁵ and 2·10⁻⁴ below the dense eigenvalues; a block Lanczos of four vectors got
    3·10⁻⁵ with twice the solves).

    Args:
        start: (v_δ, v_φ), a start vector (e.g. the sum of the last cluster's), or None.
        count: how many pairs.  tol: the top pair's convergence (m_1 is the certificate).
        rest_tol: the others'.  max_steps: Lanczos steps (O(N) solves) at most.
    Returns:
        (m [count] falling, [(v_δ, v_φ)] with v_iᵀMv_j = δ_ij, Lanczos steps).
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
        if not vals[-1] > 0.0:
            raise ValueError(f"the Hessian at μ = {mu:.6g} is not negative definite")
        if beta == 0.0 or (len(vals) >= count and all(
                beta * abs(vecs[-1, -1 - i]) <= (tol if i == 0 else rest_tol) * vals[-1 - i]
                for i in range(count))):
            break
        betas.append(beta)
        q = z / beta
    Q = np.stack(basis, axis=1)
    ms, vs = [], []
    for i in range(min(count, len(vals))):
        v = Q @ vecs[:, -1 - i]
        v = v / math.sqrt(v @ m_apply(v))
        d, f = split(v)
        ms.append(mu - 1.0 / vals[-1 - i])
        vs.append((jnp.asarray(d), jnp.asarray(f)))
    return np.asarray(ms), vs, j + 1


def top_eigenpair(game: Game, sw, mu: float, start=None, *, tol: float = 1e-10,
                  max_steps: int = 40):
    """m = λ_max(∇²J_0, M) at a concave maximum of μ and its eigenvector (:func:`top_eigenpairs`).

    Returns (m, (v_δ, v_φ) with vᵀMv = 1, steps).
    """
    ms, vs, steps = top_eigenpairs(game, sw, mu, start, count=1, tol=tol, max_steps=max_steps)
    return float(ms[0]), vs[0], steps


__all__ = ["top_eigenpair", "top_eigenpairs"]
