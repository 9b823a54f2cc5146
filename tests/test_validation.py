"""The certificate and the worst-case replay (issue 6).

* On a linear joint the game is exactly quadratic in (δ, φ) at fixed gains, so its maximum J* and
  the certificate's margin along the ray s·(δ*, φ*) are known in closed form from the dense
  Hessian (jax.hessian): margin(s) = ½ (1 − s)² gᵀ(−H)⁻¹g. The certificate code must reproduce
  it, and every bias/ramp scenario of the independent simulator must be within the bound.
* The replay agrees with the discrete model at 4th order in N for a smooth fault (and an initial
  offset δ); the cost only at 1st order with the left-rectangle sum (55). For held faults with
  jumps the one-step RK4 scheme keeps 4th order and AB4 falls to 1st (docs/validation.md).
"""

import functools

import numpy as np
import pytest

import minmaxpid as mmp
from minmaxpid._jax import jnp
from minmaxpid.evaluation.faults import Bias, Ramp, Scenario
from minmaxpid.evaluation.simulator import SimulatorOptions, simulate_scenarios
from minmaxpid.objective import Weights, objective
from minmaxpid.synthesis.game import Game, dense_hessian, game_objective
from minmaxpid.validation import Certificate, replay
from minmaxpid.validation.certificate import Margin

from linear_joint import ROBOT

TIGHT = SimulatorOptions(rtol=1e-12, atol=1e-14)


def linear_game(N=200, t_f=0.5):
    problem = mmp.Problem(ROBOT, mmp.Task([0.0], [0.5]), mmp.Gains([100.0], [30.0], [20.0]),
                          horizon=mmp.Horizon(t_f, N), weights=Weights(np.eye(1), 1e-2 * np.eye(1)))
    return Game(problem, np.eye(3))


@functools.lru_cache(maxsize=None)
def linear_case():
    """The game and its maximum at MU, computed once for the module."""
    game = linear_game()
    return game, quadratic_maximum(game, MU)


def quadratic_maximum(game, mu):
    """(J*, δ*, φ*, gᵀ(−H)⁻¹g) of the quadratic game at the initial gains, by a dense solve."""
    p = game.problem
    k, d0, f0 = game.zero_point()
    args = (p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(game.P0))
    g, H = dense_hessian(*args, k, d0, f0, mu, True)
    n_k = k.shape[0]
    g, H = np.asarray(g)[n_k:], np.asarray(H)[n_k:, n_k:]
    assert np.linalg.eigvalsh(H).max() < 0  # concave at this μ: a maximum exists
    w = np.linalg.solve(-H, g)
    J0 = float(game_objective(*args, k, d0, f0, mu))
    delta, phi = w[:3], w[3:].reshape(f0.shape)
    J_star = float(game_objective(*args, k, jnp.asarray(delta), jnp.asarray(phi), mu))
    assert J_star == pytest.approx(J0 + 0.5 * g @ w, rel=1e-10)  # it is quadratic
    return J_star, delta, phi, float(g @ w)


MU = 400.0  # about twice the initial gains' concavity threshold here (≈ 186); concavity at MU
#             is asserted by the dense Hessian in quadratic_maximum


@pytest.mark.parametrize("s", [0.0, 0.5, 1.0, 2.0])
def test_margin_along_the_worst_case_ray_is_the_closed_form(s):
    game, (J_star, delta, phi, gHg) = linear_case()
    p = game.problem
    cert = Certificate(MU, J_star, game.P0)
    d, f = s * delta, s * phi
    z2 = float(objective(p.scheme, p.weights, jnp.asarray(p.x0 + d), p.k0, jnp.asarray(f), 0.0))
    m = cert.check_energies(z2, p.horizon.tau * float(np.sum(f ** 2)), cert.delta2(d))
    assert m.margin == pytest.approx(0.5 * (1.0 - s) ** 2 * gHg, abs=1e-10 * J_star)
    assert m.held


def test_simulated_faults_are_within_the_linear_bound():
    game, (J_star, delta, phi, _) = linear_case()
    p = game.problem
    faults = [Scenario("bias p", "bias", (Bias(0, start=0.2, value=0.05),)),
              Scenario("bias v", "bias", (Bias(1, start=0.3, value=-0.2),)),
              Scenario("ramp p", "ramp", (Ramp(0, start=0.1, rate=0.3),)),
              Scenario("big bias", "bias", (Bias(0, value=3.0),))]
    cert = Certificate(MU, J_star, game.P0, phi_peak=np.abs(phi).max(axis=0))
    for resp in simulate_scenarios(p, p.k0, faults, options=TIGHT):
        m = cert.check(resp)
        # J(k, φ) ≤ J* for every φ of a concave quadratic game; the continuous ‖z‖² differs from
        # the discrete by O(τ), far below these margins.
        assert m.held and m.margin > 0.01 * m.bound, (resp.scenario.name, m)
        assert m.bound == pytest.approx(J_star + MU * float(np.sum(resp.energy["phi"])))


def test_the_replayed_worst_case_is_tight_up_to_discretisation():
    game, (J_star, delta, phi, _) = linear_case()
    p = game.problem
    rep = replay(p, p.k0, delta, phi, mu=MU, P0=game.P0, options=TIGHT)
    assert rep.status == "ok"
    assert rep.J_discrete == pytest.approx(J_star, rel=1e-10)
    assert rep.phi2_continuous == pytest.approx(rep.phi2_discrete, rel=1e-9)  # held: exact
    # The discrete worst case attains the bound; the continuous replay of it stays below, by
    # what the discrete model overstates (the rectangle sum, AB4 across φ*'s jumps): < 10 %.
    cert = Certificate(MU, J_star, game.P0)
    m = cert.check_energies(rep.z2_continuous, rep.phi2_continuous, rep.delta2)
    assert m.held and m.margin == pytest.approx(J_star - rep.J_continuous)
    assert 0 <= J_star - rep.J_continuous < 0.1 * J_star


def test_violations_are_reported_with_their_likely_cause():
    cert = Certificate(1.0, 1.0, None, phi_peak=np.array([0.5, 0.5]), discretisation=0.04)
    assert cert.check_energies(1.5, 0.5).held                              # bound 1.5
    small = cert.check_energies(1.55, 0.5, peaks=[0.1, 0.1])               # 3 % short
    assert (small.verdict, small.cause) == ("violated", "discretisation")
    big = cert.check_energies(3.0, 0.5, peaks=[2.0, 0.1])
    assert big.cause == "outside the local region" and "4× the worst case" in big.reason
    inside = cert.check_energies(3.0, 0.5, peaks=[0.3, 0.1])
    assert inside.cause == "nonlinearity" and inside.margin == pytest.approx(-1.5)

    class Escaped:
        status, t_end, reason = "unbounded", 0.7, "left the bound"
    gone = cert.check(Escaped())
    assert (gone.verdict, gone.cause, gone.margin) == ("unbounded", "unbounded", None)
    with pytest.raises(ValueError, match="P0 = None"):
        cert.delta2(np.ones(3))
    with pytest.raises(ValueError, match="mu must be positive"):
        Certificate(-1.0, 1.0)


def _smooth(t):
    """sin⁴-shaped faults on every channel: flat to 3rd order at t = 0 (AB4's start-up)."""
    t = np.asarray(t)[..., None]
    return np.array([0.05, -0.02, 0.04, 0.3, -0.2, 0.1]) * np.sin(6.0 * t) ** 4


def _slopes(errors):
    e = np.asarray(errors)
    return np.log2(e[:-1] / e[1:])


def test_replay_of_a_smooth_fault_agrees_at_fourth_order():
    paper = mmp.load_problem("examples/paper.toml").replace(filter_time=0.0)  # the paper's PID
    delta = np.array([0.05, -0.03, 0.02, 0.1, 0.0, -0.1, 0.0, 0.0, 0.0])
    states, costs = [], []
    for N in (150, 300, 600):
        problem = paper.replace(horizon=mmp.Horizon(0.3, N))
        rep = replay(problem, paper.k0, delta, signal=_smooth, options=TIGHT)
        states.append(rep.state_error)
        costs.append(abs(rep.z2_discrete - rep.z2_continuous))
    assert states[-1] < 1e-5
    assert np.all(_slopes(states) > 3.5), (states, _slopes(states))      # AB4: 4th order
    assert np.all(np.abs(_slopes(costs) - 1.0) < 0.3), (costs, _slopes(costs))  # (55): 1st


@pytest.mark.parametrize("scheme, low, high", [("rk4", 3.5, 4.6), ("ab4", 0.5, 1.6)])
def test_replay_of_a_held_fault_with_jumps(scheme, low, high):
    """A rough held fault (what the game's φ* is like): RK4 keeps 4th order, AB4 drops to 1st."""
    paper = mmp.load_problem("examples/paper.toml").replace(scheme_name=scheme,
                                                            filter_time=0.0)  # the paper's PID
    coarse = np.random.default_rng(7).normal(0.0, 0.01, (6, 6))  # held on 25 ms steps
    errors = []
    for refine in (16, 32, 64):
        problem = paper.replace(horizon=mmp.Horizon(0.15, 6 * refine))
        rep = replay(problem, paper.k0, None, np.repeat(coarse, refine, axis=0),
                     interpolation="hold", options=TIGHT)
        errors.append(rep.state_error)
    assert np.all((_slopes(errors) > low) & (_slopes(errors) < high)), (errors, _slopes(errors))


def test_replay_checks_its_input():
    paper = mmp.load_problem("examples/paper.toml").replace(horizon=mmp.Horizon(0.1, 100))
    with pytest.raises(ValueError, match=r"phi must be finite with shape \(100, 6\)"):
        replay(paper, paper.k0, None, np.zeros((99, 6)))
    # The file's PID reads through its measurement filter: the state, and δ, have 5n = 15 entries.
    with pytest.raises(ValueError, match="delta must be 15 finite numbers"):
        replay(paper, paper.k0, np.full(15, np.nan), np.zeros((100, 6)))
    with pytest.raises(ValueError, match="k must have 9 gains"):
        replay(paper, np.ones(15), None, np.zeros((100, 6)))
    with pytest.raises(ValueError, match="interpolation must be one of"):
        replay(paper, paper.k0, None, np.zeros((100, 6)), interpolation="cubic")
    zero = Certificate(1.0, 0.0).check_energies(0.5, 0.0)  # a zero bound: relative = −inf
    assert isinstance(zero, Margin) and zero.verdict == "violated" and zero.relative == -np.inf
