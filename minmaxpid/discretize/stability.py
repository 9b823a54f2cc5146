"""Linear stability of the discrete loop: is τλ inside the scheme's absolute-stability region?

For the test equation ẏ = λy (z = τλ):
- AB4 (eq. 54): y_{i+1} = y_i + z/24 (55 y_i − 59 y_{i−1} + 37 y_{i−2} − 9 y_{i−3}), stable when
  every root ζ of ζ⁴ − (1 + 55z/24) ζ³ + 59z/24 ζ² − 37z/24 ζ + 9z/24 has |ζ| < 1
  (HNW I, §III.3; on the real axis this is −0.3 < z < 0, docs/formulation.md §3).
- RK4: |1 + z + z²/2 + z³/6 + z⁴/24| ≤ 1 (real-axis limit z > −2.785).

``check_step`` linearises the closed loop at the initial state and at the set-point (φ = 0,
the initial gains) and refuses a step whose τλ leaves the region, saying which N would do.
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np

from .._jax import jax, jnp

_EPS = 1e-12


class UnstableStepError(ValueError):
    """The horizon/step puts the discrete (or the continuous) closed loop outside stability."""


def ab4_root_modulus(z: complex) -> float:
    """Largest |ζ| of the AB4 characteristic polynomial at z = τλ."""
    coeffs = [1.0, -(1.0 + 55.0 * z / 24.0), 59.0 * z / 24.0, -37.0 * z / 24.0, 9.0 * z / 24.0]
    return float(np.max(np.abs(np.roots(coeffs))))


def rk4_amplification(z: complex) -> float:
    """|R(z)| of classical RK4."""
    return float(abs(1.0 + z + z * z / 2.0 + z ** 3 / 6.0 + z ** 4 / 24.0))


def scheme_stable(scheme_name: str, z: complex) -> bool:
    """True when z = τλ lies inside the scheme's absolute-stability region."""
    if scheme_name == "ab4":
        return ab4_root_modulus(z) < 1.0 - _EPS
    if scheme_name == "rk4":
        return rk4_amplification(z) < 1.0 - _EPS
    raise ValueError(f"unknown scheme {scheme_name!r}")


@partial(jax.jit, static_argnums=0)
def _state_jacobian(loop, x, k):
    return jax.jacfwd(loop.rhs)(x, k, jnp.zeros(loop.n_phi))


def loop_eigenvalues(loop, x, k) -> np.ndarray:
    """Eigenvalues of ∂f/∂x at (x, k, φ = 0), [3n] complex (1/s)."""
    A = _state_jacobian(loop, jnp.asarray(x, dtype=jnp.float64), jnp.asarray(k, dtype=jnp.float64))
    return np.linalg.eigvals(np.asarray(A))


def stability_margin(problem, k) -> float:
    """min over the loop linearised at the initial state x̄0 and at the set-point of
    −max Re λ (1/s): ≥ 0 where those linearisations are stable (the continuous-time part of
    :func:`check_step` at the points the synthesis checks; the scheme's step-size condition is
    far from binding there)."""
    k = np.asarray(k, dtype=np.float64)
    return min(float(np.min(-np.real(loop_eigenvalues(problem.loop, x, k))))
               for x in (np.asarray(problem.x0), np.zeros(problem.loop.n_x)))


def max_stable_step(scheme_name: str, eigenvalues, tau_hi: float) -> float:
    """Largest τ ≤ tau_hi (by bisection) with every τλ inside the region (λ with Re λ < 0)."""
    lams = [lam for lam in np.atleast_1d(eigenvalues) if lam.real < 0.0]

    def ok(tau):
        return all(scheme_stable(scheme_name, tau * lam) for lam in lams)

    if ok(tau_hi):
        return tau_hi
    lo, hi = 0.0, tau_hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def _instability_advice(loop, k, where: str, stable_elsewhere: list[str]) -> str:
    """The advice that applies: per-joint Routh (K_P·K_D > m_jj·K_I with m_jj of M(q_d)) when it
    fails, else what the linearisation point says."""
    n = loop.n
    K_P, K_D, K_I = (np.asarray(k[i * n:(i + 1) * n]) for i in range(3))
    m = np.diag(np.asarray(loop.robot.M(jnp.asarray(loop.q_d))))
    failing = [j for j in range(n) if K_P[j] * K_D[j] <= m[j] * K_I[j]]
    if failing:
        return (f"joint(s) {', '.join(str(j + 1) for j in failing)} break the single-joint "
                f"condition K_P·K_D > m·K_I (m = M(q_d)_jj); lower K_I or raise K_P, K_D there")
    if where != "set-point" and "set-point" in stable_elsewhere:
        return ("the loop is stable at the set-point and every joint meets K_P·K_D > m·K_I, so "
                "this comes from linearising far from it: the start-up torque K_P q̂(0) acts "
                "through the configuration-dependent M(q)⁻¹. That need not mean the motion "
                "diverges; use a smaller step (q0 nearer q_d), or pass --no-stability-check to "
                "run anyway (the simulator reports a run that leaves its bound as unbounded)")
    return ("every joint meets K_P·K_D > m·K_I alone, so the coupling between joints through "
            "M(q) destabilises it; lower K_I, or raise K_D, on the joints with the largest "
            "off-diagonal inertia")


def check_step(scheme, k, points: dict[str, np.ndarray], t_f: float) -> dict[str, np.ndarray]:
    """Refuse a step τ that makes the linearised discrete loop unstable.

    Args:
        scheme: an ``AB4``/``RK4`` step map (its ``tau``, ``name``, ``loop``).
        k: [3n] gains.  points: name -> state x [3n] at which to linearise.
        t_f: horizon (s), used to say which N is needed.
    Returns:
        The eigenvalues at each point (for reports).
    Raises:
        UnstableStepError: naming the eigenvalue, τλ, the point and the N that would be stable;
        also when the continuous loop itself has an eigenvalue with Re λ > 0.
    """
    eigs = {name: loop_eigenvalues(scheme.loop, x, k) for name, x in points.items()}
    for where, lams in eigs.items():
        bad = [lam for lam in lams if lam.real > 1e-9]
        if bad:
            lam = max(bad, key=lambda l: l.real)
            stable_elsewhere = [w for w, ls in eigs.items() if w != where
                                and all(l.real <= 1e-9 for l in ls)]
            raise UnstableStepError(
                f"the closed loop linearised at the {where} is unstable with these gains: "
                f"eigenvalue λ = {lam:.4g} 1/s has a positive real part; "
                + _instability_advice(scheme.loop, k, where, stable_elsewhere))
    for where, lams in eigs.items():
        for lam in lams:
            if lam.real < 0.0 and not scheme_stable(scheme.name, scheme.tau * lam):
                all_lams = np.concatenate(list(eigs.values()))
                tau_max = max_stable_step(scheme.name, all_lams, scheme.tau)
                n_min = math.ceil(t_f / tau_max) if tau_max > 0 else float("inf")
                limit = "−0.3 < τλ < 0" if scheme.name == "ab4" else "−2.78 < τλ < 0"
                raise UnstableStepError(
                    f"step τ = t_f/N = {scheme.tau:.6g} s puts the linearised closed loop outside "
                    f"the {scheme.name.upper()} stability region: eigenvalue λ = {lam:.4g} 1/s at "
                    f"the {where} gives τλ = {scheme.tau * lam:.4g} (on the real axis "
                    f"{scheme.name.upper()} needs {limit}); increase N to at least {n_min} "
                    f"(τ ≤ {tau_max:.4g} s) or lower the gains")
    return eigs
