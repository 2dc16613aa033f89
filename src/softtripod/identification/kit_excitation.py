"""The excitation a kit's twin is calibrated from: a hold, steps, then multi-sines about the rest pose.

``softtripod robot CONFIG --excite`` plays :data:`TWIN_EXCITATION` open loop (the controller is
replaced by a :class:`SignalPlayer`; the driver's limits, rate limit, watchdog and safe pose all
apply) and logs it in the robot log format; ``softtripod calibrate`` fits the twin to that log.
The parts, in package degrees from the kit's rest pose (:mod:`softtripod.model.angles`):

1. ``hold_s`` at rest: the rest position of P (capture frame offset);
2. each servo alone steps up by ``step_deg`` and back (``step_hold_s`` each), then all three: the
   step responses carry the servo lag, the damping and the stiffness (E), and the three single
   steps fix the capture frame's rotation;
3. a multi-sine per servo (three sines of ``amplitude_deg`` at distinct frequencies from 0.7 to
   5.3 Hz, no shared or harmonic frequency) about ``centre_deg``, faded in and out over 0.5 s;
4. back to rest for ``hold_s``.

The fastest slope of the multi-sine, sum of 2 pi f a over a servo's sines, is 3.1 rad/s with the
defaults, a third of the SG90's 9.5 rad/s; the steps are rate-limited by the driver
(``max_step_deg`` per command). Every angle stays within ``[-amplitude-bound, centre + 3
amplitude]``, inside the kit's range (-30.1, +84.3) deg.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..control.base import Controller
from ..errors import ParameterError

__all__ = ["TwinExcitation", "TWIN_EXCITATION", "SignalPlayer"]

#: Multi-sine frequencies per servo, Hz: all distinct, no one a small-integer multiple of another.
_FREQUENCIES_HZ = ((0.7, 2.3, 4.1), (1.1, 2.9, 4.7), (1.7, 3.7, 5.3))


@dataclasses.dataclass(frozen=True)
class TwinExcitation:
    """Hold, steps and multi-sines (see the module docstring); angles in degrees, times in s.

    Parameters
    ----------
    hold_s : float
        Rest at the start and at the end, s.
    step_deg : float
        Height of the steps, degrees.
    step_hold_s : float
        How long each step is held up and then down, s.
    centre_deg : float
        Centre of the multi-sines, degrees.
    amplitude_deg : float
        Amplitude of each sine, degrees (three per servo).
    sines_s : float
        Length of the multi-sine part, s.
    frequencies_hz : 3 x 3 floats
        Row i: servo i's sine frequencies, Hz.
    """

    hold_s: float = 1.0
    step_deg: float = 10.0
    step_hold_s: float = 0.6
    centre_deg: float = 10.0
    amplitude_deg: float = 4.0
    sines_s: float = 8.0
    frequencies_hz: tuple = _FREQUENCIES_HZ

    def __post_init__(self):
        owner = "TwinExcitation"
        for name in ("hold_s", "step_hold_s", "sines_s", "step_deg", "amplitude_deg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(f"The '{name}' parameter of {owner} must be >= 0; got {value!r}")
        try:
            f = np.asarray(self.frequencies_hz, dtype=float)
        except (TypeError, ValueError):
            f = np.zeros(0)
        if f.ndim != 2 or f.shape[0] != 3 or not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise ParameterError(f"The 'frequencies_hz' parameter of {owner} must be 3 rows of "
                                 f"positive frequencies; got {self.frequencies_hz!r}")
        if not math.isfinite(self.centre_deg):
            raise ParameterError(f"The 'centre_deg' parameter of {owner} must be finite")

    @property
    def steps_s(self) -> float:
        """Length of the step part, s (four steps up and down)."""
        return 4 * 2 * self.step_hold_s

    @property
    def duration_s(self) -> float:
        """The whole signal, s."""
        return 2 * self.hold_s + self.steps_s + self.sines_s

    @property
    def range_deg(self) -> tuple[float, float]:
        """Bounds the signal cannot leave, degrees."""
        m = np.asarray(self.frequencies_hz).shape[1]
        low = min(0.0, self.centre_deg - m * self.amplitude_deg)
        high = max(self.step_deg, self.centre_deg + m * self.amplitude_deg)
        return low, high

    @property
    def max_slope_rad_s(self) -> float:
        """Fastest slope of the multi-sine part (fades aside), rad/s."""
        f = np.asarray(self.frequencies_hz, dtype=float)
        return float(np.max((2 * np.pi * f * math.radians(self.amplitude_deg)).sum(axis=1)))

    def check_within(self, limits_deg) -> None:
        """Raise ParameterError when the signal would leave ``limits_deg`` (min, max), degrees."""
        low, high = self.range_deg
        if low < limits_deg[0] or high > limits_deg[1]:
            raise ParameterError(f"the excitation spans [{low:g}, {high:g}] degrees, outside the "
                                 f"servo limits [{limits_deg[0]:g}, {limits_deg[1]:g}]")

    def degrees(self, t) -> np.ndarray:
        """Servo angles at times ``t`` (s): (3,) for a scalar, (N, 3) for an array; degrees."""
        t = np.asarray(t, dtype=float)
        scalar = t.ndim == 0
        t = np.atleast_1d(t)
        out = np.zeros((t.size, 3))
        s = t - self.hold_s
        in_steps = (s >= 0) & (s < self.steps_s)
        k = np.floor(np.where(in_steps, s, 0.0) / self.step_hold_s).astype(int)
        up = in_steps & (k % 2 == 0)
        which = k // 2                      # 0, 1, 2: one servo; 3: all three
        for i in range(3):
            out[:, i] += np.where(up & ((which == i) | (which == 3)), self.step_deg, 0.0)
        r = s - self.steps_s
        in_sines = (r >= 0) & (r < self.sines_s)
        fade = np.clip(np.minimum(r, self.sines_s - r) / 0.5, 0.0, 1.0)
        fade = np.where(in_sines, 0.5 - 0.5 * np.cos(np.pi * fade), 0.0)
        f = np.asarray(self.frequencies_hz, dtype=float)
        phases = 2 * np.pi * np.arange(f.shape[1]) / f.shape[1]
        for i in range(3):
            wave = self.amplitude_deg * np.sin(2 * np.pi * f[i][None, :] * r[:, None]
                                               + phases[None, :] + i).sum(axis=1)
            out[:, i] += fade * (self.centre_deg + wave)
        return out[0] if scalar else out

    def evaluate(self, t) -> np.ndarray:
        """Servo angles in rad from the rest pose at times ``t`` (s): (3,) or (N, 3)."""
        return np.radians(self.degrees(t))


#: The default excitation of ``robot --excite`` (about 16.8 s).
TWIN_EXCITATION = TwinExcitation()


class SignalPlayer(Controller):
    """An open-loop "controller" playing ``signal.evaluate(t)`` (rad) at the loop's time t (s).

    The loop's time starts at 0 with its first frame and keeps running through capture losses,
    so a reset (the loop resets after a loss) does not restart the signal.

    Parameters
    ----------
    signal : object
        Has ``evaluate(t) -> (3,)`` rad and ``duration_s``; after it ends, its last value holds.
    """

    def __init__(self, signal=TWIN_EXCITATION):
        self.signal = signal

    def reset(self, y0, t0: float = 0.0, u0=None) -> None:
        """Nothing to reset: the signal is a function of the loop's time."""

    def step(self, y, t: float, ref, u_applied) -> np.ndarray:
        """The signal's angles (rad) at the loop time ``t`` (s); the measurement is ignored."""
        return np.asarray(self.signal.evaluate(min(float(t), self.signal.duration_s)), dtype=float)
