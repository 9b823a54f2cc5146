"""Tuned gains held at their bounds, named and explained (for status lines and reports).

    gain_names(n)                                   -> ["K_P1", …, "K_Pn", "K_D1", …, "K_In"]
    gains_at_bounds(k, k0, active, floor, ceiling)  -> [{"gain", "index", "value", "bound",
                                                         "limit", "factor", "meaning"}]
    status_line(status, at_bounds)                  -> "converged — K_I1 at its lower bound
                                                         (1e-3 × initial: integral action removed)"

The saddle solver keeps each gain within [floor·k0_j, ceiling·k0_j] (NewtonOptions gain_floor,
gain_ceiling: 10⁻³ and 10³ by default). A gain the gradient holds at a bound is *active*
(``Saddle.checks["active_bounds"]``, indices into k = [K_P; K_D; K_I], 3n): the stationarity
and minimum tests then apply to the free gains only, so the status may be "converged" although
the game would take that gain further. At the lower bound the gain stands for "none": K_I at
10⁻³·K_I0 is integral action removed. The status line says so next to the status.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["DEFAULT_CEILING", "DEFAULT_FLOOR", "factor_text", "gain_names", "gains_at_bounds",
           "status_line"]

DEFAULT_FLOOR, DEFAULT_CEILING = 1e-3, 1e3  # = NewtonOptions' defaults (results without them)
_ACTION = {"K_P": "proportional action", "K_D": "derivative action (damping)",
           "K_I": "integral action"}


def gain_names(n: int) -> list[str]:
    """Names of the 3n entries of k = [K_P; K_D; K_I]: K_P1..K_Pn, K_D1..K_Dn, K_I1..K_In."""
    return [f"{kind}{j + 1}" for kind in ("K_P", "K_D", "K_I") for j in range(n)]


def factor_text(x: float) -> str:
    """1e-3 for 0.001, 1e3 for 1000, else 4 significant digits."""
    e = round(math.log10(x))
    return f"1e{e}" if math.isclose(x, 10.0 ** e, rel_tol=1e-9) else f"{x:.4g}"


def gains_at_bounds(k, k0, active: Sequence[int], floor: float = DEFAULT_FLOOR,
                    ceiling: float = DEFAULT_CEILING) -> list[dict[str, Any]]:
    """The active gains with their bound.

    Args:
        k [3n]: the tuned gains.  k0 [3n]: the initial gains (the bounds are relative to them).
        active: indices into k held at a bound (``checks["active_bounds"]``).
        floor, ceiling: the relative bounds (limit = floor·k0_j or ceiling·k0_j).
    Returns:
        One dict per active gain, in index order: gain (e.g. "K_I1"), index, value k_j,
        bound ("lower" or "upper": the nearer one), limit (the bound's value, same unit as the
        gain), factor (floor or ceiling), meaning (in words, e.g. "integral action removed").
    Raises:
        ValueError: k and k0 of different shapes, not 3n long, or an index outside k.
    """
    k, k0 = np.asarray(k, dtype=np.float64), np.asarray(k0, dtype=np.float64)
    if k.shape != k0.shape or k.ndim != 1 or k.size % 3:
        raise ValueError(f"k and k0 must both be [3n], got shapes {k.shape} and {k0.shape}")
    names = gain_names(k.size // 3)
    out = []
    for j in sorted(int(i) for i in active):
        if not 0 <= j < k.size:
            raise ValueError(f"active bound index {j} is outside k (3n = {k.size})")
        lower = abs(math.log(k[j] / (floor * k0[j]))) <= abs(math.log(k[j] / (ceiling * k0[j])))
        factor = floor if lower else ceiling
        kind = names[j][:3]
        meaning = (f"{_ACTION[kind]} removed" if lower else
                   "the bound, not the game, sets this gain")
        out.append({"gain": names[j], "index": j, "value": float(k[j]),
                    "bound": "lower" if lower else "upper", "limit": float(factor * k0[j]),
                    "factor": factor, "meaning": meaning})
    return out


def status_line(status: str, at_bounds: Sequence[dict[str, Any]]) -> str:
    """The status, with each gain at a bound after a dash: "converged — K_I1 at its lower bound
    (1e-3 × initial: integral action removed)"; the status alone when none is."""
    if not at_bounds:
        return status
    parts = [f"{b['gain']} at its {b['bound']} bound ({factor_text(b['factor'])} × initial: "
             f"{b['meaning']})" for b in at_bounds]
    return f"{status} — " + "; ".join(parts)
