"""Scenarios scaled to the worst case's fault energy (``validate --scale-to-worst``).

* The scale factor s = √(m‖φ*‖²/E) makes ‖sφ‖²_L2 = m‖φ*‖²: checked by an independent
  quadrature of the scaled signal (composite Simpson between breakpoints, scipy), by the closed
  form of a bias, and by the simulator's own ∫φ² of the scaled run.
* Scenarios with no fault energy or a reading fault are skipped with their reason.
* The CLI writes the section (validation.json, validation.md, the printed line) from a hand-made
  tune result on a short horizon; bad values exit 2 and write nothing.
"""

import contextlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import simpson

import minmaxpid as mmp
from minmaxpid.cli import main
from minmaxpid.evaluation.faults import Bias, GainDrop, Noise, Ramp, Samples, Scenario, Spike
from minmaxpid.synthesis import Game
from minmaxpid.validation import Certificate, ValidationOptions
from minmaxpid.validation.scaled import fault_energy, scale_scenario, scaled_check

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "examples" / "paper.toml"
T_F, N = 0.2, 200


def short_problem():
    return mmp.load_problem(PAPER).replace(horizon=mmp.Horizon(T_F, N))


def simpson_energy(scenario, t_f, n_phi, points=4001):
    """Σ_c ∫ φ_c² by composite Simpson on each interval between breakpoints (the signal is
    smooth inside them), sampled from the faults' own signal functions."""
    edges = [0.0, *scenario.breakpoints(t_f), t_f]
    total = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        eps = 1e-12 * (b - a)  # stay inside [a, b): the value on the interval, not the next one
        t = np.linspace(a + eps, b - eps, points)
        phi = np.zeros((n_phi, t.size))
        for f in scenario.faults:
            phi[f.channel] += f.signal(t)
        total += float(np.sum(simpson(phi ** 2, x=t, axis=1)))
    return total


SCENARIOS = (
    Scenario("bias p1", "bias", (Bias(0, start=0.05, value=0.02),)),
    Scenario("ramp v2 and spike p3", "ramp", (Ramp(4, start=0.02, end=0.15, rate=-0.3),
                                              Spike(2, start=0.1, amplitude=0.5, width=0.004))),
    Scenario("noise p2", "noise", (Noise(1, start=0.03, sigma=0.01, bandwidth=40.0, seed=3),)),
    Scenario("held samples p1 + bias p1", "samples",
             (Samples(0, t=np.array([0.0, 0.05, 0.12]), values=np.array([0.01, -0.03, 0.02])),
              Bias(0, start=0.08, value=0.01))),
)


@pytest.mark.parametrize("scenario", SCENARIOS, ids=lambda s: s.name)
def test_fault_energy_is_the_quadrature_of_the_signal(scenario):
    E = float(np.sum(fault_energy(scenario, T_F, 6)))
    assert E == pytest.approx(simpson_energy(scenario, T_F, 6), rel=1e-9)
    s = 1.7
    assert np.sum(fault_energy(scale_scenario(scenario, s), T_F, 6)) == pytest.approx(
        s * s * E, rel=1e-12)


def test_the_scale_factor_makes_the_energy_the_target():
    p = short_problem()
    target = 3e-3  # ‖φ*‖²
    peak = np.full(6, 0.15)
    cert = Certificate(2.0, 0.05, np.eye(9), phi_peak=peak)
    out = scaled_check(p, p.k0, cert, SCENARIOS, target=target, multiples=(0.5, 2.0))
    assert out.reason == "" and [c.name for c in out.cases] == [s.name for s in SCENARIOS]
    for scenario, case in zip(SCENARIOS, out.cases):
        assert case.skipped == "" and [r.multiple for r in case.runs] == [0.5, 2.0]
        for run in case.runs:
            scaled = scale_scenario(scenario, run.scale)
            want = run.multiple * target
            assert simpson_energy(scaled, T_F, 6) == pytest.approx(want, rel=1e-9)
            m = run.margin
            assert m.phi2 == pytest.approx(want, rel=1e-7)  # the simulator's ∫φ² of the run
            assert m.bound == pytest.approx(cert.J + cert.mu * m.phi2, rel=1e-14)
            assert m.margin == pytest.approx(m.bound - m.z2, rel=1e-12)
    # A bias of energy E' over [start, t_f] has the level √(E'/(t_f − start)): its peak ratio.
    for run in out.cases[0].runs:
        level = math.sqrt(run.multiple * target / (T_F - 0.05))
        assert run.scale * 0.02 == pytest.approx(level, rel=1e-12)
        assert run.peak_ratio == pytest.approx(level / 0.15, rel=1e-9)
        assert run.beyond == (("p1",) if level > 0.15 else ())
    low, high = out.cases[0].runs  # levels 0.1 < 0.15 < 0.2
    assert low.beyond == () and high.beyond == ("p1",)
    case, run = out.smallest()
    assert run.margin.relative == min(r.margin.relative for _, r in out.runs())


def test_zero_energy_and_reading_faults_are_skipped_with_a_reason():
    p = short_problem()
    cert = Certificate(2.0, 0.05, np.eye(9), phi_peak=np.full(6, 0.01))
    scenarios = (Scenario("nominal", "nominal"),
                 Scenario("zero bias", "bias", (Bias(0, start=0.05, value=0.0),)),
                 Scenario("gain drop p1", "gain_drop", (GainDrop(0, start=0.05, delta=0.2),)),
                 SCENARIOS[0])
    out = scaled_check(p, p.k0, cert, scenarios[:3], target=1e-3,
                       monte_carlo=scenarios[3:])
    nominal, zero, drop, mc = out.cases
    assert "no fault" in nominal.skipped and nominal.runs == () and nominal.phi2 == 0.0
    assert "‖φ‖² = 0" in zero.skipped and zero.runs == ()
    assert "reading fault (gain_drop)" in drop.skipped and drop.phi2 is None
    assert mc.monte_carlo and mc.skipped == "" and len(mc.runs) == 1
    none = scaled_check(p, p.k0, cert, SCENARIOS[:1], target=0.0)
    assert "no fault energy" in none.reason and none.runs() == []
    assert none.cases[0].skipped == none.reason
    with pytest.raises(ValueError, match="amplitude"):
        scale_scenario(scenarios[2], 2.0)


@pytest.mark.parametrize("bad", [(0.0,), (-1.0,), (math.nan,), (1.0, 1.0), ("1",), [1.0]])
def test_validation_options_refuse_bad_multiples(bad):
    with pytest.raises(ValueError, match="scale_to_worst"):
        ValidationOptions(scale_to_worst=bad)


# ------------------------------------------------------------------------------------ the CLI
def run_main(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    """A tune result written by hand on the short horizon: the initial gains as 'tuned', a φ*
    of known energy, μ* and J* picked (the certificate's numbers, not a saddle's). φ* has three
    held levels only, so that the replay and the stress runs restart the integrator twice."""
    base = tmp_path_factory.mktemp("scaled")
    p = short_problem()
    game = Game.from_preset(p, "robust")
    t = np.arange(N) * (T_F / N)
    level = np.select([t < 0.05, t < 0.1], [1.0, -0.5], 0.0)
    phi = 0.02 * level[:, None] * np.array([1.0, 0.5, 0.2, 2.0, 1.0, 0.5])
    names = p.faults.channel_names()
    rows = np.vstack([np.column_stack([t, phi]), [[T_F] + [math.nan] * 6]])
    header = "t," + ",".join(names)
    np.savetxt(base / "trajectory_worst.csv", rows, delimiter=",", header=header, comments="")
    g = p.gains
    record = {"status": "converged", "preset": "robust", "mu": 0.5, "J": 0.02,
              "problem": {"config": str(PAPER), "t_f": T_F, "N": N,
                          "Q": game.problem.weights.Q.tolist(),
                          "R": game.problem.weights.R.tolist(),
                          "filter_time": game.problem.filter_time},
              "gains": {"K_P": list(g.K_P), "K_D": list(g.K_D), "K_I": list(g.K_I)},
              "worst_case": {"delta": [0.0] * game.problem.loop.n_x,
                             "phi_file": "trajectory_worst.csv",
                             "phi_columns": names}}
    path = base / "result.json"
    path.write_text(json.dumps(record))
    scen = base / "two.toml"
    scen.write_text('[[scenario]]\nname = "bias p1"\n[[scenario.fault]]\nkind = "bias"\n'
                    'channel = "p1"\nstart = 0.05\nvalue = 0.02\n'
                    '[[scenario]]\nname = "nominal"\n')
    return path, scen, (T_F / N) * float(np.sum(phi ** 2))


def no_figures(monkeypatch):
    """The figures are not what these tests check (they cost ~13 s here): stubs."""
    import minmaxpid.report.evaluation as report_evaluation
    import minmaxpid.report.validation as report_validation

    def stub(*args, **kwargs):
        Path([a for a in args if isinstance(a, Path)][0]).write_bytes(b"")
    monkeypatch.setattr(report_evaluation, "plot_scenario_responses", stub)
    monkeypatch.setattr(report_validation, "plot_replay", stub)


def test_cli_writes_the_scaled_section(result, tmp_path, monkeypatch):
    path, scen, target = result
    no_figures(monkeypatch)
    out = tmp_path / "val"
    rc, stdout, err = run_main(["validate", path, "--out", out, "--scenarios", scen,
                                "--samples", "0", "--no-nominal", "--scale-to-worst", "0.5,2"])
    assert rc in (0, 1), err
    v = json.loads((out / "validation.json").read_text())
    sc = v["scaled"]
    assert sc["target_phi2"] == pytest.approx(target, rel=1e-12)  # τ Σ φ*², the CSV read back
    assert sc["multiples"] == [0.5, 2.0]
    assert "no fault" in sc["scenarios"]["nominal"]["skipped"]
    bias = sc["scenarios"]["bias p1"]
    assert bias["phi2"] == pytest.approx(0.02 ** 2 * (T_F - 0.05), rel=1e-12)  # closed form
    for run, m in zip(bias["runs"], (0.5, 2.0)):
        assert run["multiple"] == m
        assert run["scale"] == pytest.approx(math.sqrt(m * target / bias["phi2"]), rel=1e-12)
        assert run["phi2"] == pytest.approx(m * target, rel=1e-7)
        assert run["bound"] == pytest.approx(0.02 + 0.5 * run["phi2"], rel=1e-12)
        assert run["margin"] == pytest.approx(run["bound"] - run["z2"], rel=1e-12)
        assert run["verdict"] in ("held", "violated")
        level = run["scale"] * 0.02  # the scaled bias against φ*'s peak on p1, 0.02
        assert v["certificate"]["phi_peak"][0] == pytest.approx(0.02, rel=1e-15)
        assert run["peak_ratio"] == pytest.approx(level / 0.02, rel=1e-9)
        assert run["beyond_peak"] == (["p1"] if level > 0.02 else [])
    smallest = min(bias["runs"], key=lambda r: r["relative"])
    assert sc["smallest"]["relative"] == smallest["relative"]
    assert sc["smallest"]["scenario"] == "bias p1"
    text = (out / "validation.md").read_text()
    assert "## Scenarios scaled to the worst case's fault energy" in text
    assert "| bias p1 |" in text and "no fault" in text
    assert "scaled to the worst case's fault energy" in stdout.lower()
    assert f"{100 * smallest['relative']:.3g} %" in stdout


@pytest.mark.parametrize("value", ["0", "-1", "x", "1,1", "nan", "1,,2"])
def test_cli_bad_scale_to_worst_exits_2(result, tmp_path, value):
    path, scen, _ = result
    out = tmp_path / "never"
    rc, _, err = run_main(["validate", path, "--out", out, "--scale-to-worst", value])
    assert rc == 2 and "--scale-to-worst" in err and repr(value) in err, err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()
