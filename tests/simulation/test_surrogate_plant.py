"""The element-free tripod: kernels, plant conventions, extrapolation warnings, accuracy."""

import warnings

import numpy as np
import pytest
import scipy.linalg

from softtripod.errors import DataFileError, NotResetError, ShapeError
from softtripod.simulation.disturbances import AddedMass, Push
from softtripod.simulation.surrogate_plant import (SurrogateExtrapolationWarning, SurrogateModel,
                                                   SurrogatePlant, SurrogatePlantConfig,
                                                   discretise)

from .surrogate_fixtures import analytic_model


@pytest.fixture(scope="module")
def model():
    return analytic_model()


def _plant(model, disturbances=(), **cfg):
    return SurrogatePlant(SurrogatePlantConfig(**cfg), disturbances, model=model)


@pytest.mark.parametrize("dt", [0.01, 1.0 / 1200.0])
def test_discretisation_is_the_exact_first_order_hold(dt):
    k, d = np.array([3.5e6, 2e6, 4e3]), np.array([1.3e4, 900.0, 20.0])   # overdamped to underdamped
    M = np.zeros((12, 12))
    M[:3, 3:6] = np.eye(3)
    M[3:6, :3] = -np.diag(k)
    M[3:6, 3:6] = -np.diag(d)
    M[3:6, 6:9] = np.diag(k)
    M[6:9, 9:12] = np.eye(3) / dt
    E = scipy.linalg.expm(M * dt)
    phi, g0, g1 = discretise(k, d, dt)
    np.testing.assert_allclose(phi, E[:6, :6], atol=1e-10)
    np.testing.assert_allclose(g0, E[:6, 6:9], atol=1e-10)
    np.testing.assert_allclose(g1, E[:6, 9:12], atol=1e-10)


def test_spline_matches_the_static_map_interpolant(model, rng):
    from softtripod.fem.workspace import StaticMap, range_grid
    g = range_grid()
    U = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1)
    smap = StaticMap(g, np.stack([np.sin(U[..., 0]) + U[..., 1] ** 2, U.sum(-1), U.prod(-1)], -1))
    from softtripod.simulation.surrogate_training import _static_spline
    knots, coef = _static_spline(smap)
    m = SurrogateModel(knots, coef, model.range_rad, model.stiffness, model.damping,
                       model.lead_s, 0.0, model.compliance, model.compliance_angles, model.correction,
                       model.positions, 500.0, 250.0, 0.01)
    for u in rng.uniform(g[0], g[-1], (50, 3)):
        np.testing.assert_allclose(m.P_static(u), smap.P(u), atol=1e-12)


def test_reset_is_the_static_equilibrium_and_steps_settle_on_the_map(model):
    plant = _plant(model)
    u = np.radians([10.0, 30.0, -5.0])
    np.testing.assert_allclose(plant.reset(u), model.P_static(u), atol=1e-12)
    u1 = np.radians([40.0, 0.0, 20.0])
    for _ in range(100):
        P = plant.step(u1, 0.01)
    np.testing.assert_allclose(P, model.P_static(u1), atol=1e-9)
    assert plant.time == pytest.approx(1.0)


def test_push_and_mass_move_the_equilibrium_by_the_compliance(model):
    force = (300.0, -700.0, -200.0)
    plant = _plant(model, (Push(0.0, 10.0, force, 2, 0.7, 0.0), AddedMass(0.02, 3, 0.5, 0.0)))
    P0 = model.P_static(np.zeros(3))
    plant.reset()
    for _ in range(50):
        P = plant.step(np.zeros(3), 0.01)
    C = model.compliance[0, 0, 0]
    C2 = 0.5 * (C[2] + C[3])   # 0.7: between 0.6 and 0.8
    C3 = 0.5 * (C[1] + C[2])   # 0.5: between 0.4 and 0.6
    expected = P0 + C2 @ np.array(force) + C3 @ (0.02 * np.array([0.0, -9810.0, 0.0]))
    np.testing.assert_allclose(P, expected, atol=1e-9)


def test_step_time_and_output_do_not_depend_on_splitting_a_constant_input(model):
    a, b = _plant(model), _plant(model)
    a.reset()
    b.reset()
    u = np.radians([20.0, 20.0, 20.0])
    a.step(u, 0.02)   # u moves linearly in one step of 20 ms ...
    b.step(u / 2, 0.01)   # ... or in two of 10 ms
    b.step(u, 0.01)
    # the lead's derivative estimate is per step, so only the settled states agree
    for _ in range(30):
        Pa, Pb = a.step(u, 0.01), b.step(u, 0.01)
    np.testing.assert_allclose(Pa, Pb, atol=1e-9)


def test_extrapolation_warns_and_the_trained_range_does_not(model):
    plant = _plant(model)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plant.reset()
        plant.step(np.radians([84.0, -30.2, 0.0]), 0.01)   # the servo's held lower limit is inside
    with pytest.warns(SurrogateExtrapolationWarning, match="leave the trained range"):
        plant.step(np.radians([100.0, 0.0, 0.0]), 0.01)
    with pytest.warns(SurrogateExtrapolationWarning, match="young_kPa = 500"):
        _plant(model, young_kPa=500.0).reset()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _plant(model, (Push(0.0, 1.0, (-500.0, -1000.0, 0.0), 1, 0.8),)).reset()   # the paper's
    with pytest.warns(SurrogateExtrapolationWarning, match="push of 3000 mN"):
        _plant(model, (Push(0.0, 1.0, (0.0, -3000.0, 0.0), 1, 0.5),)).reset()


def test_modulus_and_damping_rescale_the_dynamics(model):
    base, stiff = _plant(model), _plant(model, young_kPa=1000.0)
    with pytest.warns(SurrogateExtrapolationWarning):
        stiff.reset()
    base.reset()
    k0, _ = base.kernel(0.001)
    k1, _ = stiff.kernel(0.001)
    # four times E: the same static map, the compliance / 4, the frequencies x 2
    np.testing.assert_allclose(k1.compliance, k0.compliance / 4.0)
    np.testing.assert_allclose(k1.phi, discretise(model.stiffness * 4, model.damping * 4, 0.001)[0])


def test_lag_coefficients_are_the_exact_first_order_hold():
    from softtripod.simulation.surrogate_plant import lag_coefficients
    tau, dt = 0.003, 0.01
    a, b0, b1 = lag_coefficients(tau, dt)
    # y' = (r - y) / tau with r = t / dt (0 -> 1 over the step), y(0) = 0
    exact = 1.0 - tau / dt * (1.0 - np.exp(-dt / tau))
    assert b1 == pytest.approx(exact) and a == pytest.approx(np.exp(-dt / tau))
    assert b0 == pytest.approx(1.0 - a)
    np.testing.assert_array_equal(lag_coefficients(0.0, dt), [0.0, 1.0, 1.0])


def test_bad_use_is_refused(model, tmp_path):
    plant = _plant(model)
    with pytest.raises(NotResetError):
        plant.step(np.zeros(3), 0.01)
    plant.reset()
    with pytest.raises(ShapeError):
        plant.step(np.zeros(2), 0.01)
    with pytest.raises(ValueError):
        plant.step(np.zeros(3), 0.0)
    path = tmp_path / "m.npz"
    model.save(path)
    loaded = SurrogateModel.load(path)
    np.testing.assert_array_equal(loaded.coef, model.coef)
    np.testing.assert_array_equal(loaded.lead_s, model.lead_s)
    (tmp_path / "bad.npz").write_bytes(b"not a model")
    with pytest.raises(DataFileError):
        SurrogateModel.load(tmp_path / "bad.npz")


@pytest.mark.slow
def test_accuracy_against_the_full_fem_on_held_out_inputs():
    """The cached coarse model against the full FEM on the reduced model's held-out inputs
    (trains on first use: about 4 minutes with a cold cache, seconds with a warm one)."""
    from softtripod.simulation.surrogate_training import surrogate_model, validate_surrogate
    figures = validate_surrogate(surrogate_model("coarse"))
    for name, f in figures.items():
        assert f["rms_pct"] <= 2.0, (name, f)
        assert f["max_pct"] <= 5.0, (name, f)
    assert figures["holdout-push-mass"]["range_mm"] > 4.0   # the perturbations did move P


def test_compliance_follows_the_pose_and_the_three_fold_symmetry(model, rng):
    import dataclasses

    from softtripod.simulation.surrogate_plant import leg_rotations
    C = rng.uniform(1e-4, 1e-3, model.compliance.shape)
    m = dataclasses.replace(model, compliance=C)
    g = m.compliance_angles
    u = np.array([g[2], g[0], g[1]])        # a grid pose: no interpolation in the angles
    force = np.array([200.0, -400.0, 100.0])
    R = leg_rotations()
    for leg in (1, 2, 3):
        plant = _plant(m, (Push(0.0, 10.0, tuple(force), leg, 0.8, 0.0),))
        shift = plant.reset(u) - m.P_static(u)
        k = leg - 1
        # leg k at pose u is leg 1 at the pose u'_j = u_(j + k) mod 3, turned by R_k
        idx = [int(np.flatnonzero(g == u[(j + k) % 3])[0]) for j in range(3)]
        expected = R[k] @ C[idx[0], idx[1], idx[2], 3] @ R[k].T @ force
        np.testing.assert_allclose(shift, expected, rtol=1e-12, atol=1e-15)


def test_scenario_plant_table_builds_the_element_free_plant(model, tmp_path):
    import tomllib

    from softtripod import scenarios
    from softtripod.errors import ConfigError
    from softtripod.experiments.scenario import Scenario
    model.save(tmp_path / "m.npz")
    data = tomllib.loads(scenarios.path("examples/step_y.toml").read_text())
    data.pop("uncertainty", None)
    scenario = Scenario.from_dict({**data, "plant": {"kind": "surrogate", "model": "m.npz"}},
                                  base_dir=tmp_path)
    plant = scenario.build_plant()
    assert isinstance(plant, SurrogatePlant)
    np.testing.assert_allclose(plant.reset(), model.P_static(np.zeros(3)))
    with pytest.raises(ConfigError, match="young"):
        Scenario.from_dict({**data, "plant": {"kind": "surrogate", "young": 3.0}},
                           base_dir=tmp_path).check()     # at load time, before any training
