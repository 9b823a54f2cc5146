"""Exact stage derivatives of the discrete game: the list (72) of the paper, by hyper-dual numbers.

At every stage i the step map ŝ_{i+1} = φ̂_i(ŝ_i, k, φ_i) (eq. 54) and the stage cost
L_i = τ F(x_i, k, φ_i) (eqs. 55–56) need first and second derivatives. Two structural facts
keep this cheap:

* L_i and f_i = f(x_i, k, φ_i) depend on z = (x, k, φ) only ([n_z] = 3n + 3n + n_phi): their
  value, Jacobian and Hessian come from one batch of n_z(n_z+1)/2 hyper-dual evaluations of
  z ↦ [f(z); L(z)] per stage (``jacobian_hessian``), vmapped over all stages at once.
* For AB4 stages (i ≥ 3) the step map is linear in the history slots and in x_i except through
  f_i:  x_{i+1} = x_i + τ(b0 f_i + b1 f_{i−1} + b2 f_{i−2} + b3 f_{i−3}),  slots shift. So its
  Jacobian is assembled from ∂f_i/∂z and its second derivative is (τ b0, 1) ⊗ ∂²f_i/∂z²:
  no 4·3n-wide Hessian is ever formed.
* Start-up stages (RK4, i < 3) and every stage of the pure RK4 scheme are nonlinear in the
  whole w = (ŝ, k, φ): their full Jacobian/Hessian comes from hyper-dual evaluation of the step.
* With the RK4 scheme and ``quadrature`` = "rk4", the stage cost c_i − τμ‖φ_i‖² uses the
  step's own RK4 stage points: the step and its cost come out of one hyper-dual evaluation of
  w ↦ [φ̂_i(w); L_i(w)] (for RK4, w = z), so the stage points are shared, and the separate
  local evaluation of f is skipped (RK4 uses only the whole step's derivatives).
* With the scheme's ``quadrature`` = "ab4", L_i = τ(w_i S_i + P_i), S the state part and
  P = −μ‖φ‖² (docs/quadrature.md): S and P are lifted as two rows and combined with the fixed
  weight w_i afterwards, which is linear, so L_z and L_zz stay exact.

The solver needs the second derivatives contracted with a costate λ_{i+1} (Pantoja's stagewise
Newton; docs/formulation.md §5): ``contracted_step_hessian`` returns λ_{i+1}ᵀ ∇²_w φ̂_i per stage.
Variable order of w everywhere: [ŝ (n_s); k (n_k); φ (n_phi)].
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

from .._jax import jax, jnp
from ..discretize.ab4 import AB4, AB4_WEIGHTS, quadrature_weights
from ..objective import stage_cost, state_cost
from .directions import jacobian_hessian
from .rk4_adjoint import RK4_B, RK4_C, robot_node_derivatives


class StageDerivatives(NamedTuple):
    """Local derivatives at stages 0 … N−1 (z = (x, k, φ), w = (ŝ, k, φ)).

    Attributes:
        f: [N, n_x] loop right-hand side f_i.      f_z: [N, n_x, n_z].   f_zz: [N, n_x, n_z, n_z].
        L: [N] stage cost τF_i (eq. 56 times τ; τ(w_i S_i − μ‖φ_i‖²) with the "ab4" quadrature).
            L_z: [N, n_z].   L_zz: [N, n_z, n_z].
        full_z: [m, n_s, n_w], full_zz: [m, n_s, n_w, n_w] — step-map derivatives of the m
            stages that are not AB4-structured (the RK4 start-up; every stage for RK4).
    """

    f: jax.Array
    f_z: jax.Array
    f_zz: jax.Array
    L: jax.Array
    L_z: jax.Array
    L_zz: jax.Array
    full_z: jax.Array
    full_zz: jax.Array


def _full_stages(scheme, N: int) -> int:
    """Number of leading stages whose step map is differentiated as a whole."""
    return scheme.n_startup if isinstance(scheme, AB4) else N


def _split_z(loop, z):
    n_x, n_k = loop.n_x, loop.n_k
    return z[:n_x], z[n_x:n_x + n_k], z[n_x + n_k:]


def _cost_rows(scheme, weights, mu, x, k, phi):
    """[τF] (rectangle, eq. 56) or [S; −μ‖φ‖²] ("ab4", weighted by w_i in stage_derivatives)."""
    if scheme.quadrature == "rectangle":
        return (scheme.tau * stage_cost(scheme.loop, weights, x, k, phi, mu))[None]
    if scheme.quadrature == "rk4":  # S at one RK4 stage point (combined in _rk4_chain)
        return state_cost(scheme.loop, weights, x, k, phi)[None]
    return jnp.stack([state_cost(scheme.loop, weights, x, k, phi), -mu * (phi @ phi)])


def _local_generic(scheme, weights, mu, z):
    """[f; cost rows] at z and its derivatives, hyper-dual over all n_z(n_z+1)/2 pairs of z."""
    loop = scheme.loop

    def local(z):
        x, k, phi = _split_z(loop, z)
        return jnp.concatenate([loop.rhs(x, k, phi), _cost_rows(scheme, weights, mu, x, k, phi)])

    return jacobian_hessian(local, z)


def _phi_term(loop, mu, z):
    """P = −μ‖φ‖² at z with its gradient [n_z] and Hessian [n_z, n_z] (exact, by hand)."""
    n_z = z.shape[0]
    i_phi = n_z - loop.n_phi
    phi = z[i_phi:]
    P_z = jnp.zeros(n_z).at[i_phi:].set(-2.0 * mu * phi)
    P_zz = jnp.zeros((n_z, n_z)).at[i_phi:, i_phi:].set(-2.0 * mu * jnp.eye(loop.n_phi))
    return -mu * (phi @ phi), P_z, P_zz


def _local_structured(scheme, weights, mu, z):
    """The same as ``_local_generic``, with the robot's nonlinearity differentiated alone.

    f = [q̇; a(y); q̂ + F_p φ_p] with a(y) = M(q)⁻¹(u − C(q, q̇)q̇) and the cost's state part
    S(y) = q̂ᵀQq̂ + uᵀRu, both functions of y = (q̂, q̇, u) [3n] only, and u(z) (eq. 13)
    bilinear in z. So the expensive part (the robot and the solve) is lifted over pairs of y
    only (:func:`.rk4_adjoint.robot_node_derivatives`: M(q) and Cq̇ lifted, the solve
    differentiated implicitly), u over all
    pairs of z (a few products), and the chain rule assembles g_z = g_y · y_z, g_zz = y_zᵀ g_yy y_z + g_u · u_zz
    for g = (a, S), exactly; the fault term −μ‖φ‖² is added in closed form.
    """
    loop = scheme.loop
    n = loop.n

    def pid(z):
        return loop.pid(*_split_z(loop, z))

    u, u_z, u_zz = jacobian_hessian(pid, z)
    x, _, phi = _split_z(loop, z)
    y = jnp.concatenate([x[:2 * n], u])
    n_z = z.shape[0]
    y_z = jnp.concatenate([jnp.eye(2 * n, n_z), u_z])
    g, g_y, g_yy = robot_node_derivatives(loop, weights, y)
    g_z = g_y @ y_z
    g_zz = (jnp.einsum("pa,cpb->cab", y_z, jnp.einsum("cpq,qb->cpb", g_yy, y_z))
            + jnp.einsum("cj,jab->cab", g_y[:, 2 * n:], u_zz))
    a, a_z, a_zz = g[:n], g_z[:n], g_zz[:n]
    S, S_z, S_zz = g[n:], g_z[n:], g_zz[n:]
    P, P_z, P_zz = _phi_term(loop, mu, z)
    if scheme.quadrature == "rectangle":  # [τF] = [τ(S + P)]
        t = scheme.tau
        c, c_z, c_zz = t * (S + P), t * (S_z + P_z), t * (S_zz + P_zz)
    elif scheme.quadrature == "rk4":  # [S] at this stage point (combined in _rk4_chain)
        c, c_z, c_zz = S, S_z, S_zz
    else:  # "ab4": [S; P], weighted by w_i in stage_derivatives
        c, c_z, c_zz = (jnp.concatenate([S, P[None]]), jnp.concatenate([S_z, P_z[None]]),
                        jnp.concatenate([S_zz, P_zz[None]]))
    # The controller's rates r (v̇ = e_P, and the filter's ṁ): linear in z.
    def rates(zz):
        xx, _, pp = _split_z(loop, zz)
        return loop.controller_rates(xx, pp)

    r, r_z = rates(z), jax.jacfwd(rates)(z)
    dq_z = jnp.eye(n, n_z, k=n)
    val = jnp.concatenate([x[n:2 * n], a, r, c])
    jac = jnp.concatenate([dq_z, a_z, r_z, c_z])
    hess = jnp.concatenate([jnp.zeros((n, n_z, n_z)), a_zz, jnp.zeros((r.shape[0], n_z, n_z)),
                            c_zz])
    return val, jac, hess


@partial(jax.jit, static_argnums=(1, 6))
def stage_derivatives(scheme, weights, s, k, phi, mu, method: str = "structured") -> StageDerivatives:
    """All local first and second derivatives along a trajectory, exactly (hyper-dual).

    Args:
        scheme: ``AB4`` or ``RK4``.  weights: Q, R (static).
        s: [N+1, n_s] extended states from ``rollout``.  k: [3n].  phi: [N, n_phi].  mu: scalar.
        method: "structured" (default; the robot's nonlinearity lifted over y = (q̂, q̇, u) only)
            or "generic" (the whole [f; L] lifted over all pairs of z) — same numbers.
    Returns:
        :class:`StageDerivatives`.
    """
    loop = scheme.loop
    n_x, n_k = loop.n_x, loop.n_k
    N = phi.shape[0]
    if scheme.quadrature == "rk4":
        return _rk4_consistent(scheme, weights, s, k, phi, mu, method)
    z = jnp.concatenate([scheme.state(s[:N]), jnp.broadcast_to(k, (N, n_k)), phi], axis=1)
    local = _local_generic if method == "generic" else _local_structured
    val, jac, hess = jax.vmap(partial(local, scheme, weights, mu))(z)

    m = _full_stages(scheme, N)
    n_s = scheme.n_s

    def step_of_w(w, i):
        si, ki, phii = w[:n_s], w[n_s:n_s + n_k], w[n_s + n_k:]
        return scheme.startup_step(si, ki, phii)

    w = jnp.concatenate([s[:m], jnp.broadcast_to(k, (m, n_k)), phi[:m]], axis=1)
    _, full_z, full_zz = jax.vmap(lambda wi: jacobian_hessian(step_of_w, wi, 0))(w)
    if scheme.quadrature == "rectangle":
        L, L_z, L_zz = val[:, n_x], jac[:, n_x], hess[:, n_x]
    else:
        wq = jnp.asarray(quadrature_weights(N, scheme.quadrature))

        def combine(a):  # a [N, n_x + 2, ...]: L = τ(w_i S + P), S in row n_x, P in row n_x + 1
            w_i = wq.reshape((N,) + (1,) * (a.ndim - 2))
            return scheme.tau * (w_i * a[:, n_x] + a[:, n_x + 1])

        L, L_z, L_zz = combine(val), combine(jac), combine(hess)
    return StageDerivatives(f=val[:, :n_x], f_z=jac[:, :n_x], f_zz=hess[:, :n_x],
                            L=L, L_z=L_z, L_zz=L_zz, full_z=full_z, full_zz=full_zz)


def _rk4_chain(scheme, weights, mu, w):
    """[x_{i+1}; L_i] at w = (x, k, φ) with exact Jacobian and Hessian in w, by the chain rule
    through the four RK4 stages: Z_j = (X_j, k, φ), F_j = f(Z_j), S_j = S(Z_j),

        X_1 = x,  X_{j+1} = x + c_j τ F_j (c = ½, ½, 1),
        x_{i+1} = x + τ/6 (F_1 + 2F_2 + 2F_3 + F_4),  L_i = τ/6 (S_1 + 2S_2 + 2S_3 + S_4) − τμ‖φ‖²,

    with (F_j, S_j) and their z-derivatives from ``_local_structured`` (the robot lifted over
    y = (q̂, q̇, u) only) and  d(F∘Z)/dw = F_z Z_w,  d²(F∘Z)/dw² = Z_wᵀ F_zz Z_w + F_z·Z_ww,
    where Z_ww is nonzero in the X rows only. Exact (no truncation), and about 6× fewer robot
    evaluations than lifting the whole step over all pairs of w (``method="generic"``).
    """
    loop = scheme.loop
    n_x = loop.n_x
    n_w = w.shape[0]
    tau = scheme.tau
    x, rest = w[:n_x], w[n_x:]
    X, X_w, X_ww = x, jnp.eye(n_x, n_w), jnp.zeros((n_x, n_w, n_w))
    b, c = RK4_B, RK4_C
    acc, acc_w, acc_ww = jnp.zeros(n_x + 1), jnp.zeros((n_x + 1, n_w)), jnp.zeros((n_x + 1, n_w, n_w))
    for j in range(4):
        val, jac, hess = _local_structured(scheme, weights, mu, jnp.concatenate([X, rest]))
        Z_w = jnp.concatenate([X_w, jnp.eye(n_w - n_x, n_w, k=n_x)])
        G_w = jac @ Z_w
        # Z_wᵀ F_zz Z_w as two products (a three-operand einsum may not be contracted pairwise)
        G_ww = (jnp.einsum("pa,cpb->cab", Z_w, jnp.einsum("cpq,qb->cpb", hess, Z_w))
                + jnp.einsum("cp,pab->cab", jac[:, :n_x], X_ww))
        acc, acc_w, acc_ww = acc + b[j] * val, acc_w + b[j] * G_w, acc_ww + b[j] * G_ww
        if j < 3:  # the next stage point X_{j+1} = x + c_j τ F_j
            X = x + c[j] * tau * val[:n_x]
            X_w = jnp.eye(n_x, n_w) + c[j] * tau * G_w[:n_x]
            X_ww = c[j] * tau * G_ww[:n_x]
    out = (tau / 6.0) * acc
    out_w = (tau / 6.0) * acc_w
    out_ww = (tau / 6.0) * acc_ww
    out = out.at[:n_x].add(x)
    out_w = out_w.at[:n_x].add(jnp.eye(n_x, n_w))
    phi = w[n_x + loop.n_k:]  # the fault term, exact for held φ: −τμ‖φ‖²
    i_phi = n_w - phi.shape[0]
    out = out.at[n_x].add(-tau * mu * (phi @ phi))
    out_w = out_w.at[n_x, i_phi:].add(-2.0 * tau * mu * phi)
    out_ww = out_ww.at[n_x, i_phi:, i_phi:].add(-2.0 * tau * mu * jnp.eye(phi.shape[0]))
    return out, out_w, out_ww


def _rk4_consistent(scheme, weights, s, k, phi, mu, method: str = "structured") -> StageDerivatives:
    """Stage derivatives of the RK4 game with the cost on the RK4 stages (quadrature "rk4").

    Per stage, w ↦ [x_{i+1}(w); c_i(w) − τμ‖φ_i‖²] with its exact Jacobian and Hessian in w:
    by the chain rule through the RK4 stages (``_rk4_chain``, default) or by one hyper-dual
    lift of the whole step over all pairs of w ("generic"; the same numbers, the test oracle).
    The ``f`` fields (unused for RK4) are returned empty.
    """
    loop = scheme.loop
    n_x, n_k = loop.n_x, loop.n_k
    N = phi.shape[0]
    cost = partial(state_cost, loop, weights)

    def step_and_cost(w):
        x, kk, ph = w[:n_x], w[n_x:n_x + n_k], w[n_x + n_k:]
        x_next, c = scheme.step_and_cost(x, kk, ph, cost)
        return jnp.concatenate([x_next, (c - scheme.tau * mu * (ph @ ph))[None]])

    w = jnp.concatenate([s[:N], jnp.broadcast_to(k, (N, n_k)), phi], axis=1)
    if method == "generic":
        val, jac, hess = jax.vmap(lambda wi: jacobian_hessian(step_and_cost, wi))(w)
    else:
        val, jac, hess = jax.vmap(partial(_rk4_chain, scheme, weights, mu))(w)
    n_w = w.shape[1]
    empty = jnp.zeros((N, n_x, 0))
    return StageDerivatives(f=jnp.zeros((N, n_x)), f_z=empty, f_zz=jnp.zeros((N, n_x, 0, 0)),
                            L=val[:, n_x], L_z=jac[:, n_x], L_zz=hess[:, n_x],
                            full_z=jac[:, :n_x], full_zz=hess[:, :n_x].reshape(N, n_x, n_w, n_w))


def _z_to_w(scheme):
    """Index map: position of each z = (x, k, φ) variable inside w = (ŝ, k, φ)."""
    loop = scheme.loop
    n_s = scheme.n_s
    return jnp.concatenate([jnp.arange(loop.n_x), n_s + jnp.arange(loop.n_k + loop.n_phi)])


@jax.jit
def step_jacobians(scheme, d: StageDerivatives):
    """∂ŝ_{i+1}/∂w_i for every stage, [N, n_s, n_w] with w = (ŝ, k, φ) (eq. 54 differentiated).

    AB4 stages: rows of x_{i+1} are e_x + τ b0 ∂f_i/∂z plus τ b_j I on the slot f_{i−j};
    rows of the new slot f_i are ∂f_i/∂z; older slots shift (identity blocks).
    """
    loop = scheme.loop
    n_x, n_s = loop.n_x, scheme.n_s
    N = d.f.shape[0]
    n_w = n_s + loop.n_k + loop.n_phi
    m = d.full_z.shape[0]
    if m == N:
        return d.full_z
    idx = _z_to_w(scheme)
    b0, b1, b2, b3 = AB4_WEIGHTS
    eye = jnp.eye(n_x)
    f_w = jnp.zeros((N, n_x, n_w)).at[:, :, idx].set(d.f_z)
    top = f_w * (scheme.tau * b0)
    top = top.at[:, :, :n_x].add(eye)
    for j, b in ((1, b1), (2, b2), (3, b3)):
        top = top.at[:, :, j * n_x:(j + 1) * n_x].add(scheme.tau * b * eye)
    shift = jnp.zeros((2 * n_x, n_w)).at[:, n_x:3 * n_x].set(jnp.eye(2 * n_x))
    A = jnp.concatenate([top, f_w, jnp.broadcast_to(shift, (N, 2 * n_x, n_w))], axis=1)
    return A.at[:m].set(d.full_z)


@jax.jit
def contracted_step_hessian(scheme, d: StageDerivatives, lam):
    """λ_{i+1}ᵀ ∇²_w φ̂_i for every stage, [N, n_w, n_w].

    Args:
        lam: [N, n_s] costates λ_1 … λ_N (λ_{i+1} weighs the output of stage i).
    AB4 stages: only f_i is nonlinear, so the contraction is (τ b0 λ_x + λ_{f_i})ᵀ ∂²f_i/∂z²,
    scattered into the (x, k, φ) rows and columns of w.
    """
    loop = scheme.loop
    n_x, n_s = loop.n_x, scheme.n_s
    N = d.f.shape[0]
    n_w = n_s + loop.n_k + loop.n_phi
    m = d.full_zz.shape[0]
    full = jnp.einsum("ma,mabc->mbc", lam[:m], d.full_zz)
    if m == N:
        return full
    weight = scheme.tau * AB4_WEIGHTS[0] * lam[:, :n_x] + lam[:, n_x:2 * n_x]
    small = jnp.einsum("na,nabc->nbc", weight, d.f_zz)
    idx = _z_to_w(scheme)
    H = jnp.zeros((N, n_w, n_w)).at[:, idx[:, None], idx[None, :]].set(small)
    return H.at[:m].set(full)
