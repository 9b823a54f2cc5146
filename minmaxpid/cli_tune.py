"""``minmaxpid tune`` and ``minmaxpid paper`` (see :mod:`minmaxpid.cli`): the synthesis, its
files, and the validation after it (:mod:`minmaxpid.cli_validate`) into OUT/validation/.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from . import cli_common
from .cli_common import (PRESETS, _apply_horizon_overrides, _fmt_vec, _progress, _version,
                         stability_checked)
from .report.progress import ProgressPrinter

__all__ = ["cmd_paper", "cmd_tune"]


def _check_preset(preset: str) -> str:
    if preset not in PRESETS:
        raise ValueError(f"--preset must be one of {', '.join(PRESETS)}, got {preset!r}")
    return preset


def _load_checked(config, args, presets):
    """The problem file with --N/--t-f applied and the initial gains' step checked on each
    preset's own discretisation (the robust game is RK4, the paper preset AB4)."""
    from .config import load_problem
    from .synthesis import Game

    problem = _apply_horizon_overrides(load_problem(config), args)
    h = problem.horizon
    for preset in presets:
        stability_checked(Game.from_preset(problem, preset).problem.check_stability, args,
                          f"{config} (t_f = {h.t_f:g} s, N = {h.N}, preset {preset})")
    return problem


def _point_flags(args, preset: str) -> dict:
    """--mu, --gamma or --fault-energy (at most one: argparse), checked before any work:
    {"mu": μ} or {"fault_energy": E}, or {} for the file's [synthesis] choice."""
    import math

    for flag in ("mu", "gamma", "fault_energy"):
        value = getattr(args, flag, None)
        if value is None:
            continue
        option = "--" + flag.replace("_", "-")
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{option} must be a finite positive number, got {value!r}")
        if preset == "paper":
            raise ValueError(f"{option} chooses a point of the robust preset's curve; the paper "
                             "preset reproduces the paper's bisection only")
        return {"fault_energy": value} if flag == "fault_energy" else {
            "mu": value ** 2 if flag == "gamma" else value}
    return {}


def _with_point(problem, named: dict):
    """The problem with the flags' choice in place of the file's [synthesis] one."""
    import dataclasses

    if not named:
        return problem
    try:
        solver = dataclasses.replace(problem.solver, mu=named.get("mu"),
                                     fault_energy=named.get("fault_energy"))
    except ValueError as err:
        flag = "--fault-energy" if "fault_energy" in named else "--mu/--gamma"
        raise ValueError(f"{flag}: {err}") from None
    return problem.replace(solver=solver)


def _tune(problem, preset: str, config: str, printer: ProgressPrinter):
    """Synthesis + responses + result record (nothing written yet)."""
    from .report.synthesis import responses, synthesis_record
    from .synthesis import synthesize

    h = problem.horizon
    printer.say(f"{problem.robot.name}, n = {problem.n}, t_f = {h.t_f:g} s, N = {h.N} "
                f"(τ = {h.tau:.4g} s), preset {preset}: compiling, Proposition 1 and the initial "
                "gains' concavity threshold first")
    t0 = time.perf_counter()
    result = synthesize(problem, preset, progress=printer)
    synthesis_s = time.perf_counter() - t0
    mu = "n/a" if result.mu is None else f"{result.mu:.6g}"
    how = (f"{len(result.trials)} μ trials" if result.selection is None else
           f"point chosen by {result.selection.rule.replace('_', ' ')}, no bisection")
    printer.say(f"synthesis: {result.status_line} (μ = {mu}, {how}, {synthesis_s:.1f} s): "
                f"{result.reason}")
    t0 = time.perf_counter()
    trajectories = responses(result)
    record = synthesis_record(result, trajectories, config=config, version=_version(),
                              timing={"synthesis_s": synthesis_s,
                                      "responses_s": time.perf_counter() - t0})
    return result, trajectories, record


def _tune_paragraph(record: dict, out_dir: Path) -> str:
    g = record["gains"]
    gains = ("no tuned gains" if g is None else
             f"K_P = {_fmt_vec(g['K_P'])}, K_D = {_fmt_vec(g['K_D'])}, K_I = {_fmt_vec(g['K_I'])}")
    mu = "n/a" if record["mu"] is None else f"{record['mu']:.6g}"
    J = "n/a" if record["J"] is None else f"{record['J']:.6g}"
    return (f"{record['problem']['robot']['model']}, {record['preset']} preset: status "
            f"{record.get('status_line') or record['status']} ({record['reason']}); μ = {mu}, "
            f"J* = {J}; {gains}. "
            f"Results in {out_dir}/.")


def _validate_after(result, config, args, printer):
    """The validation of a synthesis (None when skipped or without a saddle point)."""
    if getattr(args, "no_validate", False):
        return None
    if result.saddle is None:
        printer.say("no saddle point: nothing to validate (run minmaxpid evaluate for the "
                    "baselines)")
        return None
    from .cli_validate import run_validation, validation_summary
    from .validation import WorstCase

    val = run_validation(result.game, WorstCase.from_saddle(result.saddle), config,
                         scenarios=args.scenarios, samples=args.samples, seed=args.seed,
                         nominal=not args.no_nominal, printer=printer)
    return val, validation_summary(val[1], VALIDATION_DIR)


VALIDATION_DIR = "validation"


def _build_run(tmp: Path, result, trajectories, record, validated) -> None:
    """result.json, report.md, trajectories, figures, and validation/ when there is one."""
    from .report.synthesis import build_tune
    from .report.validation import build_validation

    build_tune(tmp, result, trajectories, record)
    if validated is not None:
        (validation, vrec, ev_record), _ = validated
        (tmp / VALIDATION_DIR).mkdir()
        build_validation(tmp / VALIDATION_DIR, validation, vrec, ev_record, result.game.problem)


def _stale(prefix: str = "") -> tuple[str, ...]:
    from .report.evaluation import FIXED_FILES
    from .report.synthesis import TUNE_FILES
    from .report.validation import VALIDATION_FILES

    inner = tuple(f"{VALIDATION_DIR}/{f}" for f in VALIDATION_FILES + FIXED_FILES)
    return tuple(prefix + f for f in TUNE_FILES + inner)


def cmd_tune(args: argparse.Namespace) -> int:
    """``minmaxpid tune``: see the module docstring."""
    t_start = time.perf_counter()
    preset = _check_preset(args.preset)
    out_dir = Path(args.out)
    if out_dir.exists() and not out_dir.is_dir():
        raise NotADirectoryError(f"--out {out_dir}: exists and is not a directory")
    from .report.outputs import write_tree

    named = _point_flags(args, preset)
    problem = _with_point(_load_checked(args.config, args, (preset,)), named)
    printer = ProgressPrinter()
    result, trajectories, record = _tune(problem, preset, str(args.config), printer)
    validated = _validate_after(result, args.config, args, printer)
    if validated is not None:
        record["validation"] = validated[1]
    record["timing"]["total_s"] = time.perf_counter() - t_start
    printer.say(f"writing {out_dir}/")
    write_tree(out_dir, lambda tmp: _build_run(tmp, result, trajectories, record, validated),
               stale=_stale())
    print(_tune_paragraph(record, out_dir))
    if preset == "paper" and result.saddle is None:
        print(PAPER_NO_MU.format(status=result.status, tail=" (use the robust preset to tune)"))
    return 0 if result.status == "converged" else 1


def cmd_paper(args: argparse.Namespace) -> int:
    """``minmaxpid paper``: both presets on the paper's experiment, and the comparison."""
    t_start = time.perf_counter()
    out_dir = Path(args.out)
    if out_dir.exists() and not out_dir.is_dir():
        raise NotADirectoryError(f"--out {out_dir}: exists and is not a directory")
    from .report.outputs import write_json
    from .report.paper import PAPER_MU, comparison, paper_markdown
    from .report.outputs import write_tree

    config = cli_common.paper_config()  # looked up at run time: tests point it elsewhere
    problem = _load_checked(config, args, ("robust", "paper"))
    runs = {}
    for preset in ("robust", "paper"):
        t0 = time.perf_counter()
        printer = ProgressPrinter(preset)
        result, trajectories, record = _tune(problem, preset, str(config), printer)
        validated = _validate_after(result, config, args, printer)
        if validated is not None:
            record["validation"] = validated[1]
        record["timing"]["total_s"] = time.perf_counter() - t0
        runs[preset] = (result, trajectories, record, validated)
    _progress("comparing with the paper's gains (99)")
    table = comparison(problem, {p: r[0] for p, r in runs.items()})
    total_s = time.perf_counter() - t_start

    def build(tmp: Path) -> None:
        for preset, (result, trajectories, record, validated) in runs.items():
            (tmp / preset).mkdir()
            _build_run(tmp / preset, result, trajectories, record, validated)
        (tmp / "report.md").write_text(
            paper_markdown(table, {p: r[2] for p, r in runs.items()}, total_s), encoding="utf-8")
        write_json(tmp / "comparison.json", {"rows": table, "paper_mu": PAPER_MU,
                                             "config": str(config), "total_s": total_s})

    _progress(f"writing {out_dir}/")
    write_tree(out_dir, build, stale=tuple(f for p in runs for f in _stale(f"{p}/")))
    # (report.md and comparison.json at the top are always rewritten)
    for preset in runs:
        print(_tune_paragraph(runs[preset][2], out_dir / preset))
    print(f"Comparison with the paper's gains (99): {out_dir / 'report.md'}")
    if runs["paper"][0].saddle is None:
        print(PAPER_NO_MU.format(status=runs["paper"][0].status,
                                 tail="; it is reported for comparison and does not set the exit "
                                      "code, the robust preset does"))
    return paper_exit_code({p: r[2] for p, r in runs.items()})


#: Printed when the literal ``paper`` preset ends without a saddle point (its designed outcome).
PAPER_NO_MU = ("paper preset: {status} — expected: the paper's Problem 1 taken literally (Q = R "
               "= I, no initial offset) is degenerate, its best gains are \"do nothing\" (‖u‖² "
               "in N·m costs far more than ‖q̂‖² in rad and m, so at a fixed μ the gains run "
               "towards k → 0) and no μ trial reaches a saddle point{tail}.")


def robust_passed(record: dict) -> bool:
    """A synthesis record (result.json) that converged with no failing check."""
    verdicts = record.get("checks_pass") or {}
    return record["status"] == "converged" and all(v is not False for v in verdicts.values())


def paper_exit_code(records: dict) -> int:
    """``minmaxpid paper``'s exit code from the two result records {preset: record}: 0 when the
    robust preset converged with every check passing, 1 otherwise. The literal ``paper`` preset
    is run as designed whatever its status (its "no feasible mu" is the expected outcome of a
    degenerate problem), so it does not decide the exit code; bad input (2) never gets here."""
    return 0 if robust_passed(records["robust"]) else 1
