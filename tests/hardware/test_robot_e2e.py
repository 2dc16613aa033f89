"""End to end on loopback: NatNet emulator + servo-board emulator + nominal plant + the real loop."""

import threading
import time

import numpy as np
import pytest

from softtripod.config import from_dict
from softtripod.hardware.config import RobotConfig, ServoDriverConfig
from softtripod.hardware.emulated_robot import EmulatedRobot, build_emulated_plant
from softtripod.hardware.robot_log import read_robot_log
from softtripod.hardware.robot_loop import run_robot

pytestmark = [pytest.mark.network, pytest.mark.slow]

TARGET = [0.0, 36.7, 0.0]     # 4 mm above the rest pose's 32.7 mm: positive angles raise P


def _config(emulated, tmp_path, protocol, controller, duration_s, **loop):
    tables = emulated.robot_tables()
    tables["servo"]["protocol"] = protocol
    return from_dict(RobotConfig, {
        "model": "synthetic", "controller": controller, **tables,
        "loop": {"duration_s": duration_s, "log_path": str(tmp_path / "log.csv"),
                 "status_interval_s": 0.0, **loop},
        "reference": {"kind": "step", "steps": [{"time_s": 0.3, "point_mm": TARGET}]}})


@pytest.mark.timeout(60)
@pytest.mark.parametrize("protocol, serial, kind", [("kit", "pty", "proposed"), ("megapi", 0, "pid")])
def test_loop_reaches_the_setpoint_and_logs_every_cycle(tmp_path, protocol, serial, kind):
    plant, dt = build_emulated_plant("nominal")
    with EmulatedRobot(plant, servo=ServoDriverConfig(protocol=protocol), serial_endpoint=serial,
                       command_port=0, data_port=0, rate_hz=120.0, dt_s=dt) as emulated:
        controller = ({"kind": "proposed", "settling_time_s": 0.4, "differentiator": {
            "method": "hosm", "order": 2, "scheme": "exact", "L": 3000.0}} if kind == "proposed"
            else {"kind": "pid", "settling_time_s": 0.6})
        cfg = _config(emulated, tmp_path, protocol, controller, 2.5)
        summary = run_robot(cfg, status_stream=None)
        log = read_robot_log(tmp_path / "log.csv")
        # the last frames may still be in the pty or socket: give the board a moment to read them
        deadline = time.monotonic() + 1.0
        while emulated.board.last_deg.tolist() != [93.0, 93.0, 93.0] and time.monotonic() < deadline:
            time.sleep(0.01)
        board_end = emulated.board.last_deg
    control = log["event"] == "control"
    assert summary.stop_reason == "duration"
    assert summary.cycles == control.sum() == len(log["t_s"])
    assert summary.cycles >= 0.8 * 2.5 * 120          # the loop kept up with the capture
    assert np.all(np.diff(log["frame"]) >= 1)
    t, err = log["t_s"], log["error_mm"]
    late = t > 2.0
    assert late.sum() > 30 and err[late].max() < 0.6   # within 0.6 mm of a 4 mm step after 1.7 s
    assert np.all(np.isfinite(log["u_applied_1_rad"]))
    # after the run the servos went back to the safe pose (board 93: the rest pose, u = 0)
    assert board_end.tolist() == [93.0, 93.0, 93.0]
    assert summary.timing["compute_p99_us"] < 5000


@pytest.mark.timeout(60)
def test_stopping_the_capture_mid_run_triggers_the_watchdogs(tmp_path):
    plant, dt = build_emulated_plant("nominal")
    with EmulatedRobot(plant, command_port=0, data_port=0, dt_s=dt) as emulated:
        cfg = _config(emulated, tmp_path, "kit", {"kind": "pid", "settling_time_s": 0.6}, 2.0,
                      mocap_timeout_s=0.1, on_mocap_loss="resume")
        cfg = from_dict(RobotConfig, {**_as_tables(cfg), "servo": {
            **_as_tables(cfg)["servo"], "watchdog_s": 0.15}})
        threading.Timer(0.8, emulated.natnet.pause).start()
        threading.Timer(1.3, emulated.natnet.resume).start()
        summary = run_robot(cfg, status_stream=None)
    assert summary.mocap_losses == 1 and summary.resumes == 1
    assert summary.driver_stalls >= 1
    log = read_robot_log(tmp_path / "log.csv")
    events = list(log["event"])
    assert events.count("loss") == 1 and events.count("resume") == 1
    assert events[-1] == "control"                      # control resumed after the gap


def _as_tables(cfg):
    from softtripod.config import to_dict

    return to_dict(cfg)


@pytest.mark.timeout(60)
def test_timer_pacing_with_the_real_client(tmp_path):
    plant, dt = build_emulated_plant("nominal")
    with EmulatedRobot(plant, command_port=0, data_port=0, rate_hz=120.0, dt_s=dt) as emulated:
        cfg = _config(emulated, tmp_path, "kit", {"kind": "pid", "settling_time_s": 0.6}, 1.5,
                      pacing="timer", rate_hz=50.0)
        summary = run_robot(cfg, status_stream=None)
    assert 40 <= summary.timing["rate_hz"] <= 55
    frames = read_robot_log(tmp_path / "log.csv")["frame"]
    assert np.median(np.diff(frames)) >= 2          # 120 Hz capture, 50 Hz control: newest frame
