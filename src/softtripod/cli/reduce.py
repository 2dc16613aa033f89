"""``softtripod reduce --mesh medium --out MODEL.npz``: build the reduced-order FEM tripod.

Runs the full FEM on the training inputs (snapshots cached beside the meshes), computes the POD
basis (with the training perturbations' own displacements appended) and the ECSW elements,
writes MODEL.npz (usable as ``[plant] kind = "reduced"``, ``model = "MODEL.npz"``) and, unless
``--no-report``, a validation report beside it (``MODEL-report/report.md`` with figures): P(t)
of the reduced model against the full one on held-out inputs (a held-out push and mass
included), on every paper experiment (its servo angles replayed open loop, and in closed loop
beside the full closed loop's own sensitivity), and the error against basis size and number of
sampled elements.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ._options import add_experiments_option, add_progress_option

__all__ = ["add_parser", "run", "worst_row_summary"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``reduce`` on the ``subparsers`` of the top-level parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The top-level parser's subcommand registry.
    """
    from ..fem.reduction import ReductionSettings

    defaults = ReductionSettings()
    parser = subparsers.add_parser(
        "reduce", help="build the reduced-order FEM tripod and its validation report",
        description=__doc__.split("\n\n")[0])
    parser.add_argument("--mesh", choices=("coarse", "medium", "fine"), default="coarse",
                        help="mesh level of the full model (default coarse)")
    parser.add_argument("--out", required=True, type=Path, metavar="MODEL.npz",
                        help="reduced model file to write")
    parser.add_argument("--energy-tolerance", type=float, default=defaults.energy_tolerance,
                        help=f"POD energy criterion (default {defaults.energy_tolerance:g})")
    parser.add_argument("--ecsw-tolerance", type=float, default=defaults.ecsw_tolerance,
                        help=f"ECSW relative fit residual (default {defaults.ecsw_tolerance:g})")
    parser.add_argument("--no-perturbation-modes", action="store_true",
                        help="POD modes only: leave out the training pushes' and masses' own "
                             "displacements (a smaller, faster model, less accurate under them)")
    parser.add_argument("--no-report", action="store_true", help="skip the validation runs")
    parser.add_argument("--no-sweep", action="store_true",
                        help="skip the basis-size and sampled-element sweep of the report")
    add_experiments_option(parser, "--experiments", "paper experiments of the report (default all)")
    add_progress_option(parser)
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Build, save and (optionally) validate the reduced model; returns 0.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of :func:`add_parser`.
    """
    import time

    from .._progress import progress_bar

    from .._io import check_output_file
    from ..experiments.manifest import EXPERIMENTS
    from ..fem.reduction import ReductionSettings
    from ..simulation.fem_plant import FemPlantConfig
    from ..simulation.reduced_plant import (_tripod_of, collect_snapshots, holdout_runs,
                                            train_model, training_runs)

    out = check_output_file(args.out, create_parent=True)
    settings = ReductionSettings(energy_tolerance=args.energy_tolerance,
                                 ecsw_tolerance=args.ecsw_tolerance,
                                 perturbation_modes=not args.no_perturbation_modes)
    config = FemPlantConfig(mesh=args.mesh)
    tripod = _tripod_of(config)
    runs = training_runs(tripod.geometry)
    experiments = list(EXPERIMENTS if args.experiments is None else args.experiments)
    total = sum(r.duration_s for r in runs)
    bar = progress_bar(total=round(total, 1), desc="snapshots", unit="s sim",
                       disable=args.no_progress)
    tic = time.perf_counter()

    def snapshot_done(name: str, duration: float) -> None:
        bar.set_postfix_str(name)
        bar.update(round(duration, 1))

    snaps = collect_snapshots(config, settings.snapshot_every, snapshot_done)
    bar.update(bar.total - bar.n)
    bar.close()
    snapshot_s = time.perf_counter() - tic
    tic = time.perf_counter()
    model = train_model(tripod, snaps, settings)
    train_s = time.perf_counter() - tic
    model.info.update({"snapshot_s": float(snaps["wall_s"].sum()), "snapshot_wall_s": snapshot_s,
                       "snapshots_cached": bool(snaps["cached"]), "train_s": train_s,
                       "snapshot_runs": list(snaps["names"])})
    model.save(out)
    print(f"reduced model: {out} (r = {model.r} modes, {model.n_sampled} of "
          f"{tripod.mesh.n_tets} elements; snapshots {snapshot_s:.0f} s"
          f"{' (cached)' if snaps['cached'] else ''}, training {train_s:.0f} s)")
    if args.no_report:
        return 0
    from ..experiments.reduction_report import validate_reduced_model

    report_dir = out.with_name(f"{out.stem}-report")
    steps = (len(holdout_runs()) + (1 if experiments else 0) + 2 * len(experiments)
             + (0 if args.no_sweep else 1))
    bar = progress_bar(total=steps, desc="validation", unit="run", disable=args.no_progress)
    state = {"last": None}

    def told(what: str) -> None:
        if state["last"] is not None:
            bar.update(1)
        state["last"] = what
        bar.set_postfix_str(what)

    tic = time.perf_counter()
    rep = validate_reduced_model(model, out, config, report_dir, experiments,
                                 sweep=not args.no_sweep, progress=told)
    bar.update(bar.total - bar.n)
    bar.close()
    print(f"report: {report_dir / 'report.md'} ({time.perf_counter() - tic:.0f} s; "
          f"{worst_row_summary(rep)})")
    return 0


def worst_row_summary(rep: dict) -> str:
    """The validation's worst RMS error, which row it is and, for a closed loop, its floor.

    A closed-loop row compares two runs that each feed back their own P: the full model differs
    from itself there (Newton's tolerance halved) by its "sensitivity", the floor no reduced
    model can beat; an open-loop row (a hold-out run, or an experiment's angles replayed) has
    none. Saying only "worst RMS error 31 %" hid that the worst row was a closed loop whose floor
    was 25 %.

    Parameters
    ----------
    rep : dict
        :func:`~softtripod.experiments.reduction_report.validate_reduced_model`'s report.
    """
    rows = [(row.get("rms_pct"), f"hold-out run {row['name']}, open loop", None)
            for row in rep.get("holdout", [])]
    for row in rep.get("experiments", []):
        name = f"{row['experiment']}/{row['controller']}"
        rows.append((row.get("rms_pct"), f"{name} in closed loop",
                     row.get("sensitivity", {}).get("rms_pct")))
        replay = row.get("replay", {})
        rows.append((replay.get("rms_pct"), f"{name} replayed open loop", None))
    rows = [r for r in rows if r[0] is not None and r[0] == r[0]]
    if not rows:
        return "no validation row finished"
    pct, where, floor = max(rows, key=lambda r: r[0])
    text = f"worst RMS error {pct:.2f} % of a run's range: {where}"
    if floor is not None and floor == floor:
        text += (f", where the full model differs from itself by {floor:.2f} % (the closed "
                 f"loop's sensitivity floor)")
    open_loop = [r for r in rows if r[2] is None]
    if open_loop and where.endswith("closed loop"):
        p2, w2, _ = max(open_loop, key=lambda r: r[0])
        text += f"; worst open-loop error {p2:.2f} %: {w2}"
    return text
