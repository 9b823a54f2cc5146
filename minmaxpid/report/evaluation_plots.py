"""Figures of an evaluation under sensor faults (a leaf: it draws, it computes nothing).

    plot_scenario_responses(responses, path)     q̂_j(t) per gain set, one panel per joint, and
                                                 the scenario's nonzero fault signals φ_c(t)
    plot_montecarlo(samples, path)               one box per gain set for each scalar metric
    plot_montecarlo_by_class(samples, classes, path)   ‖q̂‖_L2 and ‖z−z⁰‖²/‖φ‖² per class
    plot_replay(replay, path)                    a replayed worst case: continuous against
                                                 discrete q̂_j, and the state difference

``samples`` is the per-sample table of evaluation.json's Monte Carlo: gain set -> metric key ->
one value per sample (None where the run has no value: unbounded, or never settled). Gain sets
keep one colour in every figure (their order). Conventions as :mod:`.plots`: a
:class:`~matplotlib.figure.Figure` on an Agg canvas (no pyplot), saved at 150 dpi.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from ..evaluation.metrics import METRICS
from .plots import DPI, _joint_label, _units

if TYPE_CHECKING:
    from ..evaluation.simulator import Response
    from ..validation import Replay

__all__ = ["COLOURS", "plot_montecarlo", "plot_montecarlo_by_class", "plot_replay",
           "plot_scenario_responses"]

#: One colour per gain set, in order (matplotlib's tab10, cycled with line styles beyond 10).
COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")
_STYLES = ("-", "--", ":", "-.")
#: A metric whose data span more than this ratio (2 decades) is drawn on a log axis.
LOG_SPAN = 100.0


def _style(i: int) -> dict:
    return dict(color=COLOURS[i % len(COLOURS)],
                linestyle=_STYLES[(i // len(COLOURS)) % len(_STYLES)], linewidth=1.3)


def _figure(rows: int, cols: int, title: str, sharex: bool, height: float = 2.1,
            fixed: bool = False):
    """A figure of rows × cols panels. ``fixed``: margins set in inches instead of by the
    constrained layout engine, which doubles the time to save a figure; for the per-scenario
    figures, whose labels are short and alike (an evaluation writes one per scenario)."""
    size = (7.0 if cols == 1 else 5.2 * cols, 0.9 + height * rows)
    fig = Figure(figsize=size, dpi=DPI, layout=None if fixed else "constrained")
    FigureCanvasAgg(fig)  # an explicit canvas: no pyplot, no global backend switch
    axes = fig.subplots(rows, cols, sharex=sharex, squeeze=False)
    if fixed:
        fig.subplots_adjust(left=0.85 / size[0], right=1 - 0.2 / size[0], top=1 - 0.7 / size[1],
                            bottom=0.55 / size[1], hspace=0.3)
    if title:
        fig.suptitle(title, fontsize=12, fontweight="bold")
    for ax in axes.flat:
        ax.grid(True, which="major", alpha=0.35, linewidth=0.6)
        ax.tick_params(labelsize=8.5)
    return fig, axes


def _save(fig: Figure, path: str | os.PathLike) -> Figure:
    fig.savefig(os.fspath(path), dpi=DPI)
    return fig


def plot_scenario_responses(responses: Mapping[str, "Response"], path: str | os.PathLike, *,
                            joint_types: Sequence[str] | None = None,
                            channel_labels: Sequence[str] | None = None,
                            title: str = "Position errors under a fault scenario") -> Figure:
    """q̂_j(t) = q_j − q_dj of every gain set (one colour each), one panel per joint, and below
    them the fault signals φ_c(t) of the first gain set's run, nonzero channels only.

    A run that left the simulator's bound is drawn up to where it stopped, and the y-axis is
    scaled to the bounded runs (it is named "unbounded" in the legend).

    Args:
        responses: gain set name -> Response (t [T] s, q_hat [T, n], phi [T, n_phi]).
        path: where to save the PNG.  joint_types: per joint, for the units (rad or m).
        channel_labels: per fault channel, e.g. "p1 (rad)" (default "c1", "c2", ...).
    """
    items = list(responses.items())
    if not items:
        raise ValueError("responses must hold at least one gain set's response, got none")
    first = items[0][1]
    n, n_phi = first.n, first.phi.shape[1]
    units = _units(joint_types, n, 0)
    labels = list(channel_labels) if channel_labels is not None else [
        f"c{c + 1}" for c in range(n_phi)]
    fig, axes = _figure(n + 1, 1, title, sharex=True, fixed=True)
    for j, ax in enumerate(axes[:n, 0]):
        ax.axhline(0.0, color="0.3", linewidth=0.8)
        limits = []
        for i, (name, resp) in enumerate(items):
            label = name if resp.bounded else f"{name} ({resp.status} at t = {resp.t_end:.3g} s)"
            ax.plot(resp.t, resp.q_hat[:, j], label=label, **_style(i))
            if resp.bounded:
                limits += [resp.q_hat[:, j].min(), resp.q_hat[:, j].max()]
        if limits and len(limits) < 2 * len(items):  # an unbounded run would flatten the rest
            lo, hi = min(limits), max(limits)
            pad = 0.05 * (hi - lo) or 1e-3
            ax.set_ylim(lo - pad, hi + pad)
        ax.set_ylabel(f"$\\hat q_{{{j + 1}}}$ ({units[j]})", fontsize=9.5)
        ax.set_title(_joint_label(j, joint_types), fontsize=9.5, loc="left")
        ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
    ax = axes[n, 0]
    active = [c for c in range(n_phi) if np.any(first.phi[:, c] != 0.0)]
    ax.axhline(0.0, color="0.3", linewidth=0.8)
    for i, c in enumerate(active):
        ax.plot(first.t, first.phi[:, c], label=f"$\\varphi$ {labels[c]}",
                color=COLOURS[(i + 3) % len(COLOURS)], linewidth=1.1)
    if active:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.9, ncol=min(3, len(active)))
    else:
        ax.text(0.5, 0.5, "no fault signal (φ = 0)", transform=ax.transAxes, ha="center",
                va="center", fontsize=9, color="0.35")
    ax.set_ylabel("$\\varphi$", fontsize=9.5)
    ax.set_title(f"fault signals of the {items[0][0]!r} run (nonzero channels)", fontsize=9.5,
                 loc="left")
    ax.set_xlabel("time t (s)", fontsize=9.5)
    ax.margins(x=0.0)
    fig.align_ylabels()
    return _save(fig, path)


def _values(samples: Mapping[str, Mapping[str, Sequence]], name: str, key: str,
            mask: Sequence[bool] | None = None) -> np.ndarray:
    column = samples[name][key]
    return np.array([v for i, v in enumerate(column) if v is not None
                     and (mask is None or mask[i])], dtype=np.float64)


def _scale(ax, data: Sequence[np.ndarray]) -> None:
    """A log axis when the values span more than LOG_SPAN: "log" when all are positive,
    "symlog" (linear within the smallest tenth of |values|) when some are ≤ 0 (the ratio)."""
    values = np.concatenate([d for d in data if d.size] or [np.zeros(0)])
    size = np.abs(values[values != 0.0])
    if not size.size or size.max() / size.min() <= LOG_SPAN:
        return
    if values.min() > 0.0:
        ax.set_yscale("log")
    else:
        ax.set_yscale("symlog", linthresh=float(np.percentile(size, 10)))


def _empty(ax, data: Sequence[np.ndarray]) -> None:
    if not any(d.size for d in data):
        ax.text(0.5, 0.5, "no values (unbounded, or not settled by t_f)",
                transform=ax.transAxes, ha="center", va="center", fontsize=9, color="0.35")


def _boxes(ax, data: Sequence[np.ndarray], positions, width: float, start: int = 0) -> None:
    """Box plots of the non-empty columns, filled with the gain sets' colours."""
    keep = [(i, d, p) for i, (d, p) in enumerate(zip(data, positions)) if d.size]
    if not keep:
        return
    for d, p in zip(data, positions):
        if not d.size:  # say so where the box would be: an empty slot reads as missing data
            ax.text(p, 0.5, "no values", transform=ax.get_xaxis_transform(), ha="center",
                    va="center", rotation=90, fontsize=8, color="0.35")
    parts = ax.boxplot([d for _, d, _ in keep], positions=[p for _, _, p in keep], widths=width,
                       patch_artist=True, showfliers=True, manage_ticks=False,
                       medianprops=dict(color="black", linewidth=1.2),
                       flierprops=dict(marker=".", markersize=3, alpha=0.6))
    for (i, _, _), box in zip(keep, parts["boxes"]):
        box.set_facecolor(COLOURS[(start + i) % len(COLOURS)])
        box.set_alpha(0.75)


def plot_montecarlo(samples: Mapping[str, Mapping[str, Sequence]], path: str | os.PathLike, *,
                    title: str = "Monte Carlo: distribution of each metric") -> Figure:
    """One panel per scalar metric of :data:`METRICS`, one box per gain set (median, quartiles,
    whiskers at 1.5 IQR, outliers as dots); log scale where the data span over 2 decades."""
    names = list(samples)
    keys = list(METRICS)
    cols = 2
    rows = math.ceil(len(keys) / cols)
    fig, axes = _figure(rows, cols, title, sharex=False, height=2.3)
    for ax, key in zip(axes.flat, keys):
        label, unit, _ = METRICS[key]
        data = [_values(samples, name, key) for name in names]
        _boxes(ax, data, range(len(names)), 0.6)
        _scale(ax, data)
        _empty(ax, data)
        missing = sum(len(samples[name][key]) - d.size for name, d in zip(names, data))
        ax.set_title(label + (f", {unit}" if unit else "")
                     + (f" — {missing} runs without a value" if missing else ""),
                     fontsize=9.5, loc="left")
        ax.set_xticks(range(len(names)), names, fontsize=8, rotation=15 if len(names) > 3 else 0)
        ax.set_xlim(-0.6, len(names) - 0.4)
    for ax in list(axes.flat)[len(keys):]:
        ax.set_visible(False)
    return _save(fig, path)


def plot_montecarlo_by_class(samples: Mapping[str, Mapping[str, Sequence]],
                             classes: Sequence[str], path: str | os.PathLike, *,
                             title: str = "Monte Carlo by fault class") -> Figure:
    """‖q̂‖_L2 and the gain ‖z−z⁰‖²/‖φ‖² for each fault class, the gain sets' boxes side by side.

    Args:
        samples: as :func:`plot_montecarlo`.  classes: the fault class of each sample.
    """
    names = list(samples)
    groups = list(dict.fromkeys(classes))
    width = 0.8 / max(1, len(names))
    fig, axes = _figure(2, 1, title, sharex=True, height=2.8)
    for ax, key in zip(axes[:, 0], ("q_hat_l2", "incremental_gain")):
        label, unit, _ = METRICS[key]
        every = []
        for g, cls in enumerate(groups):
            mask = [c == cls for c in classes]
            data = [_values(samples, name, key, mask) for name in names]
            every += data
            offsets = [g - 0.4 + width * (i + 0.5) for i in range(len(names))]
            _boxes(ax, data, offsets, 0.85 * width)
        _scale(ax, every)
        _empty(ax, every)
        ax.set_ylabel(label + (f", {unit}" if unit else ""), fontsize=9.5)
        ax.set_xlim(-0.6, len(groups) - 0.4)
    axes[0, 0].legend(handles=[Patch(facecolor=COLOURS[i % len(COLOURS)], alpha=0.75, label=n)
                               for i, n in enumerate(names)], fontsize=8, loc="upper right")
    axes[1, 0].set_xticks(range(len(groups)), groups, fontsize=9)
    axes[1, 0].set_xlabel("fault class", fontsize=9.5)
    return _save(fig, path)


def plot_replay(rep: "Replay", path: str | os.PathLike, *,
                joint_types: Sequence[str] | None = None,
                title: str = "Worst case replayed") -> Figure:
    """q̂_j of a replayed worst case, continuous (line) and discrete (dashed), one panel per
    joint, and below them the largest state difference on the grid (log scale).

    Args: rep: a :class:`~minmaxpid.validation.Replay` (t [N+1], x_discrete, x_continuous
    [N+1, 3n], error [N+1]).  path: the PNG.  joint_types: for the units (rad or m).
    """
    n = rep.x_discrete.shape[1] // 3
    units = _units(joint_types, n, 0)
    fig, axes = _figure(n + 1, 1, title, sharex=True)
    for j, ax in enumerate(axes[:n, 0]):
        ax.plot(rep.t, rep.x_continuous[:, j], label="continuous (SciPy DOP853)", **_style(0))
        ax.plot(rep.t, rep.x_discrete[:, j], label=f"discrete (φ* read as {rep.interpolation})",
                **{**_style(3), "linestyle": "--", "linewidth": 0.9})
        ax.set_ylabel(f"$\\hat q_{{{j + 1}}}$ ({units[j]})", fontsize=9.5)
        ax.set_title(_joint_label(j, joint_types), fontsize=9.5, loc="left")
        if j == 0:
            ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
    ax = axes[n, 0]
    ax.semilogy(rep.t, np.maximum(rep.error, 1e-16), **_style(2))
    ax.set_ylabel("max $|\\Delta x|$", fontsize=9.5)
    ax.set_xlabel("time t (s)", fontsize=9.5)
    ax.margins(x=0.0)
    fig.align_ylabels()
    return _save(fig, path)
