"""Result files of a validation (``minmaxpid validate``, and after ``tune``/``paper``).

    validation_record(validation, problem=, ...) -> the dict written as validation.json
    write_validation(out_dir, validation, record, evaluation_record, problem)

Files: validation.json (status, certificate, margins per scenario and Monte Carlo draw, the
worst case replayed, the discretisation gaps, where the tuned gains do worse, and the scenarios
scaled to the worst case's fault energy, ``scaled``, when asked for), validation.md
(:mod:`.validation_md`), replay.png (the worst case: discrete against continuous), and every
file of the evaluation (:mod:`.evaluation`: evaluation.json, evaluation.md, figures).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .evaluation import FIXED_FILES, build_evaluation
from .evaluation_plots import plot_replay
from .falsify import FALSIFY_FILES, write_falsification
from .outputs import json_ready, write_json, write_tree
from .validation_md import COMPARED, validation_markdown

if TYPE_CHECKING:
    from ..problem import Problem
    from ..validation import Validation

__all__ = ["COMPARED", "VALIDATION_FILES", "validation_record", "worse_than", "write_validation"]

SCHEMA = "minmaxpid.validation/1"
VALIDATION_FILES = ("validation.json", "validation.md", "replay.png")


def _margin(m) -> dict[str, Any] | None:
    return None if m is None else m.as_dict()


def worse_than(results: Mapping[str, Mapping[str, Mapping[str, Any]]], tuned: str,
               keys: Sequence[str] = COMPARED) -> list[dict[str, Any]]:
    """Every (scenario, metric) where some baseline beats the tuned gains by more than 1 %.

    Args: results: scenario -> gain set -> metrics (an evaluation record's ``results``).
    Returns: [{scenario, metric, tuned, best, best_value, ratio}] — ratio = tuned / best.
    """
    out = []
    for scenario, row in results.items():
        mine = row.get(tuned)
        if mine is None:
            continue
        for key in keys:
            others = {g: m[key] for g, m in row.items()
                      if g != tuned and m["bounded"] and m.get(key) is not None}
            if not others:
                continue
            best = min(others, key=others.get)
            if not mine["bounded"] or mine.get(key) is None:
                out.append({"scenario": scenario, "metric": key, "tuned": None, "best": best,
                            "best_value": others[best], "ratio": None})
            elif mine[key] > 1.01 * others[best] and mine[key] - others[best] > 1e-12:
                out.append({"scenario": scenario, "metric": key, "tuned": mine[key],
                            "best": best, "best_value": others[best],
                            "ratio": mine[key] / others[best] if others[best] else None})
    return out


def _monte_carlo(validation: "Validation") -> dict[str, Any] | None:
    mc = validation.evaluation.monte_carlo
    if mc is None or validation.certificate is None:
        return None
    margins = validation.monte_carlo_margins
    classes = [s.fault_class for s in mc.scenarios]
    by_class: dict[str, dict[str, Any]] = {}
    for cls, m in zip(classes, margins):
        entry = by_class.setdefault(cls, {"draws": 0, "held": 0, "min_relative": None})
        entry["draws"] += 1
        entry["held"] += int(m.held)
        if m.relative is not None:
            low = entry["min_relative"]
            entry["min_relative"] = m.relative if low is None else min(low, m.relative)
    return {"draws": len(margins), "held": sum(m.held for m in margins),
            "causes": {c: sum(1 for m in margins if not m.held and (m.cause or m.verdict) == c)
                       for c in sorted({m.cause or m.verdict for m in margins if not m.held})},
            "by_class": by_class,
            "margins": [m.margin for m in margins], "relative": [m.relative for m in margins],
            "verdicts": [m.verdict for m in margins], "causes_per_draw": [m.cause for m in margins]}


def _scaled(validation: "Validation") -> dict[str, Any] | None:
    """The scenarios scaled to the worst case's fault energy (None when not asked for)."""
    sc = validation.scaled
    if sc is None:
        return None

    def case(c) -> dict[str, Any]:
        return {"class": c.fault_class, "phi2": c.phi2, "skipped": c.skipped or None,
                "runs": [r.as_dict() for r in c.runs]}
    runs = sc.runs()
    low = sc.smallest()
    causes: dict[str, int] = {}
    for _, r in runs:
        if not r.margin.held:
            key = r.margin.cause or r.margin.verdict
            causes[key] = causes.get(key, 0) + 1
    return {"target_phi2": sc.target, "multiples": list(sc.multiples), "reason": sc.reason or None,
            "scenarios": {c.name: case(c) for c in sc.cases if not c.monte_carlo},
            "monte_carlo": [{"name": c.name, **case(c)} for c in sc.cases if c.monte_carlo],
            "runs": len(runs), "held": sum(r.margin.held for _, r in runs), "causes": causes,
            "beyond_peak": sum(1 for _, r in runs if r.beyond),
            "skipped": sum(1 for c in sc.cases if c.skipped),
            "smallest": None if low is None else {
                "scenario": low[0].name, "monte_carlo": low[0].monte_carlo,
                "multiple": low[1].multiple, "scale": low[1].scale,
                "margin": low[1].margin.margin, "relative": low[1].margin.relative,
                "verdict": low[1].margin.verdict, "beyond_peak": list(low[1].beyond)}}


def validation_record(validation: "Validation", *, problem: "Problem",
                      evaluation_record: Mapping[str, Any], result: str | None = None,
                      nominal: Mapping[str, Any] | None = None, version: str | None = None,
                      timing: Mapping[str, float] | None = None) -> dict[str, Any]:
    """The content of validation.json.

    Args:
        validation: from :func:`~minmaxpid.validation.validate`.  problem: the game's problem.
        evaluation_record: the evaluation's record (its ``results`` feed the comparison).
        result: the result.json validated, for the record.  nominal: how the nominal gains
        were found (status, reason, J, iterations, seconds), if they were.
    """
    cert, rep = validation.certificate, validation.replay
    certificate = None
    if cert is not None:
        certificate = {"mu": cert.mu, "gamma": float(np.sqrt(cert.mu)), "J": cert.J,
                       "P0": cert.P0, "phi_peak": cert.phi_peak,
                       "allowance": cert.discretisation,
                       "inequality": "||z||^2 <= J + mu (||phi||^2 + delta' P0 delta), "
                                     "z = (Q^1/2 q_hat, R^1/2 u), over [0, t_f]"}
    replay = None
    if rep is not None:
        every = max(1, (rep.t.size - 1) // 400)  # the error curve, thinned for the file
        replay = {**rep.summary(), "t": rep.t[::every], "error": rep.error[::every],
                  "margin": _margin(validation.replay_margin)}
    tuned = validation.tuned
    return {
        "schema": SCHEMA,
        "status": validation.status,
        "reason": validation.reason,
        "result": result,
        "tuned": tuned,
        "robot": problem.robot.name,
        "t_f": problem.horizon.t_f, "N": problem.horizon.N, "scheme": problem.scheme_name,
        "quadrature": problem.quadrature,
        "weights": {"Q": problem.weights.Q, "R": problem.weights.R},
        "certificate": certificate,
        "discretisation": validation.discretisation,
        "margins": {name: _margin(m) for name, m in validation.margins.items()},
        "reference_margin": _margin(validation.reference_margin),
        "ray": [{"scale": sc, **m.as_dict()} for sc, m in validation.ray],
        "scaled": _scaled(validation),
        "monte_carlo": _monte_carlo(validation),
        "replay": replay,
        "gain_sets": evaluation_record["gain_sets"],
        "slowest_pole": {name: {"re": lam.real, "im": lam.imag}
                         for name, lam in validation.poles.items()},
        "nominal_tuning": nominal,
        "worse": [] if tuned is None else worse_than(evaluation_record["results"], tuned),
        "worse_monte_carlo": [] if tuned is None else _worse_mc(evaluation_record, tuned),
        "evaluation": "evaluation.json",
        "files": [*VALIDATION_FILES[:2], *(["replay.png"] if rep is not None else [])],
        "minmaxpid_version": version,
        "timing": {"seconds": validation.seconds, **(timing or {})},
    }


def _worse_mc(evaluation_record: Mapping[str, Any], tuned: str) -> list[dict[str, Any]]:
    """(class, metric) where a baseline's Monte Carlo median beats the tuned gains' by > 1 %."""
    mc = evaluation_record["monte_carlo"]
    if mc is None:
        return []
    medians = {cls: {g: {k: stats[g][k].get("median") for k in COMPARED} for g in stats}
               for cls, stats in mc["by_class"].items()}
    rows = worse_than({f"monte carlo, {cls}": {g: {**v, "bounded": True} for g, v in m.items()}
                       for cls, m in medians.items()}, tuned)
    return rows


def build_validation(tmp: Path, validation: "Validation", record: Mapping[str, Any],
                     evaluation_record: Mapping[str, Any], problem: "Problem",
                     falsification=None) -> None:
    """Write validation.json, validation.md, replay.png and the evaluation's files into ``tmp``
    (and falsify.json, falsify.png for ``falsification`` = (Falsification, its record))."""
    build_evaluation(tmp, validation.evaluation, evaluation_record, problem)
    if falsification is not None:
        write_falsification(tmp, *falsification, problem)
    write_json(tmp / "validation.json", record)
    if validation.replay is not None:
        plot_replay(validation.replay, tmp / "replay.png",
                    joint_types=tuple(problem.robot.joint_types),
                    title=f"Worst case replayed — {problem.robot.name}")
    (tmp / "validation.md").write_text(
        validation_markdown(json_ready(record), json_ready(evaluation_record)), encoding="utf-8")


def write_validation(out_dir: str | os.PathLike, validation: "Validation",
                     record: Mapping[str, Any], evaluation_record: Mapping[str, Any],
                     problem: "Problem", falsification=None) -> list[Path]:
    """Write every file into ``out_dir``, all or none (see :func:`.outputs.write_tree`)."""
    out = Path(out_dir)
    old = tuple(p.name for p in out.glob("responses_*.png")) if out.is_dir() else ()
    return write_tree(out, lambda tmp: build_validation(tmp, validation, record,
                                                        evaluation_record, problem,
                                                        falsification),
                      stale=VALIDATION_FILES + FALSIFY_FILES + FIXED_FILES + old)
