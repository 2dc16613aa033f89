"""Tests of the gmsh tripod meshes and their cache (softtripod.fem.meshing)."""

import time

import numpy as np
import pytest

from softtripod.errors import ConfigError
from softtripod.fem.geometry import TripodGeometry
from softtripod.fem.meshing import (MESH_LAYERS, MESH_LEVELS, REGION_CLAMP, REGION_SILICONE, REGION_TOP_PIECE,
                                    cache_dir, generate_tripod_mesh, mesh_tripod)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("SOFTTRIPOD_CACHE", str(tmp_path))
    return tmp_path


def test_cache_dir_follows_the_environment(cache):
    assert cache_dir() == cache


@pytest.mark.parametrize("level", ["coarse", "medium", pytest.param("fine", marks=pytest.mark.slow)])
def test_levels_hit_their_node_targets_and_the_kit_volume(cache, level):
    mesh = mesh_tripod(level)
    target = MESH_LEVELS[level]
    assert abs(mesh.n_nodes - target) <= 0.08 * target
    vol = mesh.volumes()
    assert vol.min() > 0.0
    # Kit volume about 22 400 mm^3 (NOTES.md): flat faces are meshed exactly.
    assert vol.sum() == pytest.approx(22420.0, rel=0.01)
    layers = np.unique(np.round(mesh.nodes[:, 1], 9))
    assert layers.size == MESH_LAYERS[level] + 1
    np.testing.assert_allclose(mesh.nodes[:, 1].min(), 25.0, atol=1e-9)
    np.testing.assert_allclose(mesh.nodes[:, 1].max(), 30.0, atol=1e-9)
    assert mesh.tet_mesh().n_nodes == mesh.n_nodes


def test_regions_follow_the_geometry(cache):
    g = TripodGeometry()
    mesh = mesh_tripod("coarse")
    assert set(np.unique(mesh.region)) == {REGION_SILICONE, REGION_TOP_PIECE, REGION_CLAMP,
                                           REGION_CLAMP + 1, REGION_CLAMP + 2}
    top = mesh.nodes[mesh.region_nodes(REGION_TOP_PIECE)]
    r = np.hypot(top[:, 0], top[:, 2])
    assert r.min() == pytest.approx(g.hole_radius_mm, rel=0.02)
    assert r.max() == pytest.approx(g.top_piece_radius_mm, rel=1e-6)
    for arm in range(3):
        nodes = mesh.nodes[mesh.region_nodes(REGION_CLAMP + arm)]
        assert g.in_clamp(nodes, arm).all()
        # every node of the plate inside the box belongs to the clamp region
        inside = np.flatnonzero(g.in_clamp(mesh.nodes, arm))
        np.testing.assert_array_equal(inside, mesh.region_nodes(REGION_CLAMP + arm))
        # the three arms are images of each other: same node counts
        assert nodes.shape[0] == mesh.region_nodes(REGION_CLAMP).shape[0]


def test_second_call_is_served_from_the_cache_in_milliseconds(cache):
    first = mesh_tripod("coarse")
    assert len(list(cache.glob("tripod-coarse-*.npz"))) == 1
    t0 = time.perf_counter()
    again = mesh_tripod("coarse")
    elapsed = time.perf_counter() - t0
    np.testing.assert_array_equal(first.tets, again.tets)
    np.testing.assert_array_equal(first.nodes, again.nodes)
    assert elapsed < 0.1     # a few ms on a quiet machine; generation takes ~0.1-1 s


def test_cache_is_keyed_by_geometry_and_survives_corruption(cache):
    a = mesh_tripod("coarse")
    b = mesh_tripod("coarse", TripodGeometry(arm_width_mm=26.0))
    assert len(list(cache.glob("*.npz"))) == 2
    assert b.volumes().sum() < a.volumes().sum()
    for path in cache.glob("*.npz"):
        path.write_bytes(b"not a zip file")
    c = mesh_tripod("coarse")
    np.testing.assert_array_equal(a.tets, c.tets)


def test_custom_size_and_bad_level(cache):
    big = generate_tripod_mesh(TripodGeometry(), 15.0, layers=1)
    small = generate_tripod_mesh(TripodGeometry(), 6.0, layers=1)
    assert big.level == "custom" and big.mesh_size_mm == 15.0
    assert small.n_nodes > 1.5 * big.n_nodes
    thick = generate_tripod_mesh(TripodGeometry(), 6.0, layers=3)
    # structured layers: the same plan repeated on 4 levels through the 5 mm thickness
    assert thick.n_nodes == 2 * small.n_nodes
    np.testing.assert_allclose(np.unique(np.round(thick.nodes[:, 1], 9)),
                               25.0 + np.arange(4) * 5.0 / 3.0)
    with pytest.raises(ConfigError, match="'layers' parameter of generate_tripod_mesh"):
        generate_tripod_mesh(TripodGeometry(), 6.0, layers=0)
    with pytest.raises(ConfigError, match="'level' parameter of mesh_tripod must be one of"):
        mesh_tripod("huge")


def _image_permutation(nodes, transform):
    """Index of the node at transform(node i) for each i; the largest mismatch, mm."""
    from scipy.spatial import cKDTree
    distance, perm = cKDTree(nodes).query(nodes @ transform.T)
    return perm, float(distance.max())


def _tet_sets(tets):
    return {frozenset(t) for t in tets.tolist()}


# Rotation by +120 deg of azimuth (from +x towards +z) about the y axis: arm k -> arm k + 1.
_C, _S = np.cos(2 * np.pi / 3), np.sin(2 * np.pi / 3)
_ROTATION = np.array([[_C, 0.0, -_S], [0.0, 1.0, 0.0], [_S, 0.0, _C]])
# Mirror through arm 1's centreline (the x-y plane): arm 1 fixed, arms 2 and 3 swapped.
_MIRROR = np.diag([1.0, 1.0, -1.0])


@pytest.mark.parametrize("level", ["coarse", "medium", pytest.param("fine", marks=pytest.mark.slow)])
@pytest.mark.parametrize("name, transform, arm_map", [("rotation", _ROTATION, [1, 2, 0]),
                                                      ("mirror", _MIRROR, [0, 2, 1])])
def test_mesh_is_invariant_under_the_plates_symmetries(cache, level, name, transform, arm_map):
    # docs/fem.md, "Meshes": equal servo angles must keep P on the axis, so the mesh has the
    # plate's symmetries exactly: node set, tetrahedra and regions map onto themselves.
    g = TripodGeometry()
    mesh = mesh_tripod(level)
    perm, mismatch = _image_permutation(mesh.nodes, transform)
    assert mismatch < 1e-9                                          # mm
    assert np.unique(perm).size == mesh.n_nodes                     # a permutation of the nodes
    images = perm[mesh.tets]
    assert _tet_sets(images) == _tet_sets(mesh.tets)
    region_of = {frozenset(t): r for t, r in zip(mesh.tets.tolist(), mesh.region.tolist())}
    expected = np.where(mesh.region >= REGION_CLAMP,
                        REGION_CLAMP + np.asarray(arm_map)[np.maximum(mesh.region - REGION_CLAMP, 0)],
                        mesh.region)
    np.testing.assert_array_equal([region_of[frozenset(t)] for t in images.tolist()], expected)
    # the clamp regions are images of each other, node for node
    for arm in range(3):
        np.testing.assert_array_equal(np.sort(perm[mesh.region_nodes(REGION_CLAMP + arm)]),
                                      mesh.region_nodes(REGION_CLAMP + arm_map[arm]))
    assert g.in_clamp(mesh.nodes[mesh.region_nodes(REGION_CLAMP + 1)], 1).all()


def _analytic_plan_area(g):
    """Exact area of the plan (three arms and the hub disc, minus the hole), mm^2."""
    half, R, r = 0.5 * g.arm_width_mm, g.hub_radius_mm, g.hole_radius_mm
    # one sixth, in polar coordinates from the arm's centreline: the arm's end, its edge, the hub
    phi1 = np.arctan2(half, g.arm_tip_radius_mm)
    phi2 = np.arcsin(half / R)
    sixth = (0.5 * g.arm_tip_radius_mm ** 2 * np.tan(phi1)
             + 0.5 * half ** 2 * (1.0 / np.tan(phi1) - 1.0 / np.tan(phi2))
             + 0.5 * R ** 2 * (np.pi / 3 - phi2) - 0.5 * r ** 2 * np.pi / 3)
    return 6.0 * sixth


def _segment_areas(points, radius, max_gap):
    """Areas between a circle of ``radius`` and the chords joining its mesh nodes ``points``."""
    on = points[np.abs(np.hypot(points[:, 0], points[:, 1]) - radius) < 1e-9]
    angles = np.sort(np.arctan2(on[:, 1], on[:, 0]))
    gaps = np.diff(np.append(angles, angles[0] + 2 * np.pi))
    gaps = gaps[gaps <= max_gap + 1e-12]
    return float(np.sum(0.5 * radius ** 2 * (gaps - np.sin(gaps))))


@pytest.mark.parametrize("level", ["coarse", "medium", pytest.param("fine", marks=pytest.mark.slow)])
def test_volume_is_the_plan_area_times_the_thickness(cache, level):
    g = TripodGeometry()
    mesh = mesh_tripod(level)
    vol = mesh.volumes()
    assert vol.min() > 0.0
    plan = mesh.nodes[np.isclose(mesh.nodes[:, 1], g.bottom_y_mm)][:, [0, 2]]
    exact = _analytic_plan_area(g) * g.thickness_mm                   # 22 420.6 mm^3
    # The flat faces are meshed exactly, the circles by chords: the hole's polygon adds the
    # segments between it and the circle, the chords of the hub's arcs between the arms remove
    # theirs. With them the volume is exact to round-off.
    arc = 2 * (np.pi / 3 - np.arcsin(0.5 * g.arm_width_mm / g.hub_radius_mm))   # 7.2 deg
    hole = _segment_areas(plan, g.hole_radius_mm, 2 * np.pi)
    hub = _segment_areas(plan, g.hub_radius_mm, arc)
    assert vol.sum() == pytest.approx(exact + g.thickness_mm * (hole - hub), rel=1e-9)
    # Tolerance against the true circles: the hole is at least a hexagon (Mesh.MinimumCirclePoints
    # = 6), which adds at most (pi - 3 sqrt(3) / 2) r^2 t = 67.9 mm^3 (0.30 %); the three 7.2-deg
    # hub arcs lose at most 3 R^2 (theta - sin theta) t / 2 = 0.8 mm^3.
    upper = (np.pi - 1.5 * np.sqrt(3.0)) * g.hole_radius_mm ** 2 * g.thickness_mm
    lower = 1.5 * g.hub_radius_mm ** 2 * (arc - np.sin(arc)) * g.thickness_mm
    assert -lower <= vol.sum() - exact <= upper


# Node and tetrahedron counts of the levels (docs/fem.md, "Meshes"), gmsh 4.15.
_COUNTS = {"coarse": (270, 828), "medium": (828, 3132), "fine": (1530, 6336)}


@pytest.mark.parametrize("level", ["coarse", "medium", pytest.param("fine", marks=pytest.mark.slow)])
def test_node_counts_per_level(cache, level):
    mesh = mesh_tripod(level)
    nodes, tets = _COUNTS[level]
    # a few percent of slack for another gmsh version's triangulation of the sixth
    assert abs(mesh.n_nodes - nodes) <= 0.05 * nodes
    assert abs(mesh.n_tets - tets) <= 0.05 * tets
    layers = MESH_LAYERS[level]
    plan_nodes = mesh.n_nodes // (layers + 1)
    assert mesh.n_nodes == (layers + 1) * plan_nodes                 # structured layers
    assert mesh.n_tets % (3 * layers) == 0                            # 3 tetrahedra per prism
    # the plan nodes off the symmetry lines come in sixes, those on them in threes
    assert plan_nodes % 3 == 0
