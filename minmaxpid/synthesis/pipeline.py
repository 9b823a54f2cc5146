"""The synthesis from end to end: the top-level verb.

    synthesize(problem, preset="robust", options=SynthesisOptions(), progress=None) -> Synthesis

The phases of the robust preset, each a function of what the earlier ones gave:

1. the initial gains' threshold, a start inside the pole constraints, the coarse grid (:mod:`.grid`);
2. the threshold descent (:mod:`.initialise`) and the fault-free optimum (:mod:`.nominal`);
3. μ* = min over the gains of μ_c(k) (:mod:`.smallest_mu`, polished on the problem's grid) with
   its certificate;
4. the bisection on μ (:mod:`.bisection`) from the descent's point: it does not need μ*;
5. μ* from the bisection's saddle point where that is lower (:func:`_from_the_saddle`);
6. the robustness–performance curve (:mod:`.curve`): its lower chain from μ*'s point, its upper
   chain from the bisection's saddle point (:mod:`.curve_run`).

With two workers (:func:`.curve_run.workers`), 3 and 4 run side by side, each in a child process
pinned to half of the cores (:mod:`.background`); as 3 ends, the curve's lower chain goes on
in its process, and as 4 ends, 5 with the upper chain in the other (each reusing what its
process traced). With one worker they run here in
the order 3, 4, 5, the lower chain, the upper chain. Each phase is a pure function of its
inputs, so the two give the same results bit for bit (tests/test_background.py). The paper
preset runs 1, the descent and 4 only: the paper's algorithm. A named μ or fault energy budget runs 1–3 and
the curve, without the bisection (:mod:`.selection`).
"""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from ..constraints import feasible_gains
from .background import Background, BackgroundError, locked, run_beside
from .bisection import bisect_mu, start_threshold
from .certified import certified_threshold
from .curve_run import CurveRun, upper_part, workers
from .game import Game
from .grid import COARSE_ITERATIONS, coarse_steps, on_grid, refine_smallest_mu
from .initialise import descend_threshold
from .nominal import tune_nominal
from .proposition1 import check_proposition1
from .result import Synthesis, SynthesisOptions
from .saddle import Saddle
from .selection import Selection, select_energy, select_mu
from .smallest_mu import SmallestMu, certificate, smallest_mu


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
    mu_c0 = start_threshold(game, game.zero_point(), 1.0)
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
        mu_start = start_threshold(game, game.zero_point(k_start), 1.0)
    # The searches (descent, μ*) run on a coarser grid when the game allows one (.grid); the
    # bisection, the curve and every reported number are on the problem's own.
    N_c = None if game.preset == "paper" else coarse_steps(game, options.coarse_N, k_start)
    search_game = game if N_c is None else on_grid(game, N_c)
    if N_c is not None:
        info["coarse_grid"] = {"N": N_c, "rule": "requested" if options.coarse_N else "automatic"}
    if options.descend:
        if progress is not None:
            progress({"event": "descent", "mu_c0": mu_start, "moved": moved,
                      "N": search_game.problem.horizon.N, "coarse": N_c is not None})
        descent = descend_threshold(search_game, k_start, max_iterations=options.descent_iterations,
                                    progress=progress)
        k_start, mu_start = descent.k, descent.mu_c
        info["descent"] = {"gains": descent.k.tolist(), "threshold": descent.mu_c,
                           "evaluations": descent.evaluations, "message": descent.message,
                           "N": search_game.problem.horizon.N}
        if N_c is not None:  # the bisection's pool needs the threshold on its own grid
            mu_start = start_threshold(game, game.zero_point(k_start), 1.0)
            info["descent"]["threshold_on_problem_grid"] = mu_start
    bisection = dict(game=game, options=options, k_start=k_start, mu_start=mu_start)
    free = None
    # The paper preset reproduces the paper's algorithm (its bisection) and nothing more.
    if options.certify_iterations > 0 and game.preset != "paper":
        if progress is not None:
            progress({"event": "fault-free optimum"})
        free = _fault_free(game, options, k_start, info)
    curve = CurveRun(game, free, options, progress, info)
    if options.certify_iterations == 0 or game.preset == "paper":
        if options.selects:
            return _selected(game, None, None, None, options, progress, info, t0)
        return _synthesis(game, bisect_mu(**bisection, progress=progress), None, None,
                          curve, info, t0)
    # A coarse evaluation costs a fraction of a fine one: twice the iterations there.
    search = dict(game=game, search=search_game, k_start=k_start,
                  iterations=options.certify_iterations * (1 if N_c is None else COARSE_ITERATIONS),
                  starts=() if free is None else (free.k,))
    if options.selects:  # no bisection: the curve at once, from the search's μ*
        smallest, proof, coarse = _search_mu(**search, progress=progress)
        _coarse_info(info, coarse)
        return _selected(game, smallest, proof, curve.now(smallest), options, progress, info, t0)
    try:
        side = _side_by_side(search, bisection, curve, progress, info)
        if side is None:  # one after the other, in this process
            smallest, proof, coarse = _search_mu(**search, progress=progress)
            bis = bisect_mu(**bisection, progress=progress)
            _, smallest, proof, upper = _after_bisection(game, smallest, proof, bis.best, None,
                                                         progress)
        else:
            smallest, proof, coarse, bis, upper = side
        _coarse_info(info, coarse)
        return _synthesis(game, bis, smallest, proof, curve, info, t0, upper)
    finally:
        curve.cancel()  # nothing left when collected; else something raised: stop it too


def _synthesis(game, bis, smallest, proof, curve, info, t0, upper=None) -> Synthesis:
    return Synthesis(bis.status, bis.reason, game.preset, game, bis.mu,
                     None if bis.mu is None else math.sqrt(bis.mu), bis.lo, bis.best,
                     bis.trials, info, time.perf_counter() - t0, smallest, proof,
                     curve.collect(smallest, bis.best, upper))


def _coarse_info(info: dict, coarse: dict | None) -> None:
    if coarse is not None:
        info["coarse_grid"]["smallest_mu"] = coarse


def _search_mu(game: Game, search: Game, k_start, iterations: int, starts=(),
               progress: Callable[[dict], None] | None = None):
    """μ* (:func:`.smallest_mu.smallest_mu` on the search's grid, then polished on the game's
    when that is coarser, :func:`.grid.refine_smallest_mu`) and its certificate: (smallest,
    proof, what the coarse grid gave or None). Never fatal: a failure is a "failed" μ*."""
    coarse, proof, N_c = None, None, search.problem.horizon.N
    fine = N_c == game.problem.horizon.N
    if progress is not None:
        progress({"event": "smallest mu", "iterations": iterations, "N": N_c, "coarse": not fine})
    try:
        smallest = smallest_mu(search, k_start, max_iterations=iterations, starts=starts,
                               progress=progress)
        if not fine:
            coarse = {"mu": smallest.mu, "status": smallest.status, "reason": smallest.reason,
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
    return smallest, proof, coarse


def _after_bisection(game: Game, smallest, proof, best, upper: dict | None,
                     progress: Callable[[dict], None] | None = None):
    """What follows the bisection: μ* from its saddle point where that is lower
    (:func:`_from_the_saddle`), then, where μ* stayed, the curve's upper chain from that
    saddle point (:func:`.curve_run.upper_part`, ``upper`` its arguments; None: not here).
    (whether μ* moved, smallest, proof, upper part or None)."""
    if best is None or smallest is None:
        return False, smallest, proof, None
    moved_to, moved_proof = _from_the_saddle(game, smallest, proof, best, progress)
    if moved_to is not smallest:
        return True, moved_to, moved_proof, None
    return False, smallest, proof, None if upper is None else upper_part(upper, best, progress)


def _side_by_side(search: dict, bisection: dict, curve: CurveRun, progress, info: dict):
    """The μ* search and the bisection, each in a pinned child process (the bisection does not
    need μ*); then, as each ends, the curve's lower chain after the search and
    :func:`_after_bisection` after the bisection, in the same places. (smallest, proof,
    coarse, bisection, upper part), or None where these cannot leave this process (one worker,
    or arguments that do not pickle: the caller then runs them in turn, here)."""
    if workers(curve.options) < 2:
        info["workers"] = "one process (one worker)"
        return None
    mu_job = Background.start(_search_mu, search, progress, share=1)
    if isinstance(mu_job, str):
        info["workers"] = f"one process: {mu_job}"
        return None
    bis_job = Background.start(bisect_mu, bisection, progress, share=0)
    if isinstance(bis_job, str):
        mu_job.cancel()
        info["workers"] = f"one process: {bis_job}"
        return None
    owned = False  # whether the curve took the search's process
    try:
        try:
            smallest, proof, coarse = mu_job.result()
        except BackgroundError as exc:
            if not exc.setup:
                raise
            bis_job.cancel()
            info["workers"] = f"one process: the μ* search's process failed ({exc})"
            return None
        # The lower chain goes on in the search's process (what it traced is traced).
        curve.start(smallest, share=1, worker=mu_job)
        owned = True
        try:
            bis = bis_job.result()
        except BackgroundError as exc:
            if not exc.setup:
                raise
            # Its process could not run it: here, beside the curve's lower chain.
            bis_job.cancel()
            bis = bisect_mu(**bisection, progress=progress)
        after = dict(game=search["game"], smallest=smallest, proof=proof, best=bis.best,
                     upper=curve.upper())
        moved, got, got_proof, upper = run_beside(_after_bisection, after, progress, share=0,
                                                  job=bis_job)  # in the bisection's process
    finally:  # the curve stops the search's process once it took it
        if not owned:
            mu_job.cancel()
        bis_job.cancel()
    if moved:  # else the same μ* came back as a copy: the one the curve's lower chain started from stays
        smallest, proof = got, got_proof
    info["workers"] = ("two pinned processes: the μ* search then the curve's lower chain; the "
                       "bisection then the curve's upper chain")
    return smallest, proof, coarse, bis, upper


__all__ = ["synthesize"]
