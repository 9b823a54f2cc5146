"""The problem: robot, task, fault model, initial gains, horizon, weights and solver settings.

A :class:`Problem` is the frozen, validated bundle that every stage of the pipeline reads
(built from a TOML file by :mod:`minmaxpid.config`, or in Python). It owns the closed loop and
the discretisation built from it, so that compiled functions are cached per problem.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cached_property

import numpy as np

from .constraints import PoleConstraints
from .discretize import make_scheme
from .discretize.simulate import Trajectory, simulate
from .discretize.stability import check_step
from .loop import ClosedLoop, FaultModel, Gains
from .objective import Weights, objective
from .robots.base import Robot


def _vector(name: str, value, n: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64).reshape(-1) if np.ndim(value) else None
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a list of {n} numbers, got {value!r}") from None
    if arr is None or arr.shape != (n,):
        raise ValueError(f"{name} must be a list of {n} numbers (one per joint), got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


@dataclasses.dataclass(frozen=True, eq=False)
class Horizon:
    """t_f (s) and the number of steps N ≥ 4; τ = t_f/N (docs/formulation.md §3)."""

    t_f: float = 2.0
    N: int = 2000

    def __post_init__(self):
        if isinstance(self.t_f, bool) or not isinstance(self.t_f, (int, float)):
            raise TypeError(f"t_f must be a number of seconds, got {self.t_f!r}")
        if not math.isfinite(self.t_f) or self.t_f <= 0:
            raise ValueError(f"t_f must be a finite positive number of seconds, got {self.t_f!r}")
        if isinstance(self.N, bool) or not isinstance(self.N, (int, np.integer)):
            raise TypeError(f"N must be an integer number of steps, got {self.N!r}")
        if self.N < 4:
            raise ValueError(f"N must be at least 4 (AB4 needs 3 start-up steps), got {self.N}")
        object.__setattr__(self, "t_f", float(self.t_f))
        object.__setattr__(self, "N", int(self.N))

    @property
    def tau(self) -> float:
        """Step τ = t_f / N (s)."""
        return self.t_f / self.N


@dataclasses.dataclass(frozen=True, eq=False)
class Task:
    """Point-to-point task: start q0, q̇0 and constant set-point q_d, each [n]."""

    q0: np.ndarray
    qd: np.ndarray
    dq0: np.ndarray | None = None

    def __post_init__(self):
        q0 = np.asarray(self.q0, dtype=np.float64).reshape(-1)
        n = q0.shape[0]
        object.__setattr__(self, "q0", _vector("q0", self.q0, n))
        object.__setattr__(self, "qd", _vector("qd", self.qd, n))
        dq0 = np.zeros(n) if self.dq0 is None else self.dq0
        object.__setattr__(self, "dq0", _vector("dq0", dq0, n))

    @property
    def n(self) -> int:
        return self.q0.shape[0]


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    """Tolerances of the synthesis (the paper's Section 6.1 values by default), and which point
    it reports: ``mu`` (a named L2-gain weight) or ``fault_energy`` (a fault energy budget E,
    the point of the smallest bound J* + μE), at most one; None = the bisection's
    (:mod:`minmaxpid.synthesis.selection`). ``coarse_N``: the grid of the robust synthesis's
    searches (None = automatic, 0 = the problem's own; :mod:`minmaxpid.synthesis.grid`).
    ``workers``: 1, or 2 (the bisection and the curve side by side, each in a process of its
    own, :mod:`minmaxpid.synthesis.curve_run`); None = 2 where two cores are usable and the
    compilation cache is on."""

    newton_tol: float = 1e-4
    bisection_tol: float = 1e-3
    max_newton_iterations: int = 50
    max_bisection_steps: int = 60
    descent_iterations: int = 20
    certify_iterations: int = 5
    curve_points: int = 8
    mu: float | None = None
    fault_energy: float | None = None
    coarse_N: int | None = None
    workers: int | None = None

    def __post_init__(self):
        for name in ("newton_tol", "bisection_tol"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v < 1):
                raise ValueError(f"{name} must be a number in (0, 1), got {v!r}")
        for name in ("max_newton_iterations", "max_bisection_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        for name in ("descent_iterations", "certify_iterations", "curve_points"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{name} must be a non-negative integer, got {v!r}")
        if self.curve_points == 1:
            raise ValueError("curve_points must be 0 (no curve) or at least 2, got 1")
        check_selection(self.mu, self.fault_energy, self.certify_iterations, self.curve_points)
        check_coarse_N(self.coarse_N)
        check_workers(self.workers)


def check_workers(workers) -> None:
    """None (automatic, :func:`minmaxpid.synthesis.curve_run.workers`) or 1 or 2."""
    if workers is not None and (isinstance(workers, bool) or workers not in (1, 2)):
        raise ValueError(f"workers must be \"auto\", 1 (one process) or 2 (the bisection and the "
                         f"curve side by side in processes of their own), got {workers!r}")


def check_coarse_N(coarse_N) -> None:
    """None (the automatic grid, minmaxpid.synthesis.grid), 0 (none) or a step count ≥ 4; that
    it divides N and lies below it is checked where N is known (``coarse_steps``)."""
    if coarse_N is None:
        return
    if isinstance(coarse_N, bool) or not isinstance(coarse_N, (int, np.integer)) \
            or (coarse_N != 0 and coarse_N < 4):
        raise ValueError(f"coarse_N must be \"auto\", 0 (no coarse grid) or an integer number "
                         f"of steps ≥ 4, got {coarse_N!r}")


def check_selection(mu, fault_energy, certify_iterations: int, curve_points: int) -> None:
    """The choice of the tuned point: a named μ or a fault energy budget (at most one), each a
    finite positive number; both need μ* (certify_iterations ≥ 1), the budget the curve too."""
    for name, v in (("mu", mu), ("fault_energy", fault_energy)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                              or not math.isfinite(v) or v <= 0):
            raise ValueError(f"{name} must be a finite positive number, got {v!r}")
    if mu is not None and fault_energy is not None:
        raise ValueError(f"name at most one of mu (got {mu!r}) and fault_energy (got "
                         f"{fault_energy!r}): each chooses the tuned point")
    if (mu is not None or fault_energy is not None) and certify_iterations == 0:
        raise ValueError("mu and fault_energy choose a point above μ*, which certify_iterations "
                         "= 0 leaves out: set certify_iterations ≥ 1")
    if fault_energy is not None and curve_points == 0:
        raise ValueError("fault_energy chooses a point of the robustness–performance curve, "
                         "which curve_points = 0 leaves out: set curve_points ≥ 2")


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """Everything the pipeline needs, validated once.

    Attributes:
        robot: the manipulator.  task: q0, q̇0, q_d.  faults: F_p, F_v.  gains: initial gains.
        horizon: t_f, N.  weights: Q, R (identity = the paper's).  scheme: 'ab4' or 'rk4'.
        solver: tolerances.  quadrature: the objective's rule for the running cost,
            'rectangle' (the paper's left sum, eq. 55) or 'ab4' (4th order; docs/quadrature.md).
        filter_time: T_f (s) of the controller's first-order measurement filter; 0 (default) =
            none, the paper's PID (:class:`~minmaxpid.loop.ClosedLoop`).
        constraints: pole goals every tuned gain set must meet (:mod:`minmaxpid.constraints`;
            default none).
    """

    robot: Robot
    task: Task
    gains: Gains
    faults: FaultModel | None = None
    horizon: Horizon = dataclasses.field(default_factory=Horizon)
    weights: Weights | None = None
    scheme_name: str = "ab4"
    solver: SolverOptions = dataclasses.field(default_factory=SolverOptions)
    quadrature: str = "rectangle"
    filter_time: float = 0.0
    constraints: PoleConstraints = dataclasses.field(default_factory=PoleConstraints)

    def __post_init__(self):
        n = self.robot.n
        if not isinstance(self.constraints, PoleConstraints):
            raise ValueError(f"constraints must be a PoleConstraints, got {self.constraints!r}")
        if self.task.n != n:
            raise ValueError(f"q0 must have {n} entries (the robot has {n} joints), got {self.task.n}")
        if self.gains.n != n:
            raise ValueError(f"K_P, K_D, K_I must have {n} entries each, got {self.gains.n}")
        if self.faults is None:
            object.__setattr__(self, "faults", FaultModel.from_spec(n))
        if self.weights is None:
            object.__setattr__(self, "weights", Weights.identity(n))
        if self.weights.Q.shape != (n, n):
            raise ValueError(f"Q and R must be {n}×{n}, got {self.weights.Q.shape}")
        c, N = self.solver.coarse_N, self.horizon.N
        if c and (c >= N or N % c):
            raise ValueError(f"coarse_N must divide N = {N} and be below it (or \"auto\", or 0 "
                             f"for none), got {c!r}")
        # Validates the scheme's name and the quadrature (and, through the loop, filter_time).
        make_scheme(self.scheme_name, self.loop, self.horizon.tau, self.quadrature)

    @property
    def n(self) -> int:
        return self.robot.n

    @cached_property
    def loop(self) -> ClosedLoop:
        """The closed loop f(x, k, φ) of (13)–(16)."""
        return ClosedLoop(self.robot, self.task.qd, self.faults, self.filter_time)

    @cached_property
    def scheme(self):
        """The discretisation (AB4 with RK4 start-up by default) with τ = t_f/N."""
        return make_scheme(self.scheme_name, self.loop, self.horizon.tau, self.quadrature)

    @property
    def x0(self) -> np.ndarray:
        """x0 = [q0 − q_d; q̇0; 0] [3n]; with the filter also m = [q0 − q_d; q̇0] ([5n])."""
        return self.loop.initial_state(self.task.q0, self.task.dq0)

    @property
    def k0(self) -> np.ndarray:
        """Initial gains as k = [K_P; K_D; K_I], [3n]."""
        return self.gains.vector()

    def check_stability(self, k=None) -> dict[str, np.ndarray]:
        """Raise UnstableStepError unless the linearised loop is stable under the scheme.

        Linearised at the initial state and at the set-point, with gains k (default: initial).
        Returns the eigenvalues at both points.
        """
        k = self.k0 if k is None else np.asarray(k, dtype=np.float64)
        return check_step(self.scheme, k, self.linearisation_points(), self.horizon.t_f)

    def linearisation_points(self) -> dict[str, np.ndarray]:
        """Where the stability check linearises the loop: the initial state and the set-point."""
        return {"initial state": self.x0, "set-point": np.zeros(self.loop.n_x)}

    def simulate(self, k=None, phi=None) -> Trajectory:
        """The discrete closed-loop response for gains k (default: initial) and faults φ [N, n_phi]
        (default: none)."""
        k = self.k0 if k is None else np.asarray(k, dtype=np.float64)
        return simulate(self.scheme, self.x0, k, phi, n_steps=self.horizon.N)

    def objective(self, k=None, phi=None, mu: float = 0.0) -> float:
        """J(k, φ; μ) of eq. (55)–(56) with the problem's weights and quadrature (defaults:
        initial gains, φ = 0)."""
        k = self.k0 if k is None else np.asarray(k, dtype=np.float64)
        phi = np.zeros((self.horizon.N, self.loop.n_phi)) if phi is None else phi
        return float(objective(self.scheme, self.weights, self.x0, k, phi, mu))

    def replace(self, **changes) -> "Problem":
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)
