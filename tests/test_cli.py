"""The command line: ``minmaxpid simulate`` writes its files, reports J(k0, φ = 0) of eq. (55)
correctly, and refuses bad input with exit code 2, a message and no files."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import subprocess_env

from minmaxpid.cli import main
from minmaxpid.metrics import settling_times
from minmaxpid.config import load_problem
from minmaxpid.discretize import Trajectory
from minmaxpid.objective import objective
from minmaxpid.problem import Horizon
from minmaxpid.report.outputs import SIMULATION_FILES, write_json, write_simulation
from minmaxpid.report.plots import plot_faults

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "examples" / "paper.toml")
SHORT = ["--N", "200", "--t-f", "0.2"]  # τ = 1 ms as in the paper's run, 10× shorter
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=np.float64)


def j_from_csv(path: Path, q_d) -> float:
    """Eq. (55) with Q = R = I, recomputed from the written file alone:
    τ Σ_{i<N} (‖q̂_i‖² + ‖u_i‖²)."""
    header, data = read_csv(path)
    n = len(q_d)
    t = data[:, 0]
    q = data[:, 1:1 + n]
    u = data[:, header.index("u1"):header.index("u1") + n]
    tau = t[1] - t[0]
    q_hat = q - np.asarray(q_d)
    return tau * float(np.sum(q_hat[:-1] ** 2) + np.sum(u[:-1] ** 2))


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "paper"
    return out, main(["simulate", PAPER, "--out", str(out), *SHORT])


def test_simulate_writes_every_file(short_run):
    out, rc = short_run
    assert rc == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(SIMULATION_FILES)
    for name in ("positions.png", "errors.png", "torques.png"):
        data = (out / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 20_000, name


def test_summary_contents(short_run):
    out, _ = short_run
    s = json.loads((out / "summary.json").read_text())
    assert (s["N"], s["t_f"], s["scheme"]) == (200, 0.2, "ab4")
    assert s["tau"] == pytest.approx(1e-3)
    assert s["gains"] == {"K_P": [120.0, 100.0, 50.0], "K_D": [110.0, 50.0, 30.0],
                          "K_I": [50.0, 50.0, 20.0]}  # eq. (98)
    assert s["robot"]["model"] == "cylindrical_3dof" and s["robot"]["n"] == 3
    assert s["robot"]["parameters"]["m2"] == 2.5  # Table 2
    for key in ("final_error", "max_abs_torque", "settling_time"):
        assert len(s[key]) == 3, key
    assert s["final_error_norm"] == pytest.approx(np.linalg.norm(s["final_error"]))
    # The file's PID reads through its 5 ms measurement filter: state [q̂; q̇; v; m_p; m_v].
    assert s["filter_time"] == 0.005
    assert len(s["eigenvalues"]) == 15 and all(e["re"] < 0 for e in s["eigenvalues"])
    assert s["config"] == PAPER and s["minmaxpid_version"]
    assert {"simulate_s", "total_s"} <= set(s["timing"])
    # Sum of the two parts of (55).
    assert s["J"] == pytest.approx(s["J_terms"]["position"] + s["J_terms"]["control"], rel=1e-12)


def test_summary_J_is_the_objective(short_run):
    out, _ = short_run
    J = json.loads((out / "summary.json").read_text())["J"]
    problem = load_problem(PAPER).replace(horizon=Horizon(0.2, 200))
    phi0 = np.zeros((200, problem.loop.n_phi))
    for mu in (0.0, 532.3096):  # at φ = 0 the value does not depend on μ
        expected = float(objective(problem.scheme, problem.weights, problem.x0, problem.k0,
                                   phi0, mu))
        assert J == pytest.approx(expected, rel=1e-12)
    assert J == pytest.approx(j_from_csv(out / "trajectory.csv", problem.task.qd), rel=1e-12)


def test_trajectory_csv(short_run):
    out, _ = short_run
    header, data = read_csv(out / "trajectory.csv")
    # The whole state: q, q̇, v and the measurement filter's outputs m_p, m_v (5 ms filter).
    assert header == ["t", "q1", "q2", "q3", "dq1", "dq2", "dq3", "v1", "v2", "v3",
                      "mp1", "mp2", "mp3", "mv1", "mv2", "mv3",
                      "u1", "u2", "u3", "tau1", "tau2", "tau3"]
    assert data.shape == (201, 22)
    np.testing.assert_allclose(data[:, 0], np.arange(201) * 1e-3, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(data[0, 1:4], [0.0, 0.0, 0.0])  # q0 = 0
    # The filter starts at the fault-free reading q̂(0) = q0 − q_d, and u = −K_P m_p − K_D m_v −
    # K_I v (the paper's K_P, K_D, K_I of eq. 98).
    np.testing.assert_allclose(data[0, 10:13], -np.array([np.pi / 2, 0.2, 0.1]), rtol=1e-15)
    K_P, K_D, K_I = np.array([120.0, 100.0, 50.0]), np.array([110.0, 50.0, 30.0]), \
        np.array([50.0, 50.0, 20.0])
    np.testing.assert_allclose(data[:, 16:19], -(K_P * data[:, 10:13] + K_D * data[:, 13:16]
                                                 + K_I * data[:, 7:10]), rtol=1e-12, atol=1e-12)
    # τ = u + g(q), g = (0, g (m2 + m3), 0), eq. (97) with Table 2.
    np.testing.assert_allclose(data[:, 20] - data[:, 17], 9.81 * 3.5, rtol=1e-12)


def test_full_horizon_run_and_stdout(tmp_path, capsys):
    out = tmp_path / "full"
    assert main(["simulate", PAPER, "--out", str(out)]) == 0
    captured = capsys.readouterr()
    s = json.loads((out / "summary.json").read_text())
    assert s["N"] == 2000
    _, data = read_csv(out / "trajectory.csv")
    assert data.shape == (2001, 22)
    assert s["J"] == pytest.approx(j_from_csv(out / "trajectory.csv", [np.pi / 2, 0.2, 0.1]),
                                   rel=1e-12)
    lines = captured.out.splitlines()
    assert f"J(k, φ = 0) = {s['J']:.6g}" in captured.out and len(lines) == 11
    assert max(map(len, lines)) < 130  # a short table, not one long line
    assert lines[1] == "gains: initial (the config's [gains])"
    assert lines[2].split() == ["joint", "1", "joint", "2", "joint", "3"]
    assert lines[3].split() == ["K_P", "120", "100", "50"]  # eq. (98)
    assert "loaded" in captured.err and "J(k" not in captured.err


def test_python_dash_m(tmp_path):
    """The `python -m minmaxpid` entry point: a command that runs, and a refusal. (What simulate
    computes is tested in-process above; a subprocess would compile it all again, ~40 s.)"""
    env = subprocess_env()
    result = subprocess.run([sys.executable, "-m", "minmaxpid", "list", "presets"], cwd=ROOT,
                            env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "robust" in result.stdout and "paper" in result.stdout
    bad = subprocess.run([sys.executable, "-m", "minmaxpid", "simulate", str(tmp_path / "x.toml"),
                          "--out", str(tmp_path / "o")], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.startswith("minmaxpid: error: config file not found")
    assert "Traceback" not in bad.stderr


# ------------------------------------------------------------------------ bad input -> exit 2
def run_bad(capsys, argv) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and captured.out == ""
    line = [l for l in captured.err.splitlines() if l.startswith("minmaxpid: error: ")]
    assert len(line) == 1, captured.err
    return line[0]


def test_missing_config(tmp_path, capsys):
    out = tmp_path / "out"
    message = run_bad(capsys, ["simulate", str(tmp_path / "nope.toml"), "--out", str(out)])
    assert "config file not found" in message and "nope.toml" in message
    assert not out.exists()


def test_bad_key(tmp_path, capsys):
    config = tmp_path / "bad.toml"
    config.write_text(Path(PAPER).read_text().replace("K_I = [", "K_J = ["))
    out = tmp_path / "out"
    message = run_bad(capsys, ["simulate", str(config), "--out", str(out)])
    assert "[gains] unknown key 'K_J'" in message
    assert not out.exists()


def test_unstable_step(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()  # an existing folder is left without files
    message = run_bad(capsys, ["simulate", PAPER, "--out", str(out), "--N", "500"])
    # τ = 4 ms: the fast pole ≈ −165 1/s gives τλ ≈ −0.66, outside AB4's −0.3.
    assert "N = 500" in message and "AB4 stability region" in message and "increase N" in message
    assert list(out.iterdir()) == []
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".partial")]


def test_bad_horizon_flag(tmp_path, capsys):
    out = tmp_path / "out"
    message = run_bad(capsys, ["simulate", PAPER, "--out", str(out), "--N", "2"])
    assert "--N 2" in message and "N must be at least 4" in message
    message = run_bad(capsys, ["simulate", PAPER, "--out", str(out), "--t-f", "-1"])
    assert "--t-f -1.0" in message and "t_f must be a finite positive number" in message
    assert not out.exists()


def test_simulate_runs_the_gains_of_a_file_or_an_option(tmp_path, capsys):
    """--gains FILE / --gain-set replace [gains]; J is eq. (55) recomputed at those gains."""
    gains = {"K_P": [100.0, 100.0, 90.0], "K_D": [20.0, 30.0, 90.0], "K_I": [1.0, 2.0, 40.0]}
    (tmp_path / "g.json").write_text(json.dumps({**gains, "name": "mine"}))
    problem = load_problem(PAPER).replace(horizon=Horizon(0.2, 200))
    k = np.concatenate([gains["K_P"], gains["K_D"], gains["K_I"]])
    J = float(objective(problem.scheme, problem.weights, problem.x0, k,
                        np.zeros((200, problem.loop.n_phi)), 0.0))
    flags = (["--gains", str(tmp_path / "g.json")],
             ["--gain-set", "mine=" + ",".join(f"{v:g}" for v in k)])
    for i, flag in enumerate(flags):
        out = tmp_path / f"run{i}"
        assert main(["simulate", PAPER, "--out", str(out), *SHORT, *flag]) == 0
        s = json.loads((out / "summary.json").read_text())
        assert s["gains"] == gains and s["gain_set"].startswith("mine (")
        assert s["J"] == pytest.approx(J, rel=1e-12)
    capsys.readouterr()
    message = run_bad(capsys, ["simulate", PAPER, "--out", str(tmp_path / "two"), *SHORT,
                               *flags[0], *flags[1]])
    assert "simulate runs one gain set; got 2" in message and not (tmp_path / "two").exists()
    message = run_bad(capsys, ["simulate", PAPER, "--out", str(tmp_path / "bad"),
                               "--gain-set", "x=1,2,3"])
    assert "--gain-set 'x=1,2,3': needs 3n = 9 numbers" in message


def test_a_start_up_instability_gets_the_advice_that_applies_and_an_override(tmp_path, capsys):
    """UR5 with 0.3 rad steps: unstable linearised at the initial state only, while every joint
    meets K_P·K_D > m·K_I (M(q_d) diagonal): the advice names the linearisation, not Routh;
    --no-stability-check runs it with a warning, and the run really stays bounded."""
    text = (ROOT / "examples" / "ur5.toml").read_text()
    old = "qd = [0.1, -1.47, 1.47, -1.47, -1.47, 0.1]"
    assert text.count(old) == 1
    config = tmp_path / "ur5_big.toml"
    config.write_text(text.replace(old, "qd = [0.3, -1.27, 1.27, -1.27, -1.27, 0.3]"))
    message = run_bad(capsys, ["simulate", str(config), "--out", str(tmp_path / "a"), *SHORT])
    assert "linearised at the initial state is unstable" in message
    assert "stable at the set-point and every joint meets K_P·K_D > m·K_I" in message
    assert "--no-stability-check" in message and not (tmp_path / "a").exists()
    out = tmp_path / "b"
    assert main(["simulate", str(config), "--out", str(out), *SHORT, "--no-stability-check"]) == 0
    assert "warning: --no-stability-check" in capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert max(e["re"] for e in s["eigenvalues_initial_state"]) > 0.0
    assert max(e["re"] for e in s["eigenvalues"]) < 0.0
    _, data = read_csv(out / "trajectory.csv")
    assert np.all(np.isfinite(data)) and np.abs(data[:, 1:7]).max() < 3.0


def test_out_must_be_empty_unless_force(tmp_path, capsys):
    out = tmp_path / "used"
    out.mkdir()
    (out / "evaluation.json").write_text("{}")
    message = run_bad(capsys, ["simulate", PAPER, "--out", str(out), *SHORT])
    assert f"--out {out}: the folder is not empty (evaluation.json)" in message
    assert "--force" in message and sorted(p.name for p in out.iterdir()) == ["evaluation.json"]
    assert main(["simulate", PAPER, "--out", str(out), *SHORT, "--force"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted([*SIMULATION_FILES, "evaluation.json"])


def test_out_is_a_file(tmp_path, capsys):
    out = tmp_path / "file"
    out.write_text("keep")
    message = run_bad(capsys, ["simulate", PAPER, "--out", str(out)])
    assert "not a directory" in message and out.read_text() == "keep"


def test_version(capsys):
    from importlib.metadata import version  # the installed distribution's, from pyproject.toml
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"minmaxpid {version('minmaxpid')}"


def test_tune_usage_lists_the_presets(capsys):
    from minmaxpid.synthesis.game import PRESETS  # the core's list, not the CLI's copy
    assert main(["tune", "--help"]) == 0
    assert "--preset {" + ",".join(PRESETS) + "}" in capsys.readouterr().out


def test_usage_errors_exit_2(capsys):
    assert main(["simulate", PAPER]) == 2  # --out missing
    assert main([]) == 2
    assert "--out" in capsys.readouterr().err


# ------------------------------------------------------------------------ report pieces
def toy_trajectory(N: int = 50) -> Trajectory:
    t = np.linspace(0.0, 0.5, N + 1)
    q_hat = -np.outer(np.exp(-10 * t), [1.0, 0.2])
    x = np.column_stack([q_hat, np.gradient(q_hat, t, axis=0), np.zeros_like(q_hat)])
    u = -10 * q_hat
    phi = np.column_stack([np.sin(20 * t[:-1]), 0.1 * t[:-1], np.cos(20 * t[:-1]), 0 * t[:-1]])
    return Trajectory(t=t, x=x, u=u, tau=u + 1.0, phi=phi, q_d=np.array([0.5, 0.1]),
                      scheme="ab4")


def test_write_is_all_or_nothing(tmp_path, monkeypatch):
    import minmaxpid.report.outputs as outputs

    problem = load_problem(ROOT / "examples" / "planar_2link.toml")

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(outputs, "plot_torques", broken)
    out = tmp_path / "out"
    with pytest.raises(OSError, match="disk full"):
        write_simulation(out, problem, toy_trajectory(), {"J": 1.0})
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_json_nan_becomes_null_and_is_flagged(tmp_path):
    path = tmp_path / "s.json"
    flagged = write_json(path, {"J": float("nan"), "v": np.array([1.0, np.inf]), "z": 1 + 2j})
    data = json.loads(path.read_text())
    assert data["J"] is None and data["v"] == [1.0, None] and data["z"] == {"re": 1, "im": 2}
    assert flagged == ["J", "v[1]"] and data["non_finite"] == ["J", "v[1]"]


def test_settling_times():
    t = np.arange(6) * 0.1
    q_hat = np.array([[-1.0, 0.0, 1.0], [-0.5, 0.0, 0.5], [-0.01, 0.0, 0.5],
                      [0.03, 0.0, 0.5], [0.01, 0.0, 0.2], [0.0, 0.0, 0.1]])
    # joint 1 enters the ±0.02 band for good at t = 0.4; joint 2 has no initial error; joint 3
    # never settles.
    assert settling_times(t, q_hat) == [pytest.approx(0.4), None, None]


def test_plot_faults(tmp_path):
    path = tmp_path / "faults.png"
    plot_faults(toy_trajectory(), path, joint_types=("revolute", "prismatic"))
    assert path.read_bytes().startswith(PNG_MAGIC) and path.stat().st_size > 20_000
