"""Response metrics of a discrete trajectory (consumed by the CLI and reports).

Definitions:
- settling time of joint j: the first t_i after which |q̂_j| stays within ``band``·|q̂_j(0)|
  (2 % by default) up to t_N; None when not settled by t_N or when q̂_j(0) = 0;
- cost terms: the two parts of eq. (55) at φ = 0, τ Σ_{i<N} q̂_iᵀQq̂_i and τ Σ_{i<N} u_iᵀRu_i
  (with quadrature="ab4", τ Σ_{i<N} w_i q̂_iᵀQq̂_i and τ Σ_{i<N} w_i u_iᵀRu_i, docs/quadrature.md;
  with quadrature="rk4", each step's integral by the RK4 stages of the step, as the game has it).
"""

from __future__ import annotations

import numpy as np

from .discretize.ab4 import quadrature_weights

SETTLING_BAND = 0.02  # 2 % of each joint's initial error


def settling_times(t: np.ndarray, q_hat: np.ndarray, band: float = SETTLING_BAND) -> list:
    """Per joint, the first t_i after which |q̂_j| stays within band·|q̂_j(0)| to the end.

    Args: t [N+1] s, q_hat [N+1, n]. Returns a list of n floats (s), None where the joint has
    not settled by t_N or has no initial error (a band of zero width is not a criterion).
    """
    result = []
    for j in range(q_hat.shape[1]):
        width = band * abs(q_hat[0, j])
        outside = np.nonzero(~(np.abs(q_hat[:, j]) <= width))[0]  # NaN counts as outside
        if width == 0.0 or (outside.size and outside[-1] == len(t) - 1):
            result.append(None)
        else:
            result.append(float(t[outside[-1] + 1]) if outside.size else float(t[0]))
    return result


def _rk4_terms(scheme, weights, x, k, phi):
    """[N, 2]: per step, ∫ q̂ᵀQq̂ dt and ∫ uᵀRu dt by the step's RK4 stages (φ_i held)."""
    from ._jax import jax, jnp

    loop = scheme.loop
    Q, R = jnp.asarray(weights.Q), jnp.asarray(weights.R)

    def parts(xs, kk, ph):
        q_hat, u = xs[:loop.n], loop.pid(xs, kk, ph)
        return jnp.stack([q_hat @ (Q @ q_hat), u @ (R @ u)])

    def one(xi, ph):
        return scheme.step_and_cost(xi, jnp.asarray(k), ph, parts)[1]

    return np.asarray(jax.vmap(one)(jnp.asarray(x), jnp.asarray(phi)))


def cost_terms(traj, weights, quadrature: str = "rectangle", scheme=None) -> dict[str, float]:
    """The position and control parts of J (eq. 55: left-rectangle sum over i < N by default;
    ``quadrature="ab4"``: the problem's 4th-order weights w_i, as the objective sums them;
    ``quadrature="rk4"``: the RK4 stages of each step, which needs the ``RK4`` ``scheme`` the
    trajectory was simulated with and its gains ``traj.k``)."""
    if quadrature == "rk4":
        if scheme is None or traj.k is None:
            raise ValueError("cost_terms with quadrature 'rk4' needs the RK4 scheme and a "
                             "trajectory that records its gains")
        terms = _rk4_terms(scheme, weights, traj.x[:-1], traj.k, traj.phi).sum(axis=0)
        return {"position": float(terms[0]), "control": float(terms[1])}
    tau = float(traj.t[1] - traj.t[0])
    q_hat, u = traj.q_hat[:-1], traj.u[:-1]
    if quadrature == "rectangle":  # the paper's (55), unchanged
        return {"position": tau * float(np.einsum("ij,jk,ik->", q_hat, weights.Q, q_hat)),
                "control": tau * float(np.einsum("ij,jk,ik->", u, weights.R, u))}
    w = quadrature_weights(q_hat.shape[0], quadrature)
    return {"position": tau * float(np.einsum("i,ij,jk,ik->", w, q_hat, weights.Q, q_hat)),
            "control": tau * float(np.einsum("i,ij,jk,ik->", w, u, weights.R, u))}


def high_frequency_share(phi: np.ndarray, tau: float, cutoff_hz: float | None = None) -> dict:
    """Share of a sampled signal's energy above ``cutoff_hz`` (default 1/(8τ): a quarter of the
    Nyquist frequency 1/(2τ)) — how much of φ lives at the scale of the grid.

    Measured on the orthonormal DCT-II of each channel (the even extension: no leakage from a
    signal that does not end where it starts, and Parseval holds): bin j has frequency
    j/(2Nτ) Hz. Args: phi [N, c] (held samples), tau (s). Returns {"share": overall (energy of
    all channels above the cutoff / all energy; 0 for a zero signal), "by_channel": [c],
    "cutoff_hz"}.
    """
    from scipy.fft import dct

    phi = np.asarray(phi, dtype=np.float64)
    if phi.ndim != 2 or phi.shape[0] < 2:
        raise ValueError(f"phi must have shape [N ≥ 2, channels], got {phi.shape}")
    N = phi.shape[0]
    cutoff = 1.0 / (8.0 * tau) if cutoff_hz is None else float(cutoff_hz)
    power = dct(phi, type=2, norm="ortho", axis=0) ** 2
    high = np.arange(N) / (2.0 * N * tau) > cutoff
    total, above = power.sum(axis=0), power[high].sum(axis=0)
    by_channel = [float(a / t) if t > 0 else 0.0 for a, t in zip(above, total)]
    share = float(above.sum() / total.sum()) if total.sum() > 0 else 0.0
    return {"share": share, "by_channel": by_channel, "cutoff_hz": cutoff}
