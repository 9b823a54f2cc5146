"""The game's worst case replayed in the independent simulator (issue 6, item 2).

    replay(problem, k, delta, phi, interpolation="hold" | "linear", signal=None) -> Replay

The discrete response (AB4 or RK4 on the grid t_i = iτ, x_0 = x̄0 + δ, φ_i on [t_i, t_{i+1}))
is compared with the continuous one of :func:`~minmaxpid.evaluation.simulate_scenarios` from
the same x̄0 + δ, driven by φ(t) read from the samples: held (the discrete model's convention,
docs/formulation.md §3) or linearly interpolated; or by a given smooth ``signal(t)`` whose samples
φ_i = signal(t_i) drive the discrete model (the convergence tests).

What to expect (docs/validation.md):

* a smooth fault (flat at t = 0, where AB4's RK4 start-up holds φ over a step): the states agree
  to 4th order in N; the costs to the order of the quadrature — 1st for the left-rectangle
  sum (55), 4th with ``quadrature = "ab4"``;
* a held fault with jumps (any sequence, read as held): the RK4 scheme agrees to 4th order (a
  one-step method restarted every step, φ constant inside it), and with ``quadrature = "rk4"``
  (the robust preset's game) so does J; AB4 does not — its steps
  extrapolate f across the jumps, which is first order, and the error after a jump of size Δφ
  is O(Δφ).  The game's worst case φ* is such a sequence (it uses the start-up steps and the
  grid's Nyquist frequency), so its replay measures how much of J* is the discretisation's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from .._jax import jnp
from ..discretize.simulate import simulate
from ..evaluation.faults import Fault, Samples, Scenario
from ..evaluation.simulator import Response, SimulatorOptions, simulate_scenarios
from ..objective import objective

__all__ = ["Replay", "held_faults", "replay"]

INTERPOLATIONS = ("hold", "linear")


@dataclasses.dataclass(frozen=True)
class _Signal(Fault):
    """Channel ``channel`` of a vector signal fn(t) -> [..., n_phi] (smooth: no breakpoints)."""

    fn: Callable | None = None
    kind = "signal"

    def signal(self, t):
        return np.asarray(self.fn(np.asarray(t, dtype=np.float64)))[..., self.channel]


@dataclasses.dataclass(frozen=True, eq=False)
class Replay:
    """Discrete against continuous response of one (k, δ, φ).

    Attributes:
        t: [N+1] grid (s).  x_discrete, x_continuous: [N+1, 3n] states on the grid.
        error: [N+1] max_j |x_continuous − x_discrete| at each t_i.
        state_error: max of ``error``; state_error_t: where (s).  final_error: error at t_f.
        z2_discrete: τΣ‖z_i‖² (the objective's quadrature, φ-free part) — z2_continuous: ∫‖z‖².
        phi2_discrete: τΣ‖φ_i‖²; phi2_continuous: ∫‖φ‖².  delta2: δᵀP0δ.
        J_discrete, J_continuous: z2 − μ(phi2 + delta2).  mu.  interpolation: "hold",
        "linear" or "signal".  status, reason: the simulator's.  response: the continuous
        :class:`~minmaxpid.evaluation.simulator.Response` (for figures; not serialised).
    """

    t: np.ndarray
    x_discrete: np.ndarray
    x_continuous: np.ndarray
    error: np.ndarray
    state_error: float
    state_error_t: float
    final_error: float
    z2_discrete: float
    z2_continuous: float
    phi2_discrete: float
    phi2_continuous: float
    delta2: float
    J_discrete: float
    J_continuous: float
    mu: float
    interpolation: str
    status: str
    reason: str
    response: Response | None = dataclasses.field(default=None, repr=False)

    @property
    def z2_gap(self) -> float:
        """(z2_discrete − z2_continuous) / z2_continuous."""
        return (self.z2_discrete - self.z2_continuous) / self.z2_continuous

    def summary(self) -> dict:
        """JSON-ready scalars."""
        keys = ("state_error", "state_error_t", "final_error", "z2_discrete", "z2_continuous",
                "phi2_discrete", "phi2_continuous", "delta2", "J_discrete", "J_continuous",
                "mu", "interpolation", "status", "reason")
        out = {key: getattr(self, key) for key in keys}
        out["z2_gap"] = self.z2_gap
        out["J_gap"] = self.J_discrete - self.J_continuous
        out["J_gap_relative"] = self.J_gap_relative
        out["state_scale"] = self.state_scale
        out["state_error_relative"] = self.state_error_relative
        return out

    @property
    def J_gap_relative(self) -> float:
        """|J_discrete − J_continuous| / |J_continuous| (the issue's "J within 0.5 %")."""
        return abs(self.J_discrete - self.J_continuous) / abs(self.J_continuous)

    @property
    def state_scale(self) -> float:
        """The state's scale: max over the grid and the components of |x_discrete|."""
        return float(np.abs(self.x_discrete).max())

    @property
    def state_error_relative(self) -> float:
        """``state_error`` / ``state_scale`` (the issue's "below 1e-3 of the state's scale")."""
        return self.state_error / self.state_scale


def _samples(channel: int, t, values, interpolation: str) -> Samples:
    """One channel as samples; held runs of equal values are merged (the same signal, but the
    integrator restarts only where it jumps)."""
    if interpolation == "hold":
        keep = np.concatenate([[True], values[1:] != values[:-1]])
        t, values = t[keep], values[keep]
    return Samples(channel, t=t, values=values, interpolation=interpolation, source="worst case")


def held_faults(t, phi, interpolation: str = "hold") -> tuple:
    """The fault samples φ [N, n_phi] at t [N] as one Samples fault per nonzero channel."""
    return tuple(_samples(c, t, phi[:, c], interpolation)
                 for c in range(phi.shape[1]) if np.any(phi[:, c]))


def replay(problem, k, delta=None, phi=None, *, mu: float = 0.0, P0=None,
           interpolation: str = "hold", signal: Callable | None = None,
           options: SimulatorOptions | None = None) -> Replay:
    """Simulate (k, δ, φ) on the problem's grid and in the independent simulator; compare.

    Args:
        problem: robot, task, fault model, horizon (N, t_f), scheme and weights (Q, R of the
            game: they define z).  k: [3n] gains.  delta: [n_x] offset of x̄0 (default 0).
        phi: [N, n_phi] fault samples (ignored when ``signal`` is given).
        mu: the game's μ (for J).  P0: [n_x, n_x] (for δᵀP0δ; default I when δ ≠ 0).
        interpolation: how the continuous φ(t) is read from the samples.
        signal: a smooth fault fn(t [T]) -> [T, n_phi]; then φ_i = fn(t_i).
        options: simulator settings (default rtol 1e-10).
    Returns:
        :class:`Replay`.
    """
    h, loop = problem.horizon, problem.loop
    N, n_x, n_phi = h.N, loop.n_x, loop.n_phi
    k = np.asarray(k, dtype=np.float64).reshape(-1)
    if k.shape != (loop.n_k,):
        raise ValueError(f"k must have {loop.n_k} gains, got shape {k.shape}")
    delta = np.zeros(n_x) if delta is None else np.asarray(delta, dtype=np.float64).reshape(-1)
    if delta.shape != (n_x,) or not np.all(np.isfinite(delta)):
        raise ValueError(f"delta must be {n_x} finite numbers, got {delta.tolist()}")
    t = np.arange(N + 1) * h.tau
    if signal is not None:
        phi = np.asarray(signal(t[:N]), dtype=np.float64).reshape(N, n_phi)
        faults = tuple(_Signal(c, fn=signal) for c in range(n_phi))
        interpolation = "signal"
    else:
        if interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, got "
                             f"{interpolation!r}")
        phi = np.asarray(phi, dtype=np.float64)
        if phi.shape != (N, n_phi) or not np.all(np.isfinite(phi)):
            raise ValueError(f"phi must be finite with shape ({N}, {n_phi}) (the problem's "
                             f"N and fault channels), got {phi.shape}")
        faults = held_faults(t[:N], phi, interpolation)
    P0 = np.eye(n_x) if P0 is None else np.asarray(P0, dtype=np.float64)
    delta2 = float(delta @ (P0 @ delta))
    x0 = problem.x0 + delta

    traj = simulate(problem.scheme, x0, k, phi)
    z2_d = float(objective(problem.scheme, problem.weights, jnp.asarray(x0), jnp.asarray(k),
                           jnp.asarray(phi), 0.0))
    phi2_d = h.tau * float(np.sum(phi ** 2))
    resp = simulate_scenarios(problem, k, [Scenario("worst case replayed", "worst case", faults)],
                              x0=x0, options=options)[0]
    if resp.bounded:
        x_c = np.array([resp.state_at(s) for s in t])
        error = np.abs(x_c - traj.x).max(axis=1)
        z2_c, phi2_c = float(resp.energy["z"]), float(np.sum(resp.energy["phi"]))
    else:
        x_c = np.full_like(traj.x, np.nan)
        error = np.full(N + 1, np.nan)
        z2_c = phi2_c = float("nan")
    i = int(np.nanargmax(error)) if np.any(np.isfinite(error)) else 0
    return Replay(t=t, x_discrete=traj.x, x_continuous=x_c, error=error,
                  state_error=float(error[i]), state_error_t=float(t[i]),
                  final_error=float(error[-1]), z2_discrete=z2_d, z2_continuous=z2_c,
                  phi2_discrete=phi2_d, phi2_continuous=phi2_c, delta2=delta2,
                  J_discrete=z2_d - mu * (phi2_d + delta2),
                  J_continuous=z2_c - mu * (phi2_c + delta2), mu=float(mu),
                  interpolation=interpolation, status=resp.status, reason=resp.reason,
                  response=resp)
