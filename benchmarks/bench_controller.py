"""Benchmark: one controller step from Python (differentiator + estimator + law), median of many.

Goal: at most 5 us per step of the proposed controller. Printed for each controller: the median
step time, and its ratio to the goal; for the proposed controller also the differentiator's own
step from Python, measured side by side in the same run (the controller calls the
differentiator's kernel from inside its own kernel: one call from Python per step).

Run: python benchmarks/bench_controller.py
"""

from __future__ import annotations

import time

import numpy as np

from softtripod.control import (ADRCController, CompensatingController, PIDController,
                                SlidingModeController, adrc_gains, gains_from_settling,
                                pid_gains_from_settling, smc_gains)
from softtripod.estimation import LevantDifferentiator
from softtripod.model.nominal import NominalModel

GOAL_US = 5.0
DT = 1e-3
STEPS = 20000
WARMUP = 2000


def _median_step_us(step, n=STEPS) -> float:
    times = np.empty(n)
    clock = time.perf_counter_ns
    for k in range(WARMUP):
        step(k)
    for k in range(n):
        t0 = clock()
        step(WARMUP + k)
        times[k] = clock() - t0
    return float(np.median(times)) / 1000.0


def _signals(n):
    t = (np.arange(n) + 1) * DT
    y = np.stack([10 * np.sin(0.5 * t) - 10, 10 * np.cos(0.6 * t) + 20, 10 * np.sin(0.8 * t) + 10], 1)
    ref = np.zeros((3, 3))
    return t, np.ascontiguousarray(y), ref, np.zeros(3)


def main() -> None:
    model = NominalModel.paper()
    kp, kd = gains_from_settling(0.4, 1.0)
    n = STEPS + WARMUP
    t, y, ref, ua = _signals(n + 1)

    def levant():
        return LevantDifferentiator(order=2, L=1e4, scheme="exact", dt=DT)

    g_pid = pid_gains_from_settling(1.0)
    g_smc = smc_gains(0.4, 200.0, 0.1)
    g_adrc = adrc_gains(0.4)
    limits = {"u_min": -1.0, "u_max": 2.0, "rate_max": 10.0}
    controllers = {
        "proposed (Levant exact + (9) + (10), input-aware)": CompensatingController(
            model, levant(), kp, kd, **limits),
        "proposed, paper form (d_hat filter)": CompensatingController(
            model, levant(), kp, kd, input_aware=False, d_filter_s=0.03, **limits),
        "pid": PIDController(model, g_pid["Kp"], g_pid["Ki"], g_pid["Kd"], g_pid["tau_f"], **limits),
        "smc (Levant exact)": SlidingModeController(model, levant(), g_smc["lam"], g_smc["K"],
                                                    g_smc["phi"], **limits),
        "adrc (ESO)": ADRCController(model, g_adrc["Kp"], g_adrc["Kd"],
                                     g_adrc["observer_bandwidth_rad_s"], **limits),
    }
    diff = levant()
    diff.reset(y[0], 0.0)
    diff_us = _median_step_us(lambda k: diff.step(y[k + 1], t[k]))
    print(f"{'differentiator alone (Levant order 2, exact)':48s} {diff_us:7.2f} us")
    print(f"{'controller step':48s} {'median':>7s}      ratio to {GOAL_US:g} us goal")
    for name, c in controllers.items():
        c.reset(y[0], 0.0, np.zeros(3))
        us = _median_step_us(lambda k, c=c: c.step(y[k + 1], t[k], ref, ua))
        print(f"{name:48s} {us:7.2f} us   x{us / GOAL_US:5.2f}")
    # Batch path: replay of a 20 000-sample record, per sample, against stepping the same record.
    fresh = CompensatingController(model, levant(), kp, kd, **limits)
    refs = np.zeros((n, 3, 3))
    U = np.zeros((n, 3))
    reps = []
    for _ in range(5):
        fresh.reset(y[0], 0.0, np.zeros(3))
        t0 = time.perf_counter_ns()
        fresh.replay(y[1:], t[:n], refs, U)
        reps.append((time.perf_counter_ns() - t0) / n / 1000.0)
    rep = float(np.median(reps))
    step_us = _median_step_us(lambda k: fresh.step(y[k + 1], t[k] + 200.0, ref, ua))
    print(f"{'proposed replay (batch), per sample':48s} {rep:7.2f} us   x{rep / GOAL_US:5.2f}"
          f"   ({step_us / rep:.1f} x faster than step)")


if __name__ == "__main__":
    main()
