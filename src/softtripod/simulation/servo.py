"""A hobby-servo model (SG90 by default): range, whole-degree commands, dead band, lag, rate limit.

Angles follow :mod:`softtripod.model.angles`: u (rad) from the kit's rest pose (arm horizontal,
pointing outwards), positive when the arm tip turns up and raises P. A command is first clamped
to the range and then put on the boards' grid exactly as the real link does
(:func:`~softtripod.model.angles.quantize_u`: servo degrees ``floor(degrees(SOFA angle)) + 179``,
so a whole servo degree b holds u = radians(b - REST_SERVO_DEG)); the arm then moves towards that
target with a first-order lag of time constant ``time_constant_s`` whose speed is capped at
``rate_max_rad_s``, and stops as soon as it is within ``dead_band_rad`` of the target (the servo's
internal controller ignores smaller errors). Each step is integrated exactly (piecewise: the
rate-limited segment at constant speed, then the exponential segment), so the result does not
depend on the step length.

Defaults, from the SG90 data in NOTES.md: 0.11 s per 60 degrees (about 545 deg/s), 1 degree
resolution, a dead band of 0.3 degree (about 3 us of the 500-2400 us pulse), a 20 ms lag, and the
range ``(U_MIN_RAD, U_MAX_RAD)`` of :mod:`softtripod.model.angles`, SOFA's limits on the real
robot: -30.14 to +84.28 deg about the rest pose, so u = 0 lies inside it and a run can start at
rest. Because the grid's floor is applied after the clamp, the angle a servo holds at the lower
limit is that of servo degree 63, -30.26 deg, 0.12 deg below ``U_MIN_RAD`` (what the real servo
holds when the driver sends its lower limit); at the upper limit it holds servo degree 177,
+83.74 deg.
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np

from .._validation import as_array, as_vector, check_positive
from ..errors import NotResetError, ParameterError, ParameterTypeError, ServoLimitError, ShapeError
from ..model.angles import _FLOOR_EPS_DEG, REST_SERVO_DEG, U_MAX_RAD, U_MIN_RAD

__all__ = ["ServoConfig", "ServoModel", "servo_response"]

_DEG = math.pi / 180.0
# degrees(x) and radians(x) exactly as NumPy computes them (x * (180 / pi), x * (pi / 180)), so that
# the kernel's grid is bit for bit that of softtripod.model.angles.quantize_u.
_DEG_PER_RAD = 180.0 / math.pi
_RAD_PER_DEG = math.pi / 180.0


@dataclasses.dataclass(frozen=True)
class ServoConfig:
    """Parameters of one servo type (all three servos share them).

    Parameters
    ----------
    range_rad : tuple of 2 floats
        (min, max) arm angle, rad from the kit's rest pose, positive when the arm tip turns up
        (:mod:`softtripod.model.angles`); default ``(U_MIN_RAD, U_MAX_RAD)``, -30.14 to +84.28
        deg, SOFA's limits on the real robot.
    rate_max_rad_s : float
        Speed limit, rad/s (> 0); default 60 deg per 0.11 s, about 545 deg/s.
    resolution_rad : float
        Width of the grid the servo holds, rad (>= 0); default 1 deg, the boards' whole servo
        degrees, on which a command goes exactly as
        :func:`~softtripod.model.angles.quantize_u` puts it. 0 = no quantisation (the servo
        holds the clamped command). Any other value r scales that grid: the servo holds the
        servo degrees (``degrees(u) + REST_SERVO_DEG``) that are multiples of degrees(r), taking
        the one at or below the command as the boards' floor does (e.g. 2 deg: even servo
        degrees only; the rest pose u = 0 then holds servo degree 92, -1.26 deg).
    dead_band_rad : float
        The arm does not move while within this distance of its target, rad (>= 0); default 0.3 deg.
    time_constant_s : float
        First-order lag of the position loop, s (>= 0; 0 = pure rate limit); default 0.02.
    """

    range_rad: tuple[float, float] = (U_MIN_RAD, U_MAX_RAD)
    rate_max_rad_s: float = 60.0 * _DEG / 0.11
    resolution_rad: float = math.radians(1.0)
    dead_band_rad: float = 0.3 * _DEG
    time_constant_s: float = 0.02

    def __post_init__(self):
        owner = "ServoConfig"
        lo, hi = (float(v) for v in self.range_rad)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ParameterError(f"The 'range_rad' parameter of {owner} must be (min, max) with "
                             f"min < max; got {self.range_rad!r}")
        object.__setattr__(self, "range_rad", (lo, hi))
        for name, positive in (("rate_max_rad_s", True), ("resolution_rad", False),
                               ("dead_band_rad", False), ("time_constant_s", False)):
            value = float(getattr(self, name))
            bad = not math.isfinite(value) or (value <= 0 if positive else value < 0)
            if bad:
                rel = "> 0" if positive else ">= 0"
                raise ParameterError(f"The '{name}' parameter of {owner} must be {rel}; got {value!r}")
            object.__setattr__(self, name, value)

    @property
    def u_min(self) -> float:
        """Lower end of the range, rad."""
        return self.range_rad[0]

    @property
    def u_max(self) -> float:
        """Upper end of the range, rad."""
        return self.range_rad[1]

    @property
    def held_range_rad(self) -> tuple[float, float]:
        """(min, max) angle the servo can hold, rad: the range's ends put on the grid.

        The lower end lies up to one grid step below ``u_min`` (the default: servo degree 63,
        -30.26 deg); equal to ``range_rad`` when ``resolution_rad`` is 0.
        """
        out = np.empty(2)
        _quantise_into(np.array(self.range_rad), self.params(), out, 2)
        return float(out[0]), float(out[1])

    def replica(self) -> "ServoConfig":
        """The servo as the controller's estimate of the applied angle sees it: the same range,
        rate limit and lag, no grid and no dead band.

        The estimator (9) subtracts B u_applied; fed the whole-degree angle the servo holds,
        the law (10) becomes an increment on that angle that is lost whenever it is smaller than
        one grid step (with SOFA's floor, always downwards), so P sticks up to a few tenths of a
        millimetre to a millimetre off its target. Fed the unrounded command's lagged angle, the
        law keeps its own increments and the rounding is one more part of d (NOTES.md item 9):
        holding the rest pose on the FEM tripod, 0.96 mm of steady-state error with the grid
        against 0.11 mm without (docs/control.md).
        """
        return dataclasses.replace(self, resolution_rad=0.0, dead_band_rad=0.0)

    def params(self) -> np.ndarray:
        """Kernel bundle, shape (8,): (lo, hi, resolution in servo degrees, rate, tau, dead band,
        REST_SERVO_DEG, floor tolerance in degrees) (rad, deg, rad/s, s)."""
        return np.array([self.u_min, self.u_max, math.degrees(self.resolution_rad),
                         self.rate_max_rad_s, self.time_constant_s, self.dead_band_rad,
                         REST_SERVO_DEG, _FLOOR_EPS_DEG])


@numba.njit(cache=True)
def _quantise_into(command, prm, out, n):
    """Clamp ``command[:n]`` to the range, then put it on the servo's grid (``prm`` as
    :meth:`ServoConfig.params`) into ``out[:n]``.

    With the default whole degree this is :func:`softtripod.model.angles.quantize_u`, operation
    for operation: ``radians(floor(degrees(c) + REST_SERVO_DEG + eps) - REST_SERVO_DEG)``.
    """
    step, rest, eps = prm[2], prm[6], prm[7]
    for i in range(n):
        c = command[i]
        if c < prm[0]:
            c = prm[0]
        elif c > prm[1]:
            c = prm[1]
        if step > 0.0:
            # step = 1 (whole degrees): x / 1 and floor(x) * 1 are exact, so this is quantize_u's floor.
            servo_deg = math.floor((c * _DEG_PER_RAD + rest + eps) / step) * step
            c = (servo_deg - rest) * _RAD_PER_DEG
        out[i] = c


@numba.njit(cache=True)
def _quantise(command, prm, out):
    """:func:`_quantise_into` for the three servos."""
    _quantise_into(command, prm, out, 3)


@numba.njit(cache=True)
def lag_decay(dt, prm):
    """exp(-dt / tau): the lag's factor over a whole unsaturated step of ``dt`` s (0 when tau = 0)."""
    tau = prm[4]
    return math.exp(-dt / tau) if tau > 0.0 else 0.0


@numba.njit(cache=True)
def _advance(angle, target, dt, prm):
    """Move ``angle`` (3,) in place towards ``target`` (3,) for ``dt`` s, exactly."""
    _advance_with(angle, target, dt, prm, lag_decay(dt, prm))


@numba.njit(cache=True)
def _advance_with(angle, target, dt, prm, decay):
    """:func:`_advance` given ``decay`` = :func:`lag_decay` (dt, prm), so that a fixed-step loop
    computes the exponential once instead of once per moving servo and step."""
    rate, tau, band = prm[3], prm[4], prm[5]
    for i in range(3):
        e = target[i] - angle[i]
        mag = abs(e)
        if mag <= band or dt <= 0.0:
            continue
        sgn = 1.0 if e > 0.0 else -1.0
        # Above rate * tau the lag would ask for more than the speed limit: constant speed.
        linear_from = rate * tau
        remaining = dt
        if mag > linear_from:
            t_sat = (mag - linear_from) / rate
            if t_sat >= remaining:
                mag -= rate * remaining
                remaining = 0.0
            else:
                mag = linear_from
                remaining -= t_sat
        if remaining > 0.0:
            if tau <= 0.0:
                mag = 0.0
            elif remaining == dt:
                mag = mag * decay
            else:
                mag = mag * math.exp(-remaining / tau)
        if mag < band:
            mag = band
        angle[i] = target[i] - sgn * mag


#: State record of the three servos: the arm angles and the last target (clamped and on the grid),
#: rad.
STATE = np.dtype([("angle", np.float64, 3), ("target", np.float64, 3)], align=True)


@numba.njit(cache=True)
def servo_step(prm, st, command, dt, decay):
    """Receive ``command`` (rad) and move for ``dt`` s: the target is the command clamped and put
    on the grid, the angles advance towards it exactly. ``decay`` = :func:`lag_decay` (dt, prm)."""
    s = st[0]
    _quantise(command, prm, s.target)
    _advance_with(s.angle, s.target, dt, prm, decay)


@numba.njit(cache=True)
def _response(commands, dt, prm, u0, out):
    """Batch kernel: ``out[k]`` = angle after holding ``commands[k]`` for ``dt``."""
    angle = u0.copy()
    target = np.empty(3)
    for k in range(commands.shape[0]):
        _quantise(commands[k], prm, target)
        _advance(angle, target, dt, prm)
        for i in range(3):
            out[k, i] = angle[i]


def _check_u0(u0, config: ServoConfig, owner: str) -> np.ndarray:
    u0 = np.zeros(3) if u0 is None else as_vector(u0, "u0", owner, 3)
    lo, hi = config.range_rad
    if np.any(u0 < lo - 1e-12) or np.any(u0 > hi + 1e-12):
        raise ServoLimitError(f"The 'u0' parameter of {owner} must lie in the servo range "
                              f"[{lo:.4f}, {hi:.4f}] rad; got {u0.tolist()!r}")
    return np.clip(u0, lo, hi)


class ServoModel:
    """Three identical servos: command (rad) in, applied arm angle (rad) out.

    Parameters
    ----------
    config : ServoConfig
        Servo parameters (range, speed, resolution, dead band, lag).

    Notes
    -----
    The command is clamped to ``range_rad`` and put on the grid of ``resolution_rad`` when it is
    received (``step``), as :func:`softtripod.model.angles.quantize_u` does for the boards; the
    controller keeps its unrounded command (NOTES.md item 9). The applied angle therefore stays
    within :attr:`ServoConfig.held_range_rad` and moves at most ``rate_max_rad_s * dt`` per step.
    """

    def __init__(self, config: ServoConfig | None = None):
        self.config = config

    def reset(self, u0=None) -> np.ndarray:
        """Put the arms at ``u0`` (rad, (3,), default zeros: the rest pose), which must lie in the range.

        Returns the angle (rad, (3,)). Raises ``ServoLimitError`` outside the range.
        """
        if self.config is None:
            self.config = ServoConfig()
        if not isinstance(self.config, ServoConfig):
            raise ParameterTypeError(f"The 'config' parameter of ServoModel must be a ServoConfig; "
                                     f"got {type(self.config).__name__}")
        self._prm = self.config.params()
        state = np.zeros(1, STATE)
        state["angle"] = _check_u0(u0, self.config, "ServoModel.reset")
        state["target"] = state["angle"]
        self._state = state
        self._angle = state["angle"][0]
        self._target = state["target"][0]
        return self._angle.copy()

    def kernel(self) -> tuple[np.ndarray, np.ndarray]:
        """(parameters (8,) as :meth:`ServoConfig.params`, state record) of :func:`servo_step`,
        owned by this servo (after :meth:`reset`)."""
        self._require_reset()
        return self._prm, self._state

    def _require_reset(self):
        if not hasattr(self, "_angle"):
            raise NotResetError("ServoModel.step() called before reset()")

    @property
    def angle(self) -> np.ndarray:
        """Applied arm angles now, rad, (3,)."""
        self._require_reset()
        return self._angle.copy()

    @property
    def target(self) -> np.ndarray:
        """The last command after clamping and quantisation, rad, (3,)."""
        self._require_reset()
        return self._target.copy()

    def quantise(self, command_rad) -> np.ndarray:
        """What the servo makes of a command (rad): clamped to the range, then put on the grid."""
        self._require_reset()
        command = as_vector(command_rad, "command_rad", "ServoModel.quantise", 3)
        out = np.empty(3)
        _quantise(command, self._prm, out)
        return out

    def step(self, command_rad, dt: float) -> np.ndarray:
        """Receive ``command_rad`` (rad, (3,)) and move for ``dt`` s (>= 0); return the angle (rad, (3,)).

        A non-finite command raises ``NonFiniteError`` and leaves the servo unchanged.
        """
        self._require_reset()
        command = as_vector(command_rad, "command_rad", "ServoModel.step", 3)
        dt = float(dt)
        if not (math.isfinite(dt) and dt >= 0.0):
            raise ParameterError(f"The 'dt' parameter of ServoModel.step must be >= 0; got {dt!r}")
        servo_step(self._prm, self._state, np.ascontiguousarray(command), dt,
                   lag_decay(dt, self._prm))
        return self._angle.copy()


def servo_response(config: ServoConfig, commands, dt: float, u0=None) -> np.ndarray:
    """Vectorised servo: angles after holding each command for ``dt`` s in turn.

    Parameters
    ----------
    config : ServoConfig
        Servo parameters.
    commands : array_like, shape (N, 3)
        Commands, rad, each held for ``dt``.
    dt : float
        Hold time of each command, s (> 0).
    u0 : array_like, shape (3,), optional
        Initial angle, rad (default zeros; must lie in the range).

    Returns
    -------
    ndarray, shape (N, 3)
        Applied angle at the end of each hold, rad; equal to stepping a :class:`ServoModel`.
    """
    owner = "servo_response"
    commands = np.ascontiguousarray(np.asarray(commands, float))
    if commands.ndim != 2 or commands.shape[1] != 3:
        raise ShapeError(f"The 'commands' parameter of {owner} must have shape (N, 3); "
                         f"got {commands.shape}")
    as_array(commands, "commands", owner)
    dt = check_positive(dt, "dt", owner)
    out = np.empty_like(commands)
    _response(commands, dt, config.params(), _check_u0(u0, config, owner), out)
    return out
