"""Tests of the static workspace map (softtripod.fem.workspace)."""

import math

import numpy as np
import pytest

from softtripod.errors import ConfigError, ShapeError
from softtripod.fem import workspace as ws
from softtripod.fem.tripod import Tripod
from softtripod.model.angles import U_MAX_RAD, U_MIN_RAD
from softtripod.model.frame import zone_direction

P0 = np.array([1.0, 30.0, -2.0])
GAIN = np.diag([10.0, 20.0, 5.0])     # mm/rad: P = P0 + GAIN u, its image a box
LO, HI = -0.5, 1.0


def _affine_map(grid=None):
    grid = ws.range_grid(2, 3, (LO, HI)) if grid is None else grid
    U = np.stack(np.meshgrid(grid, grid, grid, indexing="ij"), axis=-1)
    return ws.StaticMap(grid, P0 + U @ GAIN.T, "analytic")


def test_range_grid_holds_the_limits_and_zero():
    g = ws.range_grid()
    assert g.size == 9 and g[0] == U_MIN_RAD and g[-1] == U_MAX_RAD and 0.0 in g
    assert np.all(np.diff(g) > 0.0)
    with pytest.raises(ConfigError, match="'n_below' parameter of range_grid"):
        ws.range_grid(0, 3)
    with pytest.raises(ConfigError, match="must contain 0"):
        ws.range_grid(1, 3, (0.1, 1.0))


def test_spline_is_exact_on_a_smooth_cubic_map(rng):
    grid = ws.range_grid(2, 4, (LO, HI))
    U = np.stack(np.meshgrid(grid, grid, grid, indexing="ij"), axis=-1)

    def f(u):
        return np.stack([u[..., 0] ** 3 - u[..., 1] * u[..., 2], u.sum(axis=-1) ** 2,
                         np.sin(0.0 * u[..., 0]) + u[..., 2]], axis=-1)

    m = ws.StaticMap(grid, f(U))
    u = rng.uniform(LO, HI, size=(50, 3))
    np.testing.assert_allclose(m.P(u), f(u), atol=1e-9)
    # the derivative of the interpolant
    v = np.array([0.2, -0.1, 0.5])
    J = m.jacobian(v)
    expected = np.array([[3 * v[0] ** 2, -v[2], -v[1]], [2 * v.sum()] * 3, [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(J, expected, atol=1e-8)


def test_map_round_trips_through_a_file(tmp_path):
    m = _affine_map()
    m.save(tmp_path / "map.npz")
    back = ws.StaticMap.load(tmp_path / "map.npz")
    np.testing.assert_array_equal(back.P_mm, m.P_mm)
    assert back.level == "analytic"
    np.testing.assert_allclose(back.P0, P0)


def test_map_rejects_bad_grids():
    with pytest.raises(ShapeError, match="'grid_rad' parameter of StaticMap"):
        ws.StaticMap(np.array([0.0, 2.0, 1.0, 3.0]), np.zeros((4, 4, 4, 3)))
    with pytest.raises(ConfigError, match="must contain the rest pose"):
        ws.StaticMap(np.array([0.5, 1.0, 2.0, 3.0]), np.zeros((4, 4, 4, 3)))
    with pytest.raises(ShapeError, match="'P_mm' parameter of StaticMap"):
        ws.StaticMap(ws.range_grid(1, 3), np.zeros((5, 5, 3)))


def test_reach_distance_on_an_affine_map():
    m = _affine_map()
    inside = P0 + GAIN @ np.array([0.3, -0.2, 0.7])
    d, u, closest = ws.reach_distance(m, inside)
    assert d < ws.REACH_TOLERANCE_MM
    np.testing.assert_allclose(u, [0.3, -0.2, 0.7], atol=1e-6)
    # beyond the upper x face by 4 mm and the lower z face by 3 mm: 5 mm from the image box
    outside = P0 + np.array([10.0 * HI + 4.0, 0.0, 5.0 * LO - 3.0])
    d, u, closest = ws.reach_distance(m, outside)
    assert d == pytest.approx(5.0, abs=1e-6)
    np.testing.assert_allclose(u[[0, 2]], [HI, LO], atol=1e-6)


def test_check_targets_reports_distance_and_margin():
    m = _affine_map()
    targets = [P0 + GAIN @ np.array([0.1, 0.2, 0.3]), P0 + [0.0, 20.0 * LO - 2.0, 0.0]]
    a, b = ws.check_targets(m, targets)
    assert a.reachable and a.distance_mm == 0.0
    assert a.angle_margin_rad == pytest.approx(0.6, abs=1e-6)     # u = 0.1 from the lower limit
    assert not b.reachable and b.distance_mm == pytest.approx(2.0, abs=1e-6)
    assert b.angle_margin_rad == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ShapeError, match="'targets' parameter of check_targets"):
        ws.check_targets(m, np.zeros((2, 2)))


def test_largest_circle_on_an_affine_map():
    m = _affine_map()
    centre = P0 + [1.0, 0.0, 0.5]        # image: x in P0x + [-5, 10], z in P0z + [-2.5, 5]
    radius, az, reach = ws.largest_circle(m, centre, n_azimuths=8, tol_mm=1e-4)
    # accurate to the bisection's tolerance plus the reach tolerance (a point that close counts)
    tol = 1e-4 + ws.REACH_TOLERANCE_MM
    assert radius == pytest.approx(3.0, abs=tol)      # to the lower z face
    assert reach[0] == pytest.approx(9.0, abs=tol)    # +x
    assert reach[4] == pytest.approx(6.0, abs=tol)    # -x
    # a centre outside the image reaches nothing
    assert ws.horizontal_reach(m, P0 + [0.0, 40.0, 0.0], 0.0) == 0.0


def test_paper_references():
    c = np.array([0.0, 30.0, 0.0])
    t = np.array([0.0, math.pi])
    r = ws.tracking_reference(c, t)
    np.testing.assert_allclose(r[0], c + [0.0, 10.0, 0.0])
    np.testing.assert_allclose(r[1], c + 10.0 * np.array([1.0, math.cos(0.6 * math.pi),
                                                          math.sin(0.8 * math.pi)]))
    z = ws.zone_targets(c)
    for k in range(3):
        np.testing.assert_allclose(z[k], c + 10.0 * zone_direction(k + 1))
    np.testing.assert_allclose(ws.step_targets(c), [c + [0, 10, 0], c - [0, 10, 0]])


# --- on the FEM tripod (coarse mesh, a 5-angle grid) ---------------------------------------------

@pytest.fixture(scope="module")
def fem(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("SOFTTRIPOD_CACHE", str(tmp_path_factory.getbasetemp() / "meshes"))
    try:
        tripod = Tripod(level="coarse")
        solver = ws.StaticSolver(tripod)
        yield solver, ws.sample_static_map(tripod, ws.range_grid(1, 3), solver=solver)
    finally:
        mp.undo()


@pytest.mark.slow
def test_fem_map_vertical_range_is_monotone(fem):
    solver, m = fem
    # P_y rises with equal angles up to about 60 deg; beyond, the clamps' circles turn inwards
    # more than up and P_y peaks (71.5 mm at 70 deg on the coarse mesh) before the limit
    u = np.linspace(U_MIN_RAD, U_MAX_RAD, 9)
    P = ws.equal_angle_curve(solver, u)
    rising = u <= np.radians(60.0)
    assert np.all(np.diff(P[rising, 1]) > 0.0)
    assert P[0, 1] < m.P0[1] - 10.0 and P[:, 1].max() > m.P0[1] + 30.0    # the +-10 mm step fits
    # P stays near the axis (the coarse mesh is not exactly symmetric)
    assert np.hypot(P[:, 0], P[:, 2]).max() < 1.5


@pytest.mark.slow
def test_fem_map_reaches_more_than_10_mm_in_each_sector_alike(fem):
    solver, m = fem
    P0 = m.P0
    reach = np.array([ws.horizontal_reach(m, P0, 2.0 * math.pi * k / 3.0, tol_mm=0.05)
                      for k in range(3)])
    assert reach.min() > 10.0
    # three-fold symmetry within the coarse mesh's asymmetry
    assert reach.max() - reach.min() < 0.1 * reach.mean()
    # the spline (28 deg grid) against fresh FEM solves where the reach ends
    d, u, _ = ws.reach_distance(m, P0 + reach[0] * np.array([1.0, 0.0, 0.0]))
    assert ws.interpolation_error(m, solver, [u])[0] < 1.5
