"""Byte-exact encoders and streaming decoders of the two servo-board protocols.

Both protocols carry whole servo degrees (board degrees, 0..180), so this module is one of the few
places where degrees appear (the driver maps the package's u, rad from the kit's rest pose, to
board degrees, see :mod:`softtripod.hardware.servo_driver` and :mod:`softtripod.model.angles`:
with the default calibration the rest pose is board degree 93 and the limits 63 and 177 on both
boards). Fractional degrees become whole ones by the floor, as in SOFA's ``SerialPortController``
(``int(floor(degrees(angle))) + 179``), so that encoding a board-degree value here agrees with
SOFA's mapping.

* :class:`KitProtocol`: the tripod kit's Arduino sketch (NOTES.md, "Real-robot link"): 115200 baud,
  one frame per command, the byte 255 followed by three angle bytes, each clamped to the sketch's
  range (60..180 degrees by default). 255 never occurs in an angle byte, so a receiver can resync.
* :class:`MegaPiProtocol`: the Makeblock serial protocol the paper used, one frame per servo,
  ``ff 55 len idx action device port slot angle`` with ``len = 6`` (the bytes after it), action 2
  ("run") and device 0x0b (servo); the board answers ``ff 55 0d 0a`` ("ok") to each run frame.

Encoders are pure functions of their input; decoders are small streaming state machines that never
raise on garbage (they skip it and count the bytes they discard).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._validation import as_vector
from ..errors import ParameterError, ProtocolError
from ..model.angles import _FLOOR_EPS_DEG, servo_deg_from_u

__all__ = [
    "KIT_START_BYTE", "KIT_MIN_DEG", "KIT_MAX_DEG", "KIT_BAUDRATE",
    "MEGAPI_HEADER", "MEGAPI_ACTION_RUN", "MEGAPI_DEVICE_SERVO", "MEGAPI_RUN_LENGTH",
    "MEGAPI_ACK", "MEGAPI_BAUDRATE", "MEGAPI_DEFAULT_SLOTS", "REST_BOARD_DEG",
    "KitProtocol", "KitDecoder", "MegaPiProtocol", "MegaPiDecoder", "floor_deg",
]

#: First byte of every kit frame.
KIT_START_BYTE = 255
#: The kit sketch clamps every angle to this range, board degrees.
KIT_MIN_DEG = 60
KIT_MAX_DEG = 180
KIT_BAUDRATE = 115200

#: The two header bytes of every Makeblock frame.
MEGAPI_HEADER = b"\xff\x55"
#: Makeblock action codes: 1 get, 2 run, 4 reset, 5 start; servos use "run".
MEGAPI_ACTION_RUN = 2
#: Makeblock device id of a (9 g) servo on an RJ25 adapter.
MEGAPI_DEVICE_SERVO = 0x0B
#: Payload length of a servo run frame: idx, action, device, port, slot, angle.
MEGAPI_RUN_LENGTH = 6
#: The board's reply to a run frame ("ok": header then CR LF).
MEGAPI_ACK = b"\xff\x55\x0d\x0a"
MEGAPI_BAUDRATE = 115200
#: (port, slot) of servos 1..3 when the configuration does not say: two servos on the RJ25 adapter
#: of port 6, one on port 7.
MEGAPI_DEFAULT_SLOTS = ((6, 1), (6, 2), (7, 1))
#: Servo degrees the Makeblock firmware accepts.
MEGAPI_MIN_DEG = 0
MEGAPI_MAX_DEG = 180
#: Board degree of the kit's rest pose u = 0 on both boards with the default calibration (93,
#: :func:`softtripod.model.angles.servo_deg_from_u`); the decoders' servos start there.
REST_BOARD_DEG = float(servo_deg_from_u(0.0))


def floor_deg(values) -> np.ndarray:
    """Whole degrees as the kit's SOFA mapping makes them: the floor (93.9 -> 93, -0.5 -> -1).

    A value within 1e-9 degree below a whole degree counts as that degree (the tolerance of
    :func:`softtripod.model.angles.servo_deg_from_u`, for degrees that went through radians).

    Parameters
    ----------
    values : array_like
        Angles, degrees.

    Returns
    -------
    ndarray of int
        Whole degrees.
    """
    return np.floor(np.asarray(values, dtype=float) + _FLOOR_EPS_DEG).astype(int)


def _angles(angles_deg, owner: str) -> np.ndarray:
    return as_vector(angles_deg, "angles_deg", owner, size=3)


@dataclasses.dataclass(frozen=True)
class KitProtocol:
    """The kit's Arduino protocol: ``255, a1, a2, a3`` (board degrees, whole, clamped).

    Parameters
    ----------
    min_deg, max_deg : int
        The sketch's clamp, board degrees (default 60 and 180, NOTES.md).
    """

    min_deg: int = KIT_MIN_DEG
    max_deg: int = KIT_MAX_DEG

    name = "kit"
    baudrate = KIT_BAUDRATE

    def __post_init__(self):
        if not (0 <= self.min_deg < self.max_deg <= 254):
            raise ParameterError("The 'min_deg' and 'max_deg' parameters of KitProtocol must "
                                 "satisfy "
                                 f"0 <= min_deg < max_deg <= 254; got {self.min_deg}, "
                                 f"{self.max_deg}")

    def clamp(self, angles_deg) -> np.ndarray:
        """Whole board degrees the sketch would apply: floored, then clamped to [min_deg, max_deg]."""
        a = floor_deg(_angles(angles_deg, "KitProtocol.clamp"))
        return np.clip(a, self.min_deg, self.max_deg)

    def encode(self, angles_deg) -> bytes:
        """One 4-byte frame for the three servos.

        Parameters
        ----------
        angles_deg : array_like, shape (3,)
            Board degrees (finite); floored (:func:`floor_deg`) and clamped to the sketch's range.

        Returns
        -------
        bytes
            ``bytes([255, a1, a2, a3])``.
        """
        return bytes([KIT_START_BYTE, *self.clamp(angles_deg).tolist()])

    def decoder(self, initial_deg=(REST_BOARD_DEG,) * 3) -> "KitDecoder":
        """A fresh streaming decoder (``initial_deg`` is ignored: every kit frame sets all servos).

        Parameters
        ----------
        initial_deg : array_like, shape (3,)
            Unused; accepted so that both protocols build decoders alike.
        """
        return KitDecoder(self)


class KitDecoder:
    """Streaming decoder of kit frames; garbage before a start byte is skipped and counted.

    Parameters
    ----------
    protocol : KitProtocol
        Gives the clamp the sketch applies to each received angle.
    """

    def __init__(self, protocol: KitProtocol):
        self.protocol = protocol
        self._buf = bytearray()
        self.bytes_discarded = 0
        self.frames_decoded = 0

    def feed(self, data: bytes) -> list[np.ndarray]:
        """Consume bytes; return the angle triples (board degrees, clamped as the sketch does).

        Parameters
        ----------
        data : bytes
            Any chunk of the serial stream.
        """
        self._buf.extend(data)
        out = []
        buf = self._buf
        while buf:
            start = buf.find(KIT_START_BYTE)
            if start < 0:
                self.bytes_discarded += len(buf)
                buf.clear()
                break
            if start:
                self.bytes_discarded += start
                del buf[:start]
            if len(buf) < 4:
                break
            body = buf[1:4]
            if KIT_START_BYTE in body:
                # A start byte inside the body: the frame was cut; resync on the newer start byte.
                cut = 1 + body.index(KIT_START_BYTE)
                self.bytes_discarded += cut
                del buf[:cut]
                continue
            out.append(np.clip(np.array(body, dtype=float), self.protocol.min_deg,
                               self.protocol.max_deg))
            self.frames_decoded += 1
            del buf[:4]
        return out


@dataclasses.dataclass(frozen=True)
class MegaPiProtocol:
    """The Makeblock MegaPi servo protocol: one ``ff 55 06 idx 02 0b port slot angle`` per servo.

    Parameters
    ----------
    slots : tuple of three (port, slot) pairs
        Where servos 1, 2, 3 are plugged (RJ25 port 1..16, adapter slot 1 or 2).
    """

    slots: tuple[tuple[int, int], ...] = MEGAPI_DEFAULT_SLOTS

    name = "megapi"
    baudrate = MEGAPI_BAUDRATE
    min_deg = MEGAPI_MIN_DEG
    max_deg = MEGAPI_MAX_DEG

    def __post_init__(self):
        slots = tuple(tuple(int(v) for v in s) for s in self.slots)
        if len(slots) != 3 or any(len(s) != 2 for s in slots):
            raise ParameterError("The 'slots' parameter of MegaPiProtocol must be three (port, "
                                 "slot) "
                                 f"pairs; got {self.slots!r}")
        for port, slot in slots:
            if not (1 <= port <= 16 and slot in (1, 2)):
                raise ParameterError("The 'slots' parameter of MegaPiProtocol must hold ports "
                                     "1..16 and "
                                     f"slots 1 or 2; got {self.slots!r}")
        if len(set(slots)) != 3:
            raise ParameterError("The 'slots' parameter of MegaPiProtocol must be distinct; got "
                                 f"{self.slots!r}")
        object.__setattr__(self, "slots", slots)

    def clamp(self, angles_deg) -> np.ndarray:
        """Whole board degrees the firmware would apply: floored, then clamped to [0, 180]."""
        a = floor_deg(_angles(angles_deg, "MegaPiProtocol.clamp"))
        return np.clip(a, self.min_deg, self.max_deg)

    @staticmethod
    def encode_servo(port: int, slot: int, angle_deg: int, idx: int = 0) -> bytes:
        """One 9-byte servo run frame.

        Parameters
        ----------
        port, slot : int
            RJ25 port (1..16) and adapter slot (1, 2).
        angle_deg : int
            Whole board degrees, 0..180 (not clamped here: :meth:`encode` clamps).
        idx : int
            Frame index echoed by the board (0..255).

        Raises
        ------
        ProtocolError
            A field does not fit its byte or its range.
        """
        for name, value, low, high in (("port", port, 1, 16), ("slot", slot, 1, 2),
                                       ("angle_deg", angle_deg, MEGAPI_MIN_DEG, MEGAPI_MAX_DEG),
                                       ("idx", idx, 0, 255)):
            if isinstance(value, bool) or int(value) != value or not low <= value <= high:
                raise ProtocolError(f"The '{name}' parameter of MegaPiProtocol.encode_servo must be "
                                    f"an integer in [{low}, {high}]; got {value!r}")
        return MEGAPI_HEADER + bytes([MEGAPI_RUN_LENGTH, int(idx), MEGAPI_ACTION_RUN,
                                      MEGAPI_DEVICE_SERVO, int(port), int(slot), int(angle_deg)])

    def encode(self, angles_deg) -> bytes:
        """Three run frames (27 bytes), servo 1 first, ``idx`` = servo number (1, 2, 3).

        Parameters
        ----------
        angles_deg : array_like, shape (3,)
            Board degrees (finite); floored (:func:`floor_deg`) and clamped to 0..180.
        """
        angles = self.clamp(angles_deg)
        return b"".join(self.encode_servo(port, slot, int(a), idx=i + 1)
                        for i, ((port, slot), a) in enumerate(zip(self.slots, angles)))

    def decoder(self, initial_deg=(REST_BOARD_DEG,) * 3) -> "MegaPiDecoder":
        """A fresh streaming decoder whose servos start at ``initial_deg`` (board degrees, (3,))."""
        return MegaPiDecoder(self, initial_deg)


class MegaPiDecoder:
    """Streaming decoder of Makeblock frames as the board sees them.

    Each valid servo run frame addressed to a configured (port, slot) updates that servo and yields
    the three current angles; other well-formed frames (other devices, actions, ports) are counted
    in ``frames_ignored``; anything else is skipped byte by byte until the next header.

    Parameters
    ----------
    protocol : MegaPiProtocol
        Gives the (port, slot) of each servo.
    initial_deg : array_like, shape (3,)
        Angles of the servos before any frame, board degrees.
    """

    #: Longest payload a Makeblock frame may declare (the firmware's buffer is 52 bytes).
    MAX_LENGTH = 48

    def __init__(self, protocol: MegaPiProtocol, initial_deg=(REST_BOARD_DEG,) * 3):
        self.protocol = protocol
        self.angles_deg = as_vector(initial_deg, "initial_deg", "MegaPiDecoder", size=3).copy()
        self._index = {s: i for i, s in enumerate(protocol.slots)}
        self._buf = bytearray()
        self.bytes_discarded = 0
        self.frames_decoded = 0
        self.frames_ignored = 0
        self.last_idx = None

    def feed(self, data: bytes) -> list[np.ndarray]:
        """Consume bytes; return a copy of the three angles after each servo frame (board degrees).

        Parameters
        ----------
        data : bytes
            Any chunk of the serial stream.
        """
        self._buf.extend(data)
        buf = self._buf
        out = []
        while True:
            start = buf.find(MEGAPI_HEADER)
            if start < 0:
                keep = 1 if buf[-1:] == b"\xff" else 0
                self.bytes_discarded += len(buf) - keep
                del buf[:len(buf) - keep]
                break
            if start:
                self.bytes_discarded += start
                del buf[:start]
            if len(buf) < 3:
                break
            length = buf[2]
            if length < 3 or length > self.MAX_LENGTH:
                self.bytes_discarded += 1
                del buf[:1]
                continue
            if len(buf) < 3 + length:
                break
            frame = bytes(buf[:3 + length])
            idx, action, device = frame[3], frame[4], frame[5]
            if (length == MEGAPI_RUN_LENGTH and action == MEGAPI_ACTION_RUN
                    and device == MEGAPI_DEVICE_SERVO):
                port, slot, angle = frame[6], frame[7], frame[8]
                servo = self._index.get((port, slot))
                if servo is not None and angle <= MEGAPI_MAX_DEG:
                    self.angles_deg[servo] = float(angle)
                    self.frames_decoded += 1
                    self.last_idx = idx
                    out.append(self.angles_deg.copy())
                else:
                    self.frames_ignored += 1
            else:
                self.frames_ignored += 1
            del buf[:3 + length]
        return out

