"""Benchmark of the reduced-order tripod against the full FEM, side by side on the same inputs.

    python benchmarks/bench_reduced.py                    # medium mesh (the issue's case)
    python benchmarks/bench_reduced.py --mesh coarse
    python benchmarks/bench_reduced.py --model MODEL.npz  # a model written by softtripod reduce

Both plants follow the same 10 s inputs in 10 ms control steps (internal implicit Euler steps of
10 ms, the plants' default): the working-point excitation of ``bench_fem_tripod.py`` (1 Hz,
12 +- 6 deg, phase-shifted per servo) and a held-out random multi-sine of the reduced model's
validation. Two reduced models of the mesh run: the default one (POD modes and the training
perturbations' modes) and the POD-only one (``softtripod reduce --no-perturbation-modes``).
Printed per input and plant: the wall time per 10 ms step (``time.perf_counter_ns`` around
``plant.step``, median and total over the run), the real-time factor (simulated over compute
time), the ratio of the full FEM's time to the reduced model's, and the error of P against the
full model (RMS and maximum, % of the run's motion range). The goal of the issue: at least
1000 x real time (a 10 s run in under 10 ms) for a reduced model of the medium mesh,
single-threaded.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the goal is stated
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from softtripod.experiments.reduction_report import error_figures  # noqa: E402
from softtripod.fem.reduction import ReducedTripodModel, ReductionSettings  # noqa: E402
from softtripod.simulation.fem_plant import FemPlantConfig, FemTripodPlant  # noqa: E402
from softtripod.simulation.reduced_plant import (ReducedPlantConfig, ReducedTripodPlant,  # noqa: E402
                                                 _tripod_of, holdout_runs, reduced_model)

DT_S = 0.01
DURATION_S = 10.0


def working_point(t: float) -> np.ndarray:
    phase = np.array([0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0])
    return np.radians(12.0 + 6.0 * np.sin(2.0 * math.pi * t + phase))


def play(plant, angles, n: int):
    P = [plant.reset(angles(0.0))]
    times = []
    for k in range(1, n + 1):
        u = angles(k * DT_S)
        tic = time.perf_counter_ns()
        P.append(plant.step(u, DT_S))
        times.append(time.perf_counter_ns() - tic)
    return np.asarray(P), np.asarray(times) * 1e-9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mesh", default="medium", choices=("coarse", "medium", "fine"))
    parser.add_argument("--model", default=None, help="reduced model file (default: the cached one)")
    parser.add_argument("--duration", type=float, default=DURATION_S, help="run length, s (10)")
    args = parser.parse_args()
    config = FemPlantConfig(mesh=args.mesh)
    tripod = _tripod_of(config)
    rom = (ReducedTripodModel.load(args.model, tripod) if args.model
           else reduced_model(config, tripod=tripod))
    pod_only = reduced_model(config, ReductionSettings(perturbation_modes=False), tripod=tripod)
    models = [("reduced", rom), ("POD only", pod_only)]
    print(f"{args.mesh} mesh: {tripod.n_nodes} nodes, {tripod.mesh.n_tets} tets")
    for label, model in models:
        print(f"  {label}: r = {model.r} ({model.info.get('pod_modes', model.r)} POD), "
              f"{model.n_sampled} sampled elements, {model.local_nodes.size} local nodes")
    print(f"load average at start: {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)")
    n = int(round(args.duration / DT_S))
    held = holdout_runs()[0]
    inputs = [("working point 12+-6 deg, 1 Hz", working_point), (held.name, held.angles)]
    # Warm-up: compile (numba cache) and fill the caches outside the timings.
    for _, model in models:
        play(ReducedTripodPlant(ReducedPlantConfig(mesh=args.mesh), model=model), working_point, 5)
    for name, angles in inputs:
        full = FemTripodPlant(config, tripod=tripod)
        P_full, t_full = play(full, angles, n)
        print(f"\ninput: {name}, {args.duration:g} s in {DT_S * 1e3:g} ms steps")
        report("full FEM", t_full, args.duration)
        for label, model in models:
            red = ReducedTripodPlant(ReducedPlantConfig(mesh=args.mesh), model=model)
            P_red, t_red = play(red, angles, n)
            err = error_figures(P_full, P_red)
            report(label, t_red, args.duration)
            print(f"    ratio full / {label}: {t_full.sum() / t_red.sum():.1f} x (medians "
                  f"{statistics.median(t_full) / statistics.median(t_red):.1f} x); goal 1000 x "
                  f"real time: {'met' if args.duration / t_red.sum() >= 1000 else 'not met'}")
            print(f"    {red.newton_iterations / n:.2f} Newton iterations and "
                  f"{red.refactorizations / n:.3f} Jacobian rebuilds per step")
            print(f"    error of P: RMS {err['rms_mm']:.3f} mm = {err['rms_pct']:.2f} %, max "
                  f"{err['max_mm']:.3f} mm = {err['max_pct']:.2f} % of the {err['range_mm']:.2f} "
                  f"mm range")
    print(f"\nload average at end: {os.getloadavg()[0]:.1f}")


def report(label: str, t: np.ndarray, duration: float) -> None:
    total = float(t.sum())
    print(f"  {label:>8}: median {statistics.median(t) * 1e6:9.1f} us/step, total "
          f"{total * 1e3:9.1f} ms for {duration:g} s -> {duration / total:8.1f} x real time")


if __name__ == "__main__":
    main()
