"""The certified threshold μ_c(k): the least μ at which the maximiser's problem has a concave maximum.

    certified_threshold(game, k, *, start=None, mu_start=None, rtol=1e-5) -> CertifiedThreshold
    maximum_from_above(game, options, tol, k, mu) -> the maximum at one μ on that branch, or None

At fixed gains k the fault (and initial-state) player maximises J(k, w; μ) over w = (δ, φ),
with J = J_0(k, w) − ½μ wᵀMw, M = 2P0 ⊕ 2τI. For μ large the maximum w*(μ) is small and the
problem is concave; lowering μ, w*(μ) grows until the Hessian H = ∇²_w J at w*(μ) becomes
singular. That μ is μ_c(k), the smallest L2-gain weight these gains can certify. It is the
nonlinear game's own threshold: the threshold at w = 0 (:mod:`.threshold`) is only its linear
part (issue 13: the threshold-descent gains of one run reach a concave maximum 27 % below the
bisection's μ*, at a maximiser far from 0).

How. Continuation of the maximiser's branch downwards in μ. Each trial μ runs the maximiser's
Newton ascent (the O(N) Riccati step of :mod:`.riccati`) from the last maximum moved along the
branch's tangent dw/dμ = H⁻¹Mw; at the maximum reached, the point threshold m(μ) = λ_max(∇²J_0, M)
(inverse iteration on the factorised Hessian, a lower bound) gives the margin h(μ) = μ − m(μ) > 0.
Near the branch's end h vanishes like (μ − μ_c)^p, p = ½ at a fold and p = 1 where the Hessian
hardly depends on w (for a linear loop m is constant and is μ_c); secants on h and on h² predict
μ_c (:func:`_fold_secants`), and the next trial sits just above a prediction. Stop when the Hessian at the last maximum is within rtol of singular, or when a step
of rtol below it fails (a local statement: the branch followed ends there).

Gradient (envelope theorem at the fold). At (w_c, μ_c), F = ∇_w J = 0 and Hv = 0. Differentiating
F(k, w_c(k), μ_c(k)) = 0 and multiplying by vᵀ removes the unknown dw_c/dk:

    ∂μ_c/∂k = vᵀ ∂_k∇_w J_0(k, w_c) / (vᵀ M w_c),

one mixed second derivative along v (forward over forward). For a linear loop (w_c → ∞ along v)
it tends to the threshold descent's vᵀ(∂_k H_0)v / vᵀMv. Checked against central differences of
μ_c in tests/test_certified.py.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import numpy as np

from .._jax import jax, jnp
from . import riccati
from .game import Game, game_objective
from .linesearch import StepRejected
from .saddle import NewtonOptions, UnstableTrial, _args, _Game
from .threshold import threshold_at

MAX_DOUBLINGS = 12
INNER_STEPS = 30
FOLLOW_STEPS = 16  # at most this many ascents carry a maximum down from 2μ to μ


@dataclasses.dataclass(frozen=True, eq=False)
class CertifiedThreshold:
    """Outcome of :func:`certified_threshold` (NumPy arrays).

    Attributes:
        status: "converged" (the last concave μ is within rtol of the branch's predicted end),
            "not converged" (trials exhausted: mu_c is still certified, the end is not located),
            "no concave maximum" (no μ up to the last doubling reached one), "unstable" (the
            gains make the discrete loop unstable) or "inadmissible" (they violate the
            problem's pole constraints).  reason: one sentence.
        k [n_k]: the gains.  mu_c: the smallest μ at which a concave maximum was reached (a
            certified value: every pivot and the stage-0 block are negative there), or inf.
        predicted: the branch's end predicted from the last trials (not a proof).
        lower: the largest μ at which the ascent failed from a concave warm start (local), or None.
        delta [n_x], phi [N, n_phi]: the maximum at mu_c.  J: the game value there.
        point_threshold: m(mu_c), the concavity threshold at that maximum (< mu_c).
        checks: min_pivot, stage0_max_eig at mu_c (the proof's margins).
        gradient [n_k]: ∂μ_c/∂k by the envelope theorem at the fold (None unless converged).
        trials: (μ, concave, m(μ) or None) per trial.  sweeps: Riccati sweeps used.
    """

    status: str
    reason: str
    k: np.ndarray
    mu_c: float
    predicted: float
    lower: float | None
    delta: np.ndarray | None
    phi: np.ndarray | None
    J: float
    point_threshold: float
    checks: dict
    gradient: np.ndarray | None
    trials: tuple
    sweeps: int

    @property
    def converged(self) -> bool:
        return self.status == "converged"


@partial(jax.jit, static_argnums=(1,))
def _mixed_derivative(scheme, weights, x_bar0, P0, k, delta, phi, v_delta, v_phi):
    """vᵀ ∂_k ∇_w J_0(k, w) [n_k] (forward over forward: 9 directions in k)."""
    def slope(k):
        def J(e):
            return game_objective(scheme, weights, x_bar0, P0, k, delta + e * v_delta,
                                  phi + e * v_phi, 0.0)
        return jax.jvp(J, (0.0,), (1.0,))[1]
    return jax.jacfwd(slope)(k)


def _start_vector(game: Game):
    """The inverse iterations' start (v_δ, v_φ): a fixed random vector, reproducible bit for bit."""
    p = game.problem
    rng = np.random.default_rng(0)
    v_delta = jnp.asarray(rng.standard_normal(p.loop.n_x)) if game.with_delta \
        else jnp.zeros(p.loop.n_x)
    return v_delta, jnp.asarray(rng.standard_normal((p.horizon.N, p.loop.n_phi)))


def _top_direction(game: Game, sw, mu_ref: float, mu_s: float, iterations: int = 6, start=None):
    """Top generalised eigenvector of (∇²J_0, M) at the sweep's point, by M-weighted inverse
    iteration at μ_s just above the point threshold (H(μ_s) ≺ 0, nearly singular), from start
    (v_δ, v_φ) or a fixed random vector; vᵀMv = 1."""
    p = game.problem
    n_x, tau = p.loop.n_x, p.horizon.tau
    P0 = jnp.asarray(game.P0_array)
    v_delta, v_phi = _start_vector(game) if start is None else start
    fac = riccati.factor_block(n_x, sw, P0, tau, mu_ref, mu_s)  # once: each iteration a solve
    for _ in range(iterations):
        v_delta, v_phi = riccati.solve_factored(n_x, game.with_delta, sw, fac,
                                                2.0 * (P0 @ v_delta), 2.0 * tau * v_phi)
        scale = jnp.sqrt(2.0 * v_delta @ (P0 @ v_delta) + 2.0 * tau * jnp.sum(v_phi ** 2))
        v_delta, v_phi = v_delta / scale, v_phi / scale
    return v_delta, v_phi


def _point_threshold(game: Game, sw, mu: float, v=None, *, rtol: float, iterations: int = 12):
    """m = λ_max(∇²J_0, M) at a concave maximum of μ (H(μ) ≺ 0), and its eigenvector.

    Inverse iteration on (μM − ∇²J_0)⁻¹M, whose eigenvalues 1/(μ − λ_i) are positive at a concave
    point and largest for λ_max: x = −H(μ)⁻¹Mv by one O(N) solve (no stage derivatives), the
    Rayleigh quotient θ = vᵀMx / vᵀMv gives m = μ − 1/θ. The quotient rises monotonically to its
    limit, so every m returned is a lower bound of the point threshold: the stopping test
    μ − m ≤ rtol·μ that uses it errs on the safe side. Near the fold (m → μ) the eigenvalue gap
    ratio (μ − λ_1)/(μ − λ_2) → 0 and two or three solves suffice; the last direction of the
    previous maximum (v) starts it. Replaces a bisection over ~25 P-only sweeps (issue 13, item 5).

    Returns: (m, (v_δ, v_φ) with vᵀMv = 1).
    """
    p = game.problem
    n_x, tau = p.loop.n_x, p.horizon.tau
    P0 = jnp.asarray(game.P0_array)
    v_d, v_f = _start_vector(game) if v is None else v
    scale = math.sqrt(_m_product(game, v_d, v_f, v_d, v_f))
    v_d, v_f = v_d / scale, v_f / scale
    m_last = -math.inf
    fac = riccati.factor_block(n_x, sw, P0, tau, mu, mu)  # once: each iteration a solve
    for _ in range(iterations):
        x_d, x_f = riccati.solve_factored(n_x, game.with_delta, sw, fac, 2.0 * (P0 @ v_d),
                                          2.0 * tau * v_f)
        theta = _m_product(game, v_d, v_f, x_d, x_f)
        if not theta > 0.0:  # H(μ) is not negative definite here: not a concave point
            raise ValueError(f"the Hessian at μ = {mu:.6g} is not negative definite")
        m = mu - 1.0 / theta
        scale = math.sqrt(_m_product(game, x_d, x_f, x_d, x_f))
        v_d, v_f = x_d / scale, x_f / scale
        if m - m_last <= 0.01 * rtol * mu:
            break
        m_last = m
    return m, (v_d, v_f)


def _fold_gradient(game: Game, k, pt, mu: float, v) -> np.ndarray:
    """vᵀ ∂_k∇_w J_0 / vᵀMw at a maximum pt of μ, v its top direction from :func:`_point_threshold`."""
    p = game.problem
    # Polished at μ itself: H(μ) ≺ 0 is proven there, while m (a lower bound of the point
    # threshold) may sit below the true one, so a shift between them could be indefinite.
    v_d, v_f = _top_direction(game, pt.sweep, mu, mu, iterations=3, start=v)
    num = np.asarray(_mixed_derivative(p.scheme, p.weights, jnp.asarray(p.x0),
                                       jnp.asarray(game.P0_array), k, pt.delta, pt.phi, v_d, v_f))
    return num / _m_product(game, v_d, v_f, pt.delta, pt.phi)


def _m_product(game: Game, a_delta, a_phi, b_delta, b_phi) -> float:
    """aᵀMb with M = 2P0 ⊕ 2τI."""
    return float(_m_form(jnp.asarray(game.P0_array), game.problem.horizon.tau, a_delta, a_phi,
                         b_delta, b_phi))


@jax.jit
def _m_form(P0, tau, a_delta, a_phi, b_delta, b_phi):
    # One compiled call: the inverse iterations ask for thousands of these, and op-by-op
    # dispatch cost more than the arithmetic.
    return 2.0 * a_delta @ (P0 @ b_delta) + 2.0 * tau * jnp.sum(a_phi * b_phi)


def _fold_secants(concave) -> tuple[float | None, float | None]:
    """The branch's end μ_c predicted from the last two concave trials (μ, m), h = μ − m.

    Near its end h behaves like (μ − μ_c)^p: p = ½ at a fold (h² linear in μ), p = 1 where the
    Hessian hardly depends on the maximum (h linear, the maximum growing like 1/h). The secant on
    h is exact for p = 1 and falls below μ_c for p < 1; the secant on h² is exact for p = ½ and
    lies above μ_c for p > ½ (h² convex). Returns (linear, squared), None where h did not fall.
    """
    if len(concave) < 2:
        return None, None
    (mu0, m0), (mu1, m1) = concave[-2], concave[-1]
    h0, h1 = mu0 - m0, mu1 - m1
    if not h0 > h1 > 0:
        return None, None
    return (mu1 - h1 * (mu0 - mu1) / (h0 - h1),
            mu1 - h1 ** 2 * (mu0 - mu1) / (h0 ** 2 - h1 ** 2))


def certified_threshold(game: Game, k, *, start=None, mu_start: float | None = None,
                        rtol: float = 1e-5, max_trials: int = 40,
                        options: NewtonOptions = NewtonOptions(tol=1e-6)) -> CertifiedThreshold:
    """μ_c(k), the least μ with a concave maximum of the maximiser's problem at gains k.

    Args:
        game: the game.  k: [n_k] gains (> 0).
        start: (δ [n_x], φ [N, n_phi]) where the first ascent starts (default 0); with mu_start,
            a maximum of a nearby k warm-starts the next (:func:`minimise_certified_threshold`).
        mu_start: the first trial μ (default twice the threshold at w = 0).
        rtol: relative accuracy of μ_c against the branch's predicted end.
        max_trials: trials after the first concave one.  options: the ascent's tolerance.
    Returns:
        :class:`CertifiedThreshold`.
    """
    p = game.problem
    n_x, tau = p.loop.n_x, p.horizon.tau
    k = jnp.asarray(np.asarray(k, dtype=np.float64))
    if k.shape != (p.loop.n_k,) or not bool(jnp.all(jnp.isfinite(k))):
        raise ValueError(f"k must be a finite array of shape ({p.loop.n_k},), got {np.asarray(k)!r}")
    _, d0, f0 = game.zero_point(k)
    if start is not None:
        d0, f0 = (jnp.asarray(a, dtype=jnp.float64) for a in start)
    G0 = _Game(game, 1.0, options)
    empty = dict(k=np.asarray(k), predicted=math.inf, lower=None, delta=None, phi=None,
                 J=math.nan, point_threshold=math.nan, checks={}, gradient=None)
    try:
        G0.admissible(k)
    except StepRejected as exc:  # unstable, or outside the pole constraints
        status = "unstable" if isinstance(exc, UnstableTrial) else "inadmissible"
        return CertifiedThreshold(status, str(exc), mu_c=math.inf, trials=(), sweeps=0, **empty)
    sweeps = 0
    if mu_start is None:
        sw0 = riccati.sweep(*_args(game), k, jnp.zeros(n_x), jnp.zeros_like(f0), jnp.asarray(1.0))
        sweeps += 1
        mu_start = 2.0 * threshold_at(game, sw0, 1.0, rtol=1e-3)
    trials: list[tuple[float, bool, float | None]] = []

    def ascend(mu, delta, phi):
        nonlocal sweeps
        pt = _Game(game, mu, options).inner(k, delta, phi, options.tol, INNER_STEPS)
        sweeps += pt.sweeps
        return pt

    mu, pt = float(mu_start), None
    for _ in range(MAX_DOUBLINGS):
        pt = ascend(mu, d0, f0)
        if pt.failure is None:
            break
        trials.append((mu, False, None))
        mu *= 2.0
    else:
        return CertifiedThreshold("no concave maximum", f"no μ up to {mu / 2:.4g} reached a concave "
                                  f"maximum at these gains: {pt.failure}", mu_c=math.inf,
                                  trials=tuple(trials), sweeps=sweeps, **empty)
    lo, failed = None, []  # failed: trials below the current maximum that failed since it
    concave: list[tuple[float, float]] = []
    points: list = []  # the last two maxima and directions (the gradient's extrapolation)
    hi_pt, hi_mu, v = pt, mu, None
    status, reason = "not converged", f"{max_trials} trials did not locate the branch's end"
    for _ in range(max_trials + 1):
        if not concave or concave[-1][0] != hi_mu:  # a new maximum (not a return after a failure)
            m, v = _point_threshold(game, hi_pt.sweep, hi_mu, v, rtol=rtol)
            trials.append((hi_mu, True, m))
            concave.append((hi_mu, m))
            points = (points + [(hi_pt, v)])[-2:]
        if hi_mu - m <= rtol * hi_mu:
            status, reason = "converged", (f"μ_c = {hi_mu:.8g}: a concave maximum whose threshold "
                                           f"{m:.8g} is within {rtol:g} of μ_c (a singular Hessian "
                                           "ends the branch there)")
            break
        # The next trial: the secant on h first (exact where the Hessian hardly depends on the
        # maximum), the secant on h² after it failed (exact at a fold, above μ_c otherwise), then
        # the midpoint between the highest failure and the maximum. m itself lies below μ_c (it
        # rises as μ falls), so it is only the floor; from the first maximum, halfway to m.
        floor = max([m, *failed])
        guesses = [g for g in _fold_secants(concave) if g is not None and g > floor]
        if not concave[1:]:
            guesses = [] if failed else [m + 0.5 * (hi_mu - m)]
        mu_t = min(guesses) * (1.0 + 0.5 * rtol) if guesses else 0.5 * (floor + hi_mu)
        mu_t = min(max(mu_t, 0.5 * hi_mu), hi_mu * (1.0 - 0.5 * rtol))
        # The tangent dw/dμ = H⁻¹Mw: solve_block returns x = −H⁻¹b for b = Mw, so w(μ_t) ≈ w + (μ − μ_t)x.
        d, f = hi_pt.delta, hi_pt.phi
        x_d, x_f = riccati.solve_block(n_x, game.with_delta, hi_pt.sweep, jnp.asarray(game.P0_array),
                                       tau, hi_mu, hi_mu, 2.0 * (jnp.asarray(game.P0_array) @ d),
                                       2.0 * tau * f)
        step = hi_mu - mu_t
        new = ascend(mu_t, d + step * x_d, f + step * x_f)
        if new.failure is not None:
            new = ascend(mu_t, d, f)
        if new.failure is None:
            hi_pt, hi_mu, failed = new, mu_t, []
            continue
        # A failure bounds the branch only as seen from this start: retry closer, and stop once
        # even a step of rtol fails.
        trials.append((mu_t, False, None))
        lo = mu_t
        failed.append(mu_t)
        if hi_mu - mu_t <= rtol * hi_mu:
            status, reason = "converged", (f"μ_c = {hi_mu:.8g}: a concave maximum; the ascent from "
                                           f"it failed at {lo:.8g}, {(hi_mu - lo) / hi_mu:.2g} "
                                           "below (local)")
            break
    m = concave[-1][1]
    fold = _fold_secants(concave)[1]
    est = m if fold is None else max(fold, m)
    gradient = None
    if status == "converged":
        # The fold formula at the last two maxima, extrapolated linearly in h = μ − m to h = 0:
        # near a fold the maximum moves like h, so one formula alone is off by O(h).
        grads = [_fold_gradient(game, k, pt, mu_i, v_i)
                 for (pt, v_i), (mu_i, _) in zip(points, concave[-len(points):])]
        gradient = grads[-1]
        if len(grads) == 2:
            h0, h1 = (mu_i - m_i for mu_i, m_i in concave[-2:])
            if h0 > h1 >= 0:
                gradient = grads[1] - h1 * (grads[0] - grads[1]) / (h0 - h1)
    c = hi_pt.checks
    return CertifiedThreshold(
        status, reason, np.asarray(k), hi_mu, est, lo, np.asarray(hi_pt.delta),
        np.asarray(hi_pt.phi), float(c["J"]), m,
        {"min_pivot": c["min_pivot"], "stage0_max_eig": c["stage0_max_eig"],
         "worst_pivot_stage": c["worst_pivot_stage"]},
        gradient, tuple(trials), sweeps)


def maximum_from_above(game: Game, options: NewtonOptions, tol: float, k, mu: float):
    """The maximum at gains k and μ reached from above, as μ_c's continuation does, or None.

    Returns the inner ascent's point (``delta``, ``phi``, ``checks``) at μ: the maximum on the
    branch that μ_c(k) and μ* are defined on.

    The ascent from w = 0 at μ_hi = 2μ (4μ, 8μ, 16μ where that fails), then μ stepped down to
    μ geometrically, each ascent from the last maximum: a step takes a fraction t of the
    remaining log-distance, t doubling after a success and quartered after a failure (given up
    below 1/64 or after FOLLOW_STEPS ascents).
    """
    k = jnp.asarray(k)
    _, d, f = game.zero_point(k)
    for j in range(1, 5):
        at = mu * 2.0 ** j
        pt = _Game(game, at, options).inner(k, d, f, tol, INNER_STEPS)
        if pt.failure is None:
            break
    else:
        return None
    d, f, t = pt.delta, pt.phi, 0.5
    for _ in range(FOLLOW_STEPS):
        mu_j = mu if t >= 1.0 else at * (mu / at) ** t
        pt = _Game(game, mu_j, options).inner(k, d, f, tol, INNER_STEPS)
        if pt.failure is None:
            if mu_j == mu:
                return pt
            d, f, at, t = pt.delta, pt.phi, mu_j, min(2.0 * t, 1.0)
        else:
            t *= 0.25
            if t < 1.0 / 64.0:
                return None
    return None
