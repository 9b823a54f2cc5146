"""Two-link planar revolute arm in a vertical plane (Spong, Hutchinson & Vidyasagar, §7.4.2 / §6.4).

Geometry: link 1 (length l1) turns about the base by q1 [rad], measured from the horizontal x axis;
link 2 (length l2) turns about the elbow by q2 [rad], relative to link 1. Gravity g acts along −y,
in the plane of motion. Link i has mass m_i, centre of mass at distance lc_i from its joint and
moment of inertia I_i about its centre of mass (perpendicular to the plane).

Closed form (Spong et al., eqs. 7.80–7.87 of the 1st ed. / §6.4 of the 2nd ed.), with
c_i = cos q_i, c12 = cos(q1 + q2), s2 = sin q2:

    M11 = m1 lc1² + m2 (l1² + lc2² + 2 l1 lc2 c2) + I1 + I2
    M12 = M21 = m2 (lc2² + l1 lc2 c2) + I2
    M22 = m2 lc2² + I2
    h   = −m2 l1 lc2 s2
    C   = [[h q̇2, h (q̇1 + q̇2)], [−h q̇1, 0]]                      (Christoffel form)
    g   = [(m1 lc1 + m2 l1) g c1 + m2 lc2 g c12,  m2 lc2 g c12]

Defaults: uniform slender rods, m = 1 kg, l = 1 m, lc = l/2, I = m l²/12, g = 9.81 m/s².
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

from .._jax import jnp
from .base import REVOLUTE, Robot, check_nonnegative, check_positive


@dataclasses.dataclass(frozen=True)
class Planar2LinkRobot(Robot):
    """Two-link revolute arm moving in a vertical plane (Spong et al., §7.4.2).

    Attributes (SI units):
        m1, m2: link masses [kg], default 1.0.
        l1, l2: link lengths [m], default 1.0.
        lc1, lc2: joint-to-centre-of-mass distances [m], 0 < lc_i ≤ l_i, default 0.5.
        I1, I2: moments of inertia about the link centres of mass [kg m²], default 1/12.
        gravity: gravitational acceleration [m/s²], default 9.81 (named `gravity` because
            `g(q)` is the gravity-vector method of the interface); 0 is allowed.
    """

    m1: float = 1.0
    m2: float = 1.0
    l1: float = 1.0
    l2: float = 1.0
    lc1: float = 0.5
    lc2: float = 0.5
    I1: float = 1.0 / 12.0
    I2: float = 1.0 / 12.0
    gravity: float = 9.81

    name: ClassVar[str] = "planar_2link"

    def __post_init__(self):
        for field in ("m1", "m2", "l1", "l2", "lc1", "lc2", "I1", "I2"):
            object.__setattr__(self, field, check_positive(field, getattr(self, field)))
        object.__setattr__(self, "gravity", check_nonnegative("gravity", self.gravity))
        # A centre of mass beyond the link's end is not a rigid link of that length.
        for lc, l in (("lc1", "l1"), ("lc2", "l2")):
            if getattr(self, lc) > getattr(self, l):
                raise ValueError(f"{lc} must not exceed {l} = {getattr(self, l)!r}, "
                                 f"got {lc} = {getattr(self, lc)!r}")

    @property
    def n(self) -> int:
        return 2

    @property
    def joint_types(self) -> tuple[str, ...]:
        return (REVOLUTE, REVOLUTE)

    def M(self, q):
        """Inertia matrix, [2] -> [2, 2] [kg m²] (Spong et al. eq. 7.83)."""
        c2 = jnp.cos(q[1])
        m2, l1, lc2 = self.m2, self.l1, self.lc2
        M11 = (self.m1 * self.lc1**2 + m2 * (l1**2 + lc2**2 + 2.0 * l1 * lc2 * c2)
               + self.I1 + self.I2)
        M12 = m2 * (lc2**2 + l1 * lc2 * c2) + self.I2
        M22 = jnp.zeros_like(c2) + (m2 * lc2**2 + self.I2)
        return jnp.stack([jnp.stack([M11, M12]), jnp.stack([M12, M22])])

    def _h(self, q):
        """h = ½ ∂M11/∂q2 = ∂M12/∂q2 = −m2 l1 lc2 sin q2 [kg m²] (Spong et al. eq. 7.85)."""
        return -self.m2 * self.l1 * self.lc2 * jnp.sin(q[1])

    def C(self, q, dq):
        """Christoffel Coriolis matrix, [2], [2] -> [2, 2] [kg m²/s] (Spong et al. eq. 7.86)."""
        h = self._h(q)
        return jnp.stack([
            jnp.stack([h * dq[1], h * (dq[0] + dq[1])]),
            jnp.stack([-h * dq[0], jnp.zeros_like(h * dq[0])]),
        ])

    def Cqd(self, q, dq):
        """C(q, q̇) q̇ = [h q̇2 (2 q̇1 + q̇2), −h q̇1²], [2], [2] -> [2] [N m]."""
        h = self._h(q)
        return jnp.stack([h * dq[1] * (2.0 * dq[0] + dq[1]), -h * dq[0] ** 2])

    def g(self, q):
        """Gravity torques ∂U/∂q, [2] -> [2] [N m] (Spong et al. eq. 7.87)."""
        c1 = jnp.cos(q[0])
        c12 = jnp.cos(q[0] + q[1])
        g2 = self.m2 * self.lc2 * self.gravity * c12
        return jnp.stack([(self.m1 * self.lc1 + self.m2 * self.l1) * self.gravity * c1 + g2, g2])

    def kinetic_energy(self, q, dq):
        """T = ½ q̇ᵀ M(q) q̇ [J]; q, dq [2] -> []."""
        return 0.5 * dq @ self.M(q) @ dq

    def potential_energy(self, q):
        """U = g (m1 y_c1 + m2 y_c2) [J], heights of the centres of mass above the base; [2] -> []."""
        y1 = self.lc1 * jnp.sin(q[0])
        y2 = self.l1 * jnp.sin(q[0]) + self.lc2 * jnp.sin(q[0] + q[1])
        return self.gravity * (self.m1 * y1 + self.m2 * y2)
