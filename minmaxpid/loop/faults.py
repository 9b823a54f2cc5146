"""Sensor-fault model, eqs. (7)–(8).

    q̄ = q + F_p φ_p,        q̄̇ = q̇ + F_v φ_v

φ = [φ_p; φ_v] stacks the fault channels: s_p position channels and s_v velocity channels,
so F_p is [n, s_p] and F_v is [n, s_v]. The paper never states F_p, F_v; the default is the
identity (n position and n velocity channels, as its Figure 7 shows; docs/formulation.md §2).
φ_p is in the unit of the faulty position reading (rad or m), φ_v in rad/s or m/s.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .._jax import jnp


def as_fault_matrix(name: str, spec: Any, n: int) -> np.ndarray:
    """A number s means s·I (n×n); a matrix means itself ([n, s], s ≥ 1 channels).

    Raises ValueError/TypeError naming ``name`` for a wrong shape, NaN/inf or a non-number.
    """
    if isinstance(spec, bool):
        raise TypeError(f"{name} must be a number or a matrix, got {spec!r}")
    if isinstance(spec, (int, float)):
        value = float(spec)
        if not np.isfinite(value):
            raise ValueError(f"{name} must be finite, got {spec!r}")
        return value * np.eye(n)
    try:
        mat = np.array(spec, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number or an n×s matrix of numbers, got {spec!r}") from None
    if mat.ndim != 2 or mat.shape[0] != n or mat.shape[1] < 1:
        raise ValueError(f"{name} must be a number or a matrix with {n} rows (one per joint), "
                         f"got shape {mat.shape}")
    if not np.all(np.isfinite(mat)):
        raise ValueError(f"{name} must be finite, got {mat.tolist()}")
    return mat


@dataclasses.dataclass(frozen=True, eq=False)
class FaultModel:
    """Where the fault channels enter the measurements (eqs. 7–8).

    Attributes:
        F_p: [n, s_p] position-fault distribution matrix.
        F_v: [n, s_v] velocity-fault distribution matrix.
    """

    F_p: np.ndarray
    F_v: np.ndarray

    # Equal by value, so that identical problems share compiled code (jit static arguments).
    def _key(self):
        return (np.asarray(self.F_p).tobytes(), np.asarray(self.F_p).shape,
                np.asarray(self.F_v).tobytes(), np.asarray(self.F_v).shape)

    def __eq__(self, other):
        return type(other) is type(self) and self._key() == other._key()

    def __hash__(self):
        return hash(self._key())

    def __post_init__(self):
        F_p = np.asarray(self.F_p, dtype=np.float64)
        F_v = np.asarray(self.F_v, dtype=np.float64)
        if F_p.ndim != 2 or F_v.ndim != 2 or F_p.shape[0] != F_v.shape[0]:
            raise ValueError(f"F_p and F_v must be matrices with the same number of rows, "
                             f"got shapes {F_p.shape} and {F_v.shape}")
        for name, mat in (("F_p", F_p), ("F_v", F_v)):
            if not np.all(np.isfinite(mat)):
                raise ValueError(f"{name} must be finite, got {mat.tolist()}")
        F_p.setflags(write=False)
        F_v.setflags(write=False)
        object.__setattr__(self, "F_p", F_p)
        object.__setattr__(self, "F_v", F_v)

    @classmethod
    def from_spec(cls, n: int, F_p: Any = 1.0, F_v: Any = 1.0) -> "FaultModel":
        """Build from config values: a number (multiple of I) or a matrix for each."""
        return cls(as_fault_matrix("F_p", F_p, n), as_fault_matrix("F_v", F_v, n))

    @property
    def n(self) -> int:
        return self.F_p.shape[0]

    @property
    def s_p(self) -> int:
        """Number of position-fault channels."""
        return self.F_p.shape[1]

    @property
    def s_v(self) -> int:
        """Number of velocity-fault channels."""
        return self.F_v.shape[1]

    @property
    def n_phi(self) -> int:
        """Number of fault channels, s_p + s_v (2n by default)."""
        return self.s_p + self.s_v

    def channel_names(self) -> list[str]:
        """Names of the channels in φ's order: phi_p1.., phi_v1.. ."""
        return ([f"phi_p{j + 1}" for j in range(self.s_p)]
                + [f"phi_v{j + 1}" for j in range(self.s_v)])

    def split(self, phi):
        """φ [n_phi] -> (φ_p [s_p], φ_v [s_v])."""
        return phi[: self.s_p], phi[self.s_p:]

    def offsets(self, phi):
        """Measurement offsets (F_p φ_p [n], F_v φ_v [n]) added to q and q̇ (eqs. 7–8)."""
        phi_p, phi_v = self.split(phi)
        return jnp.asarray(self.F_p) @ phi_p, jnp.asarray(self.F_v) @ phi_v

    def measured(self, q, dq, phi):
        """Faulty readings (q̄, q̄̇), eqs. (7)–(8)."""
        dp, dv = self.offsets(phi)
        return q + dp, dq + dv
