"""The multi-rate runner: timing exactly as configured, ZOH, latency, drops, u_applied, limits."""

import numpy as np
import pytest

from softtripod.control.base import Controller
from softtripod.control.factory import build_controller
from softtripod.simulation.mocap import MotionCapture, MotionCaptureConfig
from softtripod.simulation.nominal_plant import NominalPlant, synthetic_model
from softtripod.simulation.references import ConstantReference, StepReference
from softtripod.simulation.runner import run_closed_loop
from softtripod.simulation.servo import ServoConfig


MODEL = synthetic_model()
class RecordingController(Controller):
    """Logs every call; its command is a known function of the capture time."""

    def __init__(self, command=lambda t: np.full(3, 0.1 * t)):
        self.command = command
        self.calls = []
        self.resets = []

    def reset(self, y0, t0=0.0, u0=None):
        self.resets.append((np.array(y0), t0, np.array(u0)))

    def step(self, y, t, ref, u_applied):
        self.calls.append((np.array(y), t, np.array(ref), np.array(u_applied)))
        return self.command(t)

    def diagnostics(self):
        return {"echo": np.array([len(self.calls), 0.0, 0.0])}


IDEAL_SERVO = ServoConfig(rate_max_rad_s=1e9, resolution_rad=0.0, dead_band_rad=0.0,
                          time_constant_s=0.0, range_rad=(-10.0, 10.0))


def _run(controller, mocap, duration=1.0, **kw):
    plant = NominalPlant(MODEL)
    return run_closed_loop(plant, controller, ConstantReference([0, 0, 0]), duration,
                           servo=kw.pop("servo", IDEAL_SERVO), mocap=mocap, dt_s=0.001, **kw)


def test_capture_times_latency_and_drops_are_exact():
    cfg = MotionCaptureConfig(rate_hz=100.0, latency_s=0.02, noise_mm=0.0, drop_probability=0.3,
                              seed=4)
    ctrl = RecordingController()
    result = _run(ctrl, cfg)
    probe = MotionCapture(cfg)
    probe.reset()
    dropped, _ = probe.draw(101)
    expected_frames = np.flatnonzero(~dropped)
    captured = np.round(result.t_capture * 100).astype(int)
    # frames delivered before the end, in order, none of the dropped ones
    delivered = expected_frames[expected_frames * 10 + 20 <= 1000]
    np.testing.assert_array_equal(captured, delivered)
    np.testing.assert_allclose(result.t - result.t_capture, 0.02, atol=1e-12)
    assert result.meta["frames"] == 101 and result.meta["frames_dropped"] == dropped.sum()
    assert len(ctrl.resets) == 1 and len(ctrl.calls) == len(result) - 1


def test_zero_order_hold_and_u_applied_at_capture_time():
    cfg = MotionCaptureConfig(rate_hz=100.0, latency_s=0.03, noise_mm=0.0)
    ctrl = RecordingController()
    result = _run(ctrl, cfg)
    # ideal servo: the angle applied at time t is the last command issued before t (ZOH)
    for (_, t_cap, _, fed) in ctrl.calls:
        issued = result.t < t_cap - 1e-12
        expected = result.u_cmd[issued][-1] if issued.any() else np.zeros(3)
        np.testing.assert_allclose(fed, expected, atol=1e-15)
    # and between two updates the applied angle holds the previous command
    np.testing.assert_allclose(result.u_applied[1:], result.u_cmd[:-1], atol=1e-15)


def test_u_feedback_modes():
    cfg = MotionCaptureConfig(rate_hz=100.0, latency_s=0.03, noise_mm=0.0)
    replica, true, command = RecordingController(), RecordingController(), RecordingController()
    _run(replica, cfg, u_feedback="replica")
    _run(true, cfg, u_feedback="true")
    res = _run(command, cfg, u_feedback="command")
    fed = lambda c: np.array([call[3] for call in c.calls])
    np.testing.assert_allclose(fed(replica), fed(true), atol=1e-15)
    assert np.abs(fed(command) - fed(true)).max() > 1e-3
    np.testing.assert_allclose(fed(command)[1:], res.u_cmd[1:-1], atol=1e-15)
    with pytest.raises(ValueError, match="u_feedback"):
        _run(RecordingController(), cfg, u_feedback="oracle")


def test_fixed_control_rate_uses_the_newest_frame():
    cfg = MotionCaptureConfig(rate_hz=200.0, latency_s=0.007, noise_mm=0.0)
    ctrl = RecordingController()
    result = _run(ctrl, cfg, control_rate_hz=50.0)
    ticks = np.round(result.t[1:] * 1000).astype(int)
    assert np.all(ticks % 20 == 0) and np.all(np.diff(ticks) == 20)
    # newest frame delivered by the tick: captured at floor((t - 7 ms) / 5 ms) * 5 ms
    expected = np.floor((result.t[1:] - 0.007) / 0.005 + 1e-9) * 0.005
    np.testing.assert_allclose(result.t_capture[1:], expected, atol=1e-12)


def test_reference_is_given_at_capture_time_and_logged_at_update_time():
    ref = StepReference([(0.2, [0, 5, 0])], initial_mm=[0, 0, 0])
    ctrl = RecordingController()
    plant = NominalPlant(MODEL)
    cfg = MotionCaptureConfig(rate_hz=100.0, latency_s=0.05, noise_mm=0.0)
    result = run_closed_loop(plant, ctrl, ref, 0.5, servo=IDEAL_SERVO, mocap=cfg, dt_s=0.001)
    for (_, t_cap, r, _) in ctrl.calls:
        assert r[0, 1] == (5.0 if t_cap >= 0.2 else 0.0)
    np.testing.assert_allclose(result.reference[:, 0, 1], np.where(result.t >= 0.2, 5.0, 0.0))
    assert result.diagnostics["echo"].shape == (len(result), 3)
    assert np.isnan(result.diagnostics["echo"][0]).all()


def test_progress_hook_is_called_to_the_end():
    seen = []
    _run(RecordingController(), MotionCaptureConfig(noise_mm=0.0), duration=0.5,
         progress=lambda done, total: seen.append((done, total)))
    assert 50 <= len(seen) <= 110 and seen[-1] == pytest.approx((0.5, 0.5))
    assert all(b[0] >= a[0] for a, b in zip(seen, seen[1:]))


def test_servo_limits_hold_in_closed_loop():
    servo = ServoConfig()
    rate = 6.0
    ctrl = build_controller({"kind": "proposed", "settling_time_s": 0.1, "u_min": servo.u_min,
                             "u_max": servo.u_max, "rate_max": rate,
                             "differentiator": {"method": "hosm", "L": 1e6}}, MODEL, 120.0)
    plant = NominalPlant(MODEL)
    P0 = plant.reset()
    ref = StepReference([(0.1, P0 + [15, 25, -15])], initial_mm=P0)   # asks far beyond the range
    result = run_closed_loop(plant, ctrl, ref, 1.5, servo=servo,
                             mocap=MotionCaptureConfig(noise_mm=0.2))
    assert result.u_cmd.min() >= servo.u_min - 1e-12 and result.u_cmd.max() <= servo.u_max + 1e-12
    lo, hi = servo.held_range_rad        # the range's ends on the servo-degree grid (model.angles)
    assert result.u_applied.min() >= lo - 1e-12 and result.u_applied.max() <= hi + 1e-12
    dt = np.diff(result.t)[:, None]
    assert np.all(np.abs(np.diff(result.u_cmd, axis=0)) <= rate * dt + 1e-9)
    assert np.all(np.abs(np.diff(result.u_applied, axis=0)) <= servo.rate_max_rad_s * dt + 1e-9)
    assert result.metrics()["saturated_fraction"] > 0.1     # the limits were really exercised


def test_proposed_controller_settles_a_10mm_step_with_realistic_sensing():
    """NOTES.md item 8: damped 3 Hz plant, 120 Hz capture, 5 ms latency, SG90 servos."""
    ctrl = build_controller({"kind": "proposed", "settling_time_s": 0.3,
                             "differentiator": {"method": "hosm", "L": 1e6}}, MODEL, 120.0)
    plant = NominalPlant(MODEL)
    u0 = [0.0, 0.0, 0.0]                       # the kit's rest pose (model.angles)
    P0 = plant.reset(u0)
    ref = StepReference([(0.2, P0 + [0, 10, 0])], initial_mm=P0)    # up: u grows to about 38 deg
    result = run_closed_loop(plant, ctrl, ref, 2.0, servo=ServoConfig(),
                             mocap=MotionCaptureConfig(rate_hz=120.0, latency_s=0.005, noise_mm=0.0),
                             u0=u0)
    m = result.metrics(band_mm=0.5)
    assert m["settling_time_s"] < 0.5
    assert m["steady_state_error_mm"] < 0.2 and m["overshoot_mm"] < 1.0


def test_bad_arguments():
    cfg = MotionCaptureConfig()
    with pytest.raises(TypeError, match="'plant'"):
        run_closed_loop("plant", RecordingController(), ConstantReference([0, 0, 0]), 1.0)
    with pytest.raises(ValueError, match="duration_s"):
        _run(RecordingController(), cfg, duration=-1.0)
    with pytest.raises(ValueError, match="control_rate_hz"):
        _run(RecordingController(), cfg, control_rate_hz=5000.0)


def test_a_failing_controller_keeps_the_rows_so_far():
    from softtripod.errors import NonFiniteError

    def command(t):
        if t > 0.3:
            raise NonFiniteError("controller blew up")
        return np.full(3, 0.1)

    with pytest.raises(NonFiniteError, match="blew up") as info:
        _run(RecordingController(command), MotionCaptureConfig(rate_hz=100.0, noise_mm=0.0))
    partial = info.value.partial_result
    assert 25 <= len(partial) <= 32 and partial.t_capture[-1] <= 0.3
