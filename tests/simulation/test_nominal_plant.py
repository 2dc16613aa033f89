"""Nominal plant: RK4 accuracy and order, equilibrium, perturbation mapping, mismatch, errors."""

import numpy as np
import pytest
from scipy.linalg import expm

from softtripod.errors import NonFiniteError, NotResetError
from softtripod.model.frame import GRAVITY_MM_S2
from softtripod.model.nominal import NominalModel
from softtripod.simulation.disturbances import AddedMass, Push
from softtripod.simulation.nominal_plant import NominalPlant, synthetic_model
from softtripod.simulation.uncertainty import UncertaintyConfig

MODEL = synthetic_model()
W2 = (2 * np.pi * 3.0) ** 2


def test_linear_plant_matches_the_matrix_exponential():
    plant = NominalPlant(MODEL, internal_dt=2e-4)
    plant.reset()
    u = np.array([0.2, -0.1, 0.3])
    for _ in range(50):
        plant.step(u, 0.002)
    A, Bs = MODEL.state_space()
    # first step: u ramps from 0 (the Plant convention), then it is held
    ramp = np.zeros((12, 12))
    ramp[:6, :6], ramp[:6, 6:9], ramp[6:9, 9:] = A, Bs, np.eye(3)
    z = expm(ramp * 0.002) @ np.concatenate([np.zeros(9), u / 0.002])
    hold = np.zeros((9, 9))
    hold[:6, :6], hold[:6, 6:] = A, Bs
    x = (expm(hold * 0.098) @ np.concatenate([z[:6], u]))[:6]
    np.testing.assert_allclose(plant.position, x[:3], atol=1e-8)
    np.testing.assert_allclose(plant.velocity, x[3:], atol=1e-6)


def test_rk4_is_fourth_order_on_the_nonlinear_plant():
    unc = UncertaintyConfig(cubic_stiffness_per_s2_mm2=2.0, sine_acceleration_mm_s2=(300, 0, 100),
                            sine_frequency_hz=4.0)

    def final(internal_dt):
        plant = NominalPlant(MODEL, unc, internal_dt=internal_dt)
        plant.reset()
        for k in range(40):
            plant.step([0.5 * np.sin(k / 5), 0.3, 0.1], 0.005)
        return plant.position

    ref = final(1e-5)
    e1 = np.abs(final(2.5e-3) - ref).max()
    e2 = np.abs(final(1.25e-3) - ref).max()
    assert 12 < e1 / e2 < 20


def test_reset_starts_at_rest_at_the_equilibrium():
    unc = UncertaintyConfig(stiffness_scale=1.3, cubic_stiffness_per_s2_mm2=1.0,
                            rest_position_mm=(0, 30, 0))
    plant = NominalPlant(MODEL, unc)
    P0 = plant.reset([0.4, 0.2, 0.1])
    assert np.abs(plant.acceleration(0.0, P0, np.zeros(3), [0.4, 0.2, 0.1])).max() < 1e-8
    for _ in range(100):
        P = plant.step([0.4, 0.2, 0.1], 0.001)
    np.testing.assert_allclose(P, P0, atol=1e-9)


def test_uncertainty_is_the_documented_mismatch():
    unc = UncertaintyConfig(damping_scale=0.5, stiffness_scale=1.2, input_scale=(0.9, 1.0, 1.1),
                            cubic_stiffness_per_s2_mm2=0.3, rest_position_mm=(1, 2, 3),
                            offset_acceleration_mm_s2=(5, 6, 7), offset_start_s=1.0)
    plant = NominalPlant(MODEL, unc)
    P, V, u = np.array([2.0, -1.0, 4.0]), np.array([10.0, 0.0, -5.0]), np.array([0.1, 0.2, 0.3])
    dp = P - np.array([1, 2, 3])
    expected = (0.5 * MODEL.A_v @ V + 1.2 * MODEL.A_p @ dp + MODEL.B @ (u * [0.9, 1.0, 1.1])
                - 0.3 * dp ** 3)
    np.testing.assert_allclose(plant.acceleration(0.5, P, V, u), expected, rtol=1e-12)
    np.testing.assert_allclose(plant.acceleration(1.5, P, V, u), expected + [5, 6, 7], rtol=1e-12)


def test_push_acts_through_the_effective_mass():
    push = Push(start_s=0.0, duration_s=10.0, force_mN=(20.0, 0.0, -10.0), leg=1, position=0.5,
                ramp_s=0.0)
    plant = NominalPlant(MODEL, disturbances=[push], effective_mass_kg=0.02)
    P0 = plant.reset()
    # static deflection: A_p dP + s F / m_eff = 0 with A_p = -w^2 I
    np.testing.assert_allclose(P0, 0.5 * np.array([20.0, 0.0, -10.0]) / 0.02 / W2, rtol=1e-10)
    ramped = Push(start_s=1.0, duration_s=1.0, force_mN=(20.0, 0, 0), ramp_s=0.1)
    plant2 = NominalPlant(MODEL, disturbances=[ramped])
    plant2.reset()
    a = plant2.acceleration(1.05, np.zeros(3), np.zeros(3), np.zeros(3))
    assert a[0] == pytest.approx(0.5 * 0.5 * 20.0 / 0.02)
    assert plant2.acceleration(2.0, np.zeros(3), np.zeros(3), np.zeros(3))[0] == 0.0


def test_added_mass_sags_and_adds_inertia():
    mass = AddedMass(mass_kg=0.004, leg=2, position=0.5, start_s=0.0)
    plant = NominalPlant(MODEL, disturbances=[mass], effective_mass_kg=0.02)
    P0 = plant.reset()
    np.testing.assert_allclose(P0, 0.5 * 0.004 * GRAVITY_MM_S2 / 0.02 / W2, rtol=1e-10)
    # at P = 0 the spring is slack: only weight over the increased inertia
    a = plant.acceleration(0.0, np.zeros(3), np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(a, 0.5 * 0.004 * GRAVITY_MM_S2 / (0.02 + 0.25 * 0.004))


def test_paper_model_is_accepted():
    plant = NominalPlant(NominalModel.paper())
    assert np.allclose(plant.reset(), 0.0)
    assert np.all(np.isfinite(plant.step([0.1, 0.1, 0.1], 0.01)))


def test_errors_and_nothing_lost():
    plant = NominalPlant(MODEL)
    with pytest.raises(NotResetError):
        plant.step([0, 0, 0], 0.01)
    plant.reset()
    plant.step([0.1, 0.1, 0.1], 0.01)
    before = plant.position
    with pytest.raises(NonFiniteError, match="'u'"):
        plant.step([np.nan, 0, 0], 0.01)
    with pytest.raises(ValueError, match="'dt'"):
        plant.step([0, 0, 0], -1.0)
    np.testing.assert_array_equal(plant.position, before)
    assert plant.time == pytest.approx(0.01)
    with pytest.raises(TypeError, match="NominalModel"):
        NominalPlant("paper").reset()
    with pytest.raises(TypeError, match="Push or AddedMass"):
        NominalPlant(MODEL, disturbances=[3.0]).reset()
    with pytest.raises(ValueError, match="input_scale"):
        UncertaintyConfig(input_scale=(1.0, 0.0, 1.0))


def test_synthetic_gain_follows_the_servo_convention():
    """Positive u (arm tip up, model.angles) raises P; arm 1 up moves P away from motor 1 (-x)."""
    model = synthetic_model(lift_mm_per_rad=4.0, radial_mm_per_rad=6.0)
    G = -np.linalg.solve(model.A_p, model.B)              # static gain, mm/rad
    np.testing.assert_allclose(G[1], [4.0, 4.0, 4.0], rtol=1e-12)
    assert G[0, 0] == pytest.approx(-6.0) and G[2, 0] == pytest.approx(0.0, abs=1e-12)
    plant = NominalPlant(model)
    P_rest = plant.reset([0.0, 0.0, 0.0])
    P_up = plant.reset(np.radians([15.0, 15.0, 15.0]))
    assert P_up[1] == pytest.approx(P_rest[1] + 3 * 4.0 * np.radians(15.0))
    P_down = plant.reset(np.radians([-15.0, -15.0, -15.0]))
    assert P_down[1] == pytest.approx(P_rest[1] - 3 * 4.0 * np.radians(15.0))
    P_arm1 = plant.reset(np.radians([20.0, 15.0, 15.0]))
    assert P_arm1[0] < P_up[0]
    with pytest.raises(ValueError, match="'lift_mm_per_rad' parameter of synthetic_model"):
        synthetic_model(lift_mm_per_rad=-1.0)
