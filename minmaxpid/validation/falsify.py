"""Try to break the certificate: a derivative-free search for the fault that violates it most
(issue 12; falsification as S-TaLiRo and Breach do it).

    falsify(problem, k, certificate, *, delta_box=None, phi_start=None, delta_start=None,
            options=FalsifyOptions()) -> Falsification

The certificate promises ‖z‖²_L2 ≤ J* + μ*(‖φ‖²_L2 + δᵀP0δ), z = (Q^½ q̂, R^½ u), over
[0, t_f], for the faults and offsets of its local region. This module searches that region, in
the independent simulator (:func:`~minmaxpid.evaluation.simulator.simulate_scenarios`), for

    v(φ, δ) = ‖z‖² − (J* + μ*(‖φ‖² + δᵀP0δ))      (v > 0: the certificate is broken).

**Faults searched** (:mod:`.fault_basis`). On each fault channel c a cosine series on [0, T],
T = t_f,

    φ_c(t) = p_c (tanh Ŝ_c / Ŝ_c) s_c(t),    s_c(t) = Σ_{k<K} y_ck cos(π k t / T),

at k/(2T) Hz. The highest term's half-period T/(K − 1) is at least ``spacing``·τ (≥ 8 steps):
a band-limited basis with no grid-scale content, the faults a continuous sensor could produce
(not the grid artefacts the discrete worst case φ* may use). Ŝ_c ≥ max_t |s_c(t)| is a
guaranteed bound (the maximum on 512(K − 1) + 1 points divided by 1 − (K − 1)π/1024:
Bernstein's inequality for a trigonometric polynomial of degree K − 1), so the radial squash
tanh Ŝ/Ŝ keeps every fault strictly inside the region, max_t |φ_c(t)| < p_c = max_i |φ*_ic|
(the shape is y_c's direction, the size tanh Ŝ_c). Channels where φ* is zero are not searched.
The initial offset is δ_j = b_j tanh(y_j): the box |δ_j| < b_j (the CLI's b = |δ*|; none
without P0). ‖φ‖² = T(a_c0² + ½ Σ_{k≥1} a_ck²) per channel (a: the amplitudes) in closed form.

**Optimiser.** CMA-ES (pycma, package ``cma``, the ``falsify`` extra): derivative-free, rank
based (blind to monotone transforms of v), well kept, made for 10–100 dimensions (here
n_phi·K + the searched δ: 45 on the paper's robot). It ranks by the relative violation v/bound
(default; unlike v, it does not pull towards φ = 0 when J* is small) or by v. Its normal
draws come from NumPy's ``default_rng(seed)``, passed as its ``randn`` (pycma's global seed is
not used), so one seed gives one search, bit for bit. One generation is one batch of the
simulator (tolerance ``options.simulator``). Start: the worst case projected on the basis (least
squares on the grid, squash inverted) when ``phi_start``/``delta_start`` are given, else no
fault; it is the first candidate (so the best is never worse than the start); initial step
``sigma0`` in y.

**Result.** The best candidate is simulated again alone at the reference tolerance
(``options.check``) and checked by :meth:`Certificate.check`: "no violation found" (margin ≥ 0
up to round-off), "violated within discretisation allowance" (the certificate's rule: the
shortfall is within its measured discrete/continuous gap), "violated" (beyond it, or the run
left the simulator's bound: v then counts ‖z‖² up to the escape, a lower bound) or "failed"
(the integrator failed on it). During the search a failed run ranks last.
"""

from __future__ import annotations

import dataclasses
import math
import time
import numpy as np

from ..evaluation.simulator import Response, SimulatorOptions, simulate_scenarios
from .certificate import Certificate, Margin
from .fault_basis import CosineTerm, FaultBasis

__all__ = ["CosineTerm", "FalsifyOptions", "Falsification", "FaultBasis", "OBJECTIVES",
           "STATUSES", "falsify", "require_cma"]

STATUSES = ("no violation found", "violated within discretisation allowance", "violated",
            "failed")
OBJECTIVES = ("relative", "absolute")


@dataclasses.dataclass(frozen=True)
class FalsifyOptions:
    """Search settings.

    Attributes:
        budget: simulations of the search (the confirmation run of the best is one more).
        seed: the search's random seed (≥ 0).  terms: cosine terms K per channel (capped so that
        the highest half-period is ≥ spacing·τ).  spacing: that half-period in steps τ (≥ 8).
        sigma0: CMA-ES's initial step in y (0.05: a twentieth of the region's scale).
        popsize: candidates per generation (None: CMA-ES's 4 + ⌊3 ln d⌋; at most the budget).
        objective: "relative" (rank by v/bound) or "absolute" (by v).  simulator: the search's
        integrator settings (looser than the reference: ranking needs less).  check: the
        confirmation run's (the reference, rtol 1e-10).
    """

    budget: int = 400
    seed: int = 0
    terms: int = 6
    spacing: float = 8.0
    sigma0: float = 0.05
    popsize: int | None = None
    objective: str = "relative"
    simulator: SimulatorOptions = dataclasses.field(
        default_factory=lambda: SimulatorOptions(rtol=1e-8, atol=1e-10))
    check: SimulatorOptions = dataclasses.field(default_factory=SimulatorOptions)

    def __post_init__(self):
        for name, low in (("budget", 1), ("seed", 0), ("terms", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise ValueError(f"falsify {name} must be an integer ≥ {low}, got {v!r}")
        if self.popsize is not None and (isinstance(self.popsize, bool) or not isinstance(
                self.popsize, (int, np.integer)) or self.popsize < 2):
            raise ValueError(f"falsify popsize must be None or an integer ≥ 2, got "
                             f"{self.popsize!r}")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"falsify objective must be one of {OBJECTIVES}, got "
                             f"{self.objective!r}")
        for name, low in (("spacing", 8.0), ("sigma0", 0.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v < low or v == 0:
                raise ValueError(f"falsify {name} must be a finite number "
                                 f"{'≥ 8 (steps)' if name == 'spacing' else '> 0'}, got {v!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class Falsification:
    """What :func:`falsify` returns (all NumPy float64).

    Attributes:
        status, reason: see the module docstring.  violation: v of the best candidate in the
        confirmation run (‖z‖² − bound; None when it failed); margin = −v.  relative: margin /
        bound.  search_violation: v of the same candidate as the search saw it.
        start_violation: v of the start (the first candidate; the worst case's projection).
        check: its :class:`Margin`.  amplitudes: [n_phi, K] a_ck (rad or m, rad/s or m/s).
        delta: [3n].  t: [N+1] grid (s); phi: [N+1, n_phi] the fault on it.
        curve: {"t", "z2", "bound"} running ∫_0^t ‖z‖² and J* + μ*(∫_0^t ‖φ‖² + δᵀP0δ) of the
        confirmation run (trapezoid on its samples, thinned; the exact energies are in check).
        history: [generations] v of the best-ranked candidate so far, after each generation.  evaluations: search
        simulations.  generations.  seconds: wall time.  per_simulation: search time /
        evaluations (s).  stop: why CMA-ES stopped.  basis: FaultBasis.describe().
        options: the FalsifyOptions.  response: the confirmation run (not serialised).
    """

    status: str
    reason: str
    violation: float | None
    margin: float | None
    relative: float | None
    search_violation: float | None
    start_violation: float | None
    check: Margin
    amplitudes: np.ndarray
    delta: np.ndarray
    t: np.ndarray
    phi: np.ndarray
    curve: dict
    history: np.ndarray
    evaluations: int
    generations: int
    seconds: float
    per_simulation: float
    stop: str
    basis: dict
    options: FalsifyOptions
    response: Response | None = dataclasses.field(default=None, repr=False)

    def summary(self) -> dict:
        """JSON-ready content (arrays as arrays: the writer converts them)."""
        keys = ("status", "reason", "violation", "margin", "relative", "search_violation",
                "start_violation",
                "amplitudes", "delta", "t", "phi", "curve", "history", "evaluations",
                "generations", "seconds", "per_simulation", "stop", "basis")
        out = {key: getattr(self, key) for key in keys}
        out["check"] = self.check.as_dict()
        o = self.options
        out["options"] = {"budget": o.budget, "seed": o.seed, "terms": o.terms,
                          "spacing": o.spacing, "sigma0": o.sigma0, "popsize": o.popsize,
                          "objective": o.objective,
                          "search_rtol": o.simulator.rtol, "check_rtol": o.check.rtol}
        return out


def require_cma():
    """The ``cma`` module (pycma), or ImportError saying how to install it."""
    try:
        import cma
    except ImportError:
        raise ImportError("falsification needs the CMA-ES package 'cma' (pycma ≥ 3.3): "
                          "pip install 'minmaxpid[falsify]' (or: pip install cma)") from None
    return cma


def _violation(cert: Certificate, basis: FaultBasis, A, delta, resp: Response) -> tuple:
    """(v, bound, Margin) of one response: v = ‖z‖² − bound; a run that left the simulator's
    bound gets ‖z‖² up to the escape against the whole bound (a lower bound of v); a failed
    run v = None. The bound uses ‖φ‖² in closed form (the simulator's ∫φ² for a finished run:
    they agree to its tolerance)."""
    m = cert.check(resp, delta)
    if resp.status == "ok":
        return -m.margin, m.bound, m
    if resp.status == "unbounded":
        bound = cert.bound(basis.phi2(A), delta)
        return float(resp.energy["z"]) - bound, bound, m
    return None, None, m


def _curve(cert: Certificate, problem, resp: Response, delta, points: int = 1000) -> dict:
    """Running ∫‖z‖² and running bound of a response (trapezoid on its samples), thinned."""
    if resp.t.size < 2:
        return {"t": np.zeros(0), "z2": np.zeros(0), "bound": np.zeros(0)}
    Q, R = np.asarray(problem.weights.Q), np.asarray(problem.weights.R)
    qh = resp.q_hat
    z = np.einsum("ti,ij,tj->t", qh, Q, qh) + np.einsum("ti,ij,tj->t", resp.u, R, resp.u)
    p = np.sum(resp.phi ** 2, axis=1)
    dt = np.diff(resp.t)
    run_z = np.concatenate([[0.0], np.cumsum(0.5 * dt * (z[1:] + z[:-1]))])
    run_p = np.concatenate([[0.0], np.cumsum(0.5 * dt * (p[1:] + p[:-1]))])
    every = max(1, (resp.t.size - 1) // points)
    idx = np.unique(np.concatenate([np.arange(0, resp.t.size, every), [resp.t.size - 1]]))
    return {"t": resp.t[idx], "z2": run_z[idx],
            "bound": cert.J + cert.mu * (run_p[idx] + cert.delta2(delta))}


def _status(m: Margin, v, search_v) -> tuple[str, str]:
    seen = "" if search_v is None else f" (the search saw v = {search_v:.6g})"
    if m.verdict == "failed":
        return "failed", f"the confirmation run of the best candidate failed: {m.reason}"
    if m.verdict == "held":
        return "no violation found", (f"within the bound, margin {m.margin:.6g} = "
                                      f"{100 * m.relative:.3g} % of it{seen}")
    if m.cause == "discretisation":
        return "violated within discretisation allowance", m.reason + seen
    if m.verdict == "unbounded":
        return "violated", (f"{m.reason}; ‖z‖² up to then exceeds the bound by at least "
                            f"{v:.6g}{seen}")
    return "violated", m.reason + seen


def falsify(problem, k, certificate: Certificate, *, delta_box=None, phi_start=None,
            delta_start=None, options: FalsifyOptions | None = None) -> Falsification:
    """Search the certificate's local region for the largest violation (module docstring).

    Args:
        problem: the game's problem (robot, faults, set-point, x̄0; its weights Q, R define z;
            its horizon the interval and τ).  k: [3n] the certified gains.
        certificate: μ*, J*, P0, ``phi_peak`` [n_phi] (the region; required) and the
            discretisation allowance.  delta_box: [3n] b_j ≥ 0 (default 0: δ = 0; the CLI
            passes |δ*|); must be zero without P0.
        phi_start, delta_start: [N, n_phi], [3n] the search's start (the worst case), or None.
        options: :class:`FalsifyOptions`.
    Returns:
        :class:`Falsification`.
    """
    t0 = time.perf_counter()
    options = FalsifyOptions() if options is None else options
    n_x, n_phi = problem.loop.n_x, problem.loop.n_phi
    k = np.asarray(k, dtype=np.float64).reshape(-1)
    if k.shape != (problem.loop.n_k,) or not np.all(np.isfinite(k)):
        raise ValueError(f"k must be {problem.loop.n_k} finite gains, got shape {k.shape}")
    peaks = certificate.phi_peak
    if peaks is None or np.shape(peaks) != (n_phi,) or not np.all(np.isfinite(peaks)) \
            or np.any(np.asarray(peaks) < 0):
        raise ValueError(f"the certificate's phi_peak must be {n_phi} finite numbers ≥ 0 (the "
                         f"local region), got {peaks!r}")
    box = np.zeros(n_x) if delta_box is None else np.abs(np.asarray(delta_box, dtype=np.float64))
    if box.shape != (n_x,) or not np.all(np.isfinite(box)):
        raise ValueError(f"delta_box must be {n_x} finite numbers, got {np.shape(delta_box)}")
    if certificate.P0 is None and np.any(box):
        raise ValueError("delta_box must be zero: the certificate has no initial-state player "
                         "(P0 = None)")
    N = problem.horizon.N
    if phi_start is not None and (np.shape(phi_start) != (N, n_phi)
                                  or not np.all(np.isfinite(phi_start))):
        raise ValueError(f"phi_start must be finite with shape ({N}, {n_phi}), got "
                         f"{np.shape(phi_start)}")
    if delta_start is not None and (np.shape(delta_start) != (n_x,)
                                    or not np.all(np.isfinite(delta_start))):
        raise ValueError(f"delta_start must be {n_x} finite numbers, got "
                         f"{np.shape(delta_start)}")
    basis = FaultBasis(problem, peaks, box, options.terms, options.spacing)
    y0 = basis.encode(phi_start, delta_start)

    def run(Y, sim):
        decoded = [basis.decode(y) for y in Y]
        scenarios = [basis.scenario(A, f"falsification #{i}") for i, (A, _) in enumerate(decoded)]
        x0 = np.stack([problem.x0 + d for _, d in decoded])
        responses = simulate_scenarios(problem, k, scenarios, x0=x0, options=sim)
        return decoded, responses

    # The search ranks candidates by r: the relative violation v/bound (default; free of the
    # pull towards φ = 0 that v itself has when J* is small) or v in units of a fixed scale
    # (CMA-ES's stopping tolerances are absolute), the bound of a fault at the region's size.
    scale = abs(certificate.J) + certificate.mu * (
        basis.T * float(np.sum(basis.peaks ** 2)) + certificate.delta2(box)) or 1.0

    def rank(v, bound):
        if options.objective == "absolute":
            return v / scale
        return v / (abs(bound) + 1e-12 * scale)

    best = {"r": -math.inf, "v": None, "y": y0}
    start_v = None
    history, evaluations, generations, stop = [], 0, 0, ""
    t_search = time.perf_counter()
    if basis.dim == 0:
        stop = "nothing to search: φ* and the δ box are zero"
    else:
        cma = require_cma()
        rng = np.random.default_rng(options.seed)
        default_pop = 4 + int(3 * math.log(basis.dim))
        pop = max(2, min(options.popsize or default_pop, options.budget))
        es = cma.CMAEvolutionStrategy(y0, options.sigma0, {
            "popsize": pop, "randn": lambda lam, d: rng.standard_normal((lam, d)),
            "seed": np.nan, "verbose": -9, "verb_disp": 0, "verb_log": 0})
        es.inject([y0], force=True)  # the start itself is the first candidate
        while evaluations < options.budget:
            Y = es.ask()
            take = min(len(Y), options.budget - evaluations)
            decoded, responses = run(Y[:take], options.simulator)
            evaluations += take
            generations += 1
            ranks = []
            for y, (A, d), resp in zip(Y, decoded, responses):
                v, bound, _ = _violation(certificate, basis, A, d, resp)
                ranks.append(None if v is None else rank(v, bound))
                if generations == 1 and start_v is None and np.array_equal(y, y0):
                    start_v = v
                if v is not None and ranks[-1] > best["r"]:
                    best = {"r": ranks[-1], "v": v, "y": np.array(y)}
            history.append(math.nan if best["v"] is None else best["v"])
            if take < len(Y):
                stop = "budget"
                break
            finite = [r for r in ranks if r is not None]
            last = -min(finite) + 1.0 if finite else 1.0  # a failed run ranks last
            es.tell(Y, [-r if r is not None else last for r in ranks])
            halt = es.stop()
            if halt:
                stop = ", ".join(f"{key} {val}" for key, val in halt.items())
                break
        else:
            stop = "budget"
    search_s = time.perf_counter() - t_search
    A, delta = basis.decode(best["y"])
    resp = run([best["y"]], options.check)[1][0]
    v, _, m = _violation(certificate, basis, A, delta, resp)
    status, reason = _status(m, v, best["v"])
    t = np.arange(basis.N + 1) * basis.tau
    return Falsification(
        status=status, reason=reason, violation=v, margin=None if v is None else -v,
        relative=m.relative, search_violation=best["v"], start_violation=start_v,
        check=m, amplitudes=A, delta=delta, t=t, phi=basis.signal(A, t),
        curve=_curve(certificate, problem, resp, delta), history=np.asarray(history),
        evaluations=evaluations, generations=generations,
        seconds=time.perf_counter() - t0,
        per_simulation=search_s / evaluations if evaluations else math.nan, stop=stop,
        basis=basis.describe(), options=options, response=resp)
