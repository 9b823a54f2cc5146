"""The evaluation verb: gain sets × scenarios × Monte Carlo, reproducible under a seed."""

import numpy as np
import pytest

import minmaxpid as mmp
from minmaxpid.evaluation.evaluate import EvaluationOptions, GainSet, evaluate
from minmaxpid.evaluation.faults import Bias, Scenario
from minmaxpid.evaluation.metrics import response_metrics
from minmaxpid.evaluation.scenarios import ScenarioSet, load_scenarios
from minmaxpid.evaluation.simulator import simulate_scenarios

PAPER_99 = [126.6367, 103.1782, 10.9068, 50.3292, 4.0766, 42.3659, 45.9922, 79.7230, 33.0817]


@pytest.fixture(scope="module")
def problem():
    return mmp.load_problem("examples/paper.toml").replace(horizon=mmp.Horizon(0.6, 600))


@pytest.fixture(scope="module")
def gain_sets(problem):
    return [GainSet("initial", problem.k0), GainSet("paper (99)", np.array(PAPER_99))]


def run(problem, gain_sets, samples, seed):
    scenarios = load_scenarios(None, faults=problem.faults, t_f=problem.horizon.t_f)
    return evaluate(problem, gain_sets, scenarios,
                    options=EvaluationOptions(monte_carlo_samples=samples, seed=seed,
                                              batch_size=16))


def test_monte_carlo_is_reproducible_under_a_fixed_seed(problem, gain_sets):
    events = []
    first = evaluate(problem, gain_sets,
                     load_scenarios(None, faults=problem.faults, t_f=0.6),
                     options=EvaluationOptions(monte_carlo_samples=6, seed=7, batch_size=16),
                     progress=events.append)
    again = run(problem, gain_sets, 6, 7)
    # Another seed needs the draws only: the packaged set's fault-free scenario (each gain set's
    # reference) and its [monte_carlo] table.
    full = load_scenarios(None, faults=problem.faults, t_f=0.6)
    draws = ScenarioSet(tuple(s for s in full.scenarios if s.fault_class == "nominal"),
                        full.monte_carlo, full.source)
    assert len(draws.scenarios) == 1
    other = evaluate(problem, gain_sets, draws,
                     options=EvaluationOptions(monte_carlo_samples=6, seed=8, batch_size=16))
    mc, mc2, mc3 = first.monte_carlo, again.monte_carlo, other.monte_carlo
    assert mc.samples == 6 and len(mc.metrics["initial"]) == 6
    for name in ("initial", "paper (99)"):
        assert mc.metrics[name] == mc2.metrics[name]  # bit for bit: floats compare exactly
        assert mc.metrics[name] != mc3.metrics[name]
        assert mc.summary[name]["q_hat_l2"]["n"] + mc.summary[name]["q_hat_l2"]["missing"] == 6
    assert first.metrics == again.metrics
    assert {c for c in mc.by_class} == {s.fault_class for s in mc.scenarios}
    assert events[-1]["done"] == events[-1]["total"] == first.systems
    assert [e["done"] for e in events] == sorted(e["done"] for e in events)


def test_each_entry_is_the_system_simulated_alone(problem, gain_sets):
    scenario = Scenario("bias p2", "bias", (Bias(1, start=0.2, value=0.01),))
    nominal = Scenario("no fault", "nominal")
    ev = evaluate(problem, gain_sets, ScenarioSet((scenario, nominal), None, "<test>"))
    for g in gain_sets:
        alone, ref = simulate_scenarios(problem, np.stack([g.k, g.k]),
                                        [scenario, Scenario("none", "nominal")])
        expected = response_metrics(alone, z2_nominal=ref.energy["z"])
        got = ev.metrics["bias p2"][g.name]
        for key in ("q_hat_l2", "u_l2", "phi_l2", "ratio", "peak_error_max",
                    "steady_state_error_max", "peak_torque_max"):
            assert got[key] == pytest.approx(expected[key], rel=1e-7), key
        # The fault-free scenario is the reference run itself, under its own name.
        assert ev.metrics["no fault"][g.name]["q_hat_l2"] == pytest.approx(
            response_metrics(ref)["q_hat_l2"], rel=1e-7)
        assert ev.responses[("no fault", g.name)].scenario is nominal
    assert ev.monte_carlo is None and ev.systems == 4  # 2 references + 2 biased runs


def test_bad_gain_sets(problem, gain_sets):
    scenarios = ScenarioSet((), None, "<test>")
    with pytest.raises(ValueError, match="K_P must be positive"):
        GainSet("bad", np.array([-1.0] + PAPER_99[1:]))
    with pytest.raises(ValueError, match="distinct"):
        evaluate(problem, [gain_sets[0], gain_sets[0]], scenarios)
    with pytest.raises(ValueError, match="3n = 9"):
        evaluate(problem, [GainSet("short", np.ones(6))], scenarios)
    with pytest.raises(ValueError, match="at least one"):
        evaluate(problem, [], scenarios)
