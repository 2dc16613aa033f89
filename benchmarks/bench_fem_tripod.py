"""Benchmark of the FEM tripod plant, and its time-step and mesh convergence studies.

    python benchmarks/bench_fem_tripod.py                 # speed, time split, memory
    python benchmarks/bench_fem_tripod.py --convergence   # the studies of docs/fem_convergence.md
    python benchmarks/bench_fem_tripod.py --physics --levels coarse   # default vs nodal pressure, contact

The static workspace of docs/fem.md is ``benchmarks/bench_fem_workspace.py``.

Angles u are rad from the assembled kit's rest pose (:mod:`softtripod.model.angles`; positive
lifts an arm and raises P). Speed: the plant follows a 1 Hz sinusoid of the servo angles about
the rest pose (0 +- 6 deg, phase-shifted per servo) in
10 ms control steps, with internal FEM steps of 10 ms and 1 ms, on the coarse, medium and
fine meshes. Each figure is the median over repetitions of the wall time per 10 ms of simulated
time, measured with ``time.perf_counter_ns``; the real-time factor is 10 ms divided by it. The
comparison named is SOFA's own tripod simulation: 18.5 ms per 10 ms step on its 235-node mesh
(NOTES.md), i.e. 0.54 x real time; the ratio printed is SOFA's time over ours. The goals of the
issue: coarse >= 20 x real time, medium >= 5 x at 10 ms.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the goals are stated

import argparse  # noqa: E402
import math  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402

import numpy as np  # noqa: E402

from softtripod.errors import SimulationDiverged  # noqa: E402
from softtripod.fem.condensation import condense_details  # noqa: E402
from softtripod.fem.geometry import TripodGeometry  # noqa: E402
from softtripod.fem.meshing import generate_tripod_mesh  # noqa: E402
from softtripod.fem.tripod import Tripod  # noqa: E402
from softtripod.fem.workspace import StaticSolver  # noqa: E402
from softtripod.simulation.fem_plant import FemPlantConfig, FemTripodPlant  # noqa: E402

SOFA_MS_PER_10MS = 18.5
CONTROL_DT_S = 0.01
#: The working point, deg on all arms (the condensation's default operating point).
WORKING_DEG = 0.0


def _angles(t: float) -> np.ndarray:
    phase = np.array([0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0])
    return np.radians(WORKING_DEG + 6.0 * np.sin(2.0 * math.pi * 1.0 * t + phase))


def _factor_bytes(integrator) -> int:
    """Memory of the integrator's factorised Newton matrix, bytes (0 if it cannot be read).

    Reads the FEM core's private factor object: a SuperLU (L and U entries, 8-byte values and
    4-byte indices) or a dense band (its array).
    """
    factor = getattr(integrator, "_lu", None)
    if factor is None:
        return 0
    if hasattr(factor, "L") and hasattr(factor, "U"):
        return int((factor.L.nnz + factor.U.nnz) * 12)
    band = getattr(factor, "_factor", None)
    return int(band.nbytes) if isinstance(band, np.ndarray) else 0


def bench_speed(level: str, internal_dt_s: float, steps: int, repeats: int,
                law: str = "neo-hookean", **physics) -> dict:
    """Median wall time per 10 ms control step, the split of the time and memory figures.

    ``physics``: further FemPlantConfig keys (formulation, poisson, contact).
    """
    plant = FemTripodPlant(FemPlantConfig(mesh=level, internal_dt_s=internal_dt_s, law=law,
                                          **physics))
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()
    plant.reset(_angles(0.0))
    for k in range(1, 51):                                # warm-up: numba, first factorisations
        plant.step(_angles(k * CONTROL_DT_S), CONTROL_DT_S)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    times = []
    integ0 = plant.integrator.stats
    split0 = dict(force=integ0.force_s, assembly=integ0.assembly_s, factor=integ0.factor_s,
                  solve=integ0.solve_s, other=integ0.other_s, **{k: v for k, v in plant.step_times_s.items()})
    newton0, fact0, steps0 = integ0.newton_iterations, integ0.factorizations, integ0.steps
    k = 51
    for _ in range(repeats):
        for _ in range(steps):
            u = _angles(k * CONTROL_DT_S)
            t0 = time.perf_counter_ns()
            plant.step(u, CONTROL_DT_S)
            times.append(time.perf_counter_ns() - t0)
            k += 1
    s = plant.integrator.stats
    n = len(times)
    split = dict(force=s.force_s, assembly=s.assembly_s, factor=s.factor_s, solve=s.solve_s,
                 other=s.other_s, **plant.step_times_s)
    per_step = {key: (split[key] - split0[key]) / n * 1e3 for key in split}
    lu_bytes = _factor_bytes(plant.integrator)
    return {
        "level": level, "nodes": plant.mesh.n_nodes, "tets": plant.mesh.n_tets,
        "internal_dt_ms": internal_dt_s * 1e3,
        "median_ms": statistics.median(times) / 1e6, "p90_ms": float(np.percentile(times, 90)) / 1e6,
        "mean_ms": float(np.mean(times)) / 1e6,
        "newton_per_internal_step": (s.newton_iterations - newton0) / max(s.steps - steps0, 1),
        "factorizations": s.factorizations - fact0, "internal_steps": s.steps - steps0,
        "halvings": plant.substep_halvings, "split_ms": per_step,
        "traced_peak_mb": peak / 1e6, "maxrss_growth_mb": (rss1 - rss0) / 1024.0,
        "lu_mb": lu_bytes / 1e6,
    }


#: The opt-in physics compared by ``--physics`` (docs/fem.md), with the default first.
PHYSICS_VARIANTS = (("standard, nu 0.45 (default)", {}),
                    ("standard + contact", {"contact": True}),
                    ("nodal pressure, nu 0.499", {"formulation": "nodal-pressure",
                                                  "poisson": 0.499}),
                    ("nodal pressure, nu 0.499 + contact", {"formulation": "nodal-pressure",
                                                            "poisson": 0.499, "contact": True}))


def run_physics(args) -> None:
    """The default plant against the opt-in physics, side by side, 10 ms internal steps."""
    print(f"FEM tripod plant, 10 ms control and internal steps, median of {args.repeats} x "
          f"{args.steps} steps; ratio to the default physics of the same mesh, same run\n")
    print(f"{'mesh':>7} {'physics':<36} {'ms/10ms':>8} {'p90':>7} {'mean':>7} {'ratio':>6} "
          f"{'newton':>6} {'refac':>5}")
    for level in args.levels:
        base = None
        for name, physics in PHYSICS_VARIANTS:
            r = bench_speed(level, 0.01, args.steps, args.repeats, args.law, **physics)
            base = r["median_ms"] if base is None else base
            print(f"{level:>7} {name:<36} {r['median_ms']:>8.3f} {r['p90_ms']:>7.2f} "
                  f"{r['mean_ms']:>7.2f} {r['median_ms'] / base:>6.2f} "
                  f"{r['newton_per_internal_step']:>6.2f} {r['factorizations']:>5d}", flush=True)


def run_speed(args) -> None:
    print(f"FEM tripod plant ({args.law}), 10 ms control steps, median of {args.repeats} x "
          f"{args.steps} steps")
    print(f"comparison: SOFA tripod, {SOFA_MS_PER_10MS} ms per 10 ms step on 235 nodes "
          f"({10.0 / SOFA_MS_PER_10MS:.2f} x real time)\n")
    header = (f"{'mesh':>7} {'nodes':>5} {'tets':>5} {'dt':>5} {'ms/10ms':>8} {'p90':>6} "
              f"{'x real':>7} {'vs SOFA':>8} {'newton':>6} {'refac':>5}")
    print(header)
    results = []
    for level in args.levels:
        for dt in (0.01, 0.001):
            r = bench_speed(level, dt, args.steps if dt == 0.01 else max(args.steps // 4, 10),
                            args.repeats, args.law)
            results.append(r)
            rt = 10.0 / r["median_ms"]
            print(f"{level:>7} {r['nodes']:>5} {r['tets']:>5} {r['internal_dt_ms']:>4.0f}ms "
                  f"{r['median_ms']:>8.3f} {r['p90_ms']:>6.2f} {rt:>6.1f}x "
                  f"{SOFA_MS_PER_10MS / r['median_ms']:>7.1f}x {r['newton_per_internal_step']:>6.2f} "
                  f"{r['factorizations']:>5d}")
    print("\ntime per 10 ms step split into its parts, ms (integrator: force, assembly, factor, "
          "solve, other; plant: actuation = clamp positions and loads, output = markers and P)")
    for r in results:
        sp = r["split_ms"]
        print(f"{r['level']:>7} {r['internal_dt_ms']:>4.0f}ms  force {sp['force']:.3f}  "
              f"assembly {sp['assembly']:.3f}  factor {sp['factor']:.3f}  solve {sp['solve']:.3f}  "
              f"other {sp['other']:.3f}  | actuation {sp['actuation']:.3f}  output {sp['output']:.3f}")
    print("\nmemory: peak traced by tracemalloc over setup + 50 steps, growth of the max RSS, "
          "size of the factorised Newton matrix")
    for r in results:
        print(f"{r['level']:>7} {r['internal_dt_ms']:>4.0f}ms  traced peak {r['traced_peak_mb']:.1f} MB  "
              f"RSS growth {r['maxrss_growth_mb']:.1f} MB  factor {r['lu_mb']:.2f} MB")


#: The steps of the time-step study, deg from the rest pose: all arms 0 -> 4 (P rises), arm 1
#: 0 -> 4 (P moves sideways, away from motor 1).
STEPS_DEG = {"all arms 0 -> 4 deg": ((0.0, 0.0, 0.0), (4.0, 4.0, 4.0)),
             "arm 1 0 -> 4 deg": ((0.0, 0.0, 0.0), (4.0, 0.0, 0.0))}


def _step_response(internal_dt_s: float, integrator: str, damping: float, level: str = "coarse",
                   duration_s: float = 0.5, call_dt_s: float = 0.01,
                   step: str = "all arms 0 -> 4 deg") -> np.ndarray:
    u0, u1 = (np.radians(a) for a in STEPS_DEG[step])
    plant = FemTripodPlant(FemPlantConfig(mesh=level, internal_dt_s=internal_dt_s,
                                          integrator=integrator, damping=damping))
    P = [plant.reset(u0)]
    # 4 deg at the SG90's ~545 deg/s take 7 ms: the ramp fits in the first 10 ms control step.
    ramp = max(1, int(round(math.radians(4.0) / math.radians(545.0) / call_dt_s)))
    for k in range(1, int(round(duration_s / call_dt_s)) + 1):
        P.append(plant.step(u0 + (u1 - u0) * min(1.0, k / ramp), call_dt_s))
    return np.array(P), plant.substep_halvings


def _reach_towards_motor_1(solver, P0) -> tuple[float, np.ndarray]:
    """|P_x - P0_x| with arm 1 at the lower limit and arms 2, 3 equal, solved for P_y = P0_y."""
    from softtripod.model.angles import U_MIN_RAD

    def height(s):
        return solver.P([U_MIN_RAD, s, s])

    a, b = 0.0, 0.8
    fa, fb = height(a)[1] - P0[1], height(b)[1] - P0[1]
    for _ in range(12):                      # secant on a smooth monotone function
        s = b - fb * (b - a) / (fb - fa)
        P = height(s)
        a, fa, b, fb = b, fb, s, P[1] - P0[1]
        if abs(fb) < 1e-3:
            break
    return abs(P[0] - P0[0]), P


def run_convergence(args) -> None:
    print("time-step study: P(t) after a step of all three servos from 0 to 4 deg (P rises), "
          "and of servo 1 from 0 to 4 deg (the others at 0; P moves sideways), at the servo's "
          "speed (within the first 10 ms), sampled every 10 ms for 0.5 s, coarse mesh")
    print("change = max_t |P_dt(t) - P_dt/2(t)| / max_t |P_dt/2(t) - P(0)|\n")
    dts = [0.01, 0.005, 0.0025, 0.00125, 0.000625]
    cases = [] if args.skip_time_step else [
        (step, damping, integrator) for step in STEPS_DEG for damping in (0.01, 0.002)
        for integrator in ("implicit-euler", "newmark")]
    for step, damping, integrator in cases:
        if args.quick and (damping != 0.01 or integrator != "implicit-euler"):
            continue
        responses = {dt: _step_response(dt, integrator, damping, step=step) for dt in dts}
        for a, b in zip(dts[:-1], dts[1:]):
            ref = responses[b][0]
            amp = np.abs(ref - ref[0]).max()
            change = np.abs(responses[a][0] - ref).max() / amp
            late = np.abs(responses[a][0][5:] - ref[5:]).max() / amp
            print(f"[{step}] damping {damping:5.3f} s {integrator:>15}  dt {a * 1e3:6.3f} ms vs "
                  f"{b * 1e3:6.3f} ms: change {100 * change:6.2f} % (after 50 ms "
                  f"{100 * late:5.2f} %), amplitude {amp:.3f} mm, abs {np.abs(responses[a][0] - ref).max():.4f} mm, "
                  f"halved steps {responses[a][1]}", flush=True)
    if args.skip_mesh:
        return
    from softtripod.model.angles import U_MAX_RAD, U_MIN_RAD
    print("\nmesh study at the rest pose (u = 0): P0, the static gain dP/du of the condensed "
          "model (mm/rad), its first natural frequency, P_y at equal angles on the range's limits, "
          "and the reach from P0 towards motor 1 at the rest height")
    g = TripodGeometry()
    meshes = [(level, None) for level in args.levels]
    if args.reference:
        meshes += [("ref 3.5mm/5", (3.5, 5))]
    for name, spec in meshes:
        t0 = time.perf_counter()
        tripod = (Tripod(level=name) if spec is None
                  else Tripod(mesh=generate_tripod_mesh(g, spec[0], spec[1])))
        c = condense_details(tripod)
        S = c.static_gain
        solver = StaticSolver(tripod)
        lo, hi = solver.P([U_MIN_RAD] * 3), solver.P([U_MAX_RAD] * 3)
        reach, _ = _reach_towards_motor_1(solver, c.P0)
        print(f"{name:>12} {tripod.n_nodes:>6} nodes {tripod.mesh.n_tets:>6} tets: P0 "
              f"({c.P0[0]:.2f}, {c.P0[1]:.2f}, {c.P0[2]:.2f}) mm, f1 {c.natural_frequencies_hz()[0]:.1f} Hz, "
              f"P_y {lo[1]:.2f} .. {hi[1]:.2f} mm, reach to motor 1 {reach:.2f} mm "
              f"({time.perf_counter() - t0:.0f} s)")
        for row, axis in enumerate("xyz"):
            print(f"{'':>14} dP{axis}/du = " + ", ".join(f"{v:+8.3f}" for v in S[row])
                  + " mm/rad = " + ", ".join(f"{v:+7.4f}" for v in S[row] / math.degrees(1.0))
                  + " mm/deg", flush=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--convergence", action="store_true", help="run the convergence studies")
    parser.add_argument("--reference", action="store_true",
                        help="with --convergence: add two finer reference meshes (slow)")
    parser.add_argument("--quick", action="store_true",
                        help="with --convergence: only the default damping and integrator")
    parser.add_argument("--skip-mesh", action="store_true",
                        help="with --convergence: only the time-step study")
    parser.add_argument("--skip-time-step", action="store_true",
                        help="with --convergence: only the mesh study")
    parser.add_argument("--levels", nargs="+", default=["coarse", "medium", "fine"],
                        help="meshes of the speed benchmark and of the mesh study")
    parser.add_argument("--law", choices=("neo-hookean", "corotational"), default="neo-hookean",
                        help="constitutive law (the plant's default is neo-hookean)")
    parser.add_argument("--steps", type=int, default=200, help="control steps per repetition")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--physics", action="store_true",
                        help="the default plant against nodal-pressure elements and contact")
    args = parser.parse_args(argv)
    if args.convergence:
        run_convergence(args)
    elif args.physics:
        run_physics(args)
    else:
        run_speed(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
