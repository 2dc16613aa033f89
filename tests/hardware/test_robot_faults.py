"""Faults of the real-time loop: a lost servo link, a silent MegaPi board, a wrong serial port, a
signal; what the loop does and what it reports (docs/hardware.md, "Faults and what the loop does")."""

import io
import os
import signal
import threading
import time

import numpy as np
import pytest

from softtripod.config import from_dict
from softtripod.errors import HardwareTimeout
from softtripod.hardware.config import LoopConfig, ReferenceConfig, RobotConfig, ServoDriverConfig
from softtripod.hardware.emulated_robot import EmulatedRobot, build_emulated_plant
from softtripod.hardware.replica import ServoReplica
from softtripod.hardware.robot_loop import FAILED_STOPS, RobotLoop, run_robot
from softtripod.hardware.servo_driver import SerialLinkError, ServoDriver
from softtripod.hardware.servo_emulator import ServoBoardEmulator
from softtripod.simulation.servo import ServoModel

pytestmark = [pytest.mark.network, pytest.mark.timeout(60)]

REST = np.array([0.0, 30.0, 0.0])


class MuteBoard(ServoBoardEmulator):
    """A MegaPi that reads and obeys every frame but never sends its "ok" replies."""

    def _handle(self, data):
        super()._handle(data)
        return b""


def _loop(tmp_path, controller, source, servo, status, **loop_kw):
    cfg = LoopConfig(log_path=str(tmp_path / "log.csv"), status_interval_s=0.0, **loop_kw)
    ref = ReferenceConfig(kind="constant", point_mm=(0.0, 32.0, 0.0))
    return RobotLoop(controller, ServoDriver(servo), source, ref.build,
                     cfg, ServoReplica(ServoModel()), status_stream=status)


@pytest.mark.parametrize("capture_too", [False, True], ids=["link-only", "link-and-capture"])
def test_a_lost_servo_link_stops_the_loop_and_says_the_safe_pose_was_not_sent(
        tmp_path, scripted_mocap, recording_controller, capture_too):
    board = ServoBoardEmulator(ServoDriverConfig().board_protocol(), "pty").start()
    source = scripted_mocap(lambda t: REST, rate_hz=200.0)
    status = io.StringIO()
    servo = ServoDriverConfig(endpoint=board.endpoint, watchdog_s=0.1)
    loop = _loop(tmp_path, recording_controller(), source, servo, status, duration_s=5.0,
                 on_mocap_loss="resume")
    killed = []

    def kill():  # the emulator dies: its pty closes (and, with capture_too, frames stop)
        deadline = time.monotonic() + 10.0
        while (loop.summary is None or loop.summary.cycles < 50) and time.monotonic() < deadline:
            time.sleep(0.01)  # first let the loop run (its warm-up may compile for a while)
        if capture_too:
            source.paused.set()
        board.stop()
        killed.append(time.monotonic())

    threading.Thread(target=kill).start()
    summary = loop.run()
    stopped = time.monotonic()
    assert summary.stop_reason == "serial_link" and summary.stop_reason in FAILED_STOPS
    assert not summary.safe_pose_sent
    assert summary.driver_write_failures >= 2          # the failed write, then the closing ramp
    assert "write failed" in summary.driver_error
    assert summary.last_board_deg is not None          # what last reached the link, board deg
    text = status.getvalue()
    assert "servo link lost" in text and "safe pose NOT sent" in text
    assert "servos at the safe pose" not in text
    # it stops within a cycle (link only) or within the watchdog period (capture gone too)
    assert stopped - killed[0] < (0.5 if capture_too else 0.2), stopped - killed[0]


def test_a_megapi_that_never_answers_is_warned_about_then_stops_the_loop(
        tmp_path, scripted_mocap, recording_controller):
    board = MuteBoard(ServoDriverConfig(protocol="megapi").board_protocol(), "pty").start()
    try:
        status = io.StringIO()
        servo = ServoDriverConfig(protocol="megapi", endpoint=board.endpoint, max_unanswered=60)
        loop = _loop(tmp_path, recording_controller(), scripted_mocap(lambda t: REST, rate_hz=200.0),
                     servo, status, duration_s=5.0)
        summary = loop.run()
    finally:
        board.stop()
    assert summary.stop_reason == "board_silent" and summary.stop_reason in FAILED_STOPS
    assert board.frames_received > 0                   # it read the commands
    assert summary.cycles < 62 and summary.duration_s < 1.0
    assert summary.replies_missing >= 60
    text = status.getvalue()
    assert "commands without a reply; the loop stops at 60" in text   # the warning, at 20
    assert "servo board silent" in text
    assert "safe pose written but not acknowledged" in text and "servos at the safe pose" not in text


def test_a_megapi_that_answers_runs_its_course(tmp_path, scripted_mocap, recording_controller):
    board = ServoBoardEmulator(ServoDriverConfig(protocol="megapi").board_protocol(), "pty").start()
    try:
        servo = ServoDriverConfig(protocol="megapi", endpoint=board.endpoint, max_unanswered=60)
        loop = _loop(tmp_path, recording_controller(), scripted_mocap(lambda t: REST, rate_hz=200.0),
                     servo, io.StringIO(), duration_s=1.0)
        summary = loop.run()
    finally:
        board.stop()
    assert summary.stop_reason == "duration" and summary.safe_pose_sent
    assert summary.cycles > 100 and summary.replies_missing == 0  # close() waits for the last replies


def _robot_tables(emulated, tmp_path, duration_s=5.0, **servo):
    tables = emulated.robot_tables()
    tables["servo"].update(servo)
    return {"model": "synthetic", "controller": {"kind": "pid", "settling_time_s": 0.6},
            **tables,
            "loop": {"duration_s": duration_s, "log_path": str(tmp_path / "log.csv"),
                     "status_interval_s": 0.0},
            "reference": {"kind": "hold"}}


def _robot_config(emulated, tmp_path, **servo):
    return from_dict(RobotConfig, _robot_tables(emulated, tmp_path, **servo))


def test_a_wrong_serial_port_leaves_an_existing_log_untouched(tmp_path):
    log = tmp_path / "log.csv"
    log.write_text("yesterday's run\n")
    plant, dt = build_emulated_plant("nominal")
    with EmulatedRobot(plant, command_port=0, data_port=0, dt_s=dt) as emulated:
        cfg = _robot_config(emulated, tmp_path, endpoint=str(tmp_path / "no-such-tty"))
        with pytest.raises(SerialLinkError, match="no-such-tty"):
            run_robot(cfg, status_stream=None)
        emulated.natnet.pause()
        cfg = _robot_config(emulated, tmp_path, endpoint=emulated.board.endpoint)
        with pytest.raises(HardwareTimeout, match="no motion-capture frame"):
            run_robot(cfg, status_stream=None)         # no first frame: no log either
    assert log.read_text() == "yesterday's run\n"


#: The child process of the signal test: runs the loop on the config in argv[1] (JSON), says
#: "running" once the log has 100 control rows, and prints its summary and status text as JSON at the end.
_SIGNALLED_CHILD = """
import dataclasses, io, json, pathlib, sys, threading, time
from softtripod.config import from_dict
from softtripod.hardware.config import RobotConfig
from softtripod.hardware.robot_loop import run_robot
cfg = from_dict(RobotConfig, json.loads(sys.argv[1]))
log = pathlib.Path(cfg.loop.log_path)
def announce():
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        if log.exists() and log.read_text().count("control") > 100:
            print("running", flush=True)
            return
        time.sleep(0.05)
threading.Thread(target=announce, daemon=True).start()
status = io.StringIO()
summary = run_robot(cfg, status_stream=status)
print(json.dumps({"summary": dataclasses.asdict(summary), "status": status.getvalue()},
                 default=str), flush=True)
"""


def test_a_signal_is_reported_as_signal_everywhere(tmp_path):
    # The loop runs in a child process, which gets the SIGINT: a signal sent to the test
    # runner's own process would be pytest's to handle (it aborts the session).
    import json
    import subprocess
    import sys

    plant, dt = build_emulated_plant("nominal")
    with EmulatedRobot(plant, command_port=0, data_port=0, dt_s=dt) as emulated:
        tables = _robot_tables(emulated, tmp_path, duration_s=20.0)
        proc = subprocess.Popen([sys.executable, "-c", _SIGNALLED_CHILD, json.dumps(tables)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert proc.stdout.readline().strip() == "running"
            proc.send_signal(signal.SIGINT)
            out, err = proc.communicate(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert proc.returncode == 0, err
    result = json.loads(out.strip().splitlines()[-1])
    summary = result["summary"]
    assert summary["stop_reason"] == "signal" and summary["safe_pose_sent"]
    assert summary["duration_s"] < 15.0                    # stopped by the signal, not the clock
    assert "stopped (signal)" in result["status"]
    assert summary["mocap"]["packets_rejected"] == 0 and summary["mocap"]["frames_received"] > 50
    assert summary["mocap"]["last_error"] is None and summary["mocap"]["rejections"] == {}
