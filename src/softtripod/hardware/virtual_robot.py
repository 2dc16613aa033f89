"""A virtual robot: board degrees in (from the servo-board emulator), markers out (to the NatNet emulator).

:class:`VirtualRobot` maps each received board-degree triple back to package angles, the angles
the servos hold there (``u = radians((board - offset_deg) / sign)``, with the default calibration
:func:`softtripod.model.angles.u_from_servo_deg`: byte 93 is u = radians(93 - 93.257), the kit's
rest pose), moves a servo model towards them and integrates a
simulated plant (:class:`softtripod.simulation.plant.Plant`) in wall-clock time, in steps of
``dt_s``. After :meth:`VirtualRobot.start` a background thread integrates and :meth:`markers`
returns the latest snapshot at once, so that a plant slower than real time (the FEM tripod on a
busy machine) never stalls the capture stream: frames keep flowing at their rate and the plant
falls behind, which :attr:`VirtualRobot.lag_s` reports (the catch-up per integration burst is
capped at ``max_catch_up_s``). If the plant fails (e.g. ``SimulationDiverged``), the thread stops,
the markers freeze at the last state and :attr:`VirtualRobot.error` holds the exception. Each
command acts from the middle of the integration step it arrived in (a burst of steps after a
late wake-up uses, step by step, the commands that had arrived by then). Without
the thread, :meth:`markers` integrates up to now itself.
"""

from __future__ import annotations

import collections
import threading
import time

import numpy as np

from .._validation import as_vector, check_positive
from ..errors import NotResetError
from ..model.angles import REST_SERVO_DEG
from .servo_driver import rad_from_board

__all__ = ["VirtualRobot"]


class VirtualRobot:
    """Servo model + plant, driven in real time by board commands.

    Parameters
    ----------
    plant : softtripod.simulation.plant.Plant
        The simulated robot (mm, rad, s).
    servo_model : softtripod.simulation.servo.ServoModel
        The servos between the board and the plant (rate, lag). The board hands over whole board
        degrees already, mapped here to the angles they hold; give the model
        ``resolution_rad = 0`` so that it holds exactly those (its default whole-degree grid is
        the default calibration's, on which those angles already lie).
    offset_deg : array_like, shape (3,)
        Unrounded board degrees of the rest pose u = 0 (the driver's mapping; default
        ``REST_SERVO_DEG``, 93.257, of :mod:`softtripod.model.angles`).
    sign : array_like, shape (3,)
        +1 or -1 per servo: board degrees per degree of u (the driver's mapping; default +1).
    dt_s : float
        Integration step, s.
    max_catch_up_s : float
        Most simulated time added per marker request, s.

    Notes
    -----
    ``reset(u0)``, optionally ``start()``; then ``command(board_deg)`` and ``markers(t)`` from any
    thread; ``stop()`` ends the integration thread.
    """

    def __init__(self, plant, servo_model, offset_deg=(REST_SERVO_DEG,) * 3, sign=(1, 1, 1),
                 dt_s: float = 0.001, max_catch_up_s: float = 0.1):
        self.plant = plant
        self.servo_model = servo_model
        self.offset_deg = offset_deg
        self.sign = sign
        self.dt_s = dt_s
        self.max_catch_up_s = max_catch_up_s
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        self._wall = None
        self.commands_received = 0
        self.lag_s = 0.0
        self.error = None

    def reset(self, u0=None) -> np.ndarray:
        """Put servos and plant at rest at ``u0`` (rad, (3,), default zeros: the kit's rest pose); returns P (mm, (3,)).

        Parameters
        ----------
        u0 : array_like or None
            Initial package angles, rad.
        """
        self._dt = check_positive(self.dt_s, "dt_s", "VirtualRobot")
        self._cap = check_positive(self.max_catch_up_s, "max_catch_up_s", "VirtualRobot")
        self._offset = as_vector(self.offset_deg, "offset_deg", "VirtualRobot", size=3)
        self._sign = as_vector(self.sign, "sign", "VirtualRobot", size=3)
        u0 = np.zeros(3) if u0 is None else as_vector(u0, "u0", "VirtualRobot.reset", size=3)
        with self._lock:
            # One throwaway step compiles the plant's and the servo's kernels (numba: seconds on a
            # busy machine) before the clock starts; otherwise the first steps would freeze the
            # plant while the capture streams and the controller acts.
            self.plant.reset(self.servo_model.reset(u0))
            self.plant.step(self.servo_model.step(u0, self._dt), self._dt)
            self._command = u0.copy()
            self._acting = u0.copy()
            self._pending = collections.deque()
            self._applied = np.asarray(self.servo_model.reset(u0), dtype=float)
            P = np.asarray(self.plant.reset(self._applied), dtype=float)
            self._markers = np.asarray(self.plant.markers(), dtype=float)
            self._wall = time.monotonic()
            self._markers_wall = self._served_wall = self._wall
            self._sim_time = 0.0
        return P

    def command(self, board_deg) -> None:
        """Receive one board-degree triple (the servo-board emulator's callback).

        Parameters
        ----------
        board_deg : array_like, shape (3,)
            Board degrees as the board applies them.
        """
        if self._wall is None:
            raise NotResetError("VirtualRobot.command() called before reset()")
        u = rad_from_board(as_vector(board_deg, "board_deg", "VirtualRobot.command", size=3),
                           self._offset, self._sign)
        with self._lock:
            if self._thread is None and self.error is None:
                self._advance()
            self._command = u
            # Applied from its arrival on (see _advance), not from the start of the integration
            # burst that follows: bursts come late when the machine is busy.
            self._pending.append((time.monotonic(), u))
            self.commands_received += 1

    def markers(self, t: float | None = None) -> np.ndarray:
        """The three markers now (robot frame, mm, (3, 3)); ``t`` is ignored (wall clock rules).

        Parameters
        ----------
        t : float or None
            The caller's time, s (unused: the robot runs on the wall clock).
        """
        if self._wall is None:
            raise NotResetError("VirtualRobot.markers() called before reset()")
        with self._lock:
            if self._thread is None and self.error is None:
                self._advance()
            self._served_wall = self._markers_wall
            return self._markers.copy()

    def markers_time(self) -> float:
        """The monotonic time, s, that the markers last returned by :meth:`markers` show (the
        end of the integration step they come from: up to a step, or a late wake-up, ago)."""
        with self._lock:
            return self._served_wall

    def start(self) -> "VirtualRobot":
        """Integrate in a background thread from now on (after :meth:`reset`); returns self."""
        if self._wall is None:
            raise NotResetError("VirtualRobot.start() called before reset()")
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="virtual-robot", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the integration thread (idempotent)."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join(timeout=5.0)
            self._thread = None

    def _run(self) -> None:
        pause = min(self._dt, 0.002)
        while not self._stop.wait(pause):
            try:
                self._advance()
            except Exception as exc:  # noqa: BLE001 - keep serving the last state, report why
                self.error = exc
                return

    @property
    def applied_rad(self) -> np.ndarray:
        """Servo angles applied now, rad, (3,)."""
        with self._lock:
            return self._applied.copy()

    @property
    def command_rad(self) -> np.ndarray:
        """The last received command, rad, (3,)."""
        with self._lock:
            return self._command.copy()

    @property
    def position(self) -> np.ndarray:
        """True P at the last update, mm, (3,)."""
        with self._lock:
            return self._markers.mean(axis=0)

    def _acting_at(self, wall: float) -> np.ndarray:
        """The newest command received by the monotonic time ``wall``, s (under the lock)."""
        pending = self._pending
        while pending and pending[0][0] <= wall:
            self._acting = pending.popleft()[1]
        return self._acting

    def _advance(self) -> None:
        """Integrate up to now (capped); the plant is touched by one thread at a time."""
        now = time.monotonic()
        due = now - self._wall
        self._wall = now
        todo = min(due, self._cap)
        self.lag_s += due - todo
        n = int(todo / self._dt)
        self._sim_time += n * self._dt
        self._wall -= todo - n * self._dt  # carry the remainder into the next call
        threaded = self._thread is not None and threading.current_thread() is self._thread
        end = self._wall   # the wall time the state reaches after the n steps
        for i in range(n):
            # the command that had arrived by the middle of this step
            middle = end - (n - i - 0.5) * self._dt
            if threaded:
                with self._lock:
                    command = self._acting_at(middle)
            else:
                command = self._acting_at(middle)
            applied = np.asarray(self.servo_model.step(command, self._dt), dtype=float)
            self.plant.step(applied, self._dt)
            if threaded:
                with self._lock:
                    self._applied = applied
            else:
                self._applied = applied
        if n:
            markers = np.asarray(self.plant.markers(), dtype=float)
            if threaded:
                with self._lock:
                    self._markers, self._markers_wall = markers, end
            else:
                self._markers, self._markers_wall = markers, end
