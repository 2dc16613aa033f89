"""A replica of the servos that estimates the angle applied at each capture time.

The controller needs ``u_applied``, the servo angle actually applied when the measurement was
captured (NOTES.md erratum 8). A hobby servo reports nothing back, so the loop runs a model of the
servos (:class:`softtripod.simulation.servo.ServoModel` with
:meth:`~softtripod.simulation.servo.ServoConfig.replica`'s settings: limits, rate and lag, without
the whole-degree grid and dead band, whose rounding the estimate of d absorbs, NOTES.md item 9) fed
the commands it wrote, each delayed by the command latency, and reads the model at the capture time
of every frame. This is the same estimate a simulated loop makes, so the controller sees the same
signals on the robot as in simulation.
"""

from __future__ import annotations

import collections

import numpy as np

from .._validation import as_vector, check_nonnegative
from ..errors import NotResetError

__all__ = ["ServoReplica"]


class ServoReplica:
    """Commands in (with their write times), estimated applied angles out.

    Parameters
    ----------
    servo_model : object
        A servo model with ``reset(u0)`` and ``step(command_rad, dt) -> applied rad (3,)``
        (:class:`softtripod.simulation.servo.ServoModel`).
    latency_s : float
        Delay between a command's write and its effect on the servo, s.
    max_dt_s : float
        Longest single step given to the model, s (long gaps are cut into steps this long).

    Notes
    -----
    ``reset(u0, t0)``, then ``command(u, t)`` after each write and ``applied_at(t)`` at each
    capture time; times in s on one clock, ``applied_at`` times non-decreasing.
    """

    def __init__(self, servo_model, latency_s: float = 0.0, max_dt_s: float = 0.002):
        self.servo_model = servo_model
        self.latency_s = latency_s
        self.max_dt_s = max_dt_s
        self._time = None

    def reset(self, u0, t0: float = 0.0) -> np.ndarray:
        """Start at rest at angles ``u0`` (rad, (3,)) at time ``t0`` (s); returns the applied angles.

        Parameters
        ----------
        u0 : array_like, shape (3,)
            Applied (and commanded) angles at ``t0``, rad.
        t0 : float
            Start time, s.
        """
        self._latency = check_nonnegative(self.latency_s, "latency_s", "ServoReplica")
        self._max_dt = check_nonnegative(self.max_dt_s, "max_dt_s", "ServoReplica") or 0.002
        u0 = as_vector(u0, "u0", "ServoReplica.reset", size=3)
        applied = self.servo_model.reset(u0)
        self._applied = np.array(u0 if applied is None else applied, dtype=float)
        self._command = u0.copy()
        self._pending = collections.deque()
        self._time = float(t0)
        return self._applied.copy()

    def command(self, u_rad, t: float) -> None:
        """Record a command written at time ``t`` (s); it acts at ``t + latency_s``.

        Parameters
        ----------
        u_rad : array_like, shape (3,)
            The command as written (after the driver's limits), rad.
        t : float
            Write time, s.
        """
        if self._time is None:
            raise NotResetError("ServoReplica.command() called before reset()")
        self._pending.append((float(t) + self._latency,
                              as_vector(u_rad, "u_rad", "ServoReplica.command", size=3)))

    def applied_at(self, t: float) -> np.ndarray:
        """Estimated applied angles at time ``t`` (s), rad (3,); advances the model to ``t``.

        Parameters
        ----------
        t : float
            Capture time, s; a time before the replica's clock returns the current estimate.
        """
        if self._time is None:
            raise NotResetError("ServoReplica.applied_at() called before reset()")
        t = float(t)
        pending = self._pending
        while pending and pending[0][0] <= t:
            t_eff, u = pending.popleft()
            self._advance(t_eff)
            self._command = u
        self._advance(t)
        return self._applied.copy()

    def _advance(self, t: float) -> None:
        remaining = t - self._time
        while remaining > 1e-12:
            dt = min(self._max_dt, remaining)
            self._applied = np.asarray(self.servo_model.step(self._command, dt), dtype=float)
            remaining -= dt
        if t > self._time:
            self._time = t
