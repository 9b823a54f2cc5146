"""Decentralised PID gains: the 3n positive diagonals k = [diag K_P; diag K_D; diag K_I].

docs/formulation.md §2: the paper's vec(·) in (44) would suggest 27 entries for 3 DOF; the gains are
diagonal, so k has 3n numbers. Units per joint j: K_P in N·m/rad or N/m, K_D in N·m·s/rad or
N·s/m, K_I in N·m/(rad·s) or N/(m·s).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np


def _diagonal(name: str, value: Any, n: int | None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a list of numbers, got {value!r}") from None
    if arr.ndim == 2 and arr.shape[0] == arr.shape[1]:
        off = arr - np.diag(np.diag(arr))
        if np.any(off != 0.0):
            raise ValueError(f"{name} must be diagonal (decentralised PID), got {arr.tolist()}")
        arr = np.diag(arr).copy()
    if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
        want = f"{n} numbers (one per joint)" if n is not None else "a 1-D list"
        raise ValueError(f"{name} must be {want}, got shape {arr.shape}: {arr.tolist()}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    if np.any(arr <= 0.0):
        raise ValueError(f"{name} must be positive (positive-definite diagonal gain), "
                         f"got diag({', '.join(f'{v:g}' for v in arr)})")
    arr.setflags(write=False)
    return arr


@dataclasses.dataclass(frozen=True, eq=False)
class Gains:
    """Diagonals of K_P, K_D, K_I, each [n], all finite and > 0 (eqs. 11–13)."""

    K_P: np.ndarray
    K_D: np.ndarray
    K_I: np.ndarray

    def __post_init__(self):
        K_P = _diagonal("K_P", self.K_P, None)
        n = K_P.shape[0]
        object.__setattr__(self, "K_P", K_P)
        object.__setattr__(self, "K_D", _diagonal("K_D", self.K_D, n))
        object.__setattr__(self, "K_I", _diagonal("K_I", self.K_I, n))

    @property
    def n(self) -> int:
        return self.K_P.shape[0]

    def vector(self) -> np.ndarray:
        """k = [K_P; K_D; K_I], [3n]."""
        return np.concatenate([self.K_P, self.K_D, self.K_I])

    @classmethod
    def from_vector(cls, k, n: int | None = None) -> "Gains":
        """Inverse of :meth:`vector`; validates the result."""
        k = np.asarray(k, dtype=np.float64).reshape(-1)
        if n is None:
            if k.shape[0] % 3:
                raise ValueError(f"k must have 3n entries, got {k.shape[0]}")
            n = k.shape[0] // 3
        if k.shape[0] != 3 * n:
            raise ValueError(f"k must have 3n = {3 * n} entries, got {k.shape[0]}")
        return cls(k[:n], k[n:2 * n], k[2 * n:])

    def as_dict(self) -> dict[str, list[float]]:
        return {"K_P": self.K_P.tolist(), "K_D": self.K_D.tolist(), "K_I": self.K_I.tolist()}
