"""Command line: ``minmaxpid <command> ...`` (also ``python -m minmaxpid``).

    minmaxpid simulate CONFIG --out DIR [--N N] [--t-f T] [--gains FILE | --gain-set NAME=...]
                       [--no-stability-check] [--force]
    minmaxpid tune CONFIG --out DIR [--preset robust|paper] [--N N] [--t-f T] [--no-validate]
                   [--samples N] [--seed S] [--scenarios FILE] [--no-nominal]
    minmaxpid paper --out DIR [--N N] [--no-validate] [...as tune]
    minmaxpid validate RESULT.json --out DIR [--config CONFIG] [--gains FILE ...] [...as tune]
    minmaxpid evaluate CONFIG --out DIR [--gains FILE ...] [--gain-set NAME=K_P..,K_D..,K_I.. ...]
                       [--scenarios FILE] [--samples N] [--seed S] [--t-f T]
    minmaxpid list models|presets|scenarios

``simulate`` loads and validates a problem file (see :mod:`minmaxpid.config`), checks the
discrete loop's stability for the initial gains, simulates it with φ = 0, evaluates the objective
J(k0, φ = 0; μ) of eq. (55) (μ multiplies ‖φ‖², so it plays no role at φ = 0) and writes
summary.json, trajectory.csv and three figures into DIR (see :mod:`minmaxpid.report.outputs`).

``tune`` runs the min–max synthesis (:func:`minmaxpid.synthesis.synthesize`) with the preset's
weights (docs/formulation.md §10), printing one line per μ trial and per Newton iteration on stderr, and
writes result.json, report.md, the φ = 0 and worst-case trajectories and Figures 4–7 into DIR
(see :mod:`minmaxpid.report.synthesis`), then validates the tuned gains into DIR/validation/
(:mod:`minmaxpid.cli_validate`; both commands live in :mod:`minmaxpid.cli_tune`). ``paper``
runs ``tune`` with both presets on the paper's experiment (examples/paper.toml; a copy ships in the package) into DIR/robust and DIR/paper, and
writes DIR/report.md (and comparison.json) comparing the paper's gains (99) with ours
(:mod:`minmaxpid.report.paper`).

``evaluate`` judges gain sets — the config's initial gains, its [evaluation.gains] tables, each
--gains JSON file (a tune result.json, a plain gains file, or an evaluation.json's gain sets) and
each --gain-set, in that order (:mod:`minmaxpid.evaluation.gainsets`) — under the scenarios of
--scenarios, else of the config's [evaluation] scenarios, else the packaged
minmaxpid/data/scenarios.toml, and under its Monte Carlo draw (--samples 0: none), with the
independent simulator; it writes evaluation.json, evaluation.md and figures into DIR
(:mod:`minmaxpid.report.evaluation`).

Exit codes: 0 success (for ``tune``: the synthesis converged; for ``paper``: the robust preset
converged with every check passing, whatever the literal ``paper`` preset gives, its "no
feasible mu" being the designed outcome of a degenerate problem; for ``evaluate``: every run
finished, unbounded runs included: they are results); 1 the (robust) synthesis ran but did not
converge or a check failed, or an evaluation run failed in the integrator (files written,
their status says why); 2 invalid input (bad config, bad scenario or gains file,
unstable step, bad arguments, unwritable output): one ``minmaxpid: error: ...`` line on stderr,
no traceback, no output files. A bug keeps its traceback (also exit 1, from Python). Progress goes
to stderr, the result to stdout. Output folders are written all-or-nothing.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .report.progress import PROG, ProgressPrinter  # noqa: F401  (ProgressPrinter: used as cli.ProgressPrinter)


def _version() -> str:
    package = sys.modules.get("minmaxpid")
    if getattr(package, "__version__", None):
        return str(package.__version__)
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("minmaxpid")
    except PackageNotFoundError:
        return "unknown"


def _progress(message: str) -> None:
    print(f"{PROG}: {message}", file=sys.stderr, flush=True)


def _eigen_list(lams) -> list[dict[str, float]]:
    """Eigenvalues sorted slowest first (largest real part), as {re, im} (1/s)."""
    return [{"re": float(l.real), "im": float(l.imag)}
            for l in sorted(np.asarray(lams), key=lambda l: (-l.real, -abs(l.imag)))]


def _fmt_vec(values, units: Sequence[str] | None = None, spec: str = ".4g") -> str:
    parts = []
    for j, v in enumerate(values):
        text = "n/a" if v is None or not math.isfinite(v) else format(v, spec)
        parts.append(f"{text} {units[j]}" if units and v is not None else text)
    return "(" + ", ".join(parts) + ")"


def _apply_horizon_overrides(problem, args):
    """A copy of ``problem`` with --N/--t-f applied (validated, errors naming the flag)."""
    from .problem import Horizon

    if args.N is None and args.t_f is None:
        return problem
    flags = " ".join(f for f in (f"--N {args.N}" if args.N is not None else "",
                                 f"--t-f {args.t_f}" if args.t_f is not None else "") if f)
    try:
        horizon = Horizon(t_f=problem.horizon.t_f if args.t_f is None else args.t_f,
                          N=problem.horizon.N if args.N is None else args.N)
        return problem.replace(horizon=horizon)
    except (ValueError, TypeError) as err:
        raise ValueError(f"{flags}: {err}") from None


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


PRESETS = ("robust", "paper")  # = minmaxpid.synthesis.PRESETS, without importing JAX for --help
PAPER_CONFIG = "paper.toml"


def paper_config() -> Path:
    """examples/paper.toml of the source tree when run from it, else the package's copy."""
    repo = Path(__file__).resolve().parents[1] / "examples" / PAPER_CONFIG
    return repo if repo.is_file() else Path(__file__).resolve().parent / "data" / PAPER_CONFIG


def out_flags(parser: argparse.ArgumentParser) -> None:
    """--out DIR and --force (write into a folder that already holds files)."""
    parser.add_argument("--out", metavar="DIR", required=True,
                        help="output folder (created; refused if it holds files, unless --force)")
    parser.add_argument("--force", action="store_true",
                        help="write into --out even if it holds files (same names are replaced)")


def check_out(args: argparse.Namespace) -> None:
    """Refuse an --out folder that holds files unless --force: runs must not mix silently."""
    out = getattr(args, "out", None)
    if out is None:
        return
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out}: exists and is not a directory")
    if out.is_dir() and not getattr(args, "force", False):
        names = sorted(p.name + ("/" if p.is_dir() else "") for p in out.iterdir())
        if names:
            shown = ", ".join(names[:4]) + (f", … ({len(names)} entries)" if len(names) > 4 else "")
            raise ValueError(f"--out {out}: the folder is not empty ({shown}), and this run's "
                             f"files would mix with an earlier run's; choose a new folder, or "
                             f"pass --force to write into it (files of the same name are "
                             f"replaced)")


def _horizon_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--N", metavar="N", type=int, default=None,
                        help="number of steps, overrides [horizon] N")
    parser.add_argument("--t-f", metavar="T", dest="t_f", type=float, default=None,
                        help="final time in s, overrides [horizon] t_f")
    parser.add_argument("--no-stability-check", dest="no_stability_check", action="store_true",
                        help="go on when the loop linearised at the initial state or the "
                             "set-point is unstable (a warning is printed)")


def stability_checked(check, args: argparse.Namespace, where: str):
    """``check()`` (a stability check); with --no-stability-check its UnstableStepError becomes
    a warning on stderr and None is returned."""
    from .discretize import UnstableStepError

    try:
        return check()
    except UnstableStepError as err:
        if not getattr(args, "no_stability_check", False):
            raise type(err)(f"{where}: {err}") from None
        _progress(f"warning: --no-stability-check: going on although {where}: {err}")
        return None


def _command(module: str, name: str):
    """A sub-command's function, imported when it runs (its module imports this one)."""
    def run(args: argparse.Namespace) -> int:
        import importlib

        return getattr(importlib.import_module(f"{__package__}.{module}"), name)(args)
    run.__name__ = name
    return run


def _validate_flags(parser: argparse.ArgumentParser) -> None:
    from .cli_validate import add_validation_flags

    parser.add_argument("--no-validate", dest="no_validate", action="store_true",
                        help="skip the validation after the synthesis (certificate, worst-case "
                             "replay, baselines under the fault scenarios)")
    add_validation_flags(parser)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description="Min-max tuning of decentralised PID gains of robot manipulators "
                               "against worst-case sensor faults.")
    parser.add_argument("--version", action="version", version=f"{PROG} {_version()}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    sim = sub.add_parser(
        "simulate", help="simulate the closed loop with the config's (or given) gains and no "
                         "faults",
        description="Load CONFIG, check the discrete loop's stability, simulate with the initial "
                    "gains (or those of --gains/--gain-set) and φ = 0, evaluate J(k, φ = 0) "
                    "(eq. 55), print a short table and write summary.json, trajectory.csv, "
                    "positions.png, errors.png and torques.png into DIR.")
    sim.add_argument("config", metavar="CONFIG",
                     help="TOML problem file (e.g. examples/paper.toml)")
    out_flags(sim)
    sim.add_argument("--gains", metavar="FILE", action="append", default=[],
                     help="simulate the gains of this JSON file instead of [gains] (a tune "
                          "result.json, {K_P, K_D, K_I}, or a file holding one named set)")
    sim.add_argument("--gain-set", metavar="NAME=K_P1,...,K_In", dest="gain_set",
                     action="append", default=[],
                     help="simulate these 3n gains instead of [gains]: K_P of each joint, then "
                          "K_D, then K_I")
    _horizon_flags(sim)
    sim.set_defaults(func=cmd_simulate)

    tune = sub.add_parser(
        "tune", help="tune the PID gains by the min-max synthesis (μ-bisection, Newton)",
        description="Load CONFIG, find the smallest L2-gain weight μ with a saddle point of the "
                    "game and its gains, and write result.json, report.md, the nominal and "
                    "worst-case trajectories and Figures 4-7 into DIR. Exit code 1 when the "
                    "synthesis did not converge (the files say why).")
    tune.add_argument("config", metavar="CONFIG",
                      help="TOML problem file (e.g. examples/paper.toml)")
    out_flags(tune)
    tune.add_argument("--preset", metavar="{" + ",".join(PRESETS) + "}", default="robust",
                      help="robust (default: uncertain initial state, cheap control) or paper "
                           "(Q = R = I, the paper's Problem 1)")
    _horizon_flags(tune)
    _validate_flags(tune)
    tune.set_defaults(func=_command("cli_tune", "cmd_tune"))

    paper = sub.add_parser(
        "paper", help="reproduce the paper's experiment with both presets and compare",
        description="Run tune with both presets on the paper's experiment (examples/paper.toml) "
                    "into DIR/paper and DIR/robust, and write DIR/report.md comparing the "
                    "paper's gains (99) with ours. Exit code 0 when the robust preset converged "
                    "with every check passing, 1 when it did not (not converged or a check "
                    "failed), 2 for bad input. The paper preset (Q = R = I, the paper's "
                    "Problem 1 taken literally) is degenerate: its best gains are 'do nothing', "
                    "so it is expected to end with the status 'no feasible mu'; it is reported for "
                    "comparison and does not set the exit code.")
    out_flags(paper)
    _horizon_flags(paper)
    _validate_flags(paper)
    paper.set_defaults(func=_command("cli_tune", "cmd_paper"))

    # here: they import this module's helpers
    from .cli_evaluate import add_evaluate_parser
    from .cli_list import add_list_parser
    from .cli_validate import add_validate_parser

    add_evaluate_parser(sub)
    add_validate_parser(sub)
    add_list_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 1 not converged or a run failed,
    2 invalid input)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # argparse's own usage errors (2) and --help (0)
        return exit_.code if isinstance(exit_.code, int) else 2
    try:
        check_out(args)
        return args.func(args)
    except (ValueError, TypeError, OSError) as err:
        # ConfigError, UnstableStepError, ScenarioError and GainSetError are ValueErrors;
        # FileNotFoundError is an OSError.
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
