"""Gain sets for `minmaxpid evaluate` (minmaxpid.evaluation.gainsets): every source form reads
back the gains it holds, and every bad input is a GainSetError naming the file or option, the
key and the value."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from minmaxpid.config import load_evaluation_settings, load_problem
from minmaxpid.evaluation.evaluate import GainSet
from minmaxpid.evaluation.gainsets import (GainSetError, check_unique, collect_gain_sets,
                                           config_gain_sets, gain_set_from_option,
                                           gain_sets_from_json, initial_gain_set)

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper.toml"
# Eq. (99) of Milić, Kasać & Lukas (2023), as in examples/paper.toml.
P99 = {"K_P": [126.6367, 103.1782, 10.9068], "K_D": [50.3292, 4.0766, 42.3659],
       "K_I": [45.9922, 79.7230, 33.0817]}
K99 = np.array(P99["K_P"] + P99["K_D"] + P99["K_I"])
FAST = {"K_P": [200.0, 150.0, 80.0], "K_D": [60.0, 40.0, 20.0], "K_I": [30.0, 30.0, 10.0]}
KFAST = np.array(FAST["K_P"] + FAST["K_D"] + FAST["K_I"])


@pytest.fixture(scope="module")
def problem():
    return load_problem(PAPER)


def write(path: Path, data) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(data if isinstance(data, str) else json.dumps(data), encoding="utf-8")
    return path


def tune_result(folder: Path, gains=FAST, status="converged") -> Path:
    """A minimal `minmaxpid tune` result.json (the keys gainsets reads)."""
    return write(folder / "result.json", {"status": status, "reason": "all checks pass",
                                          "preset": "robust", "gains": gains, "mu": 1.7})


# ------------------------------------------------------------------------ the sources
def test_initial_and_config_gain_sets(problem):
    g = initial_gain_set(problem)
    assert g.name == "initial" and g.source == "config [gains]"
    np.testing.assert_array_equal(g.k, [120, 100, 50, 110, 50, 30, 50, 50, 20])  # eq. (98)
    (paper,) = config_gain_sets(load_evaluation_settings(PAPER))
    assert paper.name == "paper (99)" and "evaluation.gains" in paper.source
    np.testing.assert_array_equal(paper.k, K99)


def test_tune_result_is_named_after_its_folder(tmp_path):
    path = tune_result(tmp_path / "runs" / "robust")
    (g,) = gain_sets_from_json(path, 3)
    assert g.name == "robust" and g.source == f"{path} (converged)"
    np.testing.assert_array_equal(g.k, KFAST)


def test_a_tune_result_records_its_controllers_filter(tmp_path):
    """problem.filter_time travels with the gains (0 for results written before the filter)."""
    base = {"status": "converged", "preset": "robust", "gains": FAST, "mu": 1.7}
    for T_f, problem in ((0.005, {"Q": np.eye(3).tolist(), "R": np.eye(3).tolist(),
                                  "filter_time": 0.005}),
                         (0.0, {"Q": np.eye(3).tolist(), "R": np.eye(3).tolist()})):
        path = write(tmp_path / f"r{T_f}" / "result.json", {**base, "problem": problem})
        (g,) = gain_sets_from_json(path, 3)
        assert g.weights["filter_time"] == T_f


def test_plain_gains_file_named_by_key_or_stem(tmp_path):
    (g,) = gain_sets_from_json(write(tmp_path / "fast.json", FAST), 3)
    assert g.name == "fast" and g.source == str(tmp_path / "fast.json")
    np.testing.assert_array_equal(g.k, KFAST)
    (g,) = gain_sets_from_json(write(tmp_path / "b.json", {**P99, "name": "paper"}), 3)
    assert g.name == "paper"
    np.testing.assert_array_equal(g.k, K99)


def test_mapping_of_gain_sets_and_an_evaluation_json(tmp_path):
    both = {"fast": FAST, "paper (99)": {**P99, "source": "config [gains]"}}
    found = gain_sets_from_json(write(tmp_path / "sets.json", both), 3)
    assert [g.name for g in found] == ["fast", "paper (99)"]
    assert found[1].source.endswith("[paper (99)], from config [gains]")
    np.testing.assert_array_equal(found[0].k, KFAST)
    # an evaluation.json is read through its "gain_sets" (its other keys are ignored)
    evaluation = {"schema": "minmaxpid.evaluation/1", "t_f": 2.0, "gain_sets": both,
                  "results": {}}
    again = gain_sets_from_json(write(tmp_path / "evaluation.json", evaluation), 3)
    assert [g.name for g in again] == ["fast", "paper (99)"]
    np.testing.assert_array_equal(again[1].k, K99)


def test_name_equals_file_renames(tmp_path):
    path = tune_result(tmp_path / "robust")
    (g,) = gain_sets_from_json(f"mine={path}", 3)
    assert g.name == "mine"
    np.testing.assert_array_equal(g.k, KFAST)
    with pytest.raises(GainSetError, match="renames one gain set; .* has 2: fast, slow"):
        gain_sets_from_json(f"x={write(tmp_path / 's.json', {'fast': FAST, 'slow': FAST})}", 3)


def test_gain_set_option():
    g = gain_set_from_option("fast=" + ",".join(map(str, KFAST)), 3)
    assert g.name == "fast" and g.source == "--gain-set"
    np.testing.assert_array_equal(g.k, KFAST)


def test_collect_keeps_the_order_of_the_sources(problem, tmp_path):
    files = [tune_result(tmp_path / "robust"), write(tmp_path / "mine.json", P99)]
    sets = collect_gain_sets(problem, load_evaluation_settings(PAPER), files=files,
                             options=["cli=" + ",".join(["10"] * 9)])
    assert [g.name for g in sets] == ["initial", "paper (99)", "robust", "mine", "cli"]
    assert all(isinstance(g, GainSet) for g in sets)


# ------------------------------------------------------------------------ the errors
@pytest.mark.parametrize("content, fragments", [
    ("{not json", ("invalid JSON", "line 1")),
    ("[1, 2]", ("expected a JSON object, got list",)),
    ({"K_P": [1, 2, 3], "K_D": [1, 2, 3]}, ("missing key 'K_I'",)),
    ({**FAST, "K_p": [1, 2, 3]}, ("unknown key 'K_p'", "valid keys: K_P, K_D, K_I, name")),
    ({**FAST, "K_D": [1.0, 2.0]}, ("K_D must have n = 3 entries", "got 2: [1.0, 2.0]")),
    ({**FAST, "K_P": 5}, ("K_P must be a list of n = 3 numbers", "got 5")),
    ({**FAST, "K_I": [1.0, 0.0, 1.0]}, ("K_I[1] must be positive", "got 0.0")),
    ({**FAST, "K_I": [1.0, -2.0, 1.0]}, ("K_I[1] must be positive", "got -2.0")),
    ('{"K_P": [NaN, 1, 1], "K_D": [1, 1, 1], "K_I": [1, 1, 1]}', ("K_P[0] must be finite",
                                                                  "got nan")),
    ({**FAST, "K_D": [1.0, "fast", 1.0]}, ("K_D[1] must be a number, got 'fast'",)),
    ({**FAST, "K_D": [1.0, True, 1.0]}, ("K_D[1] must be a number, got True",)),
    ({**FAST, "name": ""}, ("a gain set needs a non-empty name",)),
    ({"fast": FAST, "broken": {"K_P": [1, 1, 1]}}, ("'broken'", "missing key 'K_D'")),
    ({"fast": FAST, "note": "hello"}, ("not a gains file", "'fast', 'note'")),
    ({}, ("not a gains file", "got the keys none")),
    ({"status": "no feasible mu", "reason": "no saddle", "preset": "paper", "gains": None},
     ("the tune result has no tuned gains", "'no feasible mu'")),
    ({"status": "converged", "preset": "robust", "gains": {"K_P": [1, 1, 1]}},
     ("gains: missing key 'K_D'",)),
])
def test_bad_gains_files(tmp_path, content, fragments):
    path = write(tmp_path / "bad.json", content)
    with pytest.raises(GainSetError, match=re.escape(f"--gains {path}: ")) as info:
        gain_sets_from_json(path, 3)
    for fragment in fragments:
        assert fragment in str(info.value), (fragment, str(info.value))


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(GainSetError, match=r"--gains .*nowhere.json: gains file not found"):
        gain_sets_from_json(tmp_path / "nowhere.json", 3)
    with pytest.raises(GainSetError, match="is a directory, not a gains file"):
        gain_sets_from_json(tmp_path, 3)
    with pytest.raises(GainSetError, match="the name before '=' is empty"):
        gain_sets_from_json(f"={tmp_path / 'x.json'}", 3)


@pytest.mark.parametrize("text, fragment", [
    ("fast", "expected NAME=K_P1,...,K_I3"),
    ("=1,2,3,4,5,6,7,8,9", "expected NAME="),
    ("fast=1,2,3,4,5,6,7,8", "needs 3n = 9 numbers (K_P, K_D, K_I for each of the 3 joints"),
    ("fast=1,2,3,4,5,6,7,8,9,10", "got 10"),
    ("fast=1,2,3,4,x,6,7,8,9", "number 5 ('x') is not a number"),
    ("fast=1,2,3,4,5,6,7,8,", "number 9 ('') is not a number"),
    ("fast=1,2,3,4,5,-6,7,8,9", "K_D[2] must be positive"),
    ("fast=1,2,3,4,5,6,nan,8,9", "K_I[0] must be finite, got nan"),
    ("fast=inf,2,3,4,5,6,7,8,9", "K_P[0] must be finite, got inf"),
])
def test_bad_gain_set_options(text, fragment):
    with pytest.raises(GainSetError, match=re.escape(f"--gain-set {text!r}: ")) as info:
        gain_set_from_option(text, 3)
    assert fragment in str(info.value), str(info.value)


def test_duplicate_names_across_sources(problem, tmp_path):
    path = write(tmp_path / "initial.json", FAST)  # named "initial" by its stem
    with pytest.raises(GainSetError, match=re.escape(
            f"gain set name 'initial' is used twice: by config [gains] and by {path}")):
        collect_gain_sets(problem, files=[path])
    with pytest.raises(GainSetError, match="'paper \\(99\\)' is used twice: by config "
                                           "\\[evaluation.gains.\"paper \\(99\\)\"\\] and by "
                                           "--gain-set"):
        collect_gain_sets(problem, load_evaluation_settings(PAPER),
                          options=["paper (99)=" + ",".join(["1"] * 9)])
    a, b = tune_result(tmp_path / "x" / "robust"), tune_result(tmp_path / "y" / "robust", P99)
    with pytest.raises(GainSetError, match="'robust' is used twice.*--gains NAME=FILE"):
        collect_gain_sets(problem, files=[a, b])
    assert len(collect_gain_sets(problem, files=[a, f"robust2={b}"])) == 3
    assert check_unique([]) == ()


def test_a_repeat_with_the_same_gains_is_kept_once(problem, tmp_path):
    # An evaluation.json's gain sets re-run with the config that made them.
    evaluation = {"schema": "minmaxpid.evaluation/1", "gain_sets": {
        "initial": {"K_P": [120.0, 100.0, 50.0], "K_D": [110.0, 50.0, 30.0],
                    "K_I": [50.0, 50.0, 20.0], "source": "config [gains]"},
        "paper (99)": {**P99, "source": "config [evaluation.gains]"}, "fast": FAST}}
    path = write(tmp_path / "evaluation.json", evaluation)
    sets = collect_gain_sets(problem, load_evaluation_settings(PAPER), files=[path])
    assert [g.name for g in sets] == ["initial", "paper (99)", "fast"]
    assert sets[0].source == "config [gains]"  # the first source is kept


def test_a_tune_result_carries_its_game_weights(problem, tmp_path):
    """result.json's problem.Q, problem.R (the game's) ride with its gains; the weights chosen
    for an evaluation follow the rules of minmaxpid.evaluation.weights."""
    from minmaxpid.evaluation.weights import WeightsError, judging_weights

    def result(folder, preset, r):
        path = tune_result(tmp_path / folder)
        data = json.loads(path.read_text())
        data.update(preset=preset, problem={"Q": np.eye(3).tolist(),
                                            "R": (r * np.eye(3)).tolist()})
        return write(path, data)

    robust = result("robust", "robust", 1e-4)
    (g,) = gain_sets_from_json(robust, 3)
    assert g.weights["preset"] == "robust" and g.weights["file"] == str(robust)
    np.testing.assert_array_equal(g.weights["R"], 1e-4 * np.eye(3))
    (renamed,) = gain_sets_from_json(f"mine={robust}", 3)
    assert renamed.name == "mine" and renamed.weights["preset"] == "robust"
    np.testing.assert_array_equal(renamed.weights["R"], g.weights["R"])
    assert gain_sets_from_json(tune_result(tmp_path / "bare"), 3)[0].weights is None  # none saved
    initial = initial_gain_set(problem)

    w, rec = judging_weights(problem, [initial])  # no tune result: the config's Q = R = I
    assert w == problem.weights and rec["source"] == "problem config" and rec["results"] == []
    w, rec = judging_weights(problem, [initial, g])
    np.testing.assert_array_equal(w.R, 1e-4 * np.eye(3))
    assert rec["source"] == "result.json game (robust preset)" and rec["choice"] == "default"
    w, rec = judging_weights(problem, [initial, g], "problem")
    assert w == problem.weights and rec["source"] == "problem config"

    (paper,) = gain_sets_from_json(result("literal", "paper", 1.0), 3)
    with pytest.raises(WeightsError, match=r"tuned with different weights .*robust preset: Q = "
                                           r"1·I, R = 0\.0001·I.*paper preset: Q = 1·I, R = 1·I"):
        judging_weights(problem, [initial, g, paper])
    w, rec = judging_weights(problem, [initial, paper, g], "result")  # the first result's
    np.testing.assert_array_equal(w.R, np.eye(3))
    assert rec["source"] == "result.json game (paper preset)"
    assert [(r["gain_set"], r["same"]) for r in rec["results"]] == [("literal", True),
                                                                    ("robust", False)]
    with pytest.raises(WeightsError, match="--weights must be one of problem, result, got 'both'"):
        judging_weights(problem, [initial, g], "both")
