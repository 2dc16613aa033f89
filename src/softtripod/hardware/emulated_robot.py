"""A whole virtual robot on one machine: servo-board emulator + simulated plant + NatNet emulator.

:class:`EmulatedRobot` wires a :class:`~softtripod.hardware.servo_emulator.ServoBoardEmulator`
(kit or MegaPi protocol, on a pty or a loopback socket) into a
:class:`~softtripod.hardware.virtual_robot.VirtualRobot` (servo model + plant), whose markers a
:class:`~softtripod.hardware.natnet.NatNetServerEmulator` streams (marker set ``tripod`` and rigid
body 1 at their centroid, in metres, Motive's y-up frame). ``softtripod emulate`` runs one; tests
and the loop benchmark use it as the robot. :func:`build_emulated_plant` makes the plants the
command line offers.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import ParameterError, ParameterTypeError
from .config import ServoDriverConfig
from .servo_driver import whole_board_from_rad
from .servo_emulator import ServoBoardEmulator
from .virtual_robot import VirtualRobot

__all__ = ["EmulatedRobot", "build_emulated_plant", "EMULATED_REST_POSITION_MM"]

#: Rest position of the emulated nominal plant at the kit's rest pose u = 0
#: (:mod:`softtripod.model.angles`), mm: about where the FEM tripod holds P there.
EMULATED_REST_POSITION_MM = (0.0, 32.7, 0.0)


def build_emulated_plant(kind: str = "nominal", mismatch: bool = True, table: dict | None = None):
    """A plant for the emulator.

    Parameters
    ----------
    kind : {"nominal", "fem", "reduced"}
        "nominal": :func:`softtripod.simulation.nominal_plant.synthetic_model` (a damped 3 Hz
        tripod-like model) resting at :data:`EMULATED_REST_POSITION_MM`; "fem": the FEM tripod
        (coarse mesh), slower than real time on a small machine; "reduced": its reduced-order
        model (:mod:`softtripod.simulation.reduced_plant`, built and cached on first use).
    mismatch : bool
        Nominal only: make the plant depart from the synthetic model (damping x1.2, input gains
        x(0.9, 1.1, 1.0)), as a real robot departs from its nominal model.
    table : dict or None
        "fem" and "reduced": keys of the plant's [plant] table (a synthetic kit's parameters).

    Returns
    -------
    (plant, dt_s)
        The plant and the integration step the virtual robot should use, s.
    """
    if kind == "nominal":
        from ..simulation.nominal_plant import NominalPlant, synthetic_model
        from ..simulation.uncertainty import UncertaintyConfig

        extra = dict(damping_scale=1.2, input_scale=(0.9, 1.1, 1.0)) if mismatch else {}
        unc = UncertaintyConfig(rest_position_mm=EMULATED_REST_POSITION_MM, **extra)
        return NominalPlant(synthetic_model(), uncertainty=unc), 0.001
    if kind == "fem":
        from ..simulation.fem_plant import build_fem_plant

        plant = build_fem_plant(dict(table or {}), ())
        return plant, plant.config.internal_dt_s if plant.config is not None else 0.005
    if kind == "reduced":
        from ..simulation.reduced_plant import build_reduced_plant

        plant = build_reduced_plant(dict(table or {}), ())
        return plant, plant.config.internal_dt_s
    raise ParameterError("The 'kind' parameter of build_emulated_plant must be 'nominal', 'fem' "
                         "or 'reduced'; "
                         f"got {kind!r}")


class EmulatedRobot:
    """Servo board, plant and motion capture of a virtual robot, started and stopped together.

    Parameters
    ----------
    plant : softtripod.simulation.plant.Plant
        The simulated robot.
    servo : ServoDriverConfig
        Protocol, angle mapping (offset, sign) and MegaPi slots the board emulator understands
        (the same table the driver uses); its endpoint is ignored.
    serial_endpoint : "pty" or int
        Servo link: a pseudo-terminal or a loopback TCP port (0 = ephemeral).
    natnet_address : str
        Address the NatNet emulator binds to.
    command_port, data_port : int
        NatNet ports (Motive: 1510, 1511; 0 = ephemeral).
    rate_hz : float
        Motion-capture frame rate, Hz.
    version : tuple of int
        NatNet version streamed.
    latency_s : float
        Capture latency the NatNet emulator simulates, s.
    servo_model : softtripod.simulation.servo.ServoModel or None
        The servos between board and plant (default: an SG90 model without its own grid,
        ``resolution_rad = 0``: the board already holds whole board degrees, which the virtual
        robot maps to the angles they hold, for any calibration).
    dt_s : float
        Integration step of the plant, s.
    transform : softtripod.hardware.natnet.CaptureTransform or None
        Capture -> robot transform of the emulated capture volume (None: identity, metres).
    multicast_group : str or None
        Stream frames to this multicast group instead of unicast (Motive: "239.255.42.99").
    wiring : three signed ints
        Board channel i drives arm |wiring[i]|, reversed when negative (default (1, 2, 3):
        wired right); emulates a miswired kit (:func:`softtripod.hardware.kit.rewire_board`).
    exposure_stamps : bool
        Stamp each frame with the time its markers show (the end of the plant step they come
        from) instead of the frame's own sample time. Honest timing for a synthetic kit that a
        calibration fits (``emulate --kit``), but frames then fall on the plant's step grid (two
        may show the same markers); off by default, where frames keep the capture's own period.
    """

    def __init__(self, plant, servo: ServoDriverConfig | None = None, serial_endpoint="pty",
                 natnet_address: str = "127.0.0.1", command_port: int = 1510, data_port: int = 1511,
                 rate_hz: float = 120.0, version=(4, 1), latency_s: float = 0.0,
                 servo_model=None, dt_s: float = 0.001, transform=None,
                 multicast_group: str | None = None, wiring=(1, 2, 3),
                 exposure_stamps: bool = False):
        self.plant = plant
        self.exposure_stamps = bool(exposure_stamps)
        self.wiring = tuple(int(c) for c in wiring)
        self.servo = servo
        self.serial_endpoint = serial_endpoint
        self.natnet_address = natnet_address
        self.command_port = command_port
        self.data_port = data_port
        self.rate_hz = rate_hz
        self.version = version
        self.latency_s = latency_s
        self.servo_model = servo_model
        self.dt_s = dt_s
        self.transform = transform
        self.multicast_group = multicast_group
        self.robot = self.board = self.natnet = None

    @property
    def running(self) -> bool:
        """True between :meth:`start` and :meth:`stop`."""
        return self.natnet is not None and self.natnet.running

    def start(self) -> "EmulatedRobot":
        """Reset the plant at the rest pose u = 0 and start both emulators; returns self.

        Idempotent: while running, a second call (``start()`` then ``with robot:``) does nothing,
        so that one robot never binds its ports twice.

        Raises
        ------
        PortInUseError
            A NatNet port or the servo TCP port is taken (nothing is left running).
        """
        from ..simulation.servo import ServoConfig, ServoModel
        from .natnet import NatNetServerEmulator

        if self.running:
            return self
        servo = self.servo or ServoDriverConfig()
        if not isinstance(servo, ServoDriverConfig):
            raise ParameterTypeError("The 'servo' parameter of EmulatedRobot must be a "
                                     "ServoDriverConfig; "
                                     f"got {type(servo).__name__}")
        model = self.servo_model or ServoModel(ServoConfig(resolution_rad=0.0))
        self.robot = VirtualRobot(self.plant, model, offset_deg=servo.offset_deg, sign=servo.sign,
                                  dt_s=self.dt_s)
        self.robot.reset(np.zeros(3))
        rest_board = whole_board_from_rad(np.zeros(3), servo.offset_deg, servo.sign)
        command = self.robot.command
        if self.wiring != (1, 2, 3):
            from .kit import rewire_board

            robot, wiring, offset = self.robot, self.wiring, servo.offset_deg

            def command(board_deg):
                robot.command(rewire_board(board_deg, wiring, offset))
        self.board = ServoBoardEmulator(servo.board_protocol(), self.serial_endpoint,
                                        command, initial_deg=rest_board)
        self.natnet = NatNetServerEmulator(self.robot.markers, rate_hz=self.rate_hz,
                                           address=self.natnet_address,
                                           command_port=self.command_port,
                                           data_port=self.data_port, version=tuple(self.version),
                                           latency_s=self.latency_s, transform=self.transform,
                                           multicast_group=self.multicast_group,
                                           exposure_source=(self.robot.markers_time
                                                            if self.exposure_stamps else None))
        self.robot.start()
        try:
            self.board.start()
            self.natnet.start()
        except BaseException:
            self.stop()
            self.robot = self.board = self.natnet = None
            raise
        return self

    def stop(self) -> None:
        """Stop both emulators (idempotent)."""
        if self.natnet is not None:
            self.natnet.stop()
        if self.board is not None:
            self.board.stop()
        if self.robot is not None:
            self.robot.stop()

    def endpoints(self) -> dict:
        """``{"serial": ENDPOINT, "natnet": {"address", "command_port", "data_port"}}``.

        With multicast, ``natnet`` also holds ``multicast_group``.
        """
        natnet = {"address": self.natnet_address, "command_port": self.natnet.command_port,
                  "data_port": self.natnet.data_port}
        if self.multicast_group is not None:
            natnet["multicast_group"] = self.multicast_group
        return {"serial": self.board.endpoint, "natnet": natnet}

    def robot_tables(self) -> dict:
        """``[servo]`` and ``[mocap]`` tables of a robot config that connects to this robot."""
        servo = dataclasses.replace(self.servo or ServoDriverConfig(), endpoint=self.board.endpoint)
        from ..config import to_dict

        return {"servo": to_dict(servo),
                "mocap": {"server_address": self.natnet_address,
                          "local_address": self.natnet_address,
                          "command_port": self.natnet.command_port,
                          "data_port": self.natnet.data_port,
                          **({} if self.multicast_group is None
                             else {"multicast_group": self.multicast_group})}}

    def __enter__(self) -> "EmulatedRobot":
        return self.start()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.stop()
