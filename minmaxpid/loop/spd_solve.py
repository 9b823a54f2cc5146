"""M⁻¹b for the small symmetric positive-definite inertia matrices of manipulators.

M(q) is SPD (Property 2), so a Cholesky factorisation without pivoting is stable. For the few
joints of an arm (n ≤ 8) the factorisation is written out entry by entry: it becomes a handful
of fused elementwise kernels that vectorise across the thousands of stages and hyper-dual
direction pairs the derivatives evaluate at once — where a batched LAPACK-style triangular solve
is one tiny call per matrix and orders of magnitude slower. Larger n falls back to
``jnp.linalg.solve``. Every operation is an ordinary primitive, so autodiff and the hyper-dual
lifting pass through it.
"""

from __future__ import annotations

from .._jax import jnp

UNROLL_MAX_N = 8


def spd_solve(M, b):
    """x = M⁻¹ b for SPD M [n, n] and b [n] (Cholesky, Golub & Van Loan Alg. 4.2.1).

    Uses only the lower triangle of M.
    """
    n = M.shape[-1]
    if n > UNROLL_MAX_N:
        return jnp.linalg.solve(M, b)
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        s = M[j, j]
        for p in range(j):
            s = s - L[j][p] * L[j][p]
        d = jnp.sqrt(s)
        L[j][j] = d
        for i in range(j + 1, n):
            s = M[i, j]
            for p in range(j):
                s = s - L[i][p] * L[j][p]
            L[i][j] = s / d
    # Forward substitution L y = b, then back substitution Lᵀ x = y.
    y = [None] * n
    for i in range(n):
        s = b[i]
        for p in range(i):
            s = s - L[i][p] * y[p]
        y[i] = s / L[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        s = y[i]
        for p in range(i + 1, n):
            s = s - L[p][i] * x[p]
        x[i] = s / L[i][i]
    return jnp.stack(x)
