import pytest

from softtripod.cli.main import main
from softtripod.config import dumps_toml
from softtripod.tuned import load_tuned

STEP = """name = "step"
[model]
source = "synthetic"
[plant]
kind = "nominal"
internal_dt_s = 0.001
[sensor]
rate_hz = 120.0
noise_mm = 0.05
[controller]
kind = "proposed"
[reference]
kind = "step"
relative = true
steps = [{ time_s = 0.1, point_mm = [0.0, 3.0, 0.0] }]
[run]
duration_s = 0.8
u0_rad = [0.2, 0.2, 0.2]
"""
CONTROLLERS = {"controllers": {"pid": {"kind": "pid", "settling_time_s": 0.9},
                               "adrc": {"kind": "adrc", "settling_time_s": 0.9}}}


def test_tune_writes_loadable_tables(tmp_path, capsys):
    (tmp_path / "step.toml").write_text(STEP)
    (tmp_path / "start.toml").write_text(dumps_toml(CONTROLLERS))
    out = tmp_path / "tuned.toml"
    code = main(["tune", str(tmp_path / "step.toml"), "--from", str(tmp_path / "start.toml"),
                 "--controllers", "pid", "--budget", "2", "--jobs", "1", "--no-progress",
                 "--out", str(out)])
    assert code == 0
    tables = load_tuned(out)
    assert set(tables) == {"pid"} and tables["pid"]["kind"] == "pid"
    text = capsys.readouterr().out
    assert "pid: cost" in text and str(out) in text


def test_tune_errors_are_one_line(tmp_path, capsys):
    (tmp_path / "step.toml").write_text(STEP)
    (tmp_path / "start.toml").write_text(dumps_toml(CONTROLLERS))
    args = ["tune", str(tmp_path / "step.toml"), "--from", str(tmp_path / "start.toml"),
            "--out", str(tmp_path / "t.toml"), "--no-progress", "--jobs", "1"]
    assert main(args + ["--controllers", "lqr"]) == 1
    assert "has no [controllers.lqr] (it has pid, adrc)" in capsys.readouterr().err
    assert main(args + ["--budget", "1"]) == 1
    assert "'budget' parameter of tune_controllers must be an integer >= 2" in capsys.readouterr().err
    assert main(args + ["--seeds", "3"]) == 1
    assert ">= 2 distinct" in capsys.readouterr().err
    assert not (tmp_path / "t.toml").exists()


def test_tune_on_a_local_cluster_gives_the_in_process_tables(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(sys.executable).with_name("softtripod")   # the command as a user runs it
    cli = [str(script)] if script.exists() else [sys.executable, "-m", "softtripod.cli.main"]
    (tmp_path / "step.toml").write_text(STEP)
    (tmp_path / "start.toml").write_text(dumps_toml(CONTROLLERS))
    outs = {}
    for jobs in ("1", "2"):
        outs[jobs] = tmp_path / f"tuned{jobs}.toml"
        subprocess.run([*cli, "tune", "step.toml", "--from",
                        "start.toml", "--controllers", "pid", "adrc", "--budget", "2", "--jobs",
                        jobs, "--no-progress", "--out", outs[jobs].name],
                       cwd=tmp_path, check=True, timeout=240, capture_output=True)
    assert load_tuned(outs["1"]) == load_tuned(outs["2"])


def _tune_command(tmp_path, *extra):
    import os
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    (tmp_path / "step.toml").write_text(STEP)
    (tmp_path / "start.toml").write_text(dumps_toml(CONTROLLERS))
    env = {**os.environ, "PYTHONPATH": str(root / "src")}
    return [sys.executable, "-m", "softtripod.cli.main", "tune", str(tmp_path / "step.toml"),
            "--from", str(tmp_path / "start.toml"), "--no-progress", *extra], env


def test_tune_checks_out_and_its_budget_before_tuning(tmp_path):
    import subprocess
    import time

    for extra, message in (
            (["--out", str(tmp_path / "missing" / "t.toml")], "does not exist"),
            (["--out", str(tmp_path)], "is a directory"),
            (["--out", str(tmp_path / "t.toml"), "--budget", "1e9"],
             "--budget 1000000000: at most 1000 trials per controller"),
            (["--out", str(tmp_path / "t.toml"), "--budget", "2.5"], "must be an integer")):
        command, env = _tune_command(tmp_path, *extra)
        tic = time.monotonic()
        done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=60)
        assert done.returncode in (1, 2) and message in done.stderr, done.stderr
        assert "Traceback" not in done.stderr and time.monotonic() - tic < 15
    assert not (tmp_path / "t.toml").exists()


def _spawned_workers(pid):
    """PIDs of the worker processes spawned (directly or not) by process ``pid`` (Linux /proc)."""
    from pathlib import Path

    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            cmdline = (stat.parent / "cmdline").read_bytes()
        except OSError:
            continue
        parents[int(stat.parent.name)] = (int(fields[1]), b"spawn_main" in cmdline)
    found, frontier = [], {pid}
    while frontier:
        children = {p for p, (ppid, _) in parents.items() if ppid in frontier}
        found += [p for p in children if parents[p][1]]
        frontier = children
    return found


@pytest.mark.slow
@pytest.mark.timeout(240)
@pytest.mark.skipif(not __import__("sys").platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_of_tune_on_a_local_cluster_prints_one_line_and_no_dask_traceback(tmp_path):
    """Ctrl-C reaches the whole process group, the local cluster's workers included: pressed
    while the workers start (then ignored until the cluster is up, so pressed again) and while
    they run."""
    import os
    import signal
    import subprocess
    import time

    for settle_s in (0.0, 4.0):
        # a budget the signal always interrupts: on an idle machine 6 trials end within 4 s
        command, env = _tune_command(tmp_path, "--out", str(tmp_path / "t.toml"), "--jobs", "2",
                                     "--budget", "300")
        proc = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, start_new_session=True)
        try:
            deadline = time.monotonic() + 90
            while not _spawned_workers(proc.pid) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert proc.poll() is None and _spawned_workers(proc.pid), "no worker was spawned"
            time.sleep(settle_s)
            while proc.poll() is None and time.monotonic() < deadline:
                os.killpg(proc.pid, signal.SIGINT)     # as a terminal's Ctrl-C
                try:
                    proc.wait(timeout=1)
                except subprocess.TimeoutExpired:
                    pass
            _, stderr = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
        # 130, or killed by a Ctrl-C pressed again while it exits: a shell shows 130 for both
        assert proc.returncode in (130, -signal.SIGINT), stderr
        assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
        assert stderr.strip().splitlines() == ["softtripod tune: interrupted"], stderr
        assert not (tmp_path / "t.toml").exists()
