"""Bisection on the L2-gain weight μ (Section 5.1 with docs/formulation.md §6, §10).

    bisect_mu(game, options, k_start, mu_start, progress=None) -> Bisection

The synthesis (:func:`.pipeline.synthesize`) runs it from the threshold descent's point; with
the paper preset it is the whole of the paper's algorithm.

μ is *feasible* when the game has a saddle point with the maximiser's problem strictly concave
(Riccati pivots −Q_φφ(i) ≻ 0 and, with δ, V_xx(0) − 2μP0 ≺ 0): :func:`.saddle.solve_saddle`
reaches a stationary point without losing concavity. μ* is the smallest feasible μ, γ* = √μ*.
The paper's test (J* ≤ 0) cannot work when x0 ≠ x_d and is not used.

Bracket. μ_l = 0 is a true lower bound (the feed-through bound σ_max([K_P F_p, K_D F_v])²·‖R‖
and Proposition 1's μ_lo hold for given gains only, not for the game: they are reported, not
trusted). The gains first descend the concavity threshold μ_c(k) (:mod:`.initialise`: without
it the continuation can end on a branch of lazy gains whose floor is far above μ*); the first
trial is twice the threshold of the gains reached (so that Newton starts concave), doubled until
feasible.

Steps. Each trial μ (the bisection midpoint) starts from the last feasible saddle point if
that is concave at μ, else from a blend of it with the known start of the lowest concavity
threshold μ_c (the threshold-descent point, or an earlier saddle point), and when the solve
from the blend finds no saddle point, from that start itself. A saddle point minimises J*(k),
which does not see the concavity wall from inside (a wall direction with no forcing, e.g. the
feed-through of high-frequency velocity faults, leaves J* finite up to it), so saddle points
often sit just inside their own threshold and cannot warm-start a lower μ. A trial that loses concavity from a
concave start is infeasible, at once; a midpoint below every known start's threshold is
infeasible too (no known gains start concave there). Both are local statements. Stop at
(μ_u − μ_l)/μ_u ≤ bisection_tol; report the feasible upper end μ_u, never an untested midpoint.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import numpy as np

from .._jax import jnp
from . import riccati
from .game import Game
from .result import FEASIBLE, SynthesisOptions, Trial
from .saddle import Saddle, solve_saddle
from .threshold import threshold_at


def start_threshold(game: Game, point, mu_ref: float) -> float:
    """The threshold at w = 0 of a start point (k, δ, φ) (:func:`.threshold.threshold_at`)."""
    p = game.problem
    sw = riccati.sweep(p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(game.P0_array),
                       *(jnp.asarray(a) for a in point), jnp.asarray(mu_ref))
    return threshold_at(game, sw, mu_ref, rtol=1e-4)


BLEND = 0.8  # the blended start's share of the last saddle point (in log k)


def _blend(a, b, t: float):
    """(k, δ, φ) a fraction t of the way from point a to point b: geometric in the gains (they
    stay positive), linear in the maximum."""
    k = np.exp((1.0 - t) * np.log(np.asarray(a[0])) + t * np.log(np.asarray(b[0])))
    return (k, (1.0 - t) * np.asarray(a[1]) + t * np.asarray(b[1]),
            (1.0 - t) * np.asarray(a[2]) + t * np.asarray(b[2]))


class Bisection(NamedTuple):
    """What :func:`bisect_mu` found: status and reason (Synthesis's), the bracket [lo, mu]
    (mu None without a feasible trial), the saddle point at mu, every trial."""

    status: str
    reason: str
    lo: float
    mu: float | None
    best: Saddle | None
    trials: tuple[Trial, ...]


def bisect_mu(game: Game, options: SynthesisOptions, k_start, mu_start: float,
              progress: Callable[[dict], None] | None = None) -> Bisection:
    """The bracket and the bisection on μ from the threshold-descent point k_start, whose
    concavity threshold is mu_start (the module docstring)."""
    start = game.zero_point(k_start)
    trials: list[Trial] = []
    lo, hi = 0.0, math.inf
    best: Saddle | None = None

    def run(mu, start, kind):
        nonlocal lo, hi, best
        if progress is not None:
            progress({"event": "trial", "mu": mu, "kind": kind, "bracket": (lo, hi),
                      "step": len(trials)})
        res = solve_saddle(game, mu, start, options.newton, progress)
        feasible = res.status in FEASIBLE
        if feasible:
            hi, best = mu, res
        elif kind not in ("bracket", "blend"):  # from a concave warm start: infeasible (locally)
            lo = max(lo, mu)
        trials.append(Trial(mu, feasible, kind, res.status, res.iterations, res.reason,
                            (lo, hi), res.seconds))
        if progress is not None:
            progress({"event": "trial result", "step": len(trials) - 1, "mu": mu,
                      "feasible": feasible, "kind": kind, "status": res.status,
                      "iterations": res.iterations, "seconds": res.seconds})
        return res

    mu = options.first_trial * mu_start
    stuck = 0
    for _ in range(options.max_doublings):
        res = run(mu, start, "bracket")
        if res.status in FEASIBLE:
            break
        # Doubling μ helps a maximiser that lost concavity; a minimiser that stalls (gains run
        # to the stability boundary or to k → 0, docs/formulation.md §9) does not care: stop after 3.
        stuck = 0 if res.status == "lost concavity" else stuck + 1
        if stuck == 3:
            break
        mu *= 2.0
    if best is None:
        return Bisection("no feasible mu", f"no μ up to {mu:.4g} reached a saddle point; last: "
                         f"{trials[-1].status}: {trials[-1].reason}", lo, None, None, tuple(trials))

    # Starts known to be good: the threshold-descent point and every feasible saddle point,
    # each with its own concavity threshold μ_c (the smallest μ it can start from).
    pool = [(mu_start, start)]
    for _ in range(options.max_bisection_steps):
        if (hi - lo) <= options.bisection_tol * hi:
            break
        warm = (best.k, best.delta, best.phi)
        if all(point is not warm for _, point in pool):
            pool.append((start_threshold(game, warm, best.mu), warm))
        mid = 0.5 * (lo + hi)
        # The latest saddle point if it starts concave (closest to the answer), else the start
        # with the lowest threshold; with none below mid, no known gains are concave there.
        usable = [(m, point) for m, point in pool if m < mid * (1.0 - 1e-6)]
        if not usable:
            lo = mid
            trials.append(Trial(mid, False, "bisection", "lost concavity", 0,
                                f"no known gains start concave at this μ (lowest threshold of "
                                f"the starts: {min(m for m, _ in pool):.6g})", (lo, hi), 0.0))
            if progress is not None:
                progress({"event": "trial skipped", "step": len(trials) - 1, "mu": mid,
                          "reason": trials[-1].reason})
            continue
        m_warm = next(m for m, point in pool if point is warm)
        if m_warm < mid * (1.0 - 1e-6):
            run(mid, warm, "bisection")
            continue
        # The last saddle point sits just inside its own wall, above mid: the restart from the
        # lowest-threshold start then spends 25–50 Newton iterations to come back near it
        # (issue 13, item 5). First try a start on the way there (log-gain blend with the
        # maximum scaled alike) that is concave at mid; only a solve from it that fails falls
        # back to the restart, and its failure is not read as infeasibility.
        low = min(usable, key=lambda e: e[0])[1]
        if run(mid, _blend(low, warm, BLEND), "blend").status in FEASIBLE:
            continue
        run(mid, low, "restart")
    closed = (hi - lo) <= options.bisection_tol * hi
    if not closed:
        status, reason = "bracket not closed", (f"after {len(trials)} trials μ ∈ [{lo:.6g}, "
                                                f"{hi:.6g}] (relative width {(hi - lo) / hi:.3g})")
    elif best.status == "converged":
        status, reason = "converged", (
            f"μ_u = {hi:.6g} is the smallest μ tried whose saddle point lies inside the concavity "
            f"wall and passes every check; μ = {lo:.6g} lost concavity from a concave start, a "
            f"local statement, not a lower bound (relative width {(hi - lo) / hi:.3g} ≤ "
            f"{options.bisection_tol:g})")
    else:
        status, reason = best.status, best.reason
    return Bisection(status, reason, lo, hi, best, tuple(trials))


__all__ = ["BLEND", "Bisection", "bisect_mu", "start_threshold"]
