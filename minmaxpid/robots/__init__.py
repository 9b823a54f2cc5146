"""Robot models (eq. 1 of the paper) and the model constants of Properties 2–4.

Every model follows the calling convention of :mod:`minmaxpid.robots.base`:
``M(q) [n, n]``, ``C(q, dq) [n, n]``, ``Cqd(q, dq) [n]``, ``g(q) [n]``.

Built-in models, by registry name (see :func:`make_robot`):

    "cylindrical_3dof"       CylindricalRobot, the paper's RPP robot, eqs. (94)–(97), Table 2
    "planar_2link"           Planar2LinkRobot, two-link arm in a vertical plane (Spong §7.4.2)
    "linear_joint"           LinearJointRobot, one mass on a horizontal prismatic joint (a linear
                             loop: the model to check the tool against linear theory)
    "cylindrical_3dof_urdf"  the paper's robot from its URDF (rigid-body algorithms)
    "puma560"                the PUMA 560, Corke & Armstrong-Hélouvry parameters (standard DH)
    "ur5"                    a 6-DOF UR5-class arm from its URDF (published inertials)

Any other manipulator: :func:`urdf_robot` (a URDF file), :func:`dh_robot` (a DH table) or
:class:`LagrangianRobot` (its kinetic and potential energies).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
from typing import Mapping

from .base import Robot
from .chain import Chain, Inertial, Joint
from .cylindrical import CylindricalRobot
from .dh import DHLink, dh_chain
from .lagrangian import LagrangianRobot
from .linear_joint import LinearJointRobot
from .planar2link import Planar2LinkRobot
from .properties import ModelConstants, model_constants
from .puma560 import puma560
from .rigid_body import RigidBodyRobot
from .urdf import load_urdf, packaged_urdf, urdf_robot

_REGISTRY: dict[str, type[Robot]] = {
    CylindricalRobot.name: CylindricalRobot,
    Planar2LinkRobot.name: Planar2LinkRobot,
    LinearJointRobot.name: LinearJointRobot,
}


# Models built from data files or tables: one cached instance each (robots key jit caches).
def _cylindrical_urdf() -> RigidBodyRobot:
    # The URDF needs finite efforts (urdfdom refuses prismatic joints without); the paper gives
    # none, so they are lifted here to match CylindricalRobot (effort_limits None) exactly.
    chain = load_urdf(packaged_urdf("cylindrical_3dof"), name="cylindrical_3dof_urdf")
    joints = tuple(dataclasses.replace(j, effort=math.inf) for j in chain.joints)
    return RigidBodyRobot(dataclasses.replace(chain, joints=joints))


_BUILT = {
    "cylindrical_3dof_urdf": _cylindrical_urdf,
    "puma560": puma560,
    "ur5": lambda: urdf_robot(packaged_urdf("ur5")),
}


@functools.cache
def _built(model: str) -> Robot:
    return _BUILT[model]()


def dh_robot(links, *, convention: str = "standard", name: str = "dh_robot",
             gravity=(0.0, 0.0, -9.81)) -> RigidBodyRobot:
    """A robot from a DH table: ``RigidBodyRobot(dh_chain(links, ...))`` (see :mod:`.dh`)."""
    return RigidBodyRobot(dh_chain(links, convention=convention, name=name, gravity=gravity))


def make_robot(model: str, parameters: Mapping[str, float] | None = None) -> Robot:
    """Build a built-in robot by name, with some of its physical parameters overridden.

    Args:
        model: a name of the module docstring's list.
        parameters: parameter name -> value (SI units, the dataclass field names, e.g.
            {"m3": 1.2, "gravity": 9.81}); missing ones keep their defaults. The models built
            from a URDF or DH table take none (edit the file or table instead).
    Returns:
        The validated robot.
    Raises:
        TypeError: model is not a str, parameters is not a mapping, or a value is not a real number.
        ValueError: unknown model or parameter name (the message lists the valid ones), or a value
            the model rejects (e.g. a negative mass).
    """
    if not isinstance(model, str):
        raise TypeError(f"model must be a str, got {model!r}")
    if model not in _REGISTRY and model not in _BUILT:
        raise ValueError(f"unknown robot model {model!r}; known models: "
                         f"{sorted([*_REGISTRY, *_BUILT])}")
    parameters = {} if parameters is None else parameters
    if model in _BUILT:
        if parameters:
            raise ValueError(f"robot model {model!r} takes no parameters (it is built from a "
                             f"URDF file or DH table), got {sorted(parameters)}")
        return _built(model)
    cls = _REGISTRY[model]
    if not isinstance(parameters, Mapping):
        raise TypeError(f"parameters must be a mapping of name -> number, got {parameters!r}")
    valid = [f.name for f in dataclasses.fields(cls)]
    for key, value in parameters.items():
        if key not in valid:
            raise ValueError(f"unknown parameter {key!r} for robot model {model!r}; "
                             f"valid parameters: {valid}")
        # bool is an int subclass, and a string such as "1.5" would pass float(): refuse both.
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise TypeError(f"parameter {key!r} of robot model {model!r} must be a real number, "
                            f"got {value!r} of type {type(value).__name__}")
    return cls(**{k: float(v) for k, v in parameters.items()})


__all__ = [
    "Chain",
    "DHLink",
    "Inertial",
    "Joint",
    "RigidBodyRobot",
    "dh_chain",
    "dh_robot",
    "load_urdf",
    "puma560",
    "urdf_robot",
    "Robot",
    "CylindricalRobot",
    "Planar2LinkRobot",
    "LinearJointRobot",
    "LagrangianRobot",
    "ModelConstants",
    "model_constants",
    "make_robot",
]
