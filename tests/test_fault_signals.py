"""The shape of every fault signal of :mod:`minmaxpid.evaluation.faults` (Section 3).

Reference values come from the faults' definitions in closed form (bias, ramp, spike, samples),
from an exact integral of the multisine (noise mean square), from numpy's FFT (noise band) and
from the two-state Markov chain the dropout process is (intermittent counts). The effect of the
reading faults on a simulated response is tested with the simulator, not here.
"""

import json
import math

import numpy as np
import pytest

from minmaxpid.evaluation.faults import (Bias, GainDrop, Intermittent, Noise, Ramp, Samples,
                                         Scenario, Spike, channel_index, channel_name,
                                         reading_joints)

T = np.linspace(0.0, 2.0, 2001)  # the paper's horizon on its 1 ms grid


# ---------------------------------------------------------------------------- additive, closed form
def test_bias_is_value_on_its_window_and_zero_outside():
    fault = Bias(channel=0, start=0.5, end=1.5, value=0.02)
    s = fault.signal(T)
    on = (T >= 0.5) & (T < 1.5)
    assert np.all(s[on] == 0.02) and np.all(s[~on] == 0.0)
    # [start, end): on at start exactly, off at end exactly
    assert fault.signal(0.5) == 0.02 and fault.signal(np.nextafter(0.5, 0)) == 0.0
    assert fault.signal(1.5) == 0.0
    assert fault.breakpoints() == (0.5, 1.5)
    assert s.shape == T.shape


def test_bias_without_end_never_ends():
    fault = Bias(channel=2, start=0.5, value=-0.01)
    assert fault.signal(1e6) == -0.01
    assert fault.breakpoints() == (0.5,)
    assert json.loads(json.dumps(fault.params()))["end"] is None  # JSON-ready: inf -> null


def test_ramp_slope_is_rate_and_zero_before_start():
    fault = Ramp(channel=1, start=0.5, rate=0.02)
    s = fault.signal(T)
    on = T >= 0.5
    slope, intercept = np.polyfit(T[on], s[on], 1)
    # closed form: rate·(t − start), so slope = rate and intercept = −rate·start
    assert slope == pytest.approx(0.02, rel=1e-9)
    assert intercept == pytest.approx(-0.01, rel=1e-9)
    assert np.all(s[~on] == 0.0)
    assert fault.signal(0.5) == 0.0  # continuous at the onset: only the slope jumps


def test_ramp_with_end_drops_to_zero():
    fault = Ramp(channel=0, start=0.5, end=1.0, rate=-0.1)
    assert fault.signal(0.99) == pytest.approx(-0.1 * 0.49)
    assert fault.signal(1.0) == 0.0
    assert fault.breakpoints() == (0.5, 1.0)


def test_spike_is_a_pulse_of_its_width_and_amplitude():
    fault = Spike(channel=0, start=1.0, amplitude=0.1, width=0.005)
    assert fault.end == pytest.approx(1.005)
    dt = 1e-6
    t = np.arange(0.99, 1.01, dt)
    s = fault.signal(t)
    on = s != 0.0
    assert np.all(s[on] == 0.1)
    # the pulse is one contiguous run, from start, as long as width (to one grid step)
    idx = np.flatnonzero(on)
    assert np.all(np.diff(idx) == 1)
    assert t[idx[0]] == pytest.approx(1.0, abs=dt) and on.sum() * dt == pytest.approx(0.005, abs=2 * dt)
    assert fault.breakpoints() == pytest.approx((1.0, 1.005))


def test_spike_at_time_zero_lists_only_its_end():
    assert Spike(channel=0, start=0.0, amplitude=1.0, width=0.01).breakpoints() == (0.01,)


# ---------------------------------------------------------------------------- noise
def _exact_mean_square(noise: Noise, length: float) -> float:
    """(1/L) ∫_0^L φ(t)² dt of the multisine φ = A Σ_k cos(ω_k t + θ_k), in closed form:
    cos a cos b = [cos(a − b) + cos(a + b)]/2 and ∫_0^L cos(w t + p) dt = (sin(wL + p) − sin p)/w."""
    f, theta = noise.frequencies_phases()
    amp2 = noise.sigma ** 2 * 2.0 / noise.components
    w_minus = 2 * np.pi * np.subtract.outer(f, f)
    w_plus = 2 * np.pi * np.add.outer(f, f)
    p_minus, p_plus = np.subtract.outer(theta, theta), np.add.outer(theta, theta)

    def integral(w, p):
        safe = np.where(w == 0.0, 1.0, w)
        return np.where(w == 0.0, length * np.cos(p), (np.sin(w * length + p) - np.sin(p)) / safe)

    return float(amp2 / (2 * length) * (integral(w_minus, p_minus) + integral(w_plus, p_plus)).sum())


def test_noise_is_deterministic_for_a_seed_and_differs_between_seeds():
    a = Noise(channel=0, sigma=0.01, bandwidth=20.0, seed=3).signal(T)
    b = Noise(channel=0, sigma=0.01, bandwidth=20.0, seed=3).signal(T)
    c = Noise(channel=0, sigma=0.01, bandwidth=20.0, seed=4).signal(T)
    assert np.array_equal(a, b)  # bit for bit
    assert not np.allclose(a, c)


def test_noise_mean_square_is_sigma_squared():
    noise = Noise(channel=0, sigma=0.01, bandwidth=20.0, seed=7)
    length, fs = 100.0, 400.0
    t = np.arange(0.0, length, 1.0 / fs)
    sampled = float(np.mean(noise.signal(t) ** 2))
    exact = _exact_mean_square(noise, length)
    # the samples reproduce the exact integral (a rectangle rule of a smooth periodic-ish signal) ...
    assert sampled == pytest.approx(exact, rel=1e-3)
    # ... and over a long window that is σ²: the cross terms of pairs k < l, each
    # (A²/L)(sin(w_kl L + p_kl) − sin p_kl)/w_kl with w_kl = 2π(f_k − f_l), average out over the
    # random phases with a standard deviation of at most (A²/L)(Σ_{k<l} 2/w_kl²)^½ (sin² ≤ 1;
    # 1.0 % of σ² for this draw, 0.66 % seen). Four of those is what this sample supports.
    f, _ = noise.frequencies_phases()
    w = 2 * np.pi * np.subtract.outer(f, f)[np.triu_indices(f.size, 1)]
    sd = noise.sigma ** 2 * (2.0 / noise.components) / length * np.sqrt(np.sum(2.0 / w ** 2))
    assert sd < 0.02 * noise.sigma ** 2  # the test is only as sharp as this
    assert abs(exact - noise.sigma ** 2) <= 4.0 * sd


def test_noise_has_no_power_above_its_bandwidth():
    bandwidth, fs, length = 20.0, 1000.0, 20.0
    t = np.arange(0.0, length, 1.0 / fs)
    x = Noise(channel=0, sigma=1.0, bandwidth=bandwidth, seed=11).signal(t)
    # Hann window: the record's ends would otherwise leak power across the whole spectrum
    power = np.abs(np.fft.rfft(x * np.hanning(t.size))) ** 2
    freq = np.fft.rfftfreq(t.size, 1.0 / fs)
    above = power[freq > bandwidth + 1.0].sum() / power.sum()  # 1 Hz = 20 bins past the main lobe
    assert above < 1e-3
    assert power[freq <= bandwidth].sum() / power.sum() > 0.99


def test_noise_is_zero_before_start():
    noise = Noise(channel=0, sigma=0.1, bandwidth=5.0, seed=0, start=0.5)
    assert np.all(noise.signal(T[T < 0.5]) == 0.0)
    assert np.any(noise.signal(T[T >= 0.5]) != 0.0)
    assert noise.breakpoints() == (0.5,)  # smooth inside: no breakpoint but the onset


# ---------------------------------------------------------------------------- samples
TS, VS = np.array([0.2, 0.5, 1.0]), np.array([1.0, -2.0, 3.0])


def test_samples_hold_reproduces_each_value_until_the_next_sample():
    fault = Samples(channel=0, t=TS, values=VS)
    for i in range(TS.size):
        hi = TS[i + 1] if i + 1 < TS.size else 2.0
        t = np.linspace(TS[i], hi, 50, endpoint=False)
        assert np.all(fault.signal(t) == VS[i])
    assert np.all(fault.signal(np.linspace(0.0, 0.2, 20, endpoint=False)) == 0.0)  # before t_0
    assert fault.signal(5.0) == 3.0  # after the last sample: holds it
    assert fault.breakpoints() == (0.2, 0.5, 1.0)


def test_samples_linear_interpolates_between_samples():
    fault = Samples(channel=0, t=TS, values=VS, interpolation="linear")
    # closed form: midpoints are the means of the neighbours
    assert fault.signal(0.35) == pytest.approx(-0.5)
    assert fault.signal(0.75) == pytest.approx(0.5)
    assert np.array_equal(fault.signal(TS), VS)
    assert fault.signal(0.1) == 0.0 and fault.signal(3.0) == 3.0


def test_samples_are_windowed_by_start_and_end():
    fault = Samples(channel=0, t=TS, values=VS, start=0.4, end=0.8)
    assert fault.signal(0.3) == 0.0 and fault.signal(0.45) == 1.0
    assert fault.signal(0.6) == -2.0 and fault.signal(0.8) == 0.0
    assert fault.breakpoints() == (0.4, 0.5, 0.8)


# ---------------------------------------------------------------------------- intermittent
def test_intermittent_random_is_reproducible_and_differs_between_seeds():
    kwargs = dict(mode="zero", rate=3.0, duration=0.05, t_f=2.0, start=0.5)
    a = Intermittent.random(0, seed=5, **kwargs)
    assert a == Intermittent.random(0, seed=5, **kwargs)
    assert a.intervals != Intermittent.random(0, seed=6, **kwargs).intervals


def test_intermittent_intervals_are_disjoint_sorted_and_inside_the_window():
    for seed in range(200):
        fault = Intermittent.random(1, mode="hold", rate=4.0, duration=0.05, seed=seed,
                                    t_f=2.0, start=0.5)
        flat = np.array(fault.intervals).reshape(-1)
        assert np.all(np.diff(flat) >= 0.0)  # sorted, a < b, and no overlap
        assert all(a < b for a, b in fault.intervals)
        assert flat.size == 0 or (flat[0] >= 0.5 and flat[-1] <= 2.0)
        assert fault.breakpoints() == tuple(sorted(set(flat) | {0.5}))


def test_intermittent_mean_number_of_dropouts():
    rate, duration, start, t_f = 2.0, 0.02, 0.5, 2.0
    length = t_f - start
    counts = np.array([len(Intermittent.random(0, mode="zero", rate=rate, duration=duration,
                                               seed=s, t_f=t_f, start=start).intervals)
                       for s in range(1000)])
    # Reference: the process is a two-state Markov chain (connected -> dropout at rate λ = rate,
    # back at μ = 1/duration), starting connected; dropouts start at λ·P(connected at t), so
    # E[N] = λ [μ L/(λ+μ) + λ (1 − e^{−(λ+μ) L})/(λ+μ)²]. It is a little below rate·L, since no
    # dropout can start during one.
    lam, mu = rate, 1.0 / duration
    expected = lam * (mu * length / (lam + mu)
                      + lam * (1.0 - math.exp(-(lam + mu) * length)) / (lam + mu) ** 2)
    stderr = counts.std() / math.sqrt(counts.size)
    assert abs(counts.mean() - expected) < 4 * stderr
    assert counts.mean() == pytest.approx(rate * length, rel=0.10)


def test_intermittent_active_only_on_its_intervals_and_window():
    fault = Intermittent(channel=0, start=0.3, end=1.2, intervals=((0.1, 0.4), (1.0, 1.5)))
    assert not fault.active(0.2)  # inside an interval, but before start
    assert fault.active(0.35) and not fault.active(0.4) and not fault.active(0.7)
    assert fault.active(1.1) and not fault.active(1.3)  # the window's end cuts the interval
    assert fault.breakpoints() == (0.1, 0.3, 0.4, 1.0, 1.2, 1.5)
    assert fault.reading and GainDrop(channel=0, delta=0.1).reading and not Bias(0).reading


# ---------------------------------------------------------------------------- channels
def test_channel_names_and_indices_round_trip():
    assert [channel_index(n, 3, 2) for n in ("p1", "p3", "v1", "v2")] == [0, 2, 3, 4]
    assert [channel_name(i, 3) for i in range(5)] == ["p1", "p2", "p3", "v1", "v2"]


def test_reading_joints_needs_a_unit_column():
    F_p = np.array([[1.0, 0.5], [0.0, 1.0]])  # channel p2 reaches two joints
    F_v = np.array([[0.0], [1.0]])             # channel v1 is joint 2's own sensor
    assert reading_joints(F_p, F_v) == [0, None, 1]
    assert reading_joints(2.0 * np.eye(2), np.eye(2)) == [None, None, 0, 1]


# ---------------------------------------------------------------------------- validation
@pytest.mark.parametrize("build, error, match", [
    (lambda: Bias(channel=-1), ValueError, "channel must be a non-negative channel index, got -1"),
    (lambda: Bias(channel=True), ValueError, "channel must be a non-negative channel index"),
    (lambda: Bias(channel=0, start=-0.1), ValueError, "start must be non-negative, got -0.1"),
    (lambda: Bias(channel=0, start=1.0, end=0.5), ValueError, "end must be after start = 1 s"),
    (lambda: Bias(channel=0, end=float("nan")), TypeError, "end must be a number of seconds"),
    (lambda: Bias(channel=0, value=float("nan")), ValueError, "value must be finite"),
    (lambda: Bias(channel=0, value="0.1"), TypeError, "value must be a number, got '0.1'"),
    (lambda: Ramp(channel=0, rate=float("inf")), ValueError, "rate must be finite"),
    (lambda: Spike(channel=0, width=0.0), ValueError, "width must be positive, got 0.0"),
    (lambda: Noise(channel=0, sigma=-1.0), ValueError, "sigma must be non-negative"),
    (lambda: Noise(channel=0, bandwidth=0.0), ValueError, "bandwidth must be positive"),
    (lambda: Noise(channel=0, seed=-1), ValueError, "seed must be a non-negative integer"),
    (lambda: Noise(channel=0, seed=1.5), ValueError, "seed must be a non-negative integer, got 1.5"),
    (lambda: Noise(channel=0, components=0), ValueError, "components must be a positive integer"),
    (lambda: Samples(channel=0, t=[0.0, 1.0], values=[1.0]), ValueError, "as many times as values"),
    (lambda: Samples(channel=0, t=[1.0, 0.0], values=[1.0, 2.0]), ValueError, "strictly increasing"),
    (lambda: Samples(channel=0, t=[0.0], values=[np.nan]), ValueError, "finite numbers"),
    (lambda: Samples(channel=0, interpolation="cubic"), ValueError, "interpolation must be 'hold' or"),
    (lambda: GainDrop(channel=0, delta=1.5), ValueError, r"delta must lie in \[-1, 1\]"),
    (lambda: Intermittent(channel=0, mode="off"), ValueError, "mode must be 'zero' or 'hold', got 'off'"),
    (lambda: Intermittent(channel=0, intervals=((0.5, 0.4),)), ValueError, "finite a < b"),
    (lambda: Intermittent(channel=0, intervals=((1.0,),)), ValueError, "pairs"),
    (lambda: Intermittent(channel=0, intervals=((0.1, 0.5), (0.4, 0.6))), ValueError, "must not overlap"),
    (lambda: Intermittent.random(0, mode="zero", rate=0.0, duration=0.1, seed=0, t_f=2.0),
     ValueError, "rate must be positive"),
    (lambda: Intermittent.random(0, mode="zero", rate=1.0, duration=-1.0, seed=0, t_f=2.0),
     ValueError, "duration must be positive"),
    (lambda: channel_index("x1", 3, 3), ValueError, r"channel must be 'p<j>'.*valid: p1..p3, v1..v3"),
    (lambda: channel_index("p4", 3, 3), ValueError, "channel 'p4' does not exist; valid: p1..p3"),
    (lambda: Scenario("", "bias"), ValueError, "non-empty name"),
    (lambda: Scenario("a", "bias", (1.0,)), TypeError, "faults must be Fault objects"),
])
def test_bad_parameters_are_rejected(build, error, match):
    with pytest.raises(error, match=match):
        build()
