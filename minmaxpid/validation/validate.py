"""Validation of tuned gains: certificate, worst case replayed, baselines (issue 6).

    validate(game, worst, scenario_set, baselines=(), options=ValidationOptions())
        -> Validation

1. The game's worst case (k*, δ*, φ*) is replayed in the independent simulator
   (:mod:`.replay`): how far the discrete model J* rests on is from the continuous one.
2. The tuned gains and every baseline (initial, nominal, the paper's, the user's) go through the
   same evaluation (:func:`~minmaxpid.evaluation.evaluate`) on the game's problem, so that z
   uses the game's Q, R and the horizon is the game's.
3. The certificate ‖z‖² ≤ J* + μ*(‖φ‖² + δᵀP0δ) (:mod:`.certificate`) is checked on every
   scenario, every Monte Carlo draw, the fault-free run and the replayed worst case; its
   discretisation allowance is the larger relative gap between discrete and continuous ‖z‖²
   measured on the tuned gains (fault-free run, worst case).

Statuses: "held" (every margin ≥ 0), "held within discretisation" (the only shortfalls are
within the measured discretisation gap), "violated" (some shortfall is not; the margins say
which and why), "no certificate" (no saddle point: the baselines are still evaluated).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from .._jax import jnp
from ..evaluation.evaluate import Evaluation, EvaluationOptions, GainSet, evaluate
from ..evaluation.scenarios import ScenarioSet
from ..objective import objective
from .certificate import Certificate, Margin, not_bounded
from ..discretize.stability import loop_eigenvalues
from ..evaluation.faults import Scenario
from ..evaluation.simulator import simulate_scenarios
from .replay import INTERPOLATIONS, Replay, held_faults, replay
from .scaled import Scaled, scaled_check

__all__ = ["Validation", "ValidationOptions", "WorstCase", "validate"]


@dataclasses.dataclass(frozen=True, eq=False)
class WorstCase:
    """A saddle point as the certificate needs it (from a :class:`~minmaxpid.Saddle` or a
    saved result): mu = μ*, J = J*, k [3n], delta [3n] (zeros without δ), phi [N, n_phi]."""

    mu: float
    J: float
    k: np.ndarray
    delta: np.ndarray
    phi: np.ndarray

    @classmethod
    def from_saddle(cls, saddle) -> "WorstCase":
        return cls(float(saddle.mu), float(saddle.J), np.asarray(saddle.k),
                   np.asarray(saddle.delta), np.asarray(saddle.phi))


@dataclasses.dataclass(frozen=True)
class ValidationOptions:
    """evaluation: scenario runs and Monte Carlo.  interpolation: how φ* is read in the replay
    ("hold": the discrete model's convention).  replay: replay the worst case at all.
    ray: scales s of the stress runs s·(δ*, φ*) along the worst case (() for none): where the
    local certificate stops holding.  scale_to_worst: multiples m of the worst case's fault
    energy (() for none): every scenario and draw is also run scaled to ‖φ‖² = m‖φ*‖²
    (:mod:`.scaled`)."""

    evaluation: EvaluationOptions = dataclasses.field(default_factory=EvaluationOptions)
    interpolation: str = "hold"
    replay: bool = True
    ray: tuple = (0.5, 2.0, 4.0)
    scale_to_worst: tuple = ()

    def __post_init__(self):
        m = self.scale_to_worst
        if not isinstance(m, tuple) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                and v > 0 for v in m) or len(set(m)) < len(m):
            raise ValueError(f"scale_to_worst must hold distinct positive finite multiples of "
                             f"the worst case's fault energy, got {m!r}")
        if not all(isinstance(s, (int, float)) and not isinstance(s, bool) and s > 0
                   for s in self.ray):
            raise ValueError(f"ray must hold positive scales, got {self.ray!r}")
        if self.interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, got "
                             f"{self.interpolation!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class Validation:
    """What :func:`validate` returns.

    Attributes:
        status, reason: see the module docstring.  tuned: the tuned gain set's name (None
        without a certificate).  certificate: μ*, J*, P0, allowance (or None).
        evaluation: every gain set under every scenario and draw.
        margins: scenario name -> :class:`Margin` of the tuned gains.
        reference_margin: the fault-free run's.  monte_carlo_margins: one per draw.
        replay: the worst case replayed (or None).  replay_margin: its margin, J* − J_cont.
        ray: ((s, Margin), …) of the stress runs s·(δ*, φ*) in the simulator.
        poles: gain set name -> the slowest eigenvalue (largest real part, 1/s) of the loop
            linearised at the set-point: how well damped each gain set is.
        discretisation: the measured discrete/continuous gaps.  seconds: wall time.
        scaled: the scenarios scaled to the worst case's fault energy
            (:class:`~.scaled.Scaled`, None unless ``options.scale_to_worst``).
    """

    status: str
    reason: str
    tuned: str | None
    certificate: Certificate | None
    evaluation: Evaluation
    margins: dict
    reference_margin: Margin | None
    monte_carlo_margins: tuple
    replay: Replay | None
    replay_margin: Margin | None
    discretisation: dict
    seconds: float
    ray: tuple = ()
    poles: dict = dataclasses.field(default_factory=dict)
    scaled: Scaled | None = None

    def all_margins(self) -> list[tuple[str, Margin]]:
        """(label, margin) of every checked response."""
        out = [(name, m) for name, m in self.margins.items()]
        if self.reference_margin is not None:
            out.append(("(fault-free reference)", self.reference_margin))
        out += [(f"monte carlo #{i}", m) for i, m in enumerate(self.monte_carlo_margins)]
        if self.replay_margin is not None:
            out.append(("worst case replayed", self.replay_margin))
        return out


def _metrics_margin(cert: Certificate, m: dict) -> Margin:
    """A margin from a metrics dict (Monte Carlo draws keep metrics, not responses)."""
    if not m["bounded"]:
        return not_bounded(m["status"], m["reason"] or "the fault destabilised the loop")
    return cert.check_energies(m["z2"], m["phi_l2"] ** 2, 0.0, peaks=m["phi_peak_channel"])


def _status(margins: list[tuple[str, Margin]]) -> tuple[str, str]:
    bad = [(label, m) for label, m in margins if not m.held]
    if not bad:
        return "held", f"every one of the {len(margins)} checked responses is within the bound"
    causes: dict[str, int] = {}
    for _, m in bad:
        causes[m.cause or m.verdict] = causes.get(m.cause or m.verdict, 0) + 1
    counts = ", ".join(f"{c}: {k}" for c, k in causes.items())
    if set(causes) == {"discretisation"}:
        return "held within discretisation", (
            f"{len(bad)} of {len(margins)} responses exceed the bound by less than the measured "
            f"discretisation gap ({counts})")
    return "violated", f"{len(bad)} of {len(margins)} responses exceed the bound ({counts})"


def _slowest(p, k) -> complex:
    """The eigenvalue with the largest real part at the set-point (x = 0, φ = 0)."""
    lams = loop_eigenvalues(p.loop, np.zeros(p.loop.n_x), k)
    return complex(max(lams, key=lambda l: (l.real, abs(l.imag))))


def _ray(p, worst: WorstCase, cert: Certificate, options: ValidationOptions) -> tuple:
    """Margins of s·(δ*, φ*) for the scales of ``options.ray``, one batch in the simulator."""
    t = np.arange(p.horizon.N) * p.horizon.tau
    scales = tuple(float(s) for s in options.ray)
    scenarios = [Scenario(f"worst case × {s:g}", "worst case",
                          held_faults(t, s * worst.phi, options.interpolation)) for s in scales]
    x0 = np.stack([p.x0 + s * worst.delta for s in scales])
    responses = simulate_scenarios(p, worst.k, scenarios, x0=x0,
                                   options=options.evaluation.simulator)
    return tuple((s, cert.check(r, s * worst.delta)) for s, r in zip(scales, responses))


def validate(game, worst: WorstCase | None, scenario_set: ScenarioSet, *,
             baselines: Sequence[GainSet] = (), name: str = "tuned",
             options: ValidationOptions | None = None,
             progress: Callable[[dict], None] | None = None) -> Validation:
    """Certificate, replay and baselines for the gains of ``worst`` (see the module docstring).

    Args:
        game: the :class:`~minmaxpid.Game` that was solved (its problem's Q, R, horizon).
        worst: the saddle point (or None: no certificate, baselines only).
        scenario_set: scenarios and Monte Carlo draw.  baselines: gain sets to compare.
        name: the tuned gain set's name.  options: :class:`ValidationOptions`.
        progress: called with the evaluation's progress dicts and {"event": "replay"}.
    """
    t0 = time.perf_counter()
    options = ValidationOptions() if options is None else options
    p = game.problem
    gain_sets = list(baselines)
    if worst is not None:
        n_k, n_x, shape = p.loop.n_k, p.loop.n_x, (p.horizon.N, p.loop.n_phi)
        if np.shape(worst.k) != (n_k,) or np.shape(worst.delta) != (n_x,) \
                or np.shape(worst.phi) != shape:
            raise ValueError(f"the worst case must have k of {n_k}, δ of {n_x} and φ of shape {shape} "
                             f"(the game's), got {np.shape(worst.k)}, {np.shape(worst.delta)}, "
                             f"{np.shape(worst.phi)}")
        gain_sets.insert(0, GainSet(name, worst.k, f"min–max synthesis, μ_u = {worst.mu:.6g}"))
    if not gain_sets:
        raise ValueError("validate needs a worst case or at least one baseline gain set")
    rep = None
    if worst is not None and options.replay:
        if progress is not None:
            progress({"event": "replaying the worst case", "N": p.horizon.N,
                      "interpolation": options.interpolation})
        rep = replay(p, worst.k, worst.delta, worst.phi, mu=worst.mu, P0=game.P0_array,
                     interpolation=options.interpolation,
                     options=options.evaluation.simulator)
    evaluation = evaluate(p, gain_sets, scenario_set, options=options.evaluation,
                          progress=progress)
    poles = {g.name: _slowest(p, g.k) for g in gain_sets}
    if worst is None:
        return Validation("no certificate", "no saddle point to certify: baselines only", None,
                          None, evaluation, {}, None, (), None, None, {},
                          time.perf_counter() - t0, poles=poles)

    ref = evaluation.nominal[name]
    z2_d = float(objective(p.scheme, p.weights, jnp.asarray(p.x0), jnp.asarray(worst.k),
                           jnp.zeros(shape), 0.0))
    gaps = {"fault_free": {"z2_discrete": z2_d, "z2_continuous": None, "gap": None}}
    allowance = 0.0
    if ref.bounded:
        z2_c = float(ref.energy["z"])
        gaps["fault_free"].update(z2_continuous=z2_c, gap=(z2_d - z2_c) / z2_c)
        allowance = abs(z2_d - z2_c) / z2_c
    if rep is not None and rep.status == "ok":
        gaps["worst_case"] = {"z2_discrete": rep.z2_discrete, "z2_continuous": rep.z2_continuous,
                              "gap": rep.z2_gap}
        allowance = max(allowance, abs(rep.z2_gap))
    gaps["allowance"] = allowance
    cert = Certificate(worst.mu, worst.J, game.P0, phi_peak=np.abs(worst.phi).max(axis=0),
                       discretisation=allowance)
    margins = {s.name: cert.check(evaluation.responses[(s.name, name)])
               for s in evaluation.scenarios}
    mc = evaluation.monte_carlo
    mc_margins = () if mc is None else tuple(_metrics_margin(cert, m) for m in mc.metrics[name])
    replay_margin = None
    if rep is not None:
        replay_margin = (cert.check(rep.response, worst.delta) if rep.status != "ok" else
                         cert.check_energies(rep.z2_continuous, rep.phi2_continuous, rep.delta2,
                                             peaks=cert.phi_peak))
    ray = _ray(p, worst, cert, options) if options.ray else ()
    scaled = None
    if options.scale_to_worst:  # stress runs too: reported, not part of the verdict
        scaled = scaled_check(p, worst.k, cert, evaluation.scenarios,
                              target=p.horizon.tau * float(np.sum(worst.phi ** 2)),
                              multiples=options.scale_to_worst,
                              monte_carlo=() if mc is None else mc.scenarios,
                              options=options.evaluation.simulator,
                              batch_size=options.evaluation.batch_size, progress=progress)
    result = Validation("", "", name, cert, evaluation, margins, cert.check(ref), mc_margins, rep,
                        replay_margin, gaps, 0.0, ray, poles, scaled=scaled)
    # The stress runs probe beyond the worst case on purpose: reported, not part of the verdict.
    status, reason = _status(result.all_margins())
    return dataclasses.replace(result, status=status, reason=reason,
                               seconds=time.perf_counter() - t0)
