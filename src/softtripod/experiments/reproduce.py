"""``softtripod reproduce``: every experiment of the paper's Section VII on the simulated robot.

The pipeline is data-driven (:mod:`softtripod.experiments.manifest`):

1. identification (Section VII-B-1): the manifest's excitation is played open loop through the
   servo model, the plant and the motion capture of the identification scenario; the log is
   differentiated (HOMD) and [A_v, A_p, B] fitted by least squares (:func:`identify`). The model is
   compared with the paper's printed one and with the FEM-condensed one (Section III-B), and it is
   the nominal model of every controller in the experiments, as in the paper;
2. every controller variant is tuned on the step of Fig. 4 with its own noise seeds, the same
   optimiser, budget and cost for all (:mod:`softtripod.experiments.tuning`; ``--quick`` loads the
   shipped ``tuned.toml`` instead);
3. each experiment's scenario runs once per tuned variant and evaluation seed (fresh seeds: no
   variant is scored on a run it was tuned on; the variant's table replaces the scenario's
   [controller]; ``--quick`` merges the [quick] overrides: coarse mesh, shorter runs, fewer
   variants, fewer seeds), on the study engine
   (:class:`~softtripod.experiments.engine.Engine`: a local Dask cluster, or an existing one given
   by its scheduler's address);
4. metrics (true P against the reference) go to ``metrics.json`` (means over the seeds) and
   ``metrics_seeds.json`` (every seed, 95 % intervals), each run's log to
   ``runs/<experiment>/<controller>.csv`` (first seed; ``<controller>.seed<k>.csv`` the others);
   :mod:`softtripod.experiments.paper_report` draws the
   figures and writes the report.

A run that fails (a diverged simulation, gains rejected by the controller, any exception in a worker)
is recorded with its error type and message and null metrics; it does not stop the reproduction.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import json
import shutil
import time
from pathlib import Path

import numpy as np

from .._io import atomic_path, atomic_write
from ..config import from_dict, load_toml
from ..errors import ConfigError, ParameterError, SofttripodError
from ..simulation import metrics as _metrics
from .engine import engine_for
from .manifest import DEFAULT_MANIFEST, EXPERIMENTS, METRICS, Manifest, load_manifest
from .seed_stats import summarise_seeds

__all__ = ["RunSpec", "RunOutcome", "IdentificationOutcome", "Reproduction", "scenario_table",
           "experiment_metrics", "execute_run", "run_identification", "reproduce",
           "REPRODUCE_OUTPUTS"]


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One closed-loop run of the reproduction (picklable, for worker processes).

    Parameters
    ----------
    experiment, controller : str
        Names in ``metrics.json``.
    data : dict
        The complete scenario table (as parsed from TOML, with the overrides applied).
    base_dir : str
        Directory that relative paths in ``data`` start from.
    log_path : str or None
        Where to write the run's CSV log.
    seed : int or None
        The evaluation noise seed (set in ``data``).
    """

    experiment: str
    controller: str
    data: dict
    base_dir: str
    log_path: str | None = None
    seed: int | None = None


@dataclasses.dataclass
class RunOutcome:
    """What one run produced.

    Parameters
    ----------
    experiment, controller : str
        Names in ``metrics.json``.
    metrics : dict
        :data:`~softtripod.experiments.manifest.METRICS` -> value (None where not applicable).
    t : ndarray, shape (N,)
        Time, s.
    error : ndarray, shape (N, 3)
        True P minus the reference, mm.
    events : list of (float, str)
        Disturbance times for the figures, s.
    wall_s : float
        Wall-clock time of the run, s.
    failure : str or None
        The error message if the run failed (then the arrays are empty and metrics null).
    seed : int or None
        The evaluation noise seed.
    """

    experiment: str
    controller: str
    metrics: dict
    t: np.ndarray
    error: np.ndarray
    events: list
    wall_s: float
    failure: str | None = None
    seed: int | None = None


@dataclasses.dataclass
class IdentificationOutcome:
    """The identification stage.

    Parameters
    ----------
    result : IdentificationResult
        The fit and its report.
    comparison : dict
        :func:`~softtripod.identification.compare_models` of identified, paper and FEM-condensed.
    model_path, log_path : Path
        The written model TOML and excitation log.
    excitation : ExcitationSignal
        The input that was played.
    operating_point_rad : ndarray, shape (3,)
        Angles at which the FEM model was condensed (the excitation's centre), rad.
    alternatives : dict
        Excitation name -> IdentificationResult of the manifest's ``compare_excitations``
        (identified the same way, for the report; their models are not used).
    """

    result: object
    comparison: dict
    model_path: Path
    log_path: Path
    excitation: object
    operating_point_rad: np.ndarray
    alternatives: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class Reproduction:
    """Everything a reproduction produced (what the report is written from).

    Parameters
    ----------
    out_dir : Path
        The output directory.
    quick : bool
        Whether it was the reduced run.
    manifest : Manifest
        The plan, its controller tables replaced by the tuned ones.
    identification : IdentificationOutcome
        The identification stage.
    tuning : Tuning or None
        The tuning of every variant (None when the mode's tuned file was used, or it failed).
    outcomes : dict
        ``outcomes[experiment][controller] = RunOutcome`` of the first evaluation seed.
    metrics : dict
        ``metrics[experiment][controller][metric]``: the mean over the evaluation seeds (None
        unless every seed has a value), the content of metrics.json.
    controller_model_path : Path
        The nominal model given to the controllers.
    wall_s : float
        Total wall-clock time, s.
    tuning_failure : str or None
        Why the tuning failed, if it did (the variants then run with their starting tables).
    reach : dict or None
        :func:`reference_reach` of the experiments (None when their plant is not the FEM tripod).
    intervals : dict
        ``intervals[experiment][controller][metric]`` = :func:`summarise_seeds`'s mean, 95 %
        half-width and count over the seeds.
    seeds : list of int
        The evaluation seeds.
    runs : dict
        ``runs[experiment][controller]``: the per-seed metric dicts (in the order of ``seeds``),
        what the claims are decided from (:func:`~softtripod.experiments.claims.evaluate_claims`).
    margins : dict
        Variant -> :func:`~softtripod.experiments.margins.run_margin`'s result: the sampled-data
        margin check of every variant that ran (empty when the check was not run or failed).
    rejection : dict
        Disturbance experiment -> :func:`~softtripod.experiments.rejection.rejection_sweep`'s rows
        (the magnitude sweep, open- against closed-loop peaks), or ``{"error": ...}``.
    """

    out_dir: Path
    quick: bool
    manifest: Manifest
    identification: IdentificationOutcome
    tuning: object
    outcomes: dict
    metrics: dict
    controller_model_path: Path
    wall_s: float
    tuning_failure: str | None = None
    reach: dict | None = None
    intervals: dict = dataclasses.field(default_factory=dict)
    seeds: list = dataclasses.field(default_factory=list)
    runs: dict = dataclasses.field(default_factory=dict)
    margins: dict = dataclasses.field(default_factory=dict)
    rejection: dict = dataclasses.field(default_factory=dict)


def _merge(base: dict, override: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def scenario_table(manifest: Manifest, experiment: str, controller: str | None, model_path,
                   quick: bool) -> dict:
    """The scenario table of one run: the experiment's file with the mode's and the variant's overrides.

    Parameters
    ----------
    manifest : Manifest
        The plan.
    experiment : str
        A name of :data:`~softtripod.experiments.manifest.EXPERIMENTS`.
    controller : str or None
        The variant whose table replaces [controller] (None keeps the scenario's).
    model_path : str or Path or None
        The controllers' nominal model (absolute path or "paper"); None keeps the scenario's.
    quick : bool
        Apply the [quick] overrides (else [full]).
    """
    spec = manifest.experiments[experiment]
    data = load_toml(manifest.path(spec.scenario))
    mode = manifest.mode(quick)
    data["plant"] = _merge(data.get("plant", {}), mode.plant)
    if experiment in mode.durations_s:
        data.setdefault("run", {})["duration_s"] = mode.durations_s[experiment]
    if controller is not None:
        data["controller"] = copy.deepcopy(manifest.controllers[controller])
        data.pop("differentiator", None)
    if model_path is not None:
        data["model"] = {"source": str(model_path)}
    data["name"] = f"{experiment}/{controller}" if controller else experiment
    return data


def experiment_metrics(result) -> dict:
    """The metrics of ``metrics.json`` for one run (true P against the reference; None = n/a).

    Parameters
    ----------
    result : RunResult
        A run of :func:`~softtripod.experiments.scenario.run_scenario` (its ``meta`` carries the
        scenario's metric settings and disturbance times).

    Notes
    -----
    For a permanent mass the recovery time is counted from the moment the mass is added (there is
    no release); for a push, from the release. Settling time, overshoot and the ITAE (from the last
    step, mm s^2, the tuning's measure) apply to step references only, as in
    :meth:`~softtripod.simulation.record.RunResult.metrics`. Settling and recovery must dwell in
    the band for :attr:`~softtripod.experiments.protocol.Protocol.dwell_s` (else None: censored).
    ``saturated_fraction`` counts the control frames at a range limit, ``limited_fraction``
    those at a range or at the rate limit; ``chatter_deg`` is the command's RMS above
    :attr:`~softtripod.experiments.protocol.Protocol.chatter_cutoff_hz` from the step (or the
    start) on, degrees (largest axis); ``limit_cycle`` is 1.0 when the last 0.5 s of the record
    hold a sustained limit cycle (:func:`~softtripod.simulation.metrics.limit_cycle`), else 0.0.
    """
    from .protocol import PROTOCOL
    from .scenario import scenario_metrics
    from .tuning import command_metrics, itae

    base = scenario_metrics(result)
    out = {key: base.get(key) for key in METRICS}
    meta = result.meta
    band = meta.get("band_mm", 0.5)
    steps = meta.get("step_times")
    if steps is not None:      # a set-point reference (a hold has no step: counted from 0)
        start = float(steps[-1]) if steps else 0.0
        if steps:
            out["itae_mm_s2"] = _metrics.to_json_value(itae(result.t, result.error, start))
        out["settling_time_s"] = _metrics.to_json_value(_metrics.settling_time(
            result.t, result.error, band, start_s=start, min_dwell_s=PROTOCOL.dwell_s))
    recover_from = (meta.get("release_times") or [None])[-1]
    if recover_from is None:
        recover_from = meta.get("disturbance_start_s")
    if recover_from is not None:
        out["recovery_time_s"] = _metrics.to_json_value(_metrics.recovery_time(
            result.t, result.error, float(recover_from), band, min_dwell_s=PROTOCOL.dwell_s))
    terms = command_metrics(result, float(steps[-1]) if steps else 0.0)  # steps: None or a list
    out.update({k: v for k, v in terms.items() if k in METRICS})
    return out


def _events(data: dict) -> list:
    events = []
    for table in data.get("disturbance", []):
        if table.get("type") == "push":
            start = float(table["start_s"])
            events += [(start, "push"), (start + float(table["duration_s"]), "release")]
        elif table.get("type") == "mass":
            events.append((float(table.get("start_s", 0.0)), "mass added"))
    return events


def execute_run(spec: RunSpec) -> RunOutcome:
    """Run one scenario and return its metrics and error signal (never raises on a failed run).

    Parameters
    ----------
    spec : RunSpec
        The run.
    """
    from .scenario import Scenario, run_scenario

    tic = time.perf_counter()
    empty = {key: None for key in METRICS}
    try:
        scenario = Scenario.from_dict(spec.data, base_dir=spec.base_dir)
        result = run_scenario(scenario)
    except Exception as exc:  # noqa: BLE001 - one broken run must not lose the others' results
        return RunOutcome(spec.experiment, spec.controller, empty, np.zeros(0), np.zeros((0, 3)),
                          _events(spec.data), time.perf_counter() - tic,
                          failure=f"{type(exc).__name__}: {exc}", seed=spec.seed)
    if spec.log_path is not None:
        Path(spec.log_path).parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(spec.log_path) as tmp:
            result.to_csv(tmp)
    return RunOutcome(spec.experiment, spec.controller, experiment_metrics(result), result.t.copy(),
                      result.error.copy(), _events(spec.data), time.perf_counter() - tic, seed=spec.seed)


def run_identification(manifest: Manifest, out_dir: Path, quick: bool) -> IdentificationOutcome:
    """Play the excitation on the identification scenario's plant, fit the model, compare it.

    Parameters
    ----------
    manifest : Manifest
        The plan ([identification] and the mode's overrides).
    out_dir : Path
        Where ``excitation.csv``, ``model_identified.toml`` and ``model_fem_condensed.toml`` go.
    quick : bool
        Use the [quick] overrides.
    """
    from ..identification import (ExcitationPlayer, compare_models, estimate_derivatives, identify,
                                  named_excitation, read_log)
    from ..model import NominalModel
    from ..simulation.references import ConstantReference
    from ..simulation.runner import run_closed_loop
    from .scenario import Scenario

    spec = manifest.identification
    mode = manifest.mode(quick)
    data = load_toml(manifest.path(spec.scenario))
    data["plant"] = _merge(data.get("plant", {}), mode.plant)
    data["name"] = "identification"
    scenario = Scenario.from_dict(data, base_dir=manifest.path(spec.scenario).parent)

    def excite(name: str, log_path: Path):
        signal = named_excitation(name, mode.excitation_duration_s)
        u0 = signal.evaluate(0.0)
        lo, hi = scenario.servo.range_rad
        if (np.any(np.deg2rad(signal.range_deg[0]) < lo)
                or np.any(np.deg2rad(signal.range_deg[1]) > hi)):
            raise ConfigError(f"identification: the excitation {signal.name!r} spans "
                              f"{signal.range_deg} degrees, outside the servo range")
        plant = scenario.build_plant()
        P0 = plant.reset(u0)
        record = run_closed_loop(plant, ExcitationPlayer(signal), ConstantReference(P0),
                                 signal.duration_s, servo=scenario.servo,
                                 mocap=scenario.sensor_config(), dt_s=scenario.run.dt_s, u0=u0,
                                 u_feedback="replica")
        with atomic_path(log_path) as tmp:
            record.to_csv(tmp)
        log = read_log(log_path)
        result = identify(log.t, log.P, log.u, method=spec.method, skip_s=spec.skip_s,
                          holdout_fraction=spec.holdout_fraction)
        return signal, log, result

    log_path = out_dir / "excitation.csv"
    signal, log, result = excite(spec.excitation, log_path)
    alternatives = {name: excite(name, out_dir / f"excitation_{name}.csv")[2]
                    for name in spec.compare_excitations if name != spec.excitation}
    model_path = out_dir / "model_identified.toml"
    result.save(model_path)
    models = {"identified": result.model, "paper": NominalModel.paper()}
    centre = np.deg2rad(np.asarray(signal.centre_deg, dtype=float) + signal.scale_deg
                        * np.asarray(signal.offsets, dtype=float))
    if scenario.plant.get("kind") == "fem":
        from ..fem.condensation import condense

        try:
            condensed = condense(scenario.build_plant(), centre)
        except (SofttripodError, ValueError, np.linalg.LinAlgError):
            condensed = None
        if condensed is not None:
            models["fem-condensed"] = condensed
            condensed.save(out_dir / "model_fem_condensed.toml")
    D = estimate_derivatives(log.t, log.P, spec.method)
    keep = log.t >= log.t[0] + spec.skip_s
    comparison = compare_models(models, "identified", D[keep], log.u[keep])
    return IdentificationOutcome(result, comparison, model_path, log_path, signal, centre,
                                 alternatives)


def _controller_model(manifest: Manifest, ident: IdentificationOutcome, out_dir: Path):
    choice = manifest.identification.controller_model
    if choice == "identified":
        return ident.model_path
    if choice == "paper":
        return "paper"
    path = out_dir / "model_fem_condensed.toml"
    if not path.exists():
        raise ConfigError("identification.controller_model = \"fem-condensed\" needs a FEM plant")
    return path


def _tune_job(manifest: Manifest, names, model_path: str, quick: bool, out_dir: str, map_fn=map):
    """Tune every controller variant on the tuning experiment (or load the mode's tuned file).

    Every variant of the plan gets the same budget and cost on the same case
    (:func:`~softtripod.experiments.tuning.tune_controllers`), its runs evaluated through
    ``map_fn(fn, items)`` (the semantics of ``list(map(fn, items))``). Writes ``tuned.toml`` (the
    tuned tables, :mod:`softtripod.tuned`) and ``tuning.json`` (every trial) into ``out_dir``.

    Returns
    -------
    (dict, Tuning or None)
        Variant -> tuned ``[controller]`` table, and the tuning (None when the mode's ``tuned``
        file was loaded instead).
    """
    from ..tuned import load_tuned, save_tuned
    from .tuning import CostWeights, tune_repeated

    spec = manifest.tuning
    mode = manifest.mode(quick)
    if mode.tuned is not None:
        tables = load_tuned(manifest.path(mode.tuned))
        missing = [n for n in names if n not in tables]
        if missing:
            raise ConfigError(f"{manifest.path(mode.tuned)} has no [controllers.{missing[0]}]")
        save_tuned(load_toml(manifest.path(mode.tuned)), Path(out_dir) / "tuned.toml")
        return {n: tables[n] for n in names}, None
    cases = [spec.experiment, *spec.cases]
    scenarios = [scenario_table(manifest, c, None, model_path, quick) for c in cases]
    dirs = [manifest.path(manifest.experiments[c].scenario).parent for c in cases]
    sampler_seeds = spec.sampler_seeds or [spec.sampler_seed]
    repeated = tune_repeated(scenarios, dirs, {n: manifest.controllers[n] for n in names},
                             mode.budget or spec.budget, spec.seeds, sampler_seeds,
                             spec.batch_size, CostWeights(**spec.weights), map_fn=map_fn)
    tuning = repeated.best()
    save_tuned(tuning.to_toml_dict(), Path(out_dir) / "tuned.toml")
    spread = repeated.spread()
    with atomic_write(Path(out_dir) / "tuning.json") as fh:
        json.dump({name: {"params": t.params, "cost_mm_s2": t.cost, "initial_cost_mm_s2": t.initial_cost,
                          "sampler_seed": next(s for s, r in repeated.runs.items()
                                               if r.controllers[name] is t),
                          "best_so_far_mm_s2": spread[name]["curves"],
                          "best_per_sampler_seed_mm_s2": spread[name]["best_mm_s2"],
                          "sampler_seeds": sampler_seeds, "cases": cases,
                          "history": t.history} for name, t in tuning.controllers.items()},
                  fh, indent=2)
    return tuning.tables(), tuning


def _margin_job(manifest: Manifest, names, model_path: str, quick: bool, map_fn=map) -> dict:
    """The sampled-data margin check (:mod:`softtripod.experiments.margins`) of every variant
    that runs, on the tuning case; a failure of the check itself is recorded, not raised."""
    from .margins import check_margins

    spec = manifest.tuning
    scenario = scenario_table(manifest, spec.experiment, None, model_path, quick)
    base_dir = manifest.path(manifest.experiments[spec.experiment].scenario).parent
    try:
        return check_margins(scenario, base_dir, {n: manifest.controllers[n] for n in names},
                             map_fn=map_fn)
    except (SofttripodError, ValueError) as exc:
        return {"error": f"{type(exc).__name__}: {exc}"}


#: The controllers of the disturbance sweep (those of them that run on the experiment).
REJECTION_CONTROLLERS = ("proposed", "pid", "adrc")


def _rejection_job(manifest: Manifest, experiments, model_path: str, quick: bool, map_fn=map) -> dict:
    """The magnitude sweep (:mod:`softtripod.experiments.rejection`) of the push and the mass."""
    from .rejection import rejection_sweep

    out = {}
    for exp in ("push", "mass"):
        if exp not in experiments:
            continue
        names = [c for c in REJECTION_CONTROLLERS if c in manifest.controllers_for(exp, quick)]
        scenario = scenario_table(manifest, exp, None, model_path, quick)
        base_dir = manifest.path(manifest.experiments[exp].scenario).parent
        try:
            out[exp] = rejection_sweep(scenario, base_dir, {n: manifest.controllers[n] for n in names},
                                       map_fn=map_fn)
        except (SofttripodError, ValueError, StopIteration) as exc:
            out[exp] = {"error": f"{type(exc).__name__}: {exc}"}
    return out


def _set_dotted(data: dict, key: str, value, experiment: str) -> None:
    """Set ``data[a][b][0][c] = value`` for the key "a.b.0.c" (list items by index)."""
    *parents, last = key.split(".")
    missing = ConfigError(f"experiments.{experiment}.vary: the scenario has no '{key}'")
    node = data
    try:
        for part in parents:
            node = node[int(part)] if isinstance(node, list) else node[part]
        if isinstance(node, list):
            node[int(last)] = value
            return
        present = last in node
    except (KeyError, IndexError, ValueError, TypeError) as exc:
        raise missing from exc
    if not present:
        raise missing
    node[last] = value


def _dedupe_key(spec: RunSpec) -> str:
    data = {k: v for k, v in spec.data.items() if k != "name"}
    return json.dumps(data, sort_keys=True, default=str)


def check_resources(manifest: Manifest, experiments, quick: bool, hint: str = "") -> None:
    """Refuse a plan whose identification run or any experiment exceeds the run limits.

    Estimated from the scenario files alone (:func:`~softtripod.experiments.scenario.estimate_scenario`),
    before anything runs; the controller variants share their experiment's timing.

    Parameters
    ----------
    manifest : Manifest
        The plan.
    experiments : sequence of str
        The experiments to run.
    quick : bool
        Apply the [quick] overrides.
    hint : str
        Appended to the message.

    Raises
    ------
    ResourceLimitError
        Naming the scenario file, what its run would need and the limits.
    """
    from ..identification import named_excitation
    from .scenario import Scenario, estimate_scenario

    def check(path, data, duration_s=None):
        try:
            estimate_scenario(from_dict(Scenario, data), duration_s).check(hint=hint)
        except SofttripodError as exc:
            raise type(exc)(f"{path}: {exc}") from exc

    spec = manifest.identification
    data = load_toml(manifest.path(spec.scenario))
    data["plant"] = _merge(data.get("plant", {}), manifest.mode(quick).plant)
    signal = named_excitation(spec.excitation, manifest.mode(quick).excitation_duration_s)
    check(manifest.path(spec.scenario), data, signal.duration_s)
    for exp in experiments:
        check(manifest.path(manifest.experiments[exp].scenario),
              scenario_table(manifest, exp, None, None, quick))


def _with_plant_kind(manifest: Manifest, kind: str) -> Manifest:
    """The manifest with ``kind`` merged into both modes' [plant] overrides."""
    if kind not in ("fem", "reduced"):
        raise ConfigError(f"The plant kind must be 'fem' or 'reduced'; got {kind!r}")
    modes = {name: dataclasses.replace(getattr(manifest, name),
                                       plant={**getattr(manifest, name).plant, "kind": kind})
             for name in ("full", "quick")}
    out = dataclasses.replace(manifest, **modes)
    out.base_dir = manifest.base_dir
    return out


def reference_reach(manifest: Manifest, experiments, quick: bool) -> dict | None:
    """The experiments' references against the FEM tripod's static workspace, within their servo range.

    For each experiment: its reference's final set-point (steps, holds) or its samples every 0.1 s
    after the metrics' transient (tracking), each checked by
    :func:`softtripod.fem.workspace.check_targets` on the plant's cached static map
    (:func:`~softtripod.fem.workspace.cached_static_map`). Returns ``{experiment: {"targets": n,
    "reachable": m, "farthest_out_mm": d}}``, or None when the experiments' plant is not the FEM
    tripod (the map is the FEM's).
    """
    from ..fem.workspace import cached_static_map, check_targets
    from .scenario import Scenario

    mode = manifest.mode(quick)
    first = manifest.experiments[experiments[0]].scenario
    data = load_toml(manifest.path(first))
    data["plant"] = _merge(data.get("plant", {}), mode.plant)
    if data["plant"].get("kind") != "fem":
        return None
    smap = cached_static_map(Scenario.from_dict(data, base_dir=manifest.path(first).parent)
                             .build_plant().tripod)
    out = {}
    for exp in experiments:
        path = manifest.path(manifest.experiments[exp].scenario)
        sc = Scenario.from_dict(load_toml(path), base_dir=path.parent)
        ref = sc.reference.build(smap.P0)
        duration = float(mode.durations_s.get(exp, sc.run.duration_s))
        if sc.reference.kind == "paper":
            t = np.arange(float(sc.metrics.transient_s), duration, 0.1)
        else:
            t = np.array([duration])
        targets = ref.evaluate_many(t)[:, 0]
        if manifest.experiments[exp].targets_mm:
            targets = smap.P0 + np.asarray(manifest.experiments[exp].targets_mm, dtype=float)
        checks = check_targets(smap, targets, tuple(sc.servo.range_rad))
        distances = np.array([c.distance_mm for c in checks])
        out[exp] = {"targets": len(checks), "reachable": sum(c.reachable for c in checks),
                    "farthest_out_mm": float(distances.max()),
                    "rms_out_mm": float(np.sqrt(np.mean(distances ** 2)))}
    return out


#: What a reproduction writes at the top of its folder (the outputs of an earlier one that the
#: folder may hold: see :mod:`softtripod.experiments.staging`).
REPRODUCE_OUTPUTS = ("report.md", "report.html", "figures", "runs", "metrics.json",
                     "metrics_seeds.json", "excitation*.csv", "model_identified.toml",
                     "model_fem_condensed.toml", "tuned.toml", "tuning.json")


def reproduce(out_dir, quick: bool = False, manifest_path=DEFAULT_MANIFEST, jobs: int = 2,
              show_progress: bool = True, experiments=None, force: bool = False,
              plant_kind: str | None = None, scheduler: str | None = None) -> Reproduction:
    """Run the whole reproduction and write ``metrics.json``, the logs, the figures and the report.

    The outputs are written aside and moved into ``out_dir`` together at the end
    (:func:`~softtripod.experiments.staging.staged_output`): an interrupted or failed run
    leaves ``out_dir`` as it was, and a finished one replaces every output of an earlier run
    (with ``experiments``, the other experiments' logs and figures are removed, as the report
    no longer lists them). The scheduler (if any) is checked before any local work.

    Parameters
    ----------
    out_dir : str or Path
        Output directory (created).
    quick : bool
        The reduced run ([quick] overrides: coarse mesh, shorter runs, fewer variants).
    manifest_path : str or Path
        The manifest (default: the shipped ``paper/reproduce.toml``, :mod:`softtripod.scenarios`).
    jobs : int
        Worker processes of the local Dask cluster (1 = everything in this process).
    show_progress : bool
        Show a tqdm progress bar (on stderr).
    experiments : sequence of str, optional
        Run only these experiments (default: all seven).
    force : bool
        Run even when a run's estimate exceeds the limits (:func:`check_resources`).
    plant_kind : {"fem", "reduced"}, optional
        Replace the [plant] kind of every scenario (identification included).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``): the runs go to its workers
        (``jobs`` is then ignored). The workers write the run logs, so ``out_dir`` must be on a
        file system they share.

    Returns
    -------
    Reproduction
    """
    from .engine import check_scheduler_address, probe_scheduler
    from .staging import staged_output

    if scheduler is not None:
        check_scheduler_address(scheduler)
        probe_scheduler(scheduler)
    final = Path(out_dir).resolve()
    with staged_output(final, REPRODUCE_OUTPUTS) as stage:
        rep = _reproduce(stage, quick, manifest_path, jobs, show_progress, experiments, force,
                         plant_kind, scheduler)
    return _relocated(rep, stage, final)


def _relocated(rep: Reproduction, stage: Path, final: Path) -> Reproduction:
    """``rep`` with the paths into the staging folder pointing into the output folder."""
    def moved(path):
        try:
            return final / Path(path).relative_to(stage)
        except (TypeError, ValueError):
            return path
    ident = dataclasses.replace(rep.identification, model_path=moved(rep.identification.model_path),
                                log_path=moved(rep.identification.log_path))
    return dataclasses.replace(rep, out_dir=final, identification=ident,
                               controller_model_path=moved(rep.controller_model_path))


def _reproduce(out_dir, quick: bool = False, manifest_path=DEFAULT_MANIFEST, jobs: int = 2,
               show_progress: bool = True, experiments=None, force: bool = False,
               plant_kind: str | None = None, scheduler: str | None = None) -> Reproduction:
    """:func:`reproduce` writing into ``out_dir`` directly (the staging folder)."""
    from .._progress import progress_bar
    from .paper_report import write_paper_report

    tic = time.perf_counter()
    if not isinstance(jobs, int) or jobs < 1:
        raise ParameterError(f"The 'jobs' parameter of reproduce must be an integer >= 1; got {jobs!r}")
    chosen = list(EXPERIMENTS if experiments is None else experiments)
    bad = [e for e in chosen if e not in EXPERIMENTS]
    if bad:
        raise ParameterError(f"The 'experiments' parameter of reproduce must name experiments "
                             f"of {', '.join(EXPERIMENTS)}; got {bad[0]!r}")
    manifest = load_manifest(manifest_path)
    if plant_kind is not None:
        manifest = _with_plant_kind(manifest, plant_kind)
    if not force:
        check_resources(manifest, chosen, quick, hint="; --force runs it anyway")
    out_dir = Path(out_dir).resolve()
    (out_dir / "runs").mkdir(parents=True, exist_ok=True)
    seeds = manifest.evaluation_seeds(quick)
    plan = [(exp, ctrl, seed) for exp in chosen for ctrl in manifest.controllers_for(exp, quick)
            for seed in seeds]
    names = [c for c in manifest.controllers if any(c == ctrl for _, ctrl, _ in plan)]
    bar = progress_bar(total=2 + len(plan), desc="identification", unit="run",
                       disable=not show_progress)
    ident = run_identification(manifest, out_dir, quick)
    bar.update(1)
    model_path = _controller_model(manifest, ident, out_dir)
    stack = contextlib.ExitStack()
    engine = engine_for(jobs, scheduler)
    futures: dict = {}
    margins: dict = {}
    rejection: dict = {}
    tuning = None
    tuning_failure = None

    def spec_of(exp: str, ctrl: str, seed: int) -> RunSpec:
        # Fresh noise seeds (none a tuning seed); the first one's log keeps the plain name.
        data = scenario_table(evaluated, exp, ctrl, model_path, quick)
        data["run"]["seed"] = seed
        index = seeds.index(seed)
        targets = manifest.experiments[exp].targets_mm
        if targets:   # the experiment's targets in turn over the seeds
            point = [float(v) for v in targets[index % len(targets)]]
            data["reference"]["steps"][-1]["point_mm"] = point
        for key, values in (manifest.experiments[exp].vary or {}).items():
            _set_dotted(data, key, float(values[index % len(values)]), exp)
        if "seed" in data.get("sensor", {}):
            data["sensor"]["seed"] = seed
        log = f"{ctrl}.csv" if seed == seeds[0] else f"{ctrl}.seed{seed}.csv"
        base = str(manifest.path(manifest.experiments[exp].scenario).parent)
        return RunSpec(exp, ctrl, data, base, str(out_dir / "runs" / exp / log), seed)

    outcomes: dict = {exp: {} for exp in chosen}
    seed_metrics: dict = {exp: {} for exp in chosen}
    done_keys: dict = {}

    def record(outcome: RunOutcome, key: str) -> None:
        if outcome.seed == seeds[0]:
            outcomes[outcome.experiment][outcome.controller] = outcome
        seed_metrics[outcome.experiment].setdefault(outcome.controller, {})[outcome.seed] = outcome.metrics
        done_keys.setdefault(key, outcome)
        bar.set_postfix_str(f"{outcome.experiment}/{outcome.controller}")
        bar.update(1)

    origin_logs: dict = {}

    def duplicate(spec: RunSpec, original: RunOutcome) -> RunOutcome:
        # An identical variant (e.g. proposed and proposed_hosm) ran once; give it its own log too.
        source = origin_logs.get(_dedupe_key(spec))
        if source and spec.log_path and Path(source).exists():
            Path(spec.log_path).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, spec.log_path)
        return dataclasses.replace(original, experiment=spec.experiment, controller=spec.controller,
                                   seed=spec.seed)

    try:
        if engine is not None:
            engine = stack.enter_context(engine)
        bar.set_description("tuning")
        try:
            map_fn = map if engine is None else engine.map
            tables, tuning = _tune_job(manifest, names, str(model_path), quick, str(out_dir), map_fn)
        except Exception as exc:  # noqa: BLE001 - the variants then run with their starting tables
            tables, tuning_failure = {}, f"{type(exc).__name__}: {exc}"
        bar.update(1)
        evaluated = dataclasses.replace(manifest, controllers={**manifest.controllers, **tables})
        evaluated.base_dir = manifest.base_dir
        first = [spec_of(exp, ctrl, seed) for exp, ctrl, seed in plan]
        bar.set_description("experiments")
        if engine is None:
            for spec in first:
                key = _dedupe_key(spec)
                origin_logs.setdefault(key, spec.log_path)
                record(duplicate(spec, done_keys[key]) if key in done_keys else execute_run(spec), key)
        else:
            waiting = {}
            for spec in first:
                key = _dedupe_key(spec)
                if key in waiting:
                    waiting[key].append(spec)
                    continue
                waiting[key] = []
                origin_logs[key] = spec.log_path
                futures[engine.submit(execute_run, spec)] = (spec, key)
            while futures:
                finished, _ = engine.wait_any(futures)
                for future in finished:
                    spec, key = futures.pop(future)
                    outcome = engine.result(future)
                    record(outcome, key)
                    for twin in waiting.get(key, []):
                        record(duplicate(twin, outcome), key)
        bar.set_description("margins")
        margins = _margin_job(evaluated, names, str(model_path), quick,
                              map if engine is None else engine.map)
        bar.set_description("rejection")
        rejection = _rejection_job(evaluated, chosen, str(model_path), quick,
                                   map if engine is None else engine.map)
    finally:
        with stack:
            if engine is not None:
                engine.cancel(futures)
        bar.close()
    per_seed = {exp: {ctrl: [seed_metrics[exp][ctrl][s] for s in seeds]
                      for ctrl in manifest.controllers_for(exp, quick) if ctrl in seed_metrics[exp]}
                for exp in chosen}
    metrics, intervals = summarise_seeds(per_seed)
    with atomic_write(out_dir / "metrics.json") as fh:
        json.dump(metrics, fh, indent=2, allow_nan=False)
    with atomic_write(out_dir / "metrics_seeds.json") as fh:
        json.dump({"seeds": seeds, "runs": per_seed, "intervals": intervals}, fh, indent=2,
                  allow_nan=False)
    try:
        reach = reference_reach(manifest, chosen, quick)
    except (SofttripodError, ValueError) as exc:
        reach = {"error": str(exc)}
    result = Reproduction(out_dir, quick, evaluated, ident, tuning, outcomes, metrics, Path(str(model_path)),
                          time.perf_counter() - tic, tuning_failure, reach, intervals, seeds,
                          per_seed, margins, rejection)
    write_paper_report(result)
    return result

