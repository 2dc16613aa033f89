"""The multi-rate closed loop: servo model -> plant -> motion capture -> controller.

Engines. When every component has a compiled kernel (the nominal plant, the servo models, the
motion capture, the controllers of :mod:`softtripod.control` with a homogeneous-family
differentiator), :func:`run_closed_loop` composes their kernels into one compiled loop
(:mod:`softtripod.simulation.compiled_loop`); otherwise (a plant written in Python such as the FEM
plant, a controller or differentiator of one's own) it steps the components from Python. Both
engines call the same kernels in the same order on the same grid and give the same record.

Timing. The loop runs on a grid of step ``dt_s`` (default: a tenth of the frame period). The servo
and the plant advance by exactly ``dt_s`` each step, so a plant may reuse factorisations. Frame k
is captured at grid step round(k T_frame / dt_s) and delivered round(latency / dt_s) steps later;
with ``control_rate_hz`` None the controller updates on every delivered frame, otherwise on its own
ticks round(j T_ctrl / dt_s) with the newest delivered frame (holding its command when none is new).
Commands are held (zero-order hold) until the next update. Choose ``dt_s`` dividing the periods
and the latency for exact timing; the realised times are in the record (``t``, ``t_capture``).

Order within a grid step: capture (from the plant's state at that instant), delivery, controller
update, then servo and plant advance to the next step.

What the controller is told about the input (NOTES.md erratum 8): ``u_applied`` must be the servo
angle when the frame was captured. A real loop cannot measure it, but it can run a replica of the
servo model fed the same commands and read it ``latency_s`` before the frame's arrival; that is the
default here (``u_feedback="replica"``). The replica has the servo's range, rate limit and lag but
not its whole-degree grid and dead band (:meth:`ServoConfig.replica`): the law keeps its own
unrounded increments and the rounding becomes one more part of d (NOTES.md item 9). ``"true"``
reads the simulated servo itself, grid included, at the capture step (for diagnosis), and
``"command"`` passes the latest command instead (the mistake NOTES.md warns about).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from typing import Callable

import numpy as np

from .._validation import as_vector, check_positive
from ..control.base import Controller
from ..errors import ParameterError, ParameterTypeError, ResourceLimitError, SofttripodError
from .mocap import MotionCapture, MotionCaptureConfig
from .plant import Plant
from .record import RunResult
from .references import Reference
from .servo import ServoConfig, ServoModel

__all__ = ["run_closed_loop", "LoopTiming", "U_FEEDBACK_MODES", "ENGINES", "RunEstimate",
           "estimate_run", "MAX_RUN_BYTES", "MAX_TIME_STEPS", "compiled_engine_supported"]

U_FEEDBACK_MODES = ("replica", "true", "command")
#: Engines of :func:`run_closed_loop`: compiled when every component has a kernel ("auto"), or
#: always ("compiled": an error otherwise), or the Python loop ("python").
ENGINES = ("auto", "compiled", "python")

#: Largest estimated memory of a run's arrays and records that :meth:`RunEstimate.check` allows, bytes (2 GiB).
MAX_RUN_BYTES = 2 * 1024 ** 3
#: Largest number of time steps (grid steps x plant sub-steps) :meth:`RunEstimate.check` allows.
#: The python loop takes about 100-300 us per grid step on a 2-core machine, so 1e7 time steps at
#: the default 2 plant sub-steps per grid step are of the order of 10-25 minutes.
MAX_TIME_STEPS = 10_000_000

# Memory per item, bytes, measured with tracemalloc on the shipped examples/step_y.toml (2 s and 8 s):
# the python loop holds 3.5-4.1 kB per controller update (the rows as Python objects with the
# diagnostics, then the RunResult arrays); the compiled loop about 1 kB per frame (pre-drawn
# markers, output arrays). Both keep (N + 1, 3) float64 angle histories per grid step (two in the
# python loop); the python loop's capture and tick schedules cost three 8-byte arrays and a set
# entry (about 100 bytes) per item.
_PY_BYTES_PER_UPDATE = 4096
_PY_BYTES_PER_SCHEDULED = 128
_COMPILED_BYTES_PER_FRAME = 1024
_BYTES_PER_GRID_STEP = {"python": 48, "compiled": 24}


def _fmt_bytes(n: float) -> str:
    for unit, size in (("TiB", 2 ** 40), ("GiB", 2 ** 30), ("MiB", 2 ** 20), ("kiB", 2 ** 10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


@dataclasses.dataclass(frozen=True)
class RunEstimate:
    """What a closed-loop run will allocate and step through, estimated before it starts.

    Parameters
    ----------
    grid_steps : float
        Steps of the loop's grid (duration / dt_s).
    plant_substeps : int
        Integration sub-steps of the plant per grid step (1 when unknown, e.g. the FEM plant).
    frames : float
        Motion-capture frames.
    updates : float
        Controller updates (rows of the record).
    bytes : float
        Memory of the loop's arrays and records, bytes (a rough upper estimate).
    dt_s : float
        Grid step, s.
    """

    grid_steps: float
    plant_substeps: int
    frames: float
    updates: float
    bytes: float
    dt_s: float

    @property
    def time_steps(self) -> float:
        """Grid steps times plant sub-steps: what the run's duration grows with."""
        return self.grid_steps * self.plant_substeps

    def check(self, max_bytes: float | None = None, max_time_steps: float | None = None,
              hint: str = "") -> "RunEstimate":
        """Raise when the run exceeds a limit; return ``self`` otherwise.

        Parameters
        ----------
        max_bytes : float, optional
            Memory limit, bytes (default :data:`MAX_RUN_BYTES`).
        max_time_steps : float, optional
            Limit on :attr:`time_steps` (default :data:`MAX_TIME_STEPS`).
        hint : str
            Appended to the message (e.g. how to lift the limit).

        Raises
        ------
        ResourceLimitError
            One line with what the run would need and the limits.
        """
        # the module's limits are read now, not at import, so that they can be changed at run time
        max_bytes = MAX_RUN_BYTES if max_bytes is None else max_bytes
        max_time_steps = MAX_TIME_STEPS if max_time_steps is None else max_time_steps
        over = []
        if self.time_steps > max_time_steps:
            over.append(f"{self.time_steps:.3g} time steps ({self.grid_steps:.3g} grid steps of "
                        f"{self.dt_s:.3g} s x {self.plant_substeps} plant sub-steps; limit "
                        f"{max_time_steps:.3g})")
        if self.bytes > max_bytes:
            over.append(f"about {_fmt_bytes(self.bytes)} of memory for {self.updates:.3g} "
                        f"controller updates and {self.frames:.3g} frames (limit "
                        f"{_fmt_bytes(max_bytes)})")
        if over:
            raise ResourceLimitError(f"the run would need {' and '.join(over)}{hint}")
        return self


def estimate_run(duration_s: float, frame_rate_hz: float, control_rate_hz: float | None = None,
                 dt_s: float | None = None, plant_substeps: int = 1,
                 engine: str = "python") -> RunEstimate:
    """Estimate the steps and memory of a run from its settings alone (nothing is allocated).

    Parameters
    ----------
    duration_s : float
        Simulated time, s (> 0).
    frame_rate_hz : float
        Motion-capture rate, Hz (> 0).
    control_rate_hz : float, optional
        Controller rate, Hz; None = every delivered frame.
    dt_s : float, optional
        Grid step, s; None = a tenth of the frame period (as :class:`LoopTiming`).
    plant_substeps : int
        Plant integration sub-steps per grid step (>= 1).
    engine : {"python", "compiled"}
        The engine of :func:`run_closed_loop` (see :data:`ENGINES`).

    Returns
    -------
    RunEstimate
    """
    owner = "estimate_run"
    duration_s = check_positive(duration_s, "duration_s", owner)
    frame_rate_hz = check_positive(frame_rate_hz, "frame_rate_hz", owner)
    if engine not in _BYTES_PER_GRID_STEP:
        raise ParameterError(f"The 'engine' parameter of {owner} must be one of "
                         f"{', '.join(_BYTES_PER_GRID_STEP)}; got {engine!r}")
    if isinstance(plant_substeps, bool) or not isinstance(plant_substeps, int) or plant_substeps < 1:
        raise ParameterError(f"The 'plant_substeps' parameter of {owner} must be an integer >= 1; "
                         f"got {plant_substeps!r}")
    dt = 0.1 / frame_rate_hz if dt_s is None else check_positive(dt_s, "dt_s", owner)
    # floats throughout: a mistaken setting (1e9 Hz, 1e9 s) must give a number, not an allocation
    grid = math.floor(duration_s / dt) + 1.0
    frames = math.floor(duration_s * frame_rate_hz) + 1.0
    if control_rate_hz is None:
        ticks, updates = 0.0, frames
    else:
        ticks = math.floor(duration_s * check_positive(control_rate_hz, "control_rate_hz", owner)) + 1.0
        updates = min(ticks, frames)
    if engine == "python":
        nbytes = (grid * _BYTES_PER_GRID_STEP["python"] + (frames + ticks) * _PY_BYTES_PER_SCHEDULED
                  + updates * _PY_BYTES_PER_UPDATE)
    else:
        nbytes = grid * _BYTES_PER_GRID_STEP["compiled"] + frames * _COMPILED_BYTES_PER_FRAME
    return RunEstimate(grid_steps=grid, plant_substeps=plant_substeps, frames=frames,
                       updates=updates, bytes=nbytes, dt_s=dt)


def _as_servo(servo) -> ServoModel:
    if servo is None:
        return ServoModel(ServoConfig())
    if isinstance(servo, ServoConfig):
        return ServoModel(servo)
    if isinstance(servo, ServoModel):
        return servo
    raise ParameterTypeError(f"The 'servo' parameter of run_closed_loop must be a ServoModel or "
                             f"ServoConfig; got {type(servo).__name__}")


def _as_mocap(mocap) -> MotionCapture:
    if mocap is None:
        return MotionCapture(MotionCaptureConfig())
    if isinstance(mocap, MotionCaptureConfig):
        return MotionCapture(mocap)
    if isinstance(mocap, MotionCapture):
        return mocap
    raise ParameterTypeError(f"The 'mocap' parameter of run_closed_loop must be a MotionCapture "
                             f"or MotionCaptureConfig; got {type(mocap).__name__}")


class LoopTiming:
    """The grid schedule of a run (all in grid steps of ``dt_s``).

    Parameters
    ----------
    duration_s : float
        Length of the run, s (> 0).
    frame_rate_hz : float
        Motion-capture rate, Hz.
    latency_s : float
        Capture-to-delivery delay, s.
    control_rate_hz : float or None
        Controller rate, Hz; None = update on every delivered frame.
    dt_s : float or None
        Grid step, s; None = a tenth of the frame period.
    """

    def __init__(self, duration_s: float, frame_rate_hz: float, latency_s: float,
                 control_rate_hz: float | None = None, dt_s: float | None = None):
        owner = "run_closed_loop"
        self.duration_s = check_positive(duration_s, "duration_s", owner)
        frame_period = 1.0 / check_positive(frame_rate_hz, "frame_rate_hz", owner)
        self.dt_s = frame_period / 10.0 if dt_s is None else check_positive(dt_s, "dt_s", owner)
        if self.dt_s > frame_period * (1 + 1e-9):
            raise ParameterError(f"The 'dt_s' parameter of {owner} must not exceed the frame period "
                             f"{frame_period:.6g} s; got {dt_s!r}")
        self.n_steps = int(round(self.duration_s / self.dt_s))
        n_frames = int(math.floor(self.duration_s / frame_period + 1e-9)) + 1
        self.capture_steps = np.round(np.arange(n_frames) * frame_period / self.dt_s).astype(np.int64)
        self.latency_steps = int(round(latency_s / self.dt_s))
        self.control_rate_hz = control_rate_hz
        if control_rate_hz is None:
            self.tick_steps = None
        else:
            period = 1.0 / check_positive(control_rate_hz, "control_rate_hz", owner)
            if period < self.dt_s * (1 - 1e-9):
                raise ParameterError(f"The 'control_rate_hz' parameter of {owner} must not exceed "
                                 f"1 / dt_s = {1 / self.dt_s:.6g} Hz; got {control_rate_hz!r}")
            n_ticks = int(math.floor(self.duration_s / period + 1e-9)) + 1
            self.tick_steps = np.unique(np.round(np.arange(n_ticks) * period / self.dt_s).astype(np.int64))

    @property
    def rate_hz(self) -> float:
        """Nominal controller rate (the frame rate when event-driven), Hz."""
        if self.control_rate_hz is not None:
            return float(self.control_rate_hz)
        return 1.0 / (float(np.diff(self.capture_steps[:2])[0]) * self.dt_s) \
            if self.capture_steps.size > 1 else 1.0 / self.dt_s


class _Log:
    def __init__(self):
        self.rows: dict[str, list] = {k: [] for k in (
            "t", "t_capture", "P_true", "P_meas", "reference", "u_cmd", "u_applied", "u_feedback")}
        self.diag: list[dict] = []

    def add(self, diag: dict, **row) -> None:
        for key, value in row.items():
            self.rows[key].append(value)
        self.diag.append(diag)

    def result(self, meta: dict) -> RunResult:
        n = len(self.rows["t"])
        names: list[str] = []
        for d in self.diag:
            names += [k for k in d if k not in names]
        diagnostics = {}
        for name in names:
            width = next(np.size(d[name]) for d in self.diag if name in d)
            arr = np.full((n, width), np.nan)
            for i, d in enumerate(self.diag):
                if name in d and np.size(d[name]) == width:
                    arr[i] = np.ravel(d[name])
            diagnostics[name] = arr

        def stack(key, shape):
            return np.array(self.rows[key], float).reshape((n,) + shape)
        return RunResult(t=stack("t", ()), t_capture=stack("t_capture", ()),
                         P_true=stack("P_true", (3,)), P_meas=stack("P_meas", (3,)),
                         reference=stack("reference", (3, 3)), u_cmd=stack("u_cmd", (3,)),
                         u_applied=stack("u_applied", (3,)), u_feedback=stack("u_feedback", (3,)),
                         diagnostics=diagnostics, meta=meta)


def _meta(dt, L, control_rate_hz, timing, frames, dropped, u_feedback, servo, reference,
          engine) -> dict:
    return {"dt_s": dt, "latency_steps": L, "control_rate_hz": control_rate_hz,
            "rate_hz": timing.rate_hz, "frames": frames, "frames_dropped": dropped,
            "u_feedback": u_feedback, "u_min": servo.config.u_min, "u_max": servo.config.u_max,
            "rate_max": servo.config.rate_max_rad_s, "step_times": reference.step_times(), "duration_s": timing.duration_s,
            "engine": engine}


def compiled_engine_supported(plant, controller) -> bool:
    """Whether :func:`run_closed_loop` can compose compiled kernels for this plant and controller.

    True for a :class:`~softtripod.simulation.nominal_plant.NominalPlant` and any controller of
    :mod:`softtripod.control` whose differentiator (if it has one) belongs to the homogeneous
    family; the servo and motion-capture models always have kernels.

    Parameters
    ----------
    plant : Plant
        The plant.
    controller : Controller
        The controller.
    """
    from .nominal_plant import NominalPlant
    has_kernel = getattr(controller, "has_kernel", None)
    return (isinstance(plant, NominalPlant) and type(plant).step is NominalPlant.step
            and callable(has_kernel) and bool(has_kernel()))


def run_closed_loop(plant: Plant, controller: Controller, reference: Reference, duration_s: float,
                    servo=None, mocap=None, control_rate_hz: float | None = None,
                    dt_s: float | None = None, u0=None, u_feedback: str = "replica",
                    progress: Callable[[float, float], None] | None = None,
                    engine: str = "auto") -> RunResult:
    """Simulate the closed loop for ``duration_s`` seconds and return the tidy record.

    Parameters
    ----------
    plant : Plant
        The simulated robot (any :class:`~softtripod.simulation.plant.Plant`).
    controller : Controller
        Any :class:`~softtripod.control.base.Controller`; reset on the first delivered frame.
    reference : Reference
        P_r(t) with derivatives (mm, mm/s, mm/s^2); the controller gets it at the capture time.
    duration_s : float
        Simulated time, s (> 0).
    servo : ServoModel or ServoConfig, optional
        Actuator model (default SG90 :class:`ServoConfig`).
    mocap : MotionCapture or MotionCaptureConfig, optional
        Sensor model (default 120 Hz, 5 ms, 0.2 mm).
    control_rate_hz : float, optional
        Controller rate, Hz; None (default) = update on every delivered frame.
    dt_s : float, optional
        Grid step of the servo and plant, s (default: a tenth of the frame period).
    u0 : array_like, shape (3,), optional
        Initial arm angles, rad (default zeros); the plant starts at rest there.
    u_feedback : {"replica", "true", "command"}
        Source of the controller's ``u_applied`` (see the module notes).
    progress : callable(done_s, total_s), optional
        Called about a hundred times during the run, the last time at the end.
    engine : {"auto", "compiled", "python"}
        "auto" (default): the compiled loop when :func:`compiled_engine_supported`, else the
        Python loop; "compiled": the compiled loop or an error; "python": the Python loop. Both
        give the same record.

    Returns
    -------
    RunResult
        One row per controller update; ``meta`` has the timing, the frame counts and the
        ``engine`` used.

    Raises
    ------
    SofttripodError
        From the plant, servo, sensor or controller (e.g. ``SimulationDiverged``,
        ``NonFiniteError``); the rows recorded until then are attached as ``exc.partial_result``.
    """
    owner = "run_closed_loop"
    if not isinstance(plant, Plant):
        raise ParameterTypeError(f"The 'plant' parameter of {owner} must be a Plant; "
                                 f"got {type(plant).__name__}")
    if not isinstance(controller, Controller):
        raise ParameterTypeError(f"The 'controller' parameter of {owner} must be a Controller; "
                                 f"got {type(controller).__name__}")
    if not isinstance(reference, Reference):
        raise ParameterTypeError(f"The 'reference' parameter of {owner} must be a Reference; "
                                 f"got {type(reference).__name__}")
    if u_feedback not in U_FEEDBACK_MODES:
        raise ParameterError(f"The 'u_feedback' parameter of {owner} must be one of "
                             f"{', '.join(U_FEEDBACK_MODES)}; got {u_feedback!r}")
    if engine not in ENGINES:
        raise ParameterError(f"The 'engine' parameter of {owner} must be one of "
                             f"{', '.join(ENGINES)}; got {engine!r}")
    compiled = engine != "python" and compiled_engine_supported(plant, controller)
    if engine == "compiled" and not compiled:
        raise ParameterError(f"The compiled engine of {owner} needs a NominalPlant and a controller "
                             f"of softtripod.control with a homogeneous-family differentiator; got "
                             f"{type(plant).__name__} and {type(controller).__name__}")
    servo, mocap = _as_servo(servo), _as_mocap(mocap)
    u0 = np.zeros(3) if u0 is None else as_vector(u0, "u0", owner, 3)
    mocap.reset()
    timing = LoopTiming(duration_s, mocap.config.rate_hz, mocap.config.latency_s, control_rate_hz,
                        dt_s)
    dt, n_steps, L = timing.dt_s, timing.n_steps, timing.latency_steps
    u_now = servo.reset(u0)
    plant.reset(u_now)
    if compiled:
        from . import compiled_loop

        def meta(frames, dropped):
            return _meta(dt, L, control_rate_hz, timing, frames, dropped, u_feedback, servo,
                         reference, "compiled")
        return compiled_loop.run(controller, plant.kernel(), reference, timing, servo, mocap, u0,
                                 u_feedback, progress, meta)
    replica = ServoModel(servo.config.replica())
    replica.reset(u0)
    command = u_now.copy()

    # Angle histories indexed by grid step, for the angle at a frame's capture.
    true_hist = np.empty((n_steps + 1, 3))
    replica_hist = np.empty((n_steps + 1, 3))
    true_hist[0] = replica_hist[0] = u_now
    captures = set(int(s) for s in timing.capture_steps if s <= n_steps)
    ticks = None if timing.tick_steps is None else set(int(s) for s in timing.tick_steps)
    in_flight: deque = deque()
    newest = None
    started = False
    log = _Log()
    # Plants with signals of their own (the FEM plants' servo torques) log them on each row.
    plant_diagnostics = type(plant).diagnostics is not Plant.diagnostics
    frames = dropped = 0
    report_every = max(1, n_steps // 100)

    try:
        for n in range(n_steps + 1):
            t = n * dt
            if n in captures:
                sample = mocap.capture(plant.markers(), t)
                frames += 1
                if sample.dropped:
                    dropped += 1
                else:
                    in_flight.append((n + L, n, sample))
            delivered = []
            while in_flight and in_flight[0][0] <= n:
                delivered.append(in_flight.popleft())
            if ticks is None:
                to_use = delivered
            else:
                if delivered:
                    newest = delivered[-1]
                to_use = [newest] if (n in ticks and newest is not None) else []
                if to_use:
                    newest = None
            for n_arrival, n_cap, sample in to_use:
                if u_feedback == "replica":
                    # What a real loop can compute: its replica, one nominal latency before arrival.
                    fed = replica_hist[max(0, n_arrival - L)]
                elif u_feedback == "true":
                    fed = true_hist[n_cap]
                else:
                    fed = command
                ref_c = reference.evaluate(sample.t_capture_s)
                if not started:
                    controller.reset(sample.position_mm, sample.t_capture_s, np.array(fed, float))
                    started, diag = True, {}
                else:
                    command = np.asarray(controller.step(sample.position_mm, sample.t_capture_s, ref_c,
                                                         fed), float).copy()
                    diag = {k: np.array(v, float) for k, v in controller.diagnostics().items()}
                if plant_diagnostics:
                    diag.update((k, np.array(v, float)) for k, v in plant.diagnostics().items())
                log.add(diag, t=t, t_capture=sample.t_capture_s, P_true=plant.position,
                        P_meas=sample.position_mm, reference=reference.evaluate(t), u_cmd=command.copy(),
                        u_applied=true_hist[n].copy(), u_feedback=np.array(fed, float))
            if progress is not None and (n % report_every == 0 or n == n_steps):
                progress(t, timing.duration_s)
            if n == n_steps:
                break
            u_next = servo.step(command, dt)
            replica_hist[n + 1] = replica.step(command, dt)
            plant.step(u_next, dt)
            true_hist[n + 1] = u_next
    except SofttripodError as exc:
        # nothing is lost: the rows recorded so far travel with the error
        exc.partial_result = log.result(_meta(dt, L, control_rate_hz, timing, frames, dropped,
                                              u_feedback, servo, reference, "python"))
        raise
    return log.result(_meta(dt, L, control_rate_hz, timing, frames, dropped, u_feedback, servo,
                            reference, "python"))
