"""softtripod reproduce into a folder of earlier results, as a user runs it (subprocesses): an
interrupted run leaves the folder byte for byte as it was; a finished ``--only`` run leaves
exactly its own outputs (no other experiment's logs or figures beside a report that no longer
lists them, no old seed logs beside new ones); files of the user's are kept."""

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src")}


def _write_tiny_plan(directory):
    import importlib.util

    path = ROOT / "tests" / "experiments" / "conftest.py"
    spec = importlib.util.spec_from_file_location("_experiments_plan", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.write_plan(directory)


def _command(out, plan, *extra):
    return [sys.executable, "-m", "softtripod.cli.main", "reproduce", "--out", str(out),
            "--manifest", str(plan), "--jobs", "1", "--quick", "--no-progress", *extra]


def _snapshot(folder):
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_an_interrupted_run_leaves_the_folder_as_it_was_and_only_replaces_it_whole(tmp_path):
    plan = _write_tiny_plan(tmp_path)
    out = tmp_path / "results"
    first = subprocess.run(_command(out, plan, "--only", "step_y", "mass"), env=ENV,
                           cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert first.returncode == 0, first.stderr
    (out / "notes.txt").write_text("the user's own file\n")
    (out / "runs" / "step_y" / "pid.seed99.csv").write_text("a log of an older protocol\n")
    before = _snapshot(out)
    assert "runs/mass/pid.csv" in before and "report.md" in before

    # interrupted once its first run log is written (aside): nothing in the folder changed
    proc = subprocess.Popen(_command(out, plan, "--only", "step_y"), env=ENV, cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if list(out.glob(".partial-*/runs/*/*.csv")):
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in stderr, stderr
    assert _snapshot(out) == before
    assert not list(out.glob(".partial-*")) and not (out / ".incomplete").exists()

    # finished: exactly this run's outputs, the user's file kept
    done = subprocess.run(_command(out, plan, "--only", "step_y"), env=ENV, cwd=tmp_path,
                          capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr
    after = _snapshot(out)
    assert after["notes.txt"] == before["notes.txt"]
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["step_y"]
    assert not (out / "runs" / "step_y" / "pid.seed99.csv").exists()
    assert json.loads((out / "metrics.json").read_text()).keys() == {"step_y"}
    assert "mass" not in json.loads((out / "metrics_seeds.json").read_text())["runs"]
    figures = {p.name for p in (out / "figures").iterdir()}
    report = (out / "report.md").read_text()
    assert all(name in report for name in figures), (figures, "a figure the report does not show")
    outputs = json.loads((out / ".outputs.json").read_text())
    assert "notes.txt" not in outputs and "report.md" in outputs
    assert not list(out.glob(".partial-*")) and not (out / ".incomplete").exists()
