"""A log-barrier Newton method for the wall solve: min f(θ) subject to c(θ) > 0 and box bounds.

    barrier_newton(value, derivatives, theta0, lo, hi, *, rhos=RHOS, watch=None) -> Interior

Why not SLSQP. The constrained saddle point (:mod:`.constrained`) minimises V(k) = max_w J on
the gains where the maximiser's problem is concave; V does not exist beyond that wall, and the
warm-started ascent fails a little before it. SLSQP steps onto the wall's far side and sees a
cliff: measured on the paper's robot at 1.01 μ* (N = 500), 82 of 116 trials were refused, and it
stopped at its iteration cap or on "Positive directional derivative for linesearch" without a
KKT point, 5–6 min per point at N = 2000. An interior-point method never leaves the region
where V exists: Φ_ρ = f − ρ Σ log c_i − ρ Σ log(θ − lo) − ρ Σ log(hi − θ), minimised by Newton
for ρ = 10⁻², 10⁻³, … Its minimiser satisfies ∇f = Σ λ_i∇c_i with λ_i = ρ/c_i > 0 and
λ_i c_i = ρ: a KKT point up to ρ.

Primal–dual. The multipliers λ (and z of the box) are iterated with θ, by Newton on the
perturbed KKT conditions λ_i c_i = ρ, so that the barrier's Gauss–Newton part of the Newton
matrix is Σ (λ_i/c_i)∇c_i∇c_iᵀ rather than ρ Σ ∇c_i∇c_iᵀ/c_i²: after ρ falls, the steps stay
long (projection onto a disc, tests/test_interior.py: 9 iterations against 27 for the primal
barrier). A weight's problem counts as solved when the KKT residuals with these λ are ≤ κρ
(the stationarity ≤ max(κρ, 10⁻⁴)).

The Newton matrix. ∇²f is exact (the reduced Hessian of V from the same Riccati sweep); the
constraints' own curvature −Σλ_i∇²c_i is not available (it would need fourth derivatives of J) and
is learnt by a structured secant update of the Lagrangian's gradient (without one the solve at
1.3 μ* on the paper's robot ended after 22 iterations with no acceptable step). The update is
Powell's damped BFGS, which keeps the learnt part positive semi-definite, and it starts afresh
at every barrier weight. Not symmetric rank one: the wall's members are eigenvalues that cross
near the solution, their gradients jump between iterates, and SR1 turned the jumps into
curvature of either sign (at 1.3 μ* on the paper's robot it ended 40 iterations short of a KKT
point, damped BFGS restarted per weight reached one; docs/decisions.md has the measurements).
The sum is made positive definite by its eigenvalues'
absolute values, at least 10⁻⁸ of the largest.

The first weight. A warm start (the curve's points start from the last one's gains, and from
the unconstrained Newton solve's last point, which stops on the wall) is nearly a KKT point
already, and a weight far above its KKT error pushes it off the constraints it sits on, only for
the later weights to bring it back: measured on the paper's robot at 1.7 μ* (N = 500), from the
1.3 μ* point, ρ = 10⁻² raised f by 3 % over 12 iterations and the solve took 38 to end 2·10⁻⁵
above its start. So the solve starts at the largest weight of ``rhos`` at or below the start's
own KKT error (:func:`kkt_error`: least-squares multipliers, complementarity charged), the
usual warm start of interior-point methods (the first weight otherwise).

The line search. Backtracking from α = 1 (at most the fraction 0.99 of the way to a bound),
halving on an Armijo failure and on a refused trial alike: a trial whose V does not exist is
never more than a shorter step. This is what SLSQP's line search could not do.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np
import scipy.optimize

RHOS = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)   # the barrier weights, in units of f (f = V/V_ref ≈ 1)
KAPPA = 10.0                      # a weight's problem is solved when its KKT error is ≤ κρ,
STATIONARY = 1e-4                 # or its stationarity error below this floor (the gradients'
                                  # own accuracy: V and m are known to about 10⁻⁶ of V)
MAX_ITERATIONS = 40               # Newton iterations in all
HALVINGS = 10                     # backtracking steps per iteration
ARMIJO = 1e-4
TO_BOUND = 0.99                   # fraction-to-the-boundary rule (box bounds and multipliers)
EIG_FLOOR = 1e-8                  # eigenvalue floor of the Newton matrix, relative


@dataclasses.dataclass(frozen=True)
class Interior:
    """Outcome of :func:`barrier_newton`.

    theta: the last accepted point.  f: its value.  c: its constraint values (all > 0).
    multipliers: the iterated λ (individually loose where gradients are nearly parallel).
    rho: the last weight.  iterations: Newton iterations.  evaluations: value calls.  refused: value calls that returned None.
    history: one (ρ, f, ‖∇Φ_ρ‖∞, α) per iteration.  reason: why it stopped.
    path: (θ, f) of the start and of every accepted iterate, in order.
    watched: whether ``watch`` stopped the solve (at the path's last iterate).
    """

    theta: np.ndarray
    f: float
    c: np.ndarray
    multipliers: np.ndarray
    rho: float
    iterations: int
    evaluations: int
    refused: int
    history: tuple
    reason: str
    path: tuple = ()
    watched: bool = False


def _positive(H: np.ndarray) -> np.ndarray:
    w, U = np.linalg.eigh(0.5 * (H + H.T))
    floor = EIG_FLOOR * max(float(np.abs(w).max()), 1e-300)
    return (U * np.maximum(np.abs(w), floor)) @ U.T


def _damped_bfgs(B: np.ndarray, s: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Powell's damped BFGS update of B ⪰ 0 with the step s and the gradient change y.

    y is replaced by θy + (1 − θ)Bs with the largest θ ≤ 1 for which sᵀy ≥ 0.2 sᵀBs, so B stays
    positive semi-definite whatever the sign of the curvature seen. From B = 0 the first update
    starts at the scaled identity |sᵀy|/sᵀs (Shanno and Phua), the curvature along s.
    """
    ss = float(s @ s)
    if not ss > 0.0:
        return B
    if not B.any():
        scale = abs(float(s @ y)) / ss
        if not scale > 0.0:
            return B
        B = scale * np.eye(s.size)
    Bs = B @ s
    sBs, sy = float(s @ Bs), float(s @ y)
    theta = 1.0 if sy >= 0.2 * sBs else 0.8 * sBs / (sBs - sy)
    r = theta * y + (1.0 - theta) * Bs
    return B - np.outer(Bs, Bs) / sBs + np.outer(r, r) / float(r @ s)


def least_squares_multipliers(g, A, gaps):
    """KKT multipliers that a point's gradient supports, independently of any method.

    g [n]: ∇f.  A [n, m]: the constraints' gradients as columns.  gaps [m] ≥ 0: their values.
    The multipliers y ≥ 0 minimise ‖g − Ay‖² + ‖(y_i gaps_i)‖²: stationarity and complementarity
    in the same units (of f), so a constraint at a distance takes up gradient only as far as it
    pays for it (scipy.optimize.nnls on the stacked system). Returns (y [m], the stationarity
    residual ‖g − Ay‖∞, the complementarity max y_i gaps_i).
    """
    y, _ = scipy.optimize.nnls(np.vstack([A, np.diag(gaps)]),
                               np.concatenate([g, np.zeros(gaps.size)]))
    return y, float(np.max(np.abs(g - A @ y))), float(np.max(y * gaps, initial=0.0))


def kkt_error(g_f, G_c, c, lo_gap, hi_gap) -> float:
    """The KKT error of a point in units of f: the larger of the stationarity and
    complementarity residuals of :func:`least_squares_multipliers` over the constraints
    (G_c [m, n], values c) and the box (gaps to lo and hi)."""
    n = g_f.size
    _, stationarity, complementarity = least_squares_multipliers(
        g_f, np.hstack([G_c.T, np.eye(n), -np.eye(n)]), np.concatenate([c, lo_gap, hi_gap]))
    return max(stationarity, complementarity)


def _dual_step(x, dx) -> float:
    """The longest step ≤ 1 along dx that keeps x > 0 (fraction to the boundary)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(dx < 0, -TO_BOUND * x / dx, np.inf)
    return min(1.0, float(r.min(initial=np.inf)))


def barrier_newton(value: Callable, derivatives: Callable, theta0, lo, hi, *,
                   rhos=RHOS, max_iterations: int = MAX_ITERATIONS,
                   max_step: float = math.inf,
                   watch: Callable[[int, np.ndarray, float], bool] | None = None) -> Interior:
    """Minimise f subject to c(θ) > 0 and lo ≤ θ ≤ hi by a sequence of barrier problems
    (primal–dual: the multipliers λ of c and z of the bounds are iterated with θ).

    Args:
        value: θ [n] ↦ None (no value there: refused) or (f, c [m]); any c_i ≤ 0 is refused too.
        derivatives: θ ↦ (∇f [n], ∇²f [n, n], ∇c [m, n]) at a point value accepted.
        theta0 [n]: a point with a value and c > 0, inside the bounds (clipped 10⁻⁶ inside).
        lo, hi [n]: the box.  rhos: decreasing barrier weights.  max_iterations: in all.
        max_step: the longest step in any coordinate (‖αd‖∞ ≤ max_step; a trust region for
            problems whose value is only followed locally, like a maximum warm-started).
        watch: (i, θ_i, f_i) ↦ whether to go on, called after every accepted iterate i (1, 2, …);
            False stops the solve there (a property the value cannot see, checked by the
            caller at the iterates it chooses: :mod:`.curve`'s branch).
    Returns:
        :class:`Interior`.
    """
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    span = hi - lo
    theta = np.clip(np.asarray(theta0, dtype=np.float64), lo + 1e-6 * span, hi - 1e-6 * span)
    counts = [0, 0]

    def look(t):
        counts[0] += 1
        got = value(t)
        if got is None or not np.all(np.asarray(got[1]) > 0.0) or not np.isfinite(got[0]):
            counts[1] += 1
            return None
        return float(got[0]), np.asarray(got[1], dtype=np.float64)

    here = look(theta)
    if here is None:
        raise ValueError("barrier_newton: the start has no value or a constraint c ≤ 0")
    f, c = here
    g_f, H_f, G_c = derivatives(theta)
    B = np.zeros((theta.size, theta.size))  # the learnt Σ λ_i(−∇²c_i), restarted per weight
    history, iterations, reason = [], 0, ""
    path = [(theta, f)]
    # The first weight: the largest at or below the start's KKT error (the module docstring).
    error0 = kkt_error(g_f, G_c, c, theta - lo, hi - theta)
    stage = next((i for i, r in enumerate(rhos) if r <= error0), len(rhos) - 1)
    lam, z_lo, z_hi = rhos[stage] / c, rhos[stage] / (theta - lo), rhos[stage] / (hi - theta)

    def phi_of(rho, f_, c_, t):
        return f_ - rho * (np.sum(np.log(c_)) + np.sum(np.log(t - lo)) + np.sum(np.log(hi - t)))

    def barrier_gradient(rho):  # ∇Φ_ρ: the stationarity with the multipliers λ_i = ρ/c_i
        return g_f - G_c.T @ (rho / c) - rho / (theta - lo) + rho / (hi - theta)

    def solved(rho):  # the barrier problem's KKT system, with the iterated multipliers
        stationarity = float(np.max(np.abs(g_f - G_c.T @ lam - z_lo + z_hi)))
        complementarity = max(float(np.max(np.abs(lam * c - rho))),
                              float(np.max(np.abs(z_lo * (theta - lo) - rho))),
                              float(np.max(np.abs(z_hi * (hi - theta) - rho))))
        return stationarity <= max(KAPPA * rho, STATIONARY) and complementarity <= KAPPA * rho

    while True:
        rho = rhos[stage]
        if solved(rho):
            if stage == len(rhos) - 1:
                reason = f"a KKT point of the barrier problem at ρ = {rho:g}"
                break
            stage += 1
            B = np.zeros_like(B)  # curvature learnt farther from the constraints
            continue
        if iterations == max_iterations:
            reason = f"{max_iterations} Newton iterations without the KKT error ≤ κρ at ρ = {rho:g}"
            break
        lo_gap, hi_gap = theta - lo, hi - theta
        s_c, s_lo, s_hi = lam / c, z_lo / lo_gap, z_hi / hi_gap
        grad = barrier_gradient(rho)
        H = H_f + B + (G_c.T * s_c) @ G_c + np.diag(s_lo + s_hi)
        d = -np.linalg.solve(_positive(H), grad)
        slope = float(grad @ d)
        with np.errstate(divide="ignore"):
            reach = np.where(d < 0, -lo_gap / d, np.where(d > 0, hi_gap / d, np.inf))
        alpha = min(1.0, TO_BOUND * float(reach.min()),
                    max_step / max(float(np.max(np.abs(d))), 1e-300))
        phi0 = phi_of(rho, f, c, theta)
        for _ in range(HALVINGS):
            trial = theta + alpha * d
            got = look(trial)
            if got is not None and phi_of(rho, *got, trial) <= phi0 + ARMIJO * alpha * slope:
                break
            alpha *= 0.5
        else:
            reason = (f"no acceptable step at ρ = {rho:g} after {HALVINGS} halvings (refused "
                      "trials: the value does not exist nearer the constraints)")
            break
        iterations += 1
        d_lam = rho / c - lam - s_c * (G_c @ d)
        d_lo = rho / lo_gap - z_lo - s_lo * d
        d_hi = rho / hi_gap - z_hi + s_hi * d
        a_dual = min(_dual_step(lam, d_lam), _dual_step(z_lo, d_lo), _dual_step(z_hi, d_hi))
        lam, z_lo, z_hi = lam + a_dual * d_lam, z_lo + a_dual * d_lo, z_hi + a_dual * d_hi
        g_old, G_old = g_f, G_c
        theta_old, theta = theta, trial
        f, c = got
        g_f, H_f, G_c = derivatives(theta)
        # The secant on the Lagrangian's gradient, less the curvature known exactly.
        s = theta - theta_old
        y = (g_f - G_c.T @ lam) - (g_old - G_old.T @ lam) - H_f @ s
        B = _damped_bfgs(B, s, y)
        history.append((rho, f, float(np.max(np.abs(barrier_gradient(rho)))), alpha))
        path.append((theta, f))
        if watch is not None and not watch(iterations, theta, f):
            reason = f"stopped by the caller's watch at iteration {iterations}"
            return Interior(theta, f, c, lam, float(rho), iterations, counts[0], counts[1],
                            tuple(history), reason, tuple(path), True)
    return Interior(theta, f, c, lam, float(rho), iterations, counts[0], counts[1],
                    tuple(history), reason, tuple(path))


__all__ = ["Interior", "barrier_newton"]
