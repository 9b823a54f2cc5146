"""Which weights Q, R an evaluation judges its gain sets with (``minmaxpid evaluate --weights``).

    judging_weights(problem, gain_sets, choice=None) -> (Weights, record)
    weights_line(record) -> the line printed by ``minmaxpid evaluate``

The metrics of z = (Q^½ q̂, R^½ u) (‖z − z⁰‖²/‖φ‖², Δ‖z‖²/‖φ‖²) depend on Q [n, n] and R [n, n].
A gain set read from a ``minmaxpid tune`` result.json carries the weights of the game it was
tuned with (:attr:`GainSet.weights`: the robust preset's R = 10⁻⁴·diag(1/ū²) by Bryson's rule,
the paper preset's R = I), which are not the problem file's [weights] (Q = R = I by default).
Judging such gains with other weights compares them on a cost they were not tuned for, so:

* ``choice=None`` (default): the tune results' weights when every tune result among the gain
  sets has the same ones, the problem's weights when there is no tune result; tune results with
  different weights are a :class:`WeightsError` (choose one explicitly).
* ``"problem"``: the problem's (config's) [weights], whatever the gain sets.
* ``"result"``: the weights of the first tune result (in the order given), even when others
  differ (the record lists every result's weights).

The record, written into evaluation.json as ``weights``, is {"source": "problem config" or
"result.json game (<preset> preset)", "Q", "R", "choice", "results": [{"gain_set", "file",
"preset", "same": bool}]}.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..objective import Weights
from .evaluate import GainSet

__all__ = ["WEIGHT_CHOICES", "WeightsError", "judging_weights", "weights_line"]

WEIGHT_CHOICES = ("problem", "result")


class WeightsError(ValueError):
    """The weights to judge with cannot be chosen (bad --weights value, mixed tune results)."""


def _same(a: dict, b: dict) -> bool:
    return np.array_equal(a["Q"], b["Q"]) and np.array_equal(a["R"], b["R"])


def _describe(w: dict) -> str:
    return (f"{w['file']} ({w.get('preset') or 'unknown'} preset: Q = {_short(w['Q'])}, "
            f"R = {_short(w['R'])})")


def _short(m) -> str:
    """diag(...) or 'c·I' for a diagonal matrix, else its rows (for messages)."""
    m = np.asarray(m)
    if np.array_equal(m, np.diag(np.diag(m))):
        d = np.diag(m)
        return f"{d[0]:g}·I" if np.all(d == d[0]) else "diag(" + ", ".join(f"{v:g}" for v in d) + ")"
    return np.array2string(m, separator=", ")


def judging_weights(problem, gain_sets: Sequence[GainSet],
                    choice: str | None = None) -> tuple[Weights, dict[str, Any]]:
    """The weights to judge ``gain_sets`` with, and the record saying where they come from.

    Args:
        problem: the problem file's problem (its ``weights`` are the "problem config" ones).
        gain_sets: the gain sets to evaluate; those from a tune result have ``weights``.
        choice: None, "problem" or "result" (see the module docstring).
    Raises:
        WeightsError: naming --weights and the value for an unknown choice or for "result"
        without a tune result; naming the files for tune results with different weights
        (choice None); Q or R of a result that is not n×n for this robot.
    """
    if choice is not None and choice not in WEIGHT_CHOICES:
        raise WeightsError(f"--weights must be one of {', '.join(WEIGHT_CHOICES)}, got {choice!r}")
    tuned = [g for g in gain_sets if g.weights is not None]
    n = problem.n
    for g in tuned:
        for key in ("Q", "R"):
            if np.shape(g.weights[key]) != (n, n):
                raise WeightsError(f"--gains {g.weights['file']}: problem.{key} must be {n}×{n} "
                                   f"for this robot ({n} joints), got shape "
                                   f"{np.shape(g.weights[key])}")
    mixed = any(not _same(g.weights, tuned[0].weights) for g in tuned[1:])
    if choice == "result" and not tuned:
        raise WeightsError("--weights result: no --gains FILE is a minmaxpid tune result.json "
                           "(the only files that record the weights their gains were tuned with)")
    if choice is None and mixed:
        listed = "; ".join(f"{g.name!r} from {_describe(g.weights)}" for g in tuned)
        raise WeightsError(
            f"--gains: the tune results were tuned with different weights ({listed}); judging "
            "them with one set of weights favours one of them, so choose it explicitly: "
            "--weights problem (the config's [weights]) or --weights result (the first result's)")
    results = [{"gain_set": g.name, "file": g.weights["file"], "preset": g.weights.get("preset"),
                "same": _same(g.weights, tuned[0].weights)} for g in tuned]
    if choice == "problem" or not tuned:
        w = problem.weights
        source = "problem config"
    else:
        first = tuned[0].weights
        w = Weights(np.asarray(first["Q"], dtype=np.float64),
                    np.asarray(first["R"], dtype=np.float64))
        source = f"result.json game ({first.get('preset') or 'unknown'} preset)"
    return w, {"source": source, "Q": np.asarray(w.Q), "R": np.asarray(w.R),
               "choice": choice or "default", "results": results}


def weights_line(record: dict[str, Any]) -> str:
    """One line for the terminal: which weights judge the gain sets."""
    files = sorted({r["file"] for r in record["results"]
                    if r["same"] and record["source"] != "problem config"})
    where = f" of {', '.join(files)}" if files else ""
    return (f"weights: {record['source']}{where}: Q = {_short(record['Q'])}, "
            f"R = {_short(record['R'])} (z = (Q^½q̂, R^½u))")
