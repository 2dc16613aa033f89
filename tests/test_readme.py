"""The README's Python example runs as written, from a folder that is not a checkout."""

import math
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


def _claims_rows():
    lines = README.read_text(encoding="utf-8").splitlines()
    start = lines.index(next(ln for ln in lines if ln.startswith("| claim | the paper's own number")))
    rows = []
    for ln in lines[start + 2:]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip("|").split("|")])
    return rows


def test_the_claims_table_applies_the_decision_rule_to_its_own_intervals():
    """Each verdict of the README's claims table is the protocol's rule applied to the interval
    and the bound printed in its row (an upper bound: holds when the interval lies within it,
    fails when beyond it; a lower bound such as the PID ratio: the same with the order turned)."""
    from softtripod.experiments.protocol import decide

    rows = _claims_rows()
    assert len(rows) == 9
    for claim, paper, bound_cell, median_cell, within, verdict in rows:
        assert verdict in ("holds", "fails", "undecided"), claim
        bound = re.search(r"(<=|>=) ([0-9.]+)(?:/([0-9]+))?", bound_cell)
        value = float(bound.group(2)) / (float(bound.group(3)) if bound.group(3) else 1.0)
        interval = re.search(r"\[([0-9.]+|inf), ([0-9.]+|inf)\]", median_cell)
        if interval is None:                              # "inf (...)": every seed censored
            low = high = math.inf
        else:
            low, high = (float(x) for x in interval.groups())
        if bound.group(1) == "<=":
            expected = decide({"n": 10, "low": low, "high": high}, value)
        else:
            expected = decide({"n": 10, "low": -high, "high": -low}, -value)
        assert verdict == expected, (claim, verdict, expected)
        # the within-bound count agrees in direction with the verdict
        k = int(within.split("/")[0])
        assert (verdict != "holds" or k == 10) and (verdict != "fails" or k == 0), claim


def test_the_readme_gives_the_quick_run_time_with_and_without_caches():
    text = " ".join(README.read_text(encoding="utf-8").split())
    assert re.search(r"`--quick` uses the shipped tuning: \d+ s once the model caches are filled, "
                     r"\d+ s on the first run", text)
