"""Tests of the FEM tripod: actuation, markers, regions, gravity sag (softtripod.fem.tripod)."""

import numpy as np
import pytest

from softtripod.errors import ConfigError, NonFiniteError, ShapeError
from softtripod.fem.geometry import rotation_about_axis
from softtripod.fem.integrators import static_equilibrium
from softtripod.fem.tripod import Tripod, kabsch
from softtripod.simulation.disturbances import Push


@pytest.fixture(autouse=True)
def cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("SOFTTRIPOD_CACHE", str(tmp_path_factory.getbasetemp() / "meshes"))


@pytest.fixture(scope="module")
def tripod(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("SOFTTRIPOD_CACHE", str(tmp_path_factory.getbasetemp() / "meshes"))
    try:
        yield Tripod(level="coarse")
    finally:
        mp.undo()


def _equilibrium(tripod, u):
    return tripod.static_pose(u)


def test_kabsch_recovers_a_rigid_motion(rng):
    pts = rng.normal(size=(12, 3)) * 10.0
    R = rotation_about_axis(rng.normal(size=3), 0.8)
    t = rng.normal(size=3)
    R_fit, t_fit = kabsch(pts, pts @ R.T + t)
    np.testing.assert_allclose(R_fit, R, atol=1e-12)
    np.testing.assert_allclose(t_fit, t, atol=1e-12)


def test_model_has_the_kit_mass_and_a_stiff_top_piece(tripod):
    model = tripod.build_model()
    assert model.total_mass() == pytest.approx(0.032, rel=1e-12)
    young = tripod.element_young_kPa()
    assert set(np.unique(young)) == {250.0, 2.5e4}
    assert tripod.fixed_nodes.size == sum(n.size for n in tripod.arm_nodes)
    assert not np.intersect1d(tripod.fixed_nodes, tripod.top_nodes).size


def test_neutral_pose_fixed_positions_and_their_derivative(tripod):
    np.testing.assert_allclose(tripod.fixed_positions(np.zeros(3)),
                               tripod.rest_positions[tripod.fixed_nodes], atol=1e-12)
    u = np.array([0.3, -0.2, 0.5])
    J = tripod.fixed_velocity_per_rad(u)
    h = 1e-6
    for i in range(3):
        du = np.zeros(3)
        du[i] = h
        fd = (tripod.fixed_positions(u + du) - tripod.fixed_positions(u - du)) / (2 * h)
        np.testing.assert_allclose(J[i], fd, atol=1e-6)
    # a clamp moves rigidly: distances between its nodes are kept
    a = tripod.fixed_positions(u)[: tripod.arm_nodes[0].size]
    b = tripod.rest_positions[tripod.arm_nodes[0]]
    np.testing.assert_allclose(np.linalg.norm(a - a[0], axis=1), np.linalg.norm(b - b[0], axis=1))


def test_markers_follow_the_top_piece(tripod):
    x = tripod.rest_positions
    np.testing.assert_allclose(tripod.top_point(x), tripod.geometry.top_point, atol=1e-12)
    R = rotation_about_axis([1.0, 0.0, 0.0], 0.1)
    moved = x @ R.T + [1.0, 2.0, 3.0]
    np.testing.assert_allclose(tripod.markers(moved), tripod.markers(x) @ R.T + [1.0, 2.0, 3.0],
                               atol=1e-10)
    J = tripod.top_point_jacobian(x)
    # a translation of the whole top piece moves P by the same amount
    np.testing.assert_allclose(J @ np.tile([0.0, 1.0, 0.0], tripod.top_nodes.size), [0, 1, 0],
                               atol=1e-8)


def test_top_piece_moves_rigidly(tripod):
    x = _equilibrium(tripod, np.radians([25.0, 5.0, 12.0]))
    ref = tripod.rest_positions[tripod.top_nodes]
    R, t = kabsch(ref, x[tripod.top_nodes])
    assert np.abs(ref @ R.T + t - x[tripod.top_nodes]).max() < 0.1      # mm
    assert np.degrees(np.arccos((np.trace(R) - 1) / 2)) > 2.0           # it did tilt


def test_gravity_sag_converges_with_the_mesh():
    sags = []
    for level in ("coarse", "medium", "fine"):
        t = Tripod(level=level)
        x = _equilibrium(t, np.zeros(3))
        P = t.top_point(x)
        assert abs(P[0]) < 0.05 and abs(P[2]) < 0.05      # symmetric sag
        sags.append(t.geometry.top_point[1] - P[1])
    coarse, medium, fine = sags
    # Linear tetrahedra are too stiff in bending: the sag grows with refinement, by less each time.
    assert 0.3 < coarse < medium < fine < 1.5
    assert fine - medium < 0.6 * (medium - coarse)


@pytest.mark.parametrize("arm", [0, 1, 2])
def test_one_servo_lowers_P_and_moves_it_away_from_its_motor(tripod, arm):
    # working direction: arm i's tip swings inwards, its leg is compressed and P comes down,
    # pushed away from motor i (docs/fem.md, "Workspace")
    P0 = tripod.top_point(_equilibrium(tripod, np.zeros(3)))
    u = np.zeros(3)
    u[arm] = np.radians(15.0)
    d = tripod.top_point(_equilibrium(tripod, u)) - P0
    assert d[1] < -3.0                                 # down
    horizontal = np.array([d[0], 0.0, d[2]])
    assert np.linalg.norm(horizontal) > 1.0
    cosine = horizontal @ tripod.geometry.radial(arm) / np.linalg.norm(horizontal)
    assert cosine < -np.cos(np.radians(10.0))          # away from that motor's azimuth


def test_equal_angles_bring_P_down_through_the_papers_heights(tripod):
    # The range sweep of the kit's working direction: P_y falls monotonically from the flat
    # pose; the paper's heights 10..30 mm lie within u = 3..18 deg (docs/fem.md, "Workspace").
    model = tripod.build_model()
    x = tripod.rest_positions.copy()
    heights = []
    for deg in range(0, 31, 3):
        x = static_equilibrium(model, tripod.fixed_nodes,
                               tripod.fixed_positions(np.radians([deg] * 3)), x0=x)
        P = tripod.top_point(x)
        assert np.hypot(P[0], P[2]) < 0.6                 # stays near the axis
        heights.append(P[1])
    heights = np.array(heights)
    assert np.all(np.diff(heights) < -1.0)
    assert heights[0] > 34.0 and heights[1] > 30.0        # u = 0 and 3 deg
    assert heights[6] < 10.0                              # u = 18 deg
    assert -5.0 < heights[-1] < 2.0                       # u = 30 deg: the top near the base
    # outwards (outside the kit's range) P rises a little instead
    P_out = tripod.top_point(_equilibrium(tripod, np.full(3, -0.1)))
    assert P_out[1] > heights[0]
    # static_pose's continuation lands on the same (bowl) branch as the 3-deg sweep above
    at_12 = tripod.top_point(tripod.static_pose(np.radians([12.0] * 3)))
    assert at_12[1] == pytest.approx(heights[4], abs=0.02)


def test_equal_angles_keep_P_on_the_axis_and_one_arm_keeps_it_in_its_plane(tripod):
    # The mesh has the plate's symmetries (fem/meshing.py): with three equal angles P stays on
    # the y axis to round-off (0.29 mm off it at 0.2 rad with the former, unsymmetric mesh),
    # and with one arm moved, in the vertical plane of that arm's azimuth (the mirror).
    P = tripod.top_point(tripod.static_pose([0.2, 0.2, 0.2]))
    assert np.hypot(P[0], P[2]) < 1e-6                                # mm
    for arm in (0, 1):
        u = np.zeros(3)
        u[arm] = 0.2
        P = tripod.top_point(tripod.static_pose(u))
        assert abs(P @ tripod.geometry.tangential(arm)) < 1e-6        # mm
        assert P @ tripod.geometry.radial(arm) < -1.0                 # pushed away from motor


def test_static_pose_rejects_bad_arguments(tripod):
    with pytest.raises(ValueError, match="'increment_rad' parameter of Tripod.static_pose must be > 0"):
        tripod.static_pose(np.zeros(3), increment_rad=0.0)
    with pytest.raises(ShapeError, match="'u' parameter of Tripod must have shape"):
        tripod.static_pose([0.1, 0.1])


def test_push_region_and_force(tripod):
    nodes = tripod.leg_region(2, 0.5)
    assert nodes.size >= 4 and tripod.free_mask[nodes].all()
    centre = tripod.geometry.leg_point(1, 0.5)
    assert np.hypot(*(tripod.rest_positions[nodes][:, [0, 2]] - centre[[0, 2]]).T).max() <= 6.0 + 1e-9
    push = Push(start_s=0.1, duration_s=0.2, force_mN=(0.0, -50.0, 0.0), leg=2, ramp_s=0.0)
    assert tripod.push_force([push], 0.05) is None
    f = tripod.push_force([push], 0.2)
    np.testing.assert_allclose(f.sum(axis=0), [0.0, -50.0, 0.0])
    assert np.count_nonzero(np.abs(f).sum(axis=1)) == nodes.size


def test_bad_parameters_are_rejected():
    with pytest.raises(ConfigError, match="'level' parameter of Tripod must be one of"):
        Tripod(level="tiny")
    with pytest.raises(ConfigError, match="'law' parameter of Tripod must be one of"):
        Tripod(law="linear")
    with pytest.raises(ValueError, match="'young_kPa' parameter of Tripod must be > 0"):
        Tripod(young_kPa=0.0)
    with pytest.raises(ValueError, match="'poisson' parameter of Tripod must be in"):
        Tripod(poisson=0.5)
    t = Tripod()
    with pytest.raises(ShapeError, match="'u' parameter of Tripod must have shape"):
        t.fixed_positions([0.0, 0.0])
    with pytest.raises(NonFiniteError, match="'u' parameter of Tripod must be finite"):
        t.fixed_positions([0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="'leg' parameter of Tripod.leg_region must be 1, 2 or 3"):
        t.leg_region(0, 0.5)


def test_horizontal_reach_at_20_mm_is_a_few_mm(tripod):
    # docs/fem.md, "Workspace": at P_y = 20 mm with u in 0..30 deg, P moves at most ~3 mm
    # sideways, far from the paper's 10 mm tracking amplitude. The two extreme poses along
    # motor 1's azimuth found by `bench_fem_tripod.py --workspace`:
    P0 = tripod.top_point(_equilibrium(tripod, np.radians([8.93] * 3)))
    towards = tripod.top_point(_equilibrium(tripod, np.radians([1.2, 13.2, 13.2])))
    away = tripod.top_point(_equilibrium(tripod, np.radians([28.9, 1.9, 1.9])))
    radial = tripod.geometry.radial(0)
    for P in (P0, towards, away):
        assert P[1] == pytest.approx(20.0, abs=0.3)
    assert 1.5 < (towards - P0) @ radial < 3.5          # towards motor 1: one arm less inward
    assert -3.5 < (away - P0) @ radial < -1.5           # away: one arm more inward


def test_static_pose_settles_anywhere_in_the_servo_models_range(tripod, rng):
    # 0..60 deg on each arm in any combination (40 random poses all settled when measured; the
    # increments are halved where Newton fails, e.g. on the way to (28.9, 1.9, 1.9) deg)
    model = tripod.build_model()
    flat = tripod.top_point(tripod.static_pose(np.zeros(3), model))
    for u in np.radians(rng.uniform(0.0, 60.0, size=(5, 3))):
        P = tripod.top_point(tripod.static_pose(u, model))
        assert np.all(np.isfinite(P)) and P[1] < flat[1]
