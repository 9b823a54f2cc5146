"""Tuning goals as hard constraints on the gains: pole decay and damping at the set-point.

    PoleConstraints(min_decay=0.0, min_damping=0.0)
    constraints.margins(loop, k) -> PoleMargins        constraints.check(loop, k)   (raises)
    feasible_gains(loop, k, constraints) -> (k, margins)   the nearest feasible gains, or k

The min–max synthesis alone may make a pole of the loop very slow: on the paper's robot it drives
K_I1 to 0.21, a pole at −0.0023 1/s (a 430 s time constant), integral action in name only
(issue 13). Peers forbid that with pole goals (MATLAB systune's TuningGoal.Poles: minimum decay
and minimum damping; hinfstruct with pole bounds). Here, with λ the eigenvalues of ∂f/∂x of the
closed loop at the set-point (x = 0, φ = 0, the gains k; filter states included):

- ``min_decay`` σ ≥ 0 (1/s): every pole has Re λ ≤ −σ (a time constant of at most 1/σ);
- ``min_damping`` ζ_min ∈ [0, 1): every pole has ζ = −Re λ / |λ| ≥ ζ_min (real poles have ζ = 1).

The synthesis treats them as part of what makes gains admissible (with positivity and the
discrete loop's stability): a trial that violates them is refused, so no result can violate
them. When the initial gains violate them, :func:`feasible_gains` first moves the gains (in
log k) to where the worst margin is largest; if even that is negative the constraints are
infeasible for this robot and the synthesis says so.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.optimize

from .discretize.stability import loop_eigenvalues


@dataclasses.dataclass(frozen=True)
class PoleMargins:
    """Where the gains stand against the constraints.

    Attributes:
        poles [n_x] complex (1/s), slowest first.  decay: min −Re λ (1/s).  damping: min ζ.
        decay_margin: decay − σ.  damping_margin: damping − ζ_min.  ok: both ≥ 0.
        worst: the pole that sets the smaller relative margin.
    """

    poles: np.ndarray
    decay: float
    damping: float
    decay_margin: float
    damping_margin: float
    worst: complex

    @property
    def ok(self) -> bool:
        return self.decay_margin >= 0.0 and self.damping_margin >= 0.0

    def to_json(self) -> dict:
        return {"decay": self.decay, "damping": self.damping, "decay_margin": self.decay_margin,
                "damping_margin": self.damping_margin,
                "worst_pole": {"re": self.worst.real, "im": abs(self.worst.imag)}, "ok": self.ok}


@dataclasses.dataclass(frozen=True)
class PoleConstraints:
    """min_decay σ (1/s, ≥ 0) and min_damping ζ_min (in [0, 1)); 0 = no constraint."""

    min_decay: float = 0.0
    min_damping: float = 0.0

    def __post_init__(self):
        for name, hi in (("min_decay", math.inf), ("min_damping", 1.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or not 0.0 <= v < hi:
                rng = "a finite number ≥ 0 (1/s)" if hi == math.inf else "a number in [0, 1)"
                raise ValueError(f"{name} must be {rng}, got {v!r}")
            object.__setattr__(self, name, float(v))

    @property
    def active(self) -> bool:
        return self.min_decay > 0.0 or self.min_damping > 0.0

    def margins(self, loop, k) -> PoleMargins:
        lams = np.asarray(loop_eigenvalues(loop, np.zeros(loop.n_x), np.asarray(k, dtype=float)))
        lams = np.array(sorted(lams, key=lambda l: (-l.real, abs(l.imag))))
        zeta = np.where(np.abs(lams) > 0.0, -lams.real / np.maximum(np.abs(lams), 1e-300), 0.0)
        decay, damping = float(np.min(-lams.real)), float(np.min(zeta))
        rel = np.minimum((-lams.real - self.min_decay) / max(self.min_decay, 1.0),
                         zeta - self.min_damping)
        return PoleMargins(lams, decay, damping, decay - self.min_decay,
                           damping - self.min_damping, complex(lams[int(np.argmin(rel))]))

    def violation(self, loop, k) -> str | None:
        """None when k meets the constraints, else a sentence naming the pole and the bound."""
        if not self.active:
            return None
        m = self.margins(loop, k)
        if m.decay_margin < 0.0:
            return (f"pole {_fmt(m.poles[0])} 1/s decays at {m.decay:.4g} 1/s, below min_decay = "
                    f"{self.min_decay:g} 1/s")
        if m.damping_margin < 0.0:
            return (f"pole {_fmt(m.worst)} 1/s has damping {m.damping:.4g}, below min_damping = "
                    f"{self.min_damping:g}")
        return None


def _fmt(lam: complex) -> str:
    return f"{lam.real:.4g}" + (f" ± {abs(lam.imag):.4g}i" if abs(lam.imag) > 0 else "")


def feasible_gains(loop, k, constraints: PoleConstraints, *, box: float = math.log(100.0)):
    """Gains that meet the constraints: k itself when it does, else gains near k in log k.

    First Nelder–Mead on the worst relative margin (decay in units of max(σ, 1)) until it is 1 %
    inside; then, from there, the nearest such gains (min ‖log k' − log k‖² with the margin ≥ 1 %,
    SLSQP, kept only when feasible and nearer). Within a factor e^box of k.
    Returns (gains, PoleMargins at them); the margins are negative when no feasible gains were
    found (the constraints are then infeasible as far as this search can tell).
    """
    k = np.asarray(k, dtype=float)
    m = constraints.margins(loop, k)
    if m.ok:
        return k, m
    theta0 = np.log(k)
    scale = max(constraints.min_decay, 1.0)

    def worst(theta):  # the smaller relative margin, > 0 inside
        if np.any(np.abs(theta - theta0) > box):
            return -1e3
        mm = constraints.margins(loop, np.exp(theta))
        return min(mm.decay_margin / scale, mm.damping_margin)

    class Inside(Exception):
        pass

    best = [theta0, worst(theta0)]

    def f(theta):
        v = worst(theta)
        if v > best[1]:
            best[:] = [np.array(theta), v]
        if v >= 0.01:
            raise Inside
        return -v

    try:
        scipy.optimize.minimize(f, theta0, method="Nelder-Mead",
                                options={"maxfev": 4000, "xatol": 1e-6, "fatol": 1e-9})
    except Inside:
        pass
    theta = best[0]
    if best[1] >= 0.01:  # feasible: move back toward k while staying 1 % inside
        res = scipy.optimize.minimize(
            lambda t: float(np.sum((t - theta0) ** 2)), theta, jac=lambda t: 2.0 * (t - theta0),
            method="SLSQP", bounds=[(t - box, t + box) for t in theta0],
            constraints=[{"type": "ineq", "fun": lambda t: worst(t) - 0.01}],
            options={"maxiter": 100, "ftol": 1e-10})
        if worst(res.x) >= 0.0 and np.sum((res.x - theta0) ** 2) < np.sum((theta - theta0) ** 2):
            theta = res.x
    k_best = np.exp(theta)
    return k_best, constraints.margins(loop, k_best)
