"""Exact gradients, Jacobians and Hessians from hyper-dual direction pairs.

For a pair of unit directions (e_i, e_j), one hyper-dual evaluation of f at
x + ε1 e_i + ε2 e_j gives (Fike & Alonso, AIAA 2011-886, eq. 12)

    f(x),  ∂f/∂x_i (ε1 part),  ∂f/∂x_j (ε2 part),  ∂²f/∂x_i∂x_j (ε1ε2 part).

The n(n+1)/2 pairs i ≤ j are evaluated at once with ``jax.vmap`` and the Hessian is filled
symmetrically. The real part of every intermediate depends only on x, which vmap leaves
unbatched, so the nominal value is computed once, not once per pair. Everything here is a
pure function of arrays: it jits, and vmaps over many points x (e.g. all time stages at once).
Memory: the batched evaluation holds pairs × (intermediate sizes of ``fun``); outputs are
pairs × m before being gathered into [m, n, n].
"""

from __future__ import annotations

import numpy as np

from .._jax import jax, jnp
from .hyperdual import HyperDual, parts
from .lift import lift


def _pair_parts(fun, x, args, pairs=None):
    """Lifted ``fun`` on every pair (i ≤ j), or on ``pairs`` (I, J) only: I, J [pairs] and
    re, e1, e2, e12 [pairs, m]."""
    x = jnp.asarray(x, jnp.float64)
    if x.ndim != 1:
        raise ValueError(f"x must be a vector [n], got shape {x.shape}")
    n = x.shape[0]
    I, J = np.triu_indices(n) if pairs is None else (np.asarray(pairs[0]), np.asarray(pairs[1]))
    eye = jnp.eye(n, dtype=x.dtype)
    lifted = lift(fun)
    zero = jnp.zeros_like(x)  # unbatched, like x: only the seeds u, v vary over pairs

    def one(u, v):
        out = lifted(HyperDual._raw(x, u, v, zero), *args)
        if not (isinstance(out, HyperDual) or hasattr(out, "shape")):
            raise TypeError("fun must return a single array, got "
                            f"{type(out).__name__}")
        re, e1, e2, e12 = (jnp.reshape(p, (-1,)) for p in parts(out))
        return re, e1, e2, e12

    re, e1, e2, e12 = jax.vmap(one)(eye[I], eye[J])
    return I, J, re, e1, e2, e12


def _symmetric(I, J, vals, n):
    """[pairs, m] values of pairs (I, J), I ≤ J -> [m, n, n] symmetric, by one gather."""
    K = np.empty((n, n), np.int32)
    K[I, J] = K[J, I] = np.arange(I.size)
    return vals.T[:, K]


def jacobian_hessian(fun, x, *args, pairs=None):
    """f, its Jacobian and its Hessian, exactly, for ``fun(x, *args)`` with x [n].

    ``fun``'s output may have any shape; it is flattened (C order) to m entries.
    ``args`` are passed through unchanged (not differentiated).
    ``pairs``: optional (I, J), static integer arrays with I ≤ J, the only pairs whose second
    derivative may be non-zero (the caller knows the structure, e.g. a function affine in some
    inputs); every other Hessian entry is exactly zero and no evaluation is spent on it. Each
    index must occur in some pair (its first derivative is read from there).
    Returns:
        f [m], J [m, n] with J_ki = ∂f_k/∂x_i, H [m, n, n] with H_kij = ∂²f_k/∂x_i∂x_j.
    """
    n = jnp.shape(x)[0]
    if pairs is not None:
        I, J = (np.asarray(a, dtype=np.int64) for a in pairs)
        if I.shape != J.shape or I.ndim != 1 or np.any(I > J) or np.any(I < 0) or np.any(J >= n):
            raise ValueError(f"pairs must be two equal-length index arrays with 0 ≤ I ≤ J < {n}")
        if not set(range(n)) <= set(I.tolist()) | set(J.tolist()):
            raise ValueError(f"pairs must cover every index 0 … {n - 1} (first derivatives)")
    I, J, re, e1, e2, e12 = _pair_parts(fun, x, args, pairs)
    if pairs is None:
        diag = np.flatnonzero(I == J)  # pair (i, i) sits at diag[i]
        return re[0], e1[diag].T, _symmetric(I, J, e12, n)
    # ∂f/∂x_i is the ε1 part of a pair (i, ·), else the ε2 part of a pair (·, i)
    first = {int(i): p for p, i in reversed(list(enumerate(I)))}
    second = {int(j): p for p, j in reversed(list(enumerate(J)))}
    jac = jnp.stack([e1[first[i]] if i in first else e2[second[i]] for i in range(n)], axis=1)
    K = np.full((n, n), I.size, np.int32)  # the pairs not evaluated read an appended zero row
    K[I, J] = K[J, I] = np.arange(I.size)
    vals = jnp.concatenate([e12, jnp.zeros((1, e12.shape[1]), e12.dtype)])
    return re[0], jac, vals.T[:, K]


def value_grad_hessian(fun, x, *args):
    """f, ∇f and ∇²f, exactly, for a scalar ``fun(x, *args)``, x [n].

    Returns:
        f [], g [n], H [n, n] (symmetric).
    """
    size = jax.eval_shape(fun, x, *args).size  # checked before any work is staged
    if size != 1:
        raise ValueError(f"value_grad_hessian needs a scalar function, got {size} outputs")
    f, Jac, H = jacobian_hessian(fun, x, *args)
    return f[0], Jac[0], H[0]


def directional(fun, x, u, v, *args):
    """(f, ∇f·u, ∇f·v, uᵀ∇²f v) from one hyper-dual evaluation at x + ε1 u + ε2 v.

    x, u, v: [n] (or any common shape); results have ``fun``'s output shape.
    """
    out = lift(fun)(HyperDual.seed(x, u, v), *args)
    return parts(out)


__all__ = ["value_grad_hessian", "jacobian_hessian", "directional"]
