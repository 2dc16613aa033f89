"""The reduced-order FEM tripod as a :class:`~softtripod.simulation.plant.Plant` (``kind = "reduced"``).

The plant integrates :class:`~softtripod.fem.reduction.ReducedTripodModel` (POD basis of the free
nodes, the clamps set exactly by the servo angles, ECSW-sampled elements) with the FEM plant's
scheme: implicit Euler in internal steps of at most ``internal_dt_s``, the arm angles moving
linearly from the previous command to ``u`` within a call, the Galerkin projection of the same
residual,

.. math:: M_r (\\Delta q - h \\dot q_n) + h^2 (\\tilde f(q_n + \\Delta q, u_{n+1}, \\Delta q / h)
          + \\alpha M_r \\Delta q / h - V^T (f_g + f_{ext})) = 0,

solved by modified Newton with the reduced Jacobian. The markers and P come from the top piece's
nodes reconstructed from the basis (best rigid fit, as the FEM plant). Perturbations are projected
exactly: a :class:`~softtripod.simulation.disturbances.Push` on its leg region gives
V_reg^T f / n, an :class:`~softtripod.simulation.disturbances.AddedMass` adds V_reg^T m V_reg to
M_r and V_reg^T m g to the load.

The reduced model of a mesh and material is built on first use from full-FEM training runs
(:func:`training_runs`) and cached beside the meshes (:func:`reduced_model`); ``softtripod
reduce`` builds one explicitly and writes its validation report.

Units: mm, kg, s, rad; forces mN.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time as _time
from pathlib import Path
from typing import Callable, Literal

import numpy as np

from .._validation import as_vector
from ..config import from_dict
from ..errors import ConfigError, DataFileError, SimulationDiverged
from ..fem import reduced_kernels as rk
from ..fem.reduction import REDUCTION_FORMAT, ReducedTripodModel, ReductionSettings, tripod_key
from ..fem.tripod import Tripod, _fit_markers
from ..model.angles import U_MAX_RAD, U_MIN_RAD
from .disturbances import AddedMass, Push
from .fem_plant import (DEFAULT_INTERNAL_DT_S, DEFAULT_NEWTON_TOL_MM, FemPlantConfig,
                        FemTripodPlant, _SubsteppingPlant)
from .plant import Plant
from .servo_torque import SG90_STALL_TORQUE_NMM

__all__ = ["ReducedPlantConfig", "ReducedTripodPlant", "build_reduced_plant", "reduced_model",
           "TrainingRun", "training_runs", "holdout_runs", "collect_snapshots",
           "perturbation_displacements", "train_model", "TRAINING_VERSION",
           "rematerialised_model"]

#: Version of the training set (part of the cache keys).
TRAINING_VERSION = 1
_MAX_ITERATIONS = 40
#: Rebuild the reduced Jacobian when the iterations left would cost more force evaluations than
#: this. A rebuild costs about 7 (medium mesh, r = 32: tangent 0.69 ms, damped force 0.07 ms
#: plus positions 0.02 ms), but the BFGS-corrected inverse converges well enough that 20 runs
#: 10-17 % faster than 6 on slow and fast inputs alike (the same results to 4e-4 mm).
_REFACTOR_COST = 20.0


@dataclasses.dataclass(frozen=True)
class ReducedPlantConfig:
    """The [plant] table of a scenario with ``kind = "reduced"``.

    The physical keys are those of :class:`~softtripod.simulation.fem_plant.FemPlantConfig` (the
    full model that is reduced); ``model`` names a file written by ``softtripod reduce`` instead
    of the cached model of that mesh and material.

    Parameters
    ----------
    mesh, young_kPa, poisson, mass_kg, damping, mass_damping, law, top_piece_young_kPa
        As :class:`FemPlantConfig`.
    integrator : "implicit-euler"
        The FEM plant's default scheme (the only one the reduced plant has).
    internal_dt_s : float
        Largest internal step, s (0.01).
    newton_tol_mm : float
        Newton's stopping tolerance on |dq|_2 (a bound of the largest nodal increment), mm (1e-4).
    servo, servo_stall_torque_Nmm, servo_gear_stiffness_Nmm_rad
        The servo between the command and the clamps, as :class:`FemPlantConfig`.
    damping_ratio, damping_modes, marker_height_mm, marker_carrier
        Damping by modal ratio and the markers, as :class:`FemPlantConfig`.
    model : str, optional
        Path of a reduced model (.npz) for this tripod; default: built on first use and cached.
    basis : {"own", "default"}
        "own" (default): the reduced model trained on this tripod. "default": the POD basis and
        sampled elements trained on the same mesh with the default material and damping,
        evaluated with this table's material and damping (:func:`rematerialised_model`): no
        training run, what ``softtripod calibrate`` fits with and writes into a twin's table.
    """

    mesh: Literal["coarse", "medium", "fine"] = "coarse"
    young_kPa: float = 250.0
    poisson: float = 0.45
    mass_kg: float = 0.032
    damping: float = 0.01
    mass_damping: float = 0.0
    law: Literal["corotational", "neo-hookean"] = "neo-hookean"
    integrator: Literal["implicit-euler"] = "implicit-euler"
    internal_dt_s: float = DEFAULT_INTERNAL_DT_S
    top_piece_young_kPa: float = 2.5e4
    newton_tol_mm: float = DEFAULT_NEWTON_TOL_MM
    servo: Literal["ideal", "sg90"] = "ideal"
    servo_stall_torque_Nmm: float = SG90_STALL_TORQUE_NMM
    servo_gear_stiffness_Nmm_rad: float = 2000.0
    damping_ratio: float | None = None
    damping_modes: tuple[int, int] = (1, 6)
    marker_height_mm: float = 5.0
    marker_carrier: Literal["printed-ring", "silicone"] = "printed-ring"
    model: str | None = None
    basis: Literal["own", "default"] = "own"

    def __post_init__(self):
        self.fem_config()  # the same checks as the full plant's
        if self.basis not in ("own", "default"):
            raise ConfigError(f"The 'basis' parameter of ReducedPlantConfig must be 'own' or "
                              f"'default'; got {self.basis!r}")
        if self.basis == "default" and self.model is not None:
            raise ConfigError("The 'basis' and 'model' parameters of ReducedPlantConfig exclude "
                              "each other: give one")

    def torque_servo_config(self):
        """The loaded servo's parameters, as :meth:`FemPlantConfig.torque_servo_config`."""
        return self.fem_config().torque_servo_config()

    def fem_config(self) -> FemPlantConfig:
        """The full plant's configuration of the same tripod."""
        fields = {f.name for f in dataclasses.fields(FemPlantConfig)}
        return FemPlantConfig(**{k: v for k, v in dataclasses.asdict(self).items() if k in fields})


def build_reduced_plant(table: dict, disturbances=(), path: str = "plant",
                        base_dir: Path | None = None) -> "ReducedTripodPlant":
    """Build the reduced plant from a scenario's [plant] table (strict; "kind" is ignored).

    Parameters
    ----------
    table : dict
        The parsed TOML table, keys of :class:`ReducedPlantConfig` (plus "kind").
    disturbances : sequence of Push or AddedMass
        The scenario's perturbations.
    path : str
        Dotted name of the table, for error messages.
    base_dir : Path, optional
        Directory a relative ``model`` path is taken from (the scenario's).

    Raises
    ------
    ConfigError
        Unknown key, wrong type or bad value, naming the dotted key.
    """
    if not isinstance(table, dict):
        raise ConfigError(f"'{path}' must be a table; got {table!r}")
    body = {k: v for k, v in table.items() if k != "kind"}
    config = from_dict(ReducedPlantConfig, body, path)
    if config.model is not None and base_dir is not None and not Path(config.model).is_absolute():
        config = dataclasses.replace(config, model=str(Path(base_dir) / config.model))
    return ReducedTripodPlant(config=config, disturbances=tuple(disturbances))


def _tripod_of(config: FemPlantConfig) -> Tripod:
    return config.build_tripod()


# --- training inputs ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class TrainingRun:
    """One full-FEM run: servo angles u(t) (rad) for ``duration_s`` s, with perturbations.

    Parameters
    ----------
    name : str
        Label.
    duration_s : float
        Length, s.
    angles : callable(t) -> ndarray (3,)
        Servo angles at time t, rad from the rest pose.
    disturbances : tuple of Push or AddedMass
        Perturbations of the run.
    perturbation_pairs : tuple of (float, float)
        (t_loaded, t_free), s: times at the same servo angles with a perturbation settled and
        before it; the difference of the two snapshots is that perturbation's own displacement
        (:func:`perturbation_displacements`).
    """

    name: str
    duration_s: float
    angles: Callable[[float], np.ndarray]
    disturbances: tuple = ()
    perturbation_pairs: tuple = ()


def _multisine(seed: int, n_sines: int = 4, f_lo: float = 0.3, f_hi: float = 8.0):
    """Random multi-sine per motor inside the servo range (centre and amplitudes random)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.radians(-20.0), np.radians(60.0)
    centre = rng.uniform(np.radians(0.0), np.radians(35.0), 3)
    freqs = np.exp(rng.uniform(np.log(f_lo), np.log(f_hi), (3, n_sines)))
    phases = rng.uniform(0.0, 2.0 * np.pi, (3, n_sines))
    room = np.minimum(centre - lo, hi - centre)
    amps = rng.uniform(0.3, 1.0, (3, n_sines))
    amps *= (room / amps.sum(axis=1))[:, None]
    # The SG90's 9.5 rad/s limit: a motor's fastest slope sum(a 2 pi f) stays below it.
    slope = (amps * 2.0 * np.pi * freqs).sum(axis=1)
    amps *= np.minimum(1.0, 9.0 / slope)[:, None]

    def angles(t: float) -> np.ndarray:
        return centre + (amps * np.sin(2.0 * np.pi * freqs * t + phases)).sum(axis=1)
    return angles


def _ramps(points: np.ndarray, hold_s: float, rate_rad_s: float = 9.0):
    """Piecewise-linear moves between poses at the servo's speed, each then held ``hold_s``."""
    times, poses = [0.0], [points[0]]
    for a, b in zip(points[:-1], points[1:]):
        move = float(np.max(np.abs(b - a))) / rate_rad_s
        times += [times[-1] + move, times[-1] + move + hold_s]
        poses += [b, b]
    times = np.asarray(times)
    poses = np.asarray(poses)

    def angles(t: float) -> np.ndarray:
        return np.array([np.interp(t, times, poses[:, k]) for k in range(3)])
    return angles, float(times[-1])


def _push_force(geometry, leg: int, inward_mN: float = 500.0, down_mN: float = 1000.0):
    radial = geometry.radial(leg - 1)
    f = -inward_mN * radial + np.array([0.0, -down_mN, 0.0])
    return tuple(float(v) for v in f)


def training_runs(geometry=None) -> list[TrainingRun]:
    """The full-FEM runs the reduced model is trained on (about 60 s of simulated time).

    - the identification excitations "kit" (10 s) and "paper" (10 s, its slow sines: 10-50 deg);
    - steps across the workspace: 16 poses (the range's corners on each arm, equal arms, random
      poses) reached at the servo's speed and held 0.3 s;
    - a push (1.1 N, down and inwards) at 80 % and 50 % of each leg, at rest and at 15 deg;
    - a 20 g mass on the middle of each leg, with a slow swing of the arms;
    - two random multi-sines (4 sines of 0.3-8 Hz per motor, 8 s).

    The push and mass runs name the snapshot pairs that isolate each perturbation's own
    displacement (the push at full force for 0.29 s, the mass on for 0.48 s; the unloaded
    snapshot just before, at the same angles).

    Parameters
    ----------
    geometry : TripodGeometry, optional
        The kit's dimensions (for the pushes' directions); default the kit's.
    """
    from ..fem.geometry import TripodGeometry
    from ..identification import named_excitation

    geometry = TripodGeometry() if geometry is None else geometry
    runs = []
    for name in ("kit", "paper"):
        signal = named_excitation(name)
        runs.append(TrainingRun(f"excitation-{name}", signal.duration_s, signal.evaluate))
    rng = np.random.default_rng(12)
    lo, hi = U_MIN_RAD + 0.01, U_MAX_RAD - 0.01
    corners = [np.zeros(3), np.full(3, lo), np.full(3, hi), np.full(3, 0.4)]
    for k in range(3):
        for value in (lo, hi):
            p = np.full(3, 0.2)
            p[k] = value
            corners.append(p)
    corners += list(rng.uniform(lo, 0.9, (6, 3)))
    corners.append(np.zeros(3))
    steps, duration = _ramps(np.asarray(corners), 0.3)
    runs.append(TrainingRun("steps", duration, steps))
    for leg in (1, 2, 3):
        force = _push_force(geometry, leg)
        pushes = (Push(0.2, 0.4, force, leg, 0.8, 0.05), Push(0.9, 0.4, force, leg, 0.5, 0.05),
                  Push(2.0, 0.4, force, leg, 0.8, 0.05))
        raised, _ = _ramps(np.array([np.zeros(3), np.full(3, math.radians(15.0))]), 10.0)

        def angles(t, raised=raised):
            return raised(max(0.0, t - 1.5))
        runs.append(TrainingRun(f"push-leg{leg}", 2.8, angles, pushes,
                                ((0.54, 0.18), (1.24, 0.88), (2.34, 1.98))))
    for leg in (1, 2, 3):
        def swing(t, leg=leg):
            phase = 2.0 * np.pi * np.arange(3) / 3.0 + leg
            return np.radians(10.0 + 10.0 * np.sin(2.0 * np.pi * 0.7 * max(0.0, t - 0.8) + phase)
                              * (t > 0.8))
        runs.append(TrainingRun(f"mass-leg{leg}", 2.5, swing, (AddedMass(0.02, leg, 0.5, 0.3),),
                                ((0.78, 0.28),)))
    for seed in (1, 2):
        runs.append(TrainingRun(f"multisine-{seed}", 8.0, _multisine(seed)))
    return runs


def holdout_runs() -> list[TrainingRun]:
    """Inputs not used for training: two other random multi-sines (5 s), a faster one, and
    perturbations where none was trained (a 0.8 N push at 65 % of leg 2 and a 15 g mass at 70 %
    of leg 3, the arms swinging 20 +- 5 deg at 0.5 Hz)."""
    def swing(t: float) -> np.ndarray:
        return np.radians(20.0 + 5.0 * np.sin(np.pi * t + 2.0 * np.pi * np.arange(3) / 3.0))

    perturbations = (Push(0.6, 0.6, (300.0, -700.0, -200.0), 2, 0.65, 0.05),
                     AddedMass(0.015, 3, 0.7, 1.6))
    return [TrainingRun("holdout-multisine-7", 5.0, _multisine(7)),
            TrainingRun("holdout-multisine-8", 5.0, _multisine(8)),
            TrainingRun("holdout-fast-9", 4.0, _multisine(9, n_sines=3, f_lo=2.0, f_hi=12.0)),
            TrainingRun("holdout-push-mass", 3.0, swing, perturbations)]


def run_inputs(plant: Plant, run: TrainingRun, dt_s: float = 0.01, every: int = 1,
               record_positions: bool = False):
    """Play ``run`` open loop on ``plant`` in steps of ``dt_s``; record t, u, P (and node positions).

    Returns
    -------
    dict
        "t" (n,), "u" (n, 3) rad, "P" (n, 3) mm, "x" (n, N, 3) mm when ``record_positions``,
        "wall_s" the time spent in ``plant.step``.
    """
    n = int(round(run.duration_s / dt_s))
    u0 = np.clip(run.angles(0.0), U_MIN_RAD, U_MAX_RAD)
    P = [plant.reset(u0)]
    t, us = [0.0], [u0]
    xs = [plant.snapshot()] if record_positions else []
    wall = 0.0
    for k in range(1, n + 1):
        u = np.clip(run.angles(k * dt_s), U_MIN_RAD, U_MAX_RAD)
        tic = _time.perf_counter()
        p = plant.step(u, dt_s)
        wall += _time.perf_counter() - tic
        if k % every == 0:
            P.append(p)
            t.append(k * dt_s)
            us.append(u)
            if record_positions:
                xs.append(plant.snapshot())
    out = {"t": np.asarray(t), "u": np.asarray(us), "P": np.asarray(P), "wall_s": wall}
    if record_positions:
        out["x"] = np.asarray(xs)
    return out


def collect_snapshots(config: FemPlantConfig, every: int = 2, progress=None,
                      use_cache: bool = True) -> dict:
    """Node positions of the full FEM on :func:`training_runs`, every ``every`` 10 ms step; cached.

    Parameters
    ----------
    config : FemPlantConfig
        The full plant.
    every : int
        Keep every n-th control step.
    progress : callable(name, duration_s), optional
        Called after each run.
    use_cache : bool
        Read and write the snapshot cache (:func:`softtripod.fem.meshing.cache_dir`).

    Returns
    -------
    dict
        "x" (n, N, 3) mm, "u" (n, 3) rad, "run" (n,) run index, "names", "wall_s" per run.
    """
    from ..fem.meshing import cache_dir

    # Snapshots are taken at the default Newton tolerance whatever the plant's (the cache key).
    config = dataclasses.replace(config, newton_tol_mm=DEFAULT_NEWTON_TOL_MM)
    tripod = _tripod_of(config)
    key = hashlib.sha256(json.dumps({"tripod": tripod_key(tripod), "every": every,
                                     "training": TRAINING_VERSION,
                                     "dt": config.internal_dt_s}, sort_keys=True).encode())
    path = cache_dir() / f"tripod-snapshots-{config.mesh}-{key.hexdigest()[:20]}.npz"
    if use_cache:
        from .._npz_cache import load_npz

        data = load_npz(path, "FEM snapshots", required=("x", "u", "run", "names", "wall_s"))
        if data is not None:   # else taken again below
            return {"x": data["x"], "u": data["u"], "run": data["run"],
                    "names": [str(n) for n in data["names"]], "wall_s": data["wall_s"],
                    "cached": True}
    runs = training_runs(tripod.geometry)
    xs, us, ids, walls = [], [], [], []
    for i, run in enumerate(runs):
        plant = FemTripodPlant(config, run.disturbances, tripod=tripod)
        tic = _time.perf_counter()
        rec = run_inputs(plant, run, 0.01, every, record_positions=True)
        walls.append(_time.perf_counter() - tic)
        xs.append(rec["x"])
        us.append(rec["u"])
        ids.append(np.full(rec["u"].shape[0], i))
        if progress is not None:
            progress(run.name, run.duration_s)
    out = {"x": np.concatenate(xs), "u": np.concatenate(us), "run": np.concatenate(ids),
           "names": [r.name for r in runs], "wall_s": np.asarray(walls), "cached": False}
    if use_cache:
        from .._npz_cache import save_npz

        save_npz(path, x=out["x"], u=out["u"], run=out["run"], names=np.array(out["names"]),
                 wall_s=out["wall_s"])
    return out


def perturbation_displacements(snaps: dict, runs: list[TrainingRun], every: int,
                               dt_s: float = 0.01) -> np.ndarray:
    """x(t_loaded) - x(t_free) (mm, shape (m, N, 3)) for every perturbation pair of ``runs``.

    Parameters
    ----------
    snaps : dict
        :func:`collect_snapshots` of these runs ("x", "run", "names").
    runs : list of TrainingRun
        The training runs (their ``perturbation_pairs``).
    every : int
        The snapshots' spacing in control steps of ``dt_s`` s.
    """
    spacing = every * dt_s
    out = []
    for i, run in enumerate(runs):
        if not run.perturbation_pairs:
            continue
        if snaps["names"][i] != run.name:
            raise DataFileError(f"snapshot run {i} is {snaps['names'][i]!r}, not {run.name!r}")
        rows = np.flatnonzero(snaps["run"] == i)
        for pair in run.perturbation_pairs:
            k_loaded, k_free = (int(round(t / spacing)) for t in pair)
            if max(k_loaded, k_free) >= rows.size or any(
                    abs(k * spacing - t) > 1e-9 for k, t in zip((k_loaded, k_free), pair)):
                raise ConfigError(f"{run.name}: perturbation pair {pair} is not on the "
                                  f"{spacing:g} s snapshot grid of the run")
            out.append(snaps["x"][rows[k_loaded]] - snaps["x"][rows[k_free]])
    return np.asarray(out).reshape(len(out), *snaps["x"].shape[1:])


def train_model(tripod: Tripod, snaps: dict, settings: ReductionSettings) -> ReducedTripodModel:
    """POD (with the perturbation displacements of :func:`training_runs`) and ECSW on ``snaps``.

    Parameters
    ----------
    tripod : Tripod
        The full model the snapshots are of.
    snaps : dict
        :func:`collect_snapshots` of :func:`training_runs`.
    settings : ReductionSettings
        Tolerances (``snapshot_every`` must be the snapshots' spacing).
    """
    runs = training_runs(tripod.geometry)
    perturbations = perturbation_displacements(snaps, runs, settings.snapshot_every)
    return ReducedTripodModel.train(tripod, snaps["x"], snaps["u"], settings,
                                    perturbations=perturbations)


def model_path(config: FemPlantConfig, settings: ReductionSettings | None = None) -> Path:
    """Cache path of the reduced model of this tripod and these settings."""
    from ..fem.meshing import cache_dir

    settings = ReductionSettings() if settings is None else settings
    tripod = _tripod_of(config)
    key = hashlib.sha256(json.dumps({"tripod": tripod_key(tripod), "training": TRAINING_VERSION,
                                     "settings": dataclasses.asdict(settings),
                                     "format": REDUCTION_FORMAT}, sort_keys=True).encode())
    return cache_dir() / f"tripod-rom-{config.mesh}-{key.hexdigest()[:20]}.npz"


def reduced_model(config: FemPlantConfig, settings: ReductionSettings | None = None,
                  tripod: Tripod | None = None, use_cache: bool = True, progress=None):
    """The reduced model of the tripod of ``config``: loaded from the cache or built (and cached).

    Building runs the full FEM on :func:`training_runs` (snapshots cached too), then POD and ECSW
    (:func:`train_model`). ``info`` of the result gains "snapshot_s" (the full runs' time when
    they were taken), "snapshot_wall_s" (this call's, small when they were cached),
    "snapshots_cached" and "train_s".

    Parameters
    ----------
    config : FemPlantConfig
        The full plant.
    settings : ReductionSettings, optional
        Tolerances (default :class:`ReductionSettings`).
    tripod : Tripod, optional
        The tripod of ``config``, if already built.
    use_cache : bool
        Read and write the model and snapshot caches.
    progress : callable(name, duration_s), optional
        Called after each training run.
    """
    settings = ReductionSettings() if settings is None else settings
    tripod = _tripod_of(config) if tripod is None else tripod
    path = model_path(config, settings)
    if use_cache and path.exists():
        try:
            return ReducedTripodModel.load(path, tripod)
        except DataFileError as exc:
            from .._npz_cache import LOGGER

            LOGGER.warning(f"softtripod: the cached reduced model is not usable ({exc}); "
                           f"rebuilding it")
    tic = _time.perf_counter()
    snaps = collect_snapshots(config, settings.snapshot_every, progress, use_cache)
    t_snap = _time.perf_counter() - tic
    tic = _time.perf_counter()
    model = train_model(tripod, snaps, settings)
    model.info["train_s"] = _time.perf_counter() - tic
    model.info["snapshot_s"] = float(np.sum(snaps["wall_s"]))
    model.info["snapshot_wall_s"] = t_snap
    model.info["snapshots_cached"] = bool(snaps["cached"])
    model.info["snapshot_runs"] = snaps["names"]
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        model.save(path)
    return model


def rematerialised_model(config: FemPlantConfig,
                         settings: ReductionSettings | None = None) -> ReducedTripodModel:
    """The reduced model of ``config``'s tripod on the basis trained with the default material.

    The POD basis, the mean shape and the ECSW elements and weights of the mesh's default model
    (:class:`FemPlantConfig` defaults for the material, mass and damping; built and cached by
    :func:`reduced_model` on first use) are kept; the element constants (Lame parameters, which
    scale with E at a fixed Poisson ratio), the masses, the Rayleigh damping and the rest pose
    are those of ``config``. About 20 ms once the default model is cached, so an optimiser can
    move E and the damping freely. The basis spans the default tripod's motions; how well it
    serves another modulus has not been measured against a basis trained at that modulus.

    Parameters
    ----------
    config : FemPlantConfig
        The material, mass and damping to evaluate the default basis with.
    settings : ReductionSettings, optional
        Settings of the default model (default: :class:`ReductionSettings`' defaults).
    """
    default = FemPlantConfig(mesh=config.mesh, law=config.law,
                             top_piece_young_kPa=config.top_piece_young_kPa,
                             internal_dt_s=config.internal_dt_s)
    base = reduced_model(default, settings)
    if _tripod_of(config).material_key() == base.tripod.material_key() and \
            config.rayleigh() == default.rayleigh():
        return base
    return ReducedTripodModel(_tripod_of(config), base.V, base.xbar, base.elements, base.weights,
                              info={**base.info, "basis": "default"})


# --- the plant ------------------------------------------------------------------------------------
class ReducedTripodPlant(_SubsteppingPlant):
    """The reduced-order FEM tripod: ``reset(u0)`` settles at the reduced static pose, ``step`` advances.

    Parameters
    ----------
    config : ReducedPlantConfig, optional
        Tripod, damping and internal step (defaults if omitted).
    disturbances : sequence of Push or AddedMass
        Perturbations, switched by the plant's clock.
    model : ReducedTripodModel, optional
        A reduced model to use (default: ``config.model`` or the cached one of the mesh).
    """

    def __init__(self, config: ReducedPlantConfig | None = None, disturbances=(),
                 model: ReducedTripodModel | None = None):
        super().__init__()
        self.config = ReducedPlantConfig() if config is None else config
        if not isinstance(self.config, ReducedPlantConfig):
            raise ConfigError(f"The 'config' parameter of ReducedTripodPlant must be a "
                              f"ReducedPlantConfig; got {type(self.config).__name__}")
        self.disturbances = tuple(disturbances)
        self._check_disturbances()
        self._rom = model
        self.newton_iterations = 0
        self.refactorizations = 0

    @property
    def reduced(self) -> ReducedTripodModel:
        """The :class:`~softtripod.fem.reduction.ReducedTripodModel` (loaded or built on first use)."""
        if self._rom is None:
            fem = self.config.fem_config()
            if self.config.basis == "default":
                self._rom = rematerialised_model(fem)
            elif self.config.model is not None:
                self._rom = ReducedTripodModel.load(self.config.model, _tripod_of(fem))
            else:
                self._rom = reduced_model(fem)
        return self._rom

    @property
    def tripod(self) -> Tripod:
        """The full model's :class:`~softtripod.fem.tripod.Tripod`."""
        return self.reduced.tripod

    # --- perturbations ----------------------------------------------------------------------
    def _region(self, leg: int, position: float) -> tuple[np.ndarray, np.ndarray]:
        nodes = self.tripod.leg_region(leg, position)
        return nodes, self.reduced.region_projection(nodes)

    def _add_mass(self, d: AddedMass) -> None:
        rom = self.reduced
        _, Vreg = self._region(d.leg, d.position)
        share = d.mass_kg / Vreg.shape[0]
        flat = Vreg.reshape(-1, rom.r)
        self._Mr += share * flat.T @ flat
        self._gravity += share * np.einsum("nar,a->r", Vreg, rom._model.gravity_mm_s2)
        self._jinfo[0] = 0.0  # J holds the mass matrix

    # --- Plant interface ----------------------------------------------------------------------
    def reset(self, u0=None) -> np.ndarray:
        """Settle at the reduced static equilibrium with servo angles ``u0`` (rad, default 0); t = 0.

        Returns
        -------
        ndarray, shape (3,)
            P, mm.

        Raises
        ------
        SimulationDiverged
            The reduced static solve fails.
        """
        u0 = np.zeros(3) if u0 is None else as_vector(u0, "u0", "ReducedTripodPlant.reset", size=3)
        rom = self.reduced
        self._Mr = rom.Mr.copy()
        self._gravity = rom.gravity_r.copy()
        self._jinv = np.zeros((rom.r, rom.r))
        self._jinfo = np.zeros(2)
        self._added = [False] * len(self.disturbances)
        for i, d in enumerate(self.disturbances):
            if isinstance(d, AddedMass) and d.active(0.0):
                self._add_mass(d)
                self._added[i] = True
        self._pushes = []
        for d in self.disturbances:
            if isinstance(d, Push):
                _, Vreg = self._region(d.leg, d.position)
                unit = np.einsum("nar,a->r", Vreg, np.asarray(d.force_mN, float)) / Vreg.shape[0]
                self._pushes.append((d, unit))
        load = None if np.array_equal(self._gravity, rom.gravity_r) else self._gravity
        q = rom.static_pose(u0, load)
        self._q = q
        self._qd = np.zeros(rom.r)
        self._qdd = np.zeros(rom.r)
        self._rot = rom.element_rotations(q, u0)
        self._rot_next = np.empty_like(self._rot)
        self._kernel_model = (rom.n_element_nodes, rom.kind, rom.base_local, rom.V_local,
                              rom.offset, rom.origin, rom.K, rom.K2, rom.rest_angle, rom.s_tets,
                              rom.s_grads, rom.s_vol, rom.s_mu, rom.s_lam, rom.weights)
        self._x_old = rom.local_positions(q, u0)
        self._x_new = np.empty_like(self._x_old)
        self._v_loc = np.empty_like(self._x_old)
        self.newton_iterations = 0
        self.refactorizations = 0
        self.step_times_s = {"integrator": 0.0, "output": 0.0}
        self._start(u0)
        return self._P.copy()

    def _output(self) -> np.ndarray:
        out = np.empty((3, 3))
        tripod = self.tripod
        _fit_markers(self._x_old, self.reduced.top_local, tripod._top_centred,
                     tripod._marker_offsets, out)
        self._markers = out
        return (out[0] + out[1] + out[2]) / 3.0  # the markers' mean (NumPy's mean costs 6 us)

    def _substep(self, t: float, h: float, u_from: np.ndarray, u_to: np.ndarray) -> None:
        """One reduced implicit Euler step to t + h (a failed one leaves the state at t)."""
        tic = _time.perf_counter()
        rom = self.reduced
        t1 = t + h
        if self.disturbances:
            for i, d in enumerate(self.disturbances):
                if isinstance(d, AddedMass) and not self._added[i] and d.active(t1):
                    self._add_mass(d)
                    self._added[i] = True
            load = self._gravity.copy()
            for push, unit in self._pushes:
                scale = push.scale(t1)
                if scale:
                    load += scale * unit
        else:
            load = self._gravity
        q, qd, qdd = self._q.copy(), self._qd.copy(), self._qdd.copy()
        status, iterations, refactors = rk.implicit_euler_step(
            rom.law_id, q, qd, qdd, u_from, u_to, h, *self._kernel_model, self._Mr, load,
            rom._model.rayleigh_mass, rom._model.rayleigh_stiffness, self._rot, self._rot_next,
            self._jinv, self._jinfo, self.config.newton_tol_mm, _MAX_ITERATIONS, _REFACTOR_COST,
            self._x_old, self._x_new, self._v_loc)
        self.newton_iterations += iterations
        self.refactorizations += refactors
        converged = status == 0 and np.isfinite(q).all()
        if converged:
            self._q, self._qd, self._qdd = q, qd, qdd
            if rom._model.rayleigh_stiffness != 0.0:
                self._rot, self._rot_next = self._rot_next, self._rot
        else:
            # The kernel leaves x_old at the end state only on success; restore the start.
            self._x_old = rom.local_positions(self._q, u_from)
            self._jinfo[0] = 0.0
        self.step_times_s["integrator"] += _time.perf_counter() - tic
        if not converged:
            raise SimulationDiverged(f"ReducedTripodPlant: Newton failed at t = {t1:.6g} s "
                                     f"({'inverted element' if status == 1 else 'no convergence'})")

    def markers(self) -> np.ndarray:
        """Positions of the three markers, shape (3, 3), mm; their centroid is P."""
        self._require_reset()
        return self._markers.copy()

    @property
    def clamp_torque_Nmm(self) -> np.ndarray:
        """Torque each servo delivers to its clamp now, N.mm, shape (3,), positive along +u.

        The full model's clamp reactions (:meth:`Tripod.clamp_torques`) on the reconstructed
        state: positions and velocities from the basis, accelerations from q''. One full force
        evaluation per call (about a Newton iteration of the full model).
        """
        self._require_reset()
        rom = self.reduced
        a = np.zeros_like(rom.xbar)
        a[rom.free_nodes] = rom.V @ self._qdd
        return self.tripod.clamp_torques(rom._model, self.snapshot(), self.velocities(), a)

    def _elastic_clamp_torque(self) -> np.ndarray:
        return self.tripod.clamp_torques(self.reduced._model, self.snapshot())

    def _static(self, u: np.ndarray) -> None:
        rom = self.reduced
        load = None if np.array_equal(self._gravity, rom.gravity_r) else self._gravity
        self._q = rom.static_pose(u, load)
        self._qd = np.zeros(rom.r)
        self._qdd = np.zeros(rom.r)
        self._rot = rom.element_rotations(self._q, u)
        self._x_old = rom.local_positions(self._q, u)
        self._u = u.copy()        # the clamps' angles, for the reconstruction
        self._u_prev = u.copy()

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the reduced coordinates q (mm) and their rates (mm/s), shape (r,)."""
        self._require_reset()
        return self._q.copy(), self._qd.copy()

    def snapshot(self) -> np.ndarray:
        """All node positions now, reconstructed from the basis, mm, shape (N, 3)."""
        self._require_reset()
        return self.reduced.full_positions(self._q, self._u)

    def velocities(self) -> np.ndarray:
        """All node velocities now, mm/s, shape (N, 3) (clamps: their last step's mean velocity)."""
        self._require_reset()
        rom = self.reduced
        v = np.zeros_like(rom.xbar)
        v[rom.free_nodes] = rom.V @ self._qd
        tripod = self.tripod
        v[tripod.fixed_nodes] = (tripod.fixed_positions(self._u)
                                 - tripod.fixed_positions(self._u_prev)) / self._dt
        return v

    def energy(self) -> tuple[float, float]:
        """(kinetic q'^T M_r q' / 2, weighted strain energy of the sampled elements), uJ."""
        self._require_reset()
        _, elastic = self.reduced.forces(self._q, self._u)
        return 0.5 * float(self._qd @ self._Mr @ self._qd), elastic
