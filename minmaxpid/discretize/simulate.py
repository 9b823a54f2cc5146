"""Roll a discretisation out over the horizon: ŝ_0 … ŝ_N, and the discrete trajectory.

φ is piecewise constant: φ_i acts on [t_i, t_{i+1}), i = 0 … N−1, t_i = iτ (docs/formulation.md §3).
Every scheme offers ``initial``, ``startup_step`` (stages < ``n_startup``), ``step`` and
``state`` (see :mod:`.ab4`, :mod:`.rk4`); ``rollout`` is the one loop over stages.
"""

from __future__ import annotations

import dataclasses
import numpy as np

from .._jax import jax, jnp


def _check_phi(scheme, phi) -> None:
    if phi.ndim != 2 or phi.shape[1] != scheme.loop.n_phi:
        raise ValueError(f"phi must have shape [N, {scheme.loop.n_phi}], got {phi.shape}")
    if phi.shape[0] <= scheme.n_startup:
        raise ValueError(f"N must exceed {scheme.n_startup} (start-up steps of {scheme.name}), "
                         f"got N = {phi.shape[0]}")


@jax.jit
def rollout(scheme, x0, k, phi):
    """Extended states ŝ_0 … ŝ_N under gains k and faults φ.

    Args:
        scheme: an ``AB4`` or ``RK4`` step map (a pytree: τ traced, the loop static).
        x0: [3n] initial state.  k: [3n] gains.  phi: [N, n_phi] faults.
    Returns:
        [N+1, n_s] extended states.
    """
    _check_phi(scheme, phi)
    s0 = scheme.initial(x0)

    def scan_with(step):
        def body(s, phi_i):
            s_next = step(s, k, phi_i)
            return s_next, s_next
        return body

    # Two scans (start-up, then the main scheme) keep the compiled program small.
    m = scheme.n_startup
    s, head = jax.lax.scan(scan_with(scheme.startup_step), s0, phi[:m])
    _, tail = jax.lax.scan(scan_with(scheme.step), s, phi[m:])
    return jnp.concatenate([s0[None], head, tail])


@jax.jit
def _signals(scheme, x0, k, phi):
    s = rollout(scheme, x0, k, phi)
    x = scheme.state(s)
    # u and τ_a at t_N use the last fault value (φ held, left limit of the last interval).
    phi_ext = jnp.concatenate([phi, phi[-1:]])
    u = jax.vmap(scheme.loop.pid, in_axes=(0, None, 0))(x, k, phi_ext)
    tau_a = jax.vmap(scheme.loop.applied_torque, in_axes=(0, None, 0))(x, k, phi_ext)
    return x, u, tau_a


@dataclasses.dataclass(frozen=True, eq=False)
class Trajectory:
    """A discrete closed-loop response on t_0 … t_N (all NumPy, float64).

    Attributes:
        t: [N+1] s.   x: [N+1, 3n] states [q̂; q̇; v].   u: [N+1, n] PID torque (13).
        tau: [N+1, n] applied torque u + g(q) (11).   phi: [N, n_phi] faults.
        q_d: [n] set-point.   scheme: name of the discretisation.
        k: [3n] the gains it was simulated with (None when not known).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    tau: np.ndarray
    phi: np.ndarray
    q_d: np.ndarray
    scheme: str
    k: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.q_d.shape[0]

    @property
    def q_hat(self) -> np.ndarray:
        """Position error q − q_d, [N+1, n]."""
        return self.x[:, : self.n]

    @property
    def q(self) -> np.ndarray:
        """Joint positions, [N+1, n]."""
        return self.q_hat + self.q_d

    @property
    def dq(self) -> np.ndarray:
        """Joint velocities, [N+1, n]."""
        return self.x[:, self.n: 2 * self.n]

    @property
    def v(self) -> np.ndarray:
        """Integrator states, [N+1, n]."""
        return self.x[:, 2 * self.n: 3 * self.n]


def simulate(scheme, x0, k, phi=None, n_steps: int | None = None) -> Trajectory:
    """Simulate the discrete closed loop; φ = 0 when ``phi`` is None (then give ``n_steps``).

    Args:
        scheme: ``AB4`` or ``RK4``.  x0: [3n].  k: [3n].  phi: [N, n_phi] or None.
    Returns:
        A :class:`Trajectory`.
    """
    if phi is None:
        if n_steps is None:
            raise ValueError("simulate needs phi or n_steps")
        phi = np.zeros((n_steps, scheme.loop.n_phi))
    phi = jnp.asarray(phi, dtype=jnp.float64)
    x, u, tau_a = _signals(scheme, jnp.asarray(x0, dtype=jnp.float64),
                           jnp.asarray(k, dtype=jnp.float64), phi)
    n_steps = phi.shape[0]
    t = np.arange(n_steps + 1) * scheme.tau
    return Trajectory(t=t, x=np.asarray(x), u=np.asarray(u), tau=np.asarray(tau_a),
                      phi=np.asarray(phi), q_d=np.asarray(scheme.loop.q_d), scheme=scheme.name,
                      k=np.asarray(k, dtype=np.float64))
