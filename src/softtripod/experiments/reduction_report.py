"""Validation of a reduced-order tripod against the full FEM: runs, errors, figures, Markdown report.

For a reduced model (:class:`~softtripod.fem.reduction.ReducedTripodModel`) of a FEM plant
configuration, :func:`validate_reduced_model` runs side by side, on the same inputs:

- the held-out open-loop inputs (:func:`~softtripod.simulation.reduced_plant.holdout_runs`, never
  used in training), in 10 ms control steps;
- every paper experiment (the shipped ``paper/*.toml``, the manifest's controller tables) in closed loop
  with the servo and motion-capture chain, and the full closed loop's servo angles replayed open
  loop into both plants, and the full closed loop against itself with Newton's tolerance halved
  (the closed loop's own sensitivity), for the proposed controller and the PID (the PID with
  its rule gains, ``[controllers.pid]``, not the reproduction's tuned ones), every controller on
  the model identified on the full FEM of this mesh as the reproduction identifies it (the "kit"
  excitation, ``identification/`` beside the report);
- optionally a sweep of basis size and ECSW tolerance on the first held-out input.

Errors: e(t) = |P_reduced(t) - P_full(t)| (mm); the motion range of a run is the largest
peak-to-peak excursion of the full model's P over the three axes; the report gives the RMS and
maximum of e as a percentage of it, and the closed-loop metrics of both plants.

Units: mm, s, rad.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from .._io import atomic_write

__all__ = ["validate_reduced_model", "error_figures"]


def error_figures(P_full: np.ndarray, P_red: np.ndarray) -> dict:
    """RMS and maximum of |P_red - P_full| (mm) and as % of the full run's motion range.

    The motion range is max over axes of (max_t P - min_t P) of the full model, mm.
    """
    P_full = np.asarray(P_full, float)
    P_red = np.asarray(P_red, float)
    n = min(len(P_full), len(P_red))
    err = np.linalg.norm(P_red[:n] - P_full[:n], axis=1)
    span = float(np.max(P_full[:n].max(axis=0) - P_full[:n].min(axis=0)))
    rms = float(np.sqrt(np.mean(err ** 2)))
    peak = float(err.max())
    return {"range_mm": span, "rms_mm": rms, "max_mm": peak,
            "rms_pct": 100.0 * rms / span if span > 0 else float("inf"),
            "max_pct": 100.0 * peak / span if span > 0 else float("inf")}


def _plot_runs(path: Path, runs: list, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(runs), 3, figsize=(11, 2.1 * len(runs) + 0.6), squeeze=False,
                             sharex="row")
    for row, (name, t, Pf, Pr) in enumerate(runs):
        for a, axis in enumerate("xyz"):
            ax = axes[row, a]
            ax.plot(t, Pf[:, a], color="k", lw=1.2, label="full FEM")
            ax.plot(t, Pr[:, a], color="tab:red", lw=1.0, ls="--", label="reduced")
            ax.set_ylabel(f"{name}\nP_{axis} (mm)" if a == 0 else f"P_{axis} (mm)", fontsize=8)
            ax.tick_params(labelsize=7)
        axes[row, 0].legend(fontsize=7, loc="best")
    for a in range(3):
        axes[-1, a].set_xlabel("t (s)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_sweep(path: Path, by_modes: list, by_samples: list) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, rows, xkey, xlabel in ((axes[0], by_modes, "r", "basis size r"),
                                   (axes[1], by_samples, "n_sampled", "sampled elements")):
        if rows:
            x = [row[xkey] for row in rows]
            ax.semilogy(x, [row["rms_pct"] for row in rows], "o-", label="RMS")
            ax.semilogy(x, [row["max_pct"] for row in rows], "s--", label="max")
        ax.axhline(2.0, color="tab:green", lw=0.8, ls=":", label="2 % (RMS goal)")
        ax.axhline(5.0, color="tab:orange", lw=0.8, ls=":", label="5 % (max goal)")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("error of P, % of motion range")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _identified_model(fem_table: dict, out_dir: Path) -> Path:
    """Identify the controllers' model on the full FEM as the reproduction does; its TOML path."""
    from .manifest import load_manifest
    from .reproduce import run_identification

    manifest = load_manifest()
    full = dataclasses.replace(manifest, full=dataclasses.replace(manifest.full, plant=fem_table))
    full.base_dir = manifest.base_dir
    ident_dir = out_dir / "identification"
    ident_dir.mkdir(parents=True, exist_ok=True)
    return run_identification(full, ident_dir, False).model_path


def _experiment_scenario(experiment: str, controller: str, plant_table: dict, model_path: Path):
    from .manifest import load_manifest
    from .reproduce import scenario_table
    from .scenario import Scenario

    manifest = load_manifest()
    data = scenario_table(manifest, experiment, controller, model_path, False)
    data["plant"] = dict(plant_table)
    base = manifest.path(manifest.experiments[experiment].scenario).parent
    return Scenario.from_dict(data, base_dir=base)


def _closed_loop(experiment: str, controller: str, plant_table: dict, model_path: Path):
    from .reproduce import experiment_metrics
    from .scenario import run_scenario

    scenario = _experiment_scenario(experiment, controller, plant_table, model_path)
    tic = time.perf_counter()
    result = run_scenario(scenario)
    return result, experiment_metrics(result), time.perf_counter() - tic


def _replay(scenario, t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """P (n, 3) mm of the scenario's plant (with its perturbations) driven open loop by u(t) rad.

    The plant starts at rest at u[0] at time t[0] = 0 and reaches u[k] at t[k], linearly in between
    (the plants' own interpolation within a step).
    """
    plant = scenario.build_plant()
    P = [plant.reset(u[0])]
    for k in range(1, len(t)):
        P.append(plant.step(u[k], float(t[k] - t[k - 1])))
    return np.asarray(P)


def validate_reduced_model(rom, model_file, fem_config, out_dir, experiments=None,
                           controllers=("proposed", "pid"), sweep: bool = True,
                           progress=None) -> dict:
    """Run the reduced model against the full FEM and write ``report.md`` and figures in ``out_dir``.

    Parameters
    ----------
    rom : ReducedTripodModel
        The reduced model (already saved at ``model_file``).
    model_file : str or Path
        Its file (the closed-loop scenarios load it from there).
    fem_config : FemPlantConfig
        The full plant it reduces.
    out_dir : str or Path
        Where ``report.md``, ``validation.json`` and the figures go.
    experiments : sequence of str, optional
        Paper experiments to run (default all seven).
    controllers : sequence of str
        Controller variants of the manifest for the closed-loop runs.
    sweep : bool
        Also retrain at other basis sizes and ECSW tolerances (error figures).
    progress : callable(str), optional
        Told what runs.

    Returns
    -------
    dict
        Everything the report states (also written as ``validation.json``).
    """
    from ..fem.reduction import ReductionSettings
    from ..simulation.fem_plant import FemTripodPlant
    from ..simulation.reduced_plant import (ReducedPlantConfig, ReducedTripodPlant,
                                            collect_snapshots, holdout_runs, run_inputs)
    from .manifest import EXPERIMENTS

    tell = progress or (lambda what: None)
    out_dir = Path(out_dir).resolve()  # scenarios resolve the model path from their own folder
    out_dir.mkdir(parents=True, exist_ok=True)
    experiments = list(EXPERIMENTS if experiments is None else experiments)
    tripod = rom.tripod
    red_config = ReducedPlantConfig(**{k: v for k, v in dataclasses.asdict(fem_config).items()
                                       if k in {f.name for f in dataclasses.fields(ReducedPlantConfig)}
                                       and k != "integrator"}, model=str(Path(model_file).resolve()))
    report: dict = {"mesh": fem_config.mesh, "r": rom.r, "n_sampled": rom.n_sampled,
                    "n_elements": int(tripod.mesh.n_tets), "n_nodes": int(tripod.n_nodes),
                    "local_nodes": int(rom.local_nodes.size), "info": rom.info,
                    "holdout": [], "experiments": []}
    # --- held-out open-loop inputs
    plots = []
    full_runs = {}
    for run in holdout_runs():
        tell(f"held-out {run.name}")
        full = run_inputs(FemTripodPlant(fem_config, run.disturbances, tripod=tripod), run)
        red_plant = ReducedTripodPlant(red_config, run.disturbances, model=rom)
        red = run_inputs(red_plant, run)
        full_runs[run.name] = full
        row = {"name": run.name, "duration_s": run.duration_s, **error_figures(full["P"], red["P"]),
               "full_us_per_step": 1e6 * full["wall_s"] / (len(full["t"]) - 1),
               "reduced_us_per_step": 1e6 * red["wall_s"] / (len(red["t"]) - 1),
               "newton_per_step": red_plant.newton_iterations / (len(red["t"]) - 1)}
        report["holdout"].append(row)
        plots.append((run.name, full["t"], full["P"], red["P"]))
    _plot_runs(out_dir / "holdout.png", plots, "Held-out inputs (open loop, 10 ms steps)")
    # --- paper experiments, closed loop
    fem_table = {"kind": "fem", **{k: v for k, v in dataclasses.asdict(fem_config).items()}}
    red_table = {"kind": "reduced", **{k: v for k, v in dataclasses.asdict(red_config).items()}}
    plots = []
    if experiments:
        tell("identification")
        model_path = _identified_model(fem_table, out_dir)
    for exp in experiments:
        for ctrl in controllers:
            tell(f"{exp}/{ctrl}")
            rf, mf, wf = _closed_loop(exp, ctrl, fem_table, model_path)
            rr, mr, wr = _closed_loop(exp, ctrl, red_table, model_path)
            n = min(len(rf.t), len(rr.t))
            # The model's own error on this experiment's input: the full closed loop's servo
            # angles replayed open loop into both plants (same perturbations).
            times = np.asarray(rf.t, float) - float(rf.t[0])
            replay = {kind: _replay(_experiment_scenario(exp, ctrl, table, model_path), times,
                                    np.asarray(rf.u_applied, float))
                      for kind, table in (("full", fem_table), ("reduced", red_table))}
            open_loop = error_figures(replay["full"], replay["reduced"])
            # The closed loop's own sensitivity: the full model against itself with Newton's
            # tolerance halved (P moves by less than that tolerance per step).
            rs, ms, _ = _closed_loop(exp, ctrl, {**fem_table,
                                                 "newton_tol_mm": fem_config.newton_tol_mm / 2},
                                     model_path)
            ns = min(len(rf.t), len(rs.t))
            floor = error_figures(rf.P_true[:ns], rs.P_true[:ns])
            row = {"experiment": exp, "controller": ctrl,
                   **error_figures(rf.P_true[:n], rr.P_true[:n]), "full_s": wf, "reduced_s": wr,
                   "metrics_full": mf, "metrics_reduced": mr,
                   "replay": {k: open_loop[k] for k in ("range_mm", "rms_mm", "max_mm", "rms_pct",
                                                        "max_pct")},
                   "sensitivity": {"rms_pct": floor["rms_pct"], "max_pct": floor["max_pct"],
                                   "metrics": ms}}
            report["experiments"].append(row)
            if ctrl == controllers[0]:
                plots.append((exp, rf.t[:n], rf.P_true[:n], rr.P_true[:n]))
    if plots:
        _plot_runs(out_dir / "experiments.png", plots,
                   f"Paper experiments in closed loop ({controllers[0]})")
    # --- error against basis size and sampled elements
    if sweep and report["holdout"]:
        tell("sweep")
        snaps = collect_snapshots(fem_config, rom.info["settings"]["snapshot_every"])
        run = holdout_runs()[0]
        full = full_runs[run.name]
        base = ReductionSettings(**rom.info["settings"])
        s = np.asarray(rom.info["singular_values"])
        left = 1.0 - np.cumsum(s ** 2) / np.sum(s ** 2)
        by_modes, by_samples = [], []
        pod = int(rom.info.get("pod_modes", rom.r))  # the POD part; perturbation modes on top
        for r in sorted({max(2, pod // 3), max(3, pod // 2), max(4, (3 * pod) // 4), pod,
                         min(pod + 8, s.size)}):
            eps = float(max(left[r - 1], 1e-15)) * 0.999
            settings = dataclasses.replace(base, energy_tolerance=min(eps, 0.5), max_modes=r)
            by_modes.append(_sweep_point(tripod, snaps, settings, run, full, red_config))
        for tau in (0.1, 0.05, 0.02, base.ecsw_tolerance, base.ecsw_tolerance / 2):
            settings = dataclasses.replace(base, ecsw_tolerance=tau)
            by_samples.append(_sweep_point(tripod, snaps, settings, run, full, red_config))
        report["sweep"] = {"input": run.name, "by_modes": by_modes, "by_samples": by_samples}
        _plot_sweep(out_dir / "sweep.png", by_modes, by_samples)
    with atomic_write(out_dir / "validation.json") as fh:
        json.dump(report, fh, indent=1, default=float)
    with atomic_write(out_dir / "report.md") as fh:
        fh.write(_markdown(report, Path(model_file).name))
    return report


def _sweep_point(tripod, snaps, settings, run, full, red_config) -> dict:
    from ..errors import SimulationDiverged
    from ..simulation.reduced_plant import ReducedTripodPlant, run_inputs, train_model

    tic = time.perf_counter()
    try:
        model = train_model(tripod, snaps, settings)
    except SimulationDiverged as exc:
        return {"r": settings.max_modes, "n_sampled": 0, "ecsw_tolerance": settings.ecsw_tolerance,
                "energy_tolerance": settings.energy_tolerance, "rms_pct": float("nan"),
                "max_pct": float("nan"), "failure": str(exc)}
    train_s = time.perf_counter() - tic
    row = {"r": model.r, "n_sampled": model.n_sampled, "energy_tolerance": settings.energy_tolerance,
           "ecsw_tolerance": settings.ecsw_tolerance, "train_s": train_s}
    try:
        plant = ReducedTripodPlant(red_config, run.disturbances, model=model)
        red = run_inputs(plant, run)
    except SimulationDiverged as exc:
        row.update({"rms_pct": float("nan"), "max_pct": float("nan"), "failure": str(exc)})
        return row
    row.update(error_figures(full["P"], red["P"]))
    row["reduced_us_per_step"] = 1e6 * red["wall_s"] / (len(red["t"]) - 1)
    return row


def _fmt(value, digits=2) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        if not np.isfinite(value):
            return "n/a"
        return f"{value:.{digits}f}"
    return str(value)


def _markdown(rep: dict, model_name: str) -> str:
    info = rep["info"]
    lines = [f"# Reduced-order tripod: validation ({rep['mesh']} mesh)", "",
             f"Model `{model_name}`: basis of r = {rep['r']} modes of the free nodes, "
             f"{info.get('pod_modes', rep['r'])} by POD (captured energy "
             f"{info.get('captured_energy', 1.0):.7f}) and "
             f"{info.get('perturbation_modes', 0)} from the training perturbations, "
             f"{rep['n_sampled']} ECSW elements of {rep['n_elements']} "
             f"(fit residual {_fmt(info.get('ecsw_residual'), 4)}), "
             f"{rep['local_nodes']} nodes reconstructed online of {rep['n_nodes']}.", "",
             f"Offline: full-FEM snapshots {_fmt(info.get('snapshot_s'), 1)} s "
             f"({info.get('n_snapshots')} snapshots), POD {_fmt(info.get('pod_s'), 1)} s, "
             f"ECSW {_fmt(info.get('ecsw_s'), 1)} s.", "",
             "Error e(t) = |P_reduced - P_full|; range = the full run's largest peak-to-peak "
             "excursion of P over the axes. Goals: RMS <= 2 %, max <= 5 % of the range.", "",
             "## Held-out inputs (open loop, 10 ms control steps)", "",
             "| input | range (mm) | RMS (mm) | RMS % | max (mm) | max % | full us/step | "
             "reduced us/step | Newton/step |", "|---|---|---|---|---|---|---|---|---|"]
    for row in rep["holdout"]:
        lines.append(f"| {row['name']} | {_fmt(row['range_mm'])} | {_fmt(row['rms_mm'], 3)} | "
                     f"{_fmt(row['rms_pct'])} | {_fmt(row['max_mm'], 3)} | {_fmt(row['max_pct'])} | "
                     f"{_fmt(row['full_us_per_step'], 0)} | {_fmt(row['reduced_us_per_step'], 0)} | "
                     f"{_fmt(row['newton_per_step'], 1)} |")
    lines += ["", "![held-out](holdout.png)", ""]
    if rep["experiments"]:
        lines += ["## Paper experiments", "",
                  "Open loop: the servo angles of the full model's closed-loop run replayed into "
                  "both plants (the reduced model's own error on that input). Closed loop: each "
                  "plant in its own loop (servo and motion capture, the same noise seeds), where "
                  "the controller also reacts to the difference. Sensitivity: the full model's "
                  "closed loop against itself with Newton's tolerance halved, the difference "
                  "any model short of a bitwise copy makes (settling: full / halved tolerance).",
                  "",
                  "| experiment | controller | open loop: range (mm) / RMS % / max % | "
                  "closed loop: range (mm) / RMS % / max % | sensitivity: RMS % / max % | "
                  "settling full / reduced (s) | settling, sensitivity (s) | "
                  "RMS tracking full / reduced (mm) | wall full / reduced (s) |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for row in rep["experiments"]:
            mf, mr = row["metrics_full"], row["metrics_reduced"]
            ol, sens = row["replay"], row["sensitivity"]
            lines.append(
                f"| {row['experiment']} | {row['controller']} | {_fmt(ol['range_mm'])} / "
                f"{_fmt(ol['rms_pct'])} / {_fmt(ol['max_pct'])} | {_fmt(row['range_mm'])} / "
                f"{_fmt(row['rms_pct'])} / {_fmt(row['max_pct'])} | "
                f"{_fmt(sens['rms_pct'])} / {_fmt(sens['max_pct'])} | "
                f"{_fmt(mf.get('settling_time_s'))} / {_fmt(mr.get('settling_time_s'))} | "
                f"{_fmt(mf.get('settling_time_s'))} / "
                f"{_fmt(sens['metrics'].get('settling_time_s'))} | "
                f"{_fmt(mf.get('rms_error_mm'), 3)} / {_fmt(mr.get('rms_error_mm'), 3)} | "
                f"{_fmt(row['full_s'], 1)} / {_fmt(row['reduced_s'], 1)} |")
        lines += ["", "![experiments](experiments.png)", ""]
    sweep = rep.get("sweep")
    if sweep:
        lines += [f"## Error against basis size and sampled elements (input {sweep['input']})", "",
                  "| r | sampled elements | ECSW tolerance | RMS % | max % | us/step |",
                  "|---|---|---|---|---|---|"]
        for row in sweep["by_modes"] + sweep["by_samples"]:
            lines.append(f"| {row['r']} | {row['n_sampled']} | {row['ecsw_tolerance']:g} | "
                         f"{_fmt(row.get('rms_pct'))} | {_fmt(row.get('max_pct'))} | "
                         f"{_fmt(row.get('reduced_us_per_step'), 0)} |")
        lines += ["", "![sweep](sweep.png)", ""]
    return "\n".join(lines) + "\n"
