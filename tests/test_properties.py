"""Model constants of Properties 2–4 (eqs. 4–6): Table 3, closed forms, and the bounds holding."""

import dataclasses
import functools
import math

import numpy as np
import pytest
from helpers import STATES, cylindrical, planar_asymmetric, quantities, region_box

from minmaxpid._jax import jax, jnp
from minmaxpid.robots import CylindricalRobot, ModelConstants, model_constants
from minmaxpid.robots.base import REVOLUTE, Robot

SQRT2 = math.sqrt(2.0)
GOLDEN = (1.0 + math.sqrt(5.0)) / 2.0  # ‖[[0, 1], [1, 1]]‖₂


@functools.cache
def constants(robot, region=None) -> ModelConstants:
    return model_constants(robot, region)


def cylindrical_closed_forms(r: CylindricalRobot) -> dict:
    """The paper's Appendix C: (A27) a1, (A30) a2 (the upper bound; docs/formulation.md §1), (A31) c2,
    d2, (A39) c1, d1; k_g1 = k_g2 = 0 (text after A39)."""
    p = r.I1 + r.L2 * r.L3 * r.m3 + r.L2**2 * r.m3 + (r.LA**2 * r.m2 + r.L3**2 * r.m3) / 3.0  # (A26)
    return dict(a1=min(r.I1 + r.L3**2 * r.m3 / 12.0 + r.LA**2 * r.m2 / 3.0, r.m3),
                a2=max(p, r.m2 + r.m3, r.m3), c2=(r.L3 + 2.0 * r.L2) * r.m3, d2=r.m3,
                c1=SQRT2 / 2.0 * r.L3 * r.m3 + SQRT2 * r.L2 * r.m3, d1=SQRT2 * r.m3,
                k_g1=0.0, k_g2=0.0)


def test_cylindrical_reproduces_table3():
    # Table 3 of the paper (4 digits) except a2: the paper prints 0.6633 = p (A26), but (A30) asks
    # for an upper bound, max(p, m2 + m3, m3) = 3.5 (docs/formulation.md §1).
    c = constants(cylindrical())
    table3 = dict(a1=0.2408, c2=1.3, d2=1.0, c1=0.9192, d1=1.4142)
    for name, value in table3.items():
        assert abs(getattr(c, name) - value) <= 5e-5, name
    assert c.a2 == pytest.approx(3.5, abs=1e-12)
    assert c.k_g1 == 0.0 and c.k_g2 == 0.0  # g is constant, eq. (97)
    assert c.region == ((-math.pi, math.pi), (-1.0, 1.0), (-1.0, 1.0))
    assert "L-BFGS-B" in c.method


@pytest.mark.parametrize("robot", [
    pytest.param(CylindricalRobot(), id="table2"),
    pytest.param(CylindricalRobot(L2=0.3, L3=0.5, LA=0.6, m2=1.5, m3=2.0, I1=0.05), id="other"),
])
def test_cylindrical_matches_appendix_c_closed_forms(robot):
    # Oracle: Appendix C's closed forms (valid for any parameters whose M11 minimum,
    # q3 = −(L3 + 2 L2)/2, lies in the region; −0.65 and −0.55 m here).
    c = constants(robot)
    for name, value in cylindrical_closed_forms(robot).items():
        assert getattr(c, name) == pytest.approx(value, rel=1e-8, abs=1e-10), name


def test_planar_matches_hand_derived_constants():
    # Oracle: Spong et al. eqs. 7.83–7.87, by hand, for the arm with all parameters distinct.
    # h = −m2 l1 lc2 sin q2 vanishes at 0, so c1 = c2 = 0; Γ_1 = h [[0, 1], [1, 1]], Γ_2 = −h e1e1ᵀ
    # give κ = |h| √(φ² + 1); M(q) − M(0) = m2 l1 lc2 (cos q2 − 1) [[2, 1], [1, 0]], ‖·‖ = … (1 + √2).
    # The suprema of d1 and d2 are their limits at q -> 0 (|sin x| ≤ |x|, 1 − cos x ≤ x²/2); that of
    # k_g2 too (a dense grid over the box finds nothing larger).
    arm = planar_asymmetric()
    c = constants(arm)
    k = arm.m2 * arm.l1 * arm.lc2
    assert c.c1 == pytest.approx(0.0, abs=1e-14) and c.c2 == pytest.approx(0.0, abs=1e-14)
    assert c.k_g1 == pytest.approx(0.0, abs=1e-12)  # q = 0: both links horizontal, ∂g/∂q ∝ sin 0
    assert c.d1 == pytest.approx(k * math.sqrt(GOLDEN**2 + 1.0), rel=1e-7)
    assert c.d2 == pytest.approx(0.5 * k * (1.0 + SQRT2), rel=1e-7)
    # a2 = λ_max(M(0)); a1 = min over q2 of λ_min(M) (M depends on q2 only), by a dense scan.
    q2 = np.append(np.linspace(-math.pi, math.pi, 20001), 0.0)
    M = np.asarray(jax.jit(jax.vmap(arm.M))(np.stack([np.zeros_like(q2), q2], axis=1)))
    lam = np.linalg.eigvalsh(M)
    assert c.a2 == pytest.approx(lam[-1, -1], rel=1e-14)
    assert c.a1 == pytest.approx(lam[:, 0].min(), rel=1e-9)
    # k_g2: lim ‖∂g/∂q(r u)‖/r = g ‖[[A u1 + B s, B s], [B s, B s]]‖, s = u1 + u2, A = m1 lc1 + m2 l1,
    # B = m2 lc2, maximised over the unit circle by a dense scan.
    A, B = arm.m1 * arm.lc1 + arm.m2 * arm.l1, arm.m2 * arm.lc2
    t = np.linspace(0.0, 2.0 * math.pi, 20001)
    u1, s = np.cos(t), np.cos(t) + np.sin(t)
    J = arm.gravity * np.stack([np.stack([A * u1 + B * s, B * s], -1),
                                np.stack([B * s, B * s], -1)], -2)
    assert c.k_g2 == pytest.approx(np.linalg.norm(J, 2, axis=(-2, -1)).max(), rel=1e-7)


@pytest.mark.parametrize("factory", [cylindrical, planar_asymmetric], ids=["cylindrical", "planar"])
def test_bounds_hold_at_random_points(factory):
    # eqs. (4)–(6) checked directly at 2000 random (q, q̇, ξ) in the region, with the model's own
    # M, C q̇ and ∂g/∂q (helpers.quantities; independent of the estimator's code path).
    robot = factory()
    c = constants(robot)
    rng = np.random.default_rng(11)
    box = region_box(robot)
    q = box[:, 0] + (box[:, 1] - box[:, 0]) * rng.random((2000, robot.n))
    dq, xi = rng.normal(size=q.shape), rng.normal(size=q.shape)
    fun = quantities(robot)  # compiled for batches of STATES points
    out = [fun(q[i:i + STATES], dq[i:i + STATES]) for i in range(0, len(q), STATES)]
    M, Cqd, Jg = (np.concatenate([np.asarray(o[k]) for o in out]) for k in ("M", "Cqd", "Jg"))
    r = np.linalg.norm(q, axis=1)
    tol = 1e-10
    lam = np.linalg.eigvalsh(M)
    assert np.all(lam[:, 0] >= c.a1 - tol)
    assert np.all(lam[:, -1] <= c.a2 + c.c2 * r + c.d2 * r**2 + tol)
    quad, xi2 = np.einsum("bi,bij,bj->b", xi, M, xi), np.sum(xi**2, axis=1)
    assert np.all(c.a1 * xi2 - tol <= quad)
    assert np.all(quad <= (c.a2 + c.c2 * r + c.d2 * r**2) * xi2 + tol)
    assert np.all(np.linalg.norm(Cqd, axis=1) <= (c.c1 + c.d1 * r) * np.sum(dq**2, axis=1) + tol)
    assert np.all(np.linalg.norm(Jg, 2, axis=(-2, -1)) <= c.k_g1 + c.k_g2 * r + tol)


@dataclasses.dataclass(frozen=True)
class DecoupledPendula(Robot):
    """n uncoupled joints, M = diag(offset + cos q_i), U = k Σ (1 − cos q_i): for the n > 3 path.

    Hand-derived constants on [−π, π]ⁿ with offset = 2: a1 = 1 (cos π = −1), a2 = 3, c2 = 0, d2 = ½
    (max_i (1 − cos q_i)/‖q‖² -> ½ on an axis), C q̇ = −½ sin q ⊙ q̇², κ = ½ ‖sin q‖, so c1 = 0,
    d1 = ½;
    ∂g/∂q = k diag(cos q_i): k_g1 = k, k_g2 = 0.
    """

    dof: int = 4
    k: float = 3.0
    offset: float = 2.0

    @property
    def n(self):
        return self.dof

    @property
    def joint_types(self):
        return (REVOLUTE,) * self.dof

    def M(self, q):
        return jnp.diag(self.offset + jnp.cos(q))

    def Cqd(self, q, dq):
        return -0.5 * jnp.sin(q) * dq**2

    def g(self, q):
        return self.k * jnp.sin(q)


def test_random_sampling_path_for_more_than_three_joints():
    c = model_constants(DecoupledPendula(), seed=3)
    expected = dict(a1=1.0, a2=3.0, c2=0.0, d2=0.5, c1=0.0, d1=0.5, k_g1=3.0, k_g2=0.0)
    for name, value in expected.items():
        assert getattr(c, name) == pytest.approx(value, rel=1e-7, abs=1e-10), name


def test_region_changes_a1():
    # On q3 ∈ [0, 0.5] m, M11 (eq. 95) is increasing, so a1 = min(M11(0), m3) = min(p, m3) = p (A26).
    region = ((-math.pi, math.pi), (-1.0, 1.0), (0.0, 0.5))
    c = constants(cylindrical(), region)
    assert c.a1 == pytest.approx(0.5 + 0.49 / 3.0, rel=1e-12)
    assert c.region == region


@pytest.mark.parametrize("region, error, match", [
    (((-1, 1), (0.1, 1.0), (-1, 1)), ValueError,
     r"region must contain q = 0, but region\[1\] = \(0.1, 1.0\) does not contain 0"),
    (((-1, 1), (-1, 1)), ValueError, r"one \(lo, hi\) pair for each of the 3 joints"),
    (((-1, 1), (1.0, -1.0), (-1, 1)), ValueError, r"region\[1\] must be finite with lo < hi"),
    (((-1, 1), (-1, math.nan), (-1, 1)), ValueError, r"region\[1\] must be finite"),
    (((-1, 1), ("a", "b"), (-1, 1)), TypeError, r"region must be a sequence of \(lo, hi\) pairs"),
])
def test_bad_region_rejected(region, error, match):
    with pytest.raises(error, match=match):
        model_constants(cylindrical(), region)


def test_inertia_not_positive_definite_on_region_rejected():
    # M(q) = 0.5 + cos q is positive at 0 but negative beyond |q| = 2π/3 < π.
    with pytest.raises(ValueError, match=r"M\(q\) must be positive definite on the region"):
        model_constants(DecoupledPendula(dof=1, offset=0.5))
