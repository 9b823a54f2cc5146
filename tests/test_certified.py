"""The certified threshold μ_c(k) at the maximiser (:mod:`minmaxpid.synthesis.certified`), its
envelope-theorem gradient, and μ* = min_k μ_c(k) (:mod:`minmaxpid.synthesis.smallest_mu`).

References: the Riccati threshold at w = 0 (exact for a linear loop, whose Hessian in (δ, φ) does
not depend on the point), central differences of μ_c itself and a dense scan over one gain. The
same gradient check on the paper robot's short (nonlinear, folding) game agreed to 1e-4 but costs
four minutes, so it is not in the suite (docs/decisions.md, "The smallest certifiable μ"). The
dense eigen-solve of ``jax.hessian`` at μ*'s maximum is in tests/test_bisection.py.
"""

import dataclasses

import numpy as np
import pytest

from helpers import LINEAR_JOINT, joint_game, small_game
from minmaxpid.synthesis import concavity_threshold
from minmaxpid.synthesis.certified import certified_threshold
from minmaxpid.synthesis.smallest_mu import certificate, smallest_mu

pytestmark = LINEAR_JOINT


def test_linear_joint_threshold_is_the_one_at_zero():
    g = joint_game()
    k = g.problem.k0
    r = certified_threshold(g, k)
    ref = concavity_threshold(g.problem, k, P0=g.P0, rtol=1e-8)
    assert r.converged, r.reason
    assert r.mu_c == pytest.approx(ref, rel=1e-5)
    assert r.mu_c >= ref * (1.0 - 1e-8)  # a concave maximum there: it cannot be below
    assert r.checks["min_pivot"] > 0.0 and r.checks["stage0_max_eig"] < 0.0


def test_linear_joint_gradient_matches_central_differences():
    g = joint_game()
    k, e = g.problem.k0, 1e-3
    r = certified_threshold(g, k, rtol=1e-8)
    for j in range(3):
        values = []
        for s in (1.0, -1.0):
            kk = k.copy()
            kk[j] *= np.exp(s * e)
            values.append(certified_threshold(g, kk, rtol=1e-9).mu_c)
        fd = (values[0] - values[1]) / (2.0 * e)
        assert r.gradient[j] * k[j] == pytest.approx(fd, rel=1e-3, abs=1e-6 * r.mu_c), j


def test_smallest_mu_over_one_gain_matches_a_dense_scan():
    """K_D of the linear joint free: a scan of the threshold (Riccati at w = 0, exact for this loop)."""
    g = joint_game()
    k0 = g.problem.k0
    grid = k0[1] * np.exp(np.linspace(-1.5, 1.5, 31))
    scan = []
    for kd in grid:
        k = k0.copy()
        k[1] = kd
        scan.append(concavity_threshold(g.problem, k, P0=g.P0, rtol=1e-7))
    j = int(np.argmin(scan))
    assert 0 < j < len(grid) - 1, "the scan's minimum must be interior"
    r = smallest_mu(g, k0, free=[1], rtol=1e-7)
    assert r.status == "converged", r.reason
    np.testing.assert_allclose(r.k[[0, 2]], k0[[0, 2]], rtol=1e-12)  # the fixed gains stay
    assert grid[j - 1] <= r.k[1] <= grid[j + 1]
    assert min(scan) * (1.0 - 1e-3) <= r.mu <= min(scan) * (1.0 + 1e-6)

    # Under a decay floor that the scan's minimiser misses (issue 13, item 4), μ* is the
    # feasible part of the same scan: on its boundary, never below the constrained minimum.
    from minmaxpid.constraints import PoleConstraints
    loop = g.problem.loop
    decay = lambda kd: PoleConstraints().margins(loop, np.r_[k0[0], kd, k0[2]]).decay  # noqa: E731
    floor = decay(grid[j + 5])  # the slowest pole speeds up with K_D on this grid
    assert decay(r.k[1]) < floor, "the floor must cut off the unconstrained minimiser"
    feasible = [m for kd, m in zip(grid, scan) if decay(kd) >= floor]
    gc = dataclasses.replace(g, problem=g.problem.replace(
        constraints=PoleConstraints(min_decay=floor)))
    rc = smallest_mu(gc, np.r_[k0[0], grid[-1], k0[2]], free=[1], rtol=1e-7)
    assert rc.threshold is not None, rc.reason
    assert decay(rc.k[1]) >= floor  # the result meets the constraint
    # L-BFGS-B ends "ABNORMAL" against the refused side of the floor: where it stops along
    # the boundary moves with the last bits of the μ_c evaluations (within 10⁻⁶ of the scan
    # with the suite's XLA flags, 3·10⁻⁵ above it without them, on one machine), so the
    # bound is 10⁻⁴ — two orders below the grid's own spacing (1 % at the minimum).
    assert min(scan) <= rc.mu <= min(feasible) * (1.0 + 1e-4)


def test_bad_input_is_refused():
    g = joint_game()
    with pytest.raises(ValueError, match="k must"):
        certified_threshold(g, np.array([1.0, np.nan, 1.0]))
    with pytest.raises(ValueError, match="free"):
        smallest_mu(g, free=[5])
    with pytest.raises(ValueError, match="k must"):
        smallest_mu(g, k=[1.0, -2.0, 1.0])


def test_unstable_gains_give_a_status():
    g = small_game()
    k = g.problem.k0 * np.r_[np.ones(3), np.full(3, 1e4), np.ones(3)]  # K_D far past RK4's region
    r = certified_threshold(g, k)
    assert r.status == "unstable" and "unstable" in r.reason and not np.isfinite(r.mu_c)


def test_a_failing_threshold_is_a_refusal_not_a_crash(monkeypatch):
    """μ* is reported beside the bisection: an error inside a μ_c evaluation becomes a status."""
    import minmaxpid.synthesis.smallest_mu as module

    def broken(*args, **kwargs):
        raise ValueError("no μ ≤ 1e12 makes the fault player's problem concave")

    monkeypatch.setattr(module, "certified_threshold", broken)
    r = module.smallest_mu(joint_game())
    assert r.status == "failed" and r.threshold is None and not np.isfinite(r.mu)
    assert r.history == ((1, None),)
