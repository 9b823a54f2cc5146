"""Robot models: Properties 1–2, closed forms against generic twins, energy conservation, errors."""

import math

import numpy as np
import pytest
from helpers import (ROBOT_PARAMS, STATES, TWINS, cylindrical, model_values, quantities,
                     random_states)
from scipy.integrate import solve_ivp

from minmaxpid._jax import jax, jnp
from minmaxpid.robots import (CylindricalRobot, LagrangianRobot, LinearJointRobot, Planar2LinkRobot,
                              make_robot)



# ------------------------------------------------------------------ properties, every robot

@pytest.mark.parametrize("factory", ROBOT_PARAMS)
def test_inertia_symmetric_positive_definite(factory):
    # Property 2 (eq. 4): M(q) = M(q)ᵀ ≻ 0.
    robot = factory()
    M = model_values(robot)["M"]
    assert M.shape[1:] == (robot.n, robot.n) and M.dtype == np.float64
    np.testing.assert_allclose(M, np.swapaxes(M, 1, 2), rtol=0, atol=1e-14)
    assert np.all(np.linalg.eigvalsh(M)[:, 0] > 0.0)


@pytest.mark.parametrize("factory", ROBOT_PARAMS)
def test_mdot_minus_2c_skew_symmetric(factory):
    # Property 1 (eq. 2), with Ṁ = Σ_i ∂M/∂q_i q̇_i by forward-mode autodiff (jax.jacfwd).
    v = model_values(factory())
    S = v["Mdot"] - 2.0 * v["C"]
    np.testing.assert_allclose(S + np.swapaxes(S, 1, 2), 0.0, atol=1e-12)


@pytest.mark.parametrize("factory", ROBOT_PARAMS)
def test_c_matrix_times_qdot_equals_cqd(factory):
    v = model_values(factory())
    np.testing.assert_allclose(np.einsum("bij,bj->bi", v["C"], v["dq"]), v["Cqd"],
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("factory", ROBOT_PARAMS)
def test_closed_form_c_equals_christoffel(factory):
    # Oracle: the base class's Christoffel C (Spong et al. eq. 7.54, from M by autodiff); for
    # models without a closed-form C that is their own C, so the next test is their oracle.
    v = model_values(factory())
    np.testing.assert_allclose(v["C"], v["christoffel"], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("factory", ROBOT_PARAMS)
def test_c_equals_christoffel_of_m_by_finite_differences(factory):
    # Oracle independent of every model's C and of autodiff: eq. 7.54 on central differences
    # of M (tests/helpers.py christoffel_by_differences); agreement to the differences' error.
    v = model_values(factory())
    scale = max(1.0, float(np.abs(v["C"]).max()))
    np.testing.assert_allclose(v["C"], v["christoffel_fd"], rtol=0, atol=1e-9 * scale)  # seen 1e-11


@pytest.mark.parametrize("factory", ROBOT_PARAMS)
def test_kinetic_energy_is_quadratic_form_of_m(factory):
    # T = ½ q̇ᵀ M(q) q̇; for the cylindrical robot T is eqs. (85)–(88) and M is eqs. (94)–(95).
    v = model_values(factory())
    quad = 0.5 * np.einsum("bi,bij,bj->b", v["dq"], v["M"], v["dq"])
    np.testing.assert_allclose(v["T"], quad, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("factory", ROBOT_PARAMS)
def test_energy_conserved_without_input(factory):
    # Independent physics check: with u = 0, E = T + U is constant along solutions of eq. (1)
    # (this needs g = ∂U/∂q and q̇ᵀ(½Ṁ − C)q̇ = 0). SciPy DOP853 at rtol 1e-11 integrates STATES
    # copies at once; q̈ = M⁻¹(−C q̇ − g) is solved in NumPy from the model's M, C q̇, g.
    robot = factory()
    n, fun = robot.n, quantities(robot)
    q0, dq0 = random_states(robot, 6, STATES)

    def evaluate(x):
        q, dq = x.reshape(2, STATES, n)
        out = fun(q, dq)
        ddq = np.linalg.solve(np.asarray(out["M"]), -np.asarray(out["Cqd"] + out["g"])[..., None])
        return np.concatenate([dq, ddq[..., 0]]).ravel(), np.asarray(out["T"] + out["U"])

    sol = solve_ivp(lambda t, x: evaluate(x)[0], (0.0, 0.5), np.concatenate([q0, dq0]).ravel(),
                    method="DOP853", rtol=1e-11, atol=1e-11, t_eval=np.linspace(0.0, 0.5, 6))
    assert sol.success
    E = np.array([evaluate(x)[1] for x in sol.y.T])  # [time, STATES]
    scale = np.maximum(1.0, np.max(np.abs(E), axis=0))
    assert np.all(np.max(np.abs(E - E[0]), axis=0) <= 1e-8 * scale)


# ------------------------------------------------------------------ reference twins

@pytest.mark.parametrize("closed, generic", TWINS)
def test_closed_form_equals_lagrangian_twin(closed, generic):
    # Cylindrical: eqs. (94)–(97) vs Euler–Lagrange (93) of the energies (85)–(92).
    # Planar arm: Spong et al. §7.4.2 vs energies of rigid links written from the kinematics.
    a, b = model_values(closed()), model_values(generic())
    np.testing.assert_array_equal(a["q"], b["q"])  # same joint types, so the same states
    for name in ("M", "Cqd", "C", "g", "T", "U"):
        np.testing.assert_allclose(a[name], b[name], rtol=1e-12, atol=1e-12, err_msg=name)


def test_cylindrical_values_of_eqs_94_to_97():
    # Hand evaluation of eqs. (95)–(97) with Table 2 at q3 = 0.1 m, q̇1 = 2, q̇3 = −1:
    # M11 = 0.1 + 0.15 + 0.25 + (0.4 + 0.09)/3 + 1.3·0.1 + 0.01 = 0.80333…; h = 1.3 + 0.2 = 1.5.
    robot = cylindrical()
    # One state, repeated to the batch shape of the compiled `quantities` (no new compilation).
    q = np.tile([0.7, -0.2, 0.1], (STATES, 1))
    dq = np.tile([2.0, 0.5, -1.0], (STATES, 1))
    v = {k: np.asarray(a)[0] for k, a in quantities(robot)(q, dq).items()}
    np.testing.assert_allclose(v["M"], np.diag([0.5 + 0.49 / 3 + 0.14, 3.5, 1.0]), atol=1e-15)
    np.testing.assert_allclose(v["Cqd"], [1.5 * 2.0 * -1.0, 0.0, -0.5 * 1.5 * 4.0], atol=1e-15)
    np.testing.assert_allclose(v["g"], [0.0, 9.81 * 3.5, 0.0], atol=1e-14)
    assert robot.joint_types == ("revolute", "prismatic", "prismatic")


# ------------------------------------------------------------------ registry

def test_make_robot_builds_registered_models():
    assert make_robot("cylindrical_3dof") == CylindricalRobot()
    arm = make_robot("planar_2link", {"m2": 2.0, "lc2": 0.3})
    assert isinstance(arm, Planar2LinkRobot) and arm.m2 == 2.0 and arm.lc2 == 0.3
    assert hash(arm) == hash(Planar2LinkRobot(m2=2.0, lc2=0.3))  # robots key caches
    assert make_robot("cylindrical_3dof", {"m3": 2}).parameters()["m3"] == 2.0


@pytest.mark.parametrize("model, parameters, error, match", [
    ("scara", None, ValueError, r"unknown robot model 'scara'.*cylindrical_3dof.*planar_2link"),
    ("planar_2link", {"mass": 1.0}, ValueError, r"unknown parameter 'mass'.*valid.*'lc1'"),
    ("cylindrical_3dof", {"g": 9.81}, ValueError, r"unknown parameter 'g'.*'gravity'"),
    ("planar_2link", {"m1": "1.0"}, TypeError, r"'m1'.*real number.*str"),
    ("planar_2link", {"m1": True}, TypeError, r"'m1'.*real number.*bool"),
    ("planar_2link", [("m1", 1.0)], TypeError, r"parameters must be a mapping"),
    (3, None, TypeError, r"model must be a str, got 3"),
    ("cylindrical_3dof", {"m3": -1.0}, ValueError, r"m3 must be a finite positive number, got -1.0"),
])
def test_make_robot_rejects_bad_input(model, parameters, error, match):
    with pytest.raises(error, match=match):
        make_robot(model, parameters)


# ------------------------------------------------------------------ validation

@pytest.mark.parametrize("cls, kwargs, error, match", [
    (CylindricalRobot, {"m2": -1.0}, ValueError, r"m2 must be a finite positive number, got -1.0"),
    (CylindricalRobot, {"L3": math.nan}, ValueError, r"L3 must be a finite positive number, got nan"),
    (CylindricalRobot, {"I1": 0.0}, ValueError, r"I1 must be a finite positive number, got 0.0"),
    (CylindricalRobot, {"LA": math.inf}, ValueError, r"LA must be a finite positive number, got inf"),
    (CylindricalRobot, {"gravity": -9.81}, ValueError, r"gravity must be .*non-negative.*-9.81"),
    (CylindricalRobot, {"m3": "heavy"}, TypeError, r"m3 must be a number, got 'heavy'"),
    (Planar2LinkRobot, {"l1": math.nan}, ValueError, r"l1 must be a finite positive number, got nan"),
    (Planar2LinkRobot, {"m2": -0.5}, ValueError, r"m2 must be a finite positive number, got -0.5"),
    (Planar2LinkRobot, {"lc2": 1.5}, ValueError, r"lc2 must not exceed l2 = 1.0, got lc2 = 1.5"),
    (Planar2LinkRobot, {"gravity": math.nan}, ValueError, r"gravity must be finite, got nan"),
    (LinearJointRobot, {"m": 0.0}, ValueError, r"m must be a finite positive number, got 0.0"),
])
def test_model_parameters_validated(cls, kwargs, error, match):
    with pytest.raises(error, match=match):
        cls(**kwargs)


def _T1(q, dq):
    return 0.5 * dq[0] ** 2


def _U1(q):
    return jnp.cos(q[0])


@pytest.mark.parametrize("args, kwargs, error, match", [
    ((None, _U1, 1), {}, TypeError, r"T must be a callable, got None"),
    ((_T1, 3.0, 1), {}, TypeError, r"U must be a callable, got 3.0"),
    ((_T1, _U1, 1.5), {}, TypeError, r"n_dof must be an int, got 1.5"),
    ((_T1, _U1, 0), {}, ValueError, r"n_dof must be a positive int, got 0"),
    ((_T1, _U1, 1), {"joint_types": ("revolute", "prismatic")}, ValueError,
     r"joint_types must have length n_dof = 1"),
    ((_T1, _U1, 1), {"joint_types": ("spherical",)}, ValueError,
     r"joint_types entries must be one of .*got 'spherical'"),
    ((lambda q, dq: dq, _U1, 1), {}, ValueError,
     r"T\(q, dq\) must return a scalar, got shape \(1,\)"),
    ((_T1, lambda q: jnp.log(q[0]), 1), {}, ValueError, r"U\(q\) must be finite.*-inf"),
    ((lambda q, dq: -dq[0] ** 2, _U1, 1), {}, ValueError, r"M\(0\).*positive definite.*-2.0"),
    ((lambda q, dq: dq[0] * dq[1], _U1, 2), {}, ValueError, r"M\(0\).*positive definite"),
    ((lambda q, dq: dq @ jnp.ones(3), _U1, 2), {}, ValueError, r"T\(q, dq\) failed at q = dq = 0"),
])
def test_lagrangian_robot_validated(args, kwargs, error, match):
    with pytest.raises(error, match=match):
        LagrangianRobot(*args, **kwargs)


def test_lagrangian_pendulum_docstring_example():
    # The docstring's example: a point-mass pendulum, q from the downward vertical, g = m g l sin q.
    m, l, g = 1.0, 0.5, 9.81
    pendulum = LagrangianRobot(lambda q, dq: 0.5 * m * l**2 * dq[0] ** 2,
                               lambda q: -m * g * l * jnp.cos(q[0]), n_dof=1)
    q = jnp.array([0.3])
    np.testing.assert_allclose(jax.jit(pendulum.g)(q), [m * g * l * math.sin(0.3)], rtol=1e-15)
    np.testing.assert_allclose(jax.jit(pendulum.M)(q), [[m * l**2]], rtol=1e-15)
    assert pendulum.n == 1 and pendulum.joint_types == ("revolute",)
    assert pendulum.name == "lagrangian"
