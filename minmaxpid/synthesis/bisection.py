"""Bisection on the L2-gain weight μ (Section 5.1 with docs/formulation.md §6, §10): the top-level verb.

    synthesize(problem, preset="robust", options=SynthesisOptions(), progress=None) -> Synthesis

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
import time
from typing import Callable, NamedTuple

import numpy as np

from ..constraints import feasible_gains
from .._jax import jnp
from . import riccati
from .background import locked, run_beside
from .certified import certified_threshold
from .curve_run import CurveRun, upper_part
from .game import Game
from .grid import COARSE_ITERATIONS, coarse_steps, on_grid, refine_smallest_mu
from .initialise import descend_threshold
from .nominal import tune_nominal
from .proposition1 import check_proposition1
from .result import FEASIBLE, Synthesis, SynthesisOptions, Trial
from .saddle import Saddle, solve_saddle
from .selection import Selection, select_energy, select_mu
from .smallest_mu import SmallestMu, certificate, smallest_mu
from .threshold import threshold_at

def _threshold(game: Game, point, mu_ref: float) -> float:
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


def _initial_info(game: Game) -> dict:
    p = game.problem
    k0 = p.k0
    n = p.n
    Fp, Fv = np.asarray(p.faults.F_p), np.asarray(p.faults.F_v)
    feed = np.hstack([k0[:n, None] * Fp, k0[n:2 * n, None] * Fv])  # ∂u/∂φ at the last stage
    feedthrough = float(np.linalg.norm(feed, 2) ** 2 * np.linalg.eigvalsh(p.weights.R).max())
    if p.loop.filtered:  # the filter leaves a fault no direct path to the torque
        feedthrough = 0.0
    prop1 = check_proposition1(p)
    return {"gains": k0.tolist(), "feedthrough_bound": feedthrough,
            "proposition1_mu_lower": prop1.mu_lo, "proposition1": prop1}


def _fault_free(game: Game, options: SynthesisOptions, k_start, info: dict):
    """The fault-free optimum min_k J(k, φ = 0, δ = 0) (the curve's end and a start for μ*),
    or None when it failed (never fatal)."""
    try:
        free = tune_nominal(game, options.newton, start=k_start)
    except Exception as exc:  # noqa: BLE001
        info["fault_free"] = {"error": f"{type(exc).__name__}: {exc}"}
        return None
    info["fault_free"] = {"status": free.status, "J": free.J, "gains": free.k.tolist()}
    return free if math.isfinite(free.J) and free.J > 0 else None


def _from_the_saddle(game: Game, smallest: SmallestMu, proof, best: Saddle, progress):
    """μ* from the bisection's gains when their μ_c lies below the search's μ*.

    The saddle point at μ_u is a concave maximum at its own gains, so their μ_c is at most μ_u,
    and it may lie below the search's μ* (a local search from the descent's point that stopped
    early): then μ* is not the smallest μ this run certifies. μ_c is computed there from the
    saddle point's maximum (one evaluation); never fatal (the search's μ* stays when it fails)."""
    try:
        th = certified_threshold(game, best.k, start=(best.delta, best.phi), mu_start=best.mu)
    except Exception:  # noqa: BLE001
        return smallest, proof
    if th.status != "converged" or not th.mu_c < smallest.mu:
        return smallest, proof
    found = SmallestMu(
        "max iterations",
        f"μ* = {th.mu_c:.8g} at the bisection's saddle-point gains (μ_u = {best.mu:.6g}), below "
        f"the search's {smallest.mu:.8g} ({smallest.status}: {smallest.reason}): the best point "
        "found, not a proven local minimum", th.mu_c, np.asarray(th.k), th, smallest.mu_start,
        smallest.evaluations + 1, smallest.history + ((len(smallest.history) + 1, th.mu_c),))
    if progress is not None:
        progress({"event": "smallest mu found", "mu": found.mu, "status": found.status,
                  "evaluations": found.evaluations})
    return found, certificate(game, found)


def _selected(game, smallest, proof, curve, options, progress, info, t0) -> Synthesis:
    """The Synthesis of a named μ or fault energy budget (no bisection)."""
    found = smallest is not None and smallest.threshold is not None
    if options.mu is not None:
        th = smallest.threshold if found else None
        sel = select_mu(game, options.mu, smallest.mu if found else None,
                        None if th is None else (th.k, th.delta, th.phi), curve, options.newton)
    elif curve is None:
        sel = Selection("fault_energy", "infeasible mu", "no robustness–performance curve to "
                        f"choose from: {info.get('curve', {}).get('error', 'μ* was not found')}",
                        None, options.fault_energy, None, None)
    else:
        sel, curve = select_energy(game, options.fault_energy, curve, options.newton, progress)
    if progress is not None:
        progress({"event": "selected", "rule": sel.rule, "mu": sel.mu, "status": sel.status,
                  "bound": sel.bound})
    mu = sel.mu
    return Synthesis(sel.status, sel.reason, game.preset, game, mu,
                     None if mu is None else math.sqrt(mu), 0.0, sel.saddle, (), info,
                     time.perf_counter() - t0, smallest, proof, curve, sel)


def synthesize(problem, preset: str = "robust", options: SynthesisOptions | None = None,
               progress: Callable[[dict], None] | None = None, *, game: Game | None = None
               ) -> Synthesis:
    """Tune the gains: the smallest feasible μ and its saddle point (k*, δ*, φ*).

    Args:
        problem: a :class:`~minmaxpid.Problem` (robot, task, faults, horizon, initial gains).
        preset: "robust" (default) or "paper" (docs/formulation.md §10); ignored when ``game`` is given.
        options: tolerances (default: the problem's ``[solver]`` settings).
        progress: called with a dict at every Newton iteration and every μ trial.
        game: a custom :class:`Game` (own Q, R, P0).
    Returns:
        :class:`Synthesis`.
    """
    t0 = time.perf_counter()
    progress = locked(progress)  # child processes report through relay threads (.background)
    game = Game.from_preset(problem, preset) if game is None else game
    options = SynthesisOptions.from_problem(game.problem) if options is None else options
    if options.selects and game.preset == "paper":
        raise ValueError("mu and fault_energy choose a point of the robust preset's curve; the "
                         "paper preset reproduces the paper's bisection only")
    game.problem.check_stability()
    if game.preset != "paper" and options.coarse_N:  # an explicit grid that cannot work
        coarse_steps(game, options.coarse_N)
    info = _initial_info(game)
    mu_c0 = _threshold(game, game.zero_point(), 1.0)
    info["threshold"] = mu_c0
    k_start, mu_start = game.problem.k0, mu_c0
    constraints = game.problem.constraints
    if constraints.active:
        # Every trial below is refused outside the constraints, so the start must meet them.
        k_start, margins = feasible_gains(game.problem.loop, k_start, constraints)
        info["constraints"] = {"min_decay": constraints.min_decay,
                               "min_damping": constraints.min_damping,
                               "start_gains": k_start.tolist(), "start": margins.to_json()}
        if not margins.ok:
            return Synthesis("infeasible constraints",
                             "no gains within a factor 100 of the initial ones meet the pole "
                             f"constraints; the best found: "
                             f"{constraints.violation(game.problem.loop, k_start)}",
                             game.preset, game, None, None, 0.0, None, (), info,
                             time.perf_counter() - t0)
    moved = not np.array_equal(k_start, game.problem.k0)  # by the pole constraints' phase
    if moved:
        mu_start = _threshold(game, game.zero_point(k_start), 1.0)
    # The searches (descent, μ*) run on a coarser grid when the game allows one (.grid); the
    # bisection, the curve and every reported number are on the problem's own.
    N_c = None if game.preset == "paper" else coarse_steps(game, options.coarse_N, k_start)
    search = game if N_c is None else on_grid(game, N_c)
    if N_c is not None:
        info["coarse_grid"] = {"N": N_c, "rule": "requested" if options.coarse_N else "automatic"}
    if options.descend:
        if progress is not None:
            progress({"event": "descent", "mu_c0": mu_start, "moved": moved,
                      "N": search.problem.horizon.N, "coarse": N_c is not None})
        descent = descend_threshold(search, k_start, max_iterations=options.descent_iterations,
                                    progress=progress)
        k_start, mu_start = descent.k, descent.mu_c
        info["descent"] = {"gains": descent.k.tolist(), "threshold": descent.mu_c,
                           "evaluations": descent.evaluations, "message": descent.message,
                           "N": search.problem.horizon.N}
        if N_c is not None:  # the bisection's pool needs the threshold on its own grid
            mu_start = _threshold(game, game.zero_point(k_start), 1.0)
            info["descent"]["threshold_on_problem_grid"] = mu_start
    smallest = proof = free = None
    # The paper preset reproduces the paper's algorithm (its bisection) and nothing more.
    if options.certify_iterations > 0 and game.preset != "paper":
        if progress is not None:
            progress({"event": "fault-free optimum"})
        free = _fault_free(game, options, k_start, info)
        # A coarse evaluation costs a fraction of a fine one: twice the iterations there.
        iterations = options.certify_iterations * (1 if N_c is None else COARSE_ITERATIONS)
        if progress is not None:
            progress({"event": "smallest mu", "iterations": iterations,
                      "N": search.problem.horizon.N, "coarse": N_c is not None})
        try:
            smallest = smallest_mu(search, k_start, max_iterations=iterations,
                                   starts=() if free is None else (free.k,),
                                   progress=progress)
            if N_c is not None:
                info["coarse_grid"]["smallest_mu"] = {
                    "mu": smallest.mu, "status": smallest.status, "reason": smallest.reason,
                    "evaluations": smallest.evaluations, "gains": np.asarray(smallest.k).tolist()}
                if progress is not None:
                    progress({"event": "refine mu", "mu": smallest.mu, "N": game.problem.horizon.N})
                smallest = refine_smallest_mu(game, smallest, progress=progress)
            if smallest.threshold is not None:
                proof = certificate(game, smallest)
        except Exception as exc:  # noqa: BLE001 — μ* is reported beside the bisection, never fatal
            smallest = SmallestMu("failed", f"{type(exc).__name__}: {exc}", math.inf,
                                  np.asarray(k_start), None, math.inf, 0, ())
        if progress is not None:
            progress({"event": "smallest mu found", "mu": smallest.mu, "status": smallest.status,
                      "evaluations": smallest.evaluations})

    curve = CurveRun(game, free, options, progress, info)
    if options.selects:  # no bisection: the curve at once, from the search's μ*
        return _selected(game, smallest, proof, curve.now(smallest), options, progress, info, t0)
    try:
        # With two workers, the curve and the bisection each run in a process of their own,
        # pinned to half of the cores (.background), and this one waits.
        # The bisection's process then computes the curve's upper chain, which starts from
        # its saddle point; here it is computed after the lower one (.curve_run).
        upper = None
        if curve.start(smallest, share=1):
            bis, upper = run_beside(_bisect_then_upper, dict(
                game=game, options=options, k_start=k_start, mu_start=mu_start,
                upper=curve.upper()), progress, share=0)
        else:
            bis = bisect_mu(game, options, k_start, mu_start, progress)
        if bis.best is not None and smallest is not None:  # before the curve (just above μ*)
            smallest, proof = _from_the_saddle(game, smallest, proof, bis.best, progress)
        return Synthesis(bis.status, bis.reason, game.preset, game, bis.mu,
                         None if bis.mu is None else math.sqrt(bis.mu), bis.lo, bis.best,
                         bis.trials, info, time.perf_counter() - t0, smallest, proof,
                         curve.collect(smallest, bis.best, upper))
    finally:
        curve.cancel()  # nothing left when collected; else the bisection raised: stop it too


def _bisect_then_upper(game: Game, options: SynthesisOptions, k_start, mu_start: float,
                       upper: dict, progress: Callable[[dict], None] | None = None):
    """:func:`bisect_mu`, then the curve's upper chain from its saddle point
    (:func:`.curve_run.upper_part`, with ``upper`` its arguments): the work of the
    bisection's process beside the curve's."""
    bis = bisect_mu(game, options, k_start, mu_start, progress)
    return bis, upper_part(upper, bis.best, progress)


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
            pool.append((_threshold(game, warm, best.mu), warm))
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
