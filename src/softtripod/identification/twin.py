"""A kit's twin: fit the physical parameters of the reduced FEM tripod to a robot log.

The twin is the reduced tripod (:mod:`softtripod.simulation.reduced_plant`, ``basis =
"default"``: the default material's POD basis evaluated with the fitted material, so that a new
Young's modulus costs 20 ms instead of a training run) behind the servo model
(:class:`softtripod.simulation.servo.ServoModel`), driven by the angles the log says were sent
(``u_sent``, held between cycles), and seen through a rigid transform from the logged frame to the
model frame. The residual of sample k is

.. math:: r_k = R\\,P^{log}_k + t - P^{sim}_k(\\theta),

mm in the model frame, over every control row of the log. The parameters:

- physical ones, each a key of the plant's table or of the servo's: by default ``young_kPa`` (E;
  the elastic forces scale with E at a fixed Poisson ratio), ``damping`` (the Rayleigh stiffness
  coefficient, s) and ``time_constant_s`` (the servo lag, s); any other numeric key of
  :class:`~softtripod.simulation.reduced_plant.ReducedPlantConfig` or
  :class:`~softtripod.simulation.servo.ServoConfig` can be added (``fit=``), so keys a plant gains
  (a marker height, a modal damping, a torque limit) plug in without code here;
- the frame: a rotation vector (degrees) and a translation (mm).

:func:`calibrate_twin` minimises the sum of squares with ``scipy.optimize.least_squares`` (trust
region reflective, bounds), with the physical parameters on a log scale. One simulation per
physical parameter gives a Jacobian column (forward differences); the frame's columns cost
nothing (the simulation does not depend on them). Before fitting, the Jacobian at the start is
checked: a log that cannot identify a parameter (its column carries almost no signal against the
measurement noise, or it is nearly a combination of the others) is refused, naming it.
Uncertainty: the Gauss-Newton covariance, and a linearised block bootstrap (residual blocks of
0.5 s resampled, so that correlated errors count), whose standard deviations are reported.

Units: mm, s, rad inside; degrees for the frame's rotation; kPa for E.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..errors import ConfigError, DataFileError

__all__ = ["TwinLog", "TwinParameter", "TwinFit", "read_twin_log", "simulate_log",
           "calibrate_twin", "predict_log", "twin_tables", "DEFAULT_FIT", "IdentifiabilityError",
           "noise_level", "command_times"]

#: Physical parameters fitted by default.
DEFAULT_FIT = ("young_kPa", "damping", "time_constant_s", "command_delay_s")
#: The pure delay from a row's capture time to the servo's reaction to that row's command, s:
#: the capture latency the loop did not subtract, the loop's compute and the serial link (and,
#: on the emulator, its integration step). Not a plant or servo key: the twin file keeps it as
#: ``[capture] delay_s``.
DELAY = "command_delay_s"
#: The frame's parameters (always fitted).
FRAME = ("rot_x_deg", "rot_y_deg", "rot_z_deg", "t_x_mm", "t_y_mm", "t_z_mm")
#: Largest internal step of the twin's simulation, s: one implicit Euler step per frame of a
#: 120 Hz log (8.3 ms; a frame arriving late still takes one step).
DEFAULT_TWIN_DT_S = 0.0095
#: Precision a log must promise for each parameter (standard deviation from the capture noise
#: alone, all parameters fitted together), or it is refused: relative for the log-scaled ones.
REQUIRED_SIGMA = {"time_constant_s": 0.002, DELAY: 0.002, "rot_x_deg": 0.3, "rot_y_deg": 0.3,
                  "rot_z_deg": 0.3, "t_x_mm": 0.3, "t_y_mm": 0.3, "t_z_mm": 0.3}
#: ... for the log-scaled physical parameters: relative standard deviation (E to 2 %, so that
#: 5 % is 2.5 deviations; the damping to 7 %, a third of the 20 % it is wanted to; others 5 %).
REQUIRED_RELATIVE_SIGMA = {"young_kPa": 0.02, "damping": 0.07}
_DEFAULT_RELATIVE_SIGMA = 0.05
#: A parameter of the default set is held at its start value when its deviation from the
#: noise alone exceeds this many times the precision asked.
DROP_FACTOR = 1.0
#: The capture noise assumed at least, mm (OptiTrack's marker jitter is of this order).
NOISE_FLOOR_MM = 0.02
#: Refused when the column-scaled Jacobian's condition number exceeds this.
_MAX_CONDITION = 1e5


class IdentifiabilityError(ConfigError):
    """The log cannot identify a parameter (the message says which and why)."""


@dataclasses.dataclass(frozen=True)
class TwinLog:
    """The control rows of a robot log: capture times (s), P (mm), sent angles (rad).

    Parameters
    ----------
    t : ndarray (N,)
        Capture times, s from the loop's start.
    P : ndarray (N, 3)
        Logged P, mm (the robot loop's frame).
    u_sent : ndarray (N, 3)
        Angles written at each cycle, rad (held until the next cycle).
    u0 : ndarray (3,)
        Applied angles at the first row (the replica's estimate), rad.
    source : str
        The file.
    command_t : ndarray (N,) or None
        When each row's command left the loop, s on the capture times' clock, up to a constant
        the fitted delay absorbs (:func:`command_times`); None: at the capture times.
    """

    t: np.ndarray
    P: np.ndarray
    u_sent: np.ndarray
    u0: np.ndarray
    source: str = ""
    command_t: np.ndarray | None = None

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0])

    def window(self, start_s: float, end_s: float) -> "TwinLog":
        """The rows with start_s <= t < end_s (s)."""
        keep = (self.t >= start_s) & (self.t < end_s)
        first = int(np.argmax(keep))
        return dataclasses.replace(self, t=self.t[keep], P=self.P[keep], u_sent=self.u_sent[keep],
                                   u0=self.u_sent[first - 1] if first > 0 else self.u0,
                                   command_t=None if self.command_t is None
                                   else self.command_t[keep])


def command_times(t, period_ms, compute_us) -> np.ndarray:
    """When each control row's command was written, s, from the log's own columns.

    A row's capture time ``t`` lags the moment the loop got its frame by the frame's transport
    (and, when the frame is late, by the wait); the loop's wall clock is logged as the period
    between cycles (``period_ms``), and the command goes out ``compute_us`` after the frame
    was taken. Within a run of consecutive cycles (a capture loss restarts the count) the wall
    times are the running sum of the periods; their lead over ``t`` is known up to a constant,
    taken as the smallest lead of the run (a frame handled at once). Returns t + that lead +
    the compute time.
    """
    t = np.asarray(t, dtype=float)
    period = np.asarray(period_ms, dtype=float) * 1e-3
    compute = np.nan_to_num(np.asarray(compute_us, dtype=float) * 1e-6)
    out = t.copy()
    start = 0
    n = t.size
    while start < n:
        end = start + 1
        while end < n and np.isfinite(period[end]):
            end += 1
        wall = np.concatenate([[0.0], np.cumsum(period[start + 1:end])])
        lead = wall - (t[start:end] - t[start])
        out[start:end] = t[start:end] + lead - lead.min()
        start = end
    return out + compute


def read_twin_log(path) -> TwinLog:
    """The control rows of a robot log (:func:`softtripod.hardware.robot_log.read_robot_log`).

    Parameters
    ----------
    path : str or Path
        A robot log CSV (``softtripod robot ... --excite`` writes one).

    Raises
    ------
    DataFileError
        Not a robot log, fewer than 100 control rows, non-finite values or time not increasing.
    """
    from ..hardware.robot_log import read_robot_log

    cols = read_robot_log(path)
    rows = cols["event"] == "control"
    t = cols["t_s"][rows]
    P = np.column_stack([cols[f"P_{a}_mm"][rows] for a in "xyz"])
    u = np.column_stack([cols[f"u_sent_{i}_rad"][rows] for i in (1, 2, 3)])
    ua = np.column_stack([cols[f"u_applied_{i}_rad"][rows] for i in (1, 2, 3)])
    if t.size < 100:
        raise DataFileError(f"{path}: {t.size} control rows; a calibration needs at least 100 "
                            "(about 1 s at 120 Hz; record one with softtripod robot --excite)")
    if not (np.isfinite(P).all() and np.isfinite(u).all() and np.isfinite(t).all()):
        raise DataFileError(f"{path}: non-finite P, t or u_sent in a control row")
    # Two frames of the same markers carry the same capture time (to the log's microseconds):
    # both commands count, the second sample adds nothing.
    if np.any(np.diff(t) < 0):
        raise DataFileError(f"{path}: capture times must not decrease")
    u0 = ua[0] if np.isfinite(ua[0]).all() else u[0]
    sent = command_times(t, cols["period_ms"][rows], cols["compute_us"][rows])
    return TwinLog(t=t - t[0], P=P, u_sent=u, u0=u0, source=str(path), command_t=sent - t[0])


@dataclasses.dataclass(frozen=True)
class TwinParameter:
    """One fitted physical parameter: where it lives, its start and bounds, its scale.

    Parameters
    ----------
    key : str
        The key in its table.
    table : {"plant", "servo"}
        The plant's [plant] table or the servo's.
    start, low, high : float
        Initial value and bounds, in the key's unit.
    log_scale : bool
        Fitted as log(value) (positive quantities spanning a factor).
    """

    key: str
    table: str
    start: float
    low: float
    high: float
    log_scale: bool = True

    def to_x(self, value: float) -> float:
        return math.log(value) if self.log_scale else value

    def from_x(self, x: float) -> float:
        return math.exp(x) if self.log_scale else x


def _parameter(key: str, plant_table: dict, servo_table: dict) -> TwinParameter:
    """The :class:`TwinParameter` of ``key`` (a numeric key of the plant's or servo's table)."""
    from ..simulation.reduced_plant import ReducedPlantConfig
    from ..simulation.servo import ServoConfig

    plant_defaults = dataclasses.asdict(ReducedPlantConfig())
    servo_defaults = dataclasses.asdict(ServoConfig())
    if key == DELAY:
        return TwinParameter(key, "capture", float(plant_table.get("_delay_s", 0.0)), -0.02, 0.05,
                             log_scale=False)
    if key == "time_constant_s":
        start = float(servo_table.get(key, servo_defaults[key]))
        # linear: the lag may be near 0
        return TwinParameter(key, "servo", start, 0.0, 0.2, log_scale=False)
    if key in plant_defaults and isinstance(plant_defaults[key], float):
        start = float(plant_table.get(key, plant_defaults[key]))
        if start > 0:
            return TwinParameter(key, "plant", start, start / 4, start * 4)
        return TwinParameter(key, "plant", start, -1.0, 1.0, log_scale=False)
    if key in servo_defaults and isinstance(servo_defaults[key], float):
        start = float(servo_table.get(key, servo_defaults[key]))
        return TwinParameter(key, "servo", start, start / 4, start * 4)
    numeric = sorted(k for k, v in {**plant_defaults, **servo_defaults}.items()
                     if isinstance(v, float))
    raise ConfigError(f"cannot fit {key!r}: not a numeric key of the reduced plant's or the "
                      f"servo's table (those are {', '.join(numeric)})")


def _plant_and_servo(plant_table: dict, servo_table: dict, values: dict, dt_s: float):
    from ..config import from_dict
    from ..simulation.reduced_plant import ReducedPlantConfig, ReducedTripodPlant
    from ..simulation.servo import ServoConfig, ServoModel

    plant = {k: v for k, v in plant_table.items() if k not in ("kind", "_delay_s")}
    plant.update(basis="default", internal_dt_s=dt_s)
    servo = dict(servo_table)
    servo["resolution_rad"] = 0.0  # the log's u_sent already holds whole board degrees
    for key, (table, value) in values.items():
        if table != "capture":
            (plant if table == "plant" else servo)[key] = value
    config = from_dict(ReducedPlantConfig, plant, "plant")
    return ReducedTripodPlant(config), ServoModel(from_dict(ServoConfig, servo, "servo"))


def simulate_log(log: TwinLog, plant_table: dict | None = None, servo_table: dict | None = None,
                 values: dict | None = None, dt_s: float = DEFAULT_TWIN_DT_S) -> np.ndarray:
    """P of the twin (model frame, mm, (N, 3)) at the log's times, driven by its ``u_sent``.

    The plant steps on a uniform grid of ``dt_s`` (one implicit Euler step each: the numerical
    damping of the scheme depends on the step, so a grid that followed the frames' jittery
    spacing would fold that jitter into the fitted damping); the servo model integrates exactly
    through every command switch; P is read at the log's times by a cubic spline through the grid.

    Parameters
    ----------
    log : TwinLog
    plant_table, servo_table : dict
        Base keys of the reduced plant and the servo (the twin's or the defaults).
    values : dict
        key -> (table, value) overriding them.
    dt_s : float
        The plant's step, s.
    """
    from scipy.interpolate import CubicSpline

    values = values or {}
    # a hair above dt_s: one internal step per grid step whatever the rounding
    plant, servo = _plant_and_servo(plant_table or {}, servo_table or {}, values, dt_s * 1.001)
    delay = float(values.get(DELAY, (None, (plant_table or {}).get("_delay_s", 0.0)))[1])
    applied = servo.reset(np.clip(log.u0, *servo.config.range_rad))
    t, u = log.t, log.u_sent
    m = int(math.ceil((t[-1] - t[0]) / dt_s)) + 1
    grid = t[0] + dt_s * np.arange(m + 1)
    out = np.empty((m + 1, 3))
    out[0] = plant.reset(applied)
    # command j acts from switch[j]
    switch = (t if log.command_t is None else log.command_t) + delay
    j = int(np.searchsorted(switch, grid[0], side="right")) - 1   # the command acting now
    n = t.size
    for k in range(1, m + 1):
        now = grid[k - 1]
        while j + 1 < n and switch[j + 1] < grid[k]:
            if switch[j + 1] > now:
                servo.step(u[j] if j >= 0 else log.u0, switch[j + 1] - now)
                now = switch[j + 1]
            j += 1
        applied = servo.step(u[j] if j >= 0 else log.u0, grid[k] - now)
        out[k] = plant.step(applied, dt_s)
    return CubicSpline(grid, out, axis=0)(t)


def _kabsch(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R, t minimising |R A_k + t - B_k|^2 (rows are points)."""
    ca, cb = A.mean(axis=0), B.mean(axis=0)
    H = (A - ca).T @ (B - cb)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, cb - R @ ca


@dataclasses.dataclass
class TwinFit:
    """The result of :func:`calibrate_twin`.

    Attributes
    ----------
    values : dict
        Fitted physical parameters: key -> value (the key's unit).
    tables : dict
        key -> "plant" or "servo".
    rotation_deg, translation_mm : ndarray (3,)
        The frame: p_model = R(rotation) p_log + t.
    sigma : dict
        Standard deviation of every parameter (physical keys, FRAME names): the larger of the
        Gauss-Newton and the block-bootstrap estimates.
    rms_mm : ndarray (3,)
        RMS of P predicted against measured, per axis, mm.
    rms_start_mm : ndarray (3,)
        The same with the default parameters (and the best frame), mm.
    condition : float
        Condition number of the column-scaled Jacobian at the optimum.
    evaluations : int
        Simulations run.
    wall_s : float
        Time taken, s.
    P_sim, P_meas : ndarray (N, 3)
        Predicted and measured (transformed) P, model frame, mm.
    t : ndarray (N,)
        Times, s.
    base_plant, base_servo : dict
        The ``[plant]`` and ``[servo]`` tables the fitted values were set on.
    dt_s : float
        Grid step of the twin's simulation, s.
    source : str
        The log's path.
    dropped : dict
        Default parameters the log could not identify: name -> why (they are held at their start).
    fixed : dict
        Those held parameters: name -> (table, value).
    poor : dict
        Parameters fitted but less precisely than required: name -> why ("indicative only").
    converged : bool
        Whether the least-squares solver reported convergence.
    noise_mm : float
        The capture noise estimated from the log, mm.
    """

    values: dict
    tables: dict
    rotation_deg: np.ndarray
    translation_mm: np.ndarray
    sigma: dict
    rms_mm: np.ndarray
    rms_start_mm: np.ndarray
    condition: float
    evaluations: int
    wall_s: float
    P_sim: np.ndarray
    P_meas: np.ndarray
    t: np.ndarray
    base_plant: dict = dataclasses.field(default_factory=dict)
    base_servo: dict = dataclasses.field(default_factory=dict)
    dt_s: float = DEFAULT_TWIN_DT_S
    source: str = ""
    dropped: dict = dataclasses.field(default_factory=dict)
    fixed: dict = dataclasses.field(default_factory=dict)
    poor: dict = dataclasses.field(default_factory=dict)
    converged: bool = True
    noise_mm: float = math.nan

    def report_lines(self) -> list[str]:
        """The fit as text lines."""
        out = [f"log {self.source}: {self.t.size} samples over {self.t[-1] - self.t[0]:.1f} s; "
               f"{self.evaluations} simulations, {self.wall_s:.0f} s"]
        for key, value in self.values.items():
            out.append(f"  {key:18s} = {value:.6g} +- {self.sigma[key]:.2g}")
        for key, why in self.dropped.items():
            out.append(f"  {key:18s}   {why}")
        for key, why in self.poor.items():
            out.append(f"  {key:18s}   poorly identified: {why}")
        for i, a in enumerate("xyz"):
            out.append(f"  rotation {a} (deg)    = {self.rotation_deg[i]:+.3f} +- "
                       f"{self.sigma[FRAME[i]]:.2g}")
        for i, a in enumerate("xyz"):
            out.append(f"  translation {a} (mm)  = {self.translation_mm[i]:+.3f} +- "
                       f"{self.sigma[FRAME[3 + i]]:.2g}")
        out.append("  RMS of P, predicted - measured (x, y, z): "
                   + ", ".join(f"{v:.3f}" for v in self.rms_mm) + " mm (defaults: "
                   + ", ".join(f"{v:.3f}" for v in self.rms_start_mm) + " mm)")
        out.append(f"  condition number of the scaled Jacobian: {self.condition:.3g}")
        if not self.converged:
            out.append("  the optimiser stopped at --max-simulations before converging: raise it")
        return out


def _rms(residual: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(residual ** 2, axis=0))


def noise_level(P) -> float:
    """Capture noise of a log, mm: the median absolute third difference of P scaled to a standard
    deviation (white noise e gives var(d^3 e) = 20 var(e); motion at 120 Hz barely adds to
    it, steps add outliers the median ignores), at least :data:`NOISE_FLOOR_MM`."""
    d3 = np.diff(np.asarray(P, dtype=float), n=3, axis=0)
    mad = float(np.median(np.abs(d3 - np.median(d3, axis=0)))) * 1.4826
    return max(NOISE_FLOOR_MM, mad / math.sqrt(20.0))


def _weak_parameters(J: np.ndarray, names: list[str], params, noise_mm: float) -> list[str]:
    """Names whose standard deviation from the noise alone exceeds the required precision."""
    sd = _noise_sd(J, noise_mm)
    log_scaled = {p.key for p in params if p.log_scale}
    weak = []
    for name, value in zip(names, sd):
        need = REQUIRED_RELATIVE_SIGMA.get(name, _DEFAULT_RELATIVE_SIGMA) if name in log_scaled \
            else REQUIRED_SIGMA.get(name, math.inf)
        if not value <= need:
            weak.append((name, float(value), need))
    return weak


def _noise_sd(J: np.ndarray, noise_mm: float) -> np.ndarray:
    """Standard deviations of the parameters from white noise of ``noise_mm`` alone (inf where
    a column is zero or the columns are dependent)."""
    norms = np.linalg.norm(J, axis=0)
    sd = np.full(J.shape[1], math.inf)
    live = norms > 0
    if not live.any():
        return sd
    Js = J[:, live] / norms[live]
    try:
        inv = np.linalg.inv(Js.T @ Js)
    except np.linalg.LinAlgError:
        return sd
    diag = np.diag(inv)
    if np.all(np.isfinite(diag)) and np.all(diag > 0):
        sd[live] = noise_mm * np.sqrt(diag) / norms[live]
    return sd


def _identifiability(J: np.ndarray, names: list[str], params, noise_mm: float,
                     source: str, skip=frozenset()) -> float:
    """Raise :class:`IdentifiabilityError` when the log cannot pin a parameter down: its
    standard deviation from the noise alone (all parameters fitted together) exceeds the
    required precision, or the columns are nearly dependent. Returns the condition number of
    the column-scaled Jacobian."""
    norms = np.linalg.norm(J, axis=0)
    dead = [n for n, v in zip(names, norms) if not v > 0]
    if dead:
        raise IdentifiabilityError(f"{source}: the log cannot identify {', '.join(dead)}: P does "
                                   "not depend on it in this log; record one that excites it "
                                   "(softtripod robot --excite)")
    Js = J / norms
    _, s, Vt = np.linalg.svd(Js, full_matrices=False)
    condition = float(s[0] / s[-1]) if s[-1] > 0 else math.inf
    sd = _noise_sd(J, noise_mm)
    log_scaled = {p.key for p in params if p.log_scale}
    weak = []
    for name, value in zip(names, sd):
        need = REQUIRED_RELATIVE_SIGMA.get(name, _DEFAULT_RELATIVE_SIGMA) if name in log_scaled \
            else REQUIRED_SIGMA.get(name, math.inf)
        if not value <= need and name not in skip:
            unit = " (relative)" if name in log_scaled else ""
            weak.append(f"{name}: +-{value:.3g}{unit} from {noise_mm:.3f} mm of noise, needs "
                        f"+-{need:g}")
    if weak or condition > _MAX_CONDITION:
        v = Vt[-1]
        involved = [names[i] for i in np.argsort(-np.abs(v)) if abs(v[i]) > 0.3]
        why = "; ".join(weak) if weak else ""
        if condition > _MAX_CONDITION or weak:
            why += (("; " if why else "") + f"the least determined combination involves "
                    f"{', '.join(involved)} (condition number {condition:.3g})")
        raise IdentifiabilityError(
            f"{source}: the log cannot identify {', '.join(w.split(':')[0] for w in weak) or ', '.join(involved)} "
            f"({why}); record a log with steps and multi-sines of several degrees on every "
            "servo (softtripod robot --excite)")
    return condition


def calibrate_twin(log: TwinLog, fit=DEFAULT_FIT, plant_table: dict | None = None,
                   servo_table: dict | None = None, dt_s: float = DEFAULT_TWIN_DT_S,
                   max_evaluations: int = 60, bootstrap: int = 200, seed: int = 0,
                   progress=None, optional=(), noise_mm: float | None = None) -> TwinFit:
    """Fit the twin's physical parameters and frame to ``log`` (see the module docstring).

    Parameters
    ----------
    log : TwinLog
    fit : sequence of str
        Physical keys to fit (plant or servo table keys).
    plant_table, servo_table : dict
        Start values and fixed keys (default: the package's defaults).
    dt_s : float
        Largest internal step of the simulation, s.
    max_evaluations : int
        Most simulations (each costs about the log's duration / 6 on one core).
    bootstrap : int
        Block-bootstrap resamples for the uncertainty.
    seed : int
        Bootstrap seed.
    progress : callable(str) or None
        Told about each stage.
    optional : sequence of str
        Keys of ``fit`` that are dropped (kept at their start value, the reason in
        ``TwinFit.dropped``) instead of refused when the log cannot identify them.
    noise_mm : float or None
        The capture noise, mm (default: estimated from the log, :func:`noise_level`).

    Raises
    ------
    IdentifiabilityError
        The log cannot identify a parameter (which and why).
    """
    from scipy.optimize import least_squares

    tic = time.perf_counter()
    plant_table = dict(plant_table or {})
    servo_table = dict(servo_table or {})
    params = [_parameter(k, plant_table, servo_table) for k in fit]
    if len({p.key for p in params}) != len(params):
        raise ConfigError(f"fit lists a parameter twice: {list(fit)}")
    names = [p.key for p in params] + list(FRAME)
    n_phys = len(params)
    cache: dict = {}
    evaluations = [0]

    def sim(x_phys) -> np.ndarray:
        key = tuple(np.round(x_phys, 12))
        if key not in cache:
            values = {p.key: (p.table, p.from_x(float(v))) for p, v in zip(params, x_phys)}
            cache[key] = simulate_log(log, plant_table, servo_table, values, dt_s)
            evaluations[0] += 1
            if evaluations[0] > max_evaluations + n_phys + 2:
                raise IdentifiabilityError(f"{log.source}: no convergence within "
                                           f"{max_evaluations} simulations")
        return cache[key]

    from ..hardware.kit import rotation_matrix

    def transformed(x_frame) -> np.ndarray:
        R = rotation_matrix(x_frame[:3])
        return log.P @ R.T + x_frame[3:]

    def residual(x) -> np.ndarray:
        return (transformed(x[n_phys:]) - sim(x[:n_phys])).reshape(-1)

    steps = np.array([0.02 if p.log_scale else 0.002 for p in params])

    def jacobian(x) -> np.ndarray:
        r0 = residual(x)
        J = np.empty((r0.size, x.size))
        for j in range(n_phys):
            xj = x.copy()
            xj[j] += steps[j]
            J[:, j] = (residual(xj) - r0) / steps[j]
        for j in range(n_phys, x.size):
            h = 1e-4
            xj = x.copy()
            xj[j] += h
            J[:, j] = (residual(xj) - r0) / h
        return J

    x_phys0 = np.array([p.to_x(p.start) for p in params])
    P0 = sim(x_phys0)
    R0, t0 = _kabsch(log.P, P0)
    from ..hardware.kit import rotation_vector_deg

    x0 = np.concatenate([x_phys0, rotation_vector_deg(R0), t0])
    r_start = residual(x0).reshape(-1, 3)
    noise = noise_level(log.P) if noise_mm is None else float(noise_mm)
    J0 = jacobian(x0)
    dropped, fixed = {}, {}
    while True:
        # A default parameter the log cannot pin down is held at its start value: left free,
        # it soaks up what the model misses (E wandered to half its value on synthetic kits and
        # dragged the lag along); held, it biases the others by its own error, which the report
        # says it cannot tell.
        weak = [w for w in _weak_parameters(J0, names, params, noise)
                if w[0] in optional and w[1] > DROP_FACTOR * w[2]]
        if not weak:
            break
        name, value, need = max(weak, key=lambda w: w[1] / w[2])
        j = names.index(name)
        fixed[name] = (params[j].table, params[j].start)
        dropped[name] = (f"not identifiable from this log: +-{value:.3g}"
                         f"{' (relative)' if params[j].log_scale else ''} from {noise:.3f} mm "
                         f"of noise, needs +-{need:g}; kept at {params[j].start:g}")
        if progress:
            progress(f"{name} {dropped[name]}")
        keep = [i for i in range(len(names)) if i != j]
        J0, x0 = J0[:, keep], x0[keep]
        names.pop(j)
        params.pop(j)
        n_phys -= 1
        steps = np.delete(steps, j)
        cache.clear()
    # the default set's loosely determined ones are fitted and flagged after the fit
    _identifiability(J0, names, params, noise, log.source,
                     skip={w[0] for w in _weak_parameters(J0, names, params, noise)
                           if w[0] in optional})
    if progress:
        progress(f"start: RMS {np.sqrt(np.mean(r_start ** 2)):.3f} mm; noise {noise:.3f} mm")
    lower = np.concatenate([[p.to_x(p.low) for p in params], np.full(6, -np.inf)])
    upper = np.concatenate([[p.to_x(p.high) for p in params], np.full(6, np.inf)])
    x_scale = np.concatenate([np.where([p.log_scale for p in params], 0.1, 0.01),
                              [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]])
    result = least_squares(residual, x0, jac=jacobian, bounds=(lower, upper), x_scale=x_scale,
                           method="trf", xtol=1e-5, ftol=1e-6, gtol=1e-8,
                           max_nfev=max(3, max_evaluations // (n_phys + 1)))
    x = result.x
    r = residual(x).reshape(-1, 3)
    J = jacobian(x)
    condition = float(np.linalg.cond(J / np.linalg.norm(J, axis=0)))
    sigma = _uncertainty(J, r, log.t, x, params, n_phys, bootstrap, seed)
    values = {p.key: p.from_x(float(v)) for p, v in zip(params, x[:n_phys])}
    poor = {}
    for name, sd in zip(names, sigma):
        log_scaled = name in values and params[names.index(name)].log_scale
        need = (REQUIRED_RELATIVE_SIGMA.get(name, _DEFAULT_RELATIVE_SIGMA) if log_scaled
                else REQUIRED_SIGMA.get(name, math.inf))
        spread = sd / abs(values[name]) if log_scaled else sd
        if spread > need:
            poor[name] = (f"+-{spread:.3g}{' (relative)' if log_scaled else ''} after the fit "
                          f"(the residuals' block bootstrap), more than the +-{need:g} asked: "
                          "indicative only")
    return TwinFit(converged=bool(result.status > 0), dropped=dropped, poor=poor, fixed=fixed, noise_mm=noise, values=values, tables={p.key: p.table for p in params},
                   rotation_deg=x[n_phys:n_phys + 3].copy(), translation_mm=x[n_phys + 3:].copy(),
                   sigma=dict(zip(names, sigma)), rms_mm=_rms(r), rms_start_mm=_rms(r_start),
                   condition=condition, evaluations=evaluations[0],
                   wall_s=time.perf_counter() - tic, P_sim=sim(x[:n_phys]),
                   P_meas=transformed(x[n_phys:]), t=log.t, base_plant=plant_table,
                   base_servo=servo_table, dt_s=dt_s, source=log.source)


def _uncertainty(J, r, t, x, params, n_phys, bootstrap, seed) -> np.ndarray:
    """Standard deviations in the parameters' units: max(Gauss-Newton, block bootstrap)."""
    n = r.shape[0]
    dof = max(1, r.size - x.size)
    JtJ_inv = np.linalg.pinv(J.T @ J)
    cov = JtJ_inv * float(np.sum(r ** 2)) / dof
    sd_x = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    # Linearised block bootstrap: resample 0.5 s blocks of residuals, one Gauss-Newton step each.
    rate = (n - 1) / max(t[-1] - t[0], 1e-9)
    block = max(1, int(round(0.5 * rate)))
    starts = np.arange(0, n - block + 1, block)
    rng = np.random.default_rng(seed)
    pinv = np.linalg.pinv(J)
    draws = []
    for _ in range(bootstrap):
        chosen = rng.choice(starts, size=int(math.ceil(n / block)))
        idx = (chosen[:, None] + np.arange(block)[None, :]).reshape(-1)[:n]
        draws.append(-(pinv @ r[idx].reshape(-1)))
    sd_boot = np.std(np.asarray(draws), axis=0) if draws else np.zeros_like(sd_x)
    sd = np.maximum(sd_x, sd_boot)
    out = sd.copy()
    for j, p in enumerate(params):
        if p.log_scale:   # d value = value * d log value
            out[j] = p.from_x(float(x[j])) * sd[j]
    return out


def predict_log(log: TwinLog, fit: TwinFit) -> tuple[np.ndarray, np.ndarray]:
    """The twin's P on another log against that log's P in the model frame (mm, (N, 3) each).

    Parameters
    ----------
    log : TwinLog
        A log read by :func:`read_twin_log` (another run of the same kit).
    fit : TwinFit
        The twin, from :func:`calibrate_twin`.
    """
    from ..hardware.kit import rotation_matrix

    values = {k: (fit.tables[k], v) for k, v in fit.values.items()}
    values.update(fit.fixed)
    P_sim = simulate_log(log, fit.base_plant, fit.base_servo, values, fit.dt_s)
    R = rotation_matrix(fit.rotation_deg)
    return P_sim, log.P @ R.T + fit.translation_mm


def twin_tables(fit: TwinFit) -> dict:
    """The twin file's tables: [plant], [servo], [capture] and the [fit] report."""
    plant = {"kind": "reduced", "basis": "default",
             **{k: v for k, v in fit.base_plant.items() if k not in ("kind", "basis")},
             "internal_dt_s": fit.dt_s}
    servo = dict(fit.base_servo)
    capture = {"rotation_deg": [float(v) for v in fit.rotation_deg],
               "translation_mm": [float(v) for v in fit.translation_mm]}
    tables = {"plant": plant, "servo": servo, "capture": capture}
    for key, (table, value) in fit.fixed.items():
        tables[table]["delay_s" if key == DELAY else key] = float(value)
    for key, value in fit.values.items():
        tables[fit.tables[key]]["delay_s" if key == DELAY else key] = float(value)
    report = {"log": fit.source, "samples": int(fit.t.size),
              "duration_s": float(fit.t[-1] - fit.t[0]),
              "rms_mm": [float(v) for v in fit.rms_mm],
              "rms_defaults_mm": [float(v) for v in fit.rms_start_mm],
              "condition": float(fit.condition), "simulations": int(fit.evaluations),
              "converged": bool(fit.converged),
              "noise_mm": float(fit.noise_mm),
              "sigma": {k: float(v) for k, v in fit.sigma.items()},
              "not_identified": dict(fit.dropped),
              "poorly_identified": dict(fit.poor)}
    return {**tables, "fit": report}
