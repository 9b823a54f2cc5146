"""``minmaxpid validate``: certificate, worst-case replay and baselines for tuned gains (see
:mod:`minmaxpid.cli`); also run by ``tune`` and ``paper`` after the synthesis.

    minmaxpid validate RESULT.json --out DIR [--config CONFIG] [--gains FILE ...]
                       [--gain-set NAME=... ...] [--scenarios FILE] [--samples N] [--seed S]
                       [--no-nominal] [--scale-to-worst [M,...]]

--falsify [--falsify-budget N] [--falsify-seed S] also searches the certificate's local region
for a fault that breaks it (:mod:`minmaxpid.validation.falsify`, CMA-ES, N simulations, default
400): falsify.json, falsify.png and a section of validation.md; exit 1 when it finds a violation
beyond the discretisation allowance.

RESULT.json is a ``tune`` result; its problem file (``problem.config``, looked up as written,
then beside the result) is re-read with the result's N and t_f, and the game rebuilt from its
preset (the weights must match the result's). The worst case φ* is read from the result's
trajectory_worst.csv. Gain sets: "tuned", "nominal" (min_k J(k, φ = 0, δ = 0), computed here),
"initial", the config's [evaluation.gains] (the paper's (99) in examples/paper.toml), then each
--gains file and --gain-set. DIR gets validation.json, validation.md, replay.png and the
evaluation's files. --scale-to-worst M,... (default 1) also runs every scenario and Monte Carlo
draw with its fault amplitudes scaled to ‖φ‖² = M·‖φ*‖² (the worst case's fault energy), for each
M; reported (validation.json "scaled", validation.md, the printed summary), not part of the
verdict (:mod:`minmaxpid.validation.scaled`).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from .cli_common import _version, out_flags
from .cli_evaluate import _evaluation_options
from .report.progress import ProgressPrinter

__all__ = ["add_validate_parser", "cmd_validate", "load_result", "run_validation"]


def _config_path(record: dict, result: Path, given: str | None) -> Path:
    if given is not None:
        return Path(given)
    named = (record.get("problem") or {}).get("config")
    if not named:
        raise ValueError(f"{result}: names no problem file (problem.config); give --config")
    for candidate in (Path(named), result.parent / named, result.parent / Path(named).name):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"{result}: its problem file {named!r} is not found (as written or "
                            f"beside the result); give --config CONFIG")


def load_result(path: str | Path, config: str | None = None):
    """(record, problem, game, worst case or None) of a saved ``tune`` result, checked."""
    from .config import load_problem
    from .problem import Horizon
    from .synthesis import Game
    from .validation import WorstCase

    path = Path(path)
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"RESULT {path}: no such file") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"RESULT {path}: not a JSON file ({err})") from None
    if not isinstance(record, dict) or "preset" not in record or "problem" not in record:
        raise ValueError(f"RESULT {path}: not a minmaxpid tune result (no 'preset'/'problem')")
    cfg = _config_path(record, path, config)
    problem = load_problem(cfg)
    rp = record["problem"]
    problem = problem.replace(horizon=Horizon(rp["t_f"], rp["N"]))
    game = Game.from_preset(problem, record["preset"])
    for key, mine in (("Q", game.problem.weights.Q), ("R", game.problem.weights.R)):
        if not np.allclose(np.asarray(rp[key], dtype=float), mine, rtol=1e-12, atol=0):
            raise ValueError(f"RESULT {path}: its {key} differs from what {cfg} gives with the "
                             f"{record['preset']!r} preset: {rp[key]} against {mine.tolist()}")
    tuned_T_f = float(rp.get("filter_time", 0.0))  # results before the filter had none
    if tuned_T_f != game.problem.filter_time:
        raise ValueError(f"RESULT {path}: it was tuned with the measurement filter filter_time = "
                         f"{tuned_T_f:g} s, but {cfg} gives {game.problem.filter_time:g} s with "
                         f"the {record['preset']!r} preset ([controller] filter_time): the gains "
                         f"belong to the controller they were tuned for")
    worst = None
    if record.get("gains") and record.get("worst_case") and record.get("mu") is not None:
        wc = record["worst_case"]
        g = record["gains"]
        k = np.array(g["K_P"] + g["K_D"] + g["K_I"], dtype=np.float64)
        csv = path.parent / wc["phi_file"]
        if not csv.is_file():
            raise FileNotFoundError(f"RESULT {path}: the worst case file {csv} is missing")
        with open(csv, encoding="ascii") as fh:
            header = fh.readline().strip().split(",")
        missing = [c for c in wc["phi_columns"] if c not in header]
        if missing:
            raise ValueError(f"{csv}: no column {missing[0]!r} (the worst case's faults)")
        table = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
        phi = table[:-1, [header.index(c) for c in wc["phi_columns"]]]  # row N: nan
        worst = WorstCase(float(record["mu"]), float(record["J"]), k,
                          np.asarray(wc["delta"], dtype=np.float64), phi)
    return record, cfg, game, worst


def _baselines(game, cfg, settings, files, gain_set_opts, nominal: bool, printer):
    """initial, nominal (tuned here), config, file and option gain sets; nominal's record."""
    from .evaluation.evaluate import GainSet
    from .evaluation.gainsets import check_unique, collect_gain_sets
    from .synthesis.nominal import tune_nominal

    given = list(collect_gain_sets(game.problem, settings, files=files, options=gain_set_opts))
    info = None
    if nominal:
        printer.say("nominal gains: min_k J(k, φ = 0, δ = 0) with the game's weights (Newton)")
        # The problem file's Newton tolerance, as the synthesis uses: the fault-free optimum is
        # flat along a slow integral gain, and the default 1e-4 stops 1.6 % above it there.
        from .synthesis import SynthesisOptions
        nom = tune_nominal(game, SynthesisOptions.from_problem(game.problem).newton,
                           progress=printer)
        info = {"status": nom.status, "reason": nom.reason, "J": nom.J,
                "iterations": len(nom.history), "seconds": nom.seconds,
                "gains": np.asarray(nom.k).tolist()}
        printer.say(f"nominal gains: {nom.status} (J = {nom.J:.6g}, {nom.seconds:.1f} s): "
                    f"{nom.reason}")
        given.insert(0, GainSet("nominal", np.asarray(nom.k), f"min_k J(k, φ = 0, δ = 0): "
                                                              f"{nom.status}"))
    return check_unique(given), info


def parse_multiples(text: str | None) -> tuple[float, ...]:
    """--scale-to-worst's value "0.5,1,2" -> (0.5, 1.0, 2.0); None -> (); ValueError naming the
    flag and the value unless every entry is a distinct positive finite number."""
    if text is None:
        return ()
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if not values or not all(np.isfinite(v) and v > 0 for v in values) \
            or len(set(values)) < len(values):
        raise ValueError(f"--scale-to-worst: expected distinct positive multiples of the worst "
                         f"case's fault energy separated by commas (e.g. 0.5,1,2), got {text!r}")
    return values


def run_validation(game, worst, cfg, *, scenarios=None, samples=None, seed=None, files=(),
                   gain_set_opts=(), nominal: bool = True, printer=None, result=None,
                   scale_to_worst: tuple = ()):
    """Validation, its record and the evaluation's record (nothing written)."""
    from .config import load_evaluation_settings
    from .evaluation.scenarios import load_scenarios
    from .report.evaluation import evaluation_record
    from .validation import ValidationOptions, validate

    t0 = time.perf_counter()
    printer = ProgressPrinter() if printer is None else printer
    p = game.problem
    settings = load_evaluation_settings(cfg)
    scenario_file = settings.scenarios if scenarios is None else (
        None if scenarios == "default" else scenarios)
    scenario_set = load_scenarios(scenario_file, faults=p.faults, t_f=p.horizon.t_f)
    eval_options = _evaluation_options(settings, samples, seed)
    baselines, nominal_info = _baselines(game, cfg, settings, files, gain_set_opts, nominal,
                                         printer)
    if worst is not None and any(g.name == "tuned" for g in baselines):
        raise ValueError("the gain set name 'tuned' is taken by the tuned gains; rename yours")
    printer.say(f"validating: {'tuned, ' if worst is not None else ''}"
                f"{', '.join(g.name for g in baselines)} under {len(scenario_set.scenarios)} "
                f"scenarios of {scenario_set.source}, t_f = {p.horizon.t_f:g} s"
                + (", and the worst case replayed" if worst is not None else ""))
    validation = validate(game, worst, scenario_set, baselines=baselines,
                          options=ValidationOptions(eval_options, scale_to_worst=scale_to_worst),
                          progress=printer)
    # The validation judges every gain set with the game's own weights (like with like).
    weights = {"source": f"the game ({game.preset} preset)", "Q": np.asarray(p.weights.Q),
               "R": np.asarray(p.weights.R), "choice": "game", "results": []}
    ev_record = evaluation_record(validation.evaluation, problem=p, scenario_set=scenario_set,
                                  options=eval_options, config=str(cfg), version=_version(),
                                  weights=weights)
    from .report.validation import validation_record

    record = validation_record(validation, problem=p, evaluation_record=ev_record,
                               result=None if result is None else str(result),
                               nominal=nominal_info, version=_version(),
                               timing={"total_s": time.perf_counter() - t0})
    printer.say(f"validation: {validation.status}: {validation.reason}")
    rep = record.get("replay")
    if rep is not None and rep.get("J_gap_relative") is not None:
        printer.say(f"worst case replayed (φ* held per step): J = {rep['J_continuous']:.6g} "
                    f"against the game's {rep['J_discrete']:.6g} "
                    f"({100 * rep['J_gap_relative']:.3g} %), largest state error "
                    f"{rep['state_error']:.3g} ({rep['state_error_relative']:.2g} of the state's "
                    f"scale {rep['state_scale']:.3g})")
    return validation, record, ev_record


def validation_summary(record: dict, folder: str) -> dict:
    """What a tune result.json / report.md says of its validation."""
    cert = record["certificate"]
    return {"status": record["status"], "reason": record["reason"],
            "report": f"{folder}/validation.md", "data": f"{folder}/validation.json",
            "worse": len(record["worse"]) + len(record["worse_monte_carlo"]),
            "replay": None if record["replay"] is None else {
                k: record["replay"].get(k) for k in ("J_discrete", "J_continuous", "z2_gap",
                                                     "J_gap_relative", "state_error",
                                                     "state_error_relative")},
            "allowance": None if cert is None else cert["allowance"],
            "seconds": record["timing"]["seconds"]}


def cmd_validate(args: argparse.Namespace) -> int:
    """``minmaxpid validate``: see the module docstring."""
    out_dir = Path(args.out)
    if out_dir.exists() and not out_dir.is_dir():
        raise NotADirectoryError(f"--out {out_dir}: exists and is not a directory")
    from .report.validation import write_validation
    falsify_options = _falsify_options(args)  # bad flags: exit 2 before anything runs

    t0 = time.perf_counter()
    multiples = parse_multiples(args.scale_to_worst)
    record, cfg, game, worst = load_result(args.result, args.config)
    printer = ProgressPrinter()
    if worst is None:
        printer.say(f"{args.result}: status {record['status']}, no saddle point: the baselines "
                    "are evaluated, there is no certificate"
                    + (" and no worst case to scale to (--scale-to-worst)" if multiples else ""))
    validation, vrec, ev_record = run_validation(
        game, worst, cfg, scenarios=args.scenarios, samples=args.samples, seed=args.seed,
        files=args.gains, gain_set_opts=args.gain_set, nominal=not args.no_nominal,
        printer=printer, result=args.result, scale_to_worst=multiples)
    falsified = None if falsify_options is None else _falsify(game, worst, validation,
                                                               falsify_options, printer)
    if falsified is not None:
        from .report.falsify import FALSIFY_FILES, falsify_summary

        vrec["falsification"] = falsify_summary(falsified[1])
        vrec["files"] = [*vrec["files"], *FALSIFY_FILES]
    vrec["timing"]["total_s"] = time.perf_counter() - t0
    printer.say(f"writing {out_dir}/")
    write_validation(out_dir, validation, vrec, ev_record, game.problem, falsification=falsified)
    print(f"{game.problem.robot.name}, {record['preset']} preset: validation {vrec['status']} "
          f"({vrec['reason']}); a baseline beats the tuned gains on {len(vrec['worse'])} "
          f"(scenario, metric) pairs and {len(vrec['worse_monte_carlo'])} Monte Carlo class "
          f"medians; {time.perf_counter() - t0:.1f} s. Report: "
          f"{out_dir / 'validation.md'}.")
    if vrec["scaled"] is not None:
        from .report.validation_md import scaled_sentence

        print(scaled_sentence(vrec))
    if falsified is not None:
        from .report.falsify import falsify_sentence

        print(falsify_sentence(vrec["falsification"]))
        if falsified[0].status == "violated":
            return 1
    return 0 if vrec["status"] in ("held", "held within discretisation") else 1


def _falsify_options(args: argparse.Namespace):
    """FalsifyOptions from --falsify, --falsify-budget, --falsify-seed (None without
    --falsify); a ValueError naming the flag and its value for anything else."""
    given = [flag for flag, value in (("--falsify-budget", args.falsify_budget),
                                      ("--falsify-seed", args.falsify_seed)) if value is not None]
    if not args.falsify:
        if given:
            raise ValueError(f"{given[0]} needs --falsify")
        return None

    def integer(flag: str, text: str | None, default: int, low: int) -> int:
        if text is None:
            return default
        try:
            value = int(text, 10)
        except ValueError:
            value = None
        if value is None or value < low:
            raise ValueError(f"{flag}: expected an integer ≥ {low}, got {text!r}")
        return value

    from .validation.falsify import FalsifyOptions, require_cma

    options = FalsifyOptions(budget=integer("--falsify-budget", args.falsify_budget, 400, 1),
                             seed=integer("--falsify-seed", args.falsify_seed, 0, 0))
    try:
        require_cma()
    except ImportError as err:
        raise ValueError(f"--falsify: {err}") from None
    return options


def _falsify(game, worst, validation, options, printer):
    """(Falsification, its falsify.json record), or None without a certificate."""
    from .report.falsify import falsify_record
    from .validation.falsify import falsify

    if worst is None or validation.certificate is None:
        printer.say("--falsify: no saddle point, so no certificate to falsify")
        return None
    printer.say(f"falsifying the certificate: CMA-ES over smooth faults and initial offsets "
                f"inside the local region, {options.budget} simulations, seed {options.seed}")
    box = None if game.P0 is None else np.abs(worst.delta)
    f = falsify(game.problem, worst.k, validation.certificate, delta_box=box,
                phi_start=worst.phi, delta_start=worst.delta, options=options)
    printer.say(f"falsification: {f.status}: {f.reason}")
    return f, falsify_record(f, game.problem)


def add_falsify_flags(parser: argparse.ArgumentParser) -> None:
    """--falsify, --falsify-budget, --falsify-seed (validate only)."""
    parser.add_argument("--falsify", action="store_true",
                        help="also search the certificate's local region for a fault that "
                             "breaks it (CMA-ES in the independent simulator; needs the 'cma' "
                             "package): falsify.json, falsify.png; exit 1 if it finds one "
                             "beyond the discretisation allowance")
    parser.add_argument("--falsify-budget", metavar="N", dest="falsify_budget", default=None,
                        help="simulations of the search (default 400)")
    parser.add_argument("--falsify-seed", metavar="S", dest="falsify_seed", default=None,
                        help="seed of the search (default 0; the same seed, the same search)")


def add_validation_flags(parser: argparse.ArgumentParser) -> None:
    """Flags shared by validate, tune and paper."""
    parser.add_argument("--scenarios", metavar="FILE", default=None,
                        help="scenario file (TOML; 'default': the packaged one)")
    parser.add_argument("--samples", metavar="N", type=int, default=None,
                        help="Monte Carlo samples of the validation (0: none)")
    parser.add_argument("--seed", metavar="S", type=int, default=None, help="Monte Carlo seed")
    parser.add_argument("--no-nominal", dest="no_nominal", action="store_true",
                        help="skip the nominal-gains baseline (min_k J at φ = 0)")


def add_validate_parser(sub) -> None:
    """The ``validate`` sub-command and its flags."""
    v = sub.add_parser(
        "validate", help="check a tune result's certificate in the independent simulator, "
                         "replay its worst case and compare baselines",
        description="For a saved tune result: replay the worst case in the independent "
                    "simulator, evaluate the tuned gains with the nominal, initial, config and "
                    "given gain sets under the scenarios and the Monte Carlo draw, check the "
                    "L2-gain certificate on every response, and write validation.md, "
                    "validation.json, replay.png and the evaluation's files into DIR. Exit 1 "
                    "when the certificate is violated beyond the discretisation gap.")
    v.add_argument("result", metavar="RESULT.json", help="a tune result.json")
    out_flags(v)
    v.add_argument("--config", metavar="CONFIG", default=None,
                   help="problem file (default: the one the result names)")
    v.add_argument("--gains", metavar="FILE", action="append", default=[],
                   help="more gain sets from a JSON file (as for evaluate); repeatable")
    v.add_argument("--gain-set", metavar="NAME=K_P1,...,K_In", dest="gain_set",
                   action="append", default=[], help="a gain set as 3n numbers; repeatable")
    add_validation_flags(v)
    add_falsify_flags(v)
    v.add_argument("--scale-to-worst", metavar="M,...", dest="scale_to_worst", nargs="?",
                   const="1", default=None,
                   help="also run every scenario and Monte Carlo draw scaled to M times the "
                        "worst case's fault energy ‖φ*‖², for each M (default 1): stress runs "
                        "that put the certificate's μ*‖φ‖² term to work; not part of the verdict")
    v.set_defaults(func=cmd_validate)
