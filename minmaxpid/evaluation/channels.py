"""Fault channels: names ("p2", "v1") and the joint whose own sensor each channel is.

A fault channel c is a component of φ = [φ_p; φ_v] (eqs. 7–8): ``"p<j>"`` is φ_p,j (a position
channel, 1-based), ``"v<j>"`` is φ_v,j. Channel c is joint j's own sensor when its column of F_p
(or F_v) is the unit vector e_j; reading faults (:mod:`.faults`) need that.
"""

from __future__ import annotations

import re

import numpy as np

__all__ = ["channel_index", "channel_name", "reading_joints"]

_CHANNEL = re.compile(r"^([pv])([1-9][0-9]*)$")


def channel_index(name: str, s_p: int, s_v: int) -> int:
    """"p3" -> 2, "v1" -> s_p; raises ValueError naming the channel and the valid ones."""
    match = _CHANNEL.match(name) if isinstance(name, str) else None
    valid = f"p1..p{s_p}, v1..v{s_v}"
    if match is None:
        raise ValueError(f"channel must be 'p<j>' (position fault) or 'v<j>' (velocity fault), "
                         f"got {name!r}; valid: {valid}")
    kind, j = match.group(1), int(match.group(2))
    count = s_p if kind == "p" else s_v
    if j > count:
        raise ValueError(f"channel {name!r} does not exist; valid: {valid}")
    return j - 1 if kind == "p" else s_p + j - 1


def channel_name(index: int, s_p: int) -> str:
    """Inverse of :func:`channel_index`."""
    return f"p{index + 1}" if index < s_p else f"v{index - s_p + 1}"


def reading_joints(F_p: np.ndarray, F_v: np.ndarray) -> list[int | None]:
    """For each fault channel, the joint whose own sensor it is, or None.

    Channel c is joint j's sensor when its column of F_p (c < s_p) or F_v is the unit vector
    e_j: only then can a reading fault (gain drop, dropout) be expressed through φ_c.
    """
    out: list[int | None] = []
    for F in (np.asarray(F_p), np.asarray(F_v)):
        for col in F.T:
            nonzero = np.flatnonzero(col)
            out.append(int(nonzero[0]) if nonzero.size == 1 and col[nonzero[0]] == 1.0 else None)
    return out
