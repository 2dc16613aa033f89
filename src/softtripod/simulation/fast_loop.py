"""The compiled closed loop: nominal plant + servo + motion capture + the compensating controller.

:func:`run_closed_loop_fast` runs the loop of :func:`~softtripod.simulation.runner.run_closed_loop`
(same grid, same order of events, same random draws) in one numba function, for a
:class:`~softtripod.simulation.nominal_plant.NominalPlant` driven by a
:class:`~softtripod.control.compensating.CompensatingController` whose differentiator belongs to
the homogeneous family (:mod:`softtripod.estimation`).

The differentiator runs through its own compiled kernel (``softtripod.estimation._kernels.advance``)
on its own state, after its own ``reset()``. The law (9)-(10), with the d_hat low-pass and the
output limits, is compiled here from the controller's public parameters (model, Kp, Kd,
d_filter_s, compensate, literal_eq9, input_aware, u_min, u_max, rate_max): calling the controller's own kernel
cost about 1.3 us per step and tied this module to a private signature that changed during
development. ``tests/simulation/test_fast_loop.py`` checks that both paths agree.

Both forms of the law are supported: the paper's, and the input-aware one (the differentiator
sees y - q with q'' = B u_applied integrated exactly, and the estimates are xi + q).
Restrictions: the controller updates on every delivered frame (``control_rate_hz`` None) and
``u_feedback`` is "replica" (the servo without its grid and dead band, as the general runner's) or "true". The diagnostics recorded are ``P_hat``, ``P_dot_hat``, ``P_ddot_hat`` and
``d_hat``. The controller object itself is not stepped (reset it before using it elsewhere).

Setup (about a third of a 10 s run at 1 kHz): the marker noise is drawn in one batch
(:meth:`~softtripod.simulation.mocap.MotionCapture.draw_markers`, the numbers of the streaming
``capture``; its centroid is taken in the kernel), the reference is evaluated once over the grid
when the frames cover it, and the work arrays that never leave a run are reused by the next one
(:class:`_Scratch`), so that only the returned arrays are new memory.
"""

from __future__ import annotations

import numba
import numpy as np

from .._validation import as_vector
from ..errors import NonFiniteError, SimulationDiverged, UnstableGainsError
from ..model.nominal import NominalModel
from ..estimation._kernels import advance as _diff_advance
from .mocap import MotionCapture, MotionCaptureConfig
from .nominal_plant import NominalPlant, _rk4_perturbed, _rk4_plain
from .record import RunResult
from .references import Reference
from .runner import LoopTiming, _as_mocap, _as_servo
from .servo import ServoModel, _advance_with as _servo_advance, _decay as _servo_decay, _quantise

__all__ = ["run_closed_loop_fast", "fast_path_supported"]

# Slots of the integer state ``ints``.
_N, _K_CAP, _K_DEL, _ROW, _STARTED = 0, 1, 2, 3, 4
# Largest set of work arrays kept between runs (about 140 000 frames), bytes.
_KEEP_BYTES = 16 * 2 ** 20
# Kernel return codes.
_DONE, _NEEDS_RESET, _PAUSED, _CTRL_NONFINITE, _CTRL_DIVERGED, _PLANT_DIVERGED = 0, 1, 2, 3, 4, 5


@numba.njit(cache=True, inline="always")
def _law(xi, ref, ua, mats, gains, lim, state, dt, comp, include_input):
    """(9) corrected and (10) with the d_hat low-pass and the output limits, as
    :class:`~softtripod.control.compensating.CompensatingController` computes them.

    ``mats`` rows A_p, A_v, B, B^-1; ``gains`` rows Kp, Kd, tau_d; ``lim`` rows u_min, u_max,
    rate_max; ``state`` rows 0 command (in: previous, out: new), 1 d_hat, 2 filtered d_hat,
    3 and 4 scratch. Returns 0, or 2 for a non-finite command (state row 0 unchanged).
    """
    v = state[3]
    for i in range(3):
        acc = xi[2, i]
        model = 0.0
        for j in range(3):
            model += mats[0, i, j] * xi[0, j] + mats[1, i, j] * xi[1, j]
            if include_input:
                acc -= mats[2, i, j] * ua[j]
        state[1, i] = acc - model
        # the model term A_p P + A_v P' of (10) is the one of (9): computed once
        c = dt / (gains[2, i] + dt)
        state[2, i] += c * (state[1, i] - state[2, i])
        v[i] = (-comp * state[2, i] - model + ref[2, i] + gains[0, i] * (ref[0, i] - xi[0, i])
                + gains[1, i] * (ref[1, i] - xi[1, i]))
    raw = state[4]
    for i in range(3):
        raw[i] = mats[3, i, 0] * v[0] + mats[3, i, 1] * v[1] + mats[3, i, 2] * v[2]
        if not np.isfinite(raw[i]):
            return 2
    for i in range(3):
        step = lim[2, i] * dt
        u = raw[i]
        if u > state[0, i] + step:
            u = state[0, i] + step
        elif u < state[0, i] - step:
            u = state[0, i] - step
        if u > lim[1, i]:
            u = lim[1, i]
        elif u < lim[0, i]:
            u = lim[0, i]
        state[0, i] = u
    return 0


@numba.njit(cache=True)
def _loop(ints, n_stop, n_steps, dt, latency, cap_steps, dropped, markers, noise_mm, meas_offset,
          meas, x, plant_mats, plant_vec, pushes, masses, perturbed, n_sub,
          servo_prm, angle, target, hist, rep_prm, rep_angle, rep_target, rep_hist, use_replica,
          ref_vals, ref_idx, c_mats, c_gains, c_lim, c_state, c_comp, c_input, c_aware, c_q,
          buf, d_prm, d_scheme,
          command, t_ctrl, t_plant,
          out_t, out_tc, out_true, out_meas, out_ref, out_cmd, out_app, out_fb, out_diag):
    """Run grid steps ints[_N] .. n_stop; pause for the controller's reset at the first frame."""
    n_frames = cap_steps.shape[0]
    size = buf.shape[0] // 2
    xi = np.empty((3, 3))
    servo_decay = _servo_decay(dt, servo_prm)
    rep_decay = _servo_decay(dt, rep_prm)
    # the angle the controller is fed: the replica's (runner.run_closed_loop, ServoConfig.replica)
    # or, with u_feedback "true", the servo's own
    fb_hist = rep_hist if use_replica else hist
    q_new = np.empty((3, 3))
    y = np.empty(3)
    y_free = np.empty(3)
    u_start = np.empty(3)
    ws = np.empty((5, 6))
    n = ints[_N]
    skip_events = False
    if n < 0:            # resuming right after the reset at step -n - 1
        n = -n - 1
        skip_events = True
    while n <= n_stop:
        t = n * dt
        if not skip_events:
            k = ints[_K_CAP]
            if k < n_frames and cap_steps[k] == n:
                for i in range(3):
                    # the centroid of the marker noise, as MotionCapture.draw computes it
                    noise = noise_mm * ((markers[k, 0, i] + markers[k, 1, i] + markers[k, 2, i]) / 3.0)
                    meas[k, i] = x[i] + meas_offset[i] + noise
                ints[_K_CAP] = k + 1
            while ints[_K_DEL] < ints[_K_CAP] and cap_steps[ints[_K_DEL]] + latency <= n:
                kd = ints[_K_DEL]
                ints[_K_DEL] = kd + 1
                if dropped[kd]:
                    continue
                n_cap = cap_steps[kd]
                t_cap = n_cap * dt
                if ints[_STARTED] == 0:
                    ints[_N] = n
                    ints[_STARTED] = 1
                    return _NEEDS_RESET, kd
                tau = t_cap - t_ctrl[0]
                for i in range(3):
                    y[i] = meas[kd, i]
                    y_free[i] = y[i]
                if c_aware:
                    # input-aware form: q'' = B u_applied exactly over tau; differentiate y - q
                    ua = fb_hist[n_cap]
                    for i in range(3):
                        a = c_mats[2, i, 0] * ua[0] + c_mats[2, i, 1] * ua[1] + c_mats[2, i, 2] * ua[2]
                        q_new[0, i] = c_q[0, i] + tau * c_q[1, i] + 0.5 * tau * tau * a
                        q_new[1, i] = c_q[1, i] + tau * a
                        q_new[2, i] = a
                        y_free[i] = y[i] - q_new[0, i]
                if _diff_advance(buf, y_free, tau, d_prm, d_scheme) != 0:
                    ints[_N] = n
                    return _CTRL_NONFINITE, kd
                for r in range(3):
                    for i in range(3):
                        xi[r, i] = buf[r, i] + (q_new[r, i] if c_aware else 0.0)
                if _law(xi, ref_vals[ref_idx[0, kd]], fb_hist[n_cap], c_mats, c_gains, c_lim, c_state, tau, c_comp,
                        c_input) != 0:
                    ints[_N] = n
                    return _CTRL_DIVERGED, kd
                t_ctrl[0] = t_cap
                if c_aware:
                    for r in range(3):
                        for i in range(3):
                            c_q[r, i] = q_new[r, i]
                row = ints[_ROW]
                out_t[row] = t
                out_tc[row] = t_cap
                for i in range(3):
                    command[i] = c_state[0, i]
                    out_true[row, i] = x[i]
                    out_meas[row, i] = y[i]
                    out_cmd[row, i] = command[i]
                    out_app[row, i] = hist[n, i]
                    out_fb[row, i] = fb_hist[n_cap, i]
                    for r in range(3):
                        out_ref[row, r, i] = ref_vals[ref_idx[1, kd], r, i]
                        out_diag[row, r, i] = xi[r, i]
                    out_diag[row, 3, i] = c_state[1, i]
                ints[_ROW] = row + 1
        skip_events = False
        if n == n_steps:
            ints[_N] = n + 1
            return _DONE, 0
        for i in range(3):
            u_start[i] = angle[i]
        _quantise(command, servo_prm, target)
        _servo_advance(angle, target, dt, servo_prm, servo_decay)
        _quantise(command, rep_prm, rep_target)
        _servo_advance(rep_angle, rep_target, dt, rep_prm, rep_decay)
        # the plant's own clock, accumulated as NominalPlant.step does (perturbations switch on it);
        # the call-free RK4 when there are no perturbations halves the loop's time
        if perturbed:
            _rk4_perturbed(x, t_plant[0], u_start, angle, dt, n_sub, plant_mats, plant_vec, pushes,
                           masses, ws)
        else:
            _rk4_plain(x, t_plant[0], u_start, angle, dt, n_sub, plant_mats, plant_vec, ws)
        t_plant[0] += dt
        for i in range(6):
            if not np.isfinite(x[i]):
                ints[_N] = n
                return _PLANT_DIVERGED, 0
        for i in range(3):
            hist[n + 1, i] = angle[i]
            rep_hist[n + 1, i] = rep_angle[i]
        n += 1
    ints[_N] = n
    return _PAUSED, 0


class _Scratch:
    """Work arrays of one run that never leave it (marker noise, measurements, applied angles),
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


def _references(reference: Reference, cap_steps: np.ndarray, latency: int, dt: float) -> tuple:
    """P_r (mm, mm/s, mm/s^2) at the capture and update (capture + latency) steps of every frame.

    Returns (values (M, 3, 3), rows (2, N) int): frame k's capture-time reference is
    ``values[rows[0, k]]`` and its update-time one ``values[rows[1, k]]``. When the frames cover
    most grid steps (fast capture), one evaluation over the grid span serves both, indexed without
    copies (the times are the same products step * dt, so the values are those of two calls).
    """
    n = cap_steps.size
    if n and int(cap_steps[-1]) + latency - int(cap_steps[0]) + 1 <= 2 * n:
        first = int(cap_steps[0])
        values = reference.evaluate_many(np.arange(first, int(cap_steps[-1]) + latency + 1) * dt)
        rows = np.stack([cap_steps - first, cap_steps + (latency - first)])
    else:
        values = np.concatenate([reference.evaluate_many(cap_steps * dt),
                                 reference.evaluate_many((cap_steps + latency) * dt)])
        rows = np.stack([np.arange(n), n + np.arange(n)])
    return np.ascontiguousarray(values), np.ascontiguousarray(rows, dtype=np.int64)


def _per_axis(value, default: float) -> np.ndarray:
    return np.full(3, default) if value is None else np.broadcast_to(np.asarray(value, float), 3).copy()


def _law_inputs(controller, y0, u0) -> tuple:
    """Kernel bundle of :func:`_law` from the controller's public parameters, checked.

    Diagonal gains give Hurwitz error dynamics e'' + Kd e' + Kp e = 0 exactly when every Kp and
    Kd is > 0 (NOTES.md erratum 2), which is what is checked here.
    """
    owner = "run_closed_loop_fast"
    model = controller.model
    if not isinstance(model, NominalModel):
        raise TypeError(f"The controller's 'model' must be a NominalModel; got {type(model).__name__}")
    for name in ("compensate", "literal_eq9", "input_aware"):
        if not isinstance(getattr(controller, name, False), bool):
            raise TypeError(f"The controller's '{name}' must be a bool; "
                            f"got {getattr(controller, name)!r}")
    mats = np.ascontiguousarray(np.stack([model.A_p, model.A_v, model.B, model.B_inv]))
    gains = np.ascontiguousarray(np.stack([_per_axis(controller.Kp, 0.0), _per_axis(controller.Kd, 0.0),
                                           _per_axis(getattr(controller, "d_filter_s", 0.0), 0.0)]))
    lim = np.ascontiguousarray(np.stack([_per_axis(controller.u_min, -np.inf),
                                         _per_axis(controller.u_max, np.inf),
                                         _per_axis(controller.rate_max, np.inf)]))
    if not (np.all(np.isfinite(gains)) and np.all(gains[:2] > 0) and np.all(gains[2] >= 0)):
        raise UnstableGainsError(f"{owner}: Kp and Kd must be > 0 and d_filter_s >= 0 per axis; "
                                 f"got Kp={gains[0].tolist()}, Kd={gains[1].tolist()}, "
                                 f"d_filter_s={gains[2].tolist()}")
    state = np.zeros((5, 3))
    state[0] = u0
    # the filter starts at the d of rest under u0, as the controller's own reset does
    state[2] = -model.A_p @ y0 - model.B @ u0
    aware = bool(getattr(controller, "input_aware", False))
    return (mats, gains, lim, state, 1.0 if controller.compensate else 0.0,
            not controller.literal_eq9, aware, np.zeros((3, 3)))


def fast_path_supported(plant, controller, control_rate_hz=None, u_feedback: str = "replica") -> bool:
    """Whether :func:`run_closed_loop_fast` can run this combination.

    Parameters
    ----------
    plant : Plant
        Must be a NominalPlant.
    controller : Controller
        Must be a CompensatingController with a homogeneous-family differentiator.
    control_rate_hz : float or None
        Must be None (update on every delivered frame).
    u_feedback : str
        Must be "replica" or "true".
    """
    from ..control.compensating import CompensatingController
    from ..estimation.homogeneous import HomogeneousDifferentiator
    return (isinstance(plant, NominalPlant) and type(controller) is CompensatingController
            and isinstance(controller.differentiator, HomogeneousDifferentiator)
            and control_rate_hz is None and u_feedback in ("replica", "true"))


def run_closed_loop_fast(plant: NominalPlant, controller, reference: Reference, duration_s: float,
                         servo=None, mocap=None, dt_s: float | None = None, u0=None,
                         u_feedback: str = "replica", progress=None) -> RunResult:
    """:func:`~softtripod.simulation.runner.run_closed_loop` compiled, for the nominal plant and (10).

    Parameters
    ----------
    plant : NominalPlant
        The plant (reset here).
    controller : CompensatingController
        With a homogeneous-family differentiator (reset here on the first delivered frame).
    reference : Reference
        P_r(t) (mm, mm/s, mm/s^2).
    duration_s : float
        Simulated time, s.
    servo : ServoModel or ServoConfig, optional
        Servo model (default SG90).
    mocap : MotionCapture or MotionCaptureConfig, optional
        Motion capture (default 120 Hz, 5 ms, 0.2 mm).
    dt_s : float, optional
        Grid step, s (default: a tenth of the frame period).
    u0 : array_like, shape (3,), optional
        Initial arm angles, rad.
    u_feedback : {"replica", "true"}
        Source of the controller's u_applied (identical in simulation).
    progress : callable(done_s, total_s), optional
        Called about twenty times.

    Returns
    -------
    RunResult
        The same rows as the general runner (diagnostics: P_hat, P_dot_hat, P_ddot_hat, d_hat).

    Raises
    ------
    ValueError
        The combination is not supported (see :func:`fast_path_supported`).
    """
    owner = "run_closed_loop_fast"
    if not fast_path_supported(plant, controller, None, u_feedback):
        raise ValueError(f"{owner} needs a NominalPlant, a CompensatingController with a "
                         f"homogeneous differentiator and u_feedback 'replica' or 'true'; got "
                         f"{type(plant).__name__}, {type(controller).__name__}, {u_feedback!r}")
    if not isinstance(reference, Reference):
        raise TypeError(f"The 'reference' parameter of {owner} must be a Reference; "
                        f"got {type(reference).__name__}")
    servo_model: ServoModel = _as_servo(servo)
    mocap_model: MotionCapture = _as_mocap(mocap)
    u0 = np.zeros(3) if u0 is None else as_vector(u0, "u0", owner, 3)
    mocap_model.reset()
    cfg: MotionCaptureConfig = mocap_model.config
    timing = LoopTiming(duration_s, cfg.rate_hz, cfg.latency_s, None, dt_s)
    dt, n_steps, L = timing.dt_s, timing.n_steps, timing.latency_steps
    cap_steps = np.ascontiguousarray(timing.capture_steps[timing.capture_steps <= n_steps])
    n_frames = cap_steps.size
    scratch = _Scratch.take()
    dropped, markers = mocap_model.draw_markers(n_frames, scratch.array("markers", (n_frames, 3, 3)))
    meas = scratch.array("meas", (n_frames, 3))   # row k is written at its capture, before any read
    angle = servo_model.reset(u0)
    target = angle.copy()
    servo_prm = servo_model.config.params()
    plant.reset(angle)
    plant_mats, plant_vec, pushes, masses, internal_dt = plant.kernel_inputs()
    n_sub = max(1, int(np.ceil(dt / internal_dt - 1e-9)))
    perturbed = pushes.shape[0] + masses.shape[0] > 0
    x = np.concatenate([plant.position, plant.velocity])
    noise_mm = float(cfg.noise_mm)
    meas_offset = (plant.markers().mean(axis=0) - plant.position
                   - np.asarray(cfg.marker_offsets_mm).mean(axis=0))
    ref_vals, ref_idx = _references(reference, cap_steps, L, dt)
    hist = scratch.array("hist", (n_steps + 1, 3))
    hist[0] = angle
    replica = ServoModel(servo_model.config.replica())
    rep_angle = replica.reset(u0)
    rep_target = rep_angle.copy()
    rep_prm = replica.config.params()
    rep_hist = scratch.array("rep_hist", (n_steps + 1, 3))
    rep_hist[0] = rep_angle
    use_replica = u_feedback == "replica"
    fb_hist = rep_hist if use_replica else hist
    command = angle.copy()
    out = {"t": np.empty(n_frames), "t_capture": np.empty(n_frames),
           "P_true": np.empty((n_frames, 3)), "P_meas": np.empty((n_frames, 3)),
           "reference": np.empty((n_frames, 3, 3)), "u_cmd": np.empty((n_frames, 3)),
           "u_applied": np.empty((n_frames, 3)), "u_feedback": np.empty((n_frames, 3))}
    diag = np.empty((n_frames, 4, 3))   # the kernel fills rows 1..; row 0 precedes the estimates
    diag[:1] = np.nan
    ints = np.zeros(5, np.int64)
    t_ctrl = np.zeros(1)
    t_plant = np.zeros(1)
    # Placeholders until the controller's own reset() creates its arrays.
    c_arrays = (np.zeros((4, 3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((5, 3)), 0.0,
                True, False, np.zeros((3, 3)), np.zeros((7, 3)), np.zeros(8), 0)
    chunk = n_steps if progress is None else max(1, n_steps // 20)
    n_stop = min(n_steps, chunk)
    try:
        while True:
            code, k = _loop(ints, n_stop, n_steps, dt, L, cap_steps, dropped, markers, noise_mm,
                            meas_offset, meas, x, plant_mats, plant_vec, pushes, masses, perturbed, n_sub,
                            servo_prm, angle, target, hist, rep_prm, rep_angle, rep_target,
                            rep_hist, use_replica, ref_vals, ref_idx, *c_arrays, command,
                            t_ctrl, t_plant, out["t"], out["t_capture"], out["P_true"],
                            out["P_meas"], out["reference"], out["u_cmd"], out["u_applied"],
                            out["u_feedback"], diag)
            if code == _NEEDS_RESET:
                n = int(ints[_N])
                n_cap = int(cap_steps[k])
                y0 = meas[k].copy()
                diff = controller.differentiator
                diff.reset(y0, n_cap * dt)
                c_arrays = (*_law_inputs(controller, y0, fb_hist[n_cap]), diff._buf, diff._prm,
                            int(diff._code))
                t_ctrl[0] = n_cap * dt
                row = 0
                out["t"][row], out["t_capture"][row] = n * dt, n_cap * dt
                out["P_true"][row], out["P_meas"][row] = x[:3], y0
                out["reference"][row] = ref_vals[ref_idx[1, k]]
                out["u_cmd"][row], out["u_applied"][row] = command, hist[n]
                out["u_feedback"][row] = fb_hist[n_cap]
                ints[_ROW] = 1
                ints[_N] = -n - 1
                continue
            if code == _PAUSED:
                if progress is not None:
                    progress(min(int(ints[_N]), n_steps) * dt, timing.duration_s)
                n_stop = min(n_steps, n_stop + chunk)
                continue
            if code in (_CTRL_NONFINITE, _CTRL_DIVERGED):
                err = NonFiniteError if code == _CTRL_NONFINITE else SimulationDiverged
                raise err(f"{owner}: the controller failed at t = {int(ints[_N]) * dt:.6g} s")
            if code == _PLANT_DIVERGED:
                raise SimulationDiverged(f"{owner}: non-finite plant state at t = {int(ints[_N]) * dt:.6g} s")
            break
    finally:
        scratch.give_back()
    if progress is not None:
        progress(timing.duration_s, timing.duration_s)
    rows = int(ints[_ROW])
    arrays = {key: value[:rows] for key, value in out.items()}
    diagnostics = {name: diag[:rows, i]
                   for i, name in enumerate(("P_hat", "P_dot_hat", "P_ddot_hat", "d_hat"))}
    meta = {"dt_s": dt, "latency_steps": L, "control_rate_hz": None, "rate_hz": timing.rate_hz,
            "frames": n_frames, "frames_dropped": int(dropped.sum()), "u_feedback": u_feedback,
            "u_min": servo_model.config.u_min, "u_max": servo_model.config.u_max,
            "step_times": reference.step_times(), "duration_s": timing.duration_s,
            "fast_path": True}
    return RunResult(diagnostics=diagnostics, meta=meta, **arrays)
