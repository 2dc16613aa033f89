"""``softtripod sweep``: run a study on the engine, store one row per run, write the report.

Re-running the same command on the same ``--out`` skips the runs whose id already has a row
(:mod:`.store`), so a killed study resumes where it stopped; only the runs that were in flight
are run again.

Everything is checked before the first run (:mod:`.checks`): the study file, every run's
scenario, controller and files, the runs' and the study's resources, the output directory
(``study.json`` names the study it holds: another study's directory is refused) and the results
already stored (:class:`.store.ResultStore`; a row must match the plan's run of its id). A row is
a run's result, success or failure of the run itself; a run the engine lost (scheduler lost, no
workers left) gets no row: it is counted as "not run" and runs on the next resume.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

from ..._io import atomic_write
from ...errors import ConfigError, DataFileError, OutputError, SofttripodError
from .checks import check_local_workers, check_runs, check_study_size
from .factors import MODEL_FACTOR
from .plan import FEM_CONDENSED, Study, count_runs, load_study, plan_runs
from .runs import execute_study_run
from .store import ResultStore

__all__ = ["SweepResult", "resolve_models", "sweep"]


@dataclasses.dataclass
class SweepResult:
    """What a sweep did.

    Parameters
    ----------
    out_dir : Path
        The output directory.
    study : Study
        The study as run (``--quick`` overrides applied).
    table : pandas.DataFrame
        The rows of this study's runs (every run of the plan, earlier sessions included).
    ran, skipped : int
        Runs executed now, and runs found finished from an earlier session.
    wall_s : float
        Wall-clock time of this session, s.
    not_run : int
        Runs of the plan without a result (the engine lost them); 0 when the study is complete.
    engine_failure : str or None
        Why the engine stopped, if it did.
    """

    out_dir: Path
    study: Study
    table: object
    ran: int
    skipped: int
    wall_s: float
    not_run: int = 0
    engine_failure: str | None = None

    @property
    def complete(self) -> bool:
        """Whether every run of the plan has a result."""
        return self.not_run == 0


def _condensed_model(study: Study, out_dir: Path) -> Path:
    """The FEM tripod of the first scenario (the kit's default FEM if its plant is not one),
    condensed at its run.u0_rad (Section III-B); computed once per output directory."""
    import numpy as np

    from ...config import load_toml
    from ...fem.condensation import condense
    from ...simulation.fem_plant import build_fem_plant

    path = out_dir / "models" / f"{FEM_CONDENSED}.toml"
    if path.exists():
        return path
    first = load_toml(study.path(study.scenarios[0]))
    plant = first.get("plant", {})
    table = plant if plant.get("kind") == "fem" else {"kind": "fem"}
    u0 = np.asarray(first.get("run", {}).get("u0_rad", (0.0, 0.0, 0.0)), float)
    try:
        model = condense(build_fem_plant(table), u0)
    except (SofttripodError, ValueError, np.linalg.LinAlgError) as exc:
        raise ConfigError(f"[models] {FEM_CONDENSED!r}: the FEM tripod could not be condensed "
                          f"({exc})") from exc
    path.parent.mkdir(parents=True, exist_ok=True)
    dataclasses.replace(model, name=FEM_CONDENSED).save(path)
    return path


def resolve_models(study: Study, out_dir: Path) -> dict[str, str]:
    """Model name -> ``[model].source`` for the models the study's ``model`` factor uses.

    Paths become absolute; ``"fem-condensed"`` is computed (once per ``out_dir``).

    Parameters
    ----------
    study : Study
        The study.
    out_dir : Path
        Where a computed model is written (``models/``).
    """
    used = study.factors.get(MODEL_FACTOR, [])
    out = {}
    for name, source in study.models.items():
        if name not in used:
            continue
        if source == FEM_CONDENSED:
            out[name] = str(_condensed_model(study, out_dir))
        elif source in ("paper", "synthetic"):
            out[name] = source
        else:
            from ...model import NominalModel

            path = study.path(source)
            if not path.exists():
                raise ConfigError(f"'models.{name}': no model file {str(path)!r}")
            try:
                NominalModel.load(path)
            except (SofttripodError, ValueError, OSError) as exc:
                raise ConfigError(f"'models.{name}': {exc}") from exc
            out[name] = str(path)
    return out


#: Errors of rows that older versions stored for runs the engine lost (they are no result).
_ENGINE_ERRORS = ("CancelledError", "FutureCancelledError", "FuturesCancelledError",
                  "KilledWorker", "CommClosedError")


def _study_identity(study: Study, study_path) -> dict:
    return {"study": str(Path(study_path).resolve()), "name": study.name}


def check_out_dir(out_dir: Path, study: Study, study_path, force: bool = False) -> None:
    """Refuse an output directory that holds another study (its ``study.json``), or results
    without one; ``force`` takes it over.

    Parameters
    ----------
    out_dir : Path
        The output directory.
    study : Study
        The study to run.
    study_path : str or Path
        Its file.
    force : bool
        Use the directory anyway.

    Raises
    ------
    OutputError
    """
    if force or not out_dir.exists():
        return
    stamp = out_dir / "study.json"
    has_results = (out_dir / "results.parquet").exists() or any(out_dir.glob("parts/*.parquet"))
    if not stamp.exists():
        if has_results:
            raise OutputError(f"--out {out_dir}: holds results but no study.json (not a "
                              f"softtripod sweep directory?); use another --out, or --force")
        if (out_dir / "report.md").exists():
            raise OutputError(f"--out {out_dir}: holds a report of another command; use "
                              f"another --out, or --force")
        return
    try:
        held = json.loads(stamp.read_text(encoding="utf-8"))
        held = {"study": held["study"], "name": held["name"]}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise OutputError(f"--out {out_dir}: unreadable study.json ({exc}); use another --out, "
                          f"or --force") from exc
    mine = _study_identity(study, study_path)
    if held != mine:
        raise OutputError(f"--out {out_dir}: holds the study {held['name']!r} of "
                          f"{held['study']}, not {mine['name']!r} of {mine['study']}; use "
                          f"another --out, or --force to mix them")


def _stored_results(store: ResultStore, runs) -> set[str]:
    """Run ids of the plan that have a result; refuses a stored row that contradicts the plan."""
    table = store.read()
    if table.num_rows == 0:
        return set()
    planned = {run.run_id: run for run in runs}
    done = set()
    for row in table.select(["run_id", "scenario", "controller", "seed", "error"]).to_pylist():
        run = planned.get(row["run_id"])
        if run is None:
            continue
        if (row["scenario"], row["controller"], row["seed"]) != (run.scenario, run.controller,
                                                                 run.seed):
            raise DataFileError(f"{store.out_dir}: the stored row of run {run.run_id} is "
                                f"{row['scenario']}/{row['controller']} seed {row['seed']}, "
                                f"but the plan's is {run.scenario}/{run.controller} seed "
                                f"{run.seed}")
        if (row["error"] or "").split(":", 1)[0] in _ENGINE_ERRORS:
            continue    # lost by the engine of an older version: not a result
        done.add(row["run_id"])
    return done


def sweep(study_path, out_dir, scheduler: str | None = None, workers: int | None = None,
          quick: bool = False, show_progress: bool = True, force: bool = False) -> SweepResult:
    """Run a study (resuming an earlier session in ``out_dir``) and write its table and report.

    Parameters
    ----------
    study_path : str or Path
        The study TOML.
    out_dir : str or Path
        Output directory: ``results.parquet``, ``report.md``, ``report.html``, ``figures/``.
    scheduler : str, optional
        Address of a Dask scheduler (default: a local cluster for the command's lifetime).
    workers : int, optional
        Worker processes of the local cluster (default: the machine's cores).
    quick : bool
        Apply the study's ``[quick]`` overrides.
    show_progress : bool
        Show a tqdm progress bar (on stderr).
    force : bool
        Lift the size and resource limits (:mod:`.checks`) and accept an ``out_dir`` that holds
        another study.

    Returns
    -------
    SweepResult
        ``not_run`` > 0 when the engine lost runs (they run on the next resume).
    """
    from ..._progress import progress_bar
    from ..engine import Engine, check_scheduler_address, probe_scheduler
    from .report import write_study_report

    tic = time.perf_counter()
    if scheduler is not None:
        check_scheduler_address(scheduler)
        probe_scheduler(scheduler)      # before any local work (e.g. a condensed model)
    else:
        check_local_workers(workers, force)
    study = load_study(study_path)
    if quick:
        study = study.with_quick()
    check_study_size(count_runs(study), force)
    out_dir = Path(out_dir).resolve()
    check_out_dir(out_dir, study, study_path, force)
    store = ResultStore(out_dir)
    store.read()                  # a foreign or mixed file is refused before any work
    out_dir.mkdir(parents=True, exist_ok=True)
    models = resolve_models(study, out_dir)
    runs = list({run.run_id: run for run in plan_runs(study, models)}.values())
    in_flight = workers if workers is not None else (1 if scheduler else (os.cpu_count() or 1))
    check_runs(runs, in_flight if scheduler is None else 1, force)
    done = _stored_results(store, runs)
    todo = [run for run in runs if run.run_id not in done]
    with atomic_write(out_dir / "study.json") as fh:
        json.dump({**_study_identity(study, study_path), "quick": quick, "runs": len(runs),
                   "models": models}, fh, indent=2)
    bar = progress_bar(total=len(runs), initial=len(runs) - len(todo), desc=study.name,
                       unit="run", disable=not show_progress)
    not_run, engine_failure = 0, None
    try:
        if todo:
            with Engine(scheduler, workers) as engine:
                for result in engine.as_completed(execute_study_run, todo):
                    run = todo[result.index]
                    if result.lost:
                        not_run += 1
                        engine_failure = engine_failure or result.error.removeprefix("not run: ")
                        continue
                    if result.error is not None:
                        # execute_study_run records a run's own failure in its row: an
                        # exception here is the engine's (e.g. the result could not come back)
                        not_run += 1
                        engine_failure = engine_failure or result.error
                        continue
                    store.append([result.value])
                    bar.set_postfix_str(f"{run.scenario}/{run.controller}")
                    bar.update(1)
    finally:
        bar.close()
    store.compact()
    wanted = {run.run_id for run in runs}
    table = store.to_pandas()
    table = table[table["run_id"].isin(wanted)].reset_index(drop=True)
    write_study_report(study, table, out_dir)
    return SweepResult(out_dir, study, table, len(todo) - not_run, len(runs) - len(todo),
                       time.perf_counter() - tic, len(runs) - len(table), engine_failure)
