"""``minmaxpid list models|presets|scenarios``: what the tool ships, without reading the source.

* ``models``: every built-in robot name for ``[robot] model``, its joints, and its parameters
  with their defaults (SI units) for ``[robot.parameters]``.
* ``presets``: the game presets of ``tune --preset`` and what each one sets.
* ``scenarios``: the packaged fault scenario file (its path, then its text, which documents
  itself), the set ``evaluate`` and ``validate`` use when no ``--scenarios`` file is given.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

from .cli_common import PRESETS

KINDS = ("models", "presets", "scenarios")


def _preset_text() -> dict[str, str]:
    """What each preset sets, from the numbers of synthesis.game (docs/formulation.md §10)."""
    from .synthesis.game import ROBUST_R, ROBUST_SCHEME

    return {
        "robust": (f"the default. Q = I, R = {ROBUST_R:g} diag(1/u_max^2) (Bryson's rule; u_max = 1 "
                   f"where the robot gives no effort limit), an uncertain initial state (P0 = I), "
                   f"on the consistent discretisation ({ROBUST_SCHEME.upper()}, faults held per "
                   f"step, cost on the {ROBUST_SCHEME.upper()} stages), with the config's "
                   f"[controller] filter_time"),
        "paper": ("the paper's Problem 1 taken literally: Q = R = I, no initial-state player, no "
                  "measurement filter, the config's scheme (AB4 in examples/paper.toml). "
                  "Degenerate by design: its best gains are 'do nothing', so it ends with "
                  "'no feasible mu'"),
    }


def add_list_parser(sub) -> None:
    lst = sub.add_parser(
        "list", help="list the built-in robot models, the presets or the packaged fault scenarios",
        description="Print what the tool ships: 'models' (names for [robot] model, with their "
                    "parameters and defaults), 'presets' (tune --preset), 'scenarios' (the "
                    "packaged fault scenario file: its path and its text).")
    lst.add_argument("kind", metavar="{" + ",".join(KINDS) + "}", choices=KINDS,
                     help="what to list")
    lst.set_defaults(func=cmd_list)


def _models() -> str:
    from .robots import _BUILT, _REGISTRY, make_robot

    lines = []
    for name, cls in _REGISTRY.items():
        robot = make_robot(name)
        params = ", ".join(f"{f.name} = {getattr(robot, f.name):g}"
                           for f in dataclasses.fields(cls))
        lines.append(f"{name}  ({robot.n} joints: {', '.join(robot.joint_types)})\n"
                     f"    [robot.parameters]: {params}")
    for name in _BUILT:
        lines.append(f"{name}  (built from a packaged URDF or DH table; takes no parameters)")
    lines.append("Any other robot: [robot] urdf = FILE, a [robot.dh] table, or "
                 "minmaxpid.LagrangianRobot in Python.")
    return "\n".join(lines)


def _presets() -> str:
    text = _preset_text()
    return "\n".join(f"{name}: {text[name]}" for name in PRESETS)


def _scenarios() -> str:
    from .evaluation import DEFAULT_SCENARIOS

    return f"# {DEFAULT_SCENARIOS}\n" + DEFAULT_SCENARIOS.read_text(encoding="utf-8")


def cmd_list(args: argparse.Namespace) -> int:
    text = {"models": _models, "presets": _presets, "scenarios": _scenarios}[args.kind]()
    sys.stdout.write(text.rstrip("\n") + "\n")
    return 0
