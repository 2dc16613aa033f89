"""Bringing a kit up and calibrating its twin, as a user runs the commands (subprocesses, fixed
free loopback ports):

- ``softtripod emulate --wiring ...`` then ``softtripod doctor``: the doctor finds the capture and
  its marker set, and names two swapped servos and a reversed one;
- a synthetic kit end to end: ``emulate --kit`` (E, damping, servo lag and capture frame off the
  defaults) -> ``robot --excite`` and a held-out run (the excitation at 1.5 times its
  amplitudes) -> ``calibrate --validate`` -> a
  scenario on the twin (``[plant] from = "twin.toml"``)."""

import contextlib
import select
import socket
import subprocess
import sys
import json
from pathlib import Path

import numpy as np
import pytest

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


@contextlib.contextmanager
def emulate(*args, duration_s=60, ready_s=60.0):
    """``softtripod emulate ARGS`` on two fixed free ports; yields its JSON line."""
    command, data = _free_udp_ports(2)
    proc = subprocess.Popen(CLI + ["emulate", *args, "--command-port", str(command),
                                   "--data-port", str(data), "--duration", str(duration_s)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], ready_s)
        assert ready, f"emulate printed nothing in {ready_s:g} s"
        line = proc.stdout.readline()
        assert line, proc.stderr.read()
        yield line.strip()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _doctor(line, *extra):
    serial = json.loads(line)["serial"]
    return subprocess.run(CLI + ["doctor", "--serial", serial, "--natnet", line, *extra],
                          capture_output=True, text=True, timeout=30)


@pytest.mark.timeout(90)
def test_doctor_names_swapped_and_reversed_servos(tmp_path):
    with emulate("--wiring", "2,1,-3") as line:
        proc = _doctor(line, "--json", str(tmp_path / "doctor.json"))
    out = proc.stdout
    assert proc.returncode == 1, out + proc.stderr
    assert "ok   natnet:" in out and "tripod (3 markers)" in out
    assert "FIX  servos: servos 1 and 2 are swapped" in out
    assert "FIX  servos: servo 3 turns its arm the wrong way" in out
    assert sum(line.startswith("FIX") for line in out.splitlines()) == 2
    report = json.loads((tmp_path / "doctor.json").read_text())
    assert report["wiring"] == [2, 1, -3] and report["duration_s"] < 10.0
    assert "Traceback" not in proc.stderr


@pytest.mark.slow
@pytest.mark.timeout(90)
def test_doctor_passes_a_well_wired_kit_and_reports_a_missing_server():
    with emulate() as line:
        proc = _doctor(line)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "doctor: nothing to fix" in proc.stdout
        assert "each servo moves its own arm the right way" in proc.stdout
    command, data = _free_udp_ports(2)
    gone = json.dumps({"serial": "/dev/null", "natnet": {"address": "127.0.0.1",
                                                         "command_port": command,
                                                         "data_port": data}})
    proc = _doctor(gone)
    assert proc.returncode == 1
    assert "FIX  natnet: no NatNet server" in proc.stdout and "Traceback" not in proc.stderr


KIT = {"young_kPa": 250.0, "damping": 0.016, "time_constant_s": 0.028,
       "rotation_deg": [1.0, -1.5, 0.8], "translation_mm": [1.0, -0.6, 1.5]}


def _robot(line, log, *extra):
    serial = json.loads(line)["serial"]
    proc = subprocess.run(CLI + ["robot", "robot/kit.toml", "--serial", serial, "--natnet", line,
                                 "--log", str(log), "--quiet", *extra],
                          capture_output=True, text=True, timeout=90)
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_synthetic_kit_calibrated_end_to_end(tmp_path):
    kit = tmp_path / "kit.toml"
    kit.write_text(f'[plant]\nkind = "reduced"\nbasis = "default"\ninternal_dt_s = 0.0095\n'
                   f'young_kPa = {KIT["young_kPa"]}\ndamping = {KIT["damping"]}\n'
                   f'[servo]\ntime_constant_s = {KIT["time_constant_s"]}\n'
                   f'[capture]\nrotation_deg = {KIT["rotation_deg"]}\n'
                   f'translation_mm = {KIT["translation_mm"]}\n')
    with emulate("--plant", "reduced", "--kit", str(kit), duration_s=200, ready_s=120) as line:
        _robot(line, tmp_path / "excite.csv", "--excite", "--duration", "9")
        _robot(line, tmp_path / "held.csv", "--excite", "--excite-scale", "1.5",
               "--duration", "8")
    twin = tmp_path / "twin.toml"
    proc = subprocess.run(CLI + ["calibrate", str(tmp_path / "excite.csv"), "--out", str(twin),
                                 "--validate", str(tmp_path / "held.csv"),
                                 "--json", str(tmp_path / "twin.json")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "RMS of P, predicted - measured" in proc.stdout
    report = json.loads((tmp_path / "twin.json").read_text())
    fit = report["fit"]
    assert report["servo"]["time_constant_s"] == pytest.approx(KIT["time_constant_s"], abs=0.002)
    # the damping moves P by 0.004 mm RMS per 10 % in free motion: recovered within 20 %, or
    # the report says the log could not pin it down
    if "damping" in fit["not_identified"]:
        assert "not identifiable" in fit["not_identified"]["damping"]
    elif report["plant"]["damping"] != pytest.approx(KIT["damping"], rel=0.2):
        assert "indicative only" in fit["poorly_identified"]["damping"]
    if "young_kPa" in fit["not_identified"]:
        # free motion barely strains the legs: E shows only through the sag and the fast modes
        assert "not identifiable" in fit["not_identified"]["young_kPa"]
    else:
        assert report["plant"]["young_kPa"] == pytest.approx(KIT["young_kPa"], rel=0.05)
    assert np.allclose(report["capture"]["rotation_deg"], KIT["rotation_deg"], atol=0.5)
    assert np.allclose(report["capture"]["translation_mm"], KIT["translation_mm"], atol=0.5)
    assert max(fit["rms_mm"]) < 0.2
    assert max(fit["validation"][0]["rms_mm"]) < 0.5          # the held-out run
    # the twin as a plant table of a scenario
    scenario = tmp_path / "on_twin.toml"
    text = (Path(__file__).resolve().parents[2] / "src/softtripod/scenarios/examples/step_y.toml"
            ).read_text()
    head, _, rest = text.partition("[plant]")
    rest = rest[rest.index("[sensor]"):]
    scenario.write_text(head + '[plant]\nfrom = "twin.toml"\n\n[servo]\nfrom = "twin.toml"\n\n'
                        + rest)
    proc = subprocess.run(CLI + ["simulate", str(scenario), "--out", str(tmp_path / "run"),
                                 "--duration", "0.5", "--no-plots"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
