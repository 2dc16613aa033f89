"""Servo model: rounding, range, rate limit, lag, dead band, batch == streaming."""

import math

import numpy as np
import pytest

from softtripod.errors import NonFiniteError, NotResetError, ServoLimitError
from softtripod.model.angles import REST_SERVO_DEG, U_MAX_RAD, U_MIN_RAD, quantize_u, u_from_servo_deg
from softtripod.simulation.servo import ServoConfig, ServoModel, servo_response

DEG = math.pi / 180


def test_defaults_are_sg90():
    cfg = ServoConfig()
    assert cfg.range_rad == (U_MIN_RAD, U_MAX_RAD)            # SOFA's real-robot limits about rest
    assert np.degrees(cfg.range_rad) == pytest.approx((-30.14, 84.28), abs=0.005)
    assert 500 * DEG <= cfg.rate_max_rad_s <= 600 * DEG
    assert cfg.resolution_rad == pytest.approx(DEG)


def test_step_before_reset_raises():
    with pytest.raises(NotResetError, match="before reset"):
        ServoModel(ServoConfig()).step([0, 0, 0], 0.01)


def test_commands_are_clamped_then_floored_onto_the_boards_servo_degrees():
    servo = ServoModel(ServoConfig(time_constant_s=0.0, dead_band_rad=0.0))
    servo.reset()
    # u = 0 is servo degree 93.257 -> 93, which holds -0.257 deg; 20.6 deg -> 113.857 -> 113.
    target = servo.quantise([0.0, 20.6 * DEG, -10.6 * DEG])
    np.testing.assert_allclose(np.degrees(target) + REST_SERVO_DEG, [93, 113, 82], atol=1e-9)
    # the floor, not rounding: 0.7 deg above rest is servo degree 93.957 -> 93 (rounding: 94),
    # and 0.75 deg 94.007 -> 94
    held = np.degrees(servo.quantise([0.7 * DEG, 0.75 * DEG, -0.25 * DEG])) + REST_SERVO_DEG
    np.testing.assert_allclose(held, [93, 94, 93], atol=1e-9)
    # outside the range: clamped first, then floored (the lower limit holds degree 63, 0.12 deg
    # below U_MIN_RAD; the upper one degree 177)
    ends = servo.quantise([-200 * DEG, 200 * DEG, U_MIN_RAD])
    np.testing.assert_allclose(np.degrees(ends) + REST_SERVO_DEG, [63, 177, 63], atol=1e-9)
    assert ServoConfig().held_range_rad == pytest.approx((ends[0], ends[1]), abs=0)
    servo.step([-200 * DEG, 200 * DEG, 20.6 * DEG], 10.0)
    np.testing.assert_array_equal(servo.angle, servo.quantise([-200 * DEG, 200 * DEG, 20.6 * DEG]))


def test_quantisation_is_exactly_quantize_u(rng):
    servo = ServoModel()
    servo.reset()
    # random commands in the range, and the grid points themselves (each servo degree 63..177
    # must hold itself: the floor tolerates the degree-radian round trip)
    u = rng.uniform(U_MIN_RAD, U_MAX_RAD, size=(3000, 3))
    grid = u_from_servo_deg(np.arange(63, 178))
    for row in [*u, *np.column_stack([grid] * 3)]:
        np.testing.assert_array_equal(servo.quantise(row), quantize_u(np.clip(row, U_MIN_RAD, U_MAX_RAD)))
    np.testing.assert_array_equal(servo.quantise(np.full(3, grid[10])), np.full(3, grid[10]))


def test_other_resolutions_scale_the_servo_degree_grid():
    exact = ServoModel(ServoConfig(resolution_rad=0.0))
    exact.reset()
    np.testing.assert_array_equal(exact.quantise([0.1234, -0.2, 5.0]), [0.1234, -0.2, U_MAX_RAD])
    coarse = ServoModel(ServoConfig(resolution_rad=2 * DEG))
    coarse.reset()
    held = np.degrees(coarse.quantise([0.0, 20.6 * DEG, -10.6 * DEG])) + REST_SERVO_DEG
    np.testing.assert_allclose(held, [92, 112, 82], atol=1e-9)     # even servo degrees, floor


def test_rate_limit_and_range_hold_for_random_commands(rng):
    cfg = ServoConfig()
    commands = rng.uniform(-3, 3, size=(2000, 3))
    dt = 0.002
    angles = servo_response(cfg, commands, dt)
    prev = np.vstack([np.zeros(3), angles[:-1]])
    assert np.all(np.abs(angles - prev) <= cfg.rate_max_rad_s * dt + 1e-12)
    lo, hi = cfg.held_range_rad
    assert np.all(angles >= lo - 1e-12) and np.all(angles <= hi + 1e-12)
    assert lo < cfg.u_min and hi < cfg.u_max


def test_batch_equals_streaming(rng):
    cfg = ServoConfig()
    commands = rng.uniform(-1, 2, size=(300, 3))
    servo = ServoModel(cfg)
    servo.reset([0.1, 0.2, 0.3])
    streamed = np.array([servo.step(c, 0.005) for c in commands])
    batch = servo_response(cfg, commands, 0.005, u0=[0.1, 0.2, 0.3])
    np.testing.assert_allclose(batch, streamed, rtol=0, atol=1e-15)


def test_first_order_lag_is_exact_and_step_independent():
    cfg = ServoConfig(rate_max_rad_s=1e6, resolution_rad=0.0, dead_band_rad=0.0, time_constant_s=0.05)
    coarse, fine = ServoModel(cfg), ServoModel(cfg)
    coarse.reset(), fine.reset()
    coarse.step([0.5, 0.5, 0.5], 0.1)
    for _ in range(100):
        fine.step([0.5, 0.5, 0.5], 0.001)
    expected = 0.5 * (1 - math.exp(-0.1 / 0.05))
    assert coarse.angle == pytest.approx([expected] * 3, rel=1e-12)
    assert fine.angle == pytest.approx([expected] * 3, rel=1e-9)


def test_rate_limited_segment_then_lag():
    cfg = ServoConfig(rate_max_rad_s=2.0, resolution_rad=0.0, dead_band_rad=0.0, time_constant_s=0.1)
    servo = ServoModel(cfg)
    servo.reset()
    # error 1 rad > rate * tau = 0.2 rad: constant speed for 0.4 s, then exponential.
    servo.step([1.0, 0, 0], 0.4)
    assert servo.angle[0] == pytest.approx(0.8)
    servo.step([1.0, 0, 0], 0.1)
    assert servo.angle[0] == pytest.approx(1.0 - 0.2 * math.exp(-1.0))


def test_dead_band_stops_the_arm():
    cfg = ServoConfig(resolution_rad=0.0, dead_band_rad=0.01, time_constant_s=0.02)
    servo = ServoModel(cfg)
    servo.reset()
    servo.step([0.005, 0.0, 0.0], 1.0)        # inside the dead band: no motion
    assert servo.angle[0] == 0.0
    servo.step([0.5, 0.0, 0.0], 5.0)          # settles at the edge of the band
    assert servo.angle[0] == pytest.approx(0.49)


def test_bad_input_is_rejected_and_loses_nothing():
    servo = ServoModel(ServoConfig())
    servo.reset([0.1, 0.1, 0.1])
    with pytest.raises(NonFiniteError, match="command_rad"):
        servo.step([np.nan, 0, 0], 0.01)
    assert servo.angle == pytest.approx([0.1] * 3)
    with pytest.raises(ServoLimitError, match="u0"):
        servo.reset([2.0, 0, 0])
    with pytest.raises(ServoLimitError, match="u0"):     # below SOFA's lower limit
        servo.reset([U_MIN_RAD - 0.01, 0.1, 0.1])
    with pytest.raises(ValueError, match="rate_max_rad_s"):
        ServoConfig(rate_max_rad_s=0.0)
    with pytest.raises(ValueError, match="range_rad"):
        ServoConfig(range_rad=(1.0, -1.0))
