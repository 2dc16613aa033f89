"""``softtripod emulate`` and ``softtripod robot`` tried as a new user would, from the shipped
files' own instructions: the commands ``robot/kit.toml`` suggests run as written, with no false
warning and no "rate nan" on the status stream; ``emulate`` exits 130 on Ctrl-C and 143 on
SIGTERM; and a third-party NatNet client in Motive's default multicast mode reads the emulator on
the default ports beside ``softtripod robot`` (the emulator does not hold data port 1511)."""

import contextlib
import json
import re
import select
import shlex
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from softtripod import scenarios
from softtripod.hardware.natnet.protocol import (DEFAULT_MULTICAST_GROUP, NAT_FRAMEOFDATA,
                                                 decode_frame, decode_packet)

pytestmark = [pytest.mark.network]

_SCRIPT = Path(sys.executable).with_name("softtripod")
CLI = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "softtripod.cli.main"]


def _free_udp_ports(n):
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _port_free(port, address="127.0.0.1"):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((address, port))
        except OSError:
            return False
    return True


def _multicast_on_loopback():
    """Whether the kernel lets a socket join a group on the loopback interface."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("", 0))
            s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                         socket.inet_aton(DEFAULT_MULTICAST_GROUP) + socket.inet_aton("127.0.0.1"))
        return True
    except OSError:
        return False


@contextlib.contextmanager
def _emulate(args, duration_s=60):
    proc = subprocess.Popen(CLI + ["emulate", *args, "--duration", str(duration_s)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 30.0)
        assert ready, "emulate printed nothing in 30 s"
        line = proc.stdout.readline().strip()
        assert line, proc.stderr.read()
        yield proc, line
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _suggested_commands(name):
    """The ``softtripod ...`` command lines a shipped robot file's header comment suggests."""
    text = scenarios.path(name).read_text(encoding="utf-8")
    return [shlex.split(m.group(1)) for m in re.finditer(r"^#\s+(softtripod .*)$", text, re.M)]


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_the_commands_kit_toml_suggests_run_as_written_without_false_warnings(tmp_path):
    emulate_cmd, robot_cmd = _suggested_commands("robot/kit.toml")
    assert emulate_cmd[:2] == ["softtripod", "emulate"] and robot_cmd[:2] == ["softtripod", "robot"]
    command_port, data_port = _free_udp_ports(2)   # instead of 1510/1511, which may be taken here
    with _emulate(emulate_cmd[2:] + ["--command-port", str(command_port), "--data-port",
                                     str(data_port)]) as (emu, line):
        endpoints = json.loads(line)
        # the file's placeholders: the pty it names and the JSON object emulate printed
        args = [endpoints["serial"] if a == "/dev/pts/N" else line if a.startswith("{") else a
                for a in robot_cmd[1:]]
        robot = subprocess.run(CLI + args + ["--duration", "2.5", "--log",
                                             str(tmp_path / "log.csv")],
                               capture_output=True, text=True, timeout=60, cwd=tmp_path)
        assert emu.poll() is None
    assert robot.returncode == 0, robot.stderr
    summary = json.loads(robot.stdout.strip().splitlines()[-1])
    assert summary["stop_reason"] == "duration" and summary["cycles"] >= 0.8 * 2.5 * 120
    assert summary["replies_missing"] == 0
    lines = robot.stderr.strip().splitlines()
    status = [ln for ln in lines if ln.startswith("t ")]
    assert len(status) >= 5, robot.stderr                 # a status line every 0.25 s
    # the kit's board never replies: no warning about replies, and every rate is a number
    assert not any("reply" in ln or "replies" in ln for ln in lines), robot.stderr
    assert "nan" not in robot.stderr.lower(), robot.stderr
    first_rate = float(re.search(r"rate\s+([0-9.]+) Hz", status[0]).group(1))
    assert 60.0 < first_rate < 200.0
    assert lines[-1].startswith("stopped (duration)") and "servos at the safe pose" in lines[-1]


def test_the_shipped_robot_files_name_files_that_exist(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)               # a user's folder, not a checkout
    named = 0
    for name in ("robot/kit.toml", "robot/megapi.toml"):
        for command in _suggested_commands(name):
            for arg in (a for a in command if a.endswith(".toml")):
                assert Path(scenarios.resolve(arg)).is_file(), (name, arg)
                named += 1
    assert named == 3     # kit: robot; megapi: emulate --config and robot


@pytest.mark.timeout(60)
def test_emulate_exits_130_on_ctrl_c_and_143_on_sigterm():
    cases = [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")]
    with contextlib.ExitStack() as stack:     # both at once: each takes seconds to start
        running = [stack.enter_context(_emulate(["--command-port", "0", "--data-port", "0"]))
                   for _ in cases]
        for (emu, _), (signum, code, word) in zip(running, cases):
            emu.send_signal(signum)
            assert emu.wait(timeout=10) == code
            assert emu.stderr.read().strip().splitlines()[-1] == f"softtripod emulate: {word}"
    # (--duration ends with 0: test_emulate_robot_as_a_user.py::test_emulate_starts_once_...)


def _raw_multicast_client(port):
    """A receiver as libmotioncapture opens it: 0.0.0.0:port, SO_REUSEADDR, group joined on lo."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("0.0.0.0", port))
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                    socket.inet_aton(DEFAULT_MULTICAST_GROUP) + socket.inet_aton("127.0.0.1"))
    sock.setblocking(False)
    return sock


def _frames(sock, n, timeout_s=5.0):
    frames = []
    deadline = time.monotonic() + timeout_s
    while len(frames) < n and time.monotonic() < deadline:
        ready, _, _ = select.select([sock], [], [], 0.1)
        if ready:
            data, _ = sock.recvfrom(65536)
            message_id, payload = decode_packet(data)
            if message_id == NAT_FRAMEOFDATA:
                frames.append(decode_frame(payload, (4, 1)))
    return frames


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_co_located_multicast_client_reads_the_emulator_on_motives_default_ports(tmp_path):
    if not _multicast_on_loopback():
        pytest.skip("this kernel refuses multicast on the loopback interface")
    if not (_port_free(1510) and _port_free(1511, "0.0.0.0")):
        pytest.skip("ports 1510/1511 are in use on this machine")
    with _emulate(["--protocol", "kit"]) as (emu, line):      # Motive's defaults: nothing to add
        natnet = json.loads(line)["natnet"]
        assert natnet == {"address": "127.0.0.1", "command_port": 1510, "data_port": 1511,
                          "multicast_group": DEFAULT_MULTICAST_GROUP}
        # the emulator holds no socket on 1511: even an exclusive bind (no SO_REUSEADDR) works
        assert _port_free(1511, "0.0.0.0")
        third_party = _raw_multicast_client(1511)
        try:
            assert len(_frames(third_party, 30)) == 30
            # and beside it, softtripod robot with kit.toml's own [mocap]: 1510/1511, multicast
            robot = subprocess.Popen(CLI + ["robot", "robot/kit.toml", "--serial",
                                            json.loads(line)["serial"], "--duration", "2",
                                            "--log", str(tmp_path / "log.csv"), "--quiet"],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     cwd=tmp_path)
            try:
                time.sleep(1.0)
                during = _frames(third_party, 60)
                out, err = robot.communicate(timeout=60)
            finally:
                if robot.poll() is None:
                    robot.kill()
                    robot.wait()
        finally:
            third_party.close()
        assert emu.poll() is None
    assert robot.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["stop_reason"] == "duration" and summary["cycles"] >= 0.8 * 2 * 120
    assert summary["mocap"]["packets_rejected"] == 0
    # the third-party client kept reading while the robot ran, in order, P at about the rest pose
    assert len(during) == 60
    numbers = [f.frame_number for f in during]
    assert numbers == sorted(numbers)
    tripod = next(m for m in during[0].marker_sets if m.name == "tripod")
    centroid_mm = np.mean(tripod.positions, axis=0) * 1000.0
    assert 25.0 < centroid_mm[1] < 40.0


@pytest.mark.slow
@pytest.mark.timeout(90)
def test_the_natnet_package_in_multicast_mode_reads_the_emulator(tmp_path):
    natnet = pytest.importorskip("natnet")
    if not _multicast_on_loopback():
        pytest.skip("this kernel refuses multicast on the loopback interface")
    command_port, data_port = _free_udp_ports(2)
    import io

    with _emulate(["--command-port", str(command_port), "--data-port", str(data_port)]):
        client = natnet.NatNetClient(server_ip_address="127.0.0.1", local_ip_address="127.0.0.1",
                                     multicast_address=DEFAULT_MULTICAST_GROUP,
                                     command_port=command_port, data_port=data_port,
                                     use_multicast=True)
        frames = []
        client.on_data_frame_received_event.handlers.append(frames.append)
        with contextlib.redirect_stdout(io.StringIO()):
            client.connect(timeout=5.0)
            try:
                deadline = time.monotonic() + 5.0
                while len(frames) < 60 and time.monotonic() < deadline:
                    client.update_sync()
                    time.sleep(0.002)
            finally:
                client.shutdown()
    assert len(frames) >= 60
    numbers = [f.prefix.frame_number for f in frames]
    assert numbers == sorted(numbers)
