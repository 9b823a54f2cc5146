"""A manipulator defined by its energies: M, C q̇ and g from T and U by automatic differentiation.

For a kinetic energy T(q, q̇) = ½ q̇ᵀ M(q) q̇ and a potential energy U(q), the Euler–Lagrange
equations (eq. 93 of the paper)

    d/dt ∂T/∂q̇ − ∂T/∂q + ∂U/∂q = u

read M(q) q̈ + C(q, q̇) q̇ + g(q) = u (eq. 1) with

    M(q)        = ∂²T/∂q̇²                      (constant in q̇ for such a T),
    C(q, q̇) q̇  = (∂²T/∂q̇∂q) q̇ − ∂T/∂q        (the terms of d/dt ∂T/∂q̇ without M q̈),
    g(q)        = ∂U/∂q.

The matrix C(q, q̇) is the Christoffel form of the base class, built from M; with a T that is
quadratic in q̇ it satisfies C(q, q̇) q̇ = the vector above and Property 1. The model is a generic
reference: closed forms are faster, and the test suite checks them against models built this way.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from .._jax import jax, jnp
from .base import JOINT_TYPES, REVOLUTE, Robot


@dataclasses.dataclass(frozen=True)
class LagrangianRobot(Robot):
    """Robot given by its kinetic and potential energies (SI units: J, rad or m, s).

    Args:
        T: kinetic energy, (q [n], dq [n]) -> [] in J; pure JAX code, quadratic in dq.
        U: potential energy, q [n] -> [] in J; pure JAX code.
        n_dof: number of joints n (a positive int).
        joint_types: 'revolute' or 'prismatic' per joint (length n); None means all revolute.
        name: a label for reports (keyword-only).

    Example (a point-mass pendulum, m = 1 kg, l = 0.5 m, q from the downward vertical)::

        m, l, g = 1.0, 0.5, 9.81
        T = lambda q, dq: 0.5 * m * l**2 * dq[0] ** 2
        U = lambda q: -m * g * l * jnp.cos(q[0])
        pendulum = LagrangianRobot(T, U, n_dof=1)
        pendulum.g(jnp.array([0.3]))       # -> [m g l sin 0.3]

    Raises:
        TypeError: T or U is not callable, n_dof is not an int.
        ValueError: n_dof < 1; joint_types of the wrong length or with an unknown type; T or U do
            not return a finite scalar at q = q̇ = 0; M(0) is not symmetric positive definite.
    """

    T: Callable
    U: Callable
    n_dof: int
    joint_types: tuple[str, ...] | None = None
    # keyword-only: the base class's ClassVar `name` would otherwise put this field first.
    name: str = dataclasses.field(default="lagrangian", kw_only=True)

    def __post_init__(self):
        for label in ("T", "U"):
            if not callable(getattr(self, label)):
                raise TypeError(f"{label} must be a callable, got {getattr(self, label)!r}")
        if isinstance(self.n_dof, bool) or not isinstance(self.n_dof, int):
            raise TypeError(f"n_dof must be an int, got {self.n_dof!r}")
        if self.n_dof < 1:
            raise ValueError(f"n_dof must be a positive int, got {self.n_dof!r}")
        types = (REVOLUTE,) * self.n_dof if self.joint_types is None else tuple(self.joint_types)
        if len(types) != self.n_dof:
            raise ValueError(f"joint_types must have length n_dof = {self.n_dof}, got {types!r}")
        for t in types:
            if t not in JOINT_TYPES:
                raise ValueError(f"joint_types entries must be one of {JOINT_TYPES}, got {t!r}")
        object.__setattr__(self, "joint_types", types)
        object.__setattr__(self, "name", str(self.name))
        self._check_at_zero()

    def _check_at_zero(self):
        """Evaluate T, U and M once at q = q̇ = 0: finite scalars and M(0) ≻ 0, else ValueError."""
        z = jnp.zeros(self.n_dof)
        for label, fun, args in (("T(q, dq)", self.T, (z, z)), ("U(q)", self.U, (z,))):
            try:  # tracing only (no compilation): catches shape errors in user code
                shape = jax.eval_shape(fun, *args).shape
            except Exception as exc:  # any failure of user code is a bad argument here
                raise ValueError(f"{label} failed at q = dq = 0 with n_dof = {self.n_dof}: "
                                 f"{type(exc).__name__}: {exc}") from exc
            if shape != ():
                raise ValueError(f"{label} must return a scalar, got shape {shape}")
        # One compiled call: eager evaluation of a Hessian dispatches every primitive separately.
        T0, U0, M0 = (np.asarray(v) for v in
                      jax.jit(lambda z: (self.T(z, z), self.U(z), self.M(z)))(z))
        for label, value in (("T(q, dq)", T0), ("U(q)", U0)):
            if not np.isfinite(value):
                raise ValueError(f"{label} must be finite at q = dq = 0, got {float(value)!r}")
        if not np.all(np.isfinite(M0)):
            raise ValueError(f"M(0) = ∂²T/∂q̇² must be finite, got {M0.tolist()}")
        if not np.allclose(M0, M0.T, rtol=1e-12, atol=1e-12 * np.max(np.abs(M0))):
            raise ValueError(f"M(0) = ∂²T/∂q̇² must be symmetric, got {M0.tolist()}")
        lam_min = float(np.linalg.eigvalsh(M0)[0])
        if not lam_min > 0.0:
            raise ValueError("M(0) = ∂²T/∂q̇² must be positive definite, got smallest eigenvalue "
                             f"{lam_min!r} of {M0.tolist()}")

    @property
    def n(self) -> int:
        return self.n_dof

    # `joint_types` is a dataclass field here, normalised to a tuple in __post_init__.

    def M(self, q):
        """M(q) = ∂²T/∂q̇² at q̇ = 0, [n] -> [n, n]."""
        # Forward over forward: for the few joints of a manipulator this is as cheap to run as
        # jax.hessian (forward over reverse) and much cheaper to compile, nested in C and Γ.
        dT_ddq = jax.jacfwd(self.T, argnums=1)
        return jax.jacfwd(dT_ddq, argnums=1)(q, jnp.zeros_like(q))

    def Cqd(self, q, dq):
        """C(q, q̇) q̇ = (∂²T/∂q̇∂q) q̇ − ∂T/∂q, [n], [n] -> [n] (eq. 93 without M q̈)."""
        dT_ddq = jax.jacfwd(self.T, argnums=1)
        # (∂/∂q ∂T/∂q̇) q̇ is one forward-mode directional derivative along q̇.
        _, mixed = jax.jvp(lambda qq: dT_ddq(qq, dq), (q,), (dq,))
        return mixed - jax.jacfwd(self.T, argnums=0)(q, dq)

    def g(self, q):
        """g(q) = ∂U/∂q, [n] -> [n] (eq. 1)."""
        return jax.jacfwd(self.U)(q)

    def kinetic_energy(self, q, dq):
        """T(q, q̇) [J], [n], [n] -> []."""
        return self.T(q, dq)

    def potential_energy(self, q):
        """U(q) [J], [n] -> []."""
        return self.U(q)
