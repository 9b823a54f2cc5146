"""The H∞ oracle of tests/hinf_reference.py checked on its own: two methods, closed forms.

Fast (no JAX): the frequency sweep and the Hamiltonian bisection must agree to 1e-6 relative on
PID joints, and both must reproduce textbook H∞ norms of first- and second-order systems.
"""

import numpy as np
import pytest

from hinf_reference import (freqresp, hinf_norm_hamiltonian, hinf_norm_sweep, is_hurwitz,
                            pid_joint_ss)

# (id, m, K_P, K_D, K_I, Q, R, F_p, F_v).
PID_JOINTS = [
    # Lightly damped: poles −1.95 ± 9.79j, −0.10; a sharp resonant peak near 10 rad/s.
    ("resonant_R1", 1.0, 100.0, 4.0, 10.0, 1.0, 1.0, 1.0, 1.0),
    ("resonant_R1e-4", 1.0, 100.0, 4.0, 10.0, 1.0, 1e-4, 1.0, 1.0),
    # Well damped, real poles (−19.5, −0.50, −0.010), position faults only: |q̂/φ_p| − 1 is
    # ≈ 2 K_I K_D ω²/|p|² > 0 near ω = 0 for any K_I > 0 (see test below), so the peak is a
    # shallow low-frequency one, just off ω = 0: the sweep's low end and its ω = 0 point.
    ("overdamped_near_dc", 1.0, 10.0, 20.0, 0.1, 1.0, 1e-4, 1.0, 0.0),
    # Heavier inertia, unequal fault gains; poles −2.78 ± 7.93j, −0.16: resonant near 9.5 rad/s.
    ("heavy_resonant", 3.5, 250.0, 20.0, 40.0, 2.0, 1e-2, 0.5, 2.0),
    # The same with K_D = 60 (real poles): the sup is the feed-through σ_max(D) as ω → ∞.
    ("heavy_feedthrough", 3.5, 250.0, 60.0, 40.0, 2.0, 1e-2, 0.5, 2.0),
]


def _ids(cases):
    return [c[0] for c in cases]


@pytest.mark.parametrize("case", PID_JOINTS, ids=_ids(PID_JOINTS))
def test_pid_joint_is_hurwitz(case):
    _, m, K_P, K_D, K_I, *_ = case
    A, *_ = pid_joint_ss(*case[1:])
    assert is_hurwitz(A)
    # Routh–Hurwitz for m s³ + K_D s² + K_P s + K_I, the characteristic polynomial.
    assert K_D * K_P > m * K_I
    np.testing.assert_allclose(np.poly(A), [1.0, K_D / m, K_P / m, K_I / m], rtol=1e-12)


@pytest.mark.parametrize("case", PID_JOINTS, ids=_ids(PID_JOINTS))
def test_sweep_and_hamiltonian_agree(case):
    A, B, C, D = pid_joint_ss(*case[1:])
    peak, w_peak = hinf_norm_sweep(A, B, C, D)
    gamma = hinf_norm_hamiltonian(A, B, C, D)
    assert w_peak > 0.0  # integral action: never at ω = 0 (test below)
    if case[0] == "heavy_feedthrough":
        assert w_peak == np.inf and peak == pytest.approx(np.linalg.norm(D, 2), rel=1e-12)
    assert peak == pytest.approx(gamma, rel=1e-6)
    # The sweep's value is attained (a lower bound); the bisection's is an upper bound.
    assert peak <= gamma * (1.0 + 1e-9)


def test_resonant_peak_location():
    """The lightly damped joint peaks near its resonance, far above its DC and HF values."""
    A, B, C, D = pid_joint_ss(1.0, 100.0, 4.0, 10.0, R=1e-4)
    peak, w_peak = hinf_norm_sweep(A, B, C, D)
    assert 9.0 < w_peak < 11.0  # |Im λ| = 9.79 rad/s
    dc = np.linalg.svd(freqresp(A, B, C, D, [0.0])[0], compute_uv=False)[0]
    assert dc == pytest.approx(1.0, rel=1e-12)  # q̂/φ_p(0) = −F_p √Q: the bias is not rejected
    assert peak > 3.0 * dc and peak > 3.0 * np.linalg.norm(D, 2)


def test_pid_transfer_functions_by_hand():
    """G(jω) against q̂/φ_p = −F_p(K_P s + K_I)/p(s), q̂/φ_v = −F_v K_D s/p(s), u = m s² q̂."""
    m, K_P, K_D, K_I, Q, R, F_p, F_v = 3.5, 250.0, 60.0, 40.0, 2.0, 1e-2, 0.5, 2.0
    A, B, C, D = pid_joint_ss(m, K_P, K_D, K_I, Q, R, F_p, F_v)
    w = np.array([0.0, 0.03, 1.0, 8.0, 300.0])
    s = 1j * w
    p = m * s ** 3 + K_D * s ** 2 + K_P * s + K_I
    q_p, q_v = -F_p * (K_P * s + K_I) / p, -F_v * K_D * s / p
    G = freqresp(A, B, C, D, w)
    np.testing.assert_allclose(G[:, 0, 0], np.sqrt(Q) * q_p, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(G[:, 0, 1], np.sqrt(Q) * q_v, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(G[:, 1, 0], np.sqrt(R) * m * s ** 2 * q_p, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(G[:, 1, 1], np.sqrt(R) * m * s ** 2 * q_v, rtol=1e-11, atol=1e-12)


def test_integral_action_lifts_the_gain_above_dc():
    """With K_I > 0 the PID joint never peaks at ω = 0 (|p|² − |K_P s + K_I|² ≈ −2 K_I K_D ω²)."""
    A, B, C, D = pid_joint_ss(1.0, 10.0, 20.0, 0.1, R=1e-4, F_v=0.0)
    peak, w_peak = hinf_norm_sweep(A, B, C, D)
    assert 1.0 < peak < 1.05 and 0.0 < w_peak < 1.0


@pytest.mark.parametrize("a", [0.5, 2.0, 40.0])
def test_first_order(a):
    """G(s) = 1/(s + a): ‖G‖_∞ = 1/a, at ω = 0 (the sweep's DC point)."""
    A, B, C, D = np.array([[-a]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]])
    peak, w_peak = hinf_norm_sweep(A, B, C, D)
    assert peak == pytest.approx(1.0 / a, rel=1e-12)
    assert w_peak == 0.0
    assert hinf_norm_hamiltonian(A, B, C, D) == pytest.approx(1.0 / a, rel=1e-8)


@pytest.mark.parametrize("zeta", [0.05, 0.3, 0.6, 0.9])
def test_second_order(zeta):
    """G(s) = ω_n²/(s² + 2ζω_n s + ω_n²): ‖G‖_∞ = 1/(2ζ√(1−ζ²)) at ω_n√(1−2ζ²) for ζ < 1/√2,
    else 1 at ω = 0 (a well-damped system whose peak is at DC)."""
    wn = 7.0
    A = np.array([[0.0, 1.0], [-wn ** 2, -2.0 * zeta * wn]])
    B, C, D = np.array([[0.0], [wn ** 2]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    if zeta < 1.0 / np.sqrt(2.0):
        expected, w_expected = 1.0 / (2.0 * zeta * np.sqrt(1.0 - zeta ** 2)), wn * np.sqrt(
            1.0 - 2.0 * zeta ** 2)
    else:
        expected, w_expected = 1.0, 0.0
    peak, w_peak = hinf_norm_sweep(A, B, C, D)
    assert peak == pytest.approx(expected, rel=1e-10)
    assert w_peak == pytest.approx(w_expected, rel=1e-4, abs=1e-6)
    assert hinf_norm_hamiltonian(A, B, C, D) == pytest.approx(expected, rel=1e-7)


def test_feedthrough_dominated():
    """G(s) = 2 + 1/(s + 1) has |G| = 3 at ω = 0 and → 2; G(s) = 2 − 1/(s + 1) → peak 2 at ω = ∞."""
    A, B, C = np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]])
    D = np.array([[2.0]])
    assert hinf_norm_sweep(A, B, C, D)[0] == pytest.approx(3.0, rel=1e-12)
    assert hinf_norm_hamiltonian(A, B, C, D) == pytest.approx(3.0, rel=1e-8)
    peak, w_peak = hinf_norm_sweep(A, B, -C, D)
    assert peak == pytest.approx(2.0, rel=1e-12) and w_peak == np.inf
    assert hinf_norm_hamiltonian(A, B, -C, D) == pytest.approx(2.0, rel=1e-8)


def test_hamiltonian_rejects_unstable():
    A, B, C, D = pid_joint_ss(1.0, 1.0, 1.0, 5.0)  # K_D K_P < m K_I: Routh fails
    assert not is_hurwitz(A)
    with pytest.raises(ValueError, match="A must be Hurwitz"):
        hinf_norm_hamiltonian(A, B, C, D)
