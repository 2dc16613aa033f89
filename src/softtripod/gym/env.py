"""Gymnasium environments of the tripod kit: reach a target, track a reference.

One env step is one control period of the kit: the action is sent to the servos as a command
(clamped to their range, put on their whole-degree grid, then followed with their lag and speed
limit, :mod:`softtripod.simulation.servo`), the plant moves for one frame period of the motion
capture (120 Hz by default), and the frame captured ``latency_s`` earlier (5 ms) arrives, with
marker noise (:mod:`softtripod.simulation.mocap`); :mod:`softtripod.gym.frame_loop` has the
schedule.

**Action**: Box(-1, 1, (3,), float32), one number per servo. ``action_mode="angle"`` (default):
an absolute arm angle, -1 and +1 the servo range's ends (-30.14 and +84.28 deg from the kit's
rest pose, :mod:`softtripod.model.angles`), linear between; ``"increment"``: a change of the
command, +-1 = +-``max_increment_deg`` (default 4.5 deg, what the servo covers in one 8.3 ms
period at its 545 deg/s), the command clamped to the range. Out-of-box actions are clipped.

**Observation**: Box(12,) float32, (P_meas (mm), P_meas' (mm/s), P_ref (mm), u_applied (rad)):
the measured P of the newest frame; its finite difference over the last frame period (the kit
measures no velocity; dropped frames hold the last value); the reference now; the applied arm
angles as the package's controllers see them (the servo replica: the commands passed through the
servo's range, lag and speed limit, not its grid, since the kit reports no angle). Bounds: +-200
mm, +-5000 mm/s (clipped), +-pi rad.

**Reward**: -|P_meas - P_ref| / 10 mm - ``action_cost`` |a_k - a_(k-1)|^2, per step (a the
action in [-1, 1]^3). **Termination**: Reach ends (``terminated``) once the measured error has
stayed below ``success_mm`` (1 mm) for ``hold_s`` (0.2 s); any episode ends with reward -100 if
the plant diverges (not on the nominal or element-free plants, whose steps are exact or stable).
**Truncation**: after ``episode_s`` (Reach 2 s, Track 10 s).

**Tasks**: Reach draws a start pose and a target inside the workspace (the plant's static
equilibrium of random arm angles, in -20..60 deg per arm); Track follows the paper's 3-D
sinusoid about the rest point (``reference="paper"``) or a random smooth reference (a multi-sine
of the arm angles, 0.05-0.4 Hz, mapped through the plant's static equilibria, so that it stays
reachable; ``"random"``, the default).

**Disturbances** (``disturbance``): "push" (0.3-1.1 N down and inwards on a random leg at
40-90 % of its length for 0.3-1 s, the paper's pen), "mass" (5-25 g glued on a random leg from a
random time), "random" (either, or none), or None.

``reset(seed=...)`` seeds every draw (physics, task, disturbances, marker noise): the same seed
gives the same episode. Units: mm, s, rad (degrees only in ``max_increment_deg``).
"""

from __future__ import annotations

import math
import re
import warnings

import gymnasium
import numpy as np
from gymnasium import spaces

from ..errors import ParameterError
from ..model.angles import U_MAX_RAD, U_MIN_RAD
from ..simulation.disturbances import AddedMass, Push
from ..simulation.mocap import DEFAULT_MARKER_OFFSETS_MM
from ..simulation.servo import ServoConfig
from . import frame_loop as fl
from .frame_loop import make_loop
from .plants import PLANT_KINDS, Physics, Randomisation, build_plant, static_map_of

__all__ = ["TripodEnv", "TripodReachEnv", "TripodTrackEnv"]

_P_BOUND_MM, _V_BOUND_MM_S = 200.0, 5000.0
_DIVERGED_REWARD = -100.0
_NOISE_BLOCK = 1024
_TARGET_BOX_RAD = (math.radians(-20.0), math.radians(60.0))
_START_BOX_RAD = (math.radians(-10.0), math.radians(40.0))


class TripodEnv(gymnasium.Env):
    """The tripod kit as a Gymnasium environment (module docstring for the spaces and reward).

    Parameters
    ----------
    render_mode : None, "rgb_array" or "human"
        "rgb_array": :meth:`render` returns the frame (uint8, (480, 480, 3)); "human": it is drawn
        in a matplotlib window at every step.
    task : "reach" or "track"
        The task.
    plant : "nominal", "surrogate", "reduced" or "fem"
        The simulated robot (:mod:`softtripod.gym.plants`).
    mesh : str
        FEM mesh of the surrogate, reduced and FEM plants ("coarse").
    action_mode : "angle" or "increment"
        What an action is.
    reference : "random" or "paper"
        Track's reference.
    disturbance : None, "push", "mass" or "random"
        Perturbation of each episode.
    randomise : bool or Randomisation
        Domain randomisation at each reset (True: the default ranges).
    episode_s : float, optional
        Episode length, s (default 2 for Reach, 10 for Track).
    frame_rate_hz : float
        Motion-capture and control rate, Hz (120).
    latency_s, noise_mm : float
        Capture latency (s, within one frame period) and marker noise (mm), when not randomised.
    grid_steps : int
        Plant and servo steps per period (10, the closed-loop runner's grid).
    max_increment_deg : float
        Command change of an action of 1 in "increment" mode, deg.
    success_mm, hold_s : float
        Reach's success band (mm) and how long the error must stay in it (s).
    action_cost : float
        Weight of |a_k - a_(k-1)|^2 in the reward.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(self, render_mode: str | None = None, task: str = "reach", plant: str = "nominal",
                 mesh: str = "coarse", action_mode: str = "angle", reference: str = "random",
                 disturbance: str | None = None, randomise=False, episode_s: float | None = None,
                 frame_rate_hz: float = 120.0, latency_s: float = 0.005, noise_mm: float = 0.2,
                 grid_steps: int = 10, max_increment_deg: float = 4.5, success_mm: float = 1.0,
                 hold_s: float = 0.2, action_cost: float = 0.1):
        owner = type(self).__name__
        choices = {"render_mode": (None, "human", "rgb_array"), "task": ("reach", "track"),
                   "plant": PLANT_KINDS, "action_mode": ("angle", "increment"),
                   "reference": ("random", "paper"),
                   "disturbance": (None, "push", "mass", "random")}
        given = dict(render_mode=render_mode, task=task, plant=plant, action_mode=action_mode,
                     reference=reference, disturbance=disturbance)
        for name, value in given.items():
            if value not in choices[name]:
                raise ParameterError(f"The '{name}' parameter of {owner} must be one of "
                                     f"{choices[name]}; got {value!r}")
        if randomise is True:
            randomise = Randomisation()
        if randomise is not False and not isinstance(randomise, Randomisation):
            raise ParameterError(f"The 'randomise' parameter of {owner} must be a bool or a "
                                 f"Randomisation; got {randomise!r}")
        if randomise and plant == "reduced":
            raise ParameterError(f"{owner}: randomise is not available with plant='reduced' (each "
                                 f"modulus needs its own reduced model); use 'surrogate' or 'fem'")
        positive = dict(frame_rate_hz=frame_rate_hz, max_increment_deg=max_increment_deg,
                        success_mm=success_mm)
        if episode_s is not None:
            positive["episode_s"] = episode_s
        for name, value in positive.items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ParameterError(f"The '{name}' parameter of {owner} must be > 0; got {value!r}")
        for name, value in dict(latency_s=latency_s, noise_mm=noise_mm, hold_s=hold_s,
                                action_cost=action_cost).items():
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ParameterError(f"The '{name}' parameter of {owner} must be >= 0; got {value!r}")
        if not (isinstance(grid_steps, (int, np.integer)) and grid_steps >= 1):
            raise ParameterError(f"The 'grid_steps' parameter of {owner} must be an integer >= 1; "
                                 f"got {grid_steps!r}")
        if latency_s > 1.0 / frame_rate_hz:
            raise ParameterError(f"The 'latency_s' parameter of {owner} must not exceed one frame "
                                 f"period ({1.0 / frame_rate_hz:.6g} s); got {latency_s!r}")
        self.render_mode = render_mode
        self.task, self.plant_kind, self.mesh = task, plant, mesh
        self.action_mode, self.reference_kind, self.disturbance = action_mode, reference, disturbance
        self.randomisation = randomise or None
        self.frame_rate_hz = float(frame_rate_hz)
        self.period_s = 1.0 / self.frame_rate_hz
        self.episode_s = float(episode_s if episode_s is not None else (2.0 if task == "reach" else 10.0))
        self.n_steps = max(1, int(round(self.episode_s * self.frame_rate_hz)))
        self.grid_steps = int(grid_steps)
        self.nominal_physics = Physics(latency_s=float(latency_s), noise_mm=float(noise_mm))
        self.max_increment_rad = math.radians(max_increment_deg)
        self.success_mm, self.action_cost = float(success_mm), float(action_cost)
        self.hold_steps = int(round(hold_s * self.frame_rate_hz))
        self._lo, self._hi = U_MIN_RAD, U_MAX_RAD
        self._centre, self._half = 0.5 * (self._lo + self._hi), 0.5 * (self._hi - self._lo)
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        high = np.array([_P_BOUND_MM] * 3 + [_V_BOUND_MM_S] * 3 + [_P_BOUND_MM] * 3 + [math.pi] * 3,
                        np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self._high = high.astype(np.float64)
        self._surrogate_model = None
        self._loop = None
        self._renderer = None
        self._warned = set()

    # --- episode set-up --------------------------------------------------------------------------
    def _disturbances(self, rng: np.random.Generator) -> tuple:
        kind = self.disturbance
        if kind == "random":
            kind = ("push", "mass", None)[int(rng.integers(3))]
        if kind is None:
            return ()
        leg = int(rng.integers(1, 4))
        position = float(rng.uniform(0.4, 0.9))
        start = float(rng.uniform(0.1, 0.6)) * self.episode_s
        if kind == "push":
            phi = 2.0 * math.pi * (leg - 1) / 3.0
            magnitude = float(rng.uniform(300.0, 1100.0))
            inward = float(rng.uniform(0.2, 0.6))
            direction = np.array([-inward * math.cos(phi), -1.0, -inward * math.sin(phi)])
            force = magnitude * direction / np.linalg.norm(direction)
            return (Push(start, float(rng.uniform(0.3, 1.0)), tuple(float(f) for f in force),
                         leg, position, 0.05),)
        return (AddedMass(float(rng.uniform(0.005, 0.025)), leg, position, start),)

    def _reference(self, rng: np.random.Generator, static_map, P0: np.ndarray) -> np.ndarray:
        """P_r at every step's observation time, (n_steps + 1, 3) mm."""
        t = np.arange(self.n_steps + 1) * self.period_s
        if self.task == "reach":
            u = rng.uniform(*_TARGET_BOX_RAD, 3)
            return np.repeat(static_map(u[None, :]), t.size, axis=0)
        if self.reference_kind == "paper":
            from ..fem.workspace import tracking_reference
            return tracking_reference(P0, t)
        # random smooth reference in the arms' space, starting at rest
        lo, hi = _TARGET_BOX_RAD
        freqs = np.exp(rng.uniform(math.log(0.05), math.log(0.4), (3, 3)))
        phases = rng.uniform(0.0, 2.0 * math.pi, (3, 3))
        amps = rng.uniform(0.3, 1.0, (3, 3))
        amps *= (0.5 * (hi - lo) / amps.sum(axis=1))[:, None]
        centre = 0.5 * (lo + hi)
        u = centre + (amps[None] * np.sin(2 * math.pi * freqs[None] * t[:, None, None]
                                          + phases[None])).sum(axis=2)
        ramp = np.clip(t / 1.0, 0.0, 1.0)[:, None]      # from the rest pose over the first second
        return static_map(np.clip(ramp * u, lo, hi))

    def _build(self, rng: np.random.Generator) -> tuple[np.ndarray, Physics]:
        physics = self.nominal_physics if self.randomisation is None else self.randomisation.draw(rng)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            plant = build_plant(self.plant_kind, self.mesh, physics, self._disturbances(rng),
                                self._surrogate_model)
            servo = ServoConfig(time_constant_s=physics.servo_time_constant_s)
            self._loop = make_loop(plant, servo, self.frame_rate_hz, physics.latency_s,
                                   self.grid_steps, physics.noise_mm, DEFAULT_MARKER_OFFSETS_MM)
            u0 = (rng.uniform(*_START_BOX_RAD, 3) if self.task == "reach" else np.zeros(3))
            self._loop.reset(u0)
        # randomised physics leaves the element-free model's training data by design: say so
        # once per kind of message, not at every reset
        for w in caught:
            key = (w.category, re.sub(r"[-+]?\d[\d.e+-]*", "#", str(w.message)))
            if key not in self._warned:
                self._warned.add(key)
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        if self.plant_kind == "surrogate":
            self._surrogate_model = plant.model
        return u0, physics

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; ``options`` may hold "u0" (start arm angles, rad) and, for Reach,
        "target" (mm). Returns (observation, info)."""
        super().reset(seed=seed)
        rng = self.np_random
        u0, physics = self._build(rng)
        if options:
            unknown = set(options) - {"u0", "target"}
            if unknown:
                raise ParameterError(f"Unknown reset options {sorted(unknown)}; expected 'u0', 'target'")
            if "u0" in options:
                u0 = np.clip(np.asarray(options["u0"], float).reshape(3), self._lo, self._hi)
                self._loop.reset(u0)
        self._static_map = static_map_of(self._loop.plant, self.plant_kind, self.mesh)
        P0 = self._static_map(np.zeros((1, 3)))[0]
        self._ref = np.ascontiguousarray(self._reference(rng, self._static_map, P0))
        if options and "target" in options:
            if self.task != "reach":
                raise ParameterError("The 'target' reset option applies to the Reach task only")
            self._ref[:] = np.asarray(options["target"], float).reshape(3)
        self._noise = rng.standard_normal((_NOISE_BLOCK, 3, 3))
        self._noise_rng = rng
        self._command = np.ascontiguousarray(u0, dtype=float).copy()
        f = np.zeros(fl.N_F)
        f[fl.F_LAST_ACTION:fl.F_LAST_ACTION + 3] = ((u0 - self._centre) / self._half
                                                    if self.action_mode == "angle" else 0.0)
        f[fl.F_CENTRE], f[fl.F_HALF], f[fl.F_LO], f[fl.F_HI] = self._centre, self._half, self._lo, self._hi
        f[fl.F_INCREMENT], f[fl.F_RATE] = self.max_increment_rad, self.frame_rate_hz
        f[fl.F_ACTION_COST], f[fl.F_SUCCESS] = self.action_cost, self.success_mm
        f[fl.F_DIVERGED_REWARD] = _DIVERGED_REWARD
        i = np.zeros(fl.N_I, np.int64)
        i[fl.I_HOLD] = self.hold_steps
        i[fl.I_MODE] = 0 if self.action_mode == "angle" else 1
        i[fl.I_REACH] = 1 if self.task == "reach" else 0
        # the first frame: captured at rest, before the first command
        P = self._loop.P_true
        meas = P + physics.noise_mm * self._noise[0].mean(axis=0)
        f[fl.F_MEAS:fl.F_MEAS + 3] = meas
        self._f, self._i = f, i
        self._obs = np.empty(12)
        self._obs32 = np.empty(12, np.float32)
        self._obs[0:3], self._obs[3:6] = meas, 0.0
        self._obs[6:9], self._obs[9:12] = self._ref[0], self._loop.replica_angle
        np.clip(self._obs, -self._high, self._high, out=self._obs)
        self._obs32[:] = self._obs
        compiled = self._loop.env_step()
        self._fn, self._args = (None, ()) if compiled is None else compiled
        self._trail = [P.copy()] if self.render_mode is not None else None
        if self.render_mode == "human":
            self.render()
        return self._obs32.copy(), {"t_s": 0.0, "error_mm": float(np.linalg.norm(meas - self._ref[0])),
                                    "diverged": False}

    @property
    def P_true_mm(self) -> np.ndarray:
        """The plant's true P now (mm, (3,)): what the measurement is noisy and late of."""
        if self._loop is None:
            raise ParameterError(f"{type(self).__name__}.P_true_mm read before reset()")
        return self._loop.P_true

    # --- step ---------------------------------------------------------------------------------
    def step(self, action):
        """Hold the command of ``action`` for one frame period; returns (observation, reward,
        terminated, truncated, info) with info "t_s" (s), "error_mm" (measured), "diverged"."""
        if self._loop is None:
            raise ParameterError(f"{type(self).__name__}.step() called before reset()")
        a = action if (type(action) is np.ndarray and action.shape == (3,)) else self._as_action(action)
        i, f = self._i, self._f
        row = (int(i[0]) + 1) % _NOISE_BLOCK
        if row == 0:
            self._noise = self._noise_rng.standard_normal((_NOISE_BLOCK, 3, 3))
        i[fl.I_NOISE_ROW] = row
        if self._fn is not None:
            code = self._fn(a, self._command, f, i, self._ref, self._noise, self._high, self._obs,
                            self._obs32, *self._args)
        else:
            code = self._python_step(a)
        if code == fl.STEP_BAD_ACTION:
            raise ParameterError(f"{type(self).__name__}.step: the action must be finite; got "
                                 f"{np.asarray(action).tolist()}")
        k = int(i[0])
        if self._trail is not None:
            self._trail.append(self._loop.P_true)
            del self._trail[:-60]
            if self.render_mode == "human":
                self.render()
        return (self._obs32.copy(), float(f[fl.F_REWARD]), bool(i[fl.I_TERMINATED]),
                k >= self.n_steps, {"t_s": k * self.period_s, "error_mm": float(f[fl.F_ERROR]),
                                    "diverged": code == fl.STEP_DIVERGED})

    def _as_action(self, action) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.size != 3:
            raise ParameterError(f"{type(self).__name__}.step: the action must have 3 elements; "
                                 f"got shape {a.shape}")
        return np.ascontiguousarray(a.reshape(3))

    def _python_step(self, a: np.ndarray) -> int:
        """The compiled env step's operations, for a plant stepped from Python."""
        a = np.ascontiguousarray(a, dtype=np.float64)
        if not fl._command_of(a, self._command, self._f, self._i):
            return fl.STEP_BAD_ACTION
        ok = self._loop.period(self._command, self._noise[self._i[fl.I_NOISE_ROW]])
        return fl._observe(ok, self._loop.measured, self._loop.replica_angle, self._f, self._i,
                           self._ref, self._high, self._obs, self._obs32)

    # --- rendering ----------------------------------------------------------------------------
    def render(self):
        """The frame (uint8, (480, 480, 3)) in "rgb_array" mode; draws the window in "human"."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode")
            return None
        if self._loop is None:
            raise ParameterError(f"{type(self).__name__}.render() called before reset()")
        from ..viz.env_frame import FrameRenderer
        plant = self._loop.plant
        if self._renderer is None:
            tripod = getattr(plant, "tripod", None) if self.plant_kind in ("fem", "reduced") else None
            self._renderer = FrameRenderer(tripod=tripod, human=self.render_mode == "human")
        nodes = plant.snapshot() if self._renderer.tripod is not None else None
        frame = self._renderer.draw(self._loop.P_true, self._loop.angle, self._ref[int(self._i[0])],
                                    self._trail, nodes,
                                    f"{self.task} on {self.plant_kind}, t = {int(self._i[0]) * self.period_s:.2f} s")
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class TripodReachEnv(TripodEnv):
    """``softtripod/TripodReach-v0``: bring P to a target in the workspace.

    Parameters
    ----------
    render_mode, plant, mesh, action_mode, disturbance, randomise, episode_s, frame_rate_hz,
    latency_s, noise_mm, grid_steps, max_increment_deg, success_mm, hold_s, action_cost
        As :class:`TripodEnv` (``task="reach"``; episodes of 2 s by default).
    """

    def __init__(self, render_mode: str | None = None, plant: str = "nominal", mesh: str = "coarse",
                 action_mode: str = "angle", disturbance: str | None = None, randomise=False,
                 episode_s: float = 2.0, frame_rate_hz: float = 120.0, latency_s: float = 0.005,
                 noise_mm: float = 0.2, grid_steps: int = 10, max_increment_deg: float = 4.5,
                 success_mm: float = 1.0, hold_s: float = 0.2, action_cost: float = 0.1):
        super().__init__(render_mode, "reach", plant, mesh, action_mode, "random", disturbance,
                         randomise, episode_s, frame_rate_hz, latency_s, noise_mm, grid_steps,
                         max_increment_deg, success_mm, hold_s, action_cost)


class TripodTrackEnv(TripodEnv):
    """``softtripod/TripodTrack-v0``: follow the paper's or a random reference.

    Parameters
    ----------
    render_mode, plant, mesh, action_mode, reference, disturbance, randomise, episode_s,
    frame_rate_hz, latency_s, noise_mm, grid_steps, max_increment_deg, action_cost
        As :class:`TripodEnv` (``task="track"``; episodes of 10 s by default).
    """

    def __init__(self, render_mode: str | None = None, plant: str = "nominal", mesh: str = "coarse",
                 action_mode: str = "angle", reference: str = "random",
                 disturbance: str | None = None, randomise=False, episode_s: float = 10.0,
                 frame_rate_hz: float = 120.0, latency_s: float = 0.005, noise_mm: float = 0.2,
                 grid_steps: int = 10, max_increment_deg: float = 4.5, action_cost: float = 0.1):
        super().__init__(render_mode, "track", plant, mesh, action_mode, reference, disturbance,
                         randomise, episode_s, frame_rate_hz, latency_s, noise_mm, grid_steps,
                         max_increment_deg, 1.0, 0.2, action_cost)
