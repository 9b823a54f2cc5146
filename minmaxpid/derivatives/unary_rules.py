"""The elementwise derivative rules of the hyper-dual arithmetic: (f, f′, f″) per primitive.

    UNARY_RULES[name](a) -> (f(a), f'(a), f''(a))

``name`` is the lax primitive's name (``"sin"``, ``"asin"``, ``"erf_inv"``, …) and ``a`` a real
array; the three results have a's shape. :func:`.hyperdual.unary` and :mod:`.lift` feed them to
the unary rule f(a + b ε1 + c ε2 + d ε1ε2) = f(a) + f′(a) b ε1 + f′(a) c ε2 + (f′(a) d + f″(a) b c)
ε1ε2 (Fike & Alonso, AIAA 2011-886, eq. 9). Derivatives are in closed form, written where it is
cheaper as functions of the value v = f(a) (tan, tanh, exp, sqrt, …); tests/test_hyperdual.py
checks every entry against ``jax.grad`` of ``jax.grad``.
"""

from __future__ import annotations

import math

from .._jax import jax, jnp

lax = jax.lax

__all__ = ["UNARY_RULES"]


def _unary_table():
    """lax primitive name -> a -> (f(a), f'(a), f''(a)) for a real array a."""
    sp = jax.scipy.special
    ln2, c_erf, c_inv = math.log(2.0), 2.0 / math.sqrt(math.pi), 0.5 * math.sqrt(math.pi)

    def of(fn, d1, d2):  # derivatives as functions of a
        return lambda a: (fn(a), d1(a), d2(a))

    def of_value(fn, d1, d2):  # derivatives as functions of the value v = f(a) (and a)
        return lambda a: (lambda v: (v, d1(v, a), d2(v, a)))(fn(a))

    def inv_root(fn, c0, s, k):
        # asin, acos, asinh, acosh: f' = k r with r = (c0 + s a²)^(-1/2), so f'' = -k s a r³.
        def rule(a):
            r = lax.rsqrt(c0 + s * a * a)
            return fn(a), k * r, -k * s * a * r ** 3
        return rule

    return {
        "sin": of(jnp.sin, jnp.cos, lambda a: -jnp.sin(a)),
        "cos": of(jnp.cos, lambda a: -jnp.sin(a), lambda a: -jnp.cos(a)),
        "tan": of_value(jnp.tan, lambda t, a: 1 + t * t, lambda t, a: 2 * t * (1 + t * t)),
        "tanh": of_value(jnp.tanh, lambda t, a: 1 - t * t, lambda t, a: -2 * t * (1 - t * t)),
        "exp": of_value(jnp.exp, lambda v, a: v, lambda v, a: v),
        "exp2": of_value(jnp.exp2, lambda v, a: ln2 * v, lambda v, a: ln2 * ln2 * v),
        "expm1": of_value(jnp.expm1, lambda v, a: v + 1, lambda v, a: v + 1),
        "log": of(jnp.log, lambda a: 1 / a, lambda a: -1 / (a * a)),
        "log1p": of(jnp.log1p, lambda a: 1 / (1 + a), lambda a: -1 / (1 + a) ** 2),
        "sqrt": of_value(jnp.sqrt, lambda v, a: 0.5 / v, lambda v, a: -0.25 / (v * a)),
        "rsqrt": of_value(lax.rsqrt, lambda v, a: -0.5 * v / a, lambda v, a: 0.75 * v / (a * a)),
        "cbrt": of_value(jnp.cbrt, lambda v, a: v / (3 * a), lambda v, a: -2 * v / (9 * a * a)),
        "square": of(jnp.square, lambda a: 2 * a, lambda a: jnp.full_like(a, 2.0)),
        "abs": of(jnp.abs, jnp.sign, jnp.zeros_like),
        "logistic": of_value(jax.nn.sigmoid, lambda s, a: s * (1 - s),
                             lambda s, a: s * (1 - s) * (1 - 2 * s)),
        "sinh": of(jnp.sinh, jnp.cosh, jnp.sinh),
        "cosh": of(jnp.cosh, jnp.sinh, jnp.cosh),
        "atan": of(jnp.arctan, lambda a: 1 / (1 + a * a), lambda a: -2 * a / (1 + a * a) ** 2),
        "atanh": of(jnp.arctanh, lambda a: 1 / (1 - a * a), lambda a: 2 * a / (1 - a * a) ** 2),
        "erf": of(sp.erf, lambda a: c_erf * jnp.exp(-a * a),
                  lambda a: -2 * a * c_erf * jnp.exp(-a * a)),
        "erfc": of(sp.erfc, lambda a: -c_erf * jnp.exp(-a * a),
                   lambda a: 2 * a * c_erf * jnp.exp(-a * a)),
        # y = erfinv(a): y' = (√π/2) e^{y²}, y'' = 2 y y'².
        "erf_inv": of_value(sp.erfinv, lambda y, a: c_inv * jnp.exp(y * y),
                            lambda y, a: 2 * y * (c_inv * jnp.exp(y * y)) ** 2),
        "lgamma": of(sp.gammaln, sp.digamma, lambda a: sp.polygamma(1, a)),
        "digamma": of(sp.digamma, lambda a: sp.polygamma(1, a), lambda a: sp.polygamma(2, a)),
        "asin": inv_root(jnp.arcsin, 1, -1, 1),
        "acos": inv_root(jnp.arccos, 1, -1, -1),
        "asinh": inv_root(jnp.arcsinh, 1, 1, 1),
        "acosh": inv_root(jnp.arccosh, -1, 1, 1),
    }


UNARY_RULES = _unary_table()
"""lax primitive name -> (a -> (f(a), f'(a), f''(a))); shared by :mod:`.hyperdual` and :mod:`.lift`."""
