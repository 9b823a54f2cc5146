"""The paper's 3-DOF cylindrical robot: closed form of eqs. (94)–(97), energies of (85)–(92).

Joints (Section 6.1, Table 1):

    q1 [rad]  rotation of the column about the vertical axis (revolute),
    q2 [m]    vertical translation of the arm carriage (prismatic),
    q3 [m]    horizontal extension of the arm (prismatic).

Model (eq. 1 with eqs. 94–97):

    M(q)    = diag(M11(q3), m2 + m3, m3),
    M11     = I1 + L2 L3 m3 + L2² m3 + (LA² m2 + L3² m3)/3 + (L3 m3 + 2 L2 m3) q3 + m3 q3²,   (95)
    C(q,q̇)q̇ = [h q̇1 q̇3, 0, −½ h q̇1²],   h(q3) = L3 m3 + 2 L2 m3 + 2 m3 q3  (96, A34),
    g(q)    = [0, g (m2 + m3), 0].                                                        (97)

Note that the printed (96) has a typesetting slip ("q1 q3" for q̇1 q̇3, and a stray first line); the
form above is what the Euler–Lagrange equations (93) of the energies (85)–(92) give, and the test
suite checks it against them.

The three length/mass parameters L1, m1, H1 enter only the constant part of the potential energy
(eqs. 90–92) and therefore do not affect M, C or g; the paper gives no values for them (Table 2 is
silent), so the defaults below are documented placeholders used only by ``potential_energy``.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

from .._jax import jnp
from .base import PRISMATIC, REVOLUTE, Robot, check_nonnegative, check_positive


@dataclasses.dataclass(frozen=True)
class CylindricalRobot(Robot):
    """Cylindrical RPP manipulator of the paper (Figure 3), parameters of Table 2.

    Attributes (SI units; defaults are Table 2 unless stated):
        L2: arm offset from the column axis to the start of the third link [m], 0.5.
        L3: length of the third (horizontal) link [m], 0.3.
        LA: length of the second link (the carriage arm) [m], 0.4.
        m2: mass of the second link [kg], 2.5.
        m3: mass of the third link [kg], 1.0.
        I1: moment of inertia of the column about the vertical axis [kg m²], 0.1.
        gravity: Table 2's g, gravitational acceleration [m/s²], 9.81 (0 is allowed: no gravity).
        L1: height of the second joint's zero above the base [m]; not in Table 2, default 0.5.
        m1: mass of the column [kg]; not in Table 2, default 5.0.
        H1: height of the column [m]; not in Table 2, default 0.5.
    L1, m1 and H1 only shift the potential energy by a constant (eqs. 90–92); they do not enter
    M, C or g.
    """

    L2: float = 0.5
    L3: float = 0.3
    LA: float = 0.4
    m2: float = 2.5
    m3: float = 1.0
    I1: float = 0.1
    # Table 2's "g"; named `gravity` because `g(q)` is the gravity-vector method of the interface.
    gravity: float = 9.81
    L1: float = 0.5
    m1: float = 5.0
    H1: float = 0.5

    name: ClassVar[str] = "cylindrical_3dof"

    def __post_init__(self):
        for field in ("L2", "L3", "LA", "m2", "m3", "I1", "L1", "m1", "H1"):
            object.__setattr__(self, field, check_positive(field, getattr(self, field)))
        object.__setattr__(self, "gravity", check_nonnegative("gravity", self.gravity))

    # ------------------------------------------------------------------ interface of base.Robot
    @property
    def n(self) -> int:
        return 3

    @property
    def joint_types(self) -> tuple[str, ...]:
        return (REVOLUTE, PRISMATIC, PRISMATIC)

    def _h(self, q3):
        """h(q3) = ∂M11/∂q3 = L3 m3 + 2 L2 m3 + 2 m3 q3 [kg m] (eq. A34)."""
        return self.L3 * self.m3 + 2.0 * self.L2 * self.m3 + 2.0 * self.m3 * q3

    def M(self, q):
        """Inertia matrix, [3] -> [3, 3] (eqs. 94–95); units kg m², kg m, kg by block."""
        q3 = q[2]
        m3, L2, L3 = self.m3, self.L2, self.L3
        M11 = (self.I1 + L2 * L3 * m3 + L2**2 * m3 + (self.LA**2 * self.m2 + L3**2 * m3) / 3.0
               + (L3 * m3 + 2.0 * L2 * m3) * q3 + m3 * q3**2)
        z = jnp.zeros_like(M11)
        return jnp.stack([
            jnp.stack([M11, z, z]),
            jnp.stack([z, z + (self.m2 + m3), z]),
            jnp.stack([z, z, z + m3]),
        ])

    def C(self, q, dq):
        """Christoffel Coriolis matrix, [3], [3] -> [3, 3] (Spong et al. eq. 7.54 applied to (95)).

        Only ∂M11/∂q3 = h is non-zero, so C = ½ h [[q̇3, 0, q̇1], [0, 0, 0], [−q̇1, 0, 0]] and
        C q̇ = [h q̇1 q̇3, 0, −½ h q̇1²], eq. (96); Ṁ − 2C = h [[0, 0, −q̇1], [0, 0, 0], [q̇1, 0, 0]]
        is skew-symmetric (Property 1).
        """
        half_h = 0.5 * self._h(q[2])
        z = jnp.zeros_like(half_h * dq[0])
        return jnp.stack([
            jnp.stack([half_h * dq[2], z, half_h * dq[0]]),
            jnp.stack([z, z, z]),
            jnp.stack([-half_h * dq[0], z, z]),
        ])

    def Cqd(self, q, dq):
        """Coriolis/centrifugal vector C(q, q̇) q̇, [3], [3] -> [3] (eq. 96), N m and N."""
        h = self._h(q[2])
        return jnp.stack([h * dq[0] * dq[2], jnp.zeros_like(h * dq[0]), -0.5 * h * dq[0] ** 2])

    def g(self, q):
        """Gravity vector ∂U/∂q, [3] -> [3] (eq. 97): only the vertical joint carries weight [N]."""
        z = jnp.zeros_like(q[1])
        return jnp.stack([z, z + self.gravity * (self.m2 + self.m3), z])

    # ------------------------------------------------------------------ energies (Appendix B)
    def kinetic_energy(self, q, dq):
        """T = T1 + T2 + T3 [J], eqs. (85)–(88) (= (A1), (A12), (A21)); q, dq [3] -> []."""
        dq1, dq2, dq3 = dq[0], dq[1], dq[2]
        a = self.L2 + q[2]  # distance of the third link's inner end from the column axis
        T1 = 0.5 * self.I1 * dq1**2
        T2 = self.m2 * (self.LA**2 * dq1**2 + 3.0 * dq2**2) / 6.0
        T3 = self.m3 / (2.0 * self.L3) * (
            self.L3**3 * dq1**2 / 3.0 + self.L3**2 * a * dq1**2
            + self.L3 * (a**2 * dq1**2 + dq2**2 + dq3**2))
        return T1 + T2 + T3

    def potential_energy(self, q):
        """U = U1 + U2 + U3 [J], eqs. (89)–(92) (= (A3), (A14), (A24)); q [3] -> []."""
        U1 = 0.5 * self.m1 * self.gravity * self.H1
        U23 = (self.m2 + self.m3) * self.gravity * (self.L1 + q[1])
        return U1 + U23
