"""The static workspace of the FEM tripod: where P can be held over the servos' range.

The reachable set is the set of static equilibria P(u) (under gravity) for u in the range box
[U_MIN_RAD, U_MAX_RAD]^3 (:mod:`softtripod.model.angles`, SOFA's real-robot limits,
-30.14..+84.28 deg from the rest pose). Three inputs drive three outputs, so the set is a solid
whose boundary is the image of the box's faces (one arm at a limit).

How it is computed:

1. :func:`sample_static_map` solves the equilibrium on a tensor grid of the range box (by default
   9 angles per arm: 0 and the two limits on it, about 14-15 deg apart), each solve warm-started
   from the nearest pose already solved in steps of at most 0.1 rad (:class:`StaticSolver`), and
   interpolates the grid with a
   tensor-product cubic spline (:class:`StaticMap`). The grid holds the corners, the edges and the
   faces of the box, so the same poses serve the contact check (:mod:`softtripod.fem.contact`).
2. Everything else works on the spline: the distance of a target to the reachable set is a
   bound-constrained least-squares problem over u (:func:`reach_distance`,
   :func:`check_targets`), the reach from a centre along a horizontal direction is the largest
   distance still at distance 0 (bisection, :func:`horizontal_reach`), and the largest horizontal
   circle about a centre is the smallest reach over the azimuths (:func:`largest_circle`).
   :func:`interpolation_error` measures the spline against fresh FEM solves, so every number comes
   with its own accuracy.

Units: mm, rad (degrees only where a name says so); y up, azimuth from +x towards +z.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from .._validation import as_array, as_vector, check_positive
from ..errors import ConfigError, ShapeError, SimulationDiverged
from ..model.angles import U_MAX_RAD, U_MIN_RAD
from .tripod import CONTINUATION_RAD

__all__ = ["RANGE_RAD", "REACH_TOLERANCE_MM", "StaticSolver", "StaticMap", "range_grid",
           "sample_static_map", "cached_static_map", "equal_angle_curve", "reach_distance", "TargetCheck",
           "check_targets", "horizontal_reach", "largest_circle", "interpolation_error",
           "tracking_reference", "zone_targets", "step_targets"]

#: The servo range of the workspace, rad (SOFA's real-robot limits about the rest pose).
RANGE_RAD = (U_MIN_RAD, U_MAX_RAD)
#: A target closer than this to the map's reachable set counts as reachable, mm.
REACH_TOLERANCE_MM = 1e-3
#: Largest angle step of one warm-started solve of :class:`StaticSolver`, rad: that of
#: :meth:`Tripod.static_pose` (0.1 rad, 5.7 deg). Larger jumps can land on a second, spurious
#: equilibrium: on the medium mesh, 0.4 rad jumps near the top of the range (two or three arms
#: above 60 deg) gave poses up to 22 mm away from the one every small-step path reaches.
_STEP_RAD = CONTINUATION_RAD


def _check_range(range_rad, owner: str) -> tuple[float, float]:
    lo, hi = (float(v) for v in as_vector(range_rad, "range_rad", owner, size=2))
    if not lo < hi:
        raise ConfigError(f"The 'range_rad' parameter of {owner} must be (low, high) with "
                          f"low < high; got {range_rad!r}")
    return lo, hi


class StaticSolver:
    """Static equilibria of one tripod, each warm-started from the nearest pose solved so far.

    Parameters
    ----------
    tripod : Tripod
        The FEM tripod.
    model : FemModel, optional
        The model to solve with (default ``tripod.build_model()``).
    step_rad : float
        Largest change of any angle per Newton solve on the way from the nearest solved pose,
        rad; halved (up to 6 times) where Newton fails.

    Notes
    -----
    Every path of small steps reaches the same equilibrium (checked along five different paths to
    a pose with one arm at 73 deg, on the coarse and medium meshes); the warm start only saves
    Newton iterations. Steps much larger than ``step_rad`` are not safe (see ``_STEP_RAD``).
    """

    def __init__(self, tripod, model=None, step_rad: float = _STEP_RAD):
        self.tripod = tripod
        self.model = tripod.build_model() if model is None else model
        self.step_rad = check_positive(step_rad, "step_rad", "StaticSolver")
        self._u: list[np.ndarray] = [np.zeros(3)]
        self._x: list[np.ndarray] = [tripod.assembled_pose()]
        #: Angles (rad) where the walk from the nearest solved pose failed and the pose was solved
        #: from the rest pose instead (see :meth:`solve`).
        self.fallbacks: list[np.ndarray] = []

    def solve(self, u) -> np.ndarray:
        """Node positions (N, 3), mm, of the static equilibrium at servo angles ``u`` (rad, (3,)).

        Parameters
        ----------
        u : array_like, shape (3,)
            Servo angles, rad from the rest pose.

        Where Newton fails on the way from the nearest solved pose even with the step halved 6
        times (a fold of that path), the pose is solved from the rest pose along the straight
        line instead (:meth:`Tripod.static_pose`) and ``u`` is added to :attr:`fallbacks`.

        Raises
        ------
        SimulationDiverged
            Both ways failed.
        """
        u = as_vector(u, "u", "StaticSolver.solve", size=3)
        U = np.array(self._u)
        k = int(np.argmin(np.abs(U - u).max(axis=1)))
        try:
            x = self._walk(self._u[k], self._x[k], u)
        except SimulationDiverged:
            # a fold of the path from that pose: solve from the rest pose as Tripod.static_pose
            x = self.tripod.static_pose(u, self.model, increment_rad=self.step_rad)
            self.fallbacks.append(u.copy())
        self._u.append(u.copy())
        self._x.append(x)
        return x.copy()

    def _walk(self, u_from: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.tripod.continue_pose(self.model, u_from, x, u, self.step_rad)

    def P(self, u) -> np.ndarray:
        """P (mm, (3,)) at the static equilibrium under servo angles ``u`` (rad, (3,)).

        Parameters
        ----------
        u : array_like, shape (3,)
            Servo angles, rad from the rest pose.
        """
        return self.tripod.top_point(self.solve(u))


def range_grid(n_below: int = 2, n_above: int = 6, range_rad=RANGE_RAD) -> np.ndarray:
    """Grid of one arm's angle, rad: ``n_below`` equal intervals from the lower limit to 0, then
    ``n_above`` from 0 to the upper limit (so that the rest pose u = 0 is a grid point).

    Parameters
    ----------
    n_below, n_above : int
        Number of intervals below and above 0 (>= 1 each).
    range_rad : (float, float)
        (lower, upper) limit, rad; lower < 0 < upper.
    """
    lo, hi = _check_range(range_rad, "range_grid")
    for name, n in (("n_below", n_below), ("n_above", n_above)):
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise ConfigError(f"The '{name}' parameter of range_grid must be an integer >= 1; "
                              f"got {n!r}")
    if not lo < 0.0 < hi:
        raise ConfigError(f"The 'range_rad' parameter of range_grid must contain 0; got {range_rad!r}")
    return np.concatenate([np.linspace(lo, 0.0, n_below + 1), np.linspace(0.0, hi, n_above + 1)[1:]])


def _spline_3d(grid: np.ndarray, values: np.ndarray):
    """Tensor-product cubic interpolating spline of ``values`` ((n, n, n, 3)) on ``grid`` ((n,))."""
    from scipy.interpolate import NdBSpline, make_interp_spline
    c = values
    knots = None
    for axis in range(3):
        spl = make_interp_spline(grid, c, k=3, axis=axis)
        c, knots = spl.c, spl.t
        # make_interp_spline moves the interpolated axis first; put it back.
        c = np.moveaxis(c, 0, axis)
    return NdBSpline((knots, knots, knots), c, 3)


@dataclasses.dataclass(frozen=True)
class StaticMap:
    """P at static equilibrium on a grid of the servo range, with its cubic-spline interpolant.

    Parameters
    ----------
    grid_rad : ndarray, shape (n,)
        Angles of the grid, the same for the three arms, rad, increasing, 0 among them.
    P_mm : ndarray, shape (n, n, n, 3)
        P at each grid pose ``(grid[i], grid[j], grid[k])``, mm.
    level : str
        The mesh level (for the record).
    """

    grid_rad: np.ndarray
    P_mm: np.ndarray
    level: str = "custom"
    _spline: object = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self):
        owner = "StaticMap"
        grid = as_vector(self.grid_rad, "grid_rad", owner)
        n = grid.size
        if n < 4 or not np.all(np.diff(grid) > 0.0):
            raise ShapeError(f"The 'grid_rad' parameter of {owner} must hold >= 4 increasing "
                             f"angles; got {grid!r}")
        if not np.any(grid == 0.0):
            raise ConfigError(f"The 'grid_rad' parameter of {owner} must contain the rest pose, 0")
        P = as_array(self.P_mm, "P_mm", owner, (n, n, n, 3))
        object.__setattr__(self, "grid_rad", grid)
        object.__setattr__(self, "P_mm", P)
        object.__setattr__(self, "_spline", _spline_3d(grid, P))

    @property
    def range_rad(self) -> tuple[float, float]:
        """(lower, upper) servo limit of the map, rad."""
        return float(self.grid_rad[0]), float(self.grid_rad[-1])

    @property
    def P0(self) -> np.ndarray:
        """P at the rest pose u = 0 (a grid point, so a solved value), mm, shape (3,)."""
        i = int(np.flatnonzero(self.grid_rad == 0.0)[0])
        return self.P_mm[i, i, i].copy()

    def P(self, u) -> np.ndarray:
        """Interpolated P (mm) at servo angles ``u`` (rad), shape (..., 3) for ``u`` of (..., 3).

        Parameters
        ----------
        u : array_like, shape (..., 3)
            Servo angles inside the range, rad.
        """
        u = np.asarray(u, float)
        return self._spline(u.reshape(-1, 3)).reshape(u.shape[:-1] + (3,))

    def jacobian(self, u) -> np.ndarray:
        """dP/du (mm/rad, (3, 3), row = P component, column = arm) of the interpolant at ``u``.

        Parameters
        ----------
        u : array_like, shape (3,)
            Servo angles, rad.
        """
        u = np.asarray(u, float).reshape(1, 3)
        J = np.empty((3, 3))
        for arm in range(3):
            nu = [0, 0, 0]
            nu[arm] = 1
            J[:, arm] = self._spline(u, nu=tuple(nu))[0]
        return J

    def save(self, path) -> None:
        """Write the map to ``path`` (.npz).

        Parameters
        ----------
        path : str or Path
            The file.
        """
        np.savez(path, grid_rad=self.grid_rad, P_mm=self.P_mm, level=np.array(self.level))

    @classmethod
    def load(cls, path) -> "StaticMap":
        """Read a map written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            The file.
        """
        with np.load(path) as data:
            return cls(data["grid_rad"], data["P_mm"], str(data["level"]))


def _snake(n: int):
    """Grid indices (i, j, k) in an order where each is a neighbour of the previous one."""
    for i in range(n):
        js = range(n) if i % 2 == 0 else range(n - 1, -1, -1)
        for jj, j in enumerate(js):
            forward = (i * n + jj) % 2 == 0
            for k in (range(n) if forward else range(n - 1, -1, -1)):
                yield i, j, k


def sample_static_map(tripod, grid_rad=None, observe: Callable | None = None,
                      solver: StaticSolver | None = None) -> StaticMap:
    """Solve the static equilibrium on the grid ``grid_rad``^3 and return its :class:`StaticMap`.

    Parameters
    ----------
    tripod : Tripod
        The FEM tripod.
    grid_rad : array_like, shape (n,), optional
        Angles of each arm's grid, rad (default :func:`range_grid`: 9 angles over the range).
    observe : callable, optional
        Called as ``observe(u, x)`` with each grid pose's angles (rad, (3,)) and node positions
        (mm, (N, 3)), e.g. to check contact (:mod:`softtripod.fem.contact`).
    solver : StaticSolver, optional
        The solver to use (and keep warm); default a new one on ``tripod``.

    Returns
    -------
    StaticMap

    Raises
    ------
    SimulationDiverged
        Some grid pose has no equilibrium.
    """
    grid = range_grid() if grid_rad is None else as_vector(grid_rad, "grid_rad", "sample_static_map")
    solver = StaticSolver(tripod) if solver is None else solver
    n = grid.size
    P = np.empty((n, n, n, 3))
    for i, j, k in _snake(n):
        u = grid[[i, j, k]]
        x = solver.solve(u)
        P[i, j, k] = tripod.top_point(x)
        if observe is not None:
            observe(u, x)
    return StaticMap(grid, P, getattr(tripod, "level", "custom"))


def cached_static_map(tripod, use_cache: bool = True) -> StaticMap:
    """:func:`sample_static_map` on the default grid, cached on disk beside the meshes.

    Keyed by everything the assembled pose depends on (:mod:`softtripod.fem.assembly`) and the
    grid; a corrupt entry is sampled again (138 s on the coarse mesh, 2 shared cores).

    Parameters
    ----------
    tripod : Tripod
        The FEM tripod.
    use_cache : bool
        Read and write the on-disk cache (:func:`softtripod.fem.meshing.cache_dir`).
    """
    import hashlib

    from .assembly import _key
    from .meshing import cache_dir
    grid = range_grid()
    digest = hashlib.sha256((_key(tripod) + grid.tobytes().hex()).encode()).hexdigest()[:20]
    path = cache_dir() / f"tripod-map-{tripod.level}-{digest}.npz"
    from .._npz_cache import load_npz, save_npz

    if use_cache:
        data = load_npz(path, "static map", required=("grid_rad", "P_mm", "level"))
        if data is not None:   # else sampled again below
            return StaticMap(data["grid_rad"], data["P_mm"], str(data["level"]))
    smap = sample_static_map(tripod, grid)
    if use_cache:
        save_npz(path, grid_rad=smap.grid_rad, P_mm=smap.P_mm, level=np.array(smap.level))
    return smap


def equal_angle_curve(solver: StaticSolver, u_rad) -> np.ndarray:
    """P (mm, (n, 3)) at equal angles ``u_rad[i]`` on the three arms (solved, not interpolated).

    Parameters
    ----------
    solver : StaticSolver
        The tripod's solver.
    u_rad : array_like, shape (n,)
        The common angle of the three arms, rad.
    """
    u = as_vector(u_rad, "u_rad", "equal_angle_curve")
    return np.array([solver.P([a, a, a]) for a in u])


def _bounds(smap: StaticMap, range_rad, owner: str) -> tuple[float, float]:
    lo, hi = smap.range_rad
    if range_rad is None:
        return lo, hi
    a, b = _check_range(range_rad, owner)
    if a < lo - 1e-12 or b > hi + 1e-12:
        raise ConfigError(f"The 'range_rad' parameter of {owner} must lie inside the map's range "
                          f"({lo:.4f}, {hi:.4f}) rad; got {range_rad!r}")
    return a, b


def _solve_reach(smap: StaticMap, target: np.ndarray, starts, bounds
                 ) -> tuple[float, np.ndarray, np.ndarray]:
    from scipy.optimize import least_squares
    lo, hi = bounds
    best = None
    for u0 in starts:
        u0 = np.clip(u0, lo + 1e-9, hi - 1e-9)
        res = least_squares(lambda u: smap.P(u) - target, u0, jac=smap.jacobian,
                            bounds=(np.full(3, lo), np.full(3, hi)), method="trf",
                            xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
        d = float(np.linalg.norm(res.fun))
        if best is None or d < best[0]:
            best = (d, res.x.copy(), smap.P(res.x))
        if d < REACH_TOLERANCE_MM:
            break
    return best


def _starts(smap: StaticMap, target: np.ndarray, bounds, faces: bool = True):
    lo, hi = bounds
    J0 = smap.jacobian(np.zeros(3))
    lin = np.clip(np.linalg.solve(J0, target - smap.P0), lo, hi)
    starts = [lin, np.clip(np.zeros(3), lo, hi)]
    if faces:
        # one start on each face of the range: the nearest point may lie on any of them
        for arm in range(3):
            for limit in (lo, hi):
                u = lin.copy()
                u[arm] = limit
                starts.append(u)
    return starts


def reach_distance(smap: StaticMap, target, range_rad=None) -> tuple[float, np.ndarray, np.ndarray]:
    """Distance (mm) from ``target`` to the reachable set of ``smap``, with the closest pose.

    Minimises |P(u) - target| over u in the range box (bound-constrained least squares on the
    interpolant, several starts).

    Parameters
    ----------
    smap : StaticMap
        The workspace map.
    target : array_like, shape (3,)
        The point, mm.
    range_rad : (float, float), optional
        A narrower servo range to use (inside the map's), rad; default the map's.

    Returns
    -------
    distance_mm : float
        0 (below :data:`REACH_TOLERANCE_MM`) for a reachable target.
    u_rad : ndarray, shape (3,)
        The servo angles of the closest reachable point, rad.
    closest_mm : ndarray, shape (3,)
        That point, mm.
    """
    target = as_vector(target, "target", "reach_distance", size=3)
    bounds = _bounds(smap, range_rad, "reach_distance")
    return _solve_reach(smap, target, _starts(smap, target, bounds), bounds)


@dataclasses.dataclass(frozen=True)
class TargetCheck:
    """Static reachability of one target (see :func:`check_targets`).

    Attributes
    ----------
    target_mm : ndarray, shape (3,)
        The target, mm.
    reachable : bool
        Whether it is within :data:`REACH_TOLERANCE_MM` of the reachable set.
    distance_mm : float
        Distance to the reachable set, mm (0 if reachable).
    u_rad : ndarray, shape (3,)
        Servo angles that hold it (or its closest reachable point), rad.
    closest_mm : ndarray, shape (3,)
        The reachable point nearest to the target, mm.
    angle_margin_rad : float
        Smallest distance of ``u_rad`` from the range's limits, rad (0 on the boundary).
    """

    target_mm: np.ndarray
    reachable: bool
    distance_mm: float
    u_rad: np.ndarray
    closest_mm: np.ndarray
    angle_margin_rad: float


def check_targets(smap: StaticMap, targets, range_rad=None) -> list[TargetCheck]:
    """Check targets or reference samples (mm, (n, 3)) against the static workspace ``smap``.

    Each sample is warm-started from the previous one's angles, so a sampled trajectory costs
    little more than one least-squares solve per sample.

    Parameters
    ----------
    smap : StaticMap
        The workspace map (:func:`sample_static_map`).
    targets : array_like, shape (n, 3) or (3,)
        The points, mm.
    range_rad : (float, float), optional
        A narrower servo range (e.g. :data:`softtripod.fem.contact.CONTACT_FREE_RANGE_RAD`), rad;
        default the map's.

    Returns
    -------
    list of TargetCheck
        One per target, in order.
    """
    pts = np.atleast_2d(as_array(targets, "targets", "check_targets"))
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ShapeError(f"The 'targets' parameter of check_targets must have shape (n, 3); "
                         f"got {np.shape(targets)}")
    lo, hi = bounds = _bounds(smap, range_rad, "check_targets")
    out, previous = [], None
    for p in pts:
        starts = _starts(smap, p, bounds)
        if previous is not None:
            starts.insert(0, previous)
        d, u, closest = _solve_reach(smap, p, starts, bounds)
        previous = u
        reachable = d < REACH_TOLERANCE_MM
        margin = float(min(np.min(u - lo), np.min(hi - u)))
        out.append(TargetCheck(p.copy(), reachable, 0.0 if reachable else d, u, closest, margin))
    return out


def horizontal_reach(smap: StaticMap, centre, azimuth_rad: float, max_mm: float = 60.0,
                     tol_mm: float = 0.01, range_rad=None) -> float:
    """How far (mm) P can go from ``centre`` along the horizontal direction ``azimuth_rad``.

    The largest t with ``centre + t (cos a, 0, sin a)`` reachable, found by bisection (the
    reachable part of the ray is taken to be one segment from the centre); accurate to
    ``tol_mm`` + :data:`REACH_TOLERANCE_MM` on the map.

    Parameters
    ----------
    smap : StaticMap
        The workspace map.
    centre : array_like, shape (3,)
        Start of the ray, mm; 0 is returned if it is not reachable itself.
    azimuth_rad : float
        Azimuth of the direction, rad, from +x towards +z.
    max_mm : float
        Upper end of the search, mm.
    tol_mm : float
        Bisection tolerance, mm.
    range_rad : (float, float), optional
        A narrower servo range, rad; default the map's.
    """
    c = as_vector(centre, "centre", "horizontal_reach", size=3)
    d = np.array([math.cos(azimuth_rad), 0.0, math.sin(azimuth_rad)])
    check_positive(max_mm, "max_mm", "horizontal_reach")
    check_positive(tol_mm, "tol_mm", "horizontal_reach")
    bounds = _bounds(smap, range_rad, "horizontal_reach")
    dist, u_prev, _ = _solve_reach(smap, c, _starts(smap, c, bounds), bounds)
    if dist >= REACH_TOLERANCE_MM:
        return 0.0
    lo, hi = 0.0, float(max_mm)
    while hi - lo > tol_mm:
        mid = 0.5 * (lo + hi)
        target = c + mid * d
        # from the last reachable pose (close by) and the linear guess
        starts = [u_prev] + _starts(smap, target, bounds, faces=False)
        dist, u, _ = _solve_reach(smap, target, starts, bounds)
        if dist < REACH_TOLERANCE_MM:
            lo, u_prev = mid, u
        else:
            hi = mid
    return lo


def largest_circle(smap: StaticMap, centre, n_azimuths: int = 72, tol_mm: float = 0.01,
                   range_rad=None) -> tuple[float, np.ndarray, np.ndarray]:
    """Radius (mm) of the largest horizontal circle about ``centre`` inside the reachable set.

    The smallest :func:`horizontal_reach` over ``n_azimuths`` equally spaced azimuths (the reach
    between two samples is not checked; 72 samples are 5 deg apart).

    Parameters
    ----------
    smap : StaticMap
        The workspace map.
    centre : array_like, shape (3,)
        Centre of the circle, mm (its height is the circle's).
    n_azimuths : int
        Number of azimuths sampled over 360 deg.
    tol_mm : float
        Bisection tolerance of each reach, mm.
    range_rad : (float, float), optional
        A narrower servo range, rad; default the map's.

    Returns
    -------
    radius_mm : float
        The smallest reach.
    azimuths_rad : ndarray, shape (n_azimuths,)
        The azimuths, rad.
    reach_mm : ndarray, shape (n_azimuths,)
        The reach along each, mm (the section's boundary in polar form about ``centre``).
    """
    if not isinstance(n_azimuths, (int, np.integer)) or n_azimuths < 3:
        raise ConfigError(f"The 'n_azimuths' parameter of largest_circle must be an integer >= 3; "
                          f"got {n_azimuths!r}")
    az = np.arange(n_azimuths) * (2.0 * math.pi / n_azimuths)
    reach = np.array([horizontal_reach(smap, centre, a, tol_mm=tol_mm, range_rad=range_rad)
                      for a in az])
    return float(reach.min()), az, reach


def interpolation_error(smap: StaticMap, solver: StaticSolver, u_samples) -> np.ndarray:
    """|P_spline(u) - P_FEM(u)| (mm, (n,)) at the servo angles ``u_samples`` (rad, (n, 3)).

    Parameters
    ----------
    smap : StaticMap
        The map to check.
    solver : StaticSolver
        The FEM solver of the same tripod.
    u_samples : array_like, shape (n, 3)
        Angles inside the range, rad (e.g. random, or between the grid points).
    """
    u = as_array(u_samples, "u_samples", "interpolation_error", (None, 3))
    return np.array([float(np.linalg.norm(smap.P(v) - solver.P(v))) for v in u])


# --- the paper's references, about the working point ---------------------------------------------

def tracking_reference(P0, t_s, amplitude_mm: float = 10.0) -> np.ndarray:
    """The paper's tracking reference about the working point: P0 + a (sin .5t, cos .6t, sin .8t).

    The paper prints (10 sin 0.5t - 10, 10 cos 0.6t + 20, 10 sin 0.8t + 10) mm; its constant
    offsets are taken about the working point, i.e. replaced by P0.

    Parameters
    ----------
    P0 : array_like, shape (3,)
        The working point (P at rest), mm.
    t_s : array_like, shape (n,)
        Times, s.
    amplitude_mm : float
        Amplitude of each sinusoid, mm (10).
    """
    P0 = as_vector(P0, "P0", "tracking_reference", size=3)
    t = as_vector(t_s, "t_s", "tracking_reference")
    a = float(amplitude_mm)
    return P0 + a * np.column_stack([np.sin(0.5 * t), np.cos(0.6 * t), np.sin(0.8 * t)])


def zone_targets(P0, distance_mm: float = 10.0) -> np.ndarray:
    """The three zone targets (mm, (3, 3)): ``distance_mm`` from P0 towards motor k, same height.

    Zone k of the paper's Fig. 2 is the sector around motor k (:func:`softtripod.model.frame.zone_direction`).

    Parameters
    ----------
    P0 : array_like, shape (3,)
        The working point, mm.
    distance_mm : float
        Horizontal distance of the targets from P0, mm.
    """
    from ..model.frame import zone_direction
    P0 = as_vector(P0, "P0", "zone_targets", size=3)
    return np.array([P0 + float(distance_mm) * zone_direction(k) for k in (1, 2, 3)])


def step_targets(P0, step_mm: float = 10.0) -> np.ndarray:
    """The vertical step targets (mm, (2, 3)): P0 + ``step_mm`` up, P0 - ``step_mm`` down.

    Parameters
    ----------
    P0 : array_like, shape (3,)
        The working point, mm.
    step_mm : float
        The step, mm.
    """
    P0 = as_vector(P0, "P0", "step_targets", size=3)
    up = np.array([0.0, float(step_mm), 0.0])
    return np.array([P0 + up, P0 - up])

