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
    ('max_evaluations = 4\n\n[quick]', 'max_evaluations = 4\ncolour = 1\n\n[quick]', "unknown key 'pid_tuning.colour'"),
    ('durations_s = { step_y = 0.8 }', 'durations_s = { step_z = 0.8 }', "unknown experiment 'step_z'"),
    ('step_y = ["proposed"]', 'step_y = ["lqr"]', "unknown controller 'lqr'"),
    ('scenario = "mass.toml"', 'scenario = "missing.toml"', "experiments.mass.scenario"),
    ('[controllers.pid]\nkind = "pid"', '[controllers.pid]\nkind = "adrc"', "must have kind"),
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
