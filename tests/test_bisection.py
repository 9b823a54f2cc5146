"""The μ-bisection (issue 3, item 4): bracket invariants, certified upper end, honest statuses.

The reference for feasibility is independent of the bisection's bookkeeping and of the Riccati
code: at the returned saddle point the dense (δ, φ) Hessian by jax.hessian is negative definite
at the certified μ_u (and a fresh threshold computation lies below it), and every trial
recorded as feasible must carry a converged or stationary saddle point.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import LINEAR_JOINT, joint_game as small_game

from minmaxpid.synthesis import SynthesisOptions, concavity_threshold, synthesize
from minmaxpid.synthesis.bisection import FEASIBLE

pytestmark = LINEAR_JOINT

# No robustness–performance curve here: tests/test_curve.py runs one (and checks its report
# for claimed lower ends too); on this robot it would cost minutes of the suite.
OPTIONS = SynthesisOptions(descent_iterations=10, certify_iterations=3, curve_points=0)


@pytest.fixture(scope="module")
def result():
    game = small_game("robust")
    return synthesize(game.problem, game=game, options=OPTIONS)


def test_bracket_closes_at_a_certified_upper_end(result):
    assert result.mu is not None and result.saddle is not None, result.reason
    assert result.status in ("converged", "not a minimum in k"), result.reason
    assert (result.mu - result.mu_lower) <= OPTIONS.bisection_tol * result.mu
    assert result.gamma == pytest.approx(math.sqrt(result.mu), rel=1e-15)
    assert result.saddle.mu == result.mu  # μ_u is a tested point, never a midpoint
    assert result.saddle.status in FEASIBLE and result.saddle.concave


def test_bracket_invariant_over_the_trials(result):
    for i, trial in enumerate(result.trials):
        lo, hi = trial.bracket
        assert lo <= hi
        if trial.feasible:
            assert trial.status in FEASIBLE and trial.mu >= result.mu
        elif trial.kind == "blend":  # no verdict: the restart from the lowest threshold follows
            after = result.trials[i + 1]
            assert (after.kind, after.mu) == ("restart", trial.mu)
            assert trial.bracket == result.trials[i - 1].bracket
        elif trial.kind != "bracket":
            assert trial.mu <= result.mu_lower
    his = [t.bracket[1] for t in result.trials]
    los = [t.bracket[0] for t in result.trials]
    assert all(b <= a for a, b in zip(his, his[1:]))  # μ_u never rises
    assert all(b >= a for a, b in zip(los, los[1:]))  # μ_l never falls


def test_certified_mu_is_feasible_for_the_returned_gains(result):
    """Independent of the Riccati code: at (k*, δ*, φ*) the dense Hessian of J in (δ, φ) by
    jax.hessian is negative definite at μ_u (a concave maximum: what certifies μ_u); and a fresh
    threshold computation there lies below μ_u."""
    from minmaxpid._jax import jnp
    from minmaxpid.synthesis.game import dense_hessian
    game, s = result.game, result.saddle
    p = game.problem
    _, H = dense_hessian(p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(game.P0_array),
                         jnp.asarray(s.k), jnp.asarray(s.delta), jnp.asarray(s.phi),
                         result.mu, game.with_delta)
    n_k = p.loop.n_k
    assert np.linalg.eigvalsh(np.asarray(H)[n_k:, n_k:]).max() < 0.0
    mu_c = concavity_threshold(game.problem, s.k, phi=s.phi, delta=s.delta, P0=game.P0,
                               rtol=1e-6)
    assert mu_c < result.mu


def test_initialisation_is_reported(result):
    info = result.initial
    assert info["threshold"] > 0 and info["feedthrough_bound"] > 0
    assert info["descent"]["threshold"] <= info["threshold"]
    assert result.mu <= 2.0 * info["descent"]["threshold"] * 2 ** OPTIONS.max_doublings


def test_smallest_certified_mu_is_reported_with_its_proof(result):
    """μ* = min_k μ_c(k) (issue 13): certified by a concave maximum at (1 + ε)μ*, and not above
    the bisection's μ_u (whose saddle point is a concave maximum at its own gains)."""
    sm, proof = result.smallest, result.certificate
    assert sm is not None and sm.status in ("converged", "max iterations"), sm.reason
    assert sm.mu <= result.mu * (1.0 + 1e-6) and sm.mu <= sm.mu_start
    assert proof["concave"] and proof["min_pivot"] > 0.0 and proof["stage0_max_eig"] < 0.0
    assert proof["mu"] == pytest.approx(sm.mu * (1.0 + proof["eps"]), rel=1e-15)
    assert len(proof["pivots"]) == result.game.problem.horizon.N and min(proof["pivots"]) > 0.0


def test_no_feasible_mu_is_a_status():
    """With one Newton iteration to reach 1e-14, no μ can be certified: an honest failure."""
    from minmaxpid.synthesis import NewtonOptions
    game = small_game("robust")
    res = synthesize(game.problem, game=game, options=SynthesisOptions(
        newton=NewtonOptions(tol=1e-14, max_iterations=1), descend=False, max_doublings=2,
        certify_iterations=0))
    assert res.status == "no feasible mu" and res.mu is None and res.saddle is None
    assert len(res.trials) == 2 and "max iterations" in res.reason


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="bisection_tol"):
        SynthesisOptions(bisection_tol=2.0)


def test_smallest_certified_mu_by_a_dense_hessian(result):
    """Independent of the Riccati code: at μ*'s maximum the dense Hessian of J in (δ, φ) by
    jax.hessian has its top generalised eigenvalue λ_max(∇²J_0, M) at the point threshold that
    certified.py found by Riccati pivots, below μ*; so J is concave there at μ* and not below."""
    from minmaxpid._jax import jnp
    from minmaxpid.synthesis.game import dense_hessian
    game, th = result.game, result.smallest.threshold
    p = game.problem
    _, H = dense_hessian(p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(game.P0_array),
                         jnp.asarray(th.k), jnp.asarray(th.delta), jnp.asarray(th.phi), 0.0,
                         game.with_delta)
    n_k, n_x, tau = p.loop.n_k, p.loop.n_x, p.horizon.tau
    H0 = np.asarray(H)[n_k:, n_k:]
    m = np.concatenate([2.0 * np.diag(game.P0_array), np.full(H0.shape[0] - n_x, 2.0 * tau)])
    lam = np.linalg.eigvalsh(H0 / np.sqrt(np.outer(m, m)))[-1]  # M = 2P0 ⊕ 2τI is diagonal here
    assert lam == pytest.approx(th.point_threshold, rel=1e-5)
    assert lam < result.smallest.mu


def test_smallest_certified_mu_is_recorded_and_rendered(result):
    """result.json's `mu_star` and report.md's paragraph carry μ*, its gains and its proof."""
    import json

    from minmaxpid.report.outputs import json_ready
    from minmaxpid.report.synthesis import _smallest
    from minmaxpid.report.synthesis_md import _mu_star

    record = json.loads(json.dumps(json_ready(_smallest(result, result.game.problem.n))))
    assert record["mu"] == result.smallest.mu and record["certificate"]["concave"] is True
    assert record["gains"]["K_P"] == [result.smallest.k[0]]
    text = "\n".join(_mu_star(record))
    assert f"μ* = {record['mu']:.6g}" in text and "no lower end is proven" in text
    assert "Proof at μ = (1 + 0.001)μ*" in text


def test_no_lower_end_is_claimed_anywhere(result):
    """Issue 13, item 2 (honest brackets): the bisection's μ_l is a local statement and μ* has no
    proven lower end; result.json and report.md say so wherever a lower number appears."""
    import json

    from minmaxpid.report.outputs import json_ready
    from minmaxpid.report.synthesis import responses, synthesis_record
    from minmaxpid.report.synthesis_md import tune_markdown

    record = json.loads(json.dumps(json_ready(synthesis_record(result, responses(result)))))
    assert "not a proven lower bound" in record["mu_lower_note"]
    assert "no lower end is proven" in record["mu_star"]["local"]
    assert "lower bound" not in result.reason.replace("not a lower bound", "")
    text = tune_markdown(record)
    assert "(local, not a lower bound)" in text and "no lower end is proven" in text
    for line in text.splitlines():  # every mention of a lower end or bound is negated
        if "lower bound" in line or "lower end" in line:
            assert any(w in line for w in ("not a lower bound", "no lower end", "not a proven",
                                           "local")), line


def test_smallest_mu_is_never_above_the_bisections_mu():
    """A short μ* search (3 descent, 2 L-BFGS-B iterations) stops above μ_u on the linear joint;
    the bisection's saddle point is a concave maximum at its own gains, so their μ_c, at most
    μ_u, becomes μ*, with its proof."""
    game = small_game("robust")
    res = synthesize(game.problem, game=game, options=SynthesisOptions(
        descent_iterations=3, certify_iterations=2, curve_points=0))
    sm, proof = res.smallest, res.certificate
    assert "bisection's saddle-point gains" in sm.reason, sm.reason  # the case this test is for
    assert sm.mu <= res.mu and sm.status == "max iterations"
    np.testing.assert_array_equal(sm.k, res.saddle.k)
    assert proof["concave"] and proof["mu"] == pytest.approx(sm.mu * (1.0 + proof["eps"]))
    # Independent of the continuation: the threshold at μ*'s maximum (Riccati pivots) is below.
    th = sm.threshold
    assert concavity_threshold(game.problem, th.k, phi=th.phi, delta=th.delta, P0=game.P0,
                               rtol=1e-6) < sm.mu

    # Recomputed here by the continuation from the saddle point: μ* is not above the μ_c of the
    # gains the bisection tuned.
    from minmaxpid.synthesis.certified import certified_threshold
    th_u = certified_threshold(game, res.saddle.k, start=(res.saddle.delta, res.saddle.phi),
                               mu_start=res.mu)
    assert sm.mu <= th_u.mu_c * (1.0 + 1e-9)
