import copy
import math

import numpy as np
import pytest

from softtripod.config import load_toml
from softtripod.control.pid import pid_gains_from_settling
from softtripod.errors import ConfigError
from softtripod.experiments.scenario import Scenario, run_scenario
from softtripod.experiments.seed_stats import mean_interval, summarise_seeds
from softtripod.experiments.tuning import (CONTROLLER_SPACES, CostWeights, Param, evaluate_trial, itae,
                                           parameter_space, trial_cost, tune_controllers)
from softtripod.simulation.metrics import frame_commands, high_frequency_rms
from softtripod.tuned import load_tuned, resolve_controller_table, save_tuned

SEEDS = [11, 12]

#: A 3 mm step on the nominal plant (fast: about 0.2 s per run).
STEP = {
    "name": "step",
    "model": {"source": "synthetic"},
    "plant": {"kind": "nominal", "internal_dt_s": 0.001},
    "sensor": {"rate_hz": 120.0, "latency_s": 1 / 240, "noise_mm": 0.05},
    "controller": {"kind": "proposed"},
    "reference": {"kind": "step", "relative": True, "steps": [{"time_s": 0.1, "point_mm": [0.0, 3.0, 0.0]}]},
    "run": {"duration_s": 1.0, "dt_s": 1 / 240, "seed": 3, "u0_rad": [0.2, 0.2, 0.2]},
}
HOSM = {"method": "hosm", "order": 2, "L": 20000.0}
#: One variant of every kind and differentiator family that reproduce compares, slow to start with.
VARIANTS = {
    "proposed": {"kind": "proposed", "settling_time_s": 0.9, "d_filter_s": 0.01, "differentiator": HOSM},
    "proposed_no_compensation": {"kind": "proposed_no_compensation", "settling_time_s": 0.9,
                                 "differentiator": HOSM},
    "pid": {"kind": "pid", "settling_time_s": 0.9},
    "adrc": {"kind": "adrc", "settling_time_s": 0.9},
    "smc": {"kind": "smc", "settling_time_s": 0.9, "differentiator": HOSM},
    "proposed_high_gain": {"kind": "proposed", "settling_time_s": 0.9, "d_filter_s": 0.01,
                           "differentiator": {"method": "high-gain", "epsilon": 0.02}},
    "proposed_homd": {"kind": "proposed", "settling_time_s": 0.9, "d_filter_s": 0.01,
                      "differentiator": {"method": "homd", "alpha": 0.9, "epsilon": 0.02}},
}


def _tune(controllers, budget, **kwargs):
    return tune_controllers(copy.deepcopy(STEP), None, controllers, budget, SEEDS, **kwargs)


def test_itae_of_a_known_error():
    t = np.linspace(0.0, 2.0, 2001)
    err = np.where(t >= 1.0, 1.0, 5.0)
    # integral over [1, 2] of (t - 1) * 1 dt = 0.5
    assert itae(t, err, start_s=1.0) == pytest.approx(0.5, rel=1e-6)
    vec = np.column_stack([np.full_like(t, 3.0), np.full_like(t, 4.0), np.zeros_like(t)])
    assert itae(t, vec) == pytest.approx(5.0 * 2.0, rel=1e-6)
    assert itae(t[:1], err[:1]) == 0.0


def test_the_cost_is_itae_plus_weighted_saturation_and_chatter():
    result = run_scenario(Scenario.from_dict({**STEP, "controller": VARIANTS["pid"]}))
    weights = CostWeights(saturation=7.0, chatter=3.0, reject_limit_cycle=False)
    terms = trial_cost(result, weights)
    assert terms["itae_mm_s2"] == pytest.approx(itae(result.t, result.error, 0.1))
    tf, uf = frame_commands(result.t_capture, result.u_cmd)
    tv = np.abs(np.diff(uf, axis=0)).sum(axis=0).mean() / (tf[-1] - tf[0])
    assert terms["chatter_rad_s"] == pytest.approx(tv) and terms["chatter_rad_s"] > 0
    assert terms["limited_fraction"] >= terms["saturated_fraction"]
    assert terms["chatter_deg"] == pytest.approx(np.degrees(high_frequency_rms(tf, uf, 5.0, 0.1)))
    assert terms["cost"] == pytest.approx(terms["itae_mm_s2"] + 7.0 * terms["limited_fraction"]
                                          + 3.0 * terms["chatter_deg"])


def test_the_tuner_improves_on_the_starting_point():
    tuning = _tune({"proposed": VARIANTS["proposed"], "pid": VARIANTS["pid"]}, budget=10)
    for name in ("proposed", "pid"):
        t = tuning.controllers[name]
        assert t.history[0]["params"]["settling_time_s"] == 0.9    # the first trial is the table
        assert t.initial_cost == t.history[0]["cost"]
        assert t.cost < t.initial_cost
        assert t.cost == min(h["cost"] for h in t.history)
        assert t.table["settling_time_s"] == t.params["settling_time_s"]
    assert tuning.controllers["proposed"].table["differentiator"]["method"] == "hosm"


def test_same_seeds_same_parameters_whatever_evaluates_the_map():
    chosen = {"adrc": VARIANTS["adrc"], "proposed_homd": VARIANTS["proposed_homd"]}
    first = _tune(chosen, budget=4, sampler_seed=3)

    def backwards(fn, items):
        items = list(items)
        out = [fn(x) for x in reversed(items)]
        return out[::-1]

    second = _tune(chosen, budget=4, sampler_seed=3, map_fn=backwards)
    other = _tune(chosen, budget=4, sampler_seed=4)
    assert first.tables() == second.tables()
    for name in chosen:
        assert [h["cost"] for h in first.controllers[name].history] == \
            [h["cost"] for h in second.controllers[name].history]
    assert other.tables() != first.tables()


def test_every_kind_gets_the_same_budget_cost_and_case():
    calls = []

    def recording_map(fn, items):
        items = list(items)
        calls.extend(items)
        return list(map(fn, items))

    budget = 3
    tuning = _tune(VARIANTS, budget=budget, batch_size=2, map_fn=recording_map)
    assert set(tuning.controllers) == set(VARIANTS)
    runs = {}
    for item in calls:
        data = item["scenario"]
        assert item["weights"] == tuning.to_toml_dict()["tuning"]["weights"]
        assert data["run"]["seed"] in SEEDS
        rest = {k: v for k, v in data.items() if k != "controller"}
        rest["run"] = {k: v for k, v in rest["run"].items() if k != "seed"}
        expected = {k: v for k, v in STEP.items() if k != "controller"}
        expected["run"] = {k: v for k, v in STEP["run"].items() if k != "seed"}
        assert rest == expected
        key = (data["controller"]["kind"], (data["controller"].get("differentiator") or {}).get("method"))
        runs[key] = runs.get(key, 0) + 1
    assert sorted(runs.values()) == [budget * len(SEEDS)] * len(VARIANTS)
    for t in tuning.controllers.values():
        assert len(t.history) == budget and math.isfinite(t.cost)
        assert {p.key for p in t.space} == set(t.params)
    assert {p.key for p in tuning.controllers["proposed_homd"].space} >= {"differentiator.epsilon",
                                                                          "differentiator.alpha"}


def test_a_start_outside_its_range_begins_at_the_nearest_bound():
    tuning = _tune({"pid": {"kind": "pid", "settling_time_s": 9.0}}, budget=2)
    assert tuning.controllers["pid"].history[0]["params"]["settling_time_s"] == 1.5


def test_identical_variants_share_one_study():
    calls = []

    def recording_map(fn, items):
        items = list(items)
        calls.extend(items)
        return list(map(fn, items))

    tuning = _tune({"a": VARIANTS["adrc"], "b": copy.deepcopy(VARIANTS["adrc"])}, budget=2,
                   map_fn=recording_map)
    assert len(calls) == 2 * len(SEEDS)
    assert tuning.controllers["a"].table == tuning.controllers["b"].table


def test_a_rejected_trial_costs_the_failure_cost():
    item = {"scenario": {**STEP, "controller": {"kind": "proposed", "settling_time_s": 0.001}},
            "base_dir": None, "weights": {"failure_cost": 123.0}}
    out = evaluate_trial(item)
    assert out["cost"] == 123.0 and out["failure"] and out["itae_mm_s2"] is None


def test_a_chattering_run_is_stopped_as_failed_and_only_then():
    item = {"scenario": {**STEP, "controller": VARIANTS["pid"]}, "base_dir": None,
            "weights": {"abort_chatter_rad_s": 0.0}}
    free = evaluate_trial(item)
    assert free["failure"] is None and free["chatter_rad_s"] > 0.2
    item["weights"] = {"abort_chatter_rad_s": 0.2, "failure_cost": 77.0}
    stopped = evaluate_trial(item)
    assert stopped["cost"] == 77.0 and "command chatter" in stopped["failure"]
    item["weights"] = {"abort_chatter_rad_s": 5 * free["chatter_rad_s"]}
    assert evaluate_trial(item) == free


def test_toml_round_trip_into_a_scenario_and_a_robot_config(tmp_path):
    from softtripod.hardware.config import load_robot_config

    tuning = _tune({"pid": VARIANTS["pid"], "adrc": VARIANTS["adrc"]}, budget=3)
    path = tmp_path / "tuned.toml"
    save_tuned(tuning.to_toml_dict(), path)
    data = load_toml(path)
    assert data["tuning"]["budget"] == 3 and data["tuning"]["seeds"] == SEEDS
    assert data["tuning"]["result"]["pid"]["best_mm_s2"] == pytest.approx(tuning.controllers["pid"].cost)
    assert load_tuned(path) == tuning.tables()

    scenario = Scenario.from_dict({**STEP, "controller": {"from": "tuned.toml", "use": "pid"}},
                                  base_dir=tmp_path)
    tuned = tuning.controllers["pid"].table
    assert scenario.controller == tuned
    controller = scenario.build_controller()
    rule = pid_gains_from_settling(tuned["settling_time_s"], tuned["damping"], tuned["alpha"],
                                   filter_ratio=tuned["filter_ratio"])
    np.testing.assert_allclose(np.diag(np.atleast_2d(controller.Kp)) if np.ndim(controller.Kp) == 2
                               else controller.Kp, rule["Kp"])
    override = Scenario.from_dict({**STEP, "controller": {"from": str(path), "use": "adrc",
                                                         "rate_max": 5.0}})
    assert override.controller == {**tuning.controllers["adrc"].table, "rate_max": 5.0}

    robot = tmp_path / "robot.toml"
    robot.write_text('model = "paper"\n[controller]\nfrom = "tuned.toml"\nuse = "adrc"\n')
    assert load_robot_config(robot).controller == tuning.controllers["adrc"].table


@pytest.mark.parametrize("table, match", [
    ({"from": "missing.toml", "use": "pid"}, "no tuned-parameters file"),
    ({"from": "tuned.toml", "use": "lqr"}, r"has no \[controllers.lqr\] \(it has pid, adrc\)"),
    ({"from": "tuned.toml"}, "'controller.use' must name one of pid, adrc"),
    ({"from": 3}, "must be the path"),
])
def test_loading_a_missing_file_or_name_is_a_config_error(tmp_path, table, match):
    save_tuned({"controllers": {"pid": VARIANTS["pid"], "adrc": VARIANTS["adrc"]}}, tmp_path / "tuned.toml")
    with pytest.raises(ConfigError, match=match):
        resolve_controller_table(table, tmp_path)
    with pytest.raises(ConfigError, match=match):
        Scenario.from_dict({**STEP, "controller": table}, base_dir=tmp_path)


@pytest.mark.parametrize("controllers, kwargs, match", [
    ({"x": {"kind": "lqr"}}, {}, "cannot tune kind 'lqr'"),
    ({"x": {"kind": "pid", "Kp": 100.0}}, {}, "'Kp' is given explicitly"),
    ({"x": VARIANTS["pid"]}, {"spaces": {"pid": [Param("gain", 1.0, 2.0)]}}, "'gain' is not a parameter of kind 'pid'"),
    ({"x": VARIANTS["adrc"]}, {"spaces": {"adrc": [Param("differentiator.L", 1.0, 2.0)]}}, "not a parameter"),
    ({"x": VARIANTS["proposed_high_gain"]}, {"spaces": {"high-gain": [Param("differentiator.L", 1.0, 2.0)]}},
     "'differentiator.L' is not a parameter of kind 'proposed' with this differentiator"),
    ({"x": {"kind": "proposed", "differentiator": {"method": "savgol"}}}, {}, "differentiator method"),
    ({"x": VARIANTS["pid"]}, {"spaces": {"pid": ["settling_time_s"]}}, "sequence of Param"),
    ({"x": VARIANTS["pid"]}, {"spaces": {"pid": []}}, "non-empty"),
    ({}, {}, "must map names to tables"),
])
def test_bad_spaces_and_unknown_controllers_are_config_errors(controllers, kwargs, match):
    with pytest.raises(ConfigError, match=match):
        _tune(controllers, budget=2, **kwargs)


def test_bad_ranges_budgets_and_seeds_are_config_errors():
    with pytest.raises(ConfigError, match="low < high"):
        Param("settling_time_s", 1.0, 0.5)
    with pytest.raises(ConfigError, match="log-range .* must be > 0"):
        Param("d_filter_s", 0.0, 0.1)
    with pytest.raises(ConfigError, match="'budget' parameter"):
        _tune({"pid": VARIANTS["pid"]}, budget=1)
    with pytest.raises(ConfigError, match=">= 2 distinct"):
        tune_controllers(STEP, None, {"pid": VARIANTS["pid"]}, 2, [5, 5])
    with pytest.raises(ConfigError, match="step reference"):
        tune_controllers({**STEP, "reference": {"kind": "constant", "point_mm": [0, 0, 0]}}, None,
                         {"pid": VARIANTS["pid"]}, 2, SEEDS)
    with pytest.raises(ConfigError, match="cost weight 'chatter'"):
        CostWeights(chatter=-1.0)
    assert set(CONTROLLER_SPACES) == {"proposed", "proposed_no_compensation", "pid", "adrc", "smc"}
    assert [p.key for p in parameter_space(VARIANTS["smc"])][-1] == "differentiator.L"


def test_mean_interval_and_seed_summary():
    stat = mean_interval([1.0, 2.0, 3.0])
    from scipy import stats

    assert stat["mean"] == 2.0 and stat["n"] == 3 == stat["of"]
    assert stat["half_width"] == pytest.approx(stats.t.ppf(0.975, 2) / math.sqrt(3))
    assert mean_interval([None, 4.0]) == {"mean": 4.0, "half_width": None, "n": 1, "of": 2}
    means, intervals = summarise_seeds({"step": {"pid": [{"a": 1.0, "b": None}, {"a": 3.0, "b": 2.0}]}})
    assert means == {"step": {"pid": {"a": 2.0, "b": None}}}
    assert intervals["step"]["pid"]["b"]["n"] == 1


@pytest.mark.slow
def test_repeated_tuning_on_a_step_and_a_push_shows_its_spread_and_convergence():
    """16 runs of the nominal plant: 17 s on the loaded 2-core machine."""
    from softtripod.experiments.tuning import best_so_far, tune_repeated

    push = {**copy.deepcopy(STEP), "name": "push",
            "reference": {"kind": "constant", "relative": True, "point_mm": [0.0, 0.0, 0.0]},
            "disturbance": [{"type": "push", "start_s": 0.3, "duration_s": 0.3,
                             "force_mN": [0.0, -300.0, 0.0], "leg": 1, "position": 0.8}]}
    items = []

    def counting_map(fn, batch):
        batch = list(batch)
        items.extend(b["scenario"]["name"] for b in batch)
        return list(map(fn, batch))

    rep = tune_repeated([copy.deepcopy(STEP), push], [None, None], {"pid": VARIANTS["pid"]},
                        budget=2, seeds=SEEDS, sampler_seeds=[0, 1], batch_size=2, map_fn=counting_map)
    # every trial runs both cases on both seeds, for both sampler seeds
    assert items.count("step") == items.count("push") == 2 * 2 * 2
    spread = rep.spread()["pid"]
    assert spread["sampler_seeds"] == [0, 1] and len(spread["curves"]) == 2
    for curve in spread["curves"]:
        assert len(curve) == 2 and all(b <= a for a, b in zip(curve, curve[1:]))
    best = rep.best().controllers["pid"]
    assert best.cost == min(spread["best_mm_s2"])
    assert best.history[0]["params"]["settling_time_s"] == 0.9     # both start from the table
    assert best_so_far([3.0, 4.0, 1.0, 2.0]) == [3.0, 3.0, 1.0, 1.0]
    with pytest.raises(ConfigError, match="step reference"):
        tune_repeated([{**push, "disturbance": []}], None, {"pid": VARIANTS["pid"]}, 2, SEEDS, [0])


def test_a_trial_ending_in_a_limit_cycle_costs_the_failure_cost():
    # measured on this plant: a 0.3 s PID with a 25 ms derivative filter cycles at the rate limit
    cycling = {"kind": "pid", "settling_time_s": 0.3, "min_filter_s": 0.025, "rate_max": 9.52}
    scenario = {**copy.deepcopy(STEP), "controller": cycling,
                "servo": {"rate_max_rad_s": 9.52}, "run": {**STEP["run"], "duration_s": 1.5}}
    item = {"scenario": scenario, "base_dir": None, "weights": {"failure_cost": 321.0}}
    rejected = evaluate_trial(item)
    assert rejected["limit_cycle"] == 1.0 and rejected["cost"] == 321.0
    assert "limit cycle" in rejected["failure"] and rejected["limited_fraction"] > 0.5
    item["weights"] = {"failure_cost": 321.0, "reject_limit_cycle": False}
    kept = evaluate_trial(item)
    assert kept["failure"] is None and kept["cost"] < 321.0
    assert kept["cost"] == pytest.approx(kept["itae_mm_s2"] + 10.0 * kept["limited_fraction"]
                                         + kept["chatter_deg"])
