"""Metrics on hand-built signals with known answers."""

import math

import numpy as np
import pytest

from softtripod.simulation import metrics as m


def test_settling_time_exact_and_interpolated():
    t = np.arange(0.0, 2.0001, 0.1)
    err = np.where(t < 0.75, 1.0, 0.0)          # leaves the band at 0.7, in from 0.8
    assert m.settling_time(t, err, 0.5, interpolate=False) == pytest.approx(0.8)
    ramp = np.clip(1.0 - t, 0, None)             # |e| = 1 - t crosses 0.5 at t = 0.5
    assert m.settling_time(t, ramp, 0.5) == pytest.approx(0.5)
    assert m.settling_time(t, ramp, 0.5, start_s=0.2) == pytest.approx(0.3)
    assert m.settling_time(t, np.zeros_like(t), 0.5) == 0.0
    assert m.settling_time(t, np.ones_like(t), 0.5) == math.inf
    vec = np.column_stack([0.3 * np.ones_like(t), 0.4 * np.ones_like(t)])   # norm 0.5: inside
    assert m.settling_time(t, vec, 0.5) == 0.0


def test_overshoot_along_the_step_direction():
    P = np.array([[0, 0, 0], [0, 8, 0], [0, 11.5, 3.0], [0, 10, 0]], float)
    assert m.overshoot(P, [0, 10, 0], [0, 0, 0]) == pytest.approx(1.5)
    assert m.overshoot(P[:2], [0, 10, 0], [0, 0, 0]) == 0.0
    with pytest.raises(ValueError, match="initial"):
        m.overshoot(P, [0, 0, 0], [0, 0, 0])


def test_iae_rms_max_steady_state():
    t = np.linspace(0, 1, 1001)
    err = np.column_stack([np.sin(2 * np.pi * t), np.zeros_like(t)])
    assert m.iae(t, err) == pytest.approx(2 / np.pi, rel=1e-5)
    assert m.rms_error(t, err) == pytest.approx(np.sqrt(0.5), rel=2e-3)
    assert m.max_error(t, err, start_s=0.5) == pytest.approx(1.0, abs=1e-5)
    assert m.max_error(t, err, start_s=0.0, end_s=0.1) == pytest.approx(np.sin(0.2 * np.pi))
    step = np.where(t < 0.8, 1.0, 0.25)
    assert m.steady_state_error(t, step, window_s=0.1) == pytest.approx(0.25)


def test_recovery_time_counts_from_release():
    t = np.arange(0, 3.0001, 0.01)
    err = np.where((t >= 1.0) & (t < 1.6), 2.0, 0.1)    # push 1.0-1.5, back at 1.6
    # last sample out at 1.59 (2.0), next in (0.1): linear crossing of 0.5 at 1.59 + 0.01 * 1.5 / 1.9
    assert m.recovery_time(t, err, release_time=1.5, band=0.5) == pytest.approx(0.09 + 0.01 * 1.5 / 1.9)
    assert m.settling_time(t, err, 0.5, start_s=1.5, interpolate=False) == pytest.approx(0.1)


def test_saturated_fraction():
    u = np.array([[0, 0, 0], [1.0, 0, 0], [0, -1.0, 0], [0.5, 0.5, 2.0]])
    assert m.saturated_fraction(u, -1.0, 1.0) == pytest.approx(0.75)


def test_shape_errors_and_json():
    with pytest.raises(ValueError, match="one sample per time"):
        m.iae([0, 1, 2], [1, 2])
    assert m.to_json_value(math.inf) is None and m.to_json_value(2) == 2.0


def test_settling_must_dwell_or_is_censored():
    t = np.linspace(0.0, 2.0, 2001)
    err = np.where(t < 1.7, 2.0, 0.1)          # enters the band 0.3 s before the end
    assert m.settling_time(t, err, 0.5) == pytest.approx(1.7, abs=1e-3)
    assert m.settling_time(t, err, 0.5, min_dwell_s=0.5) == math.inf
    assert m.settling_time(t, err, 0.5, min_dwell_s=0.3) == pytest.approx(1.7, abs=1e-3)
    assert m.recovery_time(t, err, 1.0, 0.5, min_dwell_s=0.5) == math.inf
    assert m.settling_time(t, np.zeros_like(t), 0.5, min_dwell_s=0.5) == 0.0


def _frames(pattern, n=240, rate_hz=120.0):
    t = np.arange(n) / rate_hz
    return t, np.column_stack([pattern(t)] * 3)


def test_rate_saturation_counts_with_range_saturation():
    rate = 9.52
    step = rate / 120.0
    # the ++--++-- cycle at the rate limit, inside the range: invisible to the range alone
    t, u = _frames(lambda t: step * np.cumsum(np.where((np.arange(t.size) // 2) % 2 == 0, 1.0, -1.0)))
    lim = m.limited_fractions(t, u, -1.0, 1.0, rate)
    assert lim["range"] == 0.0 and lim["rate"] > 0.99 and lim["any"] == lim["rate"]
    assert m.saturated_fraction(u, -1.0, 1.0) == 0.0
    # held at the upper limit: range only
    t, u = _frames(lambda t: np.full(t.size, 1.0))
    assert m.limited_fractions(t, u, -1.0, 1.0, rate) == {"range": 1.0, "rate": 0.0, "any": 1.0}


def test_high_frequency_rms_does_not_saturate_and_ignores_slow_motion():
    for amp in (0.01, 0.02, 0.04):      # a 30 Hz square wave: its RMS above 5 Hz is its amplitude
        t, u = _frames(lambda t: amp * np.sign(np.sin(2 * np.pi * 30.0 * t + 0.1)))
        assert m.high_frequency_rms(t, u, 5.0) == pytest.approx(amp, rel=0.02)
    t, u = _frames(lambda t: 0.5 * np.sin(2 * np.pi * 1.0 * t) + 0.3 * t)   # 1 Hz and a ramp
    assert m.high_frequency_rms(t, u, 5.0) < 1e-3
    t, u = _frames(lambda t: 0.01 * np.sin(2 * np.pi * 20.0 * t))
    assert m.high_frequency_rms(t, u, 5.0) == pytest.approx(0.01 / np.sqrt(2), rel=0.01)


def test_limit_cycle_needs_the_oscillation_at_the_end():
    rate = 9.52
    step = rate / 120.0
    cycle = lambda t: step * np.cumsum(np.where((np.arange(t.size) // 2) % 2 == 0, 1.0, -1.0))  # noqa: E731
    t, u = _frames(cycle)
    assert m.limit_cycle(t, u, rate, 5.0)
    # the same cycle that dies out after 1 s
    t, u = _frames(lambda t: np.where(t < 1.0, cycle(t), 0.0))
    assert not m.limit_cycle(t, u, rate, 5.0)
    # a small dither (0.2 degree) is no limit cycle
    t, u = _frames(lambda t: np.radians(0.2) * np.sign(np.sin(2 * np.pi * 30.0 * t + 0.1)))
    assert not m.limit_cycle(t, u, 100.0, 5.0)
