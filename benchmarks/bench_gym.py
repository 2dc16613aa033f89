"""Benchmark of the Gymnasium environments: env steps per second, beside SofaGym's tripod.

    python benchmarks/bench_gym.py                      # nominal and element-free plants
    python benchmarks/bench_gym.py --plants nominal surrogate reduced fem --steps 20000

Each plant's ``softtripod/TripodTrack-v0`` is made with ``gymnasium.make`` (the wrappers a user
gets) and stepped with random actions, resetting when an episode ends (10 s = 1200 steps, so the
resets' cost is included); one env step is one 8.33 ms frame period of the kit (10 servo and plant
steps, one motion-capture frame). Printed: steps per second of wall time and of CPU time
(``time.process_time``, which a loaded shared machine disturbs less), the real-time factor
(simulated over wall time), and the same for the unwrapped env and for 8 envs in
``gymnasium.make_vec`` (sync). The comparison is SofaGym's tripod scene, run side by side only if
it is installed (it is not here): its logged median of 18.5 ms of wall time per 10 ms SOFA step
(about 54 steps/s, 0.54 x real time, NOTES.md) is the figure quoted beside ours.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

#: SofaGym's tripod: median wall time per 10 ms step, s (NOTES.md).
SOFAGYM_STEP_S = 0.0185
SOFAGYM_DT_S = 0.01


def _run(env, actions) -> tuple[float, float, int]:
    env.reset(seed=0)
    for a in actions[:50]:              # compile and warm up
        env.step(a)
    env.reset(seed=1)
    wall, cpu = time.perf_counter(), time.process_time()
    for a in actions:
        *_, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return time.perf_counter() - wall, time.process_time() - cpu, len(actions)


def _run_vec(envs, actions) -> tuple[float, float, int]:
    n = envs.num_envs
    envs.reset(seed=0)
    batch = np.repeat(actions[:, None, :], n, axis=1)
    for a in batch[:20]:
        envs.step(a)
    wall, cpu = time.perf_counter(), time.process_time()
    for a in batch:
        envs.step(a)            # the sync vector env resets ended sub-envs itself
    return time.perf_counter() - wall, time.process_time() - cpu, len(batch) * n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--plants", nargs="+", default=["nominal", "surrogate"],
                        choices=["nominal", "surrogate", "reduced", "fem"])
    parser.add_argument("--steps", type=int, default=50000, help="env steps per measurement")
    args = parser.parse_args()
    import gymnasium as gym

    import softtripod.gym  # noqa: F401

    print(f"load average at start: {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)")
    sofa_rate = 1.0 / SOFAGYM_STEP_S
    print(f"SofaGym tripod (NOTES.md, not run here): {sofa_rate:.0f} steps/s of 10 ms, "
          f"{SOFAGYM_DT_S / SOFAGYM_STEP_S:.2f} x real time")
    rng = np.random.default_rng(0)
    for plant in args.plants:
        steps = args.steps if plant in ("nominal", "surrogate") else min(args.steps, 200)
        actions = rng.uniform(-1.0, 1.0, (steps, 3)).astype(np.float32)
        env = gym.make("softtripod/TripodTrack-v0", plant=plant)
        period = env.unwrapped.period_s
        print(f"\nplant {plant}: {steps} steps of {period * 1e3:.2f} ms")
        for label, e in (("gymnasium.make", env), ("unwrapped", env.unwrapped)):
            wall, cpu, n = _run(e, actions)
            print(f"  {label:>15}: {n / wall:10.0f} steps/s wall ({wall / n * 1e6:7.2f} us), "
                  f"{n / cpu:10.0f} steps/s CPU ({cpu / n * 1e6:7.2f} us); "
                  f"{n * period / wall:8.0f} x real time; "
                  f"{(n / wall) / sofa_rate:8.0f} x SofaGym's steps/s, "
                  f"{(n * period / wall) / (SOFAGYM_DT_S / SOFAGYM_STEP_S):8.0f} x its real-time factor")
        if plant in ("nominal", "surrogate"):
            envs = gym.make_vec("softtripod/TripodTrack-v0", num_envs=8, vectorization_mode="sync",
                                plant=plant)
            wall, cpu, n = _run_vec(envs, actions[: steps // 8])
            print(f"  {'make_vec (8)':>15}: {n / wall:10.0f} steps/s wall ({wall / n * 1e6:7.2f} us), "
                  f"{n / cpu:10.0f} steps/s CPU ({cpu / n * 1e6:7.2f} us)")
            envs.close()
        env.close()
    print(f"\nload average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
