"""The compiled engine's setup shortcuts: batch marker draws, one reference grid, reused work arrays."""

import numpy as np
import pytest

from softtripod.control.factory import build_controller
from softtripod.model.angles import U_MAX_RAD, U_MIN_RAD
from softtripod.simulation.compiled_loop import _references
from softtripod.simulation.mocap import MotionCapture, MotionCaptureConfig
from softtripod.simulation.nominal_plant import NominalPlant, synthetic_model
from softtripod.simulation.references import PaperTrajectory, StepReference
from softtripod.simulation.runner import run_closed_loop
from softtripod.simulation.servo import ServoConfig
from softtripod.simulation.uncertainty import UncertaintyConfig

MODEL = synthetic_model(lift_mm_per_rad=15.0, radial_mm_per_rad=24.0)
UNC = UncertaintyConfig(stiffness_scale=1.1, damping_scale=0.7, cubic_stiffness_per_s2_mm2=0.1)
U0 = np.zeros(3)                    # the kit's rest pose (model.angles)
# 1 kHz frames on a 1 ms grid with 5 ms latency: the dense path of _references, no drops
MOCAP = MotionCaptureConfig(rate_hz=1000.0, latency_s=0.005, noise_mm=0.05, seed=11)


def _parts():
    plant = NominalPlant(MODEL, UNC, internal_dt=1e-3)
    ctrl = build_controller({"kind": "proposed", "Kp": 400.0, "Kd": 40.0, "d_filter_s": 0.03,
                             "u_min": U_MIN_RAD, "u_max": U_MAX_RAD,
                             "differentiator": {"method": "high-gain", "epsilon": 0.004}},
                            MODEL, 1000.0)
    P0 = plant.reset(U0)
    return plant, ctrl, StepReference([(0.1, P0 + [0.0, -3.0, 0.0])], initial_mm=P0)


@pytest.mark.parametrize("drop_probability", [0.0, 0.2])
def test_draw_markers_match_capture_frame_for_frame(drop_probability):
    cfg = MotionCaptureConfig(noise_mm=0.3, drop_probability=drop_probability, seed=5)
    batch, stream = MotionCapture(cfg), MotionCapture(cfg)
    batch.reset()
    stream.reset()
    out = np.empty((40, 3, 3))
    dropped, markers = batch.draw_markers(40, out=out)
    assert markers is out and batch.frame == 40
    truth = np.arange(9.0).reshape(3, 3)
    for k in range(40):
        sample = stream.capture(truth, k * cfg.period_s)
        assert sample.dropped == dropped[k]
        if not sample.dropped:
            np.testing.assert_allclose(sample.markers_mm, truth + cfg.noise_mm * markers[k],
                                       rtol=0, atol=1e-12)
    # both streams continue identically after the batch (the drop stream advanced, not skipped)
    assert batch.draw(5)[0].tolist() == stream.draw(5)[0].tolist()
    assert batch._drop_rng.random() == stream._drop_rng.random()


def test_draw_equals_centroid_of_draw_markers():
    cfg = MotionCaptureConfig(noise_mm=0.2, seed=9)
    a, b = MotionCapture(cfg), MotionCapture(cfg)
    a.reset()
    b.reset()
    _, noise = a.draw(25)
    _, markers = b.draw_markers(25)
    np.testing.assert_array_equal(noise, cfg.noise_mm * ((markers[:, 0] + markers[:, 1]
                                                          + markers[:, 2]) / 3.0))


def test_draw_markers_rejects_a_wrong_out():
    m = MotionCapture(MotionCaptureConfig())
    m.reset()
    with pytest.raises(ValueError, match="'out' parameter of MotionCapture.draw_markers"):
        m.draw_markers(4, out=np.empty((4, 9)))
    with pytest.raises(ValueError, match="'out' parameter"):
        m.draw_markers(4, out=np.empty((4, 3, 3), np.float32))
    assert m.frame == 0


@pytest.mark.parametrize("cap_steps, latency", [(np.arange(0, 200), 5), (np.arange(0, 2000, 10), 3),
                                                (np.array([], np.int64), 2)])
def test_references_match_direct_evaluation(cap_steps, latency):
    ref = PaperTrajectory(amplitude_mm=(2.0, 3.0, 1.0))
    dt = 1e-3
    refs = _references(ref, cap_steps, cap_steps + latency, dt)
    assert refs.at_capture.dtype == np.int64 and refs.at_update.shape == (cap_steps.size,)
    np.testing.assert_array_equal(refs.values[refs.at_capture], ref.evaluate_many(cap_steps * dt))
    np.testing.assert_array_equal(refs.values[refs.at_update],
                                  ref.evaluate_many((cap_steps + latency) * dt))


def test_dense_grid_run_equals_general_runner():
    plant, ctrl, ref = _parts()
    general = run_closed_loop(plant, ctrl, ref, 0.4, servo=ServoConfig(), mocap=MOCAP, dt_s=1e-3,
                              u0=U0, engine="python")
    plant, ctrl, ref = _parts()
    fast = run_closed_loop(plant, ctrl, ref, 0.4, servo=ServoConfig(), mocap=MOCAP,
                           dt_s=1e-3, u0=U0, engine="compiled")
    assert len(fast) == len(general) == 396
    for name in ("t", "P_true", "P_meas", "reference", "u_cmd", "u_applied", "u_feedback"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(general, name), err_msg=name)
    assert np.isnan(fast.diagnostics["d_hat"][0]).all()
    assert np.isfinite(fast.diagnostics["d_hat"][1:]).all()


def test_reused_work_arrays_do_not_leak_between_runs():
    plant, ctrl, ref = _parts()
    first = run_closed_loop(plant, ctrl, ref, 0.3, mocap=MOCAP, dt_s=1e-3, u0=U0)
    # a longer run with other noise in between, then the first one again
    plant, ctrl, ref = _parts()
    run_closed_loop(plant, ctrl, ref, 0.5, mocap=MotionCaptureConfig(
        rate_hz=1000.0, latency_s=0.005, noise_mm=0.5, seed=1), dt_s=1e-3, u0=U0)
    nested = []

    def progress(done_s, total_s):
        if not nested:      # a run inside another's callback gets its own work arrays
            p, c, r = _parts()
            nested.append(run_closed_loop(p, c, r, 0.3, mocap=MOCAP, dt_s=1e-3, u0=U0))

    plant, ctrl, ref = _parts()
    again = run_closed_loop(plant, ctrl, ref, 0.3, mocap=MOCAP, dt_s=1e-3, u0=U0,
                                 progress=progress)
    for other in (again, nested[0]):
        np.testing.assert_array_equal(other.P_true, first.P_true)
        np.testing.assert_array_equal(other.P_meas, first.P_meas)
        np.testing.assert_array_equal(other.u_cmd, first.u_cmd)
