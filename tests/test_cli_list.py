"""``minmaxpid list``: the built-in models with their parameters, the presets, the packaged
scenario file. References: the robot registry (make_robot and the dataclasses' defaults), the
synthesis's PRESETS, the packaged file itself."""

from __future__ import annotations

import dataclasses

import pytest
from helpers import run_main

from minmaxpid.evaluation import DEFAULT_SCENARIOS
from minmaxpid.robots import _BUILT, _REGISTRY, make_robot
from minmaxpid.synthesis import PRESETS


def test_list_models_names_every_model_and_its_parameters():
    rc, out, _ = run_main(["list", "models"])
    assert rc == 0
    for name, cls in _REGISTRY.items():
        robot = make_robot(name)
        assert f"{name}  ({robot.n} joints" in out
        for f in dataclasses.fields(cls):
            assert f"{f.name} = {getattr(robot, f.name):g}" in out, (name, f.name)
    for name in _BUILT:
        assert f"{name}  (" in out


def test_list_presets_and_scenarios():
    rc, out, _ = run_main(["list", "presets"])
    assert rc == 0
    assert [line.split(":")[0] for line in out.splitlines()] == list(PRESETS)
    rc, out, _ = run_main(["list", "scenarios"])
    assert rc == 0
    assert out.splitlines()[0] == f"# {DEFAULT_SCENARIOS}"
    assert out.endswith(DEFAULT_SCENARIOS.read_text(encoding="utf-8").rstrip("\n") + "\n")


@pytest.mark.parametrize("argv", [["list"], ["list", "robots"]])
def test_list_refuses_a_missing_or_unknown_kind(argv):
    rc, _, err = run_main(argv)
    assert rc == 2 and "models,presets,scenarios" in err
