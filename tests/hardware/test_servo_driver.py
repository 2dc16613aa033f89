"""The servo driver against the servo-board emulator (pty and loopback socket) and pyserial's loop://."""

import time

import numpy as np
import pytest

from softtripod.config import from_dict
from softtripod.errors import ConfigError, NonFiniteError, NotResetError, ShapeError
from softtripod.hardware.config import ServoDriverConfig
from softtripod.hardware.servo_driver import (
    DriverState, SerialLinkError, ServoDriver, board_from_rad, rad_from_board)
from softtripod.hardware.servo_emulator import ServoBoardEmulator
from softtripod.model.angles import REST_SERVO_DEG

pytestmark = [pytest.mark.network, pytest.mark.timeout(30)]


def _wait(predicate, timeout=2.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


@pytest.fixture(params=[("kit", "pty"), ("kit", 0), ("megapi", "pty"), ("megapi", 0)],
                ids=["kit-pty", "kit-socket", "megapi-pty", "megapi-socket"])
def board(request):
    protocol, endpoint = request.param
    received = []
    emulator = ServoBoardEmulator(ServoDriverConfig(protocol=protocol).board_protocol(), endpoint,
                                  received.append).start()
    yield protocol, emulator, received
    emulator.stop()


def _driver(protocol, endpoint, **kw):
    return ServoDriver(ServoDriverConfig(protocol=protocol, endpoint=endpoint, **kw))


def test_mapping_round_trip():
    u = np.radians([-30.0, 0.0, 45.0])
    board = board_from_rad(u, (90, 80, 100), (1, -1, 1))
    assert np.allclose(board, [60, 80, 145])
    assert np.allclose(rad_from_board(board, (90, 80, 100), (1, -1, 1)), u)


def test_open_goes_to_safe_pose_and_close_returns_there(board):
    protocol, emulator, received = board
    drv = _driver(protocol, emulator.endpoint, safe_pose_deg=(10.0, 0.0, 0.0), max_step_deg=90)
    # default mapping, SOFA's: board = floor(u_deg + 93.257) (the rest pose at 93); the driver
    # reports the angles the servos hold there (10 deg -> 103 -> 9.743 deg)
    assert np.allclose(np.degrees(drv.open()) + REST_SERVO_DEG, [103, 93, 93])
    assert drv.state is DriverState.OPEN
    assert _wait(lambda: received and received[-1].tolist() == [103, 93, 93])
    drv.send(np.radians([40.0, 50.0, -40.0]))      # -40: below the -30.14 deg limit: board 63
    assert _wait(lambda: received and received[-1].tolist() == [133, 143, 63])
    drv.close()
    assert drv.state is DriverState.CLOSED
    assert _wait(lambda: received and received[-1].tolist() == [103, 93, 93])
    drv.close()  # idempotent


def test_limits_floor_and_rate_are_applied_in_whole_degrees(board):
    protocol, emulator, received = board
    drv = _driver(protocol, emulator.endpoint, limits_deg=(-2.5, 45.5), max_step_deg=10.7,
                  safe_pose_deg=(20.0, 20.0, 20.0), offset_deg=(100.0, 100.0, 100.0),
                  watchdog_s=5.0)
    with drv:
        sent = [np.degrees(drv.send(np.radians([100.0, -100.0, 3.4]))) for _ in range(6)]
        assert np.allclose(sent[0], [30, 10, 10])       # rate limit: floor(10.7) = 10 degrees
        assert np.allclose(sent[1], [40, 0, 3])         # 3.4 -> floor: whole degree 3
        # the limits go through the same floor as the commands (SOFA's mapping): 45.5 -> 45,
        # and -2.5 -> -3, the lower limit's board degree (97.5 -> 97)
        assert np.allclose(sent[2], [45, -3, 3])
        assert np.allclose(sent[-1], [45, -3, 3])
        assert drv.commands_limited == 6
        assert _wait(lambda: received and received[-1].tolist() == [145, 97, 103])
        assert np.allclose(drv.last_board_deg, [145, 97, 103])


def test_sign_and_offset_mapping_reaches_the_board():
    received = []
    cfg0 = ServoDriverConfig(protocol="kit")
    with ServoBoardEmulator(cfg0.board_protocol(), "pty", received.append) as emulator:
        drv = ServoDriver(ServoDriverConfig(protocol="kit", endpoint=emulator.endpoint,
                                            offset_deg=(150.0, 90.0, 100.0), sign=(-1, 1, 1),
                                            limits_deg=(-30.0, 80.0), max_step_deg=180))
        with drv:
            u = drv.send(np.radians([20.0, 20.0, 20.0]))
            assert np.allclose(np.degrees(u), [20, 20, 20])
            assert _wait(lambda: received and received[-1].tolist() == [130, 110, 120])
            # the floor acts on board degrees: with sign -1 it rounds u up (129.6 -> 129 = 21 deg)
            u = drv.send(np.radians([20.4, 20.4, 20.4]))
            assert np.allclose(np.degrees(u), [21, 20, 20])
            assert _wait(lambda: received and received[-1].tolist() == [129, 110, 120])


def test_bad_commands_raise_and_keep_the_last_command(board):
    protocol, emulator, _ = board
    with _driver(protocol, emulator.endpoint, max_step_deg=90) as drv:
        good = drv.send(np.radians([5.0, 5.0, 5.0]))
        sent = drv.commands_sent
        with pytest.raises(NonFiniteError, match="u_rad"):
            drv.send([0.0, np.nan, 0.0])
        with pytest.raises(ShapeError, match="u_rad"):
            drv.send([0.0, 0.0])
        assert drv.commands_sent == sent
        assert np.allclose(drv.last_command_rad, good)


def test_send_before_open_raises():
    drv = ServoDriver(ServoDriverConfig(endpoint="loop://"))
    with pytest.raises(NotResetError, match="before open"):
        drv.send([0, 0, 0])


def test_watchdog_holds_and_reports_a_stall_then_recovers(board):
    protocol, emulator, received = board
    stalls = []
    drv = ServoDriver(ServoDriverConfig(protocol=protocol, endpoint=emulator.endpoint,
                                        watchdog_s=0.08), on_stall=stalls.append)
    with drv:
        drv.send(np.radians([6.0, 0.0, 0.0]))
        n = emulator.frames_received
        assert _wait(lambda: drv.stalled, timeout=2.0)
        assert stalls and stalls[0] >= 0.08
        assert drv.watchdog_trips == 1
        assert _wait(lambda: emulator.frames_received > n)
        assert received[-1].tolist() == [99, 93, 93]  # holding the last command (6 deg: 99.257)
        drv.send(np.radians([6.0, 0.0, 0.0]))
        assert not drv.stalled


def test_megapi_acks_are_counted():
    received = []
    cfg0 = ServoDriverConfig(protocol="megapi")
    with ServoBoardEmulator(cfg0.board_protocol(), 0, received.append) as emulator:
        with ServoDriver(ServoDriverConfig(protocol="megapi", endpoint=emulator.endpoint)) as drv:
            for _ in range(5):
                drv.send([0.0, 0.0, 0.0])
                time.sleep(0.01)
            assert _wait(lambda: (drv.hold() is not None) and drv.acks_received >= 15)


def test_loop_url_echo_is_exact():
    """pyserial's loop:// echoes what is written: the frames are byte-exact on the wire."""
    drv = ServoDriver(ServoDriverConfig(protocol="kit", endpoint="loop://", max_step_deg=90))
    drv.open()
    port = drv._port
    assert port.read(100) == b""  # the driver drained the echo of the safe-pose frame
    port.timeout = 0
    drv._drain_replies = lambda: None  # keep the echo for inspection
    # board floor(u + 93.257): 12 -> 105, -40 below the limit -> 63, 20.4 -> 113.66 -> 113
    drv.send(np.radians([12.0, -40.0, 20.4]))
    assert port.read(100) == bytes([255, 105, 63, 113])
    drv.close()


def test_unopenable_endpoint():
    with pytest.raises(SerialLinkError, match="cannot open servo endpoint"):
        ServoDriver(ServoDriverConfig(endpoint="/dev/does-not-exist-softtripod")).open()
    with pytest.raises(SerialLinkError, match="endpoint"):
        ServoDriver(ServoDriverConfig(endpoint="")).open()


@pytest.mark.parametrize("table, key", [
    ({"protocol": "usb"}, "servo.protocol"),
    ({"sign": [1, 2, 1]}, "'sign'"),
    ({"limits_deg": [10.0, -10.0]}, "'limits_deg'"),
    ({"limits_deg": [-100.0, 10.0]}, "board's range"),
    ({"safe_pose_deg": [0.0, 0.0, 95.0]}, "'safe_pose_deg'"),
    ({"max_step_deg": 0.5}, "'max_step_deg'"),
    ({"watchdog_s": 0.0}, "'watchdog_s'"),
    ({"slots": [[1, 1], [1, 1], [2, 1]]}, "'slots'"),
    ({"offset_deg": [90.0, 90.0]}, "servo.offset_deg"),
    ({"bogus": 1}, "servo.bogus"),
])
def test_config_errors_name_the_key(table, key):
    with pytest.raises(ConfigError, match=key):
        from_dict(ServoDriverConfig, table, "servo")


def test_emulator_rejects_bad_endpoint():
    with pytest.raises(ValueError, match="'endpoint' parameter of ServoBoardEmulator"):
        ServoBoardEmulator(ServoDriverConfig().board_protocol(), "tcp").start()
    emulator = ServoBoardEmulator(ServoDriverConfig().board_protocol(), "pty")
    with pytest.raises(RuntimeError, match="after start"):
        emulator.endpoint


@pytest.mark.parametrize("endpoint", ["pty", 0])
def test_an_unplugged_board_is_a_clear_error_and_close_still_works(endpoint):
    emulator = ServoBoardEmulator(ServoDriverConfig().board_protocol(), endpoint, None).start()
    drv = ServoDriver(ServoDriverConfig(endpoint=emulator.endpoint, watchdog_s=5.0))
    drv.open()
    emulator.stop()
    with pytest.raises(SerialLinkError, match="write failed"):
        for _ in range(50):  # a socket may accept a write or two before it reports the reset
            drv.send([0.0, 0.0, 0.0])
            time.sleep(0.01)
    drv.close()
    assert drv.state is DriverState.CLOSED
