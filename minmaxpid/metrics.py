"""Response metrics of a discrete trajectory (consumed by the CLI and reports).

Definitions:
- settling time of joint j: the first t_i after which |q̂_j| stays within ``band``·|q̂_j(0)|
  (2 % by default) up to t_N; None when not settled by t_N or when q̂_j(0) = 0;
- cost terms: the two parts of eq. (55) at φ = 0, τ Σ_{i<N} q̂_iᵀQq̂_i and τ Σ_{i<N} u_iᵀRu_i
  (with quadrature="ab4", τ Σ_{i<N} w_i q̂_iᵀQq̂_i and τ Σ_{i<N} w_i u_iᵀRu_i, docs/quadrature.md).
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


def cost_terms(traj, weights, quadrature: str = "rectangle") -> dict[str, float]:
    """The position and control parts of J (eq. 55: left-rectangle sum over i < N by default;
    ``quadrature="ab4"``: the problem's 4th-order weights w_i, as the objective sums them)."""
    tau = float(traj.t[1] - traj.t[0])
    q_hat, u = traj.q_hat[:-1], traj.u[:-1]
    if quadrature == "rectangle":  # the paper's (55), unchanged
        return {"position": tau * float(np.einsum("ij,jk,ik->", q_hat, weights.Q, q_hat)),
                "control": tau * float(np.einsum("ij,jk,ik->", u, weights.R, u))}
    w = quadrature_weights(q_hat.shape[0], quadrature)
    return {"position": tau * float(np.einsum("i,ij,jk,ik->", w, q_hat, weights.Q, q_hat)),
            "control": tau * float(np.einsum("i,ij,jk,ik->", w, u, weights.R, u))}
