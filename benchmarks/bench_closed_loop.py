"""Benchmark: a 10 s closed loop at 1 kHz on the nominal plant, three ways, side by side.

1. ``run_closed_loop`` (its compiled engine: the components' kernels composed in one loop);
2. ``run_closed_loop(engine="python")`` (the same kernels stepped from Python, the engine of a
   plant without a kernel such as the FEM plant), for information;
3. the same loop written as a discrete-time ``control.NonlinearIOSystem`` and simulated with
   python-control's ``input_output_response`` (the comparison named by the goal: >= 300x).

The loop: synthetic 3 Hz nominal plant with mismatch and a cubic spring (RK4, one 1 ms sub-step),
SG90 servo model (whole degrees, dead band, lag, rate limit), motion capture at 1 kHz with 5 ms
latency and 0.05 mm marker noise, the compensating controller (9)-(10) with a high-gain
differentiator (explicit Euler), updating on every frame; from 15 deg on every arm, a 10 mm step
down on y at 0.5 s (positive angles lower P), inside the 0..60 deg working range. The
python-control version re-implements every part in NumPy, fed the same noise draws, and its true P
is compared with the compiled loop's (max difference printed). Timings: median of repeated runs
(time.perf_counter_ns); the machine may be loaded, so read the ratio rather than the absolute times.

Run: ``python benchmarks/bench_closed_loop.py``.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

import control
from softtripod.control.factory import build_controller
from softtripod.model.angles import quantize_u
from softtripod.simulation.mocap import MotionCapture, MotionCaptureConfig
from softtripod.simulation.nominal_plant import NominalPlant, synthetic_model
from softtripod.simulation.references import StepReference
from softtripod.simulation.runner import run_closed_loop
from softtripod.simulation.servo import ServoConfig
from softtripod.simulation.uncertainty import UncertaintyConfig

DURATION_S, DT, LATENCY_STEPS = 10.0, 1e-3, 5
MODEL = synthetic_model(lift_mm_per_rad=15.0, radial_mm_per_rad=24.0)   # as the shipped examples
UNC = UncertaintyConfig(stiffness_scale=1.1, damping_scale=0.7, input_scale=(0.95, 1.05, 1.0),
                        cubic_stiffness_per_s2_mm2=0.1)
SERVO = ServoConfig()
MOCAP = MotionCaptureConfig(rate_hz=1000.0, latency_s=LATENCY_STEPS * DT, noise_mm=0.05, seed=7)
U0 = np.zeros(3)                                    # the kit's rest pose (model.angles)
# the paper's form of the law (input_aware false, d_hat filtered), which the NumPy twin implements
TABLE = {"kind": "proposed", "Kp": 400.0, "Kd": 40.0, "d_filter_s": 0.03, "input_aware": False,
         "u_min": SERVO.u_min, "u_max": SERVO.u_max,
         "differentiator": {"method": "high-gain", "epsilon": 0.004, "scheme": "euler"}}


def parts():
    plant = NominalPlant(MODEL, UNC, internal_dt=DT)
    controller = build_controller(TABLE, MODEL, 1.0 / DT)
    P0 = plant.reset(U0)
    ref = StepReference([(0.5, P0 + [0.0, -10.0, 0.0])], initial_mm=P0)
    return plant, controller, ref


# ---- the same loop for python-control: NumPy parts -----------------------------------------
def servo_np(angle, command):
    """Clamp, the boards' whole-degree grid (quantize_u), then exact rate-limited first-order lag
    with dead band (as the model)."""
    rate, tau, band = SERVO.rate_max_rad_s, SERVO.time_constant_s, SERVO.dead_band_rad
    target = quantize_u(np.clip(command, SERVO.u_min, SERVO.u_max))
    out = angle.copy()
    for i in range(3):
        e = target[i] - angle[i]
        mag = abs(e)
        if mag <= band:
            continue
        remaining = DT
        if mag > rate * tau:
            t_sat = (mag - rate * tau) / rate
            if t_sat >= remaining:
                mag, remaining = mag - rate * remaining, 0.0
            else:
                mag, remaining = rate * tau, remaining - t_sat
        if remaining > 0:
            mag *= np.exp(-remaining / tau)
        out[i] = target[i] - np.sign(e) * max(mag, band)
    return out


def plant_np(x, t, u_start, u_end, A_v, A_p, B, k3):
    """One RK4 step of 1 ms of the true plant, u linear over the step."""
    def f(tt, s, frac):
        u = u_start + frac * (u_end - u_start)
        P, V = s[:3], s[3:]
        return np.concatenate([V, A_v @ V + A_p @ P + B @ u - k3 * P ** 3])
    h = DT
    k1 = f(t, x, 0.0)
    k2 = f(t + h / 2, x + h / 2 * k1, 0.5)
    k3_ = f(t + h / 2, x + h / 2 * k2, 0.5)
    k4 = f(t + h, x + h * k3_, 1.0)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3_ + k4)


def python_control_system(controller, ref):
    A_v, A_p, B = UNC.true_matrices(MODEL)
    k3 = UNC.cubic_stiffness_per_s2_mm2
    Am, Av, Bm, Binv = MODEL.A_p, MODEL.A_v, MODEL.B, MODEL.B_inv
    diff = controller.differentiator
    diff.reset(np.zeros(3))     # its fitted gains_ (the controller resets it again)
    k = np.asarray(diff.gains_, float)
    kp, kd, tau_d = float(TABLE["Kp"]), float(TABLE["Kd"]), float(TABLE["d_filter_s"])
    n_buf = LATENCY_STEPS + 1
    # state: x(6) | servo angle(3) | command(3) | z(9) | y_prev(3) | d filter(3) | started(1)
    #        | measurement buffer(3 n_buf) | applied-angle buffer(3 n_buf)
    sl = {"x": slice(0, 6), "ang": slice(6, 9), "cmd": slice(9, 12), "z": slice(12, 21),
          "yp": slice(21, 24), "df": slice(24, 27), "st": 27}
    mb = slice(28, 28 + 3 * n_buf)
    ab = slice(28 + 3 * n_buf, 28 + 6 * n_buf)
    n_states = 28 + 6 * n_buf

    def update(t, s, noise, params):
        s = s.copy()
        n = int(round(t / DT))
        x, ang, cmd = s[sl["x"]], s[sl["ang"]], s[sl["cmd"]].copy()
        meas = s[mb].reshape(n_buf, 3)
        angs = s[ab].reshape(n_buf, 3)
        meas = np.vstack([meas[1:], x[:3] + noise])         # capture now
        angs = np.vstack([angs[1:], ang])                     # applied angle now
        if n >= LATENCY_STEPS:                               # frame n - L is delivered
            y, ua, t_cap = meas[0], angs[0], (n - LATENCY_STEPS) * DT
            r = ref.evaluate(t_cap)
            z = s[sl["z"]].reshape(3, 3)
            if s[sl["st"]] == 0:
                z = np.array([y, np.zeros(3), np.zeros(3)])
                s[sl["yp"]] = y
                s[sl["df"]] = -Am @ y - Bm @ ua
                s[sl["st"]] = 1
            else:
                sigma = z[0] - s[sl["yp"]]
                z = np.array([z[0] + DT * z[1], z[1] + DT * z[2], z[2]]) - DT * k[:, None] * sigma
                s[sl["yp"]] = y
                d_hat = z[2] - Am @ z[0] - Av @ z[1] - Bm @ ua
                df = s[sl["df"]] + DT / (tau_d + DT) * (d_hat - s[sl["df"]])
                s[sl["df"]] = df
                v = -df - (Am @ z[0] + Av @ z[1]) + r[2] + kp * (r[0] - z[0]) + kd * (r[1] - z[1])
                cmd = np.clip(Binv @ v, SERVO.u_min, SERVO.u_max)
            s[sl["z"]] = z.ravel()
        new_ang = servo_np(ang, cmd)
        s[sl["x"]] = plant_np(x, t, ang, new_ang, A_v, A_p, B, k3)
        s[sl["ang"]], s[sl["cmd"]] = new_ang, cmd
        s[mb], s[ab] = meas.ravel(), angs.ravel()
        return s

    sys = control.NonlinearIOSystem(update, lambda t, s, u, p: s[:3], inputs=3, outputs=3,
                                    states=n_states, dt=DT, name="closed_loop")
    return sys, n_states, sl


def run_python_control(prebuilt=None):
    plant, controller, ref = parts() if prebuilt is None else prebuilt
    sys, n_states, sl = python_control_system(controller, ref)
    n = int(round(DURATION_S / DT))
    mocap = MotionCapture(MOCAP)
    mocap.reset()
    _, noise = mocap.draw(n + 1)
    x0 = np.zeros(n_states)
    x0[:3] = plant.position
    x0[6:9] = U0
    x0[9:12] = U0
    T = np.arange(n + 1) * DT
    resp = control.input_output_response(sys, T, noise.T, x0)
    return T, np.asarray(resp.outputs).T


# u_applied is the servo's own angle at the capture (u_feedback "true"), as in the NumPy twin
def run_fast(prebuilt=None):
    plant, controller, ref = parts() if prebuilt is None else prebuilt
    return run_closed_loop(plant, controller, ref, DURATION_S, servo=SERVO, mocap=MOCAP, dt_s=DT,
                           u0=U0, u_feedback="true")


def run_general(prebuilt=None):
    plant, controller, ref = parts() if prebuilt is None else prebuilt
    return run_closed_loop(plant, controller, ref, DURATION_S, servo=SERVO, mocap=MOCAP, dt_s=DT,
                           u0=U0, u_feedback="true", engine="python")


def timings_ns(fn, repeats: int) -> list[int]:
    """Wall times of ``fn(parts)`` over ``repeats`` runs; the parts (plant, controller, reference)
    are built before each timing, so only the simulation is measured."""
    times = []
    for _ in range(repeats):
        prebuilt = parts()
        t0 = time.perf_counter_ns()
        fn(prebuilt)
        times.append(time.perf_counter_ns() - t0)
    return times


def main() -> None:
    fast = run_fast()                      # compile / load the numba cache outside the timings
    assert fast.meta["engine"] == "compiled"
    T, P_pc = run_python_control()
    general = run_general()
    rows = np.round(fast.t / DT).astype(int)
    diff_pc = np.abs(P_pc[rows] - fast.P_true).max()
    diff_general = np.abs(general.P_true - fast.P_true).max()
    # interleaved so that the machine's load affects every method alike
    fast_t, general_t, pc_t = [], [], []
    for _ in range(3):
        fast_t += timings_ns(run_fast, 7)
        general_t += timings_ns(run_general, 1)
        pc_t += timings_ns(run_python_control, 1)
    t_fast, t_general, t_pc = (statistics.median(v) for v in (fast_t, general_t, pc_t))
    m = fast.metrics(band_mm=0.5)
    print(f"closed loop: {DURATION_S:.0f} s at {1 / DT:.0f} Hz, {len(fast)} controller updates, "
          f"10 mm step settles in {m['settling_time_s']:.3f} s")
    print(f"run_closed_loop (compiled engine):        {t_fast / 1e6:10.2f} ms  (median of 21)")
    print(f"run_closed_loop(engine='python'):         {t_general / 1e6:10.2f} ms  (median of 3)")
    print(f"python-control input_output_response:    {t_pc / 1e6:10.2f} ms  (median of 3)")
    print(f"ratio python-control / compiled: {t_pc / t_fast:8.1f}x   (medians; goal >= 300x)")
    print(f"  best runs: compiled {min(fast_t) / 1e6:.2f} ms, python-control {min(pc_t) / 1e6:.2f} ms, "
          f"ratio {min(pc_t) / min(fast_t):.1f}x")
    print(f"ratio python engine / compiled: {t_general / t_fast:8.1f}x")
    print(f"max |P_true difference| compiled vs python-control: {diff_pc:.3e} mm")
    print(f"max |P_true difference| compiled vs python engine: {diff_general:.3e} mm")


if __name__ == "__main__":
    main()
