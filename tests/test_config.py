"""Problem files (minmaxpid.config): the paper's experiment loads exactly, bad input is refused
with a ConfigError that names the file, the [table] key and the value."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from minmaxpid.config import (ConfigError, load_evaluation_settings, load_problem, parse_number,
                              problem_from_dict)
from minmaxpid.discretize import simulate

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper.toml"
PLANAR = ROOT / "examples" / "planar_2link.toml"
PAPER_TEXT = PAPER.read_text(encoding="utf-8")


def edited(tmp_path: Path, old: str, new: str) -> Path:
    """paper.toml with one text edit, written to tmp_path/bad.toml."""
    assert PAPER_TEXT.count(old) == 1, f"edit anchor {old!r} must occur exactly once"
    path = tmp_path / "bad.toml"
    path.write_text(PAPER_TEXT.replace(old, new, 1), encoding="utf-8")
    return path


def raises_config(path: Path, *fragments: str) -> str:
    """Load ``path``; expect a ConfigError starting with the path and containing each fragment."""
    with pytest.raises(ConfigError, match=re.escape(fragments[0])) as info:
        load_problem(path)
    message = str(info.value)
    assert message.startswith(str(path)), message
    for fragment in fragments[1:]:
        assert fragment in message, (fragment, message)
    return message


# ------------------------------------------------------------------------ the paper's values
def test_paper_toml_is_the_papers_experiment():
    problem = load_problem(PAPER)
    robot = problem.robot
    assert robot.name == "cylindrical_3dof" and robot.n == 3
    # Table 2: L2, L3, LA (m), m2, m3 (kg), I1 (kg m²), g (m/s²).
    table2 = {"L2": 0.5, "L3": 0.3, "LA": 0.4, "m2": 2.5, "m3": 1.0, "I1": 0.1, "gravity": 9.81}
    for key, value in table2.items():
        assert robot.parameters()[key] == value, key
    # Section 6.1: q0 = 0, q_d = (π/2 rad, 0.2 m, 0.1 m).
    np.testing.assert_array_equal(problem.task.q0, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(problem.task.qd, [math.pi / 2, 0.2, 0.1])
    np.testing.assert_array_equal(problem.task.dq0, [0.0, 0.0, 0.0])
    # Eq. (98): K_P0, K_D0, K_I0.
    np.testing.assert_array_equal(problem.gains.K_P, [120.0, 100.0, 50.0])
    np.testing.assert_array_equal(problem.gains.K_D, [110.0, 50.0, 30.0])
    np.testing.assert_array_equal(problem.gains.K_I, [50.0, 50.0, 20.0])
    # docs/formulation.md §2: F_p = F_v = I (the paper gives none).
    np.testing.assert_array_equal(problem.faults.F_p, np.eye(3))
    np.testing.assert_array_equal(problem.faults.F_v, np.eye(3))
    # Section 6.1 / docs/formulation.md §3: t_f = 2 s, N = 2000 (τ = 1 ms), AB4.
    assert (problem.horizon.t_f, problem.horizon.N, problem.scheme_name) == (2.0, 2000, "ab4")
    assert problem.horizon.tau == pytest.approx(1e-3, rel=1e-15)
    # The paper's PID reads raw measurements; the file's measurement filter (5 ms) is the
    # robust preset's, and the paper preset drops it (tests/test_consistent_game.py).
    assert problem.filter_time == 0.005 and problem.loop.n_x == 15
    # Objective (47): Q = R = I.
    np.testing.assert_array_equal(problem.weights.Q, np.eye(3))
    np.testing.assert_array_equal(problem.weights.R, np.eye(3))
    # Section 6.1: Newton ε = 1e-4, bisection ε = 1e-3.
    assert problem.solver.newton_tol == 1e-4 and problem.solver.bisection_tol == 1e-3


def test_optional_tables_take_the_papers_defaults():
    data = {"robot": {"model": "cylindrical_3dof"},
            "task": {"q0": [0, 0, 0], "qd": ["pi/2", 0.2, 0.1]},
            "gains": {"K_P": [120, 100, 50], "K_D": [110, 50, 30], "K_I": [50, 50, 20]}}
    problem = problem_from_dict(data)
    assert (problem.horizon.t_f, problem.horizon.N, problem.scheme_name) == (2.0, 2000, "ab4")
    np.testing.assert_array_equal(problem.faults.F_p, np.eye(3))
    np.testing.assert_array_equal(problem.weights.R, np.eye(3))
    assert problem.solver.max_newton_iterations == 50
    assert problem.filter_time == 0.0 and problem.loop.n_x == 9  # no [controller]: the paper's PID


def test_planar_example_is_stable_and_settles():
    problem = load_problem(PLANAR)
    assert problem.robot.name == "planar_2link" and problem.n == 2
    problem.check_stability()  # raises UnstableStepError otherwise
    traj = simulate(problem.scheme, problem.x0, problem.k0, n_steps=problem.horizon.N)
    initial = np.abs(traj.q_hat[0])
    # Inside the 2 % band of the initial error over the last half second.
    assert np.all(np.abs(traj.q_hat[-500:]) <= 0.02 * initial)


# ------------------------------------------------------------------------ number expressions
@pytest.mark.parametrize("text, value", [
    ("pi/2", math.pi / 2), ("-pi/4", -math.pi / 4), ("2*pi/3", 2 * math.pi / 3),
    ("1e-3", 1e-3), (" +pi - 1 ", math.pi - 1), ("0.5*(1 + 1)", 1.0), ("-(-3)", 3.0),
])
def test_pi_expressions(text, value):
    assert parse_number(text) == value


@pytest.mark.parametrize("text, reason", [
    ("sqrt(2)", "a function call"), ("2**3", "the operator **"), ("e", "the name 'e'"),
    ("__import__('os')", "a function call"), ("math.pi", "an attribute"),
    ("'1'", "non-numeric literal"), ("1j", "non-numeric literal"), ("pi/0", "divides by zero"),
    ("1e308*10", "evaluates to inf"), ("1 +", "not a number"), ("", "not a number"),
])
def test_bad_expressions_are_refused(text, reason):
    with pytest.raises(ValueError, match=re.escape(reason)):
        parse_number(text)


def test_expression_in_a_file_names_key_and_text(tmp_path):
    path = edited(tmp_path, 'qd = ["pi/2", 0.2, 0.1]', 'qd = ["pi/2", "sqrt(0.04)", 0.1]')
    raises_config(path, "[task] qd[1] = 'sqrt(0.04)' is not a valid number", "function call")


# ------------------------------------------------------------------------ structure errors
def test_unknown_table(tmp_path):
    path = edited(tmp_path, "[solver]", "[solvr]")
    raises_config(path, "unknown table [solvr]",
                  "valid tables: constraints, controller, evaluation, faults, gains, horizon")


@pytest.mark.parametrize("table, anchor, key", [
    ("robot", 'model = "cylindrical_3dof"', "dof"),
    ("task", "\nq0 = [0.0, 0.0, 0.0]", "q_0"),
    ("faults", "F_p = 1.0", "F_q"),
    ("gains", "K_P = [120.0, 100.0, 50.0]", "K_X"),
    ("horizon", "t_f = 2.0", "tf"),
    ("weights", "Q = 1.0", "P0"),
    ("solver", "newton_tol = 1e-4", "tol"),
    ("controller", "filter_time = 0.005", "T_f"),
])
def test_unknown_key_in_each_table(tmp_path, table, anchor, key):
    path = edited(tmp_path, anchor, f"{anchor}\n{key} = 1")
    raises_config(path, f"[{table}] unknown key {key!r}", "valid keys:")


def test_unknown_key_suggests_the_closest_valid_one(tmp_path):
    # "tf" is one edit from "t_f" (difflib ratio 0.8); "P0" is close to no [weights] key.
    raises_config(edited(tmp_path, "t_f = 2.0", "t_f = 2.0\ntf = 1"), "(did you mean 't_f'?)")
    path = edited(tmp_path, "Q = 1.0", "Q = 1.0\nP0 = 1")
    with pytest.raises(ConfigError) as err:
        load_problem(path)
    assert "did you mean" not in str(err.value)


def test_unknown_robot_parameter(tmp_path):
    path = edited(tmp_path, "m2 = 2.5 ", "mass = 2.5 ")
    raises_config(path, "[robot.parameters]", "'mass'", "m2")


def test_missing_required_key(tmp_path):
    path = edited(tmp_path, 'qd = ["pi/2", 0.2, 0.1]', "")
    raises_config(path, "[task] missing required key 'qd'")


def test_missing_required_table(tmp_path):
    path = edited(tmp_path, "[gains]\nK_P = [120.0, 100.0, 50.0]\nK_D = [110.0, 50.0, 30.0]\n"
                            "K_I = [50.0, 50.0, 20.0]", "")
    raises_config(path, "[gains] table is missing")


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(ConfigError, match=re.escape(f"config file not found: {path}")):
        load_problem(path)


def test_toml_syntax_error_names_the_line(tmp_path):
    path = edited(tmp_path, "t_f = 2.0", "t_f = = 2.0")
    message = raises_config(path, "invalid TOML")
    line = PAPER_TEXT.splitlines().index("t_f = 2.0") + 1
    assert f"line {line}" in message


# ------------------------------------------------------------------------ value errors
@pytest.mark.parametrize("old, new, fragments", [
    # Shapes against the robot's n = 3.
    ("\nq0 = [0.0, 0.0, 0.0]", "\nq0 = [0.0, 0.0]",
     ("[task] q0 must have 3 entries", "[0.0, 0.0]")),
    ("K_P = [120.0, 100.0, 50.0]", "K_P = [120.0, 100.0, 50.0, 1.0]",
     ("[gains] K_P must have 3 entries", "got 4")),
    ("F_p = 1.0", "F_p = [[1.0, 0.0], [0.0, 1.0]]", ("[faults] F_p", "3 rows", "(2, 2)")),
    # Gains must be positive (the brief's wording, from Gains).
    ("K_D = [110.0, 50.0, 30.0]", "K_D = [110.0, -5.0, 30.0]",
     ("[gains] K_D must be positive (positive-definite diagonal gain), got diag(110, -5, 30)",)),
    ("K_I = [50.0, 50.0, 20.0]", "K_I = [50.0, 0.0, 20.0]", ("[gains] K_I must be positive",)),
    # Physical parameters.
    ("m2 = 2.5 ", "m2 = -1 ", ("[robot.parameters] m2", "-1")),
    # Non-finite numbers (nan and inf are valid TOML).
    ('qd = ["pi/2", 0.2, 0.1]', 'qd = ["pi/2", nan, 0.1]',
     ("[task] qd[1] must be a finite number, got nan",)),
    ("K_P = [120.0, 100.0, 50.0]", "K_P = [inf, 100.0, 50.0]",
     ("[gains] K_P[0] must be a finite number, got inf",)),
    ("t_f = 2.0", "t_f = nan", ("[horizon] t_f must be a finite number, got nan",)),
    # A string that is not a number.
    ("K_P = [120.0, 100.0, 50.0]", 'K_P = ["fast", 100.0, 50.0]',
     ("[gains] K_P[0] = 'fast'", "not a valid number")),
    ("F_v = 1.0", 'F_v = "one"', ("[faults] F_v = 'one' is not a valid number",)),
    # Wrong types.
    ("\nq0 = [0.0, 0.0, 0.0]", "\nq0 = 0.0", ("[task] q0 must be a list of 3 numbers", "0.0")),
    ("K_D = [110.0, 50.0, 30.0]", "K_D = [110.0, true, 30.0]",
     ("[gains] K_D[1] must be a number, got True",)),
    # Model and horizon.
    ('model = "cylindrical_3dof"', 'model = "scara"',
     ("[robot] model", "'scara'", "cylindrical_3dof")),
    ('scheme = "ab4"', 'scheme = "euler"',
     ("[horizon] scheme must be one of ['ab4', 'rk4'], got 'euler'",)),
    ("\nN = 2000\n", "\nN = 3\n", ("[horizon] N must be at least 4", "got 3")),
    ("\nN = 2000\n", "\nN = 2000.5\n", ("[horizon] N must be an integer", "2000.5")),
    ("t_f = 2.0", "t_f = 0.0", ("[horizon] t_f must be a finite positive number", "0.0")),
    ("t_f = 2.0", "t_f = -1.0", ("[horizon] t_f must be a finite positive number", "-1.0")),
    # Weights and solver.
    ("R = 1.0", "R = -1.0", ("[weights] R must be positive semi-definite",)),
    ("Q = 1.0", "Q = [1.0, 1.0]",
     ("[weights] Q must be a number, 3 diagonal entries or a 3×3 matrix",)),
    ("newton_tol = 1e-4", "newton_tol = 0.0",
     ("[solver] newton_tol must be a number in (0, 1), got 0.0",)),
    ("max_bisection_steps = 60", "max_bisection_steps = 0",
     ("[solver] max_bisection_steps must be a positive integer",)),
    # The measurement filter: a time constant ≥ 0 (a step too long for it is the stability
    # check's, tests/test_stability.py).
    ("filter_time = 0.005", "filter_time = -0.005",
     ("[controller] filter_time must be a finite number of seconds >= 0", "-0.005")),
    ("filter_time = 0.005", "filter_time = nan",
     ("[controller] filter_time must be a finite number, got nan",)),
    ("filter_time = 0.005", 'filter_time = "fast"',
     ("[controller] filter_time = 'fast' is not a valid number",)),
    ("filter_time = 0.005", "filter_time = true",
     ("[controller] filter_time must be a number, got True",)),
])
def test_bad_values_name_table_key_and_value(tmp_path, old, new, fragments):
    raises_config(edited(tmp_path, old, new), *fragments)


def test_a_table_that_is_a_value(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('robot = "cylindrical_3dof"\n', encoding="utf-8")
    raises_config(path, "[robot] must be a table", "'cylindrical_3dof'")


def test_dict_source_is_named():
    with pytest.raises(ConfigError, match=r"^<dict>: \[robot\] table is missing"):
        problem_from_dict({"task": {"q0": [0], "qd": [1]}, "gains": {}})


# ------------------------------------------------------------------------ [evaluation]
def test_paper_toml_evaluation_table_holds_the_papers_gains():
    from minmaxpid.report.paper import PAPER_GAINS  # eq. (99), as printed

    settings = load_evaluation_settings(PAPER)
    assert settings.scenarios is None  # "default": the packaged scenario file
    assert (settings.samples, settings.seed, settings.rtol, settings.batch_size) == (None,) * 4
    assert list(settings.gains) == ["paper (99)"]
    assert settings.gains["paper (99)"].as_dict() == PAPER_GAINS
    assert settings.simulator_options().rtol == 1e-10  # the simulator's default
    # the packaged copy is the same file
    assert (ROOT / "minmaxpid" / "data" / "paper.toml").read_text(encoding="utf-8") == PAPER_TEXT


def test_evaluation_settings_are_read(tmp_path):
    (tmp_path / "faults.toml").write_text("", encoding="utf-8")
    path = edited(tmp_path, 'scenarios = "default"',
                  'scenarios = "faults.toml"\nsamples = 0\nseed = 7\nrtol = "1e-9"\n'
                  'resolution = 0.002\ngravity = "measured"\nbatch_size = 8')
    s = load_evaluation_settings(path)
    assert s.scenarios == tmp_path / "faults.toml"  # relative to the config file
    assert (s.samples, s.seed, s.rtol, s.resolution, s.gravity, s.batch_size) == (
        0, 7, 1e-9, 0.002, "measured", 8)
    assert s.simulator_options().gravity == "measured"


def test_a_file_without_evaluation_gives_the_defaults():
    s = load_evaluation_settings(PLANAR)
    assert s.scenarios is None and dict(s.gains) == {} and s.samples is None


@pytest.mark.parametrize("old, new, fragments", [
    ('scenarios = "default"', 'scenario = "default"',
     ("[evaluation] unknown key 'scenario'", "valid keys:")),
    ('scenarios = "default"', "scenarios = 5", ("[evaluation] scenarios must be a file name",)),
    ('scenarios = "default"', "samples = -1",
     ("[evaluation] samples must be an integer ≥ 0, got -1",)),
    ('scenarios = "default"', 'seed = "x"', ("[evaluation] seed must be an integer ≥ 0, got 'x'",)),
    ('scenarios = "default"', "batch_size = 0",
     ("[evaluation] batch_size must be an integer ≥ 1, got 0",)),
    ('scenarios = "default"', "rtol = 1e-3", ("[evaluation] rtol must be at most 1e-6",)),
    ('scenarios = "default"', "resolution = -1.0",
     ("[evaluation] resolution must be a finite positive number",)),
    ('scenarios = "default"', "gravity = true",
     ('[evaluation] gravity must be the string "true"',)),
    ('scenarios = "default"', 'gravity = "approx"',
     ("[evaluation] gravity must be 'true' or 'measured', got 'approx'",)),
    ("K_I = [45.9922, 79.7230, 33.0817]", "",
     ("[evaluation.gains.\"paper (99)\"] missing required key 'K_I'",)),
    ("K_I = [45.9922, 79.7230, 33.0817]", "K_I = [45.9922, 79.7230, 33.0817]\nK_X = [1, 1, 1]",
     ("[evaluation.gains.\"paper (99)\"] unknown key 'K_X'",)),
    ("K_P = [126.6367, 103.1782, 10.9068]", "K_P = [126.6367, 103.1782]",
     ("[evaluation.gains.\"paper (99)\"] K_P must have 3 entries", "got 2")),
    ("K_D = [50.3292, 4.0766, 42.3659]", "K_D = [50.3292, -4.0766, 42.3659]",
     ("[evaluation.gains.\"paper (99)\"] K_D must be positive",)),
    ("K_D = [50.3292, 4.0766, 42.3659]", 'K_D = [50.3292, "fast", 42.3659]',
     ("[evaluation.gains.\"paper (99)\"] K_D[1] = 'fast' is not a valid number",)),
    ('[evaluation.gains."paper (99)"]', '[evaluation.gains.fast]\n[evaluation.gains."paper (99)"]',
     ("[evaluation.gains.fast] missing required key 'K_P'",)),  # an empty gain set
])
def test_bad_evaluation_entries_name_table_key_and_value(tmp_path, old, new, fragments):
    path = edited(tmp_path, old, new)
    raises_config(path, *fragments)  # load_problem refuses a broken [evaluation] too
    with pytest.raises(ConfigError, match=re.escape(fragments[0])):
        load_evaluation_settings(path)


def test_missing_scenario_file_is_named(tmp_path):
    path = edited(tmp_path, 'scenarios = "default"', 'scenarios = "nowhere.toml"')
    load_problem(path)  # the problem itself does not need it
    with pytest.raises(ConfigError, match=r"\[evaluation\] scenarios = 'nowhere.toml': scenario "
                                          r"file not found: .*nowhere.toml"):
        load_evaluation_settings(path)
