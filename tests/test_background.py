"""The curve in a second process beside the bisection (minmaxpid.synthesis.background, curve_run).

The reference is the same call in this process: the second process must return the same numbers
bit for bit (the same compiled code on the same machine) and relay the same progress events.
Its failures are outcomes, not crashes: arguments that do not pickle run here, a call that cannot
be made there says so (setup), a call that raises there raises here with its message; a running
job is stopped when the synthesis no longer needs it. Bad values of the new key are refused.
"""

from __future__ import annotations

import math
import os
import pickle
import types
from pathlib import Path

import numpy as np
import pytest
from helpers import LINEAR_JOINT, affinity, joint_game, pid

from minmaxpid.config import ConfigError, problem_from_dict
from minmaxpid.synthesis import NewtonOptions, SynthesisOptions, solve_saddle, tune_nominal
from minmaxpid.synthesis.background import (Background, BackgroundError, locked, pinned_cores,
                                            run_beside)
from minmaxpid.synthesis.certified import certified_threshold
from minmaxpid.synthesis.curve_run import CurveRun, workers

pytestmark = LINEAR_JOINT

OPTIONS = NewtonOptions(tol=1e-7)


def test_a_saddle_solve_there_equals_one_here_bit_for_bit():
    game = joint_game()
    mu = 3.0 * certified_threshold(game, game.problem.k0).mu_c
    here_events, there_events = [], []
    here = solve_saddle(game, mu, None, OPTIONS, here_events.append)
    job = Background.start(solve_saddle, dict(game=game, mu=mu, start=None, options=OPTIONS),
                           locked(there_events.append))
    assert isinstance(job, Background), job
    there = job.result()
    assert there.status == here.status == "converged", there.reason
    assert there.J == here.J and there.iterations == here.iterations
    for name in ("k", "delta", "phi"):
        np.testing.assert_array_equal(np.asarray(getattr(there, name)),
                                      np.asarray(getattr(here, name)))
    assert [e["event"] for e in there_events] == [e["event"] for e in here_events]
    assert [e.get("J") for e in there_events] == [e.get("J") for e in here_events]


def test_what_cannot_leave_this_process_is_said_before_any_work():
    game = joint_game()
    why = Background.start(solve_saddle, dict(game=game, mu=lambda: 1.0), None)
    assert isinstance(why, str) and "cannot be sent to another process" in why



def test_a_call_the_child_cannot_make_is_a_setup_failure():
    def nested(progress=None):
        return 1

    job = Background.start(nested, {}, None)
    assert isinstance(job, Background)
    with pytest.raises(BackgroundError, match="test_background|nested") as info:
        job.result()
    assert info.value.setup


def test_a_call_that_raises_there_raises_here_with_its_message():
    game = joint_game()
    job = Background.start(solve_saddle, dict(game=game, mu=-1.0), None)
    with pytest.raises(BackgroundError, match="mu") as info:
        job.result()
    assert not info.value.setup


def test_the_child_runs_on_the_cores_it_is_given(monkeypatch):
    tests = str(Path(__file__).parent)  # where the child finds helpers.affinity
    monkeypatch.setenv("PYTHONPATH", tests)
    usable = sorted(os.sched_getaffinity(0))
    shares = [pinned_cores(share) for share in (0, 1)]
    for share, cores in enumerate(shares):
        job = Background.start(affinity, {}, None, share=share)
        assert job.result() == cores
    if len(usable) >= 2:  # disjoint halves that cover every usable core
        assert not set(shares[0]) & set(shares[1]) and sorted(shares[0] + shares[1]) == usable
    assert run_beside(affinity, {}, None, share=None) == usable


def test_the_shares_split_many_cores_in_halves(monkeypatch):
    import minmaxpid.synthesis.background as background
    for cores, halves in (({0, 1}, ([0], [1])), ({3, 5, 7}, ([3], [5, 7])), ({4}, ([4], [4])),
                          (set(range(16)), (list(range(8)), list(range(8, 16))))):
        monkeypatch.setattr(background.os, "sched_getaffinity", lambda _, c=cores: c)
        assert (background.pinned_cores(0), background.pinned_cores(1)) == halves


def test_a_second_call_runs_in_the_same_process_and_equals_one_here(monkeypatch):
    """then(): the child's next call (what the curve's chains do after the μ* search and the
    bisection), in the same process, with the same bits as here; none once it is stopped."""
    monkeypatch.setenv("PYTHONPATH", str(Path(__file__).parent))  # where the child finds pid
    game = joint_game()
    mu = 3.0 * certified_threshold(game, game.problem.k0).mu_c
    job = Background.start(pid, {}, None)
    first = job.result()
    assert job.then(solve_saddle, dict(game=game, mu=mu, start=None, options=OPTIONS)) is job
    there = job.result()
    assert job.then(pid, {}) is job and job.result() == first != os.getpid()
    here = solve_saddle(game, mu, None, OPTIONS)
    assert there.status == here.status == "converged" and there.J == here.J
    np.testing.assert_array_equal(np.asarray(there.phi), np.asarray(here.phi))
    why = job.then(solve_saddle, dict(game=game, mu=lambda: 1.0))
    assert isinstance(why, str) and "cannot be sent" in why
    job.cancel()
    assert job._process.poll() is not None
    assert job.then(pid, {}) == "the process has ended"


def test_cancel_stops_the_child():
    game = joint_game()
    mu = 3.0 * certified_threshold(game, game.problem.k0).mu_c
    job = Background.start(solve_saddle, dict(game=game, mu=mu, options=OPTIONS), None)
    job.cancel()
    assert job._process.poll() is not None


@pytest.fixture(scope="module")
def start():
    """A stand-in for μ*: the initial gains' certified threshold and its maximum."""
    game = joint_game()
    th = certified_threshold(game, game.problem.k0)
    assert th.status == "converged", th.reason
    free = tune_nominal(game, OPTIONS)
    return game, types.SimpleNamespace(mu=th.mu_c, threshold=th), free


def test_the_curve_beside_equals_the_curve_here(start):
    game, smallest, free = start
    options = SynthesisOptions(newton=OPTIONS, curve_points=2, workers=2)
    info = {"fault_free": {"J": free.J}}
    events = []
    run = CurveRun(game, free, options, locked(events.append), info)
    assert run.start(smallest, share=1)
    assert info["curve_process"].startswith("a process of its own, beside the bisection")
    there = run.collect(smallest)
    here_info = {"fault_free": {"J": free.J}}
    here = CurveRun(game, free, SynthesisOptions(newton=OPTIONS, curve_points=2, workers=1),
                    None, here_info).now(smallest)
    assert there is not None and here is not None, info
    assert len(there.points) == len(here.points) >= 2
    for a, b in zip(there.points, here.points):
        assert (a.mu, a.J, a.status, a.active) == (b.mu, b.J, b.status, b.active)
        np.testing.assert_array_equal(a.k, b.k)
    assert [e["mu"] for e in events if e["event"] == "curve"] == [p.mu for p in there.points]
    assert there.reason == here.reason and math.isfinite(there.J_free)


def test_a_curve_from_an_old_mu_star_is_not_used(start):
    """μ* moved after the bisection: the second process's curve is stopped, the curve computed
    here from the new μ*."""
    game, smallest, free = start
    info = {"fault_free": {"J": free.J}}
    run = CurveRun(game, free, SynthesisOptions(newton=OPTIONS, curve_points=2, workers=2),
                   None, info)
    run.start(smallest)
    job = run._job
    moved = types.SimpleNamespace(mu=smallest.mu, threshold=smallest.threshold)
    curve = run.collect(moved)
    assert job._process.poll() is not None
    assert "moved μ*" in info["curve_process"] and curve is not None


def test_automatic_workers_need_two_cores_and_the_compilation_cache(monkeypatch):
    import minmaxpid.synthesis.curve_run as curve_run
    assert not curve_run.cache_on()  # tests/conftest.py: MINMAXPID_JAX_CACHE=off
    monkeypatch.setattr(curve_run, "usable_cores", lambda: 2)
    assert workers(SynthesisOptions()) == 1  # each new process would compile afresh
    assert workers(SynthesisOptions(workers=2)) == 2
    monkeypatch.setattr(curve_run, "cache_on", lambda: True)
    assert workers(SynthesisOptions()) == 2
    monkeypatch.setattr(curve_run, "usable_cores", lambda: 1)
    assert workers(SynthesisOptions()) == 1 and workers(SynthesisOptions(workers=1)) == 1


@pytest.mark.parametrize("bad", [0, 3, -1, 1.5, True, "two"])
def test_bad_workers_are_refused(bad):
    with pytest.raises(ValueError, match="workers"):
        SynthesisOptions(workers=bad)
    data = {"robot": {"model": "linear_joint"}, "task": {"q0": [0.0], "qd": [0.5]},
            "gains": {"K_P": [100.0], "K_D": [30.0], "K_I": [20.0]}}
    with pytest.raises(ConfigError, match="workers"):
        problem_from_dict({**data, "solver": {"workers": bad}}, source="x.toml")
    assert problem_from_dict({**data, "solver": {"workers": "auto"}}).solver.workers is None
    assert problem_from_dict({**data, "solver": {"workers": 1}}).solver.workers == 1


def test_synthesize_with_two_workers_matches_one_worker():
    """The whole robust synthesis with two workers (the μ* search beside the bisection, then
    the curve's two chains, each in a pinned child) against the same synthesis in this
    process: the same μ*, trials, μ_u, tuned gains and curve, bit for bit."""
    from minmaxpid.synthesis import synthesize
    game = joint_game()
    runs = {}
    for w in (1, 2):
        events = []
        options = SynthesisOptions(newton=OPTIONS, descent_iterations=3, certify_iterations=2,
                                   curve_points=2, workers=w)
        runs[w] = (synthesize(game.problem, "robust", options, events.append, game=game), events)
    (one, ev1), (two, ev2) = runs[1], runs[2]
    assert one.status == two.status == "converged", (one.reason, two.reason)
    assert two.initial["curve_process"].startswith(("the μ* search's process, beside the bisection",
                                                    "this process: the bisection's saddle"))
    assert [(t.mu, t.feasible, t.kind) for t in two.trials] == \
        [(t.mu, t.feasible, t.kind) for t in one.trials]
    assert two.mu == one.mu and two.saddle.J == one.saddle.J
    np.testing.assert_array_equal(two.gains, one.gains)
    assert [(p.mu, p.J) for p in two.curve.points] == [(p.mu, p.J) for p in one.curve.points]
    # The μ* search ran in a child beside the bisection, and gave the same μ* and proof.
    assert two.initial["workers"].startswith("two pinned processes"), two.initial["workers"]
    assert one.initial["workers"] == "one process (one worker)"
    from minmaxpid.report.synthesis import responses, synthesis_record
    record = synthesis_record(two, responses(two), config=None, version="test", timing={})
    assert record["initial"]["processes"] == two.initial["workers"]
    assert two.smallest.mu == one.smallest.mu and math.isfinite(one.smallest.mu)
    np.testing.assert_array_equal(two.smallest.k, one.smallest.k)
    assert pickle.dumps(two.certificate) == pickle.dumps(one.certificate)
    assert {e["event"] for e in ev2} == {e["event"] for e in ev1}  # relayed from the children


def test_a_bisection_whose_process_fails_runs_here_with_the_same_result(monkeypatch):
    """The bisection's child cannot run its call (a setup failure): the bisection runs in this
    process, beside the curve's lower chain, and the synthesis is the one worker's."""
    import minmaxpid.synthesis.pipeline as pipeline
    from minmaxpid.synthesis import synthesize

    def unknown(progress=None):  # not importable in the child: a setup failure there
        return None

    real = Background.start
    started = []

    def start(function, kwargs, progress=None, share=None):
        started.append(function.__name__)
        if function is pipeline.bisect_mu:
            return real(unknown, {}, progress, share)
        return real(function, kwargs, progress, share)

    game = joint_game()
    options = dict(newton=OPTIONS, descent_iterations=3, certify_iterations=2, curve_points=2)
    one = synthesize(game.problem, "robust", SynthesisOptions(**options, workers=1), game=game)
    monkeypatch.setattr(pipeline.Background, "start", staticmethod(start))
    two = synthesize(game.problem, "robust", SynthesisOptions(**options, workers=2), game=game)
    assert "bisect_mu" in started and two.status == one.status == "converged"
    assert [(t.mu, t.feasible) for t in two.trials] == [(t.mu, t.feasible) for t in one.trials]
    assert two.mu == one.mu and two.smallest.mu == one.smallest.mu
    assert [(p.mu, p.J) for p in two.curve.points] == [(p.mu, p.J) for p in one.curve.points]
