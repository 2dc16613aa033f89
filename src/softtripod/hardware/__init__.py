"""Hardware layer: servo-board protocols and driver, emulators, and the real-time robot loop.

- :mod:`.protocols`: the kit's and the MegaPi's servo frames (pure, byte-exact).
- :mod:`.servo_driver`: :class:`ServoDriver`, limits, rate, watchdog, safe pose.
- :mod:`.servo_emulator`: :class:`ServoBoardEmulator` on a pty or a loopback socket.
- :mod:`.virtual_robot`, :mod:`.emulated_robot`: a simulated robot behind both emulators.
- :mod:`.robot_loop`: :class:`RobotLoop`, :func:`run_robot` (``softtripod robot``).
- :mod:`.calibration`: :func:`calibrate_robot` (``softtripod robot --calibrate``).
- :mod:`.natnet`: the OptiTrack NatNet client and server emulator (imported on demand).
"""

from .calibration import calibrate_robot, transform_toml
from ..simulation.reference_config import ReferenceConfig
from .config import CalibrationConfig, LoopConfig, RobotConfig, ServoDriverConfig, load_robot_config
from .emulated_robot import EMULATED_REST_POSITION_MM, EmulatedRobot, build_emulated_plant
from .protocols import (KIT_BAUDRATE, KIT_MAX_DEG, KIT_MIN_DEG, KIT_START_BYTE, MEGAPI_ACK,
                        MEGAPI_ACTION_RUN, MEGAPI_BAUDRATE, MEGAPI_DEFAULT_SLOTS,
                        MEGAPI_DEVICE_SERVO, MEGAPI_HEADER, MEGAPI_RUN_LENGTH, KitDecoder,
                        KitProtocol, MegaPiDecoder, MegaPiProtocol, REST_BOARD_DEG, floor_deg)
from .replica import ServoReplica
from .robot_log import LOG_COLUMNS, RobotLog, read_robot_log
from .robot_loop import LoopSummary, RobotLoop, check_link_budget, run_robot, timing_figures
from .servo_driver import (DriverState, SerialLinkError, ServoDriver, board_from_rad, rad_from_board,
                           whole_board_from_rad)
from .servo_emulator import ServoBoardEmulator
from .virtual_robot import VirtualRobot

__all__ = [
    "ServoDriverConfig", "LoopConfig", "ReferenceConfig", "CalibrationConfig", "RobotConfig",
    "load_robot_config", "calibrate_robot", "transform_toml",
    "KitProtocol", "KitDecoder", "MegaPiProtocol", "MegaPiDecoder", "floor_deg",
    "KIT_START_BYTE", "KIT_MIN_DEG", "KIT_MAX_DEG", "KIT_BAUDRATE", "MEGAPI_HEADER",
    "MEGAPI_ACTION_RUN", "MEGAPI_DEVICE_SERVO", "MEGAPI_RUN_LENGTH", "MEGAPI_ACK",
    "MEGAPI_BAUDRATE", "MEGAPI_DEFAULT_SLOTS", "REST_BOARD_DEG",
    "ServoDriver", "DriverState", "SerialLinkError", "board_from_rad", "rad_from_board",
    "whole_board_from_rad",
    "ServoBoardEmulator", "VirtualRobot", "EmulatedRobot", "build_emulated_plant",
    "EMULATED_REST_POSITION_MM", "ServoReplica", "RobotLog", "read_robot_log", "LOG_COLUMNS",
    "RobotLoop", "LoopSummary", "run_robot", "timing_figures",
    "check_link_budget",
]
