"""The log-barrier Newton method of the wall solve (synthesis/interior.py).

References: the closed-form projection onto a disc (the KKT point and its multiplier) and
scipy's SLSQP on the same smooth problem; a value that does not exist near the constraint (as V
does not near the concavity wall) must not keep the method from that point.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize

from minmaxpid.synthesis.interior import barrier_newton, kkt_error

P = np.array([2.0, 1.0])  # the point projected onto the unit disc: x* = P/|P|, λ* = |P| − 1


def _problem(hidden: float = 0.0):
    """f = |x − P|², c = 1 − |x|² > 0 (and x within [−3, 3]²); no value where c < hidden."""
    def value(x):
        c = 1.0 - x @ x
        return None if c < hidden else (float((x - P) @ (x - P)), np.array([c]))

    def derivatives(x):
        return 2.0 * (x - P), 2.0 * np.eye(2), -2.0 * x[None, :]
    return value, derivatives


@pytest.mark.parametrize("hidden", [0.0, 1e-4])
def test_barrier_newton_reaches_the_projection_and_its_multiplier(hidden):
    value, derivatives = _problem(hidden)
    lo, hi = np.full(2, -3.0), np.full(2, 3.0)
    r = barrier_newton(value, derivatives, np.array([0.0, 0.0]), lo, hi, rhos=(1e-1, 1e-3, 1e-5, 1e-7))
    x_star = P / np.linalg.norm(P)
    # Up to the barrier: c* ≈ ρ/λ*, so the point is within about ρ of the boundary.
    assert np.allclose(r.theta, x_star, atol=1e-4), (r.theta, r.reason)
    assert r.multipliers[0] * 2.0 == pytest.approx(2.0 * (np.linalg.norm(P) - 1.0), rel=1e-3)
    assert np.all(r.c > 0)
    if hidden:  # the last weight's centre lies beyond the edge: trials there were refused
        assert r.refused > 0 and np.all(r.c >= hidden)
    else:  # the primal-dual iteration: 9 Newton steps here, against 27 for the primal barrier
        assert r.iterations <= 15
    ref = scipy.optimize.minimize(lambda x: (x - P) @ (x - P), np.zeros(2), method="SLSQP",
                                  constraints=[{"type": "ineq", "fun": lambda x: 1.0 - x @ x}])
    assert r.f == pytest.approx(ref.fun, rel=1e-4)


def test_a_start_near_the_kkt_point_starts_at_a_small_weight_and_stays_there():
    """Started 1e-5 inside the boundary on the ray of the projection, the solve starts at the
    largest weight at or below the start's KKT error: it never moves farther from the boundary
    than the start (a weight of 1e-1 would centre it at c ≈ 0.08 first) and ends at x*. The KKT
    error against closed forms: zero at x* (∇f = λ*∇c); at the origin, where ∇c = 0 and the
    box's gaps are 3, the least-squares multiplier z of a coordinate with gradient g_i is
    g_i/(1 + 3²), leaving |g_i|·9/10 (complementarity 3z smaller): 2·2·0.9 = 3.6."""
    value, derivatives = _problem()
    lo, hi = np.full(2, -3.0), np.full(2, 3.0)
    x_star = P / np.linalg.norm(P)
    start = x_star * np.sqrt(1.0 - 1e-5)
    rhos = (1e-1, 1e-3, 1e-5, 1e-7)
    g, _, G = derivatives(start)
    error = kkt_error(g, G, np.array([1.0 - start @ start]), start - lo, hi - start)
    assert 1e-6 < error < 1e-4
    r = barrier_newton(value, derivatives, start, lo, hi, rhos=rhos)
    assert r.history[0][0] == max(rho for rho in rhos if rho <= error)
    assert min(1.0 - t @ t for t, _ in r.path) > 0.0
    assert max(1.0 - t @ t for t, _ in r.path) <= 1.0001e-5
    assert np.allclose(r.theta, x_star, atol=1e-6) and r.iterations <= 6
    g, _, G = derivatives(x_star)
    assert kkt_error(g, G, np.array([0.0]), x_star - lo, hi - x_star) == pytest.approx(0.0, abs=1e-9)
    g0, _, G0 = derivatives(np.zeros(2))
    assert kkt_error(g0, G0, np.array([1.0]), -lo, hi) == pytest.approx(3.6, rel=1e-9)


def test_barrier_newton_keeps_an_active_box_bound_and_refuses_a_bad_start():
    value, derivatives = _problem()
    lo, hi = np.array([-3.0, -3.0]), np.array([3.0, 0.2])   # y ≤ 0.2 binds: x* = (√0.96, 0.2)
    r = barrier_newton(value, derivatives, np.array([0.0, 0.0]), lo, hi, rhos=(1e-1, 1e-3, 1e-5, 1e-7))
    assert r.theta[1] == pytest.approx(0.2, abs=1e-4)
    assert r.theta[0] == pytest.approx(np.sqrt(1 - 0.04), abs=1e-4)
    with pytest.raises(ValueError, match="start"):
        barrier_newton(value, derivatives, np.array([1.5, 0.0]), lo, hi)


def test_barrier_newton_max_step_bounds_every_step_and_still_projects():
    """With max_step = 0.1 every accepted step moves each coordinate by at most 0.1, and the
    method still ends at the closed-form projection (it needs more iterations to get there)."""
    value, derivatives = _problem()
    lo, hi = np.full(2, -3.0), np.full(2, 3.0)
    rhos = (1e-1, 1e-3, 1e-5, 1e-7)
    free = barrier_newton(value, derivatives, np.array([0.0, 0.0]), lo, hi, rhos=rhos)
    r = barrier_newton(value, derivatives, np.array([0.0, 0.0]), lo, hi, rhos=rhos, max_step=0.1)
    steps = [np.max(np.abs(b[0] - a[0])) for a, b in zip(r.path, r.path[1:])]
    assert max(steps) <= 0.1 * (1 + 1e-12)
    assert max(np.max(np.abs(b[0] - a[0])) for a, b in zip(free.path, free.path[1:])) > 0.1
    assert np.allclose(r.theta, P / np.linalg.norm(P), atol=1e-4), (r.theta, r.reason)
    assert r.iterations > free.iterations


def test_damped_bfgs_keeps_the_secant_where_it_can_and_positive_semidefiniteness_always():
    """Powell's damped BFGS (Nocedal & Wright, Numerical Optimization, 2nd ed., Procedure 18.2):
    with enough curvature along s (sᵀy ≥ 0.2 sᵀBs) the update is plain BFGS and meets the secant
    condition B⁺s = y; with negative curvature (the wall's crossing eigenvalues give such pairs)
    y is damped and B⁺ stays positive semi-definite, with sᵀB⁺s = 0.2 sᵀBs exactly."""
    from minmaxpid.synthesis.interior import _damped_bfgs

    rng = np.random.default_rng(3)
    A = rng.standard_normal((4, 4))
    B = A @ A.T + np.eye(4)
    s = rng.standard_normal(4)
    y = (B + 2.0 * np.eye(4)) @ s                     # sᵀy > sᵀBs: no damping
    B1 = _damped_bfgs(B, s, y)
    assert np.allclose(B1 @ s, y, rtol=1e-12, atol=1e-12)
    assert np.allclose(B1, B1.T) and np.linalg.eigvalsh(B1).min() > 0.0
    y_neg = -3.0 * s                                  # negative curvature along s
    B2 = _damped_bfgs(B, s, y_neg)
    assert np.linalg.eigvalsh(B2).min() >= -1e-12 * np.abs(np.linalg.eigvalsh(B2)).max()
    assert s @ B2 @ s == pytest.approx(0.2 * (s @ B @ s), rel=1e-12)
    # From B = 0 the first pair starts at the scaled identity |sᵀy|/sᵀs, then BFGS: B⁺s = y.
    y0 = 5.0 * s + 0.1 * rng.standard_normal(4)
    B3 = _damped_bfgs(np.zeros((4, 4)), s, y0)
    assert np.allclose(B3 @ s, y0, rtol=1e-12, atol=1e-12)
    assert not _damped_bfgs(np.zeros((4, 4)), np.zeros(4), y0).any()   # no step: no update


def test_barrier_newton_stops_where_the_watch_says_and_the_same_path_up_to_there():
    """The watch sees every accepted iterate (1, 2, …) with its θ and f; returning False at
    iterate 3 ends the solve there (watched, three iterations, the path up to iterate 3), on
    the same path as the solve without a watch."""
    value, derivatives = _problem()
    lo, hi = np.full(2, -3.0), np.full(2, 3.0)
    rhos = (1e-1, 1e-3, 1e-5, 1e-7)
    free = barrier_newton(value, derivatives, np.array([0.0, 0.0]), lo, hi, rhos=rhos)
    seen = []

    def watch(i, theta, f):
        seen.append((i, theta.copy(), f))
        return i < 3

    r = barrier_newton(value, derivatives, np.array([0.0, 0.0]), lo, hi, rhos=rhos, watch=watch)
    assert free.iterations > 3 and not free.watched
    assert r.watched and r.iterations == 3 and len(r.path) == 4 and "watch" in r.reason
    assert [i for i, _, _ in seen] == [1, 2, 3]
    for (i, theta, f), (t_free, f_free) in zip(seen, free.path[1:]):
        assert np.array_equal(theta, t_free) and f == f_free
    assert np.array_equal(r.theta, free.path[3][0])
