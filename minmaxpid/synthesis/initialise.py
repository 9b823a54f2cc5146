"""Initial gains for the bisection: descend the concavity threshold μ_c(k) before any saddle solve.

    descend_threshold(game, k=None, *, max_iterations=40) -> ThresholdDescent

Why. The bisection follows the saddle point k*(μ) downwards from a feasible μ. At large μ the
saddle point minimises mostly the fault-free cost, and on the paper's robot that pulls a branch
of "lazy" gains (a joint left without position feedback: cheap nominally, but a velocity fault
then integrates into an error) whose own threshold bottoms out far above the best one; the
continuation ends at that branch's fold (measured: μ ≈ 4.26 against μ ≈ 1.02 for the gains of
docs/formulation.md §10). The quantity the bisection minimises is μ* = min_k μ_c(k), so we first descend
μ_c itself from the initial gains, and start the bisection there. Decision recorded in
docs/decisions.md.

How. At fixed k and at the point (δ, φ) = 0, the maximiser's Hessian is H(μ) = H_0(k) − μM with
M = blockdiag(2P0, 2τI), so μ_c(k) = λ_max(H_0, M), the top generalised eigenvalue (computed by
the Riccati threshold of :mod:`.threshold`). Its gradient, by the envelope theorem, is
∂μ_c/∂k = ∇_k (vᵀH_0(k)v) / vᵀMv at the top eigenvector v, found by inverse iteration with the
O(N) block solve (:func:`.riccati.solve_block`); vᵀH_0(k)v is the second directional derivative
of J(k, ·; μ = 0) along v, differentiated in k by JAX (a third derivative, forward-over-forward
inside reverse). L-BFGS-B on log k (gains stay positive; each within a factor 100 of its start);
gains that make the discrete loop unstable are refused by a large value.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import numpy as np
import scipy.optimize

from .._jax import jax, jnp
from ..discretize.stability import UnstableStepError
from . import riccati
from .game import Game, game_objective
from .certified import _top_direction as _inverse_iteration
from .threshold import threshold_at

BOX = math.log(100.0)  # each gain within a factor 100 of its initial value


@dataclasses.dataclass(frozen=True)
class ThresholdDescent:
    """k [n_k]: the gains reached.  mu_c: their threshold.  mu_c0: the initial gains'.
    evaluations: threshold evaluations.  message: the optimiser's."""

    k: np.ndarray
    mu_c: float
    mu_c0: float
    evaluations: int
    message: str


@partial(jax.jit, static_argnums=(1,))
def _curvature_and_gradient(scheme, weights, x_bar0, P0, k, v_delta, v_phi):
    """vᵀ∇²_(δ,φ)J(k, 0, 0; μ = 0) v and its k-gradient [n_k]."""
    def curvature(k):
        def J(e):
            return game_objective(scheme, weights, x_bar0, P0, k, e * v_delta, e * v_phi, 0.0)
        return jax.jvp(lambda e: jax.jvp(J, (e,), (1.0,))[1], (0.0,), (1.0,))[1]
    # Forward mode over k: it compiles in seconds where reverse mode took minutes.
    return curvature(k), jax.jacfwd(curvature)(k)


def _top_direction(game: Game, sw, mu_c: float, iterations: int = 4):
    """Top generalised eigenvector of (H_0, M) by inverse iteration at μ slightly above μ_c
    (the sweep is at μ = 1; :func:`.certified._top_direction`)."""
    return _inverse_iteration(game, sw, 1.0, mu_c, iterations)


def descend_threshold(game: Game, k=None, *, max_iterations: int = 40,
                      progress=None) -> ThresholdDescent:
    """Minimise μ_c(k) (the maximiser's concavity threshold at (δ, φ) = 0) from k.

    Args:
        game: the game.  k: [n_k] start (default: the initial gains).
        max_iterations: L-BFGS-B iterations.  progress: called with a dict per evaluation.
    Returns:
        :class:`ThresholdDescent` (never worse than the start).
    """
    p = game.problem
    scheme, weights = p.scheme, p.weights
    x_bar0, P0 = jnp.asarray(p.x0), jnp.asarray(game.P0_array)
    k_start = np.asarray(p.k0 if k is None else k, dtype=np.float64)
    zero_delta, zero_phi = jnp.zeros(p.loop.n_x), jnp.zeros((p.horizon.N, p.loop.n_phi))
    cache: dict[bytes, tuple[float, np.ndarray]] = {}

    def value_and_grad(theta):
        key = theta.tobytes()
        if key in cache:
            return cache[key]
        k = np.exp(theta)
        try:
            p.check_stability(k)
            why = p.constraints.violation(p.loop, k)
            if why is not None:
                raise ValueError(why)
            sw = riccati.sweep(scheme, weights, x_bar0, P0, jnp.asarray(k), zero_delta, zero_phi,
                               jnp.asarray(1.0))
            mu_hi = threshold_at(game, sw, 1.0, rtol=1e-3)
        except (UnstableStepError, ValueError):  # refused gains: a value L-BFGS-B backs off from
            out = (1e12, np.zeros_like(theta))
        else:
            v_delta, v_phi = _top_direction(game, sw, mu_hi)
            curv, g = _curvature_and_gradient(scheme, weights, x_bar0, P0, jnp.asarray(k),
                                              v_delta, v_phi)
            mu_c = max(float(curv), 1e-300)  # Rayleigh quotient at the top eigenvector, vᵀMv = 1
            out = (math.log(mu_c), np.asarray(g) * k / mu_c)  # d log μ_c / d log k
        cache[key] = out
        if progress is not None:
            progress({"event": "descent step", "evaluation": len(cache),
                      "mu_c": float(np.exp(out[0])) if out[0] < 1e11 else None})
        return out

    theta0 = np.log(k_start)
    f0, _ = value_and_grad(theta0)
    res = scipy.optimize.minimize(
        value_and_grad, theta0, jac=True, method="L-BFGS-B",
        bounds=[(t - BOX, t + BOX) for t in theta0],
        options={"maxiter": max_iterations, "ftol": 1e-5, "gtol": 1e-4})
    theta = res.x if res.fun <= f0 else theta0
    f = min(res.fun, f0)
    message = str(res.message).strip()
    if message.rstrip(":") == "ABNORMAL":  # SciPy's L-BFGS-B line search gave up, wordlessly
        message = ("L-BFGS-B stopped: its line search found no decrease along the last "
                   "direction (a local minimum or a kink of μ_c, e.g. a refused neighbour)")
    return ThresholdDescent(np.exp(theta), float(np.exp(f)), float(np.exp(f0)), len(cache),
                            message)
