"""The robustness–performance curve and the choice of the tuned point (issue 13, item 3): one
real ``minmaxpid tune`` on a linear joint, with a fault energy budget, that must reach
"converged"; its threshold descent and its validation (with the real nominal branch) run too.

Checked: at least 6 points from just above μ* to within 1 % of the fault-free optimum (from
tune_nominal, an independent Newton solve without the fault player); J* falls as μ rises and
never goes below the fault-free optimum; each point is a KKT point; the files (result.json
``curve`` and ``selection``, curve.png, the report's tables). The energy rule's point has the
least bound J* + μE of every point compared, and (the wall does not bind on a linear loop, so
dJ*/dμ = −e* by the envelope theorem) its worst fault's energy e* equals the budget E. A named
μ's constrained saddle point, solved from μ*'s gains, equals the curve's point at that μ
(reached from its neighbour). Bad input for every new key and flag.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types

import numpy as np
import pytest
from helpers import LINEAR_JOINT, joint_game, first_scenarios, run_main

import minmaxpid.synthesis as synthesis_module
from minmaxpid.config import ConfigError, load_problem, problem_from_dict
from minmaxpid.report.synthesis import responses, synthesis_record, write_tune
from minmaxpid.synthesis import SynthesisOptions
from minmaxpid.synthesis.curve import (FACTORS, SPLIT, WITHIN, curve_part, joined,
                                       robustness_curve, upper_grid)
from minmaxpid.synthesis.curve_run import upper_start
from minmaxpid.synthesis.selection import select_mu

pytestmark = LINEAR_JOINT

E = 0.005  # between the worst fault's energies at the curve's ends: an interior optimum

JOINT = """# One mass on a horizontal prismatic joint (m = 2 kg): a linear loop.
[robot]
model = "linear_joint"

[task]
q0 = [0.0]
qd = [0.5]

[gains]
K_P = [100.0]
K_D = [30.0]
K_I = [20.0]

[horizon]
t_f = 4.0
N = 400

[solver]
newton_tol = 1e-7
descent_iterations = 2
certify_iterations = 3
curve_points = 6
"""


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    base = tmp_path_factory.mktemp("curve")
    config = base / "joint.toml"
    config.write_text(JOINT)
    captured = {}
    real = synthesis_module.synthesize

    def spy(*args, **kwargs):
        captured["result"] = real(*args, **kwargs)
        return captured["result"]

    # The validation with its real nominal branch (tune_nominal, the fault-free optimum), on
    # the packaged scenario file's first three scenarios and its [monte_carlo] table.
    scenarios = first_scenarios(base / "scenarios.toml")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(synthesis_module, "synthesize", spy)
        rc, stdout, stderr = run_main(["tune", config, "--fault-energy", E, "--samples", 2,
                                       "--scenarios", scenarios, "--out", base / "out"])
    return rc, stdout, stderr, captured["result"], base


@pytest.fixture(scope="module")
def synthesis(run):
    return run[3]


def test_the_tune_with_a_fault_energy_budget_converges(run):
    rc, stdout, stderr, result, base = run
    assert rc == 0, stderr
    assert result.status == "converged" and result.selection.rule == "fault_energy"
    assert result.trials == ()  # no bisection
    saved = json.loads((base / "out" / "result.json").read_text())
    assert saved["status"] == "converged" and saved["mu"] == pytest.approx(result.mu)
    assert saved["selection"]["fault_energy"] == E and saved["mu_lower"] is None
    assert saved["problem"]["solver"]["fault_energy"] == E
    assert all(v is not False for v in saved["checks_pass"].values()), saved["checks_pass"]
    assert "tuned point (the least bound" in stderr
    # The threshold descent ran (the real path, not a stand-in) and gave μ*'s other start.
    descent = saved["initial"]["descent"]
    assert descent is not None and descent["evaluations"] >= 2


def test_the_validation_ran_its_real_nominal_branch(run):
    rc, stdout, stderr, result, base = run
    val = json.loads((base / "out" / "validation" / "validation.json").read_text())
    nominal = val["nominal_tuning"]
    assert nominal is not None and nominal["status"] == "converged", nominal
    # The same fault-free optimum as the synthesis's own (the curve's end), from another start.
    free = result.initial["fault_free"]
    assert nominal["J"] == pytest.approx(free["J"], rel=1e-6)
    assert nominal["J"] <= min(p.J_nominal for p in result.curve.points) * (1 + 1e-6)
    assert "nominal gains: converged" in stderr
    assert (base / "out" / "validation" / "validation.md").exists()


def test_the_energy_rule_picks_the_least_bound(synthesis):
    sel = synthesis.selection
    bounds = [b for _, _, _, b in sel.candidates]
    assert sel.bound == pytest.approx(min(bounds), rel=1e-12)
    assert sel.bound == pytest.approx(sel.point.J + sel.mu * E, rel=1e-12)
    for p in synthesis.curve.points:  # every curve point, the refined ones among them
        if p.status == "converged":
            assert sel.bound <= p.J + p.mu * E * (1 + 1e-12)
    mus = [m for m, _, _, _ in sel.candidates]
    assert min(mus) < sel.mu < max(mus)  # an interior optimum ...
    # ... where d(J* + μE)/dμ = E − e* = 0 (the Brent search stops within 0.5 % of μ).
    assert sel.point.fault_energy == pytest.approx(E, rel=0.02)
    assert sel.saddle is not None and np.array_equal(synthesis.gains, sel.point.k)


def test_a_named_mu_is_the_curves_point_from_another_start(synthesis):
    point = synthesis.curve.points[3]
    th = synthesis.smallest.threshold
    game = synthesis.game
    sel = select_mu(game, point.mu, synthesis.smallest.mu, (th.k, th.delta, th.phi), None,
                    SynthesisOptions.from_problem(game.problem).newton)
    assert sel.status == "converged" and sel.mu == point.mu
    assert sel.point.J == pytest.approx(point.J, rel=1e-6)
    np.testing.assert_allclose(sel.point.k, point.k, rtol=1e-3)
    assert sel.saddle.checks["kkt_stationarity"] <= 1e-3
    below = select_mu(game, 0.9 * synthesis.smallest.mu, synthesis.smallest.mu,
                      (th.k, th.delta, th.phi), synthesis.curve, synthesis_module.NewtonOptions())
    assert below.status == "infeasible mu" and below.saddle is None and below.mu is None
    assert "not above μ*" in below.reason


def test_an_infeasible_mu_is_reported_without_gains(synthesis, tmp_path):
    below = select_mu(synthesis.game, 0.5 * synthesis.smallest.mu, synthesis.smallest.mu, None,
                      None, synthesis_module.NewtonOptions())
    assert below.status == "infeasible mu"
    result = dataclasses.replace(synthesis, status=below.status, reason=below.reason, mu=None,
                                 gamma=None, saddle=None, selection=below)
    traj = responses(result)
    record = synthesis_record(result, traj, config=None, version="test", timing={})
    write_tune(tmp_path, result, traj, record)
    text = (tmp_path / "report.md").read_text()
    assert "No gains are known to make the faults' problem concave" in text
    assert json.loads((tmp_path / "result.json").read_text())["gains"] is None


def test_the_curve_runs_from_mu_star_to_the_fault_free_end(synthesis):
    c = synthesis.curve
    assert c is not None, synthesis.initial.get("curve")
    points = c.points
    assert len(points) >= 6
    mus = [p.mu for p in points]
    assert mus == sorted(mus) and mus[0] == pytest.approx(1.01 * synthesis.smallest.mu)
    J = np.array([p.J for p in points])
    assert np.all(np.diff(J) < 0.0), J  # J* falls as μ rises
    assert np.all(J >= c.J_free * (1 - 1e-9))  # never below the fault-free optimum
    assert J[-1] <= (1 + WITHIN) * c.J_free and J[-2] > (1 + WITHIN) * c.J_free
    for p in points:
        assert p.status == "converged" and p.stationarity <= 1e-3, p.saddle.reason
        assert p.gamma == pytest.approx(np.sqrt(p.mu)) and p.J_nominal <= p.J
        assert p.slowest_pole[0] < 0.0
        # A linear loop's J is quadratic in the faults: one maximum, reached from above too.
        assert p.on_branch is True


def test_the_curve_is_written(run):
    synthesis, out = run[3], run[4] / "out"
    saved = json.loads((out / "result.json").read_text())["curve"]
    assert len(saved["points"]) == len(synthesis.curve.points)
    assert saved["points"][0]["gains"]["K_P"] == pytest.approx([synthesis.curve.points[0].k[0]])
    assert saved["fault_free"]["status"] == "converged"
    assert [p["on_branch"] for p in saved["points"]] == [True] * len(saved["points"])
    assert [p["reason"] for p in saved["points"]] == [p.saddle.reason for p in synthesis.curve.points]
    assert [p["mu"] for p in saved["points"] if p["tuned"]] == [synthesis.mu]
    record = json.loads((out / "result.json").read_text())
    assert "curve.png" in record["files"]
    assert (out / "curve.png").read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    text = (out / "report.md").read_text()
    assert "**How the tuned point was chosen**" in text and "(tuned)" in text
    assert "**Robustness against performance**" in text
    assert text.count("| converged |") >= len(saved["points"])
    for line in text.splitlines():  # honest brackets (issue 13, item 2), the curve's rows too
        claim = line.replace("at its lower bound", "")  # a gain held at its floor is no μ claim
        if "lower bound" in claim or "lower end" in claim:
            assert any(w in claim for w in ("not a lower bound", "no lower end", "not a proven",
                                            "local")), line


def test_the_upper_chain_from_other_gains_reaches_the_same_points(synthesis):
    """The synthesis starts the points from SPLIT·μ* on from the bisection's gains (w = 0), as
    a second chain. The reference is the one chain of the fixture's curve (through the lower
    points): a KKT point is a property of the problem, not of the start, so the second
    chain's points must be the same ones, and the lower chain's must be the same bits. Its
    two parts computed apart and joined (as two processes do) equal the whole."""
    game, mu_star, J_free = synthesis.game, synthesis.smallest.mu, synthesis.curve.J_free
    th = synthesis.smallest.threshold
    start = (th.k, th.delta, th.phi)
    # Another start: the fault-free optimum's gains, with no fault (not the chain's point).
    upper_start = game.zero_point(np.asarray(synthesis.initial["fault_free"]["gains"]))
    kwargs = dict(J_free=J_free, points=6,
                  options=SynthesisOptions.from_problem(game.problem).newton)
    c = robustness_curve(game, start, mu_star, **kwargs)  # one chain
    split = robustness_curve(game, start, c.mu_star, upper_start=upper_start, **kwargs)
    assert [p.mu for p in split.points] == [p.mu for p in c.points]
    n = sum(p.mu < SPLIT * c.mu_star for p in c.points)
    assert 0 < n < len(c.points)
    for a, b in zip(split.points[:n], c.points[:n]):
        assert a.J == b.J and np.array_equal(a.k, b.k)
    for a, b in zip(split.points[n:], c.points[n:]):
        assert a.status == "converged" and a.stationarity <= 1e-3, a.saddle.reason
        assert a.J == pytest.approx(b.J, rel=1e-6)
        np.testing.assert_allclose(a.k, b.k, rtol=1e-3)
    lower = curve_part(game, start, c.mu_star, **kwargs)
    upper = curve_part(game, start, c.mu_star, upper_start=upper_start, **kwargs)
    whole = joined(c.mu_star, c.J_free, len(FACTORS), lower, upper)
    assert [(p.mu, p.J) for p in whole.points] == [(p.mu, p.J) for p in split.points]
    assert whole.reason == split.reason
    # Without an upper start, the upper part continues the lower chain: the one chain.
    go_on = curve_part(game, start, c.mu_star, lower=lower, **kwargs)
    assert [(p.mu, p.J) for p in lower.points + go_on.points] == [(p.mu, p.J) for p in c.points]


def test_the_upper_chain_starts_from_the_bisection_only_below_its_first_mu():
    game = joint_game("robust")
    grid = upper_grid(1.0)
    assert grid[0] >= SPLIT and all(f * 1.0 in grid for f in FACTORS if f >= SPLIT)
    best = types.SimpleNamespace(mu=0.99 * grid[0], k=np.asarray(game.problem.k0))
    got = upper_start(game, best, grid[0])
    np.testing.assert_array_equal(got[0], game.problem.k0)
    assert not np.any(got[1]) and not np.any(got[2])
    assert upper_start(game, None, grid[0]) is None
    assert upper_start(game, types.SimpleNamespace(mu=grid[0], k=best.k), grid[0]) is None


def test_bad_input_is_refused():
    game = joint_game("robust")
    start = game.zero_point()
    for kwargs, match in (({"mu_star": 0.0, "J_free": 1.0}, "mu_star"),
                          ({"mu_star": 1.0, "J_free": float("nan")}, "J_free"),
                          ({"mu_star": 1.0, "J_free": 1.0, "points": 1}, "points"),
                          ({"mu_star": 1.0, "J_free": 1.0, "extra": (0.5,)}, "extra")):
        with pytest.raises(ValueError, match=match):
            robustness_curve(game, start, **kwargs)
    with pytest.raises(ValueError, match="curve_points"):
        SynthesisOptions(curve_points=1)
    data = {"robot": {"model": "cylindrical_3dof"},
            "task": {"q0": [0, 0, 0], "qd": ["pi/2", 0.2, 0.1]},
            "gains": {"K_P": [120, 100, 50], "K_D": [110, 50, 30], "K_I": [50, 50, 20]}}
    for bad in (1, -2, "8", True):
        with pytest.raises(ConfigError, match="curve_points"):
            problem_from_dict({**data, "solver": {"curve_points": bad}}, source="x.toml")
    assert problem_from_dict({**data, "solver": {"curve_points": 0}}).solver.curve_points == 0
    for table, match in (({"mu": -1.0}, "mu must be a finite positive"),
                         ({"gamma": 0}, "gamma must be a finite positive"),
                         ({"fault_energy": "x"}, "fault_energy"),
                         ({"mu": 2.0, "gamma": 1.5}, "at most one of mu, gamma"),
                         ({"mus": 2.0}, "did you mean 'mu'")):
        with pytest.raises(ConfigError, match=match) as err:
            problem_from_dict({**data, "synthesis": table}, source="x.toml")
        assert "x.toml" in str(err.value) and "[synthesis]" in str(err.value)
    with pytest.raises(ConfigError, match="certify_iterations"):
        problem_from_dict({**data, "synthesis": {"mu": 2.0},
                           "solver": {"certify_iterations": 0}}, source="x.toml")
    with pytest.raises(ConfigError, match="curve_points"):
        problem_from_dict({**data, "synthesis": {"fault_energy": 1.0},
                           "solver": {"curve_points": 0}}, source="x.toml")
    assert problem_from_dict({**data, "synthesis": {"gamma": 1.5}}).solver.mu == 2.25
    for kwargs, match in (({"mu": 0.0}, "mu must"), ({"fault_energy": math.inf}, "fault_energy"),
                          ({"mu": 1.0, "fault_energy": 1.0}, "at most one")):
        with pytest.raises(ValueError, match=match):
            SynthesisOptions(**kwargs)
    problem = problem_from_dict(data)
    with pytest.raises(ValueError, match="paper preset"):
        synthesis_module.synthesize(problem, "paper", SynthesisOptions(mu=2.0))


@pytest.mark.parametrize("argv, match", [
    (["--mu", "-1"], "--mu must be a finite positive number"),
    (["--gamma", "nan"], "--gamma must be a finite positive number"),
    (["--mu", "2", "--fault-energy", "1"], "not allowed with argument"),
    (["--mu", "2", "--preset", "paper"], "paper preset"),
])
def test_bad_point_flags_are_refused(tmp_path, argv, match):
    config = tmp_path / "joint.toml"
    config.write_text(JOINT)
    rc, _, stderr = run_main(["tune", config, "--out", tmp_path / "out", *argv])
    assert rc == 2 and match in stderr, stderr
    assert not (tmp_path / "out").exists()
    assert load_problem(config).solver.mu is None  # the flags change nothing in the file


def _branch_ends_after_iterate_5(monkeypatch, curve_mod, game, k0) -> list:
    """A stand-in for the from-above test on paths k_i = k0(1 + 0.01 i): on the branch up to
    iterate 5. Returns the list the tested iterates are appended to."""
    from types import SimpleNamespace

    asked = []

    def on_branch(game_, options, k, mu, J):
        i = int(round((k[0] / k0[0] - 1.0) / 0.01))
        asked.append(i)
        if i > 5:
            return None
        _, d0, f0 = game.zero_point(k)
        return SimpleNamespace(delta=d0, phi=f0, checks={"J": J}, sweep=None)

    monkeypatch.setattr(curve_mod, "_on_branch", on_branch)
    monkeypatch.setattr(curve_mod, "top_eigenpair", lambda *a, **kw: (0.5, None, 1))
    return asked


def test_an_off_branch_point_falls_back_to_the_last_iterate_on_the_branch(monkeypatch):
    """The wall solve's path leaves the branch after iterate 5 (a stand-in for the from-above
    check): the point becomes iterate 5, "not converged", with the from-above maximum's J and
    the reason naming it; bisection asks about log₂ of the path's length iterates, not all."""
    import dataclasses as dc

    import minmaxpid.synthesis.curve as curve_mod
    from minmaxpid.synthesis.constrained import ConstrainedSaddle
    from minmaxpid.synthesis.saddle import NewtonOptions

    game = joint_game("robust")
    k0 = np.asarray(game.problem.k0)
    path = tuple((k0 * (1.0 + 0.01 * i), 1.0 - 0.01 * i) for i in range(13))
    asked = _branch_ends_after_iterate_5(monkeypatch, curve_mod, game, k0)
    _, d0, f0 = game.zero_point(k0)
    r = ConstrainedSaddle("converged", "a KKT point", 1.0, path[-1][0], np.asarray(d0),
                          np.asarray(f0), path[-1][1], 0.9, ("concavity wall",),
                          {"concavity wall": 1.0}, {"stationarity": 1e-5}, "barrier", 20, 1.0,
                          path)
    back = curve_mod._last_on_branch(game, NewtonOptions(), r)
    assert back.status == "not converged"
    assert np.array_equal(back.k, path[5][0]) and back.J == pytest.approx(path[5][1])
    assert back.active == () and "iterate 5 of 12" in back.reason
    assert len(set(asked)) <= 6 and 0 in asked
    # A path whose start is off the branch too gives nothing to fall back on.
    assert curve_mod._last_on_branch(game, NewtonOptions(), dc.replace(
        r, path=tuple((k * 2.0, J) for k, J in path))) is None


def test_the_branch_watch_stops_at_the_first_tested_iterate_off_it_and_bisects_from_there(
        monkeypatch):
    """The watch tests only the iterates of WATCH and stops at the first off the branch (here
    the branch ends after iterate 5: the watch passes 1 and 4 and stops at 16); the fall-back
    then bisects between the last one it passed and the stop, never the start again."""
    import minmaxpid.synthesis.curve as curve_mod
    from minmaxpid.synthesis.constrained import ConstrainedSaddle
    from minmaxpid.synthesis.saddle import NewtonOptions

    game = joint_game("robust")
    k0 = np.asarray(game.problem.k0)
    asked = _branch_ends_after_iterate_5(monkeypatch, curve_mod, game, k0)
    watch = curve_mod._BranchWatch(game, NewtonOptions(), 1.0)
    path = [(k0, 1.0)]
    for i in range(1, 40):
        path.append((k0 * (1.0 + 0.01 * i), 1.0 - 0.01 * i))
        if not watch(i, *path[-1]):
            break
    assert asked == [1, 4, 16] and watch.bad == 16 and watch.good == 4
    assert tuple(curve_mod.WATCH[:3]) == (1, 4, 16)
    # From 16 on, a solve that leaves the branch runs at most 8 iterations off it untested
    # (at 1.1 μ* on the paper's robot it left after 17, and ran to the cap of 40).
    from minmaxpid.synthesis.interior import MAX_ITERATIONS
    later = [i for i in curve_mod.WATCH if i >= 16] + [MAX_ITERATIONS]
    assert max(b - a for a, b in zip(later, later[1:])) <= 8
    _, d0, f0 = game.zero_point(k0)
    r = ConstrainedSaddle("not converged", "stopped", 1.0, path[-1][0], np.asarray(d0),
                          np.asarray(f0), path[-1][1], 0.9, (), {}, {"stationarity": math.nan},
                          "barrier", 20, 1.0, tuple(path))
    asked.clear()
    back = curve_mod._last_on_branch(game, NewtonOptions(), r, watch.good, watch.above)
    assert np.array_equal(back.k, path[5][0]) and "iterate 5 of 16" in back.reason
    assert 0 not in asked and set(asked) <= set(range(5, 16)) and len(asked) <= 4


def test_the_report_says_why_a_curve_point_is_not_converged():
    """A point that is not a KKT point carries its solve's reason into result.json and report.md."""
    from minmaxpid.report.curve_md import curve_section as _curve

    def point(mu, status, reason):
        return {"mu": mu, "gamma": mu ** 0.5, "J": 1.0 / mu, "J_nominal": 0.5,
                "gains": {"K_P": [1.0], "K_D": [1.0], "K_I": [1.0]},
                "slowest_pole": {"re": -1.0, "im": 0.0}, "status": status, "active": [],
                "on_branch": True, "reason": reason}

    why = "the wall solve's iterate 9 of 40, the last whose maximum is on the branch"
    text = "\n".join(_curve({"J_free": 0.4, "reason": "J* within 1 %", "points": [
        point(1.0, "not converged", why), point(2.0, "converged", "a KKT point")]}))
    assert f"- μ = 1, not converged: {why}" in text
    assert "a KKT point" not in text          # only the points that are not KKT points
    assert "not KKT points" not in "\n".join(_curve({"J_free": 0.4, "reason": "r", "points": [
        point(2.0, "converged", "a KKT point")]}))
