"""Benchmark of the element-free tripod against the POD/ECSW reduced model and the full FEM.

    python benchmarks/bench_surrogate.py                 # coarse mesh
    python benchmarks/bench_surrogate.py --no-experiments  # held-out inputs and speed only

Side by side on the same inputs, in 10 ms steps (the plants' default):

- **held-out inputs** (``holdout_runs``: two random multi-sines, a fast one, a push and a mass
  where none was trained), open loop: each model's error of P against the full FEM (RMS and max,
  % of the FEM run's motion range: the goals are 2 % and 5 %) and its wall time per step;
- **paper experiments replayed open loop**: the full FEM's closed loop under controller (10)
  (identified on the FEM, as the reproduction does), then its applied servo angles replayed into
  the FEM, the reduced and the element-free plants with the experiment's perturbations;
- **speed**: a 10 s run (1000 steps of 10 ms) from Python one step at a time, and the same run
  inside one compiled call (``surrogate_kernels.simulate``), against the goals of 1e4 steps/s
  and 10 ms per 10 s (1000 x real time).

The models are built on first use and cached (``$SOFTTRIPOD_CACHE``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from softtripod.experiments.reduction_report import error_figures  # noqa: E402
from softtripod.simulation.fem_plant import FemPlantConfig, FemTripodPlant, shared_tripod  # noqa: E402
from softtripod.simulation.reduced_plant import (ReducedPlantConfig, ReducedTripodPlant,  # noqa: E402
                                                 holdout_runs, reduced_model, run_inputs)
from softtripod.simulation.surrogate_kernels import simulate  # noqa: E402
from softtripod.simulation.surrogate_plant import SurrogatePlant, SurrogatePlantConfig  # noqa: E402
from softtripod.simulation.surrogate_training import surrogate_model  # noqa: E402

DT_S = 0.01
EXPERIMENTS = ("step_y", "zone1", "zone2", "zone3", "push", "mass", "tracking")


def _row(label, err, wall_s, n):
    return (f"    {label:>9}: RMS {err['rms_mm']:.3f} mm = {err['rms_pct']:5.2f} %, max "
            f"{err['max_mm']:.3f} mm = {err['max_pct']:5.2f} %; {wall_s / n * 1e6:9.1f} us/step, "
            f"{n * DT_S / wall_s:9.0f} x real time")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mesh", default="coarse", choices=("coarse", "medium"))
    parser.add_argument("--no-experiments", action="store_true")
    args = parser.parse_args()
    fem_config = FemPlantConfig(mesh=args.mesh)
    tripod = shared_tripod(fem_config)
    print(f"{args.mesh} mesh: {tripod.n_nodes} nodes, {tripod.mesh.n_tets} tets; load average "
          f"at start {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)")
    tic = time.perf_counter()
    sur = surrogate_model(args.mesh)
    print(f"element-free model: {time.perf_counter() - tic:.1f} s to load or train; K diag "
          f"{np.round(sur.stiffness).tolist()} s^-2, D diag {np.round(sur.damping).tolist()} s^-1, "
          f"lead {np.round(sur.lead_s * 1e3, 2).tolist()} ms")
    tic = time.perf_counter()
    red_config = ReducedPlantConfig(mesh=args.mesh)
    rom = reduced_model(fem_config)
    print(f"reduced model (POD/ECSW): r = {rom.r}, {rom.n_sampled} elements; "
          f"{time.perf_counter() - tic:.1f} s to load or build")

    def plants(disturbances):
        return {"FEM": FemTripodPlant(fem_config, disturbances, tripod=tripod),
                "reduced": ReducedTripodPlant(red_config, disturbances, model=rom),
                "surrogate": SurrogatePlant(SurrogatePlantConfig(mesh=args.mesh), disturbances,
                                            model=sur)}

    print("\nheld-out inputs, open loop, 10 ms steps")
    for run in holdout_runs():
        recs = {k: run_inputs(p, run, DT_S) for k, p in plants(run.disturbances).items()}
        n = len(recs["FEM"]["t"]) - 1
        print(f"  {run.name} ({run.duration_s:g} s, FEM range "
              f"{error_figures(recs['FEM']['P'], recs['FEM']['P'])['range_mm']:.1f} mm; FEM "
              f"{recs['FEM']['wall_s'] / n * 1e6:.0f} us/step)")
        for k in ("reduced", "surrogate"):
            print(_row(k, error_figures(recs["FEM"]["P"], recs[k]["P"]), recs[k]["wall_s"], n))

    if not args.no_experiments:
        from softtripod.experiments.reduction_report import (_closed_loop, _experiment_scenario,
                                                             _identified_model, _replay)
        import dataclasses
        fem_table = {"kind": "fem", **dataclasses.asdict(fem_config)}
        tables = {"FEM": fem_table,
                  "reduced": {"kind": "reduced", **{k: v for k, v in dataclasses.asdict(red_config).items()
                                                    if k != "model"}},
                  "surrogate": {"kind": "surrogate", "mesh": args.mesh}}
        with tempfile.TemporaryDirectory() as tmp:
            tic = time.perf_counter()
            model_path = _identified_model(fem_table, Path(tmp))
            print(f"\npaper experiments, controller (10) on the FEM, its applied angles replayed "
                  f"open loop (identification {time.perf_counter() - tic:.0f} s)")
            for exp in EXPERIMENTS:
                result, _, wall = _closed_loop(exp, "proposed", fem_table, model_path)
                t = np.asarray(result.t, float) - float(result.t[0])
                u = np.asarray(result.u_applied, float)
                replays, walls = {}, {}
                for k, table in tables.items():
                    tic = time.perf_counter()
                    replays[k] = _replay(_experiment_scenario(exp, "proposed", table, model_path), t, u)
                    walls[k] = time.perf_counter() - tic
                n = len(t) - 1
                print(f"  {exp} ({t[-1]:.1f} s in {n} steps, FEM range "
                      f"{error_figures(replays['FEM'], replays['FEM'])['range_mm']:.2f} mm)")
                for k in ("reduced", "surrogate"):
                    print(_row(k, error_figures(replays["FEM"], replays[k]), walls[k], n))

    print("\nspeed of the element-free plant, 10 s in 1000 steps of 10 ms")
    run = holdout_runs()[0]
    U = np.clip(np.array([run.angles(k * DT_S) for k in range(1001)]), -0.52, 1.47)
    plant = SurrogatePlant(SurrogatePlantConfig(mesh=args.mesh), model=sur)
    best = {"py": [np.inf, np.inf], "c": [np.inf, np.inf]}   # wall, CPU
    for _ in range(5):
        plant.reset(U[0])
        tic, cpu = time.perf_counter(), time.process_time()
        for u in U[1:]:
            plant.step(u, DT_S)
        best["py"] = [min(best["py"][0], time.perf_counter() - tic),
                      min(best["py"][1], time.process_time() - cpu)]
        plant.reset(U[0])
        kernel, state = plant.kernel(DT_S)
        out = np.empty((1000, 3))
        U1 = np.ascontiguousarray(U[1:])
        tic, cpu = time.perf_counter(), time.process_time()
        simulate(kernel, state, U1, DT_S, out)
        best["c"] = [min(best["c"][0], time.perf_counter() - tic),
                     min(best["c"][1], time.process_time() - cpu)]
    (w, c) = best["py"]
    print(f"  Python, one step at a time: {w * 1e3:.2f} ms wall ({1000 / w:.0f} steps/s), "
          f"{c * 1e3:.2f} ms CPU ({1000 / c:.0f} steps/s); goal 1e4 steps/s")
    (w, c) = best["c"]
    print(f"  compiled (one call):        {w * 1e3:.3f} ms wall ({10.0 / w:.0f} x real time), "
          f"{c * 1e3:.3f} ms CPU; goal 10 ms (1000 x)")
    print(f"\nload average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
