"""The paper's Proposition 1 (Section 4, eqs. 19–23), evaluated as printed — flaws included.

    check_proposition1(problem, mu=None, *, k=None, trajectory=None, constants=None)
        -> Proposition1Report

For diagonal gains K_P, K_D, K_I (λ_min/λ_max are the extreme diagonal entries), F_v [n, s_v]
(σ_max its largest singular value), a1, c1, d1 of Properties 2–3 and some α > 0, the paper asks

    (19)  α λmin(K_D) − λmax(K_I)/α − α² a1 > 0
    (20)  α a1 + (c1 + d1‖q‖)‖q̂‖ − λmax(K_D) − μ ≤ 0
    (21)  α λmin(K_I) − α μ ≤ 0                      ⇔ μ ≥ λmin(K_I)
    (22)  1 − λmax(K_D) σmax(F_v) ≤ 0
    (23)  α − α λmax(K_D) σmax(F_v) ≤ 0              = α·(22): the same condition for α > 0.

(20) depends on the motion; we take its worst case along the φ = 0 trajectory of the discrete
loop, W = max_i (c1 + d1‖q_i‖)‖q̂_i‖ (the value at t = 0 is reported too).

α search. Times α > 0, (19) is p(α) = −a1 α³ + λmin(K_D) α² − λmax(K_I) > 0. p(0) < 0, p rises on
(0, α_m) and falls after, α_m = 2 λmin(K_D)/(3 a1), and p < 0 beyond λmin(K_D)/a1; so (19) holds on
one open interval (α1, α2) iff p(α_m) = 4 λmin(K_D)³/(27 a1²) − λmax(K_I) > 0, and its ends are
found by bracketed root search (Brent) on (0, α_m] and [α_m, λmin(K_D)/a1]. Of the μ-bounds only
(20)'s grows with α (by α a1); (21)–(23) do not move with α. So the widest μ-range is at the left
end: we take α = α1 + 10⁻⁶(α2 − α1) (α1 itself fails the strict (19)). Then

    μ ≥ μ_lo = max(α a1 + W − λmax(K_D), λmin(K_I))     (> 0 since K_I ≻ 0)

when (19) and (22) can hold, and μ_lo = None otherwise. The conditions are the paper's; the
flaws listed in ``notes`` (and in docs/proposition1.md) are why they are used only to initialise.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.optimize

from ..robots.properties import ModelConstants, model_constants

_INTERIOR = 1e-6  # chosen α sits this fraction of the (19)-interval inside its left end

NOTES = (
    "These are the paper's conditions (Proposition 1, eqs. 19-23), evaluated as printed.",
    "They are sufficient, not necessary, and conservative (norm bounds via a1, c1, d1).",
    "They are local: (20) depends on ||q|| and ||q_hat||; it is evaluated here along the "
    "fault-free (phi = 0) trajectory only, so it says nothing about motions the faults cause.",
    "K_P is missing from the error equation (26) (the paper cancels K_P(q_hat + F_p phi_p) with "
    "q_hat = -F_p(phi_p - phi_p*), a steady-state identity), so K_P drops out of every condition.",
    "(22) and (23) are the same condition: (23) is alpha times (22) and alpha > 0.",
    "(38) is not the dissipation inequality of objective (17): (18) with z = (q_hat, u), w = phi "
    "would read dV/dt <= mu||phi||^2 - ||q_hat||^2 - ||u||^2; (38) puts mu on the state "
    "||alpha q_hat + q_dot||^2 and drops u and phi_p: mu_lo does not bound the L2 gain of (17).",
    "Section 5.1 asks the initial bisection bounds mu_l0, mu_u0 to satisfy (19), but (19) contains "
    "no mu; (20)-(21) give only a lower end (every mu >= mu_lo passes), never an upper end.",
    "The conditions do not make the Hessians of (49) definite: they ignore K_P, the horizon and "
    "the weights, and -Hess_phi J > 0 already needs mu > sigma_max([K_P F_p, K_D F_v])^2 "
    "from the last stage's feed-through alone (here {feedthrough:.6g}).",
)


@dataclasses.dataclass(frozen=True)
class Condition:
    """One printed condition at the chosen α: ``lhs`` as printed, ``margin`` > 0 means slack.

    For (19) margin = lhs (strict, > 0 required); for (20)–(23) margin = −lhs (≤ 0 required).
    ``mu`` is the μ it was evaluated at (None for the μ-free (19), (22), (23)).
    """

    label: str
    statement: str
    lhs: float
    holds: bool
    margin: float
    mu: float | None = None


@dataclasses.dataclass(frozen=True)
class Proposition1Report:
    """Proposition 1 (eqs. 19–23) for one gain set, as printed in the paper.

    Attributes:
        conditions: (19), (20), (21), (22), (23) at ``alpha``; (20), (21) at ``mu_evaluated``.
        mu: the μ passed (None if none).  mu_evaluated: ``mu`` or, if None, the smallest μ that
            satisfies (20)–(21) at ``alpha``.
        alpha_interval: open interval (α1, α2) where (19) holds, None if empty.
        alpha: the chosen α (inside the interval), or, if empty, the α maximising (19)'s lhs.
        mu_lo: lower end of the implied μ-range (μ ≥ mu_lo), None if (19) or (22) cannot hold.
        reason: plain-English outcome.
        trajectory_term: W = max_t (c1 + d1‖q‖)‖q̂‖ along the φ = 0 motion; t_of_max: its time (s).
        trajectory_term_t0: the same at t = 0.  bound20_t0: μ-bound of (20) with the t = 0 value.
        lam_min_KD, lam_max_KD, lam_min_KI, lam_max_KI, sigma_max_Fv: the spectral quantities.
        constants: the model constants used (a1, c1, d1).  notes: caveats (see module docstring).
    """

    conditions: tuple[Condition, ...]
    mu: float | None
    mu_evaluated: float
    alpha_interval: tuple[float, float] | None
    alpha: float
    mu_lo: float | None
    reason: str
    trajectory_term: float
    t_of_max: float
    trajectory_term_t0: float
    bound20_t0: float
    lam_min_KD: float
    lam_max_KD: float
    lam_min_KI: float
    lam_max_KI: float
    sigma_max_Fv: float
    constants: ModelConstants
    notes: tuple[str, ...]

    def condition(self, label: str) -> Condition:
        """The condition labelled e.g. "(20)"."""
        for c in self.conditions:
            if c.label == label:
                return c
        raise KeyError(f"no condition {label!r}; have {[c.label for c in self.conditions]}")

    @property
    def holds(self) -> bool:
        """All five conditions hold at ``alpha`` and ``mu_evaluated``."""
        return all(c.holds for c in self.conditions)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready dictionary (floats, lists, None)."""
        out = dataclasses.asdict(self)
        out["alpha_interval"] = None if self.alpha_interval is None else list(self.alpha_interval)
        out["notes"] = list(self.notes)
        out["holds"] = self.holds
        out["constants"]["region"] = [list(p) for p in self.constants.region]
        out["source"] = "Milic, Kasac & Lukas (2023), Proposition 1, eqs. (19)-(23), as printed"
        return out

    def summary(self) -> str:
        """A few lines for a terminal or a report."""
        iv = ("none" if self.alpha_interval is None
              else f"({self.alpha_interval[0]:.6g}, {self.alpha_interval[1]:.6g})")
        mu_lo = "none" if self.mu_lo is None else f"{self.mu_lo:.6g}"
        flags = ", ".join(f"{c.label} {'holds' if c.holds else 'FAILS'}" for c in self.conditions)
        return (f"Paper's Proposition 1 (eqs. 19-23, sufficient, local): {self.reason}\n"
                f"  (19) holds for alpha in {iv}; alpha = {self.alpha:.6g}; mu >= mu_lo = {mu_lo}\n"
                f"  max_t (c1 + d1|q|)|q_hat| = {self.trajectory_term:.6g} at t = "
                f"{self.t_of_max:.4g} s (t = 0: {self.trajectory_term_t0:.6g})\n"
                f"  at mu = {self.mu_evaluated:.6g}: {flags}")


# ---------------------------------------------------------------------------- validation

def _check_mu(mu) -> float | None:
    if mu is None:
        return None
    if isinstance(mu, bool) or not isinstance(mu, (int, float, np.floating, np.integer)):
        raise TypeError(f"mu must be a positive number, got {mu!r}")
    if not (math.isfinite(mu) and mu > 0):
        raise ValueError(f"mu must be finite and > 0, got {mu!r}")
    return float(mu)


def _check_k(k, n: int) -> np.ndarray:
    arr = np.asarray(k, dtype=np.float64)
    if arr.shape != (3 * n,):
        raise ValueError(f"k must have shape ({3 * n},) = [K_P; K_D; K_I] diagonals, "
                         f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ValueError(f"k must be finite and positive, got {arr.tolist()}")
    return arr


def _check_trajectory(trajectory, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q, q_hat = np.asarray(trajectory.q), np.asarray(trajectory.q_hat)
    if q.ndim != 2 or q.shape[1] != n or q_hat.shape != q.shape:
        raise ValueError(f"trajectory must have q, q_hat of shape [N+1, {n}], got "
                         f"{q.shape} and {q_hat.shape}")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(q_hat))):
        raise ValueError("trajectory is not finite (the phi = 0 loop diverged for these gains); "
                         "pass a finite trajectory or stabilising gains k")
    return np.asarray(getattr(trajectory, "t", np.arange(len(q), dtype=float))), q, q_hat


def _check_constants(constants) -> ModelConstants:
    if not isinstance(constants, ModelConstants):
        raise TypeError(f"constants must be a ModelConstants, got {type(constants).__name__}")
    if not (constants.a1 > 0 and constants.c1 >= 0 and constants.d1 >= 0):
        raise ValueError(f"constants need a1 > 0, c1 >= 0, d1 >= 0, got a1 = {constants.a1!r}, "
                         f"c1 = {constants.c1!r}, d1 = {constants.d1!r}")
    return constants


# ---------------------------------------------------------------------------- the α search

def alpha_interval_19(a1: float, lam_min_KD: float,
                      lam_max_KI: float) -> tuple[float, float] | None:
    """Open interval (α1, α2) of α > 0 on which (19) holds, or None (see module docstring)."""
    p = lambda a: -a1 * a**3 + lam_min_KD * a**2 - lam_max_KI  # noqa: E731  (19) × α
    a_m = 2.0 * lam_min_KD / (3.0 * a1)
    if not p(a_m) > 0.0:
        return None
    a_hi = lam_min_KD / a1  # p(a_hi) = −λmax(K_I) < 0
    opts = dict(xtol=1e-15 * a_hi, rtol=4 * np.finfo(float).eps, maxiter=500)
    return (float(scipy.optimize.brentq(p, 0.0, a_m, **opts)),
            float(scipy.optimize.brentq(p, a_m, a_hi, **opts)))


def _alpha_best_effort(a1: float, lam_min_KD: float, lam_max_KI: float) -> float:
    """α > 0 maximising (19)'s lhs: the positive root of 2a1α³ − λmin(K_D)α² − λmax(K_I)."""
    roots = np.roots([2.0 * a1, -lam_min_KD, 0.0, -lam_max_KI])
    real = roots[(np.abs(roots.imag) <= 1e-9 * np.abs(roots)) & (roots.real > 0)].real
    return float(real.max())


# ---------------------------------------------------------------------------- the check

def check_proposition1(problem, mu: float | None = None, *, k=None, trajectory=None,
                       constants: ModelConstants | None = None) -> Proposition1Report:
    """Evaluate the paper's Proposition 1, eqs. (19)–(23), for gains k of ``problem``.

    Args:
        problem: a :class:`~minmaxpid.problem.Problem` (robot, task, F_v, gains, horizon).
        mu: μ > 0 at which to evaluate (20), (21); default: the smallest μ they allow.
        k: gains [3n] = [K_P; K_D; K_I] diagonals (default: ``problem.k0``).
        trajectory: a Trajectory (``q``, ``q_hat`` [N+1, n]) for (20); default:
            ``problem.simulate(k)`` with φ = 0.
        constants: ModelConstants (default: ``model_constants(problem.robot)``, about 1 s).
    Returns:
        :class:`Proposition1Report`.
    Raises:
        ValueError/TypeError: bad mu, k, trajectory or constants (the message names it).
    """
    n = problem.n
    mu = _check_mu(mu)
    k = problem.k0 if k is None else _check_k(k, n)
    c = model_constants(problem.robot) if constants is None else _check_constants(constants)
    traj = problem.simulate(k) if trajectory is None else trajectory
    t, q, q_hat = _check_trajectory(traj, n)

    K_P, K_D, K_I = k[:n], k[n:2 * n], k[2 * n:]
    lmin_D, lmax_D, lmin_I, lmax_I = K_D.min(), K_D.max(), K_I.min(), K_I.max()
    F_v = np.asarray(problem.faults.F_v)
    s_Fv = float(np.linalg.norm(F_v, 2)) if F_v.size else 0.0  # no velocity channel: σ = 0

    # The motion-dependent term of (20), worst case along the trajectory and at t = 0.
    w = (c.c1 + c.d1 * np.linalg.norm(q, axis=1)) * np.linalg.norm(q_hat, axis=1)
    i_max = int(np.argmax(w))

    interval = alpha_interval_19(c.a1, lmin_D, lmax_I)
    if interval is None:
        alpha = _alpha_best_effort(c.a1, lmin_D, lmax_I)
    else:
        alpha = interval[0] + _INTERIOR * (interval[1] - interval[0])
    bound20 = alpha * c.a1 + float(w[i_max]) - lmax_D  # (20) ⇔ μ ≥ bound20
    mu_needed = max(bound20, lmin_I)                   # (21) ⇔ μ ≥ λmin(K_I) > 0
    mu_eval = mu_needed if mu is None else mu

    lhs = {
        "(19)": alpha * lmin_D - lmax_I / alpha - alpha**2 * c.a1,
        "(20)": bound20 - mu_eval,
        "(21)": alpha * lmin_I - alpha * mu_eval,
        "(22)": 1.0 - lmax_D * s_Fv,
        "(23)": alpha - alpha * lmax_D * s_Fv,
    }
    statements = {
        "(19)": "alpha lmin(K_D) - lmax(K_I)/alpha - alpha^2 a1 > 0",
        "(20)": "alpha a1 + max_t (c1 + d1|q|)|q_hat| - lmax(K_D) - mu <= 0",
        "(21)": "alpha lmin(K_I) - alpha mu <= 0",
        "(22)": "1 - lmax(K_D) smax(F_v) <= 0",
        "(23)": "alpha - alpha lmax(K_D) smax(F_v) <= 0  (= alpha * (22))",
    }
    conditions = []
    for label, value in lhs.items():
        margin = value if label == "(19)" else -value
        holds = bool(margin > 0.0) if label == "(19)" else bool(margin >= 0.0)
        conditions.append(Condition(label, statements[label], float(value), holds,
                                    float(margin) + 0.0,  # + 0.0 turns −0.0 into 0.0
                                    float(mu_eval) if label in ("(20)", "(21)") else None))

    if interval is None:
        mu_lo, reason = None, (f"no alpha > 0 satisfies (19): 4 lmin(K_D)^3/(27 a1^2) = "
                               f"{4 * lmin_D**3 / (27 * c.a1**2):.6g} <= lmax(K_I) = {lmax_I:.6g}")
    elif lhs["(22)"] > 0.0:
        mu_lo, reason = None, f"(22)/(23) fail: lmax(K_D) smax(F_v) = {lmax_D * s_Fv:.6g} < 1"
    else:
        mu_lo = float(mu_needed)
        which = "(20)" if bound20 >= lmin_I else "(21)"
        reason = f"(19), (22), (23) hold; (20)-(21) need mu >= {mu_lo:.6g} (set by {which})"

    D = np.hstack([np.diag(K_P) @ np.asarray(problem.faults.F_p), np.diag(K_D) @ F_v])
    feedthrough = float(np.linalg.norm(D, 2)) ** 2 if D.size else 0.0
    notes = NOTES[:-1] + (NOTES[-1].format(feedthrough=feedthrough),)
    if problem.loop.filtered:
        notes += (f"The paper's Proposition 1 is about the unfiltered PID; this problem's PID reads "
                  f"filtered measurements (T_f = {problem.filter_time:g} s), so (19)-(23) describe "
                  f"the loop without its filter and the feed-through above is not this loop's "
                  f"(it has none).",)

    w0 = (c.c1 + c.d1 * float(np.linalg.norm(q[0]))) * float(np.linalg.norm(q_hat[0]))
    return Proposition1Report(
        conditions=tuple(conditions), mu=mu, mu_evaluated=float(mu_eval),
        alpha_interval=interval, alpha=float(alpha), mu_lo=mu_lo, reason=reason,
        trajectory_term=float(w[i_max]), t_of_max=float(t[i_max]), trajectory_term_t0=w0,
        bound20_t0=float(alpha * c.a1 + w0 - lmax_D), lam_min_KD=float(lmin_D),
        lam_max_KD=float(lmax_D), lam_min_KI=float(lmin_I), lam_max_KI=float(lmax_I),
        sigma_max_Fv=s_Fv, constants=c, notes=notes)
