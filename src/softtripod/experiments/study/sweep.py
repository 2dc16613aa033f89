"""``softtripod sweep``: run a study on the engine, store one row per run, write the report.

Re-running the same command on the same ``--out`` skips the runs whose id already has a row
(:mod:`.store`), so a killed study resumes where it stopped; only the runs that were in flight
are run again.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

from ..._io import atomic_write
from ...errors import ConfigError, SofttripodError
from .factors import MODEL_FACTOR
from .plan import FEM_CONDENSED, Study, load_study, plan_runs
from .runs import execute_study_run, failed_row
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
    """

    out_dir: Path
    study: Study
    table: object
    ran: int
    skipped: int
    wall_s: float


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
            path = study.path(source)
            if not path.exists():
                raise ConfigError(f"'models.{name}': no model file {str(path)!r}")
            out[name] = str(path)
    return out


def sweep(study_path, out_dir, scheduler: str | None = None, workers: int | None = None,
          quick: bool = False, show_progress: bool = True) -> SweepResult:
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

    Returns
    -------
    SweepResult
    """
    from tqdm import tqdm

    from ..engine import Engine
    from .report import write_study_report

    tic = time.perf_counter()
    study = load_study(study_path)
    if quick:
        study = study.with_quick()
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    models = resolve_models(study, out_dir)
    runs = list({run.run_id: run for run in plan_runs(study, models)}.values())
    store = ResultStore(out_dir)
    done = store.finished_ids()
    todo = [run for run in runs if run.run_id not in done]
    with atomic_write(out_dir / "study.json") as fh:
        json.dump({"study": str(Path(study_path).resolve()), "name": study.name, "quick": quick,
                   "runs": len(runs), "models": models}, fh, indent=2)
    bar = tqdm(total=len(runs), initial=len(runs) - len(todo), desc=study.name, unit="run",
               disable=not show_progress, dynamic_ncols=True)
    try:
        if todo:
            with Engine(scheduler, workers) as engine:
                for result in engine.as_completed(execute_study_run, todo):
                    run = todo[result.index]
                    row = result.value if result.error is None else failed_row(run, result.error)
                    store.append([row])
                    bar.set_postfix_str(f"{run.scenario}/{run.controller}")
                    bar.update(1)
    finally:
        bar.close()
    store.compact()
    wanted = {run.run_id for run in runs}
    table = store.to_pandas()
    table = table[table["run_id"].isin(wanted)].reset_index(drop=True)
    write_study_report(study, table, out_dir)
    return SweepResult(out_dir, study, table, len(todo), len(runs) - len(todo),
                       time.perf_counter() - tic)
