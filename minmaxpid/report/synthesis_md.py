"""report.md of a synthesis run, written from the JSON-ready record of :mod:`.synthesis`.

    tune_markdown(record) -> str

Sections: status in plain words; what was solved (preset, weights, P0, horizon); the result (μ*,
γ*, J*, gains, checks with pass/fail, worst case); the μ-bisection; the Newton iterations at the
final μ; Proposition 1 for the initial gains; responses (φ = 0) of both gain sets; figures.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from .curve_md import curve_section as _curve, selection_section as _selection
from .markdown import fmt, fmt_vec, md_matrix, md_table, short

__all__ = ["STATUS_WORDS", "tune_markdown"]

STATUS_WORDS = {
    "converged": "The μ-bisection closed and the saddle point at the certified μ passes every "
                 "check: the tuned gains are a verified local min–max solution.",
    "not a minimum in k": "The μ-bisection closed at a stationary point where the faults' "
                          "problem is concave (so μ is certified), but the reduced Hessian in the "
                          "gains is not positive definite: the gains are not a verified local "
                          "minimum of the worst-case cost.",
    "bracket not closed": "The bisection used its maximum number of trials before the μ bracket "
                          "was narrow enough: the μ reported is the smallest certified one found, "
                          "not a verified μ*.",
    "no feasible mu": "No μ tried gave a saddle point: there are no tuned gains.",
}
SELECTED_WORDS = {  # the statuses when the user chose the point (a μ or an energy budget)
    "converged": "The tuned gains are the constrained saddle point at the chosen μ: a KKT point "
                 "(the gains' gradient balanced by the active constraints' multipliers) where the "
                 "faults' problem is concave at its maximum, so μ is certified.",
    "not converged": "The constrained saddle solve at the chosen μ failed its KKT check: the gains "
                     "reported are the best it found, not a verified local min–max solution.",
    "infeasible mu": "No gains are known to make the faults' problem concave at the chosen μ: "
                     "there are no tuned gains.",
}
CHECKS = (  # key, what it tests, criterion
    ("grad_inf", "stationarity, ‖∇J‖∞ (test (51), function-space scale)", "≤ newton_tol"),
    ("grad_inf_k", "  of which the gains' block", ""),
    ("grad_inf_delta", "  of which the initial-offset block", ""),
    ("grad_inf_phi", "  of which the faults' block", ""),
    ("min_pivot", "concavity in φ: smallest eigenvalue of −Q_φφ(i)/τ", "> 0"),
    ("stage0_max_eig", "concavity in δ: largest eigenvalue of V_xx(0) − 2μP0", "< 0"),
    ("min_eig_reduced_hessian", "minimum in k: smallest eigenvalue of the reduced Hessian",
     "> 10⁻⁶·max|eig| (not nearly singular)"),
    ("kkt_stationarity", "constrained point: KKT residual ‖∇V − Σλ∇c‖∞/|J*| (log k)",
     "≤ 10⁻³"),
)


def _solved(r: Mapping[str, Any]) -> list[str]:
    p = r["problem"]
    rob = p["robot"]
    game = ("J(k, φ, δ; μ) = τ Σ_{i<N} (q̂ᵢᵀQq̂ᵢ + uᵢᵀRuᵢ − μ‖φᵢ‖²) − μ δᵀP0δ, x₀ = x̄₀ + δ"
            if p["with_delta"] else "J(k, φ; μ) = τ Σ_{i<N} (q̂ᵢᵀQq̂ᵢ + uᵢᵀRuᵢ − μ‖φᵢ‖²) "
            "(the paper's Problem 1, eqs. 55–56)")
    g = r["initial"]["gains"]
    players = "the faults φ and the initial offset δ" if p["with_delta"] else "the faults φ"
    return [
        "## What was solved", "",
        f"min over the gains k, max over {players} of {game}; μ_u is the smallest μ tried whose "
        "saddle point lies inside the concavity wall (the maximiser's problem strictly concave "
        "there), and μ* below it the smallest μ at which some gains make that problem concave "
        "at its maximum (minmaxpid's docs/formulation.md §6, §10).",
        "",
        md_table(["item", "value"], [
            ["preset", f"`{r['preset']}`"],
            ["robot", f"{rob['model']} ({rob['n']} joints: {', '.join(rob['joint_types'])})"],
            ["Q (on q̂)", md_matrix(p["Q"])], ["R (on u)", md_matrix(p["R"])],
            ["P0 (on δ)", md_matrix(p["P0"])],
            ["horizon", f"t_f = {fmt(p['t_f'], 'g')} s, N = {p['N']}, τ = "
                        f"{fmt(p['tau'] * 1e3, '.4g')} ms, {p['scheme']}"],
            ["task", f"q0 = {fmt_vec(p['task']['q0'])}, q_d = {fmt_vec(p['task']['qd'])}"],
            ["controller", _controller(p.get("filter_time", 0.0))],
            ["initial gains", f"K_P = {fmt_vec(g['K_P'], 'g')}, K_D = {fmt_vec(g['K_D'], 'g')}, "
                              f"K_I = {fmt_vec(g['K_I'], 'g')}"],
            ["tolerances", ", ".join(f"{k} = {v}" for k, v in p["solver"].items()
                                     if v is not None)],
            ["config", f"`{p['config']}`" if p["config"] else "n/a"],
        ]), ""]


def _controller(T_f: float) -> str:
    if not T_f:
        return "PID on the raw readings (eq. 13; no measurement filter)"
    return (f"PID on readings filtered by 1/(1 + {fmt(T_f * 1e3, 'g')} ms · s) (corner "
            f"{fmt(1.0 / (2 * math.pi * T_f), '.3g')} Hz): the gains hold for this "
            "controller, filter included")


def _result(r: Mapping[str, Any]) -> list[str]:
    lines = ["## Result", ""]
    sel = r.get("selection")
    if sel is None:
        what = "μ (certified upper end μ_u)"
        lost = [t["mu"] for t in r["bisection"] if not t["feasible"] and t["kind"] != "bracket"]
        rows = [["μ where the bisection lost concavity (local, not a lower bound)",
                 fmt(r["mu_lower"]) if lost else "none (no bisection step lost concavity)"]]
    else:
        what = ("μ (named)" if sel["rule"] == "mu" else
                f"μ (least bound J* + μE for E = {fmt(sel['fault_energy'], 'g')})")
        rows = [["bisection", "none (the tuned point was chosen, see below)"]]
    lines += [md_table(["quantity", "value"], [
        [what, fmt(r["mu"])], ["γ = √μ", fmt(r["gamma"])], *rows,
        ["J* (game value at the saddle point)", fmt(r["J"])],
        ["final saddle solve", "none: no trial reached a saddle point" if r["saddle_status"] is None
         else f"{r['saddle_status']}: {short(fmt(r['saddle_reason']))}"]]),
        ""]
    lines += _selection(sel)
    lines += _mu_star(r.get("mu_star"), sel is not None, r["initial"].get("coarse_grid"))
    lines += _curve(r.get("curve"))
    lines += _constraints(r.get("constraints"), r["problem"]["t_f"])
    if r["gains"] is None:
        return lines + ["No saddle point was found, so there are no tuned gains.", ""]
    g, g0 = r["gains"], r["initial"]["gains"]
    rows = [[j + 1] + [f"{fmt(g0[key][j], '.6g')} → **{fmt(g[key][j], '.6g')}**"
                       for key in ("K_P", "K_D", "K_I")] for j in range(len(g["K_P"]))]
    lines += ["Gains, initial → tuned:", "", md_table(["joint", "K_P", "K_D", "K_I"], rows), ""]
    lines += _at_bounds(r.get("at_bounds") or [])
    tol = r["problem"]["solver"]["newton_tol"]
    rows = []
    for key, what, criterion in CHECKS:
        verdict = r["checks_pass"].get(key, "")
        verdict = "" if verdict == "" else ("n/a" if verdict is None else
                                            ("pass" if verdict else "**FAIL**"))
        rows.append([what, fmt(r["checks"].get(key), ".4g"),
                     criterion.replace("newton_tol", fmt(tol, "g")), verdict])
    lines += ["Checks at the saddle point:", "",
              md_table(["check", "value", "criterion", "verdict"], rows), ""]
    w = r["worst_case"]
    lines += [f"Worst case at {'μ_u' if r.get('selection') is None else 'μ'} (trajectory and φ* in "
              f"[`{w['phi_file']}`]({w['phi_file']})): δ* = q̂ {fmt_vec(w['delta_q_hat'])}, "
              f"q̇ {fmt_vec(w['delta_dq'])}, v {fmt_vec(w['delta_v'])}; peak |φ*| per channel "
              f"{fmt_vec(w['phi_max_abs'])}; τΣ‖φ*‖² = {fmt(w['phi_energy'], '.4g')}, δ*ᵀP0δ* = "
              f"{fmt(w['delta_energy'], '.4g')}, τΣ‖z‖² = {fmt(w['performance'], '.4g')} "
              f"(z = (Q^½q̂, R^½u)), so τΣ‖z‖² − μ(τΣ‖φ*‖² + δ*ᵀP0δ*) = "
              f"{fmt(w['J_from_trajectory'], '.8g')} (J* = {fmt(r['J'], '.8g')}).", ""]
    hf = w.get("phi_high_frequency")
    if hf is not None:
        lines += [f"Grid-scale content of φ*: {fmt(100 * hf['share'], '.3g')} % of its energy lies "
                  f"above 1/(8τ) = {fmt(hf['cutoff_hz'], 'g')} Hz (per channel "
                  f"{', '.join(fmt(100 * c, '.2g') + ' %' for c in hf['by_channel'])}); a worst "
                  f"case that belongs to the robot, not to the grid, keeps this below 1 %.", ""]
    return lines


def _at_bounds(at_bounds: Sequence[Mapping[str, Any]]) -> list[str]:
    """The gains held at a bound, in words (empty when none is)."""
    if not at_bounds:
        return []
    from ..synthesis.bounds import factor_text  # (JAX is loaded by then: a tune record)

    items = [f"- **{b['gain']} = {fmt(b['value'], '.6g')}** at its {b['bound']} bound "
             f"{fmt(b['limit'], '.6g')} ({factor_text(b['factor'])} × initial): {b['meaning']}."
             for b in at_bounds]
    return ["Gains held at a bound (the gradient pushes them further; the stationarity and "
            "minimum checks below apply to the other gains only):", "", *items, ""]


def _bisection(r: Mapping[str, Any]) -> list[str]:
    if not r["bisection"] and r.get("selection") is not None:
        return []

    def bracket(b):
        return f"[{fmt(b[0])}, {'∞' if b[1] is None else fmt(b[1])}]"

    rows = [[t["step"] + 1, fmt(t["mu"], ".6g"), t["kind"], "yes" if t["feasible"] else "no",
             t["status"], t["newton_iterations"], bracket(t["bracket"]),
             fmt(t["seconds"], ".3g"), short(t["reason"])] for t in r["bisection"]]
    return ["## μ-bisection", "",
            md_table(["trial", "μ", "kind", "feasible", "status", "Newton its", "bracket after",
                      "s", "reason"], rows), ""]


def _newton(r: Mapping[str, Any]) -> list[str]:
    if not r["newton_history"]:
        return []
    rows = [[h["iteration"], fmt(h["J"], ".8g"), fmt(h["grad_inf"], ".3e"),
             fmt(h["min_pivot"], ".4g"), fmt(h["stage0_max_eig"], ".4g"),
             fmt(h["min_eig_reduced_hessian"], ".3e"), h["direction"], fmt(h["alpha"], ".3g"),
             fmt(h["nu"], ".3g"), h["sweeps"], h["note"] or h["line_search"]]
            for h in r["newton_history"]]
    return [f"## Newton iterations at μ_u = {fmt(r['mu'])}", "",
            md_table(["it", "J", "‖∇J‖∞", "min pivot", "stage-0 max eig", "min eig H_k",
                      "direction", "α", "ν", "sweeps", "line search / note"], rows), ""]


def _proposition1(r: Mapping[str, Any]) -> list[str]:
    i = r["initial"]
    p1 = i["proposition1"]
    rows = [[c["label"], c["statement"], "holds" if c["holds"] else "FAILS",
             fmt(c["margin"], ".4g")] for c in p1["conditions"]]
    return ["## Initial gains: Proposition 1 and bounds", "",
            f"The paper's Proposition 1 (eqs. 19–23, sufficient and local; used to initialise "
            f"only): {p1['reason']}. μ_lo = {fmt(p1['mu_lo'])}, α = {fmt(p1['alpha'], '.6g')}, "
            f"conditions evaluated at μ = {fmt(p1['mu_evaluated'])}.", "",
            md_table(["condition", "as printed", "verdict", "margin"], rows), "",
            f"Concavity threshold of the initial gains (this preset's weights): "
            f"{fmt(i['threshold'])}; last-stage feed-through bound σ_max([K_P F_p, K_D F_v])²‖R‖ "
            f"= {fmt(i['feedthrough_bound'])}"
            + (" (0: the measurement filter leaves a fault no direct path to the torque)"
               if r["problem"].get("filter_time") else "")
            + " (neither bounds μ* of the game).", ""] + _descent(i)


def _mu_star(m: Mapping[str, Any] | None, selected: bool = False,
             coarse: Mapping[str, Any] | None = None) -> list[str]:
    """The smallest certifiable μ, min over the gains of μ_c(k), with its proof."""
    if not m or m.get("mu") is None:
        why = "not computed" if not m else f"{m['status']}: {m['reason']}"
        return [f"Smallest certifiable μ (min over the gains of μ_c(k)): {why}.", ""]
    g, c = m["gains"], m.get("certificate") or {}
    gains = ", ".join(f"{key} = {fmt_vec(g[key], '.5g')}" for key in ("K_P", "K_D", "K_I"))
    lines = [f"**Smallest certifiable μ: μ* = {fmt(m['mu'])}** (γ* = {fmt(m['gamma'])}), the "
             f"least μ at which some gains make the fault player's problem concave at its "
             f"maximum ({m['status']}; "
             + (f"from μ_c = {fmt(m['mu_start'])} at the threshold descent's gains, "
                f"{m['evaluations']} evaluations" if not coarse or "smallest_mu" not in coarse else
                f"searched on a coarse grid of N = {coarse['N']} steps, where it is "
                f"{fmt(coarse['smallest_mu']['mu'])} ({coarse['smallest_mu']['evaluations']} "
                f"evaluations), then polished and certified on this grid: μ_c = "
                f"{fmt(m['mu_start'])} at the coarse minimiser, {m['evaluations']} evaluations")
             + f"). Gains: {gains}; J* there = {fmt(m['J'])}. "
             + ("It is a local minimum over the gains" if m["status"] == "converged" else
                "It is the best point the search found before its limit, not a proven local "
                "minimum")
             + ", and no lower end is proven. "
             + ("The tuned gains (above) are those of the chosen μ." if selected else
                "The bisection's gains (above) are tuned for J* at the larger μ_u."), ""]
    if c:
        s0 = c.get("stage0_max_eig")
        lines += [f"Proof at μ = (1 + {fmt(c['eps'], 'g')})μ* = {fmt(c['mu'])}: the maximiser's "
                  f"Newton ascent at these gains reaches {c['reason']} (‖∇‖∞ = "
                  f"{fmt(c['grad_inf'], '.3g')}); smallest pivot −Q_φφ/τ = "
                  f"{fmt(c['min_pivot'], '.4g')} > 0 at stage {c['worst_pivot_stage']}"
                  + ("" if s0 is None else f", stage-0 block V_xx(0) − 2μP0 ≤ {fmt(s0, '.4g')} < 0")
                  + " (every pivot in result.json, `mu_star.certificate.pivots`).", ""]
    return lines


SLOW = 10.0  # a pole is flagged when its time constant exceeds SLOW × the horizon t_f


def _constraints(c: Mapping[str, Any] | None, t_f: float) -> list[str]:
    """The pole constraints and each gain set's slowest decay and least damping; a pole whose
    time constant is far beyond the horizon is flagged (the horizon cannot see it act)."""
    if not c:
        return []
    active = bool(c.get("active"))
    rows = [[name, fmt(m["decay"], ".4g"), fmt(m["damping"], ".3g")]
            + ([("yes" if m["ok"] else "no")] if active else [])
            for name, m in c.get("margins", {}).items()]
    if active:
        head = (f"Pole constraints (every trial outside them refused): min_decay = "
                f"{fmt(c['min_decay'], 'g')} 1/s, min_damping = {fmt(c['min_damping'], 'g')}. ")
    else:
        head = "No pole constraints (`[constraints]` min_decay, min_damping). "
    lines = [head + "Poles of the loop linearised at the set-point:", "",
             md_table(["gains", "slowest decay min −Re λ (1/s)", "least damping min ζ"]
                      + (["meets the constraints"] if active else []), rows), ""]
    for name, m in c.get("margins", {}).items():
        decay = m["decay"]
        if name != "initial" and decay is not None and 0 < decay and 1.0 / decay > SLOW * t_f:
            lines += [f"**Slow pole**: the {name.replace('_', ' ')} gains' slowest pole decays "
                      f"with a time constant of {fmt(1.0 / decay, '.3g')} s, "
                      f"{fmt(1.0 / (decay * t_f), '.3g')} × the horizon t_f = {fmt(t_f, 'g')} s: "
                      "the error it carries (typically the integral action of a joint whose K_I "
                      "went to its floor) is not corrected within any time the game sees. "
                      "`[constraints] min_decay` forbids it.", ""]
    return lines


def _descent(initial: Mapping[str, Any]) -> list[str]:
    d = initial.get("descent")
    if not d:
        return []
    g = d.get("gains") or {}
    gains = ", ".join(f"{key} = {fmt_vec(g[key])}" for key in ("K_P", "K_D", "K_I") if key in g)
    coarse = initial.get("coarse_grid")
    grid = "" if not coarse else (
        f" on a coarse grid of N = {coarse['N']} steps (their threshold on the problem's own "
        f"grid: {fmt(d.get('threshold_on_problem_grid'))})")
    return [f"Before the first μ trial the gains descended the concavity threshold from "
            f"{fmt(initial['threshold'])}{' (on the problem’s grid)' if coarse else ''} to "
            f"{fmt(d.get('threshold'))}{grid} "
            f"({fmt(d.get('evaluations'))} evaluations; {fmt(d.get('message'))})"
            f"{': ' + gains if gains else ''}; the "
            "bisection starts there.", ""]


def _responses(r: Mapping[str, Any]) -> list[str]:
    res = r["responses"]
    names = [("initial", "initial gains, φ = 0"), ("tuned", "tuned gains, φ = 0"),
             ("worst", "tuned gains, worst case")]
    rows = []
    for key, label in names:
        if key not in res:
            continue
        m = res[key]
        settle = ", ".join("—" if t is None else fmt(t, ".3g") for t in m["settling_time"])
        rows.append([label, fmt(m["J"], ".6g"), f"({settle}) s", fmt_vec(m["final_error"], ".3g"),
                     fmt(m["final_error_norm"], ".3g"), fmt_vec(m["max_abs_torque"], ".4g")])
    band = fmt(100 * r["settling_band"], "g")
    return ["## Responses", "",
            f"J = τΣ(q̂ᵀQq̂ + uᵀRu) with this preset's weights; settling time: first time after "
            f"which |q̂_j| stays within {band} % of |q̂_j(0)| (— = not settled by t_f).", "",
            md_table(["response", "J", "settling time per joint", "final error q̂(t_f)",
                      "‖q̂(t_f)‖", "peak |τ|"], rows), ""]


def _figures(r: Mapping[str, Any]) -> list[str]:
    figs = [("positions.png", "Figure 4: joint positions"), ("errors.png", "Figure 5: errors q̂"),
            ("torques.png", "Figure 6: applied torques/forces"),
            ("faults.png", "Figure 7: worst-case faults φ*")]
    lines = ["## Figures", ""]
    for name, caption in figs:
        if name in r["files"]:
            lines += [f"![{caption}]({name})", ""]
    return lines


def _validation(r: Mapping[str, Any]) -> list[str]:
    v = r.get("validation")
    if not v:
        return []
    rep = v.get("replay")
    lines = ["## Validation", "",
             f"The tuned gains were checked in the independent simulator ({fmt(v['seconds'], '.3g')}"
             f" s): certificate **{v['status']}** — {v['reason']}."]
    if rep:
        lines.append(f"The worst case replayed there gives J = {fmt(rep['J_continuous'])} against "
                     f"the game's J* = {fmt(rep['J_discrete'])} (‖z‖² {fmt(100 * rep['z2_gap'], '.3g')}"
                     f" % apart; largest state difference {fmt(rep['state_error'], '.3g')}).")
    lines.append(f"A baseline (nominal, initial or given gains) beats the tuned gains on "
                 f"{v['worse']} (scenario or Monte Carlo class, metric) pairs, listed there; the "
                 "tables, the margins per scenario "
                 f"and the Monte Carlo are in [{v['report']}]({v['report']}).")
    return lines + [""]


def tune_markdown(record: Mapping[str, Any]) -> str:
    """report.md for the JSON-ready result record of :func:`.synthesis.synthesis_record`."""
    rob = record["problem"]["robot"]["model"]
    words = (STATUS_WORDS if record.get("selection") is None else SELECTED_WORDS).get(
        record["status"], "")
    lines = [f"# Min–max PID tuning: {rob}, `{record['preset']}` preset", "",
             f"**Status: {record.get('status_line') or record['status']}.** {words}", "",
             f"Reason: {record['reason']}", "",
             f"μ = {fmt(record['mu'])}, γ = {fmt(record['gamma'])}, J* = {fmt(record['J'])}; "
             f"total time {fmt(record['timing']['total_s'], '.4g')} s.", ""]
    for part in (_solved, _result, _validation, _bisection, _newton, _proposition1, _responses,
                 _figures):
        lines += part(record)
    return "\n".join(lines).rstrip() + "\n"
