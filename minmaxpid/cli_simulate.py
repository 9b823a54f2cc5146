"""``minmaxpid simulate``: the closed loop with the config's (or given) gains and no faults
(see :mod:`minmaxpid.cli`).

    minmaxpid simulate CONFIG --out DIR [--N N] [--t-f T] [--gains FILE | --gain-set NAME=...]
                       [--no-stability-check] [--force]

The command loads and validates a problem file (see :mod:`minmaxpid.config`), checks the
discrete loop's stability for the initial gains (or those of --gains/--gain-set, at most one
set), simulates it with φ = 0, evaluates the objective J(k0, φ = 0; μ) of eq. (55) (μ multiplies
‖φ‖², so it plays no role at φ = 0), prints a short table on stdout and writes summary.json,
trajectory.csv and three figures into DIR (see :mod:`minmaxpid.report.outputs`).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from .cli_common import (_apply_horizon_overrides, _eigen_list, _progress, _version,
                         stability_checked)

__all__ = ["cmd_simulate"]


def _summary_paragraph(problem, summary: dict[str, Any], out_dir: Path) -> str:
    """A short table of what ``simulate`` found; summary.json has every number."""
    kinds = problem.robot.joint_types
    units = ["rad" if kind == "revolute" else "m" for kind in kinds]
    efforts = ["N·m" if kind == "revolute" else "N" for kind in kinds]
    g = summary["gains"]
    slow = summary["eigenvalues"][0]
    pole = f"{slow['re']:.3g}" + (f" ± {abs(slow['im']):.3g}j" if slow["im"] else "")
    T_f = summary.get("filter_time")
    rows = [("K_P", [format(v, "g") for v in g["K_P"]]),
            ("K_D", [format(v, "g") for v in g["K_D"]]),
            ("K_I", [format(v, "g") for v in g["K_I"]]),
            ("q̂(t_f)", [f"{v:.3g} {u}" for v, u in zip(summary["final_error"], units)]),
            ("settling (2 %)", ["not settled" if ts is None else f"{ts:.3g} s"
                                for ts in summary["settling_time"]]),
            ("peak |τ|", [f"{v:.4g} {u}" for v, u in zip(summary["max_abs_torque"], efforts)])]
    cells = [[f"joint {j + 1}" for j in range(problem.n)]] + [r[1] for r in rows]
    width = max(len(c) for row in cells for c in row) + 2
    head = max(len(r[0]) for r in rows) + 2
    table = [" " * head + "".join(c.rjust(width) for c in cells[0])]
    table += [name.ljust(head) + "".join(c.rjust(width) for c in values) for name, values in rows]
    return "\n".join([
        f"{summary['robot']['model']} ({summary['robot']['n']} joints), {summary['scheme']}, "
        f"N = {summary['N']}, τ = {summary['tau'] * 1e3:.4g} ms, t_f = {summary['t_f']:g} s, "
        "no faults; " + (f"PID with a {T_f * 1e3:g} ms measurement filter" if T_f
                         else "PID on raw readings"),
        f"gains: {summary.get('gain_set', 'initial')}",
        *table,
        f"J(k, φ = 0) = {summary['J']:.6g} (position {summary['J_terms']['position']:.4g}, "
        f"control {summary['J_terms']['control']:.4g}); slowest pole at the set-point {pole} 1/s",
        f"Results in {out_dir}/ (summary.json has every number)."])


def _simulated_gains(problem, args: argparse.Namespace):
    """The problem with the gains of --gains FILE or --gain-set (at most one set), and its name."""
    from .evaluation.gainsets import GainSetError, gain_set_from_option, gain_sets_from_json
    from .loop import Gains

    given = [("--gains", g) for g in args.gains] + [("--gain-set", g) for g in args.gain_set]
    if not given:
        return problem, "initial (the config's [gains])"
    if len(given) > 1:
        raise GainSetError(f"simulate runs one gain set; got {len(given)}: "
                           + ", ".join(f"{flag} {value}" for flag, value in given))
    flag, value = given[0]
    if flag == "--gains":
        sets = gain_sets_from_json(value, problem.n)
        if len(sets) != 1:
            raise GainSetError(f"--gains {value}: holds {len(sets)} gain sets "
                               f"({', '.join(g.name for g in sets)}); simulate runs one: give a "
                               f"file with one, or --gain-set NAME=K_P1,...,K_I{problem.n}")
    else:
        sets = (gain_set_from_option(value, problem.n),)
    g, n = sets[0], problem.n
    return (problem.replace(gains=Gains(g.k[:n], g.k[n:2 * n], g.k[2 * n:])),
            f"{g.name} ({g.source})")


def cmd_simulate(args: argparse.Namespace) -> int:
    """``minmaxpid simulate``: see the module docstring."""
    t_start = time.perf_counter()
    out_dir = Path(args.out)
    if out_dir.exists() and not out_dir.is_dir():
        raise NotADirectoryError(f"--out {out_dir}: exists and is not a directory")

    # Heavy imports (JAX, matplotlib) only once a command runs: `--help` stays instant.
    from .config import load_problem
    from .discretize import simulate
    from .metrics import SETTLING_BAND, cost_terms, settling_times
    from .objective import objective
    from .report.outputs import write_simulation

    problem = _apply_horizon_overrides(load_problem(args.config), args)
    problem, gain_set = _simulated_gains(problem, args)
    h = problem.horizon
    _progress(f"loaded {args.config}: {problem.robot.name}, n = {problem.n}, "
              f"{problem.scheme_name}, t_f = {h.t_f:g} s, N = {h.N} (τ = {h.tau:.4g} s); "
              f"gains: {gain_set}")
    t0 = time.perf_counter()
    eigs = stability_checked(problem.check_stability, args,
                             f"{args.config} (t_f = {h.t_f:g} s, N = {h.N})")
    if eigs is None:  # the check was overridden: the eigenvalues are still reported
        from .discretize.stability import loop_eigenvalues
        eigs = {name: loop_eigenvalues(problem.loop, x, problem.k0)
                for name, x in problem.linearisation_points().items()}
    check_s = time.perf_counter() - t0

    _progress("simulating the closed loop with these gains and φ = 0")
    t0 = time.perf_counter()
    traj = simulate(problem.scheme, problem.x0, problem.k0, n_steps=h.N)
    simulate_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    phi0 = np.zeros((h.N, problem.loop.n_phi))
    J = float(objective(problem.scheme, problem.weights, problem.x0, problem.k0, phi0, 0.0))
    objective_s = time.perf_counter() - t0
    J_terms = cost_terms(traj, problem.weights, problem.quadrature, problem.scheme)

    # Smallest Re(τλ) over both linearisation points (AB4 needs > −0.3 on the real axis).
    tau_lams = h.tau * np.concatenate([eigs["set-point"], eigs["initial state"]])
    robot = problem.robot
    summary = {
        "J": J,
        "J_terms": J_terms,
        "mu": 0.0,
        "J_note": "J(k0, phi = 0; mu) of eq. (55); mu multiplies ||phi||^2, so at phi = 0 "
                  "the value is the same for every mu",
        "gains": problem.gains.as_dict(),
        "gain_set": gain_set,
        "t_f": h.t_f, "N": h.N, "tau": h.tau, "scheme": problem.scheme_name,
        "quadrature": problem.quadrature, "filter_time": problem.filter_time,
        "robot": {"model": robot.name, "n": robot.n, "joint_types": list(robot.joint_types),
                  "parameters": robot.parameters()},
        "task": {"q0": problem.task.q0, "qd": problem.task.qd, "dq0": problem.task.dq0},
        "faults": {"F_p": problem.faults.F_p, "F_v": problem.faults.F_v},
        "weights": {"Q": problem.weights.Q, "R": problem.weights.R},
        "final_error": traj.q_hat[-1],
        "final_error_norm": float(np.linalg.norm(traj.q_hat[-1])),
        "max_abs_torque": np.abs(traj.tau).max(axis=0),
        "max_abs_u": np.abs(traj.u).max(axis=0),
        "settling_band": SETTLING_BAND,
        "settling_time": settling_times(traj.t, traj.q_hat),
        "eigenvalues": _eigen_list(eigs["set-point"]),
        "eigenvalues_initial_state": _eigen_list(eigs["initial state"]),
        "min_real_tau_lambda": float(tau_lams.real.min()),
        "config": str(args.config),
        "minmaxpid_version": _version(),
        "timing": {"check_s": check_s, "simulate_s": simulate_s, "objective_s": objective_s,
                   # up to the writing of the files, which cannot time themselves
                   "total_s": time.perf_counter() - t_start},
    }
    _progress(f"writing {out_dir}/")
    write_simulation(out_dir, problem, traj, summary)
    if not np.all(np.isfinite(traj.x)):
        _progress("warning: the trajectory has NaN/inf values (see non_finite in summary.json)")
    print(_summary_paragraph(problem, {**summary, "final_error": traj.q_hat[-1].tolist(),
                                       "max_abs_torque": summary["max_abs_torque"].tolist()},
                             out_dir))
    return 0
