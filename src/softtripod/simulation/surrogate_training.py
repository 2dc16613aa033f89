"""Training of the element-free tripod (:mod:`softtripod.simulation.surrogate_plant`) from the full FEM.

Three parts, each from the FEM plant of the mesh (:class:`FemTripodPlant`, default material):

1. **Static map** P_s(u): :func:`~softtripod.fem.workspace.cached_static_map` (static equilibria
   on a 9^3 grid of the servo range, 14-15 deg apart, tensor cubic spline; its error against
   fresh FEM solves is at most 0.08 mm on the coarse mesh, fem.md). Shared with the workspace
   tools and cached beside the meshes.
2. **Compliance** C(leg, sigma, u): P's static displacement under +-``COMPLIANCE_FORCE_MN``
   along each axis at ``COMPLIANCE_POSITIONS`` of leg 1 (central differences), at the 27 poses
   of ``COMPLIANCE_ANGLES_RAD``^3 (a 20 g mass or a 1 N push moves P 40 % more with the arms at
   (25, 10, 10) deg than at rest); the other legs by the tripod's three-fold symmetry, plus each
   leg's own correction measured at rest (their meshes differ by a few per cent). One FEM run per
   pose holds the angles and applies the 30 pushes one after the other, 0.2 s each. The
   perturbations' displacement follows its static value through a first-order lag whose time
   constant is fitted to the push and mass training runs (1.1 N pushes and 20 g masses).
3. **Dynamics** K, D: output-error least squares of the element-free plant's P against the full
   FEM's on the perturbation-free training runs of the reduced model
   (:func:`~softtripod.simulation.reduced_plant.training_runs`: the "kit" and "paper"
   excitations, the 16-pose steps and two multi-sines, 44 s), in the FEM's 10 ms steps.

The trained model is cached beside the meshes (``$SOFTTRIPOD_CACHE``), keyed by the tripod, the
training set and the format. Units: mm, kg, s, rad; forces mN.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time as _time

import numpy as np
from scipy.optimize import least_squares

from ..errors import DataFileError
from .disturbances import Push
from .fem_plant import FemPlantConfig, FemTripodPlant, shared_tripod
from .surrogate_kernels import STATE, SurrogateKernel, simulate
from .surrogate_plant import SURROGATE_FORMAT, SurrogateModel, discretise

__all__ = ["train_surrogate", "surrogate_model", "validate_surrogate", "fem_trajectories", "DYNAMICS_RUNS",
           "COMPLIANCE_POSITIONS", "COMPLIANCE_ANGLES_RAD", "COMPLIANCE_FORCE_MN", "SURROGATE_TRAINING_VERSION"]

#: Version of the training set (part of the cache key).
SURROGATE_TRAINING_VERSION = 3
#: Fractions along each leg where the compliance is measured.
COMPLIANCE_POSITIONS = (0.2, 0.4, 0.6, 0.8, 1.0)
#: Each arm's angles of the poses where the compliance is measured, rad (-20, 15, 50 deg).
COMPLIANCE_ANGLES_RAD = tuple(math.radians(a) for a in (-20.0, 15.0, 50.0))
#: Force of the compliance runs, mN (the paper's push is about 1 N).
COMPLIANCE_FORCE_MN = 500.0
#: Settling time of each push of a compliance run, s (P settles in about 30 ms).
_SETTLE_S = 0.2
#: Training runs the dynamics are fitted on (those without perturbations).
DYNAMICS_RUNS = ("excitation-kit", "excitation-paper", "steps", "multisine-1", "multisine-2")
_DT_S = 0.01
_FREQUENCY_BOUNDS_HZ = (5.0, 300.0)
_ZETA_BOUNDS = (0.7, 5.0)
_LEAD_BOUND_S = 0.02
_FORCE_LAG_BOUND_S = 0.1
#: Training runs the perturbations' lag is fitted on.
PERTURBATION_RUNS = ("push-leg1", "push-leg2", "push-leg3", "mass-leg1", "mass-leg2", "mass-leg3")


def _cache_path(config: FemPlantConfig, what: str):
    from ..fem.meshing import cache_dir
    from ..fem.reduction import tripod_key
    from .reduced_plant import _tripod_of
    key = hashlib.sha256(json.dumps({"tripod": tripod_key(_tripod_of(config)),
                                     "training": SURROGATE_TRAINING_VERSION,
                                     "format": SURROGATE_FORMAT, "dt": config.internal_dt_s,
                                     "what": what}, sort_keys=True).encode()).hexdigest()[:20]
    return cache_dir() / f"tripod-surrogate-{what}-{config.mesh}-{key}.npz"


def _atomic_savez(path, **arrays) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
    np.savez(tmp, **arrays)
    tmp.replace(path)


def fem_trajectories(config: FemPlantConfig, runs, use_cache: bool = True, tag: str = "dyn") -> dict:
    """P of the full FEM plant ``config`` on ``runs`` (open loop, 10 ms steps), cached under
    ``tag`` when ``use_cache``.

    Returns
    -------
    dict
        name -> {"t" (n,), "u" (n, 3) rad, "P" (n, 3) mm}, and "wall_s" -> seconds of FEM.
    """
    from .reduced_plant import run_inputs
    path = _cache_path(config, f"{tag}-" + "-".join(r.name for r in runs)[:60])
    if use_cache and path.exists():
        try:
            with np.load(path) as d:
                out = {r.name: {k: np.array(d[f"{r.name}:{k}"]) for k in ("t", "u", "P")}
                       for r in runs}
                out["wall_s"] = float(d["wall_s"])
                return out
        except (OSError, KeyError, ValueError):
            pass
    tripod = shared_tripod(config)
    out, arrays, tic = {}, {}, _time.perf_counter()
    for run in runs:
        rec = run_inputs(FemTripodPlant(config, run.disturbances, tripod=tripod), run, _DT_S)
        out[run.name] = {k: rec[k] for k in ("t", "u", "P")}
        arrays.update({f"{run.name}:{k}": rec[k] for k in ("t", "u", "P")})
    out["wall_s"] = _time.perf_counter() - tic
    if use_cache:
        _atomic_savez(path, wall_s=out["wall_s"], **arrays)
    return out


def _pushed_run(config: FemPlantConfig, tripod, u, legs) -> np.ndarray:
    """P's static displacement (mm) under each push of ``_push_sequence(legs)`` at the arm angles
    u (rad), from one FEM run holding u with the pushes one after the other, each settling for
    ``_SETTLE_S``: (len(legs), positions, 3 axes, 2 signs, 3)."""
    pushes, index = [], []
    t = _SETTLE_S
    for leg in legs:
        for p, position in enumerate(COMPLIANCE_POSITIONS):
            for axis in range(3):
                for j, sign in enumerate((1.0, -1.0)):
                    force = np.zeros(3)
                    force[axis] = sign * COMPLIANCE_FORCE_MN
                    pushes.append(Push(t, _SETTLE_S, tuple(force), leg + 1, position, 0.0))
                    index.append((legs.index(leg), p, axis, j))
                    t += _SETTLE_S
    plant = FemTripodPlant(config, tuple(pushes), tripod=tripod)
    P0 = plant.reset(u)
    steps = int(round(_SETTLE_S / _DT_S))
    out = np.empty((len(legs), len(COMPLIANCE_POSITIONS), 3, 2, 3))
    for _ in range(steps):           # settle at rest under u
        plant.step(u, _DT_S)
    for idx in index:
        for _ in range(steps):
            P = plant.step(u, _DT_S)
        out[idx] = P - P0
    return out


def _compliance(config: FemPlantConfig) -> tuple[np.ndarray, np.ndarray]:
    """Leg 1's compliance over the poses of ``COMPLIANCE_ANGLES_RAD``^3 (a, a, a, m, 3, 3) and
    each leg's correction at rest (3, m, 3, 3), mm/mN, by central differences."""
    from .surrogate_plant import leg_rotations

    tripod = shared_tripod(config)
    grid = COMPLIANCE_ANGLES_RAD
    a, m = len(grid), len(COMPLIANCE_POSITIONS)

    def central(d):
        # d[..., axis, sign, component] -> C[..., component, axis]
        return np.swapaxes((d[..., 0, :] - d[..., 1, :]) / (2.0 * COMPLIANCE_FORCE_MN), -1, -2)
    C = np.empty((a, a, a, m, 3, 3))
    for i in range(a):
        for j in range(a):
            for k in range(a):
                u = np.array([grid[i], grid[j], grid[k]])
                C[i, j, k] = central(_pushed_run(config, tripod, u, [0])[0])
    rest = central(_pushed_run(config, tripod, np.zeros(3), [0, 1, 2]))   # (3, m, 3, 3)
    # leg 1's table at rest, trilinear as the kernel evaluates it
    i0 = int(np.searchsorted(grid, 0.0)) - 1
    w = (0.0 - grid[i0]) / (grid[i0 + 1] - grid[i0])
    c1 = sum(C[i0 + b0, i0 + b1, i0 + b2] * ((w if b0 else 1 - w) * (w if b1 else 1 - w)
                                              * (w if b2 else 1 - w))
             for b0 in (0, 1) for b1 in (0, 1) for b2 in (0, 1))
    R = leg_rotations()
    correction = np.stack([rest[k] - np.einsum("ap,mpq,bq->mab", R[k], c1, R[k])
                           for k in range(3)])
    return C, correction


def _static_spline(smap):
    spline = smap._spline
    knots = np.ascontiguousarray(spline.t[0], dtype=float)
    if not all(np.array_equal(knots, t) for t in spline.t):
        raise DataFileError("the static map's spline has different knots per arm")
    return knots, np.ascontiguousarray(spline.c, dtype=float)


def _open_loop(model: SurrogateModel, stiffness, damping, lead, u: np.ndarray) -> np.ndarray:
    """P (n, 3) of the element-free plant from rest at u[0] through u[1:], 10 ms steps."""
    phi, g0, g1 = discretise(stiffness, damping, _DT_S)
    empty = np.zeros((0, 7)), np.zeros(0, np.int64), np.zeros((0, 6)), np.zeros(0, np.int64)
    from .surrogate_plant import _ROTATIONS
    k = SurrogateKernel(model.knots, model.coef, phi, g0, g1, np.ascontiguousarray(lead),
                        np.array([0.0, 1.0, 1.0]), model.compliance, model.compliance_angles, model.correction, _ROTATIONS,
                        model.positions, empty[0], empty[1], empty[2], empty[3],
                        np.empty((6, 6)), np.empty((5, 4)))
    st = np.zeros(1, STATE)
    P0 = model.P_static(u[0])
    st["x"][0, :3] = P0
    st["s"] = P0
    st["ps"] = P0
    st["u"] = u[0]
    out = np.empty((u.shape[0], 3))
    out[0] = P0
    simulate(k, st, np.ascontiguousarray(u[1:]), _DT_S, out[1:])
    return out


def _fit_dynamics(model: SurrogateModel, data: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """K, D diagonals and the lead (horizontal, vertical, horizontal) by output error over ``data``."""
    def unpack(z):
        kh, kv, zh, zv = np.exp(z[:4])
        k = np.array([kh, kv, kh])
        zeta = np.array([zh, zv, zh])
        return k, 2.0 * zeta * np.sqrt(k), np.array([z[4], z[5], z[4]])

    def residual(z):
        k, d, lead = unpack(z)
        return np.concatenate([(_open_loop(model, k, d, lead, r["u"]) - r["P"]).ravel()
                               for r in data.values()])

    w0 = 2.0 * math.pi * 45.0
    z0 = np.concatenate([np.log([w0 ** 2, w0 ** 2, 1.5, 1.5]), [0.0, 0.0]])
    # 5-300 Hz and damping ratios 0.02-5: at the upper bound P follows its target within a
    # fraction of a 10 ms step, i.e. quasi-statically
    w_lo, w_hi = (2.0 * math.pi * f for f in _FREQUENCY_BOUNDS_HZ)
    lower = np.concatenate([np.log([w_lo ** 2, w_lo ** 2, _ZETA_BOUNDS[0], _ZETA_BOUNDS[0]]),
                            [-_LEAD_BOUND_S, -_LEAD_BOUND_S]])
    upper = np.concatenate([np.log([w_hi ** 2, w_hi ** 2, _ZETA_BOUNDS[1], _ZETA_BOUNDS[1]]),
                            [_LEAD_BOUND_S, _LEAD_BOUND_S]])
    fit = least_squares(residual, z0, bounds=(lower, upper), diff_step=1e-4, max_nfev=200)
    k, d, lead = unpack(fit.x)
    return k, d, lead, {"cost": float(fit.cost), "nfev": int(fit.nfev),
                  "rms_mm": float(np.sqrt(np.mean(fit.fun ** 2)))}


def _fit_force_lag(model: SurrogateModel, config: FemPlantConfig, runs, data: dict
                   ) -> tuple[float, float]:
    """The perturbations' lag (s) minimising the RMS error of P on the push and mass runs."""
    from scipy.optimize import minimize_scalar

    from .reduced_plant import run_inputs
    from .surrogate_plant import SurrogatePlant, SurrogatePlantConfig

    cfg = SurrogatePlantConfig(mesh=config.mesh, young_kPa=config.young_kPa, damping=config.damping)

    def rms(tau):
        m = dataclasses.replace(model, force_lag_s=float(tau))
        err = [run_inputs(SurrogatePlant(cfg, r.disturbances, model=m), r, _DT_S)["P"]
               - data[r.name]["P"] for r in runs]
        return float(np.sqrt(np.mean(np.concatenate(err) ** 2)))
    fit = minimize_scalar(rms, bounds=(0.0, _FORCE_LAG_BOUND_S), method="bounded",
                          options={"xatol": 2e-4})
    return float(fit.x), float(fit.fun)


def train_surrogate(config: FemPlantConfig | None = None, progress=None, use_cache: bool = True
                    ) -> tuple[SurrogateModel, dict]:
    """Train the element-free model of ``config``'s tripod (module docstring).

    Parameters
    ----------
    config : FemPlantConfig, optional
        The full plant (default: coarse mesh, default material).
    progress : callable(str), optional
        Called with the name of each phase as it starts.
    use_cache : bool
        Use the on-disk caches of the static map and the FEM runs.

    Returns
    -------
    (SurrogateModel, dict)
        The model and the training record (seconds per phase, the fit's residual).
    """
    from ..fem.workspace import cached_static_map
    from .reduced_plant import training_runs

    config = FemPlantConfig() if config is None else config
    say = progress or (lambda name: None)
    record = {}
    tic = _time.perf_counter()
    say("static map")
    tripod = shared_tripod(config)
    smap = cached_static_map(tripod, use_cache=use_cache)
    knots, coef = _static_spline(smap)
    record["static_map_s"] = _time.perf_counter() - tic
    tic = _time.perf_counter()
    say("compliance")
    C, correction = _compliance(config)
    record["compliance_s"] = _time.perf_counter() - tic
    model = SurrogateModel(knots, coef, smap.range_rad, np.ones(3), np.ones(3), np.zeros(3), 0.0, C,
                           np.asarray(COMPLIANCE_ANGLES_RAD), correction,
                           np.asarray(COMPLIANCE_POSITIONS, float), COMPLIANCE_FORCE_MN,
                           config.young_kPa, config.damping, config.mesh)
    tic = _time.perf_counter()
    say("FEM runs")
    runs = [r for r in training_runs(tripod.geometry) if r.name in DYNAMICS_RUNS]
    data = fem_trajectories(config, runs, use_cache)
    record["fem_runs_s"] = data.pop("wall_s")
    say("dynamics fit")
    tic = _time.perf_counter()
    k, d, lead, fit = _fit_dynamics(model, data)
    record["fit_s"] = _time.perf_counter() - tic
    record["fit"] = fit
    model = dataclasses.replace(model, stiffness=k, damping=d, lead_s=lead)
    say("perturbation lag fit")
    tic = _time.perf_counter()
    pert_runs = [r for r in training_runs(tripod.geometry) if r.name in PERTURBATION_RUNS]
    pert = fem_trajectories(config, pert_runs, use_cache, tag="pert")
    record["fem_runs_s"] += pert.pop("wall_s")
    tau, rms = _fit_force_lag(model, config, pert_runs, pert)
    record["force_lag_fit_s"] = _time.perf_counter() - tic
    record["force_lag"] = {"tau_s": tau, "rms_mm": rms}
    return dataclasses.replace(model, force_lag_s=tau), record


def surrogate_model(mesh: str = "coarse", use_cache: bool = True) -> SurrogateModel:
    """The element-free model of the default tripod on ``mesh``: trained on first use, then
    cached beside the meshes (``use_cache`` False: trained now, nothing read or written)."""
    config = FemPlantConfig(mesh=mesh)
    path = _cache_path(config, "model")
    if use_cache and path.exists():
        try:
            return SurrogateModel.load(path)
        except Exception:   # noqa: BLE001 - a corrupt cache entry is trained again
            pass
    model, _ = train_surrogate(config, use_cache=use_cache)
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
        model.save(tmp)
        tmp.replace(path)
    return model


def validate_surrogate(model: SurrogateModel, config: FemPlantConfig | None = None,
                       use_cache: bool = True) -> dict:
    """Errors of the element-free plant against the full FEM on the reduced model's held-out
    inputs (:func:`~softtripod.simulation.reduced_plant.holdout_runs`, never trained on), open
    loop in 10 ms steps: name -> :func:`~softtripod.experiments.reduction_report.error_figures`
    (RMS and max of |P - P_FEM|, mm and % of the FEM run's motion range), plus "wall_s" -> the
    element-free plant's seconds per run. ``config``: the full plant (default: the model's mesh,
    default material); ``use_cache``: read and write the FEM runs' cache."""
    from ..experiments.reduction_report import error_figures
    from .reduced_plant import holdout_runs, run_inputs
    from .surrogate_plant import SurrogatePlant, SurrogatePlantConfig

    config = FemPlantConfig(mesh=model.mesh) if config is None else config
    runs = holdout_runs()
    fem = fem_trajectories(config, runs, use_cache, tag="holdout")
    out = {}
    for run in runs:
        plant = SurrogatePlant(SurrogatePlantConfig(mesh=config.mesh, young_kPa=config.young_kPa,
                                                    damping=config.damping), run.disturbances,
                               model=model)
        rec = run_inputs(plant, run, _DT_S)
        figures = error_figures(fem[run.name]["P"], rec["P"])
        figures["wall_s"] = rec["wall_s"]
        out[run.name] = figures
    return out
