"""Smoke test of the learned controller (skipped without the rl extra)."""

import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("stable_baselines3")


@pytest.mark.slow
def test_learn_command_trains_saves_and_scores(tmp_path):
    """300 SAC steps on the nominal plant, scored on it (about 25 s)."""
    out = tmp_path / "policy.zip"
    proc = subprocess.run([sys.executable, "-m", "softtripod.cli.main", "learn", "--out", str(out),
                           "--steps", "300", "--plant", "nominal", "--score-plant", "nominal"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert out.exists()
    record = json.loads((tmp_path / "policy-score.json").read_text())
    assert record["training"]["total_steps"] == 300 and record["training"]["randomise"]
    for name in ("tracking", "step_y"):
        s = record["scores"][name]
        assert np.isfinite(s["rms_error_mm"]) and s["max_error_mm"] >= s["rms_error_mm"] > 0.0
        assert not s["diverged"]
        assert s["settling_time_s"] is None or s["settling_time_s"] >= 0.0   # null: never settled


def test_learn_refuses_a_bad_step_count(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "softtripod.cli.main", "learn", "--out",
                           str(tmp_path / "p.zip"), "--steps", "0"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and "--steps" in proc.stderr
    assert not (tmp_path / "p.zip").exists()
