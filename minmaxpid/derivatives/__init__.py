"""Exact first and second derivatives with hyper-dual numbers (Fike & Alonso, AIAA 2011-886).

* :class:`HyperDual` and the module :mod:`.hyperdual` (``hd``): the number type and its
  elementwise functions, ``solve``, ``stack``, ``where``...;
* :func:`lift`: evaluate any jax.numpy/jax.lax function on hyper-dual inputs;
* :func:`value_grad_hessian`, :func:`jacobian_hessian`, :func:`directional`: exact
  derivatives from hyper-dual direction pairs, jit- and vmap-friendly.

Importing this package has no side effect beyond enabling JAX float64.
"""

from . import hyperdual
from . import hyperdual as hd
from .directions import directional, jacobian_hessian, value_grad_hessian
from .hyperdual import HyperDual
from .lift import SUPPORTED_PRIMITIVES, lift

__all__ = ["HyperDual", "hd", "hyperdual", "lift", "SUPPORTED_PRIMITIVES",
           "value_grad_hessian", "jacobian_hessian", "directional"]
