"""An independent H∞ reference for one PID joint: NumPy/SciPy only, no JAX, no minmaxpid numerics.

Used as the oracle of ``tests/test_hinf_linear.py``: for constant inertia and fixed gains the
smallest μ at which the discrete finite-horizon game over φ is concave (docs/formulation.md §6) is the
squared finite-horizon L2 gain from φ to z = (Q^½ q̂, R^½ u), and tends to ‖G‖²_∞ of the
continuous closed loop as t_f grows and τ shrinks.

Two methods, so that each checks the other:

* :func:`hinf_norm_sweep` — σ_max(G(jω)) on a dense logarithmic grid (plus ω = 0), the peak
  refined by a bounded scalar search;
* :func:`hinf_norm_hamiltonian` — bisection on γ with the imaginary-axis eigenvalue test of a
  Hamiltonian matrix (Boyd, Balakrishnan & Kabamba, Math. Control Signals Systems 2 (1989)
  207–219; Bruinsma & Steinbuch, Systems & Control Letters 14 (1990) 287–293).

Shapes: A [n_x, n_x], B [n_x, n_w], C [n_z, n_x], D [n_z, n_w]; ω in rad/s.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.optimize


def pid_joint_ss(m: float, K_P: float, K_D: float, K_I: float, Q: float = 1.0, R: float = 1.0,
                 F_p: float = 1.0, F_v: float = 1.0):
    """Continuous state space (A, B, C, D) of one PID joint with sensor faults.

    Model (docs/formulation.md §2, §4; constant inertia m, no Coriolis, gravity compensated):
    measured q̄ = q + F_p φ_p, q̄̇ = q̇ + F_v φ_v, the PID law with the measured signals

        u = −K_P (q̂ + F_p φ_p) − K_D (q̇ + F_v φ_v) − K_I v,
        m q̈ = u,     v̇ = q̂ + F_p φ_p     (the integrator integrates the measured error),

    with q̂ = q − q_d and q_d constant, so dq̂/dt = q̇. State x = [q̂, q̇, v], input
    w = [φ_p, φ_v], output z = [√Q q̂, √R u]. Term by term:

        dq̂/dt = q̇                                       A row 0 = [0, 1, 0]
                                                        B row 0 = [0, 0]
        dq̇/dt = (−K_P q̂ − K_D q̇ − K_I v)/m              A row 1 = [−K_P, −K_D, −K_I]/m
                 + (−K_P F_p φ_p − K_D F_v φ_v)/m       B row 1 = [−K_P F_p, −K_D F_v]/m
        dv/dt  = q̂ + F_p φ_p                            A row 2 = [1, 0, 0]
                                                        B row 2 = [F_p, 0]
        z_0    = √Q q̂                                   C row 0 = [√Q, 0, 0]
                                                        D row 0 = [0, 0]
        z_1    = √R u                                   C row 1 = −√R [K_P, K_D, K_I]
                                                        D row 1 = −√R [K_P F_p, K_D F_v]

    Characteristic polynomial m s³ + K_D s² + K_P s + K_I: Hurwitz iff all gains > 0 and
    K_D K_P > m K_I (Routh). Transfer functions, p(s) = m s³ + K_D s² + K_P s + K_I:
    q̂/φ_p = −F_p (K_P s + K_I)/p(s) (→ −F_p at ω = 0: a constant bias is not rejected),
    q̂/φ_v = −F_v K_D s/p(s), u = m s² q̂.

    Args:
        m: inertia (kg or kg·m²), > 0.  K_P, K_D, K_I: gains (> 0 for a stable loop).
        Q, R: scalar weights ≥ 0.  F_p, F_v: scalar fault gains.

    Returns:
        A [3, 3], B [3, 2], C [2, 3], D [2, 2] as float64 arrays.
    """
    if not m > 0:
        raise ValueError(f"m must be positive, got {m!r}")
    if Q < 0 or R < 0:
        raise ValueError(f"Q and R must be non-negative, got Q={Q!r}, R={R!r}")
    sQ, sR = np.sqrt(Q), np.sqrt(R)
    A = np.array([[0.0, 1.0, 0.0],
                  [-K_P / m, -K_D / m, -K_I / m],
                  [1.0, 0.0, 0.0]])
    B = np.array([[0.0, 0.0],
                  [-K_P * F_p / m, -K_D * F_v / m],
                  [F_p, 0.0]])
    C = np.array([[sQ, 0.0, 0.0],
                  [-sR * K_P, -sR * K_D, -sR * K_I]])
    D = np.array([[0.0, 0.0],
                  [-sR * K_P * F_p, -sR * K_D * F_v]])
    return A, B, C, D


def is_hurwitz(A) -> bool:
    """True when every eigenvalue of A has a negative real part."""
    return bool(np.all(np.linalg.eigvals(np.asarray(A, dtype=np.float64)).real < 0.0))


def freqresp(A, B, C, D, w) -> np.ndarray:
    """G(jω) = C (jωI − A)⁻¹ B + D for each ω in w [n_w] → [n_w, n_z, n_u] complex."""
    A, B, C, D = (np.asarray(M, dtype=np.float64) for M in (A, B, C, D))
    w = np.atleast_1d(np.asarray(w, dtype=np.float64))
    n = A.shape[0]
    lhs = 1j * w[:, None, None] * np.eye(n) - A  # [n_w, n, n]
    X = np.linalg.solve(lhs, np.broadcast_to(B.astype(complex), (w.size,) + B.shape))
    return C @ X + D


def sigma_max(A, B, C, D, w) -> np.ndarray:
    """Largest singular value of G(jω) for each ω in w → [n_w]."""
    return np.linalg.svd(freqresp(A, B, C, D, w), compute_uv=False)[..., 0]


def hinf_norm_sweep(A, B, C, D, w=None) -> tuple[float, float]:
    """‖G‖_∞ by a frequency sweep, the peak refined by ``scipy.optimize.minimize_scalar``.

    The grid is ω = 0 and 20 000 log-spaced points in [1e-4, 1e4] rad/s unless w is given; the
    high-frequency limit σ_max(D) (ω → ∞) is included as a candidate. Around the best grid point
    the bounded search maximises σ_max(G(jω)) over log ω between its neighbours (over ω itself
    when the neighbour is ω = 0).

    Args:
        A, B, C, D: a stable state space (A Hurwitz; not checked here).
        w: optional frequency grid (rad/s), any order, entries ≥ 0.

    Returns:
        (peak_gain, w_peak): the largest σ_max found and its frequency (rad/s; ``inf`` when the
        feed-through D dominates).
    """
    if w is None:
        w = np.concatenate([[0.0], np.logspace(-4.0, 4.0, 20_000)])
    w = np.unique(np.asarray(w, dtype=np.float64))
    s = sigma_max(A, B, C, D, w)
    i = int(np.argmax(s))
    best_gain, best_w = float(s[i]), float(w[i])

    def neg_sigma(omega):
        return -float(sigma_max(A, B, C, D, [omega])[0])

    lo, hi = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    if lo > 0.0:  # refine in log ω, the grid's own spacing
        res = scipy.optimize.minimize_scalar(lambda t: neg_sigma(np.exp(t)),
                                             bounds=(np.log(lo), np.log(hi)), method="bounded",
                                             options={"xatol": 1e-12})
        w_opt = float(np.exp(res.x))
    else:
        res = scipy.optimize.minimize_scalar(neg_sigma, bounds=(lo, hi), method="bounded",
                                             options={"xatol": 1e-12 * max(hi, 1e-12)})
        w_opt = float(res.x)
    if -res.fun > best_gain:
        best_gain, best_w = float(-res.fun), w_opt
    d_inf = float(np.linalg.svd(np.asarray(D, dtype=np.float64), compute_uv=False)[0])
    if d_inf > best_gain:
        best_gain, best_w = d_inf, float("inf")
    return best_gain, best_w


def _hamiltonian(A, B, C, D, gamma) -> np.ndarray:
    """H(γ) whose imaginary eigenvalues jω are the ω with σ_i(G(jω)) = γ (γ > σ_max(D)).

    With R = γ²I − DᵀD ≻ 0:

        H = [[A + B R⁻¹ DᵀC,          B R⁻¹ Bᵀ              ],
             [−Cᵀ(I + D R⁻¹ Dᵀ) C,    −(A + B R⁻¹ DᵀC)ᵀ     ]].

    This is Boyd & Balakrishnan's H_γ (with their R = DᵀD − γ²I, S = DDᵀ − γ²I) after the
    similarity diag(I, γI): the push-through identity γ²(γ²I − DDᵀ)⁻¹ = I + D R⁻¹ Dᵀ turns
    their γ² Cᵀ S⁻¹ C into −Cᵀ(I + D R⁻¹ Dᵀ)C.
    """
    n_z, n_u = D.shape
    R = gamma ** 2 * np.eye(n_u) - D.T @ D
    Rinv = np.linalg.inv(R)
    Ah = A + B @ Rinv @ D.T @ C
    return np.block([[Ah, B @ Rinv @ B.T],
                     [-C.T @ (np.eye(n_z) + D @ Rinv @ D.T) @ C, -Ah.T]])


def _crossing_frequencies(A, B, C, D, gamma) -> np.ndarray:
    """The ω ≥ 0 at which σ_max(G(jω)) reaches γ, from the imaginary eigenvalues of H(γ).

    An eigenvalue counts as imaginary when |Re λ| ≤ 1e-6·max(1, |λ|). That test alone is not
    enough: near the peak γ ≈ ‖G‖_∞ a pair leaves the axis only by Re λ ~ √(γ − ‖G‖_∞), and with
    ‖H‖ ~ 1e4 (large gains, or γ close to σ_max(D) where R⁻¹ blows up) a pair with Re λ ~ 1e-3
    can pass any fixed threshold. So each candidate is confirmed by the frequency response itself:
    at a true crossing σ_max(G(jω)) ≥ γ exactly (up to rounding); a candidate with
    σ_max(G(jω)) < γ(1 − 1e-10) is an off-axis pair and is dropped.
    """
    lam = np.linalg.eigvals(_hamiltonian(A, B, C, D, gamma))
    near_axis = np.abs(lam.real) <= 1e-6 * np.maximum(1.0, np.abs(lam))
    omegas = np.unique(np.abs(lam[near_axis].imag))
    if omegas.size == 0:
        return omegas
    return omegas[sigma_max(A, B, C, D, omegas) >= gamma * (1.0 - 1e-10)]


def hinf_norm_hamiltonian(A, B, C, D, tol: float = 1e-8) -> float:
    """‖G‖_∞ by bisection on γ with the Hamiltonian test (Boyd, Balakrishnan & Kabamba 1989).

    γ > σ_max(D) is an upper bound of ‖G‖_∞ iff H(γ) of :func:`_hamiltonian` has no eigenvalue
    on the imaginary axis (A Hurwitz), each candidate confirmed by :func:`_crossing_frequencies`.
    The bracket starts at γ_lo = max(σ_max(D), σ_max(G(0)), σ_max(G(j|λ_i|)) over the
    eigenvalues λ_i of A) and γ_hi doubled from 2γ_lo until it is an upper bound; each γ that is
    not an upper bound also lifts γ_lo to the largest σ_max(G(jω)) at its crossings (every such
    value is a lower bound; Bruinsma & Steinbuch's acceleration, kept inside the bisection).
    Stops when γ_hi − γ_lo ≤ tol·γ_hi.

    Args:
        A, B, C, D: a stable state space; A must be Hurwitz (ValueError otherwise).
        tol: relative width of the final bracket.

    Returns:
        γ_hi, an upper bound within tol of ‖G‖_∞ (up to the 1e-10 confirmation tolerance).
    """
    A, B, C, D = (np.asarray(M, dtype=np.float64) for M in (A, B, C, D))
    if not is_hurwitz(A):
        raise ValueError(f"A must be Hurwitz, got eigenvalues {np.linalg.eigvals(A).tolist()}")
    d_max = float(np.linalg.svd(D, compute_uv=False)[0])
    probes = np.concatenate([[0.0], np.abs(np.linalg.eigvals(A))])
    lo = max(d_max, float(np.max(sigma_max(A, B, C, D, probes))))
    if lo == 0.0:
        return 0.0
    hi = 2.0 * lo
    for _ in range(200):
        omegas = _crossing_frequencies(A, B, C, D, hi)
        if omegas.size == 0:
            break
        lo = max(lo, float(np.max(sigma_max(A, B, C, D, omegas))))
        hi *= 2.0
    else:
        raise RuntimeError("no upper bound of ‖G‖_∞ found by doubling")
    while hi - lo > tol * hi:
        # lo ≥ σ_max(D), so the midpoint is strictly above it and R = γ²I − DᵀD is invertible.
        gamma = 0.5 * (lo + hi)
        omegas = _crossing_frequencies(A, B, C, D, gamma)
        if omegas.size == 0:
            hi = gamma
        else:
            lo = max(gamma, float(np.max(sigma_max(A, B, C, D, omegas))))
    return hi
