"""``softtripod reduce`` run as a user runs it (README, docs/reduction.md): a process, its output
lines, the model file and its validation report; bad arguments fail in one line before any work."""

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from softtripod.fem.reduction import ReducedTripodModel
from softtripod.fem.tripod import Tripod

_SCRIPT = Path(sys.executable).with_name("softtripod")
CLI = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "softtripod.cli.main"]


def test_an_output_that_is_a_directory_is_one_line_before_any_work(tmp_path):
    t0 = time.monotonic()
    proc = subprocess.run(CLI + ["reduce", "--out", str(tmp_path)], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 1                # a file error (exit 2 is for bad usage)
    assert proc.stderr.strip().splitlines() == [
        f"softtripod reduce: error: --out {tmp_path}: is a directory"]
    assert time.monotonic() - t0 < 30          # no snapshot was simulated
    assert list(tmp_path.iterdir()) == []


def test_an_unknown_experiment_is_refused(tmp_path):
    proc = subprocess.run(CLI + ["reduce", "--out", str(tmp_path / "rom.npz"), "--experiments",
                                 "step_z"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "invalid choice: 'step_z'" in proc.stderr
    assert not (tmp_path / "rom.npz").exists()


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_reduce_builds_a_model_and_its_report(tmp_path):
    # The README's command on the default (coarse) mesh, with the report cut to one experiment
    # and no sweep; the snapshots come from the user's cache when an earlier run made them.
    proc = subprocess.run(CLI + ["reduce", "--out", "rom.npz", "--experiments", "step_y",
                                 "--no-sweep", "--no-progress"],
                          capture_output=True, text=True, timeout=880, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    built = re.fullmatch(r"reduced model: rom\.npz \(r = (\d+) modes, (\d+) of (\d+) elements; "
                         r"snapshots \d+ s( \(cached\))?, training \d+ s\)", lines[0])
    assert built, lines[0]
    r, sampled, total = (int(g) for g in built.groups()[:3])
    assert 10 <= r <= 60 and 0 < sampled < total
    report = re.fullmatch(r"report: rom-report/report\.md \(\d+ s; worst RMS error ([\d.]+) % "
                          r"of a run's range\)", lines[-1])
    assert report, lines[-1]
    model = ReducedTripodModel.load(tmp_path / "rom.npz", Tripod(level="coarse"))
    assert model.r == r and model.n_sampled == sampled
    assert (tmp_path / "rom-report" / "report.md").is_file()
    validation = json.loads((tmp_path / "rom-report" / "validation.json").read_text())
    # the held-out inputs meet the documented goals (docs/reduction.md: RMS <= 2 %, max <= 5 %;
    # measured on the coarse mesh: RMS 0.22-0.82 %, max 0.60-1.72 %)
    for row in validation["holdout"]:
        assert row["rms_pct"] <= 2.0 and row["max_pct"] <= 5.0, row
    (step,) = validation["experiments"]
    assert step["replay"]["rms_pct"] <= 2.0 and step["replay"]["range_mm"] > 5.0
    assert np.isfinite(step["rms_pct"])
