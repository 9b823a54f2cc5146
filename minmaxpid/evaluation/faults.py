"""The sensor-fault library: named, parametrised fault signals on chosen channels (Section 3).

A fault acts on one fault channel c of φ = [φ_p; φ_v] (eqs. 7–8): channel ``"p2"`` is φ_p,2,
``"v1"`` is φ_v,1. Two families:

* **additive** — φ_c(t) is a signal of time alone:
  ``Bias`` (constant offset from ``start``), ``Ramp`` (drift ``rate``·(t − start)),
  ``Spike`` (a rectangular pulse), ``Noise`` (band-limited, a random-phase multisine) and
  ``Samples`` (a signal given as samples, e.g. a worst case computed elsewhere);
* **reading** — the fault changes the *reading* of one sensor, so φ_c depends on the state:
  ``GainDrop`` (reading (1 − δ)·true) and ``Intermittent`` (for random intervals the reading
  drops to zero or holds its last value). They need channel c to be one joint's own sensor:
  column c of F_p (or F_v) must be a unit vector e_j (the default F = I satisfies this).

Every fault is active on ``[start, end)`` (end = ∞ by default) and lists its ``breakpoints``,
the times where it switches, so that the integrator restarts there instead of stepping over a
jump. Random faults (``Noise``, ``Intermittent.random``) are drawn once, when they are built,
from an explicit seed: a fault object is a fixed, reproducible signal.

Units: φ_p in rad or m, φ_v in rad/s or m/s (the joint's own unit), times in s.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import numpy as np

from .channels import channel_index, channel_name, reading_joints

__all__ = ["ADDITIVE_KINDS", "Bias", "FAULT_KINDS", "Fault", "GainDrop", "Intermittent",
           "Noise", "READING_KINDS", "Ramp", "Samples", "Scenario", "Spike", "channel_index",
           "channel_name", "reading_joints"]

def _finite(name: str, value, positive: bool = False, nonnegative: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TypeError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if positive and v <= 0:
        raise ValueError(f"{name} must be positive, got {value!r}")
    if nonnegative and v < 0:
        raise ValueError(f"{name} must be non-negative, got {value!r}")
    return v


@dataclasses.dataclass(frozen=True)
class Fault:
    """Base: one fault on channel ``channel`` (an index into φ), active on [start, end)."""

    channel: int
    start: float = 0.0
    end: float = math.inf

    kind: ClassVar[str] = "fault"
    reading: ClassVar[bool] = False  # True: the fault acts on a sensor's reading (state-dependent)

    def __post_init__(self):
        if isinstance(self.channel, bool) or not isinstance(self.channel, (int, np.integer)) \
                or self.channel < 0:
            raise ValueError(f"channel must be a non-negative channel index, got {self.channel!r}")
        object.__setattr__(self, "channel", int(self.channel))
        object.__setattr__(self, "start", _finite("start", self.start, nonnegative=True))
        end = self.end
        if isinstance(end, bool) or not isinstance(end, (int, float, np.floating, np.integer)) \
                or math.isnan(float(end)):
            raise TypeError(f"end must be a number of seconds, got {end!r}")
        if float(end) <= self.start:
            raise ValueError(f"end must be after start = {self.start:g} s, got {end!r}")
        object.__setattr__(self, "end", float(end))

    def active(self, t):
        """Where the fault is switched on: bool array shaped like t."""
        t = np.asarray(t, dtype=np.float64)
        return (t >= self.start) & (t < self.end)

    def breakpoints(self) -> tuple[float, ...]:
        """Times (s) where the signal or its first derivative jumps."""
        return tuple(v for v in (self.start, self.end) if math.isfinite(v) and v > 0.0)

    def params(self) -> dict:
        """The fault's parameters, JSON-ready (for result files)."""
        out = {"kind": self.kind}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                value = value.tolist()
            elif isinstance(value, tuple):
                value = [list(v) if isinstance(v, tuple) else v for v in value]
            if isinstance(value, float) and math.isinf(value):
                value = None
            out[f.name] = value
        return out


@dataclasses.dataclass(frozen=True)
class Bias(Fault):
    """Constant offset: φ_c(t) = value on [start, end)."""

    value: float = 0.0
    kind: ClassVar[str] = "bias"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "value", _finite("value", self.value))

    def signal(self, t):
        return np.where(self.active(t), self.value, 0.0)


@dataclasses.dataclass(frozen=True)
class Ramp(Fault):
    """Drift: φ_c(t) = rate·(t − start) on [start, end), zero outside (units per second)."""

    rate: float = 0.0
    kind: ClassVar[str] = "ramp"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "rate", _finite("rate", self.rate))

    def signal(self, t):
        t = np.asarray(t, dtype=np.float64)
        return np.where(self.active(t), self.rate * (t - self.start), 0.0)


@dataclasses.dataclass(frozen=True)
class Spike(Fault):
    """A rectangular pulse: φ_c(t) = amplitude on [start, start + width)."""

    amplitude: float = 0.0
    width: float = 0.005
    kind: ClassVar[str] = "spike"

    def __post_init__(self):
        width = _finite("width", self.width, positive=True)
        start = _finite("start", self.start, nonnegative=True)
        if not math.isinf(self.end) and self.end != start + width:
            raise ValueError(f"a spike ends at start + width = {start + width:g} s; give its width, "
                             f"not end = {self.end!r}")
        object.__setattr__(self, "end", start + width)
        super().__post_init__()
        object.__setattr__(self, "width", width)
        object.__setattr__(self, "amplitude", _finite("amplitude", self.amplitude))

    def signal(self, t):
        return np.where(self.active(t), self.amplitude, 0.0)


@dataclasses.dataclass(frozen=True)
class Noise(Fault):
    """Band-limited noise of standard deviation ``sigma`` and bandwidth ``bandwidth`` (Hz).

    A random-phase multisine: φ_c(t) = σ √(2/K) Σ_k cos(2π f_k (t − start) + θ_k), with K =
    ``components`` frequencies f_k drawn uniformly from (0, bandwidth] and phases θ_k uniformly
    from [0, 2π), both from ``seed``. Its spectrum is zero above the bandwidth, its mean square
    over a long window is σ², and it is smooth, so the integrator needs no breakpoints inside.
    """

    sigma: float = 0.0
    bandwidth: float = 20.0
    seed: int = 0
    components: int = 64
    kind: ClassVar[str] = "noise"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "sigma", _finite("sigma", self.sigma, nonnegative=True))
        object.__setattr__(self, "bandwidth", _finite("bandwidth", self.bandwidth, positive=True))
        for name, low, what in (("seed", 0, "non-negative"), ("components", 1, "positive")):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise ValueError(f"{name} must be a {what} integer, got {v!r}")
            object.__setattr__(self, name, int(v))  # plain int: params() stays JSON-ready

    def frequencies_phases(self) -> tuple[np.ndarray, np.ndarray]:
        """f_k (Hz) and θ_k (rad), each [components], drawn from ``seed``."""
        rng = np.random.default_rng(self.seed)
        f = self.bandwidth * (1.0 - rng.random(self.components))  # (0, bandwidth]
        theta = 2.0 * np.pi * rng.random(self.components)
        return f, theta

    def signal(self, t):
        t = np.asarray(t, dtype=np.float64)
        f, theta = self.frequencies_phases()
        arg = 2.0 * np.pi * np.multiply.outer(t - self.start, f) + theta
        value = self.sigma * math.sqrt(2.0 / self.components) * np.cos(arg).sum(axis=-1)
        return np.where(self.active(t), value, 0.0)


@dataclasses.dataclass(frozen=True)
class Samples(Fault):
    """A signal given as samples (t_i, φ_i), e.g. a worst-case fault replayed from a CSV file.

    ``interpolation = "hold"`` (default) holds φ_i on [t_i, t_{i+1}), the discrete model's
    convention (docs/formulation.md §3); ``"linear"`` interpolates linearly. Before t_0 the signal is
    zero; after the last sample it holds the last value. ``start``/``end`` window it further.
    """

    t: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(1))
    values: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(1))
    interpolation: str = "hold"
    source: str = ""
    kind: ClassVar[str] = "samples"

    def __post_init__(self):
        super().__post_init__()
        t = np.asarray(self.t, dtype=np.float64).reshape(-1)
        values = np.asarray(self.values, dtype=np.float64).reshape(-1)
        if t.size < 1 or t.shape != values.shape:
            raise ValueError(f"samples need as many times as values (at least one), got "
                             f"{t.size} times and {values.size} values")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(values))):
            raise ValueError("samples must be finite numbers (no NaN or inf)")
        if np.any(np.diff(t) <= 0):
            raise ValueError("sample times must be strictly increasing")
        if self.interpolation not in ("hold", "linear"):
            raise ValueError(f"interpolation must be 'hold' or 'linear', got {self.interpolation!r}")
        t.setflags(write=False)
        values.setflags(write=False)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "values", values)

    def signal(self, t):
        t = np.asarray(t, dtype=np.float64)
        if self.interpolation == "linear":
            value = np.interp(t, self.t, self.values)
        else:
            i = np.searchsorted(self.t, t, side="right") - 1
            value = self.values[np.clip(i, 0, None)]
        value = np.where(t >= self.t[0], value, 0.0)
        return np.where(self.active(t), value, 0.0)

    def breakpoints(self) -> tuple[float, ...]:
        inside = self.t[(self.t > self.start) & (self.t < self.end)]
        return tuple(sorted(set(super().breakpoints()) | {float(v) for v in inside if v > 0}))

    def params(self) -> dict:
        return {"kind": self.kind, "channel": self.channel, "start": self.start,
                "end": None if math.isinf(self.end) else self.end, "samples": int(self.t.size),
                "interpolation": self.interpolation, "source": self.source}


@dataclasses.dataclass(frozen=True)
class GainDrop(Fault):
    """Sensor gain drop: the reading is (1 − δ)·true on [start, end) (δ = ``delta``, |δ| ≤ 1)."""

    delta: float = 0.0
    kind: ClassVar[str] = "gain_drop"
    reading: ClassVar[bool] = True

    def __post_init__(self):
        super().__post_init__()
        d = _finite("delta", self.delta)
        if abs(d) > 1.0:
            raise ValueError(f"delta must lie in [-1, 1] (reading (1 - delta)·true), got {d!r}")
        object.__setattr__(self, "delta", d)


@dataclasses.dataclass(frozen=True)
class Intermittent(Fault):
    """Intermittent connection: on each interval of ``intervals`` the reading drops to zero
    (``mode = "zero"``) or holds the value it had when the interval began (``"hold"``).

    ``intervals`` is a tuple of disjoint (a, b) pairs, a < b, sorted; the fault acts on their
    intersection with [start, end).
    :meth:`random` draws them as an alternating renewal process: a connected stretch of
    exponential length (mean 1/``rate``), then a dropout of exponential length (mean
    ``duration``), and so on; so dropouts come a little less often than ``rate`` per second.
    """

    mode: str = "zero"
    intervals: tuple = ()
    kind: ClassVar[str] = "intermittent"
    reading: ClassVar[bool] = True

    def __post_init__(self):
        super().__post_init__()
        if self.mode not in ("zero", "hold"):
            raise ValueError(f"mode must be 'zero' or 'hold', got {self.mode!r}")
        pairs = []
        for item in self.intervals:
            try:
                a, b = (float(v) for v in item)
            except (TypeError, ValueError):
                raise ValueError(f"intervals must be pairs [a, b] of seconds, got {item!r}") from None
            if not (math.isfinite(a) and math.isfinite(b) and a < b):
                raise ValueError(f"each interval [a, b] needs finite a < b, got {item!r}")
            pairs.append((a, b))
        pairs.sort()
        for (a0, b0), (a1, b1) in zip(pairs, pairs[1:]):
            if a1 < b0:
                raise ValueError(f"intervals must not overlap, got [{a0}, {b0}] and [{a1}, {b1}]")
        object.__setattr__(self, "intervals", tuple(pairs))

    @classmethod
    def random(cls, channel: int, *, mode: str, rate: float, duration: float, seed: int,
               t_f: float, start: float = 0.0, end: float = math.inf) -> "Intermittent":
        """Dropouts in [start, min(end, t_f)), from ``seed`` (see the class docstring)."""
        rate = _finite("rate", rate, positive=True)
        duration = _finite("duration", duration, positive=True)
        rng = np.random.default_rng(seed)
        stop = min(end, t_f)
        intervals, t = [], float(start)
        while True:
            t += rng.exponential(1.0 / rate)
            if t >= stop:
                break
            b = min(t + rng.exponential(duration), stop)
            intervals.append((t, b))
            t = b
        return cls(channel=channel, start=start, end=end, mode=mode, intervals=tuple(intervals))

    def active(self, t):
        t = np.asarray(t, dtype=np.float64)
        on = np.zeros(t.shape, dtype=bool)
        for a, b in self.intervals:
            on |= (t >= a) & (t < b)
        return on & super().active(t)

    def first_active(self) -> float | None:
        """The first time a dropout is in force (None if no interval meets [start, end))."""
        hits = [max(a, self.start) for a, b in self.intervals if max(a, self.start) < min(b, self.end)]
        return min(hits) if hits else None

    def breakpoints(self) -> tuple[float, ...]:
        times = {v for pair in self.intervals for v in pair}
        return tuple(sorted(v for v in times | set(super().breakpoints()) if v > 0))


FAULT_KINDS: dict[str, type[Fault]] = {
    cls.kind: cls for cls in (Bias, Ramp, Spike, Noise, Samples, GainDrop, Intermittent)}
ADDITIVE_KINDS = tuple(k for k, c in FAULT_KINDS.items() if not c.reading)
READING_KINDS = tuple(k for k, c in FAULT_KINDS.items() if c.reading)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A named set of faults acting together, with the class it is reported under.

    Attributes:
        name: unique within a scenario set.  fault_class: e.g. "bias" (table grouping).
        faults: the faults (empty = fault-free).
    """

    name: str
    fault_class: str
    faults: tuple[Fault, ...] = ()

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"a scenario needs a non-empty name, got {self.name!r}")
        object.__setattr__(self, "faults", tuple(self.faults))
        for fault in self.faults:
            if not isinstance(fault, Fault):
                raise TypeError(f"scenario {self.name!r}: faults must be Fault objects, got {fault!r}")

    def onset(self) -> float:
        """The earliest time a fault is active (0 for a fault-free scenario), s."""
        starts = [f.first_active() if isinstance(f, Intermittent) else f.start
                  for f in self.faults]
        starts = [t for t in starts if t is not None]
        return min(starts) if starts else 0.0

    def breakpoints(self, t_f: float) -> tuple[float, ...]:
        """All switching times in (0, t_f), sorted."""
        times = {v for f in self.faults for v in f.breakpoints()}
        return tuple(sorted(v for v in times if 0.0 < v < t_f))
