"""A kit's (or a twin's) physical description: plant keys, servo model, capture frame, wiring.

One TOML file describes one physical kit, for the emulator (``softtripod emulate --kit KIT.toml``:
a synthetic kit whose parameters depart from the defaults) and as the result of
``softtripod calibrate`` (the twin of a real kit, same tables)::

    [plant]            # keys of the reduced/FEM plant table (young_kPa, damping, ...)
    kind = "reduced"
    young_kPa = 275.0
    [servo]            # keys of softtripod.simulation.servo.ServoConfig (time_constant_s, ...)
    time_constant_s = 0.03
    [capture]          # robot (model) frame from the capture frame: p_model = R p_log + t
    rotation_deg = [0.0, 2.0, 0.0]      # rotation vector, degrees
    translation_mm = [1.0, -0.5, 2.0]
    delay_s = 0.006                     # capture time -> servo reaction (twins only)
    [wiring]           # emulator only: board channel i drives arm |channels[i]| (< 0: reversed)
    channels = [1, 2, 3]

Units: mm, degrees (rotation vector), s. ``[capture]`` maps the frame the robot loop logs P in
(after the ``[mocap.transform]`` of the robot file) to the model's frame; with an identity
``[mocap.transform]`` it is the transform to paste there.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ..config import load_toml
from ..errors import ConfigError

__all__ = ["KitDescription", "load_kit", "rotation_matrix", "rotation_vector_deg",
           "parse_wiring", "wiring_text", "rewire_board"]

_TABLES = ("plant", "servo", "capture", "wiring", "fit")


def rotation_matrix(rotation_deg) -> np.ndarray:
    """Rotation matrix (3, 3) of a rotation vector given in degrees (Rodrigues' formula).

    Parameters
    ----------
    rotation_deg : array_like (3,)
        Rotation vector: axis times angle, degrees.
    """
    w = np.radians(np.asarray(rotation_deg, dtype=float))
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3)
    k = w / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K


def rotation_vector_deg(R) -> np.ndarray:
    """The rotation vector (degrees, (3,)) of a rotation matrix, the inverse of :func:`rotation_matrix`.

    Parameters
    ----------
    R : array_like (3, 3)
        A rotation matrix.
    """
    R = np.asarray(R, dtype=float)
    cos = max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0))
    angle = math.acos(cos)
    if angle < 1e-12:
        return np.zeros(3)
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (2 * math.sin(angle))
    return np.degrees(angle * axis)


def parse_wiring(text: str) -> tuple[int, int, int]:
    """``"2,1,-3"`` -> (2, 1, -3): board channel i drives arm |c_i|, reversed when c_i < 0.

    Parameters
    ----------
    text : str
        Three comma-separated signed arm numbers.

    Raises
    ------
    ConfigError
        Not three signed integers naming arms 1, 2 and 3 once each.
    """
    try:
        channels = tuple(int(v) for v in str(text).split(","))
    except ValueError:
        channels = ()
    if len(channels) != 3 or sorted(abs(c) for c in channels) != [1, 2, 3]:
        raise ConfigError(f"wiring must list the arms 1, 2, 3 once each, a minus sign for a "
                          f"reversed servo (e.g. 2,1,-3); got {text!r}")
    return channels  # type: ignore[return-value]


def wiring_text(channels) -> str:
    """The wiring as the command line writes it ("2,1,-3").

    Parameters
    ----------
    channels : sequence of 3 ints
        Signed arm number driven by each board channel (:func:`parse_wiring`).
    """
    return ",".join(str(int(c)) for c in channels)


def rewire_board(board_deg, channels, offset_deg) -> np.ndarray:
    """The board degrees each arm sees when board channel i drives arm |channels[i]|.

    A reversed servo (channel < 0; its horn mounted the other way) turns its arm by the opposite
    angle about the same rest pose: board degree ``b`` acts as ``2 offset - b``.

    Parameters
    ----------
    board_deg : array_like, shape (3,)
        Degrees written on the board's channels 1..3.
    channels : three signed ints
        See :func:`parse_wiring`.
    offset_deg : array_like, shape (3,)
        Board degrees of the rest pose of each channel.
    """
    board = np.asarray(board_deg, dtype=float)
    offset = np.asarray(offset_deg, dtype=float)
    out = np.empty(3)
    for i, c in enumerate(channels):
        arm = abs(int(c)) - 1
        out[arm] = board[i] if c > 0 else 2.0 * offset[i] - board[i]
    return out


@dataclasses.dataclass(frozen=True)
class KitDescription:
    """A kit file's tables (see the module docstring).

    Parameters
    ----------
    plant : dict
        Plant keys (``kind`` and those of the reduced/FEM plant's table).
    servo : dict
        :class:`softtripod.simulation.servo.ServoConfig` keys.
    rotation_deg : three floats
        Capture (log) frame -> model frame rotation vector, degrees.
    translation_mm : three floats
        Capture (log) frame -> model frame translation, mm.
    wiring : three signed ints
        Board channel -> arm (emulator only).
    delay_s : float
        Delay from a logged capture time to the servo's reaction, s (a twin's; the emulator
        does not add it).
    source : str
        The file it was read from.
    """

    plant: dict = dataclasses.field(default_factory=dict)
    servo: dict = dataclasses.field(default_factory=dict)
    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    translation_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wiring: tuple[int, int, int] = (1, 2, 3)
    delay_s: float = 0.0
    source: str = ""

    def capture_transform(self):
        """The emulated capture volume's :class:`~softtripod.hardware.natnet.CaptureTransform`
        (capture metres -> robot mm) that makes the robot loop log ``p_log`` with
        ``p_model = R p_log + t``."""
        from .natnet import CaptureTransform

        R = rotation_matrix(self.rotation_deg)
        t = np.asarray(self.translation_mm, dtype=float)
        # The emulator streams T^-1(p_model); the client (identity) logs 1000 * that in mm.
        return CaptureTransform(rotation=tuple(map(tuple, R)), translation=tuple(t), scale=1000.0)

    def servo_config(self, overrides: dict | None = None):
        """The kit's :class:`~softtripod.simulation.servo.ServoConfig`.

        Parameters
        ----------
        overrides : dict, optional
            ``[servo]`` keys set on top of the kit's.
        """
        from ..config import from_dict
        from ..simulation.servo import ServoConfig

        return from_dict(ServoConfig, {**self.servo, **(overrides or {})}, "servo")


def load_kit(path: str | Path) -> KitDescription:
    """Read a kit (or twin) file strictly.

    Parameters
    ----------
    path : str or Path
        A kit file (``emulate --kit``) or a twin written by ``softtripod calibrate``.

    Raises
    ------
    ConfigError
        Missing file, bad TOML, an unknown table or a malformed ``[capture]``/``[wiring]``.
    """
    path = Path(path)
    data = load_toml(path)
    unknown = sorted(set(data) - set(_TABLES))
    if unknown:
        raise ConfigError(f"{path}: unknown table(s) {', '.join(unknown)}; a kit file has "
                          f"{', '.join(_TABLES)}")
    for name in _TABLES:
        if name in data and not isinstance(data[name], dict):
            raise ConfigError(f"{path}: '{name}' must be a table")
    capture = dict(data.get("capture", {}))
    values = {}
    for key in ("rotation_deg", "translation_mm"):
        v = capture.pop(key, (0.0, 0.0, 0.0))
        try:
            arr = tuple(float(x) for x in v)
        except (TypeError, ValueError):
            arr = ()
        if len(arr) != 3 or not all(math.isfinite(x) for x in arr):
            raise ConfigError(f"{path}: 'capture.{key}' must be three finite numbers; got {v!r}")
        values[key] = arr
    delay = capture.pop("delay_s", 0.0)
    if isinstance(delay, bool) or not isinstance(delay, (int, float)) or not math.isfinite(delay):
        raise ConfigError(f"{path}: 'capture.delay_s' must be a number of seconds; got {delay!r}")
    values["delay_s"] = float(delay)
    if capture:
        raise ConfigError(f"{path}: unknown key(s) capture.{', capture.'.join(sorted(capture))}")
    wiring_table = dict(data.get("wiring", {}))
    channels = wiring_table.pop("channels", [1, 2, 3])
    if wiring_table:
        raise ConfigError(f"{path}: unknown key(s) wiring.{', wiring.'.join(sorted(wiring_table))}")
    if not isinstance(channels, list):
        raise ConfigError(f"{path}: 'wiring.channels' must be a list of three integers")
    wiring = parse_wiring(",".join(str(c) for c in channels))
    kit = KitDescription(plant=dict(data.get("plant", {})), servo=dict(data.get("servo", {})),
                         wiring=wiring, source=str(path), **values)
    kit.servo_config()  # the servo keys are checked here, naming the key
    return kit
