"""Nominal gains: the best gains without faults, the baseline for the min–max gains (issue 6, 3b).

    tune_nominal(game, options=NewtonOptions(), start=None, progress=None) -> Nominal

    k_nom = argmin_k J(k),   J(k) = J(k, φ = 0, δ = 0; μ) = τ Σ_{i<N} (q̂_iᵀ Q q̂_i + u_iᵀ R u_i)

on the discrete trajectory of the game's scheme (AB4) from x̄0 (eq. 55 with φ ≡ 0, so μ drops
out). Same weights Q, R as the game, no fault player. J and ∇_k J come from reverse mode, the
[3n, 3n] Hessian from ``jax.hessian`` (forward over reverse: 3n tangents, cheap); both are
compiled once per problem (jit keyed on the weights and N).

Reused from the synthesis, so that nominal and min–max gains are tuned alike: the gain bounds
relative to k0 (``options.gain_floor``, ``gain_ceiling``) with their KKT view of the stop test
(:func:`.trust_region.bounded`), the trust-region / Levenberg–Marquardt step in scaled variables
(:func:`.trust_region.bounded_step`), :func:`.trust_region.alpha_to_bounds`, the strong-Wolfe
line search on J(k) (:func:`.linesearch.wolfe_search`) and the admissibility test of
:func:`.saddle.check_admissible` (positive gains, loop stable at x̄0 and at the set-point); an inadmissible trial is refused (StepRejected).
The outer loop is :func:`.saddle.solve_saddle`'s without the maximiser.

Statuses (as solve_saddle): "converged" (‖∇_k J‖∞ ≤ tol on the free gains and H ≻ 0 on them),
"not a minimum in k" (stationary, H not safely positive definite), "line search failed" (no
descent step, or a stall — typically the stability boundary blocking every step), "max
iterations". Gains held at a bound are listed in ``checks["active_bounds"]``, and
``checks["stability_blocked"]`` says that the last line search failed because every trial left
the stability region. The nominal optimum may well lie on a gain bound or against the stability
boundary — the continuous one (Routh, K_P·K_D > m·K_I) where control is dear and J prefers
barely moving (paper preset, R = I), the discrete AB4 one where control is cheap (robust
preset, R = 10⁻⁴): an honest outcome, reported as such, not an error.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from functools import partial

import numpy as np

from .._jax import jax, jnp
from .game import Game, game_objective
from .linesearch import StepRejected, wolfe_search
from .saddle import STALL, NewtonOptions, UnstableTrial, check_admissible
from .trust_region import LM_FLOOR, alpha_to_bounds, bounded, bounded_step, next_radius


@dataclasses.dataclass(frozen=True)
class NominalIteration:
    """One iteration's record (values at the iterate, before its step)."""

    iteration: int
    J: float
    grad_inf: float
    direction: str = "newton"
    alpha: float = 0.0
    line_search: str = ""
    note: str = ""


@dataclasses.dataclass(frozen=True, eq=False)
class Nominal:
    """Outcome of :func:`tune_nominal` (NumPy arrays).

    Attributes:
        status, reason: see the module docstring.  k [3n]: the last iterate, [K_P; K_D; K_I].
        J: J(k, φ = 0) (same units as the game's J).  checks: grad_inf (free gains),
        min_eig_hessian, max_abs_eig_hessian (free gains), active_bounds (indices into k),
        lower, upper (the bounds [3n]), rejections (the last line search's refused trials),
        unstable_trials (how many of them were unstable), stability_blocked (all of them).
        history: the iterations.  seconds: wall time.
    """

    status: str
    reason: str
    k: np.ndarray
    J: float
    checks: dict
    history: tuple[NominalIteration, ...]
    seconds: float

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def iterations(self) -> int:
        return len(self.history)


def _J(scheme, weights, x_bar0, k, N: int):
    n_x = x_bar0.shape[0]
    phi = jnp.zeros((N, scheme.loop.n_phi))
    return game_objective(scheme, weights, x_bar0, jnp.zeros((n_x, n_x)), k, jnp.zeros(n_x),
                          phi, 0.0)


@partial(jax.jit, static_argnums=(1, 4))
def _derivatives(scheme, weights, x_bar0, k, N: int):
    """(J, ∇_k J [3n], ∇²_k J [3n, 3n]): the gradient by reverse mode, the Hessian by
    jax.hessian (jacfwd of jacrev). One compiled function serves iterates and line-search
    trials alike: compiling the Hessian costs far more than evaluating it (3n tangents)."""
    J, g = jax.value_and_grad(_J, argnums=3)(scheme, weights, x_bar0, k, N)
    return J, g, jax.hessian(_J, argnums=3)(scheme, weights, x_bar0, k, N)


def tune_nominal(game: Game, options: NewtonOptions = NewtonOptions(), start=None,
                 progress: Callable[[dict], None] | None = None) -> Nominal:
    """Minimise J(k, φ = 0, δ = 0) over the gains by bounded Newton with a strong-Wolfe search.

    Args:
        game: a :class:`.game.Game` (its problem's scheme, Q, R, x̄0, horizon and k0 are used;
            P0 and μ play no role at φ = δ = 0).
        options: :class:`.saddle.NewtonOptions` (tol on ‖∇_k J‖∞, max_iterations, Wolfe c1, c2,
            gain bounds relative to k0).
        start: k [3n] to start from (clipped into the bounds), default the problem's k0.
        progress: called after each iteration with {"event": "nominal", "iteration", "J",
            "grad_inf", "alpha", "direction"}.
    Returns:
        :class:`Nominal`.
    Raises:
        TypeError: game is not a Game, options not NewtonOptions.  ValueError: start has the
        wrong shape, is not finite, or is not admissible (non-positive or unstable gains).
    """
    if not isinstance(game, Game):
        raise TypeError(f"game must be a minmaxpid.synthesis.Game, got {type(game).__name__} "
                        f"{game!r:.80}")
    if not isinstance(options, NewtonOptions):
        raise TypeError(f"options must be a NewtonOptions, got {type(options).__name__}")
    t0 = time.perf_counter()
    p = game.problem
    scheme, weights, N = p.scheme, p.weights, p.horizon.N
    x_bar0 = jnp.asarray(p.x0)
    k0 = np.asarray(p.k0, dtype=np.float64)
    lo, hi = options.gain_floor * k0, options.gain_ceiling * k0
    if start is None:
        k = k0.copy()
    else:
        k = np.asarray(start, dtype=np.float64)
        if k.shape != k0.shape:
            raise ValueError(f"start must have shape {k0.shape} (K_P, K_D, K_I of {p.n} joints), "
                             f"got shape {k.shape}: {np.asarray(start).tolist()!r:.120}")
        if not np.all(np.isfinite(k)):
            raise ValueError(f"start must be finite, got {k.tolist()}")

    unstable: list[float] = []  # the current line search's steps α refused as unstable

    def admissible(k) -> None:
        check_admissible(scheme, k, x_bar0, p.horizon.t_f, p.constraints)

    def evaluate(k):
        J, g, H = _derivatives(scheme, weights, x_bar0, jnp.asarray(k), N)
        return float(J), np.asarray(g), np.asarray(H)

    k = np.clip(k, lo, hi)
    try:
        admissible(k)
    except StepRejected as exc:
        raise ValueError(f"start must be admissible gains, got {k.tolist()}: {exc}") from None

    history: list[NominalIteration] = []
    rejections: tuple[str, ...] = ()
    blocked = False

    def result(status, reason, k, c):
        checks = {key: c[key] for key in ("grad_inf", "active_bounds")}
        checks.update(min_eig_hessian=c["min_eig_reduced_hessian"],
                      max_abs_eig_hessian=c["max_abs_eig_reduced_hessian"], lm_floor=LM_FLOOR,
                      lower=lo, upper=hi, rejections=rejections, unstable_trials=len(unstable),
                      stability_blocked=blocked)
        return Nominal(status, reason, np.asarray(k), c["J"], checks, tuple(history),
                       time.perf_counter() - t0)

    radius = 0.5
    J, g, H = evaluate(k)
    for it in range(options.max_iterations + 1):
        c = {"J": J, "grad_inf_delta": 0.0, "grad_inf_phi": 0.0}
        if not (np.isfinite(J) and np.all(np.isfinite(g)) and np.all(np.isfinite(H))):
            history.append(NominalIteration(it, J, float("nan"), note="not finite"))
            c.update(grad_inf=float("nan"), active_bounds=[], min_eig_reduced_hessian=float("nan"),
                     max_abs_eig_reduced_hessian=float("nan"))
            return result("line search failed", f"iteration {it}: J or its derivatives are not "
                          "finite at these gains (the discrete loop overflowed)", k, c)
        c, free = bounded(c, k, g, H, lo, hi)
        record = {"iteration": it, "J": J, "grad_inf": c["grad_inf"]}
        lam_min, scale = c["min_eig_reduced_hessian"], c["max_abs_eig_reduced_hessian"]
        bounds = f"; gains {c['active_bounds']} held at a bound" if c["active_bounds"] else ""
        if c["grad_inf"] <= options.tol:
            history.append(NominalIteration(**record))
            if lam_min > LM_FLOOR * scale:
                return result("converged", f"‖∇_k J‖∞ = {c['grad_inf']:.3g} ≤ {options.tol:g} "
                              f"after {it} iterations, H ≻ 0 on the free gains{bounds}", k, c)
            return result("not a minimum in k", f"stationary (‖∇_k J‖∞ = {c['grad_inf']:.3g}) "
                          f"but the Hessian has eigenvalue {lam_min:.3g} (≤ 0 or nearly "
                          f"singular){bounds}", k, c)
        if it >= STALL and c["grad_inf"] > 0.9 * min(h.grad_inf for h in history[-STALL:]) \
                and history[-STALL].J - J <= 1e-6 * abs(J):
            history.append(NominalIteration(**record))
            return result("line search failed", f"stalled: in {STALL} iterations neither "
                          f"‖∇_k J‖∞ (now {c['grad_inf']:.3g}) fell by 10 % nor J by 10⁻⁶ (steps "
                          f"blocked by the stability region or a flat direction){bounds}", k, c)
        if it == options.max_iterations:
            history.append(NominalIteration(**record))
            return result("max iterations", f"{it} iterations without ‖∇_k J‖∞ ≤ {options.tol:g} "
                          f"(now {c['grad_inf']:.3g}){bounds}", k, c)

        d, nu, active = bounded_step(H, g, k, radius, lo, hi, free)
        tried: dict[float, tuple] = {}

        def merit(alpha, k=k, d=d, tried=tried):
            trial = k + alpha * d
            try:
                admissible(trial)
            except UnstableTrial:
                unstable.append(alpha)
                raise
            tried[alpha] = evaluate(trial)
            return tried[alpha][0], float(tried[alpha][1] @ d)

        dm0 = float(g @ d)
        alpha_max = alpha_to_bounds(k, d, lo, hi)
        unstable.clear()
        ls = wolfe_search(merit, J, dm0, alpha0=alpha_max, alpha_max=alpha_max, c1=options.c1,
                          c2=options.c2, max_evaluations=20) if dm0 < 0 and alpha_max > 0 else None
        kind = "newton" if nu == 0.0 else ("trust region" if active else "levenberg-marquardt")
        rejections = ls.rejections if ls is not None else ()
        if ls is None or ls.status == "failed":
            why = ls.reason if ls is not None else f"the gain step is not a descent direction " \
                f"(slope {dm0:.3g})"
            blocked = ls is not None and len(unstable) == ls.evaluations
            if blocked:
                # The honest reading: J still falls towards gains the loop cannot have.
                why = (f"every trial step ({len(unstable)}, down to alpha = {min(unstable):.3g}) "
                       "makes the loop unstable: the descent of J is blocked by the stability "
                       f"boundary; last refusal: {ls.rejections[-1]}")
            history.append(NominalIteration(**record, direction=kind, line_search="failed",
                                            note=why))
            return result("line search failed", f"iteration {it}: {why}{bounds}", k, c)
        history.append(NominalIteration(**record, direction=kind, alpha=ls.alpha,
                                        line_search=ls.status, note=ls.reason))
        if progress is not None:
            progress({"event": "nominal", "iteration": it, "J": J, "grad_inf": c["grad_inf"],
                      "alpha": ls.alpha, "direction": kind})
        step = float(np.max(np.abs(d / k))) * ls.alpha
        J, g, H = tried[ls.alpha]
        k = k + ls.alpha * d
        if ls.alpha == alpha_max and alpha_max < 1.0:  # a gain reached its bound: land on it
            k = np.clip(k, lo, hi)
        radius = next_radius(radius, active, ls.alpha, alpha_max, step)
    raise AssertionError("unreachable")
