"""Nominal gains k_nom = argmin_k J(k, φ = 0, δ = 0) (synthesis/nominal.py; issue 6, item 3b).

The problem: one linear joint (m = 2 kg, tests/helpers.py ``joint_game``) with the paper's
weights Q = R = I, t_f = 4 s, N = 400. Control is expensive there, so the optimum gains are small
(about K_P = 1.03, K_D = 4.18, K_I = 0.64 against k0 = 100, 30, 20) but inside the default bounds
10⁻³…10³·k0 and inside the stability region: an interior minimum, where the checks below apply
without a KKT correction.

Independent oracles: central finite differences of the objective (values only, through
``Problem.objective``, not the solver's jax.hessian), random perturbations of k_nom, and
scipy.optimize.minimize (L-BFGS-B) on the same objective with the same bounds and start.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.optimize
from helpers import LINEAR_JOINT, joint_game

from minmaxpid._jax import jax, jnp
from minmaxpid.objective import objective
from minmaxpid.synthesis import NewtonOptions, Nominal, tune_nominal

pytestmark = LINEAR_JOINT

TOL = 1e-9


@pytest.fixture(scope="module")
def game():
    return joint_game("paper")


@pytest.fixture(scope="module")
def events():
    return []


@pytest.fixture(scope="module")
def nominal(game, events):
    return tune_nominal(game, NewtonOptions(tol=TOL), progress=events.append)


def J(game, k) -> float:
    return game.problem.objective(np.asarray(k, dtype=np.float64))  # φ = 0, μ = 0


def central_gradient(game, k, rel=1e-5):
    g = np.zeros_like(k)
    for j in range(k.size):
        e = np.zeros_like(k)
        e[j] = rel * k[j]
        g[j] = (J(game, k + e) - J(game, k - e)) / (2 * e[j])
    return g


def central_hessian(game, k, rel=1e-4):
    """Second differences of values: H_ij ≈ [J(++) − J(+−) − J(−+) + J(−−)] / (4 h_i h_j)."""
    n = k.size
    h = rel * k
    H = np.zeros((n, n))
    for i in range(n):
        for j in range(i, n):
            def at(si, sj, i=i, j=j):
                x = k.copy()
                x[i] += si * h[i]
                x[j] += sj * h[j]
                return J(game, x)
            H[i, j] = H[j, i] = (at(1, 1) - at(1, -1) - at(-1, 1) + at(-1, -1)) / (4 * h[i] * h[j])
    return H


def test_converges_to_an_interior_minimum(game, nominal):
    assert isinstance(nominal, Nominal)
    assert nominal.status == "converged" and nominal.converged, nominal.reason
    c = nominal.checks
    assert c["active_bounds"] == [] and c["grad_inf"] <= TOL and c["min_eig_hessian"] > 0
    assert not c["stability_blocked"]
    assert np.all(nominal.k > c["lower"]) and np.all(nominal.k < c["upper"])
    assert nominal.J == pytest.approx(J(game, nominal.k), rel=1e-12)
    game.problem.check_stability(nominal.k)  # raises if the discrete loop were unstable


def test_gradient_zero_and_hessian_positive_by_finite_differences(game, nominal):
    g0 = central_gradient(game, np.asarray(game.problem.k0))
    g = central_gradient(game, nominal.k)
    # At k0 the same differences see a clear slope; at k_nom only truncation and round-off.
    assert np.abs(g0).max() > 1e-3
    assert np.abs(g).max() <= 1e-7
    H = central_hessian(game, nominal.k)
    eig = np.linalg.eigvalsh(H)
    assert eig[0] > 0
    assert eig[0] == pytest.approx(nominal.checks["min_eig_hessian"], rel=1e-3)


def test_is_a_local_minimum(game, nominal):
    assert nominal.J < J(game, game.problem.k0)
    rng = np.random.default_rng(6)
    lo, hi = nominal.checks["lower"], nominal.checks["upper"]
    for eps in (1e-1, 1e-2, 1e-3):
        for _ in range(4):
            k = np.clip(nominal.k * (1 + eps * rng.uniform(-1, 1, nominal.k.shape)), lo, hi)
            assert J(game, k) >= nominal.J


def test_agrees_with_lbfgsb(game, nominal):
    """scipy's L-BFGS-B from k0 with the same bounds, on J by JAX reverse mode (not the
    solver's code), in the scaled variables x = k/k0 (the gains span two decades).

    Both use a ceiling of 1.5·k0: L-BFGS-B's first projected step goes to the ceiling, and at
    10³·k0 (K_D = 3·10⁴) the explicit AB4 loop overflows (L-BFGS-B has no stability test). The
    ceiling is inactive at the optimum, which lies below k0."""
    p = game.problem
    k0 = np.asarray(p.k0)
    phi = jnp.zeros((p.horizon.N, p.loop.n_phi))
    vg = jax.jit(jax.value_and_grad(lambda k: objective(p.scheme, p.weights, jnp.asarray(p.x0),
                                                        k, phi, 0.0)))

    def fun(x):
        v, g = vg(jnp.asarray(x * k0))
        return float(v), np.asarray(g) * k0

    opts = NewtonOptions(tol=TOL, gain_ceiling=1.5)
    mine = tune_nominal(game, opts)
    assert mine.converged and mine.checks["active_bounds"] == [], mine.reason
    assert mine.J == pytest.approx(nominal.J, rel=1e-12)
    res = scipy.optimize.minimize(fun, np.ones_like(k0), jac=True, method="L-BFGS-B",
                                  bounds=[(opts.gain_floor, opts.gain_ceiling)] * k0.size,
                                  options={"ftol": 1e-15, "gtol": 1e-11, "maxiter": 500})
    assert res.success, res.message
    assert res.fun == pytest.approx(mine.J, rel=1e-6)
    assert mine.J <= res.fun * (1 + 1e-12)  # Newton's answer is at least as good
    np.testing.assert_allclose(res.x * k0, mine.k, rtol=1e-3)


def test_history_and_progress(nominal, events):
    h = nominal.history
    assert [r.iteration for r in h] == list(range(len(h))) and nominal.iterations == len(h)
    assert all(b.J < a.J for a, b in itertools.pairwise(h))  # every accepted step descends
    assert h[-1].grad_inf <= TOL and h[-1].alpha == 0.0  # the last record is the stop test
    assert len(events) == len(h) - 1
    assert set(events[0]) == {"event", "iteration", "J", "grad_inf", "alpha", "direction"}
    assert all(e["event"] == "nominal" for e in events)
    # Newton's quadratic convergence at the end: full steps, the gradient squared (roughly).
    assert h[-2].direction == "newton" and h[-2].alpha == 1.0
    assert h[-1].grad_inf <= 10 * h[-2].grad_inf ** 2 / h[-3].grad_inf ** 2 * h[-2].grad_inf


def test_active_bound_is_reported(game):
    """A floor of 2 % of k0 puts K_P's floor (2) above its free optimum (≈ 1.03): K_P is held
    there by its gradient (KKT: ∂J/∂K_P > 0 at the floor) and the result says so."""
    opts = NewtonOptions(tol=TOL, gain_floor=0.02)
    res = tune_nominal(game, opts)
    lo = opts.gain_floor * np.asarray(game.problem.k0)
    assert res.status == "converged", res.reason
    assert res.checks["active_bounds"] == [0] and "held at a bound" in res.reason
    assert res.k[0] == lo[0] and np.all(res.k[1:] > lo[1:])
    g = central_gradient(game, res.k)
    assert g[0] > 1e-3 and np.abs(g[1:]).max() <= 1e-7
    assert res.J > tune_nominal(game, NewtonOptions(tol=TOL)).J  # the bound costs something


def test_bad_input(game):
    with pytest.raises(TypeError, match="game must be a minmaxpid.synthesis.Game, got Problem"):
        tune_nominal(game.problem)
    with pytest.raises(TypeError, match="options must be a NewtonOptions, got dict"):
        tune_nominal(game, {"tol": 1e-6})
    with pytest.raises(ValueError, match=r"start must have shape \(3,\).*got shape \(2,\)"):
        tune_nominal(game, start=[1.0, 2.0])
    with pytest.raises(ValueError, match="start must be finite"):
        tune_nominal(game, start=[1.0, np.nan, 1.0])
    # K_I far above K_P·K_D/m: the continuous loop is unstable (Routh), refused before any step.
    with pytest.raises(ValueError, match="start must be admissible gains.*unstable"):
        tune_nominal(game, start=[1.0, 1.0, 10.0])
