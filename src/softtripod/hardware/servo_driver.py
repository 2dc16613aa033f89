"""The servo-board driver: package angles (rad) in, safe whole-degree frames out, over pyserial.

Safety lives here, not only in the controller (the controller may be wrong, the loop may stall):

* every command is clamped to the configured angle limits and rate-limited to ``max_step_deg``
  per command, in whole board degrees (the boards accept nothing else; NOTES.md item 9);
* a watchdog thread notices when no command arrives for ``watchdog_s``: it re-sends the last safe
  command (the servos hold), counts and reports the stall, and keeps holding until commands resume;
* :meth:`ServoDriver.close` ramps to the safe pose at the rate limit; use the driver as a context
  manager (or in ``try/finally``) so that exceptions and signals end at the safe pose too
  (:func:`softtripod.hardware.robot_loop.run_robot` turns SIGINT/SIGTERM into a clean stop);
* nothing fails silently: every failed write (from the loop, the watchdog or the ramp of
  :meth:`ServoDriver.close`) is counted in ``write_failures`` and kept in ``link_error``;
  ``safe_pose_sent`` says whether the closing ramp was written; MegaPi commands the board did not
  answer are counted (``unanswered``, ``replies_missing``).

Angle mapping per servo i (:mod:`softtripod.model.angles`: u from the kit's rest pose, positive
with the arm tip up): ``board_deg = floor(offset_deg[i] + sign[i] * degrees(u_i))``. With the
default calibration (offset ``REST_SERVO_DEG`` = 93.257, sign +1) this is SOFA's kit mapping
``floor(degrees(angleIn)) + 179`` (:func:`~softtripod.model.angles.servo_deg_from_u`): u = 0 is
board degree 93, the limits 63 and 177, and the MegaPi takes the same degrees. The floor acts on
board degrees, so with sign -1 (a horn mounted the other way round) a command is rounded up in u:
board degree b holds u = offset_deg - b degrees, the upper end of the commands that map to it
(with sign +1, the lower end). Either way :func:`rad_from_board` gives the angle the servo holds.
"""

from __future__ import annotations

import enum
import math
import threading
import time
from typing import Callable

import numpy as np
import serial

from .._validation import as_vector
from ..errors import HardwareTimeout, NotResetError, SofttripodError
from ..model.angles import _FLOOR_EPS_DEG
from .config import ServoDriverConfig
from .protocols import MEGAPI_ACK

#: How long close() waits for a MegaPi's replies to the safe-pose ramp before it reports them missing, s.
SAFE_POSE_REPLY_WAIT_S = 0.25

__all__ = ["DriverState", "SerialLinkError", "ServoDriver", "board_from_rad", "whole_board_from_rad",
           "rad_from_board"]


class SerialLinkError(SofttripodError, ConnectionError):
    """The serial port cannot be opened or written (unplugged board, wrong path or URL)."""


class DriverState(enum.Enum):
    """Connection state of a :class:`ServoDriver`."""

    CLOSED = "closed"
    OPEN = "open"
    STALLED = "stalled"


def board_from_rad(u_rad, offset_deg, sign) -> np.ndarray:
    """Board degrees (unrounded) of package angles: ``offset_deg + sign * degrees(u)``.

    Parameters
    ----------
    u_rad : array_like, shape (..., 3)
        Package servo angles, rad from the kit's rest pose (:mod:`softtripod.model.angles`).
    offset_deg : array_like, shape (3,)
        Unrounded board degrees of the rest pose (default calibration: ``REST_SERVO_DEG``).
    sign : array_like, shape (3,)
        +1 or -1 per servo: board degrees per degree of u (+1 by default).
    """
    return np.asarray(offset_deg, float) + np.asarray(sign, float) * np.degrees(np.asarray(u_rad, float))


def whole_board_from_rad(u_rad, offset_deg, sign) -> np.ndarray:
    """Whole board degrees a command is sent as: the floor of :func:`board_from_rad` (float array).

    With ``offset_deg = REST_SERVO_DEG`` and ``sign = +1`` this equals
    :func:`softtripod.model.angles.servo_deg_from_u` exactly (SOFA's ``floor(deg) + 179``); with
    sign -1 the floor on board degrees rounds u up (see the module's notes).

    Parameters
    ----------
    u_rad : array_like, shape (..., 3)
        Package servo angles, rad from the kit's rest pose.
    offset_deg, sign : array_like, shape (3,)
        The calibration, as in :func:`board_from_rad`.
    """
    return np.floor(board_from_rad(u_rad, offset_deg, sign) + _FLOOR_EPS_DEG)


def rad_from_board(board_deg, offset_deg, sign) -> np.ndarray:
    """Inverse of :func:`board_from_rad`: package angles (rad) of board degrees.

    Of a whole board degree, the angle the servo holds there; with the default calibration
    :func:`softtripod.model.angles.u_from_servo_deg` (byte 93 holds radians(93 - 93.257)).

    Parameters
    ----------
    board_deg : array_like, shape (..., 3)
        Board degrees.
    offset_deg : array_like, shape (3,)
        Unrounded board degrees of the rest pose.
    sign : array_like, shape (3,)
        +1 or -1 per servo.
    """
    return np.radians((np.asarray(board_deg, float) - np.asarray(offset_deg, float))
                      / np.asarray(sign, float))


class ServoDriver:
    """Safe servo commands over a serial port or pyserial URL.

    Parameters
    ----------
    config : ServoDriverConfig
        Protocol, endpoint, mapping and limits.
    on_stall : callable or None
        Called from the watchdog thread as ``on_stall(seconds_since_last_command)`` when a stall
        starts; keep it short, the watchdog waits for it.

    Attributes
    ----------
    commands_sent, commands_limited, watchdog_trips, acks_received : int
        Frames written; commands changed by the limits; stalls; MegaPi "ok" replies read.
    write_failures : int
        Writes that failed or timed out (the link is then considered lost).
    link_error : str or None
        Why the first write failed; None while the link works.
    safe_pose_sent : bool or None
        After :meth:`close`: whether the ramp to the safe pose was written and drained without
        error (None before close). True means the bytes left this side of the link.
    unanswered : int
        MegaPi: commands written since the board's last reply (0 for the kit, which never
        replies).

    Notes
    -----
    ``open()`` first, then ``send()`` at the loop's rate; ``close()`` (idempotent) ramps to the safe
    pose and releases the port. ``send()`` before ``open()`` raises :class:`NotResetError`.
    """

    def __init__(self, config: ServoDriverConfig, on_stall: Callable[[float], None] | None = None):
        self.config = config
        self.on_stall = on_stall
        self._port = None
        self._lock = threading.RLock()  # one writer at a time: the loop or the watchdog
        self._stop = threading.Event()
        self._watchdog = None
        self._state = DriverState.CLOSED
        self._last_board = None
        self._last_send = 0.0
        self.commands_sent = 0
        self.commands_limited = 0
        self.watchdog_trips = 0
        self.acks_received = 0
        self.write_failures = 0
        self.link_error: str | None = None
        self.safe_pose_sent: bool | None = None
        self.unanswered = 0
        self._ack_tail = b""

    # ----------------------------------------------------------------- properties
    @property
    def state(self) -> DriverState:
        """:class:`DriverState` now."""
        return self._state

    @property
    def stalled(self) -> bool:
        """True while the watchdog holds because commands stopped."""
        return self._state is DriverState.STALLED

    @property
    def last_board_deg(self) -> np.ndarray:
        """Whole board degrees of the last frame written, (3,)."""
        self._require_open()
        return self._last_board.astype(float)

    @property
    def written_board(self) -> np.ndarray | None:
        """Whole board degrees of the last frame written, (3,), without a copy (None before the
        first): each write replaces the array and never changes it, so it may be kept, but must
        not be modified. For the live view, which takes it every cycle."""
        return self._last_board

    @property
    def last_written_deg(self) -> list[float] | None:
        """Board degrees of the last frame written without error, open or closed (None: none)."""
        return None if self._last_board is None else self._last_board.astype(float).tolist()

    @property
    def replies_missing(self) -> int:
        """MegaPi: commands written whose three "ok" replies have not (all) arrived (0: kit)."""
        if self.config.protocol != "megapi":
            return 0
        return max(0, self.commands_sent - self.acks_received // 3)

    @property
    def board_silent(self) -> bool:
        """MegaPi: the board left more than ``config.max_unanswered`` commands in a row
        unanswered (never with ``max_unanswered = 0``)."""
        limit = self.config.max_unanswered
        return self.config.protocol == "megapi" and limit > 0 and self.unanswered > limit

    @property
    def last_command_rad(self) -> np.ndarray:
        """Package angles (rad) of the last frame written (after limits and rounding), (3,)."""
        self._require_open()
        return rad_from_board(self._last_board, self.config.offset_deg, self.config.sign)

    # ----------------------------------------------------------------- lifecycle
    def open(self) -> np.ndarray:
        """Open the port, move to the safe pose (one frame) and start the watchdog.

        Returns
        -------
        ndarray, shape (3,)
            The safe pose sent, rad.

        Raises
        ------
        SerialLinkError
            The endpoint cannot be opened.
        """
        cfg = self.config
        if self._state is not DriverState.CLOSED:
            return self.last_command_rad
        if not cfg.endpoint:
            raise SerialLinkError("The 'endpoint' parameter of ServoDriverConfig must name a serial "
                                  "port or a pyserial URL; got ''")
        self._protocol = cfg.board_protocol()
        off, sgn = np.asarray(cfg.offset_deg, float), np.asarray(cfg.sign, float)
        # The limits go through the same floor as every command, so that clamping whole board
        # degrees to these ends equals sending floor(mapping(clip(u, limits))): 63 and 177 by default.
        ends = np.stack([whole_board_from_rad(math.radians(v), off, sgn) for v in cfg.limits_deg])
        self._board_min = np.maximum(ends.min(axis=0), self._protocol.min_deg)
        self._board_max = np.minimum(ends.max(axis=0), self._protocol.max_deg)
        self._max_step = float(math.floor(cfg.max_step_deg + 1e-9))
        try:
            self._port = serial.serial_for_url(cfg.endpoint, baudrate=cfg.baudrate, timeout=0,
                                               write_timeout=cfg.write_timeout_s)
        except (serial.SerialException, ValueError, OSError) as exc:
            raise SerialLinkError(f"cannot open servo endpoint {cfg.endpoint!r}: {exc}") from exc
        safe = self._board_of(np.radians(cfg.safe_pose_deg))
        self.safe_pose_sent = None
        self._last_board = safe
        self._state = DriverState.OPEN
        self._write(safe)
        self._stop.clear()
        self._watchdog = threading.Thread(target=self._watch, name="servo-watchdog", daemon=True)
        self._watchdog.start()
        return self.last_command_rad

    def close(self) -> None:
        """Ramp to the safe pose at the rate limit, stop the watchdog and close the port.

        Never raises on a broken link (it runs on every exit path): a failed ramp is recorded in
        ``safe_pose_sent = False``, ``write_failures`` and ``link_error``. Safe to call twice.
        """
        if self._state is DriverState.CLOSED:
            return
        self._stop.set()
        if self._watchdog is not None and self._watchdog is not threading.current_thread():
            self._watchdog.join(timeout=2.0)
        try:
            self.go_safe()
            self.safe_pose_sent = True
        except SofttripodError:
            self.safe_pose_sent = False  # the failure is in write_failures and link_error
        finally:
            self._state = DriverState.CLOSED
            try:
                self._port.close()
            except (serial.SerialException, OSError):
                pass

    def move_to(self, u_rad) -> np.ndarray:
        """Move to ``u_rad`` in rate-limited steps ``ramp_period_s`` apart (blocking).

        Parameters
        ----------
        u_rad : array_like, shape (3,)
            Target package angles, rad (clamped to the limits).

        Returns
        -------
        ndarray, shape (3,)
            The angles reached (whole degrees inside the limits), rad.
        """
        self._require_open()
        target = as_vector(u_rad, "u_rad", "ServoDriver.move_to", size=3)
        goal = self._board_of(target)
        span = float(np.max(np.abs(goal - self._last_board)))
        for _ in range(int(math.ceil(span / self._max_step)) + 1):
            with self._lock:
                board = self._limited(target)
                self._write(board)
                if self._state is DriverState.STALLED:
                    self._state = DriverState.OPEN
            if np.array_equal(board, goal):
                break
            time.sleep(self.config.ramp_period_s)
        return self.last_command_rad

    def go_safe(self) -> np.ndarray:
        """Move to the safe pose now (:meth:`move_to`) and drain the port before returning.

        Returns
        -------
        ndarray, shape (3,)
            The safe pose reached, rad.
        """
        reached = self.move_to(np.radians(self.config.safe_pose_deg))
        try:
            self._port.flush()  # the safe pose must leave before the port closes
        except (serial.SerialException, OSError) as exc:
            raise self._failed(SerialLinkError(
                f"servo endpoint {self.config.endpoint!r}: drain failed: {exc}")) from exc
        self._await_replies(SAFE_POSE_REPLY_WAIT_S)
        return reached

    def _await_replies(self, timeout_s: float) -> None:
        """MegaPi: read replies until every command written is answered or ``timeout_s`` passes.

        The board answers the last frames of the ramp after they left this side; without the wait
        a loaded machine reports them missing although the board took them.
        """
        if self.config.protocol != "megapi":
            return
        deadline = time.monotonic() + timeout_s
        while True:
            self._drain_replies()
            if self.replies_missing == 0 or time.monotonic() >= deadline:
                return
            time.sleep(0.002)

    def __enter__(self) -> "ServoDriver":
        self.open()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    # ----------------------------------------------------------------- commands
    def send(self, u_rad) -> np.ndarray:
        """Write one command: clamp to the limits, floor to whole board degrees, rate-limit.

        Parameters
        ----------
        u_rad : array_like, shape (3,)
            Package servo angles, rad from the kit's rest pose (:mod:`softtripod.model.angles`).

        Returns
        -------
        ndarray, shape (3,)
            The angles actually commanded (rad), after limits and the floor: what the servos hold.

        Raises
        ------
        NotResetError
            Before :meth:`open` (or after :meth:`close`).
        ShapeError, NonFiniteError
            Bad command; nothing is written and the servos keep the last command.
        SerialLinkError, HardwareTimeout
            The write failed or timed out.
        """
        self._require_open()
        u = as_vector(u_rad, "u_rad", "ServoDriver.send", size=3)
        with self._lock:
            board = self._limited(u)
            if not np.array_equal(board, self._board_of_unlimited(u)):
                self.commands_limited += 1  # clamped to the limits or rate-limited
            self._write(board)
            if self._state is DriverState.STALLED:
                self._state = DriverState.OPEN
        return self.last_command_rad

    def hold(self) -> np.ndarray:
        """Re-send the last command (keeps the watchdog quiet while the loop waits on purpose).

        Returns
        -------
        ndarray, shape (3,)
            The held angles, rad.
        """
        self._require_open()
        self._write(self._last_board)
        return self.last_command_rad

    # ----------------------------------------------------------------- internals
    def _require_open(self) -> None:
        if self._state is DriverState.CLOSED:
            raise NotResetError("ServoDriver.send() called before open() (or after close())")

    def _board_of_unlimited(self, u_rad) -> np.ndarray:
        return whole_board_from_rad(u_rad, self.config.offset_deg, self.config.sign)

    def _board_of(self, u_rad) -> np.ndarray:
        return np.clip(self._board_of_unlimited(u_rad), self._board_min, self._board_max)

    def _limited(self, u_rad) -> np.ndarray:
        board = self._board_of(u_rad)
        last = self._last_board
        return np.clip(board, last - self._max_step, last + self._max_step)

    def _write(self, board: np.ndarray) -> None:
        frame = self._protocol.encode(board)
        with self._lock:
            try:
                # No flush() here: on POSIX it is tcdrain(), which blocks until the other end has
                # taken the bytes (a whole scheduling slice of the board's process on a pty); the
                # kernel sends queued bytes anyway. go_safe() drains once at the end.
                self._port.write(frame)
            except serial.SerialTimeoutException as exc:
                raise self._failed(HardwareTimeout(
                    f"servo endpoint {self.config.endpoint!r}: write timed out after "
                    f"{self.config.write_timeout_s} s")) from exc
            except (serial.SerialException, OSError) as exc:
                raise self._failed(SerialLinkError(
                    f"servo endpoint {self.config.endpoint!r}: write failed: {exc}")) from exc
            self._last_board = np.asarray(board, dtype=float).copy()
            self._last_send = time.monotonic()
            self.commands_sent += 1
            if self.config.protocol == "megapi":
                self.unanswered += 1  # the kit's board never replies: nothing to count there
            self._drain_replies()

    def _failed(self, exc: SofttripodError) -> SofttripodError:
        """Count a failed write and keep the first reason; returns ``exc`` to raise."""
        self.write_failures += 1
        if self.link_error is None:
            self.link_error = str(exc)
        return exc

    def _drain_replies(self) -> None:
        """Read (without waiting) what the board sent back; count MegaPi "ok" replies."""
        try:
            data = self._port.read(4096)
        except (serial.SerialException, OSError):
            return
        if data and self.config.protocol == "megapi":
            text = self._ack_tail + data
            acks = text.count(MEGAPI_ACK)
            self.acks_received += acks
            if acks:
                self.unanswered = 0
            self._ack_tail = text[-(len(MEGAPI_ACK) - 1):]

    def _watch(self) -> None:
        period = self.config.watchdog_s
        while not self._stop.wait(period / 4.0):
            # Decide and write under the lock, so that a command arriving meanwhile is never
            # followed by a stale stall flag.
            with self._lock:
                idle = time.monotonic() - self._last_send
                if idle < period:
                    continue
                starting = self._state is DriverState.OPEN
                try:
                    self._write(self._last_board)
                except SofttripodError:
                    return  # counted in write_failures and link_error: the loop reads them
                if starting:
                    self._state = DriverState.STALLED
                    self.watchdog_trips += 1
            if starting and self.on_stall is not None:
                self.on_stall(idle)
