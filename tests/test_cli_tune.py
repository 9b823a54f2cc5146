"""``minmaxpid tune`` and ``minmaxpid paper``: one real synthesis on a short horizon, shared by the
tests; the files it writes, J* re-evaluated from them, exit codes, bad input, all-or-nothing.

The real run is the paper's experiment cut to t_f = 0.4 s, N = 400 (τ = 1 ms as in the paper;
AB4 needs τ ≲ 1.8 ms for the initial gains) with a loose bisection (tol 0.05, one step after the
bracket) and without the threshold descent, so that it takes well under a minute; other statuses
and ``paper`` reuse its result through a stand-in ``synthesize``.
"""

import csv
import dataclasses
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from helpers import first_scenarios, run_main

import minmaxpid.cli_common as cli_common
import minmaxpid.synthesis as synthesis_module
import minmaxpid.synthesis.nominal as nominal_module
from minmaxpid.config import load_problem
from minmaxpid.discretize import Trajectory
from minmaxpid.metrics import cost_terms
from minmaxpid.problem import Horizon
from minmaxpid.report.synthesis import TUNE_FILES
from minmaxpid.synthesis import Game, SynthesisOptions
from minmaxpid.synthesis.game import game_objective

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper.toml"
SHORT = ["--N", "400", "--t-f", "0.4"]
QUICK = [*SHORT, "--no-validate"]  # the stand-in runs: the real run's validation is tested
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def short_config(path: Path, horizon: bool = False) -> Path:
    """examples/paper.toml with a loose bisection (and, if asked, the short horizon itself)."""
    text = PAPER.read_text().replace("bisection_tol = 1e-3", "bisection_tol = 0.05")
    text = text.replace("max_bisection_steps = 60", "max_bisection_steps = 1")
    if horizon:
        text = text.replace("t_f = 2.0\nN = 2000", "t_f = 0.4\nN = 400")
    assert "bisection_tol = 0.05" in text and (not horizon or "N = 400" in text)
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """The one real synthesis (robust preset), its Synthesis object kept for the stand-ins."""
    base = tmp_path_factory.mktemp("tune")
    config = short_config(base / "short.toml")
    captured = {}
    real = synthesis_module.synthesize

    def spy(problem, preset="robust", options=None, progress=None, **kwargs):
        # The core's threshold descent and μ* = min μ_c (their own tests cover them) cost
        # minutes here: skipped.
        options = dataclasses.replace(SynthesisOptions.from_problem(problem), descend=False,
                                      certify_iterations=0)
        captured["result"] = real(problem, preset, options, progress, **kwargs)
        return captured["result"]

    def nominal(game, options=None, start=None, progress=None):
        # tune_nominal's own tests cover it (tests/test_nominal.py); compiling its Hessian for
        # this robot costs ~30 s, so the CLI wiring gets the initial gains under its name.
        k = np.asarray(game.problem.k0)
        return nominal_module.Nominal("stand-in", "the initial gains (test stand-in)", k,
                                      float(game.problem.objective(k)), {}, (), 0.0)

    out = base / "out"
    # The validation on the packaged scenario file's first three scenarios (nominal and two
    # biases) and its [monte_carlo] table: the wiring is what is tested here, and each scenario
    # costs four simulations (tests/test_scenarios.py covers the whole file).
    scenarios = first_scenarios(base / "scenarios.toml")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(synthesis_module, "synthesize", spy)
        mp.setattr(nominal_module, "tune_nominal", nominal)
        rc, stdout, stderr = run_main(["tune", config, "--out", out, "--preset", "robust",
                                       *SHORT, "--samples", "3", "--scenarios", scenarios])
    result = json.loads((out / "result.json").read_text())
    return SimpleNamespace(out=out, rc=rc, stdout=stdout, stderr=stderr, config=config,
                           synthesis=captured["result"], result=result, base=base)


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=np.float64)


def short_problem():
    return load_problem(PAPER).replace(horizon=Horizon(0.4, 400))


def stand_in(monkeypatch, synthesis, **changes):
    """Replace synthesize by one that returns ``synthesis`` (with ``changes``, preset as asked)."""
    def fake(problem, preset="robust", options=None, progress=None, **kwargs):
        if progress is not None:
            progress({"event": "trial", "mu": 1.0, "kind": "bracket", "bracket": (0.0, math.inf),
                      "step": 0})
        return dataclasses.replace(synthesis, preset=preset, **changes)

    monkeypatch.setattr(synthesis_module, "synthesize", fake)


def stand_in_presets(monkeypatch, synthesis, changes: dict):
    """Like :func:`stand_in`, with the changes of each preset: {preset: {field: value}}."""
    def fake(problem, preset="robust", options=None, progress=None, **kwargs):
        return dataclasses.replace(synthesis, preset=preset, **changes[preset])

    monkeypatch.setattr(synthesis_module, "synthesize", fake)


def passing(saddle, **checks):
    """The saddle point with checks that pass check_verdicts (then ``checks`` over them)."""
    good = {"grad_inf": 0.0, "min_pivot": 1.0, "stage0_max_eig": -1.0,
            "min_eig_reduced_hessian": 1.0, "max_abs_eig_reduced_hessian": 1.0}
    return dataclasses.replace(saddle, status="converged",
                               checks={**saddle.checks, **good, **checks})


def no_comparison(monkeypatch):
    """The paper command without its comparison table and figures (test_paper_command and the
    real run check those; here they would cost ~30 s of matplotlib and threshold solves)."""
    import minmaxpid.report.paper as paper_report
    import minmaxpid.report.synthesis as report

    row = {"label": "paper (99)", "source": "stand-in", "mu": None, "status": None, "gains": None}
    monkeypatch.setattr(paper_report, "comparison", lambda problem, syntheses: [row])
    for name in ("plot_positions", "plot_errors", "plot_torques", "plot_faults"):
        monkeypatch.setattr(report, name, lambda traj, path, **kw: Path(path).write_bytes(b""))


NO_MU = {"status": "no feasible mu", "reason": "stalled at every trial", "mu": None,
         "gamma": None, "saddle": None}


# ----------------------------------------------------------------------------- the real run
def test_exit_code_and_status(tuned):
    assert tuned.result["status"] == tuned.synthesis.status
    assert tuned.rc == (0 if tuned.synthesis.status == "converged" else 1)
    assert tuned.synthesis.saddle is not None, tuned.synthesis.reason
    assert tuned.result["status"] in tuned.stdout and str(tuned.out) in tuned.stdout


def test_every_file_written(tuned):
    # No μ* here (certify_iterations = 0 in the spy), so no curve and no curve.png
    # (tests/test_curve.py writes one).
    files = tuple(name for name in TUNE_FILES if name != "curve.png")
    assert tuned.result["curve"] is None
    assert sorted(p.name for p in tuned.out.iterdir()) == sorted(files + ("validation",))
    assert sorted(tuned.result["files"]) == sorted(files)
    for name in ("positions.png", "errors.png", "torques.png", "faults.png"):
        data = (tuned.out / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 20_000, name
    assert not [p for p in tuned.out.parent.iterdir() if p.name.endswith(".partial")]


def test_validation_after_tune(tuned):
    """tune validates its gains: the folder, the link, and the certificate's own numbers."""
    folder = tuned.out / "validation"
    for name in ("validation.json", "validation.md", "replay.png", "evaluation.json",
                 "evaluation.md"):
        assert (folder / name).is_file(), name
    v = json.loads((folder / "validation.json").read_text())
    s = tuned.synthesis.saddle
    assert v["certificate"]["mu"] == s.mu and v["certificate"]["J"] == s.J
    assert list(v["gain_sets"]) == ["tuned", "nominal", "initial", "paper (99)"]
    assert v["nominal_tuning"]["status"] == "stand-in" and v["monte_carlo"]["draws"] == 3
    w = json.loads((folder / "evaluation.json").read_text())["weights"]  # the game's, said so
    assert w["source"] == "the game (robust preset)"
    assert w["R"] == tuned.result["problem"]["R"] and w["Q"] == tuned.result["problem"]["Q"]
    for name, m in v["margins"].items():  # margin = J* + μ*‖φ‖² − ‖z‖² from the evaluation
        r = json.loads((folder / "evaluation.json").read_text())["results"][name]["tuned"]
        assert m["margin"] == pytest.approx(s.J + s.mu * r["phi_l2"] ** 2 - r["z2"], rel=1e-9)
    replay = v["replay"]
    assert replay["J_discrete"] == pytest.approx(s.J, rel=1e-9)  # the game's own worst case
    assert replay["margin"]["margin"] == pytest.approx(s.J - replay["J_continuous"], rel=1e-9)
    assert [e["scale"] for e in v["ray"]] == [0.5, 2.0, 4.0]  # the stress runs along φ*
    for e in v["ray"]:
        assert e["bound"] == pytest.approx(s.J + e["scale"] ** 2 * (replay["margin"]["bound"] - s.J),
                                           rel=1e-6)  # J* + μ s²(‖φ*‖² + δ*ᵀP0δ*)
    assert list(v["slowest_pole"]) == list(v["gain_sets"])
    lam = v["slowest_pole"]["initial"]  # against the eigenvalues of the linearised loop
    eigs = tuned.synthesis.game.problem.check_stability(tuned.synthesis.game.problem.k0)
    assert lam["re"] == pytest.approx(max(e.real for e in eigs["set-point"]), rel=1e-9)
    assert min(abs(complex(lam["re"], lam["im"]) - e) for e in eigs["set-point"]) < 1e-9
    assert tuned.result["validation"]["status"] == v["status"]
    assert "(validation/validation.md)" in (tuned.out / "report.md").read_text()
    text = (folder / "validation.md").read_text()
    for needle in ("## The certificate", "### Class `bias`", "## Where the tuned gains do worse",
                   "## The worst case replayed", "`nominal`", "certificate margin"):
        assert needle in text, needle


def one_scenario(tmp_path) -> list[str]:
    """--scenarios with a single bias: these tests are about the files, not the scenarios."""
    path = tmp_path / "one.toml"
    path.write_text('[[scenario]]\nname = "bias p1"\n[[scenario.fault]]\nkind = "bias"\n'
                    'channel = "p1"\nstart = 0.1\nvalue = 0.02\n')
    return ["--scenarios", str(path), "--samples", "0", "--no-nominal"]


def test_validate_command_on_a_saved_result(tuned, tmp_path):
    """... and --falsify's wiring (one CMA-ES generation; its search: tests/test_falsify.py)."""
    out = tmp_path / "val"
    rc, stdout, err = run_main(["validate", tuned.out / "result.json", "--out", out,
                                *one_scenario(tmp_path), "--falsify", "--falsify-budget", "4"])
    assert rc in (0, 1), err
    v = json.loads((out / "validation.json").read_text())
    first = json.loads((tuned.out / "validation" / "validation.json").read_text())
    assert v["certificate"] == first["certificate"]  # φ*, δ* read back from the files exactly
    assert v["replay"]["J_discrete"] == first["replay"]["J_discrete"]
    assert v["monte_carlo"] is None and "nominal" not in v["gain_sets"]
    assert "validation" in stdout and str(out / "validation.md") in stdout
    f = json.loads((out / "falsify.json").read_text())
    assert f["evaluations"] == 4 and v["falsification"]["margin"] == f["margin"]
    assert (out / "falsify.png").read_bytes()[:8] == PNG_MAGIC
    assert "## Falsification" in (out / "validation.md").read_text()
    assert f"falsification: {f['status']} in 4 simulations" in stdout and "best margin" in stdout
    held = v["status"] in ("held", "held within discretisation")
    assert rc == (0 if held and f["status"] != "violated" else 1)
    assert [c["unit"] for c in f["channels"]] == ["rad", "m", "m", "rad/s", "m/s", "m/s"]


def test_validate_bad_input(tuned, tmp_path):
    rc, _, err = run_main(["validate", tmp_path / "none.json", "--out", tmp_path / "o"])
    assert rc == 2 and "none.json: no such file" in err
    (tmp_path / "x.json").write_text('{"a": 1}')
    rc, _, err = run_main(["validate", tmp_path / "x.json", "--out", tmp_path / "o"])
    assert rc == 2 and "not a minmaxpid tune result" in err
    record = json.loads((tuned.out / "result.json").read_text())
    record["problem"]["config"] = "gone.toml"
    (tmp_path / "r.json").write_text(json.dumps(record))
    rc, _, err = run_main(["validate", tmp_path / "r.json", "--out", tmp_path / "o"])
    assert rc == 2 and "'gone.toml' is not found" in err and "--config" in err
    assert not (tmp_path / "o").exists()


def test_result_json_is_strict_json(tuned):
    def no_constants(name):
        raise AssertionError(f"non-JSON constant {name} in result.json")

    json.loads((tuned.out / "result.json").read_text(), parse_constant=no_constants)
    assert "non_finite" not in tuned.result


def test_result_json_contents(tuned):
    r, s = tuned.result, tuned.synthesis
    assert r["preset"] == "robust" and isinstance(r["reason"], str) and r["reason"]
    assert set(r["gains"]) == {"K_P", "K_D", "K_I"}
    np.testing.assert_array_equal(np.concatenate([r["gains"][k] for k in ("K_P", "K_D", "K_I")]),
                                  s.saddle.k)
    assert r["mu"] == s.mu and r["gamma"] == pytest.approx(math.sqrt(s.mu))
    assert isinstance(r["mu_lower"], float) and r["mu_lower"] <= r["mu"]
    assert r["J"] == s.saddle.J
    assert {"grad_inf", "min_pivot", "min_eig_reduced_hessian", "stage0_max_eig", "grad_inf_k",
            "grad_inf_delta", "grad_inf_phi"} <= set(r["checks"])
    assert all(isinstance(v, bool) for v in r["checks_pass"].values())
    assert len(r["worst_case"]["delta"]) == 15 and r["worst_case"]["phi_file"] == \
        "trajectory_worst.csv"
    assert len(r["bisection"]) == len(s.trials) >= 1
    for entry, trial in zip(r["bisection"], s.trials):
        assert entry["mu"] == trial.mu and entry["feasible"] is trial.feasible
        assert entry["newton_iterations"] == trial.iterations and len(entry["bracket"]) == 2
        assert {"kind", "status", "reason"} <= set(entry)
    assert r["bisection"][0]["bracket"][1] is None or r["bisection"][0]["feasible"]  # ∞ → null
    assert [h["iteration"] for h in r["newton_history"]] == list(range(len(s.saddle.history)))
    assert {"J", "grad_inf", "alpha", "direction"} <= set(r["newton_history"][0])
    i = r["initial"]
    assert i["gains"] == {"K_P": [120.0, 100.0, 50.0], "K_D": [110.0, 50.0, 30.0],
                          "K_I": [50.0, 50.0, 20.0]}  # eq. (98)
    # The measurement filter leaves a fault no direct path to the torque: no feed-through bound.
    assert i["threshold"] > 0 and i["feedthrough_bound"] == 0.0
    assert r["problem"]["filter_time"] == 0.005
    assert {"mu_lo", "reason", "conditions"} <= set(i["proposition1"])
    assert [c["label"] for c in i["proposition1"]["conditions"]] == \
        ["(19)", "(20)", "(21)", "(22)", "(23)"]
    p = r["problem"]
    assert (p["N"], p["t_f"], p["robot"]["model"]) == (400, 0.4, "cylindrical_3dof")
    assert p["tau"] == pytest.approx(1e-3)
    np.testing.assert_array_equal(p["Q"], np.eye(3))
    np.testing.assert_array_equal(p["R"], 1e-4 * np.eye(3))  # docs/formulation.md §10, ū = 1
    np.testing.assert_array_equal(p["P0"], np.eye(15))  # 5n states: the filter
    assert p["solver"]["bisection_tol"] == 0.05
    assert r["timing"]["total_s"] >= r["timing"]["synthesis_s"] > 0


def test_J_is_reproduced_from_the_files(tuned):
    """J* of result.json = the game objective at the gains, δ* and φ* read back from the files."""
    r = tuned.result
    k = np.concatenate([r["gains"][key] for key in ("K_P", "K_D", "K_I")])
    delta = np.array(r["worst_case"]["delta"])
    header, data = read_csv(tuned.out / r["worst_case"]["phi_file"])
    phi = data[:-1, header.index("phi_p1"):]
    game = Game.from_preset(short_problem(), "robust")
    p = game.problem
    J = float(game_objective(p.scheme, p.weights, p.x0, game.P0, k, delta, phi, r["mu"]))
    assert J == pytest.approx(r["J"], rel=1e-9)
    # And from the states in the file: the running cost on the RK4 stages of each step from
    # the written x_i (the robust game's quadrature) − μ(τΣ‖φ‖² + ‖δ‖²), P0 = I.
    n, tau = 3, data[1, 0] - data[0, 0]
    # q̂, q̇, v and the filter's m_p, m_v: the file holds the whole 5n state.
    x = np.concatenate([data[:, 1:1 + n] - p.task.qd, data[:, 1 + n:1 + 5 * n]], axis=1)
    traj = Trajectory(t=data[:, 0], x=x, u=x[:, :n], tau=x[:, :n], phi=phi, q_d=p.task.qd,
                      scheme="rk4", k=k)
    terms = cost_terms(traj, p.weights, "rk4", p.scheme)
    J_csv = terms["position"] + terms["control"] - r["mu"] * (tau * np.sum(phi ** 2)
                                                              + delta @ delta)
    assert J_csv == pytest.approx(r["J"], rel=1e-8)
    assert r["worst_case"]["J_from_trajectory"] == pytest.approx(r["J"], rel=1e-9)
    # The φ = 0 part: eq. (55) of the tuned gains with the preset's weights.
    assert r["responses"]["tuned"]["J"] == pytest.approx(p.objective(k), rel=1e-10)


def test_trajectory_files(tuned):
    header, worst = read_csv(tuned.out / "trajectory_worst.csv")
    assert header[-6:] == ["phi_p1", "phi_p2", "phi_p3", "phi_v1", "phi_v2", "phi_v3"]
    assert worst.shape == (401, 28) and np.all(np.isnan(worst[-1, 22:]))  # 5n states + filter
    np.testing.assert_allclose(worst[0, 1:4], tuned.result["worst_case"]["delta_q_hat"],
                               atol=1e-15)  # q(0) = q0 + δ_q̂ with q0 = 0
    for name in ("trajectory_tuned.csv", "trajectory_initial.csv"):
        header, data = read_csv(tuned.out / name)
        assert header[:4] == ["t", "q1", "q2", "q3"] and data.shape == (401, 22)
        np.testing.assert_array_equal(data[0, 1:4], 0.0)
    _, initial = read_csv(tuned.out / "trajectory_initial.csv")
    expected = Game.from_preset(short_problem(), "robust").problem.simulate()  # the game's RK4
    np.testing.assert_allclose(initial[:, 1:4], expected.q, rtol=1e-12, atol=1e-14)


def test_report_md(tuned):
    text = (tuned.out / "report.md").read_text()
    r = tuned.result
    assert f"**Status: {r['status_line']}.**" in text and r["status_line"].startswith(r["status"])
    for needle in ("## What was solved", "## Result", "## μ-bisection", "## Newton iterations",
                   "## Initial gains: Proposition 1", "## Responses", "(positions.png)",
                   "(faults.png)", "P0 (on δ)", "0.0001·I", f"{r['mu']:.6g}"):
        assert needle in text, needle


def test_progress_on_stderr(tuned):
    err = tuned.stderr
    assert "μ trial 1 (bracket)" in err and "Newton  0 at μ" in err and "‖∇J‖∞" in err
    assert f"synthesis: {tuned.result['status']}" in err and "writing" in err
    assert all(line.startswith("minmaxpid: ") for line in err.splitlines())


# ------------------------------------------------------------- other outcomes, via stand-ins
def test_converged_exits_0(tuned, tmp_path, monkeypatch):
    descent = {"gains": list(range(1, 10)), "threshold": 0.5, "evaluations": 7, "message": "ok"}
    initial = {**tuned.synthesis.initial, "descent": descent}
    stand_in(monkeypatch, tuned.synthesis, status="converged", reason="closed", initial=initial)
    rc, _, err = run_main(["tune", tuned.config, "--out", tmp_path / "ok", *QUICK])
    assert rc == 0, err
    r = json.loads((tmp_path / "ok" / "result.json").read_text())
    assert r["status"] == "converged"
    assert r["initial"]["descent"]["gains"] == {"K_P": [1, 2, 3], "K_D": [4, 5, 6],
                                                "K_I": [7, 8, 9]}
    text = (tmp_path / "ok" / "report.md").read_text()
    assert "**Status: converged.**" in text and "descended the concavity threshold" in text


def test_a_gain_at_its_bound_is_in_the_status(tuned, tmp_path, monkeypatch):
    """K_I1 held at its floor 1e-3·K_I1(0) (integral action removed): status "converged", and
    the status line, result.json and report.md say which gain sits at which bound."""
    s = tuned.synthesis.saddle
    k0 = np.asarray(tuned.synthesis.game.problem.k0)
    k = np.array(s.k, dtype=np.float64)
    k[6] = 1e-3 * k0[6]  # k = [K_P; K_D; K_I], n = 3: index 6 is K_I1
    saddle = dataclasses.replace(passing(s, active_bounds=[6], gain_bounds=[1e-3, 1e3]), k=k)
    stand_in(monkeypatch, tuned.synthesis, status="converged", saddle=saddle)
    no_comparison(monkeypatch)  # (the figures only)
    rc, stdout, err = run_main(["tune", tuned.config, "--out", tmp_path / "b", *QUICK])
    assert rc == 0, err  # still converged: the checks hold for the free gains
    line = "converged — K_I1 at its lower bound (1e-3 × initial: integral action removed)"
    r = json.loads((tmp_path / "b" / "result.json").read_text())
    assert r["status"] == "converged" and r["status_line"] == line
    assert r["at_bounds"] == [{"gain": "K_I1", "index": 6, "value": k[6], "bound": "lower",
                               "limit": pytest.approx(1e-3 * 50.0, rel=1e-15), "factor": 1e-3,
                               "meaning": "integral action removed"}]  # K_I1(0) = 50, eq. (98)
    assert f"status {line}" in stdout and f"synthesis: {line}" in err
    text = (tmp_path / "b" / "report.md").read_text()
    assert f"**Status: {line}.**" in text
    assert "**K_I1 = 0.05** at its lower bound 0.05 (1e-3 × initial): integral action removed" \
        in text


def test_no_feasible_mu_exits_1_with_files(tuned, tmp_path, monkeypatch):
    out = tmp_path / "none"
    out.mkdir()
    (out / "trajectory_worst.csv").write_text("from an earlier run")
    stand_in(monkeypatch, tuned.synthesis, status="no feasible mu", reason="none found",
             mu=None, gamma=None, saddle=None)
    rc, stdout, _ = run_main(["tune", tuned.config, "--out", out, "--force", *QUICK])
    assert rc == 1 and "no feasible mu" in stdout
    r = json.loads((out / "result.json").read_text())
    assert r["status"] == "no feasible mu" and r["gains"] is None and r["J"] is None
    assert r["worst_case"] is None and r["newton_history"] == []
    assert sorted(p.name for p in out.iterdir()) == sorted(r["files"])
    assert not (out / "trajectory_worst.csv").exists()  # a stale file is not left behind
    assert "no tuned gains" in (out / "report.md").read_text()


def test_validate_without_a_saddle_point_evaluates_the_baselines(tuned, tmp_path, monkeypatch):
    stand_in(monkeypatch, tuned.synthesis, status="no feasible mu", reason="none found",
             mu=None, gamma=None, saddle=None)
    run_main(["tune", tuned.config, "--out", tmp_path / "none", *QUICK])
    rc, stdout, err = run_main(["validate", tmp_path / "none" / "result.json", "--out",
                                tmp_path / "val", *one_scenario(tmp_path)])
    assert rc == 1, err  # nothing was certified
    v = json.loads((tmp_path / "val" / "validation.json").read_text())
    assert v["status"] == "no certificate" and v["certificate"] is None and v["replay"] is None
    assert list(v["gain_sets"]) == ["initial", "paper (99)"] and v["worse"] == []
    assert "no saddle point" in err
    assert "None: the synthesis found no saddle point" in (tmp_path / "val" /
                                                          "validation.md").read_text()


def test_failed_write_leaves_nothing(tuned, tmp_path, monkeypatch):
    import minmaxpid.report.synthesis as report

    def broken(*args, **kwargs):
        raise OSError("disk full")

    stand_in(monkeypatch, tuned.synthesis)
    monkeypatch.setattr(report, "plot_positions", broken)  # after result.json and the CSVs
    rc, _, err = run_main(["tune", tuned.config, "--out", tmp_path / "out", *QUICK])
    assert rc == 2 and "minmaxpid: error: disk full" in err
    assert list(tmp_path.iterdir()) == []


def test_paper_command(tuned, tmp_path, monkeypatch):
    stand_in(monkeypatch, tuned.synthesis)
    monkeypatch.setattr(cli_common, "paper_config", lambda: short_config(tmp_path / "p.toml", True))
    out = tmp_path / "cmp"
    rc, stdout, _ = run_main(["paper", "--out", out, "--no-validate"])
    r = json.loads((out / "robust" / "result.json").read_text())
    robust_ok = r["status"] == "converged" and False not in r["checks_pass"].values()
    assert rc == (0 if robust_ok else 1)
    for preset in ("robust", "paper"):
        r = json.loads((out / preset / "result.json").read_text())
        assert r["preset"] == preset and (out / preset / "faults.png").is_file()
    text = (out / "report.md").read_text()
    for needle in ("paper (99)", "532.3096", "126.637", "ours, paper preset",
                   "ours, robust preset", "initial (98)", "## Why the rows differ",
                   "μ_c, robust weights", "(robust/report.md)"):
        assert needle in text, needle
    assert str(out / "report.md") in stdout
    rows = json.loads((out / "comparison.json").read_text())["rows"]
    assert [row["label"] for row in rows] == ["paper (99)", "ours, paper preset",
                                              "ours, robust preset", "initial (98)"]
    assert rows[0]["mu"] == 532.3096 and rows[0]["gains"]["K_D"] == [50.3292, 4.0766, 42.3659]
    assert rows[0]["least_damped_pole"]["im"] == pytest.approx(5.4, abs=0.05)  # docs/formulation.md §8
    assert all(row["threshold"]["robust"]["value"] > 0 for row in rows)


def test_paper_exits_0_when_only_the_literal_preset_has_no_feasible_mu(tuned, tmp_path,
                                                                       monkeypatch):
    """The paper preset's 'no feasible mu' is its designed outcome: exit 0, one line saying why."""
    stand_in_presets(monkeypatch, tuned.synthesis, {
        "robust": {"status": "converged", "saddle": passing(tuned.synthesis.saddle)},
        "paper": NO_MU})
    monkeypatch.setattr(cli_common, "paper_config", lambda: short_config(tmp_path / "p.toml", True))
    no_comparison(monkeypatch)
    rc, stdout, err = run_main(["paper", "--out", tmp_path / "cmp", "--no-validate"])
    assert rc == 0, err
    assert json.loads((tmp_path / "cmp" / "paper" / "result.json").read_text())["status"] == \
        "no feasible mu"
    lines = [l for l in stdout.splitlines() if l.startswith("paper preset: no feasible mu")]
    assert len(lines) == 1 and "expected" in lines[0] and "degenerate" in lines[0]
    assert "does not set the exit code" in lines[0]


@pytest.mark.parametrize("robust", [
    {"status": "bracket not closed"},                     # not converged
    {"status": "converged", "grad_inf": 1.0},             # converged, but a check fails
], ids=["not-converged", "check-fails"])
def test_paper_exits_1_when_the_robust_preset_fails(tuned, tmp_path, monkeypatch, robust):
    robust = dict(robust)
    saddle = passing(tuned.synthesis.saddle, **({"grad_inf": robust.pop("grad_inf")}
                                                 if "grad_inf" in robust else {}))
    stand_in_presets(monkeypatch, tuned.synthesis, {
        "robust": {**robust, "saddle": saddle},
        "paper": {"status": "converged", "saddle": passing(tuned.synthesis.saddle)}})
    monkeypatch.setattr(cli_common, "paper_config", lambda: short_config(tmp_path / "p.toml", True))
    no_comparison(monkeypatch)
    rc, stdout, err = run_main(["paper", "--out", tmp_path / "cmp", "--no-validate"])
    assert rc == 1, err
    r = json.loads((tmp_path / "cmp" / "robust" / "result.json").read_text())
    assert r["status"] == robust["status"]
    assert (r["status"] != "converged") or r["checks_pass"]["grad_inf"] is False
    assert "paper preset: no feasible mu" not in stdout  # the literal preset has a saddle here
