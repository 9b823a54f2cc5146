"""evaluation.md, written from the JSON-ready record of :mod:`.evaluation`.

    evaluation_markdown(record) -> str
    best_marks(values, lower_is_better) -> the names to mark in bold

Sections: a one-line summary; what was run (gain sets with their gains, scenario file, horizon,
Monte Carlo draw, simulator, wall time); how to read the tables; one table per fault class
(rows: scenario × gain set, columns: the METRICS labels and "bounded", the best gain set per
metric and scenario in bold); the Monte Carlo, overall and per class (median and 95th
percentile per gain set, the best median in bold); runs that did not finish; figures. Numbers
have 4 significant digits.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from .markdown import fmt, fmt_vec, md_matrix, md_table

__all__ = ["best_marks", "evaluation_markdown", "headline"]

_MAX_LISTED = 20  # abnormal runs listed in the report (all of them are in evaluation.json)


def _num(value: Any) -> str:
    return fmt(value, ".4g")


def _short(text: str, limit: int = 120) -> str:
    return text if len(text) <= limit else text[:limit].rstrip() + " …"


def best_marks(values: Mapping[str, float | None], lower_is_better: bool | None) -> set[str]:
    """The names whose value is the best (lowest, as printed to 4 digits: ties all win).

    Nothing is marked for a metric that is not a merit (``lower_is_better`` None), for fewer
    than two names, or when no name has a value.
    """
    if lower_is_better is not True or len(values) < 2:
        return set()
    present = {k: v for k, v in values.items() if v is not None}
    if not present:
        return set()
    best = _num(min(present.values()))
    return {k for k, v in present.items() if _num(v) == best}


def _header(record: Mapping[str, Any]) -> list[str]:
    return [f"{m['label']}, {m['unit']}" if m["unit"] else m["label"]
            for m in record["metrics"].values()]


def _what(record: Mapping[str, Any]) -> list[str]:
    rob, sim, mc = record["robot"], record["simulator"], record["monte_carlo"]
    classes: dict[str, int] = {}
    for s in record["scenarios"]:
        classes[s["class"]] = classes.get(s["class"], 0) + 1
    draw = ("none" if mc is None else
            f"{mc['samples']} draws, seed {mc['seed']}, classes {', '.join(mc['classes'])} "
            f"(equal shares), on channels {', '.join(mc['channels'])}")
    rows = [
        ["config", f"`{record['config']}`" if record["config"] else "n/a"],
        ["robot", f"{rob['model']} ({rob['n']} joints: {', '.join(rob['joint_types'])})"],
        ["task", f"q0 = {fmt_vec(record['task']['q0'])}, q_d = {fmt_vec(record['task']['qd'])}"],
        ["horizon", f"t_f = {fmt(record['t_f'], 'g')} s"],
        ["weights of z = (Q^½q̂, R^½u)", _weights(record.get("weights"))],
        ["scenario file", f"`{record['scenario_file']}`"],
        ["scenarios", f"{len(record['scenarios'])}: "
                      + ", ".join(f"{c} ({k})" for c, k in classes.items())],
        ["Monte Carlo", draw],
        ["simulator", f"{sim['method']}, rtol = {fmt(sim['rtol'], 'g')}, atol = "
                      f"{fmt(sim['atol'], 'g')} per system, samples every "
                      f"{fmt(sim['resolution'], 'g')} s, gravity compensation "
                      f"g({'q' if sim['gravity'] == 'true' else 'q̄'}), bound "
                      f"{fmt(sim['bound'], 'g')}, batches of {sim['batch_size']}"],
        ["wall time", f"{fmt(record['timing']['seconds'], '.4g')} s for "
                      f"{record['timing']['systems']} simulated systems"],
    ]
    gains = [[f"`{name}`", fmt_vec(g["K_P"], ".6g"), fmt_vec(g["K_D"], ".6g"),
              fmt_vec(g["K_I"], ".6g"), g["source"]] for name, g in record["gain_sets"].items()]
    return ["## What was run", "", md_table(["item", "value"], rows), "",
            "Gain sets (diagonals; K_P in N·m/rad or N/m, K_D in N·m·s/rad or N·s/m, K_I in "
            "N·m/(rad·s) or N/(m·s)):", "",
            md_table(["gain set", "K_P", "K_D", "K_I", "source"], gains), ""]


def _weights(w: Mapping[str, Any] | None) -> str:
    """Q, R and where they come from (the problem file or a tune result's game)."""
    if not w:
        return "n/a"
    text = f"Q = {md_matrix(w['Q'])}, R = {md_matrix(w['R'])}"
    if w.get("source"):
        text = f"**{w['source']}**: {text}"
        files = [r["file"] for r in w.get("results", []) if r["same"]]
        if w["source"] != "problem config" and files:
            text += f" (from `{'`, `'.join(files)}`)"
    return text


def _how(record: Mapping[str, Any]) -> list[str]:
    band = fmt(100 * record["settling_band"], "g")
    return ["## How to read this", "",
            "Each row is one gain set under one scenario, simulated over [0, t_f] by the "
            "independent continuous-time simulator (not the optimiser's discrete model). "
            "‖q̂‖_L2, ‖u‖_L2 and ‖φ‖_L2 are L2 norms √∫‖·‖² dt; with z = (Q^½q̂, R^½u) and z⁰ "
            "the same gains' fault-free response, ‖z−z⁰‖²/‖φ‖² is the squared L2 gain from the "
            "fault to the deviation it causes (≥ 0; what an L2-gain bound μ limits) and "
            "Δ‖z‖²/‖φ‖² = (‖z‖² − ‖z⁰‖²)/‖φ‖² the cost the fault adds (it includes the cross "
            "term 2⟨z⁰, z − z⁰⟩, so it can be negative: a fault may happen to help the move); "
            "both n/a without a fault; peak |q̂| and peak |τ| count from the "
            f"fault's onset; settling is the first time after which |q̂_j| stays within {band} % "
            "of |q̂_j(0)| (\"not settled\": not by t_f); |q̂(t_f)| is the error left at t_f. "
            "Joint-wise metrics show the worst joint. **Bold** marks the best gain set (lowest "
            "value; ties all bold) per metric within a scenario; ‖φ‖_L2 measures the fault, "
            "not the gains, and is never marked. \"unbounded\": the state left the simulator's "
            "bound, so the run has no metrics. The Monte Carlo tables give the median and, in "
            "brackets, the 95th percentile over the draws; \"k n/a\" counts draws without a "
            "value (unbounded or, for settling, not settled). The metric definitions are in "
            "docs/evaluation.md.", ""]


def _cell(key: str, value: Any) -> str:
    if value is None:
        return "not settled" if key == "settling_time_max" else "n/a"
    return _num(value)


def _scenario_rows(record: Mapping[str, Any], scenario: str) -> list[list[str]]:
    row = record["results"][scenario]
    keys = list(record["metrics"])
    bold = {key: best_marks({g: m[key] for g, m in row.items() if m["bounded"]},
                            record["metrics"][key]["lower_is_better"]) for key in keys}
    rows = []
    for g, m in row.items():
        if not m["bounded"]:
            cells = [m["status"]] + ["—"] * (len(keys) - 1)
            ok = f"no: {_short(m['reason'])}" if m["reason"] else "no"
        else:
            cells = [f"**{_cell(k, m[k])}**" if g in bold[k] else _cell(k, m[k]) for k in keys]
            ok = "yes"
        rows.append([scenario, f"`{g}`", *cells, ok])
    return rows


def _scenarios(record: Mapping[str, Any]) -> list[str]:
    by_class: dict[str, list[str]] = {}
    for s in record["scenarios"]:
        by_class.setdefault(s["class"], []).append(s["name"])
    descriptions = {s["name"]: s["description"] for s in record["scenarios"]
                    if s.get("description")}
    header = ["scenario", "gain set", *_header(record), "bounded"]
    lines = ["## Fault scenarios", ""]
    for cls, names in by_class.items():
        lines += [f"### Class `{cls}`", ""]
        lines += [f"- *{name}*: {descriptions[name]}" for name in names if name in descriptions]
        if any(name in descriptions for name in names):
            lines.append("")
        rows = [r for name in names for r in _scenario_rows(record, name)]
        lines += [md_table(header, rows), ""]
    return lines


def _mc_table(record: Mapping[str, Any], stats: Mapping[str, Mapping[str, Any]],
              unbounded: Mapping[str, int]) -> str:
    names = list(record["gain_sets"])
    rows = []
    for key, meta in record["metrics"].items():
        medians = {g: stats[g][key].get("median") for g in names}
        bold = best_marks(medians, meta["lower_is_better"])
        cells = []
        for g in names:
            s = stats[g][key]
            if not s["n"]:
                cells.append(f"n/a (all {s['missing']})")
                continue
            median = f"**{_num(s['median'])}**" if g in bold else _num(s["median"])
            cells.append(f"{median} ({_num(s['p95'])})"
                         + (f"; {s['missing']} n/a" if s["missing"] else ""))
        label = f"{meta['label']}, {meta['unit']}" if meta["unit"] else meta["label"]
        rows.append([label, *cells])
    rows.append(["runs unbounded", *[str(unbounded[g]) for g in names]])
    return md_table(["metric: median (p95)", *[f"`{g}`" for g in names]], rows)


def _monte_carlo(record: Mapping[str, Any]) -> list[str]:
    mc = record["monte_carlo"]
    if mc is None:
        return ["## Monte Carlo", "", "No Monte Carlo draw (0 samples, or the scenario file has "
                "no [monte_carlo] table).", ""]
    classes = [s["class"] for s in mc["scenarios"]]

    def unbounded(cls: str | None) -> dict[str, int]:
        return {g: sum(1 for c, b in zip(classes, col["bounded"])
                       if not b and (cls is None or c == cls))
                for g, col in mc["metrics"].items()}
    lines = ["## Monte Carlo", "",
             f"{mc['samples']} random single-fault scenarios (seed {mc['seed']}); every gain "
             "set meets the same draws.", "",
             "### All draws", "", _mc_table(record, mc["summary"], unbounded(None)), ""]
    for cls, stats in mc["by_class"].items():
        count = classes.count(cls)
        lines += [f"### Class `{cls}` ({count} draws)", "",
                  _mc_table(record, stats, unbounded(cls)), ""]
    return lines


def _abnormal(record: Mapping[str, Any]) -> list[str]:
    runs = [(status, r) for status in ("failed", "unbounded") for r in record["runs"][status]]
    if not runs:
        return []
    rows = [[status, r["scenario"], f"`{r['gain_set']}`", _short(r["reason"], 200)]
            for status, r in runs[:_MAX_LISTED]]
    more = len(runs) - _MAX_LISTED
    return ["## Runs that did not finish", "",
            f"{len(record['runs']['failed'])} failed (the integrator gave up) and "
            f"{len(record['runs']['unbounded'])} unbounded (the state left the bound) out of "
            f"{record['runs']['systems']} simulated systems.", "",
            md_table(["status", "scenario", "gain set", "reason"], rows), ""] + (
        [f"… and {more} more (all in evaluation.json, `runs`).", ""] if more > 0 else [])


def _figures(record: Mapping[str, Any]) -> list[str]:
    files = record["files"]
    lines = ["## Figures", ""]
    for name, png in files["scenarios"].items():
        lines += [f"![Position errors under {name}]({png})", ""]
    captions = {"montecarlo.png": "Monte Carlo: each metric",
                "montecarlo_by_class.png": "Monte Carlo by fault class"}
    for png in files["montecarlo"]:
        lines += [f"![{captions.get(png, png)}]({png})", ""]
    return lines


def _summary(record: Mapping[str, Any]) -> str:
    mc = record["monte_carlo"]
    runs = record["runs"]
    return (f"{len(record['gain_sets'])} gain sets ({', '.join(record['gain_sets'])}) under "
            f"{len(record['scenarios'])} scenarios"
            + (f" and {mc['samples']} Monte Carlo draws" if mc else "")
            + f": {runs['systems']} systems, {len(runs['unbounded'])} unbounded, "
              f"{len(runs['failed'])} failed, {fmt(record['timing']['seconds'], '.4g')} s.")


def evaluation_markdown(record: Mapping[str, Any]) -> str:
    """evaluation.md for the JSON-ready record of :func:`.evaluation.evaluation_record`."""
    lines = [f"# Gains under sensor faults: {record['robot']['model']}", "", _summary(record), ""]
    for part in (_what, _how, _scenarios, _monte_carlo, _abnormal, _figures):
        lines += part(record)
    return "\n".join(lines).rstrip() + "\n"


def headline(record: Mapping[str, Any],
             keys: Sequence[str] = ("q_hat_l2", "incremental_gain")) -> str:
    """A few plain-text lines for the terminal: per gain set, the Monte Carlo median (or the
    worst scenario without a Monte Carlo) of each metric in ``keys``."""
    mc = record["monte_carlo"]
    out = []
    for g in record["gain_sets"]:
        parts = []
        for key in keys:
            label = record["metrics"][key]["label"]
            if mc is not None:
                parts.append(f"median {label} = {_num(mc['summary'][g][key].get('median'))}")
            else:
                values = [row[g][key] for row in record["results"].values()
                          if row[g][key] is not None]
                parts.append(f"worst {label} = {_num(max(values) if values else None)}")
        lost = [r for r in record["runs"]["unbounded"] + record["runs"]["failed"]
                if r["gain_set"] == g]
        if lost:
            parts.append(f"{len(lost)} runs unbounded or failed")
        out.append(f"  {g}: " + ", ".join(parts))
    return "\n".join(out)
