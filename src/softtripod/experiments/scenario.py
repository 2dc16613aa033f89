"""Scenario files: one TOML file describes a whole simulated run.

Tables (every key is checked strictly; an error names the dotted key)::

    [model]          # the nominal model the controller uses
    source = "paper"              # "paper", "synthetic" or a model TOML path (NominalModel.save),
                                  # relative to the scenario file
    # natural_frequency_hz, damping_ratio, lift_mm_per_rad, radial_mm_per_rad: "synthetic" only
    [plant]
    kind = "nominal"              # or "fem" (the rest of the table goes to build_fem_plant)
    # nominal: model (a [model]-like table or string; default: the controller's model),
    #          internal_dt_s, effective_mass_kg
    [uncertainty]    # UncertaintyConfig (nominal plant only)
    [[disturbance]]  # type = "push" | "mass" and the fields of Push / AddedMass
    [servo]          # ServoConfig (rad, rad/s, s)
    [sensor]         # MotionCaptureConfig (Hz, s, mm); seed defaults to run.seed
    [controller]     # kind = "proposed" | "proposed_no_compensation" | "pid" | "smc" | "adrc", ...
                     # or from = "tuned.toml", use = "<name>" (softtripod.tuned)
    [controller.differentiator]   # the differentiator of P', P'' (read only here)
    [reference]      # ReferenceConfig: kind = "hold" | "constant" | "step" | "paper"; relative =
                     # true adds P0, the plant's rest under run.u0_rad
    [run]            # duration_s, control_rate_hz, dt_s, seed, u0_rad, u_feedback, engine
    [metrics]        # band_mm, transient_s, steady_window_s
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Callable, Literal

import numpy as np

from ..config import from_dict, load_config
from ..errors import ConfigError, ParameterError, SofttripodError
from ..model.nominal import NominalModel
from ..simulation.disturbances import AddedMass, Push
from ..simulation.mocap import MotionCaptureConfig
from ..simulation.nominal_plant import DEFAULT_EFFECTIVE_MASS_KG, NominalPlant, synthetic_model
from ..simulation.record import RunResult
from ..simulation.reference_config import ReferenceConfig, StepConfig
from ..simulation.runner import (U_FEEDBACK_MODES, RunEstimate, compiled_engine_supported,
                                 estimate_run, run_closed_loop)
from ..simulation.servo import ServoConfig
from ..simulation.uncertainty import UncertaintyConfig

__all__ = ["Scenario", "ModelConfig", "NominalPlantConfig", "ReferenceConfig", "StepConfig",
           "RunConfig", "MetricsConfig", "load_scenario", "run_scenario", "scenario_metrics",
           "estimate_scenario"]

Vec3 = tuple[float, float, float]
_SYNTHETIC_KEYS = ("natural_frequency_hz", "damping_ratio", "lift_mm_per_rad", "radial_mm_per_rad")


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """Where a nominal model comes from.

    Parameters
    ----------
    source : str
        "paper" (:meth:`NominalModel.paper`), "synthetic" (:func:`synthetic_model`) or the path of
        a model TOML written by :meth:`NominalModel.save` (relative to the scenario file).
    natural_frequency_hz, damping_ratio, lift_mm_per_rad, radial_mm_per_rad : float, optional
        Parameters of :func:`~softtripod.simulation.nominal_plant.synthetic_model` (Hz, -, mm/rad,
        mm/rad); only with source = "synthetic".
    """

    source: str = "paper"
    natural_frequency_hz: float | None = None
    damping_ratio: float | None = None
    lift_mm_per_rad: float | None = None
    radial_mm_per_rad: float | None = None

    def __post_init__(self):
        given = [k for k in _SYNTHETIC_KEYS if getattr(self, k) is not None]
        if given and self.source != "synthetic":
            raise ParameterError(f"'{given[0]}' applies only to source = \"synthetic\"; got source "
                                 "= "
                                 f"{self.source!r}")

    def build(self, base_dir: Path | None, path: str = "model") -> NominalModel:
        """The NominalModel (a missing or malformed file raises ConfigError naming ``path``)."""
        if self.source == "paper":
            return NominalModel.paper()
        if self.source == "synthetic":
            params = {k: getattr(self, k) for k in _SYNTHETIC_KEYS if getattr(self, k) is not None}
            try:
                return synthetic_model(**params)
            except (SofttripodError, ValueError) as exc:
                raise ConfigError(f"invalid '{path}': {exc}") from exc
        file = Path(self.source)
        if not file.is_absolute() and base_dir is not None:
            file = base_dir / file
        if not file.exists():
            raise ConfigError(f"'{path}.source': no model file {str(file)!r} (expected \"paper\", "
                              f"\"synthetic\" or a model TOML path)")
        try:
            return NominalModel.load(file)
        except SofttripodError as exc:
            raise ConfigError(f"'{path}.source': {exc}") from exc


@dataclasses.dataclass(frozen=True)
class NominalPlantConfig:
    """The [plant] table for kind = "nominal".

    Parameters
    ----------
    kind : "nominal"
        Plant kind.
    model : ModelConfig or str, optional
        The plant's own base model (default: the controller's [model]); a string is a source.
    internal_dt_s : float
        Longest RK4 sub-step, s (> 0).
    effective_mass_kg : float
        Effective mass of the top point for the perturbations, kg (> 0).
    """

    kind: Literal["nominal"] = "nominal"
    model: ModelConfig | str | None = None
    internal_dt_s: float = 5e-4
    effective_mass_kg: float = DEFAULT_EFFECTIVE_MASS_KG

    def __post_init__(self):
        for name in ("internal_dt_s", "effective_mass_kg"):
            if not getattr(self, name) > 0:
                raise ParameterError(f"'{name}' must be > 0; got {getattr(self, name)!r}")


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """The [run] table.

    Parameters
    ----------
    duration_s : float
        Simulated time, s (> 0).
    control_rate_hz : float, optional
        Controller rate, Hz (default: every delivered frame).
    dt_s : float, optional
        Grid step of servo and plant, s (default: a tenth of the frame period).
    seed : int
        Seed of the sensor noise when [sensor] has none (>= 0).
    u0_rad : tuple of 3 floats
        Initial arm angles, rad.
    u_feedback : {"replica", "true", "command"}
        Source of the controller's u_applied (see :func:`run_closed_loop`).
    engine : {"auto", "python", "compiled"}
        The engine of :func:`~softtripod.simulation.runner.run_closed_loop` (same record):
        "auto" (default) composes the components' compiled kernels when every one has one
        (nominal plant, servo, capture, any controller with a homogeneous-family differentiator)
        and steps them from Python otherwise (the FEM plant); "python" and "compiled" force one.
    """

    duration_s: float
    control_rate_hz: float | None = None
    dt_s: float | None = None
    seed: int = 0
    u0_rad: Vec3 = (0.0, 0.0, 0.0)
    u_feedback: Literal["replica", "true", "command"] = "replica"
    engine: Literal["python", "compiled", "auto"] = "auto"

    def __post_init__(self):
        if not self.duration_s > 0:
            raise ParameterError(f"'duration_s' must be > 0; got {self.duration_s!r}")
        for name in ("control_rate_hz", "dt_s"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ParameterError(f"'{name}' must be > 0; got {value!r}")
        if self.seed < 0:
            raise ParameterError(f"'seed' must be >= 0; got {self.seed!r}")
        if self.u_feedback not in U_FEEDBACK_MODES:
            raise ParameterError(f"'u_feedback' must be one of {U_FEEDBACK_MODES}; got "
                                 f"{self.u_feedback!r}")


@dataclasses.dataclass(frozen=True)
class MetricsConfig:
    """The [metrics] table.

    Parameters
    ----------
    band_mm : float
        Settling band, mm (> 0).
    transient_s : float
        Time after the start excluded from the RMS and peak errors, s (>= 0).
    steady_window_s : float
        Final window of the steady-state error, s (>= 0).
    """

    band_mm: float = 0.5
    transient_s: float = 0.0
    steady_window_s: float = 0.5

    def __post_init__(self):
        if not self.band_mm > 0:
            raise ParameterError(f"'band_mm' must be > 0; got {self.band_mm!r}")
        for name in ("transient_s", "steady_window_s"):
            if getattr(self, name) < 0:
                raise ParameterError(f"'{name}' must be >= 0; got {getattr(self, name)!r}")


@dataclasses.dataclass
class Scenario:
    """A whole simulated run, as read from a scenario TOML (see the module notes).

    Parameters
    ----------
    run : RunConfig
        Duration, rates, seed, initial angles.
    reference : ReferenceConfig
        The reference.
    controller : dict
        The [controller] table, for :func:`softtripod.control.factory.build_controller`.
    name : str
        Short name (default: the file's stem).
    description : str
        Free text.
    model : ModelConfig or str
        The controller's nominal model (a string is a source).
    plant : dict
        The [plant] table (kind "nominal" or "fem").
    uncertainty : UncertaintyConfig, optional
        Mismatch of the nominal plant.
    disturbance : list of dict
        The [[disturbance]] tables.
    servo : ServoConfig
        Servo model.
    sensor : dict
        The [sensor] table (fields of MotionCaptureConfig).
    metrics : MetricsConfig
        How metrics are computed.
    """

    run: RunConfig
    reference: ReferenceConfig
    controller: dict[str, Any]
    name: str = ""
    description: str = ""
    model: ModelConfig | str = dataclasses.field(default_factory=ModelConfig)
    plant: dict[str, Any] = dataclasses.field(default_factory=lambda: {"kind": "nominal"})
    uncertainty: UncertaintyConfig | None = None
    disturbance: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    servo: ServoConfig = dataclasses.field(default_factory=ServoConfig)
    sensor: dict[str, Any] = dataclasses.field(default_factory=dict)
    metrics: MetricsConfig = dataclasses.field(default_factory=MetricsConfig)
    base_dir: Path | None = dataclasses.field(default=None, init=False, repr=False)

    def __post_init__(self):
        if isinstance(self.model, str):
            self.model = ModelConfig(source=self.model)

    @classmethod
    def from_dict(cls, data: dict, base_dir: str | Path | None = None) -> "Scenario":
        """Parse and check a scenario (a dict as read from TOML); relative paths from ``base_dir``.

        Raises ``ConfigError`` naming the dotted key of any unknown key, wrong type or bad value.
        """
        if isinstance(data, dict) and "differentiator" in data:
            raise ConfigError("'differentiator' is read only inside the controller: write its "
                              "table as [controller.differentiator]")
        if isinstance(data, dict) and isinstance(data.get("model"), dict):
            # parsed alone first: through the ModelConfig | str union an error (e.g. the renamed
            # 'model.drop_mm_per_rad', now lift_mm_per_rad) would not name its key
            from_dict(ModelConfig, data["model"], "model")
        if isinstance(data, dict) and isinstance(data.get("controller"), dict):
            from ..tuned import resolve_controller_table
            data = {**data, "controller": resolve_controller_table(data["controller"], base_dir)}
        if isinstance(data, dict) and any(isinstance(data.get(k), dict) and "from" in data[k]
                                          for k in ("plant", "servo")):
            from ..twin_file import resolve_kit_table
            data = {**data, **{k: resolve_kit_table(data[k], base_dir, k)
                               for k in ("plant", "servo") if k in data}}
        scenario = from_dict(cls, data)
        scenario.base_dir = None if base_dir is None else Path(base_dir)
        scenario.check()
        return scenario

    # ---- building the parts -------------------------------------------------------------
    def nominal_model(self) -> NominalModel:
        """The controller's nominal model."""
        return self.model.build(self.base_dir, "model")

    def sensor_config(self) -> MotionCaptureConfig:
        """The motion-capture configuration (seed from [run] when [sensor] has none)."""
        table = dict(self.sensor)
        table.setdefault("seed", self.run.seed)
        return from_dict(MotionCaptureConfig, table, "sensor")

    def disturbances(self) -> tuple:
        """The [[disturbance]] tables as Push and AddedMass objects."""
        out = []
        for i, table in enumerate(self.disturbance):
            path = f"disturbance[{i}]"
            kind = table.get("type")
            body = {k: v for k, v in table.items() if k != "type"}
            if kind == "push":
                out.append(from_dict(Push, body, path))
            elif kind == "mass":
                out.append(from_dict(AddedMass, body, path))
            else:
                raise ConfigError(f"'{path}.type' must be one of 'push', 'mass'; got {kind!r}")
        return tuple(out)

    def control_rate_hz(self) -> float:
        """Nominal controller rate, Hz (run.control_rate_hz, else the frame rate)."""
        return self.run.control_rate_hz or self.sensor_config().rate_hz

    def controller_table(self) -> dict:
        """The [controller] table, its output range defaulting to the servo's range.

        So commands never leave the range and the integrators do not wind up. A command rate
        limit is not added by default: the servo limits the arm's speed itself, and limiting the
        command as well at the servo's speed slowed the step scenario's settling (0.5 s -> not
        settled in 2 s).
        """
        table = dict(self.controller)
        table.setdefault("u_min", self.servo.u_min)
        table.setdefault("u_max", self.servo.u_max)
        return table

    def build_controller(self, model: NominalModel | None = None):
        """The controller (from :func:`softtripod.control.factory.build_controller`)."""
        from ..control.factory import build_controller
        model = self.nominal_model() if model is None else model
        return build_controller(self.controller_table(), model, self.control_rate_hz(), "controller")

    def build_plant(self, model: NominalModel | None = None):
        """The plant with its disturbances: NominalPlant, or the FEM plant for kind = "fem"."""
        kind = self.plant.get("kind")
        disturbances = self.disturbances()
        if kind == "fem":
            if self.uncertainty is not None:
                raise ConfigError("'uncertainty' applies only to plant.kind = \"nominal\"")
            from ..simulation.fem_plant import build_fem_plant
            return build_fem_plant(self.plant, disturbances, path="plant")
        if kind == "reduced":
            if self.uncertainty is not None:
                raise ConfigError("'uncertainty' applies only to plant.kind = \"nominal\"")
            from ..simulation.reduced_plant import build_reduced_plant
            return build_reduced_plant(self.plant, disturbances, path="plant",
                                       base_dir=self.base_dir)
        if kind == "surrogate":
            if self.uncertainty is not None:
                raise ConfigError("'uncertainty' applies only to plant.kind = \"nominal\"")
            from ..simulation.surrogate_plant import build_surrogate_plant
            return build_surrogate_plant(self.plant, disturbances, path="plant",
                                         base_dir=self.base_dir)
        if kind != "nominal":
            raise ConfigError(f"'plant.kind' must be one of 'nominal', 'fem', 'reduced', "
                              f"'surrogate'; got {kind!r}")
        cfg = from_dict(NominalPlantConfig, self.plant, "plant")
        if cfg.model is None:
            base = self.nominal_model() if model is None else model
        else:
            spec = ModelConfig(source=cfg.model) if isinstance(cfg.model, str) else cfg.model
            base = spec.build(self.base_dir, "plant.model")
        return NominalPlant(base, self.uncertainty, disturbances, internal_dt=cfg.internal_dt_s,
                            effective_mass_kg=cfg.effective_mass_kg)

    def check(self) -> None:
        """Build every cheap part once so that errors surface at load time, naming the key."""
        model = self.nominal_model()
        self.sensor_config()
        self.disturbances()
        self.build_controller(model)
        if self.plant.get("kind") == "surrogate":
            self.build_plant(model)     # checks the table; the model is loaded at reset
        elif self.plant.get("kind") not in ("fem", "reduced"):
            plant = self.build_plant(model)
            try:
                plant.equilibrium(self.run.u0_rad)
            except (SofttripodError, ValueError) as exc:
                raise ConfigError(f"invalid 'plant': {exc}") from exc
        lo, hi = self.servo.range_rad
        if any(not (lo <= u <= hi) for u in self.run.u0_rad):
            raise ConfigError(f"'run.u0_rad' must lie in the servo range [{lo:.4f}, {hi:.4f}] rad; "
                              f"got {self.run.u0_rad!r}")


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a scenario TOML file (relative paths inside are from its directory).

    Parameters
    ----------
    path : str or Path
        The scenario file.

    Raises
    ------
    ConfigError
        Missing file, invalid TOML, or a bad key (named with its dotted path).
    """
    path = Path(path)
    return load_config(path, lambda data: Scenario.from_dict({"name": path.stem, **data},
                                                             base_dir=path.parent))


def estimate_scenario(scenario: Scenario, duration_s: float | None = None) -> RunEstimate:
    """Steps and memory a scenario's run would take, from its settings alone (nothing is built).

    Parameters
    ----------
    scenario : Scenario
        As returned by :func:`load_scenario` (or built by ``from_dict`` without checks).
    duration_s : float, optional
        Simulated time, s (default: run.duration_s).

    Returns
    -------
    RunEstimate
        Call its :meth:`~softtripod.simulation.runner.RunEstimate.check` to refuse a run over the
        limits. The nominal plant's RK4 sub-steps (internal_dt_s) count as time steps; the FEM
        plant counts one per grid step (its own cost per step is much higher, docs/performance.md).
    """
    run = scenario.run
    rate_hz = scenario.sensor_config().rate_hz
    dt = run.dt_s if run.dt_s is not None else 0.1 / rate_hz
    substeps = 1
    if scenario.plant.get("kind") == "nominal":
        internal = from_dict(NominalPlantConfig, scenario.plant, "plant").internal_dt_s
        substeps = max(1, math.ceil(dt / internal - 1e-9))   # as NominalPlant.step
    # "auto" may fall back to the python loop: estimate that (the larger) one
    engine = "compiled" if run.engine == "compiled" else "python"
    return estimate_run(run.duration_s if duration_s is None else duration_s, rate_hz,
                        run.control_rate_hz, run.dt_s, substeps, engine)


def run_scenario(scenario: Scenario, progress: Callable[[float, float], None] | None = None) -> RunResult:
    """Run a scenario in closed loop.

    Parameters
    ----------
    scenario : Scenario
        As returned by :func:`load_scenario`.
    progress : callable(done_s, total_s), optional
        Progress hook, passed to :func:`~softtripod.simulation.runner.run_closed_loop`.

    Returns
    -------
    RunResult
        With ``meta`` extended by the scenario's name, ``release_times`` (push ends),
        ``disturbance_start_s`` and the metric settings.
    """
    model = scenario.nominal_model()
    plant = scenario.build_plant(model)
    controller = scenario.build_controller(model)
    u0 = np.asarray(scenario.run.u0_rad, float)
    P0 = plant.reset(u0) if scenario.reference.uses_initial_position else np.zeros(3)
    reference = scenario.reference.build(P0)
    run = scenario.run
    if run.engine == "compiled" and not compiled_engine_supported(plant, controller):
        raise ConfigError("'run.engine' = \"compiled\" needs plant.kind = \"nominal\" and a "
                          "controller whose differentiator is of the homogeneous family")
    result = run_closed_loop(plant, controller, reference, run.duration_s,
                             servo=scenario.servo, mocap=scenario.sensor_config(),
                             control_rate_hz=run.control_rate_hz, dt_s=run.dt_s, u0=u0,
                             u_feedback=run.u_feedback, progress=progress, engine=run.engine)
    disturbances = scenario.disturbances()
    pushes = [d.end_s for d in disturbances if isinstance(d, Push)]
    starts = [d.start_s for d in disturbances]
    result.meta.update({
        "scenario": scenario.name, "model": model.name, "plant": scenario.plant.get("kind"),
        "controller": scenario.controller.get("kind"),
        "release_times": sorted(pushes), "disturbance_start_s": min(starts) if starts else None,
        "band_mm": scenario.metrics.band_mm, "transient_s": scenario.metrics.transient_s,
        "steady_window_s": scenario.metrics.steady_window_s})
    return result


def scenario_metrics(result: RunResult) -> dict:
    """Metrics of a scenario's run with the scenario's [metrics] settings (JSON-ready).

    Parameters
    ----------
    result : RunResult
        As returned by :func:`run_scenario` (its ``meta`` holds the settings).
    """
    meta = result.meta
    return result.metrics(band_mm=meta.get("band_mm", 0.5), transient_s=meta.get("transient_s", 0.0),
                          steady_window_s=meta.get("steady_window_s", 0.5))
