"""softtripod render as a user runs it (subprocesses): angles past the servo range, non-finite
angles, and times and frame rates without bound are refused in one line before any FEM work; a
damaged cache entry is rebuilt with one warning line."""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _render(tmp_path, *args):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"),
           "SOFTTRIPOD_CACHE": str(tmp_path / "cache")}
    tic = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "softtripod.cli.main", "render", *args],
                          env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    return done, time.monotonic() - tic


@pytest.mark.parametrize("args, message", [
    (["--angles-deg", "500", "0", "0"], "--angles-deg 500 0 0: every angle must lie in the servo "
                                        "range -30.14 to +84.28 deg (from the rest pose); got 500"),
    (["--angles-deg", "90", "0", "0"], "got 90"),
    (["--angles-deg", "nan", "0", "0"], "--angles-deg must be three finite angles in degrees"),
    (["--time", "1e9"], "--time must be at most 60 s after the step"),
    (["--fps", "1e6", "--out", "a.gif"], "--fps must be > 0 and at most 120"),
    (["--duration", "50", "--fps", "100", "--out", "a.gif"], "5000 frames (at most 3000)"),
])
def test_out_of_range_requests_are_refused_in_one_line_before_any_work(tmp_path, args, message):
    if "--out" not in args:
        args = [*args, "--out", "p.png"]
    done, seconds = _render(tmp_path, *args)
    assert done.returncode == 1
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("softtripod render: error: "), done.stderr
    assert message in lines[0]
    assert "FemTripodPlant" not in lines[0]
    assert seconds < 20 and not (tmp_path / "cache").exists()   # no mesh was built


@pytest.mark.slow
def test_a_truncated_mesh_or_pose_cache_is_rebuilt_with_one_warning(tmp_path):
    done, _ = _render(tmp_path, "--out", "first.png")
    assert done.returncode == 0, done.stderr
    entries = sorted((tmp_path / "cache").glob("tripod-*.npz"))
    assert entries
    for entry in entries:
        entry.write_bytes(entry.read_bytes()[:300])
    done, _ = _render(tmp_path, "--out", "second.png")
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    warnings = [ln for ln in done.stderr.splitlines() if "rebuilding it" in ln]
    assert len(warnings) == len(entries), done.stderr
    assert all("BadZipFile" in ln for ln in warnings)
    assert (tmp_path / "second.png").stat().st_size > 1000
    assert all(e.stat().st_size > 300 for e in entries)      # healed on disk
