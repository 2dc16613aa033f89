"""Run every benchmark one after the other and keep their output.

    python benchmarks/run_all.py [--out benchmarks/latest.txt]

Each ``bench_*.py`` prints its own figures and the ratio to the comparison it names; this script
runs them in separate processes (so one's JIT caches and threads do not disturb another), prints
the machine they ran on first, and writes everything to the output file as it goes.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHMARKS = ["bench_differentiators.py", "bench_controller.py", "bench_closed_loop.py",
              "bench_fem_core.py", "bench_fem_tripod.py", "bench_reduced.py", "bench_robot_loop.py",
              "bench_engine.py", "bench_surrogate.py", "bench_gym.py"]


def machine_description() -> str:
    """CPU model, core count, memory, Python and NumPy versions, and the load when we start."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        mem_kb = int(next(line.split()[1] for line in Path("/proc/meminfo").read_text().splitlines()
                          if line.startswith("MemTotal")))
        mem = f"{mem_kb / 2**20:.0f} GiB"
    except (OSError, StopIteration, ValueError):
        mem = "unknown memory"
    import numpy
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"{cpu}, {os.cpu_count()} cores, {mem}; Python {platform.python_version()}, "
            f"NumPy {numpy.__version__}; load average {load:.2f} at start")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(HERE / "latest.txt"), help="output file")
    args = parser.parse_args(argv)
    failures = 0
    with open(args.out, "w", buffering=1) as out:
        def emit(text: str) -> None:
            print(text, flush=True)
            out.write(text + "\n")
        emit(f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} on {machine_description()}")
        for name in BENCHMARKS:
            emit(f"\n## {name}")
            start = time.perf_counter()
            proc = subprocess.run([sys.executable, str(HERE / name)], capture_output=True, text=True)
            emit(proc.stdout.rstrip())
            if proc.returncode:
                failures += 1
                emit(f"FAILED (exit {proc.returncode}):\n{proc.stderr.rstrip()}")
            emit(f"({time.perf_counter() - start:.0f} s)")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
