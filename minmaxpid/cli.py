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
summary.json, trajectory.csv and three figures into DIR (see :mod:`minmaxpid.report.outputs`;
the command lives in :mod:`minmaxpid.cli_simulate`).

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

This module holds the parser and :func:`main`; the helpers every command shares live in
:mod:`minmaxpid.cli_common`, each command in its ``cli_*`` module.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from ._jax import enable_compilation_cache
from .cli_common import (  # noqa: F401  (paper_config: used as cli.paper_config)
    PRESETS, _horizon_flags, _version, check_out, out_flags, paper_config)
from .cli_evaluate import add_evaluate_parser
from .cli_list import add_list_parser
from .cli_validate import add_validate_parser, add_validation_flags
from .report.progress import PROG, ProgressPrinter  # noqa: F401  (ProgressPrinter: used as cli.ProgressPrinter)


def _command(module: str, name: str):
    """A sub-command's function, imported when it runs (JAX and matplotlib load only then:
    ``--help`` stays instant)."""
    def run(args: argparse.Namespace) -> int:
        import importlib

        return getattr(importlib.import_module(f"{__package__}.{module}"), name)(args)
    run.__name__ = name
    return run


def _validate_flags(parser: argparse.ArgumentParser) -> None:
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
    sim.set_defaults(func=_command("cli_simulate", "cmd_simulate"))

    tune = sub.add_parser(
        "tune", help="tune the PID gains by the min-max synthesis (μ-bisection, Newton)",
        description="Load CONFIG, find the smallest L2-gain weight μ with a saddle point of the "
                    "game and its gains (or, with --mu, --gamma or --fault-energy, the chosen "
                    "point of the robustness–performance curve), and write result.json, "
                    "report.md, the fault-free and worst-case trajectories and Figures 4-7 into "
                    "DIR. Exit code 1 when the synthesis did not converge (the files say why).")
    tune.add_argument("config", metavar="CONFIG",
                      help="TOML problem file (e.g. examples/paper.toml)")
    out_flags(tune)
    tune.add_argument("--preset", metavar="{" + ",".join(PRESETS) + "}", default="robust",
                      help="robust (default: uncertain initial state, cheap control) or paper "
                           "(Q = R = I, the paper's Problem 1)")
    _horizon_flags(tune)
    point = tune.add_mutually_exclusive_group()
    point.add_argument("--mu", type=float, metavar="MU",
                       help="report the constrained saddle point at this L2-gain weight "
                            "(above μ*) instead of the bisection's; overrides [synthesis]")
    point.add_argument("--gamma", type=float, metavar="GAMMA",
                       help="the same with the L2 gain γ = √μ")
    point.add_argument("--fault-energy", type=float, metavar="E", dest="fault_energy",
                       help="report the point of the robustness–performance curve with the "
                            "smallest bound J* + μE on the worst-case cost of faults of energy "
                            "τΣ‖φ‖² + δᵀP0δ ≤ E")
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
        enable_compilation_cache()  # a later run reuses this one's compiled programs
        return args.func(args)
    except (ValueError, TypeError, OSError) as err:
        # ConfigError, UnstableStepError, ScenarioError and GainSetError are ValueErrors;
        # FileNotFoundError is an OSError.
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
