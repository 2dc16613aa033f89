"""Scenario files: the examples load and run; every kind of mistake names its dotted key."""

import numpy as np
import pytest

from softtripod import scenarios
from softtripod.config import load_toml
from softtripod.errors import ConfigError
from softtripod.experiments.scenario import Scenario, load_scenario, run_scenario, scenario_metrics
from softtripod.model.angles import U_MAX_RAD, U_MIN_RAD
from softtripod.model.nominal import NominalModel
from softtripod.simulation.disturbances import AddedMass, Push

EXAMPLES = scenarios.ROOT / "examples"
STEP = EXAMPLES / "step_y.toml"


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.stem)
def test_every_example_loads(path):
    scenario = load_scenario(path)
    assert scenario.name == path.stem
    assert scenario.run.duration_s > 0


def _data():
    return load_toml(STEP)


def _error(mutate, match):
    data = _data()
    mutate(data)
    with pytest.raises(ConfigError, match=match):
        Scenario.from_dict(data, base_dir=EXAMPLES)


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d["servo"].update(rate_max=3.0), r"unknown key 'servo\.rate_max'"),
    (lambda d: d["run"].update(duration_s="2"), r"'run\.duration_s' must be a number"),
    (lambda d: d["run"].update(duration_s=-1.0), r"invalid 'run'.*duration_s"),
    (lambda d: d["sensor"].update(rate_hz=-120.0), r"invalid 'sensor'.*rate_hz"),
    (lambda d: d["sensor"].update(latency="5ms"), r"unknown key 'sensor\.latency'"),
    (lambda d: d["controller"].update(kind="lqr"), r"'controller\.kind' must be one of"),
    (lambda d: d["controller"].update(settling_time_s=0.0), r"controller"),
    (lambda d: d["controller"]["differentiator"].update(L="big"), r"controller\.differentiator\.L"),
    (lambda d: d["reference"].update(point_mm=[0, 0, 0]), r"point_mm.*does not apply"),
    (lambda d: d["reference"].update(kind="spiral"), r"'reference\.kind' must be one of"),
    (lambda d: d["reference"]["steps"][0].update(point_mm=[0, 1]), r"reference\.steps\[0\]\.point_mm"),
    (lambda d: d.update(model={"source": "missing.toml"}), r"'model\.source'"),
    (lambda d: d["model"].update(lift_mm_per_rad=-1.0), r"invalid 'model'.*lift_mm_per_rad"),
    (lambda d: d["model"].update(drop_mm_per_rad=5.0), r"unknown key 'model\.drop_mm_per_rad'"),
    (lambda d: d["model"].update(source="paper"), r"invalid 'model'.*applies only to source"),
    (lambda d: d["plant"].update(kind="rigid"), r"'plant\.kind' must be one of"),
    (lambda d: d["plant"].update(internal_dt_s=0.0), r"invalid 'plant'"),
    (lambda d: d["uncertainty"].update(input_scale=[1.0, 1.0]), r"uncertainty\.input_scale"),
    (lambda d: d.update(disturbance=[{"type": "push", "start_s": 1.0}]),
     r"missing required key 'disturbance\[0\]\.duration_s'"),
    (lambda d: d.update(disturbance=[{"type": "kick"}]), r"'disturbance\[0\]\.type'"),
    (lambda d: d["run"].update(u0_rad=[3.0, 0.0, 0.0]), r"run\.u0_rad"),
    (lambda d: d.update(colour="red"), r"unknown key 'colour'"),
])
def test_errors_name_the_key(mutate, match):
    _error(mutate, match)


def test_load_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[run\nduration_s = 1")
    with pytest.raises(ConfigError, match="bad.toml: invalid TOML"):
        load_scenario(bad)
    with pytest.raises(ConfigError, match="no such file"):
        load_scenario(tmp_path / "absent.toml")


def test_model_file_and_parts(tmp_path):
    data = _data()
    NominalModel.paper().save(tmp_path / "m.toml")
    data["model"] = "m.toml"
    data["disturbance"] = [{"type": "push", "start_s": 0.5, "duration_s": 0.2,
                            "force_mN": [10.0, 0.0, 0.0]},
                           {"type": "mass", "mass_kg": 0.002, "leg": 3}]
    data["plant"] = {"kind": "nominal", "model": {"source": "synthetic"}}
    scenario = Scenario.from_dict(data, base_dir=tmp_path)
    assert scenario.nominal_model().name == "paper"
    assert scenario.build_plant().model.name == "synthetic"
    kinds = [type(d) for d in scenario.disturbances()]
    assert kinds == [Push, AddedMass]
    # the output range defaults to the servo's, model.angles' range (the step file leaves it out)
    assert scenario.controller_table()["u_max"] == U_MAX_RAD == scenario.servo.u_max
    assert scenario.controller_table()["u_min"] == U_MIN_RAD


def test_run_scenario_short(tmp_path):
    data = _data()
    data["run"]["duration_s"] = 0.6
    data["disturbance"] = [{"type": "push", "start_s": 0.3, "duration_s": 0.1,
                            "force_mN": [10.0, 0.0, 0.0]}]
    scenario = Scenario.from_dict(data, base_dir=EXAMPLES)
    result = run_scenario(scenario)
    assert result.meta["release_times"] == [pytest.approx(0.4)]
    assert result.meta["step_times"] == (0.2,)
    metrics = scenario_metrics(result)
    assert set(metrics) == {"settling_time_s", "overshoot_mm", "iae_mm_s", "rms_error_mm",
                            "max_error_mm", "recovery_time_s", "steady_state_error_mm",
                            "saturated_fraction"}
    # relative reference: the step is 10 mm below the rest position (negative angles lower P)
    P0 = scenario.build_plant().reset(scenario.run.u0_rad)
    np.testing.assert_allclose(result.reference[-1, 0], P0 + [0, -10, 0], atol=1e-9)


def test_the_differentiator_is_read_only_inside_the_controller():
    data = _data()
    data["differentiator"] = data["controller"].pop("differentiator")
    with pytest.raises(ConfigError, match=r"write its table as \[controller\.differentiator\]"):
        Scenario.from_dict(data, base_dir=EXAMPLES)
    data = _data()
    data["controller"]["kind"] = "pid"
    with pytest.raises(ConfigError, match=r"controller\.differentiator"):
        Scenario.from_dict(data, base_dir=EXAMPLES)


def test_compiled_engine_gives_the_same_run():
    data = _data()
    data["run"]["duration_s"] = 0.6
    default = run_scenario(Scenario.from_dict(data, base_dir=EXAMPLES))
    data["run"]["engine"] = "python"
    python = run_scenario(Scenario.from_dict(data, base_dir=EXAMPLES))
    data["run"]["engine"] = "compiled"
    compiled = run_scenario(Scenario.from_dict(data, base_dir=EXAMPLES))
    assert default.meta["engine"] == "compiled"      # "auto": compiled wherever supported
    assert compiled.meta["engine"] == "compiled" and python.meta["engine"] == "python"
    np.testing.assert_array_equal(default.u_cmd, compiled.u_cmd)
    np.testing.assert_allclose(compiled.P_true, python.P_true, atol=1e-9)
    np.testing.assert_allclose(compiled.u_cmd, python.u_cmd, atol=1e-9)
    data["controller"] = {"kind": "pid"}     # every controller has a kernel
    data.pop("differentiator", None)
    compiled = run_scenario(Scenario.from_dict(data, base_dir=EXAMPLES))
    data["run"]["engine"] = "python"
    python = run_scenario(Scenario.from_dict(data, base_dir=EXAMPLES))
    assert compiled.meta["engine"] == "compiled"
    np.testing.assert_array_equal(compiled.u_cmd, python.u_cmd)
    data["run"]["engine"] = "jit"
    with pytest.raises(ConfigError, match="'run.engine' must be one of"):
        Scenario.from_dict(data, base_dir=EXAMPLES)
