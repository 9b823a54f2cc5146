"""Falsification of the certificate (issue 12): CMA-ES over smooth faults in the simulator.

The oracle is a linear joint (tests/linear_joint.py) whose finite-horizon game has a closed
form: for μ above the squared L2 gain (here 2·‖G‖²_∞, ‖G‖_∞ from tests/hinf_reference.py) the
supremum over all φ ∈ L2[0, T] and δ ∈ R³ of ‖z‖² − μ(‖φ‖² + δᵀδ) from x̄0 + δ is

    J_true = x̄0ᵀ (P + P(μI − P)⁻¹P) x̄0,    P = P(0),

with P(t) the solution of the Riccati differential equation of the LQ game (Başar & Bernhard,
H∞-Optimal Control and Related Minimax Design Problems, 2nd ed. 1995, §8.2; there w is the
maximiser, here φ):

    −Ṗ = AᵀP + PA + CᵀC + (PB + CᵀD)(μI − DᵀD)⁻¹(BᵀP + DᵀC),   P(T) = 0,

the maximiser φ(t) = (μI − DᵀD)⁻¹(DᵀC + BᵀP(t)) x(t) and δ = (μI − P)⁻¹P x̄0 — integrated
here by SciPy at rtol 1e-12, nothing shared with minmaxpid. So with the true (μ, J_true) no
fault at all can break the bound, and with J* set 10 % too low one near the maximiser must;
the search is asked to find it from scratch (no start), inside a region twice the maximiser's
size.
"""

import contextlib
import functools
import importlib.util
import io
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import minmaxpid as mmp
from minmaxpid.evaluation.simulator import SimulatorOptions, simulate_scenarios
from minmaxpid.objective import Weights
from minmaxpid.validation import Certificate
from minmaxpid.validation.fault_basis import FaultBasis
from minmaxpid.validation.falsify import FalsifyOptions, falsify, require_cma

from hinf_reference import hinf_norm_hamiltonian, pid_joint_ss
from linear_joint import MASS, ROBOT
from minmaxpid.cli import main

needs_cma = pytest.mark.skipif(importlib.util.find_spec("cma") is None,
                               reason="the falsifier needs pycma: pip install 'minmaxpid[falsify]'")
GAINS = (100.0, 30.0, 20.0)
R_WEIGHT, T, N = 1e-2, 0.5, 200


def run_main(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


@functools.lru_cache(maxsize=None)
def game_reference():
    """(problem, μ, J_true, δ_true, t [M], φ_true [M, 2]) of the continuous game (docstring)."""
    problem = mmp.Problem(ROBOT, mmp.Task([0.0], [0.5]), mmp.Gains(*([g] for g in GAINS)),
                          horizon=mmp.Horizon(T, N),
                          weights=Weights(np.eye(1), R_WEIGHT * np.eye(1)))
    A, B, C, D = pid_joint_ss(MASS, *GAINS, 1.0, R_WEIGHT)
    mu = 2.0 * hinf_norm_hamiltonian(A, B, C, D) ** 2
    Ri = np.linalg.inv(mu * np.eye(2) - D.T @ D)

    def riccati(t, p):
        P = p.reshape(3, 3)
        S = P @ B + C.T @ D
        return -(A.T @ P + P @ A + C.T @ C + S @ Ri @ S.T).reshape(-1)

    ric = solve_ivp(riccati, (T, 0.0), np.zeros(9), method="DOP853", rtol=1e-12, atol=1e-14,
                    dense_output=True)
    P0 = ric.sol(0.0).reshape(3, 3)
    P0 = 0.5 * (P0 + P0.T)
    x0 = problem.x0
    assert np.linalg.eigvalsh(mu * np.eye(3) - P0).min() > 0  # the δ player has a maximum
    delta = np.linalg.solve(mu * np.eye(3) - P0, P0 @ x0)
    J = float(x0 @ (P0 + P0 @ np.linalg.solve(mu * np.eye(3) - P0, P0)) @ x0)

    def gain(t):
        return Ri @ (D.T @ C + B.T @ ric.sol(t).reshape(3, 3))

    path = solve_ivp(lambda t, x: (A + B @ gain(t)) @ x, (0.0, T), x0 + delta, method="DOP853",
                     rtol=1e-12, atol=1e-14, dense_output=True)
    t = np.linspace(0.0, T, 2001)
    phi = np.array([gain(s) @ path.sol(s) for s in t])
    return problem, mu, J, delta, t, phi


def certificate(J_scale=1.0, discretisation=0.0):
    problem, mu, J, delta, t, phi = game_reference()
    return Certificate(mu, J_scale * J, np.eye(3), phi_peak=2.0 * np.abs(phi).max(axis=0),
                       discretisation=discretisation)


def inside_region(f, cert, box):
    dense = np.linspace(0.0, T, 20001)
    peaks = np.abs(FaultBasis(game_reference()[0], cert.phi_peak, box, f.options.terms)
                   .signal(f.amplitudes, dense)).max(axis=0)
    return bool(np.all(peaks < cert.phi_peak) and np.all(np.abs(f.delta) < box))  # box > 0


@needs_cma
def test_with_the_true_bound_no_fault_breaks_it():
    """Started at the true maximiser projected on the basis (as validate starts at φ*), the
    search stays within 2 % of the bound at the supremum J_true (measured 0.36 %: the start
    itself, the best of 36), and never above it."""
    problem, mu, J, delta, t, phi = game_reference()
    cert = certificate()
    box = 2.0 * np.abs(delta)
    grid = np.arange(N) * problem.horizon.tau
    start = np.stack([np.interp(grid, t, phi[:, c]) for c in range(2)], axis=1)
    f = falsify(problem, problem.k0, cert, delta_box=box, phi_start=start, delta_start=delta,
                options=FalsifyOptions(budget=36, seed=0, sigma0=0.03))
    assert f.status == "no violation found", f.reason
    assert f.evaluations == 36 and f.generations == 3 and f.check.held and f.margin >= 0
    assert 0 <= f.relative < 0.02, f.relative
    assert f.start_violation is not None and f.violation >= f.start_violation - 1e-9 * J
    assert inside_region(f, cert, box)
    # the confirmation run's energies: the bound is J + μ(‖φ‖² + δᵀδ), ‖φ‖² in closed form
    basis = FaultBasis(problem, cert.phi_peak, box)
    assert f.check.phi2 == pytest.approx(basis.phi2(f.amplitudes), rel=1e-8)
    assert f.check.bound == pytest.approx(J + mu * (f.check.phi2 + f.delta @ f.delta), rel=1e-12)


@needs_cma
@pytest.mark.parametrize("allowance, status", [(0.0, "violated"),
                                               (1.0, "violated within discretisation allowance")])
def test_a_planted_bound_is_broken_from_scratch(allowance, status):
    """J* 10 % below the true supremum: broken from no fault (where v = −0.095), inside the
    region, in four generations (measured v = +0.032; seeds 1 and 2 also break it)."""
    problem, mu, J, delta, t, phi = game_reference()
    cert = certificate(0.9, allowance)
    box = 2.0 * np.abs(delta)
    f = falsify(problem, problem.k0, cert, delta_box=box,
                options=FalsifyOptions(budget=48, seed=0, sigma0=0.03))
    assert f.status == status, f.reason
    assert f.start_violation < 0 < f.violation and f.margin == -f.violation and f.relative < 0
    assert f.violation == pytest.approx(f.check.z2 - f.check.bound, rel=1e-12)
    assert f.search_violation > 0
    assert inside_region(f, cert, box)
    # the fault on the grid is the signal of the amplitudes; the curve ends at the energies
    assert f.phi.shape == (N + 1, 2) and f.t[-1] == pytest.approx(T)
    assert f.curve["z2"][-1] == pytest.approx(f.check.z2, rel=1e-3)
    assert f.curve["bound"][-1] == pytest.approx(f.check.bound, rel=1e-3)


@needs_cma
def test_the_same_seed_gives_the_same_search_bit_for_bit():
    problem, mu, J, delta, t, phi = game_reference()
    cert = certificate(0.8)
    box = 2.0 * np.abs(delta)
    runs = [falsify(problem, problem.k0, cert, delta_box=box,
                    options=FalsifyOptions(budget=b, popsize=4, seed=s))
            for s, b in ((3, 8), (3, 8), (4, 4))]
    a, b, c = runs
    assert a.generations == 2 and a.evaluations == 8
    assert np.array_equal(a.amplitudes, b.amplitudes) and np.array_equal(a.delta, b.delta)
    assert a.violation == b.violation and np.array_equal(a.history, b.history)
    assert not np.array_equal(a.amplitudes, c.amplitudes)


def test_the_basis_stays_in_its_region_and_knows_its_energy():
    problem = game_reference()[0]
    peaks, box = np.array([0.05, 0.5]), np.array([0.1, 0.0, 0.02])
    basis = FaultBasis(problem, peaks, box, terms=8)
    assert basis.K == 8 and basis.dim == 2 * 8 + 2  # δ_2 has no box: not searched
    assert basis.half_period >= 8 * problem.horizon.tau
    y = np.random.default_rng(1).normal(0.0, 2.0, basis.dim)
    A, d = basis.decode(y)
    dense = np.linspace(0.0, T, 40001)
    values = basis.signal(A, dense)
    assert np.all(np.abs(values).max(axis=0) < peaks)
    assert np.all(np.abs(d[[0, 2]]) < box[[0, 2]]) and d[1] == 0.0
    rows = y[:16].reshape(2, 8)
    assert np.all(basis.bound_peak(rows) >= np.abs(rows @ np.cos(
        np.pi * np.outer(np.arange(8), dense / T))).max(axis=1))
    resp = simulate_scenarios(problem, problem.k0, [basis.scenario(A, "x")],
                              options=SimulatorOptions(rtol=1e-11, atol=1e-13))[0]
    assert np.sum(resp.energy["phi"]) == pytest.approx(basis.phi2(A), rel=1e-9)
    assert np.abs(resp.phi - basis.signal(A, resp.t)).max() < 1e-12
    # a fault in the span, inside 95 % of the region, is encoded and decoded back
    grid = np.arange(N) * problem.horizon.tau
    target = np.stack([0.02 * np.cos(np.pi * grid / T), 0.1 - 0.2 * np.cos(3 * np.pi * grid / T)],
                      axis=1)
    back, d = basis.decode(basis.encode(target, np.array([0.05, 0.3, -0.01])))
    assert np.abs(basis.signal(back, grid) - target).max() < 1e-10
    assert d == pytest.approx([0.05, 0.0, -0.01], rel=1e-12)
    # few steps: no term shorter than 8 steps
    short = problem.replace(horizon=mmp.Horizon(T, 20))
    assert FaultBasis(short, peaks, box, terms=8).K == 3


def test_bad_input_is_refused():
    problem = game_reference()[0]
    for kwargs, match in (({"budget": 0}, "budget"), ({"seed": -1}, "seed"),
                          ({"spacing": 4.0}, "spacing"), ({"objective": "max"}, "objective"),
                          ({"popsize": 1}, "popsize"), ({"sigma0": 0.0}, "sigma0")):
        with pytest.raises(ValueError, match=match):
            FalsifyOptions(**kwargs)
    with pytest.raises(ValueError, match="phi_peak"):
        falsify(problem, problem.k0, Certificate(1.0, 1.0, np.eye(3)))
    with pytest.raises(ValueError, match=r"phi_start must be finite with shape \(200, 2\)"):
        falsify(problem, problem.k0, Certificate(1.0, 1.0, None, phi_peak=[1.0, 1.0]),
                phi_start=np.zeros((199, 2)))
    with pytest.raises(ValueError, match="P0 = None"):
        falsify(problem, problem.k0, Certificate(1.0, 1.0, None, phi_peak=[1.0, 1.0]),
                delta_box=[0.1, 0.0, 0.0])


def test_without_cma_the_error_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "cma", None)  # import cma -> ImportError
    with pytest.raises(ImportError, match=r"minmaxpid\[falsify\]"):
        require_cma()


@pytest.mark.parametrize("flags, message", [
    (["--falsify", "--falsify-budget", "0"], "--falsify-budget: expected an integer ≥ 1, got '0'"),
    (["--falsify", "--falsify-budget", "2.5"], "--falsify-budget: expected an integer"),
    (["--falsify", "--falsify-seed", "-1"], "--falsify-seed: expected an integer ≥ 0"),
    (["--falsify-budget", "10"], "--falsify-budget needs --falsify")])
def test_validate_refuses_bad_falsify_flags(tmp_path, flags, message):
    out = tmp_path / "out"
    rc, stdout, err = run_main(["validate", tmp_path / "result.json", "--out", out, *flags])
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists() and stdout == ""
