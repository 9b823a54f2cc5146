"""The exact Newton step of the saddle system (49) in O(N): a backward Riccati recursion.

Unknowns: the gains k [n_k], the initial-state offset δ [n_x] (when the game has one) and the
faults φ_0 … φ_{N−1} [n_phi each]. The Newton direction d solves ∇²J d = −∇J with the *full*
Hessian of J(k, δ, φ) — the costate-contracted second derivatives of the step map included
(docs/formulation.md §5; the paper's (68)–(71) leave them out). Eliminating the states, it is the
stationary point of the equality-constrained quadratic model (Pantoja's stagewise Newton;
Christianson, "Cheap Newton steps for optimal control problems")

    Σ_i [ ∇L_iᵀ dw_i + ½ dw_iᵀ H_i dw_i ] − μ (2δᵀP0 dδ + dδᵀP0 dδ),
    dŝ_{i+1} = A_i dŝ_i + K_i dk + B_i dφ_i,   dŝ_0 = [dδ; 0],

with w_i = (ŝ_i, k, φ_i), A_i, K_i, B_i the blocks of ∂φ̂_i/∂w_i (eq. 54 differentiated) and
H_i = ∇²L_i + λ_{i+1}ᵀ∇²φ̂_i, λ the costates (λ_N = 0, λ_i = ∇_ŝL_i + A_iᵀλ_{i+1}).

The gains are static: they join the state, y = (dŝ, dk), with dk_{i+1} = dk_i. The value
function V_i(y) = ½yᵀP_i y + p_iᵀy runs backwards from V_N = 0; each stage eliminates dφ_i,

    dφ_i = −Q_φφ⁻¹ (q_φ + Q_φy y_i),     needing Q_φφ(i) ≺ 0  (the fault player's concavity),

and at stage 0 the (δ, k) system is solved: S = P_xx(0) − 2μP0 ≺ 0 (concavity in δ,
docs/formulation.md §10), then the reduced Hessian in k, H_k = P_kk − P_kx S⁻¹ P_xk ≻ 0 (k minimises
J*(k) = max J). Cost O(N (n_s + n_k)³), memory O(N n_s n_w); no N-sized matrix is formed.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

from .._jax import jax, jnp
from ..derivatives.rk4_adjoint import rk4_contracted_hessians, rk4_jacobians
from ..derivatives.stage import (_z_to_w, contracted_step_hessian, stage_derivatives,
                                 step_jacobians)
from ..discretize.simulate import rollout


class Sweep(NamedTuple):
    """One backward sweep at a point (k, δ, φ) and μ: gradients, feedback laws, stage-0 blocks.

    Attributes:
        J: game value.  g_k [n_k], g_delta [n_x], g_phi [N, n_phi]: exact gradient of J.
        A_w: [N, n_s, n_w] step-map Jacobians.  K_fb [N, n_phi, n_y], k_ff [N, n_phi]: the
        stage laws dφ_i = k_ff_i + K_fb_i y_i.  pivot: [N] largest eigenvalue of Q_φφ(i) (< 0
        wanted).  P: [n_y, n_y], p: [n_y] value function at stage 0 (y = (dŝ_0, dk)).
        H, l: [N, n_w, n_w], [N, n_w] stage Hessians (costate-contracted) and cost gradients.
    """

    J: jax.Array
    g_k: jax.Array
    g_delta: jax.Array
    g_phi: jax.Array
    A_w: jax.Array
    K_fb: jax.Array
    k_ff: jax.Array
    pivot: jax.Array
    P: jax.Array
    p: jax.Array
    H: jax.Array
    l: jax.Array


def _augmented(A, n_y):
    """Ā = [[A_s, A_k], [0, I]] [n_y, n_y] and B̄ = [B; 0] [n_y, n_phi] from A = ∂φ̂/∂w."""
    n_s = A.shape[0]
    n_k = n_y - n_s
    A_bar = jnp.concatenate([A[:, :n_y], jnp.eye(n_k, n_y, k=n_s)])
    B_bar = jnp.concatenate([A[:, n_y:], jnp.zeros((n_k, A.shape[1] - n_y))])
    return A_bar, B_bar


def _stage(P, p, A, H, l, n_y):
    """One Riccati stage: (P_{i+1}, p_{i+1}) -> (P_i, p_i) and the stage law."""
    A_bar, B_bar = _augmented(A, n_y)
    PA, PB = P @ A_bar, P @ B_bar
    Q_yy = H[:n_y, :n_y] + A_bar.T @ PA
    Q_yp = H[:n_y, n_y:] + A_bar.T @ PB
    Q_pp = H[n_y:, n_y:] + B_bar.T @ PB
    Q_pp = 0.5 * (Q_pp + Q_pp.T)
    e, V = jnp.linalg.eigh(Q_pp)
    Q_inv = (V / e) @ V.T
    K_fb = -Q_inv @ Q_yp.T
    k_ff = -Q_inv @ (l[n_y:] + B_bar.T @ p)
    P_new = Q_yy + Q_yp @ K_fb
    p_new = l[:n_y] + A_bar.T @ p + Q_yp @ k_ff
    return 0.5 * (P_new + P_new.T), p_new, K_fb, k_ff, e[-1]


@partial(jax.jit, static_argnums=(1,))
def sweep(scheme, weights, x_bar0, P0, k, delta, phi, mu) -> Sweep:
    """Gradients and the backward Riccati sweep at (k, δ, φ), μ (see the module docstring).

    Args:
        scheme: ``AB4``/``RK4``.  weights: Q, R (static).  x_bar0 [n_x]: nominal initial state.
        P0 [n_x, n_x] (zeros without an initial-state player).  k [n_k], delta [n_x],
        phi [N, n_phi], mu scalar.
    """
    loop = scheme.loop
    n_x, n_k, n_s = loop.n_x, loop.n_k, scheme.n_s
    n_y = n_s + n_k
    N = phi.shape[0]
    s = rollout(scheme, x_bar0 + delta, k, phi)
    if scheme.quadrature == "rk4":
        # The consistent game: Jacobians forward, contracted Hessians by a second-order adjoint
        # once λ is known (derivatives/rk4_adjoint.py) — no per-stage Hessian tensor is formed.
        L, l, A_w, cache = rk4_jacobians(scheme, weights, s, k, phi, mu)

        def hessians(lam_next):
            return rk4_contracted_hessians(scheme, cache, lam_next, mu)
    else:
        d = stage_derivatives(scheme, weights, s, k, phi, mu)
        A_w = step_jacobians(scheme, d)
        idx = _z_to_w(scheme)
        L, l = d.L, jnp.zeros((N, A_w.shape[2])).at[:, idx].set(d.L_z)

        def hessians(lam_next):
            H = contracted_step_hessian(scheme, d, lam_next)
            return H.at[:, idx[:, None], idx[None, :]].add(d.L_zz)

    def costate(lam_next, inputs):
        A, l_i = inputs
        return l_i[:n_s] + A[:, :n_s].T @ lam_next, lam_next

    lam0, lam_next = jax.lax.scan(costate, jnp.zeros(n_s), (A_w, l), reverse=True)
    g_w = l + jnp.einsum("nsw,ns->nw", A_w, lam_next)  # ∂J/∂(k, φ_i) per stage
    g_k = jnp.sum(g_w[:, n_s:n_y], axis=0)
    g_phi = g_w[:, n_y:]
    g_delta = lam0[:n_x] - 2.0 * mu * (P0 @ delta)
    H = hessians(lam_next)

    def backward(carry, inputs):
        P, p = carry
        P, p, K_fb, k_ff, pivot = _stage(P, p, *inputs, n_y)
        return (P, p), (K_fb, k_ff, pivot)

    (P, p), (K_fb, k_ff, pivot) = jax.lax.scan(
        backward, (jnp.zeros((n_y, n_y)), jnp.zeros(n_y)), (A_w, H, l), reverse=True)
    J = jnp.sum(L) - mu * delta @ (P0 @ delta)
    return Sweep(J, g_k, g_delta, g_phi, A_w, K_fb, k_ff, pivot, P, p, H, l)


class Stage0(NamedTuple):
    """The (δ, k) system at stage 0. S [n_x, n_x] (δ block, ≺ 0 wanted; empty without δ),
    H_k [n_k, n_k] reduced Hessian in k, g_k [n_k] reduced gradient."""

    S: jax.Array
    H_k: jax.Array
    g_k: jax.Array
    r_delta: jax.Array
    P_xk: jax.Array


@partial(jax.jit, static_argnums=(0, 1))
def stage0(n_x: int, with_delta: bool, sw: Sweep, P0, delta, mu) -> Stage0:
    n_k = sw.g_k.shape[0]
    n_y = sw.P.shape[0]
    n_s = n_y - n_k
    P_kk, p_k = sw.P[n_s:, n_s:], sw.p[n_s:]
    P_xk = sw.P[:n_x, n_s:]
    if not with_delta:
        return Stage0(jnp.zeros((0, 0)), P_kk, p_k, jnp.zeros(0), jnp.zeros((0, n_k)))
    S = sw.P[:n_x, :n_x] - 2.0 * mu * P0
    r = sw.p[:n_x] - 2.0 * mu * (P0 @ delta)
    S_inv_P = jnp.linalg.solve(S, jnp.concatenate([P_xk, r[:, None]], axis=1))
    H_k = P_kk - P_xk.T @ S_inv_P[:, :n_k]
    g_k = p_k - P_xk.T @ S_inv_P[:, n_k]
    return Stage0(S, 0.5 * (H_k + H_k.T), g_k, r, P_xk)


@partial(jax.jit, static_argnums=(0, 1))
def direction(n_x: int, with_delta: bool, sw: Sweep, st0: Stage0, d_k):
    """The step (d_δ, d_φ) that goes with a gain step d_k [n_k] (forward pass of the laws).

    d_k = −H_k⁻¹ g_k gives the exact Newton direction of (49); d_k = 0 the Newton step of the
    maximiser alone (k fixed); a trust-region d_k the conditional Newton step in (δ, φ).
    """
    n_k = sw.g_k.shape[0]
    n_y = sw.P.shape[0]
    n_s = n_y - n_k
    if with_delta:
        d_delta = -jnp.linalg.solve(st0.S, st0.r_delta + st0.P_xk @ d_k)
    else:
        d_delta = jnp.zeros(n_x)
    y0 = jnp.concatenate([d_delta, jnp.zeros(n_s - n_x), d_k])

    def forward(y, inputs):
        A, K_fb, k_ff = inputs
        A_bar, B_bar = _augmented(A, n_y)
        d_phi = k_ff + K_fb @ y
        return A_bar @ y + B_bar @ d_phi, d_phi

    _, d_phi = jax.lax.scan(forward, y0, (sw.A_w, sw.K_fb, sw.k_ff))
    return d_delta, d_phi


@partial(jax.jit, static_argnums=(0,))
def pivots_at(n_x: int, sw: Sweep, P0, tau, mu_ref, mu):
    """Concavity margins at the sweep's point for another μ (P-only Riccati; H depends on μ only
    through ∇²_φφ L = −2τμI). Returns (largest Q_φφ eigenvalue over stages, largest eigenvalue
    of the stage-0 δ block S) — both < 0 when μ is feasible at this point."""
    n_y = sw.P.shape[0]
    n_w = sw.H.shape[1]
    n_phi = n_w - n_y
    shift = jnp.zeros((n_w, n_w)).at[n_y:, n_y:].set(jnp.eye(n_phi)) * (-2.0 * tau * (mu - mu_ref))

    def backward(P, inputs):
        A, H = inputs
        P, _, _, _, pivot = _stage(P, jnp.zeros(n_y), A, H + shift, jnp.zeros(n_w), n_y)
        return P, pivot

    P, pivot = jax.lax.scan(backward, jnp.zeros((n_y, n_y)), (sw.A_w, sw.H), reverse=True)
    S = P[:n_x, :n_x] - 2.0 * mu * P0
    return jnp.max(pivot), jnp.linalg.eigvalsh(S)[-1]


class BlockFactor(NamedTuple):
    """The Riccati factorisation of the maximiser's block H(σ) = ∇²_(δ,φ) J at σ (another μ).

    It depends on the sweep's point and σ only, not on a right-hand side: Lanczos and inverse
    iteration factor once and solve many times (:func:`solve_factored`, matrix–vector products
    only). Q_inv [N, n_phi, n_phi] = Q_φφ(i)⁻¹, Q_yp [N, n_y, n_phi], K_fb [N, n_phi, n_y] the
    stage laws, S [n_x, n_x] the stage-0 δ block, pivot: the largest Q_φφ eigenvalue over the
    stages (< 0 where H(σ) ≺ 0, with S ≺ 0 when the game has δ).
    """

    Q_inv: jax.Array
    Q_yp: jax.Array
    K_fb: jax.Array
    S: jax.Array
    pivot: jax.Array


@partial(jax.jit, static_argnums=(0,))
def factor_block(n_x: int, sw: Sweep, P0, tau, mu_ref, mu) -> BlockFactor:
    """:class:`BlockFactor` of H(μ) at the sweep's point (swept at mu_ref): the P-only Riccati
    recursion, H depending on μ only through ∇²_φφ L = −2τμI."""
    n_y = sw.P.shape[0]
    n_w = sw.H.shape[1]
    n_phi = n_w - n_y
    shift = jnp.zeros((n_w, n_w)).at[n_y:, n_y:].set(jnp.eye(n_phi)) * (-2.0 * tau * (mu - mu_ref))

    def backward(P, inputs):
        A, H = inputs
        H = H + shift
        A_bar, B_bar = _augmented(A, n_y)
        PA, PB = P @ A_bar, P @ B_bar
        Q_yy = H[:n_y, :n_y] + A_bar.T @ PA
        Q_yp = H[:n_y, n_y:] + A_bar.T @ PB
        Q_pp = H[n_y:, n_y:] + B_bar.T @ PB
        e, V = jnp.linalg.eigh(0.5 * (Q_pp + Q_pp.T))
        Q_inv = (V / e) @ V.T
        K_fb = -Q_inv @ Q_yp.T
        P_new = Q_yy + Q_yp @ K_fb
        return 0.5 * (P_new + P_new.T), (Q_inv, Q_yp, K_fb, e[-1])

    P, (Q_inv, Q_yp, K_fb, pivot) = jax.lax.scan(backward, jnp.zeros((n_y, n_y)), (sw.A_w, sw.H),
                                                 reverse=True)
    return BlockFactor(Q_inv, Q_yp, K_fb, P[:n_x, :n_x] - 2.0 * mu * P0, jnp.max(pivot))


@partial(jax.jit, static_argnums=(0, 1))
def solve_factored(n_x: int, with_delta: bool, sw: Sweep, fac: BlockFactor, b_delta, b_phi):
    """x = −H⁻¹b for the factorised block (:func:`factor_block`), in O(N) matrix–vector work.

    b_delta [n_x], b_phi [N, n_phi]. With no state or gain terms the reduced gradient in
    (δ, φ_i) is b itself: the value function's linear part p runs back, the stage laws forward.
    """
    n_y = fac.Q_yp.shape[1]

    def backward(p, inputs):
        A, Q_inv, Q_yp, b = inputs
        A_bar, B_bar = _augmented(A, n_y)
        k_ff = -Q_inv @ (b + B_bar.T @ p)
        return A_bar.T @ p + Q_yp @ k_ff, k_ff

    p, k_ff = jax.lax.scan(backward, jnp.zeros(n_y), (sw.A_w, fac.Q_inv, fac.Q_yp, b_phi),
                           reverse=True)
    if with_delta:
        x_delta = -jnp.linalg.solve(fac.S, p[:n_x] + b_delta)
    else:
        x_delta = jnp.zeros(n_x)
    y0 = jnp.concatenate([x_delta, jnp.zeros(n_y - n_x)])

    def forward(y, inputs):
        A, K, k = inputs
        A_bar, B_bar = _augmented(A, n_y)
        d = k + K @ y
        return A_bar @ y + B_bar @ d, d

    _, x_phi = jax.lax.scan(forward, y0, (sw.A_w, fac.K_fb, k_ff))
    return x_delta, x_phi


def solve_block(n_x: int, with_delta: bool, sw: Sweep, P0, tau, mu_ref, mu, b_delta, b_phi):
    """x = −H⁻¹b for the maximiser's block H = ∇²_(δ,φ) J at another μ, in O(N).

    The same recursion as the Newton step with the cost gradients replaced by b (b_delta [n_x],
    b_phi [N, n_phi]): :func:`factor_block` then :func:`solve_factored`; factor once where
    several right-hand sides share σ. Used for inverse iteration on the worst-case direction
    (``.initialise``) and the threshold's gradient.
    """
    fac = factor_block(n_x, sw, P0, tau, mu_ref, mu)
    return solve_factored(n_x, with_delta, sw, fac, b_delta, b_phi)
