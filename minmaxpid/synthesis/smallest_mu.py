"""μ* = min over the gains of the certified threshold μ_c(k): the smallest certifiable L2-gain weight.

    smallest_mu(game, k=None, *, max_iterations=30, rtol=1e-4, progress=None) -> SmallestMu

μ is certifiable as soon as *some* gains make the maximiser's problem concave at its maximum,
so the robust synthesis's first number is μ* = min_k μ_c(k) (:mod:`.certified`), not the
smallest μ at which the nested saddle solve converges in the interior (at fixed μ the best J*(k)
often lies on the concavity wall, which the bisection read as "infeasible"; issue 13).

L-BFGS-B on θ = log k (gains stay positive; each within a factor 100 of its start) with the
envelope-theorem gradient of μ_c, at most 3 evaluations per iteration (its line search may
otherwise spend dozens on digits below the accuracy of μ_c); each evaluation warm-starts the maximiser's branch from the
last one's maximum, 1 % above its μ_c. Gains that make the discrete loop unstable, or whose branch
has no concave maximum, are refused by a large value, from which L-BFGS-B backs off. The start
is the best of the threshold descent's point (:mod:`.initialise`) and the other starts given
(the synthesis adds the fault-free optimum: on a linear joint its gains, K_I at the floor,
have μ_c 12 % below the descent's local minimum).

The result is a local minimum of μ_c over the gains: every claim is local, and a lower end of
μ* is never claimed here. :func:`certificate` recomputes μ_c at the minimiser to a tighter
tolerance and lists the proof at μ = (1 + ε)μ*: the maximum reached, its pivots and the stage-0
block, with their margins.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np
import scipy.optimize

from ..discretize.stability import UnstableStepError
from .certified import CertifiedThreshold, certified_threshold
from .game import Game
from .saddle import NewtonOptions, _Game

BOX = math.log(100.0)
REFUSED = 1e12
WARM = 1.01  # a warm start's first μ, relative to the last μ_c
_REFUSED_RESULT = CertifiedThreshold("failed", "", np.zeros(0), math.inf, math.inf, None, None,
                                     None, math.nan, math.nan, {}, None, (), 0)


@dataclasses.dataclass(frozen=True, eq=False)
class SmallestMu:
    """Outcome of :func:`smallest_mu`.

    Attributes:
        status: "converged" (L-BFGS-B's own test met at a certified μ_c), "max iterations", or
            "failed" (no gains with a concave maximum were found).  reason: one sentence.
        mu: μ* (the smallest μ_c found: certified at those gains), or inf.  k [n_k]: its gains.
        threshold: the :class:`~.certified.CertifiedThreshold` at k.  mu_start: μ_c at the start.
        evaluations: μ_c evaluations.  history: (evaluation, μ_c or None) per evaluation.
        curvature: [n_k, n_k] L-BFGS-B's inverse-Hessian approximation of log μ_c in log k at
            the end (None when it did not run); the fine grid's polish uses it (:mod:`.grid`).
    """

    status: str
    reason: str
    mu: float
    k: np.ndarray
    threshold: CertifiedThreshold | None
    mu_start: float
    evaluations: int
    history: tuple
    curvature: np.ndarray | None = None

    @property
    def gamma(self) -> float:
        return math.sqrt(self.mu)


def warm_threshold(game: Game, k, warm: CertifiedThreshold | None, *, rtol: float,
                   factor: float = WARM) -> CertifiedThreshold:
    """μ_c at k, the maximiser's branch started from warm's maximum at factor·(its μ_c) (a nearby
    k's), and from cold when that fails (the warm start may be off the branch). A refusal (e.g.
    no μ ≤ 1e12 concave at w = 0: a loop at its stability edge) is a "failed" result with why."""
    try:
        r = certified_threshold(game, k, rtol=rtol,
                                start=None if warm is None else (warm.delta, warm.phi),
                                mu_start=None if warm is None else factor * warm.mu_c)
        if r.status != "converged" and warm is not None:
            r = certified_threshold(game, k, rtol=rtol)
    except (ValueError, UnstableStepError, FloatingPointError) as exc:
        r = dataclasses.replace(_REFUSED_RESULT, k=np.asarray(k), reason=str(exc))
    return r


def smallest_mu(game: Game, k=None, *, max_iterations: int = 30, rtol: float = 1e-4,
                free=None, starts=(), progress: Callable[[dict], None] | None = None
                ) -> SmallestMu:
    """Minimise μ_c(k) over the gains from k (default: the problem's initial gains).

    Args:
        game: the game.  k: [n_k] start.  max_iterations: L-BFGS-B iterations.
        starts: further candidate starts ([n_k] gains each, e.g. the fault-free optimum): μ_c
            is evaluated at each, and L-BFGS-B starts from the one with the lowest (its box is
            centred there).
        rtol: relative accuracy of each μ_c (each value is certified whatever rtol: it is a μ
            with a concave maximum; rtol only says how close to the branch's end it is; 1e-4
            takes about half the trials of 1e-6).  free: indices of the gains that may move (default
            all; the others stay at k).  progress: called with a dict per evaluation.
    Returns:
        :class:`SmallestMu` (never worse than the start).
    """
    p = game.problem
    k_start = np.asarray(p.k0 if k is None else k, dtype=np.float64)
    if k_start.shape != (p.loop.n_k,) or not np.all(np.isfinite(k_start)) or np.any(k_start <= 0):
        raise ValueError(f"k must hold {p.loop.n_k} finite positive gains, got {k_start!r}")
    free = range(p.loop.n_k) if free is None else [int(j) for j in free]
    if not all(0 <= j < p.loop.n_k for j in free):
        raise ValueError(f"free must index the {p.loop.n_k} gains, got {list(free)!r}")
    cache: dict[bytes, tuple[float, np.ndarray]] = {}
    best: list[CertifiedThreshold] = []
    last: list[CertifiedThreshold] = []
    history: list[tuple[int, float | None]] = []

    def evaluate(theta):
        key = theta.tobytes()
        if key in cache:
            return cache[key]
        kk = np.exp(theta)
        r = warm_threshold(game, kk, last[-1] if last else None, rtol=rtol)
        if r.status == "converged" and r.gradient is not None:
            out = (math.log(r.mu_c), r.gradient * kk / r.mu_c)  # d log μ_c / d log k
            last[:] = [r]
            if not best or r.mu_c < best[0].mu_c:
                best[:] = [r]
        else:
            out = (math.log(REFUSED), np.zeros_like(theta))
        cache[key] = out
        history.append((len(cache), r.mu_c if out[0] < math.log(REFUSED) else None))
        if progress is not None:
            progress({"event": "mu_c", "evaluation": len(cache), "mu_c": history[-1][1],
                      "status": r.status})
        return out

    theta0 = np.log(k_start)
    f0, _ = evaluate(theta0)
    for other in starts:
        other = np.asarray(other, dtype=np.float64)
        if other.shape != k_start.shape or not np.all(np.isfinite(other)) or np.any(other <= 0):
            raise ValueError(f"every start must hold {p.loop.n_k} finite positive gains, got "
                             f"{other!r}")
        last.clear()  # a cold start: another branch of the maximiser
        theta = np.log(np.where(np.isin(np.arange(other.size), list(free)), other, k_start))
        f, _ = evaluate(theta)
        if f < f0:
            theta0, f0 = theta, f
    if not best:
        return SmallestMu("failed", "the start has no certified threshold (unstable gains, or no "
                          "concave maximum of the maximiser's problem at any μ tried)",
                          math.inf, k_start, None, math.inf, len(cache), tuple(history))
    mu_start = best[0].mu_c  # the best start's
    res = scipy.optimize.minimize(
        evaluate, theta0, jac=True, method="L-BFGS-B",
        bounds=[(t - BOX, t + BOX) if j in free else (t, t) for j, t in enumerate(theta0)],
        options={"maxiter": max_iterations, "maxfun": 3 * max_iterations + 1,
                 "ftol": 0.1 * rtol, "gtol": 1e-5})
    status = "converged" if res.success else "max iterations"
    r = best[0]
    what = "a local minimum" if res.success else "the best found, not a proven local minimum"
    return SmallestMu(status, f"L-BFGS-B: {res.message} after {res.nit} iterations; μ* = "
                      f"{r.mu_c:.8g} from μ_c = {mu_start:.8g} at the start ({what})",
                      r.mu_c, r.k, r, mu_start, len(cache), tuple(history),
                      np.asarray(res.hess_inv.todense()))


def certificate(game: Game, result: SmallestMu, eps: float = 1e-3) -> dict:
    """The proof at μ = (1 + ε)μ*: the maximiser's Newton ascent at the gains of μ*, from its
    maximum, and every margin of the maximum it reaches (JSON-ready).

    Returns: {"mu", "eps", "J", "grad_inf", "concave", "min_pivot" (smallest eigenvalue of
    −Q_φφ(i)/τ over stages, > 0 wanted), "worst_pivot_stage", "stage0_max_eig" (< 0 wanted, None
    without δ), "pivots" ([N] per stage), "reason"}.
    """
    if result.threshold is None:
        raise ValueError("no certified threshold to prove")
    mu = (1.0 + eps) * result.mu
    th = result.threshold
    G = _Game(game, mu, NewtonOptions(tol=1e-8))
    from .._jax import jnp
    pt = G.inner(jnp.asarray(th.k), jnp.asarray(th.delta), jnp.asarray(th.phi), 1e-8, 40)
    c = pt.checks
    tau = game.problem.horizon.tau
    pivots = (-np.asarray(pt.sweep.pivot) / tau).tolist()
    return {"mu": mu, "eps": eps, "J": c["J"], "grad_inf": max(c["grad_inf_delta"],
                                                                 c["grad_inf_phi"]),
            "concave": pt.failure is None, "min_pivot": c["min_pivot"],
            "worst_pivot_stage": c["worst_pivot_stage"], "stage0_max_eig": c["stage0_max_eig"],
            "pivots": pivots, "reason": "a concave maximum" if pt.failure is None else pt.failure}
