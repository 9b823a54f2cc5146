"""The URDF and DH robots everywhere in the tool: registry, config tables, example configs,
the CLI, and the model constants of Properties 2–4."""

import json
import textwrap

import numpy as np
import pytest

import minmaxpid as mmp
from minmaxpid._jax import jax
from minmaxpid.cli import main
from minmaxpid.config import ConfigError, load_problem
from minmaxpid.robots import CylindricalRobot, make_robot, model_constants
from minmaxpid.robots.urdf import packaged_urdf

from helpers import ASYMMETRIC_ARM

RNG = np.random.default_rng(5)


def test_registry_builds_each_model_once():
    for model, n in (("puma560", 6), ("ur5", 6), ("cylindrical_3dof_urdf", 3)):
        robot = make_robot(model)
        assert robot.n == n and make_robot(model) is robot  # one instance: shared jit caches
    with pytest.raises(ValueError, match="takes no parameters"):
        make_robot("ur5", {"gravity": 9.81})
    with pytest.raises(ValueError, match="known models: .*puma560"):
        make_robot("puma")


def test_cylindrical_urdf_model_is_the_closed_form():
    urdf, closed = make_robot("cylindrical_3dof_urdf"), CylindricalRobot()
    assert urdf.effort_limits is None and closed.effort_limits is None  # same Bryson weights
    for _ in range(3):
        q, dq = RNG.normal(size=3), RNG.normal(size=3)
        # Reference: eqs. (95)–(97), CylindricalRobot's closed form.
        np.testing.assert_allclose(urdf.M(q), closed.M(q), atol=1e-12)
        np.testing.assert_allclose(urdf.Cqd(q, dq), closed.Cqd(q, dq), atol=1e-12)
        np.testing.assert_allclose(urdf.g(q), closed.g(q), atol=1e-12)


def _config(tmp_path, robot_table: str, n: int) -> str:
    zeros, ones = [0.0] * n, [1.0] * n
    text = textwrap.dedent(robot_table) + textwrap.dedent(f"""
        [task]
        q0 = {zeros}
        qd = {[0.1] * n}
        [gains]
        K_P = {[20.0] * n}
        K_D = {[5.0] * n}
        K_I = {ones}
        [horizon]
        t_f = 0.2
        N = 200
        """)
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return str(path)


def test_config_takes_a_urdf_path_relative_to_the_file(tmp_path):
    (tmp_path / "arm.urdf").write_text(packaged_urdf("ur5").read_text())
    problem = load_problem(_config(tmp_path, """
        [robot]
        urdf = "arm.urdf"
        name = "my_arm"
        """, 6))
    assert problem.robot.name == "my_arm" and problem.n == 6
    assert problem.loop.n_phi == 12 and problem.k0.shape == (18,)  # 2n channels, 3n gains


def test_config_takes_a_dh_table(tmp_path):
    arm = ASYMMETRIC_ARM
    rows = "".join(f"""
        [[robot.dh.links]]
        kind = "revolute"
        a = {l}
        m = {m}
        r = [{lc - l}, 0.0, 0.0]
        I = [0.0, {I}, {I}]
        """ for l, m, lc, I in ((arm["l1"], arm["m1"], arm["lc1"], arm["I1"]),
                                (arm["l2"], arm["m2"], arm["lc2"], arm["I2"])))
    problem = load_problem(_config(tmp_path, f"""
        [robot]
        name = "planar_dh"
        gravity = [0.0, -{arm['gravity']}, 0.0]
        [robot.dh]
        convention = "standard"
        """ + rows, 2))
    reference = mmp.Planar2LinkRobot(**arm)  # Spong §7.4.2's closed form, the same arm
    for _ in range(3):
        q, dq = RNG.normal(size=2), RNG.normal(size=2)
        np.testing.assert_allclose(problem.robot.M(q), reference.M(q), atol=1e-12)
        np.testing.assert_allclose(problem.robot.Cqd(q, dq), reference.Cqd(q, dq), atol=1e-12)
        np.testing.assert_allclose(problem.robot.g(q), reference.g(q), atol=1e-12)


@pytest.mark.parametrize("table, match", [
    ('[robot]\nmodel = "ur5"\nurdf = "x.urdf"\n', "exactly one of model"),
    ('[robot]\n', "exactly one of model"),
    ('[robot]\nurdf = "missing.urdf"\n', "file not found"),
    ('[robot]\nmodel = "ur5"\ngravity = [0, 0, -9.81]\n', "urdf and \\[robot.dh\\] robots only"),
    ('[robot.dh]\nlinks = [{kind = "revolute", mass = 1.0}]\n', "\\[\\[robot.dh.links\\]\\] 1"),
    ('[robot.dh]\nlinks = [{kind = "helical"}]\n', "kind"),
])
def test_bad_robot_tables(tmp_path, table, match):
    with pytest.raises(ConfigError, match=match):
        load_problem(_config(tmp_path, table, 1))


@pytest.mark.parametrize("config", ["examples/puma560.toml", "examples/ur5.toml"])
def test_example_configs_load_and_pass_the_step_check(config):
    problem = load_problem(config)
    assert problem.n == 6 and problem.loop.n_phi == 12 and problem.k0.shape == (18,)
    problem.check_stability()  # raises UnstableStepError otherwise


def test_simulate_command_runs_a_six_joint_arm(tmp_path):
    out = tmp_path / "puma"
    assert main(["simulate", "examples/puma560.toml", "--out", str(out), "--N", "100",
                 "--t-f", "0.1"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert len(header) == 1 + 5 * 6 and summary  # t, then q, dq, v, u, tau for 6 joints


def test_model_constants_bound_the_puma_inertia():
    robot = make_robot("puma560")
    c = model_constants(robot)
    assert 0 < c.a1 <= c.a2
    M = jax.jit(robot.M)  # one compile instead of op-by-op dispatch on every call
    for _ in range(20):  # Property 2 (eq. 4) at random q of the default box
        q = RNG.uniform(-np.pi, np.pi, size=6)
        eig = np.linalg.eigvalsh(np.asarray(M(q)))
        r = np.linalg.norm(q)
        assert c.a1 <= eig[0] + 1e-9 and eig[-1] <= c.a2 + c.c2 * r + c.d2 * r * r + 1e-9
