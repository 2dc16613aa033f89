"""One control period of the kit (servo, plant, motion capture) per call: what an env step advances.

A period T = 1 / frame_rate_hz is cut into ``n_grid`` equal grid steps h (the closed-loop
runner's grid, :class:`~softtripod.simulation.runner.LoopTiming`: a tenth of the frame period by
default). The command received at the start of the period is held by the servo
(:func:`~softtripod.simulation.servo.servo_step`) and by its replica (the controllers' estimate
of the applied angle, :meth:`ServoConfig.replica`); the plant moves with the servo's angle, grid
step by grid step; the motion capture sees the markers ``latency`` grid steps before the end of
the period and the frame arrives at its end. This is the runner's event-driven schedule: on the
kit the controller runs on each delivered frame.

:class:`CompiledLoop` steps the components' own compiled kernels in one numba call (the nominal
plant's :func:`~softtripod.simulation.nominal_plant.plant_step`, the element-free plant's
:func:`~softtripod.simulation.surrogate_plant.surrogate_step`); :class:`PythonLoop` steps any
:class:`~softtripod.simulation.plant.Plant` through its ``step`` (the FEM and reduced plants).
Both give the same numbers for the same plant (a test checks it on the nominal plant).

Units: mm, s, rad.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..errors import ParameterError, SimulationDiverged
from ..simulation.mocap import measure
from ..simulation.nominal_plant import NominalPlant, plant_markers, plant_step, substeps
from ..simulation.servo import ServoConfig, ServoModel, lag_decay, servo_step
from ..simulation.surrogate_kernels import surrogate_markers, surrogate_step
from ..simulation.surrogate_plant import SurrogatePlant

__all__ = ["CompiledLoop", "PythonLoop", "make_loop"]


@numba.njit(cache=True)
def _nominal_period(command, n_grid, latency, h, n_sub, s_prm, s_state, s_decay, r_prm, r_state,
                    r_decay, mats, vec, pushes, masses, p_state, ws, xu, offsets, unit_noise,
                    noise_mm, centre, markers, noisy, measured):
    """One period of the nominal plant; ``measured`` (3,) receives the delivered frame's P (mm).
    Returns False when the plant diverges (its state is then that before the failing grid step)."""
    angle = s_state[0].angle
    for g in range(n_grid):
        if g == n_grid - latency:
            plant_markers(p_state, offsets, markers)
            measure(markers, unit_noise, noise_mm, centre, noisy, measured)
        servo_step(s_prm, s_state, command, h, s_decay)
        servo_step(r_prm, r_state, command, h, r_decay)
        if not plant_step(mats, vec, pushes, masses, p_state, angle, h, n_sub, ws, xu):
            return False
    if latency == 0:
        plant_markers(p_state, offsets, markers)
        measure(markers, unit_noise, noise_mm, centre, noisy, measured)
    return True


@numba.njit(cache=True)
def _surrogate_period(command, n_grid, latency, h, s_prm, s_state, s_decay, r_prm, r_state,
                      r_decay, model, p_state, offsets, unit_noise, noise_mm, centre, markers,
                      noisy, measured):
    """:func:`_nominal_period` for the element-free plant."""
    angle = s_state[0].angle
    for g in range(n_grid):
        if g == n_grid - latency:
            surrogate_markers(p_state, offsets, markers)
            measure(markers, unit_noise, noise_mm, centre, noisy, measured)
        servo_step(s_prm, s_state, command, h, s_decay)
        servo_step(r_prm, r_state, command, h, r_decay)
        if not surrogate_step(model, p_state, angle, h):
            return False
    if latency == 0:
        surrogate_markers(p_state, offsets, markers)
        measure(markers, unit_noise, noise_mm, centre, noisy, measured)
    return True


# Layout of the env's float64 record ``f`` and int64 record ``i`` (see TripodEnv).
F_LAST_ACTION, F_MEAS, F_CENTRE, F_HALF, F_LO, F_HI, F_INCREMENT = 0, 3, 6, 7, 8, 9, 10
F_RATE, F_ACTION_COST, F_SUCCESS, F_REWARD, F_ERROR, F_DIVERGED_REWARD, N_F = 11, 12, 13, 14, 15, 16, 17
I_K, I_IN_BAND, I_HOLD, I_MODE, I_REACH, I_TERMINATED, I_NOISE_ROW, N_I = 0, 1, 2, 3, 4, 5, 6, 7
STEP_OK, STEP_BAD_ACTION, STEP_DIVERGED = 0, 1, 2


@numba.njit(cache=True)
def _command_of(action, command, f, i):
    """The servo command (rad) of ``action`` (clipped to [-1, 1]) into ``command``; the action
    change's squared norm into f[F_REWARD] (as a cost); False for a non-finite action."""
    for j in range(3):
        if not math.isfinite(action[j]):
            return False
    cost = 0.0
    for j in range(3):
        a = min(max(float(action[j]), -1.0), 1.0)
        da = a - f[F_LAST_ACTION + j]
        cost += da * da
        f[F_LAST_ACTION + j] = a
        if i[I_MODE] == 0:
            command[j] = f[F_CENTRE] + f[F_HALF] * a
        else:
            command[j] = min(max(command[j] + f[F_INCREMENT] * a, f[F_LO]), f[F_HI])
    f[F_REWARD] = -f[F_ACTION_COST] * cost
    return True


@numba.njit(cache=True)
def _observe(ok, measured, replica_angle, f, i, ref, high, obs, obs32):
    """The observation, reward and termination after a period (``ok``: the plant did not diverge)."""
    k = i[I_K] + 1
    i[I_K] = k
    rate = f[F_RATE]
    if not ok:
        for j in range(3):
            obs[j] = f[F_MEAS + j]
            obs[3 + j] = 0.0
        f[F_REWARD] = f[F_DIVERGED_REWARD]
        f[F_ERROR] = math.nan
        i[I_TERMINATED] = 1
    else:
        e2 = 0.0
        for j in range(3):
            m = measured[j]
            obs[j] = m
            obs[3 + j] = (m - f[F_MEAS + j]) * rate
            f[F_MEAS + j] = m
            d = m - ref[k, j]
            e2 += d * d
        error = math.sqrt(e2)
        f[F_ERROR] = error
        f[F_REWARD] += -error / 10.0
        terminated = 0
        if i[I_REACH] == 1:
            i[I_IN_BAND] = i[I_IN_BAND] + 1 if error < f[F_SUCCESS] else 0
            if i[I_IN_BAND] > i[I_HOLD]:
                terminated = 1
        i[I_TERMINATED] = terminated
    for j in range(3):
        obs[6 + j] = ref[k, j]
        obs[9 + j] = replica_angle[j]
    for j in range(12):
        v = min(max(obs[j], -high[j]), high[j])
        obs[j] = v
        obs32[j] = v
    return STEP_OK if ok else STEP_DIVERGED


@numba.njit(cache=True)
def nominal_env_step(action, command, f, i, ref, noise, high, obs, obs32, n_grid, latency, h,
                     n_sub, s_prm, s_state, s_decay, r_prm, r_state, r_decay, mats, vec, pushes,
                     masses, p_state, ws, xu, offsets, noise_mm, centre, markers, noisy, measured):
    """One env step on the nominal plant (action to command, period, observation); a STEP_* code."""
    if not _command_of(action, command, f, i):
        return STEP_BAD_ACTION
    ok = _nominal_period(command, n_grid, latency, h, n_sub, s_prm, s_state, s_decay, r_prm,
                         r_state, r_decay, mats, vec, pushes, masses, p_state, ws, xu, offsets,
                         noise[i[I_NOISE_ROW]], noise_mm, centre, markers, noisy, measured)
    return _observe(ok, measured, r_state[0].angle, f, i, ref, high, obs, obs32)


@numba.njit(cache=True)
def surrogate_env_step(action, command, f, i, ref, noise, high, obs, obs32, n_grid, latency, h,
                       s_prm, s_state, s_decay, r_prm, r_state, r_decay, model, p_state, offsets,
                       noise_mm, centre, markers, noisy, measured):
    """:func:`nominal_env_step` on the element-free plant."""
    if not _command_of(action, command, f, i):
        return STEP_BAD_ACTION
    ok = _surrogate_period(command, n_grid, latency, h, s_prm, s_state, s_decay, r_prm, r_state,
                           r_decay, model, p_state, offsets, noise[i[I_NOISE_ROW]], noise_mm,
                           centre, markers, noisy, measured)
    return _observe(ok, measured, r_state[0].angle, f, i, ref, high, obs, obs32)


class _Loop:
    """Shared set-up: the servo, its replica and the schedule of one period."""

    def __init__(self, plant, servo_config: ServoConfig, frame_rate_hz: float, latency_s: float,
                 n_grid: int, noise_mm: float, marker_offsets: np.ndarray):
        period = 1.0 / frame_rate_hz
        self.h = period / n_grid
        self.n_grid = int(n_grid)
        self.latency = int(round(latency_s / self.h))
        if not 0 <= self.latency <= self.n_grid:
            raise ParameterError(f"The 'latency_s' parameter of the tripod env must lie in [0, "
                                 f"{period:.6g}] s (one frame period); got {latency_s!r}")
        self.plant = plant
        self.servo = ServoModel(servo_config)
        self.replica = ServoModel(servo_config.replica())
        self.noise_mm = float(noise_mm)
        self.offsets = np.ascontiguousarray(marker_offsets, dtype=float)
        self.centre = self.offsets.mean(axis=0)
        self.markers = np.empty((3, 3))
        self.noisy = np.empty((3, 3))
        self.measured = np.empty(3)

    def reset(self, u0: np.ndarray) -> np.ndarray:
        """Servos and plant at rest under ``u0`` (rad); returns the true P (mm)."""
        self.servo.reset(u0)
        self.replica.reset(u0)
        return self.plant.reset(u0)

    @property
    def angle(self) -> np.ndarray:
        """The servo's applied angle, rad (3,) (a view)."""
        return self.servo._angle

    @property
    def replica_angle(self) -> np.ndarray:
        """The replica's angle (the controllers' estimate of the applied angle), rad (3,) (a view)."""
        return self.replica._angle


class CompiledLoop(_Loop):
    """A period in one compiled call (nominal or element-free plant)."""

    def reset(self, u0: np.ndarray) -> np.ndarray:
        P = super().reset(u0)
        s_prm, s_state = self.servo.kernel()
        r_prm, r_state = self.replica.kernel()
        common = (self.n_grid, self.latency, self.h)
        servos = (s_prm, s_state, lag_decay(self.h, s_prm), r_prm, r_state, lag_decay(self.h, r_prm))
        if isinstance(self.plant, NominalPlant):
            k = self.plant.kernel()
            self._fn, self._env_fn = _nominal_period, nominal_env_step
            self._head = common + (substeps(self.h, k.internal_dt),) + servos + (
                k.mats, k.vec, k.pushes, k.masses, k.state, np.empty((5, 6)), np.empty((3, 6)),
                self.offsets)
        else:
            model, state = self.plant.kernel(self.h)
            self._fn, self._env_fn = _surrogate_period, surrogate_env_step
            self._head = common + servos + (model, state, self.offsets)
        self._tail = (self.noise_mm, self.centre, self.markers, self.noisy, self.measured)
        return P

    def period(self, command: np.ndarray, unit_noise: np.ndarray) -> bool:
        """Hold ``command`` (rad, (3,) C-contiguous float64) for one period; the delivered
        frame's P goes to :attr:`measured`. ``unit_noise`` (3, 3): the frame's marker noise / noise_mm."""
        return self._fn(command, *self._head, unit_noise, *self._tail)

    def env_step(self):
        """(kernel, its trailing arguments) of a whole env step (:func:`nominal_env_step`)."""
        return self._env_fn, self._head + self._tail

    @property
    def P_true(self) -> np.ndarray:
        return self.plant.position


class PythonLoop(_Loop):
    """A period through the plant's ``step`` (any :class:`~softtripod.simulation.plant.Plant`)."""

    def period(self, command: np.ndarray, unit_noise: np.ndarray) -> bool:
        for g in range(self.n_grid):
            if g == self.n_grid - self.latency:
                self._capture(unit_noise)
            self.servo.step(command, self.h)
            self.replica.step(command, self.h)
            try:
                self.plant.step(self.servo._angle, self.h)
            except SimulationDiverged:
                return False
        if self.latency == 0:
            self._capture(unit_noise)
        return True

    def _capture(self, unit_noise: np.ndarray) -> None:
        markers = np.ascontiguousarray(self.plant.markers())
        measure(markers, unit_noise, self.noise_mm, self.centre, self.noisy, self.measured)

    def env_step(self):
        """None: the env steps this loop from Python."""
        return None

    @property
    def P_true(self) -> np.ndarray:
        return self.plant.position


def make_loop(plant, servo_config: ServoConfig, frame_rate_hz: float, latency_s: float,
              n_grid: int, noise_mm: float, marker_offsets) -> _Loop:
    """The compiled loop for the nominal and element-free plants, the Python one otherwise.

    Parameters
    ----------
    plant : Plant
        The simulated robot.
    servo_config : ServoConfig
        The servos (the replica is ``servo_config.replica()``).
    frame_rate_hz : float
        Capture and control rate, Hz: one period per call.
    latency_s : float
        Capture-to-delivery delay, s, rounded to the grid (within one period).
    n_grid : int
        Grid steps per period.
    noise_mm : float
        Marker noise, mm (the unit noise is given per period).
    marker_offsets : array_like, shape (3, 3)
        The rigid body's markers relative to P, mm.
    """
    cls = CompiledLoop if isinstance(plant, (NominalPlant, SurrogatePlant)) else PythonLoop
    return cls(plant, servo_config, frame_rate_hz, latency_s, n_grid, noise_mm, marker_offsets)
