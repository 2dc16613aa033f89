"""One run of a study on a worker, and the row of the results table it gives.

:func:`execute_study_run` is the function the engine sends to the workers: it rebuilds the
scenario from its table (the FEM tripod's mesh and pose come from the worker's cache,
:func:`softtripod.simulation.fem_plant.shared_tripod`), runs it, and returns one row. It never
raises: a failed run gives a row with the error text and null metrics.

Each row also has the run's wall-clock and CPU time on its worker (``wall_s``, ``cpu_s``, s; CPU
time is what sizes a study on a loaded machine).

Success: the run finished and, for a set-point reference, settled within its duration (the
settling band of its [metrics]); for a tracking reference, its RMS error after the transient is
within the band.
"""

from __future__ import annotations

import time

from ..engine import describe_failure
from ..manifest import METRICS
from .factors import FACTORS
from .plan import StudyRun

__all__ = ["ROW_COLUMNS", "execute_study_run", "failed_row"]

#: The columns of the results table, in order.
ROW_COLUMNS = ("run_id", "scenario", "controller", "seed", *FACTORS, "plant", "duration_s",
               *METRICS, "success", "wall_s", "cpu_s", "error")


def _base_row(run: StudyRun) -> dict:
    row = {"run_id": run.run_id, "scenario": run.scenario, "controller": run.controller,
           "seed": run.seed}
    row.update({name: run.factors[name] for name in FACTORS})
    row["plant"] = str(run.data.get("plant", {}).get("kind", "nominal"))
    row["duration_s"] = float(run.data.get("run", {}).get("duration_s", 0.0))
    return row


def failed_row(run: StudyRun, error: str, wall_s: float = 0.0) -> dict:
    """The row of a run that failed with ``error`` (null metrics, success False).

    Parameters
    ----------
    run : StudyRun
        The run.
    error : str
        What went wrong ("TypeName: message").
    wall_s : float
        Wall-clock time spent, s.
    """
    row = _base_row(run)
    row.update({key: None for key in METRICS})
    row.update({"success": False, "wall_s": float(wall_s), "cpu_s": None, "error": error})
    return row


def execute_study_run(run: StudyRun) -> dict:
    """Run one study run and return its row (never raises on a failed run).

    Parameters
    ----------
    run : StudyRun
        The run (its scenario table and factors).
    """
    from ..reproduce import experiment_metrics
    from ..scenario import Scenario, run_scenario

    tic, cpu = time.perf_counter(), time.process_time()
    try:
        scenario = Scenario.from_dict(run.data, base_dir=run.base_dir)
        result = run_scenario(scenario)
        metrics = experiment_metrics(result)
    except Exception as exc:  # noqa: BLE001 - one broken run must not stop the study
        return failed_row(run, describe_failure(exc), time.perf_counter() - tic)
    row = _base_row(run)
    row.update(metrics)
    if result.meta.get("step_times") is not None:
        success = metrics["settling_time_s"] is not None
    else:
        rms = metrics["rms_error_mm"]
        success = rms is not None and rms <= scenario.metrics.band_mm
    row.update({"success": bool(success), "wall_s": time.perf_counter() - tic,
                "cpu_s": time.process_time() - cpu, "error": None})
    return row
