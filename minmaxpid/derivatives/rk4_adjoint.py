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
  whose g_y, g_yy come from one hyper-dual lift over the pairs of y on which a = M⁻¹(u − Cq̇)
  can curve (:func:`robot_node_derivatives`; S's are written out). The Jacobians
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


def _gain_input_matrix(loop):
    """E [3n, n_x + n_phi] with e = E (x, φ): the Jacobian of the linear ``loop.gain_inputs``."""
    n_x = loop.n_x
    return jax.jacfwd(lambda v: loop.gain_inputs(v[:n_x], v[n_x:]))(
        jnp.zeros(n_x + loop.n_phi))


def _controller_rate_matrix(loop):
    """G [n_x − 2n, n_x + n_phi] with r = G (x, φ): the Jacobian of ``loop.controller_rates``."""
    n_x = loop.n_x
    return jax.jacfwd(lambda v: loop.controller_rates(v[:n_x], v[n_x:]))(
        jnp.zeros(n_x + loop.n_phi))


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


def _node_pairs(n):
    """(I, J): the pairs of y = (q̂, q̇, u) [3n] on which ∂²a/∂y² may be non-zero: a is affine
    in u and M(q) does not depend on q̇, so (u, u) and (q̇, u) are structurally zero."""
    I, J = np.triu_indices(2 * n)
    Iu, Ju = np.meshgrid(np.arange(n), 2 * n + np.arange(n), indexing="ij")
    return np.concatenate([I, Iu.ravel()]), np.concatenate([J, Ju.ravel()])


def robot_node_derivatives(loop, weights, y):
    """g, g_y, g_yy of :func:`robot_node` at y [3n]: [n + 1], [n + 1, 3n], [n + 1, 3n, 3n], exact.

    The acceleration a is lifted to hyper-duals over the pairs of :func:`_node_pairs` only
    (30 of 45 for 3 DOF; the robot and the solve are most of a sweep's cost); the state cost
    S = q̂ᵀQq̂ + uᵀRu is a quadratic form, its derivatives written out.
    """
    n = loop.n
    g = robot_node(loop, weights)
    a, a_y, a_yy = jacobian_hessian(lambda v: g(v)[:n], y, pairs=_node_pairs(n))
    Q, R = jnp.asarray(weights.Q), jnp.asarray(weights.R)
    Qs, Rs = Q + Q.T, R + R.T
    q_hat, u = y[:n], y[2 * n:]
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
        e_w = E[:, :n_x] @ X_w + e_phi_w
        p_w = k[:, None] * e_w + e[:, None] * K_w
        p = k * e
        u = -(p[:n] + p[n:2 * n] + p[2 * n:])
        u_w = -(p_w[:n] + p_w[n:2 * n] + p_w[2 * n:])
        y = jnp.concatenate([X[:2 * n], u])
        y_w = jnp.concatenate([X_w[:2 * n], u_w])
        g, g_y, g_yy = robot_node_derivatives(loop, weights, y)
        g_w = g_y @ y_w
        F = jnp.concatenate([X[n:2 * n], g[:n], G[:, :n_x] @ X + r_phi])  # f = [q̇; q̈; r]
        F_w = jnp.concatenate([X_w[n:2 * n], g_w[:n], G[:, :n_x] @ X_w + r_phi_w])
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


def _backward_one(scheme, mu, g_y, g_yy, y_w, e_w, k, lam):
    """H_i = ∇²(λᵀx_{i+1} + L_i) [n_w, n_w] of one stage from its cache and λ = λ_{i+1}."""
    loop = scheme.loop
    n, n_x, n_k = loop.n, loop.n_x, loop.n_k
    n_w = y_w.shape[-1]
    tau = scheme.tau
    E_x = _gain_input_matrix(loop)[:, :n_x]
    G_x = _controller_rate_matrix(loop)[:, :n_x]

    def rk_stage(carry, inputs):  # stage j, from 4 down to 1 (a reversed scan)
        H, X_bar = carry  # X_bar: adjoint of X_{j+1}, fed back into F_j (zero after stage 4)
        b, c, g_y, g_yy, y_w, e_w = inputs
        F_bar = (tau * b / 6.0) * lam + c * tau * X_bar
        g_bar = jnp.concatenate([F_bar[n:2 * n], (tau * b / 6.0)[None]])
        y_bar = g_y.T @ g_bar
        u_bar = y_bar[2 * n:]
        p_bar = -jnp.concatenate([u_bar, u_bar, u_bar])
        e_bar = k * p_bar  # the products
        X_bar = ((E_x.T @ e_bar + G_x.T @ F_bar[2 * n:])  # and the controller's linear rates
                 .at[:2 * n].add(y_bar[:2 * n]).at[n:2 * n].add(F_bar[:n]))
        curv = jnp.einsum("c,cab->ab", g_bar, g_yy)
        H = H + y_w.T @ (curv @ y_w)
        cross = p_bar[:, None] * e_w  # ∂²(p̄ᵀ(k∘e)): the k rows against e's dependence
        H = H.at[n_x:n_x + n_k].add(cross).at[:, n_x:n_x + n_k].add(cross.T)
        return (H, X_bar), None

    (H, _), _ = jax.lax.scan(
        rk_stage, (jnp.zeros((n_w, n_w)), jnp.zeros(n_x)),
        (jnp.asarray(RK4_B), jnp.asarray(RK4_C + (0.0,)), g_y, g_yy, y_w, e_w), reverse=True)
    i_phi = n_x + n_k
    return H.at[i_phi:, i_phi:].add(-2.0 * tau * mu * jnp.eye(n_w - i_phi))


def rk4_contracted_hessians(scheme, cache: RK4Cache, lam, mu):
    """λ_{i+1}ᵀ∇²_w x_{i+1} + ∇²_w L_i for every stage, [N, n_w, n_w].

    Args:
        cache: from :func:`rk4_jacobians`.  lam: [N, n_x] costates λ_1 … λ_N.  mu: scalar.
    """
    return jax.vmap(lambda *a: _backward_one(scheme, mu, *a))(
        cache.g_y, cache.g_yy, cache.y_w, cache.e_w, cache.k, lam)


__all__ = ["RK4Cache", "rk4_jacobians", "rk4_contracted_hessians"]
