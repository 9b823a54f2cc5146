"""The concavity threshold of a linear joint tends to the squared H∞ norm of the continuous loop.

For one joint with constant inertia, no gravity and fixed gains, the closed loop is linear, and
the smallest μ at which the fault player's problem is concave (``concavity_threshold``,
docs/formulation.md §6) is the squared finite-horizon L2 gain of the discrete (AB4, τ = t_f/N) loop from
φ = (φ_p, φ_v) to z = (Q^½ q̂, R^½ u). Padding a worst-case φ with zeros shows that this gain
cannot decrease with the horizon; as t_f → ∞ (τ small) it tends to ‖G‖²_∞ of the continuous loop
G(s) = C (sI − A)⁻¹ B + D, computed by the independent SciPy oracle ``hinf_reference``.

The joint is lightly damped (poles −1.95 ± 9.79j, −0.10; ζ ≈ 0.2) so that the peak is resonant,
at ω ≈ 10 rad/s, and a finite horizon captures it in a few decay times 1/(ζω_n) ≈ 0.5 s; a peak
at or near ω = 0 would need horizons far beyond the integrator's time constant. The gap closes
like 1/t_f² (about ×4 per doubling, as a windowed sinusoid's spectral spread does).
"""

import functools

import numpy as np
import pytest

from hinf_reference import hinf_norm_hamiltonian, hinf_norm_sweep, is_hurwitz, pid_joint_ss
from minmaxpid import FaultModel, Gains, Horizon, LagrangianRobot, Problem, Task, Weights
from minmaxpid._jax import jax, jnp
from minmaxpid.synthesis import Game, concavity_threshold
from minmaxpid.synthesis.certified import certified_threshold

# One joint (m in kg·m², gains in SI), Q on q̂, R on u; R = 1e-4 makes R^½ K_P = 1 comparable
# with Q^½ = 1, so both outputs and the feed-through D shape the peak.
M, K_P, K_D, K_I, Q, R, F_P, F_V = 1.0, 100.0, 4.0, 10.0, 1.0, 1e-4, 1.0, 1.0
TAU = 1e-2  # s; |τλ| ≈ 0.1, well inside AB4's region; τ = 5e-3 changes μ by ~1e-4 relative
HORIZONS = (2.0, 5.0, 10.0, 20.0)  # t_f in s, N = t_f/τ = 200 … 2000


def linear_problem(t_f: float) -> Problem:
    robot = LagrangianRobot(lambda q, dq: 0.5 * M * dq[0] ** 2, lambda q: 0.0 * q[0], 1,
                            name="linear_joint")
    return Problem(robot, Task(q0=[0.1], qd=[0.0]), Gains([K_P], [K_D], [K_I]),
                   faults=FaultModel.from_spec(1, F_P, F_V),
                   horizon=Horizon(t_f, int(round(t_f / TAU))),
                   weights=Weights.from_spec(1, Q, R))


@functools.cache
def hinf_squared() -> float:
    A, B, C, D = pid_joint_ss(M, K_P, K_D, K_I, Q, R, F_P, F_V)
    return hinf_norm_sweep(A, B, C, D)[0] ** 2


@functools.cache
def thresholds() -> tuple[float, ...]:
    return tuple(concavity_threshold(linear_problem(t_f)) for t_f in HORIZONS)


def test_reference_models_the_package_loop():
    """The oracle's (A, B) are the package's ∂f/∂x, ∂f/∂φ; the oracle's two methods agree."""
    A, B, C, D = pid_joint_ss(M, K_P, K_D, K_I, Q, R, F_P, F_V)
    assert is_hurwitz(A)
    p = linear_problem(HORIZONS[0])
    x, k, phi = jnp.zeros(3), jnp.asarray(p.k0), jnp.zeros(2)
    np.testing.assert_allclose(np.asarray(jax.jacfwd(p.loop.rhs, 0)(x, k, phi)), A, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(jax.jacfwd(p.loop.rhs, 2)(x, k, phi)), B, rtol=1e-14)
    assert np.sqrt(hinf_squared()) == pytest.approx(hinf_norm_hamiltonian(A, B, C, D), rel=1e-6)
    p.check_stability()  # the step is inside AB4's region for every horizon (same τ)


def test_threshold_grows_with_the_horizon():
    mus = np.array(thresholds())
    # Non-decreasing up to the bisection's relative accuracy (rtol = 1e-4 per value).
    assert np.all(np.diff(mus) >= -2e-4 * mus[1:]), mus


def test_threshold_approaches_hinf_norm_squared():
    mus, limit = np.array(thresholds()), hinf_squared()
    gaps = (limit - mus) / limit
    assert np.all(np.diff(gaps) < 0.0), gaps  # the gap shrinks with every longer horizon
    assert abs(gaps[-1]) <= 0.02, (mus, limit)
    # A finite-horizon gain is a lower bound of the infinite-horizon one; the discrete and the
    # continuous loop differ by O(τ) only, measured at ~1e-4 relative here.
    assert np.all(mus <= limit * (1.0 + 2e-3)), (mus, limit)


def test_certified_threshold_is_the_hinf_norm_squared():
    """μ_c(k) as the synthesis computes it (issue 13, item 1: the least μ whose maximiser's
    problem has a concave maximum, found at the maximiser by continuation, not at φ = 0) against
    the oracle directly, on the longest horizon: within the finite-horizon gap of ‖G‖²_∞ and
    never above it by more than the discretisation's O(τ) (measured: 13.0982 against 13.1730,
    a gap of 0.57 %). Without the initial-state player (P0 = None) the game's L2 gain is that of
    the faults alone, as in the H∞ norm."""
    p = linear_problem(HORIZONS[-1])
    r = certified_threshold(Game(p, None, "custom"), p.k0)
    assert r.converged, r.reason
    limit = hinf_squared()
    assert limit * (1.0 - 0.02) <= r.mu_c <= limit * (1.0 + 2e-3), (r.mu_c, limit)
    assert r.mu_c == pytest.approx(thresholds()[-1], rel=1e-4)  # linear: the same at φ = 0


def _threshold_with_held_faults(problem: Problem, P0: np.ndarray, hold: int) -> float:
    """λ_max(H_0, M) over faults held for ``hold`` steps (φ = Eψ), by a dense eigen-solve of
    ``jax.hessian`` — independent of the Riccati threshold."""
    from minmaxpid.synthesis.game import game_objective

    N, n_x, tau = problem.horizon.N, problem.loop.n_x, problem.horizon.tau
    k, x0 = jnp.asarray(problem.k0), jnp.asarray(problem.x0)

    def J(w):
        psi = w[n_x:].reshape(N // hold, problem.loop.n_phi)
        return game_objective(problem.scheme, problem.weights, x0, jnp.asarray(P0), k, w[:n_x],
                              jnp.repeat(psi, hold, axis=0), 0.0)

    H = np.asarray(jax.hessian(J)(jnp.zeros(n_x + N // hold * problem.loop.n_phi)))
    m = np.concatenate([np.full(n_x, 2.0), np.full(H.shape[0] - n_x, 2.0 * tau * hold)])
    return float(np.linalg.eigvalsh(H / np.sqrt(np.outer(m, m)))[-1])  # M = diag(m) = 2P0 ⊕ 2τhI


def test_threshold_is_a_ritz_value_over_held_faults():
    """Why the threshold of a one-step scheme still moves with N (docs/validation.md, "The threshold
    at φ = 0 and the fault grid"): faults are held per step, so μ_c(N) is the top of a Rayleigh
    quotient over piecewise-constant faults. The fault spaces of N and 2N are nested, so μ_c can
    only grow with N, at second order ((ωτ)²/12 for a worst fault of frequency ω). Holding the 2N
    faults over pairs of steps gives back the N value up to RK4's own fourth-order error."""
    P0 = np.eye(3)
    coarse = linear_problem(1.0).replace(scheme_name="rk4", quadrature="rk4")
    fine = coarse.replace(horizon=Horizon(1.0, 2 * coarse.horizon.N))
    mu_coarse = concavity_threshold(coarse, P0=P0, rtol=1e-8)
    mu_fine = concavity_threshold(fine, P0=P0, rtol=1e-8)
    held = _threshold_with_held_faults(fine, P0, 2)
    assert _threshold_with_held_faults(coarse, P0, 1) == pytest.approx(mu_coarse, rel=1e-6)
    assert mu_fine > mu_coarse * (1.0 + 1e-4), (mu_coarse, mu_fine)  # (ωτ)²/12 ≈ 8e-4 at ω = 10 rad/s; 5e-4 measured
    assert held <= mu_fine * (1.0 + 1e-8)  # a Ritz value over a subspace
    assert abs(held - mu_coarse) < 0.1 * (mu_fine - mu_coarse), (mu_coarse, held, mu_fine)
