import json
import math

import pytest

from softtripod.cli.main import main
from softtripod.experiments.claims import evaluate_claims
from softtripod.experiments.manifest import CONTROLLERS, EXPERIMENTS, METRICS



def _write_tiny_plan(directory):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "experiments" / "conftest.py"
    spec = importlib.util.spec_from_file_location("_experiments_plan", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.write_plan(directory)


def test_reproduce_command_on_a_tiny_plan(tmp_path, capsys):
    plan = _write_tiny_plan(tmp_path)
    out = tmp_path / "out"
    code = main(["reproduce", "--out", str(out), "--manifest", str(plan), "--jobs", "1", "--only",
                 "step_y", "--quick", "--no-progress"])
    assert code == 0
    text = capsys.readouterr().out
    assert "step_settling" in text and "report:" in text and "not run" in text
    assert json.loads((out / "metrics.json").read_text()).keys() == {"step_y"}
    assert (out / "report.html").exists()


def test_reproduce_command_errors(tmp_path, capsys):
    plan = _write_tiny_plan(tmp_path)
    assert main(["reproduce", "--out", str(tmp_path / "o"), "--manifest", str(plan), "--jobs", "0"]) == 1
    assert "--jobs must be >= 1" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path / "o"), "--manifest", str(tmp_path / "no.toml")]) == 1
    assert "no such file" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_quick_reproduction_on_the_fem_tripod(tmp_path):
    out = tmp_path / "quick"
    assert main(["reproduce", "--out", str(out), "--quick", "--no-progress"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert tuple(metrics) == EXPERIMENTS
    for exp, runs in metrics.items():
        assert set(runs) <= set(CONTROLLERS) and "proposed" in runs
        for ctrl, values in runs.items():
            assert tuple(values) == METRICS
            assert all(v is None or math.isfinite(v) for v in values.values())
            assert values["rms_error_mm"] is not None, f"{exp}/{ctrl} failed"
            assert (out / "runs" / exp / f"{ctrl}.csv").exists()
    for stem in ("fig4", "fig5", "fig6", "fig7", "fig8", "fig9"):
        assert (out / "figures" / f"{stem}.png").exists()
    # --quick loads the shipped tuning (every variant) and scores it on two fresh seeds
    from softtripod.tuned import load_tuned

    assert set(load_tuned(out / "tuned.toml")) == set(CONTROLLERS)
    seeds = json.loads((out / "metrics_seeds.json").read_text())
    assert seeds["seeds"] == [1, 2, 3, 4, 5, 6]      # the fewest with a 95 % interval of the median
    runs = seeds["runs"]
    # The verdicts of the protocol's one rule on the quick run (docs/experiments.md, "What moved";
    # measured: push recovery 0.23 [0.05, 0.25] s, mass 0.33 [0.27, 0.39] mm, step 0.79 [0.60, inf] s
    # with 0/6 seeds within 0.5 s, tracking RMS 2.55 [2.14, 2.96] mm, ratio 0.30 [0.24, 0.40]).
    verdicts = {r.claim.key: r for r in evaluate_claims(runs)}
    assert verdicts["push_recovery"].verdict == "holds" and verdicts["push_recovery"].interval["high"] < 0.6
    assert verdicts["mass_steady_state"].verdict == "holds"
    assert 0.15 < verdicts["mass_steady_state"].measured < 0.45
    assert verdicts["step_settling"].verdict == "fails" and verdicts["step_settling"].within <= 1
    assert verdicts["tracking_rms"].verdict == "fails" and 1.5 < verdicts["tracking_rms"].measured < 4.0
    assert 0.15 < verdicts["tracking_ratio"].measured < 0.45
    # what a user would reject is seen: the shipped PID cycles at the rate limit in every seed,
    # (10) never does; without d-hat (10) on the affine model misses the step by > 5 mm
    for m in runs["step_y"]["pid"]:
        assert m["limit_cycle"] == 1.0 and m["limited_fraction"] > 0.9 and m["saturated_fraction"] < 0.05
        assert m["chatter_deg"] > 2.0
    for m in runs["step_y"]["proposed"]:
        assert m["limit_cycle"] == 0.0 and m["chatter_deg"] < 1.0 and m["steady_state_error_mm"] < 0.5
    assert all(m["steady_state_error_mm"] > 5.0 for m in runs["step_y"]["proposed_no_compensation"])
    report = (out / "report.md").read_text()
    assert "Identification of the nominal model" in report and "fem-condensed" in report
    # every reference is inside the static reach now: the step, the three targets of each zone,
    # the tracking centred 10 mm above rest (its quick window)
    section = report.split("The references against the static workspace")[1].split("\n## ")[0]
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:5]]
            for line in section.splitlines()
            if line.startswith("| ") and line.split("|")[1].strip() in EXPERIMENTS}
    assert rows["step_y"][:2] == ["1", "1"]
    for zone in ("zone1", "zone2", "zone3"):
        assert rows[zone][:2] == ["3", "3"] and float(rows[zone][2]) == 0.0
    assert rows["tracking"][0] == rows["tracking"][1]
    # the margin check: (10) keeps its margin, the shipped PID does not
    margins = report.split("Sampled-data margin check")[1].split("\n## ")[0]
    verdict = {line.split("|")[1].strip(): line.split("|")[2].strip() for line in margins.splitlines()
               if line.startswith("| ") and line.split("|")[1].strip() in CONTROLLERS}
    assert verdict["proposed"] == "yes" and verdict["pid"] == "no"
    assert "Disturbance rejection" in report and "Paired comparisons" in report


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_quick_reproduction_on_the_reduced_plant_as_a_user_runs_it(tmp_path):
    """``softtripod reproduce --quick --plant reduced`` in a subprocess, from an empty folder."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(sys.executable).with_name("softtripod")
    cli = [str(script)] if script.exists() else [sys.executable, "-m", "softtripod.cli.main"]
    proc = subprocess.run(cli + ["reproduce", "--quick", "--plant", "reduced", "--out", "results",
                                 "--no-progress"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=840)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = tmp_path / "results"
    metrics = json.loads((out / "metrics.json").read_text())
    assert tuple(metrics) == EXPERIMENTS
    assert all(values["rms_error_mm"] is not None for runs in metrics.values()
               for values in runs.values())
    assert "'kind': 'reduced'" in (out / "report.md").read_text()
    # The protocol's verdicts that the FEM's quick run also gives (measured here: push recovery
    # 0.30 [0.12, 0.40] s, mass 0.21 [0.17, 0.29] mm, step 0.82 [0.58, inf] s with 0/6 within).
    runs = json.loads((out / "metrics_seeds.json").read_text())["runs"]
    verdicts = {r.claim.key: r for r in evaluate_claims(runs)}
    for key in ("push_recovery", "mass_steady_state"):
        assert verdicts[key].verdict == "holds", f"{key}: {verdicts[key].interval}"
    assert verdicts["step_settling"].verdict == "fails"
