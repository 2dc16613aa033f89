"""Reference signals P_r(t) with their first two derivatives (mm, mm/s, mm/s^2).

``evaluate(t)`` returns a (3, 3) array whose rows are P_r, P_r', P_r'' at ``t`` (s), the ``ref``
argument of :meth:`softtripod.control.base.Controller.step`; ``evaluate_many(t)`` is the vectorised
form, (N, 3, 3).
"""

from __future__ import annotations

import abc
import math

import numpy as np

from .._validation import as_array, as_vector, check_nonnegative
from ..errors import ParameterError

__all__ = ["Reference", "ConstantReference", "StepReference", "PaperTrajectory",
           "PAPER_TRAJECTORY_OFFSET_MM"]

#: Offsets of the paper's trajectory (Section VII-B-5), mm.
PAPER_TRAJECTORY_OFFSET_MM = (-10.0, 20.0, 10.0)


class Reference(abc.ABC):
    """A reference trajectory for P (robot frame, mm)."""

    def evaluate(self, t: float) -> np.ndarray:
        """Rows P_r (mm), P_r' (mm/s), P_r'' (mm/s^2) at time ``t`` (s); shape (3, 3)."""
        return self.evaluate_many(np.array([float(t)]))[0]

    @abc.abstractmethod
    def evaluate_many(self, t) -> np.ndarray:
        """Vectorised :meth:`evaluate`: ``t`` (N,) in s -> (N, 3, 3)."""

    def step_times(self) -> tuple[float, ...] | None:
        """Times (s) at which a set-point changes, or None for a continuously moving reference."""
        return None

    def shifted(self, offset_mm) -> "Reference":
        """The same reference moved by ``offset_mm`` (mm, (3,)): used for targets relative to P(0)."""
        return _Shifted(self, as_vector(offset_mm, "offset_mm", f"{type(self).__name__}.shifted", 3))


class _Shifted(Reference):
    def __init__(self, base: Reference, offset: np.ndarray):
        self._base, self._offset = base, offset

    def evaluate_many(self, t) -> np.ndarray:
        out = self._base.evaluate_many(t)
        out[:, 0] += self._offset
        return out

    def step_times(self):
        return self._base.step_times()


def _times(t, owner: str) -> np.ndarray:
    return as_array(t, "t", owner, (None,))


class ConstantReference(Reference):
    """P_r(t) = ``point_mm`` for all t.

    Parameters
    ----------
    point_mm : array_like, shape (3,)
        The set-point, mm.
    """

    def __init__(self, point_mm):
        self.point_mm = as_vector(point_mm, "point_mm", "ConstantReference", 3)

    def evaluate_many(self, t) -> np.ndarray:
        """Vectorised evaluation: ``t`` (N,) in s -> (N, 3, 3); derivatives are zero."""
        t = _times(t, "ConstantReference.evaluate_many")
        out = np.zeros((t.size, 3, 3))
        out[:, 0] = self.point_mm
        return out

    def step_times(self) -> tuple[float, ...]:
        """No set-point change: ()."""
        return ()


def _min_jerk(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic 10 s^3 - 15 s^4 + 6 s^5 on [0, 1] and its first two derivatives in s."""
    s = np.clip(s, 0.0, 1.0)
    return (s ** 3 * (10 - 15 * s + 6 * s ** 2),
            30 * s ** 2 * (1 - s) ** 2,
            60 * s * (1 - s) * (1 - 2 * s))


class StepReference(Reference):
    """Piecewise-constant set-points, optionally smoothed by a minimum-jerk transition.

    Parameters
    ----------
    steps : sequence of (time_s, point_mm)
        From ``time_s`` on (s, increasing, >= 0) the set-point is ``point_mm`` (mm, (3,)).
    initial_mm : array_like, shape (3,), optional
        Set-point before the first step (default: the first step's point).
    smoothing_s : float
        Duration of each transition, s (>= 0; 0 = ideal step with zero derivatives). A smoothed
        transition follows 10 s^3 - 15 s^4 + 6 s^5 of s = (t - time_s) / smoothing_s, so P_r' and
        P_r'' are continuous and the feed-forward P_r'' of the law (10) stays bounded.
    """

    def __init__(self, steps, initial_mm=None, smoothing_s: float = 0.0):
        owner = "StepReference"
        steps = list(steps)
        if not steps:
            raise ParameterError(f"The 'steps' parameter of {owner} must hold at least one (time_s, point_mm)")
        times, points = [], []
        for i, item in enumerate(steps):
            try:
                time_s, point = item
            except (TypeError, ValueError) as exc:
                raise ParameterError(f"The 'steps' parameter of {owner} must hold (time_s, point_mm) "
                                 f"pairs; item {i} is {item!r}") from exc
            times.append(check_nonnegative(time_s, f"steps[{i}].time_s", owner))
            points.append(as_vector(point, f"steps[{i}].point_mm", owner, 3))
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ParameterError(f"The 'steps' parameter of {owner} must have increasing times; got {times!r}")
        self.times_s = np.array(times)
        self.points_mm = np.array(points)
        self.initial_mm = (self.points_mm[0].copy() if initial_mm is None
                           else as_vector(initial_mm, "initial_mm", owner, 3))
        self.smoothing_s = check_nonnegative(smoothing_s, "smoothing_s", owner)
        if self.smoothing_s > 0 and np.any(np.diff(self.times_s) < self.smoothing_s):
            raise ParameterError(f"The 'smoothing_s' parameter of {owner} must not exceed the interval "
                             f"between steps; got {self.smoothing_s!r}")

    def evaluate_many(self, t) -> np.ndarray:
        """Vectorised evaluation: ``t`` (N,) in s -> (N, 3, 3)."""
        t = _times(t, "StepReference.evaluate_many")
        out = np.zeros((t.size, 3, 3))
        out[:, 0] = self.initial_mm
        previous = self.initial_mm
        for time_s, point in zip(self.times_s, self.points_mm):
            jump = point - previous
            if self.smoothing_s == 0:
                out[t >= time_s, 0] = point
            else:
                T = self.smoothing_s
                s, ds, dds = _min_jerk((t - time_s) / T)
                active = t >= time_s
                out[active, 0] = previous + s[active, None] * jump
                out[active, 1] = ds[active, None] * jump / T
                out[active, 2] = dds[active, None] * jump / T ** 2
            previous = point
        return out

    def step_times(self) -> tuple[float, ...]:
        """The step times, s (those that change the set-point)."""
        previous, times = self.initial_mm, []
        for time_s, point in zip(self.times_s, self.points_mm):
            if np.any(point != previous):
                times.append(float(time_s))
            previous = point
        return tuple(times)


class PaperTrajectory(Reference):
    """The paper's 3-D sinusoid (Section VII-B-5), with every constant configurable.

    P_r,i(t) = offset_i + amplitude_i sin(frequency_i t + phase_i); the defaults give the paper's
    (10 sin 0.5t - 10, 10 cos 0.6t + 20, 10 sin 0.8t + 10) mm.

    Parameters
    ----------
    offset_mm : array_like, shape (3,)
        Centre, mm; default (-10, 20, 10).
    amplitude_mm : array_like, shape (3,)
        Amplitudes, mm; default (10, 10, 10).
    frequency_rad_s : array_like, shape (3,)
        Angular frequencies, rad/s; default (0.5, 0.6, 0.8).
    phase_rad : array_like, shape (3,)
        Phases, rad; default (0, pi/2, 0) (the cosine on y).
    start_s : float
        Time origin of the sinusoid, s: P_r(t) uses t - start_s.
    """

    def __init__(self, offset_mm=PAPER_TRAJECTORY_OFFSET_MM, amplitude_mm=(10.0, 10.0, 10.0),
                 frequency_rad_s=(0.5, 0.6, 0.8), phase_rad=(0.0, math.pi / 2.0, 0.0),
                 start_s: float = 0.0):
        owner = "PaperTrajectory"
        self.offset_mm = as_vector(offset_mm, "offset_mm", owner, 3)
        self.amplitude_mm = as_vector(amplitude_mm, "amplitude_mm", owner, 3)
        self.frequency_rad_s = as_vector(frequency_rad_s, "frequency_rad_s", owner, 3)
        self.phase_rad = as_vector(phase_rad, "phase_rad", owner, 3)
        self.start_s = float(start_s)
        if not math.isfinite(self.start_s):
            raise ParameterError(f"The 'start_s' parameter of {owner} must be finite; got {start_s!r}")

    def evaluate_many(self, t) -> np.ndarray:
        """Vectorised evaluation: ``t`` (N,) in s -> (N, 3, 3)."""
        t = _times(t, "PaperTrajectory.evaluate_many") - self.start_s
        w, a = self.frequency_rad_s, self.amplitude_mm
        arg = t[:, None] * w + self.phase_rad
        out = np.empty((t.size, 3, 3))
        out[:, 0] = self.offset_mm + a * np.sin(arg)
        out[:, 1] = a * w * np.cos(arg)
        out[:, 2] = -a * w ** 2 * np.sin(arg)
        return out
