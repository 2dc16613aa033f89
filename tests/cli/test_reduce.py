"""``softtripod reduce`` run as a user runs it (README, docs/reduction.md): a process, its output
line, the model file and a plant on it; bad arguments fail in one line before any work."""

import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from softtripod.fem.reduction import ReducedTripodModel
from softtripod.fem.tripod import Tripod
from softtripod.simulation.reduced_plant import ReducedPlantConfig, ReducedTripodPlant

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
@pytest.mark.timeout(600)
def test_reduce_builds_a_model_a_plant_runs_on(tmp_path):
    # The README's command on the default (coarse) mesh, without the validation report (its runs
    # are tested through validate_reduced_model in tests/fem/test_reduction.py); the snapshots
    # come from the user's cache when an earlier run made them, as on a user's second run.
    proc = subprocess.run(CLI + ["reduce", "--out", "rom.npz", "--no-report", "--no-progress"],
                          capture_output=True, text=True, timeout=580, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    (line,) = proc.stdout.strip().splitlines()
    built = re.fullmatch(r"reduced model: rom\.npz \(r = (\d+) modes, (\d+) of (\d+) elements; "
                         r"snapshots \d+ s( \(cached\))?, training \d+ s\)", line)
    assert built, line
    r, sampled, total = (int(g) for g in built.groups()[:3])
    # measured (coarse): r = 30 modes, 357 of 828 elements
    assert 20 <= r <= 40 and 0 < sampled < total
    assert not (tmp_path / "rom-report").exists()
    model = ReducedTripodModel.load(tmp_path / "rom.npz", Tripod(level="coarse"))
    assert model.r == r and model.n_sampled == sampled
    # the file is what simulate/emulate load: the reduced plant rests where the full FEM does
    # (P_y 33.1 mm on the coarse mesh) and a swing of the arms moves P
    plant = ReducedTripodPlant(ReducedPlantConfig(model=str(tmp_path / "rom.npz")))
    P0 = plant.reset(np.zeros(3))
    assert abs(P0[1] - 33.1) < 0.3 and abs(P0[0]) < 0.3 and abs(P0[2]) < 0.3
    P = [plant.step(np.radians([10.0, 10.0, 10.0]), 0.01) for _ in range(30)]
    assert P[-1][1] > P0[1] + 0.5
