"""validation.md, written from the JSON-ready records of :mod:`.validation` and the evaluation.

    validation_markdown(record, evaluation_record) -> str

Sections: the verdict; the certificate (what it promises); per fault class the tuned gains
against every baseline with the certificate's margin; the Monte Carlo per class; where the
tuned gains do worse, in plain words; the worst case replayed; the stress runs along φ*; the
scenarios scaled to the worst case's fault energy (with --scale-to-worst); violations; files.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .evaluation_md import best_marks
from .falsify import falsify_section
from .markdown import fmt, md_table

__all__ = ["COMPARED", "scaled_sentence", "validation_markdown"]

#: Metrics of the comparison tables and of "where the tuned gains do worse".
COMPARED = ("q_hat_l2", "u_l2", "incremental_gain", "peak_error_max", "steady_state_error_max",
            "peak_torque_max")
VERDICT = {"held": "the bound held", "held within discretisation":
           "the bound held up to the measured discretisation gap",
           "violated": "the bound was exceeded", "no certificate": "no certificate"}


def _num(v: Any) -> str:
    return fmt(v, ".4g")


def _label(ev: Mapping[str, Any], key: str) -> str:
    m = ev["metrics"][key]
    return f"{m['label']}, {m['unit']}" if m["unit"] else m["label"]


def _margin_cell(m: Mapping[str, Any] | None) -> str:
    if m is None:
        return ""
    if m["verdict"] in ("unbounded", "failed"):
        return f"✗ {m['verdict']}"
    text = f"{_num(m['margin'])} ({fmt(100 * m['relative'], '.3g')} %)"
    return f"✓ {text}" if m["verdict"] == "held" else f"✗ {text}, {m['cause']}"


def _certificate(r: Mapping[str, Any]) -> list[str]:
    c = r["certificate"]
    if c is None:
        return ["## Certificate", "", "None: the synthesis found no saddle point, so there is "
                "nothing to certify. The baselines are compared below.", ""]
    d = r["discretisation"]
    ff = d.get("fault_free", {})
    wc = d.get("worst_case")
    lines = ["## The certificate", "",
             f"The saddle point at μ_u = {_num(c['mu'])} (γ_u = {_num(c['gamma'])}) with game "
             f"value J* = {_num(c['J'])} promises, for the faults and initial errors where it is "
             "the maximum (locally),", "",
             "    ‖z‖²_L2 ≤ J* + μ* (‖φ‖²_L2 + δᵀP0δ),   z = (Q^½ q̂, R^½ u) over [0, t_f],", "",
             f"with the game's weights. Each response below is checked in the independent "
             f"simulator; margin = bound − ‖z‖² (and as a share of the bound). J* is a discrete "
             f"quantity: on the tuned gains the discrete ‖z‖² is "
             f"{fmt(100 * ff['gap'], '.3g') if ff.get('gap') is not None else 'n/a'} % off the "
             "continuous one without faults"
             + (f" and {fmt(100 * wc['gap'], '.3g')} % on the worst case" if wc else "")
             + f"; a shortfall within {fmt(100 * d.get('allowance', 0.0), '.3g')} % of ‖z‖² is "
             "put down to discretisation.", ""]
    return lines


def _class_tables(r: Mapping[str, Any], ev: Mapping[str, Any]) -> list[str]:
    tuned = r["tuned"]
    by_class: dict[str, list[str]] = {}
    for s in ev["scenarios"]:
        by_class.setdefault(s["class"], []).append(s["name"])
    header = ["scenario", "gain set", *[_label(ev, k) for k in COMPARED], "certificate margin"]
    lines = ["## Tuned gains against the baselines, by fault class", "",
             "Lower is better; **bold**: the best gain set per metric within a scenario. The "
             f"certificate covers the tuned gains (`{tuned}`) only." if tuned else
             "Lower is better; **bold**: the best per metric within a scenario.", ""]
    for cls, names in by_class.items():
        rows = []
        for name in names:
            row = ev["results"][name]
            bold = {k: best_marks({g: m[k] for g, m in row.items() if m["bounded"]}, True)
                    for k in COMPARED}
            for g, m in row.items():
                if m["bounded"]:
                    cells = [f"**{_num(m[k])}**" if g in bold[k] else _num(m[k]) for k in COMPARED]
                else:
                    cells = [m["status"]] + ["—"] * (len(COMPARED) - 1)
                margin = _margin_cell(r["margins"].get(name)) if g == tuned else ""
                rows.append([name, f"`{g}`", *cells, margin])
        lines += [f"### Class `{cls}`", "", md_table(header, rows), ""]
    return lines


def _monte_carlo(r: Mapping[str, Any], ev: Mapping[str, Any]) -> list[str]:
    mc = ev["monte_carlo"]
    if mc is None:
        return []
    names = list(ev["gain_sets"])
    cert = r["monte_carlo"]
    header = ["class", "metric (median)", *[f"`{g}`" for g in names]]
    rows = []
    for cls, stats in mc["by_class"].items():
        for k in ("q_hat_l2", "incremental_gain", "peak_error_max"):
            med = {g: stats[g][k].get("median") for g in names}
            bold = best_marks(med, True)
            rows.append([cls, _label(ev, k),
                         *[f"**{_num(med[g])}**" if g in bold else _num(med[g]) for g in names]])
        if cert is not None:
            c = cert["by_class"][cls]
            rows.append([cls, "certificate held", *[
                f"{c['held']} of {c['draws']} (least margin {fmt(100 * c['min_relative'], '.3g')} %)"
                if g == r["tuned"] and c["min_relative"] is not None else
                (f"{c['held']} of {c['draws']}" if g == r["tuned"] else "") for g in names]])
    lines = ["## Monte Carlo, by fault class", "",
             f"{mc['samples']} random faults (seed {mc['seed']}), the same draws for every gain "
             "set; all statistics are in evaluation.md."]
    if cert is not None:
        lines[-1] += (f" The certificate held on {cert['held']} of {cert['draws']} draws"
                      + ("." if not cert["causes"] else ": the others by cause " + ", ".join(
                          f"{c} {k}" for c, k in cert["causes"].items()) + "."))
    return lines + ["", md_table(header, rows), ""]


def _worse(r: Mapping[str, Any], ev: Mapping[str, Any]) -> list[str]:
    if r["tuned"] is None:
        return []
    items = r["worse"] + r["worse_monte_carlo"]
    lines = ["## Where the tuned gains do worse", ""]
    if not items:
        return lines + ["Nowhere: on every scenario and every compared metric the tuned gains are "
                        "within 1 % of the best baseline or better.", ""]
    lines.append(f"On {len(items)} (scenario, metric) pairs a baseline beats the tuned gains by "
                 "more than 1 % — the price of robustness, or a weakness; judge them. By metric:")
    lines.append("")
    by_metric: dict[str, list] = {}
    for w in items:
        by_metric.setdefault(w["metric"], []).append(w)
    for key, group in by_metric.items():
        ratios = [w["ratio"] for w in group if w["ratio"]]
        lo, hi = (fmt(min(ratios), ".3g"), fmt(max(ratios), ".3g")) if ratios else ("", "")
        spread = "" if not ratios else (f", by {lo}×" if lo == hi else f", by {lo}–{hi}×")
        winners = ", ".join(f"`{b}`" for b in dict.fromkeys(w["best"] for w in group))
        lines.append(f"- **{_label(ev, key)}**: worse in {len(group)} "
                     f"{'case' if len(group) == 1 else 'cases'}{spread} (best there: {winners}).")
    lines += ["", "Each case:", ""]
    for w in items:
        what = _label(ev, w["metric"])
        if w["tuned"] is None:
            lines.append(f"- *{w['scenario']}*, {what}: the tuned gains have no value "
                         f"(unbounded); `{w['best']}` has {_num(w['best_value'])}.")
        else:
            ratio = f", {fmt(w['ratio'], '.3g')}×" if w["ratio"] else ""
            lines.append(f"- *{w['scenario']}*, {what}: tuned {_num(w['tuned'])} against "
                         f"`{w['best']}` {_num(w['best_value'])}{ratio}.")
    return lines + [""]


def _replay(r: Mapping[str, Any]) -> list[str]:
    p = r["replay"]
    if p is None:
        return []
    rows = [["‖z‖² (game weights)", _num(p["z2_discrete"]), _num(p["z2_continuous"]),
             f"{fmt(100 * p['z2_gap'], '.3g')} %"],
            ["‖φ*‖²", _num(p["phi2_discrete"]), _num(p["phi2_continuous"]), ""],
            ["δ*ᵀP0δ*", _num(p["delta2"]), _num(p["delta2"]), ""],
            ["J = ‖z‖² − μ*(‖φ‖² + δᵀP0δ)", _num(p["J_discrete"]), _num(p["J_continuous"]),
             _num(p["J_gap"])]]
    return ["## The worst case replayed", "",
            f"The game's worst case (x̄0 + δ*, φ* {p['interpolation']} on each step) simulated "
            f"by the independent integrator. The states differ by at most "
            f"{_num(p['state_error'])} (at t = {_num(p['state_error_t'])} s) and by "
            f"{_num(p['final_error'])} at t_f"
            + (f" ({_num(p['state_error_relative'])} of the state's scale "
               f"{_num(p['state_scale'])}); J differs by "
               f"{fmt(100 * p['J_gap_relative'], '.3g')} %" if "state_error_relative" in p else "")
            + f"; the certificate's margin on it is {_margin_cell(p['margin'])}.", "",
            md_table(["quantity", "discrete (the game)", "continuous (replay)", "gap"], rows), "",
            _why_they_differ(r), "", "![Worst case replayed](replay.png)", ""]


def _why_they_differ(r: Mapping[str, Any]) -> str:
    scheme, quadrature = r.get("scheme"), r.get("quadrature")
    if scheme == "rk4" and quadrature == "rk4":
        return ("The game is RK4 with φ held on each step and the cost integrated on the RK4 "
                "stages: a 4th-order discretisation of the continuous loop for every held fault, "
                "jumps included (tests/test_consistent_game.py), so what is left is the grid's "
                "truncation error (docs/validation.md).")
    return ("Why they differ (docs/validation.md): the left-rectangle sum (55) is first order; "
            "and on AB4 φ* need not be a smooth signal — it can use the three RK4 start-up steps "
            "and the grid's Nyquist frequency, where AB4, which extrapolates f across the jumps "
            "of a held φ, is not a faithful model of any continuous fault. For smooth faults the "
            "two agree to 4th order in N (tests/test_validation.py).")


def _ray(r: Mapping[str, Any]) -> list[str]:
    if not r.get("ray"):
        return []
    rows = [[f"{fmt(e['scale'], 'g')}", _num(e["z2"]), _num(e["bound"]), _margin_cell(e)]
            for e in r["ray"]]
    return ["## Along the worst case: where the local certificate ends", "",
            "Stress runs, not part of the verdict: the worst case scaled, s·(δ*, φ*) from "
            "x̄0 + sδ*, in the simulator. For a linear robot the margin would be ½(1 − s)²·c ≥ 0 "
            "for every s (a concave quadratic game); for the real robot, where it turns negative "
            "the fault is outside the region the saddle point speaks for.", "",
            md_table(["s", "‖z‖²", "bound", "margin"], rows), ""]


def scaled_sentence(r: Mapping[str, Any]) -> str:
    """One sentence on the scaled scenarios ("" when there are none): for validate's summary."""
    sc = r.get("scaled")
    if not sc:
        return ""
    multiples = ", ".join(fmt(m, "g") for m in sc["multiples"])
    head = (f"Scaled to the worst case's fault energy (‖φ*‖² = {_num(sc['target_phi2'])}, "
            f"multiples {multiples}; stress runs, not part of the verdict): ")
    if sc["reason"]:
        return head + sc["reason"] + "."
    low = sc["smallest"]
    text = head + f"{sc['runs']} runs, {sc['held']} held"
    if sc["causes"]:
        text += " (" + ", ".join(f"{c}: {k}" for c, k in sc["causes"].items()) + ")"
    if low is not None:
        text += (f"; smallest relative margin {fmt(100 * low['relative'], '.3g')} % "
                 f"({low['scenario']} at {fmt(low['multiple'], 'g')}·‖φ*‖², s = "
                 f"{fmt(low['scale'], '.4g')})")
    skipped = sc["skipped"]
    return text + (f"; {sc['beyond_peak']} beyond φ*'s peak on some channel; {skipped} "
                   f"{'scenario or draw' if skipped == 1 else 'scenarios or draws'} skipped "
                   "(validation.md says why).")


def _scaled(r: Mapping[str, Any]) -> list[str]:
    sc = r.get("scaled")
    if not sc:
        return []
    lines = ["## Scenarios scaled to the worst case's fault energy", "",
             "Stress runs, not part of the verdict: every scenario and Monte Carlo draw with "
             f"additive faults, its amplitudes times s so that ‖sφ‖² = m·‖φ*‖² "
             f"(‖φ*‖² = {_num(sc['target_phi2'])}, the worst case's fault energy), from x̄0 with "
             "the tuned gains: here the certificate's term μ*‖φ‖² carries the bound. "
             "peak/φ*: the scaled fault's largest ratio of peak to max|φ*| over the channels; "
             "above 1 (channels listed) the fault is outside the region the saddle point "
             "speaks for.", ""]
    if sc["reason"]:
        return lines + [sc["reason"] + ".", ""]
    rows = []
    for name, c in sc["scenarios"].items():
        if c["skipped"]:
            rows.append([name, c["class"], _num(c["phi2"]), "—", "—", "—", "—", "—",
                         f"skipped: {c['skipped']}", ""])
        for e in c["runs"]:
            beyond = (f" ({', '.join(e['beyond_peak'])})" if e["beyond_peak"] else "")
            rows.append([name, c["class"], _num(c["phi2"]), fmt(e["multiple"], "g"),
                         fmt(e["scale"], ".4g"), _num(e["phi2"]), _num(e["z2"]),
                         _num(e["bound"]), _margin_cell(e),
                         (fmt(e["peak_ratio"], ".3g") if e["peak_ratio"] is not None else
                          "∞" if e["beyond_peak"] else "n/a") + beyond])
    lines += [md_table(["scenario", "class", "‖φ‖² as written", "m", "s", "‖sφ‖²", "‖z‖²",
                        "bound", "margin", "peak/φ*"], rows), ""]
    mc = sc["monte_carlo"]
    if mc:
        by: dict[str, dict[str, Any]] = {}
        for c in mc:
            e = by.setdefault(c["class"], {"draws": 0, "skipped": set(), "runs": []})
            e["draws"] += 1
            if c["skipped"]:
                e["skipped"].add(c["skipped"])
            e["runs"] += c["runs"]
        rows = []
        for cls, e in by.items():
            rel = [x["relative"] for x in e["runs"] if x["relative"] is not None]
            rows.append([cls, str(e["draws"]), str(len(e["runs"])),
                         str(sum(x["verdict"] == "held" for x in e["runs"])),
                         f"{fmt(100 * min(rel), '.3g')} %" if rel else "—",
                         str(sum(1 for x in e["runs"] if x["beyond_peak"])),
                         "; ".join(sorted(e["skipped"]))])
        lines += ["Monte Carlo draws, by class (each draw's runs are in validation.json):", "",
                  md_table(["class", "draws", "scaled runs", "held", "least relative margin",
                            "beyond φ*'s peak", "skipped"], rows), ""]
    return lines + [scaled_sentence(r), ""]


def _violations(r: Mapping[str, Any]) -> list[str]:
    bad = [(name, m) for name, m in r["margins"].items() if m and m["verdict"] != "held"]
    if r["replay"] and r["replay"]["margin"] and r["replay"]["margin"]["verdict"] != "held":
        bad.append(("worst case replayed", r["replay"]["margin"]))
    if not bad:
        return []
    rows = [[name, m["verdict"], m["cause"], m["reason"]] for name, m in bad]
    return ["## Violations", "", md_table(["response", "verdict", "likely cause", "why"], rows),
            ""]


def _baselines(r: Mapping[str, Any], ev: Mapping[str, Any]) -> list[str]:
    poles = r.get("slowest_pole") or {}

    def pole(name: str) -> str:
        p = poles.get(name)
        if p is None:
            return ""
        return _num(p["re"]) + (f" ± {_num(abs(p['im']))}j" if p["im"] else "")
    rows = []
    for name, g in ev["gain_sets"].items():
        rows.append([f"`{name}`", g.get("source", ""), ", ".join(_num(v) for v in g["K_P"]),
                     ", ".join(_num(v) for v in g["K_D"]), ", ".join(_num(v) for v in g["K_I"]),
                     pole(name)])
    lines = ["## Gain sets", "", md_table(["gain set", "source", "K_P", "K_D", "K_I",
                                           "slowest pole at the set-point, 1/s"], rows), "",
             "The slowest pole is the eigenvalue of the loop linearised at the set-point with the "
             "largest real part: the closer to 0, the slower and less damped the last mode, which "
             "a finite-horizon cost barely sees.", ""]
    nom = r.get("nominal_tuning")
    if nom:
        lines += [f"The nominal gains minimise J(k, φ = 0, δ = 0) with the game's weights by the "
                  f"same Newton machinery (no fault player): {nom['status']} — {nom['reason']} "
                  f"(J = {_num(nom['J'])}, {nom['iterations']} iterations, "
                  f"{fmt(nom['seconds'], '.3g')} s).", ""]
    return lines


def validation_markdown(r: Mapping[str, Any], ev: Mapping[str, Any]) -> str:
    """validation.md from the validation record and the evaluation record (JSON-ready)."""
    lines = [f"# Validation of the tuned gains: {r['robot']}", "",
             f"**{VERDICT.get(r['status'], r['status'])}** ({r['status']}): {r['reason']}. "
             f"t_f = {_num(r['t_f'])} s, N = {r['N']}, {r['scheme']}; "
             f"{fmt(r['timing']['seconds'], '.3g')} s." + (f" Result: `{r['result']}`."
                                                           if r.get("result") else ""), ""]
    for part in (_certificate(r), _class_tables(r, ev), _monte_carlo(r, ev), _worse(r, ev),
                 _replay(r), _ray(r), _scaled(r), _violations(r), _baselines(r, ev)):
        lines += part
    lines += falsify_section(r)
    lines += ["## Files", "", "validation.json (everything above, per Monte Carlo draw too), "
              "evaluation.md and evaluation.json (every metric of every gain set), the response "
              "figures responses_*.png, montecarlo*.png" + (", replay.png" if r["replay"] else "")
              + ".", ""]
    return "\n".join(lines).rstrip() + "\n"
