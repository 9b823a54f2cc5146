"""Evaluate any ``jax.numpy``/``jax.lax`` function on hyper-dual inputs (a jaxpr interpreter).

``lift(fun)`` traces ``fun`` on the real parts of its arguments with ``jax.make_jaxpr`` and
walks the equations. A variable is either a plain array (it does not depend on any
hyper-dual input: its primitive is bound as usual, at no extra cost) or a
:class:`~minmaxpid.derivatives.hyperdual.HyperDual`. Rules emit ordinary JAX operations, so a
lifted function jits, vmaps and nests like any JAX function. Arithmetic follows Fike &
Alonso, "The development of hyper-dual numbers for exact second-derivative calculations",
AIAA 2011-886. Autodiff inside ``fun`` (``jax.jacfwd``, ``jax.hessian``) has already
happened at trace time, so a jaxpr holds only primitives and such functions lift too.

Rules, one per primitive family (see ``_RULES``):

* linear/structural: the primitive applied to each of the four parts; non-float operands
  (indices, predicates) go unchanged to every part, plain float operands are zero in the
  ε parts;
* bilinear (mul, dot_general, conv_general_dilated): the product rule with the primitive's
  own parameters;
* elementwise nonlinear: the unary rule with (f, f', f'') from ``hyperdual.UNARY_RULES``, or
  the binary rule (div, pow, atan2, rem); max/min/clamp/sort/reduce_max/cummax select by
  real part; reduce_prod and cumprod chain the product rule;
* zero-derivative (sign, floor, ceil, round, stop_gradient, nextafter) and every primitive
  with only integer/boolean outputs: evaluated on the real parts, plain output;
* higher-order: jit/closed_call/checkpoint and custom_jvp_call/custom_vjp_call recurse into
  the inner (primal) jaxpr; custom_linear_solve and triangular_solve reuse the real solver
  (``hyperdual.linear_solve``); scan, while and cond run as lax.scan/while_loop/switch with
  the hyper-dual parts inside the carry.

Any other primitive meeting a hyper-dual operand raises ``NotImplementedError`` naming it;
ε parts are never dropped silently.
"""

from __future__ import annotations

import contextlib
import functools

from .._jax import jax, jnp
# jaxpr node types (Literal, DropVar, ClosedJaxpr) live in a submodule that jax does not
# import eagerly; imported after .._jax so float64 is already on.
from jax.extend import core as _core  # noqa: E402
from . import hyperdual as hd
from .hyperdual import HyperDual

lax = jax.lax
_is_hd = lambda x: isinstance(x, HyperDual)
_tree_is_hd = dict(is_leaf=_is_hd)


def _is_float(x) -> bool:
    dtype = getattr(x, "dtype", None)  # arrays, avals, numpy scalars; tokens have none
    if dtype is None:
        return isinstance(x, (float, complex))
    return jnp.issubdtype(dtype, jnp.inexact)


def _const_hd(x):
    z = jnp.zeros_like(x)
    return HyperDual._raw(x, z, z, z)


def _bind(prim, params, args):
    """Bind ``prim`` like ``jax.core.eval_jaxpr`` does (handles higher-order primitives)."""
    bind_params = prim.get_bind_params(params)
    if isinstance(bind_params, tuple):  # jax < 0.8 returned (subfuns, params)
        subfuns, bind_params = bind_params
        return prim.bind(*subfuns, *args, **bind_params)
    return prim.bind(*args, **bind_params)


def _as_list(prim, out):
    return list(out) if prim.multiple_results else [out]


# ----------------------------------------------------------------------------- interpreter

def eval_jaxpr(jaxpr, consts, args):
    """Evaluate a (closed or open) jaxpr on leaves that may be HyperDual; list of outputs."""
    if isinstance(jaxpr, _core.ClosedJaxpr):
        jaxpr, consts = jaxpr.jaxpr, list(jaxpr.consts) + list(consts)
    env = {}
    read = lambda v: v.val if isinstance(v, _core.Literal) else env[v]
    for v, x in zip(jaxpr.constvars, consts):
        env[v] = x
    for v, x in zip(jaxpr.invars, args):
        env[v] = x
    for eqn in jaxpr.eqns:
        invals = [read(v) for v in eqn.invars]
        ctx = getattr(getattr(eqn, "ctx", None), "manager", None)
        with ctx if ctx is not None else contextlib.nullcontext():
            outs = _eval_eqn(eqn, invals)
        for v, x in zip(eqn.outvars, outs):
            if not isinstance(v, _core.DropVar):
                env[v] = x
    return [read(v) for v in jaxpr.outvars]


def _eval_eqn(eqn, invals):
    prim, params = eqn.primitive, eqn.params
    if not any(map(_is_hd, invals)):
        return _as_list(prim, _bind(prim, params, invals))
    if all(not _is_float(v.aval) for v in eqn.outvars) or prim.name in _ZERO_DERIVATIVE:
        # Integer/boolean results, and piecewise-constant ones, carry no derivative.
        return _as_list(prim, _bind(prim, params, [hd.real(x) for x in invals]))
    rule = _RULES.get(prim.name)
    if rule is None:
        raise NotImplementedError(f"hyper-dual lifting has no rule for primitive {prim.name!r}")
    return rule(prim, params, invals)


def _closed_fun(jaxpr, consts=()):
    """jaxpr -> Python function of its invars (hyper-dual aware)."""
    return lambda *args: eval_jaxpr(jaxpr, consts, args)


# ----------------------------------------------------------------------------- rule families

def _linear(prim, params, invals):
    def part(x, k):
        if _is_hd(x):
            return x.parts[k]
        return x if k == 0 or not _is_float(x) else jnp.zeros_like(x)
    outs = [_as_list(prim, prim.bind(*(part(x, k) for x in invals), **params))
            for k in range(4)]
    return [HyperDual._raw(*p) for p in zip(*outs)]


def _bilinear(prim, params, invals):
    x, y = invals
    return [hd.bilinear(lambda a, b: prim.bind(a, b, **params), x, y)]


def _elementwise(fn):
    """Rule from a HyperDual-aware function of the operands (params unused)."""
    return lambda prim, params, invals: [fn(*invals)]


def _unary(name):
    return _elementwise(lambda x: hd.chain(x, *hd.UNARY_RULES[name](x.re)))


def _integer_pow(prim, params, invals):
    return [hd.power(invals[0], int(params["y"]))]


def _rem(prim, params, invals):
    # rem(x, y) = x − y·trunc(x/y), trunc piecewise constant.
    x, y = invals
    a, b = hd.real(x), hd.real(y)
    q = jnp.trunc(a / b)
    r = prim.bind(a, b, **params)
    e = [px - q * py for px, py in zip(hd.parts(x)[1:], hd.parts(y)[1:])]
    return [hd._from_parts(r, *e)]


def _clamp(prim, params, invals):
    lo, x, hi = invals
    xr = hd.real(x)
    return [hd.where(xr <= hd.real(lo), lo, hd.where(xr >= hd.real(hi), hi, x))]


def _reduce_extremum(prim, params, invals):
    # Ties share the derivative equally, as in JAX's own rule for reduce_max/min.
    (x,) = invals
    axes = tuple(params["axes"])
    m = prim.bind(x.re, **params)
    mask = (x.re == jnp.expand_dims(m, axes)).astype(x.re.dtype)
    w = mask / jnp.sum(mask, axis=axes, keepdims=True)
    return [HyperDual._raw(m, *(jnp.sum(w * p, axis=axes) for p in x.parts[1:]))]


def _reduce_prod(prim, params, invals):
    # Product over the reduced axes by pairwise halving, each step the HD product rule.
    (x,) = invals
    axes = tuple(params["axes"])
    keep = [d for d in range(x.ndim) if d not in axes]
    y = x.transpose(*keep, *axes).reshape(*(x.shape[d] for d in keep), -1)
    if y.shape[-1] == 0:
        return [_const_hd(jnp.ones(y.shape[:-1], x.dtype))]
    while y.shape[-1] > 1:
        if y.shape[-1] % 2:
            y = hd.concatenate([y, jnp.ones((*y.shape[:-1], 1), x.dtype)], axis=-1)
        half = y.shape[-1] // 2
        y = y[..., :half] * y[..., half:]
    return [y[..., 0]]


def _cumulative(op):
    """cumprod / cummax / cummin: a parallel prefix scan of the (associative) HD ``op``."""
    def rule(prim, params, invals):
        return [lax.associative_scan(op, invals[0], reverse=params["reverse"],
                                     axis=params["axis"])]
    return rule


def _sort(prim, params, invals):
    # Sort the real parts with an iota alongside, then gather every ε part by that order.
    dim = params["dimension"]
    reals = [hd.real(x) for x in invals]
    iota = lax.broadcasted_iota(jnp.int32, jnp.shape(reals[0]), dim)
    outs = prim.bind(*reals, iota, **params)
    perm = outs[-1]
    take = lambda p: jnp.take_along_axis(p, perm, axis=dim)
    return [HyperDual._raw(o, *map(take, x.parts[1:])) if _is_hd(x) else o
            for x, o in zip(invals, outs[:-1])]


def _call(prim, params, invals):
    """jit / closed_call / checkpoint / custom_jvp_call / custom_vjp_call: recurse into the
    (primal) jaxpr, so custom derivative rules give way to the primal's own derivatives."""
    key = next(k for k in ("jaxpr", "call_jaxpr", "fun_jaxpr") if k in params)
    return eval_jaxpr(params[key], [], invals)


def _custom_linear_solve(prim, params, invals):
    # A x = b with A given by the matvec jaxpr and A.re⁻¹ by the solve jaxpr (whose consts
    # come from the real, stop-gradient matrix; their real parts are used regardless).
    lengths, jaxprs = params["const_lengths"], params["jaxprs"]
    n_mv, n_vm, n_s = lengths.matvec, lengths.vecmat, lengths.solve
    ncon = sum(lengths)
    mv_consts = invals[:n_mv]
    s_consts = [hd.real(c) for c in invals[n_mv + n_vm:n_mv + n_vm + n_s]]
    b = invals[ncon:]
    nb = len(b)
    solve_all = lambda rs: eval_jaxpr(jaxprs.solve, [], [*s_consts, *rs])
    matvec = None
    if any(map(_is_hd, mv_consts)):
        matvec = lambda xs: eval_jaxpr(jaxprs.matvec, [], [*mv_consts, *xs])
    x = hd.linear_solve(lambda rs: solve_all(rs)[:nb], matvec, b)
    aux = solve_all([hd.real(v) for v in b])[nb:] if len(jaxprs.solve.out_avals) > nb else []
    return x + aux


def _triangular_solve(prim, params, invals):
    a, b = invals
    solve_real = lambda rs: [prim.bind(hd.real(a), rs[0], **params)]
    if not _is_hd(a):
        return hd.linear_solve(solve_real, None, [b])
    n = a.shape[-1]
    eye = jnp.eye(n, dtype=a.dtype)
    tri = jnp.tril if params["lower"] else jnp.triu
    mask = tri(jnp.ones((n, n), a.dtype)) - (eye if params["unit_diagonal"] else 0.0)
    t = a * mask + (eye if params["unit_diagonal"] else 0.0)
    if params["transpose_a"]:
        t = t.map(lambda p: jnp.swapaxes(p, -1, -2))
    if params["left_side"]:
        matvec = lambda xs: [t @ xs[0]]
    else:
        matvec = lambda xs: [xs[0] @ t]
    return hd.linear_solve(solve_real, matvec, [b])


# ----------------------------------------------------------------------------- control flow

def _promote(xs, flags):
    return [_const_hd(x) if f and not _is_hd(x) else x for x, f in zip(xs, flags)]


def _carry_flags(step, carry, *extra):
    """Which carry entries must be HyperDual: grow from the inputs' until step(carry) keeps
    the pattern (a plain carry turns hyper-dual when the body mixes in a hyper-dual value)."""
    flags = [_is_hd(c) for c in carry]
    while True:
        out = jax.eval_shape(lambda c, *e: step(_promote(c, flags), *e)[0], carry, *extra)
        new = [f or _is_hd(o) for f, o in zip(flags, out)]
        if new == flags:
            return flags
        flags = new


def _scan(prim, params, invals):
    nc, ncar = params["num_consts"], params["num_carry"]
    consts, init, xs = invals[:nc], invals[nc:nc + ncar], invals[nc + ncar:]

    def step(carry, x):
        out = eval_jaxpr(params["jaxpr"], [], [*consts, *carry, *x])
        return out[:ncar], out[ncar:]

    x_spec = jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape[1:], a.dtype), xs)
    flags = _carry_flags(step, init, x_spec)

    def body(carry, x):
        c, y = step(carry, x)
        return _promote(c, flags), y

    carry, ys = lax.scan(body, _promote(init, flags), xs, length=params["length"],
                         reverse=params["reverse"], unroll=params["unroll"])
    return [*carry, *ys]


def _while(prim, params, invals):
    cn, bn = params["cond_nconsts"], params["body_nconsts"]
    cconsts, bconsts, init = invals[:cn], invals[cn:cn + bn], invals[cn + bn:]
    step = lambda carry: (eval_jaxpr(params["body_jaxpr"], [], [*bconsts, *carry]),)
    flags = _carry_flags(step, init)
    cond = lambda carry: hd.real(eval_jaxpr(params["cond_jaxpr"], [], [*cconsts, *carry])[0])
    body = lambda carry: _promote(step(carry)[0], flags)
    return list(lax.while_loop(cond, body, _promote(init, flags)))


def _cond(prim, params, invals):
    index, ops = invals[0], invals[1:]
    branches = [_closed_fun(br) for br in params["branches"]]
    shapes = [jax.eval_shape(br, *ops) for br in branches]
    flags = [any(_is_hd(s[i]) for s in shapes) for i in range(len(shapes[0]))]
    fns = [functools.partial(lambda br, *o: _promote(br(*o), flags), br) for br in branches]
    return list(lax.switch(hd.real(index), fns, *ops))


# ----------------------------------------------------------------------------- rule table

_LINEAR = (
    "neg add sub add_any reshape broadcast_in_dim squeeze expand_dims transpose slice "
    "dynamic_slice dynamic_update_slice gather scatter scatter-add scatter_add scatter-sub "
    "concatenate pad reduce_sum select_n copy copy_p convert_element_type rev cumsum "
    "reduce_precision split stack unstack tile device_put optimization_barrier "
    "sharding_constraint reduce_window_sum psum"
).split()
_ZERO_DERIVATIVE = frozenset("sign floor ceil round stop_gradient nextafter is_finite".split())

_RULES = {name: _linear for name in _LINEAR}
_RULES.update({name: _unary(name) for name in hd.UNARY_RULES})
_RULES.update({name: _bilinear for name in ("mul", "dot_general", "conv_general_dilated")})
_RULES.update({name: _call for name in ("jit", "pjit", "checkpoint", "remat", "closed_call",
                                         "core_call", "custom_jvp_call", "custom_vjp_call",
                                         "custom_vjp_call_jaxpr")})
_RULES.update({
    "div": _elementwise(hd.divide),
    "pow": _elementwise(hd.power),
    "atan2": _elementwise(hd.arctan2),
    "max": _elementwise(hd.maximum),
    "min": _elementwise(hd.minimum),
    "integer_pow": _integer_pow,
    "rem": _rem,
    "clamp": _clamp,
    "reduce_max": _reduce_extremum,
    "reduce_min": _reduce_extremum,
    "reduce_prod": _reduce_prod,
    "cumprod": _cumulative(lambda a, b: a * b),
    "cummax": _cumulative(hd.maximum),
    "cummin": _cumulative(hd.minimum),
    "sort": _sort,
    "custom_linear_solve": _custom_linear_solve,
    "triangular_solve": _triangular_solve,
    "scan": _scan,
    "while": _while,
    "cond": _cond,
})

SUPPORTED_PRIMITIVES = frozenset(_RULES) | _ZERO_DERIVATIVE
"""Primitives that may meet a hyper-dual operand (plus any with only int/bool outputs)."""


# ----------------------------------------------------------------------------- public entry

def lift(fun):
    """Hyper-dual version of ``fun``, a function written with jax.numpy / jax.lax.

    ``lift(fun)(*args, **kwargs)`` takes ``fun``'s pytree arguments where any array leaf may
    be a :class:`HyperDual` (shape = the array's shape) and returns ``fun``'s output pytree.
    An output leaf that depends on a hyper-dual input is a HyperDual; one that does not is
    the plain array ``fun`` would return. Leaves must be arrays or scalars (use
    ``functools.partial`` or a closure for static values); values closed over by ``fun``
    must be plain arrays. Usable under ``jax.jit``/``jax.vmap``; ``fun`` is re-traced per call.

    ``custom_jvp``/``custom_vjp`` functions are differentiated through their primal code, not
    their custom rules: exact wherever the primal is smooth, but a rule that exists to patch
    a removable singularity (e.g. sinc at 0) or a numerically unstable primal is bypassed.
    """
    @functools.wraps(fun)
    def lifted(*args, **kwargs):
        leaves, in_tree = jax.tree.flatten((args, kwargs), **_tree_is_hd)
        specs = [jax.ShapeDtypeStruct(jnp.shape(hd.real(x)), jnp.result_type(hd.real(x)))
                 for x in leaves]
        out_tree = []

        def flat_fun(*reals):
            a, kw = jax.tree.unflatten(in_tree, reals)
            out_leaves, tree = jax.tree.flatten(fun(*a, **kw))
            out_tree.append(tree)
            return out_leaves

        closed = jax.make_jaxpr(flat_fun)(*specs)
        outs = eval_jaxpr(closed.jaxpr, closed.consts, leaves)
        return jax.tree.unflatten(out_tree[0], outs)

    return lifted


__all__ = ["lift", "eval_jaxpr", "SUPPORTED_PRIMITIVES"]
