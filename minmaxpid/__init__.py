"""minmaxpid: worst-case (min–max, L2-gain) tuning of decentralised PID gains of robot
manipulators against sensor faults, after Milić, Kasać & Lukas, Sensors 23 (2023) 1952.

The public API (everything else is internal):

* robots — :class:`CylindricalRobot` (the paper's), :class:`Planar2LinkRobot`,
  :class:`LagrangianRobot` (your robot from T(q, q̇) and U(q)), :func:`make_robot`,
  :func:`model_constants` (Properties 2–4);
* the problem — :class:`Problem`, :class:`Task`, :class:`Horizon`, :class:`Gains`,
  :class:`FaultModel`, :class:`Weights`, :class:`SolverOptions`, :func:`load_problem`;
* the discrete closed loop — :func:`simulate`, :class:`Trajectory`, :func:`objective`,
  :class:`UnstableStepError`;
* exact derivatives — :class:`HyperDual`, :func:`lift`, :func:`jacobian_hessian`,
  :func:`value_grad_hessian`;
* the synthesis — :func:`synthesize` → :class:`Synthesis` (μ*, gains, worst case, checks),
  :class:`Game`, :func:`solve_saddle` → :class:`Saddle`, :func:`concavity_threshold`;
* the evaluation under sensor faults — :func:`evaluate` → :class:`Evaluation`,
  :class:`GainSet`, :func:`load_scenarios`, :class:`Scenario`, :func:`simulate_scenarios`
  (the independent SciPy simulator) and the fault kinds in :mod:`minmaxpid.evaluation`;
* trusting the result — :func:`validate` → :class:`Validation` (the L2-gain certificate per
  scenario, the worst case replayed, baselines), :class:`Certificate`, :func:`replay`,
  :func:`tune_nominal` (the fault-free baseline gains);
* speed — :func:`enable_compilation_cache` (compiled programs kept on disk for later runs; the
  command line turns it on).
"""

from . import _jax  # noqa: F401  (float64 before anything else)
from ._jax import enable_compilation_cache
from .config import ConfigError, load_problem
from .derivatives import HyperDual, jacobian_hessian, lift, value_grad_hessian
from .discretize import Trajectory, UnstableStepError, simulate
from .evaluation import (Evaluation, EvaluationOptions, GainSet, Scenario, SimulatorOptions,
                         evaluate, load_scenarios, simulate_scenarios)
from .loop import FaultModel, Gains
from .objective import Weights, objective
from .problem import Horizon, Problem, SolverOptions, Task
from .synthesis import (Game, Nominal, NewtonOptions, Saddle, Synthesis, SynthesisOptions,
                        concavity_threshold, solve_saddle, synthesize, tune_nominal)
from .validation import (Certificate, Replay, Validation, ValidationOptions, WorstCase, replay,
                         validate)
from .robots import (CylindricalRobot, LagrangianRobot, Planar2LinkRobot, Robot, make_robot,
                     model_constants)

__version__ = "0.1.0"

__all__ = [
    "Certificate", "ConfigError", "CylindricalRobot", "Evaluation", "EvaluationOptions", "FaultModel", "GainSet",
    "Gains", "Game", "Horizon", "HyperDual", "LagrangianRobot", "NewtonOptions",
    "Nominal", "Planar2LinkRobot", "Problem", "Replay", "Robot", "Saddle", "Scenario", "SimulatorOptions",
    "SolverOptions", "Synthesis", "SynthesisOptions", "Task", "Trajectory", "UnstableStepError",
    "Validation", "ValidationOptions", "Weights", "WorstCase", "concavity_threshold",
    "enable_compilation_cache", "evaluate", "jacobian_hessian", "lift", "load_problem",
    "load_scenarios", "make_robot", "model_constants", "objective", "replay", "simulate",
    "simulate_scenarios", "solve_saddle", "synthesize", "tune_nominal", "validate",
    "value_grad_hessian",
]
