"""Linear solves with hyper-dual matrices and right-hand sides: one real factorisation for all
four parts (re-exported by :mod:`.hyperdual` as ``hd.linear_solve`` and ``hd.solve``)."""

from __future__ import annotations

from .._jax import jax, jnp
from .hyperdual import HyperDual, _is_hd, parts, real

lax = jax.lax

__all__ = ["linear_solve", "solve"]


def linear_solve(solve_real, matvec, b):
    """Solve A x = b for hyper-dual A and/or b, reusing one real solver A.re⁻¹.

    Expanding (A0 + A1ε1 + A2ε2 + A12ε1ε2)(x0 + x1ε1 + x2ε2 + x12ε1ε2) = b part by part:
        x0 = A0⁻¹ b0,  x1 = A0⁻¹(b1 − A1 x0),  x2 = A0⁻¹(b2 − A2 x0),
        x12 = A0⁻¹(b12 − A12 x0 − A1 x2 − A2 x1).
    Args:
        solve_real: list of plain arrays r (b's leaves) -> list A0⁻¹ r.
        matvec: list of plain arrays x -> list of leaves of A x (HyperDual where A is), or
            None when A is plain; A_k x is then read off as the ε parts of A x.
        b: list of leaves, HyperDual or plain.
    Returns:
        list of HyperDual leaves x.
    """
    bp = [parts(v) for v in b]
    col = lambda k: [p[k] for p in bp]
    sub = lambda xs, ys: [u - v for u, v in zip(xs, ys)]

    def solve_stacked(*rhs):
        # Independent systems sharing A0 go through one batched solve, not several: besides
        # fewer calls, this keeps LAPACK solves from running concurrently (with jaxlib 0.10
        # on few CPU cores, batched trsm custom calls in flight at once can deadlock the
        # intra-op thread pool).
        xs = jax.vmap(solve_real)([jnp.stack(r) for r in zip(*rhs)])
        return [[x[k] for x in xs] for k in range(len(rhs))]

    if matvec is None:
        # x0 on its own keeps it unbatched under a vmap over seeds; the barrier orders it
        # before the ε solves (see above).
        x0 = solve_real(col(0))
        x0, rhs = lax.optimization_barrier((x0, [col(k) for k in (1, 2, 3)]))
        x1, x2, x12 = solve_stacked(*rhs)
    else:
        eps = lambda r, k: [parts(v)[k] for v in r]
        x0 = solve_real(col(0))
        r0 = matvec(x0)
        x1, x2 = solve_stacked(sub(col(1), eps(r0, 1)), sub(col(2), eps(r0, 2)))
        rhs = sub(sub(sub(col(3), eps(r0, 3)), eps(matvec(x2), 1)), eps(matvec(x1), 2))
        x12 = solve_real(rhs)
    return [HyperDual._raw(*p) for p in zip(x0, x1, x2, x12)]


def solve(A, b):
    """x = A⁻¹ b with A [n, n] and b [n] or [n, k], either or both HyperDual.

    One LU factorisation of A.re serves all four parts (see :func:`linear_solve`).
    Returns a HyperDual of b's shape (a plain array when neither input is hyper-dual).
    """
    if not (_is_hd(A) or _is_hd(b)):
        return jnp.linalg.solve(A, b)
    lu = jax.scipy.linalg.lu_factor(real(A))
    solve_real = lambda rs: [jax.scipy.linalg.lu_solve(lu, rs[0])]
    matvec = (lambda xs: [A @ xs[0]]) if _is_hd(A) else None
    return linear_solve(solve_real, matvec, [b])[0]
