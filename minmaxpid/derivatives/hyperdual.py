"""Hyper-dual numbers on JAX arrays: exact first and second derivatives.

Reference: J. A. Fike and J. J. Alonso, "The development of hyper-dual numbers for exact
second-derivative calculations", AIAA 2011-886 (49th AIAA Aerospace Sciences Meeting).

A hyper-dual number is ``x = a + b ε1 + c ε2 + d ε1ε2`` with ``ε1² = ε2² = 0``, ``ε1ε2 ≠ 0``.
Evaluating ``f`` at ``x0 + ε1 u + ε2 v`` (zero mixed part) gives (Fike & Alonso, eq. 12)

    f(x0) + ε1 ∇f·u + ε2 ∇f·v + ε1ε2 uᵀ ∇²f v,

exactly: no step size, no subtractive cancellation. The arithmetic used here:

* unary rule (eq. 9):  f(x) = f(a) + f'(a) b ε1 + f'(a) c ε2 + (f'(a) d + f''(a) b c) ε1ε2;
* product (eq. 5):     x·y = (a1a2, a1b2 + b1a2, a1c2 + c1a2, a1d2 + b1c2 + c1b2 + d1a2);
* binary rule (the two-variable Taylor expansion truncated by ε1² = ε2² = 0):
  f(x, y) has ε1ε2 part  fx d_x + fy d_y + fxx b_x c_x + fxy (b_x c_y + b_y c_x) + fyy b_y c_y.

:class:`HyperDual` is a JAX pytree of four float arrays of one shape, so it passes through
``jax.jit``, ``jax.vmap`` and ``lax.scan`` like any array tuple. Plain arrays and Python
scalars mix in on either side of every operator; they act as constants (zero ε parts).
"""

from __future__ import annotations

import numpy as np

from .._jax import jax, jnp
from .unary_rules import UNARY_RULES

lax = jax.lax


def _is_hd(x) -> bool:
    return isinstance(x, HyperDual)


def _as_float(x):
    x = jnp.asarray(x)
    if jnp.issubdtype(x.dtype, jnp.complexfloating):
        raise TypeError("HyperDual parts must be real, got a complex array")
    return x.astype(jnp.float64)


@jax.tree_util.register_pytree_node_class
class HyperDual:
    """``re + e1 ε1 + e2 ε2 + e12 ε1ε2`` elementwise over arrays (Fike & Alonso 2011).

    Attributes:
        re, e1, e2, e12: float64 arrays, all of one shape ``[...]`` (the number's shape).
    The constructor broadcasts the given parts to one shape; omitted ε parts are zero.
    """

    __slots__ = ("re", "e1", "e2", "e12")
    # Make numpy arrays and scalars on the left defer to our reflected operators.
    __array_ufunc__ = None
    __array_priority__ = 1000

    def __init__(self, re, e1=None, e2=None, e12=None):
        re = _as_float(re)
        parts = [re] + [jnp.zeros_like(re) if p is None else _as_float(p) for p in (e1, e2, e12)]
        shape = jnp.broadcast_shapes(*(p.shape for p in parts))
        self.re, self.e1, self.e2, self.e12 = (jnp.broadcast_to(p, shape) for p in parts)

    @classmethod
    def _raw(cls, re, e1, e2, e12):
        # No conversion: used by pytree unflattening (leaves may be tracers, specs or None)
        # and by internal code that already holds four arrays of one shape.
        self = object.__new__(cls)
        self.re, self.e1, self.e2, self.e12 = re, e1, e2, e12
        return self

    @classmethod
    def constant(cls, x) -> "HyperDual":
        """``x + 0 ε1 + 0 ε2 + 0 ε1ε2``; x: any shape."""
        return cls(x)

    @classmethod
    def seed(cls, x, u, v) -> "HyperDual":
        """``x + u ε1 + v ε2`` (zero mixed part): f of it carries ∇f·u, ∇f·v and uᵀ∇²f v.

        x, u, v: broadcastable to one shape ``[...]``.
        """
        return cls(x, u, v)

    def tree_flatten(self):
        return (self.re, self.e1, self.e2, self.e12), None

    @classmethod
    def tree_unflatten(cls, aux, children):
        return cls._raw(*children)

    @property
    def parts(self):
        """(re, e1, e2, e12)."""
        return (self.re, self.e1, self.e2, self.e12)

    def map(self, fn) -> "HyperDual":
        """Apply a linear array map ``fn`` to each of the four parts."""
        return HyperDual._raw(*(fn(p) for p in self.parts))

    shape = property(lambda self: self.re.shape)
    ndim = property(lambda self: self.re.ndim)
    dtype = property(lambda self: self.re.dtype)
    size = property(lambda self: self.re.size)
    T = property(lambda self: self.map(lambda p: p.T))

    def __len__(self):
        return len(self.re)

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    def __repr__(self):
        return f"HyperDual(re={self.re!r}, e1={self.e1!r}, e2={self.e2!r}, e12={self.e12!r})"

    def __getitem__(self, idx):
        idx = real(idx)
        return self.map(lambda p: p[idx])

    def reshape(self, *shape):
        return self.map(lambda p: p.reshape(*shape))

    def transpose(self, *axes):
        return self.map(lambda p: p.transpose(*axes))

    def sum(self, axis=None, keepdims=False):
        return self.map(lambda p: jnp.sum(p, axis=axis, keepdims=keepdims))

    def mean(self, axis=None, keepdims=False):
        return self.map(lambda p: jnp.mean(p, axis=axis, keepdims=keepdims))

    def __neg__(self):
        return self.map(jnp.negative)

    def __pos__(self):
        return self

    __add__ = lambda self, o: _combine(jnp.add, self, o)
    __radd__ = lambda self, o: _combine(jnp.add, o, self)
    __sub__ = lambda self, o: _combine(jnp.subtract, self, o)
    __rsub__ = lambda self, o: _combine(jnp.subtract, o, self)
    __mul__ = lambda self, o: bilinear(jnp.multiply, self, o)
    __rmul__ = lambda self, o: bilinear(jnp.multiply, o, self)
    __matmul__ = lambda self, o: bilinear(jnp.matmul, self, o)
    __rmatmul__ = lambda self, o: bilinear(jnp.matmul, o, self)
    __truediv__ = lambda self, o: divide(self, o)
    __rtruediv__ = lambda self, o: divide(o, self)
    __pow__ = lambda self, o: power(self, o)
    __rpow__ = lambda self, o: power(o, self)
    __abs__ = lambda self: abs(self)
    # Comparisons look at the real part only (the ε parts are infinitesimal); no __eq__,
    # so that HyperDual stays hashable by identity like other pytree nodes.
    __lt__ = lambda self, o: self.re < real(o)
    __le__ = lambda self, o: self.re <= real(o)
    __gt__ = lambda self, o: self.re > real(o)
    __ge__ = lambda self, o: self.re >= real(o)


def real(x):
    """The real part of a HyperDual, or ``x`` itself when plain."""
    return x.re if _is_hd(x) else x


def parts(x):
    """(re, e1, e2, e12) of ``x``; a plain array gets materialised zero ε parts."""
    if _is_hd(x):
        return x.parts
    x = jnp.asarray(x)
    z = jnp.zeros_like(x)
    return (x, z, z, z)


def _from_parts(re, e1, e2, e12):
    shape = jnp.broadcast_shapes(*(jnp.shape(p) for p in (re, e1, e2, e12)))
    dtype = jnp.result_type(re, e1, e2, e12)
    return HyperDual._raw(*(jnp.broadcast_to(jnp.asarray(p, dtype), shape)
                            for p in (re, e1, e2, e12)))


def _combine(op, x, y):
    """``op(x, y)`` for op = add or subtract (linear in both arguments)."""
    if _is_hd(x) and _is_hd(y):
        return HyperDual._raw(*map(op, x.parts, y.parts))
    if _is_hd(x):
        return _from_parts(op(x.re, y), x.e1, x.e2, x.e12)
    return _from_parts(op(x, y.re), op(0.0, y.e1), op(0.0, y.e2), op(0.0, y.e12))


def bilinear(op, x, y):
    """``op(x, y)`` for a bilinear array map ``op`` (multiply, matmul, dot_general, ...).

    Product rule (Fike & Alonso, eq. 5) with ``op`` in place of the scalar product:
    (op(a1,a2), op(a1,b2)+op(b1,a2), op(a1,c2)+op(c1,a2), op(a1,d2)+op(b1,c2)+op(c1,b2)+op(d1,a2)).
    A plain operand is a constant, so the map is then linear in the other one.
    """
    if not _is_hd(x):
        return _from_parts(*(op(x, q) for q in y.parts))
    if not _is_hd(y):
        return _from_parts(*(op(p, y) for p in x.parts))
    a1, b1, c1, d1 = x.parts
    a2, b2, c2, d2 = y.parts
    return _from_parts(op(a1, a2), op(a1, b2) + op(b1, a2), op(a1, c2) + op(c1, a2),
                       op(a1, d2) + op(b1, c2) + op(c1, b2) + op(d1, a2))


def chain(x, f, f1, f2):
    """Unary rule (Fike & Alonso, eq. 9) given f(a), f'(a), f''(a) arrays for x's real part a."""
    return _from_parts(f, f1 * x.e1, f1 * x.e2, f1 * x.e12 + f2 * x.e1 * x.e2)


def chain2(x, y, f, fx, fy, fxx, fxy, fyy):
    """Binary rule: g = f(x, y) from f and its partials at the real parts (see module doc).

    Partials with respect to a plain (constant) operand are never touched and may be None,
    so that e.g. log(x) in ∂(x^y)/∂y is not formed when only x is hyper-dual.
    """
    e1 = e2 = e12 = 0.0
    if _is_hd(x):
        e1, e2, e12 = fx * x.e1, fx * x.e2, fx * x.e12 + fxx * x.e1 * x.e2
    if _is_hd(y):
        e1, e2 = e1 + fy * y.e1, e2 + fy * y.e2
        e12 = e12 + fy * y.e12 + fyy * y.e1 * y.e2
    if _is_hd(x) and _is_hd(y):
        e12 = e12 + fxy * (x.e1 * y.e2 + y.e1 * x.e2)
    return _from_parts(f, e1, e2, e12)




def unary(name: str, x):
    """Apply the elementwise function named by its lax primitive ``name`` to ``x``."""
    if not _is_hd(x):
        return UNARY_RULES[name](jnp.asarray(x))[0]
    return chain(x, *UNARY_RULES[name](x.re))


def _unary_fn(prim_name, name):
    def fn(x):
        return unary(prim_name, x)
    fn.__name__ = fn.__qualname__ = name
    fn.__doc__ = (f"{name}(x) elementwise for a HyperDual or plain array x [...] "
                  "(unary rule, Fike & Alonso eq. 9).")
    return fn


sqrt = _unary_fn("sqrt", "sqrt")
exp = _unary_fn("exp", "exp")
log = _unary_fn("log", "log")
log1p = _unary_fn("log1p", "log1p")
expm1 = _unary_fn("expm1", "expm1")
sin = _unary_fn("sin", "sin")
cos = _unary_fn("cos", "cos")
tan = _unary_fn("tan", "tan")
tanh = _unary_fn("tanh", "tanh")
sinh = _unary_fn("sinh", "sinh")
cosh = _unary_fn("cosh", "cosh")
arcsin = _unary_fn("asin", "arcsin")
arccos = _unary_fn("acos", "arccos")
arctan = _unary_fn("atan", "arctan")
square = _unary_fn("square", "square")
abs = _unary_fn("abs", "abs")  # noqa: A001  (mirrors jnp.abs; the builtin is not used below)


def reciprocal(x):
    """1/x elementwise: f' = -1/a², f'' = 2/a³ (unary rule, eq. 9)."""
    if not _is_hd(x):
        return 1.0 / jnp.asarray(x)
    r = 1.0 / x.re
    return chain(x, r, -r * r, 2.0 * r * r * r)


def divide(x, y):
    """x / y elementwise, either or both HyperDual (binary rule; exact real part)."""
    if not _is_hd(y):
        return _from_parts(*(p / y for p in x.parts))
    r = 1.0 / y.re
    f = real(x) / y.re
    return chain2(x, y, f, r, -f * r, 0.0, -r * r, 2.0 * f * r * r)


def power(x, p):
    """x**p elementwise; x and/or p HyperDual, broadcastable.

    A Python-int exponent uses integer powers (negative bases allowed, no log); a real
    exponent uses f' = p a^(p-1), f'' = p(p-1) a^(p-2); a hyper-dual exponent adds
    ∂/∂p = a^p ln a, ∂²/∂p² = a^p ln² a, ∂²/∂a∂p = a^(p-1)(1 + p ln a), with ln a taken as 0
    at a = 0 (JAX's convention for ∂(0^p)/∂p).
    """
    if isinstance(p, (int, np.integer)) and not isinstance(p, bool) and _is_hd(x):
        p = int(p)
        a = x.re
        d1 = p * lax.integer_pow(a, p - 1) if p != 1 else jnp.ones_like(a)
        d2 = p * (p - 1) * lax.integer_pow(a, p - 2) if p not in (0, 1) else jnp.zeros_like(a)
        return chain(x, lax.integer_pow(a, p), d1, d2)
    if not (_is_hd(x) or _is_hd(p)):
        return jnp.power(x, p)
    a, q = real(x), real(p)
    f = jnp.power(a, q)
    fx = fxx = fy = fyy = fxy = None
    if _is_hd(x):
        fx, fxx = q * jnp.power(a, q - 1), q * (q - 1) * jnp.power(a, q - 2)
    if _is_hd(p):
        ln = jnp.log(jnp.where(a == 0, 1.0, a))
        fy, fyy = f * ln, f * ln * ln
        if _is_hd(x):
            fxy = jnp.power(a, q - 1) * (1.0 + q * ln)
    return chain2(x, p, f, fx, fy, fxx, fxy, fyy)


def arctan2(y, x):
    """atan2(y, x) elementwise (numpy argument order); r² = x² + y²,
    ∂/∂y = x/r², ∂/∂x = -y/r², ∂²/∂y² = -2xy/r⁴, ∂²/∂x² = 2xy/r⁴, ∂²/∂y∂x = (y² - x²)/r⁴."""
    if not (_is_hd(y) or _is_hd(x)):
        return jnp.arctan2(y, x)
    b, a = real(y), real(x)
    r2 = a * a + b * b
    q = 1.0 / (r2 * r2)
    return chain2(y, x, jnp.arctan2(b, a), a / r2, -b / r2, -2.0 * a * b * q,
                  (b * b - a * a) * q, 2.0 * a * b * q)


def _extremum(x, y, x_wins):
    """x where x_wins(a, b) else y, by real parts a, b; at ties the ε parts are averaged,
    as in JAX's own derivative of max/min."""
    a, b = real(x), real(y)
    win, tie = x_wins(a, b), a == b
    re = jnp.where(win | tie, a, b)
    eps = (jnp.where(tie, 0.5 * (p + q), jnp.where(win, p, q))
           for p, q in zip(parts(x)[1:], parts(y)[1:]))
    return _from_parts(re, *eps)


def maximum(x, y):
    """max(x, y) elementwise by real parts (ties: averaged ε parts)."""
    return _extremum(x, y, jnp.greater)


def minimum(x, y):
    """min(x, y) elementwise by real parts (ties: averaged ε parts)."""
    return _extremum(x, y, jnp.less)


def where(cond, x, y):
    """Elementwise select; ``cond`` is boolean (a HyperDual predicate uses its real part)."""
    cond = real(cond)
    if not (_is_hd(x) or _is_hd(y)):
        return jnp.where(cond, x, y)
    return _from_parts(*(jnp.where(cond, p, q) for p, q in zip(parts(x), parts(y))))


def stack(xs, axis=0):
    """jnp.stack of a sequence of HyperDual/plain arrays of one shape."""
    cols = list(zip(*(parts(x) for x in xs)))
    return HyperDual._raw(*(jnp.stack(c, axis=axis) for c in cols))


def concatenate(xs, axis=0):
    """jnp.concatenate of a sequence of HyperDual/plain arrays."""
    cols = list(zip(*(parts(x) for x in xs)))
    return HyperDual._raw(*(jnp.concatenate(c, axis=axis) for c in cols))


def zeros_like(x):
    """A HyperDual of zeros with x's shape."""
    z = jnp.zeros(jnp.shape(real(x)), jnp.float64)
    return HyperDual._raw(z, z, z, z)


# The linear algebra lives beside, in hyperdual_linalg.py, and this namespace carries it (as jnp
# carries linalg.solve); it needs the class above, hence the import here.
from .hyperdual_linalg import linear_solve, solve  # noqa: E402


__all__ = [
    "HyperDual", "real", "parts", "bilinear", "chain", "chain2", "unary", "UNARY_RULES",
    "sqrt", "exp", "log", "log1p", "expm1", "sin", "cos", "tan", "tanh", "sinh", "cosh",
    "arcsin", "arccos", "arctan", "arctan2", "square", "abs", "reciprocal", "divide", "power",
    "maximum", "minimum", "where", "stack", "concatenate", "zeros_like", "linear_solve", "solve",
]
