"""The real-time loop with a scripted capture source, a recording controller and a real driver."""

import threading
import time

import numpy as np
import pytest

from softtripod.errors import HardwareTimeout, NonFiniteError
from softtripod.hardware import robot_loop
from softtripod.hardware.config import LoopConfig, ReferenceConfig, ServoDriverConfig
from softtripod.hardware.replica import ServoReplica
from softtripod.hardware.robot_log import read_robot_log
from softtripod.hardware.robot_loop import RobotLoop, timing_figures
from softtripod.hardware.servo_driver import DriverState, ServoDriver
from softtripod.model.angles import REST_SERVO_DEG
from softtripod.simulation.reference_config import StepConfig
from softtripod.simulation.servo import ServoModel

pytestmark = [pytest.mark.network, pytest.mark.timeout(30)]

REST = np.array([0.0, 30.0, 0.0])


def _loop(tmp_path, controller, source, watchdog_s=0.25, replica=None, **loop_kw):
    loop_kw.setdefault("status_interval_s", 0.0)
    cfg = LoopConfig(log_path=str(tmp_path / "log.csv"), **loop_kw)
    driver = ServoDriver(ServoDriverConfig(endpoint="loop://", watchdog_s=watchdog_s, max_step_deg=90))
    replica = replica or ServoReplica(ServoModel())
    ref = ReferenceConfig(kind="constant", point_mm=(0.0, 32.0, 0.0))
    return RobotLoop(controller, driver, source, ref.build, cfg, replica)


def test_every_cycle_is_logged_with_increasing_times(tmp_path, scripted_mocap, recording_controller):
    ctrl = recording_controller()
    loop = _loop(tmp_path, ctrl, scripted_mocap(lambda t: REST, rate_hz=200.0), duration_s=0.5)
    summary = loop.run()
    assert summary.stop_reason == "duration"
    log = read_robot_log(tmp_path / "log.csv")
    control = log["event"] == "control"
    assert summary.cycles == control.sum() == len(ctrl.steps) - 5  # 5 warm-up steps
    assert 60 <= summary.cycles <= 101
    assert np.all(np.diff(log["t_s"][control]) > 0)
    assert np.all(np.diff(log["frame"][control]) > 0)
    assert np.allclose(log["ref_y_mm"][control], 32.0)
    assert np.allclose(log["error_mm"][control], 2.0)
    # the controller's command (0.02 rad = 1.15 deg) is written in whole board degrees, floored as
    # SOFA maps them (94.40 -> 94), and logged as the angle that degree holds (0.74 deg)
    assert np.allclose(log["u_sent_1_rad"][control], np.radians(94 - REST_SERVO_DEG))
    assert loop.driver.state is DriverState.CLOSED
    assert 150 < summary.timing["rate_hz"] < 230


def test_u_applied_is_the_replica_at_the_capture_time(tmp_path, scripted_mocap, recording_controller,
                                                       instant_servo):
    ctrl = recording_controller(gain=0.05)
    replica = ServoReplica(instant_servo(), latency_s=0.0)
    loop = _loop(tmp_path, ctrl, scripted_mocap(lambda t: REST, rate_hz=100.0), replica=replica,
                 duration_s=0.3)
    loop.run()
    # the 5 warm-up steps see zeros; the first cycle: nothing sent yet but the safe pose (u = 0:
    # board 93, -0.257 deg); afterwards the previous command on the board's grid (0.1 rad =
    # 5.73 deg: board 98.99 -> 98, 4.74 deg)
    assert np.allclose(ctrl.steps[0][2], 0.0)
    assert np.allclose(ctrl.steps[5][2], np.radians(93 - REST_SERVO_DEG))
    assert np.allclose(ctrl.steps[-1][2], np.radians(98 - REST_SERVO_DEG))
    assert ctrl.resets[-1][1] == 0.0 and np.allclose(ctrl.resets[-1][0], REST)


class _TimedReplica(ServoReplica):
    """Records, for every command, the loop-clock time it was given and the monotonic time of
    the call, and every capture time the applied angles were asked for."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.commands, self.queries = [], []

    def command(self, u_rad, t):
        self.commands.append((float(t), time.monotonic()))
        super().command(u_rad, t)

    def applied_at(self, t):
        self.queries.append(float(t))
        return super().applied_at(t)


def test_capture_time_alignment_with_a_known_latency(tmp_path, scripted_mocap,
                                                     recording_controller, instant_servo):
    # Frames reach the loop 20 ms after their markers were sampled. The loop's clock must count
    # from the first frame's *capture* (receive - latency): the controller's t and the replica's
    # query times are capture times, and a command sent at monotonic time w is recorded at
    # w - capture time of the first frame (within 1 ms), so that the applied angle at a capture
    # time never includes a command sent after it.
    latency = 0.020
    frames = []

    class Recorded(scripted_mocap):
        def read_frame(self, timeout_s=None):
            frame = super().read_frame(timeout_s)
            if frame is not None:
                frames.append(frame)
            return frame

    replica = _TimedReplica(instant_servo(), latency_s=0.0)
    ctrl = recording_controller()
    loop = _loop(tmp_path, ctrl, Recorded(lambda t: REST, rate_hz=100.0, latency_s=latency),
                 replica=replica, duration_s=0.4)
    loop.run()
    capture = {f.frame_number: f.receive_time_s - latency for f in frames}
    clock0 = frames[0].receive_time_s - latency          # the start frame's capture time
    log = read_robot_log(tmp_path / "log.csv")
    control = log["event"] == "control"
    assert control.sum() >= 20
    t_log = log["t_s"][control]
    expected = np.array([capture[int(n)] - clock0 for n in log["frame"][control]])
    np.testing.assert_allclose(t_log, expected, atol=1e-6)
    np.testing.assert_allclose([s[0] for s in ctrl.steps[5:]], t_log, atol=1e-6)  # log: us
    np.testing.assert_allclose(replica.queries[-len(t_log):], t_log, atol=1e-6)
    # commands: recorded on the same clock; w - t_cmd - clock0 is the few microseconds between
    # the loop reading the clock and the replica's call (2 * latency with receive + latency)
    offsets = np.array([w - t_cmd - clock0 for t_cmd, w in replica.commands[-len(t_log):]])
    assert offsets.min() >= -1e-6, offsets.min()
    assert np.median(offsets) < 1e-3 and np.percentile(offsets, 90) < 1e-3, offsets
    # each command is recorded at least one latency after the capture it answered
    t_cmd = np.array([c[0] for c in replica.commands[-len(t_log):]])
    assert np.all(t_cmd - t_log >= latency - 1e-3)


def test_capture_loss_holds_reports_and_resumes(tmp_path, scripted_mocap, recording_controller):
    ctrl = recording_controller()
    source = scripted_mocap(lambda t: REST, rate_hz=200.0)
    loop = _loop(tmp_path, ctrl, source, watchdog_s=0.1, duration_s=1.2, mocap_timeout_s=0.05)
    threading.Timer(0.3, source.paused.set).start()
    threading.Timer(0.7, source.paused.clear).start()
    summary = loop.run()
    assert summary.mocap_losses == 1 and summary.resumes == 1
    assert summary.driver_stalls >= 1            # the driver held the servos while no command came
    assert len(ctrl.resets) == 3                 # warm-up, first frame, resume
    log = read_robot_log(tmp_path / "log.csv")
    events = list(log["event"])
    assert events.count("loss") == 1 and events.count("resume") == 1
    i_loss, i_resume = events.index("loss"), events.index("resume")
    assert i_loss < i_resume and "control" in events[i_resume + 1:]
    gap = log["t_s"][i_resume] - log["t_s"][i_loss - 1]
    assert 0.3 < gap < 0.8                       # the 0.4 s pause, plus timer and frame slack


def test_capture_loss_stops_when_configured(tmp_path, scripted_mocap, recording_controller):
    source = scripted_mocap(lambda t: REST, rate_hz=200.0)
    loop = _loop(tmp_path, recording_controller(), source, duration_s=5.0, mocap_timeout_s=0.05,
                 on_mocap_loss="stop")
    threading.Timer(0.2, source.paused.set).start()
    t0 = time.monotonic()
    summary = loop.run()
    assert summary.stop_reason == "mocap_loss"
    assert time.monotonic() - t0 < 1.5
    assert loop.driver.state is DriverState.CLOSED


def test_give_up_after_a_long_loss(tmp_path, scripted_mocap, recording_controller):
    source = scripted_mocap(lambda t: REST, rate_hz=200.0)
    loop = _loop(tmp_path, recording_controller(), source, duration_s=5.0, mocap_timeout_s=0.05,
                 give_up_s=0.2)
    threading.Timer(0.2, source.paused.set).start()
    summary = loop.run()
    assert summary.stop_reason == "mocap_loss" and summary.duration_s < 1.5


def test_controller_failure_ends_at_the_safe_pose_and_keeps_the_log(tmp_path, scripted_mocap,
                                                                    recording_controller):
    loop = _loop(tmp_path, recording_controller(fail_at=20), scripted_mocap(lambda t: REST),
                 duration_s=5.0)
    with pytest.raises(NonFiniteError, match="u_rad"):
        loop.run()
    assert loop.driver.state is DriverState.CLOSED
    assert loop.summary.stop_reason == "error"
    log = read_robot_log(tmp_path / "log.csv")
    assert (log["event"] == "control").sum() == 20 - 5 - 1  # 5 warm-up steps, the failing one


def test_stop_event_and_the_log_is_readable_while_running(tmp_path, scripted_mocap,
                                                          recording_controller):
    stop = threading.Event()
    loop = _loop(tmp_path, recording_controller(), scripted_mocap(lambda t: REST), duration_s=None)
    seen = []

    def peek():
        time.sleep(0.3)
        seen.append(len(read_robot_log(tmp_path / "log.csv")["t_s"]))
        stop.set()

    threading.Thread(target=peek).start()
    summary = loop.run(stop)
    assert summary.stop_reason == "stop_event"
    assert seen and seen[0] >= 20           # rows were on disk while the loop ran
    assert summary.cycles >= seen[0]


def test_timer_pacing_runs_at_its_rate_with_a_faster_capture(tmp_path, scripted_mocap,
                                                              recording_controller):
    loop = _loop(tmp_path, recording_controller(), scripted_mocap(lambda t: REST, rate_hz=400.0),
                 pacing="timer", rate_hz=50.0, duration_s=0.6)
    summary = loop.run()
    assert 40 <= summary.timing["rate_hz"] <= 55
    frames = read_robot_log(tmp_path / "log.csv")["frame"]
    assert np.median(np.diff(frames)) >= 4  # 400 Hz capture, 50 Hz control: newest frame used


def test_no_first_frame_is_a_timeout(tmp_path, monkeypatch, scripted_mocap, recording_controller):
    monkeypatch.setattr(robot_loop, "STARTUP_TIMEOUT_S", 0.2)
    source = scripted_mocap(lambda t: REST)
    source.paused.set()
    loop = _loop(tmp_path, recording_controller(), source, duration_s=1.0)
    with pytest.raises(HardwareTimeout, match="no motion-capture frame"):
        loop.run()
    assert loop.driver.state is DriverState.CLOSED


def test_timing_figures():
    fig = timing_figures([0.01, 0.01, 0.012, 0.01], [1e-5, 2e-5])
    assert fig["period_p50_ms"] == pytest.approx(10.0)
    assert fig["jitter_max_ms"] == pytest.approx(2.0)
    assert fig["compute_p50_us"] == pytest.approx(15.0)
    assert np.isnan(timing_figures([], [])["rate_hz"])


def test_the_reference_kinds_start_from_the_first_measured_P():
    P0 = np.array([1.0, 30.0, 2.0])
    assert np.allclose(ReferenceConfig().build(P0).evaluate(5.0)[0], P0)   # "hold"
    steps = ReferenceConfig(kind="step", steps=[StepConfig(1.0, (0.0, 33.0, 0.0))]).build(P0)
    assert np.allclose(steps.evaluate(0.5)[0], P0) and np.allclose(steps.evaluate(1.5)[0], [0, 33, 0])
    paper = ReferenceConfig(kind="paper", offset_mm=(0.0, 30.0, 0.0)).build(P0)
    assert np.allclose(paper.evaluate(0.0)[0], [0.0, 40.0, 0.0])   # offset + (0, 10 cos 0, 0)


def test_link_budget():
    from softtripod.errors import ConfigError
    from softtripod.hardware.robot_loop import check_link_budget

    assert check_link_budget(ServoDriverConfig(protocol="kit"), 500.0) == pytest.approx(500 * 40 / 115200)
    assert check_link_budget(ServoDriverConfig(protocol="megapi"), 400.0) < 1.0
    with pytest.raises(ConfigError, match="loop.rate_hz"):
        check_link_budget(ServoDriverConfig(protocol="megapi"), 500.0)
