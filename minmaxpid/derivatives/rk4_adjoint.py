"""The consistent RK4 game's stage derivatives for the Newton sweep, by a second-order adjoint.

Per stage i, with w = (x, k, φ) [n_w = 3n + 3n + n_phi] and φ held over the step, the RK4 step
and its cost on the RK4 stages (docs/decisions.md, "A game consistent with the continuous loop")

    X_1 = x,  X_{j+1} = x + c_j τ F_j  (c = ½, ½, 1),   F_j = f(X_j, k, φ),  S_j = S(X_j, k, φ),
    x_{i+1} = x + τ/6 Σ b_j F_j,   L_i = τ/6 Σ b_j S_j − τμ‖φ‖²   (b = 1, 2, 2, 1).

The Riccati sweep needs only A_i = ∂x_{i+1}/∂w, ∇L_i and the *contracted* Hessian
H_i = ∇²(λ_{i+1}ᵀ x_{i+1} + L_i), λ the costates. So no [n_x, n_w, n_w] tensor is formed:

* Forward (``rk4_jacobians``): each RK4 stage is split into its nodes — the gain inputs
  e = E (X, φ) (linear), the products p = k ∘ e (bilinear), u = −(p_P + p_D + p_I), and the
  robot g(y) = (M(q)⁻¹(u − C q̇), q̂ᵀQq̂ + uᵀRu) of y = (q̂, q̇, u) [3n], the one nonlinear node,
  whose g_y, g_yy come from hyper-dual lifts of M(q) and C(q, q̇)q̇ and the implicit derivatives
  of the solve (:func:`robot_node_derivatives`; S's are written out). The Jacobians
  in w follow by the chain rule (F_j = [q̇; a; r], r the controller's rates: v̇ = e_P, and the
  measurement filter's ṁ when there is one, all linear in (X, φ)).
* Backward (``rk4_contracted_hessians``), once λ is known: the adjoints of the nodes run from
  stage 4 to 1, and the Hessian is the sum of each curved node's curvature weighted by its
  adjoint, pushed through its input Jacobians (second-order adjoint; Griewank & Walther,
  "Evaluating Derivatives", 2nd ed., §4.3 and ch. 5):

      H = Σ_j [ y_{j,w}ᵀ (ḡ_j · g_yy) y_{j,w} + K_wᵀ diag(p̄_j) e_{j,w} + e_{j,w}ᵀ diag(p̄_j) K_w ]
          − 2τμ I_φφ.

Exact (no truncation) and equal to the full per-stage Hessians of ``stage_derivatives``
contracted with λ (the tests check it to round-off, and both against ``jax.hessian``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jax import jax, jnp
from ..loop.spd_solve import spd_solve
from ..objective import state_cost_of
from .directions import jacobian_hessian

RK4_B = (1.0, 2.0, 2.0, 1.0)
RK4_C = (0.5, 0.5, 1.0)


class RK4Cache(NamedTuple):
    """What the backward pass needs, per stage i and RK4 stage j (leading dims [N, 4]).

    Attributes:
        g_y: [N, 4, n+1, 3n], g_yy: [N, 4, n+1, 3n, 3n] — the robot node g = (a, S) at y_j.
        y_w: [N, 4, 3n, n_w] — ∂y_j/∂w.   e_w: [N, 4, 3n, n_w] — ∂e_j/∂w (gain inputs).
        k: [N, n_k] — the gains (the product node's other factor).
    """

    g_y: jax.Array
    g_yy: jax.Array
    y_w: jax.Array
    e_w: jax.Array
    k: jax.Array


def _linear_matrix(loop, f) -> np.ndarray:
    """The Jacobian [m, n_x + n_phi] of a map f(x, φ) of the loop that is linear: a constant of
    the loop, computed while tracing (NumPy), so that :func:`_rows` can read its zeros."""
    n_x = loop.n_x
    with jax.ensure_compile_time_eval():
        return np.asarray(jax.jacfwd(lambda v: f(v[:n_x], v[n_x:]))(jnp.zeros(n_x + loop.n_phi)))


def _gain_input_matrix(loop) -> np.ndarray:
    """E [3n, n_x + n_phi] with e = E (x, φ): the Jacobian of the linear ``loop.gain_inputs``."""
    return _linear_matrix(loop, loop.gain_inputs)


def _controller_rate_matrix(loop) -> np.ndarray:
    """G [n_x − 2n, n_x + n_phi] with r = G (x, φ): the Jacobian of ``loop.controller_rates``."""
    return _linear_matrix(loop, loop.controller_rates)


def _rows(E: np.ndarray, X):
    """E @ X for a constant E [m, p] with a few non-zeros per row (selections and the filter's
    ±1/T_f): sums of scaled rows of X [p, ...], not a dense product, whose multiply-adds with
    zeros were most of the forward pass's cost outside the robot node."""
    rows = []
    for i in range(E.shape[0]):
        terms = [X[j] if E[i, j] == 1.0 else E[i, j] * X[j] for j in np.flatnonzero(E[i])]
        rows.append(sum(terms[1:], terms[0]) if terms else jnp.zeros(X.shape[1:], X.dtype))
    return jnp.stack(rows)


def robot_node(loop, weights):
    """g(y) = (q̈, S) of y = (q̂, q̇, u) [3n] -> [n + 1]: the loop's one nonlinear node."""
    n = loop.n
    q_d = jnp.asarray(loop.q_d)

    def g(y):  # y = (q̂, q̇, u) -> (q̈ = M⁻¹(u − C q̇), S = q̂ᵀQq̂ + uᵀRu)
        q_hat, dq, u = y[:n], y[n:2 * n], y[2 * n:]
        q = q_hat + q_d
        a = spd_solve(loop.robot.M(q), u - loop.robot.Cqd(q, dq))
        return jnp.concatenate([a, state_cost_of(weights, q_hat, u)[None]])

    return g


def robot_node_derivatives(loop, weights, y):
    """g, g_y, g_yy of :func:`robot_node` at y [3n]: [n + 1], [n + 1, 3n], [n + 1, 3n, 3n], exact.

    The robot's own functions are lifted to hyper-duals over their inputs only: M(q) over the n
    positions, h(q, q̇) = C(q, q̇)q̇ over (q, q̇). The solve a = M⁻¹(u − h) is then differentiated
    implicitly, from M a = r with r = u − h (the chain rule of a linear solve):

        M a_i = r_i − M_i a,      M a_ij = r_ij − M_ij a − M_i a_j − M_j a_i,

    (M_i = ∂M/∂y_i, non-zero for the positions only), one Cholesky factorisation and 3n + 9n²
    right-hand sides. Lifting the whole solve instead carried the Cholesky through 30 direction
    pairs and cost 3.4 times as much (``python bench/bench_sweep.py``), for the same values to
    round-off. S = q̂ᵀQq̂ + uᵀRu is a quadratic form, its derivatives written out.
    """
    n = loop.n
    q_d = jnp.asarray(loop.q_d)
    robot = loop.robot
    q_hat, u = y[:n], y[2 * n:]
    M, M_q, M_qq = jacobian_hessian(lambda v: robot.M(v + q_d).reshape(-1), q_hat)
    M, M_q, M_qq = M.reshape(n, n), M_q.reshape(n, n, n), M_qq.reshape(n, n, n, n)
    h, h_z, h_zz = jacobian_hessian(lambda z: robot.Cqd(z[:n] + q_d, z[n:]), y[:2 * n])
    a = spd_solve(M, u - h)
    a_y = spd_solve(M, jnp.concatenate([-h_z, jnp.eye(n)], axis=1)
                    .at[:, :n].add(-jnp.einsum("abi,b->ai", M_q, a)))
    M_i_a_j = jnp.einsum("abi,bj->aij", M_q, a_y)  # [n, n (i: positions), 3n (j)]
    rhs = (jnp.zeros((n, 3 * n, 3 * n)).at[:, :2 * n, :2 * n].add(-h_zz)
           .at[:, :n, :n].add(-jnp.einsum("abij,b->aij", M_qq, a))
           .at[:, :n, :].add(-M_i_a_j).at[:, :, :n].add(-jnp.swapaxes(M_i_a_j, 1, 2)))
    a_yy = spd_solve(M, rhs.reshape(n, -1)).reshape(n, 3 * n, 3 * n)
    Q, R = jnp.asarray(weights.Q), jnp.asarray(weights.R)
    Qs, Rs = Q + Q.T, R + R.T
    S = q_hat @ (Q @ q_hat) + u @ (R @ u)
    S_y = jnp.concatenate([Qs @ q_hat, jnp.zeros(n), Rs @ u])
    S_yy = jnp.zeros((3 * n, 3 * n)).at[:n, :n].set(Qs).at[2 * n:, 2 * n:].set(Rs)
    return (jnp.concatenate([a, S[None]]), jnp.concatenate([a_y, S_y[None]]),
            jnp.concatenate([a_yy, S_yy[None]]))


def _forward_one(scheme, weights, mu, w):
    """(x_{i+1}, A_i [n_x, n_w], L_i, ∇L_i [n_w], cache of one stage) at w = (x, k, φ)."""
    loop = scheme.loop
    n, n_x, n_k = loop.n, loop.n_x, loop.n_k
    n_w = w.shape[0]
    tau = scheme.tau
    x, k, phi = w[:n_x], w[n_x:n_x + n_k], w[n_x + n_k:]
    E = _gain_input_matrix(loop)
    eye_x = jnp.eye(n_x, n_w)
    K_w = jnp.eye(n_k, n_w, k=n_x)
    phi_w = jnp.eye(loop.n_phi, n_w, k=n_x + n_k)
    e_phi_w = E[:, n_x:] @ phi_w
    G = _controller_rate_matrix(loop)
    r_phi, r_phi_w = G[:, n_x:] @ phi, G[:, n_x:] @ phi_w

    def rk_stage(carry, coef):
        # One RK4 stage j: (X_j, ∂X_j/∂w) -> b_j-weighted F_j, S_j and X_{j+1}. A scan, not an
        # unrolled loop: the robot's lift is compiled once, not four times.
        X, X_w, F_sum, F_w_sum, S_sum, S_w_sum = carry
        b, c = coef
        e = E[:, :n_x] @ X + E[:, n_x:] @ phi
        e_w = _rows(E[:, :n_x], X_w) + e_phi_w
        p_w = k[:, None] * e_w + e[:, None] * K_w
        p = k * e
        u = -(p[:n] + p[n:2 * n] + p[2 * n:])
        u_w = -(p_w[:n] + p_w[n:2 * n] + p_w[2 * n:])
        y = jnp.concatenate([X[:2 * n], u])
        y_w = jnp.concatenate([X_w[:2 * n], u_w])
        g, g_y, g_yy = robot_node_derivatives(loop, weights, y)
        g_w = g_y @ y_w
        F = jnp.concatenate([X[n:2 * n], g[:n], G[:, :n_x] @ X + r_phi])  # f = [q̇; q̈; r]
        F_w = jnp.concatenate([X_w[n:2 * n], g_w[:n], _rows(G[:, :n_x], X_w) + r_phi_w])
        carry = (x + c * tau * F, eye_x + c * tau * F_w, F_sum + b * F, F_w_sum + b * F_w,
                 S_sum + b * g[n], S_w_sum + b * g_w[n])
        return carry, (g_y, g_yy, y_w, e_w)

    init = (x, eye_x, jnp.zeros(n_x), jnp.zeros((n_x, n_w)), jnp.zeros(()), jnp.zeros(n_w))
    (_, _, F_sum, F_w_sum, S_sum, S_w_sum), saved = jax.lax.scan(
        rk_stage, init, (jnp.asarray(RK4_B), jnp.asarray(RK4_C + (0.0,))))
    i_phi = n_x + n_k
    x_next = x + (tau / 6.0) * F_sum
    A = eye_x + (tau / 6.0) * F_w_sum
    L = (tau / 6.0) * S_sum - tau * mu * (phi @ phi)
    L_w = ((tau / 6.0) * S_w_sum).at[i_phi:].add(-2.0 * tau * mu * phi)
    return x_next, A, L, L_w, saved


def rk4_jacobians(scheme, weights, s, k, phi, mu):
    """Forward pass along a trajectory of the consistent RK4 game.

    Args:
        scheme: ``RK4`` with quadrature "rk4".  weights: Q, R.  s: [N+1, n_x] states from
        ``rollout``.  k: [n_k].  phi: [N, n_phi].  mu: scalar.
    Returns:
        (L [N], L_w [N, n_w], A_w [N, n_x, n_w], :class:`RK4Cache`), w = (x, k, φ).
    """
    loop = scheme.loop
    N = phi.shape[0]
    kk = jnp.broadcast_to(k, (N, loop.n_k))
    w = jnp.concatenate([s[:N], kk, phi], axis=1)
    _, A, L, L_w, (g_y, g_yy, y_w, e_w) = jax.vmap(
        lambda wi: _forward_one(scheme, weights, mu, wi))(w)
    return L, L_w, A, RK4Cache(g_y, g_yy, y_w, e_w, kk)


def rk4_contracted_hessians(scheme, cache: RK4Cache, lam, mu):
    """λ_{i+1}ᵀ∇²_w x_{i+1} + ∇²_w L_i for every stage, [N, n_w, n_w].

    The node adjoints run from RK stage 4 down to 1 (four small steps, batched over the N
    stages); the curvature terms are then summed over the four RK stages in two batched
    products, y_wᵀ(ḡ·g_yy)y_w, instead of one per RK stage inside the recursion: the same sums,
    about twice as fast (measured at N = 2000; the whole sweep: ``python bench/bench_sweep.py
    --against 28d2efb``).

    Args:
        cache: from :func:`rk4_jacobians`.  lam: [N, n_x] costates λ_1 … λ_N.  mu: scalar.
    """
    loop = scheme.loop
    n, n_x, n_k = loop.n, loop.n_x, loop.n_k
    n_w = cache.y_w.shape[-1]
    tau = scheme.tau
    E_x = _gain_input_matrix(loop)[:, :n_x]
    G_x = _controller_rate_matrix(loop)[:, :n_x]
    coef = tuple(zip(RK4_B, RK4_C + (0.0,)))
    X_bar = jnp.zeros_like(lam)  # adjoint of X_{j+1}, fed back into F_j (zero after stage 4)
    g_bars, p_bars = [None] * 4, [None] * 4
    for j in (3, 2, 1, 0):
        b, c = coef[j]
        F_bar = (tau * b / 6.0) * lam + c * tau * X_bar
        g_bar = jnp.concatenate([F_bar[:, n:2 * n], jnp.full((lam.shape[0], 1), tau * b / 6.0)],
                                axis=1)
        y_bar = jnp.einsum("nca,nc->na", cache.g_y[:, j], g_bar)
        u_bar = y_bar[:, 2 * n:]
        p_bar = -jnp.concatenate([u_bar, u_bar, u_bar], axis=1)
        X_bar = (((cache.k * p_bar) @ E_x + F_bar[:, 2 * n:] @ G_x)  # products, rates
                 .at[:, :2 * n].add(y_bar[:, :2 * n]).at[:, n:2 * n].add(F_bar[:, :n]))
        g_bars[j], p_bars[j] = g_bar, p_bar
    g_bar, p_bar = jnp.stack(g_bars, axis=1), jnp.stack(p_bars, axis=1)  # [N, 4, n+1], [N, 4, 3n]
    curv = jnp.einsum("njc,njcab->njab", g_bar, cache.g_yy)
    H = jnp.einsum("njav,njaw->nvw", cache.y_w,
                   jnp.einsum("njab,njbw->njaw", curv, cache.y_w))
    cross = jnp.sum(p_bar[..., None] * cache.e_w, axis=1)  # ∂²(p̄ᵀ(k∘e)): k rows against e
    i_k, i_phi = n_x, n_x + n_k
    H = H.at[:, i_k:i_phi].add(cross).at[:, :, i_k:i_phi].add(jnp.swapaxes(cross, 1, 2))
    return H.at[:, i_phi:, i_phi:].add(-2.0 * tau * mu * jnp.eye(n_w - i_phi))


__all__ = ["RK4Cache", "rk4_jacobians", "rk4_contracted_hessians"]
