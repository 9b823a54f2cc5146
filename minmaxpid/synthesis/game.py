"""The zero-sum game of the product (docs/formulation.md §5, §10), its presets and its plain-JAX form.

    J(k, φ, δ; μ) = τ Σ_{i<N} (q̂_iᵀ Q q̂_i + u_iᵀ R u_i − μ‖φ_i‖²) − μ δᵀ P0 δ,   x_0 = x̄_0 + δ

The minimiser chooses the gains k [3n]; the maximiser chooses the faults φ [N, n_phi] and, when
P0 is given, an offset δ [3n] of the whole initial state (position error, velocity, integrator).
P0 = None is the paper's Problem 1 (no initial-state player, δ ≡ 0).

Presets (docs/formulation.md §10):
* ``paper``: Q = I, R = I, no δ, no measurement filter — exactly the paper's Problem 1,
  degenerate or not (§9).
* ``robust`` (default): Q = I, R = r·diag(1/ū_j²) (Bryson's rule with the effort limits ū_j;
  ū_j = 1 where the robot gives none, so the paper's robot gets R = r·I), r = 10⁻⁴, P0 = I,
  on the consistent discretisation: scheme RK4 with φ held per step and quadrature "rk4" (the
  cost on the RK4 stages), whatever the problem's own scheme (docs/decisions.md, "A game
  consistent with the continuous loop"). The paper preset keeps the problem's scheme (AB4).
  The robust game keeps the problem's measurement filter (``filter_time``; docs/decisions.md,
  "A measurement filter").

``game_objective`` / ``game_gradient`` / ``dense_hessian`` are the plain JAX autodiff forms of
the game: the reference for the structured Newton step (tests, benchmark); ``value_and_slope``
is the merit of the maximiser's line search.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import numpy as np

from .._jax import jax, jnp
from ..objective import Weights, as_weight_matrix, objective

PRESETS = ("robust", "paper")
ROBUST_SCHEME = "rk4"  # scheme and quadrature of the robust game (docs/decisions.md)
ROBUST_R = 1e-4  # r of docs/formulation.md §10, in (rad or m)² per (N·m or N)² at ū = 1


def bryson_R(robot, r: float = ROBUST_R) -> np.ndarray:
    """R_jj = r / ū_j² (Bryson's rule), ū_j the effort limit of joint j (1 where none is given)."""
    limits = robot.effort_limits
    u_bar = np.ones(robot.n) if limits is None else np.array(
        [1.0 if (lim is None or not np.isfinite(lim)) else float(lim) for lim in limits])
    return np.diag(r / u_bar ** 2)


@dataclasses.dataclass(frozen=True, eq=False)
class Game:
    """The problem's game: weights Q, R (in ``problem.weights``) and the initial-state weight P0.

    Attributes:
        problem: robot, task, faults, horizon, weights, initial gains.
        P0: [3n, 3n] symmetric positive definite, or None (no initial-state player).
        preset: the preset's name, or "custom".
    """

    problem: object
    P0: np.ndarray | None = None
    preset: str = "custom"

    def __post_init__(self):
        if self.P0 is not None:
            n_x = self.problem.loop.n_x
            P0 = as_weight_matrix("P0", self.P0, n_x)
            if np.linalg.eigvalsh(P0).min() <= 0.0:
                raise ValueError(f"P0 must be positive definite, got eigenvalues "
                                 f"{np.linalg.eigvalsh(P0).tolist()}")
            P0.setflags(write=False)
            object.__setattr__(self, "P0", P0)

    @classmethod
    def from_preset(cls, problem, preset: str = "robust") -> "Game":
        """``paper`` or ``robust`` applied to a problem (its own Q, R are replaced)."""
        n = problem.n
        if preset == "paper":
            return cls(problem.replace(weights=Weights.identity(n), filter_time=0.0), None, "paper")
        if preset == "robust":
            weights = Weights(np.eye(n), bryson_R(problem.robot))
            # The consistent game: one-step RK4 with φ held per step and the cost on the RK4
            # stages, 4th order for every fault the maximiser may choose (docs/decisions.md).
            return cls(problem.replace(weights=weights, scheme_name=ROBUST_SCHEME,
                                       quadrature=ROBUST_SCHEME),
                       np.eye(problem.loop.n_x), "robust")
        raise ValueError(f"preset must be one of {PRESETS}, got {preset!r}")

    @property
    def with_delta(self) -> bool:
        return self.P0 is not None

    @property
    def P0_array(self) -> np.ndarray:
        """P0, or zeros when there is no initial-state player."""
        return np.zeros((self.problem.loop.n_x,) * 2) if self.P0 is None else self.P0

    def zero_point(self, k=None):
        """(k, δ = 0, φ = 0) as JAX arrays; k defaults to the problem's initial gains."""
        p = self.problem
        k = p.k0 if k is None else k
        return (jnp.asarray(k, dtype=jnp.float64), jnp.zeros(p.loop.n_x),
                jnp.zeros((p.horizon.N, p.loop.n_phi)))


@partial(jax.jit, static_argnums=1)
def game_objective(scheme, weights, x_bar0, P0, k, delta, phi, mu):
    """J(k, φ, δ; μ) above (scalar). Args: x_bar0, delta [3n]; P0 [3n, 3n]; k [3n]; phi [N, n_phi]."""
    return objective(scheme, weights, x_bar0 + delta, k, phi, mu) - mu * delta @ (P0 @ delta)


@partial(jax.jit, static_argnums=1)
def game_gradient(scheme, weights, x_bar0, P0, k, delta, phi, mu):
    """(J, ∇_k J, ∇_δ J, ∇_φ J) by reverse-mode autodiff."""
    J, grads = jax.value_and_grad(game_objective, argnums=(4, 5, 6))(
        scheme, weights, x_bar0, P0, k, delta, phi, mu)
    return (J, *grads)


@partial(jax.jit, static_argnums=(1, 2))
def value_and_slope(scheme, weights, with_delta, x_bar0, P0, k, delta, phi, mu, d_delta, d_phi):
    """J and its slope along (0, d_δ, d_φ) (the maximiser's line-search merit).

    Forward mode, one direction: the slope is all the line search needs, and a JVP through the
    rollout costs about a quarter of the reverse-mode gradient (no tape; bench/bench_sweep.py).
    """
    d_delta = d_delta if with_delta else jnp.zeros_like(delta)

    def along(alpha):
        return game_objective(scheme, weights, x_bar0, P0, k, delta + alpha * d_delta,
                              phi + alpha * d_phi, mu)

    return jax.jvp(along, (jnp.zeros(()),), (jnp.ones(()),))


def flatten(k, delta, phi, with_delta: bool):
    """w = [k; δ; vec φ] (δ left out without an initial-state player)."""
    parts = [k, delta, phi.reshape(-1)] if with_delta else [k, phi.reshape(-1)]
    return jnp.concatenate(parts)


def unflatten(w, n_k: int, n_x: int, shape_phi, with_delta: bool):
    k = w[:n_k]
    delta = w[n_k:n_k + n_x] if with_delta else jnp.zeros(n_x)
    phi = w[n_k + (n_x if with_delta else 0):].reshape(shape_phi)
    return k, delta, phi


@partial(jax.jit, static_argnums=(1, 8))
def dense_hessian(scheme, weights, x_bar0, P0, k, delta, phi, mu, with_delta: bool):
    """The full Hessian of J over w = [k; δ; vec φ] by ``jax.hessian`` (small N only: O(N²) memory)."""
    n_k, n_x = k.shape[0], delta.shape[0]

    def J(w):
        kk, dd, pp = unflatten(w, n_k, n_x, phi.shape, with_delta)
        return game_objective(scheme, weights, x_bar0, P0, kk, dd, pp, mu)

    w = flatten(k, delta, phi, with_delta)
    return jax.grad(J)(w), jax.hessian(J)(w)


def dense_newton_step(scheme, weights, x_bar0, P0, k, delta, phi, mu, with_delta: bool):
    """The Newton direction of the saddle system (49) by a dense symmetric indefinite solve.

    Returns (d_k, d_δ, d_φ) — the reference for :func:`.riccati.newton_step`.
    """
    import scipy.linalg

    g, H = dense_hessian(scheme, weights, x_bar0, P0, k, delta, phi, mu, with_delta)
    d = scipy.linalg.solve(np.asarray(H), -np.asarray(g), assume_a="sym")  # LDLᵀ (Bunch–Kaufman)
    d_k, d_delta, d_phi = unflatten(jnp.asarray(d), k.shape[0], delta.shape[0], phi.shape, with_delta)
    return np.asarray(d_k), np.asarray(d_delta), np.asarray(d_phi)
