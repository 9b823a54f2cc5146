"""Classical 4th-order Runge–Kutta on the closed loop, φ held constant over a step.

Used two ways: as the start-up of AB4 (docs/formulation.md §3: the first three steps) and as a
discretisation of its own (``RK4``). Step map convention, shared with :mod:`.ab4`:

    scheme.initial(x0) -> s0 [n_s];   scheme.step(s, k, phi) -> s_next [n_s]

For RK4 the extended state is the state itself, s = x ([3n]).

Both schemes also carry the quadrature of the running cost (a static field, see
:func:`.ab4.quadrature_weights`): "rectangle" (the paper's left sum, eq. 55) or "ab4"; RK4 also
"rk4": the cost state ċ = S(x, k, φ) integrated by the same RK4 stages as x (``rk4_cost``),
so that for faults held over each step the discrete J is a 4th-order discretisation of the
continuous ∫‖z‖² dt − μ‖φ‖²: the consistent game of the robust preset (docs/decisions.md,
"A game consistent with the continuous loop").
"""

from __future__ import annotations

import dataclasses

from .._jax import jax, jnp
from ..loop.closed_loop import ClosedLoop

#: Quadratures of the running cost ∫ q̂ᵀQq̂ + uᵀRu dt (docs/quadrature.md); defined here, the
#: module both schemes import, so that either can validate its field.
QUADRATURES = ("rectangle", "ab4", "rk4")


def check_quadrature(quadrature, scheme: str | None = None) -> None:
    """ValueError naming ``quadrature`` unless it is one of :data:`QUADRATURES` (and, for "rk4",
    unless the scheme is RK4: the rule uses the RK4 stage points of the step)."""
    if not isinstance(quadrature, str) or quadrature not in QUADRATURES:
        raise ValueError(f"quadrature must be one of {list(QUADRATURES)}, got {quadrature!r}")
    if quadrature == "rk4" and scheme is not None and scheme != "rk4":
        raise ValueError(f"quadrature 'rk4' integrates the cost with the RK4 stages and needs "
                         f"scheme 'rk4', got scheme {scheme!r}")


def rk4_step(rhs, x, k, phi, tau: float, f0=None):
    """One RK4 step x_{i+1} = x_i + τ/6 (k1 + 2k2 + 2k3 + k4) of ẋ = rhs(x, k, φ).

    Hairer, Nørsett & Wanner, Solving ODEs I, Table 1.2 (the classical method).
    ``f0`` = rhs(x, k, φ) may be passed when the caller has it already (AB4 start-up).
    """
    k1 = rhs(x, k, phi) if f0 is None else f0
    k2 = rhs(x + 0.5 * tau * k1, k, phi)
    k3 = rhs(x + 0.5 * tau * k2, k, phi)
    k4 = rhs(x + tau * k3, k, phi)
    return x + (tau / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_step_and_cost(rhs, cost, x, k, phi, tau: float):
    """One RK4 step of the augmented system (ẋ, ċ) = (rhs(x, k, φ), cost(x, k, φ)), φ held.

    Returns (x_{i+1} [n_x], c) with c = τ/6 (S(X1) + 2S(X2) + 2S(X3) + S(X4)), the cost state's
    increment, S = cost at the stage points X1 = x, X2 = x + τ/2 k1, X3 = x + τ/2 k2,
    X4 = x + τ k3 (ċ does not feed back, so x_{i+1} is exactly :func:`rk4_step`'s).
    """
    X1 = x
    k1 = rhs(X1, k, phi)
    X2 = x + 0.5 * tau * k1
    k2 = rhs(X2, k, phi)
    X3 = x + 0.5 * tau * k2
    k3 = rhs(X3, k, phi)
    X4 = x + tau * k3
    k4 = rhs(X4, k, phi)
    x_next = x + (tau / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    c = (tau / 6.0) * (cost(X1, k, phi) + 2.0 * cost(X2, k, phi) + 2.0 * cost(X3, k, phi)
                       + cost(X4, k, phi))
    return x_next, c


@dataclasses.dataclass(frozen=True, eq=False)
class RK4:
    """Classical RK4 as a discretisation: s_i = x_i, s_{i+1} = RK4(x_i, k, φ_i).

    Attributes:
        loop: the closed loop f(x, k, φ).
        tau: step τ = t_f / N (s).
        quadrature: "rectangle" (eq. 55), "ab4" (4th order on grid values) or "rk4" (the cost
            integrated with the step's own RK4 stages, 4th order for held faults).
    """

    loop: ClosedLoop
    tau: float
    quadrature: str = "rectangle"
    # A static field, not a class attribute: JAX compares custom pytree nodes by their static
    # fields only (not their class), so AB4 and RK4 on the same loop must differ here.
    name: str = dataclasses.field(default="rk4", repr=False)
    n_startup = 0

    def __post_init__(self):
        check_quadrature(self.quadrature, "rk4")

    @property
    def n_s(self) -> int:
        """Extended-state dimension (= 3n)."""
        return self.loop.n_x

    def initial(self, x0):
        """s0 = x0."""
        return jnp.asarray(x0)

    def state(self, s):
        """x from s."""
        return s[..., : self.loop.n_x]

    def step(self, s, k, phi):
        """s_{i+1} = RK4 step of the loop."""
        return rk4_step(self.loop.rhs, s, k, phi, self.tau)

    startup_step = step

    def step_and_cost(self, s, k, phi, cost):
        """(s_{i+1}, c_i): the step and the RK4 increment of ∫ cost dt over it (``rk4_step_and_cost``)."""
        return rk4_step_and_cost(self.loop.rhs, cost, s, k, phi, self.tau)


# τ is data (traced), the loop is static: one compilation serves every N of a problem.
jax.tree_util.register_dataclass(RK4, data_fields=["tau"],
                                 meta_fields=["loop", "name", "quadrature"])
