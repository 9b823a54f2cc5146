"""Files of a falsification (``minmaxpid validate --falsify``): falsify.json, falsify.png, the
section of validation.md and the printed sentence.

    falsify_record(falsification, problem) -> the dict written as falsify.json
    falsify_summary(record) -> its scalars, for validation.json ("falsification")
    write_falsification(folder, falsification, record, problem)   falsify.json + falsify.png
    falsify_section(validation_record) -> validation.md lines;  falsify_sentence(summary) -> str

falsify.png: one panel per searched fault channel, φ_c(t) of the candidate that came closest
to breaking the certificate (rad or m on position channels, rad/s or m/s on velocity ones, by
the channel's joint), and below them the running ∫_0^t ‖z‖² against the running bound
J* + μ*(∫_0^t ‖φ‖² + δᵀP0δ): the certificate compares their values at t_f.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..evaluation.faults import channel_name, reading_joints
from .evaluation_plots import _figure, _save, _style
from .outputs import write_json
from .plots import _units
from .markdown import fmt, fmt_vec, md_table

if TYPE_CHECKING:
    from ..problem import Problem
    from ..validation.falsify import Falsification

__all__ = ["FALSIFY_FILES", "channel_units", "falsify_record", "falsify_section",
           "falsify_sentence", "falsify_summary", "plot_falsification", "write_falsification"]

SCHEMA = "minmaxpid.falsify/1"
FALSIFY_FILES = ("falsify.json", "falsify.png")
_SCALARS = ("status", "reason", "violation", "margin", "relative", "search_violation",
            "start_violation", "evaluations", "generations", "seconds", "per_simulation", "stop")


def channel_units(problem: "Problem") -> list[tuple[str, str]]:
    """(name, unit) of each fault channel: p<j> in the joint's position unit, v<j> in its
    velocity unit; a channel that is no single joint's sensor gets "rad or m" ("rad/s or m/s")."""
    F_p, F_v = np.asarray(problem.faults.F_p), np.asarray(problem.faults.F_v)
    s_p = F_p.shape[1]
    joints = reading_joints(F_p, F_v)
    types = tuple(problem.robot.joint_types)
    out = []
    for c, j in enumerate(joints):
        which = 0 if c < s_p else 1
        unit = _units(None, 1, which)[0] if j is None else _units((types[j],), 1, which)[0]
        out.append((channel_name(c, s_p), unit))
    return out


def falsify_record(f: "Falsification", problem: "Problem") -> dict[str, Any]:
    """The content of falsify.json: the summary of :class:`Falsification` and the channels."""
    return {"schema": SCHEMA, "robot": problem.robot.name, "t_f": problem.horizon.t_f,
            "N": problem.horizon.N,
            "channels": [{"name": n, "unit": u} for n, u in channel_units(problem)],
            **f.summary(), "files": list(FALSIFY_FILES)}


def falsify_summary(record: Mapping[str, Any]) -> dict[str, Any]:
    """The scalars of falsify.json (and its basis and options), for validation.json."""
    return {**{k: record[k] for k in _SCALARS}, "delta": record["delta"],
            "basis": {k: record["basis"][k] for k in ("terms", "half_period_s", "dimension")},
            "options": record["options"], "data": "falsify.json", "figure": "falsify.png"}


def plot_falsification(f: "Falsification", problem: "Problem", path: str | os.PathLike,
                       title: str = "Falsification: the fault closest to breaking the bound"):
    """falsify.png (see the module docstring)."""
    names = channel_units(problem)
    channels = [int(c) for c in f.basis["channels"]] or [0]
    fig, axes = _figure(len(channels) + 1, 1, title, sharex=True)
    for ax, c in zip(axes[:-1, 0], channels):
        name, unit = names[c]
        ax.plot(f.t, f.phi[:, c], **_style(0))
        peak = f.basis["peaks"][c]
        for sign in (1, -1):
            ax.axhline(sign * peak, color="0.5", linestyle=":", linewidth=0.9)
        ax.set_ylabel(f"$\\varphi_{{{name[0]},{name[1:]}}}$ ({unit})", fontsize=9.5)
        ax.set_title(f"channel {name} (dotted: ±max|φ*|, the region)", fontsize=9.5, loc="left")
    ax = axes[-1, 0]
    curve = f.curve
    if len(curve["t"]):
        ax.plot(curve["t"], curve["z2"], label=r"$\int_0^t \|z\|^2\,dt$", **_style(0))
        ax.plot(curve["t"], curve["bound"], **{**_style(3), "linestyle": "--"},
                label=r"$J^* + \mu^*(\int_0^t \|\varphi\|^2\,dt + \delta^T P_0 \delta)$")
        ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    m = f.check
    if m.z2 is not None:
        ax.set_title(f"at t_f: ‖z‖² = {m.z2:.5g}, bound = {m.bound:.5g}, margin "
                     f"{m.margin:.4g} ({100 * m.relative:.3g} %)", fontsize=9.5, loc="left")
    ax.set_ylabel(r"$\|z\|^2$ and bound", fontsize=9.5)
    ax.set_xlabel("time t (s)", fontsize=9.5)
    ax.margins(x=0.0)
    fig.align_ylabels()
    return _save(fig, path)


def write_falsification(folder: str | os.PathLike, f: "Falsification",
                        record: Mapping[str, Any], problem: "Problem") -> None:
    """falsify.json and falsify.png into ``folder`` (the caller writes all or nothing)."""
    folder = Path(folder)
    write_json(folder / "falsify.json", record)
    plot_falsification(f, problem, folder / "falsify.png",
                       title=f"Falsification — {problem.robot.name}")


def falsify_sentence(s: Mapping[str, Any]) -> str:
    """One line for validate's printed summary."""
    margin = "n/a" if s["margin"] is None else f"{s['margin']:.4g}"
    rel = "" if s["relative"] is None else f" ({100 * s['relative']:.3g} % of the bound)"
    return (f"falsification: {s['status']} in {s['evaluations']} simulations (CMA-ES, seed "
            f"{s['options']['seed']}): best margin {margin}{rel}; {s['seconds']:.1f} s, "
            f"{s['per_simulation']:.3g} s per simulation.")


def falsify_section(r: Mapping[str, Any]) -> list[str]:
    """The "Falsification" section of validation.md (empty without one)."""
    s = r.get("falsification")
    if not s:
        return []
    o, b = s["options"], s["basis"]
    rows = [["status", s["status"]], ["best margin (bound − ‖z‖²)", fmt(s["margin"], ".4g")],
            ["relative margin", "n/a" if s["relative"] is None
             else f"{fmt(100 * s['relative'], '.3g')} %"],
            ["as the search saw it", fmt(None if s["search_violation"] is None
                                         else -s["search_violation"], ".4g")],
            ["margin of the start (φ*, δ* projected on the basis)",
             fmt(None if s["start_violation"] is None else -s["start_violation"], ".4g")],
            ["simulations", f"{s['evaluations']} in {s['generations']} generations "
                            f"(budget {o['budget']}, seed {o['seed']})"],
            ["wall time", f"{fmt(s['seconds'], '.3g')} s ({fmt(s['per_simulation'], '.3g')} s "
                          "per simulation)"],
            ["search space", f"{b['dimension']} dimensions: {b['terms']} cosine terms per "
                             f"channel (shortest half-period {fmt(b['half_period_s'], '.3g')} s)"
                             " and the δ box"],
            ["δ of the best candidate", fmt_vec(s["delta"])],
            ["stopped", s["stop"]]]
    return ["## Falsification", "",
            "A search for the fault that breaks the certificate (CMA-ES in the independent "
            "simulator, docs/validation.md): smooth faults — per channel a cosine series with no "
            "grid-scale content — and initial offsets, all inside the local region (each "
            "channel's peak below max|φ*|, each |δ_j| below |δ*_j|). Outcome for the best "
            f"candidate, simulated again at the reference tolerance: {s['reason']}.", "",
            md_table(["", ""], rows), "", "![Falsification](falsify.png)", ""]
