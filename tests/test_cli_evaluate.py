"""The command line: ``minmaxpid evaluate`` writes evaluation.json, evaluation.md and its
figures for the config's gain sets and any given ones, and refuses bad input with exit code 2,
one message and no output folder."""

import contextlib
import io
import json
import re
from pathlib import Path

import pytest

import minmaxpid.report.evaluation as report_evaluation
from minmaxpid.cli import main
from minmaxpid.config import load_problem
from minmaxpid.evaluation.metrics import METRICS
from minmaxpid.evaluation.scenarios import load_scenarios
from minmaxpid.report.evaluation_md import best_marks

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "examples" / "paper.toml")
# Half the paper's horizon and 8 draws keep the run short (the default scenarios' onsets are
# fractions of t_f).
SHORT = ["--samples", "8", "--t-f", "1.0"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
TINY = """
[[scenario]]
name = "my bias"
[[scenario.fault]]
kind = "bias"
channel = "p1"
start = 0.3
value = 0.02
"""
FAKE_TUNE = {"status": "converged", "reason": "every check passes", "preset": "robust",
             "gains": {"K_P": [150.0, 120.0, 60.0], "K_D": [90.0, 40.0, 25.0],
                       "K_I": [40.0, 40.0, 15.0]}, "mu": 1.73}
EYE = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
# A tune result as result.json records its game: the robust preset's Q = I, R = 1e-4·I.
ROBUST_TUNE = {**FAKE_TUNE, "problem": {"Q": EYE, "R": [[1e-4 * v for v in row] for row in EYE],
                                        "P0": None}}
PAPER_TUNE = {**FAKE_TUNE, "preset": "paper", "problem": {"Q": EYE, "R": EYE, "P0": None}}


def run(argv):
    """main(argv) with stdout and stderr captured: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval") / "paper"
    rc, stdout, stderr = run(["evaluate", PAPER, "--out", str(out), *SHORT])
    record = json.loads((out / "evaluation.json").read_text(encoding="utf-8"),
                        parse_constant=lambda c: pytest.fail(f"{c} in evaluation.json"))
    return out, rc, stdout, stderr, record


@pytest.fixture(scope="module")
def scenario_names():
    problem = load_problem(PAPER)
    return [s.name for s in load_scenarios(None, faults=problem.faults, t_f=1.0).scenarios]


def test_writes_every_file(paper_run, scenario_names):
    out, rc, stdout, stderr, record = paper_run
    assert rc == 0, stderr
    names = sorted(p.name for p in out.iterdir())
    figures = sorted(record["files"]["scenarios"].values())
    assert len(figures) == len(scenario_names) == len(set(figures))
    assert names == sorted(["evaluation.json", "evaluation.md", "montecarlo.png",
                            "montecarlo_by_class.png", *figures])
    assert "responses_bias_all_positions.png" in names  # slugs safe for file names
    for name in names:
        if name.endswith(".png"):
            data = (out / name).read_bytes()
            assert data.startswith(PNG_MAGIC) and len(data) > 10_000, name
    assert str(out / "evaluation.md") in stdout and "initial:" in stdout
    assert "evaluating 2 gain sets (initial, paper (99)) under 9 scenarios" in stderr
    assert "8 Monte Carlo samples (seed 2023)" in stderr
    assert re.search(r"simulated \d+/\d+ systems \(class bias\)", stderr)


def test_json_has_both_gain_sets_and_every_scenario(paper_run, scenario_names):
    _, _, _, _, r = paper_run
    assert r["schema"] == "minmaxpid.evaluation/1" and r["t_f"] == 1.0
    assert r["config"] == PAPER
    assert list(r["gain_sets"]) == ["initial", "paper (99)"]
    assert r["gain_sets"]["initial"]["K_P"] == [120.0, 100.0, 50.0]  # eq. (98)
    assert r["gain_sets"]["paper (99)"]["K_D"] == [50.3292, 4.0766, 42.3659]  # eq. (99)
    assert [s["name"] for s in r["scenarios"]] == scenario_names
    assert r["scenarios"][1]["faults"][0]["kind"] == "bias"
    assert list(r["results"]) == scenario_names
    for row in r["results"].values():
        assert list(row) == ["initial", "paper (99)"]
        for m in row.values():
            assert m["bounded"] is True and set(METRICS) <= set(m)
    assert list(r["nominal"]) == ["initial", "paper (99)"]
    assert r["nominal"]["initial"]["ratio"] is None  # no fault: no energy gain
    mc = r["monte_carlo"]
    assert (mc["samples"], mc["seed"], len(mc["scenarios"])) == (8, 2023, 8)
    for name in ("initial", "paper (99)"):
        assert all(len(mc["metrics"][name][k]) == 8 for k in (*METRICS, "bounded", "status"))
        assert mc["summary"][name]["q_hat_l2"]["n"] == 8
        assert "phi_l2_channel" not in mc["metrics"][name]  # scalars only
    assert set(mc["by_class"]) == {s["class"] for s in mc["scenarios"]}
    assert r["simulator"]["rtol"] == 1e-10 and r["timing"]["systems"] == 2 * (1 + 8 + 8)  # the fault-free scenario is the reference run
    assert r["runs"]["failed"] == [] and r["runs"]["unbounded"] == []


def test_markdown_has_one_table_per_class_and_bold_bests(paper_run):
    out, _, _, _, r = paper_run
    text = (out / "evaluation.md").read_text(encoding="utf-8")
    classes = list(dict.fromkeys(s["class"] for s in r["scenarios"]))
    section = text[text.index("## Fault scenarios"):text.index("## Monte Carlo")]
    assert re.findall(r"^### Class `(\w+)`$", section, re.M) == classes
    for part in section.split("### Class ")[1:]:
        assert part.count("| scenario | gain set |") == 1  # one table per class
    assert "docs/evaluation.md" in text and "## How to read this" in text
    assert "126.637" in text  # the gain sets with their gains
    # The best ‖q̂‖_L2 of "bias p1" is bold, the other is not; ‖φ‖_L2 is never bold.
    row = r["results"]["bias p1"]
    values = {g: m["q_hat_l2"] for g, m in row.items()}
    best = min(values, key=values.get)
    lines = {g: next(line for line in section.splitlines()
                     if line.startswith(f"| bias p1 | `{g}` |")) for g in values}
    for g, line in lines.items():
        cells = [c.strip() for c in line.strip("|").split(" | ")]
        assert cells[2] == (f"**{values[g]:.4g}**" if g == best else f"{values[g]:.4g}")
        assert not cells[4].startswith("**")  # ‖φ‖_L2
    mc = text[text.index("## Monte Carlo"):]
    assert "### All draws" in mc and mc.count("| metric: median (p95) |") == 1 + len(
        r["monte_carlo"]["by_class"])
    assert "**" in mc


def test_best_marks():
    assert best_marks({"a": 1.0, "b": 2.0}, True) == {"a"}
    assert best_marks({"a": 1.00001, "b": 1.0, "c": None}, True) == {"a", "b"}  # 4 digits tie
    assert best_marks({"a": 1.0, "b": 2.0}, None) == set()  # not a merit
    assert best_marks({"a": 1.0}, True) == set()  # one gain set
    assert best_marks({"a": None, "b": None}, True) == set()


def test_tune_result_unbounded_run_and_no_monte_carlo(tmp_path):
    scenarios = tmp_path / "tiny.toml"
    scenarios.write_text(TINY, encoding="utf-8")
    result = tmp_path / "runs" / "robust" / "result.json"
    result.parent.mkdir(parents=True)
    result.write_text(json.dumps(FAKE_TUNE), encoding="utf-8")
    out = tmp_path / "out"
    # K_I far above K_P·K_D (Routh–Hurwitz of s³ + K_D s² + K_P s + K_I): an unstable loop.
    rc, stdout, stderr = run(["evaluate", PAPER, "--out", str(out), "--scenarios",
                              str(scenarios), "--gains", str(result), "--gain-set",
                              "unstable=1,1,1,1,1,1,1e5,1e5,1e5", "--t-f", "1.0"])
    assert rc == 0, stderr  # an unbounded run is a result, not a failure
    r = json.loads((out / "evaluation.json").read_text(encoding="utf-8"))
    assert list(r["gain_sets"]) == ["initial", "paper (99)", "robust", "unstable"]
    assert r["gain_sets"]["robust"]["source"] == f"{result} (converged)"
    assert r["gain_sets"]["robust"]["K_P"] == FAKE_TUNE["gains"]["K_P"]
    assert r["monte_carlo"] is None  # the file has no [monte_carlo]
    assert r["results"]["my bias"]["unstable"]["bounded"] is False
    assert any(u["gain_set"] == "unstable" for u in r["runs"]["unbounded"])
    assert sorted(p.name for p in out.iterdir()) == ["evaluation.json", "evaluation.md",
                                                     "responses_my_bias.png"]
    text = (out / "evaluation.md").read_text(encoding="utf-8")
    assert "| my bias | `unstable` | unbounded |" in text and "No Monte Carlo" in text
    assert "## Runs that did not finish" in text

    # A failed run (the integrator gave up) makes the exit code 1; files are still written.
    # A rerun into the same folder replaces the earlier run's files.
    real = report_evaluation._abnormal

    def with_a_failure(evaluation):
        runs = real(evaluation)
        runs["failed"].append({"scenario": "my bias", "gain_set": "initial",
                               "reason": "step size too small"})
        return runs
    (scenarios.parent / "other.toml").write_text(TINY.replace("my bias", "other"), "utf-8")
    try:
        report_evaluation._abnormal = with_a_failure
        rc, _, stderr = run(["evaluate", PAPER, "--out", str(out), "--force", "--scenarios",
                             str(scenarios.parent / "other.toml"), "--t-f", "1.0"])
    finally:
        report_evaluation._abnormal = real
    assert rc == 1, stderr
    assert sorted(p.name for p in out.iterdir()) == ["evaluation.json", "evaluation.md",
                                                     "responses_other.png"]


def test_weights_of_the_problem_without_a_tune_result(paper_run):
    out, _, stdout, stderr, r = paper_run
    assert r["weights"]["source"] == "problem config" and r["weights"]["results"] == []
    assert r["weights"]["Q"] == EYE and r["weights"]["R"] == EYE  # examples/paper.toml: Q = R = I
    assert "weights: problem config: Q = 1·I, R = 1·I" in stderr
    assert "Judged with the weights: problem config" in stdout
    assert "**problem config**: Q = 1·I, R = 1·I" in (out / "evaluation.md").read_text("utf-8")


def test_a_tune_result_is_judged_with_its_game_weights(tmp_path):
    """Default: the result's game weights (R = 1e-4·I) for every gain set; --weights problem:
    the config's. The metrics are those of evaluate() on the problem with those weights."""
    import numpy as np

    from minmaxpid import GainSet, Horizon, Weights, evaluate

    scenarios = tmp_path / "tiny.toml"
    scenarios.write_text(TINY, encoding="utf-8")
    result = tmp_path / "robust" / "result.json"
    result.parent.mkdir()
    result.write_text(json.dumps(ROBUST_TUNE), encoding="utf-8")
    common = ["--scenarios", str(scenarios), "--gains", str(result), "--t-f", "0.5"]
    rc, stdout, stderr = run(["evaluate", PAPER, "--out", str(tmp_path / "d"), *common])
    assert rc == 0, stderr
    r = json.loads((tmp_path / "d" / "evaluation.json").read_text(encoding="utf-8"))
    w = r["weights"]
    assert w["source"] == "result.json game (robust preset)" and w["choice"] == "default"
    assert w["R"] == ROBUST_TUNE["problem"]["R"] and w["Q"] == EYE
    assert w["results"] == [{"gain_set": "robust", "file": str(result), "preset": "robust",
                             "same": True}]
    line = f"weights: result.json game (robust preset) of {result}: Q = 1·I, R = 0.0001·I"
    assert line in stderr and line in stdout
    text = (tmp_path / "d" / "evaluation.md").read_text(encoding="utf-8")
    assert "**result.json game (robust preset)**: Q = 1·I, R = 0.0001·I" in text

    rc, _, stderr = run(["evaluate", PAPER, "--out", str(tmp_path / "p"), *common,
                         "--weights", "problem"])
    assert rc == 0, stderr
    rp = json.loads((tmp_path / "p" / "evaluation.json").read_text(encoding="utf-8"))
    assert rp["weights"]["source"] == "problem config" and rp["weights"]["R"] == EYE
    assert "weights: problem config: Q = 1·I, R = 1·I" in stderr

    # The reference: evaluate() itself on the config's problem with the result's weights.
    problem = load_problem(PAPER)
    problem = problem.replace(horizon=Horizon(t_f=0.5, N=problem.horizon.N))  # as --t-f 0.5
    scenario_set = load_scenarios(str(scenarios), faults=problem.faults, t_f=0.5)
    gains = [GainSet(name, np.concatenate([g[k] for k in ("K_P", "K_D", "K_I")]))
             for name, g in r["gain_sets"].items()]
    for record, R in ((r, 1e-4), (rp, 1.0)):
        judged = evaluate(problem.replace(weights=Weights(np.eye(3), R * np.eye(3))), gains,
                          scenario_set)
        for g in gains:
            assert record["results"]["my bias"][g.name]["incremental_gain"] == pytest.approx(
                judged.metrics["my bias"][g.name]["incremental_gain"], rel=1e-9)
    # q̂ does not depend on the weights (up to the integrator's steps: the energies ride in the
    # same ODE), ‖z − z⁰‖²/‖φ‖² does (R weighs the torque deviation).
    for g in gains:
        a, b = r["results"]["my bias"][g.name], rp["results"]["my bias"][g.name]
        assert a["q_hat_l2"] == pytest.approx(b["q_hat_l2"], rel=1e-8)
        assert a["incremental_gain"] < 0.5 * b["incremental_gain"]


BAD_SCENARIO = TINY.replace("value = 0.02", "valu = 0.02")


@pytest.mark.parametrize("extra, files, fragments", [
    (["--scenarios", "{tmp}/bad.toml"], {"bad.toml": BAD_SCENARIO},
     ("scenario 'my bias'", "unknown key 'valu'")),
    (["--scenarios", "{tmp}/none.toml"], {}, ("scenario file not found", "none.toml")),
    (["--gains", "{tmp}/nowhere.json"], {}, ("--gains", "nowhere.json: gains file not found")),
    (["--gains", "{tmp}/g.json"], {"g.json": '{"K_P": [1, 2, 3], "K_D": [1, 2, 3]}'},
     ("--gains", "g.json: missing key 'K_I'")),
    (["--gain-set", "fast=1,2,3"], {}, ("--gain-set 'fast=1,2,3'", "needs 3n = 9 numbers")),
    (["--gain-set", "initial=" + ",".join(["1"] * 9)], {},
     ("gain set name 'initial' is used twice",)),
    (["--samples", "-1"], {}, ("--samples must be an integer ≥ 0, got -1",)),
    (["--scenarios", "{tmp}/tiny.toml", "--t-f", "0.2"], {"tiny.toml": TINY},
     ("scenario 'my bias'", "start = 0.3 s", "t_f = 0.2 s")),  # a fault that never acts
    (["--weights", "fancy"], {}, ("--weights must be one of problem, result, got 'fancy'",)),
    (["--weights", "result"], {}, ("--weights result: no --gains FILE is a minmaxpid tune",)),
    (["--gains", "r={tmp}/robust.json", "--gains", "p={tmp}/paper.json"],
     {"robust.json": json.dumps(ROBUST_TUNE), "paper.json": json.dumps(PAPER_TUNE)},
     ("tuned with different weights", "robust.json (robust preset: Q = 1·I, R = 0.0001·I)",
      "paper.json (paper preset: Q = 1·I, R = 1·I)", "--weights problem", "--weights result")),
    (["--gains", "{tmp}/r.json"], {"r.json": json.dumps({**FAKE_TUNE, "problem": {
        "Q": EYE, "R": [[1.0, 0.0], [0.0, 1.0]]}})},
     ("r.json: problem.R must be 3×3 for this robot",)),
])
def test_bad_input_exits_2_before_simulating(tmp_path, extra, files, fragments):
    for name, text in files.items():
        (tmp_path / name).write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    argv = ["evaluate", PAPER, "--out", str(out), "--samples", "0"] + [
        a.format(tmp=tmp_path) for a in extra]
    rc, stdout, stderr = run(argv)
    assert rc == 2, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("minmaxpid: error: "), stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert not out.exists() and stdout == ""
