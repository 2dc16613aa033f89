"""softtripod sweep: the table, failures, resume after a kill, the command as documented."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from softtripod import scenarios
from softtripod.errors import ConfigError
from softtripod.experiments.manifest import METRICS
from softtripod.experiments.study import FACTORS, ResultStore, load_study, plan_runs, sweep

ROOT = Path(__file__).resolve().parents[2]

_STUDY = """
description = "tiny"
scenarios = ["step_y.toml"]
duration_s = {duration}

[models]
paper = "paper"

[controllers.proposed]
kind = "proposed"
settling_time_s = 0.15
[controllers.proposed.differentiator]
method = "hosm"
order = 2
L = 20000.0

[controllers.pid]
kind = "pid"
settling_time_s = 0.3
{extra}
[factors]
capture_rate_hz = [120.0, 240.0]
noise_mm = [0.02, 0.1]
model = ["scenario", "paper"]

[sampling]
method = "grid"
seeds = {seeds}
"""

_BROKEN = """
[controllers.broken]
kind = "pid"
settling_time_s = 0.3
filter_ratio = -1.0
"""


def write_study(directory, plan_writer, duration=0.5, seeds=(1, 2), broken=False):
    plan_writer(directory)   # writes the tiny nominal-plant scenarios, step_y.toml among them
    path = directory / "study.toml"
    path.write_text(_STUDY.format(duration=duration, seeds=list(seeds),
                                  extra=_BROKEN if broken else ""))
    return path


def test_small_sweep_on_two_workers_and_a_broken_controller_refused_first(tmp_path, plan_writer):
    study = write_study(tmp_path, plan_writer, broken=True)
    out = tmp_path / "out"
    # a typo in one controller table is found before the first run, naming the run and the key
    with pytest.raises(ConfigError, match=r"run step_y/broken \(seed 1; .*'filter_ratio' must be > 0"):
        sweep(study, out, workers=2, show_progress=False)
    assert not (out / "results.parquet").exists() and not list(out.glob("parts/*"))
    study = write_study(tmp_path, plan_writer)
    result = sweep(study, out, workers=2, show_progress=False)
    table = result.table
    assert len(table) == 2 * 2 * 2 * 2 * 2 == result.ran and result.skipped == 0
    assert result.complete and result.not_run == 0
    for column in ("run_id", "scenario", "controller", "seed", *FACTORS, *METRICS, "success",
                   "error", "wall_s"):
        assert column in table.columns
    assert table["run_id"].is_unique
    assert set(table["capture_rate_hz"]) == {120.0, 240.0}
    assert set(table["noise_mm"]) == {0.02, 0.1} and set(table["model"]) == {"scenario", "paper"}
    assert set(table["seed"]) == {1, 2} and set(table["duration_s"]) == {0.5}
    # factors the study does not vary carry the scenario's values
    assert table["latency_s"].to_numpy() == pytest.approx(1 / 240)
    assert set(table["young_scale"]) == {1.0} and set(table["added_mass_kg"]) == {0.0}
    good = table
    assert good["error"].isna().all() and good["rms_error_mm"].notna().all()
    # a set-point run succeeds exactly when it settled
    assert (good["success"] == good["settling_time_s"].notna()).all()
    on_disk = pd.read_parquet(out / "results.parquet")
    assert len(on_disk) == len(table) and not list((out / "parts").glob("*.parquet"))
    report = (out / "report.md").read_text()
    assert "Verdicts: proposed (10) against pid (PID)" in report and "| capture_rate_hz = 240 |" in report
    assert (out / "figures" / "heatmaps.png").stat().st_size > 1000
    assert '<img src="figures/heatmaps.png"' in (out / "report.html").read_text()
    again = sweep(study, out, workers=2, show_progress=False)
    assert again.ran == 0 and again.skipped == len(table)
    assert sorted(again.table["run_id"]) == sorted(table["run_id"])


def test_the_plan_is_fixed_and_ids_follow_the_factors(tmp_path, plan_writer):
    path = write_study(tmp_path, plan_writer)
    study = load_study(path)
    runs = plan_runs(study, {"paper": "paper"})
    assert [r.run_id for r in runs] == [r.run_id for r in plan_runs(study, {"paper": "paper"})]
    assert len({r.run_id for r in runs}) == len(runs) == 32
    fast = next(r for r in runs if r.factors["capture_rate_hz"] == 240.0 and r.factors["model"] == "paper")
    assert fast.data["sensor"]["rate_hz"] == 240.0 and fast.data["model"] == {"source": "paper"}
    # the plant keeps the scenario's model as its truth; the run grid keeps its steps per frame
    assert fast.data["plant"]["model"] == {"source": "synthetic"}
    assert fast.data["run"]["dt_s"] == pytest.approx(1 / 480)
    assert fast.data["sensor"]["seed"] == fast.data["run"]["seed"] == fast.seed


def test_latin_hypercube_and_bad_study_files(tmp_path, plan_writer):
    path = write_study(tmp_path, plan_writer)
    text = path.read_text().replace('method = "grid"', 'method = "lhs"\npoints = 5\nseed = 3')
    text = text.replace("noise_mm = [0.02, 0.1]", "noise_mm = { min = 0.05, max = 0.3 }")
    path.write_text(text)
    runs = plan_runs(load_study(path), {"paper": "paper"})
    noise = sorted({r.factors["noise_mm"] for r in runs})
    assert len(runs) == 5 * 2 * 2 and len(noise) == 5 and 0.05 <= noise[0] < noise[-1] <= 0.3
    # one point per fifth of the range: a Latin hypercube
    assert sorted(int((n - 0.05) / 0.05) for n in noise) == [0, 1, 2, 3, 4]
    for old, new, message in (
            ("noise_mm = { min", "noise_mm_typo = { min", "'factors.noise_mm_typo' is not a factor"),
            ('model = ["scenario", "paper"]', 'model = ["scenario", "fem"]', "'fem' is not in"),
            ('method = "lhs"\npoints = 5', 'method = "grid"', "a range"),
            ('method = "lhs"\npoints = 5', 'method = "grid"\npoints = 5', "'points' applies only")):
        path.write_text(text.replace(old, new))
        with pytest.raises(ConfigError, match=message):
            load_study(path)


def _sweep_command(study, out, *extra):
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    return [sys.executable, "-m", "softtripod.cli.main", "sweep", str(study), "--out", str(out),
            *extra], env


@pytest.mark.timeout(240)
def test_resume_after_the_process_is_killed_half_way(tmp_path, plan_writer):
    study = write_study(tmp_path, plan_writer, duration=0.8, seeds=(1, 2, 3))
    out = tmp_path / "out"
    total = 8 * 3 * 2
    command, env = _sweep_command(study, out, "--workers", "2", "--no-progress")
    proc = subprocess.Popen(command, env=env, cwd=tmp_path, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    store = ResultStore(out)
    deadline = time.monotonic() + 180
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            parts = list((out / "parts").glob("part-*.parquet")) if (out / "parts").exists() else []
            if len(parts) >= 8:
                break
            time.sleep(0.2)
        assert proc.poll() is None, "the sweep finished before it could be killed"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    before = store.to_pandas()
    assert 8 <= len(before) < total
    finished = subprocess.run(command, env=env, cwd=tmp_path, capture_output=True, text=True,
                              timeout=180)
    assert finished.returncode == 0, finished.stderr
    assert f"{total} runs ({total - len(before)} now, {len(before)} from before" in finished.stdout
    after = pd.read_parquet(out / "results.parquet")
    assert len(after) == total and after["run_id"].is_unique
    planned = {r.run_id for r in plan_runs(load_study(study), {"paper": "paper"})}
    assert set(after["run_id"]) == planned
    # the runs finished before the kill were kept, not run again
    kept = after.set_index("run_id").loc[before["run_id"], "wall_s"]
    assert list(kept) == list(before["wall_s"])


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_sweep_command_as_the_docs_show_it(tmp_path):
    docs = (ROOT / "docs" / "experiments.md").read_text()
    line = next(ln.strip() for ln in docs.splitlines()
                if ln.strip().startswith("softtripod sweep studies/robustness.toml")
                and "--quick" in ln)
    args = line.split()[2:]
    assert args[:3] == ["studies/robustness.toml", "--out", "study"] and "--quick" in args
    # run from an empty folder: the shipped study is found by its name
    command, env = _sweep_command(args[0], "study", *args[3:], "--no-progress")
    done = subprocess.run(command, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=850)
    assert done.returncode == 0, done.stderr
    table = pd.read_parquet(tmp_path / "study" / "results.parquet")
    study = load_study(scenarios.path(args[0])).with_quick()
    assert len(table) == study.quick.points * len(study.quick.seeds) * len(study.controllers)
    assert (tmp_path / "study" / "report.html").exists()


def test_tuned_parameters_are_applied_and_reported(tmp_path, plan_writer):
    from softtripod.experiments.study.report import report_blocks
    from softtripod.experiments.study.runs import failed_row

    path = write_study(tmp_path, plan_writer)
    before = plan_runs(load_study(path), {"paper": "paper"})
    (tmp_path / "tuned.toml").write_text(
        "[controllers.pid]\nsettling_time_s = 0.4\n\n[controllers.proposed.differentiator]\n"
        "L = 5000.0\n\n[tuning]\nbudget = 20\n")
    path.write_text('tuned = "tuned.toml"\n' + path.read_text())
    study = load_study(path)
    runs = plan_runs(study, {"paper": "paper"})
    pid = next(r for r in runs if r.controller == "pid").data["controller"]
    proposed = next(r for r in runs if r.controller == "proposed").data["controller"]
    assert pid == {"kind": "pid", "settling_time_s": 0.4}
    assert proposed["differentiator"] == {"method": "hosm", "order": 2, "L": 5000.0}
    assert proposed["settling_time_s"] == 0.15
    # the tuned runs are other runs: a study resumed with a new tuned file runs them anew
    assert not {r.run_id for r in runs} & {r.run_id for r in before}
    # every run failed: the report still says what was run and with which parameters
    table = pd.DataFrame([failed_row(r, "RuntimeError: x") for r in runs])
    text = "\n".join(str(b) for b in report_blocks(study, table, {}))
    assert "Tuned parameters" in text and "settling_time_s = 0.4" in text
    assert "too few paired runs" in text and "RuntimeError: x" in text
    # a reproduction's file tunes more variants than the study compares: the others are ignored
    (tmp_path / "tuned.toml").write_text("[controllers.pid]\nsettling_time_s = 0.4\n\n"
                                         "[controllers.smc]\nsettling_time_s = 0.3\n")
    runs = plan_runs(load_study(path), {"paper": "paper"})
    assert {r.controller for r in runs} == {"pid", "proposed"}
    (tmp_path / "tuned.toml").write_text("[controllers.smc]\nsettling_time_s = 0.4\n")
    with pytest.raises(ConfigError, match="tunes none of the study's"):
        plan_runs(load_study(path), {"paper": "paper"})


def test_sweep_command_errors(tmp_path, capsys):
    from softtripod.cli.main import main

    assert main(["sweep", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")]) == 1
    assert "none.toml" in capsys.readouterr().err
    assert main(["sweep", "x.toml", "--out", str(tmp_path / "o"), "--workers", "0"]) == 1
    assert "--workers must be >= 1; got 0" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text('scenarios = ["s.toml"]\n[sampling]\nmethod = "lhs"\n')
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 1
    assert "'points' >= 1" in capsys.readouterr().err
