"""The gain step of the nested Newton method: trust region and gain bounds (active set).

    bounded(checks, k, g_k, H_k, lo, hi) -> (checks, free)      KKT view of the stop test
    bounded_step(H_k, g_k, k, radius, lo, hi, free) -> (d, ν, trust region active)
    alpha_to_bounds(k, d, lo, hi) -> α                           longest step inside the bounds

H_k, g_k are the exact Hessian and gradient of J*(k) = max J (the reduced quantities of the
Riccati sweep). The step is Newton where H_k is safely positive definite and the relative gain
change stays within the radius; otherwise Levenberg–Marquardt in scaled variables d/k with the
smallest ν that satisfies both (Moré & Sorensen, in the ∞-norm, by bisection on ν).
"""

from __future__ import annotations

import numpy as np

LM_FLOOR = 1e-6  # H_k eigenvalues below LM_FLOOR·max|eig| count as (nearly) singular


def bounded(c: dict, k, g_k, H_k, lo, hi):
    """Checks with the gain bounds: gains held at a bound by their gradient (the KKT sign) are
    active; the stop test and the reduced Hessian use the free gains only. Returns (checks,
    free mask)."""
    k, g = np.asarray(k), np.asarray(g_k)
    active = ((k <= lo * (1 + 1e-12)) & (g > 0)) | ((k >= hi * (1 - 1e-12)) & (g < 0))
    free = ~active
    c = dict(c)
    c["grad_inf_k"] = float(np.abs(g[free]).max()) if free.any() else 0.0
    c["grad_inf"] = max(c["grad_inf_k"], c["grad_inf_delta"], c["grad_inf_phi"])
    H = np.asarray(H_k)[np.ix_(free, free)]
    eig = np.linalg.eigvalsh(H) if free.any() and np.all(np.isfinite(H)) else np.array([np.inf])
    c["min_eig_reduced_hessian"] = float(eig[0])
    c["max_abs_eig_reduced_hessian"] = float(np.abs(eig).max()) if np.isfinite(eig).all() else 1.0
    c["active_bounds"] = [int(j) for j in np.flatnonzero(active)]
    return c, free


def bounded_step(H_k, g_k, k, radius, lo, hi, free):
    """Trust-region step on the free gains; a free gain at a bound that the step would push out
    joins the active set (d_j = 0) and the step is recomputed. Returns (d, ν, active TR)."""
    k, H, g = np.asarray(k), np.asarray(H_k), np.asarray(g_k)
    free = free.copy()
    while True:
        d = np.zeros_like(k)
        nu, tr = 0.0, False
        if free.any():
            d_f, nu, tr = trust_region_step(H[np.ix_(free, free)], g[free], k[free], radius)
            d[free] = d_f
        out = ((k <= lo * (1 + 1e-12)) & (d < 0)) | ((k >= hi * (1 - 1e-12)) & (d > 0))
        if not out.any():
            return d, nu, tr
        free &= ~out


def alpha_to_bounds(k, d, lo, hi) -> float:
    """Largest α ≤ 1 with lo ≤ k + αd ≤ hi."""
    k, d = np.asarray(k), np.asarray(d)
    alpha = 1.0
    for j in range(k.shape[0]):
        if d[j] < 0:
            alpha = min(alpha, (k[j] - lo[j]) / -d[j])
        elif d[j] > 0:
            alpha = min(alpha, (hi[j] - k[j]) / d[j])
    return max(alpha, 0.0)


def trust_region_step(H_k, g_k, k, radius: float):
    """Gain step of the reduced problem min_k J*(k) (H_k, g_k its exact Hessian and gradient).

    Newton, d = −H_k⁻¹g_k, when H_k is safely positive definite and the step changes no gain by
    more than ``radius`` (relative); otherwise Levenberg–Marquardt (H_k + νD⁻²) d = −g_k in the
    scaled variables d̃ = d/k, with the smallest ν that gives a positive definite matrix and
    ‖d̃‖∞ ≤ radius (Moré & Sorensen's trust region in the ∞-norm, by bisection on ν).
    Returns (d [n_k], ν, whether the trust region was active).
    """
    D = np.asarray(k)
    Hs = D[:, None] * np.asarray(H_k) * D[None, :]
    gs = D * np.asarray(g_k)
    e, V = np.linalg.eigh(0.5 * (Hs + Hs.T))
    scale = max(np.abs(e).max(), 1e-300)
    nu_min = max(0.0, LM_FLOOR * scale - e[0])
    b = V.T @ gs

    def step(nu):
        return -(V @ (b / (e + nu)))

    d = step(nu_min)
    if np.abs(d).max() <= radius:
        return D * d, nu_min, False
    lo, hi = nu_min, nu_min + np.linalg.norm(gs) / radius + scale
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if np.abs(step(mid)).max() <= radius else (mid, hi)
    return D * step(hi), hi, True


def next_radius(radius: float, active: bool, alpha: float, alpha_max: float, step: float) -> float:
    """The trust radius after a line search: doubled (to 2 at most) after a full step the radius
    capped, shrunk to twice the relative step taken after a shortened one (not below 10⁻³)."""
    if active and alpha == alpha_max:
        return min(2.0, 2.0 * radius)
    return max(1e-3, min(radius, 2.0 * step) if alpha < alpha_max else radius)
