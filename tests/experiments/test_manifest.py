import pytest

from softtripod.errors import ConfigError
from softtripod.experiments.manifest import (CONTROLLERS, DEFAULT_MANIFEST, EXPERIMENTS, load_manifest)
from softtripod.experiments.scenario import load_scenario


def test_the_shipped_manifest_and_its_scenarios_load():
    manifest = load_manifest(DEFAULT_MANIFEST)
    assert tuple(manifest.experiments) == EXPERIMENTS
    assert set(manifest.controllers) == set(CONTROLLERS)
    for exp, spec in manifest.experiments.items():
        scenario = load_scenario(manifest.path(spec.scenario))
        assert scenario.plant["kind"] == "fem"
        assert set(spec.controllers) == set(CONTROLLERS)
    assert manifest.identification.method == "homd"
    assert manifest.quick.plant == {"mesh": "coarse"}
    assert manifest.controllers_for("zone1", quick=True) == ["proposed"]
    assert manifest.controllers_for("zone1", quick=False) == list(CONTROLLERS)
    # tuned on its own seeds, scored on others; --quick loads the shipped tuning, which holds
    # every variant, each loadable by a scenario
    assert not set(manifest.tuning.seeds) & set(manifest.evaluation_seeds(False))
    assert len(manifest.evaluation_seeds(False)) >= 4
    from softtripod.tuned import load_tuned

    tuned = load_tuned(manifest.path(manifest.quick.tuned))
    assert set(tuned) == set(CONTROLLERS)
    step = manifest.path(manifest.experiments["step_y"].scenario)
    for name in tuned:
        from softtripod.config import load_toml
        from softtripod.experiments.scenario import Scenario

        data = {**load_toml(step), "controller": {"from": "tuned.toml", "use": name}}
        assert Scenario.from_dict(data, base_dir=step.parent).controller == tuned[name]


def test_zone_targets_point_at_their_motor():
    import numpy as np

    from softtripod.model import zone_direction

    manifest = load_manifest(DEFAULT_MANIFEST)
    for k in (1, 2, 3):
        scenario = load_scenario(manifest.path(manifest.experiments[f"zone{k}"].scenario))
        point = np.asarray(scenario.reference.steps[0].point_mm)
        horizontal = point[[0, 2]] / np.linalg.norm(point[[0, 2]])
        np.testing.assert_allclose(horizontal, zone_direction(k)[[0, 2]], atol=1e-6)


def test_tiny_plan_loads(plan):
    manifest = load_manifest(plan)
    assert manifest.controllers_for("step_y", quick=True) == ["proposed"]
    assert manifest.mode(True).durations_s == {"step_y": 0.8}


@pytest.mark.parametrize("old, new, match", [
    ('excitation = "kit"', 'excitation = "chirp"', "identification.*excitation"),
    ('batch_size = 2\n', 'batch_size = 2\ncolour = 1\n', "unknown key 'tuning.colour'"),
    ('seeds = [1, 2]\n', 'seeds = [1, 11]\n', "seed 11 is both a tuning and an evaluation seed"),
    ('evaluation_seeds = [4]', 'evaluation_seeds = [12]', "seed 12 is both"),
    ('seeds = [11, 12]', 'seeds = [11]', "tuning.*>= 2 distinct seeds"),
    ('budget = 2\n', 'budget = 2\ntuned = "tuned.toml"\n', "not both"),
    ('budget = 2\n', 'tuned = "none.toml"\n', "'quick.tuned': no file 'none.toml'"),
    ('batch_size = 2\n', 'batch_size = 2\nweights = { noise = 1.0 }\n', "unknown cost weight 'weights.noise'"),
    ('durations_s = { step_y = 0.8 }', 'durations_s = { step_z = 0.8 }', "unknown experiment 'step_z'"),
    ('step_y = ["proposed"]', 'step_y = ["lqr"]', "unknown controller 'lqr'"),
    ('scenario = "mass.toml"', 'scenario = "missing.toml"', "experiments.mass.scenario"),
])
def test_bad_manifests_name_the_key(plan, old, new, match):
    text = plan.read_text()
    assert old in text
    plan.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError, match=match):
        load_manifest(plan)


def test_experiment_without_controller_table(tmp_path, plan_writer):
    path = plan_writer(tmp_path, controllers=["proposed", "adrc"])
    with pytest.raises(ConfigError, match=r"uses controller 'adrc', which has no \[controllers.adrc\]"):
        load_manifest(path)


def test_missing_manifest(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_manifest(tmp_path / "none.toml")


def test_per_seed_variations_are_checked_and_set_by_dotted_keys():
    from softtripod.errors import ConfigError, ParameterError
    from softtripod.experiments.manifest import ExperimentSpec
    from softtripod.experiments.reproduce import _set_dotted

    spec = ExperimentSpec("push.toml", ["proposed"], vary={"disturbance.0.start_s": [1.0, 1.02]},
                          targets_mm=[[5.0, 0.0, 0.0]])
    assert spec.vary["disturbance.0.start_s"] == [1.0, 1.02]
    with pytest.raises(ParameterError, match="vary.x"):
        ExperimentSpec("push.toml", ["proposed"], vary={"x": []})
    with pytest.raises(ParameterError, match="targets_mm"):
        ExperimentSpec("push.toml", ["proposed"], targets_mm=[[1.0, 2.0]])
    data = {"disturbance": [{"type": "push", "start_s": 1.0}], "reference": {"steps": [{"time_s": 0.2}]}}
    _set_dotted(data, "disturbance.0.start_s", 1.02, "push")
    _set_dotted(data, "reference.steps.0.time_s", 0.21, "push")
    assert data["disturbance"][0]["start_s"] == 1.02 and data["reference"]["steps"][0]["time_s"] == 0.21
    with pytest.raises(ConfigError, match="no 'disturbance.1.start_s'"):
        _set_dotted(data, "disturbance.1.start_s", 1.0, "push")
    with pytest.raises(ConfigError, match="no 'reference.nope'"):
        _set_dotted(data, "reference.nope", 1.0, "push")
