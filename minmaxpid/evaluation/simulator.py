"""The independent simulator: the continuous-time faulty closed loop (15)–(16), by SciPy.

For each of B systems (gains k_b, initial state x0_b, scenario b), with q = q̂ + q_d and the
faulty readings q̄ = q + F_p φ_p, q̄̇ = q̇ + F_v φ_v (eqs. 7–8, φ from :mod:`.bank`):

    u   = −K_P (q̄ − q_d) − K_D q̄̇ − K_I v                       (13), the PID part
    τ_a = u + g(q)            (gravity compensated with the true q, as in (11)–(15); or g(q̄)
                               with ``gravity="measured"``, a controller that only sees q̄)
    M(q) q̈ = τ_a − C(q, q̇) q̇ − g(q)                            (1), the robot
    v̇   = q̄ − q_d                                               (16)

With the measurement filter (T_f > 0, the problem's ``filter_time``) the PID reads filtered
readings m_p, m_v instead, ṁ_p = (q̄ − q_d − m_p)/T_f, ṁ_v = (q̄̇ − m_v)/T_f:
u = −K_P m_p − K_D m_v − K_I v, v̇ = m_p, and "measured" gravity uses g(m_p + q_d).

integrated by ``solve_ivp`` (DOP853, rtol ≤ 1e-10, dense output), restarted at every fault
breakpoint. Along with x the integrator carries the energies ∫q̂_j², ∫u_j², ∫φ_c², ∫‖z‖²
and ∫‖z − z⁰‖² dt (z = (Q^½ q̂, R^½ u); z⁰ from a fault-free twin of the system with the same
gains, integrated in the same ODE), so L2 norms are exact to the integrator's tolerance, not a quadrature of
samples. This code shares nothing with the discrete model or the optimiser: the robot's M, C q̇
and g are its only inputs (evaluated by one jitted call per right-hand side for the whole batch).

The B systems are integrated as one ODE (one step size for all); the tolerances are divided by
√B, so that each system's share of solve_ivp's RMS error norm stays within rtol/atol. A system
whose state leaves ‖x‖∞ ≤ ``bound`` is frozen there and reported "unbounded"; a batch that
fails is split and retried, so a failure is pinned on one system with the integrator's message.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from scipy.integrate import solve_ivp

from .._jax import jax, jnp
from .bank import FaultBank, Segment
from .faults import Scenario

__all__ = ["Response", "SimulatorOptions", "simulate_scenarios"]


@dataclasses.dataclass(frozen=True)
class SimulatorOptions:
    """Integrator settings (keyword-only use).

    Attributes:
        rtol, atol: per-system tolerances of DOP853 (rtol ≤ 1e-10 by default).
        resolution: spacing (s) of the output samples (breakpoints are added, both sides).
        gravity: "true" — τ_a = u + g(q), the paper's model; "measured" — u + g(q̄).
        bound: a state with ‖x‖∞ above ``bound``·max(1, ‖x0‖∞) counts as unbounded.
    """

    rtol: float = 1e-10
    atol: float = 1e-12
    resolution: float = 1e-3
    gravity: str = "true"
    bound: float = 1e3

    def __post_init__(self):
        for name in ("rtol", "atol", "resolution", "bound"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (v > 0) \
                    or not math.isfinite(v):
                raise ValueError(f"{name} must be a finite positive number, got {v!r}")
        if self.rtol > 1e-6:
            raise ValueError(f"rtol must be at most 1e-6 (the simulator is a reference), "
                             f"got {self.rtol!r}")
        if self.gravity not in ("true", "measured"):
            raise ValueError(f"gravity must be 'true' or 'measured', got {self.gravity!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class Response:
    """One system's continuous response, sampled (all NumPy, float64).

    Attributes:
        t: [T] s (non-decreasing; a breakpoint appears twice, left and right limit).
        x: [T, n_x] states [q̂; q̇; v] (and [m_p; m_v] with the filter).  u: [T, n] PID torque.  tau: [T, n] applied torque.
        phi: [T, n_phi] fault signals.   q_d: [n].
        energy: {"q_hat": [n] ∫q̂_j² (rad² s or m² s), "u": [n] ∫u_j², "phi": [n_phi] ∫φ_c²,
            "z": ∫‖z‖², "dz": ∫‖z − z⁰‖²} over [0, t_end], z = (Q^½ q̂, R^½ u) and z⁰ the
            response of the same gains without the fault (integrated alongside).
        status: "ok", "unbounded" (left the bound at t_end) or "failed" (integrator failure).
        reason: why, for a status other than "ok".   t_end: s.   scenario: what was simulated.
        n_rhs: right-hand-side evaluations of the batch it was integrated in.
        q_hat_ref: [T, n] q̂ of the fault-free twin (same gains and x0, φ = 0) at the same
            times: q̂ − q̂_ref is what the fault did.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    tau: np.ndarray
    phi: np.ndarray
    q_d: np.ndarray
    energy: dict
    status: str
    reason: str
    t_end: float
    scenario: Scenario
    n_rhs: int
    q_hat_ref: np.ndarray | None = None
    _dense: tuple = dataclasses.field(default=(), repr=False)

    @property
    def n(self) -> int:
        return self.q_d.shape[0]

    @property
    def q_hat(self) -> np.ndarray:
        return self.x[:, : self.n]

    @property
    def bounded(self) -> bool:
        return self.status == "ok"

    def state_at(self, t: float) -> np.ndarray:
        """x(t) [n_x] from the integrator's dense output (DOP853's 7th-order interpolant)."""
        for t_a, t_b, sol, b, width in self._dense:
            if t_a <= t <= t_b:
                return sol(t).reshape(-1, width)[b, : self.x.shape[1]]
        raise ValueError(f"t = {t} is outside the simulated interval [0, {self.t_end}]")

    def q_hat_at(self, t: float) -> np.ndarray:
        """q̂(t) [n] from the dense output."""
        return self.state_at(t)[: self.n]


@lru_cache(maxsize=16)
def _robot_terms(robot, gravity: str):
    """One jitted, batched call: (q, dq, q̄) [B, n] -> [B, n² + 3n] = [M, Cq̇, g(q), g_comp]."""
    def one(q, dq, qbar):
        g_comp = robot.g(qbar) if gravity == "measured" else robot.g(q)
        return jnp.concatenate([robot.M(q).reshape(-1), robot.Cqd(q, dq), robot.g(q), g_comp])
    return jax.jit(jax.vmap(one))


@lru_cache(maxsize=16)
def _gravity(robot):
    return jax.jit(jax.vmap(robot.g))


def _gravity_at(robot, q: np.ndarray) -> np.ndarray:
    """g(q) for q [..., n]; padded to a power of two rows so few shapes are compiled."""
    return _padded_call(_gravity(robot), q.reshape(-1, q.shape[-1])).reshape(q.shape)


class _Batch:
    """The ODE of B systems: y = [x, x⁰ (n_x each), energies (2n + n_phi + 2)] per system."""

    def __init__(self, problem, k: np.ndarray, options: SimulatorOptions, weights):
        self.n = n = problem.n
        self.T_f = float(problem.filter_time)
        self.nx = (5 if self.T_f > 0 else 3) * n
        self.robot = problem.robot
        self.gravity = options.gravity
        self.q_d = np.asarray(problem.task.qd)
        self.F_p = np.asarray(problem.faults.F_p)
        self.F_v = np.asarray(problem.faults.F_v)
        self.s_p = self.F_p.shape[1]
        self.n_phi = self.s_p + self.F_v.shape[1]
        self.K_P, self.K_D, self.K_I = k[:, :n], k[:, n:2 * n], k[:, 2 * n:]
        self.Q, self.R = np.asarray(weights.Q), np.asarray(weights.R)
        self.terms = _robot_terms(problem.robot, options.gravity)
        # y per system: x, its fault-free twin x⁰ (same gains, φ = 0), then the energies
        # ∫q̂², ∫u², ∫φ², ∫‖z‖², ∫‖z − z⁰‖² (z = (Q^½ q̂, R^½ u)).
        self.width = 2 * self.nx + 2 * n + self.n_phi + 2
        self.calls = 0

    def readings(self, t, X, seg: Segment, held):
        """φ and the faulty readings (q̄ − q_d, q̄̇) for states X [..., B, n_x]."""
        n = self.n
        q_hat, dq = X[..., :n], X[..., n:2 * n]
        phi = seg.phi(t, q_hat + self.q_d, dq, held)
        return phi, q_hat + phi[..., : self.s_p] @ self.F_p.T, dq + phi[..., self.s_p:] @ self.F_v.T

    def law(self, X, p_read, v_read):
        """u (13) and the controller's rates (v̇, and ṁ with the filter) from the readings."""
        n = self.n
        v = X[..., 2 * n:3 * n]
        if self.T_f > 0:  # the PID sees the filter's outputs
            m_p, m_v = X[..., 3 * n:4 * n], X[..., 4 * n:5 * n]
            u = -self.K_P * m_p - self.K_D * m_v - self.K_I * v
            rates = [m_p, (p_read - m_p) / self.T_f, (v_read - m_v) / self.T_f]
        else:
            u = -self.K_P * p_read - self.K_D * v_read - self.K_I * v
            rates = [p_read]
        return u, np.concatenate(rates, axis=-1)

    def seen_position(self, X, p_read):
        """q̂ as the controller sees it: the reading, or the filtered reading."""
        return X[..., 3 * self.n:4 * self.n] if self.T_f > 0 else p_read

    def pid(self, t, X, seg: Segment, held):
        """u (13), φ and the position the controller sees (minus q_d) for X [..., B, n_x]."""
        phi, p_read, v_read = self.readings(t, X, seg, held)
        return self.law(X, p_read, v_read)[0], phi, self.seen_position(X, p_read)

    def applied(self, u, X, seen):
        """τ_a = u + g(q) (or g of the position the controller sees) for samples, [..., B, n]."""
        q = X[..., : self.n] + self.q_d
        return u + _gravity_at(self.robot, seen + self.q_d if self.gravity == "measured" else q)

    def rhs(self, t, y, seg, held, alive):
        self.calls += 1
        n = self.n
        nx = self.nx
        Y = y.reshape(-1, self.width)
        X, X0 = Y[:, :nx], Y[:, nx:2 * nx]
        phi, p_read, v_read = self.readings(t, X, seg, held)
        u, rates = self.law(X, p_read, v_read)
        q_hat, dq, q_hat0, dq0 = X[:, :n], X[:, n:2 * n], X0[:, :n], X0[:, n:2 * n]
        u0, rates0 = self.law(X0, q_hat0, dq0)  # the φ = 0 twin
        q, q0 = q_hat + self.q_d, q_hat0 + self.q_d
        B = q.shape[0]
        T = _padded_call(self.terms, np.concatenate([q, q0]), np.concatenate([dq, dq0]),
                         np.concatenate([self.seen_position(X, p_read),
                                         self.seen_position(X0, q_hat0)]) + self.q_d)
        M = T[:, : n * n].reshape(-1, n, n)
        Cqd, g, g_comp = T[:, n * n: n * n + n], T[:, n * n + n: n * n + 2 * n], T[:, n * n + 2 * n:]
        ddq = np.linalg.solve(M, (np.concatenate([u, u0]) + g_comp - Cqd - g)[..., None])[..., 0]
        dz_q, dz_u = q_hat - q_hat0, u - u0
        dY = np.concatenate([dq, ddq[:B], rates, dq0, ddq[B:], rates0,
                             q_hat ** 2, u ** 2, phi ** 2, self._quad(q_hat, u)[:, None],
                             self._quad(dz_q, dz_u)[:, None]], axis=1)
        dY[~alive] = 0.0
        return dY.reshape(-1)

    def _quad(self, a, b):
        """aᵀQa + bᵀRb per system."""
        return np.einsum("bi,ij,bj->b", a, self.Q, a) + np.einsum("bi,ij,bj->b", b, self.R, b)


def _padded_call(fn, *arrays):
    """fn on row-stacked arrays padded to a power-of-two row count (few compiled shapes)."""
    rows = arrays[0].shape[0]
    size = 1 << max(0, (rows - 1).bit_length())
    padded = [np.concatenate([a, np.repeat(a[:1], size - rows, 0)]) for a in arrays]
    return np.asarray(fn(*padded))[:rows]


def _grid(t_a: float, t_b: float, h: float) -> np.ndarray:
    """Output times in [t_a, t_b]: both ends and the multiples of h strictly inside."""
    inner = np.arange(math.floor(t_a / h) + 1, math.ceil(t_b / h)) * h
    inner = inner[(inner > t_a + 1e-12 * h) & (inner < t_b - 1e-12 * h)]
    return np.concatenate([[t_a], inner, [t_b]])


def _integrate(problem, k, x0, scenarios, options, weights, t_f):
    """Integrate one batch; returns per-system dicts, or raises RuntimeError on failure."""
    B = len(scenarios)
    batch = _Batch(problem, k, options, weights)
    bank = FaultBank(scenarios, batch.F_p, batch.F_v, batch.q_d)
    n, W = batch.n, batch.width
    y = np.zeros((B, W))
    nx = batch.nx
    y[:, :nx] = x0
    y[:, nx:2 * nx] = x0
    limit = options.bound * np.maximum(1.0, np.abs(x0).max(axis=1))
    alive = np.ones(B, dtype=bool)
    t_end = np.full(B, t_f)
    held = np.zeros((B, batch.n_phi))
    scale = 1.0 / math.sqrt(B)
    samples = [[] for _ in range(B)]
    dense = [[] for _ in range(B)]
    edges = [0.0] + bank.breakpoints(t_f) + [t_f]
    prev = None
    for t_a, t_b in zip(edges[:-1], edges[1:]):
        seg = bank.segment(t_a, t_b)
        held = _held_values(batch, seg, prev, t_a, y, held)
        start = t_a
        while start < t_b:
            def escape(t, yy, *_):  # > 0 while every live system is inside its bound
                X = np.abs(yy.reshape(-1, W)[:, : 2 * nx])  # the system and its twin
                return float(np.min(np.where(alive, limit - X.max(axis=1), np.inf)))
            escape.terminal = True
            sol = solve_ivp(batch.rhs, (start, t_b), y.reshape(-1), method="DOP853",
                            rtol=options.rtol * scale, atol=options.atol * scale,
                            dense_output=True, events=escape, args=(seg, held, alive))
            if sol.status == -1:
                raise RuntimeError(f"the integrator failed at t = {sol.t[-1]:.6g} s: "
                                   f"{sol.message}")
            stop = float(sol.t[-1])
            times = _grid(start, stop, options.resolution)
            Yt = sol.sol(times).T.reshape(times.size, B, W)
            X, X_ref = Yt[..., :nx], Yt[..., nx:nx + n]
            u, phi, seen = batch.pid(times, X, seg, held)
            tau = batch.applied(u, X, seen)
            for b in np.flatnonzero(alive):
                samples[b].append((times, X[:, b], u[:, b], tau[:, b], phi[:, b], X_ref[:, b]))
                dense[b].append((start, stop, sol.sol, b, W))
            y = sol.y[:, -1].reshape(B, W).copy()
            if sol.status == 1:  # a system left its bound: freeze it, go on with the rest
                out = alive & (np.abs(y[:, : 2 * nx]).max(axis=1) >= limit * (1 - 1e-9))
                alive &= ~out
                t_end[out] = stop
            start = stop
            if not alive.any():
                break
        prev = seg
        if not alive.any():
            break
    return batch, samples, dense, y, alive, t_end


def _held_values(batch, seg, prev, t_a, y, held):
    """Values held by "hold" dropouts: the reading just before each dropout began."""
    if not seg.hold.any():
        return held
    n = batch.n
    q, dq = y[:, :n] + batch.q_d, y[:, n:2 * n]
    reading = (prev.reading(t_a, q, dq, held) if prev is not None else
               seg.true_reading(q, dq) * seg.gain + seg.additive(t_a))
    new = seg.hold & ~(prev.hold if prev is not None else np.zeros_like(seg.hold))
    return np.where(new, reading, held)


def _collect(batch, samples, dense, y, alive, t_end, scenarios, b) -> Response:
    n = batch.n
    t, x, u, tau, phi, q_ref = (np.concatenate(parts) for parts in zip(*samples[b]))
    e = y[b, 2 * batch.nx:]
    energy = {"q_hat": e[:n].copy(), "u": e[n:2 * n].copy(),
              "phi": e[2 * n:2 * n + batch.n_phi].copy(), "z": float(e[-2]), "dz": float(e[-1])}
    status = "ok" if alive[b] else "unbounded"
    reason = "" if alive[b] else (f"the state left the bound (‖x‖∞ = {np.abs(y[b, :batch.nx]).max():.3g})"
                                  f" at t = {t_end[b]:.4g} s")
    return Response(t=t, x=x, u=u, tau=tau, phi=phi, q_d=batch.q_d, energy=energy,
                    status=status, reason=reason, t_end=float(t_end[b]),
                    scenario=scenarios[b], n_rhs=batch.calls, q_hat_ref=q_ref,
                    _dense=tuple(dense[b]))


def _failed(problem, scenario, reason: str) -> Response:
    n, n_phi = problem.n, problem.faults.n_phi
    empty = np.zeros((0,))
    return Response(t=empty, x=np.zeros((0, problem.loop.n_x)), u=np.zeros((0, n)), tau=np.zeros((0, n)),
                    phi=np.zeros((0, n_phi)), q_d=np.asarray(problem.task.qd),
                    energy={"q_hat": np.full(n, np.nan), "u": np.full(n, np.nan),
                            "phi": np.full(n_phi, np.nan), "z": math.nan, "dz": math.nan},
                    status="failed", reason=reason, t_end=0.0, scenario=scenario, n_rhs=0)


def simulate_scenarios(problem, k, scenarios: Sequence[Scenario], *, x0=None,
                       options: SimulatorOptions | None = None, weights=None,
                       t_f: float | None = None) -> list[Response]:
    """Simulate system b = (k[b], x0[b], scenarios[b]) for b < B, as one batch.

    Args:
        problem: robot, set-point, fault model (F_p, F_v); its weights unless ``weights``.
        k: [3n] (the same gains for all) or [B, 3n] gains [K_P; K_D; K_I].
        scenarios: B scenarios (see :mod:`.faults`).
        x0: [n_x] or [B, n_x] initial states (default: the problem's x0).
        options: :class:`SimulatorOptions`.  t_f: horizon (default: the problem's), s.
    Returns:
        B :class:`Response` objects, in order. A failing system gets status "failed" and the
        integrator's message; the others are unaffected.
    """
    options = SimulatorOptions() if options is None else options
    weights = problem.weights if weights is None else weights
    t_f = problem.horizon.t_f if t_f is None else float(t_f)
    B = len(scenarios)
    if B == 0:
        return []
    k = np.broadcast_to(np.asarray(k, dtype=np.float64), (B, 3 * problem.n)).copy()
    x0 = problem.x0 if x0 is None else x0
    x0 = np.broadcast_to(np.asarray(x0, dtype=np.float64), (B, problem.loop.n_x)).copy()
    if not (np.all(np.isfinite(k)) and np.all(np.isfinite(x0))):
        raise ValueError("k and x0 must be finite")
    try:
        batch, samples, dense, y, alive, t_end = _integrate(problem, k, x0, scenarios, options,
                                                            weights, t_f)
    except RuntimeError as err:
        if B == 1:
            return [_failed(problem, scenarios[0], str(err))]
        half = B // 2  # pin the failure on the systems that cause it
        return (simulate_scenarios(problem, k[:half], scenarios[:half], x0=x0[:half],
                                   options=options, weights=weights, t_f=t_f)
                + simulate_scenarios(problem, k[half:], scenarios[half:], x0=x0[half:],
                                     options=options, weights=weights, t_f=t_f))
    return [_collect(batch, samples, dense, y, alive, t_end, scenarios, b) for b in range(B)]
