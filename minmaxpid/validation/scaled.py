"""Scenarios scaled to the worst case's fault energy: the certificate's μ*‖φ‖² term at work.

    scaled_check(problem, k, cert, scenarios, target=, multiples=, monte_carlo=, options=)
        -> Scaled
    fault_energy(scenario, t_f, n_phi) -> [n_phi] ∫_0^{t_f} φ_c(t)² dt
    scale_scenario(scenario, s) -> the scenario with every fault's amplitude times s

The scenarios as written are small (on the paper's robot over t_f = 0.4 s the packaged ones have
‖φ‖² ≤ 1.2·10⁻⁴ against ‖φ*‖² = 0.020, docs/validation.md), so J* alone covers their ‖z‖² and
the certificate ‖z‖² ≤ J* + μ*(‖φ‖² + δᵀP0δ) is never tested where its fault term matters. Here every scenario and Monte Carlo draw whose faults are additive signals φ(t)
(bias, ramp, spike, noise, samples), with energy E = ‖φ‖²_L2 = Σ_c ∫_0^{t_f} φ_c² dt > 0, is
run again, for each multiple m, with every fault's amplitude multiplied by

    s = √(m ‖φ*‖² / E),   so that   ‖s φ‖²_L2 = s² E = m ‖φ*‖²_L2

(an additive fault's signal is linear in its amplitude), from x̄0 (δ = 0), with the tuned gains,
and checked against J* + μ* m‖φ*‖² (the simulator's own ∫φ² enters the bound). ‖φ*‖² = τ Σ_i
|φ*_i|² is the worst case's fault energy (φ* held on each step: exactly its L2 norm).

E is computed from the fault signals, not from a simulation: Gauss–Legendre (8 nodes) on every
interval between the scenario's breakpoints, cut into pieces of at most 1/(8·bandwidth) when a
noise fault is present — exact for bias, ramp, spike and samples (polynomials of degree ≤ 2
between breakpoints), to round-off for the band-limited noise.

Skipped, each with its reason: a scenario with no faults or E = 0 (nothing to scale); one with
a reading fault (gain drop, intermittent: φ is the reading's error, it follows the state, so no
amplitude scales its energy to a target); every scenario when ‖φ*‖² = 0.

A scaled fault of the worst case's energy is often larger than φ* on some channel (a bias spreads
its energy over the horizon at a constant level that may exceed φ*'s peak): each run says on
which channels its peak exceeds max|φ*|, and a violation there has the certificate's cause
"outside the local region". These are stress runs: reported, not part of the verdict.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

from ..evaluation.faults import (Bias, Fault, Noise, Ramp, Samples, Scenario, Spike,
                                 channel_name)
from ..evaluation.simulator import SimulatorOptions, simulate_scenarios
from .certificate import Certificate, Margin

__all__ = ["AMPLITUDES", "Scaled", "ScaledCase", "ScaledRun", "fault_energy", "scale_scenario",
           "scaled_check"]

#: The amplitude of each additive fault kind: its signal is linear in it.
AMPLITUDES = {Bias: "value", Ramp: "rate", Spike: "amplitude", Noise: "sigma", Samples: "values"}
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(8)


def _amplitude(fault: Fault) -> str | None:
    return AMPLITUDES.get(type(fault))


def scale_scenario(scenario: Scenario, s: float, name: str | None = None) -> Scenario:
    """``scenario`` with every fault's amplitude (:data:`AMPLITUDES`) multiplied by ``s``; its
    signal is s·φ(t). ValueError for a reading fault (gain drop, intermittent)."""
    faults = []
    for f in scenario.faults:
        key = _amplitude(f)
        if key is None:
            raise ValueError(f"scenario {scenario.name!r}: a {f.kind} fault has no amplitude to "
                             "scale (its φ follows the state)")
        faults.append(dataclasses.replace(f, **{key: s * np.asarray(getattr(f, key))
                                                if key == "values" else s * getattr(f, key)}))
    return Scenario(name or f"{scenario.name} × {s:.6g}", scenario.fault_class, tuple(faults))


def fault_energy(scenario: Scenario, t_f: float, n_phi: int) -> np.ndarray:
    """[n_phi] ∫_0^{t_f} φ_c(t)² dt of an additive scenario (faults on one channel add up),
    by Gauss–Legendre between breakpoints (see the module docstring). Units: the channel's unit²·s.
    """
    edges = np.array([0.0, *scenario.breakpoints(t_f), t_f])
    bandwidth = max((f.bandwidth for f in scenario.faults if isinstance(f, Noise)), default=0.0)
    lo, hi = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        count = 1 if bandwidth == 0 else max(1, math.ceil((b - a) * 8.0 * bandwidth))
        knots = np.linspace(a, b, count + 1)
        lo.append(knots[:-1])
        hi.append(knots[1:])
    lo, hi = np.concatenate(lo), np.concatenate(hi)
    half = 0.5 * (hi - lo)
    t = (0.5 * (hi + lo))[:, None] + half[:, None] * _NODES  # [pieces, 8], inside each piece
    phi = np.zeros((n_phi, *t.shape))
    for f in scenario.faults:
        if _amplitude(f) is None:
            raise ValueError(f"scenario {scenario.name!r}: a {f.kind} fault's φ follows the "
                             "state; its energy is known only from a simulation")
        phi[f.channel] += f.signal(t.reshape(-1)).reshape(t.shape)
    return np.einsum("cpn,n,p->c", phi ** 2, _WEIGHTS, half)


@dataclasses.dataclass(frozen=True)
class ScaledRun:
    """One scaled copy: multiple m, scale s, the certificate's :class:`Margin` of its response
    (m‖φ*‖² in phi2 up to the integrator), peak_ratio = max_c peak_c / max|φ*_c| of the scaled
    fault (inf where φ* is zero on a channel the fault uses), beyond: the channels where it
    exceeds 1."""

    multiple: float
    scale: float
    margin: Margin
    peak_ratio: float
    beyond: tuple[str, ...]

    def as_dict(self) -> dict:
        return {"multiple": self.multiple, "scale": self.scale, **self.margin.as_dict(),
                "peak_ratio": self.peak_ratio, "beyond_peak": list(self.beyond)}


@dataclasses.dataclass(frozen=True)
class ScaledCase:
    """A scenario (or Monte Carlo draw, monte_carlo = True) and its scaled runs.

    phi2: its energy as written (None for a reading fault); skipped: why it was not scaled ("" when
    it was); runs: one :class:`ScaledRun` per multiple."""

    name: str
    fault_class: str
    monte_carlo: bool
    phi2: float | None
    skipped: str = ""
    runs: tuple[ScaledRun, ...] = ()


@dataclasses.dataclass(frozen=True)
class Scaled:
    """What :func:`scaled_check` returns: target = ‖φ*‖², multiples, cases (scenarios, then the
    Monte Carlo draws), reason (why nothing was run, else "")."""

    target: float
    multiples: tuple[float, ...]
    cases: tuple[ScaledCase, ...]
    reason: str = ""

    def runs(self) -> list[tuple[ScaledCase, ScaledRun]]:
        return [(c, r) for c in self.cases for r in c.runs]

    def smallest(self) -> tuple[ScaledCase, ScaledRun] | None:
        """The run with the smallest relative margin (None when no run has one)."""
        rated = [(c, r) for c, r in self.runs() if r.margin.relative is not None]
        return min(rated, key=lambda cr: cr[1].margin.relative) if rated else None


def _why_not(scenario: Scenario, t_f: float, n_phi: int) -> tuple[str, float | None]:
    """("", E) for a scalable scenario, else (reason, E or None)."""
    reading = [f.kind for f in scenario.faults if _amplitude(f) is None]
    if reading:
        return (f"a reading fault ({', '.join(dict.fromkeys(reading))}): its φ follows the "
                "state, so no amplitude scales its energy to a target"), None
    if not scenario.faults:
        return "no fault: zero energy, nothing to scale", 0.0
    energy = float(np.sum(fault_energy(scenario, t_f, n_phi)))
    if not (math.isfinite(energy) and energy > 0.0):
        return f"its fault energy ‖φ‖² = {energy:g}: nothing to scale", energy
    return "", energy


def _peaks(cert: Certificate, response, s_p: int) -> tuple[float, tuple[str, ...]]:
    peaks = np.abs(response.phi).max(axis=0) if response.phi.size else np.zeros(0)
    if cert.phi_peak is None or peaks.size == 0:
        return math.nan, ()
    ref = cert.phi_peak
    over = np.where(ref > 0, peaks / np.where(ref > 0, ref, 1.0), np.where(peaks > 0, np.inf, 0.0))
    return float(over.max()), tuple(channel_name(c, s_p) for c in np.flatnonzero(over > 1.0))


def scaled_check(problem, k, cert: Certificate, scenarios: Sequence[Scenario], *, target: float,
                 multiples: Sequence[float] = (1.0,), monte_carlo: Sequence[Scenario] = (),
                 options: SimulatorOptions | None = None, batch_size: int = 64,
                 progress: Callable[[dict], None] | None = None) -> Scaled:
    """Scale every scenario and draw to m‖φ*‖² for each multiple m and check the certificate.

    Args:
        problem: the game's problem (robot, x̄0, fault model, horizon, Q, R).  k: [3n] the tuned
        gains.  cert: the certificate (μ*, J*, max|φ*| per channel).  scenarios, monte_carlo:
        the scenario set's scenarios and the drawn ones.  target: ‖φ*‖² (≥ 0).  multiples: m > 0.
        options: the simulator's.  batch_size: systems integrated together.
        progress: called once with {"event": "scaled to the worst case", "runs": …}.
    """
    t_f, n_phi, s_p = problem.horizon.t_f, problem.faults.n_phi, problem.faults.s_p
    multiples = tuple(float(m) for m in multiples)
    if not (math.isfinite(target) and target >= 0.0):
        raise ValueError(f"target must be the worst case's fault energy (finite, ≥ 0), got "
                         f"{target!r}")
    everything = [(s, False) for s in scenarios] + [(s, True) for s in monte_carlo]
    if target == 0.0:
        why = "the worst case has no fault energy (‖φ*‖² = 0): nothing to scale to"
        return Scaled(target, multiples, tuple(ScaledCase(s.name, s.fault_class, mc, None, why)
                                               for s, mc in everything), why)
    cases, jobs = [], []  # jobs: (case index, multiple, scale, scaled scenario)
    for s, mc in everything:
        why, energy = _why_not(s, t_f, n_phi)
        cases.append(ScaledCase(s.name, s.fault_class, mc, energy, why))
        if not why:
            for m in multiples:
                factor = math.sqrt(m * target / energy)
                jobs.append((len(cases) - 1, m, factor,
                             scale_scenario(s, factor, f"{s.name} at {m:g}·‖φ*‖²")))
    if progress is not None:
        progress({"event": "scaled to the worst case", "runs": len(jobs), "target": target,
                  "skipped": sum(1 for c in cases if c.skipped)})
    runs: dict[int, list[ScaledRun]] = {}
    by_class: dict[str, list] = {}
    for job in jobs:
        by_class.setdefault(job[3].fault_class, []).append(job)
    for group in by_class.values():
        for i in range(0, len(group), batch_size):
            chunk = group[i:i + batch_size]
            responses = simulate_scenarios(problem, k, [j[3] for j in chunk], options=options)
            for (index, m, factor, _), resp in zip(chunk, responses):
                ratio, beyond = _peaks(cert, resp, s_p)
                runs.setdefault(index, []).append(ScaledRun(m, factor, cert.check(resp), ratio,
                                                            beyond))
    order = {m: i for i, m in enumerate(multiples)}
    cases = [dataclasses.replace(c, runs=tuple(sorted(runs.get(i, ()),
                                                      key=lambda r: order[r.multiple])))
             for i, c in enumerate(cases)]
    return Scaled(target, multiples, tuple(cases))
