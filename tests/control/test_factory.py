"""build_controller: every kind from a table, strict keys, gains checked against the rate."""

import numpy as np
import pytest

from softtripod.control import (ADRCController, CompensatingController, PIDController,
                                SlidingModeController, build_controller)
from softtripod.errors import ConfigError, NotResetError

DIFF = {"method": "hosm", "order": 2, "scheme": "exact", "L": 1e4}


@pytest.mark.parametrize("table, cls", [
    ({"kind": "proposed", "differentiator": DIFF}, CompensatingController),
    ({"kind": "proposed_no_compensation", "differentiator": DIFF}, CompensatingController),
    ({"kind": "pid", "settling_time_s": 1.0}, PIDController),
    ({"kind": "smc", "differentiator": DIFF, "disturbance_bound": [100.0, 100.0, 50.0]},
     SlidingModeController),
    ({"kind": "adrc", "settling_time_s": 0.5, "u_min": -1.0, "u_max": 1.0, "rate_max": 10.0},
     ADRCController),
])
def test_each_kind_builds_and_steps(paper_model, table, cls):
    c = build_controller(table, paper_model, 500.0)
    assert isinstance(c, cls)
    with pytest.raises(NotResetError):  # the factory's validation does not count as a reset
        c.step(np.zeros(3), 0.002, np.zeros((3, 3)), np.zeros(3))
    c.reset(np.zeros(3), 0.0, np.zeros(3))
    u = c.step(np.zeros(3), 0.002, np.zeros((3, 3)), np.zeros(3))
    assert u.shape == (3,) and np.all(np.isfinite(u))


def test_explicit_gains_override_the_rule(paper_model):
    c = build_controller({"kind": "adrc", "Kp": [100.0, 200.0, 300.0], "Kd": 30.0}, paper_model, 500.0)
    assert c.Kp == (100.0, 200.0, 300.0) and c.Kd == 30.0
    off = build_controller({"kind": "proposed_no_compensation", "differentiator": DIFF,
                            "Kp": 50.0, "Kd": 15.0}, paper_model, 500.0)
    assert off.compensate is False and off.Kp == 50.0
    assert off.input_aware is True and off.d_filter_s == 0.0


@pytest.mark.parametrize("table, match", [
    ({"kind": "lqr"}, "'controller.kind' must be one of"),
    ({"kind": "pid", "settling_time": 1.0}, "unknown key 'controller.settling_time'"),
    ({"kind": "pid", "settling_time_s": "fast"}, "controller.settling_time_s"),
    ({"kind": "pid", "settling_time_s": -1.0}, "invalid 'controller'.*settling_time_s"),
    ({"kind": "pid", "u_min": 1.0, "u_max": 0.0}, "u_min"),
    ({"kind": "pid", "Kp": 1.0, "Ki": 100.0, "Kd": 1.0}, "Routh-Hurwitz"),
    ({"kind": "adrc", "settling_time_s": 0.005}, "control interval"),
    ({"kind": "proposed", "differentiator": {"method": "hosm", "L": 1.0, "epsilon": 1.0}},
     "controller.differentiator"),
    ({"kind": "proposed", "d_filter_s": -0.1}, "d_filter_s"),
])
def test_bad_tables_raise_config_errors_naming_the_key(paper_model, table, match):
    with pytest.raises(ConfigError, match=match):
        build_controller(table, paper_model, 500.0)


def test_bad_rate_and_model(paper_model):
    with pytest.raises(ConfigError, match="rate"):
        build_controller({"kind": "pid"}, paper_model, 0.0)
    with pytest.raises(ConfigError, match="NominalModel"):
        build_controller({"kind": "pid"}, None, 100.0)


@pytest.mark.parametrize("table", [
    {"kind": "proposed", "differentiator": DIFF}, {"kind": "pid", "settling_time_s": 1.0},
    {"kind": "smc", "differentiator": DIFF, "disturbance_bound": 100.0},
    {"kind": "adrc", "settling_time_s": 0.5}])
def test_default_output_range_is_the_servos(paper_model, table):
    """Without u_min/u_max a table's controller saturates at model.angles' range, as the servos do."""
    from softtripod.model.angles import U_MAX_RAD, U_MIN_RAD
    from softtripod.simulation.servo import ServoConfig
    c = build_controller(table, paper_model, 500.0)
    assert (c.u_min, c.u_max) == (U_MIN_RAD, U_MAX_RAD) == ServoConfig().range_rad
    for far_mm in (500.0, -500.0):       # a far reference drives the command to an end, not beyond
        c.reset(np.zeros(3), 0.0, np.zeros(3))
        u, seen = np.zeros(3), []
        for k in range(200):
            ref = np.zeros((3, 3))
            ref[0] = far_mm
            u = c.step(np.zeros(3), 0.002 * (k + 1), ref, u)
            seen.append(u)
        seen = np.asarray(seen)
        assert np.all(seen >= U_MIN_RAD - 1e-12) and np.all(seen <= U_MAX_RAD + 1e-12)
        assert np.isclose(seen.min(), U_MIN_RAD) or np.isclose(seen.max(), U_MAX_RAD)


def test_the_default_controller_settles_a_step_on_the_default_runner():
    # defaults only: the proposed controller's table, its default differentiator, the runner's
    # default servo and motion capture (120 Hz, 5 ms, 0.2 mm marker noise)
    from softtripod.simulation import NominalPlant, StepReference, run_closed_loop, synthetic_model

    model = synthetic_model()
    plant = NominalPlant(model)
    P0 = plant.reset()
    reference = StepReference([(0.5, P0 + [0.0, 5.0, 0.0])], initial_mm=P0)
    result = run_closed_loop(plant, build_controller({"kind": "proposed"}, model, 120.0),
                             reference, 4.0)
    metrics = result.metrics(band_mm=0.5)
    assert metrics["settling_time_s"] is not None and metrics["settling_time_s"] < 2.0
    late = result.t > 3.0
    assert np.abs(result.P_true[late] - result.reference[late, 0]).max() < 0.5   # mm
