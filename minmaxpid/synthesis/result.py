"""What :func:`.pipeline.synthesize` takes and returns: :class:`SynthesisOptions`,
:class:`Synthesis` (the outcome, with μ*, the curve and the tuned point) and :class:`Trial` (one μ
the bisection tried). Plain frozen data; the algorithm is in :mod:`.bisection`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..problem import check_coarse_N, check_selection, check_workers
from .bounds import DEFAULT_CEILING, DEFAULT_FLOOR, gains_at_bounds
from .bounds import status_line as _status_line
from .curve import Curve
from .game import Game
from .saddle import NewtonOptions, Saddle
from .selection import Selection
from .smallest_mu import SmallestMu

__all__ = ["FEASIBLE", "Synthesis", "SynthesisOptions", "Trial"]

FEASIBLE = ("converged", "not a minimum in k")  # stationary and concave: μ is certified


@dataclasses.dataclass(frozen=True)
class Trial:
    """One μ tried by the bisection."""

    mu: float
    feasible: bool
    kind: str               # "bracket", "bisection" (warm start), "blend" (a start between
                            # the lowest-threshold one and the last saddle point; its failure
                            # leaves the bracket as it was) or "restart" (from the start with
                            # the lowest threshold)
    status: str
    iterations: int
    reason: str
    bracket: tuple[float, float]  # (μ_l, μ_u) after this trial
    seconds: float


@dataclasses.dataclass(frozen=True, eq=False)
class Synthesis:
    """Outcome of :func:`synthesize`.

    Attributes:
        status: "converged" (μ-bracket closed, final saddle converged with every check passing),
            "not a minimum in k" (bracket closed at a stationary, concave point whose reduced
            Hessian in k is not positive definite), "bracket not closed" (max bisection steps)
            "no feasible mu" (no trial reached a saddle point) or "infeasible constraints" (no
            gains near the initial ones meet the problem's pole constraints; nothing solved).
            With a named μ or energy budget: "converged" (a KKT point), "not converged" (the
            KKT check failed) or "infeasible mu" (no gains known concave there).
        reason: in words.  preset: the game's preset.  game: the game solved.
        mu: certified μ_u (None without one).  gamma: √μ_u.  mu_lower: the bracket's lower end.
        saddle: the saddle point at μ_u (k*, δ*, φ*, J*, checks, Newton history), or None.
        trials: every μ tried.  initial: what the initial gains give (threshold, feed-through
            bound, Proposition 1).  seconds: wall time.
        smallest: μ* = min_k μ_c(k), the smallest certifiable μ (:mod:`.smallest_mu`), or None
            when not computed.  certificate: its proof at (1 + ε)μ* (:func:`.certificate`).
        curve: the robustness–performance curve from μ* (:mod:`.curve`), or None (not
            computed, or it failed: ``initial["curve"]`` says why).
        selection: how the tuned point was chosen when the user named a μ or a fault energy
            budget (:mod:`.selection`; no bisection then: ``trials`` is empty, ``mu`` the chosen
            μ, ``saddle`` the constrained saddle point there); None: the bisection's.
    """

    status: str
    reason: str
    preset: str
    game: Game
    mu: float | None
    gamma: float | None
    mu_lower: float
    saddle: Saddle | None
    trials: tuple[Trial, ...]
    initial: dict
    seconds: float
    smallest: SmallestMu | None = None
    certificate: dict | None = None
    curve: Curve | None = None
    selection: Selection | None = None

    @property
    def gains(self) -> np.ndarray | None:
        """k* = [K_P; K_D; K_I] at μ_u, [3n]."""
        return None if self.saddle is None else self.saddle.k

    @property
    def at_bounds(self) -> list[dict]:
        """The tuned gains held at a bound (:func:`.bounds.gains_at_bounds`: gain "K_I1",
        value, bound "lower"/"upper", limit, meaning); [] without a saddle point."""
        if self.saddle is None:
            return []
        c = self.saddle.checks
        floor, ceiling = c.get("gain_bounds") or (DEFAULT_FLOOR, DEFAULT_CEILING)
        return gains_at_bounds(self.saddle.k, self.game.problem.k0, c.get("active_bounds", ()),
                               floor, ceiling)

    @property
    def status_line(self) -> str:
        """The status and the gains at a bound, e.g. "converged — K_I1 at its lower bound
        (1e-3 × initial: integral action removed)"."""
        return _status_line(self.status, self.at_bounds)


@dataclasses.dataclass(frozen=True)
class SynthesisOptions:
    """newton: the saddle solver's options.  bisection_tol: relative bracket width to stop.
    max_bisection_steps: trials after the first feasible one.  max_doublings: bracket search."""

    newton: NewtonOptions = NewtonOptions()
    bisection_tol: float = 1e-3
    max_bisection_steps: int = 60
    max_doublings: int = 12
    first_trial: float = 2.0
    descend: bool = True
    descent_iterations: int = 20
    certify_iterations: int = 5  # L-BFGS-B iterations of μ* = min_k μ_c(k); 0 = not computed
    curve_points: int = 8        # the robustness–performance curve (needs μ*); 0 = no curve
    coarse_N: int | None = None  # the searches' grid (.grid): None = automatic, 0 = none
    mu: float | None = None            # a named μ: its constrained saddle point, no bisection
    fault_energy: float | None = None  # a budget E: the curve's point of least J* + μE
    workers: int | None = None   # 1, 2 (bisection and curve side by side), None = auto (.curve_run)

    def __post_init__(self):
        if not (0 < self.bisection_tol < 1):
            raise ValueError(f"bisection_tol must be in (0, 1), got {self.bisection_tol!r}")
        c = self.curve_points
        if isinstance(c, bool) or not isinstance(c, int) or c < 0 or c == 1:
            raise ValueError(f"curve_points must be 0 or an integer ≥ 2, got {c!r}")
        check_selection(self.mu, self.fault_energy, self.certify_iterations, c)
        check_coarse_N(self.coarse_N)
        check_workers(self.workers)

    @property
    def selects(self) -> bool:
        """The tuned point is named (μ or a fault energy budget), not the bisection's."""
        return self.mu is not None or self.fault_energy is not None

    @classmethod
    def from_problem(cls, problem) -> "SynthesisOptions":
        s = problem.solver
        return cls(NewtonOptions(tol=s.newton_tol, max_iterations=s.max_newton_iterations),
                   s.bisection_tol, s.max_bisection_steps, descend=s.descent_iterations > 0,
                   descent_iterations=max(1, s.descent_iterations),
                   certify_iterations=s.certify_iterations, curve_points=s.curve_points,
                   coarse_N=s.coarse_N, mu=s.mu, fault_energy=s.fault_energy,
                   workers=s.workers)
