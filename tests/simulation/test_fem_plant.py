"""Tests of the FEM tripod plant (softtripod.simulation.fem_plant)."""

import numpy as np
import pytest

from softtripod.control import build_controller
from softtripod.errors import ConfigError, NotResetError, ParameterError, ShapeError
from softtripod.fem.condensation import condense
from softtripod.simulation.disturbances import AddedMass, Push
from softtripod.simulation.fem_plant import FemPlantConfig, FemTripodPlant, build_fem_plant
from softtripod.simulation.plant import Plant
from softtripod.simulation.references import StepReference
from softtripod.simulation.runner import run_closed_loop

from softtripod.model.angles import U_MAX_RAD, U_MIN_RAD

U0 = np.zeros(3)                        # the kit's rest pose (P_y about 32.7 mm, coarse)


@pytest.fixture(autouse=True)
def cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("SOFTTRIPOD_CACHE", str(tmp_path_factory.getbasetemp() / "meshes"))


def test_is_a_plant_and_refuses_step_before_reset():
    plant = FemTripodPlant()
    assert isinstance(plant, Plant) and plant.n_inputs == 3
    with pytest.raises(NotResetError, match=r"FemTripodPlant.step\(\) called before reset"):
        plant.step(np.zeros(3), 0.01)
    for call in (plant.markers, plant.snapshot, lambda: plant.position, lambda: plant.time):
        with pytest.raises(NotResetError):
            call()


def test_reset_settles_and_reports_consistent_outputs():
    plant = FemTripodPlant()
    P = plant.reset(U0)
    assert plant.time == 0.0
    np.testing.assert_allclose(plant.markers().mean(axis=0), P)
    np.testing.assert_allclose(plant.position, P)
    assert plant.snapshot().shape == (plant.mesh.n_nodes, 3)
    # at rest: a step with the same angles keeps P (static equilibrium)
    P1 = plant.step(U0, 0.01)
    np.testing.assert_allclose(P1, P, atol=1e-6)
    assert plant.time == pytest.approx(0.01)
    # a second reset starts again from scratch
    plant.step(U0 + 0.1, 0.05)
    np.testing.assert_allclose(plant.reset(U0), P, atol=1e-9)


def test_internal_steps_split_the_call():
    plant = FemTripodPlant(FemPlantConfig(internal_dt_s=0.005))
    plant.reset(U0)
    plant.step(U0 + 0.05, 0.02)
    assert plant.integrator.stats.steps >= 4
    times = plant.step_times_s
    assert times["integrator"] > 0.0 and times["actuation"] > 0.0


@pytest.mark.slow
def test_whole_servo_range_in_0p3_s_stays_stable():
    # From the lower limit (arms 30 deg below horizontal) to the upper one (arms near vertical)
    # in 0.3 s on all arms, hold, and back: P rises by about 48 mm and comes back.
    plant = FemTripodPlant()
    lo, hi = U_MIN_RAD, U_MAX_RAD
    P_low = plant.reset(np.full(3, lo))
    for k in range(1, 31):
        P = plant.step(np.full(3, lo + (hi - lo) * k / 30), 0.01)
        assert np.all(np.isfinite(P))
    for _ in range(40):                                 # then hold for 0.4 s
        P = plant.step(np.full(3, hi), 0.01)
    assert np.abs(plant.velocities()).max() < 5.0       # mm/s: it has come to rest
    static = FemTripodPlant().reset(np.full(3, hi))
    np.testing.assert_allclose(P, static, atol=0.3)     # the same equilibrium
    assert P[1] > P_low[1] + 40.0
    for _ in range(30):                                 # back to the lower limit in 0.3 s
        P = plant.step(np.full(3, lo), 0.01)
    for _ in range(40):
        P = plant.step(np.full(3, lo), 0.01)
    np.testing.assert_allclose(P, P_low, atol=0.3)


def test_push_moves_P_during_the_window_only():
    push = Push(start_s=0.05, duration_s=0.15, force_mN=(0.0, -500.0, 0.0), leg=1, position=0.5)
    plant = FemTripodPlant(disturbances=[push])
    P0 = plant.reset(U0)
    trace = [plant.step(U0, 0.01) for _ in range(40)]
    during = trace[18]                                  # t = 0.19 s
    assert during[1] < P0[1] - 0.06                     # 0.5 N presses P down ~0.11 mm
    np.testing.assert_allclose(trace[-1], P0, atol=0.01)  # released at 0.2 s: back by 0.4 s


def test_added_mass_lowers_P_from_its_start():
    plant = FemTripodPlant(disturbances=[AddedMass(mass_kg=0.01, leg=2, position=0.8,
                                                   start_s=0.1)])
    P0 = plant.reset(U0)
    mass0 = plant.model.total_mass()
    for _ in range(8):
        P = plant.step(U0, 0.01)
    np.testing.assert_allclose(P, P0, atol=1e-6)        # not glued yet
    for _ in range(40):
        P = plant.step(U0, 0.01)
    assert plant.model.total_mass() == pytest.approx(mass0 + 0.01)
    # 10 g on leg 2 near the top: P ~0.08 mm down (the stretched legs are stiff)
    assert P[1] < P0[1] - 0.04 and np.linalg.norm(P - P0) > 0.05
    glued = FemTripodPlant(disturbances=[AddedMass(mass_kg=0.01, leg=2, position=0.8)])
    np.testing.assert_allclose(glued.reset(U0), P, atol=0.01)  # same rest as glued from t = 0


def test_build_from_a_scenario_table():
    plant = build_fem_plant({"kind": "fem", "mesh": "coarse", "young_kPa": 300.0,
                             "integrator": "newmark"}, [Push(0.1, 0.1, (0.0, -10.0, 0.0))])
    assert plant.config.young_kPa == 300.0 and len(plant.disturbances) == 1
    with pytest.raises(ConfigError, match="unknown key 'plant.stiffness'"):
        build_fem_plant({"kind": "fem", "stiffness": 3.0}, ())
    with pytest.raises(ConfigError, match="'plant.mesh' must be one of"):
        build_fem_plant({"mesh": "huge"}, ())
    with pytest.raises(ConfigError, match="'plant.young_kPa' must be a number"):
        build_fem_plant({"young_kPa": "soft"}, ())
    with pytest.raises(ConfigError, match="invalid 'scenario.plant'.*'internal_dt_s'"):
        build_fem_plant({"internal_dt_s": -0.01}, (), path="scenario.plant")
    with pytest.raises(ConfigError, match="'poisson' parameter of FemPlantConfig"):
        build_fem_plant({"poisson": 0.5}, ())


@pytest.mark.parametrize("bad, name", [({"poisson": 0.5}, "poisson"), ({"damping": -0.1}, "damping"),
                                       ({"internal_dt_s": 0.1}, "internal_dt_s")])
def test_config_checks_raise_the_package_s_parameter_error(bad, name):
    with pytest.raises(ParameterError, match=f"'{name}' parameter of FemPlantConfig"):
        FemPlantConfig(**bad)


def test_newmark_integrator_runs_and_agrees_at_rest():
    a = FemTripodPlant(FemPlantConfig(integrator="newmark"))
    b = FemTripodPlant()
    np.testing.assert_allclose(a.reset(U0), b.reset(U0), atol=1e-9)
    for _ in range(5):
        P = a.step(U0 + 0.02, 0.01)
    assert np.all(np.isfinite(P)) and P[1] > a.reset(U0)[1] + 0.3   # arms up: P up


def test_bad_step_arguments_lose_nothing():
    plant = FemTripodPlant()
    P = plant.reset(U0)
    with pytest.raises(ShapeError, match="'u' parameter of FemTripodPlant.step must have shape"):
        plant.step([0.1, 0.2], 0.01)
    with pytest.raises(ValueError, match="'dt' parameter of FemTripodPlant.step must be > 0"):
        plant.step(U0, 0.0)
    assert plant.time == 0.0
    np.testing.assert_allclose(plant.position, P)
    with pytest.raises(ConfigError, match="'disturbances' parameter of FemTripodPlant"):
        FemTripodPlant(disturbances=["push"]).reset()


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["proposed", "pid"])
def test_closed_loop_controllers_run_unchanged_on_the_fem_plant(kind):
    # The plant in the package's own loop (servo model, motion capture, runner) with a controller
    # built on the FEM-condensed model. How well each controller tracks here is the experiments'
    # subject; this checks the interface: the run completes, reacts, and stays bounded.
    plant = FemTripodPlant()
    model = condense(plant, U0)
    P0 = plant.reset(U0)
    target = P0 + np.array([1.0, -1.0, -0.5])           # within the reach (docs/fem.md)
    ref = StepReference([(0.0, P0), (0.1, target)], smoothing_s=0.1)
    table = {"kind": kind, "settling_time_s": 0.3}
    if kind == "proposed":
        table["differentiator"] = {"method": "high-gain", "order": 2, "epsilon": 0.01}
    controller = build_controller(table, model, 120.0)
    result = run_closed_loop(plant, controller, ref, 0.5, u0=U0, dt_s=1.0 / 240.0)
    assert len(result) == 60                              # 120 Hz for 0.5 s
    assert np.all(np.isfinite(result.P_true)) and np.all(np.isfinite(result.u_applied))
    assert np.abs(result.P_true - P0).max() < 20.0
    assert np.abs(result.u_cmd - U0).max() > np.radians(0.1)
    np.testing.assert_allclose(result.P_true[-1], plant.position, atol=1.0)


def test_closed_loop_on_the_fem_plant_reaches_the_target():
    # A PID built on the FEM-condensed model (its B sets the direction and size of each
    # command) brings P to a 1.5 mm step within the servos' whole-degree resolution; with B's
    # sign flipped the same loop runs away to the range limits (measured: 37 mm off). The
    # condensed model's poles (-73 to -2336 1/s) make it a quasi-static plant at 120 Hz, which
    # is why the settling time asked for is short.
    plant = FemTripodPlant()
    model = condense(plant, U0)
    P0 = plant.reset(U0)
    target = P0 + np.array([1.0, -1.0, -0.5])
    ref = StepReference([(0.0, P0), (0.1, target)], smoothing_s=0.1)
    controller = build_controller({"kind": "pid", "settling_time_s": 0.05}, model, 120.0)
    result = run_closed_loop(plant, controller, ref, 0.8, u0=U0, dt_s=1.0 / 240.0)
    error = np.linalg.norm(result.P_true - target, axis=1)
    late = result.t >= 0.6
    # measured (coarse mesh): 1.5 mm at the step, 0.33 mm at 0.3 s, 0.04-0.09 mm from 0.6 s on
    assert error[0] == pytest.approx(1.5, abs=0.01)
    assert error[(result.t >= 0.3) & (result.t < 0.4)].max() < 0.8
    assert error[late].max() < 0.25, error[late]
