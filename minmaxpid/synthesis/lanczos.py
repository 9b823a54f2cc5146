"""The top generalised eigenpair of the maximiser's Hessian at a concave maximum, by Lanczos.

    top_eigenpair(game, sweep, mu, start=None) -> (m, (v_δ, v_φ), steps)

m = λ_max(∇²_w J_0, M), M = 2P0 ⊕ 2τI, is the point threshold: the maximiser's problem at μ is
concave at this maximum iff m < μ. Used by the constrained saddle point (:mod:`.constrained`)
for the concavity wall and its gradient, which need m and its eigenvector to 10⁻¹⁰; the wall is
the top cluster of such eigenvalues (``top_eigenpairs``), smoothed by ``cluster_wall``.
"""

from __future__ import annotations

import math

import numpy as np

from .._jax import jnp
from . import riccati
from .certified import _start_vector
from .game import Game


SHIFT = 0.03  # σ − guess as a fraction of μ − guess (see top_eigenpairs)
WINDOW = 1.0  # the cluster: members with m_1 − m_i ≤ WINDOW·(μ − m_1) (see cluster_wall)
FAR = 1e-2    # a member's tolerance beyond the window, relative to its distance past it


def _shift(game: Game, sw, mu: float, guess):
    """(σ, the block's factorisation at σ): σ in (guess, μ] at which the maximiser's Hessian is
    still negative definite (every pivot of the Riccati factorisation at σ < 0, and the stage-0
    δ block), so that σ > λ_1; μ itself (known concave) when no nearer σ passes."""
    p = game.problem
    P0 = jnp.asarray(game.P0_array)

    def factor(sigma):
        return riccati.factor_block(p.loop.n_x, sw, P0, p.horizon.tau, mu, sigma)

    if guess is None or not (math.isfinite(guess) and guess < mu):
        return mu, factor(mu)
    s = SHIFT
    while s < 1.0:
        sigma = guess + s * (mu - guess)
        fac = factor(sigma)
        if float(fac.pivot) < 0.0 and (not game.with_delta
                                       or float(np.linalg.eigvalsh(np.asarray(fac.S))[-1]) < 0.0):
            return sigma, fac
        s *= 4.0
    return mu, factor(mu)


def _tolerance(i: int, distance: float, below: float, top: float, tol: float,
               rest_tol: float) -> float:
    """The residual (in λ) that Ritz pair i must reach: ``tol``·(μ − m_1) for the top one;
    ``rest_tol``·(μ − m_i) for the others inside the cluster's window, m_1 − m_i ≤ WINDOW·(μ − m_1)
    (``top`` = μ − m_1) and across the blend that follows it, where the wall uses them; beyond
    2·WINDOW only that they lie beyond (:func:`cluster_wall` replaces them by the top one), so
    FAR·(the distance past 2·WINDOW) more."""
    if i == 0:
        return tol * distance
    return rest_tol * distance + FAR * max(0.0, below - 2.0 * WINDOW * top)


def cluster_wall(ms, grads, mu: float, wall_at: float):
    """The wall constraints of the cluster, smooth in the members and blind to the far ones.

    c_i = wall_at − m_i/μ for members within the window (g_i = (m_1 − m_i)/(μ − m_1) ≤ WINDOW),
    c_1 for those beyond 2·WINDOW, and between them c_1 + w(g_i)(c_i − c_1) with a smoothstep w
    from 1 to 0. A member far below the top is not part of the cluster: inside the spectrum's
    accumulation it is also not converged (:func:`_tolerance`), and its own value would make the
    barrier noisy (measured at 1.3 μ*, N = 500: members 3–4 moved by 0.016 between trials, the
    barrier term by 5·10⁻⁴ at ρ = 10⁻², and the line search failed at a stationarity of 0.48·|V|).
    Each c̃_i lies in [c_1, c_i], so c̃ > 0 exactly where c_1 > 0.

    Args:
        ms: [n] falling.  grads: [n, n_θ] the gradients of m_i (in the same variables), or None.
    Returns:
        (c̃ [n], ∇c̃ [n, n_θ] or None).
    """
    ms = np.asarray(ms, dtype=np.float64)
    c = wall_at - ms / mu
    top = max(mu - ms[0], 1e-300)
    g = (ms[0] - ms) / top
    x = np.clip(g / WINDOW - 1.0, 0.0, 1.0)
    w = 1.0 - x * x * (3.0 - 2.0 * x)
    out = c[0] + w * (c - c[0])
    if grads is None:
        return out, None
    G = np.asarray(grads, dtype=np.float64)
    dc = -G / mu
    dg = (G[0][None, :] - G) / top + np.outer(ms[0] - ms, G[0]) / top ** 2
    dw = np.where((x > 0.0) & (x < 1.0), -6.0 * x * (1.0 - x) / WINDOW, 0.0)
    return out, dc[0][None, :] + w[:, None] * (dc - dc[0][None, :]) \
        + (dw * (c - c[0]))[:, None] * dg


def top_eigenpairs(game: Game, sw, mu: float, start=None, *, count: int = 1, guess=None,
                   tol: float = 1e-10, rest_tol: float = 1e-6, max_steps: int = 60):
    """The top ``count`` generalised eigenpairs (m_i, v_i) at a concave maximum of μ, by Lanczos.

    Lanczos in the M-inner product on A = (σM − ∇²J_0)⁻¹M (self-adjoint and positive definite for
    σ > λ_1; one O(N) solve per step, full reorthogonalisation), whose top eigenvalues are
    1/(σ − λ_i). The Hessian of J_0 does not depend on μ, so the sweep at μ serves any σ. σ = μ
    compresses the θ_i = 1/(μ − λ_i) far from the wall; with a ``guess`` of λ_1 (the last
    evaluation's), σ = guess + 0.03 (μ − guess), checked above λ_1 by the pivots at σ
    (:func:`_shift`), spreads them: on the paper's robot at 4 μ*, N = 500, the four converged in
    44 steps instead of 193 (a cap of 60 steps left them 10⁻⁴ low). Convergence is measured in
    λ: the residual bound of each Ritz pair, ‖r‖/θ_i², within :func:`_tolerance` (for the top
    pair ``tol``·(μ − m_1), at σ = μ the same test as before).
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
    members after the first are converged to ``rest_tol`` only, and only inside the cluster's
    window (:func:`cluster_wall`), or as far as ``max_steps`` go (there, 2·10⁻⁵ and 2·10⁻⁴ below
    the dense eigenvalues; a block Lanczos of four vectors got 3·10⁻⁵ with twice the solves).

    Args:
        start: (v_δ, v_φ), a start vector (e.g. the sum of the last cluster's), or None.
        count: how many pairs.  guess: an estimate of λ_1 below μ (or None: σ = μ).
        tol: the top pair's convergence (m_1 is the certificate).  rest_tol: the others'.
        max_steps: Lanczos steps (O(N) solves) at most.
    Returns:
        (m [count] falling, [(v_δ, v_φ)] with v_iᵀMv_j = δ_ij, Lanczos steps).
    """
    p = game.problem
    n_x, tau, N, n_phi = p.loop.n_x, p.horizon.tau, p.horizon.N, p.loop.n_phi
    P0 = np.asarray(game.P0_array)

    def split(x):
        return x[:n_x], x[n_x:].reshape(N, n_phi)

    def m_apply(x):  # M x
        d, f = split(x)
        return np.concatenate([2.0 * (P0 @ d) if game.with_delta else np.zeros(n_x),
                               2.0 * tau * f.ravel()])

    sigma, fac = _shift(game, sw, mu, guess)  # factorised once: each step is a solve

    def a_apply(x):  # (σM − ∇²J_0)⁻¹ M x
        b = m_apply(x)
        d, f = riccati.solve_factored(n_x, game.with_delta, sw, fac, jnp.asarray(b[:n_x]),
                                      jnp.asarray(b[n_x:].reshape(N, n_phi)))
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
            raise ValueError(f"the Hessian at μ = {sigma:.6g} is not negative definite")
        if beta == 0.0 or (len(vals) >= count and vals[-count] > 0.0 and all(
                beta * abs(vecs[-1, -1 - i]) / vals[-1 - i] ** 2 <= _tolerance(
                    i, mu - sigma + 1.0 / vals[-1 - i], 1.0 / vals[-1 - i] - 1.0 / vals[-1],
                    mu - sigma + 1.0 / vals[-1], tol, rest_tol) for i in range(count))):
            break
        betas.append(beta)
        q = z / beta
    Q = np.stack(basis, axis=1)
    ms, vs = [], []
    for i in range(min(count, len(vals))):
        v = Q @ vecs[:, -1 - i]
        v = v / math.sqrt(v @ m_apply(v))
        d, f = split(v)
        ms.append(sigma - 1.0 / vals[-1 - i])
        vs.append((jnp.asarray(d), jnp.asarray(f)))
    return np.asarray(ms), vs, j + 1


def top_eigenpair(game: Game, sw, mu: float, start=None, *, tol: float = 1e-10,
                  max_steps: int = 40):
    """m = λ_max(∇²J_0, M) at a concave maximum of μ and its eigenvector (:func:`top_eigenpairs`).

    Returns (m, (v_δ, v_φ) with vᵀMv = 1, steps).
    """
    ms, vs, steps = top_eigenpairs(game, sw, mu, start, count=1, tol=tol, max_steps=max_steps)
    return float(ms[0]), vs[0], steps


__all__ = ["cluster_wall", "top_eigenpair", "top_eigenpairs"]
