"""Calibration on the emulated robot: the fitted transform recovers the emulator's capture frame."""

import math
import time

import numpy as np
import pytest

from softtripod.config import from_dict
from softtripod.errors import ConfigError
from softtripod.hardware.calibration import calibrate_robot, transform_toml
from softtripod.hardware.config import RobotConfig
from softtripod.hardware.emulated_robot import EmulatedRobot, build_emulated_plant
from softtripod.model.angles import quantize_u

POSES_DEG = [[0.0, 0.0, 0.0], [60.0, 0.0, 0.0], [0.0, 60.0, 0.0], [0.0, 0.0, 60.0]]


@pytest.mark.network
@pytest.mark.slow
@pytest.mark.timeout(60)
def test_calibration_recovers_the_capture_transform():
    from softtripod.hardware.natnet import CaptureTransform

    a = math.radians(30.0)
    rot = [[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]]
    truth = CaptureTransform(rotation=rot, translation=(100.0, -50.0, 20.0))
    model_plant, _ = build_emulated_plant("nominal", mismatch=False)
    # where P rests with the angles the servos hold at each pose (the driver's whole board degrees)
    points = [model_plant.equilibrium(quantize_u(np.radians(u))).tolist() for u in POSES_DEG]
    plant, dt = build_emulated_plant("nominal", mismatch=False)
    with EmulatedRobot(plant, command_port=0, data_port=0, dt_s=dt, transform=truth) as emulated:
        tables = emulated.robot_tables()
        cfg = from_dict(RobotConfig, {"controller": {"kind": "pid"}, **tables, "calibration": {
            "poses_deg": POSES_DEG, "points_mm": points, "settle_s": 1.0, "samples": 20}})
        result = calibrate_robot(cfg)
        deadline = time.monotonic() + 1.0
        while emulated.board.last_deg.tolist() != [93.0, 93.0, 93.0] and time.monotonic() < deadline:
            time.sleep(0.01)
        board_end = emulated.board.last_deg.tolist()
    assert result.rms_mm < 0.1
    assert np.allclose(result.transform.rotation_matrix, truth.rotation_matrix, atol=0.01)
    assert np.allclose(result.transform.translation_mm, truth.translation_mm, atol=0.5)
    assert board_end == [93.0, 93.0, 93.0]          # back at the safe (rest) pose afterwards
    text = transform_toml(result)
    assert text.startswith("# capture -> robot transform: rms residual")
    assert "[mocap.transform]" in text and "rotation = [[" in text


def test_calibration_needs_its_table():
    cfg = from_dict(RobotConfig, {"controller": {"kind": "pid"}})
    with pytest.raises(ConfigError, match="calibration"):
        calibrate_robot(cfg)


@pytest.mark.parametrize("table, key", [
    ({"poses_deg": [[0, 0, 0]] * 2, "points_mm": [[0, 0, 0]] * 2}, ">= 3"),
    ({"poses_deg": [[0, 0, 0]] * 3, "points_mm": [[0, 0, 0]] * 4}, "same number"),
    ({"poses_deg": [[0, 0, 0]] * 3, "points_mm": [[0, 0, 0]] * 3, "samples": 0}, "'samples'"),
])
def test_bad_calibration_tables(table, key):
    with pytest.raises(ConfigError, match=key):
        from_dict(RobotConfig, {"controller": {"kind": "pid"}, "calibration": table})
