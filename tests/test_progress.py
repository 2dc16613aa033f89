"""Progress bars redirected to a file write a few lines, not every redraw."""

import io
import os
import subprocess
import sys
from pathlib import Path

from softtripod._progress import progress_bar

ROOT = Path(__file__).resolve().parents[1]


def test_a_bar_on_a_file_is_throttled():
    stream = io.StringIO()
    bar = progress_bar(total=100_000, desc="runs", unit="run", file=stream)
    for _ in range(100_000):
        bar.update(1)
    bar.close()
    text = stream.getvalue()
    assert len(text) < 1000 and "100000/100000" in text


def test_simulate_progress_redirected_to_a_file_stays_small(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    with open(tmp_path / "stderr.txt", "w") as err:
        done = subprocess.run([sys.executable, "-m", "softtripod.cli.main", "simulate",
                               "examples/step_y.toml", "--out", str(tmp_path / "run"),
                               "--progress", "--no-plots"], env=env, cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=err, timeout=120)
    assert done.returncode == 0
    text = (tmp_path / "stderr.txt").read_text()
    assert 0 < len(text) < 1000 and "s simulated" in text, text
