"""The L2-gain certificate of a saddle point, checked on independent responses (issue 6, item 1).

A saddle point (k*, δ*, φ*) of the game at μ* with value J* (docs/formulation.md §10) says that, for
every fault φ and initial-state offset δ in the region where it is a maximum,

    J(k*, φ, δ; μ*) ≤ J*   ⇔   ‖z‖²_L2 ≤ J* + μ* (‖φ‖²_L2 + δᵀ P0 δ),   z = (Q^½ q̂, R^½ u),

with the game's Q, R, P0 over the game's horizon [0, t_f]. For a continuous response of the
independent simulator the margin is  bound − ‖z‖²;  a negative margin is a violation, shown
with its likely reason:

* ``unbounded`` — the response left the simulator's bound: far outside any local region;
* ``discretisation`` — the shortfall is within the measured gap between the discrete cost and
  the continuous one (the left-rectangle sum (55) is first order; the AB4 model itself is
  only faithful for faults that are smooth on the grid);
* ``outside the local region`` — the fault is larger (peak per channel) than the worst case
  φ*: the saddle point is a local maximum of the nonlinear game, and says nothing that far out;
* ``nonlinearity`` — the fault is no larger than φ*, yet the bound fails: the robot's
  nonlinearity (or a fault shape the grid does not resolve) makes the local maximum not global.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["Certificate", "Margin", "REASONS"]

REASONS = ("unbounded", "discretisation", "outside the local region", "nonlinearity")
ROUNDOFF = 1e-12  # a margin this far below zero (relative) is equality: the tight case


@dataclasses.dataclass(frozen=True)
class Margin:
    """The certificate's inequality for one response.

    Attributes:
        z2: ‖z‖²_L2 of the response (game weights).  phi2: ‖φ‖²_L2 (all channels).
        delta2: δᵀP0δ of its initial-state offset.  bound: J* + μ*(phi2 + delta2).
        margin: bound − z2 (None when the response is not bounded).
        relative: margin / bound.  verdict: "held" (margin ≥ 0 up to round-off), "violated",
        "unbounded" or "failed" (an integrator failure).  reason: the sentence with the numbers
        behind a verdict other than "held".  cause: one of :data:`REASONS` ("" when held).
    """

    z2: float | None
    phi2: float | None
    delta2: float
    bound: float | None
    margin: float | None
    relative: float | None
    verdict: str
    reason: str = ""
    cause: str = ""

    @property
    def held(self) -> bool:
        return self.verdict == "held"

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def not_bounded(status: str, reason: str, delta2: float = 0.0) -> Margin:
    """The margin of a run that did not finish: "unbounded" (cause unbounded) or "failed"."""
    verdict = "unbounded" if status == "unbounded" else "failed"
    return Margin(None, None, delta2, None, None, None, verdict, reason,
                  "unbounded" if verdict == "unbounded" else "")


@dataclasses.dataclass(frozen=True, eq=False)
class Certificate:
    """μ*, J* and what they cover.

    Attributes:
        mu: μ* (the certified L2-gain weight; γ* = √μ*).  J: J* (game value at the saddle).
        P0: [3n, 3n] initial-state weight, or None (no initial-state player: δ must be 0).
        phi_peak: [n_phi] max_i |φ*_i| per channel — the size of the region the saddle point
            speaks for (used to explain violations).  discretisation: the relative gap
            |‖z‖²_discrete − ‖z‖²_continuous| / ‖z‖²_continuous measured on the same gains
            (fault-free run and worst-case replay; 0 when unknown).
    """

    mu: float
    J: float
    P0: np.ndarray | None = None
    phi_peak: np.ndarray | None = None
    discretisation: float = 0.0

    def __post_init__(self):
        for name in ("mu", "J", "discretisation"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) \
                    or not math.isfinite(v):
                raise ValueError(f"certificate {name} must be a finite number, got {v!r}")
        if self.mu <= 0:
            raise ValueError(f"certificate mu must be positive, got {self.mu!r}")
        if self.discretisation < 0:
            raise ValueError(f"certificate discretisation must be ≥ 0, got {self.discretisation!r}")
        if self.P0 is not None:
            object.__setattr__(self, "P0", np.asarray(self.P0, dtype=np.float64))
        if self.phi_peak is not None:
            object.__setattr__(self, "phi_peak", np.asarray(self.phi_peak, dtype=np.float64))

    def bound(self, phi2: float, delta=None) -> float:
        """J* + μ*(‖φ‖² + δᵀP0δ)."""
        return self.J + self.mu * (phi2 + self.delta2(delta))

    def delta2(self, delta) -> float:
        if delta is None:
            return 0.0
        delta = np.asarray(delta, dtype=np.float64)
        if not np.any(delta):
            return 0.0
        if self.P0 is None:
            raise ValueError("this certificate has no initial-state player (P0 = None): it "
                             "covers δ = 0 only")
        return float(delta @ (self.P0 @ delta))

    def check(self, response, delta=None) -> Margin:
        """The margin of one :class:`~minmaxpid.evaluation.simulator.Response` (its energies
        must use the game's Q, R; ``delta``: its offset from the game's x̄0, default 0)."""
        d2 = self.delta2(delta)
        if response.status != "ok":
            why = (f"the response left the simulator's bound at t = {response.t_end:.4g} s: "
                   "the fault destabilised the loop, far outside the region the saddle point "
                   "speaks for" if response.status == "unbounded" else response.reason)
            return not_bounded(response.status, why, d2)
        z2 = float(response.energy["z"])
        phi2 = float(np.sum(response.energy["phi"]))
        return self.check_energies(z2, phi2, d2, peaks=np.abs(response.phi).max(axis=0))

    def check_energies(self, z2: float, phi2: float, delta2: float = 0.0,
                       peaks=None) -> Margin:
        """The margin from the energies (and the fault's peak per channel, for the reason)."""
        bound = self.J + self.mu * (phi2 + delta2)
        margin = bound - z2
        relative = margin / bound if bound != 0 else math.copysign(math.inf, margin)
        if margin >= -ROUNDOFF * max(abs(bound), abs(z2)):
            return Margin(z2, phi2, delta2, bound, margin, relative, "held")
        cause, why = self._explain(z2, margin, peaks)
        return Margin(z2, phi2, delta2, bound, margin, relative, "violated", why, cause)

    def _explain(self, z2: float, margin: float, peaks) -> tuple[str, str]:
        short = -margin
        if short <= self.discretisation * z2:
            return "discretisation", (
                f"short by {short:.3g} = {100 * short / z2:.2g} % of ‖z‖², within the "
                f"{100 * self.discretisation:.2g} % measured between the discrete cost J* "
                "is made of and the continuous one")
        if peaks is not None and self.phi_peak is not None:
            peaks = np.asarray(peaks, dtype=np.float64)
            over = peaks / np.where(self.phi_peak > 0, self.phi_peak, np.inf)
            c = int(np.argmax(over))
            if over[c] > 1.0:
                return "outside the local region", (
                    f"short by {short:.3g}; the fault's peak on channel {c + 1} is "
                    f"{peaks[c]:.3g}, {over[c]:.3g}× the worst case's {self.phi_peak[c]:.3g}: "
                    "the saddle point is a local maximum and does not speak for faults this "
                    "large")
        return "nonlinearity", (
            f"short by {short:.3g} = {100 * short / z2:.2g} % of ‖z‖² although the fault is "
            "no larger than the worst case on any channel: the robot's nonlinearity (or a fault "
            "shape the discrete grid does not resolve) makes the local maximum not global here")
