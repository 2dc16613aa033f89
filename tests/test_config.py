"""Strict configuration loading: every error names its dotted key; writing round-trips."""

import dataclasses
import tomllib
from typing import Literal

import pytest

from softtripod.config import dumps_toml, from_dict, load_config, load_toml, save_toml, to_dict
from softtripod.errors import ConfigError


@dataclasses.dataclass
class Gains:
    settling_time_s: float = 0.4
    damping: float = 1.0

    def __post_init__(self):
        if self.settling_time_s <= 0:
            raise ValueError(f"settling_time_s must be > 0; got {self.settling_time_s}")


@dataclasses.dataclass
class Ctrl:
    kind: Literal["proposed", "pid"]
    rate_hz: float = 120.0
    gains: Gains = dataclasses.field(default_factory=Gains)
    limits_rad: tuple[float, float] = (-0.5, 1.5)
    points: list[tuple[float, float, float]] = dataclasses.field(default_factory=list)
    label: str | None = None
    n: int = 3
    enabled: bool = True


def test_builds_nested_dataclasses_and_converts_ints_to_floats():
    c = from_dict(Ctrl, {"kind": "pid", "rate_hz": 500, "gains": {"damping": 0.7},
                         "points": [[0, 1, 2]], "limits_rad": [-1, 1]})
    assert c.rate_hz == 500.0 and isinstance(c.rate_hz, float)
    assert c.gains == Gains(0.4, 0.7)
    assert c.points == [(0.0, 1.0, 2.0)]
    assert c.limits_rad == (-1.0, 1.0)


@pytest.mark.parametrize("data, key", [
    ({"kind": "pid", "rate": 1.0}, "rate"),
    ({"kind": "pid", "gains": {"dampin": 1.0}}, "gains.dampin"),
    ({"kind": "pid", "gains": {"damping": "high"}}, "gains.damping"),
    ({"kind": "lqr"}, "kind"),
    ({}, "kind"),
    ({"kind": "pid", "limits_rad": [1.0]}, "limits_rad"),
    ({"kind": "pid", "points": [[0, 1, "x"]]}, r"points\[0\]\[2\]"),
    ({"kind": "pid", "n": 2.5}, "n"),
    ({"kind": "pid", "enabled": 1}, "enabled"),
    ({"kind": "pid", "rate_hz": True}, "rate_hz"),
    ({"kind": "pid", "rate_hz": float("nan")}, "rate_hz"),
    ({"kind": "pid", "gains": {"settling_time_s": -1.0}}, "gains"),
])
def test_errors_name_the_key(data, key):
    with pytest.raises(ConfigError, match=key):
        from_dict(Ctrl, data)


def test_errors_carry_the_table_prefix():
    with pytest.raises(ConfigError, match=r"controller\.gains\.dampin"):
        from_dict(Ctrl, {"kind": "pid", "gains": {"dampin": 1}}, "controller")


def test_toml_round_trip(tmp_path):
    c = from_dict(Ctrl, {"kind": "proposed", "points": [[1.5, 2, 3]], "label": "a \"q\""})
    path = tmp_path / "c.toml"
    save_toml({"controller": to_dict(c)}, path)
    back = from_dict(Ctrl, load_toml(path)["controller"], "controller")
    assert back == c
    assert [p.name for p in tmp_path.iterdir()] == ["c.toml"]     # no temporary file left


def test_broken_toml_names_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller\nkind = 'pid'\n")
    with pytest.raises(ConfigError, match="bad.toml"):
        load_toml(bad)
    with pytest.raises(ConfigError, match="no such file"):
        load_toml(tmp_path / "missing.toml")


def test_non_finite_values_are_not_written():
    with pytest.raises(ConfigError, match="x"):
        dumps_toml({"x": float("inf")})


def test_tables_inside_arrays_round_trip_as_inline_tables():
    data = {"reference": {"kind": "step",
                          "steps": [{"time_s": 0.3, "point_mm": [0.0, 29.7, 0.0]},
                                    {"time_s": 1.0, "point_mm": [1.0, 30.0, -2.5]}]}}
    assert tomllib.loads(dumps_toml(data)) == data
    with pytest.raises(ConfigError, match=r"reference\.steps\[0\]\.time_s"):
        dumps_toml({"reference": {"steps": [{"time_s": float("nan")}]}})


def test_load_config_builds_a_dataclass_and_names_the_file(tmp_path):
    path = tmp_path / "ctrl.toml"
    path.write_text('kind = "pid"\n[gains]\nsettling_time_s = 0.8\n')
    assert load_config(path, Ctrl) == Ctrl(kind="pid", gains=Gains(settling_time_s=0.8))
    path.write_text('kind = "pid"\n[gains]\nsettling_time_s = -1.0\n')
    with pytest.raises(ConfigError, match=r"ctrl\.toml: invalid 'gains'.*settling_time_s"):
        load_config(path, Ctrl)
    with pytest.raises(ConfigError, match=r"absent\.toml: cannot read: no such file"):
        load_config(tmp_path / "absent.toml", Ctrl)


def test_load_config_reads_one_table_or_calls_a_builder(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text('[gains]\ndamping = 0.7\n[other]\nx = 1\n')
    assert load_config(path, Gains, table="gains") == Gains(damping=0.7)
    assert load_config(path, Gains, table="absent") == Gains()
    with pytest.raises(ConfigError, match=r"robot\.toml: unknown key 'gains\.gain'"):
        path.write_text('[gains]\ngain = 0.7\n')
        load_config(path, Gains, table="gains")

    def build(data):
        if "other" not in data:
            raise ConfigError("'other' is missing")
        return data["other"]

    path.write_text('[other]\nx = 1\n')
    assert load_config(path, build) == {"x": 1}
    path.write_text('[gains]\n')
    with pytest.raises(ConfigError, match=r"^.*robot\.toml: 'other' is missing$"):
        load_config(path, build)
