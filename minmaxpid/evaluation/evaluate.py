"""The evaluation verb: any number of gain sets under a scenario set and a Monte Carlo draw.

    evaluate(problem, gain_sets, scenario_set, options=EvaluationOptions(), progress=None)
        -> Evaluation

Every (gain set, scenario) pair is one system of the independent simulator
(:mod:`.simulator`); pairs of one fault class are integrated together in batches of
``batch_size``, in a fixed order, so results are reproducible bit for bit. Each gain set's
fault-free run is the reference of the ``ratio`` metric. Monte Carlo responses are reduced to
their metrics at once (only the scenario set's responses are kept, for figures).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from ..loop import Gains
from .faults import Scenario
from .metrics import METRICS, response_metrics
from .scenarios import ScenarioSet, draw_monte_carlo
from .simulator import Response, SimulatorOptions, simulate_scenarios

__all__ = ["Evaluation", "EvaluationOptions", "GainSet", "MonteCarlo", "evaluate",
           "summarise"]

_NOMINAL = Scenario("(fault-free reference)", "nominal")


@dataclasses.dataclass(frozen=True, eq=False)
class GainSet:
    """A named gain vector k = [K_P; K_D; K_I] [3n] and where it came from.

    ``weights``: for gains read from a ``minmaxpid tune`` result.json, the game's weights they
    were tuned with, {"Q": [n, n], "R": [n, n], "preset", "file"} (None when not known); see
    :mod:`.weights` for how an evaluation uses them.
    """

    name: str
    k: np.ndarray
    source: str = ""
    weights: Mapping | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"a gain set needs a non-empty name, got {self.name!r}")
        try:
            gains = Gains.from_vector(self.k)
        except (TypeError, ValueError) as err:
            raise ValueError(f"gain set {self.name!r}: {err}") from None
        k = gains.vector()
        k.setflags(write=False)
        object.__setattr__(self, "k", k)

    @property
    def gains(self) -> Gains:
        return Gains.from_vector(self.k)


@dataclasses.dataclass(frozen=True)
class EvaluationOptions:
    """Settings of :func:`evaluate` (keyword-only use).

    Attributes:
        simulator: integrator settings.  batch_size: systems integrated together (≥ 1).
        monte_carlo_samples, seed: override the scenario set's Monte Carlo draw (None: keep;
        0 samples: no Monte Carlo).
    """

    simulator: SimulatorOptions = dataclasses.field(default_factory=SimulatorOptions)
    batch_size: int = 64
    monte_carlo_samples: int | None = None
    seed: int | None = None

    def __post_init__(self):
        for name in ("batch_size", "monte_carlo_samples", "seed"):
            v = getattr(self, name)
            low = 1 if name == "batch_size" else 0
            if (v is not None or name == "batch_size") and (
                    isinstance(v, bool) or not isinstance(v, int) or v < low):
                raise ValueError(f"{name} must be an integer ≥ {low}, got {v!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class MonteCarlo:
    """Monte Carlo results.

    Attributes:
        scenarios: the drawn faults (one each).  samples, seed: the draw.
        metrics: gain set -> one metrics dict per scenario, in order.
        summary: gain set -> metric -> statistics (see :func:`summarise`).
        by_class: fault class -> gain set -> metric -> statistics.
    """

    scenarios: tuple[Scenario, ...]
    samples: int
    seed: int
    metrics: Mapping[str, list]
    summary: Mapping[str, dict]
    by_class: Mapping[str, dict]


@dataclasses.dataclass(frozen=True, eq=False)
class Evaluation:
    """What :func:`evaluate` returns.

    Attributes:
        gain_sets: the gain sets, in order.  scenarios: the scenario set's scenarios.
        metrics: scenario name -> gain set name -> metrics dict (:func:`response_metrics`).
        responses: (scenario name, gain set name) -> Response, for the scenario set.
        nominal: gain set name -> its fault-free Response (the ratio's reference).
        monte_carlo: :class:`MonteCarlo` or None.   t_f: horizon (s).
        seconds: wall time.   systems: simulated systems.   source: the scenario file.
    """

    gain_sets: tuple[GainSet, ...]
    scenarios: tuple[Scenario, ...]
    metrics: Mapping[str, dict]
    responses: Mapping[tuple[str, str], Response]
    nominal: Mapping[str, Response]
    monte_carlo: MonteCarlo | None
    t_f: float
    seconds: float
    systems: int
    source: str


def summarise(values: Sequence[dict], key: str) -> dict:
    """Statistics of one scalar metric over runs: count, missing (None: unbounded or, for
    settling, never settled), mean, std, min, p5, p25, median, p75, p95, max."""
    data = np.array([v[key] for v in values if v.get(key) is not None], dtype=np.float64)
    out = {"n": int(data.size), "missing": len(values) - int(data.size)}
    if data.size:
        p = np.percentile(data, [5, 25, 50, 75, 95])
        out.update(mean=float(data.mean()), std=float(data.std()), min=float(data.min()),
                   p5=float(p[0]), p25=float(p[1]), median=float(p[2]), p75=float(p[3]),
                   p95=float(p[4]), max=float(data.max()))
    return out


def _summaries(metric_lists: Mapping[str, list]) -> dict:
    return {name: {key: summarise(values, key) for key in METRICS}
            for name, values in metric_lists.items()}


def _run(problem, jobs, options, progress, done, total):
    """Simulate jobs [(gain set, scenario)] batched by fault class; yields (job, response)."""
    by_class: dict[str, list] = {}
    for job in jobs:
        by_class.setdefault(job[1].fault_class, []).append(job)
    for fault_class, group in by_class.items():
        # Nearly equal chunks: a short remainder batch would cost as many steps as a full one.
        count = -(-len(group) // options.batch_size)
        for part in range(count):
            chunk = group[part * len(group) // count:(part + 1) * len(group) // count]
            k = np.stack([g.k for g, _ in chunk])
            responses = simulate_scenarios(problem, k, [s for _, s in chunk],
                                           options=options.simulator)
            done += len(chunk)
            if progress is not None:
                progress({"event": "evaluation", "done": done, "total": total,
                          "class": fault_class})
            yield from zip(chunk, responses)


def evaluate(problem, gain_sets: Sequence[GainSet], scenario_set: ScenarioSet, *,
             options: EvaluationOptions | None = None,
             progress: Callable[[dict], None] | None = None) -> Evaluation:
    """Simulate every gain set under every scenario (and the Monte Carlo draw); metrics.

    Args:
        problem: robot, task, fault model, horizon t_f, weights (for z).
        gain_sets: one or more :class:`GainSet` with distinct names.
        scenario_set: from :func:`~minmaxpid.evaluation.scenarios.load_scenarios`.
        options: :class:`EvaluationOptions`.  progress: called with {"event": "evaluation",
            "done", "total", "class"} after each batch.
    Returns:
        An :class:`Evaluation`.
    """
    t_start = time.perf_counter()
    options = EvaluationOptions() if options is None else options
    gain_sets = tuple(gain_sets)
    if not gain_sets:
        raise ValueError("evaluate needs at least one gain set")
    names = [g.name for g in gain_sets]
    if len(set(names)) != len(names):
        raise ValueError(f"gain set names must be distinct, got {names}")
    for g in gain_sets:
        if g.k.shape != (3 * problem.n,):
            raise ValueError(f"gain set {g.name!r} has {g.k.size} gains; the robot needs "
                             f"3n = {3 * problem.n}")
    t_f = problem.horizon.t_f
    mc_scenarios: tuple[Scenario, ...] = ()
    spec = scenario_set.monte_carlo
    samples = options.monte_carlo_samples
    if spec is not None and samples != 0:
        mc_scenarios = draw_monte_carlo(spec, faults=problem.faults, t_f=t_f, samples=samples,
                                        seed=options.seed)
    # A scenario without faults is the reference run itself: it is simulated once, not twice.
    faulty = [s for s in scenario_set.scenarios if s.faults]
    jobs = ([(g, _NOMINAL) for g in gain_sets]
            + [(g, s) for s in faulty for g in gain_sets]
            + [(g, s) for s in mc_scenarios for g in gain_sets])
    # The references first (the ratio needs them), then everything else.
    results: dict[tuple[str, str], Response] = {}
    nominal: dict[str, Response] = {}
    for (g, _), resp in _run(problem, jobs[:len(gain_sets)], options, progress, 0, len(jobs)):
        nominal[g.name] = resp
    metrics: dict[str, dict] = {s.name: {} for s in scenario_set.scenarios}
    deterministic = {s.name for s in scenario_set.scenarios}
    mc_metrics: dict[str, list] = {g.name: [None] * len(mc_scenarios) for g in gain_sets}
    mc_index = {s.name: i for i, s in enumerate(mc_scenarios)}
    for s in scenario_set.scenarios:
        if not s.faults:
            for g in gain_sets:
                ref = nominal[g.name]
                metrics[s.name][g.name] = response_metrics(
                    ref, z2_nominal=ref.energy["z"] if ref.bounded else None)
                results[(s.name, g.name)] = dataclasses.replace(ref, scenario=s)
    for (g, s), resp in _run(problem, jobs[len(gain_sets):], options, progress,
                             len(gain_sets), len(jobs)):
        ref = nominal[g.name]
        m = response_metrics(resp, z2_nominal=ref.energy["z"] if ref.bounded else None)
        if s.name in deterministic:
            metrics[s.name][g.name] = m
            results[(s.name, g.name)] = resp
        else:
            mc_metrics[g.name][mc_index[s.name]] = m
    monte_carlo = None
    if mc_scenarios:
        classes = list(dict.fromkeys(s.fault_class for s in mc_scenarios))
        by_class = {c: _summaries({name: [m for m, s in zip(values, mc_scenarios)
                                          if s.fault_class == c]
                                   for name, values in mc_metrics.items()})
                    for c in classes}
        monte_carlo = MonteCarlo(scenarios=mc_scenarios, samples=len(mc_scenarios),
                                 seed=spec.seed if options.seed is None else options.seed,
                                 metrics=mc_metrics, summary=_summaries(mc_metrics),
                                 by_class=by_class)
    return Evaluation(gain_sets=gain_sets, scenarios=tuple(scenario_set.scenarios),
                      metrics=metrics, responses=results, nominal=nominal,
                      monte_carlo=monte_carlo, t_f=t_f, seconds=time.perf_counter() - t_start,
                      systems=len(jobs), source=scenario_set.source)
