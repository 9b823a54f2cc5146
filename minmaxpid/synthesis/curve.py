"""The robustness–performance curve: constrained saddle points from just above μ* to the fault-free end.

    robustness_curve(game, start, mu_star, *, J_free, points=8, options=NewtonOptions()) -> Curve

A control engineer chooses between robustness (a small L2 gain γ = √μ from faults to the
weighted error) and performance (a small worst-case cost J*). Every μ ≥ μ* has its own best
gains: the constrained saddle point of :mod:`.constrained` (on the concavity wall near μ*, where
only gains close to μ*'s keep the maximiser's problem concave; in the interior further up). The
curve lists them, from (1 + ε)μ* up to where J* is within 1 % of the fault-free optimum J_free
= min_k J(k, φ = 0, δ = 0) (:func:`.nominal.tune_nominal`); J* falls as μ rises.

The μ grid: factors 1.01, 1.1, 1.3, 1.7, 2.5, 4, 7, 12, … of μ* (ratios growing towards ×2),
each point warm-started from the last one (from μ*'s gains and maximum again where that start
"failed"); it stops at the first point within 1 % of J_free once ``points`` points are there, or
after ``max_points``. The synthesis starts the points from 1.5 μ* on (:data:`SPLIT`) from the
bisection's gains instead, as a second chain that another process computes beside the first
(:func:`curve_part`, :func:`joined`).

Which point the synthesis reports as *the* tuned gains is a rule of :func:`.pipeline.synthesize`
(docs/decisions.md, "The robustness–performance curve"): a μ the user names, else the point with
the best guaranteed bound J* + μE for a fault energy budget E the user names, else the
bisection's interior saddle point.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from ..constraints import PoleConstraints
from .certified import maximum_from_above
from .constrained import ConstrainedSaddle, constrained_saddle
from .lanczos import top_eigenpair
from .._jax import jnp
from .game import Game, game_objective
from .saddle import NewtonOptions

FACTORS = (1.01, 1.1, 1.3, 1.7, 2.5, 4.0, 7.0, 12.0, 20.0, 35.0, 60.0, 100.0, 200.0, 400.0,
           800.0, 1600.0, 3200.0)
WITHIN = 0.01  # the curve's end: J* ≤ (1 + WITHIN)·J_free
BRANCH_RTOL = 1e-5  # two maxima at one μ and one k with J this close are the same one
WATCH = (1, 4, 16, 24, 32)  # the wall solve's iterates tested against the branch as it runs:
                    # a test (a maximum from above) costs about two iterations, and an iterate
                    # that left the branch is not expected to come back, so the solve stops at
                    # the first tested one off it. At 1.01 μ* on the paper's robot (N = 2000)
                    # iterate 1 already had: untested, the solve ran its 40 iterations and the
                    # fall-back's bisection went back to the start (264 s against 119 s with the
                    # test). At 1.1 μ* it left after iterate 17: with 16 the last test, the solve
                    # ran 23 iterations off the branch.
SPLIT = 1.5  # with an upper start (robustness_curve), the points from SPLIT·μ* on start from it,
             # as a second chain that another process computes beside the first: the
             # synthesis's is the bisection's saddle point, whose μ_u lies between the 1.3 μ*
             # and 1.7 μ* points on the paper's robot (1.60 μ*). Measured there (N = 2000, one
             # core): from its gains (w = 0) the 1.7 μ* point took 124 s (tracing included) to
             # a KKT point at J* = 0.37685215, the chain from the 1.3 μ* point 85 s to
             # 0.37685258; the 4 μ* point 63 s from them, 136 s from μ*'s point (not converged)


@dataclasses.dataclass(frozen=True)
class CurvePoint:
    """One point of the curve.

    Attributes:
        mu, gamma (= √μ): the L2-gain weight and gain.  J: J* (the worst case at μ).
        J_nominal: J at these gains with no fault (φ = 0, δ = 0).  k [n_k]: the gains.
        slowest_pole: (re, im) of the slowest pole of the loop at the set-point (1/s).
        status: the constrained saddle's status (its reason: ``saddle.reason``, in result.json
            ``reason``).  active: its active constraints.
        multipliers: their KKT multipliers.  stationarity: the KKT residual.
        fault_energy: e* = τ Σ‖φ*_i‖² + δ*ᵀP0δ*, the energy of the worst fault at this point
            (the game's penalty; d J*/dμ = −e* where the wall does not bind).
        on_branch: whether the maximum is the one reached from w = 0 with μ stepped down
            from 2μ (:func:`.certified.maximum_from_above`), the branch μ_c and μ* are
            defined on; False when that ascent fails or ends at another J; None for a failed
            point. An off-branch maximum is concave, but only locally a worst case.
    """

    mu: float
    gamma: float
    J: float
    J_nominal: float
    k: np.ndarray
    slowest_pole: tuple[float, float]
    status: str
    active: tuple
    multipliers: dict
    stationarity: float
    fault_energy: float
    saddle: ConstrainedSaddle = dataclasses.field(repr=False, compare=False)
    on_branch: bool | None = None

    def to_json(self) -> dict:
        return {"mu": self.mu, "gamma": self.gamma, "J": self.J, "J_nominal": self.J_nominal,
                "gains": self.k.tolist(), "slowest_pole": {"re": self.slowest_pole[0],
                                                           "im": self.slowest_pole[1]},
                "status": self.status, "active": list(self.active),
                "multipliers": self.multipliers, "stationarity": self.stationarity,
                "worst_fault_energy": self.fault_energy, "on_branch": self.on_branch,
                "reason": self.saddle.reason}


@dataclasses.dataclass(frozen=True)
class Curve:
    """Outcome of :func:`robustness_curve`: the points (μ rising), J_free, and why it stopped."""

    points: tuple[CurvePoint, ...]
    J_free: float
    mu_star: float
    reason: str

    def to_json(self) -> dict:
        return {"mu_star": self.mu_star, "J_free": self.J_free, "reason": self.reason,
                "points": [p.to_json() for p in self.points]}


def _on_branch(game: Game, options: NewtonOptions, k, mu: float, J: float):
    """The maximum from above at (k, μ) when its J is J's (the same maximum), else None."""
    above = maximum_from_above(game, options, 0.1 * options.tol, k, mu)
    return above if above is not None and abs(float(above.checks["J"]) - J) <= BRANCH_RTOL * abs(J) \
        else None


class _BranchWatch:
    """The branch test at the wall solve's iterates :data:`WATCH`, as it runs: False (stop) at
    the first one whose maximum is off the branch. Keeps the last iterate found on it."""

    def __init__(self, game: Game, options: NewtonOptions, mu: float):
        self.game, self.options, self.mu = game, options, mu
        self.good, self.above = 0, None  # the start, untested
        self.bad = None                  # the iterate it stopped at

    def __call__(self, i: int, k, J: float) -> bool:
        if i not in WATCH:
            return True
        got = _on_branch(self.game, self.options, k, self.mu, J)
        if got is None:
            self.bad = i
            return False
        self.good, self.above = i, got
        return True


def _last_on_branch(game: Game, options: NewtonOptions, r: ConstrainedSaddle, good: int = 0,
                    above=None):
    """The wall solve's last accepted iterate whose maximum is on the branch, as a
    ConstrainedSaddle ("not converged"), or None. Bisection on the path between iterate
    ``good`` (on the branch, with its maximum from above ``above``; the start, tested here,
    by default) and the last (off it): an iterate that left the branch is not expected to
    come back."""
    path = r.path

    def test(i):
        k, J = path[i]
        return _on_branch(game, options, k, r.mu, J)

    if above is None:
        good = 0
        above = test(0) if len(path) >= 2 else None
    if above is None:
        return None
    bad = len(path) - 1
    while bad - good > 1:
        mid = (good + bad) // 2
        got = test(mid)
        if got is None:
            bad = mid
        else:
            good, above = mid, got
    m, _, _ = top_eigenpair(game, above.sweep, r.mu)
    k, J = path[good]
    return dataclasses.replace(
        r, status="not converged", k=np.asarray(k), delta=np.asarray(above.delta),
        phi=np.asarray(above.phi), J=float(above.checks["J"]), point_threshold=float(m),
        active=(), multipliers={}, kkt={**r.kkt, "stationarity": math.nan},
        reason=f"the wall solve's iterate {good} of {len(path) - 1}, the last whose maximum is on "
               f"the branch followed from above (J = {J:.6g}; the solve itself ended at "
               f"J = {r.J:.6g} off it: {r.reason})")


def curve_point(game: Game, mu: float, start, options: NewtonOptions) -> CurvePoint:
    """The constrained saddle point at μ as a :class:`CurvePoint`.

    Where the solve's maximum is off the branch, the point is its last iterate on it
    (:func:`_last_on_branch`), "not converged"; where even that fails, the solve's own point,
    reported off the branch. The wall solve is tested against the branch as it runs
    (:data:`WATCH`) and stops at the first iterate off it."""
    watch = _BranchWatch(game, options, mu)
    r = constrained_saddle(game, mu, start, options=options, watch=watch)
    on_branch = None
    if r.status != "failed":
        # Measured on the paper's robot (N = 2000): the 1.01 μ* point's gains have μ_c = 2.16
        # from w = 0, their maximum at 1.07 is on another branch that the wall solve's warm
        # starts carried along.
        if watch.bad is not None:
            on_branch = False
        elif r.path and watch.above is not None and watch.good == len(r.path) - 1:
            on_branch = True  # its last iterate, tested as it ran
        else:
            on_branch = _on_branch(game, options, r.k, mu, r.J) is not None
        if not on_branch:
            back = _last_on_branch(game, options, r, watch.good, watch.above)
            if back is not None:
                r, on_branch = back, True
    p = game.problem
    k = np.asarray(r.k)
    lam = PoleConstraints().margins(p.loop, k).poles[0]
    _, d0, f0 = game.zero_point(k)
    J_nominal = float(game_objective(p.scheme, p.weights, jnp.asarray(p.x0),
                                     jnp.asarray(game.P0_array), jnp.asarray(k), d0, f0, 0.0))
    delta = np.asarray(r.delta)
    energy = float(p.horizon.tau * np.sum(np.asarray(r.phi) ** 2)
                   + delta @ (np.asarray(game.P0_array) @ delta))
    return CurvePoint(float(mu), math.sqrt(mu), float(r.J), J_nominal, k,
                      (float(lam.real), float(abs(lam.imag))), r.status, r.active,
                      r.multipliers, float(r.kkt.get("stationarity", math.nan)), energy, r,
                      on_branch)


def _checked_grid(mu_star: float, J_free: float, points, max_points: int,
                  extra: tuple[float, ...]) -> list[float]:
    """The μ grid of :func:`robustness_curve` (rising), after its arguments are checked."""
    if not (math.isfinite(mu_star) and mu_star > 0):
        raise ValueError(f"mu_star must be a finite positive number, got {mu_star!r}")
    if not (math.isfinite(J_free) and J_free > 0):
        raise ValueError(f"J_free must be a finite positive number, got {J_free!r}")
    if isinstance(points, bool) or not isinstance(points, int) or not 2 <= points <= max_points:
        raise ValueError(f"points must be an integer in [2, {max_points}], got {points!r}")
    for mu in extra:
        if not (math.isfinite(mu) and mu > mu_star):
            raise ValueError(f"every extra μ must be finite and above μ* = {mu_star:.6g}, got {mu!r}")
    return _grid(mu_star, max_points, extra)


def _grid(mu_star: float, max_points: int, extra: tuple[float, ...]) -> list[float]:
    return sorted({f * mu_star for f in FACTORS[:max_points]} | set(extra))


def upper_grid(mu_star: float, extra: tuple[float, ...] = (),
               max_points: int = len(FACTORS)) -> list[float]:
    """The μ of the curve's upper chain (from :data:`SPLIT`·μ* on), rising."""
    return [mu for mu in _grid(mu_star, max_points, extra) if mu >= SPLIT * mu_star]


@dataclasses.dataclass(frozen=True)
class CurvePart:
    """The points of one chain of the curve (:func:`curve_part`); ``reason`` says why the
    curve ended there (J* within 1 % of J_free), None where it goes on."""

    points: tuple[CurvePoint, ...]
    reason: str | None


def _chain(game: Game, grid, first, start, *, J_free: float, points: int, before: int,
           extra: tuple[float, ...], options: NewtonOptions, progress) -> CurvePart:
    """The constrained saddle points at the μ of ``grid``, the first from ``first``, each
    after it from the last one (from ``start``, μ*'s point, again where that failed);
    ``before`` points precede them on the curve."""
    out: list[CurvePoint] = []
    warm = first
    for mu in grid:
        pt = curve_point(game, mu, warm, options)
        if pt.status == "failed" and warm is not start:
            # The last point's gains may have no concave maximum at this μ on the branch
            # reachable from w = 0 (measured at N = 500 on the paper's robot: the 1.01 μ*
            # point's gains have μ_c = 2.40 there, their maximum at 1.11 lies on another
            # branch). μ*'s gains are concave at every μ above μ*: start again from them.
            pt = curve_point(game, mu, start, options)
        out.append(pt)
        if progress is not None:
            progress({"event": "curve", "mu": mu, "J": pt.J, "status": pt.status,
                      "active": list(pt.active)})
        if pt.status in ("converged", "not converged"):
            warm = (pt.saddle.k, pt.saddle.delta, pt.saddle.phi)
        done = pt.status == "converged" and pt.J <= (1.0 + WITHIN) * J_free
        if done and before + len(out) >= points and max(extra, default=0.0) <= mu:
            return CurvePart(tuple(out), f"J* = {pt.J:.6g} at μ = {mu:.6g} is within "
                                         f"{WITHIN:.0%} of the fault-free optimum {J_free:.6g}")
    return CurvePart(tuple(out), None)


def curve_part(game: Game, start, mu_star: float, *, J_free: float, points: int = 8,
               max_points: int = len(FACTORS), options: NewtonOptions = NewtonOptions(),
               extra: tuple[float, ...] = (), upper_start=None, lower: CurvePart | None = None,
               progress: Callable[[dict], None] | None = None) -> CurvePart:
    """One of the two chains of :func:`robustness_curve`, so that two processes can compute
    them side by side: the points below :data:`SPLIT`·μ* from ``start`` (neither
    ``upper_start`` nor ``lower`` given), else those from SPLIT·μ* on, from ``upper_start``,
    or without it from the last point of ``lower`` (the lower chain: then the two are one
    chain). The other arguments are :func:`robustness_curve`'s."""
    grid = _checked_grid(mu_star, J_free, points, max_points, extra)
    below = [mu for mu in grid if mu < SPLIT * mu_star]
    common = dict(J_free=J_free, points=points, extra=extra, options=options, progress=progress)
    if upper_start is None and lower is None:
        return _chain(game, below, start, start, before=0, **common)
    first = upper_start
    if first is None:  # where the lower chain's warm start ended
        ended = [p for p in lower.points if p.status in ("converged", "not converged")]
        first = start if not ended else (ended[-1].saddle.k, ended[-1].saddle.delta,
                                         ended[-1].saddle.phi)
    return _chain(game, grid[len(below):], first, start, before=len(below), **common)


def joined(mu_star: float, J_free: float, max_points: int, lower: CurvePart,
           upper: CurvePart | None) -> Curve:
    """The curve of the two chains (``upper`` unused where the lower one ended the curve)."""
    parts = (lower,) if lower.reason is not None or upper is None else (lower, upper)
    reason = parts[-1].reason or (f"{max_points} points without J* within {WITHIN:.0%} of the "
                                  f"fault-free optimum")
    return Curve(tuple(p for part in parts for p in part.points), float(J_free), float(mu_star),
                 reason)


def robustness_curve(game: Game, start, mu_star: float, *, J_free: float, points: int = 8,
                     max_points: int = len(FACTORS), options: NewtonOptions = NewtonOptions(),
                     extra: tuple[float, ...] = (), upper_start=None,
                     progress: Callable[[dict], None] | None = None) -> Curve:
    """Constrained saddle points at μ = f·μ* for the factors f of :data:`FACTORS`.

    Args:
        game: the game.  start: (k, δ, φ) concave at (1 + ε)μ* (μ*'s gains and maximum).
        mu_star: μ* (finite, > 0).  J_free: the fault-free optimum J (> 0).
        points: at least this many points (≥ 2).  max_points: at most this many.
        options: the Newton solves' options.  extra: further μ values (> μ*) to include,
            e.g. one the user names.
        upper_start: (k, δ, φ) concave at :data:`SPLIT`·μ*, from which the points from there
            on start instead of from the point below (the synthesis passes the bisection's
            gains with w = 0, so that a second process can compute those points beside the
            first: :func:`curve_part`); None: one chain.
        progress: called with a dict per point.
    Returns:
        :class:`Curve`.
    """
    kwargs = dict(J_free=J_free, points=points, max_points=max_points, options=options,
                  extra=extra, progress=progress)
    lower = curve_part(game, start, mu_star, **kwargs)
    upper = None if lower.reason is not None else curve_part(
        game, start, mu_star, upper_start=upper_start, lower=lower, **kwargs)
    return joined(mu_star, J_free, max_points, lower, upper)


__all__ = ["Curve", "CurvePart", "CurvePoint", "curve_part", "curve_point", "joined",
           "robustness_curve", "upper_grid"]
