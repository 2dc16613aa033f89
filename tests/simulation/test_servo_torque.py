"""The servos' torque: clamp torques against the energy, the loaded SG90 model, its plant and log."""

import math

import numpy as np
import pytest

from softtripod.errors import ParameterError
from softtripod.simulation.fem_plant import FemPlantConfig, FemTripodPlant, shared_tripod
from softtripod.simulation.record import RunResult
from softtripod.simulation.servo_torque import (SG90_NO_LOAD_SPEED_RAD_S, SG90_STALL_TORQUE_NMM,
                                                TorqueServo, TorqueServoConfig)


def total_potential(model, x):
    """Strain energy less the work of gravity, uJ (= mN mm)."""
    return model.strain_energy(x) - float(np.sum(model.gravity_force() * x))


@pytest.mark.parametrize("u", [np.zeros(3), np.radians([20.0, -10.0, 5.0])])
def test_clamp_torque_at_rest_is_the_energy_derivative(u):
    tripod = shared_tripod(FemPlantConfig())
    model = tripod.build_model()
    x = tripod.static_pose(u, model)
    tau = tripod.clamp_torques(model, x)
    h = 2e-3
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        plus = tripod.continue_pose(model, u, x, u + e)
        minus = tripod.continue_pose(model, u, x, u - e)
        derivative = (total_potential(model, plus) - total_potential(model, minus)) / (2 * h) * 1e-3
        assert tau[k] == pytest.approx(derivative, rel=0.01)


def test_sg90_constants_are_the_datasheet_values():
    assert SG90_STALL_TORQUE_NMM == pytest.approx(176.52, abs=0.01)       # 1.8 kgf.cm
    assert math.degrees(SG90_NO_LOAD_SPEED_RAD_S) == pytest.approx(600.0)  # 0.1 s / 60 deg


def run_servo(load_fraction, duration_s=0.4, h=1e-3, command_deg=60.0):
    servo = TorqueServo()
    tau = np.full(3, load_fraction) * servo.config.stall_torque_Nmm
    servo.reset(np.zeros(3), tau)
    start = servo.arm()
    out = []
    for _ in range(int(round(duration_s / h))):
        out.append(servo.advance(start + math.radians(command_deg), tau, h) - start)
    return servo, np.array(out)


@pytest.mark.parametrize("fraction", [0.0, 0.5, -0.5, 0.9])
def test_the_speed_falls_linearly_with_the_load(fraction):
    # Loads oppose +u when positive: the arm rises at w0 (1 - tau / stall) while saturated.
    _, angles = run_servo(fraction)
    speed = (angles[60, 0] - angles[40, 0]) / 0.02      # saturated between 40 and 60 ms
    assert speed == pytest.approx(SG90_NO_LOAD_SPEED_RAD_S * (1.0 - fraction), rel=1e-9)


def test_holding_sag_and_stall():
    c = TorqueServoConfig()
    servo, angles = run_servo(0.5, duration_s=1.0)
    sag = math.radians(60.0) - angles[-1, 0]
    assert sag == pytest.approx(float(c.sag_rad(0.5 * c.stall_torque_Nmm)), abs=1e-6)
    assert sag == pytest.approx(c.dead_band_rad + 0.5 * (c.proportional_band_rad
                                                        + c.stall_torque_Nmm
                                                        / c.gear_stiffness_Nmm_rad), abs=1e-6)
    # holding_torque_Nmm is the inverse of the sag
    assert float(c.holding_torque_Nmm(math.radians(60.0), angles[-1, 0])) == pytest.approx(
        0.5 * c.stall_torque_Nmm, rel=1e-4)
    # past stall the load back-drives the arm at w0 (tau / stall - 1)
    _, back = run_servo(1.5, duration_s=0.2, command_deg=0.0)
    speed = (back[150, 0] - back[100, 0]) / 0.05
    assert speed == pytest.approx(-0.5 * SG90_NO_LOAD_SPEED_RAD_S, rel=1e-9)


def test_the_target_changes_only_on_the_pulse_frame():
    _, angles = run_servo(0.0, duration_s=0.05)
    # the reset holds the start; the first pulse is read at 20 ms
    assert np.all(angles[:19] == 0.0)
    assert angles[21, 0] > 0.0
    servo = TorqueServo()
    servo.reset(np.zeros(3), np.zeros(3))
    servo.advance(np.full(3, 0.5), np.zeros(3), 0.0199)
    assert np.all(servo.target == 0.0)
    servo.advance(np.full(3, 0.7), np.zeros(3), 0.0002)
    assert np.all(servo.target == 0.7)


@pytest.mark.parametrize("field, value", [("stall_torque_Nmm", 0.0), ("no_load_speed_rad_s", -1.0),
                                          ("dead_band_rad", -0.1), ("pulse_period_s", math.nan),
                                          ("proportional_band_rad", "x")])
def test_bad_servo_parameters_are_refused(field, value):
    with pytest.raises(ParameterError, match=field):
        TorqueServoConfig(**{field: value})


def test_the_loaded_servo_in_the_fem_plant():
    ideal = FemTripodPlant(FemPlantConfig())
    loaded = FemTripodPlant(FemPlantConfig(servo="sg90"))
    P_ideal, P_loaded = ideal.reset(), loaded.reset()
    c = loaded.config.torque_servo_config()
    tau = loaded.clamp_torque_Nmm
    # the servos hold what they can: load torque = holding torque at the sagged angles
    np.testing.assert_allclose(tau, c.holding_torque_Nmm(np.zeros(3), loaded.angles), atol=0.05)
    if np.all(np.abs(ideal.clamp_torque_Nmm) > c.stall_torque_Nmm):
        # (the coarse mesh at E = 250 kPa: 245 N.mm) the silicone pulls the arms up until the
        # load falls to the stall torque, and P rises with them
        assert np.all(loaded.angles > 0.0)
        np.testing.assert_allclose(np.abs(tau), c.stall_torque_Nmm, rtol=1e-3)
        assert P_loaded[1] > P_ideal[1] + 2.0
    # a held command keeps that equilibrium
    for _ in range(24):
        P = loaded.step(np.zeros(3), 1 / 240)
    np.testing.assert_allclose(P, P_loaded, atol=0.02)
    diag = loaded.diagnostics()
    assert set(diag) == {"tau", "u_clamp"}
    assert set(ideal.diagnostics()) == {"tau"}


def test_the_torque_is_logged_and_measured_against_stall(tmp_path):
    from softtripod import scenarios
    from softtripod.config import load_toml
    from softtripod.experiments.scenario import Scenario, run_scenario, scenario_metrics
    paper = scenarios.ROOT / "paper"
    data = load_toml(paper / "step_y.toml")
    data["run"]["duration_s"] = 0.4
    data["plant"]["servo"] = "sg90"
    result = run_scenario(Scenario.from_dict(data, base_dir=paper))
    columns = result.columns()
    for name in ("tau_1_Nmm", "tau_2_Nmm", "tau_3_Nmm", "u_clamp_1_rad", "u_clamp_3_rad"):
        assert name in columns
    tau = result.diagnostics["tau"]
    assert np.isfinite(tau).all()
    assert np.all(np.abs(tau) <= SG90_STALL_TORQUE_NMM * 1.05)   # a loaded SG90 cannot push more
    metrics = scenario_metrics(result)
    assert metrics["peak_torque_Nmm"] == pytest.approx(float(np.abs(tau).max()))
    assert metrics["peak_torque_over_stall"] == pytest.approx(
        metrics["peak_torque_Nmm"] / SG90_STALL_TORQUE_NMM)
    assert 0 < metrics["rms_torque_Nmm"] <= metrics["peak_torque_Nmm"]
    back = RunResult.from_csv(result.to_csv(tmp_path / "log.csv"))
    np.testing.assert_array_equal(back.diagnostics["tau"], tau)
    np.testing.assert_array_equal(back.diagnostics["u_clamp"], result.diagnostics["u_clamp"])


def test_marker_height_and_carrier_are_plant_keys():
    from softtripod.simulation.fem_plant import build_fem_plant
    high = build_fem_plant({"kind": "fem"})
    low = build_fem_plant({"kind": "fem", "marker_height_mm": 0.0})
    P_high, P_low = high.reset(), low.reset()
    # at the symmetric rest pose the top piece is level: P drops by the height
    np.testing.assert_allclose(P_high - P_low, [0.0, 5.0, 0.0], atol=0.05)
    bare = build_fem_plant({"kind": "fem", "marker_carrier": "silicone"})
    assert bare.tripod.element_young_kPa().max() == bare.config.young_kPa
    with pytest.raises(Exception, match="marker_height_mm"):
        build_fem_plant({"kind": "fem", "marker_height_mm": -1.0})
    with pytest.raises(Exception, match="marker_carrier"):
        build_fem_plant({"kind": "fem", "marker_carrier": "glue"})


@pytest.mark.parametrize("config", [FemPlantConfig(),
                                    FemPlantConfig(integrator="newmark", internal_dt_s=0.001,
                                                   damping_ratio=0.1)],
                         ids=["implicit-euler", "newmark"])
def test_the_logged_torque_settles_to_the_static_one(config):
    """After a ramp, the clamp reaction (with the clamps' differenced velocities) comes to the
    static torque: Newmark's own alternating velocities of prescribed nodes are not used."""
    plant = FemTripodPlant(config)
    plant.reset()
    u = np.radians([15.0, 0.0, 0.0])
    for k in range(48):
        plant.step(u * min(1.0, k / 12), 1 / 240)
    tripod = plant.tripod
    model = tripod.build_model()
    static = tripod.clamp_torques(model, tripod.static_pose(u, model))
    np.testing.assert_allclose(plant.clamp_torque_Nmm, static, rtol=0.01)
