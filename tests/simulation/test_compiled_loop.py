"""The compiled engine of run_closed_loop gives the Python engine's record, for every controller.

Both engines step the same component kernels in the same order; these tests hold them to it:
every array of the record, the diagnostics included, must be equal.
"""

import numpy as np
import pytest

from softtripod.control.factory import build_controller
from softtripod.errors import ParameterError, SofttripodError
from softtripod.estimation import LevantDifferentiator
from softtripod.simulation.disturbances import AddedMass, Push
from softtripod.simulation.mocap import MotionCaptureConfig
from softtripod.simulation.nominal_plant import NominalPlant, synthetic_model
from softtripod.simulation.references import PaperTrajectory, StepReference
from softtripod.simulation.runner import compiled_engine_supported, run_closed_loop
from softtripod.simulation.servo import ServoConfig
from softtripod.simulation.uncertainty import UncertaintyConfig

MODEL = synthetic_model()
UNC = UncertaintyConfig(stiffness_scale=1.1, damping_scale=0.7, input_scale=(0.95, 1.05, 1.0),
                        cubic_stiffness_per_s2_mm2=0.1)
U0 = [0.2, 0.2, 0.2]
MOCAP = MotionCaptureConfig(noise_mm=0.05, drop_probability=0.05, seed=3)
LIMITS = {"u_min": -0.5, "u_max": 1.5}
HIGH_GAIN = {"method": "high-gain", "epsilon": 0.02}
HOSM = {"method": "hosm", "L": 1e6}
HOMD = {"method": "homd", "alpha": 0.9, "epsilon": 0.02}

# Every mode of the proposed controller (corrected (9) input-aware, the paper's plain form with
# the d_hat filter, literal (9), no compensation) with each differentiator, and the baselines.
CASES = {
    "input-aware, high-gain": {"kind": "proposed", "differentiator": HIGH_GAIN},
    "input-aware, HOSM": {"kind": "proposed", "differentiator": HOSM},
    "input-aware, HOMD": {"kind": "proposed", "differentiator": HOMD},
    "input-aware, HOSM implicit": {"kind": "proposed",
                                   "differentiator": dict(HOSM, scheme="implicit")},
    "paper form, high-gain euler": {"kind": "proposed", "input_aware": False, "d_filter_s": 0.03,
                                    "differentiator": dict(HIGH_GAIN, scheme="euler")},
    "paper form, HOSM": {"kind": "proposed", "input_aware": False, "d_filter_s": 0.03,
                         "differentiator": HOSM},
    "paper form, HOMD taylor": {"kind": "proposed", "input_aware": False, "d_filter_s": 0.03,
                                "differentiator": dict(HOMD, scheme="taylor")},
    "literal (9), HOSM": {"kind": "proposed", "input_aware": False, "literal_eq9": True,
                          "d_filter_s": 0.03, "differentiator": HOSM},
    "no compensation, high-gain": {"kind": "proposed_no_compensation", "differentiator": HIGH_GAIN},
    "no compensation, HOMD": {"kind": "proposed_no_compensation", "differentiator": HOMD},
    "pid": {"kind": "pid"},
    "smc, HOSM": {"kind": "smc", "differentiator": {"method": "hosm", "order": 1, "L": 1e5}},
    "adrc": {"kind": "adrc"},
}


def _parts(table):
    plant = NominalPlant(MODEL, UNC, [Push(0.6, 0.2, (20.0, -10.0, 0.0), position=0.8),
                                      AddedMass(0.002, leg=2, start_s=0.9)])
    controller = build_controller(dict(table, settling_time_s=0.3, **LIMITS), MODEL, 120.0)
    return plant, controller


def _run(table, engine, **kw):
    plant, controller = _parts(table)
    P0 = plant.reset(U0)
    reference = StepReference([(0.2, P0 + [0, 8, 0])], initial_mm=P0)
    try:
        return run_closed_loop(plant, controller, reference, 1.5, servo=ServoConfig(),
                               mocap=MOCAP, u0=U0, engine=engine, **kw), None
    except SofttripodError as exc:     # both engines must fail alike, with the same rows
        return exc.partial_result, exc


def _assert_same(compiled, python):
    assert compiled.meta.pop("engine") == "compiled" and python.meta.pop("engine") == "python"
    assert compiled.meta == python.meta
    for name in ("t", "t_capture", "P_true", "P_meas", "reference", "u_cmd", "u_applied",
                 "u_feedback"):
        np.testing.assert_array_equal(getattr(compiled, name), getattr(python, name), err_msg=name)
    assert sorted(compiled.diagnostics) == sorted(python.diagnostics)
    for name, values in python.diagnostics.items():
        np.testing.assert_array_equal(compiled.diagnostics[name], values, err_msg=name)


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_engine_equals_python_engine(case):
    compiled, compiled_error = _run(CASES[case], "compiled")
    python, python_error = _run(CASES[case], "python")
    assert type(compiled_error) is type(python_error)
    if python_error is not None:
        assert str(compiled_error) == str(python_error)
    assert len(python) > 100 and python.diagnostics
    _assert_same(compiled, python)


@pytest.mark.parametrize("kw", [{"control_rate_hz": 50.0}, {"u_feedback": "true"},
                                {"u_feedback": "command"}])
def test_compiled_engine_equals_python_engine_for_every_schedule_and_feedback(kw):
    for table in (CASES["input-aware, HOSM"], CASES["pid"]):
        compiled, _ = _run(table, "compiled", **kw)
        python, _ = _run(table, "python", **kw)
        _assert_same(compiled, python)


def test_the_components_end_in_the_same_state():
    results = {}
    for engine in ("compiled", "python"):
        plant, controller = _parts(CASES["input-aware, HOSM"])
        plant.reset(U0)
        run_closed_loop(plant, controller, PaperTrajectory(amplitude_mm=(2, 2, 2)), 0.5,
                        mocap=MOCAP, u0=U0, engine=engine)
        results[engine] = (plant.position, plant.velocity, plant.time, controller.time,
                           controller.differentiator.estimates, controller.diagnostics()["d_hat"])
    for a, b in zip(results["compiled"], results["python"]):
        np.testing.assert_array_equal(a, b)


def test_progress_is_called_alike():
    seen = {}
    for engine in ("compiled", "python"):
        plant, controller = _parts(CASES["pid"])
        calls = seen[engine] = []
        run_closed_loop(plant, controller, PaperTrajectory(offset_mm=(0, 5, 0)), 1.0,
                        mocap=MotionCaptureConfig(noise_mm=0.0), engine=engine,
                        progress=lambda done, total: calls.append((done, total)))
    assert seen["compiled"] == seen["python"]
    assert len(seen["python"]) >= 100 and seen["python"][-1] == (pytest.approx(1.0), 1.0)


def test_engine_choice():
    plant, controller = _parts(CASES["input-aware, HOSM"])
    assert compiled_engine_supported(plant, controller)
    plant.reset(U0)
    result = run_closed_loop(plant, controller, StepReference([(0.0, [0, 0, 0])]), 0.1)
    assert result.meta["engine"] == "compiled"

    class Wrapped:
        order = 2

        def __init__(self):
            self.inner = LevantDifferentiator(L=1e6, dt=1 / 120)

        def reset(self, y0, t0=0.0):
            return self.inner.reset(y0, t0)

        def step(self, y, t=None):
            return self.inner.step(y, t)

    controller.differentiator = Wrapped()
    assert not compiled_engine_supported(plant, controller)
    result = run_closed_loop(plant, controller, StepReference([(0.0, [0, 0, 0])]), 0.1)
    assert result.meta["engine"] == "python" and "d_hat" in result.diagnostics
    with pytest.raises(ParameterError, match="compiled engine"):
        run_closed_loop(plant, controller, StepReference([(0.0, [0, 0, 0])]), 0.1,
                        engine="compiled")
    with pytest.raises(ParameterError, match="'engine' parameter"):
        run_closed_loop(plant, controller, StepReference([(0.0, [0, 0, 0])]), 0.1, engine="jit")
