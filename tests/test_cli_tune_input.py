"""``minmaxpid tune`` and ``paper`` without a synthesis: their help, the packaged config, the
progress lines, and bad input (one error line naming the flag or file, exit 2, nothing
written). The real synthesis and its files are tests/test_cli_tune.py."""

from pathlib import Path

import pytest
from helpers import run_main

import minmaxpid.cli as cli
from minmaxpid.config import load_problem
from minmaxpid.problem import Horizon

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper.toml"


def short_problem():
    return load_problem(PAPER).replace(horizon=Horizon(0.4, 400))


def test_progress_printer_lines(capsys):
    printer = cli.ProgressPrinter("paper")
    printer({"event": "descent", "mu_c0": 12.5})
    printer({"event": "trial", "mu": 3.0, "kind": "bisection", "bracket": (1.0, 5.0), "step": 2})
    printer({"event": "newton", "mu": 3.0, "iteration": 4, "J": 0.5, "grad_inf": 1e-3,
             "alpha": 0.25, "direction": "newton"})
    printer({"event": "something new", "x": 1.5, "array": [1, 2]})
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 4 and all(l.startswith("minmaxpid: [paper] ") for l in lines)
    assert "μ_c = 12.5" in lines[0]
    assert "μ trial 3 (bisection): μ = 3, bracket [1, 5]" in lines[1]
    assert "Newton  4 at μ = 3: J = 0.5, ‖∇J‖∞ = 1.000e-03, α = 0.25 (newton)" in lines[2]
    assert "something new: x = 1.5" in lines[3]


def test_paper_help_states_the_exit_rule():
    rc, stdout, _ = run_main(["paper", "--help"])
    text = " ".join(stdout.split())
    assert rc == 0 and "Exit code 0 when the robust preset converged" in text
    assert "expected to end with the status 'no feasible mu'" in text and "2 for bad input" in text


def test_paper_config_ships_with_the_package():
    assert cli.paper_config() == PAPER
    copy = Path(cli.__file__).parent / "data" / "paper.toml"
    assert copy.read_text() == PAPER.read_text()  # the installed copy is the example itself


# ---------------------------------------------------------------------------- bad input -> 2
def one_error_line(err: str) -> str:
    lines = [l for l in err.splitlines() if l.startswith("minmaxpid: error: ")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_bad_preset(tmp_path):
    rc, stdout, err = run_main(["tune", PAPER, "--out", tmp_path / "o", "--preset", "fancy"])
    assert rc == 2 and stdout == ""
    line = one_error_line(err)
    assert "--preset" in line and "'fancy'" in line and "robust, paper" in line
    assert list(tmp_path.iterdir()) == []


def test_bad_config_and_step(tmp_path):
    rc, _, err = run_main(["tune", tmp_path / "nope.toml", "--out", tmp_path / "o"])
    assert rc == 2 and "config file not found" in one_error_line(err)
    rc, _, err = run_main(["tune", PAPER, "--out", tmp_path / "o", "--N", "500",
                           "--preset", "paper"])
    assert rc == 2 and "AB4 stability region" in one_error_line(err)
    rc, _, err = run_main(["paper", "--out", tmp_path / "o", "--N", "2"])
    assert rc == 2 and "--N 2" in one_error_line(err)
    rc, _, err = run_main(["paper", "--out", tmp_path / "o", "--t-f", "-1"])
    assert rc == 2 and "--t-f -1.0" in one_error_line(err)
    assert list(tmp_path.iterdir()) == []


def test_plot_overlay_checks_joints(tmp_path):
    from minmaxpid.report.plots import plot_errors

    three = short_problem().simulate()
    two = load_problem(ROOT / "examples" / "planar_2link.toml").replace(
        horizon=Horizon(0.4, 400)).simulate()
    with pytest.raises(ValueError, match="overlay 'arm' must have 3 joints, got 2"):
        plot_errors(three, tmp_path / "e.png", overlay={"arm": two})
    assert not (tmp_path / "e.png").exists()
