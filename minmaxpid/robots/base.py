"""The robot interface: an N-DOF Euler–Lagrange manipulator, eq. (1) of the paper.

    M(q) q̈ + C(q, q̇) q̇ + g(q) = u

Calling convention, used by every model and every consumer:

    robot.M(q)        -> [n, n]   inertia matrix, symmetric positive definite (Property 2)
    robot.Cqd(q, dq)  -> [n]      Coriolis/centrifugal vector C(q, q̇) q̇
    robot.C(q, dq)    -> [n, n]   Christoffel-form Coriolis matrix (Property 1: Ṁ − 2C skew)
    robot.g(q)        -> [n]      gravity vector ∂U/∂q

``q`` mixes radians (revolute joints) and metres (prismatic joints); ``u`` is N·m or N.
All four are pure functions of JAX arrays: they jit, vmap, differentiate with JAX autodiff and
evaluate on hyper-dual numbers (through :mod:`minmaxpid.derivatives`), so they must be written
with ``jax.numpy`` and without Python control flow on array values.

A robot is a frozen, hashable dataclass validated once in ``__post_init__``; its parameters are
plain Python floats so that a robot can key caches of compiled functions.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from typing import ClassVar

from .._jax import jax, jnp

REVOLUTE = "revolute"
PRISMATIC = "prismatic"
JOINT_TYPES = (REVOLUTE, PRISMATIC)


def christoffel_matrix(M, q, dq):
    """C(q, q̇) from the Christoffel symbols of the first kind of M (Spong et al., eq. 7.54).

    c_ijk = ½ (∂M_kj/∂q_i + ∂M_ki/∂q_j − ∂M_ij/∂q_k),  C_kj = Σ_i c_ijk q̇_i.
    With this C, Ṁ − 2C is skew-symmetric (Property 1, eq. 2).

    Args:
        M: callable q [n] -> [n, n].
        q, dq: [n].
    Returns:
        [n, n].
    """
    dM = jax.jacfwd(M)(q)  # dM[a, b, i] = ∂M_ab / ∂q_i
    # C_kj = ½ Σ_i (∂_i M_kj + ∂_j M_ki − ∂_k M_ij) q̇_i
    term1 = jnp.einsum("kji,i->kj", dM, dq)
    term2 = jnp.einsum("kij,i->kj", dM, dq)
    term3 = jnp.einsum("ijk,i->kj", dM, dq)
    return 0.5 * (term1 + term2 - term3)


def check_positive(name: str, value: float) -> float:
    """Return ``float(value)`` or raise ValueError naming the parameter (finite and > 0)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a finite positive number, got {value!r}")
    return v


def check_nonnegative(name: str, value: float) -> float:
    """Return ``float(value)`` or raise ValueError naming the parameter (finite and >= 0)."""
    v = check_finite(name, value)
    if v < 0.0:
        raise ValueError(f"{name} must be a finite non-negative number, got {value!r}")
    return v


def check_finite(name: str, value: float) -> float:
    """Return ``float(value)`` or raise ValueError naming the parameter (finite)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


@dataclasses.dataclass(frozen=True)
class Robot(abc.ABC):
    """Base class of all manipulator models (see the module docstring for the convention).

    Subclasses are frozen dataclasses; they set ``n`` and ``joint_types`` and implement
    ``M``, ``g`` and (optionally, for speed or as a closed form) ``Cqd``.
    """

    name: ClassVar[str] = "robot"

    @property
    @abc.abstractmethod
    def n(self) -> int:
        """Number of joints (degrees of freedom)."""

    @property
    @abc.abstractmethod
    def joint_types(self) -> tuple[str, ...]:
        """'revolute' or 'prismatic' for each joint, length n."""

    @property
    def effort_limits(self) -> tuple[float, ...] | None:
        """Torque/force limit ū_j per joint (N·m or N) when the model knows them, else None."""
        return None

    @abc.abstractmethod
    def M(self, q):
        """Inertia matrix M(q), [n] -> [n, n] (eq. 1)."""

    @abc.abstractmethod
    def g(self, q):
        """Gravity vector g(q) = ∂U/∂q, [n] -> [n] (eq. 1)."""

    def C(self, q, dq):
        """Christoffel Coriolis matrix C(q, q̇), [n], [n] -> [n, n]."""
        return christoffel_matrix(self.M, q, dq)

    def Cqd(self, q, dq):
        """Coriolis/centrifugal vector C(q, q̇) q̇, [n], [n] -> [n]."""
        return self.C(q, dq) @ dq

    def forward_dynamics(self, q, dq, tau):
        """q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − g(q)), [n] x3 -> [n]."""
        return jnp.linalg.solve(self.M(q), tau - self.Cqd(q, dq) - self.g(q))

    def parameters(self) -> dict[str, float]:
        """The model's physical parameters by name (for reports and result files)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if isinstance(getattr(self, f.name), (int, float))}
