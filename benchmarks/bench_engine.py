"""Benchmark: the study engine (Dask ``distributed``) against the same runs in one process.

1. **Overhead and scaling**, runs of about 1 s: the nominal-plant step of
   ``examples/step_y.toml`` with the PID for ``LONG_S`` simulated seconds on the runner's Python
   loop (the compiled one takes 20 ms; a FEM run costs seconds), one noise seed per run. The same ``N_LONG`` runs are timed in this process
   (:func:`~softtripod.experiments.study.runs.execute_study_run` in a loop), then through
   :meth:`Engine.map` on a local cluster of 1 and of 2 workers (each cluster warmed by one run per
   worker first, so that imports and JIT caches are not counted). Printed: runs/s, the engine's
   overhead per run against one process (goal: within 5 %) and the 1 -> 2 worker ratio (goal
   >= 1.8x).
2. **Nominal study throughput**: ``N_SHORT`` runs of 3 s with the four controllers of
   ``studies/robustness.toml`` (120 Hz capture) through :meth:`Engine.as_completed` on 2
   workers, as ``softtripod sweep`` runs them, timed from the cluster's start; extrapolated to
   1000 runs (goal: under 10 minutes).

Run: ``python benchmarks/bench_engine.py [--long N] [--short N]``. The machine has 2 cores: a
second process on it takes a worker's core, so read the ratios with the load printed first.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import time

from softtripod import scenarios
from softtripod.config import load_toml
from softtripod.experiments.engine import Engine
from softtripod.experiments.study.factors import nominal_factors
from softtripod.experiments.study.plan import StudyRun, load_study, run_id
from softtripod.experiments.study.runs import execute_study_run

SCENARIO = scenarios.path("examples/step_y.toml")
STUDY = scenarios.path("studies/robustness.toml")
LONG_S = 20.0


def make_runs(controllers: dict, duration_s: float, count: int,
              loop: str = "auto") -> list[StudyRun]:
    """``count`` runs of the example step, cycling through ``controllers``, one seed each;
    ``loop`` is the runner's engine ("python": the Python loop, as for a plant without a kernel)."""
    base = load_toml(SCENARIO)
    base["run"]["duration_s"] = duration_s
    base["run"]["engine"] = loop
    names = list(controllers)
    runs = []
    for i in range(count):
        data = copy.deepcopy(base)
        name = names[i % len(names)]
        data["controller"] = copy.deepcopy(controllers[name])
        data.pop("differentiator", None)
        data["run"]["seed"] = i + 1
        factors = nominal_factors(data)
        runs.append(StudyRun(run_id({"i": i, "data": data}), "step_y", name, i + 1, factors, data,
                             str(SCENARIO.parent)))
    return runs


def check(rows: list[dict]) -> None:
    failed = [row["error"] for row in rows if row["error"]]
    if failed:
        raise SystemExit(f"benchmark runs failed: {failed[0]}")


def timed_engine(workers: int, runs: list[StudyRun], no_ops: int = 0) -> tuple[float, float, float]:
    """(wall s, worker CPU s summed over the runs, wall s per no-op task) on a local cluster."""
    with Engine(workers=workers) as engine:
        check(engine.map(execute_study_run, runs[:workers]))   # warm every worker
        tic = time.perf_counter()
        rows = engine.map(execute_study_run, runs)
        wall = time.perf_counter() - tic
        check(rows)
        per_task = 0.0
        if no_ops:
            tic = time.perf_counter()
            engine.map(math.sqrt, [float(i) for i in range(no_ops)])
            per_task = (time.perf_counter() - tic) / no_ops
        return wall, sum(row["cpu_s"] for row in rows), per_task


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--long", type=int, default=10, help="runs of ~1 s (default 10)")
    parser.add_argument("--short", type=int, default=200, help="runs of 3 s (default 200)")
    args = parser.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")

    pid = load_study(STUDY).controllers["pid"]
    # The Python loop, so that a run costs about a second as a FEM run does (compiled, 20 ms)
    long_runs = make_runs({"pid": pid}, LONG_S, args.long, loop="python")
    check([execute_study_run(long_runs[0])])                    # warm this process
    tic, cpu = time.perf_counter(), time.process_time()
    check([execute_study_run(run) for run in long_runs])
    serial, serial_cpu = time.perf_counter() - tic, time.process_time() - cpu
    one, one_cpu, per_task = timed_engine(1, long_runs, no_ops=200)
    two, two_cpu, _ = timed_engine(2, long_runs)
    n = len(long_runs)
    print(f"\n{n} runs of {LONG_S:g} s simulated (PID, the runner's Python loop), {serial / n:.2f} s each in "
          f"one process")
    print("| | wall, s | runs/s | CPU of the runs, s |")
    print("|---|---|---|---|")
    for label, wall, cpu_s in (("one process (no engine)", serial, serial_cpu),
                               ("engine, 1 worker", one, one_cpu), ("engine, 2 workers", two, two_cpu)):
        print(f"| {label} | {wall:.2f} | {n / wall:.3f} | {cpu_s:.2f} |")
    print(f"engine overhead per run, 1 worker against one process: {(one - serial) / n * 1e3:+.0f} ms "
          f"({(one / serial - 1) * 100:+.1f} %; goal within 5 %)")
    print(f"dispatch cost per task (200 no-op tasks, 1 worker): {per_task * 1e3:.2f} ms "
          f"({per_task / (serial / n) * 100:.2f} % of one run here)")
    print(f"1 -> 2 workers: {one / two:.2f}x (goal >= 1.8x)")

    study = load_study(STUDY)
    short_runs = make_runs(study.controllers, 3.0, args.short)
    tic = time.perf_counter()
    with Engine(workers=2) as engine:
        started = time.perf_counter() - tic
        rows = [r.value for r in engine.as_completed(execute_study_run, short_runs)]
    wall = time.perf_counter() - tic
    check(rows)
    rate = len(short_runs) / (wall - started)
    print(f"\n{len(short_runs)} nominal runs of 3 s ({', '.join(study.controllers)} in turn), 2 "
          f"workers: {wall:.1f} s including {started:.1f} s of cluster start, {rate:.2f} runs/s")
    print(f"1000 runs extrapolated: {started + 1000 / rate:.0f} s = {(started + 1000 / rate) / 60:.1f} "
          f"min (goal < 10 min)")


if __name__ == "__main__":
    main()
