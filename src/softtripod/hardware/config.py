"""Configuration dataclasses of the hardware layer, loaded strictly from TOML.

A robot configuration file (``softtripod robot CONFIG.toml``) has the tables ``[servo]``
(:class:`ServoDriverConfig`), ``[mocap]`` (the NatNet client's table, see
:mod:`softtripod.hardware.natnet`), ``[loop]`` (:class:`LoopConfig`), ``[reference]``
(:class:`~softtripod.simulation.reference_config.ReferenceConfig`, the scenario files' table; P0
is the first measured P), ``[servo_model]`` (the replica servo model, a
:class:`softtripod.simulation.servo.ServoConfig` table) and ``[controller]`` (a table for
:func:`softtripod.control.factory.build_controller`, or ``from = "tuned.toml"`` and ``use = "<name>"``
to load a tuned table, :mod:`softtripod.tuned`), plus the top-level key ``model`` ("paper" or
the path of a model TOML). Every error names the dotted key (:func:`softtripod.config.from_dict`).

Angles: the driver's limits, step and safe pose are in degrees of the package's servo angle u
(:mod:`softtripod.model.angles`: from the kit's rest pose, arm horizontal and pointing outwards,
positive when the arm tip turns up and P rises); ``offset_deg`` and ``sign`` map them to board
degrees: ``board = floor(offset_deg + sign * u_deg)``. The defaults (offset ``REST_SERVO_DEG`` =
93.257, sign +1) are SOFA's kit mapping ``floor(degrees(angleIn)) + 179``: rest = board 93, the
limits (``U_MIN_RAD``, ``U_MAX_RAD`` = -30.14, +84.28 deg, the default ``limits_deg``) = 63 and
177, on the kit and on the MegaPi alike. A robot whose horns sit on the servo shafts at another
spline tooth, or the other way round, needs its own ``offset_deg`` and ``sign``: docs/hardware.md
("Calibrating the servo mapping") tells how to find them.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Literal

from ..config import from_dict, load_config
from ..errors import ParameterError
from ..model.angles import _FLOOR_EPS_DEG, REST_SERVO_DEG, U_MAX_RAD, U_MIN_RAD
from ..simulation.reference_config import ReferenceConfig
from .protocols import KIT_MAX_DEG, KIT_MIN_DEG, MEGAPI_DEFAULT_SLOTS, KitProtocol, MegaPiProtocol

__all__ = ["ServoDriverConfig", "LoopConfig", "CalibrationConfig", "RobotConfig",
           "load_robot_config"]

Triple = tuple[float, float, float]


def _finite(values, name: str, owner: str) -> None:
    for v in values:
        if not math.isfinite(v):
            raise ParameterError(f"The '{name}' parameter of {owner} must be finite; got "
                                 f"{values!r}")


@dataclasses.dataclass(frozen=True)
class ServoDriverConfig:
    """The servo board, its angle mapping and the driver's safety limits.

    Parameters
    ----------
    protocol : {"kit", "megapi"}
        The board's serial protocol (:mod:`softtripod.hardware.protocols`).
    endpoint : str
        A serial device path (``/dev/ttyACM0``) or a pyserial URL (``socket://127.0.0.1:PORT``,
        ``loop://``). Empty means "not configured" (the CLI may fill it in).
    baudrate : int
        Serial speed, baud (both boards: 115200).
    offset_deg : three floats
        Unrounded board degrees of the rest pose u = 0, per servo; default ``REST_SERVO_DEG`` of
        :mod:`softtripod.model.angles` (93.257: board degree 93), SOFA's kit mapping (set by how
        the horns were mounted: calibrate it).
    sign : three ints (+1 or -1)
        Board degrees per degree of u (u > 0: arm tip up, P rises), per servo; default +1. The
        floor acts on board degrees, so with -1 commands are rounded up in u.
    slots : three (port, slot) pairs
        MegaPi only: where servos 1..3 are plugged.
    limits_deg : (min, max)
        Allowed package angle, degrees from the rest pose; default (-30.14, +84.28), SOFA's limits
        on the real robot (``U_MIN_RAD``, ``U_MAX_RAD``: board 63 and 177 by default); commands
        outside are clamped.
    max_step_deg : float
        Largest change of a servo angle in one command, degrees (rate limit per command).
    safe_pose_deg : three floats
        Package angles of the safe pose (reached on exit, on errors and on signals), degrees
        within ``limits_deg``; default 0, the kit's rest pose (arms horizontal).
    watchdog_s : float
        When no command arrives for this long, the driver re-sends the last safe command, reports
        a stall, and keeps holding until commands resume, s.
    ramp_period_s : float
        Interval between the rate-limited steps that move to the safe pose on close, s.
    write_timeout_s : float
        Serial write timeout, s.
    kit_min_deg, kit_max_deg : int
        Kit only: the sketch's clamp, board degrees (60..180).
    max_unanswered : int
        MegaPi only: the loop stops ("board_silent") once this many commands in a row went
        without the board's "ok" replies (default 120: 1 s at 120 Hz); it warns from 20. 0: never
        stop (still counted and warned about).
    """

    protocol: Literal["kit", "megapi"] = "kit"
    endpoint: str = ""
    baudrate: int = 115200
    offset_deg: Triple = (REST_SERVO_DEG,) * 3
    sign: tuple[int, int, int] = (1, 1, 1)
    slots: tuple[tuple[int, int], tuple[int, int], tuple[int, int]] = MEGAPI_DEFAULT_SLOTS
    limits_deg: tuple[float, float] = (math.degrees(U_MIN_RAD), math.degrees(U_MAX_RAD))
    max_step_deg: float = 6.0
    safe_pose_deg: Triple = (0.0, 0.0, 0.0)
    watchdog_s: float = 0.25
    ramp_period_s: float = 0.02
    write_timeout_s: float = 0.2
    kit_min_deg: int = KIT_MIN_DEG
    kit_max_deg: int = KIT_MAX_DEG
    max_unanswered: int = 120

    def __post_init__(self):
        owner = "ServoDriverConfig"
        if isinstance(self.max_unanswered, bool) or not isinstance(self.max_unanswered, int) \
                or self.max_unanswered < 0:
            raise ParameterError(f"The 'max_unanswered' parameter of {owner} must be an integer >= "
                                 "0; "
                                 f"got {self.max_unanswered!r}")
        if self.protocol not in ("kit", "megapi"):
            raise ParameterError(f"The 'protocol' parameter of {owner} must be 'kit' or 'megapi'; "
                                 f"got {self.protocol!r}")
        if self.baudrate <= 0:
            raise ParameterError(f"The 'baudrate' parameter of {owner} must be > 0; got "
                                 f"{self.baudrate!r}")
        _finite(self.offset_deg, "offset_deg", owner)
        _finite(self.limits_deg, "limits_deg", owner)
        _finite(self.safe_pose_deg, "safe_pose_deg", owner)
        if any(s not in (1, -1) for s in self.sign):
            raise ParameterError(f"The 'sign' parameter of {owner} must hold +1 or -1; got "
                                 f"{self.sign!r}")
        low, high = self.limits_deg
        if not low < high:
            raise ParameterError(f"The 'limits_deg' parameter of {owner} must be (min, max) with "
                                 f"min < max; got {self.limits_deg!r}")
        if any(not low <= a <= high for a in self.safe_pose_deg):
            raise ParameterError(f"The 'safe_pose_deg' parameter of {owner} must lie within "
                                 f"limits_deg {self.limits_deg!r}; got {self.safe_pose_deg!r}")
        if not (math.isfinite(self.max_step_deg) and self.max_step_deg >= 1.0):
            # The boards move in whole degrees: a smaller step could never move a servo.
            raise ParameterError(f"The 'max_step_deg' parameter of {owner} must be >= 1 (whole "
                                 f"degrees); got {self.max_step_deg!r}")
        for name in ("watchdog_s", "ramp_period_s", "write_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"The '{name}' parameter of {owner} must be > 0; got "
                                     f"{value!r}")
        MegaPiProtocol(slots=self.slots)  # validates the slots even when the kit is used
        proto = self.board_protocol()
        for i in range(3):
            for u in (low, high):
                # whole degrees as the driver sends them (servo_driver.whole_board_from_rad)
                board = math.floor(self.offset_deg[i] + self.sign[i] * u + _FLOOR_EPS_DEG)
                if not proto.min_deg <= board <= proto.max_deg:
                    raise ParameterError(
                            f"The 'limits_deg' parameter of {owner} must map inside the board's "
                            "range "
                            f"[{proto.min_deg}, {proto.max_deg}] degrees; servo {i + 1} reaches "
                            f"{board:g}")

    def board_protocol(self) -> KitProtocol | MegaPiProtocol:
        """The protocol object (encoder) this configuration describes."""
        if self.protocol == "kit":
            return KitProtocol(min_deg=self.kit_min_deg, max_deg=self.kit_max_deg)
        return MegaPiProtocol(slots=self.slots)


@dataclasses.dataclass(frozen=True)
class LoopConfig:
    """Pacing, watchdogs and logging of the real-time loop.

    Parameters
    ----------
    pacing : {"mocap", "timer"}
        "mocap": one control update per motion-capture frame. "timer": updates at ``rate_hz`` with
        the newest frame (skipped when no new frame arrived since the last update).
    rate_hz : float
        Nominal control rate, Hz: the timer's rate, and the rate given to the controller factory.
    duration_s : float or None
        Stop after this long, s (None: until SIGINT/SIGTERM).
    mocap_timeout_s : float
        No frame for this long counts as a loss of motion capture: the servos hold, the loss is
        reported and logged, s.
    on_mocap_loss : {"resume", "stop"}
        After a loss: wait for frames and resume (the controller is reset at the first new frame),
        or stop (safe pose).
    give_up_s : float
        In "resume" mode, stop anyway when the loss lasts longer than this, s (0: never).
    command_latency_s : float
        Delay from a command's write to the servo's reaction, s; used by the replica servo model
        that estimates the angle applied at each capture time (NOTES.md erratum 8).
    capture_latency_s : float
        Delay from the exposure to the frame's arrival, s, when the frame does not report one.
    log_path : str
        CSV log; every row is flushed as it is written. Empty: no log.
    status_interval_s : float
        Interval of the live status line, s (0: no status line).
    """

    pacing: Literal["mocap", "timer"] = "mocap"
    rate_hz: float = 120.0
    duration_s: float | None = None
    mocap_timeout_s: float = 0.1
    on_mocap_loss: Literal["resume", "stop"] = "resume"
    give_up_s: float = 0.0
    command_latency_s: float = 0.0
    capture_latency_s: float = 0.0
    log_path: str = "robot_log.csv"
    status_interval_s: float = 0.25

    def __post_init__(self):
        owner = "LoopConfig"
        if self.pacing not in ("mocap", "timer"):
            raise ParameterError(f"The 'pacing' parameter of {owner} must be 'mocap' or 'timer'; "
                                 f"got {self.pacing!r}")
        if self.on_mocap_loss not in ("resume", "stop"):
            raise ParameterError(f"The 'on_mocap_loss' parameter of {owner} must be 'resume' or "
                                 f"'stop'; got {self.on_mocap_loss!r}")
        for name in ("rate_hz", "mocap_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"The '{name}' parameter of {owner} must be > 0; got "
                                     f"{value!r}")
        if self.duration_s is not None and not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ParameterError(f"The 'duration_s' parameter of {owner} must be > 0; got "
                                 f"{self.duration_s!r}")
        for name in ("give_up_s", "command_latency_s", "capture_latency_s", "status_interval_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(f"The '{name}' parameter of {owner} must be >= 0; got "
                                     f"{value!r}")


@dataclasses.dataclass(frozen=True)
class CalibrationConfig:
    """Poses for fitting the capture -> robot transform (``softtripod robot --calibrate``).

    Parameters
    ----------
    poses_deg : list of three floats
        Servo poses to visit, package degrees from the rest pose (:mod:`softtripod.model.angles`);
        at least three whose P are not collinear.
    points_mm : list of three floats
        Where P lies in the robot frame at each pose, mm (measured with a ruler or a jig, or
        predicted by a model, whose error then shows in the residuals).
    settle_s : float
        Wait at each pose before averaging, s.
    samples : int
        Frames averaged per pose.
    fit_scale : bool
        Fit the scale too (else Motive's metres: 1000 mm per unit).
    """

    poses_deg: list[Triple]
    points_mm: list[Triple]
    settle_s: float = 1.0
    samples: int = 30
    fit_scale: bool = False

    def __post_init__(self):
        owner = "CalibrationConfig"
        if len(self.poses_deg) < 3 or len(self.poses_deg) != len(self.points_mm):
            raise ParameterError(f"The 'poses_deg' and 'points_mm' parameters of {owner} must list "
                                 "the "
                                 f"same number (>= 3) of poses; got {len(self.poses_deg)} and "
                                 f"{len(self.points_mm)}")
        for row in [*self.poses_deg, *self.points_mm]:
            _finite(row, "poses_deg/points_mm", owner)
        if not (math.isfinite(self.settle_s) and self.settle_s >= 0):
            raise ParameterError(f"The 'settle_s' parameter of {owner} must be >= 0; got "
                                 f"{self.settle_s!r}")
        if self.samples < 1:
            raise ParameterError(f"The 'samples' parameter of {owner} must be >= 1; got "
                                 f"{self.samples!r}")


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """Everything ``softtripod robot`` needs: one TOML file.

    Parameters
    ----------
    controller : dict
        The controller's table, given as is to
        :func:`softtripod.control.factory.build_controller` (``kind`` and its fields).
    model : str
        Nominal model of the controller: "paper" (the paper's identified matrices),
        "synthetic" (:func:`softtripod.simulation.nominal_plant.synthetic_model`, the model the
        emulator's nominal plant departs from) or the path of a model TOML
        (:meth:`softtripod.model.nominal.NominalModel.save`), relative to the config file.
    servo : ServoDriverConfig
        The servo board and the driver's safety limits.
    mocap : dict
        The NatNet client's table (keys of :class:`softtripod.hardware.natnet.NatNetClientConfig`).
    loop : LoopConfig
        Pacing, watchdogs and logging.
    reference : ReferenceConfig
        What to track (the scenario files' ``[reference]`` table; P0 is the first measured P).
    servo_model : dict
        Table of :class:`softtripod.simulation.servo.ServoConfig` for the replica servo model that
        estimates the applied angles (empty: its defaults).
    calibration : CalibrationConfig or None
        Poses for ``softtripod robot --calibrate`` (optional).
    """

    controller: dict[str, Any]
    model: str = "paper"
    servo: ServoDriverConfig = dataclasses.field(default_factory=ServoDriverConfig)
    mocap: dict[str, Any] = dataclasses.field(default_factory=dict)
    loop: LoopConfig = dataclasses.field(default_factory=LoopConfig)
    reference: ReferenceConfig = dataclasses.field(default_factory=ReferenceConfig)
    servo_model: dict[str, Any] = dataclasses.field(default_factory=dict)
    calibration: CalibrationConfig | None = None

    def __post_init__(self):
        if "kind" not in self.controller:
            raise ParameterError("The 'controller' parameter of RobotConfig must have a 'kind' key")


def load_robot_config(path: str | Path) -> RobotConfig:
    """Read a robot TOML file strictly; a relative ``model`` path is taken relative to the file.

    The log path stays relative to the current directory (outputs go where the command runs).

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Raises
    ------
    ConfigError
        Missing file, bad TOML, unknown key, wrong type or bad value (the message names the key).
    """
    from ..tuned import resolve_controller_table

    path = Path(path)

    def build(data: dict) -> RobotConfig:
        if isinstance(data.get("controller"), dict):
            data = {**data, "controller": resolve_controller_table(data["controller"],
                                                                   path.resolve().parent)}
        return from_dict(RobotConfig, data)

    config = load_config(path, build)
    base = path.resolve().parent
    changes = {}
    if config.model not in ("paper", "synthetic") and not Path(config.model).is_absolute():
        changes["model"] = str(base / config.model)
    return dataclasses.replace(config, **changes) if changes else config
