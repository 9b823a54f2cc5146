"""Model constants of Properties 2–4 (eqs. 4–6), computed numerically for any :class:`Robot`.

On a box region Q ∋ 0 of joint space (default: revolute joints [−π, π] rad, prismatic [−1, 1] m):

Property 2 (eq. 4), a1 ‖ξ‖² ≤ ξᵀM(q)ξ ≤ (a2 + c2‖q‖ + d2‖q‖²)‖ξ‖²:
    a1 = min_{q∈Q} λ_min(M(q)),
    a2 = λ_max(M(0)),
    c2 = ‖DM(0)‖ = max_{‖e‖=1} ‖Σ_j e_j ∂M/∂q_j(0)‖₂,
    d2 = max(0, sup_{q∈Q∖0} (‖M(q) − M(0)‖₂ − c2‖q‖)/‖q‖²).
  Valid because ξᵀMξ ≤ (λ_max(M(0)) + ‖M(q) − M(0)‖₂)‖ξ‖² and, by the definition of d2,
  ‖M(q) − M(0)‖₂ ≤ c2‖q‖ + d2‖q‖² on Q. Choosing c2 as the derivative at 0 makes the bound tight
  to first order at q = 0; d2 is finite because M is smooth (‖M(q) − M(0)‖ ≤ c2‖q‖ + O(‖q‖²)).
Property 3 (eq. 5), ‖C(q,q̇)q̇‖ ≤ (c1 + d1‖q‖)‖q̇‖²:
    C(q,q̇)q̇ is quadratic in q̇, so (C q̇)_k = q̇ᵀΓ_k(q)q̇ with Γ_k = ½ ∂²(C q̇)_k/∂q̇² (constant in
    q̇), and ‖C q̇‖² = Σ_k (q̇ᵀΓ_k q̇)² ≤ κ(q)²‖q̇‖⁴ with κ(q) = (Σ_k ‖Γ_k(q)‖₂²)^½;
    c1 = κ(0), d1 = max(0, sup_{q∈Q∖0} (κ(q) − c1)/‖q‖).
Property 4 (eq. 6), ‖∂g/∂q‖ ≤ k_g1 + k_g2‖q‖:
    k_g1 = ‖∂g/∂q(0)‖₂, k_g2 = max(0, sup_{q∈Q∖0} (‖∂g/∂q(q)‖₂ − k_g1)/‖q‖).

Extrema over Q: deterministic samples — for n ≤ 3 a tensor grid (0 and both bounds on every axis)
plus points on each coordinate axis at the bounds times 2^−k, k = 0…12 (so that suprema reached as
q → 0 are seen); for n > 3, seeded uniform samples, the same axis points and the box corners. The
model's derivatives at all points come from one jit-compiled, jax.vmap-ped function of a fixed
batch shape (one compilation per robot; norms and eigenvalues are then taken in NumPy, float64).
From the best few samples of each quantity, L-BFGS-B (scipy) refines inside the box with
central-difference gradients (one batched stencil per iteration), and then walks the ray from the
optimum towards 0, because a sup reached only in the limit q → 0 (d2 and k_g2 of a revolute arm)
has a vanishing slope there. Ratios are never evaluated closer to 0 than r_min = 1e-4 × (smallest
non-zero bound): a point nearer is moved out radially to that radius, where the quotient's rounding
error is still ~1e-8 of its value. The sup over the unit sphere in c2 uses sampled directions
refined by the alternating (higher-order power) iteration.

These are numerical extrema: the reported sup is the best value found (a lower estimate of the
true sup, exact for the paper's cylindrical robot), not a certified bound. For the paper's robot
they give Table 3's a1, c1, d1, c2, d2, k_g1 = k_g2 = 0 and, unlike the paper's printed 0.6633,
the upper bound a2 = max(p, m2 + m3, m3) = 3.5 that (A30) asks for (docs/formulation.md §1). Its a1 is
the minimum of M11 at q3 = −(L3 + 2 L2)/2 = −0.65 m, inside the default region; a region that
excludes that point gives a larger (and still valid) a1. For an all-revolute arm the paper's
Remark 1 takes c2 = d2 = 0 with a2 = max_q λ_max(M(q)); the split above (a2 at q = 0, growth in
c2, d2) is also valid there and tighter near q = 0.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from typing import Sequence

import numpy as np
import scipy.optimize

from .._jax import jax, jnp
from .base import PRISMATIC, Robot

_GRID_POINTS = {1: 401, 2: 61, 3: 21}  # per axis: 401, 3721, 9261 grid points for n = 1, 2, 3
_RANDOM_SAMPLES = 4096                 # for n > 3
_AXIS_HALVINGS = 13                    # axis points at bound × 2^−k, k = 0…12
_STARTS = 3                            # L-BFGS-B starts per quantity


@dataclasses.dataclass(frozen=True)
class ModelConstants:
    """Constants of Properties 2–4 (eqs. 4–6) on ``region``; units follow the joints' mix.

    Attributes:
        a1, a2: lower / upper eigenvalue bounds of M at q = 0 and over the region (eq. 4).
        c2, d2: growth of the upper bound of M with ‖q‖ and ‖q‖² (eq. 4).
        c1, d1: Coriolis/centrifugal bound coefficients (eq. 5).
        k_g1, k_g2: gravity-Jacobian bound coefficients (eq. 6).
        region: ((lo, hi), …) per joint, the box the bounds hold on.
        method: how they were computed (for reports).
    """

    a1: float
    a2: float
    c1: float
    d1: float
    c2: float
    d2: float
    k_g1: float
    k_g2: float
    region: tuple[tuple[float, float], ...]
    method: str


def default_region(robot: Robot) -> tuple[tuple[float, float], ...]:
    """Revolute joints [−π, π] rad, prismatic joints [−1, 1] m."""
    return tuple((-1.0, 1.0) if t == PRISMATIC else (-math.pi, math.pi) for t in robot.joint_types)


def _check_region(robot: Robot, region) -> tuple[tuple[float, float], ...]:
    try:
        pairs = [tuple(float(v) for v in pair) for pair in region]
    except (TypeError, ValueError):
        raise TypeError(f"region must be a sequence of (lo, hi) pairs, got {region!r}") from None
    if len(pairs) != robot.n or any(len(p) != 2 for p in pairs):
        raise ValueError(f"region must give one (lo, hi) pair for each of the {robot.n} joints, "
                         f"got {region!r}")
    for j, (lo, hi) in enumerate(pairs):
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"region[{j}] must be finite with lo < hi, got {(lo, hi)!r}")
        if not lo <= 0.0 <= hi:
            raise ValueError(f"region must contain q = 0, but region[{j}] = {(lo, hi)!r} "
                             "does not contain 0")
    return tuple(pairs)


# ---------------------------------------------------------------------------- the quantities

def _gamma(robot: Robot, q):
    """Γ_k(q) = ½ ∂²(C(q, q̇) q̇)_k / ∂q̇², [n] -> [n, n, n] (k, i, j)."""
    return 0.5 * jax.hessian(lambda v: robot.Cqd(q, v))(jnp.zeros_like(q))


@functools.partial(jax.jit, static_argnums=0)
def _derivatives(robot, qs):
    """M [B, n, n], ∂M/∂q [B, n, n, n] (a, b, j), Γ [B, n, n, n], ∂g/∂q [B, n, n] at qs [B, n]."""
    def one(q):
        return robot.M(q), jax.jacfwd(robot.M)(q), _gamma(robot, q), jax.jacfwd(robot.g)(q)
    return jax.vmap(one)(qs)


class _Evaluator:
    """Batched model quantities at points of joint space, for one robot.

    All points go through one compiled function of a fixed batch shape (chunks of ``size``, the
    last one padded): compiling a second shape would cost as much as the whole search.
    """

    def __init__(self, robot: Robot):
        self.robot = robot
        self.size = max(64, 2 * robot.n + 1)  # a chunk holds a central-difference stencil

    def raw(self, qs: np.ndarray):
        count = len(qs)
        padded = np.concatenate([qs, np.zeros((-count % self.size, qs.shape[1]))])
        chunks = [_derivatives(self.robot, jnp.asarray(c))
                  for c in padded.reshape(-1, self.size, qs.shape[1])]
        return tuple(np.concatenate([np.asarray(c[k]) for c in chunks])[:count] for k in range(4))

    def features(self, qs: np.ndarray, M0: np.ndarray):
        """λ_min(M(q)), ‖M(q) − M(0)‖₂, κ(q), ‖∂g/∂q(q)‖₂ at qs [B, n] -> 4 arrays [B]."""
        M, _, gamma, jg = self.raw(qs)
        kappa = np.sqrt(np.sum(np.linalg.norm(gamma, 2, axis=(-2, -1)) ** 2, axis=-1))
        return (np.linalg.eigvalsh(M)[:, 0], np.linalg.norm(M - M0, 2, axis=(-2, -1)), kappa,
                np.linalg.norm(jg, 2, axis=(-2, -1)))


def _objectives(ev: _Evaluator, qs: np.ndarray, M0, c2, c1, kg1, r_min) -> np.ndarray:
    """[λ_min(M), −ratio_d2, −ratio_d1, −ratio_kg2] at qs [B, n] -> [B, 4], all to be minimised.

    The ratios are evaluated at q moved out radially to ‖q‖ = r_min when closer to 0 (q = 0 itself
    gets +inf: the ratios are undefined there).
    """
    r = np.linalg.norm(qs, axis=1)
    rho = np.maximum(r, r_min)
    direction = np.where(r[:, None] > 0.0, qs / np.where(r > 0.0, r, 1.0)[:, None], 0.0)
    qe = np.where((r >= r_min)[:, None], qs, rho[:, None] * direction)
    moved = r < r_min
    lam_min, dm, kappa, dg = ev.features(np.concatenate([qs, qe[moved]]), M0)
    # Row of each point's ratio quantities: its own, or that of its moved copy appended above.
    row = np.arange(len(qs))
    row[moved] = len(qs) + np.arange(np.count_nonzero(moved))
    lam_min, dm, kappa, dg = lam_min[:len(qs)], dm[row], kappa[row], dg[row]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.stack([lam_min, -(dm - c2 * rho) / rho**2, -(kappa - c1) / rho,
                        -(dg - kg1) / rho], axis=1)
    out[r == 0.0, 1:] = np.inf
    return out


# ---------------------------------------------------------------------------- extrema

def _sphere_max(dM0: np.ndarray, rng: np.random.Generator) -> float:
    """max_{‖e‖=1} ‖Σ_j e_j A_j‖₂, A_j = dM0[:, :, j]: samples + alternating power iteration.

    max_e ‖A(e)‖₂ = max_{x, y, e unit} Σ_j e_j xᵀA_j y; for fixed e the best (x, y) is A(e)'s top
    singular pair, for fixed (x, y) the best e is (xᵀA_j y)_j normalised; alternating never decreases
    the value, so it climbs to a local maximum from each start.
    """
    n = dM0.shape[-1]
    value = lambda e: np.linalg.norm(dM0 @ e, 2)  # noqa: E731
    starts = np.concatenate([np.eye(n), rng.standard_normal((256, n))])
    starts /= np.linalg.norm(starts, axis=1, keepdims=True)
    values = np.array([value(e) for e in starts])
    best = float(values.max())
    for e in starts[np.argsort(values)[-_STARTS:]]:
        for _ in range(200):
            u, s, vt = np.linalg.svd(dM0 @ e)
            w = np.einsum("a,abj,b->j", u[:, 0], dM0, vt[0])
            if not np.linalg.norm(w) > 0.0:
                break
            e_new = w / np.linalg.norm(w)
            if np.linalg.norm(e_new - e) < 1e-14:
                break
            e = e_new
        best = max(best, float(value(e)))
    return best


def _samples(region, rng: np.random.Generator) -> np.ndarray:
    """Sample points of the box (see the module docstring), [count, n]."""
    lo = np.array([a for a, _ in region])
    hi = np.array([b for _, b in region])
    n = len(region)
    axes = []
    for j in range(n):
        for bound in (lo[j], hi[j]):
            if bound != 0.0:
                for k in range(_AXIS_HALVINGS):
                    p = np.zeros(n)
                    p[j] = bound * 2.0**-k
                    axes.append(p)
    parts = [np.zeros((1, n)), np.array(axes)]
    if n in _GRID_POINTS:
        lines = [np.union1d(np.linspace(a, b, _GRID_POINTS[n]), [0.0]) for a, b in region]
        parts.append(np.stack(np.meshgrid(*lines, indexing="ij"), axis=-1).reshape(-1, n))
    else:
        parts.append(lo + (hi - lo) * rng.random((_RANDOM_SAMPLES, n)))
        if n <= 12:
            corners = np.array(list(itertools.product(*region)))
        else:  # 2^n corners are too many: a seeded subset of them
            corners = np.where(rng.random((_RANDOM_SAMPLES, n)) < 0.5, lo, hi)
        parts.append(corners)
    return np.concatenate(parts)


def _refine(ev: _Evaluator, i: int, q_start: np.ndarray, region, args) -> tuple[float, np.ndarray]:
    """L-BFGS-B on objective i inside the box from q_start, central-difference gradients.

    The 2n + 1 stencil points go through the evaluator in one batch (one call of the compiled
    function per iteration); the step is 1e-6 of each joint's range, so the gradient's rounding
    and truncation errors (~1e-10, ~1e-12 relative) are far below what L-BFGS-B needs.
    """
    n = len(q_start)
    step = 1e-6 * np.array([hi - lo for lo, hi in region])
    offsets = np.concatenate([np.zeros((1, n)), np.diag(step), -np.diag(step)])

    def fun(x):
        vals = _objectives(ev, x + offsets, *args)[:, i]
        grad = (vals[1:n + 1] - vals[n + 1:]) / (2.0 * step)
        if not (np.isfinite(vals[0]) and np.all(np.isfinite(grad))):
            return 1e300, np.zeros(n)  # outside the model's domain: push the search back
        return float(vals[0]), grad

    res = scipy.optimize.minimize(fun, q_start, jac=True, method="L-BFGS-B", bounds=list(region),
                                  options={"maxiter": 200, "ftol": 1e-15, "gtol": 1e-12})
    x = np.clip(res.x, [lo for lo, _ in region], [hi for _, hi in region])
    # A sup approached as q -> 0 (a ratio whose limit along a ray is its sup, e.g. d2 and k_g2 of
    # a revolute arm) leaves L-BFGS-B at ‖q‖ ~ 1e-3 where the slope is O(‖q‖): walk the ray
    # through x down to r_min (points t x, t ∈ (0, 1], stay in the box because it holds 0).
    r, r_min = np.linalg.norm(x), args[-1]
    if r > r_min:
        scales = np.append(2.0 ** -np.arange(0, max(1, int(np.log2(r / r_min)) + 1)), r_min / r)
        ray = x * scales[:, None]
        vals = _objectives(ev, ray, *args)[:, i]
        k = int(np.argmin(vals))
        return float(vals[k]), ray[k]
    return float(_objectives(ev, x[None], *args)[0, i]), x


def model_constants(robot: Robot, region: Sequence[tuple[float, float]] | None = None, *,
                    seed: int = 0) -> ModelConstants:
    """Constants a1, a2, c1, d1, c2, d2, k_g1, k_g2 of Properties 2–4 (eqs. 4–6) on a box of q.

    Args:
        robot: any :class:`Robot`.
        region: one (lo, hi) pair per joint [rad or m], containing q = 0; default
            revolute [−π, π], prismatic [−1, 1].
        seed: seeds the random samples (n > 3) and the sphere directions for c2.
    Returns:
        :class:`ModelConstants`; the method is described in the module docstring.
    Raises:
        ValueError: a malformed region, one not containing 0, a model that is not finite on it,
            or M(q) not positive definite somewhere in it (a1 ≤ 0).
    """
    region = default_region(robot) if region is None else _check_region(robot, region)
    rng = np.random.default_rng(seed)
    ev = _Evaluator(robot)
    qs = _samples(region, rng)  # qs[0] = 0
    M, dM, gamma, jg = ev.raw(qs[:1])
    M0 = M[0]
    a2 = float(np.linalg.eigvalsh(M0)[-1])
    c2 = _sphere_max(dM[0], rng)
    c1 = float(np.sqrt(np.sum(np.linalg.norm(gamma[0], 2, axis=(-2, -1)) ** 2)))
    kg1 = float(np.linalg.norm(jg[0], 2))
    r_min = 1e-4 * min(abs(b) for pair in region for b in pair if b != 0.0)
    args = (M0, c2, c1, kg1, r_min)

    values = _objectives(ev, qs, *args)
    if np.isnan(values).any() or not np.all(np.isfinite(M0)):
        bad = qs[np.isnan(values).any(axis=1)][:1].tolist() or [[0.0] * robot.n]
        raise ValueError(f"the model of {type(robot).__name__} is not finite on the region, "
                         f"e.g. at q = {bad[0]}")
    best = values.min(axis=0)
    where = qs[values.argmin(axis=0)]
    for i in range(4):
        for q_start in qs[np.argsort(values[:, i])[:_STARTS]]:
            v, x = _refine(ev, i, q_start, region, args)
            if v < best[i]:
                best[i], where[i] = v, x

    a1 = float(best[0])
    if not a1 > 0.0:
        raise ValueError(f"M(q) must be positive definite on the region, but λ_min(M) = {a1!r} "
                         f"at q = {where[0].tolist()}")
    d2, d1, kg2 = (max(0.0, -float(v)) for v in best[1:])
    method = (f"numerical extrema over the box {region}: {len(qs)} deterministic samples "
              f"(seed {seed}) + L-BFGS-B from the best {_STARTS} per quantity; ratios evaluated "
              f"at ‖q‖ ≥ {r_min:.3g}; a2 = λmax(M(0)), c2 = ‖DM(0)‖, c1 = κ(0), "
              "k_g1 = ‖∂g/∂q(0)‖ (minmaxpid.robots.properties)")
    return ModelConstants(a1=a1, a2=a2, c1=c1, d1=d1, c2=c2, d2=d2, k_g1=kg1, k_g2=kg2,
                          region=region, method=method)
