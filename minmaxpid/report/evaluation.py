"""Result files of an evaluation (``minmaxpid evaluate``), written all-or-nothing.

    evaluation_record(evaluation, problem=, scenario_set=, options=, ...)  -> evaluation.json's dict
    write_evaluation(out_dir, evaluation, record, problem)

Files (:func:`evaluation_files`):

    evaluation.json          schema, config, t_f, gain sets, simulator options, scenarios with
                             their faults, results {scenario: {gain set: metrics}}, nominal
                             {gain set: metrics of its fault-free run}, monte_carlo (draws,
                             summary, by_class, per-sample scalar metrics), runs (unbounded and
                             failed), timing. Plain JSON: null for NaN/inf and for "no value".
    evaluation.md            the same in words and tables (:mod:`.evaluation_md`)
    responses_<slug>.png     per scenario: q̂_j(t) of each gain set and the fault signals φ
    montecarlo.png           box plots of the Monte Carlo's scalar metrics (with a Monte Carlo)
    montecarlo_by_class.png  ‖q̂‖_L2 and ‖z−z⁰‖²/‖φ‖² per fault class (with a Monte Carlo)

The Monte Carlo's per-sample metrics are stored by column, ``metrics[gain set][key]`` = one
value per draw (the scalar keys of METRICS, "bounded", "status", "reason"), to keep the file
small; the draws themselves (name, class, faults) are in ``monte_carlo.scenarios``.
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..evaluation.faults import reading_joints
from ..evaluation.metrics import METRICS, SETTLING_BAND, response_metrics
from .evaluation_md import evaluation_markdown
from .evaluation_plots import plot_montecarlo, plot_montecarlo_by_class, plot_scenario_responses
from .outputs import json_ready, write_json, write_tree
from .plots import _UNITS

if TYPE_CHECKING:
    from ..evaluation.evaluate import Evaluation, EvaluationOptions
    from ..evaluation.scenarios import ScenarioSet
    from ..problem import Problem

__all__ = ["SAMPLE_KEYS", "SCHEMA", "build_evaluation", "channel_labels", "evaluation_files",
           "evaluation_record", "slugs", "write_evaluation"]

SCHEMA = "minmaxpid.evaluation/1"
FIXED_FILES = ("evaluation.json", "evaluation.md", "montecarlo.png", "montecarlo_by_class.png")
#: What each Monte Carlo draw keeps (the lists per joint and channel are left out).
SAMPLE_KEYS = (*METRICS, "peak_error", "peak_torque", "steady_state_error", "bounded", "status",
               "reason")


def slugs(names: Iterable[str]) -> dict[str, str]:
    """Name -> a distinct file-name-safe slug: lower case, [a-z0-9_-], "_" for the rest
    ("bias all positions" -> "bias_all_positions"); a clash gets "_2", "_3", ..."""
    out: dict[str, str] = {}
    used: set[str] = set()
    for name in names:
        base = re.sub(r"[^a-z0-9_-]+", "_", name.lower()).strip("_-")[:60] or "scenario"
        slug, i = base, 1
        while slug in used:
            i += 1
            slug = f"{base}_{i}"
        used.add(slug)
        out[name] = slug
    return out


def _gains(k, n: int, source: str) -> dict[str, Any]:
    return {"K_P": k[:n].tolist(), "K_D": k[n:2 * n].tolist(), "K_I": k[2 * n:].tolist(),
            "source": source}


def _scenario(s, descriptions: Mapping[str, str] | None = None) -> dict[str, Any]:
    out = {"name": s.name, "class": s.fault_class, "faults": [f.params() for f in s.faults]}
    if descriptions and s.name in descriptions:
        out["description"] = descriptions[s.name]
    return out


def channel_labels(problem: "Problem") -> list[str]:
    """Per fault channel "p1 (rad)": the joint's unit where the channel is its own sensor."""
    faults = problem.faults
    joints = reading_joints(faults.F_p, faults.F_v)
    out = []
    for c, name in enumerate(faults.channel_names()):
        j, which = joints[c], (0 if c < faults.s_p else 1)
        unit = (_UNITS[problem.robot.joint_types[j]][which] if j is not None else
                ("rad or m", "rad/s or m/s")[which])
        out.append(f"{name.removeprefix('phi_')} ({unit})")
    return out


def _abnormal(evaluation: "Evaluation") -> dict[str, list[dict[str, str]]]:
    """The runs that did not finish "ok", by status: [{scenario, gain_set, reason}]."""
    out: dict[str, list] = {"unbounded": [], "failed": []}

    def add(scenario: str, name: str, status: str, reason: str) -> None:
        if status != "ok":
            out.setdefault(status, []).append({"scenario": scenario, "gain_set": name,
                                               "reason": reason})
    for name, resp in evaluation.nominal.items():
        add("(fault-free reference)", name, resp.status, resp.reason)
    for scenario, row in evaluation.metrics.items():
        for name, m in row.items():
            add(scenario, name, m["status"], m["reason"])
    mc = evaluation.monte_carlo
    if mc is not None:
        for name, values in mc.metrics.items():
            for s, m in zip(mc.scenarios, values):
                add(s.name, name, m["status"], m["reason"])
    return out


def evaluation_record(evaluation: "Evaluation", *, problem: "Problem",
                      scenario_set: "ScenarioSet", options: "EvaluationOptions",
                      config: str | None = None, version: str | None = None,
                      timing: Mapping[str, float] | None = None,
                      weights: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The content of evaluation.json (numpy values are converted when written).

    Args:
        evaluation: from :func:`~minmaxpid.evaluation.evaluate.evaluate`.
        problem: the problem it ran on (robot, task, fault model, weights).
        scenario_set: the scenario set it ran (descriptions, Monte Carlo distributions).
        options: the :class:`EvaluationOptions` used.  config: the problem file, for the record.
        timing: extra timings (s) beside the evaluation's own ``seconds``.
        weights: where the problem's weights come from (the record of
            :func:`~minmaxpid.evaluation.weights.judging_weights`: "source", "Q", "R", ...);
            None: ``problem.weights`` with source null (not stated by the caller).
    """
    n = problem.n
    robot, faults = problem.robot, problem.faults
    spec = scenario_set.monte_carlo
    mc = evaluation.monte_carlo
    monte_carlo = None
    if mc is not None:
        channel_names = faults.channel_names()
        monte_carlo = {
            "samples": mc.samples, "seed": mc.seed, "classes": list(spec.classes),
            "channels": [channel_names[c] for c in spec.channels],
            "distributions": spec.distributions,
            "scenarios": [_scenario(s) for s in mc.scenarios],
            "summary": mc.summary, "by_class": mc.by_class,
            "metrics": {name: {key: [m[key] for m in values] for key in SAMPLE_KEYS}
                        for name, values in mc.metrics.items()}}
    # The fault-free run is each gain set's reference; its own metrics (ratio: none) too.
    nominal = {name: response_metrics(resp) for name, resp in evaluation.nominal.items()}
    return {
        "schema": SCHEMA,
        "config": config,
        "minmaxpid_version": version,
        "robot": {"model": robot.name, "n": n, "joint_types": list(robot.joint_types)},
        "task": {"q0": problem.task.q0, "qd": problem.task.qd, "dq0": problem.task.dq0},
        "faults": {"F_p": faults.F_p, "F_v": faults.F_v, "channels": faults.channel_names()},
        "weights": ({"source": None, "Q": problem.weights.Q, "R": problem.weights.R}
                    if weights is None else dict(weights)),
        "t_f": evaluation.t_f,
        "gain_sets": {g.name: _gains(g.k, n, g.source) for g in evaluation.gain_sets},
        "simulator": {**dataclasses.asdict(options.simulator), "method": "DOP853",
                      "batch_size": options.batch_size},
        "settling_band": SETTLING_BAND,
        "metrics": {key: {"label": label, "unit": unit, "lower_is_better": better}
                    for key, (label, unit, better) in METRICS.items()},
        "scenario_file": evaluation.source,
        "scenarios": [_scenario(s, scenario_set.descriptions) for s in evaluation.scenarios],
        "results": evaluation.metrics,
        "nominal": nominal,
        "monte_carlo": monte_carlo,
        "runs": {"systems": evaluation.systems, **_abnormal(evaluation)},
        "files": evaluation_files(evaluation),
        "timing": {"seconds": evaluation.seconds, "systems": evaluation.systems,
                   **(timing or {})},
    }


def evaluation_files(evaluation: "Evaluation") -> dict[str, Any]:
    """The files an evaluation writes: {"scenarios": {name: png}, "figures": [...], ...}."""
    figures = {name: f"responses_{slug}.png"
               for name, slug in slugs(s.name for s in evaluation.scenarios).items()}
    mc = ["montecarlo.png", "montecarlo_by_class.png"] if evaluation.monte_carlo else []
    return {"report": "evaluation.md", "data": "evaluation.json", "scenarios": figures,
            "montecarlo": mc}


def build_evaluation(tmp: Path, evaluation: "Evaluation", record: Mapping[str, Any],
                     problem: "Problem") -> None:
    """Write every file of :func:`evaluation_files` into the folder ``tmp``."""
    joint_types = tuple(problem.robot.joint_types)
    labels = channel_labels(problem)
    robot = problem.robot.name
    write_json(tmp / "evaluation.json", record)
    clean = json_ready(record)
    files = clean["files"]
    for s in evaluation.scenarios:
        responses = {g.name: evaluation.responses[(s.name, g.name)] for g in evaluation.gain_sets}
        plot_scenario_responses(responses, tmp / files["scenarios"][s.name],
                                joint_types=joint_types, channel_labels=labels,
                                title=f"“{s.name}” ({s.fault_class}): what the fault did "
                                      f"— {robot}")
    mc = clean["monte_carlo"]
    if mc is not None:
        what = f"{mc['samples']} draws, seed {mc['seed']}"
        plot_montecarlo(mc["metrics"], tmp / "montecarlo.png", joint_types=joint_types,
                        title=f"Monte Carlo ({what}) — {robot}")
        plot_montecarlo_by_class(mc["metrics"], [s["class"] for s in mc["scenarios"]],
                                 tmp / "montecarlo_by_class.png", joint_types=joint_types,
                                 title=f"Monte Carlo by fault class ({what}) — {robot}")
    (tmp / "evaluation.md").write_text(evaluation_markdown(clean), encoding="utf-8")


def write_evaluation(out_dir: str | os.PathLike, evaluation: "Evaluation",
                     record: Mapping[str, Any], problem: "Problem") -> list[Path]:
    """Write the evaluation's files into ``out_dir``, all or none (see :func:`write_tree`).

    Files an earlier evaluation left there (its evaluation.json, report, figures of scenarios
    not in this run, Monte Carlo figures) are removed, so the folder holds one run.

    Raises:
        NotADirectoryError: ``out_dir`` is a file.  OSError: from the file system (``out_dir``
        is then unchanged).
    """
    out = Path(out_dir)
    old = tuple(p.name for p in out.glob("responses_*.png")) if out.is_dir() else ()
    return write_tree(out, lambda tmp: build_evaluation(tmp, evaluation, record, problem),
                      stale=FIXED_FILES + old)
