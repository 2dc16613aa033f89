import json

import pytest

from softtripod.experiments.manifest import METRICS, load_manifest
from softtripod.experiments.reproduce import (RunSpec, execute_run, experiment_metrics, reproduce,
                                              scenario_table)
from softtripod.experiments.scenario import Scenario, run_scenario
from softtripod.simulation.metrics import recovery_time, steady_state_error, to_json_value
from softtripod.tuned import load_tuned


def test_scenario_table_applies_mode_variant_and_model(plan, tmp_path):
    manifest = load_manifest(plan)
    manifest.quick.plant["internal_dt_s"] = 0.002
    data = scenario_table(manifest, "step_y", "pid", tmp_path / "m.toml", quick=True)
    assert data["plant"] == {"kind": "nominal", "internal_dt_s": 0.002}
    assert data["run"]["duration_s"] == 0.8
    assert data["controller"] == {"kind": "pid", "settling_time_s": 0.3}
    assert "differentiator" not in data
    assert data["model"] == {"source": str(tmp_path / "m.toml")}
    full = scenario_table(manifest, "step_y", None, None, quick=False)
    assert full["run"]["duration_s"] == 1.0 and full["controller"]["kind"] == "proposed"
    assert full["model"] == {"source": "synthetic"}
    assert manifest.controllers["pid"] == {"kind": "pid", "settling_time_s": 0.3}


def test_mass_recovery_is_counted_from_the_gluing(plan):
    manifest = load_manifest(plan)
    data = scenario_table(manifest, "mass", "proposed", None, quick=False)
    result = run_scenario(Scenario.from_dict(data, base_dir=plan.parent))
    metrics = experiment_metrics(result)
    assert set(metrics) == set(METRICS)
    assert result.meta["disturbance_start_s"] == 0.4 and not result.meta["release_times"]
    expected = to_json_value(recovery_time(result.t, result.error, 0.4, 0.5))
    assert metrics["recovery_time_s"] == expected
    assert metrics["steady_state_error_mm"] == pytest.approx(
        steady_state_error(result.t, result.error, 0.5))
    pushed = run_scenario(Scenario.from_dict(
        scenario_table(manifest, "push", "proposed", None, quick=False), base_dir=plan.parent))
    assert pushed.meta["release_times"] == [pytest.approx(0.6)]
    expected = to_json_value(recovery_time(pushed.t, pushed.error, pushed.meta["release_times"][0], 0.5))
    assert experiment_metrics(pushed)["recovery_time_s"] == expected
    tracking = experiment_metrics(run_scenario(Scenario.from_dict(
        scenario_table(manifest, "tracking", "proposed", None, quick=False), base_dir=plan.parent)))
    assert tracking["settling_time_s"] is None and tracking["recovery_time_s"] is None
    assert tracking["rms_error_mm"] > 0


def test_a_failing_run_is_recorded_not_raised(plan):
    manifest = load_manifest(plan)
    data = scenario_table(manifest, "step_y", "smc", None, quick=False)
    outcome = execute_run(RunSpec("step_y", "smc", data, str(plan.parent)))
    assert outcome.failure is not None and "settling_time_s" in outcome.failure
    assert all(v is None for v in outcome.metrics.values())
    assert outcome.t.size == 0


def test_reproduce_writes_metrics_logs_figures_and_report(plan, tmp_path):
    out = tmp_path / "out"
    rep = reproduce(out, manifest_path=plan, jobs=1, show_progress=False,
                    experiments=["step_y", "mass", "tracking"])
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"step_y", "mass", "tracking"}
    for runs in metrics.values():
        assert set(runs) == {"proposed", "pid"}
        for values in runs.values():
            assert set(values) == set(METRICS)
    from softtripod.simulation.metrics import rms_error
    from softtripod.simulation.record import RunResult

    for exp in metrics:
        for ctrl in ("proposed", "pid"):
            assert (out / "runs" / exp / f"{ctrl}.csv").stat().st_size > 1000
    assert (out / "figures" / "fig4.png").exists() and not (out / "figures" / "fig5.png").exists()
    assert (out / "model_identified.toml").exists() and (out / "excitation.csv").exists()
    # every variant tuned with the same budget; the evaluation runs use the tuned tables and
    # fresh seeds (1, 2; tuning 11, 12)
    tuning = json.loads((out / "tuning.json").read_text())
    assert set(tuning) == {"proposed", "pid"}
    assert all(len(t["history"]) == 3 and t["cost_mm_s2"] <= t["initial_cost_mm_s2"] for t in tuning.values())
    tuned = load_tuned(out / "tuned.toml")
    assert rep.manifest.controllers["pid"] == tuned["pid"] == rep.tuning.controllers["pid"].table
    assert tuned["pid"]["settling_time_s"] == tuning["pid"]["params"]["settling_time_s"]
    assert rep.seeds == [1, 2]
    seeds = json.loads((out / "metrics_seeds.json").read_text())
    per_seed = seeds["runs"]["tracking"]["proposed"]
    assert len(per_seed) == 2 and per_seed[0] != per_seed[1]
    assert metrics["tracking"]["proposed"]["rms_error_mm"] == pytest.approx(
        (per_seed[0]["rms_error_mm"] + per_seed[1]["rms_error_mm"]) / 2)
    assert seeds["intervals"]["tracking"]["proposed"]["rms_error_mm"]["n"] == 2
    first = RunResult.from_csv(out / "runs" / "tracking" / "proposed.csv")
    assert rms_error(first.t, first.error, start_s=0.3) == pytest.approx(per_seed[0]["rms_error_mm"], rel=1e-6)
    assert (out / "runs" / "tracking" / "proposed.seed2.csv").exists()
    report = (out / "report.md").read_text()
    for text in ("The paper's claims", "![Fig. 4", "Identification of the nominal model",
                 "Tuning of every controller", "| step_y | proposed |", "as in the paper", "(no 95 % CI)",
                 "Sampled-data margin check", "Decision rule"):
        assert text in report
    html = (out / "report.html").read_text()
    assert '<img src="figures/fig4.png"' in html
    outcome = rep.outcomes["step_y"]["proposed"]
    assert outcome.failure is None and outcome.error.shape == (outcome.t.size, 3)
    assert rep.controller_model_path == out / "model_identified.toml"
    assert set(rep.identification.comparison) == {"identified", "paper"}


def test_quick_mode_uses_its_overrides_and_duplicates_identical_variants(plan_writer, tmp_path):
    plan = plan_writer(tmp_path, controllers=["proposed", "proposed_hosm"])
    text = plan.read_text().replace('step_y = ["proposed"]', 'step_y = ["proposed", "proposed_hosm"]')
    plan.write_text(text)
    rep = reproduce(tmp_path / "q", quick=True, manifest_path=plan, jobs=1, show_progress=False,
                    experiments=["step_y"])
    assert set(rep.tuning.controllers) == {"proposed", "proposed_hosm"} and rep.seeds == [4]
    a, b = rep.outcomes["step_y"]["proposed"], rep.outcomes["step_y"]["proposed_hosm"]
    assert a.metrics == b.metrics and a.t[-1] == pytest.approx(0.8, abs=0.01)
    logs = tmp_path / "q" / "runs" / "step_y"
    assert (logs / "proposed.csv").read_bytes() == (logs / "proposed_hosm.csv").read_bytes()
    assert rep.identification.excitation.duration_s == 3.0


def test_bad_arguments(plan, tmp_path):
    with pytest.raises(ValueError, match="'jobs' parameter of reproduce"):
        reproduce(tmp_path, manifest_path=plan, jobs=0)
    with pytest.raises(ValueError, match="'experiments' parameter of reproduce"):
        reproduce(tmp_path, manifest_path=plan, experiments=["fig10"])


def test_a_failed_tuning_is_reported_and_the_rest_runs(plan, tmp_path):
    text = plan.read_text().replace('[controllers.pid]\nkind = "pid"\nsettling_time_s = 0.3',
                                    '[controllers.pid]\nkind = "pid"\nsettling_time_s = 0.3\nfilter_ratio = -1.0')
    plan.write_text(text)
    rep = reproduce(tmp_path / "o", manifest_path=plan, jobs=1, show_progress=False, experiments=["step_y"])
    assert rep.tuning is None and "filter_ratio" in rep.tuning_failure
    assert rep.outcomes["step_y"]["pid"].failure is not None
    assert rep.outcomes["step_y"]["proposed"].failure is None
    report = (tmp_path / "o" / "report.md").read_text()
    assert "The tuning failed" in report and "Failed runs" in report


def test_reproduce_on_a_two_worker_engine_gives_the_in_process_numbers(plan_writer, tmp_path):
    plan = plan_writer(tmp_path, controllers=["proposed", "proposed_no_compensation"])
    serial = reproduce(tmp_path / "serial", quick=True, manifest_path=plan, jobs=1,
                       show_progress=False, experiments=["push", "mass"])
    engine = reproduce(tmp_path / "engine", quick=True, manifest_path=plan, jobs=2,
                       show_progress=False, experiments=["push", "mass"])
    assert engine.metrics == serial.metrics
    assert set(engine.metrics["push"]) == {"proposed", "proposed_no_compensation"}
    for exp in ("push", "mass"):
        for ctrl in engine.metrics[exp]:
            assert (tmp_path / "engine" / "runs" / exp / f"{ctrl}.csv").read_bytes() == \
                (tmp_path / "serial" / "runs" / exp / f"{ctrl}.csv").read_bytes()
