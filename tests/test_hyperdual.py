"""Tests of minmaxpid.derivatives: hyper-dual numbers, lifting and derivative helpers.

Reference values are either published (Fike & Alonso, AIAA 2011-886), analytic, or computed
by JAX's own forward-mode autodiff (jax.jvp / jax.jacfwd / jax.hessian) at random points;
the derivatives helpers are also checked against central finite differences.
"""

from minmaxpid._jax import jax, jnp  # first: float64 on

import types

import numpy as np
import pytest

from minmaxpid.derivatives import (HyperDual, hd, jacobian_hessian, lift, value_grad_hessian,
                                   directional)

RTOL = 1e-12


def assert_close(actual, expected, rtol=RTOL):
    expected = np.asarray(expected)
    scale = max(1.0, float(np.max(np.abs(expected)))) if expected.size else 1.0
    np.testing.assert_allclose(np.asarray(actual), expected, rtol=rtol, atol=rtol * scale)


def reference_parts(f, x, u, v):
    """(f, ∇f·u, ∇f·v, uᵀ∇²f v) by nested jax.jvp (the reference for every hyper-dual test)."""
    f0, d1 = jax.jvp(f, (x,), (u,))
    d2 = jax.jvp(f, (x,), (v,))[1]
    d12 = jax.jvp(lambda y: jax.jvp(f, (y,), (u,))[1], (x,), (v,))[1]
    return f0, d1, d2, d12


def assert_parts(out, ref, rtol=RTOL):
    for got, want in zip(out if isinstance(out, (tuple, list)) else hd.parts(out), ref):
        assert np.shape(got) == np.shape(want)
        assert_close(got, want, rtol)


# --------------------------------------------------------------------------- published values

# Fike & Alonso (2011), test function and its exact derivatives at x = 1.5 (their Table 1).
FIKE_X, FIKE_F, FIKE_D1, FIKE_D2 = 1.5, 4.497780053946162, 4.053427893898621, 9.463073681596601


def test_fike_alonso_published_values_hyperdual_type():
    x = HyperDual.seed(FIKE_X, 1.0, 1.0)
    f = hd.exp(x) / hd.sqrt(hd.sin(x) ** 3 + hd.cos(x) ** 3)
    for got, want in zip(f.parts, (FIKE_F, FIKE_D1, FIKE_D1, FIKE_D2)):
        assert abs(float(got) - want) <= 1e-14 * abs(want)


def test_fike_alonso_published_values_via_lift():
    fun = lambda x: jnp.exp(x) / jnp.sqrt(jnp.sin(x) ** 3 + jnp.cos(x) ** 3)
    f = lift(fun)(HyperDual.seed(FIKE_X, 1.0, 1.0))
    for got, want in zip(f.parts, (FIKE_F, FIKE_D1, FIKE_D1, FIKE_D2)):
        assert abs(float(got) - want) <= 1e-14 * abs(want)


def test_radius_gradient_and_hessian_analytic():
    # Analytic: r = 5, ∇r = r̂ = (0.8, 0.6), ∇²r = (I − r̂r̂ᵀ)/r.
    radius = lambda p: jnp.sqrt(p[0] ** 2 + p[1] ** 2)
    f, g, H = jax.jit(lambda p: value_grad_hessian(radius, p))(jnp.array([4.0, 3.0]))
    assert_close(f, 5.0)
    assert_close(g, [0.8, 0.6])
    assert_close(H, [[0.072, -0.096], [-0.096, 0.128]])
    # Same with the HyperDual type directly, seeds e_x and e_y: mixed part = H_xy.
    x, y = HyperDual.seed(4.0, 1.0, 0.0), HyperDual.seed(3.0, 0.0, 1.0)
    r = hd.sqrt(x * x + y * y)
    assert_close(np.array(r.parts), [5.0, 0.8, 0.6, -0.096])


# --------------------------------------------------------------------------- operators/functions

J = types.SimpleNamespace(**{k: getattr(jnp, k) for k in hd.__all__ if hasattr(jnp, k)})
J.solve, J.reciprocal = jnp.linalg.solve, jnp.reciprocal

# Each case: z [8] (entries in (0.2, 0.9)) -> array, written once for both namespaces m = hd, J.
CASES = {
    "add": lambda z, m: z[:4] + z[4:],
    "sub_rsub_plain": lambda z, m: (1.5 - z) + (z - np.arange(8.0)) + (jnp.ones(8) - z),
    "radd_broadcast": lambda z, m: np.ones((2, 8)) + z,
    "mul_rmul": lambda z, m: z[:4] * z[4:] * 2.0 * jnp.arange(4.0),
    "div_rdiv": lambda z, m: z[:4] / z[4:] + 3.0 / z[:4] + z[4:] / 7.0,
    "pow_int_float_hd": lambda z, m: z[:4] ** 3 + z[:4] ** 2.5 + z[:4] ** z[4:] + z[4:] ** -2,
    "rpow": lambda z, m: 2.0 ** z + jnp.arange(1.0, 9.0) ** z,
    "neg_abs": lambda z, m: -m.abs(z - 0.5) + abs(z - 0.55),
    "matmul": lambda z, m: z.reshape(2, 4) @ z.reshape(4, 2),
    "matmul_plain": lambda z, m: (jnp.ones((3, 2)) @ z.reshape(2, 4)).sum() + z @ np.arange(8.0),
    "getitem": lambda z, m: m.stack([z[2], z[1:5].sum(), z[jnp.array([0, 3, 3])].sum(),
                                     z.reshape(2, 4)[:, 1].sum(), z.reshape(4, 2).T[1, 3]]),
    "reshape_sum_mean": lambda z, m: z.reshape(2, 2, 2).sum(axis=1) * z.reshape(2, 4).mean(),
    "sqrt_exp_log": lambda z, m: m.sqrt(z) * m.exp(z) + m.log(z),
    "trig": lambda z, m: m.sin(z) * m.cos(z) + m.tan(z) + m.tanh(z) + m.sinh(z) * m.cosh(z),
    "inverse_trig": lambda z, m: m.arcsin(z) + m.arccos(z) * m.arctan(z) + m.arctan2(z, z[::-1]),
    "power_reciprocal": lambda z, m: m.power(z, 1.7) + m.power(z, z[::-1]) + m.reciprocal(z),
    "log1p_expm1_square": lambda z, m: m.log1p(z) * m.expm1(z) + m.square(z),
    "max_min_where": lambda z, m: m.maximum(z, z[::-1] * 0.9) + m.minimum(z, 0.5)
    + m.where(z > 0.5, z * z, -z) + m.maximum(z, -jnp.inf),
    "stack_concat": lambda z, m: m.concatenate([z[:3] * z[3:6], m.stack([z, z * z]).reshape(-1),
                                                m.stack([z[:2], 1.0 - z[2:4]], axis=1)[0]]),
    "solve_both": lambda z, m: m.solve(z[:4].reshape(2, 2) + 3.0 * jnp.eye(2), z[4:6] * z[6:]),
    "solve_hd_matrix_plain_rhs": lambda z, m: m.solve(z[:4].reshape(2, 2) + jnp.eye(2),
                                                      jnp.array([1.0, -2.0])),
    "solve_plain_matrix_hd_rhs": lambda z, m: m.solve(jnp.array([[2.0, 1.0], [0.5, 3.0]]),
                                                      z[:4].reshape(2, 2)),
    "zeros_like": lambda z, m: z + m.zeros_like(z),
}


@pytest.fixture(scope="module")
def point():
    rng = np.random.default_rng(0)
    return tuple(jnp.asarray(a) for a in
                 (rng.uniform(0.2, 0.9, 8), rng.normal(size=8), rng.normal(size=8)))


@pytest.fixture(scope="module")
def case_results(point):
    # All cases in one jitted program: XLA compile time, not arithmetic, dominates here.
    @jax.jit
    def run(z, u, v):
        x = HyperDual.seed(z, u, v)
        return {name: (hd.parts(fn(x, hd)), hd.parts(lift(lambda w: fn(w, J))(x)),
                       reference_parts(lambda w: fn(w, J), z, u, v))
                for name, fn in CASES.items()}
    return run(*point)


@pytest.mark.parametrize("name", sorted(CASES))
def test_operators_and_functions_match_jax(name, case_results):
    direct, lifted, ref = case_results[name]
    assert_parts(direct, ref)
    # The same jnp code, lifted, gives the same numbers.
    assert_parts(lifted, ref)


# acosh needs a > 1; every other rule is evaluated on (0.2, 0.8).
UNARY_DOMAIN = {"acosh": (1.2, 2.0)}


@pytest.fixture(scope="module")
def unary_results():
    rng = np.random.default_rng(5)
    points = {name: jnp.asarray(rng.uniform(*UNARY_DOMAIN.get(name, (0.2, 0.8)), 5))
              for name in hd.UNARY_RULES}

    @jax.jit
    def run(points):
        out = {}
        for name, a in points.items():
            fn = getattr(jax.lax, name)
            x = HyperDual.seed(a, 1.0, 1.0)
            d1 = jax.vmap(jax.grad(fn))(a)
            d2 = jax.vmap(jax.grad(jax.grad(fn)))(a)
            out[name] = (hd.unary(name, x).parts, lift(fn)(x).parts, (fn(a), d1, d1, d2))
        return out
    return run(points)


@pytest.mark.parametrize("name", sorted(hd.UNARY_RULES))
def test_every_unary_rule_matches_jax_grad(name, unary_results):
    # f', f'' of each table entry against jax.grad and jax.grad∘jax.grad of the lax primitive.
    direct, lifted, ref = unary_results[name]
    assert_parts(direct, ref)
    assert_parts(lifted, ref)


def test_hyperdual_is_a_pytree_under_jit_and_vmap(point):
    z, u, v = point
    f = jax.jit(lambda x: hd.sin(x) * x)
    assert_parts(f(HyperDual.seed(z, u, v)),
                 reference_parts(lambda w: jnp.sin(w) * w, z, u, v))
    batch = jax.vmap(lambda x: (x @ x).re)(HyperDual(jnp.ones((3, 2))))
    assert_close(batch, [2.0, 2.0, 2.0])
    x = HyperDual.seed(z, u, v)
    assert x.shape == (8,) and x.ndim == 1 and x.dtype == jnp.float64 and x.T.shape == (8,)


# --------------------------------------------------------------------------- lift

def _inertia(q):
    # A(q): a 3-link-like SPD inertia with sin/cos coupling (any smooth SPD A will do).
    c2, s3 = jnp.cos(q[1]), jnp.sin(q[2])
    return jnp.array([[3.0 + 2.0 * c2, 1.0 + c2, 0.3 * s3],
                      [1.0 + c2, 2.0 + 0.2 * s3 ** 2, 0.1 * c2],
                      [0.3 * s3, 0.1 * c2, 1.0 + 0.1 * jnp.sin(q[0])]])


def _inertia_from_energy(q):
    # M(q) = ∂²T/∂q̇² with T = ½ q̇ᵀ A(q) q̇, as the robot models derive it.
    T = lambda q_, dq: 0.5 * dq @ _inertia(q_) @ dq
    return jax.hessian(T, argnums=1)(q, jnp.zeros(3))


@jax.custom_jvp
def _softplus(x):
    return jnp.log1p(jnp.exp(x))


_softplus.defjvp(lambda p, t: (_softplus(p[0]), t[0] * jax.nn.sigmoid(p[0])))


@jax.custom_vjp
def _twice_sin(x):
    return 2.0 * jnp.sin(x)


_twice_sin.defvjp(lambda x: (_twice_sin(x), x), lambda x, g: (2.0 * jnp.cos(x) * g,))

# Functions q [3] -> array, each exercising a primitive family inside lift.
LIFT_CASES = {
    "linalg_solve": lambda q: jnp.linalg.solve(_inertia(q), jnp.array([1.0, q[0], q[1] * q[2]])),
    "solve_triangular": lambda q: jax.scipy.linalg.solve_triangular(
        jnp.tril(_inertia(q)), q, lower=True)
    + jax.scipy.linalg.solve_triangular(jnp.triu(_inertia(q)), q, trans=1, unit_diagonal=True),
    "solve_triangular_plain_matrix": lambda q: jax.scipy.linalg.solve_triangular(
        jnp.eye(3) * 2.0, q ** 2, lower=False),
    "index_at_set_add": lambda q: q.at[1].set(q[0] * q[2]).at[jnp.array([0, 0])].add(q[1])
    * q[jnp.array([2, 1, 0])],
    "where_stack_concat": lambda q: jnp.concatenate(
        [jnp.where(q > 0.3, jnp.sin(q), q ** 3), jnp.stack([q[0] * q[1], jnp.exp(q[2])])]),
    "einsum_norm": lambda q: jnp.einsum("ij,jk,k->i", jnp.outer(jnp.sin(q), q),
                                        jnp.diag(q ** 2), q) * jnp.linalg.norm(q),
    "inner_jit": lambda q: jax.jit(lambda a, b: jnp.tanh(a) * b)(q, q[::-1]),
    "custom_jvp_vjp": lambda q: _softplus(q) * _twice_sin(q) + jax.nn.relu(q - 0.4),
    "hessian_inside": lambda q: _inertia_from_energy(q).ravel(),
    "jacfwd_inside": lambda q: jax.jacfwd(lambda p: jnp.sin(p) * p[0])(q).ravel(),
    "scan_fori": lambda q: jax.lax.fori_loop(0, 4, lambda i, c: c * jnp.cos(q) + i * q, q)
    + jax.lax.scan(lambda c, x: (c + x * c, c * x), 1.0, q)[1],
    # Carries that start plain and turn hyper-dual inside the body; branches of which
    # only one depends on q.
    "while_cond_promotion": lambda q: jax.lax.while_loop(
        lambda s: s[0] < 3, lambda s: (s[0] + 1, s[1] * q + 1.0), (0, jnp.ones(3)))[1]
    + jax.lax.fori_loop(0, 3, lambda i, c: c * q, jnp.ones(3))
    + jax.lax.cond(q[0] > 0, lambda a: a ** 2, lambda a: jnp.ones(3), q),
    "sort_max_clip_mod_cumsum": lambda q: jnp.sort(q * jnp.array([1.0, -2.0, 0.5]))
    + jnp.max(q ** 2) + jnp.clip(q, 0.25, 0.6) + jnp.mod(3.0 * q, 1.0) + jnp.cumsum(q)
    + jax.lax.clamp(0.3, q, 0.7) + jnp.min(jnp.outer(q, q), axis=0),
    "prod_cumprod_cummax": lambda q: jnp.prod(q) * jnp.cumprod(q[::-1]) + jax.lax.cummax(
        jnp.sin(4.0 * q)) + jnp.prod(jnp.outer(q, q + 1.0), axis=1),
    "misc_unary": lambda q: jnp.arctan2(q, q[::-1]) + jax.nn.sigmoid(q) + jnp.log1p(q)
    + jnp.expm1(q) + jax.lax.rsqrt(q) + jnp.cbrt(q) + jax.scipy.special.erf(q),
    "stop_gradient_sign": lambda q: q * jax.lax.stop_gradient(q) + jnp.sign(q) * q ** 2,
}
LIFT_REFERENCES = {"custom_jvp_vjp": lambda q: _softplus(q) * 2.0 * jnp.sin(q)
                   + jax.nn.relu(q - 0.4)}


@pytest.fixture(scope="module")
def q0():
    return jnp.asarray(np.random.default_rng(1).uniform(0.2, 0.8, 3))


@pytest.fixture(scope="module")
def lift_results(q0):
    rng = np.random.default_rng(4)
    u, v = jnp.asarray(rng.normal(size=3)), jnp.asarray(rng.normal(size=3))

    @jax.jit
    def run(q, u, v):
        # jax.jvp refuses custom_vjp functions, so that case has a plain twin as reference.
        return {name: (directional(f, q, u, v),
                       reference_parts(LIFT_REFERENCES.get(name, f), q, u, v))
                for name, f in LIFT_CASES.items()}
    return run(q0, u, v)


@pytest.mark.parametrize("name", sorted(LIFT_CASES))
def test_lift_matches_jax(name, lift_results):
    got, ref = lift_results[name]
    assert_parts(got, ref)


def test_lift_pytree_in_out_and_plain_leaves(point):
    z, u, v = point
    fun = lambda d, c: {"y": jnp.sin(d["a"]) * d["b"], "k": c * 2.0, "n": jnp.sum(d["b"])}
    out = lift(fun)({"a": HyperDual.seed(z, u, v), "b": z}, z)
    assert isinstance(out["y"], HyperDual)
    assert not isinstance(out["k"], HyperDual) and not isinstance(out["n"], HyperDual)
    assert_parts(out["y"], reference_parts(lambda w: jnp.sin(w) * z, z, u, v))
    assert_close(out["k"], 2.0 * z)


def test_lift_unsupported_primitive_names_it(q0):
    eig = lambda q: jnp.linalg.eigvalsh(_inertia(q))
    x = HyperDual.seed(q0, jnp.ones(3), jnp.ones(3))
    with pytest.raises(NotImplementedError, match="no rule for primitive 'eigh'"):
        jax.eval_shape(lift(eig), x)  # raised while tracing: nothing is compiled
    lu = lambda q: jax.scipy.linalg.lu_factor(_inertia(q))[0]  # of a hyper-dual matrix
    with pytest.raises(NotImplementedError, match="no rule for primitive 'lu'"):
        jax.eval_shape(lift(lu), x)


# --------------------------------------------------------------------------- derivative helpers

def _scalar(x):
    return jnp.sum(jnp.sin(x) * x[::-1]) + jnp.exp(x[0] * x[1]) / (1.0 + x @ x)


def _vector(x):
    # Robot-like: q̈ = M(q)⁻¹ (τ − g), M from jax.hessian of the kinetic energy.
    return jnp.linalg.solve(_inertia_from_energy(x[:3]), jnp.tanh(x[1:]) * x[0]) ** 2


def _central_fd(f, x, h=1e-4):
    """Gradient/Jacobian [.., n] and Hessian [.., n, n] by central differences, O(h²)."""
    n = x.shape[0]
    E = np.eye(n) * h
    pts = [x + E[i] for i in range(n)] + [x - E[i] for i in range(n)]
    pts += [x + s * E[i] + t * E[j] for i in range(n) for j in range(n)
            for s, t in ((1, 1), (1, -1), (-1, 1), (-1, -1))]
    y = np.asarray(jax.jit(jax.vmap(f))(jnp.stack(pts)))
    g = np.moveaxis((y[:n] - y[n:2 * n]) / (2 * h), 0, -1)
    q = y[2 * n:].reshape(n, n, 4, *y.shape[1:])
    H = (q[:, :, 0] - q[:, :, 1] - q[:, :, 2] + q[:, :, 3]) / (4 * h * h)
    return g, np.moveaxis(H, (0, 1), (-2, -1))


def test_value_grad_hessian_vs_jax_fd_jit_vmap():
    X = jnp.asarray(np.random.default_rng(2).uniform(0.2, 0.8, (5, 4)))
    f, g, H = jax.jit(jax.vmap(lambda x: value_grad_hessian(_scalar, x)))(X)
    assert f.shape == (5,) and g.shape == (5, 4) and H.shape == (5, 4, 4)
    ref = jax.jit(jax.vmap(lambda x: (_scalar(x), jax.grad(_scalar)(x),
                                      jax.hessian(_scalar)(x))))(X)
    for got, want in zip((f, g, H), ref):
        assert_close(got, want)
    g_fd, H_fd = _central_fd(_scalar, X[0])
    assert_close(g[0], g_fd, rtol=1e-7)
    assert_close(H[0], H_fd, rtol=1e-5)


def test_jacobian_hessian_vs_jax_fd_jit_vmap():
    X = jnp.asarray(np.random.default_rng(3).uniform(0.2, 0.8, (4, 4)))
    f, Jac, H = jax.jit(jax.vmap(lambda x: jacobian_hessian(_vector, x)))(X)
    assert f.shape == (4, 3) and Jac.shape == (4, 3, 4) and H.shape == (4, 3, 4, 4)
    ref = jax.jit(jax.vmap(lambda x: (_vector(x), jax.jacfwd(_vector)(x),
                                      jax.jacfwd(jax.jacfwd(_vector))(x))))(X)
    for got, want in zip((f, Jac, H), ref):
        assert_close(got, want)
    J_fd, H_fd = _central_fd(_vector, X[1])
    assert_close(Jac[1], J_fd, rtol=1e-7)
    assert_close(H[1], H_fd, rtol=1e-5)


def test_jacobian_hessian_on_given_pairs_vs_jax():
    """A function affine in x_2, x_3 (no x_2x_2, x_2x_3, x_3x_3 term): the pairs that leave
    those out give the same f, Jacobian and Hessian as jax.jacfwd, the left-out entries zero."""
    def affine_tail(x):
        return jnp.stack([jnp.sin(x[0]) * x[1] + x[0] ** 2 * x[2] + jnp.exp(x[1]) * x[3],
                          x[0] * x[1] * x[3] - 3.0 * x[2]])
    pairs = ([0, 0, 1, 0, 0, 1, 1], [0, 1, 1, 2, 3, 2, 3])
    x = jnp.asarray([0.3, -0.7, 1.1, 0.4])
    f, Jac, H = jax.jit(lambda x: jacobian_hessian(affine_tail, x, pairs=pairs))(x)
    assert_close(f, affine_tail(x))
    assert_close(Jac, jax.jacfwd(affine_tail)(x))
    assert_close(H, jax.jacfwd(jax.jacfwd(affine_tail))(x))
    with pytest.raises(ValueError, match="cover every index"):
        jacobian_hessian(affine_tail, x, pairs=([0, 1], [1, 2]))
    with pytest.raises(ValueError, match="0 ≤ I ≤ J"):
        jacobian_hessian(affine_tail, x, pairs=([1, 0, 2, 3], [0, 1, 2, 3]))


def test_directional_and_extra_args(point):
    z, u, v = point
    f = lambda x, w: jnp.sum(jnp.exp(x * w))
    got, ref = jax.jit(lambda z, u, v: (directional(f, z, u, v, z[::-1]),
                                        reference_parts(lambda x: f(x, z[::-1]), z, u, v)))(z, u, v)
    assert_parts(got, ref)
    with pytest.raises(ValueError, match="scalar"):
        value_grad_hessian(jnp.sin, z)
