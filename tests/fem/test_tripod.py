"""Tests of the FEM tripod: actuation, markers, regions, gravity sag (softtripod.fem.tripod)."""

import numpy as np
import pytest

from softtripod.errors import ConfigError, NonFiniteError, ShapeError
from softtripod.fem.geometry import rotation_about_axis
from softtripod.fem.integrators import static_equilibrium
from softtripod.fem.assembly import assemble
from softtripod.fem.tripod import Tripod, kabsch
from softtripod.model.angles import U_MAX_RAD, U_MIN_RAD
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


def test_fixed_positions_and_their_derivative(tripod):
    # the construction pose (assembly 0) is the mesh; the working pose moves every clamp
    np.testing.assert_allclose(tripod.fixed_positions(np.zeros(3), assembly=0.0),
                               tripod.rest_positions[tripod.fixed_nodes], atol=1e-12)
    moved = tripod.fixed_positions(np.zeros(3)) - tripod.rest_positions[tripod.fixed_nodes]
    assert np.linalg.norm(moved, axis=1).min() > 10.0                   # mm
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
    x = _equilibrium(tripod, np.radians([25.0, -10.0, 5.0]))
    ref = tripod.rest_positions[tripod.top_nodes]
    R, t = kabsch(ref, x[tripod.top_nodes])
    assert np.abs(ref @ R.T + t - x[tripod.top_nodes]).max() < 0.1      # mm
    assert np.degrees(np.arccos((np.trace(R) - 1) / 2)) > 2.0           # it did tilt


def test_gravity_sag_converges_with_the_mesh():
    # In the construction pose (flat, clamps as built): the plate's own sag under gravity.
    sags = []
    for level in ("coarse", "medium", "fine"):
        t = Tripod(level=level)
        model = t.build_model()
        x = static_equilibrium(model, t.fixed_nodes, t.fixed_positions(np.zeros(3), assembly=0.0))
        P = t.top_point(x)
        assert abs(P[0]) < 0.05 and abs(P[2]) < 0.05      # symmetric sag
        sags.append(t.geometry.top_point[1] - P[1])
    coarse, medium, fine = sags
    # Linear tetrahedra are too stiff in bending: the sag grows with refinement, by less each time
    # (0.465, 0.750, 0.982 mm on the symmetric meshes: steps of 0.285 then 0.232 mm; the medium
    # mesh spends more of its nodes in the rigid clamps than the others).
    assert 0.3 < coarse < medium < fine < 1.5
    assert fine - medium < 0.9 * (medium - coarse)


def test_assembly_reaches_the_same_pose_whatever_the_increments(tripod, tmp_path, monkeypatch):
    few, many = assemble(tripod, increments=10), assemble(tripod, increments=60)
    assert np.abs(few - many).max() < 1e-6                               # mm
    # the cached pose is that pose, and is read back from disk unchanged
    monkeypatch.setenv("SOFTTRIPOD_CACHE", str(tmp_path))
    first = tripod.assembled_pose()
    assert len(list(tmp_path.glob("tripod-pose-coarse-*.npz"))) == 1
    np.testing.assert_allclose(first, few, atol=1e-6)
    np.testing.assert_array_equal(tripod.assembled_pose(), first)
    # the kit's rest pose: top flat and up at about 30 mm, leg ends folded down below it
    P0 = tripod.top_point(first)
    assert 30.0 < P0[1] < 36.0
    clamps = first[tripod.fixed_nodes]
    assert clamps[:, 1].max() < P0[1] - 10.0
    with pytest.raises(ConfigError, match="'increments' parameter of assemble"):
        assemble(tripod, increments=0)


def test_equal_angles_keep_P_on_the_axis_and_move_it_up(tripod):
    # u > 0 lifts the arm tips and raises P, monotonically up to about 70 deg; past that the arms
    # near the vertical squeeze the legs in and P comes down again (71.5 mm at 70 deg, 69.0 mm at
    # the upper limit, coarse; docs/fem.md "Workspace")
    angles = np.concatenate([np.linspace(U_MIN_RAD, np.radians(60.0), 7), [U_MAX_RAD]])
    heights = []
    for u in angles:
        P = tripod.top_point(_equilibrium(tripod, np.full(3, u)))
        assert np.hypot(P[0], P[2]) < 0.1                                 # mm (1e-14 measured)
        heights.append(P[1])
    assert np.all(np.diff(heights[:-1]) > 2.0)
    assert heights[-2] - 3.0 < heights[-1] < heights[-2]


@pytest.mark.parametrize("arm", [0, 1, 2])
def test_one_servo_raises_P_and_moves_it_away_from_its_motor(tripod, arm):
    # arm i's tip goes up: its leg end rises and pulls in, P rises and leans away from motor i
    # (about 0.13 mm up and 0.23 mm sideways per degree, docs/fem.md "Workspace")
    P0 = tripod.top_point(_equilibrium(tripod, np.zeros(3)))
    u = np.zeros(3)
    u[arm] = np.radians(5.0)
    d = tripod.top_point(_equilibrium(tripod, u)) - P0
    assert 0.4 < d[1] < 1.0
    horizontal = np.array([d[0], 0.0, d[2]])
    assert 0.7 < np.linalg.norm(horizontal) < 1.8
    cosine = horizontal @ tripod.geometry.radial(arm) / np.linalg.norm(horizontal)
    assert cosine < -np.cos(np.radians(10.0))          # away from that motor's azimuth


def test_equal_angles_keep_P_on_the_axis_and_one_arm_keeps_it_in_its_plane(tripod):
    # The mesh has the plate's symmetries (fem/meshing.py): with three equal angles P stays on
    # the y axis to round-off, and with one arm moved, in the vertical plane of that arm's
    # azimuth (the mirror).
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


def test_differential_moves_reach_far_sideways(tripod):
    # +-0.8 rad about the rest pose, one arm against the other two: more than 10 mm sideways
    # (the paper's tracking amplitude) while P stays within a few mm of its height
    P0 = tripod.top_point(_equilibrium(tripod, np.zeros(3)))
    for sign in (1.0, -1.0):
        P = tripod.top_point(_equilibrium(tripod, sign * np.array([0.8, -0.4, -0.4])))
        assert sign * (P - P0) @ tripod.geometry.radial(0) < -10.0
        assert abs(P[1] - P0[1]) < 8.0


def test_static_pose_settles_anywhere_in_the_range_without_inverted_elements(tripod, rng):
    # the corners of the range box and random poses inside it (static_equilibrium refuses
    # inverted elements, so a settled pose has none); every element keeps a positive volume
    corners = np.array(np.meshgrid(*[[U_MIN_RAD, U_MAX_RAD]] * 3)).reshape(3, -1).T
    poses = np.vstack([corners, rng.uniform(U_MIN_RAD, U_MAX_RAD, size=(4, 3))])
    tet_mesh = tripod.mesh.tet_mesh()
    for u in poses:
        x = tripod.static_pose(u)
        P = tripod.top_point(x)
        assert np.all(np.isfinite(P))
        assert tet_mesh.volumes(x).min() > 0.0
