"""Robot configuration files: strict loading, the example files, relative model paths."""

import math

import pytest

from softtripod import scenarios
from softtripod.config import from_dict
from softtripod.errors import ConfigError
from softtripod.hardware.config import LoopConfig, ReferenceConfig, RobotConfig, load_robot_config
from softtripod.model.angles import REST_SERVO_DEG, U_MAX_RAD, U_MIN_RAD

SCENARIOS = scenarios.ROOT / "robot"


@pytest.mark.parametrize("name", ["kit.toml", "megapi.toml"])
def test_example_files_load_and_build(name):
    from softtripod.control.factory import build_controller
    from softtripod.hardware.natnet import NatNetClientConfig
    from softtripod.hardware.robot_loop import _load_model
    from softtripod.simulation.servo import ServoConfig

    cfg = load_robot_config(SCENARIOS / name)
    assert cfg.servo.protocol == name.split(".")[0]
    # both boards on SOFA's mapping and limits (model.angles), the rest pose as the safe pose
    assert cfg.servo.offset_deg == (REST_SERVO_DEG,) * 3 and cfg.servo.sign == (1, 1, 1)
    assert cfg.servo.limits_deg == (math.degrees(U_MIN_RAD), math.degrees(U_MAX_RAD))
    assert cfg.servo.safe_pose_deg == (0.0, 0.0, 0.0)
    ctrl = build_controller(dict(cfg.controller), _load_model(cfg.model), cfg.loop.rate_hz)
    assert (ctrl.u_min, ctrl.u_max) == (U_MIN_RAD, U_MAX_RAD)
    # the set-points lie within a few mm of the rest point P0 ~ (0, 32.7, 0) mm
    assert cfg.reference.kind == "step" and cfg.reference.steps
    for point in (step.point_mm for step in cfg.reference.steps):
        assert abs(point[1] - 32.7) < 5.0 and abs(point[0]) < 2.0 and abs(point[2]) < 2.0
    from_dict(NatNetClientConfig, dict(cfg.mocap), "mocap")
    from_dict(ServoConfig, dict(cfg.servo_model), "servo_model")


def test_relative_model_path_is_relative_to_the_file(tmp_path):
    (tmp_path / "robot.toml").write_text('model = "m.toml"\n[controller]\nkind = "pid"\n')
    assert load_robot_config(tmp_path / "robot.toml").model == str(tmp_path / "m.toml")


@pytest.mark.parametrize("text, key", [
    ('[controller]\nkind = "pid"\n[loop]\nrate_hz = -1.0\n', "rate_hz"),
    ('[controller]\nkind = "pid"\n[loop]\npacing = "free"\n', "loop.pacing"),
    ('[controller]\nkind = "pid"\n[servo]\nbaud = 9600\n', "servo.baud"),
    ('[controller]\nkind = "pid"\n[reference]\nkind = "step"\n', "'steps'"),
    ('[controller]\nkind = "pid"\n[reference]\nkind = "step"\nsteps = [{ time_s = 2.0, point_mm = [0, 0, 0] }, '
     '{ time_s = 1.0, point_mm = [0, 0, 0] }]\n', "increasing"),
    # the robot files' former form: kind = "steps" with [t, x, y, z] rows
    ('[controller]\nkind = "pid"\n[reference]\nkind = "steps"\n', r"'reference\.kind' must be one of"),
    ('[controller]\nkind = "pid"\n[reference]\nkind = "step"\nsteps = [[1.0, 0, 33, 0]]\n',
     r"steps\[0\]' must be a table"),
    ('[controller]\nrate = 1\n', "'kind'"),
    ('model = "paper"\n', "controller"),
    ('[controller]\nkind = "pid"\n[loop]\nduration_s = 0.0\n', "duration_s"),
    ('[controller\n', "invalid TOML"),
])
def test_bad_files_name_the_key(tmp_path, text, key):
    path = tmp_path / "robot.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=key):
        load_robot_config(path)


def test_missing_file():
    with pytest.raises(ConfigError, match="no such file"):
        load_robot_config("/nonexistent/robot.toml")


def test_defaults():
    cfg = from_dict(RobotConfig, {"controller": {"kind": "pid"}})
    assert cfg.loop == LoopConfig() and cfg.reference == ReferenceConfig()
    # SOFA's kit mapping (board = floor(REST_SERVO_DEG + u_deg): rest 93), its real-robot limits,
    # and the rest pose as the safe pose (model.angles)
    assert cfg.servo.offset_deg == (REST_SERVO_DEG,) * 3 and cfg.servo.sign == (1, 1, 1)
    assert cfg.servo.limits_deg == (math.degrees(U_MIN_RAD), math.degrees(U_MAX_RAD))
    assert cfg.servo.limits_deg == pytest.approx((-30.14, 84.28), abs=0.005)
    assert cfg.servo.safe_pose_deg == (0.0, 0.0, 0.0)
