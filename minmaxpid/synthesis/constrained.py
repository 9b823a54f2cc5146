"""The constrained saddle point at a fixed μ: the best gains that keep the maximiser's problem concave.

    constrained_saddle(game, mu, start, *, margin=1e-3, options=NewtonOptions()) -> ConstrainedSaddle

At fixed μ the minimiser wants min_k V(k), V(k) = max_w J(k, w; μ), but V is a certified bound
only where the maximiser's problem is concave at its maximum w*(k): where the point threshold
m(k) = λ_max(∇²_w J_0(k, w*), M) lies below μ. The minimum over the gains often sits on that
wall (issue 13: the bisection read such a μ as "infeasible"). Here the wall is a constraint,

    min_k V(k)   subject to   c(k) = 1 − η − m(k)/μ ≥ 0,   gain bounds,   pole constraints,

and the solution is a KKT point: ∇V = λ∇c with λ ≥ 0, λc = 0 (η = ``margin`` keeps a proven
margin: the Hessian at the maximum is at most −ημM).

Derivatives, all exact. ∇V = ∂_kJ at w* (envelope theorem; the sweep's reduced gradient).
∇m by Hellmann–Feynman at the top generalised eigenvector v (vᵀMv = 1) with the maximum moving:

    dm/dk = ∂_k s + xᵀ ∂_k∇_w J_0,   s(k, w) = vᵀ∇²_w J_0(k, w) v,   x = −H⁻¹∇_w s,

where dw*/dk = −H⁻¹∂_k∇_w J gives the second term; ∇s by forward over forward
over reverse mode, x by one O(N) solve with the Riccati factorisation at the maximum. Checked
against central differences of m in tests/test_constrained.py.

The loop's stability is a constraint too (``stability``: −max Re λ ≥ 10⁻⁶ 1/s for the loop
linearised at x̄0 and at the set-point, :func:`stability_margin`): beyond the wall the best gains
often sit on it.

Method. First the unconstrained Newton saddle solve (:func:`.saddle.solve_saddle`) from the
start (its maximum replaced, when the ascent from it fails at this μ, by the maximum from
w = 0 or else from above, μ stepped down from 2μ): if it converges
with the wall inactive (c ≥ 0), that is the answer (λ = 0). Otherwise
SLSQP in θ = log k from the better of the two points, with these gradients; a trial whose
maximiser loses concavity or whose gains are unstable is refused by a large merit, from which
SLSQP's line search backs off. The KKT conditions are then checked independently of SLSQP
(multipliers by least squares on the active constraints).
"""

from __future__ import annotations

import dataclasses
import math
import time
from functools import partial

import numpy as np
import scipy.optimize

from .._jax import jax, jnp
from ..discretize.stability import stability_margin
from . import riccati
from .certified import _mixed_derivative, maximum_from_above
from .game import Game, game_objective
from .lanczos import top_eigenpair
from .linesearch import StepRejected
from .saddle import NewtonOptions, _Game, solve_saddle

ACTIVE = 1e-4   # how far SLSQP may leave a constraint violated (relative)
NEAR = 1e-2     # constraints this close to their bound are candidates for the KKT check
KKT_TOL = 1e-3  # stationarity and complementarity residuals, relative to |V| (log k)
STABLE = 1e-6   # the stability constraint's floor on −max Re λ (1/s): SLSQP may leave a
                # constraint violated by ~1e-10, and a point on the boundary itself had its
                # slowest pole at Re λ = +1e-9 (a "converged" curve point at N = 2000)


@dataclasses.dataclass(frozen=True, eq=False)
class ConstrainedSaddle:
    """Outcome of :func:`constrained_saddle` (NumPy arrays).

    Attributes:
        status: "converged" (a KKT point: stationary, multipliers ≥ 0, a concave maximum; an
            interior saddle point has no active constraint), "not converged" (the KKT check
            failed: reason says how) or "failed" (the start has no concave maximum at μ).
        reason: one sentence.  mu: the L2-gain weight.  k [n_k], delta [n_x], phi [N, n_phi]:
            the saddle point.  J: V(k) = J at the maximum.  point_threshold: m(k).
        active: names of the active constraints ("concavity wall", "K_I1 floor" (the gain floor),
            "min_decay", "min_damping", "stability": the slowest pole of the loop linearised
            at the initial state or the set-point on the imaginary axis, in 1/s).
        multipliers: {name: λ} (≥ 0; in units of J per unit of each constraint's scaled value,
            log-gain derivatives).
        kkt: {"stationarity": ‖∇V − Σλ∇c‖∞ / ‖∇V‖∞ over the free gains, "complementarity",
            "wall": c(k)}.  method: "newton" (interior) or "slsqp".  evaluations: V evaluations.
        seconds: wall time.
    """

    status: str
    reason: str
    mu: float
    k: np.ndarray
    delta: np.ndarray
    phi: np.ndarray
    J: float
    point_threshold: float
    active: tuple
    multipliers: dict
    kkt: dict
    method: str
    evaluations: int
    seconds: float

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def gamma(self) -> float:
        return math.sqrt(self.mu)


@partial(jax.jit, static_argnums=(1,))
def _curvature_gradient(scheme, weights, x_bar0, P0, k, delta, phi, v_delta, v_phi):
    """The gradient in (k, δ, φ) of s = vᵀ∇²_w J_0(k, w)v: the second derivative along v of
    ∇J_0 (forward over forward over reverse; it compiles in about half the time of reverse over
    forward over forward and runs twice as fast)."""
    def grad_along(e):
        return jax.grad(lambda k_, d_, f_: game_objective(scheme, weights, x_bar0, P0, k_, d_, f_,
                                                          0.0), argnums=(0, 1, 2))(
            k, delta + e * v_delta, phi + e * v_phi)

    def slope(e):
        return jax.jvp(grad_along, (e,), (1.0,))[1]
    return jax.jvp(slope, (0.0,), (1.0,))[1]


def threshold_gradient(game: Game, mu: float, pt, v):
    """dm/dk [n_k] at a concave maximum pt of μ with its top direction v (vᵀMv = 1)."""
    p = game.problem
    n_x, tau = p.loop.n_x, p.horizon.tau
    P0 = jnp.asarray(game.P0_array)
    args = (p.scheme, p.weights, jnp.asarray(p.x0), P0, pt.k, pt.delta, pt.phi)
    s_k, s_d, s_f = _curvature_gradient(*args, *v)
    if not game.with_delta:
        s_d = jnp.zeros_like(s_d)
    x_d, x_f = riccati.solve_block(n_x, game.with_delta, pt.sweep, P0, tau, mu, mu, s_d, s_f)
    return np.asarray(s_k) + np.asarray(_mixed_derivative(*args, x_d, x_f))


class _Evaluator:
    """V, m and their gradients at gains k, each maximum warm-starting the next."""

    def __init__(self, game: Game, mu: float, options: NewtonOptions, start):
        self.game, self.mu = game, float(mu)
        self.G = _Game(game, mu, options)
        self.tol = 0.1 * options.tol
        self.warm = start            # (δ, φ) of the last concave maximum
        self.v = None                # its top direction
        self.count = 0

    def __call__(self, k):
        """(pt, m, v) at k, or None when k is refused (unstable, outside the pole constraints,
        or no concave maximum from the warm start)."""
        self.count += 1
        k = jnp.asarray(k)
        try:
            self.G.admissible(k)
        except StepRejected:
            return None
        pt = self.G.inner(k, *self.warm, self.tol, 30)
        if pt.failure is not None:
            return None
        try:
            m, v, _ = top_eigenpair(self.game, pt.sweep, self.mu, self.v)
        except ValueError:
            return None
        self.warm, self.v = (pt.delta, pt.phi), v
        return pt, m, v


def _kkt(grad_f, candidates, V: float) -> tuple[dict, float, float]:
    """KKT multipliers of the nearly active constraints, independently of SLSQP.

    grad_f: ∇V in log k.  candidates: (name, value c ≥ 0, gradient ∇c in log k).  V: the value.
    Non-negative least squares on ∇V = Σ λ_i ∇c_i (scipy.optimize.nnls). Returns ({name: λ} for
    λ > 0, the stationarity residual ‖∇V − Σλ∇c‖∞ / |V| (the relative change of V that a 1 %
    change of any gain along the constraints can still buy, ×100), the complementarity
    max λ_i c_i / |V|).
    """
    scale = max(abs(V), 1e-300)
    if not candidates:
        return {}, float(np.max(np.abs(grad_f))) / scale, 0.0
    A = np.stack([g for _, _, g in candidates], axis=1)
    lam, _ = scipy.optimize.nnls(A, grad_f)
    resid = float(np.max(np.abs(grad_f - A @ lam))) / scale
    comp = max(float(l * c) for l, (_, c, _) in zip(lam, candidates)) / scale
    return ({name: float(l) for l, (name, _, _) in zip(lam, candidates) if l > 0.0}, resid, comp)


def _report(game: Game, mu: float, got, k, bounds, pole_cons, wall_at: float, names):
    """(multipliers, kkt dict, ok) at a concave maximum got = (pt, m, v) of gains k."""
    pt, m, v = got
    theta, (lo, hi) = np.log(k), bounds
    V = float(pt.checks["J"])
    grad_f = np.asarray(pt.stage0.g_k) * k
    c_wall = wall_at - m / mu
    candidates = []  # nearly active constraints: (name, c ≥ 0, ∇c in log k)
    if c_wall <= NEAR:
        candidates.append(("concavity wall", c_wall, -threshold_gradient(game, mu, pt, v) * k / mu))
    eye = np.eye(theta.size)
    for name, fun in pole_cons:
        val = fun(theta)
        if val <= NEAR:
            h = 1e-6
            candidates.append((name, val, np.array([(fun(theta + h * e) - fun(theta - h * e))
                                                    / (2 * h) for e in eye])))
    for j in range(theta.size):
        if theta[j] - lo[j] <= NEAR:
            candidates.append((f"{names[j]} floor", theta[j] - lo[j], eye[j]))
        if hi[j] - theta[j] <= NEAR:
            candidates.append((f"{names[j]} ceiling", hi[j] - theta[j], -eye[j]))
    lam, stationarity, comp = _kkt(grad_f, candidates, V)
    kkt = {"stationarity": stationarity, "complementarity": comp, "wall": float(c_wall)}
    ok = stationarity <= KKT_TOL and comp <= KKT_TOL and c_wall >= -ACTIVE
    return lam, kkt, ok


def constrained_saddle(game: Game, mu: float, start=None, *, margin: float = 1e-3,
                       options: NewtonOptions = NewtonOptions(), max_iterations: int = 60
                       ) -> ConstrainedSaddle:
    """The constrained saddle point at μ (see the module docstring).

    Args:
        game: the game.  mu: the L2-gain weight (> 0).
        start: (k [n_k], δ [n_x], φ [N, n_phi]): gains whose maximiser's problem is concave at μ
            with their maximum (or a point near it), e.g. μ*'s gains and maximum.
        margin: η, the relative margin kept from the wall (0 < η < 0.1).
        options: the Newton solves' options (tolerance, gain bounds relative to the initial gains).
        max_iterations: SLSQP iterations.
    Returns:
        :class:`ConstrainedSaddle`.
    """
    if not (isinstance(mu, (int, float, np.floating)) and math.isfinite(mu) and mu > 0):
        raise ValueError(f"mu must be a finite positive number, got {mu!r}")
    if not 0.0 < margin < 0.1:
        raise ValueError(f"margin must be in (0, 0.1), got {margin!r}")
    t0 = time.perf_counter()
    p = game.problem
    names = [f"K_{x}{j + 1}" for x in ("P", "D", "I") for j in range(p.n)]
    k_init, d_init, f_init = game.zero_point() if start is None else start
    k_init = np.asarray(k_init, dtype=np.float64)
    if k_init.shape != (p.loop.n_k,) or not np.all(np.isfinite(k_init)) or np.any(k_init <= 0):
        raise ValueError(f"start gains must be {p.loop.n_k} finite positive numbers, got {k_init!r}")
    ev = _Evaluator(game, mu, options, (jnp.asarray(d_init), jnp.asarray(f_init)))
    probe = None  # the start's concave maximum at μ (SLSQP's first point below)
    if np.any(np.asarray(d_init)) or np.any(np.asarray(f_init)):
        probe = ev(k_init)
    if probe is None:
        # The start's maximum belongs to another μ: near the wall it is large, and the ascent
        # from it at a μ well above fails (on the paper's robot every curve point after the
        # first "failed" so). The maximum at μ is then sought from w = 0, as μ_c's
        # continuation starts, and failing that from above, as it goes on.
        d_init, f_init = np.zeros_like(np.asarray(d_init)), np.zeros_like(np.asarray(f_init))
        ev.warm, ev.v = (jnp.asarray(d_init), jnp.asarray(f_init)), None
        probe = ev(k_init)
        if probe is None:
            moved = maximum_from_above(game, options, ev.tol, k_init, mu)
            if moved is not None:
                ev.warm, ev.v = (moved.delta, moved.phi), None
                probe = ev(k_init)
                if probe is not None:  # the Newton solve starts from it too
                    d_init, f_init = probe[0].delta, probe[0].phi
    ev.warm, ev.v = (jnp.asarray(d_init), jnp.asarray(f_init)), None
    k0 = np.asarray(p.k0)
    lo, hi = np.log(options.gain_floor * k0), np.log(options.gain_ceiling * k0)
    wall_at = 1.0 - margin

    def done(status, reason, k, pt, m, active=(), multipliers=None, kkt=None, method="slsqp"):
        return ConstrainedSaddle(status, reason, float(mu), np.asarray(k), np.asarray(pt.delta),
                                 np.asarray(pt.phi), float(pt.checks["J"]), float(m),
                                 tuple(active), multipliers or {}, kkt or {}, method, ev.count,
                                 time.perf_counter() - t0)

    pc = p.constraints  # pole goals as SLSQP constraints: relative margins, ≥ 0 inside
    pole_cons = []
    for name, field, unit in (("min_decay", "decay_margin", max(pc.min_decay, 1.0)),
                              ("min_damping", "damping_margin", 1.0)):
        if getattr(pc, name) > 0.0:
            pole_cons.append((name, lambda t, f=field, u=unit:
                              getattr(pc.margins(p.loop, np.exp(t)), f) / u))
    # The loop's own stability is a constraint too: every trial gain set is refused beyond it
    # (.saddle.check_admissible), and past the wall the best gains often sit on it (a lazy
    # joint whose K_P·K_D barely exceeds m·K_I). Without it the KKT check saw no active
    # constraint there, reported "not converged", and SLSQP could not slide along it.
    pole_cons.append(("stability", lambda t: stability_margin(p, np.exp(t)) - STABLE))

    # The interior candidate: the unconstrained Newton saddle point from the start.
    newton = solve_saddle(game, mu, (k_init, d_init, f_init), options)
    if newton.status == "converged":
        ev.warm = (jnp.asarray(newton.delta), jnp.asarray(newton.phi))
        got = ev(newton.k)
        if got is not None and got[1] <= wall_at * mu:
            lam, kkt, ok = _report(game, mu, got, np.asarray(newton.k), (lo, hi), pole_cons,
                                   wall_at, names)
            if ok:
                return done("converged", f"an interior saddle point (‖∇J‖∞ = "
                            f"{newton.checks['grad_inf']:.3g}); the concavity wall is inactive "
                            f"(m = {got[1]:.6g} < (1 − η)μ); active: "
                            f"{', '.join(lam) or 'none'}", newton.k, got[0], got[1], tuple(lam),
                            lam, kkt, "newton")
    # SLSQP starts from the better feasible one of the start and the Newton solve's last point
    # (which stops where the wall blocked its line search).
    first = probe  # the same ascent from the same start: no second solve
    if probe is not None:
        ev.warm, ev.v = (probe[0].delta, probe[0].phi), probe[2]
    if first is None or first[1] > wall_at * mu:
        return ConstrainedSaddle("failed", f"the start has no concave maximum with the margin "
                                 f"η = {margin:g} at μ = {mu:.6g}", float(mu), k_init,
                                 np.asarray(d_init), np.asarray(f_init), math.nan, math.nan, (),
                                 {}, {}, "slsqp", ev.count, time.perf_counter() - t0)
    if newton.status != "lost concavity":
        saved = ev.warm, ev.v
        ev.warm = (jnp.asarray(newton.delta), jnp.asarray(newton.phi))
        again = ev(newton.k)
        if again is not None and again[1] <= wall_at * mu \
                and again[0].checks["J"] < first[0].checks["J"]:
            first, k_init = again, np.asarray(newton.k)
        else:
            ev.warm, ev.v = saved
    V_ref = max(abs(float(first[0].checks["J"])), 1e-12)
    cache: dict[bytes, list | None] = {}  # [V/V_ref, ∇, c, ∇c or None, (pt, m, v)]
    best = [k_init, first]
    refused_value = [float(first[0].checks["J"]) / V_ref]

    def evaluate(theta):
        key = theta.tobytes()
        if key not in cache:
            k = np.exp(theta)
            got = ev(k)
            if got is None:
                cache[key] = None
            else:
                pt, m, v = got
                gV = np.asarray(pt.stage0.g_k) * k / V_ref
                cache[key] = [float(pt.checks["J"]) / V_ref, gV, wall_at - m / mu, None, got]
                if wall_at - m / mu >= -ACTIVE and pt.checks["J"] < best[1][0].checks["J"]:
                    best[:] = [k, got]
                refused_value[0] = max(refused_value[0], cache[key][0])
        return cache[key]

    def fun(theta):
        r = evaluate(theta)
        return (refused_value[0] + 1.0) if r is None else r[0]

    def jac(theta):
        r = evaluate(theta)
        return np.zeros_like(theta) if r is None else r[1]

    def wall(theta):
        r = evaluate(theta)
        return -1.0 if r is None else r[2]

    def wall_jac(theta):  # the third-derivative gradient, only when SLSQP asks for it
        r = evaluate(theta)
        if r is None:
            return np.zeros_like(theta)
        if r[3] is None:
            pt, _, v = r[4]
            r[3] = -threshold_gradient(game, mu, pt, v) * np.exp(theta) / mu
        return r[3]

    cons = [{"type": "ineq", "fun": wall, "jac": wall_jac}]
    cons += [{"type": "ineq", "fun": margin_of} for _, margin_of in pole_cons]
    theta0 = np.clip(np.log(k_init), lo, hi)
    res = scipy.optimize.minimize(fun, theta0, jac=jac, method="SLSQP",
                                  bounds=list(zip(lo, hi)), constraints=cons,
                                  options={"maxiter": max_iterations, "ftol": 1e-10})
    k_best, got = best
    lam, kkt, ok = _report(game, mu, got, k_best, (lo, hi), pole_cons, wall_at, names)
    kkt.update(slsqp=str(res.message), slsqp_iterations=int(res.nit))
    why = (f"a KKT point: ‖∇V − Σλ∇c‖∞ = {kkt['stationarity']:.2g}·|V| in log k, active: "
           f"{', '.join(lam) or 'none'}") if ok else (
        f"the KKT check failed (stationarity {kkt['stationarity']:.2g}·|V|, complementarity "
        f"{kkt['complementarity']:.2g}, wall {kkt['wall']:.2g}); SLSQP: {res.message}")
    return done("converged" if ok else "not converged", why, k_best, got[0], got[1], tuple(lam),
                lam, kkt)


__all__ = ["ConstrainedSaddle", "constrained_saddle", "threshold_gradient"]
