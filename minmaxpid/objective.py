"""The objective of the game, eqs. (55)–(56) as docs/formulation.md §4 states it.

    J(k, φ; μ) = τ Σ_{i=0}^{N−1} F_i,      F_i = q̂_iᵀ Q q̂_i + u_iᵀ R u_i − μ ‖φ_i‖²
    u_i = −K_P (q̂_i + F_p φ_{p,i}) − K_D (q̇_i + F_v φ_{v,i}) − K_I v_i      (PID part, eq. 13)

x_i are the discrete states of the scheme (AB4 by default), so J is a function of the initial
state, the gains and the N fault values. The left-rectangle sum is the paper's (55). The paper's
weights are Q = R = I; Q and R are options (docs/formulation.md §4, §10). Units: J in
(rad² or m²)·s + (N·m or N)²·s; μ makes μ‖φ‖² the same unit.

The scheme's ``quadrature`` = "ab4" replaces the left sum of the state part S_i = q̂ᵀQq̂ + uᵀRu
by a 4th-order rule with fixed weights w_i (:func:`~.discretize.ab4.quadrature_weights`):

    J = τ Σ_{i<N} (w_i S_i − μ ‖φ_i‖²)

The fault term stays the left sum: it is the exact L2 norm of the held (piecewise-constant) φ,
and a negative weight (w_{N−2} = −1/6) would make the maximiser's problem non-concave.

With the RK4 scheme and ``quadrature`` = "rk4" each step's share of ∫S dt is integrated by the
step's own RK4 stages, φ_i held (:func:`~.discretize.rk4.rk4_step_and_cost`):

    J = Σ_{i<N} (c_i(x_i, k, φ_i) − τ μ ‖φ_i‖²),   c_i = τ/6 (S(X1) + 2S(X2) + 2S(X3) + S(X4))

— for faults held per step, a 4th-order discretisation of ∫‖z‖² dt − μ‖φ‖²_L2 (the robust
preset's consistent game, docs/decisions.md).
"""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import Any

import numpy as np

from ._jax import jax, jnp
from .discretize.ab4 import quadrature_weights
from .discretize.simulate import rollout


def as_weight_matrix(name: str, spec: Any, n: int) -> np.ndarray:
    """A number w means w·I, a list of n numbers a diagonal, an n×n list a matrix.

    The result must be finite, symmetric and positive semi-definite (ValueError naming ``name``).
    """
    if isinstance(spec, bool):
        raise TypeError(f"{name} must be a number, a diagonal or a matrix, got {spec!r}")
    try:
        arr = np.array(spec, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a number, a diagonal or a matrix, got {spec!r}") from None
    if arr.ndim == 0:
        arr = float(arr) * np.eye(n)
    elif arr.ndim == 1 and arr.shape[0] == n:
        arr = np.diag(arr)
    if arr.shape != (n, n):
        raise ValueError(f"{name} must be a number, {n} diagonal entries or a {n}×{n} matrix, "
                         f"got shape {np.shape(spec)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    if not np.allclose(arr, arr.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(arr).max())):
        raise ValueError(f"{name} must be symmetric, got {arr.tolist()}")
    if np.linalg.eigvalsh(arr).min() < -1e-12 * max(1.0, np.abs(arr).max()):
        raise ValueError(f"{name} must be positive semi-definite, got {arr.tolist()}")
    return arr


@dataclasses.dataclass(frozen=True, eq=False)
class Weights:
    """Weights of the performance output z = (Q^½ q̂, R^½ u): Q, R [n, n], symmetric PSD."""

    Q: np.ndarray
    R: np.ndarray

    # Equal by value, so that identical problems share compiled code (jit static arguments).
    def _key(self):
        return (self.Q.tobytes(), self.R.tobytes(), self.Q.shape)

    def __eq__(self, other):
        return type(other) is type(self) and self._key() == other._key()

    def __hash__(self):
        return hash(self._key())

    def __post_init__(self):
        Q = np.asarray(self.Q, dtype=np.float64)
        n = Q.shape[0] if Q.ndim == 2 else None
        if n is None:
            raise ValueError(f"Q must be an n×n matrix, got shape {Q.shape}")
        Q = as_weight_matrix("Q", Q, n)
        R = as_weight_matrix("R", self.R, n)
        Q.setflags(write=False)
        R.setflags(write=False)
        object.__setattr__(self, "Q", Q)
        object.__setattr__(self, "R", R)

    @classmethod
    def identity(cls, n: int) -> "Weights":
        """The paper's weights, Q = R = I."""
        return cls(np.eye(n), np.eye(n))

    @classmethod
    def from_spec(cls, n: int, Q: Any = 1.0, R: Any = 1.0) -> "Weights":
        return cls(as_weight_matrix("Q", Q, n), as_weight_matrix("R", R, n))


def state_cost(loop, weights: Weights, x, k, phi):
    """S_i = q̂ᵀQq̂ + uᵀRu, the state part of F_i (56) (scalar, without the factor τ).

    Args: x [3n], k [3n], phi [n_phi] (φ enters through u, eq. 13).
    """
    return state_cost_of(weights, x[: loop.n], loop.pid(x, k, phi))


def state_cost_of(weights: Weights, q_hat, u):
    """S = q̂ᵀQq̂ + uᵀRu from the tracking error q̂ [n] and the PID torque u [n] (scalar)."""
    Q = jnp.asarray(weights.Q)
    R = jnp.asarray(weights.R)
    return q_hat @ (Q @ q_hat) + u @ (R @ u)


def stage_cost(loop, weights: Weights, x, k, phi, mu):
    """F_i of eq. (56) with weights: q̂ᵀQq̂ + uᵀRu − μ‖φ‖² (scalar, without the factor τ).

    Args: x [3n], k [3n], phi [n_phi], mu scalar.
    """
    return state_cost(loop, weights, x, k, phi) - mu * (phi @ phi)


def rk4_stage_cost(scheme, weights: Weights, x, k, phi):
    """c_i = ∫_{t_i}^{t_i+τ} S dt by the RK4 stages of the step from x [3n], φ [n_phi] held
    (scalar, the factor τ included). Scheme: ``RK4`` (any quadrature field)."""
    _, c = scheme.step_and_cost(x, k, phi, partial(state_cost, scheme.loop, weights))
    return c


@partial(jax.jit, static_argnums=1)
def objective(scheme, weights: Weights, x0, k, phi, mu):
    """J(k, φ; μ) = τ Σ_{i<N} F_i, eq. (55), on the scheme's discrete trajectory.

    With ``scheme.quadrature == "ab4"``: J = τ Σ_{i<N} (w_i S_i − μ‖φ_i‖²) (module docstring).

    Args:
        scheme: ``AB4``/``RK4`` step map.  weights: Q, R (static).
        x0: [3n] initial state.  k: [3n] gains.  phi: [N, n_phi] faults.  mu: L2-gain weight.
    Returns:
        Scalar J.
    """
    s = rollout(scheme, x0, k, phi)
    x = scheme.state(s[:-1])
    if scheme.quadrature == "rectangle":  # the paper's (55), kept operation for operation
        F = jax.vmap(stage_cost, in_axes=(None, None, 0, None, 0, None))(
            scheme.loop, weights, x, k, phi, mu)
        return scheme.tau * jnp.sum(F)
    if scheme.quadrature == "rk4":
        c = jax.vmap(rk4_stage_cost, in_axes=(None, None, 0, None, 0))(scheme, weights, x, k, phi)
        return jnp.sum(c) - scheme.tau * mu * jnp.sum(phi * phi)
    S = jax.vmap(state_cost, in_axes=(None, None, 0, None, 0))(scheme.loop, weights, x, k, phi)
    w = jnp.asarray(quadrature_weights(phi.shape[0], scheme.quadrature))
    return scheme.tau * jnp.sum(w * S - mu * jnp.sum(phi * phi, axis=1))


@partial(jax.jit, static_argnums=1)
def objective_and_gradient(scheme, weights: Weights, x0, k, phi, mu):
    """(J, ∇_k J [3n], ∇_φ J [N, n_phi]) by JAX reverse-mode autodiff — the reference gradient."""
    J, (g_k, g_phi) = jax.value_and_grad(objective, argnums=(3, 4))(scheme, weights, x0, k, phi, mu)
    return J, g_k, g_phi
