"""The paper's gains beside ours (``minmaxpid paper``): the rows of the comparison and its report.

    comparison(problem, syntheses)            -> list of rows (dicts, JSON-ready)
    paper_markdown(rows, records, total_s)    -> DIR/report.md

Rows: the paper's reported gains (99) with its μ = 532.3096 (docs/formulation.md §8), our ``paper`` and
``robust`` preset results, and the initial gains (98) of the problem file. For each: the μ
reported (the paper's, or our certified μ_u), the concavity threshold of those gains with each
preset's weights (:func:`minmaxpid.synthesis.concavity_threshold`: the squared finite-horizon L2
gain at φ = 0, δ = 0), and the φ = 0 response: J with each preset's weights, settling times,
final error, slowest pole of the loop linearised at the set-point.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from ..discretize.stability import loop_eigenvalues
from .outputs import json_ready
from .synthesis import response_metrics
from .markdown import fmt, fmt_vec, md_table, short
from .synthesis_md import STATUS_WORDS

if TYPE_CHECKING:
    from ..synthesis import Synthesis

__all__ = ["PAPER_GAINS", "PAPER_MU", "comparison", "paper_markdown"]

# Milić, Kasać & Lukas (2023), eq. (99) and the μ reported with it (docs/formulation.md §8).
PAPER_GAINS = {"K_P": [126.6367, 103.1782, 10.9068], "K_D": [50.3292, 4.0766, 42.3659],
               "K_I": [45.9922, 79.7230, 33.0817]}
PAPER_MU = 532.3096
PRESET_ORDER = ("paper", "robust")


def _vector(gains: Mapping[str, list[float]]) -> np.ndarray:
    return np.concatenate([gains["K_P"], gains["K_D"], gains["K_I"]]).astype(np.float64)


def _threshold(synthesis: "Synthesis", k: np.ndarray) -> dict[str, Any]:
    """μ_c of gains k with the synthesis's weights (its compiled problem), or why there is none."""
    from ..synthesis import concavity_threshold

    game = synthesis.game
    try:
        return {"value": concavity_threshold(game.problem, k, P0=game.P0), "error": None}
    except ValueError as err:  # unstable loop or no concave μ ≤ 1e12
        return {"value": None, "error": str(err)}


def _row(label: str, source: str, k: np.ndarray | None, mu, syntheses, status=None) -> dict:
    row = {"label": label, "source": source, "mu": mu, "status": status, "gains": None}
    if k is None:
        return row
    n = len(k) // 3
    row["gains"] = {"K_P": k[:n], "K_D": k[n:2 * n], "K_I": k[2 * n:]}
    any_synth = next(iter(syntheses.values()))
    problem = any_synth.game.problem
    traj = problem.simulate(k)
    row["threshold"] = {p: _threshold(s, k) for p, s in syntheses.items()}
    # Each preset's J on its own discretisation (the robust game is RK4, the paper's AB4).
    row["J_phi0"] = {p: response_metrics(s.game.problem.simulate(k), s.game.problem.weights,
                                         s.game.problem.quadrature, s.game.problem.scheme)["J"]
                     for p, s in syntheses.items()}
    m = response_metrics(traj, problem.weights, problem.quadrature, problem.scheme)
    row.update(settling_time=m["settling_time"], final_error=m["final_error"],
               final_error_norm=m["final_error_norm"], max_abs_torque=m["max_abs_torque"])
    lams = loop_eigenvalues(problem.loop, np.zeros(problem.loop.n_x), k)
    slow = max(lams, key=lambda l: (l.real, abs(l.imag)))
    light = min(lams, key=lambda l: (-l.real / max(abs(l), 1e-300), l.real))
    row["slowest_pole"] = {"re": float(slow.real), "im": float(abs(slow.imag))}
    row["least_damped_pole"] = {"re": float(light.real), "im": float(abs(light.imag)),
                                "zeta": float(-light.real / abs(light))}
    return row


def comparison(problem, syntheses: Mapping[str, "Synthesis"]) -> list[dict[str, Any]]:
    """The four rows of the comparison (JSON-ready dicts).

    Args:
        problem: the paper's experiment as run (its initial gains are (98)).
        syntheses: preset name -> :class:`~minmaxpid.synthesis.Synthesis` ("paper", "robust").
    """
    rows = [_row("paper (99)", "Milić, Kasać & Lukas (2023), eq. (99)", _vector(PAPER_GAINS),
                 PAPER_MU, syntheses)]
    for preset in PRESET_ORDER:
        if preset in syntheses:
            s = syntheses[preset]
            rows.append(_row(f"ours, {preset} preset", f"minmaxpid tune --preset {preset}",
                             None if s.gains is None else np.asarray(s.gains), s.mu, syntheses,
                             s.status))
    rows.append(_row("initial (98)", "eq. (98), the problem file's [gains]", problem.k0, None,
                     syntheses))
    return json_ready(rows)


def _pole(p, unit: str = "") -> str:
    if p is None:
        return "n/a"
    text = f"{p['re']:.3g}" + (f" ± {p['im']:.3g}j" if p["im"] else "") + unit
    return text + (f" (ζ = {p['zeta']:.2g})" if "zeta" in p else "")


def _tables(rows: list[dict]) -> list[str]:
    gains = [[r["label"], fmt_vec(r["gains"]["K_P"], ".6g") if r["gains"] else "n/a",
              fmt_vec(r["gains"]["K_D"], ".6g") if r["gains"] else "n/a",
              fmt_vec(r["gains"]["K_I"], ".6g") if r["gains"] else "n/a"] for r in rows]
    metrics = []
    for r in rows:
        th, J = r.get("threshold", {}), r.get("J_phi0", {})
        settle = r.get("settling_time")
        metrics.append([
            r["label"], fmt(r["mu"], ".7g") + (f" ({r['status']})" if r["status"] else ""),
            *(fmt(th.get(p, {}).get("value")) for p in PRESET_ORDER),
            *(fmt(J.get(p), ".5g") for p in PRESET_ORDER),
            "n/a" if settle is None else
            "(" + ", ".join("—" if t is None else f"{t:.3g}" for t in settle) + ") s",
            fmt(r.get("final_error_norm"), ".3g"), _pole(r.get("slowest_pole")),
            _pole(r.get("least_damped_pole"))])
    header = ["gains", "μ reported", "μ_c, paper weights", "μ_c, robust weights",
              "J(φ = 0), paper weights", "J(φ = 0), robust weights", "settling time per joint",
              "‖q̂(t_f)‖", "slowest pole (1/s)", "least damped pole (1/s)"]
    return ["## Gains", "", md_table(["gains", "K_P", "K_D", "K_I"], gains), "",
            "## Side by side", "",
            "μ reported: the paper's μ for (99), our certified μ_u for our rows (with the "
            "synthesis status). μ_c: the concavity threshold of those gains (the smallest μ at "
            "which the faults' problem is concave at φ = 0, δ = 0: the squared finite-horizon L2 "
            "gain) with each preset's weights. J(φ = 0) = τΣ(q̂ᵀQq̂ + uᵀRu) of the fault-free "
            "response. Settling: 2 % band of the initial error (— = not settled by t_f). Poles "
            "of the loop linearised at the set-point: the slowest, and the least damped (its "
            "damping ratio ζ).", "",
            md_table(header, metrics), ""]


def _why(rows: list[dict], records: Mapping[str, Mapping[str, Any]]) -> list[str]:
    by = {r["label"]: r for r in rows}
    p99 = by["paper (99)"]
    th99 = p99.get("threshold", {}).get("paper", {}).get("value")
    lines = ["## Why the rows differ", "",
             f"- **(99) is not a saddle point of this problem.** With F_p = F_v = I the gains (99) "
             "are not a stationary point of J (minmaxpid's docs/formulation.md §8), and the loop "
             "they give is lightly "
             f"damped: least damped pole {_pole(p99.get('least_damped_pole'), ' 1/s')}, slowest "
             f"{_pole(p99.get('slowest_pole'), ' 1/s')}, ‖q̂(t_f)‖ = "
             f"{fmt(p99.get('final_error_norm'), '.3g')}, unlike the 0.8 s transient of the "
             "paper's Figure 4. Their concavity threshold with the paper's weights is "
             f"{fmt(th99)}, against the μ = {PAPER_MU} the paper reports for them. We do not tune "
             "anything towards the paper's numbers.",
             "- **The literal problem (`paper` preset: Q = R = I, fixed initial state) is "
             "degenerate** (minmaxpid's docs/formulation.md §9): the concavity threshold falls "
             "like s² for gains "
             "s·K0, so the smallest feasible μ over all gains is approached at k → 0, and at a "
             "fixed μ the minimiser prefers lazy gains, because ‖u‖² in N·m costs far more than "
             "‖q̂‖² in rad and m. Our `paper` row is what the solver certifies for that problem: "
             f"{records['paper']['status']} ({STATUS_WORDS.get(records['paper']['status'], '')})"
             if "paper" in records else "",
             "- **The `robust` preset solves a different game** (minmaxpid's docs/formulation.md "
             "§10): the maximiser "
             "also picks an offset δ of the whole initial state (P0 = I) and control is cheap "
             "(R = 10⁻⁴ I), so the gains must regulate initial errors to keep the gain low. Its "
             "μ is an L2 gain from (φ, δ) to (q̂, R^½u), not comparable with the paper's 532.3096; "
             "compare the φ = 0 columns instead. Status: "
             f"{records['robust']['status']}." if "robust" in records else "",
             "- **Initial gains (98)** are the starting point of both syntheses.", ""]
    return [l for l in lines if l != ""] + [""]


def paper_markdown(rows: list[dict], records: Mapping[str, Mapping[str, Any]],
                   total_s: float) -> str:
    """DIR/report.md of ``minmaxpid paper``: the experiment, the tables, the reasons, the links."""
    p = json_ready(next(iter(records.values())))["problem"]
    lines = ["# The paper's experiment, reproduced", "",
             f"Milić, Kasać & Lukas (2023), Section 6.1: {p['robot']['model']}, q0 = "
             f"{fmt_vec(p['task']['q0'])}, q_d = {fmt_vec(p['task']['qd'])}, t_f = "
             f"{fmt(p['t_f'], 'g')} s, N = {p['N']} (τ = {fmt(p['tau'] * 1e3, '.4g')} ms, "
             f"{p['scheme']}), F_p = F_v = I; both presets from the initial gains (98). "
             f"Total time {total_s:.4g} s.", ""]
    run_rows = [[f"[`{name}`]({name}/report.md)", r.get("status_line") or r["status"],
                 fmt(r["mu"]), fmt(r["J"]),
                 short(r["reason"])] for name, r in sorted(records.items(),
                                                    key=lambda item: PRESET_ORDER.index(item[0]))]
    lines += ["## Runs", "", md_table(["preset", "status", "μ", "J*", "reason"], run_rows), ""]
    lines += _tables(rows) + _why(rows, records)
    validated = [(name, r["validation"]) for name, r in sorted(records.items())
                 if r.get("validation")]
    if validated:
        lines += ["## Validation in the independent simulator", ""]
        for name, v in validated:
            lines.append(f"- `{name}` preset: certificate **{v['status']}** — {v['reason']}; the "
                         f"tuned gains against the nominal, initial and paper (99) gains per "
                         f"fault class, with the margins: [{name}/{v['report']}]"
                         f"({name}/{v['report']}).")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"
