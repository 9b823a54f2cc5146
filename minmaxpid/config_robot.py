"""The [robot] table of a problem file: a built-in model with its [robot.parameters], a URDF
file, or a [robot.dh] table (:mod:`minmaxpid.config` reads the rest of the document).

:class:`RobotTables` is a part of the config builder: its methods use the builder's ``get``,
``number``, ``numeric``, ``wrap`` and ``fail``, so their errors name the file, the table, the key
and the value as every other table's do.
"""

from __future__ import annotations

from collections.abc import Mapping

from .robots import DHLink, dh_robot, make_robot, urdf_robot

__all__ = ["RobotTables"]


class RobotTables:
    """The [robot] table's readers (a mix-in of the config builder)."""

    def robot(self):
        given = [key for key in ("model", "urdf", "dh") if self.get("robot", key) is not None]
        if len(given) != 1:
            raise self.fail("[robot]", "needs exactly one of model (a built-in robot), urdf (a "
                            "URDF file) or a [robot.dh] table" + (f", got {', '.join(given)}"
                                                                 if given else ""))
        extra = [k for k in ("name", "gravity") if self.get("robot", k) is not None]
        if given == ["model"] and extra:
            raise self.fail("[robot]", f"{extra[0]} applies to urdf and [robot.dh] robots only; "
                            f"a built-in model sets its own")
        if given == ["urdf"]:
            return self.urdf_robot()
        if given == ["dh"]:
            return self.dh_robot()
        model = self.get("robot", "model")
        if not isinstance(model, str):
            raise self.fail("[robot]", f"model must be a string naming the robot model, "
                            f"got {model!r}")
        # Build the default robot first, so an unknown model is blamed on [robot] and a bad
        # parameter on [robot.parameters].
        self.wrap("[robot] model:", make_robot, model, None)
        params = self.get("robot", "parameters")
        if params is None:
            return make_robot(model, None)
        if not isinstance(params, Mapping):
            raise self.fail("[robot]", f"parameters must be a table, got {params!r}")
        values = {key: self.number("[robot.parameters]", key, v) for key, v in params.items()}
        return self.wrap("[robot.parameters]", make_robot, model, values)

    def _gravity(self, where: str):
        value = self.get("robot", "gravity")
        if value is None:
            return (0.0, 0.0, -9.81)
        if not isinstance(value, list) or len(value) != 3:
            raise self.fail(where, f"gravity must be a list of 3 numbers (m/s², base frame), "
                            f"got {value!r}")
        return tuple(self.numeric(where, "gravity", value))

    def _name(self, where: str, default: str | None):
        name = self.get("robot", "name")
        if name is not None and (not isinstance(name, str) or not name):
            raise self.fail(where, f"name must be a non-empty string, got {name!r}")
        return default if name is None else name

    def urdf_robot(self):
        where = "[robot]"
        urdf = self.get("robot", "urdf")
        if not isinstance(urdf, str) or not urdf:
            raise self.fail(where, f"urdf must be the path of a URDF file, got {urdf!r}")
        if self.get("robot", "parameters") is not None:
            raise self.fail(where, "parameters apply to built-in models; edit the URDF instead")
        path = self.base_dir / urdf
        if not path.is_file():
            raise self.fail(where, f"urdf = {urdf!r}: file not found ({path})")
        return self.wrap(f"{where} urdf = {urdf!r}:", urdf_robot, path,
                         name=self._name(where, None), gravity=self._gravity(where))

    def dh_robot(self):
        where = "[robot.dh]"
        table = self.get("robot", "dh")
        if not isinstance(table, Mapping):
            raise self.fail("[robot]", f"dh must be a table [robot.dh], got {table!r}")
        unknown = [k for k in table if k not in ("convention", "links")]
        if unknown:
            raise self.fail(where, f"unknown key {unknown[0]!r}; valid keys: convention, links")
        convention = table.get("convention", "standard")
        rows = table.get("links")
        if not isinstance(rows, list) or not rows or not all(isinstance(r, Mapping) for r in rows):
            raise self.fail(where, "needs [[robot.dh.links]] tables, one per joint")
        links = []
        for i, row in enumerate(rows, start=1):
            at = f"[[robot.dh.links]] {i}"
            values = {k: (v if k in ("kind", "name") else self.numeric(at, k, v))
                      for k, v in row.items()}
            if isinstance(values.get("qlim"), list):
                values["qlim"] = tuple(values["qlim"])
            links.append(self.wrap(at, DHLink, **values))
        return self.wrap(where, dh_robot, links, convention=convention,
                         name=self._name(where, "dh_robot"), gravity=self._gravity(where))
