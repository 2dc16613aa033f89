"""What a study is checked against before its first run: its files, its size and its runs' needs.

A study of thousands of runs must not find a typo at its first run's start, nor a run that
allocates gigabytes, nor a design that plans a million runs. :func:`check_study_size` refuses a
plan over :data:`MAX_STUDY_RUNS` before it is expanded; :func:`check_runs` builds every distinct
run's scenario (plant, sensor, disturbances, controller and nominal model; every file it names
read and checked) and estimates its time steps and memory as ``softtripod simulate`` does
(:meth:`~softtripod.simulation.runner.RunEstimate.check`), then the study's: every run's time
steps together (:data:`MAX_STUDY_TIME_STEPS`), and the largest run's memory times the runs in
flight against the machine's memory. :func:`check_local_workers` bounds a local cluster's
worker processes. Each refusal is one line; ``force`` lifts the size and resource limits (never
the checks of the files).
"""

from __future__ import annotations

import copy
import json
import os

from ...errors import ConfigError, ResourceLimitError, SofttripodError

__all__ = ["MAX_STUDY_RUNS", "MAX_STUDY_TIME_STEPS", "MAX_WORKERS_PER_CORE", "WORKER_BYTES",
           "check_study_size", "check_runs", "check_local_workers", "machine_memory_bytes"]

#: Largest number of runs a study may plan (each run is a row, a task and a plan entry).
MAX_STUDY_RUNS = 100_000
#: Largest sum of every run's time steps (grid steps x plant sub-steps): at 100-300 us per step on
#: a 2-core machine, 1e10 steps are of the order of days.
MAX_STUDY_TIME_STEPS = 1e10
#: Local worker processes per core beyond which a study gains nothing (each run is one core's
#: numpy/numba loop) and only pays each process's memory.
MAX_WORKERS_PER_CORE = 4
#: Memory of an idle worker process with the package imported (numpy, scipy, numba, the FEM
#: caches not counted), bytes: about 150 MiB measured with ps on the 2-core machine.
WORKER_BYTES = 150 * 2 ** 20

_HINT = "; --force runs it anyway"


def machine_memory_bytes() -> float | None:
    """The machine's physical memory, bytes (None where it cannot be read)."""
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return None


def check_local_workers(workers: int | None, force: bool = False, flag: str = "--workers") -> None:
    """Refuse more local worker processes than :data:`MAX_WORKERS_PER_CORE` per core, or than
    the machine's memory holds at :data:`WORKER_BYTES` each.

    Parameters
    ----------
    workers : int or None
        The requested count (None: one per core).
    force : bool
        Allow it anyway.
    flag : str
        The option named in the message.

    Raises
    ------
    ResourceLimitError
    """
    if workers is None or force:
        return
    cores = os.cpu_count() or 1
    limit = MAX_WORKERS_PER_CORE * cores
    memory = machine_memory_bytes()
    if memory is not None:
        limit = min(limit, max(1, int(memory // WORKER_BYTES)))
    if workers > limit:
        raise ResourceLimitError(f"{flag} {workers}: at most {limit} local worker processes on "
                                 f"this machine ({cores} cores; more only add memory and "
                                 f"start-up time){_HINT}")


def check_study_size(n_runs: int, force: bool = False) -> None:
    """Refuse a plan of more than :data:`MAX_STUDY_RUNS` runs (before it is expanded).

    Parameters
    ----------
    n_runs : int
        :func:`~softtripod.experiments.study.plan.count_runs` of the study.
    force : bool
        Allow it anyway.

    Raises
    ------
    ResourceLimitError
    """
    if not force and n_runs > MAX_STUDY_RUNS:
        raise ResourceLimitError(f"the study plans {n_runs:,} runs (design points x scenarios x "
                                 f"controllers x seeds; limit {MAX_STUDY_RUNS:,}){_HINT}")


def _shape_key(run) -> str:
    """What a run's checks depend on: its table without the seeds and the name."""
    data = copy.deepcopy(run.data)
    data.pop("name", None)
    data.get("run", {}).pop("seed", None)
    data.get("sensor", {}).pop("seed", None)
    return json.dumps([run.base_dir, data], sort_keys=True, default=str)


def check_runs(runs, in_flight: int, force: bool = False) -> None:
    """Check every run before the first one starts (see the module notes).

    Parameters
    ----------
    runs : list of StudyRun
        The plan.
    in_flight : int
        Runs executing at once (the workers).
    force : bool
        Lift the resource limits (the runs' own and the study's).

    Raises
    ------
    ConfigError
        A run's scenario, controller or file is invalid (named with the run's scenario,
        controller and design point).
    ResourceLimitError
        A run, or the study as a whole, exceeds the limits.
    """
    from ...simulation.runner import MAX_RUN_BYTES, _fmt_bytes
    from ..scenario import Scenario, estimate_scenario

    checked: dict[str, object] = {}
    total_steps = 0.0
    largest = 0.0
    for run in runs:
        key = _shape_key(run)
        estimate = checked.get(key)
        if estimate is None:
            where = f"run {run.scenario}/{run.controller} ({_point(run)})"
            try:
                # from_dict checks every cheap part (Scenario.check): model files, controller
                scenario = Scenario.from_dict(run.data, base_dir=run.base_dir)
                estimate = estimate_scenario(scenario)
            except SofttripodError as exc:
                raise ConfigError(f"{where}: {exc}") from exc
            except (ValueError, TypeError, OSError) as exc:
                raise ConfigError(f"{where}: {type(exc).__name__}: {exc}") from exc
            if not force:
                try:
                    estimate.check(hint=_HINT)
                except ResourceLimitError as exc:
                    raise ResourceLimitError(f"{where}: {exc}") from exc
            checked[key] = estimate
        total_steps += estimate.time_steps
        largest = max(largest, estimate.bytes)
    if force or not runs:
        return
    if total_steps > MAX_STUDY_TIME_STEPS:
        raise ResourceLimitError(f"the study's {len(runs):,} runs would take {total_steps:.3g} "
                                 f"time steps together (limit {MAX_STUDY_TIME_STEPS:.3g}: days "
                                 f"of CPU time){_HINT}")
    memory = machine_memory_bytes()
    together = largest * max(1, in_flight)
    if memory is not None and together > min(memory, max(MAX_RUN_BYTES, memory / 2)):
        raise ResourceLimitError(f"{in_flight} runs at once would need about "
                                 f"{_fmt_bytes(together)} of memory ({_fmt_bytes(largest)} each; "
                                 f"the machine has {_fmt_bytes(memory)}); use fewer workers"
                                 f"{_HINT}")


def _point(run) -> str:
    varied = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                       for k, v in run.factors.items())
    return f"seed {run.seed}; {varied}"
