#!/usr/bin/env python3
"""Mutants of the package's cores, each of which the test suite must catch.

Each mutant is one small source edit of the kind that slips through review (a sign, a dropped
term, an off-by-one byte, a unit, a wrong coefficient) and names the tests that must fail on it.
For each mutant in turn the script

1. applies the edit to a private copy of the repository (``src``, ``tests``, ``docs``, the
   README and ``pyproject.toml`` in a temporary folder: the checkout is never written to, so an
   interrupted run cannot leave a mutated source behind),
2. runs the mutant's tests against the copy (``PYTHONPATH`` puts the copy's ``src`` first; the
   script checks that the copy's package is the one imported), with numba's cache in a private
   folder, keyed below it by the kernels' sources (``softtripod._numba_cache``), so every kernel
   the tests call is compiled from the mutated file (a mutant outside the kernels' sources reuses
   kernels compiled for an earlier mutant: they are the unmutated ones),
3. reads the JUnit report: the mutant is *caught* only when at least one of its tests failed on
   an assertion (``AssertionError``, or ``pytest.raises``/``pytest.fail`` failing). A mutant whose
   tests only crash (an exception other than an assertion, a collection error) or pass *survives*,
4. restores the copy's file.

Exit status: 0 when every selected mutant is caught, 1 when one survives, 2 on a usage error or a
mutant whose edit no longer applies (its ``old`` text is not found exactly once: update the
mutant with the code). Run from the repository root (about 8-12 min on 2 cores for all)::

    python .ci/mutants.py                # all mutants
    python .ci/mutants.py --list         # the table of mutants and their tests
    python .ci/mutants.py eq9-bu-sign    # some, by name
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PKG = "src/softtripod"
#: What a test run needs from the checkout (the package's scenarios live inside src).
COPIED = ("src", "tests", "docs", "README.md", "pyproject.toml")
#: Per-mutant wall-clock limit, s.
TIMEOUT_S = 300


@dataclasses.dataclass(frozen=True)
class Mutant:
    name: str
    path: str          # relative to src/softtripod
    old: str           # exact text, found exactly once
    new: str
    what: str          # the bug, in words
    tests: tuple       # pytest node ids / paths (relative to the repository root)
    options: tuple = ()  # extra pytest options (e.g. "-k", "expr")


MUTANTS = (
    # -------------------------------------------------------------- (9) and (10)
    Mutant("eq9-bu-sign", "estimation/uncertainty.py",
           "acc -= B[i, j] * u[j]", "acc += B[i, j] * u[j]",
           "(9): d_hat = xi3 - A_p xi1 - A_v xi2 + B u (sign of B u flipped)",
           ("tests/estimation/test_uncertainty.py::test_batch_recovers_d_exactly",
            # through the controller's kernel, which inlines (9) from the other file
            "tests/control/test_compensating.py::test_theorem2_step_force_is_rejected")),
    Mutant("eq9-av-dropped", "estimation/uncertainty.py",
           "acc -= A_p[i, j] * xi[0, j] + A_v[i, j] * xi[1, j]",
           "acc -= A_p[i, j] * xi[0, j]",
           "(9): the A_v P' term dropped",
           ("tests/estimation/test_uncertainty.py::test_batch_recovers_d_exactly",)),
    Mutant("eq10-model-sign", "control/kernels.py",
           "v[i] = -comp * d_f[i] - model + ref[2, i]",
           "v[i] = -comp * d_f[i] + model + ref[2, i]",
           "(10): + A_p P + A_v P' instead of - (nominal model added, not cancelled)",
           ("tests/control/test_compensating.py::"
            "test_theorem1_tracking_with_exact_derivatives",)),
    Mutant("eq10-feedforward-dropped", "control/kernels.py",
           "- model + ref[2, i] + Kp[i] * e", "- model + Kp[i] * e",
           "(10): the reference's P_r'' feed-forward dropped",
           ("tests/control/test_compensating.py::"
            "test_theorem1_tracking_with_exact_derivatives",)),
    Mutant("eq10-kd-sign", "control/kernels.py",
           "+ Kp[i] * e + Kd[i] * ed", "+ Kp[i] * e - Kd[i] * ed",
           "(10): - Kd e' (derivative gain with the wrong sign)",
           ("tests/control/test_compensating.py::"
            "test_theorem1_tracking_with_exact_derivatives",)),
    # -------------------------------------------------------------- differentiators
    Mutant("diff-euler-chain", "estimation/kernels.py",
           "acc += tau * s.z[i + 1, c]", "acc += 0.5 * tau * s.z[i + 1, c]",
           "explicit Euler scheme: half the integrator chain's step",
           ("tests/estimation/test_levant.py::"
            "test_euler_is_first_order_and_an_order_behind_on_the_first_derivative",)),
    Mutant("diff-taylor-coefficients", "estimation/kernels.py",
           "coef *= tau / (j + 1)", "coef *= tau / (j + 2)",
           "Taylor / exact schemes: tau^j / (j+1)! instead of tau^j / j!",
           ("tests/estimation/test_levant.py::"
            "test_error_shrinks_like_tau_to_the_n_plus_1_minus_i",)),
    Mutant("diff-exact-scale", "estimation/kernels.py",
           "            scale_i /= tau\n", "            scale_i /= 2.0 * tau\n",
           "exact (eigenvalue-mapping) scheme: injection of derivative i scaled by 1/(2 tau)^i",
           ("tests/estimation/test_high_gain.py::"
            "test_bias_shrinks_like_epsilon_to_the_n_plus_1_minus_i",)),
    Mutant("diff-implicit-chain", "estimation/kernels.py",
           "w_next = s.z[i, c] + tau * w_next", "w_next = s.z[i, c] + 0.5 * tau * w_next",
           "implicit scheme: half the integrator chain's step in the prediction",
           ("tests/estimation/test_levant.py::"
            "test_implicit_reaches_the_same_rates_and_holds_z0_on_the_sample",)),
    Mutant("diff-high-gain-epsilon", "estimation/high_gain.py",
           "return 1.0, scaled_gains(lam, 1.0, 1.0 / eps)",
           "return 1.0, scaled_gains(lam, 1.0, 0.5 / eps)",
           "high-gain (4)-(6): gains of 2 epsilon instead of epsilon",
           ("tests/estimation/test_high_gain.py::"
            "test_bias_shrinks_like_epsilon_to_the_n_plus_1_minus_i",)),
    Mutant("diff-levant-lambda", "estimation/gains.py",
           "2: (2.0, 2.12, 1.1),", "2: (2.0, 2.12, 0.11),",
           "Levant (7), n = 2: lambda_2 = 0.11 instead of 1.1 (too weak for |P'''| <= L)",
           ("tests/estimation/test_levant.py::"
            "test_error_shrinks_like_tau_to_the_n_plus_1_minus_i",)),
    Mutant("diff-homd-scale", "estimation/homd.py",
           "return alpha, scaled_gains(lam, alpha, 1.0 / eps, scale)",
           "return alpha, scaled_gains(lam, alpha, 1.0 / eps, 1.0)",
           "HOMD (7): the injection's scale s ignored",
           ("tests/estimation/test_homd.py::"
            "test_scale_sets_where_the_injection_equals_the_linear_one",)),
    # -------------------------------------------------------------- servo boards
    Mutant("kit-byte-offset", "model/angles.py",
           "SERVO_DEGREE_OFFSET = 179", "SERVO_DEGREE_OFFSET = 180",
           "kit: byte = floor(deg) + 180 (off by one against SOFA's + 179)",
           ("tests/test_model_angles.py::test_the_table_rest_and_limits",)),
    Mutant("kit-floor-rounds", "hardware/protocols.py",
           "return np.floor(np.asarray(values, dtype=float) + _FLOOR_EPS_DEG).astype(int)",
           "return np.round(np.asarray(values, dtype=float) + _FLOOR_EPS_DEG).astype(int)",
           "both boards: whole degrees rounded instead of floored as the kit's sketch does",
           ("tests/hardware/test_protocols.py::"
            "test_whole_degrees_are_the_floor_as_in_sofas_mapping",)),
    Mutant("megapi-port-slot-swapped", "hardware/protocols.py",
           "MEGAPI_DEVICE_SERVO, int(port), int(slot), int(angle_deg)])",
           "MEGAPI_DEVICE_SERVO, int(slot), int(port), int(angle_deg)])",
           "MegaPi: the run frame's port and slot bytes swapped",
           ("tests/hardware/test_protocols.py::TestMegaPi::test_servo_run_frame_layout",)),
    # -------------------------------------------------------------- NatNet and the robot loop
    Mutant("natnet-rigid-body-axes", "hardware/natnet/protocol.py",
           "return RigidBody(rid, np.array((x, y, z)),",
           "return RigidBody(rid, np.array((x, z, y)),",
           "NatNet frame: rigid body position decoded as (x, z, y)",
           ("tests/hardware/test_natnet_protocol.py::test_frame_round_trip_every_section",)),
    Mutant("natnet-latency-ms-as-s", "hardware/natnet/client.py",
           "latency = (sent - mid) / freq\n", "latency = (sent - mid) / freq * 1000.0\n",
           "NatNet client: the server latency read in ms as s",
           ("tests/hardware/test_natnet_client.py::test_latency_is_the_emulated_one",)),
    Mutant("loop-capture-time-sign", "hardware/robot_loop.py",
           "return float(frame.receive_time_s) - float(latency)",
           "return float(frame.receive_time_s) + float(latency)",
           "robot loop: capture time = receive + latency instead of - latency",
           ("tests/hardware/test_robot_loop.py::"
            "test_capture_time_alignment_with_a_known_latency",)),
    # -------------------------------------------------------------- FEM and the reduced model
    Mutant("fem-input-matrix-sign", "fem/condensation.py",
           "B = M_inv @ K_P @ S\n", "B = -(M_inv @ K_P @ S)\n",
           "FEM condensation: the input matrix B with its sign flipped (controller pushes the "
           "wrong way)",
           ("tests/simulation/test_fem_plant.py::"
            "test_closed_loop_on_the_fem_plant_reaches_the_target",)),
    Mutant("fem-damping-dropped", "fem/linearize.py",
           "d_data = model.rayleigh_mass * m_data + model.rayleigh_stiffness * kw_data",
           "d_data = model.rayleigh_mass * m_data",
           "FEM linearisation: the stiffness-proportional Rayleigh damping dropped",
           ("tests/fem/test_integrators.py::test_linearize_restricts_the_model_matrices",)),
    Mutant("reduced-damping-dropped", "fem/reduced_kernels.py",
           "_, inverted = reduced_forces(law, x_new, v_loc, beta,",
           "_, inverted = reduced_forces(law, x_new, v_loc, 0.0 * beta,",
           "reduced model: the Rayleigh damping force dropped from the implicit Euler residual",
           ("tests/fem/test_reduction.py::test_reduced_model_on_a_held_out_input",)),
    # -------------------------------------------------------------- metrics
    Mutant("metrics-settling-interpolation", "simulation/metrics.py",
           "frac = (e[i] - band) / (e[i] - e[i + 1])",
           "frac = (e[i + 1] - band) / (e[i] - e[i + 1])",
           "settling time: the band crossing interpolated from the wrong sample",
           ("tests/simulation/test_metrics.py::test_settling_time_exact_and_interpolated",)),
    Mutant("metrics-rms-is-mean", "simulation/metrics.py",
           "return float(np.sqrt(np.mean(e ** 2))) if e.size else math.nan",
           "return float(np.mean(np.abs(e))) if e.size else math.nan",
           "RMS error computed as the mean absolute error",
           ("tests/simulation/test_metrics.py::test_iae_rms_max_steady_state",)),
)


@dataclasses.dataclass
class Outcome:
    mutant: Mutant
    result: str        # "caught", "survived", "crashed", "stale"
    caught_by: list
    seconds: float
    detail: str = ""


def _copy_repository(dest: Path) -> None:
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache", "*.egg-info")
    for name in COPIED:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=ignore)
        elif src.exists():
            shutil.copy2(src, dest / name)


def _is_assertion(message: str) -> bool:
    """A failure message of a test's own check: a (rewritten) assert, numpy's assert_*,
    pytest.raises or pytest.fail; not a timeout, not any other exception."""
    if message.startswith("Failed: Timeout"):
        return False
    return message.startswith(("assert ", "AssertionError", "Failed:"))


def _failures(junit: Path) -> tuple[list, list]:
    """(tests failed on an assertion, other failures and errors) from a JUnit report."""
    if not junit.exists():
        return [], ["no report"]
    asserted, other = [], []
    for case in ET.parse(junit).getroot().iter("testcase"):
        name = f"{case.get('classname', '')}::{case.get('name', '')}"
        for tag in ("failure", "error"):
            for node in case.findall(tag):
                message = node.get("message") or ""
                if tag == "failure" and _is_assertion(message):
                    first = " ".join(message.split())[:90]
                    asserted.append(f"{name}: {first}")
                else:
                    first = message.splitlines()[0][:80] if message else "?"
                    other.append(f"{name} ({tag}: {first})")
    return asserted, other


def run_mutant(m: Mutant, copy: Path, python: str) -> Outcome:
    target = copy / PKG / m.path
    original = target.read_text()
    if original.count(m.old) != 1:
        return Outcome(m, "stale", [], 0.0, f"'old' text found {original.count(m.old)} times")
    junit = copy / f"junit-{m.name}.xml"
    env = dict(os.environ)
    env["PYTHONPATH"] = str(copy / "src") + os.pathsep + env.get("PYTHONPATH", "")
    # keyed below it by the kernels' sources: a mutant of a kernel (or of a file one imports)
    # compiles afresh, one elsewhere reuses what an earlier mutant compiled from the same kernels
    env["NUMBA_CACHE_DIR"] = str(copy / "numba-cache")
    env.pop("PYTEST_ADDOPTS", None)
    cmd = [python, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-o", "addopts=",
           "--import-mode=importlib", "-x", f"--junitxml={junit}",
           "-W", "error::RuntimeWarning:softtripod.*", *m.options, *m.tests]
    t0 = time.monotonic()
    try:
        target.write_text(original.replace(m.old, m.new))
        try:
            proc = subprocess.run(cmd, cwd=copy, env=env, capture_output=True, text=True,
                                  timeout=TIMEOUT_S)
            tail = "\n".join(proc.stdout.strip().splitlines()[-3:])
        except subprocess.TimeoutExpired:
            tail = f"timed out after {TIMEOUT_S} s"
    finally:
        target.write_text(original)
    seconds = time.monotonic() - t0
    asserted, other = _failures(junit)
    if asserted:
        return Outcome(m, "caught", asserted, seconds, tail)
    return Outcome(m, "crashed" if other else "survived", [], seconds,
                   "; ".join(other[:3]) + "\n" + tail)


def _check_import(copy: Path, python: str) -> None:
    env = dict(os.environ, PYTHONPATH=str(copy / "src"))
    out = subprocess.run([python, "-c", "import softtripod; print(softtripod.__file__)"],
                         cwd=copy, env=env, capture_output=True, text=True, check=True).stdout
    if not Path(out.strip()).resolve().is_relative_to((copy / "src").resolve()):
        raise SystemExit(f"mutants: the copy's package is not the one imported ({out.strip()})")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", help="mutants to run (default: all)")
    parser.add_argument("--list", action="store_true", help="print the mutants and exit")
    args = parser.parse_args(argv)
    known = {m.name: m for m in MUTANTS}
    unknown = [n for n in args.names if n not in known]
    if unknown:
        print(f"mutants: unknown mutant(s) {unknown}; known: {sorted(known)}", file=sys.stderr)
        return 2
    selected = [known[n] for n in args.names] or list(MUTANTS)
    if args.list:
        for m in selected:
            print(f"{m.name:32s} {m.path:32s} {m.what}\n{'':32s} tests: {' '.join(m.tests)}")
        return 0
    python = sys.executable
    t0 = time.monotonic()
    outcomes = []
    with tempfile.TemporaryDirectory(prefix="softtripod-mutants-") as tmp:
        copy = Path(tmp)
        _copy_repository(copy)
        _check_import(copy, python)
        for m in selected:
            o = run_mutant(m, copy, python)
            outcomes.append(o)
            by = o.caught_by[0] if o.caught_by else o.detail.splitlines()[0] if o.detail else ""
            print(f"{o.result:8s} {o.seconds:6.1f} s  {m.name:32s} {by}", flush=True)
            if o.result != "caught":
                print("         " + o.detail.replace("\n", "\n         "), flush=True)
    total = time.monotonic() - t0
    bad = [o for o in outcomes if o.result != "caught"]
    print(f"mutants: {len(outcomes) - len(bad)} of {len(outcomes)} caught in {total:.0f} s")
    if any(o.result == "stale" for o in bad):
        return 2
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
