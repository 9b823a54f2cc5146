"""Which gains the synthesis reports: a μ the user names, or the best bound for a fault energy budget.

    select_mu(game, mu, mu_star, start, curve, options) -> Selection
    select_energy(game, E, curve, options) -> Selection

Without either, the tuned gains are the bisection's saddle point (:func:`.pipeline.synthesize`).

**A named μ** ([synthesis] mu or gamma = √μ; ``tune --mu/--gamma``): the constrained saddle
point at that μ (:mod:`.constrained`): the best gains whose fault player's problem is concave at
its maximum, on the concavity wall if need be. A μ at or below μ* has no start known to be
concave (μ* is the smallest μ_c found, a local statement), so it ends "infeasible mu".

**A fault energy budget E** ([synthesis] fault_energy; ``tune --fault-energy``), in the units of
the game's penalty, e(φ, δ) = τ Σ_i ‖φ_i‖² + δᵀP0δ. For every fault with e ≤ E,

    J(k, φ, δ) = J(k, φ, δ; μ) + μ·e ≤ J*(μ) + μE,

a bound on the worst-case cost for each μ of the curve (local: J*(μ) is the value at the
maximum the solver reached, a concave one). The rule picks the μ with the smallest bound: the
best curve point, then a bounded Brent search in log μ between its neighbours
(``scipy.optimize.minimize_scalar``, at most :data:`REFINE` more constrained saddle points, each
warm-started from the nearest point). The points it adds join the curve. At the optimum of a
smooth stretch the worst fault's energy equals E (d(J* + μE)/dμ = E − e* off the wall).
"""

from __future__ import annotations

import bisect
import dataclasses
import math

import scipy.optimize

from .._jax import jnp
from .constrained import ConstrainedSaddle
from .curve import Curve, CurvePoint, curve_point
from .game import Game
from .saddle import LM_FLOOR, NewtonOptions, Saddle, _Game

REFINE = 6          # constrained saddle points the Brent search may add
XATOL = 0.005       # its tolerance in log μ (0.5 % of μ)


@dataclasses.dataclass(frozen=True, eq=False)
class Selection:
    """How the tuned gains were chosen (a named μ or an energy budget).

    Attributes:
        rule: "mu" (named) or "fault_energy".  status: "converged", "not converged" (the KKT
            check failed) or "infeasible mu" (μ ≤ μ*, or no concave maximum from the start).
        reason: one sentence.  mu: the chosen μ (None when infeasible).  energy: E (or None).
        bound: J* + μE at the chosen point (or None).  point: the :class:`CurvePoint` chosen
            (None when infeasible).  candidates: (μ, J*, e*, bound) of every point compared,
            μ rising (energy rule only).  saddle: the point as a :class:`Saddle` for the
            responses, the validation and the reports (None when infeasible).
    """

    rule: str
    status: str
    reason: str
    mu: float | None
    energy: float | None
    bound: float | None
    point: CurvePoint | None
    candidates: tuple = ()
    saddle: Saddle | None = None

    def to_json(self, n: int) -> dict:
        pt = None if self.point is None else self.point.to_json()
        if pt is not None:
            k = pt.pop("gains")
            pt["gains"] = {"K_P": k[:n], "K_D": k[n:2 * n], "K_I": k[2 * n:]}
        return {"rule": self.rule, "status": self.status, "reason": self.reason, "mu": self.mu,
                "gamma": None if self.mu is None else math.sqrt(self.mu),
                "fault_energy": self.energy, "bound": self.bound, "point": pt,
                "candidates": [{"mu": m, "J": J, "worst_fault_energy": e, "bound": b}
                               for m, J, e, b in self.candidates],
                "note": "the bound J* + mu*E holds for every fault of energy tau*sum|phi|^2 + "
                        "delta'P0 delta <= E at the maximum the solver reached (local)"}


def as_saddle(game: Game, cs: ConstrainedSaddle, options: NewtonOptions) -> Saddle:
    """A constrained saddle point as a :class:`Saddle` record, its checks measured afresh.

    On the concavity wall the gains' gradient ∇_k J is not zero (it is balanced by the wall's
    multiplier): stationarity is the KKT residual (``kkt_stationarity``, relative to |J*|, log
    k), and ``grad_inf`` is the fault player's gradient alone; the reduced Hessian in k is no
    second-order test there (``min_eig_reduced_hessian`` None: does not apply).
    """
    G = _Game(game, cs.mu, options)
    _, _, c = G.evaluate(jnp.asarray(cs.k), jnp.asarray(cs.delta), jnp.asarray(cs.phi))
    names = [f"K_{x}{j + 1}" for x in ("P", "D", "I") for j in range(game.problem.n)]
    at_bounds = [j for j, name in enumerate(names)
                 if f"{name} floor" in cs.active or f"{name} ceiling" in cs.active]
    wall = "concavity wall" in cs.active
    checks = {key: c[key] for key in ("grad_inf", "grad_inf_k", "grad_inf_delta", "grad_inf_phi",
                                      "min_pivot", "stage0_max_eig", "min_eig_reduced_hessian",
                                      "max_abs_eig_reduced_hessian")}
    if cs.active:  # constrained: the gains' block is balanced by multipliers (KKT)
        checks["grad_inf"] = max(c["grad_inf_delta"], c["grad_inf_phi"])
    if wall:
        checks["min_eig_reduced_hessian"] = checks["max_abs_eig_reduced_hessian"] = None
    checks.update(active_bounds=at_bounds, gain_bounds=[options.gain_floor, options.gain_ceiling],
                  lm_floor=LM_FLOOR, kkt_stationarity=cs.kkt.get("stationarity"),
                  kkt_complementarity=cs.kkt.get("complementarity"),
                  active_constraints=list(cs.active), multipliers=dict(cs.multipliers),
                  point_threshold=cs.point_threshold)
    return Saddle(cs.status, cs.reason, cs.mu, cs.k, cs.delta, cs.phi, float(c["J"]), checks, (),
                  cs.seconds)


def _infeasible(rule: str, reason: str, energy=None) -> Selection:
    return Selection(rule, "infeasible mu", reason, None, energy, None, None)


def _chosen(game, rule, pt: CurvePoint, options, reason, energy=None, bound=None, candidates=()):
    status = "converged" if pt.status == "converged" else (
        "infeasible mu" if pt.status == "failed" else "not converged")
    saddle = None if pt.status == "failed" else as_saddle(game, pt.saddle, options)
    return Selection(rule, status, f"{reason}: {pt.saddle.reason}", None if saddle is None
                     else pt.mu, energy, bound, None if saddle is None else pt, tuple(candidates),
                     saddle)


def select_mu(game: Game, mu: float, mu_star: float | None, start, curve: Curve | None,
              options: NewtonOptions) -> Selection:
    """The constrained saddle point at a named μ: the curve's point at μ when the curve holds
    it, else one solve from ``start`` (μ*'s gains and maximum)."""
    if mu_star is None or start is None:
        return _infeasible("mu", "μ* was not found, so no gains are known to make the fault "
                                 "player's problem concave near the named μ")
    if not mu > mu_star:
        return _infeasible("mu", f"the named μ = {mu:.6g} is not above μ* = {mu_star:.6g}, the "
                                 "smallest certifiable μ found (a local search over the gains): "
                                 "no gains are known to make the fault player's problem concave "
                                 "there")
    pt = next((p for p in (curve.points if curve is not None else ()) if p.mu == mu), None)
    if pt is None:
        pt = curve_point(game, mu, start, options)
    return _chosen(game, "mu", pt, options, f"the constrained saddle point at the named μ = "
                                            f"{mu:.6g} (γ = {math.sqrt(mu):.6g})")


def select_energy(game: Game, E: float, curve: Curve, options: NewtonOptions,
                  progress=None) -> tuple[Selection, Curve]:
    """The point of the smallest guaranteed bound J* + μE, and the curve with the points the
    search added (see the module docstring)."""
    points = [p for p in curve.points if p.status == "converged"]
    if not points:
        return _infeasible("fault_energy", "no point of the curve converged", E), curve
    bound = lambda p: p.J + p.mu * E
    added: list[CurvePoint] = []
    i = min(range(len(points)), key=lambda j: bound(points[j]))
    lo, hi = points[max(i - 1, 0)], points[min(i + 1, len(points) - 1)]
    if lo is not hi:
        known = sorted(points, key=lambda p: p.mu)

        def value(log_mu):
            mu = math.exp(log_mu)
            near = min(known, key=lambda p: abs(math.log(p.mu) - log_mu))
            pt = curve_point(game, mu, (near.saddle.k, near.saddle.delta, near.saddle.phi),
                             options)
            added.append(pt)
            if progress is not None:
                progress({"event": "curve", "mu": mu, "J": pt.J, "status": pt.status,
                          "active": list(pt.active), "refine": True})
            if pt.status != "converged":
                return math.inf
            bisect.insort(known, pt, key=lambda p: p.mu)
            return bound(pt)

        scipy.optimize.minimize_scalar(value, bounds=(math.log(lo.mu), math.log(hi.mu)),
                                       method="bounded",
                                       options={"maxiter": REFINE, "xatol": XATOL})
    pool = points + [p for p in added if p.status == "converged"]
    best = min(pool, key=bound)
    candidates = sorted((p.mu, p.J, p.fault_energy, bound(p)) for p in pool)
    mus = [p.mu for p in pool]
    where = ("the lowest μ compared: the bound rises with μ from just above μ*"
             if best.mu == min(mus) else "the highest μ compared: the bound still falls there"
             if best.mu == max(mus) else "a local minimum along the curve")
    reason = (f"the smallest bound J* + μE = {bound(best):.6g} for a fault energy E = {E:g}, at "
              f"μ = {best.mu:.6g} ({where}; {len(pool)} points compared)")
    merged = Curve(tuple(sorted(curve.points + tuple(added), key=lambda p: p.mu)), curve.J_free,
                   curve.mu_star, curve.reason)
    return (_chosen(game, "fault_energy", best, options, reason, E, bound(best), candidates),
            merged)


__all__ = ["Selection", "as_saddle", "select_energy", "select_mu"]
