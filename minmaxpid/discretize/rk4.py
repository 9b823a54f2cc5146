"""Classical 4th-order Runge–Kutta on the closed loop, φ held constant over a step.

Used two ways: as the start-up of AB4 (FORMULATION §3: the first three steps) and as a
discretisation of its own (``RK4``). Step map convention, shared with :mod:`.ab4`:

    scheme.initial(x0) -> s0 [n_s];   scheme.step(s, k, phi) -> s_next [n_s]

For RK4 the extended state is the state itself, s = x ([3n]).

Both schemes also carry the quadrature of the running cost (a static field, see
:func:`.ab4.quadrature_weights`): "rectangle" (the paper's left sum, eq. 55) or "ab4".
"""

from __future__ import annotations

import dataclasses

from .._jax import jax, jnp
from ..loop.closed_loop import ClosedLoop

#: Quadratures of the running cost ∫ q̂ᵀQq̂ + uᵀRu dt (docs/quadrature.md); defined here, the
#: module both schemes import, so that either can validate its field.
QUADRATURES = ("rectangle", "ab4")


def check_quadrature(quadrature) -> None:
    """ValueError naming ``quadrature`` unless it is one of :data:`QUADRATURES`."""
    if not isinstance(quadrature, str) or quadrature not in QUADRATURES:
        raise ValueError(f"quadrature must be one of {list(QUADRATURES)}, got {quadrature!r}")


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


@dataclasses.dataclass(frozen=True, eq=False)
class RK4:
    """Classical RK4 as a discretisation: s_i = x_i, s_{i+1} = RK4(x_i, k, φ_i).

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
    name: str = dataclasses.field(default="rk4", repr=False)
    n_startup = 0

    def __post_init__(self):
        check_quadrature(self.quadrature)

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


# τ is data (traced), the loop is static: one compilation serves every N of a problem.
jax.tree_util.register_dataclass(RK4, data_fields=["tau"],
                                 meta_fields=["loop", "name", "quadrature"])
