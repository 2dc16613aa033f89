"""The shipped scenario, manifest and robot files: package data, found by name from any folder."""

import pytest

import softtripod
from softtripod import scenarios
from softtripod.cli.main import main
from softtripod.errors import ConfigError
from softtripod.experiments.manifest import DEFAULT_MANIFEST, load_manifest
from softtripod.experiments.scenario import load_scenario
from softtripod.hardware.config import load_robot_config


def test_the_files_live_inside_the_package():
    assert scenarios.ROOT.is_dir()
    assert str(scenarios.ROOT).startswith(str(softtripod.__path__[0]))
    assert DEFAULT_MANIFEST == scenarios.path("paper/reproduce.toml")


def test_names_lists_every_folder():
    names = scenarios.names()
    assert {"paper/reproduce.toml", "paper/step_y.toml", "examples/step_y.toml",
            "robot/kit.toml", "robot/megapi.toml"} <= set(names)
    assert names == sorted(names)


def test_every_shipped_file_loads():
    load_manifest()
    for name in scenarios.names():
        if name.startswith("robot/"):
            load_robot_config(scenarios.path(name))
        elif name.startswith("examples/"):
            load_scenario(scenarios.path(name))


def test_path_takes_the_name_with_or_without_suffix_and_refuses_others():
    assert scenarios.path("examples/step_y") == scenarios.path("examples/step_y.toml")
    with pytest.raises(ConfigError, match="no shipped scenario 'examples/nope'.*examples/step_y.toml"):
        scenarios.path("examples/nope")


def test_resolve_prefers_a_file_of_that_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert scenarios.resolve("examples/step_y.toml") == scenarios.path("examples/step_y.toml")
    (tmp_path / "examples").mkdir()
    (tmp_path / "examples" / "step_y.toml").write_text("# mine\n")
    assert scenarios.resolve("examples/step_y.toml").resolve() == \
        (tmp_path / "examples" / "step_y.toml").resolve()
    assert str(scenarios.resolve("absent.toml")) == "absent.toml"   # the reader reports it


def test_simulate_takes_a_shipped_name_from_an_empty_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "examples/step_y.toml", "--out", "run", "--duration", "0.3",
                 "--no-plots"]) == 0
    assert (tmp_path / "run" / "log.csv").is_file()
    assert main(["simulate", "examples/absent.toml", "--out", "run2"]) == 1
    assert "examples/absent.toml" in capsys.readouterr().err
