"""The paper's Proposition 1 (eqs. 19–23) against hand computations from the printed formulas."""

import json
from pathlib import Path

import numpy as np
import pytest

from minmaxpid.config import load_problem
from minmaxpid.loop import FaultModel
from minmaxpid.robots.properties import model_constants
from minmaxpid.synthesis import check_proposition1

PAPER = Path(__file__).resolve().parents[1] / "examples" / "paper.toml"
K0 = np.array([120.0, 100.0, 50.0, 110.0, 50.0, 30.0, 50.0, 50.0, 20.0])  # eq. (98)


@pytest.fixture(scope="module")
def paper():
    """The paper's experiment (Section 6.1, N = 2000), its constants and φ = 0 trajectory for K0."""
    problem = load_problem(PAPER)
    constants = model_constants(problem.robot)
    return problem, constants, problem.simulate(K0)


@pytest.fixture(scope="module")
def report_k0(paper):
    problem, constants, trajectory = paper
    return check_proposition1(problem, k=K0, constants=constants, trajectory=trajectory)


def test_k0_against_hand_computation(paper, report_k0):
    problem, c, traj = paper
    r = report_k0
    # (19) × α > 0: −a1 α³ + λmin(K_D) α² − λmax(K_I) > 0; its positive real roots bound α.
    roots = np.roots([-c.a1, 30.0, 0.0, -50.0])
    ends = np.sort(roots[(abs(roots.imag) < 1e-12) & (roots.real > 0)].real)
    assert len(ends) == 2
    np.testing.assert_allclose(r.alpha_interval, ends, rtol=1e-10)
    assert ends[0] < r.alpha < ends[0] + 1e-5 * (ends[1] - ends[0])
    # (20)'s motion term: max over the trajectory of (c1 + d1‖q‖)‖q̂‖.
    w = (c.c1 + c.d1 * np.linalg.norm(traj.q, axis=1)) * np.linalg.norm(traj.q_hat, axis=1)
    assert r.trajectory_term == pytest.approx(w.max(), rel=1e-12)
    assert r.trajectory_term_t0 == pytest.approx(c.c1 * np.linalg.norm([np.pi / 2, 0.2, 0.1]))
    bound20 = r.alpha * c.a1 + w.max() - 110.0
    assert bound20 < 20.0  # so (21), μ ≥ λmin(K_I) = 20, sets μ_lo
    assert r.mu_lo == pytest.approx(max(bound20, 20.0), rel=1e-12)
    assert r.mu_lo == 20.0
    assert r.condition("(20)").lhs == pytest.approx(bound20 - 20.0, rel=1e-12)
    # (19) at the chosen α, as printed.
    assert r.condition("(19)").lhs == pytest.approx(
        r.alpha * 30.0 - 50.0 / r.alpha - r.alpha**2 * c.a1, rel=1e-9)
    assert r.holds and all(cond.holds for cond in r.conditions)


def test_22_23_hold_for_k0_with_identity_fv(report_k0):
    # K_D = diag(110, 50, 30), F_v = I: 1 − 110·1 = −109 ≤ 0; (23) = α·(22).
    assert report_k0.condition("(22)").lhs == pytest.approx(-109.0)
    assert report_k0.condition("(23)").lhs == pytest.approx(-109.0 * report_k0.alpha)
    assert report_k0.condition("(22)").holds and report_k0.condition("(23)").holds


def test_22_23_fail_for_small_fv(paper):
    problem, c, traj = paper
    small = problem.replace(faults=FaultModel.from_spec(3, F_p=1.0, F_v=0.001))
    r = check_proposition1(small, k=K0, constants=c, trajectory=traj)
    assert r.sigma_max_Fv == pytest.approx(0.001)
    assert r.condition("(22)").lhs == pytest.approx(1.0 - 0.11)
    assert not r.condition("(22)").holds and not r.condition("(23)").holds
    assert r.alpha_interval is not None and r.mu_lo is None and "(22)" in r.reason


def test_huge_KI_leaves_no_alpha(paper):
    problem, c, traj = paper
    k = K0.copy()
    k[6:] = 1e5  # > 4 λmin(K_D)³ / (27 a1²) ≈ 6.9e4: the cubic of (19) never turns positive
    r = check_proposition1(problem, k=k, constants=c, trajectory=traj)
    assert 4 * 30.0**3 / (27 * c.a1**2) < 1e5
    assert r.alpha_interval is None and r.mu_lo is None
    assert not r.condition("(19)").holds and "no alpha" in r.reason
    assert "no alpha" in r.summary()


@pytest.mark.parametrize("k_D, k_I, binding", [(None, None, "(21)"), (2.0, 0.01, "(20)")])
def test_mu_lo_separates_pass_from_fail(paper, k_D, k_I, binding):
    problem, c, traj = paper
    k = K0.copy()
    if k_D is not None:
        k[3:6], k[6:] = k_D, k_I  # low damping: (20) with λmax(K_D) = 2 sets μ_lo
        traj = problem.simulate(k)
    mu_lo = check_proposition1(problem, k=k, constants=c, trajectory=traj).mu_lo
    assert mu_lo is not None
    for factor in (1.0, 1.01, 3.0, 100.0):
        r = check_proposition1(problem, mu_lo * factor, k=k, constants=c, trajectory=traj)
        assert r.condition("(20)").holds and r.condition("(21)").holds and r.holds
    below = check_proposition1(problem, mu_lo * 0.99, k=k, constants=c, trajectory=traj)
    assert not below.condition(binding).holds and not below.holds


def test_report_is_json_and_labelled(report_k0):
    d = json.loads(json.dumps(report_k0.as_dict()))
    assert d["mu_lo"] == 20.0 and len(d["conditions"]) == 5 and "Proposition 1" in d["source"]
    text = " ".join(report_k0.notes)
    for phrase in ("sufficient", "local", "K_P", "(22) and (23)", "(38)", "(19)", "Hessians"):
        assert phrase in text


def test_default_arguments_simulate(paper):
    problem, _, _ = paper
    r = check_proposition1(problem)  # k0, constants and trajectory computed inside
    assert r.mu_lo == 20.0 and r.constants.a1 == pytest.approx(0.2408, abs=1e-4)


@pytest.mark.parametrize("kwargs, match", [
    (dict(mu=0.0), "mu must be finite and > 0, got 0.0"),
    (dict(mu=-3.0), "mu must be finite and > 0"),
    (dict(mu=float("inf")), "mu must be finite"),
    (dict(mu=float("nan")), "mu must be finite"),
    (dict(k=np.ones(8)), r"k must have shape \(9,\)"),
    (dict(k=-np.ones(9)), "k must be finite and positive"),
])
def test_bad_inputs_name_the_parameter(paper, kwargs, match):
    problem, c, traj = paper
    with pytest.raises(ValueError, match=match):
        check_proposition1(problem, constants=c, trajectory=traj, **kwargs)


def test_bad_types_and_trajectories(paper):
    problem, c, traj = paper
    with pytest.raises(TypeError, match="mu must be a positive number"):
        check_proposition1(problem, "1", constants=c, trajectory=traj)
    with pytest.raises(TypeError, match="constants must be a ModelConstants"):
        check_proposition1(problem, constants={"a1": 1.0}, trajectory=traj)
    bad = type("T", (), {"q": np.full((5, 3), np.nan), "q_hat": np.zeros((5, 3))})()
    with pytest.raises(ValueError, match="trajectory is not finite"):
        check_proposition1(problem, constants=c, trajectory=bad)
