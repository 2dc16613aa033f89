"""The sampled-data margin check: a well-damped controller passes, one on the edge does not."""

import copy

import pytest

from softtripod.experiments.margins import MarginSpec, check_margins, margin_item

#: A 3 mm step on the nominal plant (fast: about 0.2 s per run).
STEP = {
    "name": "step",
    "model": {"source": "synthetic"},
    "plant": {"kind": "nominal", "internal_dt_s": 0.001},
    "sensor": {"rate_hz": 120.0, "latency_s": 1 / 240, "noise_mm": 0.05},
    "servo": {"time_constant_s": 0.02},
    "controller": {"kind": "pid"},
    "reference": {"kind": "step", "relative": True, "steps": [{"time_s": 0.1, "point_mm": [0.0, 3.0, 0.0]}]},
    "run": {"duration_s": 2.5, "dt_s": 1 / 240, "seed": 3, "u0_rad": [0.2, 0.2, 0.2]},
}


def test_the_item_adds_a_frame_of_latency_and_doubles_the_lag():
    item = margin_item(STEP, None, {"kind": "pid"}, MarginSpec(1.0, 2.0))
    data = item["scenario"]
    assert data["sensor"]["latency_s"] == pytest.approx(1 / 240 + 1 / 120)
    assert data["servo"]["time_constant_s"] == pytest.approx(0.04)
    steps = data["sensor"]["latency_s"] / data["run"]["dt_s"]
    assert steps == pytest.approx(round(steps))      # the latency stays whole grid steps
    assert STEP["sensor"]["latency_s"] == 1 / 240      # the scenario is not touched


def test_a_damped_pid_passes_and_an_aggressive_one_fails():
    # measured: 0.8 s with a 25 ms derivative filter ends 0.40 mm off under the perturbation, no
    # cycle; 0.6 s passes nominally (0.28 mm) but cycles with one more frame of latency
    calm = {"kind": "pid", "settling_time_s": 0.8, "min_filter_s": 0.025}
    tables = {"calm": calm, "twin": dict(calm),
              "edge": {"kind": "pid", "settling_time_s": 0.6, "min_filter_s": 0.025}}
    calls = []

    def counting_map(fn, items):
        items = list(items)
        calls.append(len(items))
        return list(map(fn, items))

    out = check_margins(copy.deepcopy(STEP), None, tables, map_fn=counting_map)
    assert calls == [4]              # identical tables run once, each nominal and perturbed
    assert out["calm"]["passes"] and out["calm"] == out["twin"]
    assert out["calm"]["final_error_mm"] < 0.5 and not out["calm"]["limit_cycle"]
    assert out["calm"]["nominal_final_error_mm"] < 0.5
    assert not out["edge"]["passes"] and out["edge"]["limit_cycle"]
    nominal = check_margins(copy.deepcopy(STEP), None, {"edge": tables["edge"]}, MarginSpec(0.0, 1.0))
    assert nominal["edge"]["passes"]                      # it is the margin that fails
