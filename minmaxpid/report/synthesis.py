"""Result files of a synthesis run (``minmaxpid tune``), written all-or-nothing.

    responses(synthesis)                     -> {"initial", "tuned", "worst"}: Trajectory
    synthesis_record(synthesis, traj, ...)   -> the dict written as result.json
    write_tune(out_dir, synthesis, traj, record)

Files (:data:`TUNE_FILES`; those of the tuned gains only when the synthesis found a saddle):

    result.json               status, status_line and at_bounds (gains held at a bound,
                              named K_P1..K_In), μ*, γ*, gains, J*, checks, worst case, bisection, Newton
                              history, initial gains, problem, timing (plain JSON, null for NaN)
    report.md                 the same in words and tables (:mod:`.synthesis_md`)
    trajectory_initial.csv    φ = 0 response with the initial gains (columns as ``simulate``)
    trajectory_tuned.csv      φ = 0 response with the tuned gains (fault-free)
    trajectory_worst.csv      worst case (x0 + δ*, φ*) with the tuned gains, plus the columns
                              phi_p1.., phi_v1..; φ_i acts on [t_i, t_{i+1}), so row N has nan
    positions.png, errors.png, torques.png, faults.png   the paper's Figures 4, 5, 6, 7

The worst case is the saddle point's: the response to the faults φ* from x0 + δ* (δ* = 0 in the
``paper`` preset). J is the game value J(k*, φ*, δ*; μ_u) of the synthesis (docs/formulation.md §10).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..discretize.simulate import simulate
from ..metrics import SETTLING_BAND, cost_terms, high_frequency_share, settling_times
from .outputs import json_ready, write_json, write_trajectory_csv, write_tree
from .plots import plot_curve, plot_errors, plot_faults, plot_positions, plot_torques
from .synthesis_md import tune_markdown

if TYPE_CHECKING:
    from ..discretize import Trajectory
    from ..synthesis import Synthesis

__all__ = ["TUNE_FILES", "check_verdicts", "response_metrics", "responses", "synthesis_record",
           "write_tune"]

TUNE_FILES = ("result.json", "report.md", "trajectory_initial.csv", "trajectory_tuned.csv",
              "trajectory_worst.csv", "positions.png", "errors.png", "torques.png", "faults.png",
              "curve.png")
CSV = {"initial": "trajectory_initial.csv", "tuned": "trajectory_tuned.csv",
       "worst": "trajectory_worst.csv"}
LABELS = {"initial": "initial gains, φ = 0", "tuned": "tuned gains, φ = 0",
          "worst": "tuned gains, worst case (δ*, φ*)"}


def _finite_or_none(value) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def responses(synthesis: "Synthesis") -> dict[str, "Trajectory"]:
    """φ = 0 responses of the initial and tuned gains and the tuned worst case (x̄0 + δ*, φ*).

    Simulated on the game's problem (the dynamics do not depend on the weights, and its compiled
    scheme is the synthesis's). Without a saddle point only "initial" is returned.
    """
    p = synthesis.game.problem
    out = {"initial": p.simulate(p.k0)}
    s = synthesis.saddle
    if s is not None:
        out["tuned"] = p.simulate(s.k)
        out["worst"] = simulate(p.scheme, p.x0 + s.delta, s.k, s.phi)
    return out


def response_metrics(traj: "Trajectory", weights, quadrature: str = "rectangle",
                     scheme=None) -> dict[str, Any]:
    """Performance of one response: τΣ(q̂ᵀQq̂ + uᵀRu) (eq. 55 without the μ terms; with the
    problem's ``quadrature``, for "rk4" on its ``scheme``), its two parts, settling times
    (2 % band), final error q̂(t_f), peak |τ| and |u|."""
    terms = cost_terms(traj, weights, quadrature, scheme)
    return {"J": terms["position"] + terms["control"], "J_terms": terms,
            "settling_time": settling_times(traj.t, traj.q_hat),
            "final_error": traj.q_hat[-1],
            "final_error_norm": float(np.linalg.norm(traj.q_hat[-1])),
            "max_abs_torque": np.abs(traj.tau).max(axis=0), "max_abs_u": np.abs(traj.u).max(axis=0)}


def check_verdicts(checks: Mapping[str, Any], tol: float,
                   status: str | None = None) -> dict[str, bool | None]:
    """Pass/fail of the saddle point's checks (None where a check does not apply).

    grad_inf ≤ tol (test (51); the fault player's block alone at a constrained point);
    min_pivot > 0 (concave in φ); stage0_max_eig < 0 (concave in δ; None without δ);
    kkt_stationarity ≤ KKT_TOL (only at a constrained saddle point, a chosen μ); min_eig_reduced_hessian > LM_FLOOR·max|eig| (a minimum in k, the solver's
    own test; where ``checks`` lacks ``max_abs_eig_reduced_hessian``, > 0 and a saddle status
    other than "not a minimum in k").
    """
    from ..synthesis.saddle import LM_FLOOR

    def num(key):
        v = checks.get(key)
        return None if v is None else float(v)

    g, piv, s0, lam, scale = (num(k) for k in ("grad_inf", "min_pivot", "stage0_max_eig",
                                                "min_eig_reduced_hessian",
                                                "max_abs_eig_reduced_hessian"))
    if lam is None:
        minimum = None
    elif scale is not None:
        minimum = bool(lam > LM_FLOOR * scale)
    else:
        minimum = bool(lam > 0.0) and status != "not a minimum in k"
    out = {"grad_inf": None if g is None else bool(g <= tol),
           "min_pivot": None if piv is None else bool(piv > 0.0),
           "stage0_max_eig": None if s0 is None else bool(s0 < 0.0),
           "min_eig_reduced_hessian": minimum}
    if "kkt_stationarity" in checks:  # a constrained saddle point (a chosen μ)
        from ..synthesis.constrained import KKT_TOL
        kkt = num("kkt_stationarity")
        out["kkt_stationarity"] = None if kkt is None else bool(kkt <= KKT_TOL)
    return out


def _gains(k, n: int) -> dict[str, list[float]]:
    k = np.asarray(k, dtype=np.float64)
    return {"K_P": k[:n].tolist(), "K_D": k[n:2 * n].tolist(), "K_I": k[2 * n:].tolist()}


def _proposition1(report) -> dict[str, Any]:
    return {"mu_lo": report.mu_lo, "reason": report.reason, "holds": report.holds,
            "mu_evaluated": report.mu_evaluated, "alpha": report.alpha,
            "alpha_interval": (None if report.alpha_interval is None
                               else list(report.alpha_interval)),
            "conditions": [{"label": c.label, "statement": c.statement, "holds": c.holds,
                            "margin": c.margin} for c in report.conditions],
            "notes": list(report.notes)}


def _descent(descent: Mapping[str, Any] | None, n: int) -> dict[str, Any] | None:
    """The threshold descent that gives the first trial's gains (None when it was not run)."""
    if descent is None:
        return None
    out = dict(descent)
    if out.get("gains") is not None:
        out["gains"] = _gains(out["gains"], n)
    return out


def _coarse(grid: Mapping[str, Any] | None, n: int) -> dict[str, Any] | None:
    """The coarse grid of the searches (minmaxpid.synthesis.grid), or None when there was none."""
    if grid is None:
        return None
    out = {**grid, "note": f"the threshold descent and the search for mu* ran on {grid['N']} "
                           "steps; mu* was then polished and certified on the problem's own grid "
                           "(its N in problem.N)"}
    if "smallest_mu" in out:
        out["smallest_mu"] = {**out["smallest_mu"], "gains": _gains(out["smallest_mu"]["gains"], n)}
    return out


def _smallest(synthesis: "Synthesis", n: int) -> dict[str, Any]:
    """μ* = min_k μ_c(k) with its gains and its proof (issue 13), or why it is absent."""
    sm, proof = synthesis.smallest, synthesis.certificate
    if sm is None:
        why = ("the paper preset runs the paper's bisection only" if synthesis.preset == "paper"
               else "[solver] certify_iterations = 0")
        return {"status": "not computed", "mu": None, "reason": why}
    th = sm.threshold
    return {"status": sm.status, "reason": sm.reason, "mu": sm.mu if th is not None else None,
            "gamma": sm.gamma if th is not None else None,
            "gains": None if th is None else _gains(sm.k, n),
            "J": None if th is None else th.J,
            "point_threshold": None if th is None else th.point_threshold,
            "fold_predicted": None if th is None else th.predicted,
            "mu_start": sm.mu_start, "evaluations": sm.evaluations,
            "local": "mu is certified (a concave maximum at (1 + eps) mu, see certificate); it is "
                     + ("a local minimum over the gains from the threshold descent's point"
                        if sm.status == "converged" else
                        "the best point the search found, not a proven local minimum")
                     + ", and no lower end is proven",
            "certificate": proof}


def _constraints(synthesis: "Synthesis") -> dict[str, Any]:
    """The pole constraints and the margins of every gain set the synthesis returns."""
    p = synthesis.game.problem
    c = p.constraints
    out: dict[str, Any] = {"min_decay": c.min_decay, "min_damping": c.min_damping,
                           "active": c.active,
                           "note": "poles of the loop linearised at the set-point (phi = 0); "
                                   "decay = min -Re(lambda) in 1/s, damping = min "
                                   "-Re(lambda)/|lambda|; every trial outside them is refused"}
    sets = {"initial": p.k0}
    if synthesis.saddle is not None:
        sets["tuned"] = synthesis.saddle.k
    sm = synthesis.smallest
    if sm is not None and sm.threshold is not None:
        sets["mu_star"] = sm.k
    out["margins"] = {name: c.margins(p.loop, k).to_json() for name, k in sets.items()}
    start = synthesis.initial.get("constraints")
    if start is not None:
        out["start_gains"] = start["start_gains"]
    return out


def _problem(synthesis: "Synthesis", config: str | None) -> dict[str, Any]:
    game = synthesis.game
    p = game.problem
    robot, h, s = p.robot, p.horizon, p.solver
    return {"config": config, "robot": {"model": robot.name, "n": robot.n,
                                        "joint_types": list(robot.joint_types),
                                        "parameters": robot.parameters()},
            "N": h.N, "t_f": h.t_f, "tau": h.tau, "scheme": p.scheme_name,
            "quadrature": p.quadrature, "filter_time": p.filter_time,
            "task": {"q0": p.task.q0, "qd": p.task.qd, "dq0": p.task.dq0},
            "faults": {"F_p": p.faults.F_p, "F_v": p.faults.F_v,
                       "channels": p.faults.channel_names()},
            "Q": p.weights.Q, "R": p.weights.R, "P0": game.P0, "with_delta": game.with_delta,
            "x0": p.x0,
            "solver": {"newton_tol": s.newton_tol, "bisection_tol": s.bisection_tol,
                       "max_newton_iterations": s.max_newton_iterations,
                       "max_bisection_steps": s.max_bisection_steps,
                       "descent_iterations": s.descent_iterations,
                       "certify_iterations": s.certify_iterations,
                       "curve_points": s.curve_points, "mu": s.mu,
                       "fault_energy": s.fault_energy,
                       "coarse_N": "auto" if s.coarse_N is None else s.coarse_N}}


def synthesis_record(synthesis: "Synthesis", trajectories: Mapping[str, "Trajectory"], *,
                     config: str | None = None, timing: Mapping[str, float] | None = None,
                     version: str | None = None) -> dict[str, Any]:
    """The content of result.json (numpy values are converted when written; inf → null).

    Args:
        synthesis: the :class:`~minmaxpid.synthesis.Synthesis`.
        trajectories: from :func:`responses`.  config: the problem file's path, for the record.
        timing: extra timings (s); ``total_s`` defaults to the synthesis's wall time.
    """
    game, s, sel = synthesis.game, synthesis.saddle, synthesis.selection
    p = game.problem
    n = p.n
    tol = p.solver.newton_tol
    checks = None if s is None else dict(s.checks)
    worst = None
    if s is not None:
        phi_energy = p.horizon.tau * float(np.sum(s.phi ** 2))
        delta_energy = float(s.delta @ (game.P0_array @ s.delta))
        perf = response_metrics(trajectories["worst"], p.weights, p.quadrature, p.scheme)["J"]
        worst = {"delta": s.delta, "delta_q_hat": s.delta[:n], "delta_dq": s.delta[n:2 * n],
                 "delta_v": s.delta[2 * n:3 * n], "delta_filter": s.delta[3 * n:],
                 "phi_file": CSV["worst"],
                 "phi_columns": p.faults.channel_names(),
                 "phi_max_abs": np.abs(s.phi).max(axis=0),
                 "phi_energy": phi_energy, "delta_energy": delta_energy,
                 # energy share of φ* above 1/(8τ): grid-scale content (want < 1 %)
                 "phi_high_frequency": high_frequency_share(s.phi, p.horizon.tau),
                 "performance": perf,
                 # J* from the worst-case trajectory: τΣ‖z‖² − μ(τΣ‖φ*‖² + δ*ᵀP0δ*)
                 "J_from_trajectory": perf - s.mu * (phi_energy + delta_energy)}
    info = synthesis.initial
    timing = {"total_s": synthesis.seconds, "synthesis_s": synthesis.seconds, **(timing or {})}
    return {
        "status": synthesis.status,
        # The status with the gains held at a bound, e.g. "converged — K_I1 at its lower bound
        # (1e-3 × initial: integral action removed)" (minmaxpid.synthesis.bounds).
        "status_line": synthesis.status_line,
        "at_bounds": synthesis.at_bounds,
        "reason": synthesis.reason,
        "converged": synthesis.status == "converged",
        "preset": synthesis.preset,
        "gains": None if s is None else _gains(s.k, n),
        "mu": synthesis.mu,
        "gamma": synthesis.gamma,
        "mu_lower": None if sel is not None else synthesis.mu_lower,
        "mu_lower_note": ("none: no bisection ran (the tuned point was chosen by "
                          f"{sel.rule})" if sel is not None else
                          "local: the bisection's saddle solve lost concavity there from a "
                          "concave start; not a proven lower bound of mu (none is claimed)"),
        "selection": None if sel is None else sel.to_json(n),
        "mu_star": _smallest(synthesis, n),
        "constraints": _constraints(synthesis),
        "J": None if s is None else s.J,
        "J_note": "game value J(k*, phi*, delta*; mu) = tau sum(q_hat'Q q_hat + u'R u - "
                  "mu |phi|^2) - mu delta'P0 delta at the saddle point of mu = "
                  + ("mu_u" if sel is None else "the chosen mu (a constrained saddle point)"),
        "saddle_status": None if s is None else s.status,
        "saddle_reason": None if s is None else s.reason,
        "checks": checks,
        "checks_pass": None if s is None else check_verdicts(s.checks, tol, s.status),
        "worst_case": worst,
        "bisection": [{"step": i, "mu": t.mu, "feasible": t.feasible, "kind": t.kind,
                       "status": t.status, "newton_iterations": t.iterations, "reason": t.reason,
                       "bracket": [_finite_or_none(b) for b in t.bracket], "seconds": t.seconds}
                      for i, t in enumerate(synthesis.trials)],
        "newton_history": [] if s is None else [dataclasses.asdict(it) for it in s.history],
        "initial": {"gains": _gains(info["gains"], n), "threshold": info.get("threshold"),
                    "feedthrough_bound": info.get("feedthrough_bound"),
                    "proposition1": _proposition1(info["proposition1"]),
                    "descent": _descent(info.get("descent"), n),
                    "coarse_grid": _coarse(info.get("coarse_grid"), n),
                    "processes": info.get("workers")},  # where the phases ran (pipeline.py)
        "responses": {name: response_metrics(traj, p.weights, p.quadrature, p.scheme)
                      for name, traj in trajectories.items()},
        "responses_note": "J here is tau sum(q_hat'Q q_hat + u'R u) over the response with the "
                          "preset's weights (eq. 55 at phi = 0 for initial/tuned)",
        "settling_band": SETTLING_BAND,
        "problem": _problem(synthesis, config),
        "curve": _curve(synthesis, n),
        "files": [name for name in TUNE_FILES
                  if _written(name, trajectories, synthesis.curve is not None)],
        "minmaxpid_version": version,
        "timing": timing,
    }


def _written(name: str, trajectories: Mapping[str, Any], curve: bool) -> bool:
    if name == "curve.png":
        return curve
    needs = {CSV["tuned"]: "tuned", CSV["worst"]: "worst", "faults.png": "worst"}
    return needs.get(name) is None or needs[name] in trajectories


def _curve(synthesis: "Synthesis", n: int) -> dict[str, Any] | None:
    """The robustness–performance curve (issue 13, item 3), or None with why in initial.curve."""
    c = synthesis.curve
    if c is None:
        return None
    out = c.to_json()
    chosen = None if synthesis.selection is None else synthesis.selection.mu
    for point in out["points"]:
        point["gains"] = _gains(point["gains"], n)
        point["tuned"] = chosen is not None and point["mu"] == chosen
    out["fault_free"] = synthesis.initial.get("curve", {}).get("fault_free")
    out["computed_in"] = synthesis.initial.get("curve_process")  # beside the bisection or not
    out["note"] = ("constrained saddle points: at each mu the best gains whose fault player's "
                   "problem stays concave at its maximum (KKT; active lists the constraints that "
                   "bind, the concavity wall among them); J is the worst case at mu, J_nominal "
                   "the cost of those gains with no fault; each point is local")
    return out


def build_tune(tmp: Path, synthesis: "Synthesis", trajectories: Mapping[str, "Trajectory"],
               record: Mapping[str, Any]) -> None:
    """Write the files of :data:`TUNE_FILES` into the folder ``tmp``."""
    p = synthesis.game.problem
    joint_types = tuple(p.robot.joint_types)
    name = p.robot.name
    write_json(tmp / "result.json", record)
    for key, traj in trajectories.items():
        channels = p.faults.channel_names() if key == "worst" else ()
        write_trajectory_csv(tmp / CSV[key], traj, channels)
    main_key = "tuned" if "tuned" in trajectories else "initial"
    main = trajectories[main_key]
    overlay = {LABELS[k]: trajectories[k] for k in ("initial", "worst")
               if k in trajectories and k != main_key}
    common = dict(joint_types=joint_types, label=LABELS[main_key], overlay=overlay)
    preset = f"{synthesis.preset} preset"
    plot_positions(main, tmp / "positions.png", title=f"Joint positions — {name}, {preset}",
                   **common)
    plot_errors(main, tmp / "errors.png", title=f"Position errors — {name}, {preset}", **common)
    plot_torques(main, tmp / "torques.png",
                 title=f"Applied joint torques and forces — {name}, {preset}", **common)
    if "worst" in trajectories:
        plot_faults(trajectories["worst"], tmp / "faults.png", s_p=p.faults.s_p,
                    joint_types=joint_types,
                    title=f"Worst-case sensor faults φ* at μ = {synthesis.mu:.6g} — {name}")
    if record.get("curve"):
        plot_curve(record["curve"], tmp / "curve.png",
                   title=f"Robustness against performance — {name}, {preset}")
    (tmp / "report.md").write_text(tune_markdown(json_ready(record)), encoding="utf-8")


def write_tune(out_dir: str | os.PathLike, synthesis: "Synthesis",
               trajectories: Mapping[str, "Trajectory"], record: Mapping[str, Any]) -> list[Path]:
    """Write the files of :data:`TUNE_FILES` into ``out_dir``, all or none (see :func:`write_tree`).

    Args:
        out_dir: destination folder (created with its parents).  synthesis: the result.
        trajectories: from :func:`responses`.  record: from :func:`synthesis_record`.
    Raises:
        NotADirectoryError: ``out_dir`` is a file.  OSError: from the file system (``out_dir``
        is then unchanged).
    """
    return write_tree(out_dir, lambda tmp: build_tune(tmp, synthesis, trajectories, record),
                      stale=TUNE_FILES)
