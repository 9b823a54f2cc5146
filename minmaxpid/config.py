"""Problem files: a TOML document -> a validated :class:`~minmaxpid.problem.Problem`.

Schema (tables and keys; ``*`` = required; every other key has the default shown)::

    [robot]       exactly one of: model (str, make_robot's name), urdf (path of a URDF file,
                  relative to this file), or a [robot.dh] table; name, gravity ([3] m/s², base
                  frame, (0, 0, -9.81)) for urdf and dh robots
    [robot.parameters]    (table of numbers)         model-specific, passed to make_robot
    [robot.dh]    convention ("standard" | "modified"), [[robot.dh.links]]: one table per
                  joint with DHLink's keys (kind, a, alpha, d, theta, m, r, I, Jm, G, B, qlim,
                  effort, name; minmaxpid.robots.dh)
    [task]        q0*, qd* ([n] rad or m), dq0 ([n], 0)
    [faults]      F_p, F_v (number s = s·I, or a matrix [n, s] as a list of rows; 1.0)
    [gains]*      K_P*, K_D*, K_I* ([n] positive diagonals)
    [horizon]     t_f (s, 2.0), N (int ≥ 4, 2000), scheme ("ab4" | "rk4", "ab4"), quadrature
                  ("rectangle" | "ab4" | "rk4", "rectangle"; the running cost's rule,
                  docs/quadrature.md; "rk4" needs scheme "rk4")
    [weights]     Q, R (number, [n] diagonal or [n, n] matrix; 1.0 = the paper's identity)
    [controller]  filter_time (s, 0.0): time constant T_f of the PID's first-order measurement
                  filter; 0 = none, the paper's PID (docs/decisions.md, "A measurement filter";
                  the paper preset always runs without it)
    [constraints] min_decay (1/s, 0.0): every pole of the loop linearised at the set-point has
                  Re λ ≤ −min_decay; min_damping (0.0, in [0, 1)): every pole has damping
                  ζ = −Re λ/|λ| ≥ min_damping; 0 = no constraint (minmaxpid.constraints)
    [solver]      newton_tol (1e-4), bisection_tol (1e-3), max_newton_iterations (50),
                  max_bisection_steps (60), descent_iterations (20; 0 = no threshold descent),
                  certify_iterations (5; L-BFGS-B iterations of μ* = min over the gains of the
                  certified threshold μ_c(k); 0 = not computed), curve_points (8; points of the
                  robustness–performance curve, at least 2; 0 = no curve), coarse_N ("auto" =
                  the rule of minmaxpid.synthesis.grid for the searches' grid, 0 = the problem's
                  own, or a step count dividing N), workers ("auto"; 1, or 2: the bisection and
                  the curve side by side, each in a process of its own)
    [synthesis]   which gains the synthesis reports (at most one key; none = the bisection's):
                  mu (a named L2-gain weight: its constrained saddle point, no bisection), gamma
                  (= √mu), fault_energy (a fault energy budget E: the curve's point of least
                  J* + μE; minmaxpid.synthesis.selection); all need certify_iterations ≥ 1,
                  fault_energy curve_points ≥ 2
    [evaluation]  settings of ``minmaxpid evaluate`` (see :class:`EvaluationSettings`; every key
                  optional): scenarios (a path relative to this file, or "default"), samples,
                  seed (int ≥ 0), rtol, resolution (s), gravity ("true" | "measured"), batch_size
    [evaluation.gains.<name>]  K_P*, K_D*, K_I* ([n] positive diagonals): a named gain set

Numbers may be written as strings in a tiny, safe expression language: numeric literals, the
name ``pi``, unary ± and the operators + − * / (``"pi/2"``, ``"-pi/4"``, ``"2*pi/3"``,
``"1e-3"``), evaluated from the ``ast`` tree, never with ``eval`` (:mod:`minmaxpid.expressions`).

Every error is a :class:`ConfigError` whose message starts with the file name and names the
table, the key and the offending value. The loader is pure: it builds and validates objects, it
never simulates or compiles anything. :func:`load_problem` returns the Problem (and validates
[evaluation] too, so no command runs on a file with a broken table);
:func:`load_evaluation_settings` returns the [evaluation] table as an :class:`EvaluationSettings`.
"""

from __future__ import annotations

import difflib
import math
import os
import pathlib
import tomllib
from collections.abc import Mapping
from typing import Any

from .config_robot import RobotTables
from .constraints import PoleConstraints
from .discretize import QUADRATURES, SCHEMES
from .evaluation.settings import EvaluationSettings
from .expressions import parse_number
from .loop import FaultModel, Gains
from .objective import Weights
from .problem import Horizon, Problem, SolverOptions, Task

__all__ = ["ConfigError", "EvaluationSettings", "load_evaluation_settings", "load_problem",
           "parse_number", "problem_from_dict"]

# Valid keys per table; a key is required when its default is _REQUIRED.
_REQUIRED = object()
_SCHEMA: dict[str, dict[str, Any]] = {
    "robot": {"model": None, "parameters": None, "urdf": None, "name": None, "gravity": None,
              "dh": None},
    "task": {"q0": _REQUIRED, "qd": _REQUIRED, "dq0": None},
    "faults": {"F_p": 1.0, "F_v": 1.0},
    "gains": {"K_P": _REQUIRED, "K_D": _REQUIRED, "K_I": _REQUIRED},
    "horizon": {"t_f": 2.0, "N": 2000, "scheme": "ab4", "quadrature": "rectangle"},
    "weights": {"Q": 1.0, "R": 1.0},
    "controller": {"filter_time": 0.0},
    "constraints": {"min_decay": 0.0, "min_damping": 0.0},
    "solver": {"newton_tol": 1e-4, "bisection_tol": 1e-3, "max_newton_iterations": 50,
               "max_bisection_steps": 60, "descent_iterations": 20,
               "certify_iterations": 5, "curve_points": 8, "coarse_N": "auto",
               "workers": "auto"},
    "synthesis": {"mu": None, "gamma": None, "fault_energy": None},
    # None = not set: `minmaxpid evaluate` then uses its own default (EvaluationSettings).
    "evaluation": {"scenarios": None, "samples": None, "seed": None, "rtol": None,
                   "resolution": None, "gravity": None, "batch_size": None, "gains": None},
}
_REQUIRED_TABLES = ("robot", "task", "gains")


def _did_you_mean(word: str, choices) -> str:
    """' (did you mean 't_f'?)' for the closest valid name (difflib), or '' if none is close."""
    close = difflib.get_close_matches(str(word), [str(c) for c in choices], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


class ConfigError(ValueError):
    """A problem file (or dict) is invalid; the message names file, [table] key and value."""


# ---------------------------------------------------------------------------- the builder
class _Builder(RobotTables):
    """Reads one document; every error goes through :meth:`fail` so it is worded alike."""

    def __init__(self, data: Mapping[str, Any], source: str,
                 base_dir: str | os.PathLike | None = None):
        self.data = data
        self.source = source
        # Relative file names in the document (the scenario file) are read from here.
        self.base_dir = pathlib.Path.cwd() if base_dir is None else pathlib.Path(base_dir)
        self.settings: EvaluationSettings | None = None

    def fail(self, where: str, message: str) -> ConfigError:
        return ConfigError(f"{self.source}: {where} {message}" if where else
                           f"{self.source}: {message}")

    # -- structure --------------------------------------------------------------------------
    def check_structure(self) -> None:
        valid_tables = ", ".join(sorted(_SCHEMA))
        for name, value in self.data.items():
            if name not in _SCHEMA:
                what = (f"table [{name}]" if isinstance(value, Mapping)
                        else f"top-level key {name!r}")
                raise self.fail("", f"unknown {what}{_did_you_mean(name, _SCHEMA)}; "
                                    f"valid tables: {valid_tables}")
            if not isinstance(value, Mapping):
                raise self.fail(f"[{name}]", f"must be a table, got {value!r}")
            valid_keys = _SCHEMA[name]
            for key in value:
                if key not in valid_keys:
                    raise self.fail(f"[{name}]", f"unknown key {key!r}"
                                    f"{_did_you_mean(key, valid_keys)}; valid keys: "
                                    f"{', '.join(sorted(valid_keys))}")
        for name in _REQUIRED_TABLES:
            if name not in self.data:
                raise self.fail(f"[{name}]", "table is missing (required)")

    def get(self, table: str, key: str) -> Any:
        value = self.data.get(table, {}).get(key, _SCHEMA[table][key])
        if value is _REQUIRED:
            raise self.fail(f"[{table}]", f"missing required key {key!r}")
        return value

    # -- values -----------------------------------------------------------------------------
    def number(self, where: str, label: str, value: Any) -> float:
        """A finite float from a TOML number or an expression string."""
        if isinstance(value, bool):
            raise self.fail(where, f"{label} must be a number, got {value!r}")
        if isinstance(value, (int, float)):
            if not math.isfinite(value):
                raise self.fail(where, f"{label} must be a finite number, got {value!r}")
            return float(value)
        if isinstance(value, str):
            try:
                return parse_number(value)
            except ValueError as err:
                raise self.fail(where, f"{label} = {value!r} is not a valid number ({err}; "
                                f"allowed: numbers, pi, unary +/-, + - * /)") from None
        raise self.fail(where, f"{label} must be a number, got {value!r}")

    def numeric(self, where: str, label: str, value: Any) -> Any:
        """Numbers, expression strings or (nested) lists of them -> floats / lists of floats."""
        if isinstance(value, list):
            return [self.numeric(where, f"{label}[{i}]", v) for i, v in enumerate(value)]
        return self.number(where, label, value)

    def vector(self, where: str, key: str, value: Any, n: int, what: str) -> list[float]:
        """A list of exactly n numbers (one per joint)."""
        if not isinstance(value, list) or any(isinstance(v, list) for v in value):
            raise self.fail(where, f"{key} must be a list of {n} numbers ({what}), got {value!r}")
        values = self.numeric(where, key, value)
        if len(values) != n:
            raise self.fail(where, f"{key} must have {n} entries ({what}; the robot has {n} "
                            f"joints), got {len(values)}: {value!r}")
        return values

    def wrap(self, where: str, build, *args, **kwargs):
        """Call a core constructor; its ValueError/TypeError (which names the parameter) is
        re-raised as a ConfigError that also names the file and the table."""
        try:
            return build(*args, **kwargs)
        except ConfigError:
            raise
        except (ValueError, TypeError) as err:
            raise self.fail(where, str(err)) from None

    # -- tables -----------------------------------------------------------------------------
    def task(self, n: int) -> Task:
        where = "[task]"
        q0 = self.vector(where, "q0", self.get("task", "q0"), n, "initial joint positions")
        qd = self.vector(where, "qd", self.get("task", "qd"), n, "desired joint positions")
        dq0 = self.get("task", "dq0")
        if dq0 is not None:
            dq0 = self.vector(where, "dq0", dq0, n, "initial joint velocities")
        return self.wrap(where, Task, q0, qd, dq0)

    def faults(self, n: int) -> FaultModel:
        where = "[faults]"
        F_p = self.numeric(where, "F_p", self.get("faults", "F_p"))
        F_v = self.numeric(where, "F_v", self.get("faults", "F_v"))
        return self.wrap(where, FaultModel.from_spec, n, F_p, F_v)

    def gains(self, n: int) -> Gains:
        where = "[gains]"
        diag = {key: self.vector(where, key, self.get("gains", key), n, "diagonal, one per joint")
                for key in ("K_P", "K_D", "K_I")}
        return self.wrap(where, Gains, **diag)

    def horizon(self) -> tuple[Horizon, str, str]:
        where = "[horizon]"
        t_f = self.number(where, "t_f", self.get("horizon", "t_f"))
        horizon = self.wrap(where, Horizon, t_f=t_f, N=self.get("horizon", "N"))
        for key, valid in (("scheme", sorted(SCHEMES)), ("quadrature", list(QUADRATURES))):
            value = self.get("horizon", key)
            if not isinstance(value, str) or value not in valid:
                raise self.fail(where, f"{key} must be one of {valid}, got {value!r}")
        scheme, quadrature = self.get("horizon", "scheme"), self.get("horizon", "quadrature")
        if quadrature == "rk4" and scheme != "rk4":
            raise self.fail(where, f"quadrature 'rk4' integrates the cost on the RK4 stages and "
                                   f"needs scheme = \"rk4\", got scheme {scheme!r}")
        return horizon, scheme, quadrature

    def weights(self, n: int) -> Weights:
        where = "[weights]"
        Q = self.numeric(where, "Q", self.get("weights", "Q"))
        R = self.numeric(where, "R", self.get("weights", "R"))
        return self.wrap(where, Weights.from_spec, n, Q, R)

    def solver(self) -> SolverOptions:
        where = "[solver]"
        values = {}
        for key in _SCHEMA["solver"]:
            value = self.get("solver", key)
            # Tolerances may be expressions ("1e-4"); iteration counts must be TOML integers.
            values[key] = self.number(where, key, value) if key.endswith("_tol") else value
        for key in ("coarse_N", "workers"):  # TOML has no null: "auto" is the default
            values[key] = None if values[key] == "auto" else values[key]
        chosen = {key: self.number("[synthesis]", key, self.get("synthesis", key))
                  for key in _SCHEMA["synthesis"] if self.get("synthesis", key) is not None}
        for key, v in chosen.items():
            if not (math.isfinite(v) and v > 0):
                raise self.fail("[synthesis]", f"{key} must be a finite positive number, got {v!r}")
        if len(chosen) > 1:
            raise self.fail("[synthesis]", f"set at most one of mu, gamma and fault_energy (each "
                            f"chooses the tuned point), got {', '.join(sorted(chosen))}")
        if "gamma" in chosen:
            chosen = {"mu": chosen.pop("gamma") ** 2}
        where = "[synthesis]" if chosen else where
        return self.wrap(where, SolverOptions, **values, **chosen)

    def named_gains(self, n: int, gains: Any) -> dict[str, Gains]:
        """[evaluation.gains.<name>] tables -> name -> Gains (file order)."""
        if gains is None:
            return {}
        if not isinstance(gains, Mapping):
            raise self.fail("[evaluation]", f"gains must be a table of named gain sets "
                            f"([evaluation.gains.<name>] with K_P, K_D, K_I), got {gains!r}")
        out = {}
        for name, spec in gains.items():
            bare = name and all(c.isascii() and (c.isalnum() or c in "_-") for c in name)
            where = f"[evaluation.gains.{name if bare else _toml_quote(name)}]"
            if not name:
                raise self.fail(where, "a gain set needs a non-empty name")
            if not isinstance(spec, Mapping):
                raise self.fail(where, f"must be a table with K_P, K_D, K_I, got {spec!r}")
            for key in spec:
                if key not in _SCHEMA["gains"]:
                    raise self.fail(where, f"unknown key {key!r}; valid keys: K_D, K_I, K_P")
            for key in _SCHEMA["gains"]:
                if key not in spec:
                    raise self.fail(where, f"missing required key {key!r}")
            diag = {key: self.vector(where, key, spec[key], n, "diagonal, one per joint")
                    for key in _SCHEMA["gains"]}
            out[name] = self.wrap(where, Gains, **diag)
        return out

    def evaluation(self, n: int) -> EvaluationSettings:
        where = "[evaluation]"
        table = self.data.get("evaluation", {})
        values: dict[str, Any] = {}
        if "scenarios" in table:
            name = table["scenarios"]
            if not isinstance(name, str) or not name:
                raise self.fail(where, f'scenarios must be a file name (relative to the config '
                                f'file) or "default", got {name!r}')
            values["scenarios"] = None if name == "default" else self.base_dir / name
        for key in ("rtol", "resolution"):  # tolerances may be expressions ("1e-10")
            if key in table:
                values[key] = self.number(where, key, table[key])
        for key in ("samples", "seed", "batch_size", "gravity"):
            if key in table:
                values[key] = table[key]
        values["gains"] = self.named_gains(n, table.get("gains"))
        return self.wrap(where, EvaluationSettings, **values)

    def build(self) -> Problem:
        if not isinstance(self.data, Mapping):
            raise self.fail("", f"the document must be a table of tables, got {self.data!r}")
        self.check_structure()
        robot = self.robot()
        n = robot.n
        task = self.task(n)
        faults = self.faults(n)
        gains = self.gains(n)
        horizon, scheme, quadrature = self.horizon()
        weights = self.weights(n)
        filter_time = self.number("[controller]", "filter_time",
                                  self.get("controller", "filter_time"))
        solver = self.solver()
        constraints = self.constraints()
        self.settings = self.evaluation(n)
        where = "[solver]" if solver.coarse_N else "[controller]" if filter_time else ""
        return self.wrap(where, Problem, robot=robot, task=task, gains=gains, faults=faults,
                         horizon=horizon, weights=weights, scheme_name=scheme, solver=solver,
                         quadrature=quadrature, filter_time=filter_time, constraints=constraints)

    def constraints(self) -> PoleConstraints:
        where = "[constraints]"
        values = {key: self.number(where, key, self.get("constraints", key))
                  for key in _SCHEMA["constraints"]}
        return self.wrap(where, PoleConstraints, **values)


def _toml_quote(text: str) -> str:
    """A TOML basic string for a key in messages: "paper (99)"."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def problem_from_dict(data: Mapping[str, Any], source: str = "<dict>", *,
                      base_dir: str | os.PathLike | None = None) -> Problem:
    """Build a validated Problem from a parsed document (tables as dicts).

    Args:
        data: the tables of the module docstring's schema.
        source: what error messages start with (the file name).
        base_dir: the folder [evaluation] scenarios is relative to (default: the working one).
    Raises:
        ConfigError: naming [table] key and the value, for any invalid or unknown entry.
    """
    return _Builder(data, source, base_dir).build()


def load_problem(path: str | os.PathLike) -> Problem:
    """Read a TOML problem file and return its validated Problem (no simulation).

    Raises:
        ConfigError: the file is missing or unreadable, is not valid TOML (message with the
        line and column), or breaks the schema (message names [table] key and value).
    """
    source, data = _read(path)
    return problem_from_dict(data, source=source, base_dir=pathlib.Path(source).parent)


def load_evaluation_settings(path: str | os.PathLike) -> EvaluationSettings:
    """Read a TOML problem file and return its [evaluation] table, validated.

    The whole file is validated (gain sets need the robot's n); a file without [evaluation]
    gives the all-default settings. A scenario file named there must exist.

    Raises:
        ConfigError: as :func:`load_problem`, and for a scenario file that is not found.
    """
    source, data = _read(path)
    builder = _Builder(data, source, pathlib.Path(source).parent)
    builder.build()
    settings = builder.settings
    if settings.scenarios is not None and not settings.scenarios.is_file():
        raise ConfigError(f"{source}: [evaluation] scenarios = "
                          f"{data['evaluation']['scenarios']!r}: scenario file not found: "
                          f"{settings.scenarios}")
    return settings


def _read(path: str | os.PathLike) -> tuple[str, Any]:
    """(the file name as given, its parsed TOML document); errors as ConfigError."""
    source = os.fspath(path)
    try:
        with open(source, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {source}") from None
    except IsADirectoryError:
        raise ConfigError(f"{source}: is a directory, not a config file") from None
    except OSError as err:
        raise ConfigError(f"{source}: cannot read the config file ({err.strerror})") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{source}: invalid TOML: {err}") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{source}: invalid TOML: not UTF-8 text ({err.reason} at byte "
                          f"{err.start})") from None
    return source, data
