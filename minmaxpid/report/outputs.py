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
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .plots import plot_errors, plot_positions, plot_torques

if TYPE_CHECKING:
    from ..discretize import Trajectory
    from ..problem import Problem

__all__ = ["SIMULATION_FILES", "json_ready", "trajectory_columns", "write_json",
           "write_simulation", "write_trajectory_csv", "write_tree"]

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


def trajectory_columns(n: int, filtered: bool = False) -> list[str]:
    """Header of trajectory.csv for n joints (with the measurement filter's outputs m_p, m_v
    after v when ``filtered``)."""
    names = ["t"]
    prefixes = ("q", "dq", "v") + (("mp", "mv") if filtered else ()) + ("u", "tau")
    for prefix in prefixes:
        names += [f"{prefix}{j + 1}" for j in range(n)]
    return names


def write_trajectory_csv(path: Path, traj: "Trajectory", fault_channels=()) -> None:
    """t [s], q, q̇, v (integrator), [m_p, m_v (filtered readings)], u (PID part), τ (applied)
    per joint; N+1 rows. With the measurement filter the state x has 5n entries and its last 2n
    (m_p, m_v) are written after v, so the file holds the whole state.

    With ``fault_channels`` (names), one column per fault channel follows; its last row is nan
    (φ_N is not defined: φ_i acts on [t_i, t_{i+1})).
    """
    filtered = traj.x.shape[1] == 5 * traj.n
    columns = [traj.t, traj.q, traj.dq, traj.v] + ([traj.x[:, 3 * traj.n:]] if filtered else []) \
        + [traj.u, traj.tau]
    if fault_channels:
        columns.append(np.vstack([traj.phi, np.full((1, traj.phi.shape[1]), np.nan)]))
    table = np.column_stack(columns)
    # repr() is the shortest text that reads back as the same float64: exact and readable.
    lines = [",".join(trajectory_columns(traj.n, filtered) + list(fault_channels))]
    lines += [",".join(map(repr, row)) for row in table.tolist()]
    path.write_text("\n".join(lines) + "\n", encoding="ascii")


def write_tree(out_dir: str | os.PathLike, build: Callable[[Path], None],
               stale: tuple[str, ...] = ()) -> list[Path]:
    """Run ``build(tmp)`` in a fresh folder beside ``out_dir``, then move every file it wrote
    into ``out_dir`` (same relative paths, each with an atomic ``os.replace``).

    A failure in ``build`` leaves ``out_dir`` as it was. Names in ``stale`` (relative paths) that
    the build did not write are removed from ``out_dir``, so no file of an earlier run is left
    looking like this run's. Returns the final paths.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"output path {out} exists and is not a directory")
    parent = out.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=parent))
    try:
        build(tmp)
        files = sorted(f.relative_to(tmp) for f in tmp.rglob("*") if f.is_file())
        written = []
        for rel in files:
            (out / rel).parent.mkdir(parents=True, exist_ok=True)
            os.replace(tmp / rel, out / rel)
            written.append(out / rel)
        for rel in stale:
            if Path(rel) not in files and (out / rel).is_file():
                (out / rel).unlink()
        return written
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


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
    def build(tmp: Path) -> None:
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

    written = write_tree(out_dir, build)
    return {path.name: path for path in written}
