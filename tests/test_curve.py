"""The robustness–performance curve (issue 13, item 3): one real synthesis on the linear joint.

Checked: at least 6 points from just above μ* to within 1 % of the fault-free optimum (from
tune_nominal, an independent Newton solve without the fault player); J* falls as μ rises and
never goes below the fault-free optimum; each point is a KKT point; the files (result.json
``curve``, curve.png, the report's table); bad input.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import joint_game

import minmaxpid as mmp
from minmaxpid.config import ConfigError, problem_from_dict
from minmaxpid.report.synthesis import responses, synthesis_record, write_tune
from minmaxpid.synthesis import NewtonOptions, SynthesisOptions
from minmaxpid.synthesis.curve import WITHIN, robustness_curve


@pytest.fixture(scope="module")
def synthesis():
    game = joint_game("robust")
    options = SynthesisOptions(NewtonOptions(tol=1e-7), bisection_tol=0.05, descend=False,
                               certify_iterations=3, curve_points=6)
    return mmp.synthesize(game.problem, options=options, game=game)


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


def test_the_curve_is_written(synthesis, tmp_path):
    traj = responses(synthesis)
    record = synthesis_record(synthesis, traj, config=None, version="test", timing={})
    write_tune(tmp_path, synthesis, traj, record)
    saved = json.loads((tmp_path / "result.json").read_text())["curve"]
    assert len(saved["points"]) == len(synthesis.curve.points)
    assert saved["points"][0]["gains"]["K_P"] == pytest.approx([synthesis.curve.points[0].k[0]])
    assert saved["fault_free"]["status"] == "converged"
    assert "curve.png" in record["files"]
    assert (tmp_path / "curve.png").read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    text = (tmp_path / "report.md").read_text()
    assert "**Robustness against performance**" in text
    assert text.count("| converged |") >= len(saved["points"])
    for line in text.splitlines():  # honest brackets (issue 13, item 2), the curve's rows too
        claim = line.replace("at its lower bound", "")  # a gain held at its floor is no μ claim
        if "lower bound" in claim or "lower end" in claim:
            assert any(w in claim for w in ("not a lower bound", "no lower end", "not a proven",
                                            "local")), line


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
