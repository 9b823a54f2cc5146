"""One prismatic joint carrying a mass, moving horizontally: the double integrator m q̈ = τ.

M = [m], C = 0, g = 0 (no gravity along the joint). The closed loop with a PID is linear, so
every number the tool computes for it has a linear-systems reference (an H∞ norm, a Riccati
equation, a transfer function): the model to check the tool against theory before trusting it
on an arm, and the cheapest to compile.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

from .._jax import jnp
from .base import PRISMATIC, Robot, check_positive


@dataclasses.dataclass(frozen=True)
class LinearJointRobot(Robot):
    """A mass m [kg] (default 2.0) on one horizontal prismatic joint (q in m, τ in N)."""

    m: float = 2.0

    name: ClassVar[str] = "linear_joint"

    def __post_init__(self):
        object.__setattr__(self, "m", check_positive("m", self.m))

    @property
    def n(self) -> int:
        return 1

    @property
    def joint_types(self) -> tuple[str, ...]:
        return (PRISMATIC,)

    def M(self, q):
        """[1] -> [1, 1] [kg]."""
        return jnp.zeros((1, 1), dtype=q.dtype) + self.m

    def C(self, q, dq):
        """[1], [1] -> [1, 1]: no Coriolis or centrifugal force on one prismatic joint."""
        return jnp.zeros((1, 1), dtype=q.dtype)

    def Cqd(self, q, dq):
        return jnp.zeros((1,), dtype=q.dtype)

    def g(self, q):
        """[1] -> [1]: no gravity along a horizontal joint."""
        return jnp.zeros((1,), dtype=q.dtype)

    def kinetic_energy(self, q, dq):
        return 0.5 * self.m * dq @ dq

    def potential_energy(self, q):
        return jnp.zeros((), dtype=q.dtype)
