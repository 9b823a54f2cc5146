"""Metrics of a continuous response under a fault (definitions also in docs/evaluation.md).

For a response on [0, t_f] (q̂ = q − q_d, u the PID torque (13), τ_a the applied torque (11),
φ the fault signals, z = (Q^½ q̂, R^½ u) with the problem's weights):

* ``q_hat_l2``, ``u_l2``, ``phi_l2`` — L2 norms √∫‖·‖² dt (and per joint / channel), from the
  energies the integrator carries (exact to its tolerance);
* ``ratio`` — (‖z‖² − ‖z‖²_{φ=0}) / ‖φ‖², the cost the fault adds per unit fault energy over
  the fault-free run of the same gains; None without a fault. It contains the cross term
  2⟨z⁰, z − z⁰⟩, linear in φ, so it can be negative and grows like 1/‖φ‖ for small faults;
* ``incremental_gain`` — ‖z − z⁰‖² / ‖φ‖², with z⁰ the fault-free response: the squared
  L2 gain from the fault to the deviation it causes (≥ 0; the quantity an L2-gain bound about
  the nominal motion limits); None without a fault;
* ``peak_error`` — max |q̂_j(t)| for t ≥ the fault's onset (the whole horizon without a fault),
  refined between samples on the integrator's dense output;
* ``settling_time`` — the first t after which |q̂_j| stays within 2 % of |q̂_j(0)| up to t_f,
  located between samples by root finding; None when not settled by t_f or q̂_j(0) = 0;
* ``steady_state_error`` — |q̂_j(t_f)|, the error left at the end of the horizon;
* ``peak_torque`` — max |τ_a,j(t)| for t ≥ the onset, over the samples (both sides of every
  breakpoint);
* ``bounded`` — the state stayed within the simulator's bound for the whole horizon.

Scalar summaries for tables take the worst joint (``*_max``). A response that is not bounded
has None for every number (its run is cut off, so its norms would flatter it).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from .simulator import Response

__all__ = ["METRICS", "SETTLING_BAND", "response_metrics"]

SETTLING_BAND = 0.02
#: Scalar metrics of the tables: key -> (label, unit hint, lower is better?)
METRICS = {
    "q_hat_l2": ("‖q̂‖_L2", "", True),
    "u_l2": ("‖u‖_L2", "", True),
    "phi_l2": ("‖φ‖_L2", "", None),  # a property of the fault, not a merit of the gains
    "ratio": ("Δ‖z‖²/‖φ‖²", "", True),
    "incremental_gain": ("‖z−z⁰‖²/‖φ‖²", "", True),
    "peak_error_max": ("peak |q̂|", "", True),
    "settling_time_max": ("settling (2 %)", "s", True),
    "steady_state_error_max": ("|q̂(t_f)|", "", True),
    "peak_torque_max": ("peak |τ|", "", True),
}


def _refined_peak(resp: Response, j: int, i: int) -> float:
    """max |q̂_j| near sample i, on the dense output, within the samples' segment."""
    t = resp.t
    value = abs(resp.q_hat[i, j])
    if i == 0 or i == t.size - 1 or not (t[i - 1] < t[i] < t[i + 1]):
        return value  # at an end or a breakpoint: the sample is the peak

    def neg(s):
        return -abs(resp.q_hat_at(s)[j])
    res = minimize_scalar(neg, bounds=(t[i - 1], t[i + 1]), method="bounded",
                          options={"xatol": 1e-12 * max(1.0, t[-1])})
    return max(value, -float(res.fun))


def _peaks(resp: Response, onset: float) -> list[float]:
    mask = resp.t >= onset
    idx = np.flatnonzero(mask)
    out = []
    for j in range(resp.n):
        i = idx[np.argmax(np.abs(resp.q_hat[idx, j]))]
        out.append(float(_refined_peak(resp, j, int(i))))
    return out


def _settling(resp: Response, band: float) -> list[float | None]:
    out: list[float | None] = []
    t = resp.t
    for j in range(resp.n):
        e = resp.q_hat[:, j]
        width = band * abs(e[0])
        outside = np.flatnonzero(~(np.abs(e) <= width))
        if width == 0.0 or (outside.size and outside[-1] == t.size - 1):
            out.append(None)
        elif not outside.size:
            out.append(float(t[0]))
        else:
            i = int(outside[-1])
            if t[i + 1] == t[i]:
                out.append(float(t[i + 1]))  # it entered the band at a breakpoint jump
            else:
                f = lambda s: abs(resp.q_hat_at(s)[j]) - width  # noqa: E731
                out.append(float(brentq(f, t[i], t[i + 1], xtol=1e-13, rtol=1e-14))
                           if f(t[i]) > 0 > f(t[i + 1]) else float(t[i + 1]))
    return out


def _worst(values) -> float | None:
    """The largest entry; None if any entry is None (a joint that never settled)."""
    if any(v is None for v in values):
        return None
    return float(max(values))


def response_metrics(resp: Response, *, z2_nominal: float | None = None,
                     onset: float | None = None, band: float = SETTLING_BAND) -> dict:
    """The metrics of the module docstring for one response.

    Args:
        resp: a simulated response.  z2_nominal: ‖z‖² of the fault-free run with the same
        gains (for ``ratio``).  onset: start of the peak-error window (default: the
        scenario's onset).  band: settling band, a fraction of |q̂_j(0)|.
    Returns:
        A JSON-ready dict: per-joint lists, scalar ``*_max`` summaries, ``bounded``, ``status``
        and ``reason``.
    """
    out: dict = {"status": resp.status, "reason": resp.reason, "bounded": resp.bounded,
                 "t_end": resp.t_end}
    keys = ("q_hat_l2", "q_hat_l2_joint", "u_l2", "u_l2_joint", "phi_l2", "phi_l2_channel",
            "phi_peak_channel", "z2", "ratio", "incremental_gain", "peak_error", "peak_error_max", "settling_time", "settling_time_max",
            "steady_state_error", "steady_state_error_max", "peak_torque", "peak_torque_max")
    if not resp.bounded:
        out.update({key: None for key in keys})
        return out
    e = resp.energy
    phi2 = float(np.sum(e["phi"]))
    out["q_hat_l2"] = math.sqrt(float(np.sum(e["q_hat"])))
    out["q_hat_l2_joint"] = np.sqrt(e["q_hat"]).tolist()
    out["u_l2"] = math.sqrt(float(np.sum(e["u"])))
    out["u_l2_joint"] = np.sqrt(e["u"]).tolist()
    out["phi_l2"] = math.sqrt(phi2)
    out["phi_l2_channel"] = np.sqrt(e["phi"]).tolist()
    out["phi_peak_channel"] = np.abs(resp.phi).max(axis=0).tolist()  # explains certificate misses
    out["z2"] = float(e["z"])
    out["ratio"] = (None if z2_nominal is None or phi2 == 0.0
                    else (float(e["z"]) - z2_nominal) / phi2)
    out["incremental_gain"] = None if phi2 == 0.0 else float(e["dz"]) / phi2
    onset = resp.scenario.onset() if onset is None else onset
    out["peak_error"] = _peaks(resp, onset)
    out["peak_error_max"] = max(out["peak_error"])
    out["settling_time"] = _settling(resp, band)
    out["settling_time_max"] = _worst(out["settling_time"])
    out["steady_state_error"] = np.abs(resp.q_hat[-1]).tolist()
    out["steady_state_error_max"] = float(np.max(out["steady_state_error"]))
    out["peak_torque"] = np.max(np.abs(resp.tau[resp.t >= onset]), axis=0).tolist()
    out["peak_torque_max"] = float(np.max(out["peak_torque"]))
    return out
