"""Tetrahedral meshes of the tripod with gmsh, at three levels, cached on disk.

The plate of :class:`~softtripod.fem.geometry.TripodGeometry` has the symmetries of an equilateral
triangle: rotations by 120 degrees about the y axis and mirrors through each arm's centreline. Its
mesh has them too, exactly, so that equal servo angles keep the top point P on the axis (to
round-off) as the physics does; a triangulation of the whole plan put P 0.12-0.40 mm off the axis
on the coarse mesh. gmsh's OpenCASCADE kernel draws one sixth of the plan (azimuths 0 to 60
degrees: half of arm 1 and a sixth of the hub, minus the hole), fragmented by the top-piece disc
and the clamp box so that element regions (silicone, printed top piece, clamp of each arm) follow
conforming interfaces, and triangulates it. The six symmetries replicate that triangulation over
the star, sharing the nodes on the two cut lines, and the plan is extruded through the thickness
in structured layers of tetrahedra (2, 3 and 4 layers) by a prism split that the symmetries keep.
The mesh size is searched so that the node count lands near the level's target (about 250, 800
and 1500 nodes, as SOFA's 235, 781 and 1455-node tripod meshes). Meshes are cached as ``.npz``
files keyed by a hash of the geometry, the level, the gmsh version and the mesh format, in
``$SOFTTRIPOD_CACHE`` or the user cache directory, so a second start costs milliseconds.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import signal
import sys
import threading
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .geometry import TripodGeometry

__all__ = ["MESH_LEVELS", "MESH_LAYERS", "REGION_SILICONE", "REGION_TOP_PIECE", "REGION_CLAMP", "TripodMesh",
           "mesh_tripod", "cache_dir", "generate_tripod_mesh"]

#: Target node counts of the three levels.
MESH_LEVELS = {"coarse": 250, "medium": 800, "fine": 1500}
#: Element layers through the plate's thickness at each level.
MESH_LAYERS = {"coarse": 2, "medium": 3, "fine": 4}
#: Region tags of the elements.
REGION_SILICONE = 0
REGION_TOP_PIECE = 1
#: Clamp of arm i (0, 1, 2) has tag REGION_CLAMP + i.
REGION_CLAMP = 2

# 4: the plan is meshed on one sixth and replicated by the plate's symmetries (was: whole plan).
_FORMAT_VERSION = 4
_SECTOR_RAD = math.pi / 3.0   # the sixth of the plan that gmsh meshes: azimuths 0 to 60 deg
_COUNT_TOLERANCE = 0.08
_GMSH_LOCK = threading.Lock()


@dataclasses.dataclass(frozen=True)
class TripodMesh:
    """A tetrahedral mesh of the tripod with element regions.

    Attributes
    ----------
    nodes : ndarray, shape (N, 3)
        Node positions in the neutral pose, mm.
    tets : ndarray, shape (M, 4), int
        Node indices of each tetrahedron (positively oriented).
    region : ndarray, shape (M,), int
        ``REGION_SILICONE``, ``REGION_TOP_PIECE`` or ``REGION_CLAMP + arm``.
    level : str
        "coarse", "medium", "fine" or "custom".
    mesh_size_mm : float
        The gmsh characteristic length used, mm.
    """

    nodes: np.ndarray
    tets: np.ndarray
    region: np.ndarray
    level: str
    mesh_size_mm: float

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return int(self.nodes.shape[0])

    @property
    def n_tets(self) -> int:
        """Number of tetrahedra."""
        return int(self.tets.shape[0])

    def volumes(self) -> np.ndarray:
        """Signed volume of each tetrahedron, mm^3, shape (M,)."""
        p = self.nodes[self.tets]
        return np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]),
                         p[:, 3] - p[:, 0]) / 6.0

    def region_nodes(self, tag: int) -> np.ndarray:
        """Sorted indices of the nodes of the elements of region ``tag``."""
        return np.unique(self.tets[self.region == tag])

    def tet_mesh(self):
        """The mesh as a :class:`softtripod.fem.mesh.TetMesh` (the FEM core's type)."""
        from .mesh import TetMesh
        return TetMesh(nodes=self.nodes, tets=self.tets)


def cache_dir() -> Path:
    """Mesh cache directory: ``$SOFTTRIPOD_CACHE`` if set, else the platform's user cache dir."""
    env = os.environ.get("SOFTTRIPOD_CACHE")
    if env:
        return Path(env)
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA", Path.home() / "AppData" / "Local"))
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return base / "softtripod" / "meshes"


def _key(geometry: TripodGeometry, level: str, target: int) -> str:
    import gmsh
    payload = json.dumps({"geometry": geometry.cache_key(), "level": level, "target": target,
                          "gmsh": gmsh.__version__, "format": _FORMAT_VERSION}, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:20]


def mesh_tripod(level: str = "coarse", geometry: TripodGeometry | None = None,
                use_cache: bool = True) -> TripodMesh:
    """The tripod mesh at ``level`` ("coarse" ~250, "medium" ~800, "fine" ~1500 nodes), cached.

    Parameters
    ----------
    level : str
        Mesh level, a key of :data:`MESH_LEVELS`.
    geometry : TripodGeometry, optional
        Dimensions (mm); the kit's by default.
    use_cache : bool
        Read and write the on-disk cache (:func:`cache_dir`).

    Returns
    -------
    TripodMesh
        Node positions in mm.

    Raises
    ------
    ConfigError
        Unknown level.
    """
    if level not in MESH_LEVELS:
        raise ConfigError(f"The 'level' parameter of mesh_tripod must be one of "
                          f"{', '.join(map(repr, MESH_LEVELS))}; got {level!r}")
    geometry = TripodGeometry() if geometry is None else geometry
    target = MESH_LEVELS[level]
    path = cache_dir() / f"tripod-{level}-{_key(geometry, level, target)}.npz"
    if use_cache:
        from .._npz_cache import load_npz

        data = load_npz(path, "mesh", required=("nodes", "tets", "region", "mesh_size_mm"))
        if data is not None:   # a damaged entry is regenerated below
            return TripodMesh(nodes=data["nodes"], tets=data["tets"], region=data["region"],
                              level=level, mesh_size_mm=float(data["mesh_size_mm"]))
    mesh = _search_size(geometry, target, MESH_LAYERS[level], level)
    if use_cache:
        from .._npz_cache import save_npz

        save_npz(path, nodes=mesh.nodes, tets=mesh.tets, region=mesh.region,
                 mesh_size_mm=mesh.mesh_size_mm)
    return mesh


def _search_size(geometry: TripodGeometry, target: int, layers: int, level: str) -> TripodMesh:
    """Secant search on log(size) so that the node count is within 8 % of ``target``."""
    # Nodes ~ (layers + 1) * plan area / size^2; the secant corrects the start for the features.
    size = math.sqrt(1.3 * 4480.0 * (layers + 1) / target)
    best, tried = None, []
    for _ in range(12):
        mesh = generate_tripod_mesh(geometry, size, layers, level)
        tried.append((math.log(size), math.log(mesh.n_nodes)))
        if best is None or abs(mesh.n_nodes - target) < abs(best.n_nodes - target):
            best = mesh
        if abs(mesh.n_nodes - target) <= _COUNT_TOLERANCE * target:
            break
        if len(tried) >= 2 and tried[-1][1] != tried[-2][1]:
            slope = (tried[-1][1] - tried[-2][1]) / (tried[-1][0] - tried[-2][0])
            slope = min(-0.5, max(-4.0, slope))
        else:
            slope = -2.0
        size = math.exp(tried[-1][0] + (math.log(target) - tried[-1][1]) / slope)
    return best


def _restore_python_sigpipe() -> None:
    """Undo gmsh's reset of SIGPIPE to its default action.

    gmsh.initialize() reinstalls the C default for SIGPIPE, which kills the whole process on a write
    to a closed socket or pipe, instead of Python's ignore-and-raise-BrokenPipeError. Python's own
    record still says "ignored", so setting it again re-applies it at the C level.
    """
    if hasattr(signal, "SIGPIPE") and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGPIPE, signal.SIG_IGN)


def generate_tripod_mesh(geometry: TripodGeometry, mesh_size_mm: float, layers: int = 2,
                         level: str = "custom") -> TripodMesh:
    """Mesh the tripod plate: size ``mesh_size_mm`` in plan, ``layers`` through it; no cache.

    gmsh triangulates one sixth of the plan (azimuths 0 to 60 degrees: half of arm 1's leg, a
    sixth of the hub), which the six symmetries of the plate (rotations by 120 degrees about the
    y axis, mirrors through each arm's centreline) replicate over the whole star; nodes on the two
    cut lines are shared with the neighbouring copies. The plan triangulation is therefore exactly
    invariant under the plate's symmetry group, node set, connectivity and regions (clamp k maps to
    clamp k + 1 under the rotation by +120 degrees of azimuth). It is then extruded through the
    thickness in ``layers`` structured layers of tetrahedra, each prism split into three along
    diagonals chosen by a symmetry-invariant rule, so the tetrahedral mesh keeps the symmetry.
    For a 5 mm plate in bending, layers are far more accurate per node than an unstructured mesh
    of the same node count: linear tetrahedra lock in bending, and with one or two elements
    through the thickness the gravity sag of P comes out at half its converged value
    (docs/fem_convergence.md).

    Parameters
    ----------
    geometry : TripodGeometry
        Dimensions, mm.
    mesh_size_mm : float
        gmsh's maximum element size in plan, mm (the minimum is a fifth of it).
    layers : int
        Element layers through the thickness (>= 1).
    level : str
        Label stored in the result.

    Returns
    -------
    TripodMesh
        With element regions from the fragmented geometry.
    """
    import gmsh

    if not isinstance(layers, (int, np.integer)) or layers < 1:
        raise ConfigError(f"The 'layers' parameter of generate_tripod_mesh must be an integer "
                          f">= 1; got {layers!r}")
    with _GMSH_LOCK:
        owns = not gmsh.isInitialized()
        if owns:
            gmsh.initialize(interruptible=False)
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.model.add("softtripod-tripod")
            cap = _cap(geometry, mesh_size_mm)
            surfaces = _build_sector(gmsh, geometry, cap)
            # OpenCASCADE's boolean operations leave sizes on the points they create (about 5 mm
            # here, from the construction wedge): the option's size applies everywhere instead.
            gmsh.model.mesh.setSize(gmsh.model.getEntities(0), mesh_size_mm)
            gmsh.option.setNumber("Mesh.MeshSizeMax", mesh_size_mm)
            gmsh.option.setNumber("Mesh.MeshSizeMin", 0.2 * mesh_size_mm)
            gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
            gmsh.option.setNumber("Mesh.MinimumCirclePoints", 6)
            gmsh.option.setNumber("Mesh.Algorithm", 6)
            gmsh.model.mesh.generate(2)
            node_tags, coords, _ = gmsh.model.mesh.getNodes()
            index = np.full(int(node_tags.max()) + 1, -1, dtype=np.int64)
            index[node_tags.astype(np.int64)] = np.arange(node_tags.size)
            drawn = coords.reshape(-1, 3)[:, :2].copy()
            triangles, regions = [], []
            for tag, region in surfaces:
                types, _, conn = gmsh.model.mesh.getElements(2, tag)
                for etype, c in zip(types, conn):
                    if etype != 2:  # 3-node triangles only (first order)
                        continue
                    t = index[c.astype(np.int64)].reshape(-1, 3)
                    triangles.append(t)
                    regions.append(np.full(t.shape[0], region, dtype=np.int64))
        finally:
            gmsh.model.remove()
            if owns:
                gmsh.finalize()
            _restore_python_sigpipe()
    if not triangles:
        raise ConfigError("gmsh produced no triangles for the tripod geometry")
    plan, tris, tri_region, label = _replicate_sector(drawn, np.concatenate(triangles),
                                                     np.concatenate(regions), cap)
    nodes, tets, region = _extrude(plan, tris, tri_region, label, geometry, int(layers))
    mesh = TripodMesh(nodes=nodes, tets=tets, region=region, level=level,
                      mesh_size_mm=float(mesh_size_mm))
    flip = mesh.volumes() < 0
    if np.any(flip):
        tets = tets.copy()
        tets[flip, 2], tets[flip, 3] = tets[flip, 3].copy(), tets[flip, 2].copy()
        mesh = dataclasses.replace(mesh, tets=tets)
    return mesh


def _cap(g: TripodGeometry, mesh_size_mm: float) -> dict | None:
    """The corner triangle of the sixth where a short hub arc meets the 60-degree line, if any.

    Between two arms the hub disc shows as an arc (7.2 deg, 1.13 mm with the kit's dimensions)
    that the 60-degree symmetry line halves. Left to gmsh, the 0.56 mm half-arc would be one
    boundary edge of a triangle whose other edges are a mesh size long (a sliver, 8 deg at the
    coarse level). Where the half-arc is shorter than half the mesh size, the sixth is cut along
    a segment A-C instead (C the corner of arm and arc, A on the 60-degree line inside the hub) and
    the piece is one fixed triangle C-M-A, M the arc's point on the line, with a right angle at
    M and 30 deg at A: with its mirror image the pair stands on the arc where the whole mesh
    had its one chord. Returns the points C, M, A (robot (x, z), mm), or None.
    """
    half, radius = 0.5 * g.arm_width_mm, g.hub_radius_mm
    c, s = math.cos(_SECTOR_RAD), math.sin(_SECTOR_RAD)
    if radius * s <= half:   # the arms meet before the hub shows between them: no arc
        return None
    corner = np.array([math.sqrt(radius ** 2 - half ** 2), half])
    span = _SECTOR_RAD - math.atan2(corner[1], corner[0])    # the half-arc's angle
    if radius * span >= 0.5 * mesh_size_mm:
        return None
    chord = 2.0 * radius * math.sin(0.5 * span)
    depth = math.sqrt(3.0) * chord
    if radius - depth <= g.top_piece_radius_mm + depth:
        return None
    u = np.array([c, s])
    return {"C": corner, "M": radius * u, "A": (radius - depth) * u, "depth": depth}


def _build_sector(gmsh, g: TripodGeometry, cap: dict | None = None) -> list[tuple[int, int]]:
    """Build the plate's sixth (azimuths 0..60 deg), fragmented; return [(surface, region)].

    Drawn in gmsh's (x, y) plane as the robot's (x, z): a drawing angle is the robot's azimuth
    (from +x towards +z). Arm 1 (clamp 0) lies along +x; the sixth is bounded by its centreline
    (azimuth 0) and the line between arms 1 and 2 (azimuth 60 deg, through the hub). With a
    ``cap`` (:func:`_cap`), the corner beyond the segment A-C is cut off.
    """
    occ = gmsh.model.occ
    far = 4.0 * (g.arm_tip_radius_mm + g.arm_width_mm + g.hub_radius_mm)
    c, s = math.cos(_SECTOR_RAD), math.sin(_SECTOR_RAD)
    corners = [(0.0, 0.0), (far, 0.0), (far, far * s / c)]  # the wedge 0 <= azimuth <= 60 deg
    points = [occ.addPoint(x, y, 0.0) for x, y in corners]
    lines = [occ.addLine(points[i], points[(i + 1) % 3]) for i in range(3)]
    wedge = occ.addPlaneSurface([occ.addCurveLoop(lines)])
    arm = occ.addRectangle(0.0, -0.5 * g.arm_width_mm, 0.0, g.arm_tip_radius_mm, g.arm_width_mm)
    hub = occ.addDisk(0, 0, 0, g.hub_radius_mm, g.hub_radius_mm)
    star, _ = occ.fuse([(2, arm)], [(2, hub)])
    sector, _ = occ.intersect(star, [(2, wedge)])
    hole = occ.addDisk(0, 0, 0, g.hole_radius_mm, g.hole_radius_mm)
    plate, _ = occ.cut(sector, [(2, hole)])
    if cap is not None:   # cut off the corner beyond A-C: a quadrilateral A, C, C out, M out
        out = 1.0 + 2.0 * cap["depth"] / g.hub_radius_mm
        quad = [cap["A"], cap["C"], out * cap["C"], out * cap["M"]]
        pts = [occ.addPoint(float(x), float(y), 0.0) for x, y in quad]
        loop = occ.addCurveLoop([occ.addLine(pts[i], pts[(i + 1) % 4]) for i in range(4)])
        plate, _ = occ.cut(plate, [(2, occ.addPlaneSurface([loop]))])
    # The clamp boxes span the whole thickness (checked below), so they cut the plan.
    ct, cv, cr = g.clamp_size_mm
    box_y = (g.clamp_centre(0)[1] - 0.5 * cv, g.clamp_centre(0)[1] + 0.5 * cv)
    if not (box_y[0] <= g.bottom_y_mm and box_y[1] >= g.top_y_mm):
        raise ConfigError(f"The clamp box (y from {box_y[0]:.3g} to {box_y[1]:.3g} mm) must span "
                          f"the plate's thickness ({g.bottom_y_mm:.3g} to {g.top_y_mm:.3g} mm)")
    tools = [(2, occ.addDisk(0, 0, 0, g.top_piece_radius_mm, g.top_piece_radius_mm)),
             (2, occ.addRectangle(g.servo_radius_mm - 0.5 * cr, -0.5 * ct, 0.0, cr, ct))]
    _, out_map = occ.fragment(plate, tools)
    plate_parts = {tag for dim, tag in out_map[0] if dim == 2}
    tool_only = {tag for m in out_map[1:] for dim, tag in m if dim == 2} - plate_parts
    occ.remove([(2, t) for t in sorted(tool_only)], recursive=True)
    occ.synchronize()

    surfaces = []
    for tag in sorted(plate_parts):
        com = np.array(occ.getCenterOfMass(2, tag))
        xmin, ymin, _, xmax, ymax, _ = occ.getBoundingBox(2, tag)
        # The top piece is told by its extent (the silicone's also starts at the hole).
        reach = max(abs(xmin), abs(xmax), abs(ymin), abs(ymax))
        if reach <= g.top_piece_radius_mm * (1.0 + 1e-6) + 1e-6:
            surfaces.append((tag, REGION_TOP_PIECE))
            continue
        centre = np.array([[com[0], g.bottom_y_mm + 0.5 * g.thickness_mm, com[1]]])
        surfaces.append((tag, REGION_CLAMP if g.in_clamp(centre, 0)[0] else REGION_SILICONE))
    return surfaces


def _replicate_sector(xy: np.ndarray, tris: np.ndarray, tri_region: np.ndarray,
                      cap: dict | None = None):
    """The whole plan from the triangulated sixth by the plate's six symmetries.

    Image (k, m) of a point p of the sixth is rho^k mu^m p, with rho the rotation by +120 deg of
    azimuth (arm k -> k + 1) and mu the mirror through arm 1's centreline (azimuth 0). Nodes on
    the centreline are fixed by mu, so (k, 1) is (k, 0) there; nodes on the 60-deg line are fixed
    by rho mu, so (k, 1) is (k - 1, 0) there. Each node of the whole plan is numbered once.

    Returns the plan nodes (n, 2) in the robot's (x, z), the triangles (t, 3) and their regions,
    and each plan node's label: the index of its representative in the sixth, the same for all
    its images (no edge joins two nodes of the same label: the sixth is a strict fundamental
    domain of the group).
    """
    n = xy.shape[0]
    used = np.unique(tris)
    if used.size != n:  # gmsh's nodes on geometry points only (none expected): drop them
        keep = np.full(n, -1, dtype=np.int64)
        keep[used] = np.arange(used.size)
        xy, tris, n = xy[used], keep[tris], used.size
    if cap is not None:   # the corner triangle C-M-A (silicone) of :func:`_cap`
        scale = float(np.abs(xy).max())
        ends = []
        for name in ("C", "A"):
            d = np.hypot(*(xy - cap[name]).T)
            if d.min() > 1e-6 * scale:
                raise ConfigError(f"gmsh's mesh of the tripod has no node at the cap's point {name}")
            ends.append(int(np.argmin(d)))
        xy = np.vstack([xy, cap["M"]])
        tris = np.vstack([tris, [ends[0], n, ends[1]]])
        tri_region = np.append(tri_region, REGION_SILICONE)
        n += 1
    c, s = math.cos(_SECTOR_RAD), math.sin(_SECTOR_RAD)
    r = np.hypot(xy[:, 0], xy[:, 1])
    tol = 1e-9 * max(1.0, float(r.max()))
    on_centre = np.abs(xy[:, 1]) <= tol                       # azimuth 0
    on_cut = np.abs(xy[:, 1] * c - xy[:, 0] * s) <= tol       # azimuth 60 deg
    if np.any(on_centre & on_cut) or np.any(r <= tol):
        raise ConfigError("The tripod's plan mesh has a node on the axis (the hole must be open)")
    # Put the nodes on the symmetry lines exactly on them, so that images coincide exactly.
    xy = xy.copy()
    xy[on_centre, 1] = 0.0
    proj = xy[on_cut] @ np.array([c, s])
    xy[on_cut] = proj[:, None] * np.array([c, s])
    # Global index of (node i, image k, m); -1 until numbered.
    gid = np.full((n, 3, 2), -1, dtype=np.int64)
    count = 0
    for k in range(3):
        for m in range(2):
            own = np.ones(n, dtype=bool)
            if m == 1:
                own &= ~on_centre & ~on_cut
            gid[own, k, m] = count + np.arange(int(own.sum()))
            count += int(own.sum())
    for k in range(3):
        gid[on_centre, k, 1] = gid[on_centre, k, 0]
        gid[on_cut, k, 1] = gid[on_cut, (k - 1) % 3, 0]
    plan = np.empty((count, 2))
    label = np.empty(count, dtype=np.int64)
    out_tris, out_region = [], []
    mirror = np.array([[1.0, 0.0], [0.0, -1.0]])
    for k in range(3):
        phi = 2.0 * math.pi * k / 3.0
        rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
        for m in range(2):
            T = rot @ mirror if m else rot
            own = np.arange(n) if m == 0 else np.flatnonzero(~on_centre & ~on_cut)
            plan[gid[own, k, m]] = xy[own] @ T.T
            label[gid[own, k, m]] = own
            out_tris.append(gid[tris, k, m])
            reg = tri_region.copy()
            reg[tri_region == REGION_CLAMP] = REGION_CLAMP + k
            out_region.append(reg)
    return plan, np.concatenate(out_tris), np.concatenate(out_region), label


def _extrude(plan: np.ndarray, tris: np.ndarray, tri_region: np.ndarray, label: np.ndarray,
             g: TripodGeometry, layers: int):
    """Extrude the plan through the thickness in ``layers`` layers of prisms, 3 tetrahedra each.

    Node j * n + i is plan node i at height bottom + j t / layers. A prism's side faces are cut
    along the diagonal from the lower end of the lower-labelled vertex to the upper end of the
    other: the rule depends only on the edge, so neighbouring prisms agree, and on labels that the
    symmetries keep, so the tetrahedra are mapped onto themselves too.
    """
    n = plan.shape[0]
    heights = g.bottom_y_mm + g.thickness_mm * np.arange(layers + 1) / layers
    heights[-1] = g.top_y_mm
    nodes = np.empty(((layers + 1) * n, 3))
    for j, y in enumerate(heights):
        nodes[j * n:(j + 1) * n] = np.column_stack([plan[:, 0], np.full(n, y), plan[:, 1]])
    order = np.argsort(label[tris], axis=1, kind="stable")
    a, b, c = (np.take_along_axis(tris, order, axis=1)[:, i] for i in range(3))
    if np.any(label[a] == label[b]) or np.any(label[b] == label[c]):
        raise ConfigError("The tripod's plan mesh joins two images of one node")
    tets = []
    for j in range(layers):
        lo, hi = j * n, (j + 1) * n
        tets += [np.column_stack([a + lo, b + lo, c + lo, c + hi]),
                 np.column_stack([a + lo, b + lo, b + hi, c + hi]),
                 np.column_stack([a + lo, a + hi, b + hi, c + hi])]
    tets = np.concatenate(tets)
    region = np.tile(tri_region, 3 * layers)
    return np.ascontiguousarray(nodes), tets.astype(np.int64), region
