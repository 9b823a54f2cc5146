"""Explicit 4th-order Adams–Bashforth on the extended state, eq. (54) with docs/formulation.md §3.

    ŝ_i = [x_i; f_{i−1}; f_{i−2}; f_{i−3}]                                     [4·3n]
    f_i = f(x_i, k, φ_i)
    x_{i+1} = x_i + τ/24 (55 f_i − 59 f_{i−1} + 37 f_{i−2} − 9 f_{i−3})      (i ≥ 3)
    ŝ_{i+1} = [x_{i+1}; f_i; f_{i−1}; f_{i−2}]

The paper gives no start-up rule; the first three steps (i = 0, 1, 2) use classical RK4 with
φ_i held over the step, and fill the history slots with f_i, so that at i = 3 the history is
exactly [f_2; f_1; f_0]. ŝ_0 = [x_0; 0; 0; 0] (the zero slots are never used).
The step map is time-varying only in that stages 0–2 use ``startup_step``.
(Hairer, Nørsett & Wanner, Solving ODEs I, §III.1, eq. 1.5 for the coefficients.)

The running cost S_i = q̂_iᵀQq̂_i + u_iᵀRu_i is summed with weights w_i (``quadrature_weights``):
all ones for the paper's left-rectangle sum (55), or the "ab4" weights, which integrate ċ = S
as one more AB4 state with Simpson's 3/8 rule on [t_0, t_3] (docs/quadrature.md).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._jax import jax, jnp
from ..loop.closed_loop import ClosedLoop
from .rk4 import check_quadrature, rk4_step

#: AB4 weights of f_i, f_{i−1}, f_{i−2}, f_{i−3} (HNW I, Table III.1.1).
AB4_WEIGHTS = (55.0 / 24.0, -59.0 / 24.0, 37.0 / 24.0, -9.0 / 24.0)


def quadrature_weights(N: int, quadrature: str = "rectangle") -> np.ndarray:
    """Weights w [N] of ∫_0^{t_f} S dt ≈ τ Σ_{i<N} w_i S_i for the running cost S (grid values).

    "rectangle": w_i = 1, the paper's left sum (55), first order in τ.
    "ab4": c_N of the cost state ċ = S integrated like x: c_3 = 3τ/8 (S_0 + 3S_1 + 3S_2 + S_3)
    (Simpson's 3/8 — 4th order, on grid values only, so each stage cost keeps depending on
    (x_i, k, φ_i) alone; an RK4 start-up of c would need S at RK4 stage points), then
    c_{i+1} = c_i + τ(55S_i − 59S_{i−1} + 37S_{i−2} − 9S_{i−3})/24 for 3 ≤ i < N. Interior
    weights are 1; the ends are (0, 55, −4, 33)/24 and, mirrored, (33, −4, 55)/24 (S_N unused).
    Args: N ≥ 4 steps.  Returns: [N] float64 (NumPy: N is static under jit).
    """
    check_quadrature(quadrature)
    if quadrature == "rk4":
        raise ValueError("quadrature 'rk4' has no grid weights: it integrates the cost over the "
                         "RK4 stage points of each step (discretize.rk4.rk4_step_and_cost)")
    if quadrature == "rectangle":
        return np.ones(N)
    # In integer units of 1/24, so that every weight is the correctly rounded w_i.
    w = np.zeros(N)
    w[:4] += [9.0, 27.0, 27.0, 9.0]  # Simpson's 3/8: 3/8 (1, 3, 3, 1) = (9, 27, 27, 9)/24
    for j, b in enumerate((55.0, -59.0, 37.0, -9.0)):  # step i adds b_j S_{i−j}, 3 ≤ i < N
        w[3 - j:N - j] += b
    return w / 24.0


@dataclasses.dataclass(frozen=True, eq=False)
class AB4:
    """AB4 with RK4 start-up as a step map on the extended state (eq. 54).

    Attributes:
        loop: the closed loop f(x, k, φ).
        tau: step τ = t_f / N (s).
        quadrature: "rectangle" (eq. 55) or "ab4" (4th order), the running cost's rule.
    """

    loop: ClosedLoop
    tau: float
    quadrature: str = "rectangle"
    # A static field, not a class attribute: JAX compares custom pytree nodes by their static
    # fields only (not their class), so AB4 and RK4 on the same loop must differ here.
    name: str = dataclasses.field(default="ab4", repr=False)
    n_startup = 3

    def __post_init__(self):
        check_quadrature(self.quadrature, "ab4")

    @property
    def n_s(self) -> int:
        """Extended-state dimension, 4·3n."""
        return 4 * self.loop.n_x

    def initial(self, x0):
        """ŝ_0 = [x_0; 0; 0; 0]."""
        x0 = jnp.asarray(x0)
        return jnp.concatenate([x0, jnp.zeros(3 * x0.shape[0], dtype=x0.dtype)])

    def state(self, s):
        """x from ŝ."""
        return s[..., : self.loop.n_x]

    def _split(self, s):
        nx = self.loop.n_x
        return s[:nx], s[nx:2 * nx], s[2 * nx:3 * nx], s[3 * nx:]

    def startup_step(self, s, k, phi):
        """Stages 0–2: RK4 for x, history shifted in."""
        x, f1, f2, _ = self._split(s)
        f0 = self.loop.rhs(x, k, phi)
        x_next = rk4_step(self.loop.rhs, x, k, phi, self.tau, f0=f0)
        return jnp.concatenate([x_next, f0, f1, f2])

    def step(self, s, k, phi):
        """Stages ≥ 3: the AB4 step (54)."""
        x, f1, f2, f3 = self._split(s)
        f0 = self.loop.rhs(x, k, phi)
        b0, b1, b2, b3 = AB4_WEIGHTS
        x_next = x + self.tau * (b0 * f0 + b1 * f1 + b2 * f2 + b3 * f3)
        return jnp.concatenate([x_next, f0, f1, f2])


# τ is data (traced), the loop is static: one compilation serves every N of a problem.
jax.tree_util.register_dataclass(AB4, data_fields=["tau"],
                                 meta_fields=["loop", "name", "quadrature"])
