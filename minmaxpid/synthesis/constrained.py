"""The constrained saddle point at a fixed μ: the best gains that keep the maximiser's problem concave.

    constrained_saddle(game, mu, start, *, margin=1e-3, options=NewtonOptions()) -> ConstrainedSaddle

At fixed μ the minimiser wants min_k V(k), V(k) = max_w J(k, w; μ), but V is a certified bound
only where the maximiser's problem is concave at its maximum w*(k): where the point threshold
m(k) = λ_max(∇²_w J_0(k, w*), M) lies below μ. The minimum over the gains often sits on that
wall (issue 13: the bisection read such a μ as "infeasible"). Here the wall is a constraint,

    min_k V(k)   subject to   c(k) = 1 − η − m(k)/μ ≥ 0,   gain bounds,   pole constraints,

and the solution is a KKT point: ∇V = λ∇c with λ ≥ 0, λc = 0 (η = ``margin`` keeps a proven
margin: the Hessian at the maximum is at most −ημM).

The wall is one constraint per member of the top eigenvalues' cluster (m_1 ≥ … ≥ m_4 by
Lanczos, :func:`.lanczos.top_eigenpairs`): at the best gains they coalesce (the top four within
0.1 % on the paper's robot), m_1 alone is then not differentiable, and a method that sees only
its gradient crawls along the wall.

Derivatives, all exact: ∇V, ∇²V and ∇m_i (:mod:`.wall_gradient`).

The loop's stability is a constraint too (``stability``: −max Re λ ≥ 10⁻⁶ 1/s for the loop
linearised at x̄0 and at the set-point, :func:`stability_margin`): beyond the wall the best gains
often sit on it.

Method. First the unconstrained Newton saddle solve (:func:`.saddle.solve_saddle`) from the
start (its maximum replaced, when the ascent from it fails at this μ, by the maximum from
w = 0 or else from above, μ stepped down from 2μ): if it converges
with the wall inactive (c ≥ 0), that is the answer (λ = 0). Otherwise a primal–dual
log-barrier Newton method in θ = log k (:func:`.interior.barrier_newton`) from the better of the
two points: it never leaves the region where V exists, and a trial whose maximiser loses
concavity or whose gains are unstable only halves the step. Each trial's maximiser starts from
the last iterate's maximum moved along the predicted response. The KKT conditions are then
checked independently of the method (multipliers by least squares on the nearly active
constraints).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from .._jax import jnp
from ..discretize.stability import stability_margin
from . import riccati
from .certified import maximum_from_above
from .game import Game
from .lanczos import cluster_wall, top_eigenpairs
from .interior import MAX_ITERATIONS, barrier_newton, least_squares_multipliers
from .linesearch import StepRejected
from .saddle import NewtonOptions, _Game, solve_saddle
from .wall_gradient import threshold_gradients

CLUSTER = 4     # the wall is one constraint per eigenvalue of the top cluster (lanczos.py)
ACTIVE = 1e-4   # how far a result may leave the wall violated (relative) and pass the check
NEAR = 0.1      # constraints this close to their bound are candidates for the KKT check: wide,
                # since a barrier iterate sits at c = ρ/λ (measured at 1.3 μ*: the wall at
                # 0.011, the stability margin at 0.020, both with λ > 0); the check's least
                # squares charges a candidate for its distance (λc), so a far one buys nothing
STEP = 0.2      # the wall solve's longest step in log k (22 % per gain): each trial's maximum is
                # followed from the last one, and at 1.01 μ* (N = 500) one step of up to 0.54
                # left μ*'s branch for good (the curve fell back to J* = 0.8706); capped at 0.2,
                # the last iterate on the branch has J* = 0.4889
KKT_TOL = 1e-3  # stationarity and complementarity residuals, relative to |V| (log k)
STABLE = 1e-6   # the stability constraint's floor on −max Re λ (1/s): SLSQP (the wall solve
                # before the barrier) left constraints violated by ~1e-10, and a point on the
                # boundary itself had its slowest pole at Re λ = +1e-9 (N = 2000)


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
            "wall": c(k), "barrier": the wall solve's outcome}.  method: "newton" (interior) or
            "barrier".  evaluations: V evaluations.
        seconds: wall time.  path: (k, J) of the wall solve's start and accepted iterates.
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
    path: tuple = ()

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def gamma(self) -> float:
        return math.sqrt(self.mu)


class _Evaluator:
    """V, m and their gradients at gains k, each maximum warm-starting the next."""

    def __init__(self, game: Game, mu: float, options: NewtonOptions, start):
        self.game, self.mu = game, float(mu)
        self.G = _Game(game, mu, options)
        self.tol = 0.01 * options.tol  # the gradients of V and m are as exact as the maximum
        self.warm = start            # (δ, φ) of the last concave maximum
        self.v = None                # its top direction (the Lanczos start)
        self.cluster = None          # (m [CLUSTER] falling, [v_i]) at the last maximum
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
            ms, vs, _ = top_eigenpairs(self.game, pt.sweep, self.mu, self.v, count=CLUSTER,
                                       guess=None if self.cluster is None else self.cluster[0][0])
        except ValueError:
            return None
        self.cluster = (ms, vs)
        self.warm = (pt.delta, pt.phi)
        self.v = (sum(v[0] for v in vs), sum(v[1] for v in vs))
        return pt, float(ms[0]), vs[0]


def _kkt(grad_f, candidates, V: float) -> tuple[dict, float, float]:
    """KKT multipliers of the nearly active constraints, independently of the wall solve.

    grad_f: ∇V in log k.  candidates: (name, value c ≥ 0, gradient ∇c in log k).  V: the value.
    λ ≥ 0 minimises ‖∇V − Σλ_i∇c_i‖² + ‖(λ_i c_i)‖² (:func:`.interior.least_squares_multipliers`,
    which also measures the barrier's start): stationarity and complementarity in the same units
    (of V), so a constraint at a distance c takes up gradient only as far as it pays for it. Returns
    ({name: λ} for λ > 0, the stationarity residual ‖∇V − Σλ∇c‖∞ / |V| (the relative change of
    V that a 1 % change of any gain along the constraints can still buy, ×100), the
    complementarity max λ_i c_i / |V|).
    """
    scale = max(abs(V), 1e-300)
    if not candidates:
        return {}, float(np.max(np.abs(grad_f))) / scale, 0.0
    A = np.stack([g for _, _, g in candidates], axis=1)
    c = np.array([max(float(c), 0.0) for _, c, _ in candidates])
    lam, resid, comp = least_squares_multipliers(grad_f, A, c)
    resid, comp = resid / scale, comp / scale
    out: dict = {}
    for l, (name, _, _) in zip(lam, candidates):
        if l > 0.0:  # the cluster's members are one "concavity wall": their λ add up
            out[name] = out.get(name, 0.0) + float(l)
    return out, resid, comp


def _report(game: Game, mu: float, got, k, bounds, pole_cons, wall_at: float, names):
    """(multipliers, kkt dict, ok) at a concave maximum got = (pt, m, v) of gains k. The wall
    is one constraint per member of the top eigenvalues' cluster (m_i, v_i)."""
    pt, m, v = got
    ms, vs, _ = top_eigenpairs(game, pt.sweep, mu, v, count=CLUSTER, guess=m)
    theta, (lo, hi) = np.log(k), bounds
    V = float(pt.checks["J"])
    grad_f = np.asarray(pt.stage0.g_k) * k
    c_wall = wall_at - m / mu
    candidates = []  # nearly active constraints: (name, c ≥ 0, ∇c in log k)
    if wall_at - ms[0] / mu <= NEAR:
        for m_i, g_i in zip(ms, threshold_gradients(game, mu, pt, vs)):
            if wall_at - m_i / mu <= NEAR:
                candidates.append(("concavity wall", wall_at - m_i / mu, -g_i * k / mu))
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
                       options: NewtonOptions = NewtonOptions(), max_iterations: int = MAX_ITERATIONS,
                       watch=None) -> ConstrainedSaddle:
    """The constrained saddle point at μ (see the module docstring).

    Args:
        game: the game.  mu: the L2-gain weight (> 0).
        start: (k [n_k], δ [n_x], φ [N, n_phi]): gains whose maximiser's problem is concave at μ
            with their maximum (or a point near it), e.g. μ*'s gains and maximum.
        margin: η, the relative margin kept from the wall (0 < η < 0.1).
        options: the Newton solves' options (tolerance, gain bounds relative to the initial gains).
        max_iterations: the wall solve's Newton iterations (:func:`.interior.barrier_newton`).
        watch: (i, k_i, J_i) ↦ whether the wall solve goes on after its accepted iterate i; False
            ends it there, "not converged", without the KKT check (the curve's branch test).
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
    probe = None  # the start's concave maximum at μ (the wall solve's first point below)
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

    def done(status, reason, k, pt, m, active=(), multipliers=None, kkt=None, method="barrier"):
        return ConstrainedSaddle(status, reason, float(mu), np.asarray(k), np.asarray(pt.delta),
                                 np.asarray(pt.phi), float(pt.checks["J"]), float(m),
                                 tuple(active), multipliers or {}, kkt or {}, method, ev.count,
                                 time.perf_counter() - t0)

    pc = p.constraints  # pole goals as constraints: relative margins, ≥ 0 inside
    pole_cons = []
    for name, field, unit in (("min_decay", "decay_margin", max(pc.min_decay, 1.0)),
                              ("min_damping", "damping_margin", 1.0)):
        if getattr(pc, name) > 0.0:
            pole_cons.append((name, lambda t, f=field, u=unit:
                              getattr(pc.margins(p.loop, np.exp(t)), f) / u))
    # The loop's own stability is a constraint too: every trial gain set is refused beyond it
    # (.saddle.check_admissible), and past the wall the best gains often sit on it (a lazy
    # joint whose K_P·K_D barely exceeds m·K_I). Without it the KKT check saw no active
    # constraint there, reported "not converged", and the wall solve could not slide along it.
    pole_cons.append(("stability", lambda t: stability_margin(p, np.exp(t)) - STABLE))

    # The interior candidate: the unconstrained Newton saddle point from the start.
    # Stopped once it crawls along the wall (two blocked steps in a row): the barrier below
    # takes the wall as a constraint (at 1.01 μ* on the paper's robot five of its eight
    # iterations had steps of α ≤ 0.005).
    newton = solve_saddle(game, mu, (k_init, d_init, f_init), options, blocked=2)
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
    # The wall solve starts from the better feasible one of the start and the Newton solve's
    # last point (which stops where the wall blocked its line search).
    first = probe  # the same ascent from the same start: no second solve
    if probe is not None:
        ev.warm, ev.v = (probe[0].delta, probe[0].phi), probe[2]
    if first is None or first[1] > wall_at * mu:
        return ConstrainedSaddle("failed", f"the start has no concave maximum with the margin "
                                 f"η = {margin:g} at μ = {mu:.6g}", float(mu), k_init,
                                 np.asarray(d_init), np.asarray(f_init), math.nan, math.nan, (),
                                 {}, {}, "barrier", ev.count, time.perf_counter() - t0)
    if newton.status != "lost concavity":
        saved = ev.warm, ev.v
        ev.warm = (jnp.asarray(newton.delta), jnp.asarray(newton.phi))
        again = ev(newton.k)
        t_n = np.log(np.asarray(newton.k))
        # Newton's last point is only checked stable by the loop's own test: it may lie below the
        # stability floor or outside a pole goal, where the barrier cannot start (measured: a
        # curve point at 13 μ* came back "could not start" with 3 evaluations, and so did every
        # point after it, each starting from the last).
        if again is not None and again[1] <= wall_at * mu \
                and np.all(t_n > lo) and np.all(t_n < hi) \
                and all(margin_of(t_n) > 0.0 for _, margin_of in pole_cons) \
                and again[0].checks["J"] < first[0].checks["J"]:
            first, k_init = again, np.asarray(newton.k)
        else:
            ev.warm, ev.v = saved
    V_ref = max(abs(float(first[0].checks["J"])), 1e-12)
    cache: dict[bytes, list | None] = {}  # [V/V_ref, ∇(V/V_ref), (pt, m, v), (m_i, v_i), ∇m_i]
    base = [None]  # (θ, point) of the last accepted iterate: each trial starts from its maximum
                   # moved along the predicted response dw = −H_ww⁻¹H_wk dk (the Newton step's)

    def evaluate(theta):
        key = theta.tobytes()
        if key not in cache:
            if base[0] is not None:
                t_b, pt_b = base[0]
                d_d, d_f = riccati.direction(p.loop.n_x, game.with_delta, pt_b.sweep, pt_b.stage0,
                                             jnp.asarray(np.exp(t_b) * (theta - t_b)))
                ev.warm = (pt_b.delta + d_d, pt_b.phi + d_f)
            k = np.exp(theta)
            got = ev(k)
            cache[key] = None if got is None else [
                float(got[0].checks["J"]) / V_ref, np.asarray(got[0].stage0.g_k) * k / V_ref,
                got, ev.cluster, None]
        return cache[key]

    def value(theta):  # f = V/V_ref and c: the wall per member of the cluster, the pole goals
        r = evaluate(theta)
        if r is None:
            return None
        wall, _ = cluster_wall(r[3][0], None, mu, wall_at)
        return r[0], np.concatenate([wall, [margin_of(theta) for _, margin_of in pole_cons]])

    def derivatives(theta):  # ∇f, ∇²f (the reduced Hessian, exact), ∇c (the wall's exact)
        r = evaluate(theta)
        pt = r[2][0]
        base[0] = (theta, pt)
        k = np.exp(theta)
        H = k[:, None] * np.asarray(pt.stage0.H_k) * k[None, :] / V_ref + np.diag(r[1])
        if r[4] is None:  # ∇m_i in log k
            r[4] = threshold_gradients(game, mu, pt, r[3][1]) * k
        rows, eye, h = list(cluster_wall(r[3][0], r[4], mu, wall_at)[1]), np.eye(theta.size), 1e-6
        for _, margin_of in pole_cons:
            rows.append(np.array([(margin_of(theta + h * e) - margin_of(theta - h * e)) / (2 * h)
                                  for e in eye]))
        return r[1], H, np.stack(rows)

    theta0 = np.clip(np.log(k_init), lo, hi)
    watched = None if watch is None else (lambda i, t, f: watch(i, np.exp(t), f * V_ref))
    try:
        ip = barrier_newton(value, derivatives, theta0, lo, hi, max_iterations=max_iterations,
                            max_step=STEP, watch=watched)
    except ValueError as exc:  # the start on or beyond a constraint (a pole goal, stability)
        lam, kkt, ok = _report(game, mu, first, k_init, (lo, hi), pole_cons, wall_at, names)
        return done("converged" if ok else "not converged",
                    (f"a KKT point at the start: ‖∇V − Σλ∇c‖∞ = {kkt['stationarity']:.2g}·|V|, "
                     f"active: {', '.join(lam) or 'none'}") if ok else
                    f"the wall solve could not start ({exc}); the start's point", k_init,
                    first[0], first[1], tuple(lam), lam, kkt)
    path = tuple((np.exp(t), f * V_ref) for t, f in ip.path)
    k_best, got = np.exp(ip.theta), evaluate(ip.theta)[2]
    if ip.watched:
        return dataclasses.replace(done(
            "not converged", f"the wall solve was stopped at its iterate {ip.iterations} by the "
            f"caller's test", k_best, got[0], got[1],
            kkt={"stationarity": math.nan, "barrier": ip.reason,
                 "barrier_iterations": ip.iterations}), path=path)
    lam, kkt, ok = _report(game, mu, got, k_best, (lo, hi), pole_cons, wall_at, names)
    kkt.update(barrier=f"{ip.reason}; {ip.iterations} iterations, {ip.evaluations} trials, "
                       f"{ip.refused} refused", barrier_iterations=ip.iterations)
    why = (f"a KKT point: ‖∇V − Σλ∇c‖∞ = {kkt['stationarity']:.2g}·|V| in log k, active: "
           f"{', '.join(lam) or 'none'}") if ok else (
        f"the KKT check failed (stationarity {kkt['stationarity']:.2g}·|V|, complementarity "
        f"{kkt['complementarity']:.2g}, wall {kkt['wall']:.2g}); barrier: {ip.reason}")
    return dataclasses.replace(done("converged" if ok else "not converged", why, k_best, got[0],
                                    got[1], tuple(lam), lam, kkt), path=path)


__all__ = ["ConstrainedSaddle", "constrained_saddle"]
