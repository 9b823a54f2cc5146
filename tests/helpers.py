"""Shared catalogues for the test suite: the robots, and random states to evaluate them at.

``ROBOTS`` lists (id, factory) pairs; tests parametrise over it (``ROBOT_PARAMS``). Factories are
cached so that every test sees the same robot object, and jit caches keyed on the (hashable)
robot are shared across tests. ``TWINS`` pairs each closed-form model with a generic
:class:`LagrangianRobot` built from energies written independently of the closed form.
"""

from __future__ import annotations

import contextlib
import functools
import io
import math
import os

import numpy as np
import pytest

from minmaxpid._jax import jax, jnp
from minmaxpid.robots import CylindricalRobot, LagrangianRobot, LinearJointRobot, Planar2LinkRobot
from minmaxpid.robots.base import PRISMATIC, Robot

# A planar arm with every parameter different, so that a swapped pair (lc1 ↔ lc2, I1 ↔ I2 …)
# cannot pass unnoticed, as it would with the symmetric textbook defaults.
ASYMMETRIC_ARM = dict(m1=1.3, m2=0.7, l1=0.9, l2=0.6, lc1=0.4, lc2=0.25, I1=0.09, I2=0.02,
                      gravity=9.81)


@functools.cache
def cylindrical() -> CylindricalRobot:
    return CylindricalRobot()  # Table 2


@functools.cache
def planar_default() -> Planar2LinkRobot:
    return Planar2LinkRobot()


@functools.cache
def planar_asymmetric() -> Planar2LinkRobot:
    return Planar2LinkRobot(**ASYMMETRIC_ARM)


@functools.cache
def lagrangian_cylindrical() -> LagrangianRobot:
    """The cylindrical robot from the energies of Appendix B, eqs. (85)–(92)."""
    ref = cylindrical()
    return LagrangianRobot(ref.kinetic_energy, ref.potential_energy, 3, ref.joint_types,
                           name="lagrangian_cylindrical")


def planar_energies(arm: Planar2LinkRobot):
    """T(q, q̇), U(q) of a two-link arm from first principles (rigid bodies in the plane).

    Centres of mass p_c1 = lc1 (c1, s1), p_c2 = l1 (c1, s1) + lc2 (c12, s12), differentiated by
    hand: ṗ_c1 = lc1 q̇1 (−s1, c1), ṗ_c2 = l1 q̇1 (−s1, c1) + lc2 (q̇1 + q̇2)(−s12, c12).
    T = Σ ½ m_i |ṗ_ci|² + ½ I1 q̇1² + ½ I2 (q̇1 + q̇2)² (link 2's angle is q1 + q2), U = g Σ m_i y_ci.
    """
    def T(q, dq):
        s1, c1 = jnp.sin(q[0]), jnp.cos(q[0])
        s12, c12 = jnp.sin(q[0] + q[1]), jnp.cos(q[0] + q[1])
        w2 = dq[0] + dq[1]  # absolute angular velocity of link 2
        v1x, v1y = -arm.lc1 * dq[0] * s1, arm.lc1 * dq[0] * c1
        v2x = -arm.l1 * dq[0] * s1 - arm.lc2 * w2 * s12
        v2y = arm.l1 * dq[0] * c1 + arm.lc2 * w2 * c12
        return (0.5 * arm.m1 * (v1x**2 + v1y**2) + 0.5 * arm.m2 * (v2x**2 + v2y**2)
                + 0.5 * arm.I1 * dq[0] ** 2 + 0.5 * arm.I2 * w2**2)

    def U(q):
        y1 = arm.lc1 * jnp.sin(q[0])
        y2 = arm.l1 * jnp.sin(q[0]) + arm.lc2 * jnp.sin(q[0] + q[1])
        return arm.gravity * (arm.m1 * y1 + arm.m2 * y2)

    return T, U


@functools.cache
def lagrangian_planar() -> LagrangianRobot:
    T, U = planar_energies(planar_asymmetric())
    return LagrangianRobot(T, U, 2, name="lagrangian_planar")


@functools.cache
def linear_joint_model() -> LinearJointRobot:
    return LinearJointRobot(2.5)


@functools.cache
def lagrangian_linear_joint() -> LagrangianRobot:
    return LagrangianRobot(lambda q, dq: 0.5 * 2.5 * dq[0] ** 2, lambda q: 0.0 * q[0], 1,
                           name="lagrangian_linear_joint", joint_types=("prismatic",))


ROBOTS = [
    ("cylindrical_3dof", cylindrical),
    ("linear_joint", linear_joint_model),
    ("planar_2link_asymmetric", planar_asymmetric),  # covers the closed form better than defaults
    ("lagrangian_cylindrical", lagrangian_cylindrical),
    ("lagrangian_planar", lagrangian_planar),
]
ROBOT_PARAMS = [pytest.param(factory, id=name) for name, factory in ROBOTS]

# (closed form, generic twin built from independently written energies)
TWINS = [
    pytest.param(cylindrical, lagrangian_cylindrical, id="cylindrical_eqs94-97_vs_eqs85-92"),
    pytest.param(planar_asymmetric, lagrangian_planar, id="planar_spong_vs_first_principles"),
    pytest.param(linear_joint_model, lagrangian_linear_joint, id="linear_joint_vs_energies"),
]


def region_box(robot: Robot) -> np.ndarray:
    """The default region of model_constants: [−π, π] rad revolute, [−1, 1] m prismatic, [n, 2]."""
    return np.array([(-1.0, 1.0) if t == PRISMATIC else (-math.pi, math.pi)
                     for t in robot.joint_types])


def random_states(robot: Robot, seed: int, count: int, *, speed: float = 2.0):
    """Random (q, q̇), uniform on the default region and on [−speed, speed]ⁿ; two [count, n]."""
    rng = np.random.default_rng(seed)
    box = region_box(robot)
    q = box[:, 0] + (box[:, 1] - box[:, 0]) * rng.random((count, robot.n))
    dq = speed * (2.0 * rng.random((count, robot.n)) - 1.0)
    return q, dq


@functools.cache
def quantities(robot: Robot):
    """jit(vmap(...)) of every model quantity: (q, q̇) [B, n] -> dict of arrays, one per robot.

    Keys: M, C, christoffel (the base class's C from M; C itself where the model has no closed
    form), Mdot = Σ_i ∂M/∂q_i q̇_i (jax.jacfwd) [B, n, n]; Cqd, g [B, n]; T, U [B]. One compiled
    function serves all tests of a robot: compiling costs far more than evaluating.
    """
    closed_form_c = type(robot).C is not Robot.C

    def one(q, dq):
        out = dict(M=robot.M(q), C=robot.C(q, dq), Mdot=jax.jacfwd(robot.M)(q) @ dq,
                   Cqd=robot.Cqd(q, dq), g=robot.g(q), Jg=jax.jacfwd(robot.g)(q),
                   T=robot.kinetic_energy(q, dq), U=robot.potential_energy(q))
        out["christoffel"] = Robot.C(robot, q, dq) if closed_form_c else out["C"]
        return out

    return jax.jit(jax.vmap(one))


STATES = 16  # random states per robot in model_values


@functools.cache
def model_values(robot: Robot, seed: int = 0) -> dict[str, np.ndarray]:
    """:func:`quantities` at STATES random states (also keys q, dq [STATES, n]), as NumPy,
    and ``christoffel_fd``: C from central differences of M (:func:`christoffel_by_differences`)."""
    q, dq = random_states(robot, seed, STATES)
    out = quantities(robot)(q, dq)
    return dict(q=q, dq=dq, christoffel_fd=christoffel_by_differences(robot, q, dq),
                **{k: np.asarray(v) for k, v in out.items()})


def christoffel_by_differences(robot: Robot, q: np.ndarray, dq: np.ndarray,
                               h: float = 1e-5) -> np.ndarray:
    """C(q, q̇) [B, n, n] from M alone, independently of any model's C and of autodiff:
    C_kj = Σ_i ½(∂M_kj/∂q_i + ∂M_ki/∂q_j − ∂M_ij/∂q_k) q̇_i (Spong et al. eq. 7.54), with ∂M/∂q_i
    by central differences of step h (truncation O(h²) ≈ 1e-10, round-off ≈ 1e-11 relative)."""
    B, n = q.shape
    M = jax.jit(jax.vmap(robot.M))
    eye = np.eye(n)
    dM = np.stack([(np.asarray(M(q + h * eye[i])) - np.asarray(M(q - h * eye[i]))) / (2 * h)
                   for i in range(n)], axis=1)  # [B, i, k, j] = ∂M_kj/∂q_i
    c = 0.5 * (dM + np.transpose(dM, (0, 3, 2, 1)) - np.transpose(dM, (0, 2, 1, 3)))
    # c[b, i, k, j] = ½(∂_i M_kj + ∂_j M_ki − ∂_k M_ij)
    return np.einsum("bikj,bi->bkj", c, dq)


# The synthesis tests share one small game (the paper's robot on a short horizon, τ = 1 ms),
# so that its compiled sweep serves every test module.
EXAMPLES = __import__("pathlib").Path(__file__).resolve().parent.parent / "examples"
SMALL_HORIZON = (0.3, 300)


@functools.cache
def small_game(preset: str = "robust"):
    from minmaxpid import Horizon, load_problem
    from minmaxpid.synthesis import Game
    problem = load_problem(EXAMPLES / "paper.toml").replace(horizon=Horizon(*SMALL_HORIZON))
    return Game.from_preset(problem, preset)


# The modules whose tests synthesise on the linear joint (joint_game, the packaged model) carry
# ``pytestmark = LINEAR_JOINT``: on one xdist worker they share its compiled functions (about
# 30 s of compiling per module otherwise; tests/conftest.py leaves their group alone).
LINEAR_JOINT = pytest.mark.xdist_group("linear_joint")


@functools.cache
def joint_game(preset: str = "robust"):
    """One linear joint (m = 2 kg, no gravity): a small, well-posed game for the solver tests.

    The packaged ``linear_joint`` model, so that a problem file naming it (tests/test_curve.py)
    builds an equal loop and reuses these tests' compiled functions in the same process."""
    from minmaxpid import Gains, Horizon, Problem, Task
    from minmaxpid.synthesis import Game
    problem = Problem(LinearJointRobot(2.0), Task([0.0], [0.5]), Gains([100.0], [30.0], [20.0]),
                      horizon=Horizon(4.0, 400))
    return Game.from_preset(problem, preset)


def first_scenarios(path, count: int = 3):
    """A copy of the packaged scenario file with its first ``count`` scenarios and its
    [monte_carlo] table at ``path`` (the CLI tests' validations: the wiring is what they test,
    each scenario costs four simulations, tests/test_scenarios.py covers the whole file)."""
    packaged = (EXAMPLES.parent / "minmaxpid" / "data" / "scenarios.toml").read_text()
    heads = [i for i in range(len(packaged)) if packaged.startswith("[[scenario]]", i)]
    path.write_text(packaged[:heads[count]] + packaged[packaged.index("[monte_carlo]"):])
    return path


def subprocess_env(**extra) -> dict:
    """os.environ with this checkout first on PYTHONPATH (a subprocess imports the code under
    test, not an installed copy), and ``extra`` over it."""
    root = str(EXAMPLES.parent)
    path = os.pathsep.join([root] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH")
                                     else []))
    return {**os.environ, "PYTHONPATH": path, **extra}


def run_main(argv) -> tuple[int, str, str]:
    """The CLI's ``main`` on ``argv`` (any objects, str()-ed): (exit code, stdout, stderr)."""
    from minmaxpid.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def affinity(progress=None) -> list[int]:
    """The cores this process may run on (tests/test_background.py calls it in a child)."""
    return sorted(os.sched_getaffinity(0))


def pid(progress=None) -> int:
    """This process's id (tests/test_background.py: which process ran a call)."""
    return os.getpid()
