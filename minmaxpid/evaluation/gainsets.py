"""Gain sets to evaluate, from every source ``minmaxpid evaluate`` accepts (pure I/O + checks).

    initial_gain_set(problem)                     the problem's [gains] as "initial"
    config_gain_sets(settings)                    the config's [evaluation.gains.<name>] tables
    gain_sets_from_json(spec, n)                  --gains FILE (or NAME=FILE)
    gain_set_from_option(text, n)                 --gain-set NAME=K_P1,…,K_Pn,K_D1,…,K_In
    collect_gain_sets(problem, settings, files=, options=)   all of them, in that order

A JSON gains file is one of

    (a) a ``minmaxpid tune`` result.json: {"gains": {"K_P", "K_D", "K_I"}, "preset", "status",
        "problem": {"Q", "R", ...}}; named after its folder (runs/robust/result.json ->
        "robust"), else its preset; its game weights Q, R go into the GainSet's ``weights``;
    (b) {"K_P": [n], "K_D": [n], "K_I": [n]} with an optional "name" (default: the file stem)
        and "source";
    (c) {name: {"K_P", "K_D", "K_I"[, "source"]}, ...}, which is also the "gain_sets" entry of
        an evaluation.json; an evaluation.json itself is read through its "gain_sets".

``--gains NAME=FILE`` renames the gain set of a file that holds one. Gains are the diagonals of
K_P (N·m/rad or N/m), K_D (N·m·s/rad or N·s/m), K_I (N·m/(rad·s) or N/(m·s)), n per joint, finite
and positive. Every error is a :class:`GainSetError` naming the file or option, the key and the
value; a name may be used once across all sources (a repeat with identical gains is dropped).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .evaluate import GainSet

__all__ = ["GainSetError", "check_unique", "collect_gain_sets", "config_gain_sets",
           "gain_set_from_option", "gain_sets_from_json", "initial_gain_set"]

_KEYS = ("K_P", "K_D", "K_I")


class GainSetError(ValueError):
    """A gain set given on the command line or in a file is invalid; the message names it."""


def _diagonal(where: str, key: str, value: Any, n: int) -> list[float]:
    """n finite, positive numbers (one gain per joint); errors name ``where`` and ``key``."""
    if not isinstance(value, list):
        raise GainSetError(f"{where}: {key} must be a list of n = {n} numbers (one per joint), "
                           f"got {value!r}")
    if len(value) != n:
        raise GainSetError(f"{where}: {key} must have n = {n} entries (one per joint; the robot "
                           f"has {n}), got {len(value)}: {value!r}")
    out = []
    for j, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise GainSetError(f"{where}: {key}[{j}] must be a number, got {v!r}")
        if not math.isfinite(v):
            raise GainSetError(f"{where}: {key}[{j}] must be finite, got {v!r}")
        if v <= 0:
            raise GainSetError(f"{where}: {key}[{j}] must be positive (a positive-definite "
                               f"diagonal gain), got {v!r}")
        out.append(float(v))
    return out


def _from_mapping(where: str, name: str, spec: Any, n: int, source: str,
                  extra: Sequence[str] = ()) -> GainSet:
    """{"K_P", "K_D", "K_I"} (plus the keys in ``extra``) -> a GainSet."""
    if not isinstance(spec, Mapping):
        raise GainSetError(f"{where}: must be an object with K_P, K_D, K_I, got {spec!r}")
    for key in spec:
        if key not in _KEYS and key not in extra:
            raise GainSetError(f"{where}: unknown key {key!r}; valid keys: "
                               f"{', '.join((*_KEYS, *extra))}")
    for key in _KEYS:
        if key not in spec:
            raise GainSetError(f"{where}: missing key {key!r} (a gain set needs K_P, K_D, K_I)")
    if not isinstance(name, str) or not name:
        raise GainSetError(f"{where}: a gain set needs a non-empty name, got {name!r}")
    k = np.concatenate([_diagonal(where, key, spec[key], n) for key in _KEYS])
    return GainSet(name, k, source=source)


def _source(text: str, spec: Mapping[str, Any]) -> str:
    """Where a gain set was read, and where it came from before (a re-run evaluation)."""
    before = spec.get("source")
    return f"{text}, from {before}" if isinstance(before, str) and before else text


def initial_gain_set(problem) -> GainSet:
    """The problem's [gains] (its k0 [3n]) as the gain set "initial"."""
    return GainSet("initial", problem.k0, source="config [gains]")


def config_gain_sets(settings) -> tuple[GainSet, ...]:
    """The named gain sets of an :class:`~minmaxpid.evaluation.settings.EvaluationSettings` (file order)."""
    return tuple(GainSet(name, gains.vector(), source=f'config [evaluation.gains."{name}"]')
                 for name, gains in settings.gains.items())


def _tuned_weights(where: str, text: str, data: Mapping[str, Any]) -> dict[str, Any] | None:
    """The game weights a tune result's gains were tuned with: its problem.Q and problem.R
    (the game's, e.g. R = 10⁻⁴·I for the robust preset), or None when the file has none."""
    problem = data.get("problem")
    if not isinstance(problem, Mapping) or "Q" not in problem or "R" not in problem:
        return None
    out: dict[str, Any] = {"preset": data.get("preset"), "file": text}
    for key in ("Q", "R"):
        try:
            m = np.asarray(problem[key], dtype=np.float64)
        except (TypeError, ValueError):
            m = None
        if m is None or m.ndim != 2 or m.shape[0] != m.shape[1] or not np.isfinite(m).all():
            raise GainSetError(f"{where}: problem.{key} must be a square matrix of finite "
                               f"numbers (the game's weights), got {problem[key]!r}")
        out[key] = m
    out["filter_time"] = float(problem.get("filter_time", 0.0))  # results before it had none
    return out


def gain_sets_from_json(spec: str | os.PathLike, n: int) -> tuple[GainSet, ...]:
    """The gain sets of one JSON file (forms (a)–(c) of the module docstring).

    Args:
        spec: the file name, or ``NAME=FILE`` to rename a file's only gain set (a name that
            is itself an existing file is read as a file).
        n: the robot's number of joints (each K_* has n entries).
    Raises:
        GainSetError: naming ``--gains`` and the file, for a missing or unreadable file, invalid
        JSON, an unknown layout, a missing K_*, a wrong length, a non-positive or NaN gain.
    """
    text = os.fspath(spec)
    rename = None
    if "=" in text and not Path(text).is_file():
        rename, text = text.split("=", 1)
        if not rename:
            raise GainSetError(f"--gains {spec}: the name before '=' is empty")
    where = f"--gains {text}"
    path = Path(text)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise GainSetError(f"{where}: gains file not found") from None
    except IsADirectoryError:
        raise GainSetError(f"{where}: is a directory, not a gains file") from None
    except OSError as err:
        raise GainSetError(f"{where}: cannot read the gains file ({err.strerror})") from None
    except UnicodeDecodeError as err:
        raise GainSetError(f"{where}: not UTF-8 text ({err.reason} at byte {err.start})") from None
    except json.JSONDecodeError as err:
        raise GainSetError(f"{where}: invalid JSON: {err}") from None
    if not isinstance(data, Mapping):
        raise GainSetError(f"{where}: expected a JSON object, got {type(data).__name__}")
    if "gains" in data:  # (a) a tune result
        status = data.get("status")
        if data["gains"] is None:
            raise GainSetError(f"{where}: the tune result has no tuned gains (status "
                               f"{status!r}: {data.get('reason', 'no reason given')})")
        name = path.absolute().parent.name or data.get("preset")
        source = f"{text} ({status})" if status else text
        g = _from_mapping(f"{where}: gains", name, data["gains"], n, source)
        found = [GainSet(g.name, g.k, source=g.source, weights=_tuned_weights(where, text, data))]
    elif any(key in data for key in _KEYS):  # (b) one plain gain set
        name = data.get("name", path.stem)
        found = [_from_mapping(where, name, data, n, _source(text, data),
                               ("name", "source"))]
    else:  # (c) name -> gain set, possibly as an evaluation.json's "gain_sets"
        table = data["gain_sets"] if isinstance(data.get("gain_sets"), Mapping) else data
        if not table or not all(isinstance(v, Mapping) for v in table.values()):
            raise GainSetError(
                f"{where}: not a gains file: expected a tune result.json ({{\"gains\": ...}}), "
                f"{{\"K_P\", \"K_D\", \"K_I\"}} or {{name: {{\"K_P\", \"K_D\", \"K_I\"}}}}; "
                f"got the keys {', '.join(map(repr, data)) or 'none'}")
        found = [_from_mapping(f"{where}: {name!r}", name, v, n, _source(f"{text} [{name}]", v),
                               ("source",))
                 for name, v in table.items()]
    if rename is not None:
        if len(found) != 1:
            raise GainSetError(f"--gains {spec}: NAME= renames one gain set; {text} has "
                               f"{len(found)}: {', '.join(g.name for g in found)}")
        found = [GainSet(rename, found[0].k, source=found[0].source, weights=found[0].weights)]
    return tuple(found)


def gain_set_from_option(text: str, n: int) -> GainSet:
    """``NAME=K_P1,…,K_Pn,K_D1,…,K_Dn,K_I1,…,K_In`` (3n numbers) -> a GainSet.

    Raises:
        GainSetError: naming ``--gain-set`` and the text, for a missing name, a count other
        than 3n, a non-number, a non-finite or non-positive gain.
    """
    where = f"--gain-set {text!r}"
    name, sep, values = text.partition("=")
    if not sep or not name.strip():
        raise GainSetError(f"{where}: expected NAME=K_P1,...,K_I{n} (a name, '=', then "
                           f"3n = {3 * n} comma-separated numbers)")
    parts = [p.strip() for p in values.split(",")]
    if len(parts) != 3 * n:
        raise GainSetError(f"{where}: needs 3n = {3 * n} numbers (K_P, K_D, K_I for each of "
                           f"the {n} joints, in that order), got {len(parts)}")
    numbers = []
    for i, p in enumerate(parts):
        try:
            numbers.append(float(p))
        except ValueError:
            raise GainSetError(f"{where}: number {i + 1} ({p!r}) is not a number") from None
    diag = {key: _diagonal(where, key, numbers[i * n:(i + 1) * n], n)
            for i, key in enumerate(_KEYS)}
    return GainSet(name.strip(), np.concatenate([diag[key] for key in _KEYS]),
                   source="--gain-set")


def check_unique(gain_sets: Iterable[GainSet]) -> tuple[GainSet, ...]:
    """The gain sets in order, each name once: a repeat with the very same gains is dropped
    (so an evaluation.json's gain sets re-run beside the config that made them); a name used
    twice for different gains is a GainSetError naming both sources."""
    seen: dict[str, GainSet] = {}
    for g in gain_sets:
        if g.name in seen and np.array_equal(g.k, seen[g.name].k):
            continue
        if g.name in seen:
            raise GainSetError(
                f"gain set name {g.name!r} is used twice: by {seen[g.name].source} and by "
                f"{g.source}; names must be distinct (rename one: --gains NAME=FILE, the "
                f"\"name\" key of a gains file, or another --gain-set NAME)")
        seen[g.name] = g
    return tuple(seen.values())


def collect_gain_sets(problem, settings=None, *, files: Sequence[str | os.PathLike] = (),
                      options: Sequence[str] = ()) -> tuple[GainSet, ...]:
    """Every gain set to evaluate: "initial" (the problem's [gains]), then the config's
    [evaluation.gains] (``settings``), then each --gains file, then each --gain-set option.

    Raises:
        GainSetError: from any source, or for a name used twice.
    """
    n = problem.n
    out = [initial_gain_set(problem)]
    if settings is not None:
        out += config_gain_sets(settings)
    for spec in files:
        out += gain_sets_from_json(spec, n)
    out += [gain_set_from_option(text, n) for text in options]
    return check_unique(out)
