"""The virtual robot: board degrees back to rad, plant advanced on the wall clock."""

import time

import numpy as np
import pytest

from softtripod.errors import NotResetError
from softtripod.hardware.config import ServoDriverConfig
from softtripod.hardware.emulated_robot import (EMULATED_REST_POSITION_MM, EmulatedRobot,
                                                build_emulated_plant)
from softtripod.hardware.virtual_robot import VirtualRobot
from softtripod.simulation.servo import ServoConfig, ServoModel


def test_commands_move_the_plant_in_real_time():
    plant, dt = build_emulated_plant("nominal", mismatch=False)
    # the board holds whole degrees: a servo model without its own grid holds exactly their angles
    robot = VirtualRobot(plant, ServoModel(ServoConfig(resolution_rad=0.0)), offset_deg=(90, 90, 90),
                         sign=(1, -1, 1), dt_s=dt)
    P0 = robot.reset()
    assert np.allclose(P0, EMULATED_REST_POSITION_MM)
    robot.command([100.0, 80.0, 100.0])       # +10 degrees on every servo (servo 2 is reversed)
    assert np.allclose(robot.command_rad, np.radians(10.0))
    for _ in range(50):                        # sampled as the NatNet emulator does
        time.sleep(0.01)
        markers = robot.markers()
    assert markers.shape == (3, 3)
    assert robot.position[1] > P0[1] + 0.5    # positive angles (arm tips up, model.angles) raise P
    assert np.allclose(robot.applied_rad, np.radians(10.0), atol=np.radians(0.5))
    assert robot.commands_received == 1 and robot.lag_s < 0.05


def test_catch_up_is_capped():
    plant, dt = build_emulated_plant("nominal")
    robot = VirtualRobot(plant, ServoModel(), dt_s=dt, max_catch_up_s=0.01)
    robot.reset()
    time.sleep(0.1)
    robot.markers()
    assert robot.lag_s > 0.05


def test_use_before_reset_and_bad_parameters():
    plant, _ = build_emulated_plant("nominal")
    robot = VirtualRobot(plant, ServoModel())
    with pytest.raises(NotResetError):
        robot.markers()
    with pytest.raises(NotResetError):
        robot.command([90, 90, 90])
    with pytest.raises(ValueError, match="'dt_s' parameter of VirtualRobot"):
        VirtualRobot(plant, ServoModel(), dt_s=0.0).reset()
    with pytest.raises(ValueError, match="'kind' parameter of build_emulated_plant"):
        build_emulated_plant("rigid")


@pytest.mark.network
@pytest.mark.timeout(20)
def test_emulated_robot_endpoints_and_tables():
    plant, dt = build_emulated_plant("nominal")
    with EmulatedRobot(plant, servo=ServoDriverConfig(protocol="megapi"), serial_endpoint=0,
                       command_port=0, data_port=0, dt_s=dt) as emulated:
        ends = emulated.endpoints()
        assert ends["serial"].startswith("socket://127.0.0.1:")
        assert set(ends["natnet"]) == {"address", "command_port", "data_port"}
        assert ends["natnet"]["command_port"] > 0
        tables = emulated.robot_tables()
        assert tables["servo"]["endpoint"] == ends["serial"]
        assert tables["servo"]["protocol"] == "megapi"
        assert tables["mocap"]["data_port"] == ends["natnet"]["data_port"]


class _FailingPlant:
    """A plant that diverges at its third step."""

    def __init__(self):
        self.steps = 0

    def reset(self, u0=None):
        return np.zeros(3)

    def markers(self):
        return np.full((3, 3), float(self.steps))

    def step(self, u, dt):
        self.steps += 1
        if self.steps == 3:
            raise ArithmeticError("diverged")
        return np.zeros(3)


@pytest.mark.timeout(10)
def test_threaded_integration_serves_snapshots_and_reports_a_failing_plant():
    robot = VirtualRobot(_FailingPlant(), ServoModel(), dt_s=0.001)
    robot.reset()
    robot.start()
    deadline = time.monotonic() + 2.0
    while robot.error is None and time.monotonic() < deadline:
        time.sleep(0.01)
    robot.stop()
    assert isinstance(robot.error, ArithmeticError)
    assert np.all(robot.markers() <= 2.0)          # frozen at the last good state
    robot.command([95.0, 90.0, 90.0])               # still accepts commands without blocking


@pytest.mark.network
@pytest.mark.timeout(20)
def test_emulated_robot_multicast_endpoints_reach_a_client():
    from softtripod.config import from_dict
    from softtripod.hardware.natnet import NatNetClient, NatNetClientConfig

    plant, dt = build_emulated_plant("nominal")
    try:
        emulated = EmulatedRobot(plant, command_port=0, data_port=0, dt_s=dt,
                                 multicast_group="239.255.42.99").start()
    except OSError as exc:  # pragma: no cover - depends on the host's loopback multicast
        pytest.skip(f"no multicast on loopback: {exc}")
    try:
        assert emulated.endpoints()["natnet"]["multicast_group"] == "239.255.42.99"
        cfg = from_dict(NatNetClientConfig, emulated.robot_tables()["mocap"], "mocap")
        with NatNetClient(cfg) as client:
            frame = client.read_frame(2.0)
        if frame is None:
            pytest.skip("multicast frames do not reach loopback clients on this host")
        assert np.allclose(frame.P_mm, EMULATED_REST_POSITION_MM, atol=0.5)
    finally:
        emulated.stop()
