"""Figures of an evaluation under sensor faults (a leaf: it draws, it computes nothing).

    plot_scenario_responses(responses, path)     the fault's effect q̂_j − q̂⁰_j per gain set,
                                                 one panel per joint, and the scenario's
                                                 nonzero fault signals, one panel per unit
    plot_montecarlo(samples, path)               one box per gain set for each merit metric
                                                 (per joint, in the joint's unit)
    plot_montecarlo_by_class(samples, classes, path)   ‖z−z⁰‖²/‖φ‖² and peak |q̂_1| per class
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
from .plots import DPI, _joint_label, _legend_outside, _units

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


def _unit_of(label: str) -> str:
    """"p1 (rad)" -> "rad"; "" when the label names no unit."""
    return label[label.rfind("(") + 1:-1] if label.endswith(")") and "(" in label else ""


def plot_scenario_responses(responses: Mapping[str, "Response"], path: str | os.PathLike, *,
                            joint_types: Sequence[str] | None = None,
                            channel_labels: Sequence[str] | None = None,
                            title: str = "What the fault did to the position errors") -> Figure:
    """The fault's effect q̂_j − q̂⁰_j(t) of every gain set (one colour each; q̂⁰ is the same
    gains' fault-free run, integrated beside it), one panel per joint, and below them the fault
    signals φ_c(t) of the first gain set's run, nonzero channels only, one panel per unit.

    A fault-free scenario (no signal) shows q̂_j itself. A run that left the simulator's bound
    is drawn up to where it stopped, and the y-axis is scaled to the bounded runs (it is named
    "unbounded" in the legend). Legends sit right of the panels, off the data.

    Args:
        responses: gain set name -> Response (t [T] s, q_hat [T, n], q_hat_ref [T, n],
            phi [T, n_phi]).
        path: where to save the PNG.  joint_types: per joint, for the units (rad or m).
        channel_labels: per fault channel, e.g. "p1 (rad)" (default "c1", "c2", ...); channels
            are grouped into one panel per unit in parentheses.
    """
    items = list(responses.items())
    if not items:
        raise ValueError("responses must hold at least one gain set's response, got none")
    first = items[0][1]
    n, n_phi = first.n, first.phi.shape[1]
    units = _units(joint_types, n, 0)
    labels = list(channel_labels) if channel_labels is not None else [
        f"c{c + 1}" for c in range(n_phi)]
    active = [c for c in range(n_phi) if np.any(first.phi[:, c] != 0.0)]
    faulty = bool(active) and all(r.q_hat_ref is not None for _, r in items)
    groups = list(dict.fromkeys(_unit_of(labels[c]) for c in active)) or [None]
    fig, axes = _figure(n + len(groups), 1, title, sharex=True, fixed=True)
    fig.set_size_inches(9.0, fig.get_figheight())
    fig.subplots_adjust(right=1 - 2.1 / 9.0)  # room for the legends, right of the panels
    for j, ax in enumerate(axes[:n, 0]):
        ax.axhline(0.0, color="0.3", linewidth=0.8)
        limits = []
        for i, (name, resp) in enumerate(items):
            label = name if resp.bounded else f"{name} ({resp.status} at t = {resp.t_end:.3g} s)"
            y = resp.q_hat[:, j] - (resp.q_hat_ref[:, j] if faulty else 0.0)
            ax.plot(resp.t, y, label=label, **_style(i))
            if resp.bounded:
                limits += [y.min(), y.max()]
        if limits and len(limits) < 2 * len(items):  # an unbounded run would flatten the rest
            lo, hi = min(limits), max(limits)
            pad = 0.05 * (hi - lo) or 1e-3
            ax.set_ylim(lo - pad, hi + pad)
        symbol = f"\\hat q_{{{j + 1}}}"
        ax.set_ylabel((f"${symbol} - \\hat q^0_{{{j + 1}}}$" if faulty else f"${symbol}$")
                      + f" ({units[j]})", fontsize=9.5)
        ax.set_title(_joint_label(j, joint_types) + (": the fault's effect (faulty − fault-free)"
                                                    if faulty else ""), fontsize=9.5, loc="left")
        if j == 0:
            _legend_outside(ax)
    for g, (ax, unit) in enumerate(zip(axes[n:, 0], groups)):
        ax.axhline(0.0, color="0.3", linewidth=0.8)
        if unit is None:
            ax.text(0.5, 0.5, "no fault signal (φ = 0)", transform=ax.transAxes, ha="center",
                    va="center", fontsize=9, color="0.35")
            ax.set_ylabel("φ", fontsize=9.5)
        else:
            for i, c in enumerate(c for c in active if _unit_of(labels[c]) == unit):
                ax.plot(first.t, first.phi[:, c], label=f"φ {labels[c]}",
                        color=COLOURS[(i + 3) % len(COLOURS)], linewidth=1.1)
            ax.set_ylabel(f"φ ({unit})" if unit else "φ", fontsize=9.5)
            _legend_outside(ax)
        if g == 0:
            ax.set_title(f"fault signals of the {items[0][0]!r} run (nonzero channels)",
                         fontsize=9.5, loc="left")
    axes[-1, 0].set_xlabel("time t (s)", fontsize=9.5)
    axes[-1, 0].margins(x=0.0)
    fig.align_ylabels()
    return _save(fig, path)


def _values(samples: Mapping[str, Mapping[str, Sequence]], name: str, key: str,
            mask: Sequence[bool] | None = None, joint: int | None = None) -> np.ndarray:
    """The sample values of one metric (entry ``joint`` of a per-joint metric), Nones dropped."""
    column = samples[name][key]
    if joint is not None:
        column = [None if v is None else v[joint] for v in column]
    return np.array([v for i, v in enumerate(column) if v is not None
                     and (mask is None or mask[i])], dtype=np.float64)


def _scale(ax, data: Sequence[np.ndarray]) -> None:
    """A log axis when the values span more than LOG_SPAN: "log" when all are positive,
    "symlog" when some are ≤ 0 (the ratio), with ticks every other decade so that the labels
    near zero do not run into each other."""
    from matplotlib.ticker import FixedLocator, NullLocator

    values = np.concatenate([d for d in data if d.size] or [np.zeros(0)])
    size = np.abs(values[values != 0.0])
    if not size.size or size.max() / size.min() <= LOG_SPAN:
        return
    if values.min() > 0.0:
        ax.set_yscale("log")
    else:
        low = int(np.floor(np.log10(np.percentile(size, 10))))
        ax.set_yscale("symlog", linthresh=10.0 ** low)
        # 0, then ±10^k every other decade above the linear band: no labels crowd zero.
        decades = 10.0 ** np.arange(low + 1, int(np.ceil(np.log10(size.max()))) + 1, 2)
        ax.yaxis.set_major_locator(FixedLocator(np.concatenate([-decades[::-1], [0.0], decades])))
        ax.yaxis.set_minor_locator(NullLocator())


def _boxes(ax, data: Sequence[np.ndarray], positions, width: float, start: int = 0) -> None:
    """Box plots of the non-empty columns, filled with the gain sets' colours, and each draw as
    a dot beside its box (a box of three draws reads as more than it is)."""
    keep = [(i, d, p) for i, (d, p) in enumerate(zip(data, positions)) if d.size]
    for d, p in zip(data, positions):
        if not d.size:  # say so where the box would be: an empty slot reads as missing data
            ax.text(p, 0.5, "no values", transform=ax.get_xaxis_transform(), ha="center",
                    va="center", rotation=90, fontsize=8, color="0.35")
    if not keep:
        return
    parts = ax.boxplot([d for _, d, _ in keep], positions=[p for _, _, p in keep], widths=width,
                       patch_artist=True, showfliers=False, manage_ticks=False,
                       medianprops=dict(color="black", linewidth=1.2))
    for (i, d, p), box in zip(keep, parts["boxes"]):
        box.set_facecolor(COLOURS[(start + i) % len(COLOURS)])
        box.set_alpha(0.6)
        jitter = (np.arange(d.size) % 5 - 2) * 0.08 * width
        ax.plot(p + jitter, d, ".", color="0.15", markersize=3.5, alpha=0.8)


def _panel(ax, samples, names, key, title, *, joint=None) -> None:
    data = [_values(samples, name, key, joint=joint) for name in names]
    _boxes(ax, data, range(len(names)), 0.6)
    _scale(ax, data)
    ax.set_title(title, fontsize=9.5, loc="left")
    ax.set_xticks(range(len(names)), names, fontsize=8, rotation=15 if len(names) > 3 else 0)
    ax.set_xlim(-0.6, len(names) - 0.4)


def plot_montecarlo(samples: Mapping[str, Mapping[str, Sequence]], path: str | os.PathLike, *,
                    joint_types: Sequence[str] | None = None,
                    title: str = "Monte Carlo: distribution of each metric") -> Figure:
    """The merit metrics of the draws, one box per gain set (median, quartiles, whiskers at 1.5
    IQR) with every draw as a dot; log scale where the data span over 2 decades.

    First row: the fault-to-deviation gain ‖z−z⁰‖²/‖φ‖², the added cost Δ‖z‖²/‖φ‖² and the
    settling time (s; left out, and said in the title, when no run settled). Then one panel per
    joint, in the joint's unit, for the peak |q̂_j| and the peak |τ_j| after the fault's onset,
    and the error |q̂_j(t_f)| left at t_f.

    Args:
        samples: gain set -> metric key -> per-sample values (per-joint lists for
            ``peak_error``, ``peak_torque``, ``steady_state_error``).
        joint_types: per joint, for the units (default: "rad or m" ...).
    """
    names = list(samples)
    n = len(next((v for v in samples[names[0]]["peak_error"] if v is not None), [])) \
        if names else 0
    settled = any(v is not None for name in names for v in samples[name]["settling_time_max"])
    head = [("incremental_gain", "‖z−z⁰‖²/‖φ‖² (fault to deviation)"),
            ("ratio", "Δ‖z‖²/‖φ‖² (cost added by the fault)")]
    if settled:
        head.append(("settling_time_max", "settling (2 % band), worst joint, s"))
    rows_joint = [("peak_error", "peak |q̂_{j}| after the fault's onset", 0),
                  ("peak_torque", "peak |τ_{j}| after the fault's onset", 2),
                  ("steady_state_error", "|q̂_{j}(t_f)|, error left at t_f", 0)]
    cols = max(3, n)
    rows = 1 + len(rows_joint)
    suffix = "" if settled else "  (no run settled within the 2 % band by t_f)"
    fig, axes = _figure(rows, cols, title + suffix, sharex=False, height=2.2)
    fig.set_size_inches(3.3 * cols, 0.9 + 2.2 * rows)
    for ax, (key, label) in zip(axes[0], head):
        _panel(ax, samples, names, key, label)
    for ax in axes[0, len(head):]:
        ax.set_visible(False)
    for r, (key, label, which) in enumerate(rows_joint, start=1):
        units = _units(joint_types, n, which)
        for j in range(cols):
            ax = axes[r, j]
            if j >= n:
                ax.set_visible(False)
                continue
            _panel(ax, samples, names, key, label.replace("{j}", str(j + 1)), joint=j)
            ax.set_ylabel(units[j], fontsize=9)
    return _save(fig, path)


def plot_montecarlo_by_class(samples: Mapping[str, Mapping[str, Sequence]],
                             classes: Sequence[str], path: str | os.PathLike, *,
                             joint_types: Sequence[str] | None = None,
                             title: str = "Monte Carlo by fault class") -> Figure:
    """The gain ‖z−z⁰‖²/‖φ‖² and joint 1's peak error after the onset, for each fault class,
    the gain sets' boxes side by side, every draw as a dot, and the draws per class under it.

    Args:
        samples: as :func:`plot_montecarlo`.  classes: the fault class of each sample.
        joint_types: per joint, for the unit of the peak error.
    """
    names = list(samples)
    groups = list(dict.fromkeys(classes))
    width = 0.8 / max(1, len(names))
    fig, axes = _figure(2, 1, title, sharex=True, height=2.8)
    unit = _units(joint_types, 1 if joint_types is None else len(joint_types), 0)[0]
    panels = (("incremental_gain", None, "‖z−z⁰‖²/‖φ‖² (fault to deviation)"),
              ("peak_error", 0, f"peak |q̂_1| after the onset ({unit})"))
    for ax, (key, joint, label) in zip(axes[:, 0], panels):
        every = []
        for g, cls in enumerate(groups):
            mask = [c == cls for c in classes]
            data = [_values(samples, name, key, mask, joint=joint) for name in names]
            every += data
            offsets = [g - 0.4 + width * (i + 0.5) for i in range(len(names))]
            _boxes(ax, data, offsets, 0.85 * width)
        _scale(ax, every)
        if not any(d.size for d in every):
            ax.text(0.5, 0.5, "no values (unbounded)", transform=ax.transAxes, ha="center",
                    va="center", fontsize=9, color="0.35")
        ax.set_ylabel(label, fontsize=9.5)
        ax.set_xlim(-0.6, len(groups) - 0.4)
    # Above the top panel, off the boxes.
    axes[0, 0].legend(handles=[Patch(facecolor=COLOURS[i % len(COLOURS)], alpha=0.6, label=name)
                               for i, name in enumerate(names)], fontsize=8, loc="lower center",
                      bbox_to_anchor=(0.5, 1.01), ncol=min(len(names), 5), borderaxespad=0.0)
    counts = [sum(c == cls for c in classes) for cls in groups]
    axes[1, 0].set_xticks(range(len(groups)),
                          [f"{cls}\n({k} draw{'s' if k != 1 else ''})"
                           for cls, k in zip(groups, counts)], fontsize=9)
    axes[1, 0].set_xlabel("fault class", fontsize=9.5)
    return _save(fig, path)


def plot_replay(rep: "Replay", path: str | os.PathLike, *,
                joint_types: Sequence[str] | None = None,
                title: str = "Worst case replayed") -> Figure:
    """q̂_j of a replayed worst case, continuous (line) and discrete (dashed), one panel per
    joint, and below them the largest state difference on the grid (log scale).

    Args: rep: a :class:`~minmaxpid.validation.Replay` (t [N+1], x_discrete, x_continuous
    [N+1, n_x], error [N+1]).  path: the PNG.  joint_types: for the units (rad or m).
    """
    n = rep.response.n  # joints (the state has 3n entries, 5n with the measurement filter)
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
