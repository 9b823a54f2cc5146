"""``minmaxpid evaluate``: judge gain sets under sensor faults (see :mod:`minmaxpid.cli`).

The command reads and checks every input (config, [evaluation] table, gains files, scenario
file, --weights) before the first simulation, chooses the weights Q, R of the metrics
(:mod:`minmaxpid.evaluation.weights`: by default a tune result's game weights, so that tuned
gains are judged on the cost they were tuned for; the choice is printed and recorded), runs :func:`minmaxpid.evaluation.evaluate` with progress on
stderr and writes DIR/evaluation.json, evaluation.md and the figures
(:mod:`minmaxpid.report.evaluation`).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from .cli_common import _apply_horizon_overrides, _version, out_flags
from .report.progress import ProgressPrinter

__all__ = ["add_evaluate_parser", "cmd_evaluate"]


def _evaluation_options(settings, samples, seed):
    """EvaluationOptions from the config's [evaluation] table with --samples/--seed over it."""
    from .evaluation.evaluate import EvaluationOptions

    for flag, value in (("--samples", samples), ("--seed", seed)):
        if value is not None and value < 0:
            raise ValueError(f"{flag} must be an integer ≥ 0, got {value}")
    chosen = {"monte_carlo_samples": settings.samples if samples is None else samples,
              "seed": settings.seed if seed is None else seed,
              "batch_size": settings.batch_size}
    return EvaluationOptions(simulator=settings.simulator_options(),
                             **{k: v for k, v in chosen.items() if v is not None})


def cmd_evaluate(args: argparse.Namespace) -> int:
    """``minmaxpid evaluate``: see the module docstring."""
    t_start = time.perf_counter()
    out_dir = Path(args.out)
    if out_dir.exists() and not out_dir.is_dir():
        raise NotADirectoryError(f"--out {out_dir}: exists and is not a directory")
    from .config import load_evaluation_settings, load_problem
    from .evaluation.evaluate import evaluate
    from .evaluation.gainsets import collect_gain_sets
    from .evaluation.scenarios import load_scenarios
    from .evaluation.weights import judging_weights, weights_line
    from .report.evaluation import evaluation_record, write_evaluation
    from .report.evaluation_md import headline

    # Every input is read and checked before the first simulation (exit 2, nothing written).
    problem = _apply_horizon_overrides(load_problem(args.config), args)
    settings = load_evaluation_settings(args.config)
    gain_sets = collect_gain_sets(problem, settings, files=args.gains, options=args.gain_set)
    weights, weights_record = judging_weights(problem, gain_sets, args.weights)
    problem = problem.replace(weights=weights)  # z = (Q^½q̂, R^½u) of every metric
    scenario_file = settings.scenarios if args.scenarios is None else (
        None if args.scenarios == "default" else args.scenarios)
    scenario_set = load_scenarios(scenario_file, faults=problem.faults, t_f=problem.horizon.t_f)
    options = _evaluation_options(settings, args.samples, args.seed)
    spec = scenario_set.monte_carlo
    samples = 0 if spec is None else (spec.samples if options.monte_carlo_samples is None
                                      else options.monte_carlo_samples)
    seed = None if spec is None else (spec.seed if options.seed is None else options.seed)
    printer = ProgressPrinter()
    printer.say(weights_line(weights_record))
    for g in gain_sets:  # gains belong to the controller they were tuned for: say it if not
        T_f = (g.weights or {}).get("filter_time", problem.filter_time)
        if T_f != problem.filter_time:
            printer.say(f"warning: {g.name!r} was tuned with the measurement filter filter_time "
                        f"= {T_f:g} s; {args.config} runs it with {problem.filter_time:g} s "
                        f"([controller] filter_time)")
    if spec is None and options.monte_carlo_samples:
        printer.say(f"note: {scenario_set.source} has no [monte_carlo] table, so there is no "
                    f"Monte Carlo draw (--samples/[evaluation] samples = "
                    f"{options.monte_carlo_samples} is ignored)")
    # One reference run per gain set also serves the fault-free scenarios (see evaluate).
    faulty = sum(1 for s in scenario_set.scenarios if s.faults)
    systems = len(gain_sets) * (1 + faulty + samples)
    printer.say(f"evaluating {len(gain_sets)} gain sets ({', '.join(g.name for g in gain_sets)}) "
                f"under {len(scenario_set.scenarios)} scenarios of {scenario_set.source} and "
                f"{samples} Monte Carlo samples" + (f" (seed {seed})" if samples else "")
                + f", t_f = {problem.horizon.t_f:g} s: {systems} systems")
    evaluation = evaluate(problem, gain_sets, scenario_set, options=options, progress=printer)
    record = evaluation_record(evaluation, problem=problem, scenario_set=scenario_set,
                               options=options, config=str(args.config), version=_version(),
                               timing={"total_s": time.perf_counter() - t_start},
                               weights=weights_record)
    printer.say(f"writing {out_dir}/")
    write_evaluation(out_dir, evaluation, record, problem)
    runs = record["runs"]
    print(f"{problem.robot.name}: {len(gain_sets)} gain sets under "
          f"{len(scenario_set.scenarios)} scenarios and {samples} Monte Carlo samples, "
          f"{evaluation.systems} runs ({len(runs['unbounded'])} unbounded, "
          f"{len(runs['failed'])} failed) in {evaluation.seconds:.1f} s.")
    print(headline(record))
    print("Judged with the " + weights_line(weights_record))
    print(f"Tables: {out_dir / 'evaluation.md'}; data: {out_dir / 'evaluation.json'}.")
    return 1 if runs["failed"] else 0


def add_evaluate_parser(sub) -> None:
    """The ``evaluate`` sub-command and its flags."""
    ev = sub.add_parser(
        "evaluate", help="judge gain sets under sensor-fault scenarios and a Monte Carlo draw",
        description="Simulate the config's initial gains, its [evaluation.gains] and the gain "
                    "sets given here under every scenario of the scenario file and its Monte "
                    "Carlo draw (independent continuous-time simulator), and write "
                    "evaluation.json, evaluation.md and figures into DIR.")
    ev.add_argument("config", metavar="CONFIG",
                    help="TOML problem file (e.g. examples/paper.toml)")
    out_flags(ev)
    ev.add_argument("--gains", metavar="FILE", action="append", default=[],
                    help="JSON gains file: a tune result.json, {K_P, K_D, K_I[, name]}, or "
                         "{name: {K_P, K_D, K_I}} (an evaluation.json works too); NAME=FILE "
                         "renames its gain set; repeatable")
    ev.add_argument("--gain-set", metavar="NAME=K_P1,...,K_In", dest="gain_set",
                    action="append", default=[],
                    help="a gain set given as 3n numbers: K_P of each joint, then K_D, then "
                         "K_I; repeatable")
    ev.add_argument("--scenarios", metavar="FILE", default=None,
                    help="scenario file (TOML; 'default': the packaged one), overrides "
                         "[evaluation] scenarios")
    ev.add_argument("--samples", metavar="N", type=int, default=None,
                    help="Monte Carlo samples, overrides the scenario file (0: no Monte Carlo)")
    ev.add_argument("--seed", metavar="S", type=int, default=None,
                    help="Monte Carlo seed, overrides the scenario file")
    ev.add_argument("--t-f", metavar="T", dest="t_f", type=float, default=None,
                    help="final time in s, overrides [horizon] t_f")
    ev.add_argument("--weights", metavar="problem|result", default=None,
                    help="the weights Q, R of z = (Q^½q̂, R^½u) the gain sets are judged with: "
                         "'problem' (the config's [weights]) or 'result' (the game weights of "
                         "the first --gains tune result.json). Default: the tune results' "
                         "game weights when every tune result has the same ones (e.g. the "
                         "robust preset's R = 1e-4·I), the config's when there is none; "
                         "results with different weights need this flag")
    ev.set_defaults(func=cmd_evaluate, N=None)
