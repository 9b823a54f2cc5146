"""report.md's robustness–performance curve: its points, why any is not a KKT point, and how
the tuned point was chosen on it."""

from __future__ import annotations

from typing import Any, Mapping

from .markdown import fmt, fmt_vec, md_table


def curve_section(c: Mapping[str, Any] | None) -> list[str]:
    """The robustness–performance curve as a table (issue 13, item 3)."""
    if not c or not c.get("points"):
        return []
    rows = []
    for p in c["points"]:
        g = p["gains"]
        gains = "; ".join(fmt_vec(g[key], ".4g") for key in ("K_P", "K_D", "K_I"))
        mu = fmt(p["mu"], ".5g") + (" (tuned)" if p.get("tuned") else "")
        off = ", off branch" if p.get("on_branch") is False else ""
        rows.append([mu, fmt(p["gamma"], ".5g"), fmt(p["J"], ".5g"), fmt(p["J_nominal"], ".5g"),
                     gains, fmt(p["slowest_pole"]["re"], ".3g"),
                     ", ".join(p["active"]) or "none", p["status"] + off])
    head = ["μ", "γ", "J*", "J(φ = 0)", "K_P; K_D; K_I", "slowest pole (1/s)", "active", "status"]
    return ([f"**Robustness against performance** (`curve.png`; result.json `curve`): at each μ "
             f"the best gains whose fault player's problem stays concave at its maximum (a "
             f"constrained saddle point; KKT multipliers in result.json). Fault-free optimum "
             f"J = {fmt(c['J_free'], '.5g')}; {c['reason']}. Each point is local; \"off "
             f"branch\" marks a maximum that the ascent from w = 0, μ stepped down from 2μ, "
             f"does not reach (concave, but a worst case only locally)."
             + (f" Computed in {c['computed_in']}." if c.get("computed_in") else ""), ""]
            + [md_table(head, rows), ""] + _unconverged(c["points"]))


def _unconverged(points) -> list[str]:
    """Why each curve point that is not a KKT point ended as it did (result.json ``reason``)."""
    why = [f"- μ = {fmt(p['mu'], '.5g')}, {p['status']}: {p['reason']}" for p in points
           if p["status"] != "converged" and p.get("reason")]
    return ["Curve points that are not KKT points, and why:", ""] + why + [""] if why else []



def selection_section(sel: Mapping[str, Any] | None) -> list[str]:
    """How the tuned point was chosen (a named μ or a fault energy budget)."""
    if sel is None:
        return []
    lines = [f"**How the tuned point was chosen** ({sel['status']}): {sel['reason']}.", ""]
    if sel["rule"] == "fault_energy" and sel["candidates"]:
        E = sel["fault_energy"]
        lines += [f"For every fault of energy τΣ‖φ‖² + δᵀP0δ ≤ E = {fmt(E, 'g')} the worst-case "
                  "cost is at most J*(μ) + μE at each μ below (local: J* is the value at the "
                  "maximum the solver reached, a concave one); e* is the worst fault's own "
                  "energy there.", "",
                  md_table(["μ", "J*", "e*", "J* + μE"],
                           [[fmt(c["mu"], ".5g"), fmt(c["J"], ".5g"),
                             fmt(c["worst_fault_energy"], ".4g"),
                             ("**" + fmt(c["bound"], ".5g") + "**") if c["mu"] == sel["mu"]
                             else fmt(c["bound"], ".5g")] for c in sel["candidates"]]), ""]
    return lines


__all__ = ["curve_section", "selection_section"]
