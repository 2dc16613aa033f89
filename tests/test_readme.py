"""The README's Python example runs as written, from a folder that is not a checkout."""

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(text: str) -> list[str]:
    """The ```python fenced blocks of a Markdown text."""
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_the_readme_has_one_python_example():
    assert len(python_blocks(README.read_text(encoding="utf-8"))) == 1


@pytest.mark.timeout(240)
def test_the_readme_example_runs_from_a_temporary_folder(tmp_path):
    code = python_blocks(README.read_text(encoding="utf-8"))[0]
    (tmp_path / "example.py").write_text(code)
    done = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=230, env=dict(os.environ))
    assert done.returncode == 0, done.stderr
    assert "settling_time_s" in done.stdout
    log = np.genfromtxt(tmp_path / "step_y.csv", delimiter=",", names=True)
    assert log["t_s"][-1] == pytest.approx(2.0, abs=0.01)
    # the step is 10 mm down, and the controller holds P within the 0.5 mm band at the end
    assert log["y_ref_mm"][-1] == pytest.approx(log["y_ref_mm"][0] - 10.0)
    assert abs(log["y_true_mm"][-1] - log["y_ref_mm"][-1]) < 0.5


def test_the_claims_table_says_what_the_report_says_of_the_push():
    """The verdict column follows the claims' rule (the mean over the seeds against the bound),
    as the report and the command line print it: not a wording of its own."""
    row = next(ln for ln in README.read_text(encoding="utf-8").splitlines()
               if ln.startswith("| temporary push"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    bound = float(re.fullmatch(r"<= ([0-9.]+) s", cells[1]).group(1))
    mean = float(re.search(r"mean ([0-9.]+)", cells[2]).group(1))
    holds = mean <= bound
    assert cells[3].startswith("yes") == holds, cells[3]


def test_the_readme_gives_the_quick_run_time_with_and_without_caches():
    text = " ".join(README.read_text(encoding="utf-8").split())
    assert re.search(r"`--quick` uses the shipped tuning: \d+ s once the model caches are filled, "
                     r"\d+ s on the first run", text)
