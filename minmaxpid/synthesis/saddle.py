"""Newton's method for the saddle point of the game at a fixed μ (eqs. 49–51, docs/formulation.md §5).

    solve_saddle(game, mu, start=None, options=NewtonOptions(), progress=None) -> Saddle

Nested Newton (docs/decisions.md, "Synthesis"). At every gain iterate the maximiser is at its
maximum: Newton ascent in (δ, φ) with the O(N) Riccati step (:mod:`.riccati`), concave when μ is
feasible. The gains take exact Newton steps for J*(k) = max J — its gradient and Hessian are the
reduced g_k, H_k of the same sweep — with the full Newton direction (d_k, d_δ, d_φ) predicting
the maximiser's response, and a strong-Wolfe line search (:mod:`.linesearch`) on J*(k), the merit
that suits a min–max problem. Safeguards: a trust region on the relative gain change (Levenberg–
Marquardt in scaled variables, also where H_k is indefinite or nearly singular); gain bounds
(relative to the initial gains, 10⁻³ … 10³ by default; a gain held at a bound by its gradient is
active, and the tests use the free gains — KKT); every trial gain set is checked against the
scheme's stability region and refused with the reason; a trial that loses concavity is refused.

Stop test (51) in function-space scale: ‖(∇_k J, ∇_δ J, ∇_φ J/τ)‖_∞ ≤ tol. At the solution it
checks concavity (every pivot −Q_φφ(i)/τ ≻ 0 and the stage-0 δ block S ≺ 0) and H_k ≻ 0.
Statuses: "converged", "lost concavity", "not a minimum in k", "line search failed",
"max iterations".
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable, NamedTuple

import numpy as np

from .._jax import jax, jnp
from ..discretize.stability import UnstableStepError, check_step
from . import riccati
from .game import Game, value_and_slope
from .linesearch import StepRejected, wolfe_search
from .trust_region import LM_FLOOR, alpha_to_bounds, bounded, bounded_step, next_radius


ROUNDOFF = 1e-13            # relative size of a Newton decrement float64 cannot resolve
STALL = 6                   # iterations without progress in ‖∇J‖∞ or in J* count as a stall
BLOCKED_ALPHA = 1.0 / 64.0  # an accepted step this short of the first trial, after trials lost
                            # concavity, is a step against the concavity wall (``blocked``)


@dataclasses.dataclass(frozen=True)
class NewtonOptions:
    """tol: stop test (51), function-space ∞-norm.  max_iterations.  c1, c2: Wolfe constants.
    gain_floor, gain_ceiling: bounds on each gain relative to its initial value (the optional gain
    bounds of docs/formulation.md §10; the floor stands for "zero" where the best gain is none at
    all, e.g. K_I).
    """

    tol: float = 1e-4
    max_iterations: int = 50
    c1: float = 1e-4
    c2: float = 0.9
    gain_floor: float = 1e-3
    gain_ceiling: float = 1e3

    def __post_init__(self):
        if not (isinstance(self.tol, (int, float)) and 0 < self.tol < 1):
            raise ValueError(f"tol must be a number in (0, 1), got {self.tol!r}")
        if isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, int) \
                or self.max_iterations < 1:
            raise ValueError(f"max_iterations must be a positive integer, got {self.max_iterations!r}")
        if not (0 < self.gain_floor < 1 < self.gain_ceiling):
            raise ValueError(f"need 0 < gain_floor < 1 < gain_ceiling, got {self.gain_floor!r}, "
                             f"{self.gain_ceiling!r}")


@dataclasses.dataclass(frozen=True)
class Iteration:
    """One Newton iteration's record (values at the iterate, before its step)."""

    iteration: int
    J: float
    grad_inf: float
    min_pivot: float
    stage0_max_eig: float | None
    min_eig_reduced_hessian: float
    nu: float = 0.0
    direction: str = "newton"
    alpha: float = 0.0
    line_search: str = ""
    note: str = ""
    sweeps: int = 1


@dataclasses.dataclass(frozen=True, eq=False)
class Saddle:
    """Outcome of :func:`solve_saddle` (NumPy arrays).

    Attributes:
        status, reason: see the module docstring.  mu: the L2-gain weight.
        k [n_k], delta [n_x] (zeros without δ), phi [N, n_phi]: the last iterate.
        J: its game value.  checks: grad_inf (and per block), min_pivot, stage0_max_eig,
        min_eig_reduced_hessian.  history: the iterations.  seconds: wall time.
    """

    status: str
    reason: str
    mu: float
    k: np.ndarray
    delta: np.ndarray
    phi: np.ndarray
    J: float
    checks: dict
    history: tuple[Iteration, ...]
    seconds: float

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def concave(self) -> bool:
        """The fault player's problem was strictly concave at the last iterate."""
        c = self.checks
        return c["min_pivot"] > 0 and (c["stage0_max_eig"] is None or c["stage0_max_eig"] < 0)

    @property
    def iterations(self) -> int:
        return len(self.history)


def _args(game: Game):
    p = game.problem
    return (p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(game.P0_array))


def _measure(game: Game, sw: riccati.Sweep, st0: riccati.Stage0) -> dict:
    tau = game.problem.horizon.tau
    g_phi_inf = float(jnp.max(jnp.abs(sw.g_phi))) / tau
    g_k_inf = float(jnp.max(jnp.abs(sw.g_k)))
    g_d_inf = float(jnp.max(jnp.abs(sw.g_delta))) if game.with_delta else 0.0
    pivot = np.asarray(sw.pivot)
    H_k = np.asarray(st0.H_k)
    eig_k = np.linalg.eigvalsh(H_k) if np.all(np.isfinite(H_k)) else np.full(H_k.shape[0], np.nan)
    S = np.asarray(st0.S)
    s0 = None
    if game.with_delta:
        s0 = float(np.linalg.eigvalsh(S)[-1]) if np.all(np.isfinite(S)) else float("nan")
    return {
        "J": float(sw.J),
        "grad_inf": max(g_k_inf, g_d_inf, g_phi_inf),
        "grad_inf_k": g_k_inf, "grad_inf_delta": g_d_inf, "grad_inf_phi": g_phi_inf,
        "min_pivot": float(-pivot.max() / tau),
        "worst_pivot_stage": int(pivot.argmax()),
        "stage0_max_eig": s0,
        "min_eig_reduced_hessian": float(eig_k[0]),
        "max_abs_eig_reduced_hessian": float(np.abs(eig_k).max()),
    }


def _concavity_failure(c: dict, tau: float) -> str | None:
    if not (np.isfinite(c["J"]) and np.isfinite(c["grad_inf"])
            and np.isfinite(c["min_eig_reduced_hessian"])):
        return ("the game is not finite at this point (the maximiser drove the discrete loop "
                "to overflow): treated as not concave")
    if not np.isfinite(c["min_pivot"]) or c["min_pivot"] <= 0.0:
        i = c["worst_pivot_stage"]
        return (f"the fault player's problem is not concave: pivot −Q_φφ at stage {i} "
                f"(t = {i * tau:.4g} s) has eigenvalue {c['min_pivot']:.4g} ≤ 0 (μ too small)")
    s0 = c["stage0_max_eig"]
    if s0 is not None and not s0 < 0.0:  # NaN fails too
        return (f"the initial-state player's problem is not concave: V_xx(0) − 2μP0 has "
                f"eigenvalue {s0:.4g} ≥ 0 (μ too small)")
    return None


class UnstableTrial(StepRejected):
    """A trial gain set refused because the loop would be unstable."""


def check_admissible(scheme, k, x_bar0, t_f: float, constraints=None) -> None:
    """Raise StepRejected unless every gain is positive and the gains meet the pole
    constraints (:class:`~minmaxpid.constraints.PoleConstraints`, if given), and UnstableTrial
    unless the loop is stable under the scheme at the initial state x̄0 and at the set-point."""
    k = np.asarray(k)
    if not np.all(k > 0):
        j = int(np.argmin(k))
        raise StepRejected(f"gain k[{j}] would be {float(k[j]):.4g} ≤ 0")
    x_bar0 = np.asarray(x_bar0)
    try:
        check_step(scheme, k, {"initial state": x_bar0, "set-point": np.zeros_like(x_bar0)}, t_f)
    except UnstableStepError as exc:
        raise UnstableTrial(f"unstable loop: {exc}") from None
    why = None if constraints is None else constraints.violation(scheme.loop, k)
    if why is not None:
        raise StepRejected(f"constraint: {why}")


class _Point(NamedTuple):
    k: jax.Array
    delta: jax.Array
    phi: jax.Array
    sweep: riccati.Sweep
    stage0: riccati.Stage0
    checks: dict
    sweeps: int
    failure: str | None       # why the maximiser's solve failed (None: it did not)
    failure_status: str = ""  # the Saddle status that failure means


LOST = "lost concavity"          # the statuses a failed inner solve maps to
LINE_SEARCH = "line search failed"


class _Game:
    """One game at one μ: the compiled sweep and the maximiser's inner Newton solve."""

    def __init__(self, game: Game, mu: float, options: NewtonOptions):
        p = game.problem
        self.game, self.options = game, options
        self.tau, self.n_x, self.t_f = p.horizon.tau, p.loop.n_x, p.horizon.t_f
        self.scheme, self.weights, self.x_bar0, self.P0 = _args(game)
        self.mu = jnp.asarray(float(mu))

    def evaluate(self, k, delta, phi):
        sw = riccati.sweep(self.scheme, self.weights, self.x_bar0, self.P0, k, delta, phi, self.mu)
        st0 = riccati.stage0(self.n_x, self.game.with_delta, sw, self.P0, delta, self.mu)
        return sw, st0, _measure(self.game, sw, st0)

    def inner(self, k, delta, phi, tol: float, max_steps: int = 12) -> _Point:
        """max over (δ, φ) at fixed k by Newton ascent (concave when μ is feasible)."""
        with_delta = self.game.with_delta
        for j in range(max_steps):
            sw, st0, c = self.evaluate(k, delta, phi)
            failure = _concavity_failure(c, self.tau)
            if failure is not None or max(c["grad_inf_delta"], c["grad_inf_phi"]) <= tol:
                return _Point(k, delta, phi, sw, st0, c, j + 1, failure, LOST)
            d_delta, d_phi = riccati.direction(self.n_x, with_delta, sw, st0, jnp.zeros_like(k))

            def minus_J(alpha):
                J, slope = value_and_slope(self.scheme, self.weights, with_delta, self.x_bar0,
                                            self.P0, k, delta + alpha * d_delta,
                                            phi + alpha * d_phi, self.mu, d_delta, d_phi)
                return -float(J), -float(slope)

            # J and its slope at α = 0 come with the sweep: no gradient evaluation for them.
            m0 = -float(sw.J)
            dm0 = -float(jnp.sum(sw.g_phi * d_phi) + (sw.g_delta @ d_delta if with_delta else 0.0))
            # Newton decrement at round-off level: the tolerance is below what float64 resolves.
            if not dm0 < -ROUNDOFF * max(1.0, abs(m0)):
                return _Point(k, delta, phi, sw, st0, c, j + 1, None)
            ls = wolfe_search(minus_J, m0, dm0, c1=self.options.c1, c2=self.options.c2,
                              max_evaluations=10)
            if ls.status == "failed":
                return _Point(k, delta, phi, sw, st0, c, j + 1,
                              f"the maximiser's line search failed: {ls.reason}", LINE_SEARCH)
            delta, phi = delta + ls.alpha * d_delta, phi + ls.alpha * d_phi
        sw, st0, c = self.evaluate(k, delta, phi)
        failure = _concavity_failure(c, self.tau)
        if failure is not None:
            return _Point(k, delta, phi, sw, st0, c, max_steps + 1, failure, LOST)
        return _Point(k, delta, phi, sw, st0, c, max_steps + 1,
                      f"the maximiser's Newton ascent did not reach {tol:g} in {max_steps} steps",
                      LINE_SEARCH)

    def admissible(self, k) -> None:
        check_admissible(self.scheme, k, self.x_bar0, self.t_f, self.game.problem.constraints)


def solve_saddle(game: Game, mu: float, start=None, options: NewtonOptions = NewtonOptions(),
                 progress: Callable[[dict], None] | None = None, blocked: int = 0) -> Saddle:
    """Newton iterations for the saddle point (k*, δ*, φ*) of J(·; μ).

    The maximiser's problem is solved (to tol/10) at every gain iterate by Newton ascent; the
    gains take exact Newton steps for J*(k) = max J (its gradient and Hessian are the reduced
    g_k, H_k of the Riccati sweep), with a trust region in relative gain change and a strong-
    Wolfe line search on J*(k) (the merit that suits min–max: the maximiser is at its maximum).
    The full Newton direction (d_k, d_δ, d_φ) predicts the maximiser's response along the line.

    Args:
        game: the game.  mu: L2-gain weight (> 0).
        start: (k [n_k], δ [n_x], φ [N, n_phi]) or None for (initial gains, 0, 0).
        options: :class:`NewtonOptions`.  progress: called with a dict after every iteration.
        blocked: when > 0, stop ("line search failed") after this many iterations in a row
            whose accepted step was at most 1/64 of the first trial after trials that lost
            concavity: the iterates are crawling along the concavity wall, where a caller with
            the wall as a constraint (:mod:`.constrained`) does better (0: never).
    Returns:
        :class:`Saddle` — its status says whether it converged, and if not, why.
    """
    if not (isinstance(mu, (int, float, np.floating)) and np.isfinite(mu) and mu > 0):
        raise ValueError(f"mu must be a finite positive number, got {mu!r}")
    t0 = time.perf_counter()
    G = _Game(game, mu, options)
    k, delta, phi = game.zero_point() if start is None else tuple(
        jnp.asarray(a, dtype=jnp.float64) for a in start)
    if not game.with_delta:
        delta = jnp.zeros(G.n_x)
    inner_tol = 0.1 * options.tol
    history: list[Iteration] = []

    def result(status, reason, pt: _Point):
        c = pt.checks
        checks = {key: c[key] for key in ("grad_inf", "grad_inf_k", "grad_inf_delta",
                                          "grad_inf_phi", "min_pivot", "stage0_max_eig",
                                          "min_eig_reduced_hessian")}
        checks["active_bounds"] = c.get("active_bounds", [])
        checks["gain_bounds"] = [options.gain_floor, options.gain_ceiling]  # × k0, see bounds.py
        checks["max_abs_eig_reduced_hessian"] = c.get("max_abs_eig_reduced_hessian")
        checks["lm_floor"] = LM_FLOOR
        return Saddle(status, reason, float(mu), np.asarray(pt.k), np.asarray(pt.delta),
                      np.asarray(pt.phi), c["J"], checks, tuple(history),
                      time.perf_counter() - t0)

    k0 = np.asarray(game.problem.k0)
    lo, hi = options.gain_floor * k0, options.gain_ceiling * k0
    k = jnp.clip(k, lo, hi)
    pt = G.inner(k, delta, phi, inner_tol)
    radius = 0.5
    walled = 0  # iterations in a row blocked by the concavity wall
    for it in range(options.max_iterations + 1):
        c, free = bounded(pt.checks, pt.k, pt.stage0.g_k, pt.stage0.H_k, lo, hi)
        pt = pt._replace(checks=c)
        record = dict(iteration=it, J=c["J"], grad_inf=c["grad_inf"], min_pivot=c["min_pivot"],
                      stage0_max_eig=c["stage0_max_eig"],
                      min_eig_reduced_hessian=c["min_eig_reduced_hessian"], sweeps=pt.sweeps)
        if pt.failure is not None:
            history.append(Iteration(**record, note=pt.failure))
            return result(pt.failure_status, pt.failure, pt)
        lam_min, scale = c["min_eig_reduced_hessian"], c["max_abs_eig_reduced_hessian"]
        if c["grad_inf"] <= options.tol:
            history.append(Iteration(**record))
            if lam_min > LM_FLOOR * scale:
                return result("converged", f"‖∇J‖∞ = {c['grad_inf']:.3g} ≤ {options.tol:g} after "
                              f"{it} iterations; concave in (φ, δ), H_k ≻ 0", pt)
            return result("not a minimum in k", f"stationary (‖∇J‖∞ = {c['grad_inf']:.3g}) but the "
                          f"reduced Hessian in k has eigenvalue {lam_min:.3g} (≤ 0 or nearly "
                          "singular): not a local minimum of max J over the gains", pt)
        if it >= STALL and c["grad_inf"] > 0.9 * min(h.grad_inf for h in history[-STALL:]) \
                and history[-STALL].J - c["J"] <= 1e-6 * abs(c["J"]):
            history.append(Iteration(**record))
            return result("line search failed", f"stalled: in {STALL} iterations neither "
                          f"‖∇J‖∞ (now {c['grad_inf']:.3g}) fell by 10 % nor max J by 10⁻⁶ "
                          "(steps blocked by the stability region or a flat direction)", pt)
        if blocked and walled >= blocked:
            history.append(Iteration(**record, note="blocked by the concavity wall"))
            return result("line search failed", f"iteration {it}: blocked by the concavity wall "
                          f"({walled} steps in a row of at most 1/64 of the first trial, whose "
                          "longer trials lost concavity)", pt)
        if it == options.max_iterations:
            history.append(Iteration(**record))
            return result("max iterations", f"{it} iterations without ‖∇J‖∞ ≤ {options.tol:g} "
                          f"(now {c['grad_inf']:.3g})", pt)

        d_k, nu, active = bounded_step(pt.stage0.H_k, pt.stage0.g_k, pt.k, radius, lo, hi, free)
        d_k = jnp.asarray(d_k)
        d_delta, d_phi = riccati.direction(G.n_x, game.with_delta, pt.sweep, pt.stage0, d_k)
        tried: dict[float, _Point] = {}
        lost = []  # trials of this line search whose maximiser lost concavity
        base = pt

        def merit(alpha):
            trial_k = base.k + alpha * d_k
            G.admissible(trial_k)
            q = G.inner(trial_k, base.delta + alpha * d_delta, base.phi + alpha * d_phi, inner_tol)
            if q.failure is not None:
                if q.failure_status == LOST:
                    lost.append(alpha)
                raise StepRejected(q.failure)
            tried[alpha] = q
            return q.checks["J"], float(q.stage0.g_k @ d_k)

        dm0 = float(base.stage0.g_k @ d_k)
        alpha_max = alpha_to_bounds(base.k, d_k, lo, hi)
        # Each trial solves the maximiser's problem: keep the search short.
        ls = wolfe_search(merit, c["J"], dm0, alpha0=alpha_max, alpha_max=alpha_max,
                          c1=options.c1, c2=options.c2, max_evaluations=12) if dm0 < 0 else None
        kind = "newton" if nu == 0.0 else ("trust region" if active else "levenberg-marquardt")
        if ls is None or ls.status == "failed":
            why = ls.reason if ls is not None else f"the gain step is not a descent direction " \
                f"of max J (slope {dm0:.3g})"
            history.append(Iteration(**record, nu=nu, direction=kind, line_search="failed", note=why))
            return result("line search failed", f"iteration {it}: {why}", pt)
        history.append(Iteration(**record, nu=nu, direction=kind, alpha=ls.alpha,
                                 line_search=ls.status, note=ls.reason))
        if progress is not None:
            progress({"event": "newton", "mu": float(mu), "iteration": it, "J": c["J"],
                      "grad_inf": c["grad_inf"], "alpha": ls.alpha, "direction": kind})
        pt = tried[ls.alpha]
        walled = walled + 1 if ls.alpha <= BLOCKED_ALPHA * alpha_max and lost else 0
        step = float(np.max(np.abs(np.asarray(d_k) / np.asarray(base.k)))) * ls.alpha
        if ls.alpha == alpha_max and alpha_max < 1.0:  # a gain reached its bound: land on it
            pt = pt._replace(k=jnp.clip(pt.k, lo, hi))
        radius = next_radius(radius, active, ls.alpha, alpha_max, step)
    raise AssertionError("unreachable")
