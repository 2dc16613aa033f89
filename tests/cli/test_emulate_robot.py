"""``softtripod emulate`` and ``softtripod robot`` as processes: JSON endpoints, SIGTERM, crash safety."""

import json
import os
import select
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from softtripod.config import dumps_toml
from softtripod.hardware.config import ServoDriverConfig
from softtripod.hardware.emulated_robot import EmulatedRobot, build_emulated_plant
from softtripod.hardware.robot_log import read_robot_log

pytestmark = [pytest.mark.network, pytest.mark.slow]

CLI = [sys.executable, "-m", "softtripod.cli.main"]


def _first_line(proc, timeout=20.0):
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    assert ready, "no output in time"
    return proc.stdout.readline()


@pytest.mark.timeout(60)
@pytest.mark.parametrize("protocol, serial", [("kit", "pty"), ("megapi", "0")])
def test_emulate_prints_endpoints_then_serves_both_protocols(protocol, serial):
    from softtripod.hardware.natnet import NatNetClient, NatNetClientConfig
    from softtripod.hardware.servo_driver import ServoDriver

    proc = subprocess.Popen(CLI + ["emulate", "--protocol", protocol, "--serial", serial,
                                   "--command-port", "0", "--data-port", "0", "--unicast",
                                   "--duration", "30"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        info = json.loads(_first_line(proc))
        assert set(info) == {"serial", "natnet"}
        assert set(info["natnet"]) == {"address", "command_port", "data_port"}
        nat = info["natnet"]
        for source in ("marker_set", "rigid_body"):
            cfg = NatNetClientConfig(server_address=nat["address"], command_port=nat["command_port"],
                                     data_port=nat["data_port"], source=source)
            with NatNetClient(cfg) as client:
                frame = client.read_frame(2.0)
                assert frame is not None
                assert np.allclose(frame.P_mm, [0.0, 32.7, 0.0], atol=0.5)   # P at rest, u = 0
        drv = ServoDriver(ServoDriverConfig(protocol=protocol, endpoint=info["serial"],
                                            max_step_deg=30.0))
        with drv:
            drv.send(np.radians([20.0, 20.0, 20.0]))
            time.sleep(0.8)
            with NatNetClient(cfg) as client:
                frame = client.read_frame(2.0)
            assert frame.P_mm[1] > 33.2           # the commanded angles (arm tips up) raised P
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 143       # SIGTERM's exit status, as the README says
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _robot_file(tmp_path, emulated, safe_pose_deg, duration_s=None):
    tables = emulated.robot_tables()
    tables["servo"]["safe_pose_deg"] = list(safe_pose_deg)
    loop = {"log_path": str(tmp_path / "log.csv"), "status_interval_s": 0.2}
    if duration_s is not None:
        loop["duration_s"] = duration_s
    data = {"model": "synthetic", **tables, "loop": loop,
            "reference": {"kind": "step",   # 3 mm below rest
                          "steps": [{"time_s": 0.3, "point_mm": [0.0, 29.7, 0.0]}]},
            "controller": {"kind": "pid", "settling_time_s": 0.6}}
    path = tmp_path / "robot.toml"
    path.write_text(dumps_toml(data))
    return path


@pytest.mark.timeout(60)
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_leaves_the_servos_at_the_safe_pose(tmp_path, signum):
    plant, dt = build_emulated_plant("nominal")
    with EmulatedRobot(plant, servo=ServoDriverConfig(), command_port=0, data_port=0,
                       dt_s=dt) as emulated:
        path = _robot_file(tmp_path, emulated, safe_pose_deg=(5.0, 5.0, 5.0))
        proc = subprocess.Popen(CLI + ["robot", str(path)], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 20
            while (not (tmp_path / "log.csv").exists()
                   or len(read_robot_log(tmp_path / "log.csv")["t_s"]) < 150):
                assert time.monotonic() < deadline and proc.poll() is None, proc.stderr.read()
                time.sleep(0.05)
            # moved towards the set-point (u about -11 deg), away from the safe pose (board 98)
            assert emulated.board.last_deg[1] < 96
            proc.send_signal(signum)
            out, err = proc.communicate(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 0, err
        summary = json.loads(out.strip().splitlines()[-1])
        assert summary["stop_reason"] == "signal"
        end = time.monotonic() + 1.0
        while emulated.board.last_deg.tolist() != [98.0, 98.0, 98.0] and time.monotonic() < end:
            time.sleep(0.01)
        assert emulated.board.last_deg.tolist() == [98.0, 98.0, 98.0]   # 5 deg: floor(98.257)
        assert "stopped (signal)" in err and "servos at the safe pose" in err and "rate" in err
        log = read_robot_log(tmp_path / "log.csv")
        assert (log["event"] == "control").sum() == summary["cycles"]


@pytest.mark.timeout(60)
def test_an_abrupt_kill_loses_at_most_the_last_row(tmp_path):
    plant, dt = build_emulated_plant("nominal")
    with EmulatedRobot(plant, command_port=0, data_port=0, dt_s=dt) as emulated:
        path = _robot_file(tmp_path, emulated, safe_pose_deg=(0.0, 0.0, 0.0))
        proc = subprocess.Popen(CLI + ["robot", str(path), "--quiet"], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 20
            while (not (tmp_path / "log.csv").exists()
                   or len(read_robot_log(tmp_path / "log.csv")["t_s"]) < 100):
                assert time.monotonic() < deadline and proc.poll() is None
                time.sleep(0.02)
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
        log = read_robot_log(tmp_path / "log.csv")
        assert len(log["t_s"]) >= 100
        assert np.all(np.diff(log["cycle"]) == 1)        # no row lost in the middle


def test_robot_with_a_broken_file_is_a_one_line_error(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text('[controller]\nkind = "pid"\n[loop]\nrate_hz = "fast"\n')
    proc = subprocess.run(CLI + ["robot", str(path)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert "loop.rate_hz" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_emulate_rejects_a_bad_serial_endpoint():
    proc = subprocess.run(CLI + ["emulate", "--serial", "usb"], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 1 and "--serial" in proc.stderr


def test_emulate_on_a_busy_port_is_a_one_line_error():
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        proc = subprocess.run(CLI + ["emulate", "--command-port", str(busy.getsockname()[1]),
                                     "--data-port", "0", "--duration", "1"],
                              capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "already in use; choose another with --command-port" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
