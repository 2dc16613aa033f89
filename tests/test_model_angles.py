"""The one servo-angle convention (softtripod.model.angles) through every layer: the mapping
table, the floor, the drivers' bytes, the emulators' decoding and the servo model's grid."""

import math

import numpy as np
import pytest

from softtripod.hardware.config import ServoDriverConfig
from softtripod.hardware.protocols import KitDecoder, KitProtocol, MegaPiProtocol
from softtripod.hardware.servo_driver import (ServoDriver, board_from_rad, rad_from_board,
                                              whole_board_from_rad)
from softtripod.hardware.virtual_robot import VirtualRobot
from softtripod.model.angles import (REST_SERVO_DEG, SOFA_MAX_RAD, SOFA_MIN_RAD, SOFA_REST_RAD,
                                     U_MAX_RAD, U_MIN_RAD, quantize_u, servo_deg_from_u,
                                     sofa_from_u, u_from_servo_deg, u_from_sofa)
from softtripod.simulation.servo import ServoConfig, ServoModel

DEFAULT = ServoDriverConfig()
OFFSET, SIGN = DEFAULT.offset_deg, DEFAULT.sign


def _sofa_kit_byte(angle_in_rad):
    """SOFA's SerialPortController: int(floor(math.degrees(angle))) + 179."""
    return int(math.floor(math.degrees(angle_in_rad))) + 179


@pytest.mark.parametrize("u, sofa, byte", [
    (U_MIN_RAD, -2.0225, 63), (0.0, -1.4965, 93), (U_MAX_RAD, -0.0255, 177)])
def test_the_table_rest_and_limits(u, sofa, byte):
    assert sofa_from_u(u) == pytest.approx(sofa, abs=1e-12)
    assert u_from_sofa(sofa) == pytest.approx(u, abs=1e-12)
    assert servo_deg_from_u(u) == byte == _sofa_kit_byte(sofa)
    # the MegaPi takes the same servo degrees, and the default driver sends them to both boards
    assert whole_board_from_rad(np.full(3, u), OFFSET, SIGN).tolist() == [byte] * 3
    assert KitProtocol().encode(np.full(3, float(byte))) == bytes([255, byte, byte, byte])
    assert MegaPiProtocol().clamp(np.full(3, float(byte))).tolist() == [byte] * 3


def test_the_range_in_degrees_and_the_sofa_constants():
    assert math.degrees(U_MIN_RAD) == pytest.approx(-30.14, abs=0.005)
    assert math.degrees(U_MAX_RAD) == pytest.approx(84.28, abs=0.005)
    assert (SOFA_MIN_RAD, SOFA_REST_RAD, SOFA_MAX_RAD) == (-2.0225, -1.4965, -0.0255)
    assert REST_SERVO_DEG == pytest.approx(93.257, abs=5e-4)
    assert DEFAULT.limits_deg == (math.degrees(U_MIN_RAD), math.degrees(U_MAX_RAD))
    assert ServoConfig().range_rad == (U_MIN_RAD, U_MAX_RAD)


@pytest.mark.parametrize("sofa_deg, byte", [(-85.743, 93), (-86.0, 93), (-86.0001, 92),
                                            (-85.0001, 93), (-85.0, 94)])
def test_the_floor_of_sofas_mapping(sofa_deg, byte):
    u = u_from_sofa(math.radians(sofa_deg))
    assert servo_deg_from_u(u) == byte == _sofa_kit_byte(math.radians(sofa_deg))
    assert whole_board_from_rad(np.full(3, u), OFFSET, SIGN).tolist() == [byte] * 3
    # the servo model holds that byte's angle, the lower end of the commands mapping to it
    servo = ServoModel()
    servo.reset()
    np.testing.assert_array_equal(servo.quantise(np.full(3, u)), np.full(3, u_from_servo_deg(byte)))


def test_round_trips_over_every_kit_byte():
    boards = np.arange(60, 181, dtype=float)
    u = u_from_servo_deg(boards)
    np.testing.assert_array_equal(servo_deg_from_u(u), boards)
    np.testing.assert_array_equal(quantize_u(u), u)                      # grid points hold
    triples = np.column_stack([boards] * 3)
    np.testing.assert_array_equal(rad_from_board(triples, OFFSET, SIGN), np.column_stack([u] * 3))
    np.testing.assert_array_equal(whole_board_from_rad(np.column_stack([u] * 3), OFFSET, SIGN),
                                  triples)
    # the unrounded map is SOFA's degrees + 179 too
    np.testing.assert_allclose(board_from_rad(u, OFFSET[0], 1), np.degrees(sofa_from_u(u)) + 179,
                               atol=1e-9)
    assert u_from_servo_deg(93.0) == pytest.approx(math.radians(93 - REST_SERVO_DEG), abs=1e-15)


def test_driver_sends_rest_as_255_93_93_93_and_floors_commands():
    drv = ServoDriver(ServoDriverConfig(protocol="kit", endpoint="loop://", max_step_deg=180))
    drv._drain_replies = lambda: None       # keep loop://'s echo of every frame for inspection
    held = drv.open()                       # the safe pose: the rest pose u = 0
    port = drv._port
    port.timeout = 0
    assert port.read(100) == bytes([255, 93, 93, 93])
    np.testing.assert_array_equal(held, np.full(3, u_from_servo_deg(93)))
    # 0.7 deg above rest is 93.96: floor 93; below the lower limit: 63; above the upper: 177
    drv.send(np.radians([0.7, -45.0, 100.0]))
    assert port.read(100) == bytes([255, 93, 63, 177])
    drv.close()


def test_emulator_decodes_bytes_to_the_angle_the_servo_holds():
    received = []
    dec = KitDecoder(KitProtocol())
    for triple in dec.feed(bytes([255, 93, 63, 177])):
        received.append(triple)
    assert received[-1].tolist() == [93, 63, 177]

    class _Plant:
        def reset(self, u0=None):
            return np.zeros(3)

        def step(self, u, dt):
            return np.zeros(3)

        def markers(self):
            return np.zeros((3, 3))

    robot = VirtualRobot(_Plant(), ServoModel(ServoConfig(resolution_rad=0.0)))   # default mapping
    robot.reset()
    robot.command(received[-1])
    np.testing.assert_array_equal(robot.command_rad, u_from_servo_deg([93, 63, 177]))
    assert robot.command_rad[0] == pytest.approx(math.radians(93 - REST_SERVO_DEG), abs=1e-15)


def test_servo_model_holds_quantize_u(rng):
    servo = ServoModel(ServoConfig(time_constant_s=0.0, dead_band_rad=0.0, rate_max_rad_s=1e6))
    servo.reset()
    for u in rng.uniform(U_MIN_RAD, U_MAX_RAD, size=(200, 3)):
        np.testing.assert_array_equal(servo.step(u, 1.0), quantize_u(u))


def test_sign_minus_one_floors_board_degrees_so_rounds_u_up():
    off, sgn = (120.0, 120.0, 120.0), (-1, -1, -1)
    u = np.radians([20.4, 20.0, -5.6])
    board = whole_board_from_rad(u, off, sgn)
    assert board.tolist() == [99, 100, 125]                   # 99.6 -> 99, 100, 125.6 -> 125
    np.testing.assert_allclose(np.degrees(rad_from_board(board, off, sgn)), [21, 20, -5])
