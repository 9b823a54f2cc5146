"""The closed loop of a manipulator, a PID law with gravity compensation and faulty sensors.

Eqs. (11)–(16). With x = [q̂; q̇; v] (q̂ = q − q_d, v the integrator state), gains
k = [K_P; K_D; K_I] (diagonals, [3n]) and faults φ = [φ_p; φ_v] ([s_p + s_v]):

    u   = −K_P (q̂ + F_p φ_p) − K_D (q̇ + F_v φ_v) − K_I v             (13), PID part
    τ_a = u + g(q)                                                    (11), applied torque
    M(q) q̈ + C(q, q̇) q̇ = u                                            (15)
    v̇   = q̂ + F_p φ_p                                                 (16)

The D term uses the *measured* velocity (docs/formulation.md §2). Gravity is compensated with the true
q, as (13)–(15) do: g cancels exactly and only M and C enter the loop. The calling convention is
``loop(x, k, phi) -> (ẋ, u)``, a pure function of JAX arrays (jit, vmap, autodiff, hyper-dual).

**Measurement filter** (beyond the paper; docs/decisions.md, "A measurement filter"). With a
filter time constant T_f > 0 the controller reads its sensors through a first-order low-pass,
as industrial PIDs do (Åström & Hägglund, "Advanced PID Control", 2006, §3.4), and the state
grows by the filter's outputs m = [m_p; m_v] ([2n]):

    ṁ_p = (q̂ + F_p φ_p − m_p)/T_f,   ṁ_v = (q̇ + F_v φ_v − m_v)/T_f,
    u   = −K_P m_p − K_D m_v − K_I v,   v̇ = m_p,                 x = [q̂; q̇; v; m_p; m_v].

A fault then has no direct feed-through to the torque. T_f = 0 is the paper's loop exactly.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._jax import jnp
from ..robots.base import Robot
from .faults import FaultModel
from .spd_solve import spd_solve


@dataclasses.dataclass(frozen=True, eq=False)
class ClosedLoop:
    """Robot + set-point + fault model: the right-hand side f(x, k, φ) of (15)–(16).

    Attributes:
        robot: the manipulator (n joints).
        q_d: [n] desired constant joint position (rad / m).
        faults: where the fault channels enter the readings.
        filter_time: T_f (s) of the measurement filter; 0 (default) = none, the paper's loop.
    """

    robot: Robot
    q_d: np.ndarray
    faults: FaultModel
    filter_time: float = 0.0

    # Equal by value, so that identical problems share compiled code (jit static arguments).
    def _key(self):
        return (self.robot, np.asarray(self.q_d).tobytes(), self.faults, self.filter_time)

    def __eq__(self, other):
        return type(other) is type(self) and self._key() == other._key()

    def __hash__(self):
        return hash(self._key())

    def __post_init__(self):
        q_d = np.asarray(self.q_d, dtype=np.float64).reshape(-1)
        if q_d.shape != (self.robot.n,):
            raise ValueError(f"qd must have {self.robot.n} entries (one per joint), got {q_d.shape}")
        if not np.all(np.isfinite(q_d)):
            raise ValueError(f"qd must be finite, got {q_d.tolist()}")
        if self.faults.n != self.robot.n:
            raise ValueError(f"F_p and F_v must have {self.robot.n} rows, got {self.faults.n}")
        T_f = self.filter_time
        if isinstance(T_f, bool) or not isinstance(T_f, (int, float, np.floating)) \
                or not np.isfinite(T_f) or T_f < 0:
            raise ValueError(f"filter_time must be a finite number of seconds >= 0 (0 = no "
                             f"filter), got {T_f!r}")
        q_d.setflags(write=False)
        object.__setattr__(self, "q_d", q_d)
        object.__setattr__(self, "filter_time", float(T_f))

    # Sizes ---------------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Joints."""
        return self.robot.n

    @property
    def filtered(self) -> bool:
        """Whether the controller reads its sensors through the measurement filter."""
        return self.filter_time > 0.0

    @property
    def n_x(self) -> int:
        """State dimension: 3n, x = [q̂; q̇; v]; 5n with the filter, x = [q̂; q̇; v; m_p; m_v]."""
        return (5 if self.filtered else 3) * self.robot.n

    @property
    def n_k(self) -> int:
        """Gain dimension, 3n."""
        return 3 * self.robot.n

    @property
    def n_phi(self) -> int:
        """Fault channels, s_p + s_v."""
        return self.faults.n_phi

    # State helpers -------------------------------------------------------------------------
    def split_state(self, x):
        """x [n_x] -> (q̂, q̇, v), each [n] (the filter's outputs are ``filter_state``)."""
        n = self.n
        return x[:n], x[n:2 * n], x[2 * n:3 * n]

    def filter_state(self, x):
        """x [5n] -> (m_p, m_v), each [n]: the filtered readings."""
        n = self.n
        return x[3 * n:4 * n], x[4 * n:5 * n]

    def initial_state(self, q0, dq0=None, v0=None) -> np.ndarray:
        """x0 = [q0 − q_d; q̇0; v0] (q̇0 = v0 = 0 unless given), [3n]; with the filter, its
        outputs start at the fault-free readings, m_p = q0 − q_d and m_v = q̇0 ([5n])."""
        n = self.n
        q0 = np.asarray(q0, dtype=np.float64).reshape(-1)
        dq0 = np.zeros(n) if dq0 is None else np.asarray(dq0, dtype=np.float64).reshape(-1)
        v0 = np.zeros(n) if v0 is None else np.asarray(v0, dtype=np.float64).reshape(-1)
        parts = [q0 - self.q_d, dq0, v0] + ([q0 - self.q_d, dq0] if self.filtered else [])
        return np.concatenate(parts)

    # The loop ------------------------------------------------------------------------------
    def readings(self, x, phi):
        """The sensors' readings of (q̂, q̇): [q̂ + F_p φ_p; q̇ + F_v φ_v], [2n]."""
        q_hat, dq, _ = self.split_state(x)
        dp, dv = self.faults.offsets(phi)
        return jnp.concatenate([q_hat + dp, dq + dv])

    def gain_inputs(self, x, phi):
        """e = [e_P; e_D; e_I], what K_P, K_D, K_I multiply in (13): [3n].

        e = [q̂ + F_p φ_p; q̇ + F_v φ_v; v], or [m_p; m_v; v] with the filter. Linear in (x, φ);
        the PID torque is u = −(e_P K_P + e_D K_D + e_I K_I) elementwise, and the integrator's
        input (16) is v̇ = e_P.
        """
        _, _, v = self.split_state(x)
        if self.filtered:
            m_p, m_v = self.filter_state(x)
            return jnp.concatenate([m_p, m_v, v])
        return jnp.concatenate([self.readings(x, phi), v])

    def controller_rates(self, x, phi):
        """The controller's own state rates: v̇ = e_P [n], and with the filter also
        ṁ = (readings − m)/T_f [2n]. Linear in (x, φ)."""
        n = self.n
        v_dot = self.gain_inputs(x, phi)[:n]
        if not self.filtered:
            return v_dot
        m = jnp.concatenate(self.filter_state(x))
        return jnp.concatenate([v_dot, (self.readings(x, phi) - m) / self.filter_time])

    def pid(self, x, k, phi):
        """PID torque u (without gravity compensation), eq. (13): [n]."""
        n = self.n
        p = k * self.gain_inputs(x, phi)
        return -(p[:n] + p[n:2 * n] + p[2 * n:])

    def __call__(self, x, k, phi):
        """f(x, k, φ) -> (ẋ [n_x], u [n]), eqs. (13)–(16) (and the filter's rates)."""
        q_hat, dq, _ = self.split_state(x)
        q = q_hat + jnp.asarray(self.q_d)
        u = self.pid(x, k, phi)
        ddq = spd_solve(self.robot.M(q), u - self.robot.Cqd(q, dq))
        return jnp.concatenate([dq, ddq, self.controller_rates(x, phi)]), u

    def rhs(self, x, k, phi):
        """ẋ only, [n_x]."""
        return self(x, k, phi)[0]

    def applied_torque(self, x, k, phi):
        """τ_a = u + g(q), the torque/force the actuators deliver, eq. (11): [n]."""
        q_hat, _, _ = self.split_state(x)
        return self.pid(x, k, phi) + self.robot.g(q_hat + jnp.asarray(self.q_d))
