"""The closed loop of :func:`~softtripod.simulation.runner.run_closed_loop` in one compiled function.

Used by the runner whenever every component has a compiled kernel: the
:class:`~softtripod.simulation.nominal_plant.NominalPlant` (:func:`plant_step`), the servo and
its replica (:func:`servo_step`), the motion capture (:func:`measure`) and the controller with
its differentiator (:func:`~softtripod.control.kernels.controller_step`). The loop owns none of
their arithmetic: it steps the components' own records with the components' own kernels, in the
order and on the grid of the Python loop, so the two give the same numbers (the runner's tests
check it for every controller mode).

Setup: the marker noise is drawn in one batch (:meth:`MotionCapture.draw_markers`, the numbers of
the streaming ``capture``), the reference is evaluated once at the capture and update times, and
the work arrays that never leave a run are reused by the next one (:class:`_Scratch`).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from ..control.kernels import OK as _CONTROLLER_OK
from ..control.kernels import controller_step
from ..errors import ParameterTypeError, SofttripodError
from .mocap import MotionCapture, measure
from .nominal_plant import PlantKernel, diverged, plant_markers, plant_step, substeps
from .record import RunResult
from .references import Reference
from .servo import ServoModel, lag_decay, servo_step

__all__ = []

# Largest set of work arrays kept between runs (about 140 000 frames), bytes.
_KEEP_BYTES = 16 * 2 ** 20
# Codes returned by the loop.
_DONE, _NEEDS_RESET, _PAUSED, _CONTROLLER_FAILED, _PLANT_DIVERGED = 0, 1, 2, 3, 4
# Sources of u_applied (runner.U_FEEDBACK_MODES).
FEEDBACK_CODES = {"replica": 0, "true": 1, "command": 2}

#: Progress of a run between calls of the loop.
LOOP_STATE = np.dtype([
    ("n", np.int64),            # grid step
    ("events_done", np.bool_),  # the capture and updates of step n have run
    ("k_capture", np.int64),    # next frame to capture
    ("k_deliver", np.int64),    # next frame to deliver
    ("k_tick", np.int64),       # next controller tick (ticked runs)
    ("newest", np.int64),       # newest delivered frame not yet used (ticked runs), -1 = none
    ("started", np.bool_),      # the controller has been reset
    ("row", np.int64),          # rows recorded
    ("k_event", np.int64),      # frame of the controller's reset or failed update
    ("status", np.int64),       # the controller's status when it failed
    ("command", np.float64, 3),  # the command held by the servos, rad
], align=True)


class Schedule(NamedTuple):
    """Grid steps of the events (see :class:`~softtripod.simulation.runner.LoopTiming`)."""

    n_steps: int
    dt: float
    latency: int
    capture_steps: np.ndarray   # (frames,) int64
    tick_steps: np.ndarray      # (ticks,) int64; empty = update on every delivered frame
    feedback: int               # FEEDBACK_CODES
    report_every: int           # pause for the progress callback every so many steps (0 = never)


class Sensor(NamedTuple):
    """Pre-drawn motion-capture frames."""

    dropped: np.ndarray         # (frames,) bool
    unit_noise: np.ndarray      # (frames, 3, 3), standard deviation 1
    noise_mm: float
    centre: np.ndarray          # (3,) mm
    measured: np.ndarray        # (frames, 3) mm, written at capture
    true_markers: np.ndarray    # (3, 3) work
    markers: np.ndarray         # (3, 3) work


class Servos(NamedTuple):
    """The servo and its replica (the controller's estimate of the applied angle)."""

    prm: np.ndarray
    state: np.ndarray
    decay: float
    replica_prm: np.ndarray
    replica_state: np.ndarray
    replica_decay: float
    true_hist: np.ndarray       # (n_steps + 1, 3) rad
    replica_hist: np.ndarray    # (n_steps + 1, 3) rad


class Plant(NamedTuple):
    """The plant's kernel records and the sub-steps per grid step."""

    kernel: PlantKernel
    n_sub: int
    ws: np.ndarray              # (5, 6) work of the RK4 stages
    xu: np.ndarray              # (3, 6) work: state and angles


class Controller(NamedTuple):
    """The controller's records (from its ``kernel()``)."""

    prm: np.ndarray
    state: np.ndarray
    diff_prm: np.ndarray
    diff_state: np.ndarray
    state_words: np.ndarray     # the state record seen as float64 words (a view)
    saved_words: np.ndarray     # (k,) int64: the words of the diagnostics, in their order


class References(NamedTuple):
    """P_r rows at the capture time and at the update time of each frame (or tick)."""

    values: np.ndarray          # (M, 3, 3)
    at_capture: np.ndarray      # (frames,) int64 rows of values
    at_update: np.ndarray       # (frames or ticks,) int64 rows of values


class Rows(NamedTuple):
    """The record, one row per controller update (:class:`RunResult`'s arrays)."""

    t: np.ndarray
    t_capture: np.ndarray
    P_true: np.ndarray
    P_meas: np.ndarray
    reference: np.ndarray
    u_cmd: np.ndarray
    u_applied: np.ndarray
    u_feedback: np.ndarray


@numba.njit(cache=True)
def _events(ls, n, sched, sensor, plant):
    """Capture at step n, then the deliveries; returns (frame to use now, its tick), -1 = none.
    (:func:`_loop` captures on records it unpacked once.)"""
    k = ls.k_capture
    if k < sched.capture_steps.shape[0] and sched.capture_steps[k] == n:
        plant_markers(plant.kernel.state, plant.kernel.marker_offsets, sensor.true_markers)
        measure(sensor.true_markers, sensor.unit_noise[k], sensor.noise_mm, sensor.centre,
                sensor.markers, sensor.measured[k])
        ls.k_capture = k + 1
    return _deliveries(ls, n, sched.capture_steps, sched.tick_steps, sched.latency, sensor.dropped)


@numba.njit(cache=True)
def _deliveries(ls, n, capture_steps, tick_steps, latency, dropped):
    """The frames delivered at step n; returns (frame to use now, its tick), -1 = none."""
    event_driven = tick_steps.shape[0] == 0
    use = -1
    while ls.k_deliver < ls.k_capture and capture_steps[ls.k_deliver] + latency <= n:
        kd = ls.k_deliver
        ls.k_deliver = kd + 1
        if dropped[kd]:
            continue
        if event_driven:
            use = kd
        else:
            ls.newest = kd
    if event_driven:
        return use, use
    n_ticks = tick_steps.shape[0]
    while ls.k_tick < n_ticks and tick_steps[ls.k_tick] < n:
        ls.k_tick += 1
    if ls.k_tick < n_ticks and tick_steps[ls.k_tick] == n and ls.newest >= 0:
        use = ls.newest
        ls.newest = -1
        return use, ls.k_tick
    return -1, -1


@numba.njit(cache=True)
def _fed(ls, sched, servos, n_cap):
    """u_applied given to the controller (runner.run_closed_loop's u_feedback)."""
    if sched.feedback == 0:
        return servos.replica_hist[n_cap]
    if sched.feedback == 1:
        return servos.true_hist[n_cap]
    return ls.command.copy()


@numba.njit(cache=True)
def _record(ls, n, k, fed, sched, sensor, servos, plant, ref, rows):
    row = ls.row
    rows.t[row] = n * sched.dt
    rows.t_capture[row] = sched.capture_steps[k] * sched.dt
    x = plant.kernel.state[0].x
    for i in range(3):
        rows.P_true[row, i] = x[i]
        rows.P_meas[row, i] = sensor.measured[k, i]
        rows.u_cmd[row, i] = ls.command[i]
        rows.u_applied[row, i] = servos.true_hist[n, i]
        rows.u_feedback[row, i] = fed[i]
    rows.reference[row] = ref
    ls.row = row + 1


@numba.njit(cache=True)
def _advance(ls, n, sched, servos, plant):
    """Servos and plant from step n to n + 1 under the held command; False if the plant diverged.
    (:func:`_loop` does the same on records it unpacked once.)"""
    servo_step(servos.prm, servos.state, ls.command, sched.dt, servos.decay)
    servo_step(servos.replica_prm, servos.replica_state, ls.command, sched.dt,
               servos.replica_decay)
    angle = servos.state[0].angle
    k = plant.kernel
    if not plant_step(k.mats, k.vec, k.pushes, k.masses, k.state, angle, sched.dt, plant.n_sub,
                      plant.ws, plant.xu):
        return False
    for i in range(3):
        servos.true_hist[n + 1, i] = angle[i]
        servos.replica_hist[n + 1, i] = servos.replica_state[0].angle[i]
    ls.n = n + 1
    ls.events_done = False
    return True


@numba.njit(cache=True)
def _pause(ls, sched, n):
    ls.events_done = True
    return sched.report_every > 0 and (n % sched.report_every == 0 or n == sched.n_steps)


@numba.njit(cache=True)
def _until_start(loop_state, sched, sensor, servos, plant, refs, rows):
    """Run until the first frame the controller is to use (recorded as row 0; the controller is
    then reset from Python), the end, a progress pause or a plant failure; returns the code."""
    ls = loop_state[0]
    while True:
        n = ls.n
        if not ls.events_done:
            use, upd = _events(ls, n, sched, sensor, plant)
            if use >= 0:
                fed = _fed(ls, sched, servos, sched.capture_steps[use])
                _record(ls, n, use, fed, sched, sensor, servos, plant,
                        refs.values[refs.at_update[upd]], rows)
                ls.started = True
                ls.k_event = use
                ls.events_done = True
                return _NEEDS_RESET
            if _pause(ls, sched, n):
                return _PAUSED
        if n == sched.n_steps:
            return _DONE
        if not _advance(ls, n, sched, servos, plant):
            return _PLANT_DIVERGED


@numba.njit(cache=True)
def _loop(loop_state, sched, sensor, servos, plant, ctrl, refs, rows, saved):
    """Run with the controller to the end, a progress pause or a failure; returns the code.
    ``saved[row]`` receives the diagnostics' words of the controller's state after each update."""
    ls = loop_state[0]
    words = ctrl.state_words
    index = ctrl.saved_words
    # the records unpacked once: taking an array out of a tuple inside the loop costs a
    # reference count each time
    c_prm, c_state, d_prm, d_state = ctrl.prm, ctrl.state, ctrl.diff_prm, ctrl.diff_state
    s_prm, s_state, r_prm, r_state = servos.prm, servos.state, servos.replica_prm, servos.replica_state
    true_hist, replica_hist = servos.true_hist, servos.replica_hist
    k = plant.kernel
    mats, vec, pushes, masses, p_state = k.mats, k.vec, k.pushes, k.masses, k.state
    ws, xu = plant.ws, plant.xu
    measured, ref_values, at_capture = sensor.measured, refs.values, refs.at_capture
    unit_noise, dropped, centre = sensor.unit_noise, sensor.dropped, sensor.centre
    true_markers, markers, offsets = sensor.true_markers, sensor.markers, k.marker_offsets
    capture_steps, tick_steps = sched.capture_steps, sched.tick_steps
    n_frames = capture_steps.shape[0]
    dt = sched.dt
    angle = s_state[0].angle
    replica_angle = r_state[0].angle
    while True:
        n = ls.n
        if not ls.events_done:
            kc = ls.k_capture
            if kc < n_frames and capture_steps[kc] == n:
                plant_markers(p_state, offsets, true_markers)
                measure(true_markers, unit_noise[kc], sensor.noise_mm, centre, markers,
                        measured[kc])
                ls.k_capture = kc + 1
            use, upd = _deliveries(ls, n, capture_steps, tick_steps, sched.latency, dropped)
            if use >= 0:
                n_cap = capture_steps[use]
                fed = _fed(ls, sched, servos, n_cap)
                status = controller_step(c_prm, c_state, d_prm, d_state, measured[use], n_cap * dt,
                                         ref_values[at_capture[use]], fed)
                if status != _CONTROLLER_OK:
                    ls.k_event = use
                    ls.status = status
                    return _CONTROLLER_FAILED
                u = c_state[0].u
                for i in range(3):
                    ls.command[i] = u[i]
                out = saved[ls.row]
                for j in range(index.shape[0]):
                    out[j] = words[index[j]]
                _record(ls, n, use, fed, sched, sensor, servos, plant,
                        ref_values[refs.at_update[upd]], rows)
            if _pause(ls, sched, n):
                return _PAUSED
        if n == sched.n_steps:
            return _DONE
        # _advance on the unpacked records
        servo_step(s_prm, s_state, ls.command, dt, servos.decay)
        servo_step(r_prm, r_state, ls.command, dt, servos.replica_decay)
        if not plant_step(mats, vec, pushes, masses, p_state, angle, dt, plant.n_sub, ws, xu):
            return _PLANT_DIVERGED
        for i in range(3):
            true_hist[n + 1, i] = angle[i]
            replica_hist[n + 1, i] = replica_angle[i]
        ls.n = n + 1
        ls.events_done = False


class _Scratch:
    """Work arrays of one run that never leave it (marker noise, measurements, angle histories),
    kept for the next run: fresh multi-megabyte arrays cost their page faults (about 0.2 ms per
    megabyte) on every call. One set of at most ``_KEEP_BYTES`` is kept; a run that finds none
    (the first, or one nested in another's progress callback) allocates its own.
    """

    _spare: list = []

    def __init__(self):
        self._buffers = {}

    @classmethod
    def take(cls) -> "_Scratch":
        try:
            return cls._spare.pop()
        except IndexError:
            return cls()

    def array(self, name: str, shape: tuple) -> np.ndarray:
        """A C-contiguous float64 array of ``shape`` (contents undefined)."""
        size = int(np.prod(shape))
        buf = self._buffers.get(name)
        if buf is None or buf.size < size:
            buf = self._buffers[name] = np.empty(size)
        return buf[:size].reshape(shape)

    def give_back(self) -> None:
        """Keep this set for the next run, unless one is kept already or it is large."""
        if not self._spare and sum(b.nbytes for b in self._buffers.values()) <= _KEEP_BYTES:
            self._spare.append(self)


def _references(reference: Reference, at_capture: np.ndarray, at_update: np.ndarray,
                dt: float) -> References:
    """P_r (mm, mm/s, mm/s^2) at the capture steps and at the update steps.

    When the steps cover most of their span (fast capture), one evaluation over the span serves
    both, indexed without copies (the times are the same products step * dt, so the values are
    those of separate calls).
    """
    steps = np.concatenate([at_capture, at_update]).astype(np.int64)
    if steps.size and int(steps.max()) - int(steps.min()) + 1 <= steps.size:
        first = int(steps.min())
        values = reference.evaluate_many(np.arange(first, int(steps.max()) + 1) * dt)
        rows = steps - first
    else:
        values = reference.evaluate_many(steps * dt)
        rows = np.arange(steps.size)
    values = np.ascontiguousarray(values, dtype=float).reshape(-1, 3, 3)
    m = at_capture.size
    return References(values, np.ascontiguousarray(rows[:m]), np.ascontiguousarray(rows[m:]))


def run(controller, kernel: PlantKernel, reference: Reference, timing, servo: ServoModel,
        mocap: MotionCapture, u0: np.ndarray, u_feedback: str, progress, meta) -> RunResult:
    """The compiled run of :func:`~softtripod.simulation.runner.run_closed_loop` (arguments
    checked there); ``kernel`` is the plant's :class:`PlantKernel` after its reset, ``meta`` a
    function of (frames, dropped) giving the record's meta."""
    dt, n_steps, L = timing.dt_s, timing.n_steps, timing.latency_steps
    cap_steps = np.ascontiguousarray(timing.capture_steps[timing.capture_steps <= n_steps])
    ticks = (np.zeros(0, np.int64) if timing.tick_steps is None
             else np.ascontiguousarray(timing.tick_steps, dtype=np.int64))
    n_frames = cap_steps.size
    scratch = _Scratch.take()
    try:
        dropped, unit_noise = mocap.draw_markers(n_frames, scratch.array("markers", (n_frames, 3, 3)))
        sensor = Sensor(dropped, unit_noise, float(mocap.config.noise_mm), mocap.centre_mm,
                        scratch.array("meas", (n_frames, 3)), np.empty((3, 3)), np.empty((3, 3)))
        replica = ServoModel(servo.config.replica())
        replica.reset(u0)
        prm, state = servo.kernel()
        r_prm, r_state = replica.kernel()
        true_hist = scratch.array("hist", (n_steps + 1, 3))
        replica_hist = scratch.array("replica_hist", (n_steps + 1, 3))
        true_hist[0] = state[0]["angle"]
        replica_hist[0] = r_state[0]["angle"]
        servos = Servos(prm, state, lag_decay(dt, prm), r_prm, r_state, lag_decay(dt, r_prm),
                        true_hist, replica_hist)
        loop_plant = Plant(kernel, substeps(dt, kernel.internal_dt), np.empty((5, 6)),
                           np.empty((3, 6)))
        refs = _references(reference, cap_steps, cap_steps + L if ticks.size == 0 else ticks, dt)
        schedule = Schedule(n_steps, dt, L, cap_steps, ticks, FEEDBACK_CODES[u_feedback],
                            0 if progress is None else max(1, n_steps // 100))
        loop_state = np.zeros(1, LOOP_STATE)
        loop_state["newest"] = -1
        loop_state["command"] = state[0]["angle"]
        rows = _rows(n_frames)
        ctrl = saved = names = None
        while True:
            if ctrl is None:
                code = _until_start(loop_state, schedule, sensor, servos, loop_plant, refs, rows)
            else:
                code = _loop(loop_state, schedule, sensor, servos, loop_plant, ctrl, refs, rows,
                             saved)
            ls = loop_state[0]
            if code == _NEEDS_RESET:
                k = int(ls["k_event"])
                controller.reset(sensor.measured[k].copy(), float(cap_steps[k] * dt),
                                 rows.u_feedback[0].copy())
                ck = controller.kernel()
                names, index = _diagnostic_words(ck)
                ctrl = Controller(ck.parameters, ck.state, ck.differentiator_parameters,
                                  ck.differentiator_state, ck.state.view(np.float64), index)
                saved = np.empty((n_frames, index.size))
                continue
            if code == _PAUSED:
                progress(int(ls["n"]) * dt, timing.duration_s)
                continue
            result = _result(rows, int(ls["row"]), names, saved, meta(n_frames, int(dropped.sum())))
            if code == _CONTROLLER_FAILED:
                try:
                    controller.kernel().raise_for_status(int(ls["status"]),
                                                         float(cap_steps[int(ls["k_event"])] * dt))
                except SofttripodError as exc:
                    exc.partial_result = result
                    raise
            if code == _PLANT_DIVERGED:
                exc = diverged((int(ls["n"]) + 1) * dt)
                exc.partial_result = result
                raise exc
            return result
    finally:
        scratch.give_back()


def _rows(n: int) -> Rows:
    return Rows(np.empty(n), np.empty(n), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3, 3)),
                np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)))


def _diagnostic_words(ck) -> tuple[list, np.ndarray]:
    """Names of the controller's diagnostics and the float64 words of its state record that hold
    them (each a (3,) field or one row of a (3, 3) field), in that order."""
    dtype = ck.state.dtype
    if dtype.itemsize % 8 or any(dtype[name].base != np.float64 for name in dtype.names):
        raise ParameterTypeError(f"controller state records must hold float64 fields only; "
                                 f"got {dtype}")
    names, index = [], []
    for name, (field, row) in ck.diagnostics.items():
        start = dtype.fields[field][1] // 8 + (0 if row is None else 3 * row)
        names.append(name)
        index += range(start, start + 3)
    return names, np.array(index, dtype=np.int64)


def _result(rows: Rows, n: int, names, saved, meta: dict) -> RunResult:
    diagnostics = {}
    if names is not None:
        saved = saved[:n]
        saved[:1] = np.nan     # the first row is the controller's reset: no diagnostics
        diagnostics = {name: saved[:, 3 * j:3 * j + 3] for j, name in enumerate(names)}
    return RunResult(t=rows.t[:n], t_capture=rows.t_capture[:n], P_true=rows.P_true[:n],
                     P_meas=rows.P_meas[:n], reference=rows.reference[:n], u_cmd=rows.u_cmd[:n],
                     u_applied=rows.u_applied[:n], u_feedback=rows.u_feedback[:n],
                     diagnostics=diagnostics, meta=meta)
