"""The gain step (synthesis/trust_region.py): Newton inside the radius, Levenberg–Marquardt on
the radius, bounds respected, KKT view of the stop test. Reference: numpy.linalg.solve."""

from __future__ import annotations

import numpy as np
import pytest

from minmaxpid.synthesis.trust_region import alpha_to_bounds, bounded, bounded_step

RNG = np.random.default_rng(0)
A = RNG.standard_normal((4, 4))
H_PD = A @ A.T + 4 * np.eye(4)
K = np.array([10.0, 5.0, 2.0, 1.0])
LO, HI = 1e-3 * K, 1e3 * K
FREE = np.ones(4, bool)


def test_newton_inside_the_radius():
    g = 1e-3 * RNG.standard_normal(4)
    d, nu, active = bounded_step(H_PD, g, K, 0.5, LO, HI, FREE)
    np.testing.assert_allclose(d, -np.linalg.solve(H_PD, g), rtol=1e-12)
    assert nu == 0.0 and not active


def test_trust_region_limits_the_relative_step_and_descends():
    g = 1e3 * RNG.standard_normal(4)
    d, nu, active = bounded_step(H_PD, g, K, 0.1, LO, HI, FREE)
    assert active and nu > 0
    assert np.abs(d / K).max() == pytest.approx(0.1, rel=1e-6)
    assert g @ d < 0


def test_indefinite_hessian_gets_a_descent_step():
    H = H_PD - 10 * np.eye(4)
    assert np.linalg.eigvalsh(H)[0] < 0
    g = RNG.standard_normal(4)
    d, nu, _ = bounded_step(H, g, K, 10.0, LO, HI, FREE)
    assert nu > 0 and g @ d < 0


def test_gain_at_its_floor_pushed_outwards_stays_there():
    k = K.copy()
    k[1] = LO[1]
    g = np.array([0.0, 1.0, 0.0, 0.0])  # decreasing k[1] would lower J*: held at the bound
    c = {"grad_inf_delta": 0.0, "grad_inf_phi": 0.0}
    checks, free = bounded(c, k, g, H_PD, LO, HI)
    assert checks["active_bounds"] == [1] and checks["grad_inf"] == 0.0 and not free[1]
    d, _, _ = bounded_step(H_PD, g, k, 0.5, LO, HI, free)
    assert d[1] == 0.0
    assert alpha_to_bounds(k, -K, LO, HI) == pytest.approx(0.0)
    assert alpha_to_bounds(K, -0.5 * K, LO, HI) == 1.0
