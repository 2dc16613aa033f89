"""The twin fit: recovery on a synthetic log of the twin's own model, and refusals."""

import numpy as np
import pytest

from softtripod.hardware.kit import rotation_matrix
from softtripod.hardware.robot_log import RobotLog
from softtripod.identification.kit_excitation import TWIN_EXCITATION
from softtripod.identification.twin import (IdentifiabilityError, TwinLog, calibrate_twin,
                                            command_times, noise_level, read_twin_log,
                                            simulate_log)


def _log(duration_s, signal=TWIN_EXCITATION.evaluate, rate_hz=120.0):
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    u = np.radians(np.floor(np.degrees(signal(t)) + 93.257) - 93.257)   # whole board degrees
    # the servos start where the log says they were (u_applied of the first row, written as
    # u_sent below): with the servo's dead band a start 0.26 degree off persists
    return TwinLog(t=t, P=np.zeros((t.size, 3)), u_sent=u, u0=u[0])


def _write(path, log):
    with RobotLog(path) as out:
        for k in range(log.t.size):
            out.write(k, "control", log.t[k], k, P=log.P[k], u_cmd=log.u_sent[k],
                      u_sent=log.u_sent[k], u_applied=log.u_sent[k])


def test_noise_level_ignores_motion_and_steps(rng):
    t = np.arange(0.0, 5.0, 1.0 / 120.0)
    P = np.column_stack([5 * np.sin(2 * np.pi * 2 * t), 33 + (t > 2.5) * 3.0, 0 * t])
    assert noise_level(P) == pytest.approx(0.02)       # the floor: no noise in P
    noisy = P + rng.normal(0.0, 0.1, P.shape)
    assert noise_level(noisy) == pytest.approx(0.1, rel=0.15)


def test_a_log_at_rest_is_refused_naming_the_parameter(tmp_path):
    log = _log(1.5, lambda t: np.zeros((np.size(t), 3)))
    log = TwinLog(t=log.t, P=simulate_log(log), u_sent=log.u_sent, u0=log.u0)
    _write(tmp_path / "rest.csv", log)
    log = read_twin_log(tmp_path / "rest.csv")
    with pytest.raises(IdentifiabilityError, match=r"cannot identify .*time_constant_s"):
        calibrate_twin(log, fit=("time_constant_s",))
    with pytest.raises(IdentifiabilityError, match="cannot identify"):
        calibrate_twin(log)       # every physical one dropped, the frame's rotation refused
    # as a user runs it: one line saying which and why, exit code 1, no twin written
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "softtripod.cli.main", "calibrate",
                           str(tmp_path / "rest.csv"), "--out", str(tmp_path / "twin.toml"),
                           "--fit", "time_constant_s"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert "refused" in proc.stdout and "cannot identify time_constant_s" in proc.stdout
    assert not (tmp_path / "twin.toml").exists() and "Traceback" not in proc.stderr


def test_unknown_key_is_refused():
    from softtripod.errors import ConfigError

    with pytest.raises(ConfigError, match="not a numeric key"):
        calibrate_twin(_log(1.0), fit=("young",))


@pytest.mark.slow
def test_fit_recovers_lag_damping_and_frame_of_its_own_model(tmp_path, rng):
    """Inverse crime on purpose: the optimiser, the frame algebra and the uncertainty."""
    base = _log(7.0)
    truth = {"damping": ("plant", 0.013), "time_constant_s": ("servo", 0.031),
             "command_delay_s": ("capture", 0.006)}
    P_model = simulate_log(base, values=truth)
    R, t = rotation_matrix([1.0, -2.0, 0.5]), np.array([1.5, -0.5, 2.0])
    P_log = (P_model - t) @ R + rng.normal(0.0, 0.02, P_model.shape)     # R^T (p - t)
    _write(tmp_path / "log.csv", TwinLog(t=base.t, P=P_log, u_sent=base.u_sent, u0=base.u0))
    fit = calibrate_twin(read_twin_log(tmp_path / "log.csv"),
                         fit=("damping", "time_constant_s", "command_delay_s"), max_evaluations=80)
    assert fit.values["command_delay_s"] == pytest.approx(0.006, abs=0.001)
    assert fit.values["time_constant_s"] == pytest.approx(0.031, abs=0.001)
    assert fit.values["damping"] == pytest.approx(0.013, rel=0.1)
    # the tolerances; about the vertical axis P's few mm of lever arm make it the weakest
    assert np.allclose(fit.rotation_deg, [1.0, -2.0, 0.5], atol=0.5)
    assert np.allclose(fit.translation_mm, t, atol=0.5)
    for i, true in enumerate([1.0, -2.0, 0.5]):
        assert abs(fit.rotation_deg[i] - true) < 3 * fit.sigma[f"rot_{'xyz'[i]}_deg"] + 0.05
    assert np.all(fit.rms_mm < 0.04) and np.all(fit.rms_start_mm > fit.rms_mm)
    # the reported deviations cover the actual errors (3 sigma)
    assert abs(fit.values["time_constant_s"] - 0.031) < 3 * fit.sigma["time_constant_s"] + 2e-4


def test_command_times_from_the_loop_periods():
    """Frames handled late (capture time + wait) send their commands late; a loss restarts."""
    t = np.arange(10) * 0.01
    wait = np.array([0.0, 0.0, 0.004, 0.0, 0.012, 0.001, 0.0, 0.0, 0.003, 0.0])
    wall = t + wait + 0.0005                       # when the loop took each frame
    period_ms = np.concatenate([[np.nan], np.diff(wall) * 1e3])
    period_ms[6] = np.nan                         # a resume: the count restarts
    compute_us = np.full(10, 50.0)
    got = command_times(t, period_ms, compute_us)
    expected = t + wait + 50e-6
    assert np.allclose(got, expected, atol=1e-9)
