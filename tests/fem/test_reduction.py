"""Reduced-order tripod (coarse mesh): kernels, static poses at the training points, energy, plant."""

import dataclasses

import numpy as np
import pytest

from softtripod import scenarios
from softtripod.errors import DataFileError
from softtripod.fem.reduction import (ReducedTripodModel, ReductionSettings, ecsw_weights,
                                      enrich_basis, pod_basis)
from softtripod.fem.tripod import Tripod
from softtripod.simulation.disturbances import AddedMass, Push
from softtripod.simulation.fem_plant import FemPlantConfig, FemTripodPlant
from softtripod.simulation.reduced_plant import (ReducedPlantConfig, ReducedTripodPlant,
                                                 TrainingRun, perturbation_displacements,
                                                 run_inputs, training_runs)

#: Training poses (rad): rest, equal arms up and down, one arm at a time, a mixed pose.
POSES = np.radians([[0, 0, 0], [10, 10, 10], [25, 25, 25], [-15, -15, -15], [20, 0, 0],
                    [0, 20, 0], [0, 0, 20], [5, 25, -10]])


@pytest.fixture(scope="module")
def trained():
    """A small reduced model: static poses at POSES plus 1 s of a swing of the arms."""
    tripod = Tripod(level="coarse")
    xs = [tripod.static_pose(u) for u in POSES]
    us = list(POSES)
    run = TrainingRun("swing", 1.0, lambda t: np.radians(10.0 + 8.0 * np.sin(
        2 * np.pi * 2.0 * t + np.arange(3) * 2.1)))
    rec = run_inputs(FemTripodPlant(FemPlantConfig(), tripod=tripod), run, 0.01, 2, True)
    xs = np.concatenate([np.asarray(xs), rec["x"]])
    us = np.concatenate([np.asarray(us), rec["u"]])
    settings = ReductionSettings(energy_tolerance=1e-7, ecsw_tolerance=3e-3)
    return tripod, ReducedTripodModel.train(tripod, xs, us, settings), xs


def test_pod_energy_criterion_and_orthonormal_basis(rng):
    snaps = rng.normal(size=(30, 5)) @ np.diag([10.0, 3.0, 1.0, 0.01, 0.001]) @ rng.normal(size=(5, 40))
    V, s = pod_basis(snaps, 1e-4, 10)
    assert V.shape == (30, 3)  # the last two directions hold < 1e-4 of the energy
    np.testing.assert_allclose(V.T @ V, np.eye(3), atol=1e-12)


def test_ecsw_weights_fit_to_the_tolerance(rng):
    G = rng.uniform(0.0, 1.0, size=(60, 200))
    b = G.sum(axis=1)
    idx, w, rel = ecsw_weights(G, b, 1e-3)
    assert rel <= 1e-3 and np.all(w > 0) and idx.size < 200
    assert np.linalg.norm(G[:, idx] @ w - b) <= 1e-3 * np.linalg.norm(b)


def test_unsampled_reduction_equals_the_projected_full_force(trained):
    """All elements with weight 1: the kernel's force and tangent are V^T f_int and V^T K V."""
    tripod, rom, _ = trained
    n = tripod.mesh.n_tets
    full = ReducedTripodModel(tripod, rom.V, rom.xbar, np.arange(n), np.ones(n), rom.q_rest)
    u = np.radians([12.0, 3.0, -4.0])
    q = rom.q_rest + 0.3 * rom.V.reshape(-1, rom.r)[:, :].T @ np.ones(rom.V.size // rom.r) / 50
    x = full.full_positions(q, u)
    Vf = rom.V.reshape(-1, rom.r)
    expected = Vf.T @ tripod.build_model().internal_force(x)[full.free_nodes].reshape(-1)
    got, _ = full.forces(q, u)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    # tangent against central differences of the reduced force
    K = full.tangent(q, u)
    h = 1e-5
    fd = np.column_stack([(full.forces(q + h * e, u)[0] - full.forces(q - h * e, u)[0]) / (2 * h)
                          for e in np.eye(rom.r)])
    np.testing.assert_allclose(K, 0.5 * (fd + fd.T), rtol=0, atol=1e-6 * np.abs(K).max())


def test_training_rows_add_up_to_the_projected_full_force(trained):
    """The ECSW training matrix: one row V_e^T f_e per element, summing to V^T f_int."""
    from softtripod.fem import reduced_kernels as rk

    tripod, rom, _ = trained
    model = tripod.build_model()
    u = np.radians([12.0, 3.0, -4.0])
    x = rom.full_positions(rom.static_pose(u), u)
    kind = np.where(rom._free_index >= 0, -1, 0)
    V_nodes = np.zeros((tripod.n_nodes, 3, rom.r))
    V_nodes[rom.free_nodes] = rom.V
    rows = np.full((tripod.mesh.n_tets, rom.r), np.nan)
    assert rk.element_projected_forces(model._law, x, model._tets, model._grads, model._vol,
                                       model._mu, model._lam, kind, V_nodes, rows) == 0
    expected = rom.V.reshape(-1, rom.r).T @ model.internal_force(x)[rom.free_nodes].reshape(-1)
    np.testing.assert_allclose(rows.sum(axis=0), expected, rtol=1e-9,
                               atol=1e-9 * np.abs(expected).max())
    clamped = (kind[model._tets] >= 0).all(axis=1)
    assert clamped.any() and np.all(rows[clamped] == 0.0)


def test_both_plants_halve_a_step_too_large_for_newton(trained):
    """0 -> 60 deg in one 10 ms step: the shared stepping halves the internal step and recovers."""
    tripod, rom, _ = trained
    u = np.radians([60.0, 0.0, 30.0])
    for plant in (FemTripodPlant(FemPlantConfig(), tripod=tripod),
                  ReducedTripodPlant(ReducedPlantConfig(), model=rom)):
        P0 = plant.reset(np.zeros(3))
        P = plant.step(u, 0.01)
        assert plant.substep_halvings > 0, type(plant).__name__
        assert np.isfinite(P).all() and P[1] > P0[1] + 5.0    # arms up: P up
        np.testing.assert_array_equal(plant.angles, u)
        assert plant.time == pytest.approx(0.01)
        np.testing.assert_allclose(plant.markers().mean(axis=0), plant.position, atol=1e-9)


def test_reduced_clamp_velocities_are_the_mean_over_the_last_step(trained):
    tripod, rom, _ = trained
    plant = ReducedTripodPlant(ReducedPlantConfig(), model=rom)
    plant.reset(np.zeros(3))
    u = np.radians([5.0, 0.0, -3.0])
    plant.step(u, 0.02)  # two internal steps of 10 ms
    expected = (tripod.fixed_positions(u) - tripod.fixed_positions(np.zeros(3))) / 0.02
    np.testing.assert_allclose(plant.velocities()[tripod.fixed_nodes], expected, rtol=1e-12,
                               atol=1e-9)


def test_static_poses_at_the_training_points_within_one_percent_of_the_range(trained):
    tripod, rom, xs = trained
    P_full = np.array([tripod.top_point(x) for x in xs[:len(POSES)]])
    span = float(np.max(P_full.max(axis=0) - P_full.min(axis=0)))
    for u, P in zip(POSES, P_full):
        q = rom.static_pose(u)
        P_red = tripod.top_point(rom.full_positions(q, u))
        assert np.linalg.norm(P_red - P) <= 0.01 * span, (np.degrees(u), P_red, P)


def test_energy_does_not_grow_in_free_vibration(trained):
    """Undamped, clamps held: kinetic + weighted strain - gravity work never increases."""
    tripod, rom, _ = trained
    undamped = Tripod(level="coarse", rayleigh_stiffness=0.0)
    model = ReducedTripodModel(undamped, rom.V, rom.xbar, rom.elements, rom.weights, rom.q_rest)
    plant = ReducedTripodPlant(ReducedPlantConfig(damping=0.0), model=model)
    plant.reset(np.zeros(3))
    # Released from the reduced static pose of another angle: the arms snap back to rest.
    plant._q = model.static_pose(np.radians([8.0, 0.0, 0.0]))
    plant._x_old = model.local_positions(plant._q, np.zeros(3))

    def total():
        kinetic, elastic = plant.energy()
        return kinetic + elastic - float(model.gravity_r @ plant._q)

    energies = [total()]
    for _ in range(80):
        plant.step(np.zeros(3), 0.005)
        energies.append(total())
    e = np.asarray(energies)
    assert np.all(np.diff(e) <= 1e-9 * abs(e[0]) + 1e-6)
    assert e[-1] < e[0]  # implicit Euler dissipates


def test_plant_follows_the_full_model_and_its_perturbations(trained):
    tripod, rom, _ = trained
    run = TrainingRun("swing", 0.5, lambda t: np.radians(10.0 + 8.0 * np.sin(
        2 * np.pi * 2.0 * t + np.arange(3) * 2.1)))
    full = run_inputs(FemTripodPlant(FemPlantConfig(), tripod=tripod), run)
    red = run_inputs(ReducedTripodPlant(ReducedPlantConfig(), model=rom), run)
    span = np.max(full["P"].max(axis=0) - full["P"].min(axis=0))
    # on its own training input (measured: max 0.57 % of the range); held out: see below
    assert np.max(np.linalg.norm(red["P"] - full["P"], axis=1)) < 0.01 * span
    # A push lowers P while it acts and P comes back; a mass lowers it and stays.
    push = Push(0.05, 0.1, (-500.0, -1000.0, 0.0), 1, 0.8, 0.02)
    plant = ReducedTripodPlant(ReducedPlantConfig(), (push, AddedMass(0.02, 2, 0.5, 0.3)),
                               model=rom)
    P0 = plant.reset()
    ys = [plant.step(np.zeros(3), 0.01)[1] for _ in range(50)]
    assert min(ys[5:14]) < P0[1] - 0.02
    assert abs(ys[28] - P0[1]) < 0.02 and ys[-1] < P0[1] - 0.005
    assert np.allclose(plant.markers().mean(axis=0), plant.position)


def test_reduced_model_on_a_held_out_input(trained):
    # An input the model was not trained on (three sines of other frequencies, phases and
    # offsets than the training swing): error of P against the full FEM, as % of P's range.
    # Goals (docs/reduction.md): RMS <= 2 %, max <= 5 %. Measured (coarse mesh, this small
    # training set): RMS 0.91 %, max 1.31 % of a 5.6 mm range.
    tripod, rom, _ = trained
    run = TrainingRun("held-out", 0.5, lambda t: np.radians(8.0 + 7.0 * np.sin(
        2 * np.pi * np.array([1.3, 2.7, 3.1]) * t + np.array([0.4, 1.9, 3.3]))))
    full = run_inputs(FemTripodPlant(FemPlantConfig(), tripod=tripod), run)
    red = run_inputs(ReducedTripodPlant(ReducedPlantConfig(), model=rom), run)
    span = np.max(full["P"].max(axis=0) - full["P"].min(axis=0))
    error = np.linalg.norm(red["P"] - full["P"], axis=1)
    rms_pct = 100.0 * np.sqrt(np.mean(error ** 2)) / span
    max_pct = 100.0 * error.max() / span
    assert span > 4.0
    assert rms_pct <= 2.0 and max_pct <= 5.0            # the documented goals
    assert rms_pct < 1.2 and max_pct < 1.8, (rms_pct, max_pct)  # near the measured values


def test_save_and_load_round_trip_and_refuse_another_tripod(trained, tmp_path):
    tripod, rom, _ = trained
    path = tmp_path / "rom.npz"
    rom.save(path)
    back = ReducedTripodModel.load(path, tripod)
    np.testing.assert_array_equal(back.V, rom.V)
    np.testing.assert_array_equal(back.weights, rom.weights)
    with pytest.raises(DataFileError):
        ReducedTripodModel.load(path, Tripod(level="coarse", young_kPa=300.0))
    assert dataclasses.replace(ReducedPlantConfig(), model=str(path)).fem_config().mesh == "coarse"


def test_a_reduced_run_through_simulate_writes_the_full_runs_columns(trained, tmp_path):
    import shutil

    from softtripod.cli.main import main

    tripod, rom, _ = trained
    paper = scenarios.ROOT / "paper"
    shutil.copy(paper / "model_identified.toml", tmp_path / "model_identified.toml")
    rom.save(tmp_path / "rom.npz")
    text = (paper / "step_y.toml").read_text()
    assert 'kind = "fem"' in text
    (tmp_path / "fem.toml").write_text(text)
    (tmp_path / "reduced.toml").write_text(
        text.replace('kind = "fem"', 'kind = "reduced"\nmodel = "rom.npz"'))
    headers = {}
    for kind in ("fem", "reduced"):
        out = tmp_path / kind
        assert main(["simulate", str(tmp_path / f"{kind}.toml"), "--out", str(out),
                     "--duration", "0.3", "--no-plots"]) == 0
        lines = (out / "log.csv").read_text().splitlines()
        headers[kind] = [line for line in lines if not line.startswith("#")][0]
        assert len(lines) > 30
    assert headers["fem"] == headers["reduced"]


def test_reproduce_plant_override_reaches_every_experiment():
    from softtripod.experiments.manifest import EXPERIMENTS, load_manifest
    from softtripod.experiments.reproduce import _with_plant_kind, scenario_table

    manifest = load_manifest()
    reduced = _with_plant_kind(manifest, "reduced")
    assert reduced.base_dir == manifest.base_dir
    for quick in (False, True):
        for exp in EXPERIMENTS:
            table = scenario_table(reduced, exp, "proposed", None, quick)["plant"]
            assert table["kind"] == "reduced" and table["mesh"] == "coarse"


def test_enriched_basis_holds_the_perturbation_shapes_and_stays_orthonormal(rng):
    V, _ = np.linalg.qr(rng.normal(size=(60, 5)))
    inside = V @ rng.normal(size=(5, 2))                   # already in span(V): adds nothing
    outside = rng.normal(size=(60, 3))
    Vp = enrich_basis(V, np.hstack([inside, outside, np.zeros((60, 1))]))
    assert Vp.shape == (60, 8)
    np.testing.assert_array_equal(Vp[:, :5], V)            # the POD modes are kept as they are
    np.testing.assert_allclose(Vp.T @ Vp, np.eye(8), atol=1e-12)
    np.testing.assert_allclose(Vp @ (Vp.T @ outside), outside, atol=1e-10)


def test_perturbation_pairs_of_the_training_runs_are_on_the_snapshot_grid():
    """Every pair names settled snapshots at the same angles, inside its run."""
    runs = training_runs()
    pairs = [(run, pair) for run in runs for pair in run.perturbation_pairs]
    assert len(pairs) == 12  # three pushes and one mass on each leg
    for run, (loaded, free) in pairs:
        assert 0.0 <= free < loaded <= run.duration_s
        np.testing.assert_allclose(run.angles(loaded), run.angles(free), atol=1e-12)
        pushes = [d for d in run.disturbances if isinstance(d, Push)]
        masses = [d for d in run.disturbances if isinstance(d, AddedMass)]
        assert all(d.scale(free) == 0.0 for d in pushes)
        assert any(d.scale(loaded) == 1.0 for d in pushes) or any(
            d.active(loaded) and not d.active(free) for d in masses)
    # Displacements come out as loaded minus free snapshot, on the runs' own rows.
    x = np.arange(2 * 200 * 3, dtype=float).reshape(2 * 200, 1, 3)
    names = [run.name for run in runs[:1]] + ["push-leg1"]
    snaps = {"x": x, "run": np.repeat([0, 1], 200), "names": names}
    push = next(run for run in runs if run.name == "push-leg1")
    d = perturbation_displacements(snaps, [runs[0], push], every=2)
    assert d.shape == (3, 1, 3)
    np.testing.assert_array_equal(d[0], x[200 + 27] - x[200 + 9])  # 0.54 s and 0.18 s


def test_perturbation_modes_carry_a_push_the_pod_basis_misses(trained):
    """A push held at rest: with its own displacement in the basis the reduced P under it is close."""
    tripod, _, xs = trained
    push = Push(0.1, 0.5, (-500.0, -1000.0, 0.0), 1, 0.8, 0.05)
    run = TrainingRun("push", 0.6, lambda t: np.zeros(3), (push,), ((0.5, 0.08),))
    full = run_inputs(FemTripodPlant(FemPlantConfig(), (push,), tripod=tripod), run, 0.01, 2, True)
    snaps = {"x": np.concatenate([xs, full["x"]]), "run": np.r_[np.zeros(len(xs), int),
                                                                 np.ones(len(full["x"]), int)],
             "names": ["poses", "push"]}
    us = np.concatenate([np.concatenate([POSES, np.zeros((len(xs) - len(POSES), 3))]),
                         full["u"]])
    shapes = perturbation_displacements(snaps, [TrainingRun("poses", 1.0, run.angles), run], 2)
    # A coarse energy criterion, as the full training set's large motions make it for pushes.
    settings = ReductionSettings(energy_tolerance=1e-3, ecsw_tolerance=1e-2)
    errors = {}
    for label, perturbations in (("pod", None), ("enriched", shapes)):
        model = ReducedTripodModel.train(tripod, snaps["x"], us, settings,
                                         perturbations=perturbations)
        red = run_inputs(ReducedTripodPlant(ReducedPlantConfig(), (push,), model=model), run)
        errors[label] = float(np.linalg.norm(red["P"][-10] - full["P"][-10]))  # t = 0.5 s
        assert model.info["perturbation_modes"] == (0 if perturbations is None else 1)
    sag = float(np.linalg.norm(full["P"][-10] - full["P"][0]))
    assert sag > 0.5
    # measured: 0.055 mm without, 0.0003 mm with the push's own displacement
    assert errors["enriched"] < 0.01 * sag and errors["enriched"] < 0.1 * errors["pod"], errors


@pytest.mark.slow
def test_validation_report_from_a_relative_folder(trained, tmp_path, monkeypatch):
    """What ``softtripod reduce`` writes, run from the user's folder with relative paths."""
    from softtripod.experiments.reduction_report import validate_reduced_model

    tripod, rom, _ = trained
    monkeypatch.chdir(tmp_path)
    rom.save("rom.npz")
    rep = validate_reduced_model(rom, "rom.npz", FemPlantConfig(), "rom-report", ["step_y"],
                                 controllers=("proposed",), sweep=False)
    assert (tmp_path / "rom-report" / "report.md").is_file()
    assert (tmp_path / "rom-report" / "validation.json").is_file()
    assert {row["name"] for row in rep["holdout"]} >= {"holdout-push-mass"}
    (row,) = rep["experiments"]
    # The replay is the model's own error: far below the closed loops' difference's scale here.
    assert 0.0 < row["replay"]["rms_pct"] < 5.0 and row["replay"]["range_mm"] > 5.0
    assert np.isfinite(row["sensitivity"]["rms_pct"]) and np.isfinite(row["rms_pct"])
    text = (tmp_path / "rom-report" / "report.md").read_text()
    assert "open loop" in text and "sensitivity" in text


def test_reduced_plant_reports_the_clamp_torque_and_drives_a_loaded_servo(trained):
    tripod, rom, _ = trained
    full = FemTripodPlant(FemPlantConfig(), tripod=tripod)
    red = ReducedTripodPlant(ReducedPlantConfig(), model=rom)
    full.reset(np.zeros(3))
    red.reset(np.zeros(3))
    np.testing.assert_allclose(red.clamp_torque_Nmm, full.clamp_torque_Nmm, rtol=0.02)
    assert set(red.diagnostics()) == {"tau"}
    loaded = ReducedTripodPlant(ReducedPlantConfig(servo="sg90"), model=rom)
    loaded.reset(np.zeros(3))
    c = loaded.config.fem_config().torque_servo_config()
    np.testing.assert_allclose(loaded.clamp_torque_Nmm,
                               c.holding_torque_Nmm(np.zeros(3), loaded.angles), atol=0.05)
    for _ in range(10):
        loaded.step(np.radians([10.0, 0.0, 0.0]), 1 / 240)
    assert set(loaded.diagnostics()) == {"tau", "u_clamp"}
    assert np.isfinite(loaded.position).all()


def test_a_truncated_or_altered_reduced_model_is_refused_and_its_cache_entry_rebuilt(
        trained, tmp_path, monkeypatch, caplog):
    import logging

    from softtripod.simulation import reduced_plant

    tripod, rom, _ = trained
    path = tmp_path / "rom.npz"
    rom.save(path)
    with np.load(path) as data:
        stored = {k: np.array(data[k]) for k in data.files}
    stored["weights"] = stored["weights"] * 1.01
    np.savez(path, **stored)
    with pytest.raises(DataFileError, match="does not match its hash"):
        ReducedTripodModel.load(path, tripod)
    rom.save(path)
    path.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(DataFileError, match="BadZipFile"):
        ReducedTripodModel.load(path, tripod)
    # the cache: a truncated entry is rebuilt (here by a stand-in trainer) with one warning line
    monkeypatch.setattr(reduced_plant, "model_path", lambda config, settings=None: path)
    monkeypatch.setattr(reduced_plant, "_tripod_of", lambda config: tripod)
    monkeypatch.setattr(reduced_plant, "collect_snapshots", lambda *a, **k: {
        "wall_s": np.zeros(1), "cached": True, "names": ["swing"]})
    monkeypatch.setattr(reduced_plant, "train_model", lambda t, snaps, settings: rom)
    with caplog.at_level(logging.WARNING):
        built = reduced_plant.reduced_model(FemPlantConfig())
    assert built is rom
    (line,) = [r.getMessage() for r in caplog.records if r.name == "softtripod.cache"]
    assert "reduced model is not usable" in line and "BadZipFile" in line and "\n" not in line
    back = ReducedTripodModel.load(path, tripod)        # healed on disk
    np.testing.assert_array_equal(back.weights, rom.weights)
