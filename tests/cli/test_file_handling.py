"""Issue 13, CLI half: every file the command line reads or writes fails in one line, as a process.

Each case runs ``softtripod ...`` exactly as a user would and checks the exit code, that stderr is
one line naming the file (no traceback), and that outputs that existed before a failed run are
unchanged byte for byte.
"""

import builtins
import io
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from softtripod import scenarios
from softtripod.cli.main import main
from softtripod.identification import named_excitation, write_log
from softtripod.model import NominalModel
from softtripod.simulation import runner

STEP = scenarios.path("examples/step_y.toml")
PRECIOUS = b"precious output of an earlier run\n"
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


def _softtripod() -> str:
    script = Path(sys.executable).with_name("softtripod")
    found = str(script) if script.exists() else shutil.which("softtripod")
    assert found, "the softtripod command is not installed (pip install -e .)"
    return found


CLI = [_softtripod()]


def _run(*args, timeout=120):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


def _assert_one_line(proc, *needles, code=1):
    err = proc.stderr
    assert proc.returncode == code, (proc.returncode, err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert str(needle) in err, (needle, err)


@pytest.fixture(scope="module")
def good_log(tmp_path_factory):
    """A short identification log (model response to the paper-fast excitation)."""
    from scipy.integrate import solve_ivp

    true = NominalModel(A_v=-3.0 * np.eye(3), A_p=-150.0 * np.eye(3),
                        B=np.array([[180.0, 40.0, 0.0], [20.0, 200.0, -30.0], [-30.0, 50.0, 210.0]]))
    signal_ = named_excitation("paper-fast")
    t = np.arange(0.0, 4.0, 1.0 / 120.0)
    sol = solve_ivp(lambda s, x: np.r_[x[3:], true.acceleration(x[:3], x[3:], signal_.evaluate(s))],
                    (0.0, t[-1]), np.zeros(6), t_eval=t, rtol=1e-9, atol=1e-9)
    path = tmp_path_factory.mktemp("log") / "log.csv"
    write_log(path, t, sol.y[:3].T, signal_.evaluate(t))
    return path


def _make_bad(path: Path, kind: str) -> Path:
    if kind == "directory":
        path.mkdir()
    elif kind == "binary":
        path.write_bytes(bytes(range(256)) * 8)
    elif kind == "latin-1":
        path.write_bytes("t,P_x,P_y,P_z\n0,caf\u00e9,1,2\n".encode("latin-1"))
    elif kind == "unreadable":
        path.write_text("t,x\n0,1\n")
        path.chmod(0)
    return path


KINDS = ["directory", "binary", "latin-1",
         pytest.param("unreadable", marks=pytest.mark.skipif(
             IS_ROOT, reason="root reads chmod-000 files; test_unreadable_inputs_in_process "
                             "simulates the refusal with a patched open"))]
REASONS = {"directory": "is a directory", "binary": "binary file", "latin-1": "not a UTF-8 text file",
           "unreadable": "permission denied"}


def _commands(bad: Path, tmp: Path, log: Path):
    """(argv, outputs that must survive) for every way a command reads a file given by the user."""
    scenario_with_model = tmp / "scenario_model.toml"
    # the example with its [model] table replaced by a model file
    scenario_with_model.write_text(re.sub(r"\[model\][^\[]*", f'[model]\nsource = "{bad}"\n\n',
                                          STEP.read_text(), count=1))
    out_file, out_dir, out_png = tmp / "out.csv", tmp / "run", tmp / "pose.png"
    return {
        "simulate scenario": (["simulate", bad, "--out", out_dir], [out_dir / "log.csv"]),
        "simulate model file": (["simulate", scenario_with_model, "--out", out_dir],
                                [out_dir / "log.csv"]),
        "identify log": (["identify", bad, "--out", out_file], [out_file]),
        "identify --differentiator": (["identify", log, "--out", out_file, "--differentiator", bad],
                                      [out_file]),
        "identify --compare": (["identify", log, "--out", out_file, "--method", "savgol",
                                "--compare", bad], [out_file]),
        "differentiate": (["differentiate", bad, "--out", out_file, "--L", "1"], [out_file]),
        "reproduce --manifest": (["reproduce", "--out", out_dir, "--manifest", bad, "--no-progress"],
                                 [out_dir / "log.csv"]),
        "render --log": (["render", "--log", bad, "--out", out_png], [out_png]),
        "emulate --config": (["emulate", "--config", bad, "--duration", "0.1"], []),
        "robot config": (["robot", bad], []),
    }


def _precreate(outputs):
    for path in outputs:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(PRECIOUS)


COMMANDS = [
    "simulate scenario", "simulate model file", "identify log", "identify --differentiator",
    "identify --compare", "differentiate", "reproduce --manifest", "render --log",
    "emulate --config", "robot config"]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("command", COMMANDS)
def test_a_bad_input_file_is_one_line_naming_it(command, kind, tmp_path, good_log):
    bad = _make_bad(tmp_path / ("bad_input.csv" if kind != "directory" else "bad_input_dir"), kind)
    argv, outputs = _commands(bad, tmp_path, good_log)[command]
    _precreate(outputs)
    proc = _run(*argv)
    _assert_one_line(proc, bad.name, REASONS[kind])
    for path in outputs:
        assert path.read_bytes() == PRECIOUS


@pytest.mark.parametrize("command", COMMANDS)
def test_unreadable_inputs_in_process(command, tmp_path, good_log, monkeypatch, capsys):
    # chmod 000 cannot stop root, so the refusal of open() is simulated for this one path.
    bad = tmp_path / "locked.toml"
    bad.write_text("a = 1\n")
    argv, outputs = _commands(bad, tmp_path, good_log)[command]
    _precreate(outputs)
    real_open = builtins.open

    def refusing_open(file, *args, **kwargs):
        if str(file) == str(bad):
            raise PermissionError(13, "Permission denied", str(file))
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", refusing_open)
    monkeypatch.setattr(io, "open", refusing_open)
    assert main([str(a) for a in argv]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f"{bad}: cannot read: permission denied" in err
    for path in outputs:
        assert path.read_bytes() == PRECIOUS


@pytest.mark.timeout(120)
def test_identify_validates_every_input_before_writing(tmp_path, good_log):
    out, report = tmp_path / "m.toml", tmp_path / "fit.json"
    _precreate([out, report])
    bad = tmp_path / "compare.toml"
    bad.write_text("[model]\nA_v = 'not a matrix'\n")
    proc = _run("identify", good_log, "--out", out, "--json", report, "--method", "savgol",
                "--compare", bad)
    _assert_one_line(proc, "compare.toml")
    assert out.read_bytes() == PRECIOUS and report.read_bytes() == PRECIOUS
    opts = tmp_path / "d.toml"
    opts.write_text('[differentiator]\norder = "two"\n')
    proc = _run("identify", good_log, "--out", out, "--json", report, "--differentiator", opts)
    _assert_one_line(proc, "d.toml", "'differentiator.order' must be 2", "'two'")
    assert out.read_bytes() == PRECIOUS and report.read_bytes() == PRECIOUS
    assert sorted(p.name for p in tmp_path.iterdir()) == ["compare.toml", "d.toml", "fit.json", "m.toml"]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("case", ["identify --out", "identify --json", "differentiate --out dir",
                                  "simulate --out", "render --out", "reproduce --out"])
def test_an_unwritable_output_is_one_line_before_any_work(case, tmp_path, good_log):
    regular = tmp_path / "regular_file"
    regular.write_bytes(PRECIOUS)
    signal_csv = tmp_path / "in.csv"
    signal_csv.write_text("t,x\n0,0\n0.01,1\n0.02,2\n")
    argv, needle = {
        "identify --out": (["identify", good_log, "--out", "/nonexistent/m.toml"],
                           "--out /nonexistent/m.toml: directory /nonexistent does not exist"),
        "identify --json": (["identify", good_log, "--out", tmp_path / "m.toml", "--json",
                             regular / "fit.json"], "is not a directory"),
        "differentiate --out dir": (["differentiate", signal_csv, "--out", tmp_path, "--L", "1"],
                                    "is a directory"),
        "simulate --out": (["simulate", STEP, "--out", regular / "run"], "is not a directory"),
        "render --out": (["render", "--out", regular / "pose.png"], "is not a directory"),
        "reproduce --out": (["reproduce", "--out", regular / "results", "--quick"],
                            "is not a directory"),
    }[case]
    proc = _run(*argv, timeout=60)
    _assert_one_line(proc, needle)
    assert regular.read_bytes() == PRECIOUS
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.csv", "regular_file"]


@pytest.mark.timeout(60)
@pytest.mark.parametrize("edit, needs", [
    (("rate_hz = 120.0", "rate_hz = 1e9"), "2e+10 grid steps of 1e-10 s"),
    (("duration_s = 2.0", "duration_s = 1e9"), "1.2e+12 grid steps"),
    (("seed = 1", "seed = 1\ndt_s = 1e-7"), "2e+07 time steps"),
])
def test_simulate_refuses_runs_over_the_limits_at_once(edit, needs, tmp_path):
    scenario = tmp_path / "huge.toml"
    scenario.write_text(STEP.read_text().replace(*edit))
    tic = time.monotonic()
    proc = _run("simulate", scenario, "--out", tmp_path / "run", timeout=50)
    _assert_one_line(proc, "huge.toml", needs, "limit", "--force")
    assert time.monotonic() - tic < 45               # refused from the estimate, not by running
    assert not (tmp_path / "run").exists()


def test_force_runs_what_the_limits_refuse(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(runner, "MAX_TIME_STEPS", 100)
    argv = ["simulate", str(STEP), "--out", str(tmp_path / "run"), "--duration", "0.2", "--no-plots"]
    assert main(argv) == 1
    assert "limit 100" in capsys.readouterr().err and not (tmp_path / "run").exists()
    assert main(argv + ["--force"]) == 0
    assert (tmp_path / "run" / "log.csv").exists()


@pytest.fixture(scope="module")
def big_signal(tmp_path_factory):
    """300000 rows: writing the estimates takes about a second, time enough to interrupt it."""
    t = np.arange(300_000) * 1e-3
    path = tmp_path_factory.mktemp("big") / "big.csv"
    np.savetxt(path, np.column_stack((t, np.sin(t), np.cos(t))), delimiter=",", header="t,x,y",
               comments="", fmt="%.6f")
    return path


@pytest.mark.timeout(120)
@pytest.mark.parametrize("signum, code, word", [(signal.SIGINT, 130, "interrupted"),
                                                (signal.SIGTERM, 143, "terminated")])
def test_a_signal_mid_write_leaves_the_old_output_and_no_temporary_file(signum, code, word,
                                                                        tmp_path, big_signal):
    out = tmp_path / "OUT.csv"
    out.write_bytes(PRECIOUS)
    proc = subprocess.Popen(CLI + ["differentiate", str(big_signal), "--out", str(out), "--L", "1"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 90
        while not list(tmp_path.glob(".OUT.*")):      # the temporary file: writing has begun
            assert proc.poll() is None, "finished before it could be interrupted"
            assert time.monotonic() < deadline, "the write never started"
            time.sleep(0.005)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err
    assert err.strip() == f"softtripod differentiate: {word}"
    assert out.read_bytes() == PRECIOUS
    assert [p.name for p in tmp_path.iterdir()] == ["OUT.csv"]


def test_help_states_the_exit_codes():
    proc = _run("--help", timeout=60)
    assert proc.returncode == 0
    text = proc.stdout
    assert "exit status:" in text
    for code in ("0", "1", "2", "130", "143"):
        assert f"\n  {code} " in text, text
