"""Pole constraints (issue 13, item 4): [constraints] min_decay / min_damping, their margins
against the closed-form loop matrix of one linear joint (tests/linear_joint.py, NumPy
eigenvalues), refusal of violating trials, the feasibility phase, the status when they are
infeasible, and bad input. That μ* under a constraint equals the feasible part of a dense scan
is checked in tests/test_certified.py (it reuses that scan)."""

import math

import numpy as np
import pytest

from helpers import LINEAR_JOINT, joint_game
from linear_joint import loop_matrices
from minmaxpid.config import ConfigError, problem_from_dict
from minmaxpid.constraints import PoleConstraints, feasible_gains
from minmaxpid.synthesis import synthesize
from minmaxpid.synthesis.linesearch import StepRejected
from minmaxpid.synthesis.saddle import check_admissible

pytestmark = LINEAR_JOINT

MASS = 2.0  # helpers.joint_game's joint


def closed_form(k):
    A, *_ = loop_matrices(*k, m=MASS)
    lam = np.linalg.eigvals(A)
    return float(np.min(-lam.real)), float(np.min(-lam.real / np.abs(lam)))


@pytest.mark.parametrize("k", [(100.0, 30.0, 20.0), (100.0, 2.0, 20.0), (5.0, 40.0, 1.0)])
def test_margins_match_the_closed_form_loop(k):
    g = joint_game()
    c = PoleConstraints(min_decay=0.25, min_damping=0.2)
    m = c.margins(g.problem.loop, np.asarray(k))
    decay, damping = closed_form(k)
    assert m.decay == pytest.approx(decay, rel=1e-9)
    assert m.damping == pytest.approx(damping, rel=1e-9)
    assert m.decay_margin == pytest.approx(decay - 0.25, rel=1e-9, abs=1e-12)
    assert m.ok == (decay >= 0.25 and damping >= 0.2)


def test_a_violating_trial_is_refused_with_the_pole_named():
    g = joint_game()
    p = g.problem
    loose = PoleConstraints(min_damping=0.1)
    k_bad = np.array([100.0, 2.0, 20.0])  # ζ ≈ 0.07 (closed form above)
    assert closed_form(k_bad)[1] < 0.1 < closed_form(p.k0)[1]
    check_admissible(p.scheme, p.k0, p.x0, p.horizon.t_f, loose)  # meets it: no exception
    with pytest.raises(StepRejected, match=r"constraint: pole .* damping .* min_damping = 0.1"):
        check_admissible(p.scheme, k_bad, p.x0, p.horizon.t_f, loose)
    slow = PoleConstraints(min_decay=50.0)
    with pytest.raises(StepRejected, match=r"decays at .* below min_decay = 50 1/s"):
        check_admissible(p.scheme, p.k0, p.x0, p.horizon.t_f, slow)


def test_the_feasibility_phase_finds_gains_that_meet_the_constraints():
    g = joint_game()
    loop = g.problem.loop
    c = PoleConstraints(min_damping=0.5)
    k_bad = np.array([100.0, 2.0, 20.0])
    k, m = feasible_gains(loop, k_bad, c)
    assert m.ok and closed_form(k)[1] >= 0.5
    assert np.all(np.abs(np.log(k / k_bad)) <= math.log(100.0) + 1e-9)
    same, m0 = feasible_gains(loop, g.problem.k0, PoleConstraints(min_damping=0.1))
    assert np.array_equal(same, g.problem.k0) and m0.ok


def test_infeasible_constraints_give_a_status_before_any_solve():
    g = joint_game()
    # Gains within a factor 100 of (100, 30, 20) on a 2 kg joint cannot decay at 10⁴ 1/s.
    p = g.problem.replace(constraints=PoleConstraints(min_decay=1e4))
    res = synthesize(p)
    assert res.status == "infeasible constraints" and res.gains is None and not res.trials
    assert "min_decay = 1e+04 1/s" in res.reason or "min_decay = 10000 1/s" in res.reason


CONFIG = {"robot": {"model": "planar_2link"}, "task": {"q0": [0, 0], "qd": [0.5, 0.5]},
          "gains": {"K_P": [50, 50], "K_D": [10, 10], "K_I": [1, 1]}}


def test_config_reads_and_refuses_constraints():
    p = problem_from_dict({**CONFIG, "constraints": {"min_decay": "1/4", "min_damping": 0.3}})
    assert p.constraints == PoleConstraints(0.25, 0.3)
    assert problem_from_dict(CONFIG).constraints.active is False
    for table, match in (({"min_decay": -1.0}, r"\[constraints\] min_decay must be a finite "
                                               r"number ≥ 0 \(1/s\), got -1.0"),
                         ({"min_damping": 1.0}, r"\[constraints\] min_damping must be a number "
                                                r"in \[0, 1\), got 1.0"),
                         ({"min_damping": "nan"}, r"min_damping"),
                         ({"min_decai": 1.0}, r"unknown key 'min_decai' \(did you mean "
                                              r"'min_decay'\?\)")):
        with pytest.raises(ConfigError, match=match):
            problem_from_dict({**CONFIG, "constraints": table})
    with pytest.raises(ValueError, match="min_damping must be"):
        PoleConstraints(min_damping=True)


def test_every_gain_set_a_synthesis_returns_meets_the_constraints():
    """The linear joint under min_decay = 0.1 1/s: the bisection's gains end on the boundary
    (the floor binds) and μ*'s gains meet it too; result.json's margins say so."""
    import dataclasses

    from minmaxpid.report.synthesis import responses, synthesis_record
    from minmaxpid.synthesis import SynthesisOptions
    g = joint_game()
    p = g.problem.replace(constraints=PoleConstraints(min_decay=0.1))
    options = dataclasses.replace(SynthesisOptions.from_problem(p), descend=False,
                                  certify_iterations=2)
    res = synthesize(p, options=options)
    assert res.gains is not None, res.reason
    decay_tuned = closed_form(res.gains)[0]
    assert 0.1 <= decay_tuned <= 0.1 * 1.01, "the floor binds the tuned gains"
    assert res.smallest.threshold is not None and closed_form(res.smallest.k)[0] >= 0.1
    margins = synthesis_record(res, responses(res))["constraints"]["margins"]
    assert set(margins) == {"initial", "tuned", "mu_star"} and all(m["ok"] for m in margins.values())
    assert margins["tuned"]["decay"] == pytest.approx(decay_tuned, rel=1e-9)
    # The curve's gain sets too (a constrained saddle point enforces the floor like the rest).
    assert res.curve is not None and res.curve.points, res.initial.get("curve")
    for point in res.curve.points:
        assert closed_form(point.k)[0] >= 0.1 * (1 - 1e-6), (point.mu, point.active)
