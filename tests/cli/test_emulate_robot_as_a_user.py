"""``softtripod emulate`` then ``softtripod robot robot/kit.toml``, run as a user runs them
(README, docs/hardware.md): two processes on fixed loopback ports chosen here, a third-party NatNet
client on the same ports, and the error paths of both commands (one line, no traceback)."""

import contextlib
import io
import json
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from softtripod import scenarios
from softtripod.hardware.robot_log import read_robot_log

pytestmark = [pytest.mark.network]

KIT = scenarios.path("robot/kit.toml")
# The console script when it is installed next to this interpreter, as a user types it.
_SCRIPT = Path(sys.executable).with_name("softtripod")
CLI = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "softtripod.cli.main"]


def _free_udp_ports(n):
    """n distinct UDP ports free on 127.0.0.1 now (bound, then released)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _port_free(port):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@contextlib.contextmanager
def _emulate(*args, duration_s=40, plant="nominal", ready_s=30.0):
    """Run ``softtripod emulate ARGS``; yield (process, its JSON line); always killed at the end."""
    proc = subprocess.Popen(CLI + ["emulate", "--plant", plant, "--protocol", "kit", *args,
                                   "--duration", str(duration_s)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], ready_s)
        assert ready, f"emulate printed nothing in {ready_s:g} s"
        line = proc.stdout.readline()
        assert line, proc.stderr.read()
        yield proc, line.strip()
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _robot(tmp_path, serial, natnet_json, *extra, timeout=60):
    return subprocess.run(CLI + ["robot", str(KIT), "--serial", serial, "--natnet", natnet_json,
                                 "--log", str(tmp_path / "log.csv"), "--quiet", *extra],
                          capture_output=True, text=True, timeout=timeout, cwd=tmp_path)


def _run_kit_against(tmp_path, command_port, data_port):
    with _emulate("--command-port", str(command_port), "--data-port", str(data_port)) as (emu, line):
        info = json.loads(line)
        assert info["natnet"] == {"address": "127.0.0.1", "command_port": command_port,
                                  "data_port": data_port, "multicast_group": "239.255.42.99"}
        robot = _robot(tmp_path, info["serial"], line, "--duration", "2.5",
                       "--summary", str(tmp_path / "summary.json"))
        assert robot.returncode == 0, robot.stderr
        assert emu.poll() is None                 # the emulator outlives its client
        emu.terminate()
        assert emu.wait(timeout=10) == 143           # SIGTERM, as the README says
    summary = json.loads(robot.stdout.strip().splitlines()[-1])
    assert summary == json.loads((tmp_path / "summary.json").read_text())
    assert summary["stop_reason"] == "duration" and summary["safe_pose_sent"]
    assert summary["last_board_deg"] == [93.0, 93.0, 93.0]        # the rest pose, u = 0
    assert summary["driver_write_failures"] == 0
    assert summary["mocap"]["packets_rejected"] == 0 and summary["mocap"]["frames_rejected"] == 0
    log = read_robot_log(tmp_path / "log.csv")
    control = log["event"] == "control"
    assert control.sum() == summary["cycles"] >= 0.8 * 2.5 * 120   # kept up with 120 Hz capture
    # kit.toml steps from the rest pose (P_y 32.7 mm) to y = 35 mm at t = 1 s: P is on its way up
    assert log["P_y_mm"][control][-1] > 34.0
    assert np.all(np.isfinite(log["u_sent_1_rad"][control]))
    return summary


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_emulate_then_robot_on_fixed_free_ports(tmp_path):
    _run_kit_against(tmp_path, *_free_udp_ports(2))


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_emulate_the_reduced_tripod_then_robot(tmp_path):
    """``emulate --plant reduced`` (its model built on first use when not cached) drives the kit."""
    command_port, data_port = _free_udp_ports(2)
    with _emulate("--command-port", str(command_port), "--data-port", str(data_port),
                  plant="reduced", duration_s=200, ready_s=240.0) as (emu, line):
        robot = _robot(tmp_path, json.loads(line)["serial"], line, "--duration", "2.5",
                       "--summary", str(tmp_path / "summary.json"))
        assert robot.returncode == 0, robot.stderr
        assert emu.poll() is None
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["stop_reason"] == "duration" and summary["safe_pose_sent"]
    log = read_robot_log(tmp_path / "log.csv")
    control = log["event"] == "control"
    assert control.sum() >= 0.8 * 2.5 * 120
    P_y = log["P_y_mm"][control]
    # At rest P_y is the reduced coarse tripod's 33.1 mm; kit.toml steps to 35 mm at t = 1 s
    # (measured: 34.07 mm at 2.5 s).
    assert abs(P_y[0] - 33.1) < 0.3 and P_y[-1] > P_y[0] + 0.5


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_emulate_then_robot_on_motives_default_ports(tmp_path):
    if not (_port_free(1510) and _port_free(1511)):
        pytest.skip("ports 1510/1511 are in use on this machine")
    with _emulate() as (emu, line):                         # no port flags: 1510 and 1511
        info = json.loads(line)
        assert (info["natnet"]["command_port"], info["natnet"]["data_port"]) == (1510, 1511)
        # kit.toml's own [mocap] table already names 1510/1511: only the serial port is given
        robot = subprocess.run(CLI + ["robot", str(KIT), "--serial", info["serial"],
                                      "--log", str(tmp_path / "log.csv"), "--duration", "1.5",
                                      "--quiet"],
                               capture_output=True, text=True, timeout=60, cwd=tmp_path)
        assert robot.returncode == 0, robot.stderr
        # a second emulator on the same defaults: one line naming the port and the flag, exit 2
        second = subprocess.run(CLI + ["emulate", "--duration", "1"], capture_output=True,
                                text=True, timeout=60)
        assert second.returncode == 2
        assert second.stderr.strip().splitlines() == [
            "softtripod emulate: error: NatNet command port 127.0.0.1:1510 is already in use; "
            "choose another with --command-port (0 = any free port)"]
    assert json.loads(robot.stdout.strip().splitlines()[-1])["stop_reason"] == "duration"


@pytest.mark.slow
@pytest.mark.timeout(90)
def test_a_third_party_natnet_client_reads_the_emulator_on_fixed_ports():
    natnet = pytest.importorskip("natnet")
    command_port, data_port = _free_udp_ports(2)
    with _emulate("--command-port", str(command_port), "--data-port", str(data_port),
                  "--unicast") as (emu, _):
        client = natnet.NatNetClient(server_ip_address="127.0.0.1", local_ip_address="127.0.0.1",
                                     command_port=command_port, data_port=data_port,
                                     use_multicast=False)
        frames = []
        client.on_data_frame_received_event.handlers.append(frames.append)
        with contextlib.redirect_stdout(io.StringIO()):
            client.connect(timeout=5.0)
            try:
                assert tuple(client.protocol_version.components[:2]) == (4, 1)
                deadline = time.monotonic() + 5.0
                while len(frames) < 60 and time.monotonic() < deadline:
                    client.update_sync()
                    time.sleep(0.002)
            finally:
                client.shutdown()
    assert len(frames) >= 60
    tripod = next(m for m in frames[-1].marker_sets if m.model_name == "tripod")
    # the nominal plant rests with P = (0, 32.7, 0) mm: the markers' centroid, in Motive's metres
    np.testing.assert_allclose(np.mean(tripod.marker_pos_list, axis=0) * 1000.0, [0, 32.7, 0],
                               atol=0.5)
    numbers = [f.prefix.frame_number for f in frames]
    assert numbers == sorted(numbers)


def test_emulate_starts_once_on_fixed_ports():
    command_port, data_port = _free_udp_ports(2)
    proc = subprocess.run(CLI + ["emulate", "--command-port", str(command_port), "--data-port",
                                 str(data_port), "--duration", "0.5"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1 and json.loads(lines[0])["natnet"]["command_port"] == command_port


@pytest.mark.parametrize("role", ["command", "data", "serial"])
def test_a_port_in_use_is_one_line_naming_the_flag(role):
    flag = {"command": "--command-port", "data": "--data-port", "serial": "--serial"}[role]
    kind = socket.SOCK_STREAM if role == "serial" else socket.SOCK_DGRAM
    with socket.socket(socket.AF_INET, kind) as busy:
        busy.bind(("127.0.0.1", 0))
        if role == "serial":
            busy.listen(1)
        port = busy.getsockname()[1]
        args = {"--command-port": "0", "--data-port": "0", "--serial": "pty", flag: str(port)}
        # by unicast the emulator sends from the data port; by multicast it leaves it to clients
        proc = subprocess.run(CLI + ["emulate", *[x for kv in args.items() for x in kv],
                                     "--unicast", "--duration", "1"],
                              capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert f"127.0.0.1:{port} is already in use" in lines[0] and f"with {flag} " in lines[0]


def test_emulate_config_errors_name_the_file(tmp_path):
    bad = tmp_path / "robot.toml"
    bad.write_text("[servo]\nsign = [2, 1, 1]\n")
    for path in (bad, tmp_path):           # a bad value; a directory
        proc = subprocess.run(CLI + ["emulate", "--config", str(path), "--duration", "0.1"],
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 1
        assert proc.stderr.count("\n") == 1 and str(path) in proc.stderr, proc.stderr


def test_robot_with_a_wrong_serial_port_writes_nothing(tmp_path):
    (tmp_path / "log.csv").write_text("yesterday's run\n")
    (tmp_path / "summary.json").write_text("{}")
    with _emulate("--command-port", "0", "--data-port", "0") as (_, line):
        robot = _robot(tmp_path, str(tmp_path / "no-such-tty"), line,
                       "--summary", str(tmp_path / "summary.json"))
    assert robot.returncode == 1 and robot.stdout == ""
    assert robot.stderr.count("\n") == 1 and "no-such-tty" in robot.stderr, robot.stderr
    assert (tmp_path / "log.csv").read_text() == "yesterday's run\n"
    assert (tmp_path / "summary.json").read_text() == "{}"


@pytest.mark.parametrize("where", ["under-a-file", "unwritable"])
def test_robot_refuses_a_log_it_cannot_write_before_touching_the_robot(tmp_path, where):
    (tmp_path / "somefile.txt").write_text("keep me")
    log = (tmp_path / "somefile.txt" / "log.csv") if where == "under-a-file" \
        else Path("/proc/softtripod-logs/log.csv")
    if where == "unwritable" and not sys.platform.startswith("linux"):
        pytest.skip("needs Linux's /proc (a directory no one can write, root included)")
    # No emulator is running: the log is refused before the capture or the board are opened.
    proc = subprocess.run(CLI + ["robot", str(KIT), "--serial", "/dev/null", "--log", str(log)],
                          capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and str(log) in proc.stderr, proc.stderr
    assert (tmp_path / "somefile.txt").read_text() == "keep me"
