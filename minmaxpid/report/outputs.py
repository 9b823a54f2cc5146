"""Result files of a simulation run, written all-or-nothing.

``write_simulation(out_dir, problem, traj, summary)`` writes

    summary.json      the run's numbers (plain JSON: floats, lists, null for NaN/inf)
    trajectory.csv    t, q1..qn, dq1..dqn, v1..vn, u1..un, tau1..taun; N+1 rows, SI units
    positions.png     q_j(t) and q_dj (paper's Figure 4 layout)
    errors.png        q̂_j(t) (Figure 5)
    torques.png       applied τ_j(t) (Figure 6)

Everything is first written into a fresh temporary directory beside ``out_dir``; only when every
file is complete are they moved into ``out_dir`` (created if missing), each with an atomic
``os.replace``. A failure leaves ``out_dir`` as it was and removes the temporary directory.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .plots import plot_errors, plot_positions, plot_torques

if TYPE_CHECKING:
    from ..discretize import Trajectory
    from ..problem import Problem

__all__ = ["SIMULATION_FILES", "json_ready", "trajectory_columns", "write_json",
           "write_simulation", "write_trajectory_csv"]

SIMULATION_FILES = ("summary.json", "trajectory.csv", "positions.png", "errors.png",
                    "torques.png")


def json_ready(value: Any, path: str = "", non_finite: list[str] | None = None) -> Any:
    """Convert numpy scalars/arrays, tuples and complex numbers to plain JSON values.

    Non-finite floats become ``None``; the dotted path of each is appended to ``non_finite``
    (so the caller can flag them). Complex numbers become ``{"re": .., "im": ..}``.
    """
    if non_finite is None:
        non_finite = []
    if isinstance(value, Mapping):
        return {str(k): json_ready(v, f"{path}.{k}" if path else str(k), non_finite)
                for k, v in value.items()}
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [json_ready(v, f"{path}[{i}]", non_finite) for i, v in enumerate(value)]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (complex, np.complexfloating)):
        return {"re": json_ready(float(value.real), f"{path}.re", non_finite),
                "im": json_ready(float(value.imag), f"{path}.im", non_finite)}
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if not math.isfinite(value):
            non_finite.append(path)
            return None
        return value
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"summary entry {path or '<root>'} is not JSON-serialisable: "
                    f"{type(value).__name__}")


def write_json(path: Path, data: Mapping[str, Any]) -> list[str]:
    """Write ``data`` as indented JSON; returns the paths of the entries that were NaN/inf.

    When there are any, they are listed under the key ``non_finite`` in the file itself.
    """
    non_finite: list[str] = []
    clean = json_ready(data, "", non_finite)
    if non_finite:
        clean["non_finite"] = non_finite
    text = json.dumps(clean, indent=2, allow_nan=False, ensure_ascii=False)
    path.write_text(text + "\n", encoding="utf-8")
    return non_finite


def trajectory_columns(n: int) -> list[str]:
    """Header of trajectory.csv for n joints."""
    names = ["t"]
    for prefix in ("q", "dq", "v", "u", "tau"):
        names += [f"{prefix}{j + 1}" for j in range(n)]
    return names


def write_trajectory_csv(path: Path, traj: "Trajectory") -> None:
    """t [s], q, q̇, v (integrator), u (PID part), τ (applied) per joint; N+1 rows."""
    table = np.column_stack([traj.t, traj.q, traj.dq, traj.v, traj.u, traj.tau])
    # repr() is the shortest text that reads back as the same float64: exact and readable.
    lines = [",".join(trajectory_columns(traj.n))]
    lines += [",".join(map(repr, row)) for row in table.tolist()]
    path.write_text("\n".join(lines) + "\n", encoding="ascii")


def write_simulation(out_dir: str | os.PathLike, problem: "Problem", traj: "Trajectory",
                     summary: Mapping[str, Any]) -> dict[str, Path]:
    """Write the files of :data:`SIMULATION_FILES` into ``out_dir``, all or none.

    Args:
        out_dir: destination folder (created, with its parents, if missing).
        problem: the :class:`~minmaxpid.problem.Problem` (joint types for the units).
        traj: the simulated :class:`~minmaxpid.discretize.Trajectory`.
        summary: JSON-able mapping (numpy values, complex and NaN are converted; NaN/inf become
            null and are listed under ``non_finite``).
    Returns:
        File name -> final path.
    Raises:
        NotADirectoryError: ``out_dir`` exists and is not a directory.
        OSError: from the file system; ``out_dir`` is then left unchanged.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"output path {out} exists and is not a directory")
    parent = out.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=parent))
    try:
        joint_types = tuple(problem.robot.joint_types)
        name = getattr(problem.robot, "name", "robot")
        write_json(tmp / "summary.json", summary)
        write_trajectory_csv(tmp / "trajectory.csv", traj)
        plot_positions(traj, tmp / "positions.png", joint_types=joint_types,
                       title=f"Joint positions — {name}")
        plot_errors(traj, tmp / "errors.png", joint_types=joint_types,
                    title=f"Position errors — {name}")
        plot_torques(traj, tmp / "torques.png", joint_types=joint_types,
                     title=f"Applied joint torques and forces — {name}")
        out.mkdir(parents=True, exist_ok=True)
        written = {}
        for file_name in SIMULATION_FILES:
            os.replace(tmp / file_name, out / file_name)
            written[file_name] = out / file_name
        return written
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
