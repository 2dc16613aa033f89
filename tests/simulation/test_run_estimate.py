"""Resource estimates of a run before it starts: estimate_run, RunEstimate.check, estimate_scenario."""

import dataclasses
import tracemalloc

import pytest

from softtripod import scenarios
from softtripod.errors import ResourceLimitError
from softtripod.experiments.scenario import estimate_scenario, load_scenario, run_scenario
from softtripod.simulation import runner
from softtripod.simulation.runner import MAX_RUN_BYTES, MAX_TIME_STEPS, estimate_run

STEP = scenarios.path("examples/step_y.toml")


def test_counts_follow_the_loop_timing():
    est = estimate_run(2.0, 120.0)                 # dt = a tenth of the frame period
    assert est.dt_s == pytest.approx(1 / 1200)
    assert est.grid_steps == 2401 and est.frames == 241 and est.updates == 241
    est = estimate_run(2.0, 120.0, control_rate_hz=50.0, dt_s=1e-3, plant_substeps=2)
    assert est.grid_steps == 2001 and est.updates == 101 and est.time_steps == 4002
    assert estimate_run(2.0, 120.0, engine="compiled").bytes < estimate_run(2.0, 120.0).bytes


@pytest.mark.parametrize("kwargs, needs", [
    ({"duration_s": 1e9, "frame_rate_hz": 120.0}, ("1.2e+12 grid steps", "TiB")),
    ({"duration_s": 2.0, "frame_rate_hz": 1e9}, ("2e+10 grid steps", "8.56 TiB")),
    ({"duration_s": 2.0, "frame_rate_hz": 120.0, "dt_s": 1e-7}, ("2e+07 time steps",)),
])
def test_mistaken_settings_are_refused_without_allocating(kwargs, needs):
    est = estimate_run(**kwargs)                   # pure arithmetic: no allocation, instant
    with pytest.raises(ResourceLimitError) as info:
        est.check(hint="; --force runs it anyway")
    message = str(info.value)
    assert "\n" not in message and message.endswith("--force runs it anyway")
    assert all(n in message for n in needs), message
    assert f"limit {MAX_TIME_STEPS:.3g}" in message


def test_limits_are_the_documented_ones_and_read_at_call_time(monkeypatch):
    assert MAX_RUN_BYTES == 2 * 1024 ** 3 and MAX_TIME_STEPS == 10_000_000
    est = estimate_run(2.0, 120.0)
    assert est.check() is est
    monkeypatch.setattr(runner, "MAX_TIME_STEPS", 100)
    with pytest.raises(ResourceLimitError, match="limit 100"):
        est.check()


def test_bad_arguments():
    with pytest.raises(ValueError, match="duration_s"):
        estimate_run(0.0, 120.0)
    with pytest.raises(ValueError, match="engine"):
        estimate_run(1.0, 120.0, engine="auto")
    with pytest.raises(ValueError, match="plant_substeps"):
        estimate_run(1.0, 120.0, plant_substeps=0)


def test_scenario_estimate_counts_rk4_substeps_and_bounds_the_measured_memory():
    scenario = load_scenario(STEP)
    # the python loop, whose rows tracemalloc sees (the compiled loop's arrays are numba's)
    scenario.run = dataclasses.replace(scenario.run, duration_s=1.0, engine="python")
    est = estimate_scenario(scenario)
    # dt = 1/1200 s, internal_dt_s = 0.5 ms: 2 RK4 sub-steps per grid step
    assert est.plant_substeps == 2 and est.grid_steps == 1201
    run_scenario(scenario)                         # compile first: numba's caches are not the run's
    tracemalloc.start()
    try:
        run_scenario(scenario)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak / 3 < est.bytes < peak * 3         # the right order of magnitude
    assert estimate_scenario(scenario, duration_s=1e9).time_steps > MAX_TIME_STEPS
