"""Grid continuation: the robust synthesis's searches on a coarser grid, the answer on the problem's own.

    coarse_steps(game, requested=None) -> int | None     the coarse grid's N_c, or None
    on_grid(game, N_c) -> Game                           the same game on N_c steps
    hold(phi, N) -> [N, n_phi]                           a coarse fault held on the fine grid
    refine_smallest_mu(game, coarse, ...) -> SmallestMu   μ* carried to the game's grid

Why. Every search of the robust synthesis (the threshold descent, μ* = min_k μ_c(k)) costs O(N)
per Riccati sweep and takes dozens of evaluations, while the game it searches is consistent: a
4th-order discretisation of the continuous loop whose numbers move at second order with the
step (docs/validation.md, "The threshold at φ = 0 and the fault grid"). So the searches run on
N_c = N/r steps and only their answer is carried to the problem's N, where μ* is polished and
certified. Nothing is reported from the coarse grid without saying so.

The bisection on μ stays on the problem's grid. Tried on the coarse grid with its μ_u confirmed
on the fine one from the coarse saddle point, it gave μ_u = 1.71472 against 1.69567 (+1.1 %, the
paper's experiment at N = 2000, N_c = 500): those gains sit on their coarse wall, which lies 1.2 %
higher on the fine grid, and the fine grid's own μ_u needs gains that move along the wall — the
dozens of Newton iterations per trial that the coarse grid was meant to save.

Which grid. None below N = ``MIN_FINE``: a second grid costs a second compilation (tens of
seconds), which a short grid's searches do not win back (measured on the paper's robot over
t_f = 0.5 s: N = 400 with N_c = 200 took 231 s, against 180 s on the one grid). From there r is
the largest of 8, 4, 2 that divides N, leaves N_c ≥ ``MIN_STEPS`` and keeps
τ_c·ρ ≤ ``MAX_STEP_RHO``, ρ the largest |λ| of the loop linearised at the set-point at the start
gains (the measurement filter's 1/T_f included); RK4's one-step error at τλ = −1 is 1.9 %. At
the paper's 5 ms filter this gives N_c = 500 of N = 2000 (τ_c = 4 ms, ρ = 200 1/s), where the
certified μ_c of the initial gains (2.62625) is 1.8 % below its N = 2000 value (2.67331),
against 19 % above it at N_c = 250 (3.18986, τ_c·ρ = 1.6).

Carrying a point. The robust game holds each fault over its step, so a coarse fault held over
r fine steps is the same signal of time (:func:`hold`); δ is the initial state's and carries
over unchanged.

The μ* search gets ``COARSE_ITERATIONS`` times the L-BFGS-B iterations of ``[solver]
certify_iterations`` on the coarse grid, where an evaluation costs about a quarter.

The polish (:func:`refine_smallest_mu`). At the coarse minimiser the fine μ_c is computed from
the coarse maximum, held (μ_c grows with N: the fine grid's fault set contains the coarse one).
Then quasi-Newton steps in θ = log k: H the coarse L-BFGS-B's inverse-Hessian approximation
(kept as it is: updating it was measured worse), g the fine envelope-theorem gradient, each step
at most ``MAX_STEP`` in log k and accepted by an Armijo test on log μ_c (backtracking twice by
4). They stop when the predicted decrease ½gᵀHg falls to the accuracy of μ_c itself (rtol), which
is what "converged" means on the fine grid.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from ..discretize.stability import UnstableStepError, loop_eigenvalues
from ..problem import Horizon
from .game import Game
from .smallest_mu import BOX, WARM, SmallestMu, warm_threshold

RATIOS = (8, 4, 2)
MIN_FINE = 1000       # no coarse grid below N = 1000
MIN_STEPS = 200       # the coarsest grid: N_c ≥ 200
MAX_STEP_RHO = 1.0    # τ_c · max|λ| at the start gains


def coarse_steps(game: Game, requested: int | None = None, k=None) -> int | None:
    """N_c for the game's searches, or None to search on the problem's own grid.

    Args:
        game: the game (its problem's horizon N and loop).
        requested: ``[solver] coarse_N``: None = the rule of the module docstring, 0 = none, or
            an explicit N_c (4 ≤ N_c < N; N_c must divide N, so that a coarse fault holds exactly
            over whole fine steps).
        k: [n_k] the gains whose poles set ρ (default the problem's initial gains).
    """
    p = game.problem
    N = p.horizon.N
    if requested == 0:
        return None
    k = p.k0 if k is None else np.asarray(k, dtype=np.float64)
    if requested is not None:
        if not 4 <= requested < N or N % requested:
            raise ValueError(f"[solver] coarse_N must divide N = {N} and be below it (or "
                             f"\"auto\", or 0 for none), got {requested!r}")
        try:  # an explicit grid skips the rule below, but not the loop's stability on it
            on_grid(game, requested).problem.check_stability(k)
        except UnstableStepError as exc:
            raise ValueError(f"[solver] coarse_N = {requested} is too coarse for this loop: "
                             f"{exc}") from None
        return int(requested)
    if N < MIN_FINE:
        return None
    rho = float(np.max(np.abs(loop_eigenvalues(p.loop, np.zeros(p.loop.n_x), k))))
    for r in RATIOS:
        if N % r == 0 and N // r >= MIN_STEPS and (p.horizon.t_f * r / N) * rho <= MAX_STEP_RHO:
            return N // r
    return None


def on_grid(game: Game, N: int) -> Game:
    """The game on N steps over the same t_f (same robot, weights, P0, preset)."""
    p = game.problem
    return Game(p.replace(horizon=Horizon(p.horizon.t_f, int(N)),
                          solver=dataclasses.replace(p.solver, coarse_N=0)), game.P0, game.preset)


def hold(phi, N: int) -> np.ndarray:
    """φ [N_c, n_phi] held over N/N_c steps each: [N, n_phi] (N a multiple of N_c)."""
    phi = np.asarray(phi, dtype=np.float64)
    r, rem = divmod(int(N), phi.shape[0])
    if rem or r < 1:
        raise ValueError(f"N = {N} is not a multiple of the coarse grid's {phi.shape[0]} steps")
    return np.repeat(phi, r, axis=0)


COARSE_ITERATIONS = 2  # the coarse μ* search gets this many times [solver] certify_iterations
COARSE_WARM = 1.02   # the fine grid's first μ, relative to the coarse μ*
ARMIJO = 1e-4
MAX_STEP = 0.2       # the polish's longest step in log k (a gain change of at most 22 %)


def refine_smallest_mu(game: Game, coarse: SmallestMu, *, steps: int = 3, rtol: float = 1e-4,
                       free=None, progress: Callable[[dict], None] | None = None) -> SmallestMu:
    """μ* on the game's own grid from the coarse grid's (see the module docstring).

    Args:
        game: the game on the problem's grid.  coarse: :func:`.smallest_mu.smallest_mu` on a
            coarse grid dividing it (its threshold's maximum warm-starts the first evaluation).
        steps: quasi-Newton steps at most.  rtol: μ_c's accuracy and the stopping test.
        free: indices of the gains that may move (default all).  progress: per evaluation.
    Returns:
        :class:`SmallestMu` on the game's grid: ``mu_start`` is μ_c of the coarse minimiser there,
        ``evaluations`` and ``history`` count the fine grid's evaluations only.
    """
    p = game.problem
    N, n_k = p.horizon.N, p.loop.n_k
    fixed = np.zeros(n_k, bool) if free is None else np.isin(np.arange(n_k), list(free),
                                                                 invert=True)
    history: list[tuple[int, float | None]] = []
    th0 = coarse.threshold

    def evaluate(k, warm, factor=WARM):
        r = warm_threshold(game, k, warm, rtol=rtol, factor=factor)
        ok = r.status == "converged" and r.gradient is not None
        history.append((len(history) + 1, r.mu_c if ok else None))
        if progress is not None:
            progress({"event": "mu_c", "evaluation": len(history), "mu_c": history[-1][1],
                      "status": r.status, "N": N})
        return r if ok else None

    if th0 is None:
        return SmallestMu("failed", "the coarse grid found no certified threshold to carry over",
                          math.inf, np.asarray(coarse.k), None, math.inf, 0, ())
    held = dataclasses.replace(th0, phi=hold(th0.phi, N))  # the coarse maximum on this grid
    best = evaluate(np.asarray(th0.k), held, COARSE_WARM)
    if best is None:
        return SmallestMu("failed", f"the coarse minimiser has no certified threshold on N = {N} "
                          "steps", math.inf, np.asarray(th0.k), None, math.inf, len(history),
                          tuple(history))
    mu_start = best.mu_c
    H = coarse.curvature if coarse.curvature is not None else np.eye(n_k)
    theta_c = np.log(np.asarray(th0.k))
    status, why = "max iterations", f"{steps} quasi-Newton steps"
    for step in range(steps + 1):
        theta = np.log(best.k)
        g = np.where(fixed, 0.0, best.gradient * best.k / best.mu_c)  # d log μ_c / d log k
        d = np.where(fixed, 0.0, -H @ g)
        decrease = -float(g @ d)
        if not decrease > 0.0:  # the coarse curvature is not a descent metric here
            d, decrease = -g, float(g @ g)
        if 0.5 * decrease <= rtol:
            status, why = "converged", (f"the quasi-Newton model predicts a relative decrease "
                                        f"{0.5 * decrease:.2g} ≤ rtol = {rtol:g}")
            break
        if step == steps:
            break
        # A polish near the coarse minimiser: no gain moves by more than MAX_STEP in log k.
        alpha0 = min(1.0, MAX_STEP / float(np.max(np.abs(d))))
        for alpha in (alpha0, 0.25 * alpha0, 0.0625 * alpha0):
            trial = np.clip(theta + alpha * d, theta_c - BOX, theta_c + BOX)
            r = evaluate(np.exp(trial), best)
            if r is not None and math.log(r.mu_c) <= math.log(best.mu_c) - ARMIJO * alpha * decrease:
                best = r
                break
        else:
            status, why = "max iterations", (
                f"no decrease along the quasi-Newton direction (predicted relative decrease "
                f"{0.5 * decrease:.2g} > rtol = {rtol:g}): the best point found, not a proven "
                "local minimum")
            break
    return SmallestMu(status, f"on N = {N} from the coarse grid's μ* = {coarse.mu:.8g} (N = "
                      f"{coarse.threshold.phi.shape[0]}, {coarse.status}): μ* = {best.mu_c:.8g} "
                      f"from μ_c = {mu_start:.8g} at the coarse minimiser; {why}", best.mu_c,
                      best.k, best, mu_start, len(history), tuple(history))


__all__ = ["coarse_steps", "hold", "on_grid", "refine_smallest_mu"]
