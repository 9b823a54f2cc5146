"""Figures of a closed-loop response, in the layout of the paper's Figures 4–7.

    plot_positions(traj, path)   q_j(t) with the set-point q_dj dashed        (Figure 4)
    plot_errors(traj, path)      position errors q̂_j(t) = q_j − q_dj          (Figure 5)
    plot_torques(traj, path)     applied torque/force τ_j(t) = u_j + g_j(q)   (Figure 6)
    plot_faults(traj, path)      fault channels φ_p, φ_v (piecewise constant) (Figure 7)

``plot_positions``, ``plot_errors`` and ``plot_torques`` take ``label`` (the main line's legend
entry) and ``overlay``, a mapping label -> Trajectory drawn over it in other styles (e.g. the
initial gains and the worst case beside the tuned response); the overlaid trajectories share the
main one's joints and may have their own time grid.

One panel per joint (per channel for the faults), stacked over a shared time axis. Units follow
the joint type: rad and N·m for a revolute joint, m and N for a prismatic one. The figures are
:class:`matplotlib.figure.Figure` objects drawn on an Agg canvas, so nothing touches pyplot's
global state or needs a display. Every function saves the figure to ``path`` and returns it.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, ScalarFormatter

from ..robots.base import PRISMATIC, REVOLUTE

if TYPE_CHECKING:
    from ..discretize import Trajectory

__all__ = ["plot_errors", "plot_faults", "plot_positions", "plot_torques"]

DPI = 150
_PANEL_SIZE = (7.0, 2.1)  # width, height per panel (inches)
_LINE = dict(color="#1f4e9a", linewidth=1.6)
_REFERENCE = dict(color="#c0392b", linewidth=1.3, linestyle="--")
_OVERLAY = (  # styles of overlaid trajectories, in order
    dict(color="0.45", linewidth=1.2, linestyle=":"),
    dict(color="#e67e22", linewidth=1.3, linestyle="-."),
    dict(color="#8e44ad", linewidth=1.2, linestyle=(0, (5, 2))),
)
_UNITS = {  # joint type -> (position, velocity, effort) units
    REVOLUTE: ("rad", "rad/s", "N·m"),
    PRISMATIC: ("m", "m/s", "N"),
}


def _units(joint_types: Sequence[str] | None, n: int, which: int) -> list[str]:
    """Unit of quantity ``which`` (0 position, 1 velocity, 2 effort) for each of n joints."""
    if joint_types is None:
        generic = ("rad or m", "rad/s or m/s", "N·m or N")[which]
        return [generic] * n
    if len(joint_types) != n:
        raise ValueError(f"joint_types must have {n} entries, got {len(joint_types)}")
    for kind in joint_types:
        if kind not in _UNITS:
            raise ValueError(f"joint_types entries must be one of {sorted(_UNITS)}, got {kind!r}")
    return [_UNITS[kind][which] for kind in joint_types]


def _joint_label(j: int, joint_types: Sequence[str] | None) -> str:
    kind = f" ({joint_types[j]})" if joint_types is not None else ""
    return f"Joint {j + 1}{kind}"


def _figure(rows: int, cols: int = 1, title: str = "") -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(_PANEL_SIZE[0] * (1.0 if cols == 1 else 0.8 * cols),
                          0.9 + _PANEL_SIZE[1] * rows), dpi=DPI)
    FigureCanvasAgg(fig)  # an explicit canvas: no pyplot, no global backend switch
    axes = np.atleast_2d(fig.subplots(rows, cols, sharex="col", squeeze=False))
    if title:
        fig.suptitle(title, fontsize=12, fontweight="bold")
    for ax in axes.flat:
        ax.grid(True, which="major", alpha=0.35, linewidth=0.6)
        ax.tick_params(labelsize=8.5)
        ax.margins(x=0.0)
    return fig, axes


# Margins in inches. A fixed layout, not matplotlib's constrained one: that engine and the
# alignment of y-labels measure every tick label of every panel, several times per save, and
# took 60 % of the time to write these figures (2.5 s for a 3 × 2 panel figure, 1 s without).
# The left margin holds tick labels of up to seven characters and the y-label beside them.
_LEFT, _RIGHT, _BOTTOM, _SUPTITLE, _PANEL_TITLE, _GAP_V, _GAP_H, _LABEL_X = (
    0.85, 0.25, 0.5, 0.45, 0.3, 0.45, 0.95, 0.6)


def _layout(fig: Figure, axes: np.ndarray, legend=None) -> None:
    """Place the panels with fixed margins; ``legend``: a legend drawn right of its panel, for
    which the right margin is widened by its measured width."""
    width, height = fig.get_size_inches()
    right = _RIGHT
    if legend is not None:
        box = legend.get_window_extent(fig.canvas.get_renderer())
        right += box.width / fig.dpi + 0.1
    rows, cols = axes.shape
    top = 0.15 + (_SUPTITLE if fig.get_suptitle() else 0.0) \
        + (_PANEL_TITLE if any(ax.get_title(loc="left") for ax in axes.flat) else 0.0)
    panel_w = (width - _LEFT - right - _GAP_H * (cols - 1)) / cols
    panel_h = (height - top - _BOTTOM - _GAP_V * (rows - 1)) / rows
    fig.subplots_adjust(left=_LEFT / width, right=1.0 - right / width, bottom=_BOTTOM / height,
                        top=1.0 - top / height, wspace=_GAP_H / panel_w,
                        hspace=_GAP_V / panel_h)
    for ax in axes.flat:  # y-labels aligned at a fixed distance, not by measuring tick labels
        ax.yaxis.set_label_coords(-_LABEL_X / panel_w, 0.5)


def _overlays(overlay: Mapping[str, "Trajectory"] | None,
              n: int) -> list[tuple[str, "Trajectory", dict]]:
    """(label, trajectory, line style) for each overlaid trajectory; checks the joint count."""
    items = list((overlay or {}).items())
    if len(items) > len(_OVERLAY):
        raise ValueError(f"overlay takes at most {len(_OVERLAY)} trajectories, got {len(items)}")
    for label, other in items:
        if other.n != n:
            raise ValueError(f"overlay {label!r} must have {n} joints, got {other.n}")
    return [(label, other, style) for (label, other), style in zip(items, _OVERLAY)]


def _finish(fig: Figure, axes: np.ndarray, path: str | os.PathLike, legend=None) -> Figure:
    for column in axes.T:
        visible = [ax for ax in column if ax.get_visible()]
        if visible:  # the lowest visible panel of each column carries the time axis
            visible[-1].xaxis.set_tick_params(labelbottom=True)
            visible[-1].set_xlabel("time t (s)", fontsize=9.5)
    _layout(fig, axes, legend)
    fig.savefig(os.fspath(path), dpi=DPI)
    return fig


def plot_positions(traj: "Trajectory", path: str | os.PathLike, *,
                   joint_types: Sequence[str] | None = None,
                   title: str = "Joint positions", label: str | None = None,
                   overlay: Mapping[str, "Trajectory"] | None = None) -> Figure:
    """q_j(t) (solid) and the set-point q_dj (dashed), one panel per joint (paper's Figure 4).

    Args:
        traj: a :class:`~minmaxpid.discretize.Trajectory` (t [N+1], q [N+1, n], q_d [n]).
        path: where to save the PNG.
        joint_types: 'revolute'/'prismatic' per joint, for the units (rad or m).
        label: legend entry of ``traj`` (default $q_j$).  overlay: label -> Trajectory, drawn over.
    """
    n = traj.n
    units = _units(joint_types, n, 0)
    others = _overlays(overlay, n)
    fig, axes = _figure(n, title=title)
    q = traj.q
    for j, ax in enumerate(axes[:, 0]):
        for name, other, style in others:
            ax.plot(other.t, other.q[:, j], label=name, **style)
        ax.plot(traj.t, q[:, j], label=label or f"$q_{{{j + 1}}}$", **_LINE)
        ax.axhline(traj.q_d[j], label=f"$q_{{d{j + 1}}}$ = {traj.q_d[j]:.4g} {units[j]}",
                   **_REFERENCE)
        ax.set_ylabel(f"$q_{{{j + 1}}}$ ({units[j]})", fontsize=9.5)
        ax.set_title(_joint_label(j, joint_types), fontsize=9.5, loc="left")
        ax.legend(loc="lower right", fontsize=8, framealpha=0.9)
    return _finish(fig, axes, path)


def _legend_outside(ax, **kwargs):
    """The legend to the right of the panel, off the data (pass it to :func:`_finish`)."""
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                     fontsize=8, framealpha=0.9, **kwargs)


def plot_errors(traj: "Trajectory", path: str | os.PathLike, *,
                joint_types: Sequence[str] | None = None,
                title: str = "Position errors", label: str | None = None,
                overlay: Mapping[str, "Trajectory"] | None = None) -> Figure:
    """Position errors q̂_j(t) = q_j(t) − q_dj, one row per joint (paper's Figure 5): the whole
    response on the left, and on the right a zoom on the settling band ±2 % of |q̂_j(0)| (the
    band of the summary's settling times) over the second half of the horizon, where a step of
    the paper's size would otherwise hide it; its scale follows the main response, so an overlay
    that strays further leaves the panel. Legends sit right of the panels.

    ``label``, ``overlay``: as for :func:`plot_positions`.
    """
    n = traj.n
    units = _units(joint_types, n, 0)
    others = _overlays(overlay, n)
    fig, axes = _figure(n, 2, title=title)
    fig.set_size_inches(11.5, fig.get_figheight())
    q_hat = traj.q_hat
    t_zoom = traj.t[0] + 0.5 * (traj.t[-1] - traj.t[0])
    legend = None
    for j in range(n):
        band = 0.02 * abs(q_hat[0, j])
        lines = [(name, other, style) for name, other, style in others]
        lines.append((label or f"$\\hat q_{{{j + 1}}}$", traj, _LINE))
        for col, ax in enumerate(axes[j]):
            if band > 0.0:
                ax.axhspan(-band, band, color="#27ae60", alpha=0.25, linewidth=0,
                           label="±2 % of the initial error")
            ax.axhline(0.0, color="0.3", linewidth=0.8)
            for name, tr, style in lines:
                keep = tr.t >= t_zoom if col == 1 else slice(None)
                ax.plot(tr.t[keep], tr.q_hat[keep, j], label=name, **style)
            ax.set_ylabel(f"$\\hat q_{{{j + 1}}}$ ({units[j]})", fontsize=9.5)
        zoom = axes[j, 1]
        # The zoom follows the main response (and the band); an overlay that strays further
        # (the initial gains' slow integral action, say) leaves the panel rather than undo it.
        late = traj.q_hat[traj.t >= t_zoom, j]
        reach = max(3.0 * band, float(np.abs(late).max()) if late.size else 0.0) or 1e-3
        zoom.set_ylim(-1.1 * reach, 1.1 * reach)
        zoom.set_xlim(t_zoom, traj.t[-1])
        zoom.set_title(f"zoom, t ≥ {t_zoom:.3g} s: band ±{band:.3g} {units[j]}" if band > 0
                       else f"zoom, t ≥ {t_zoom:.3g} s", fontsize=9.5, loc="left")
        axes[j, 0].set_title(f"{_joint_label(j, joint_types)}: final error {q_hat[-1, j]:.3g} "
                             f"{units[j]}", fontsize=9.5, loc="left")
        if j == 0:
            legend = _legend_outside(zoom)
    return _finish(fig, axes, path, legend)


def _clip_transient(ax, t: np.ndarray, values: Sequence[np.ndarray]) -> str:
    """Scale the y-axis to t after the first 5 % of the horizon when an initial spike would
    flatten the rest; returns what to add to the panel's title then ("" otherwise)."""
    t_cut = t[0] + 0.05 * (t[-1] - t[0])
    later = t >= t_cut
    tail = np.concatenate([v[later] for v in values])
    full = np.concatenate(values)
    if not tail.size or np.abs(full).max() <= 2.0 * max(np.abs(tail).max(), 1e-12):
        return ""
    lo, hi = min(float(tail.min()), 0.0), max(float(tail.max()), 0.0)
    pad = 0.08 * (hi - lo) or 1.0
    ax.set_ylim(lo - pad, hi + pad)
    return f" — off the axis, scaled to t ≥ {t_cut:.3g} s"


def plot_torques(traj: "Trajectory", path: str | os.PathLike, *,
                 joint_types: Sequence[str] | None = None,
                 title: str = "Applied joint torques and forces", label: str | None = None,
                 overlay: Mapping[str, "Trajectory"] | None = None) -> Figure:
    """Applied effort τ_j(t) = u_j + g_j(q) (PID plus gravity compensation, eq. 11; Figure 6).

    When the start-up peak is more than twice the largest effort after the first 5 % of the
    horizon, the y-axis shows the rest and the peak is written on the panel.
    ``label``, ``overlay``: as for :func:`plot_positions` (the title's peak is that of ``traj``).
    """
    n = traj.n
    units = _units(joint_types, n, 2)
    others = _overlays(overlay, n)
    fig, axes = _figure(n, title=title)
    if others or label:
        fig.set_size_inches(9.0, fig.get_figheight())
    legend = None
    for j, ax in enumerate(axes[:, 0]):
        ax.axhline(0.0, color="0.3", linewidth=0.8)
        for name, other, style in others:
            ax.plot(other.t, other.tau[:, j], label=name, **style)
        ax.plot(traj.t, traj.tau[:, j], label=label, **_LINE)
        if (others or label) and j == 0:
            legend = _legend_outside(ax)
        force = joint_types is not None and joint_types[j] == PRISMATIC
        symbol = "F" if force else "\\tau"
        ax.set_ylabel(f"${symbol}_{{{j + 1}}}$ ({units[j]})", fontsize=9.5)
        i = int(np.argmax(np.abs(traj.tau[:, j])))
        same_grid = [o.tau[:, j] for _, o, _ in others if o.t.shape == traj.t.shape
                     and np.array_equal(o.t, traj.t)]
        clipped = _clip_transient(ax, traj.t, [*same_grid, traj.tau[:, j]])
        ax.set_title(f"{_joint_label(j, joint_types)}: peak |{'force' if force else 'torque'}| "
                     f"{abs(traj.tau[i, j]):.4g} {units[j]} at t = {traj.t[i]:.3g} s{clipped}",
                     fontsize=9.5, loc="left")
    return _finish(fig, axes, path, legend)


def plot_faults(traj: "Trajectory", path: str | os.PathLike, *, s_p: int | None = None,
                joint_types: Sequence[str] | None = None,
                title: str = "Sensor faults") -> Figure:
    """Fault channels φ(t), position channels left, velocity channels right (paper's Figure 7).

    φ_i is constant on [t_i, t_{i+1}), so the channels are drawn as steps.

    Args:
        traj: trajectory with phi [N, s_p + s_v].
        s_p: number of position channels (default: half of them, as for F_p = F_v = I).
        joint_types: per joint; used for units only when each channel is one joint's
            (s_p = s_v = n, the identity fault model), else the units are generic.
    """
    phi = np.asarray(traj.phi)
    n_phi = phi.shape[1]
    if s_p is None:
        if n_phi % 2:
            raise ValueError(f"s_p must be given when the number of channels is odd, got {n_phi}")
        s_p = n_phi // 2
    if not 0 <= s_p <= n_phi:
        raise ValueError(f"s_p must be between 0 and {n_phi}, got {s_p}")
    s_v = n_phi - s_p
    per_joint = joint_types is not None and s_p == s_v == len(joint_types)
    pos_units = _units(joint_types if per_joint else None, s_p, 0)
    vel_units = _units(joint_types if per_joint else None, s_v, 1)
    rows = max(s_p, s_v, 1)
    fig, axes = _figure(rows, 2, title=title)
    # Stairs: the last value is held to t_N (left limit of the last interval).
    t = traj.t[: phi.shape[0] + 1]
    phi_ext = np.concatenate([phi, phi[-1:]]) if phi.shape[0] else phi
    columns = ((0, "p", range(s_p), pos_units), (1, "v", range(s_p, n_phi), vel_units))
    for col, kind, channels, units in columns:
        for row in range(rows):
            ax = axes[row, col]
            if row >= len(channels):
                ax.set_visible(False)
                continue
            c = channels[row]
            ax.axhline(0.0, color="0.3", linewidth=0.8)
            ax.plot(t, phi_ext[:, c], drawstyle="steps-post", **_LINE)
            ax.set_ylabel(f"$\\varphi_{{{kind}{row + 1}}}$ ({units[row]})", fontsize=9.5)
            heading = "position fault" if kind == "p" else "velocity fault"
            ax.set_title(f"{heading} {row + 1}", fontsize=9.5, loc="left")
    return _finish(fig, axes, path)


def _two_and_five(x: float, _pos) -> str:
    """A minor tick's label on a log axis: only at 2·10ᵏ and 5·10ᵏ, so that labels never crowd."""
    if x <= 0.0:
        return ""
    mantissa = x / 10.0 ** np.floor(np.log10(x) + 1e-9)
    return f"{x:g}" if min(abs(mantissa - 2.0), abs(mantissa - 5.0)) < 1e-6 else ""


def plot_curve(curve: Mapping, path: str | os.PathLike, *, title: str = "") -> Figure:
    """The robustness–performance curve: the L2 gain γ = √μ against the worst case J*, one dot
    per constrained saddle point (filled where the concavity wall binds; a star where a point
    has ``tuned`` true: the point chosen as the tuned gains), with the fault-free optimum J_free
    as a line. ``curve`` is result.json's ``curve``."""
    points = curve["points"]
    if not points:
        raise ValueError("the curve has no points")
    fig, axes = _figure(1, title=title)
    ax = axes[0, 0]
    J = np.array([p["J"] for p in points])
    gamma = np.array([p["gamma"] for p in points])
    wall = np.array(["concavity wall" in p["active"] for p in points])
    ax.plot(J, gamma, color="0.35", linewidth=1.0)
    ax.plot(J[~wall], gamma[~wall], "o", mfc="white", **{k: v for k, v in _LINE.items()
                                                          if k == "color"}, label="interior")
    if wall.any():
        ax.plot(J[wall], gamma[wall], "o", **{k: v for k, v in _LINE.items() if k == "color"},
                label="on the concavity wall")
    chosen = [p for p in points if p.get("tuned")]
    if chosen:
        ax.plot([p["J"] for p in chosen], [p["gamma"] for p in chosen], "*", color="#d62728",
                markersize=12, label="the tuned gains", zorder=5)
    J_free = curve.get("J_free")
    if J_free is not None and np.isfinite(J_free):
        ax.axvline(J_free, color="0.3", linestyle="--", linewidth=0.9,
                   label=f"fault-free optimum J = {J_free:.4g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    for axis in (ax.xaxis, ax.yaxis):  # plain numbers, not 4×10⁰; minor ones at 2 and 5 only
        axis.set_major_formatter(ScalarFormatter())
        axis.set_minor_formatter(FuncFormatter(_two_and_five))
    ax.margins(x=0.05, y=0.05)
    ax.set_xlabel("worst-case cost J* (game weights)", fontsize=9.5)
    ax.set_ylabel("L2 gain γ = √μ from faults", fontsize=9.5)
    ax.legend(fontsize=8.5, loc="upper right")
    _layout(fig, axes)
    fig.savefig(os.fspath(path), dpi=DPI)
    return fig
