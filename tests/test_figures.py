"""The figures, read as a person reads them: from the figure objects, each panel's quantity and
unit, where the legends sit, and that what the user asked about is visible (the fault's effect,
the settling band, the effort after a start-up spike, the draws per fault class).

References: the joint types of the paper's robot (revolute, prismatic, prismatic: rad, m, m and
N·m, N, N), the simulator's own fault-free twin, and the data handed to each plot."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import EXAMPLES

import minmaxpid as mmp
from minmaxpid.evaluation.faults import Bias, Scenario
from minmaxpid.evaluation.simulator import simulate_scenarios
from minmaxpid.report.evaluation import channel_labels
from minmaxpid.report.evaluation_plots import (plot_montecarlo, plot_montecarlo_by_class,
                                               plot_scenario_responses)
from minmaxpid.report.plots import plot_errors, plot_torques

TYPES = ("revolute", "prismatic", "prismatic")


@pytest.fixture(scope="module")
def paper():
    return mmp.load_problem(EXAMPLES / "paper.toml").replace(horizon=mmp.Horizon(0.4, 400))


def _labels(fig):
    return [ax.get_ylabel() for ax in fig.axes if ax.get_visible()]


def _legend_is_outside(fig, ax) -> bool:
    """The legend's box lies right of its panel's box (drawn, in display coordinates)."""
    fig.canvas.draw()
    legend = ax.get_legend()
    return legend is not None and legend.get_window_extent().x0 >= ax.get_window_extent().x1


def test_scenario_responses_show_the_faults_effect_in_units(paper, tmp_path):
    """Each joint panel draws q̂ − q̂⁰ (the twin's run), fault panels are one per unit."""
    k2 = paper.k0 * 0.8
    scenario = Scenario("bias p1 and p2", "bias", (Bias(0, start=0.1, value=0.02),
                                                    Bias(1, start=0.1, value=0.01)))
    runs = simulate_scenarios(paper, np.stack([paper.k0, k2]), [scenario, scenario])
    free = simulate_scenarios(paper, np.stack([paper.k0, k2]),
                              [Scenario("none", "nominal")] * 2)
    responses = {"initial": runs[0], "softer": runs[1]}
    fig = plot_scenario_responses(responses, tmp_path / "r.png", joint_types=TYPES,
                                  channel_labels=channel_labels(paper))
    labels = _labels(fig)
    assert labels[:3] == ["$\\hat q_{1} - \\hat q^0_{1}$ (rad)", "$\\hat q_{2} - \\hat q^0_{2}$ (m)",
                          "$\\hat q_{3} - \\hat q^0_{3}$ (m)"]
    assert labels[3:] == ["φ (rad)", "φ (m)"]  # p1 in rad, p2 in m: one panel per unit
    # The drawn curve is the faulty run minus the fault-free one (the simulator's twin, which
    # equals a separate fault-free run).
    for name, resp, ref in zip(responses, runs, free):
        line = next(l for l in fig.axes[1].get_lines() if l.get_label() == name)
        np.testing.assert_allclose(np.interp(ref.t, resp.t, resp.q_hat_ref[:, 1]),
                                   ref.q_hat[:, 1], atol=1e-8)
        np.testing.assert_allclose(line.get_ydata(), resp.q_hat[:, 1] - resp.q_hat_ref[:, 1])
    assert _legend_is_outside(fig, fig.axes[0])
    assert [l.get_label() for l in fig.axes[4].get_lines()[1:]] == ["φ p2 (m)"]


def test_torques_scale_past_a_start_up_spike_and_say_so(paper, tmp_path):
    traj = paper.simulate()
    fig = plot_torques(traj, tmp_path / "t.png", joint_types=TYPES)
    assert _labels(fig) == ["$\\tau_{1}$ (N·m)", "$F_{2}$ (N)", "$F_{3}$ (N)"]
    ax = fig.axes[0]
    tau = traj.tau[:, 0]
    later = np.abs(tau[traj.t >= 0.05 * traj.t[-1]]).max()
    assert np.abs(tau).max() > 2 * later  # the paper's initial gains: a spike at t = 0
    lo, hi = ax.get_ylim()
    assert max(abs(lo), abs(hi)) < 1.2 * later + 1e-9 < np.abs(tau).max()
    assert "— off the axis, scaled to t ≥ 0.02 s" in ax.get_title(loc="left")
    assert f"{np.abs(tau).max():.4g} N·m at t = 0 s" in ax.get_title(loc="left")
    assert fig.axes[-1].get_xlabel() == "time t (s)"


def test_errors_zoom_on_the_settling_band(paper, tmp_path):
    traj = paper.simulate()
    fig = plot_errors(traj, tmp_path / "e.png", joint_types=TYPES)
    axes = np.array(fig.axes).reshape(3, 2)
    for j, unit in enumerate(("rad", "m", "m")):
        band = 0.02 * abs(traj.q_hat[0, j])
        zoom = axes[j, 1]
        assert zoom.get_ylabel() == f"$\\hat q_{{{j + 1}}}$ ({unit})"
        lo, hi = zoom.get_ylim()
        assert -hi == pytest.approx(lo) and hi >= 3 * band  # the band fills a third or more
        late = traj.q_hat[traj.t >= zoom.get_xlim()[0], j]
        assert hi >= np.abs(late).max()  # and nothing of the tail is cut off
        assert f"band ±{band:.3g} {unit}" in zoom.get_title(loc="left")
    assert _legend_is_outside(fig, axes[0, 1])


def _samples(rng, sets=("initial", "tuned"), draws=12, settled=True):
    def per_joint(scale):
        return [list(scale * rng.random(3)) for _ in range(draws)]
    return {name: {"incremental_gain": list(rng.random(draws) * 10),
                   "ratio": list(rng.standard_normal(draws) * 1e3),
                   "settling_time_max": list(rng.random(draws)) if settled else [None] * draws,
                   "peak_error": per_joint(0.1), "peak_torque": per_joint(50.0),
                   "steady_state_error": per_joint(0.01)}
            for name in sets}


def test_montecarlo_panels_are_per_joint_in_units(tmp_path):
    rng = np.random.default_rng(0)
    fig = plot_montecarlo(_samples(rng), tmp_path / "m.png", joint_types=TYPES)
    titles = [ax.get_title(loc="left") for ax in fig.axes if ax.get_visible()]
    assert titles[:3] == ["‖z−z⁰‖²/‖φ‖² (fault to deviation)",
                          "Δ‖z‖²/‖φ‖² (cost added by the fault)",
                          "settling (2 % band), worst joint, s"]
    assert titles[3] == "peak |q̂_1| after the fault's onset"
    assert "peak |τ_3| after the fault's onset" in titles
    units = [ax.get_ylabel() for ax in fig.axes if ax.get_visible()][3:]
    assert units == ["rad", "m", "m", "N·m", "N", "N", "rad", "m", "m"]
    # Without any settled run the settling panel is left out and the title says why.
    fig = plot_montecarlo(_samples(rng, settled=False), tmp_path / "m2.png", joint_types=TYPES)
    titles = [ax.get_title(loc="left") for ax in fig.axes if ax.get_visible()]
    assert not any(t.startswith("settling") for t in titles)
    assert "no run settled" in fig.get_suptitle()


def test_montecarlo_by_class_counts_the_draws_and_keeps_the_legend_off_the_boxes(tmp_path):
    rng = np.random.default_rng(1)
    classes = ["bias"] * 3 + ["noise"] * 8 + ["ramp"]
    fig = plot_montecarlo_by_class(_samples(rng, draws=12), classes, tmp_path / "c.png",
                                   joint_types=TYPES)
    ticks = [t.get_text() for t in fig.axes[1].get_xticklabels()]
    assert ticks == ["bias\n(3 draws)", "noise\n(8 draws)", "ramp\n(1 draw)"]
    assert fig.axes[1].get_ylabel() == "peak |q̂_1| after the onset (rad)"
    fig.canvas.draw()
    legend = fig.axes[0].get_legend().get_window_extent()
    assert all(legend.y0 >= ax.get_window_extent().y1 - 1 for ax in fig.axes)
    assert legend.y1 <= fig.get_window_extent().y1
    # Every draw is a dot: 12 draws × 2 gain sets on each panel.
    dots = sum(len(l.get_ydata()) for l in fig.axes[0].get_lines() if l.get_marker() == ".")
    assert dots == 24
