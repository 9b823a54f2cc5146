"""Robot models (eq. 1 of the paper) and the model constants of Properties 2–4.

Every model follows the calling convention of :mod:`minmaxpid.robots.base`:
``M(q) [n, n]``, ``C(q, dq) [n, n]``, ``Cqd(q, dq) [n]``, ``g(q) [n]``.

Built-in models, by registry name (see :func:`make_robot`):

    "cylindrical_3dof"   CylindricalRobot, the paper's RPP robot, eqs. (94)–(97), Table 2
    "planar_2link"       Planar2LinkRobot, two-link arm in a vertical plane (Spong et al. §7.4.2)

Any other manipulator: :class:`LagrangianRobot` from its kinetic and potential energies.
"""

from __future__ import annotations

import dataclasses
import numbers
from typing import Mapping

from .base import Robot
from .cylindrical import CylindricalRobot
from .lagrangian import LagrangianRobot
from .planar2link import Planar2LinkRobot
from .properties import ModelConstants, model_constants

_REGISTRY: dict[str, type[Robot]] = {
    CylindricalRobot.name: CylindricalRobot,
    Planar2LinkRobot.name: Planar2LinkRobot,
}


def make_robot(model: str, parameters: Mapping[str, float] | None = None) -> Robot:
    """Build a built-in robot by name, with some of its physical parameters overridden.

    Args:
        model: "cylindrical_3dof" or "planar_2link".
        parameters: parameter name -> value (SI units, the dataclass field names, e.g.
            {"m3": 1.2, "gravity": 9.81}); missing ones keep their defaults.
    Returns:
        The validated robot.
    Raises:
        TypeError: model is not a str, parameters is not a mapping, or a value is not a real number.
        ValueError: unknown model or parameter name (the message lists the valid ones), or a value
            the model rejects (e.g. a negative mass).
    """
    if not isinstance(model, str):
        raise TypeError(f"model must be a str, got {model!r}")
    if model not in _REGISTRY:
        raise ValueError(f"unknown robot model {model!r}; known models: {sorted(_REGISTRY)}")
    cls = _REGISTRY[model]
    parameters = {} if parameters is None else parameters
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
    "Robot",
    "CylindricalRobot",
    "Planar2LinkRobot",
    "LagrangianRobot",
    "ModelConstants",
    "model_constants",
    "make_robot",
]
