"""The falsifier's fault space: cosine series squashed into the certificate's local region.

    FaultBasis(problem, peaks, box, terms=6, spacing=8).decode(y) -> (A [n_phi, K], δ [3n])

Per fault channel c, with T = t_f and the region's peak p_c = max_i |φ*_ic|,

    φ_c(t) = p_c (tanh Ŝ_c / Ŝ_c) s_c(t),    s_c(t) = Σ_{k<K} y_ck cos(π k t / T),

at k/(2T) Hz, the highest term's half-period T/(K − 1) at least ``spacing`` steps τ: band
limited, no grid-scale content. Ŝ_c ≥ max_t |s_c(t)| is guaranteed (the maximum on
512(K − 1) + 1 points divided by 1 − (K − 1)π/1024: Bernstein's inequality, |s'| ≤ (K − 1)
max|s| in θ = πt/T, for a trigonometric polynomial of degree K − 1), so the radial squash keeps
max_t |φ_c(t)| < p_c for every y. The offset is δ_j = b_j tanh(y_j). ‖φ‖² = Σ_c T(a_c0² +
½ Σ_{k≥1} a_ck²) in closed form (a: the amplitudes A). :class:`CosineTerm` hands the series to
the simulator's fault bank as one-component multisines, evaluated for a whole batch at once.
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import numpy as np

from ..evaluation.faults import Noise, Scenario

__all__ = ["CosineTerm", "FaultBasis"]

_GRID = 512  # points per degree of the grid that bounds max |s_c| (Ŝ/max ≤ 1/(1 − π/1024))


@dataclasses.dataclass(frozen=True)
class CosineTerm(Noise):
    """φ_c(t) = a cos(2π f t) on channel ``channel``: a one-component multisine at a fixed
    frequency f (Hz) and phase (0 for a ≥ 0, π for a < 0), so that the fault bank evaluates all
    terms of all systems of a batch in one vectorised call (its multisine path)."""

    frequency: float = 0.0
    amplitude: float = 0.0
    kind: ClassVar[str] = "cosine"

    def __post_init__(self):
        f, a = float(self.frequency), float(self.amplitude)
        if not (math.isfinite(f) and f >= 0 and math.isfinite(a)):
            raise ValueError(f"a cosine term needs a finite frequency ≥ 0 and a finite "
                             f"amplitude, got {self.frequency!r}, {self.amplitude!r}")
        object.__setattr__(self, "sigma", abs(a) / math.sqrt(2.0))  # Noise: amp = σ√(2/1)
        object.__setattr__(self, "components", 1)
        object.__setattr__(self, "bandwidth", max(f, 1.0))
        super().__post_init__()

    def frequencies_phases(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([float(self.frequency)]), np.array([0.0 if self.amplitude >= 0 else np.pi])



class FaultBasis:
    """The map y [dim] -> (amplitudes A [n_phi, K] in φ's units, δ [3n]) of the module docstring.

    Args: problem: its horizon (T, τ, N) and fault channels.  peaks: [n_phi] p_c ≥ 0.
    box: [3n] b_j ≥ 0 (zeros: δ ≡ 0).  terms: K wanted (fewer if the half-period T/(K − 1)
    would be shorter than ``spacing`` steps τ).
    """

    def __init__(self, problem, peaks, box, terms: int = 6, spacing: float = 8.0):
        h = problem.horizon
        self.T, self.tau, self.N = float(h.t_f), float(h.tau), int(h.N)
        self.peaks = np.asarray(peaks, dtype=np.float64).reshape(-1)
        self.box = np.asarray(box, dtype=np.float64).reshape(-1)
        self.K = int(min(terms, 1 + math.floor(self.N / spacing)))
        self.frequencies = np.arange(self.K) / (2.0 * self.T)  # Hz
        self.channels = np.flatnonzero(self.peaks > 0)
        self.offsets = np.flatnonzero(self.box > 0)
        self.n_phi, self.n_x = self.peaks.size, self.box.size
        self.dim = self.channels.size * self.K + self.offsets.size
        M = _GRID * max(self.K - 1, 1)
        self._cos = np.cos(np.outer(np.linspace(0.0, np.pi, M + 1), np.arange(self.K)))
        self._slack = 1.0 - (self.K - 1) * np.pi / (2 * M)

    @property
    def half_period(self) -> float:
        """The highest term's half-period T/(K − 1), s (T for K = 1)."""
        return self.T / max(self.K - 1, 1)

    def bound_peak(self, y) -> np.ndarray:
        """Ŝ [rows] ≥ max_t |s(t)| for coefficient rows y [rows, K]."""
        y = np.atleast_2d(y)
        if self.K == 1:
            return np.abs(y[:, 0])
        return np.abs(y @ self._cos.T).max(axis=1) / self._slack

    def decode(self, y) -> tuple[np.ndarray, np.ndarray]:
        """(A [n_phi, K], δ [3n]) of y [dim]: the squashes of the module docstring."""
        y = np.asarray(y, dtype=np.float64)
        A = np.zeros((self.n_phi, self.K))
        Y = y[: self.channels.size * self.K].reshape(self.channels.size, self.K)
        S = self.bound_peak(Y) if Y.size else np.zeros(0)
        shrink = np.where(S > 1e-12, np.tanh(S) / np.where(S > 1e-12, S, 1.0), 1.0)
        A[self.channels] = self.peaks[self.channels, None] * shrink[:, None] * Y
        delta = np.zeros(self.n_x)
        delta[self.offsets] = self.box[self.offsets] * np.tanh(y[self.channels.size * self.K:])
        return A, delta

    def encode(self, phi=None, delta=None) -> np.ndarray:
        """y whose decoding is φ [N, n_phi] (on t_i = iτ) projected on the basis by least
        squares and δ [3n] (each pulled inside 95 % of its region first)."""
        y = np.zeros(self.dim)
        if phi is not None and self.channels.size:
            t = np.arange(self.N) * self.tau
            basis = np.cos(np.pi * np.outer(t, np.arange(self.K)) / self.T)
            target = np.asarray(phi, dtype=np.float64)[:, self.channels] / self.peaks[self.channels]
            Y = np.linalg.lstsq(basis, target, rcond=None)[0].T  # [channels, K]
            S = self.bound_peak(Y)
            scale = np.where(S > 0.95, 0.95 / np.where(S > 0, S, 1.0), 1.0)
            Y, S = Y * scale[:, None], S * scale
            grow = np.where(S > 1e-12, np.arctanh(S) / np.where(S > 1e-12, S, 1.0), 1.0)
            y[: Y.size] = (Y * grow[:, None]).reshape(-1)
        if delta is not None and self.offsets.size:
            d = np.asarray(delta, dtype=np.float64)[self.offsets] / self.box[self.offsets]
            y[self.channels.size * self.K:] = np.arctanh(np.clip(d, -0.95, 0.95))
        return y

    def signal(self, A, t) -> np.ndarray:
        """φ(t) [T, n_phi] for amplitudes A [n_phi, K] and times t [T] (s)."""
        return np.cos(2.0 * np.pi * np.outer(np.asarray(t, dtype=np.float64),
                                             self.frequencies)) @ np.asarray(A).T

    def phi2(self, A) -> float:
        """‖φ‖²_L2 over [0, T] in closed form: Σ_c T(a_c0² + ½ Σ_{k≥1} a_ck²)."""
        A = np.asarray(A)
        return float(self.T * (np.sum(A[:, 0] ** 2) + 0.5 * np.sum(A[:, 1:] ** 2)))

    def scenario(self, A, name: str) -> Scenario:
        faults = tuple(CosineTerm(c, frequency=float(self.frequencies[k]), amplitude=float(A[c, k]))
                       for c in range(self.n_phi) for k in range(self.K) if A[c, k] != 0.0)
        return Scenario(name, "falsification", faults)

    def describe(self) -> dict:
        return {"kind": "cosine series", "terms": self.K, "T": self.T,
                "frequencies_hz": self.frequencies, "half_period_s": self.half_period,
                "half_period_steps": self.half_period / self.tau,
                "channels": self.channels, "offsets": self.offsets, "dimension": self.dim,
                "peaks": self.peaks, "delta_box": self.box}
