"""The concavity threshold of the fault player at fixed gains: the squared finite-horizon L2 gain.

    concavity_threshold(problem, k=None, *, phi=None, delta=None, P0=None, rtol=1e-4) -> float

For fixed k (and a point (φ, δ) at which the game is expanded; 0 by default) it returns the
smallest μ for which the maximiser's problem is strictly concave: every Riccati pivot
Q_φφ(i) ≺ 0 and, with an initial-state player, V_xx(0) − 2μP0 ≺ 0 (docs/formulation.md
§6, §10). For a linear loop this is exactly the squared L2 gain of the discrete finite-horizon
system from (φ, δ) to z = (Q^½ q̂, R^½ u); as t_f grows and τ shrinks it tends to the squared H∞ norm of the
continuous loop (the test in tests/test_hinf_linear.py). For the nonlinear robot it is local.

Feasibility is monotone in μ (the value function's Hessian decreases with μ), so a bisection on
μ over P-only Riccati sweeps (``riccati.pivots_at``: the Hessians depend on μ only through
∇²_φφ L = −2τμI) finds it; one full sweep at the point is computed once.
"""

from __future__ import annotations

import numpy as np

from .._jax import jnp
from . import riccati
from .game import Game


def feasible_at(game: Game, sw: riccati.Sweep, mu_ref: float, mu: float) -> bool:
    """Is μ concave-feasible at the point of the sweep ``sw`` (computed at μ_ref)?"""
    p = game.problem
    pivot, s0 = riccati.pivots_at(p.loop.n_x, sw, jnp.asarray(game.P0_array), p.horizon.tau,
                                  mu_ref, mu)
    pivot, s0 = float(pivot), float(s0)
    return pivot < 0.0 and (not game.with_delta or s0 < 0.0)


def threshold_at(game: Game, sw: riccati.Sweep, mu_ref: float, *, rtol: float = 1e-4,
                 mu_hi: float | None = None) -> float:
    """Smallest concave-feasible μ at the sweep's point, to relative accuracy rtol (bisection).

    Returns the feasible upper end of the final bracket. Raises ValueError if no μ ≤ 1e12 is
    feasible (the loop is unstable or the point is not a regular one).
    """
    hi = float(mu_hi) if mu_hi is not None else max(1.0, float(mu_ref))
    while not feasible_at(game, sw, mu_ref, hi):
        hi *= 4.0
        if hi > 1e12:
            raise ValueError("no μ ≤ 1e12 makes the fault player's problem concave at these "
                             "gains (is the closed loop unstable?)")
    lo = hi / 4.0
    while feasible_at(game, sw, mu_ref, lo):  # bracket from below: [lo infeasible, hi feasible]
        hi, lo = lo, lo / 4.0
        if lo < 1e-12:
            return hi
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if feasible_at(game, sw, mu_ref, mid):
            hi = mid
        else:
            lo = mid
    return hi


def concavity_threshold(problem, k=None, *, phi=None, delta=None, P0=None,
                        rtol: float = 1e-4) -> float:
    """Smallest μ making the fault (and initial-state) player's problem concave at fixed gains.

    Args:
        problem: a :class:`~minmaxpid.Problem` (its weights Q, R are used).
        k: [3n] gains (default: the problem's initial gains).  phi: [N, n_phi] and delta: [3n]
            the expansion point (default 0).  P0: [3n, 3n] initial-state weight, or None for
            faults only.  rtol: relative accuracy.
    Returns:
        μ_c (units of μ): the squared finite-horizon L2 gain at this point.
    """
    game = Game(problem, P0)
    k0, d0, f0 = game.zero_point(k)
    phi = f0 if phi is None else jnp.asarray(phi, dtype=jnp.float64)
    delta = d0 if delta is None else jnp.asarray(delta, dtype=jnp.float64)
    if phi.shape != f0.shape:
        raise ValueError(f"phi must have shape {f0.shape}, got {phi.shape}")
    if np.any(np.asarray(k0) <= 0):
        raise ValueError(f"gains must be positive, got {np.asarray(k0).tolist()}")
    p = game.problem
    mu_ref = 1.0
    sw = riccati.sweep(p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(game.P0_array),
                       k0, delta, phi, jnp.asarray(mu_ref))
    return threshold_at(game, sw, mu_ref, rtol=rtol)
