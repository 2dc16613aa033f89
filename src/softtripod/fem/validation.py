"""The working pose of the FEM tripod compared with SOFA's deformed tripod mesh.

SOFA's tripod tutorial ships one deformed pose of its silicone mesh,
``examples/tutorials/Tripod/details/data/mesh/tripodDeformed.vtu`` (SofaDefrost/SoftRobots, blob
a4887a92573d3cfe01d82bee2c6524fb1588f126, added in April 2018 with the tutorial's rigidification
experiments): the 781 nodes and 2684 tetrahedra of ``tripod_mid.gidmsh`` (blob
5c658cee001f8b55990d4a7165e63e3eb9d81f8c, the same connectivity), in SOFA's scene frame. The
construction pose of that mesh is the scene's loader transform of the ``.gidmsh`` (rotation 90 deg
about x, then 30 mm up: ``(x, y, z) -> (x, 30 - z, y)``).

**Frames.** SOFA's servo i (0, 1, 2) sits at azimuth ``atan2(z, x)`` = 270, 150, 30 deg; the
package's motors 1, 2, 3 at 0, 120, 240 deg (:mod:`softtripod.model.frame`). The rotation
:data:`SOFA_TO_ROBOT` of -90 deg about y (``x' = -z, y' = y, z' = x``: azimuth + 90 deg) maps
SOFA's frame onto ours, so SOFA's servo 0 is motor 1, servo 1 is motor 3 and servo 2 is motor 2
(:data:`SOFA_SERVO_OF_MOTOR`). It is proper (no mirror), so each servo's rotation axis (SOFA's
local x) is the package's tangential axis ``radial x y`` and SOFA's angle sign is ours.

:func:`summarize_pose` measures a pose (heights of the top face and of the leg tips, the fold, the
clamps, the bounding box) from its construction-pose and deformed node positions, the same way for
any mesh of the kit's plate; :data:`SOFA_DEFORMED` holds those measures of SOFA's file, extracted
once by :func:`sofa_deformed_from_files` (``benchmarks/validate_working_pose.py``), so that the
comparison needs neither the file nor a network. :func:`fit_clamp_motions` recovers each clamp's
rigid motion (servo angle, clamp centre) from a pose, and :func:`pose_with_clamp_motions` solves
the package's FEM with its clamps put where another pose has them (SOFA's), to compare the free
silicone alone.

Units: mm, rad.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from .._validation import as_array
from ..errors import ConfigError, ShapeError, SimulationDiverged
from .geometry import TripodGeometry, rotation_about_axis

__all__ = ["SOFA_TO_ROBOT", "SOFA_SERVO_OF_MOTOR", "ClampMotion", "PoseSummary", "SOFA_DEFORMED",
           "summarize_pose", "fit_clamp_motions", "clamp_motions_of", "pose_with_clamp_motions", "read_gidmsh",
           "sofa_construction_pose", "sofa_deformed_from_files", "comparison_rows"]

#: Rotation taking SOFA's frame to the package's: -90 deg about y (x' = -z, y' = y, z' = x).
SOFA_TO_ROBOT = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
#: SOFA's servo index (0-2) of the package's motors 1, 2, 3.
SOFA_SERVO_OF_MOTOR = (0, 2, 1)

#: Construction-pose top-face nodes within this radius (mm) of the axis are "the top face".
_TOP_FACE_RADIUS_MM = 15.0
#: A node of the arm's end edge lies within this distance (mm) of the arm tip (construction pose).
_TIP_EDGE_MM = 0.5


@dataclasses.dataclass(frozen=True)
class ClampMotion:
    """The rigid motion of one clamp from the construction pose: X -> R X + t.

    Parameters
    ----------
    rotation : ndarray, shape (3, 3)
        R, a proper rotation.
    translation : ndarray, shape (3,)
        t, mm.
    angle_rad : float
        Signed rotation angle about the arm's tangential axis, rad (SOFA's ``angleIn`` when the
        servo sits where the geometry says).
    axis_error_rad : float
        Angle between R's axis and the tangential axis, rad.
    residual_mm : float
        Largest distance of a clamp node from the fitted motion, mm.
    centre : ndarray, shape (3,)
        Where the clamp box's centre went, mm.
    """

    rotation: np.ndarray
    translation: np.ndarray
    angle_rad: float
    axis_error_rad: float
    residual_mm: float
    centre: np.ndarray


@dataclasses.dataclass(frozen=True)
class PoseSummary:
    """Measures of one pose of the tripod, mm, in the package's frame (means over the three arms).

    Parameters
    ----------
    top_max_y_mm : float
        Highest point of the silicone.
    top_face_mean_y_mm : float
        Mean height of the nodes of the top face within 15 mm of the axis (the hub).
    tip_min_y_mm : float
        Lowest point (the leg tips).
    tip_edge_mean_y_mm : float
        Mean height of the nodes on the arms' end edges (the leg tips).
    fold_radius_mm : float
        Outermost radial position (along its arm's direction) of each leg: the outside of the
        fold or of the clamped end.
    clamp_radius_mm : tuple of 2 floats
        Radial span (along the arm) of the silicone inside the clamps: (inner, outer).
    clamp_height_mm : tuple of 2 floats
        Height span of the silicone inside the clamps: (low, high).
    clamp_centre_mm : tuple of 2 floats
        Radial position and height of the clamp boxes' centres.
    clamp_angle_rad : float
        Rotation of the clamps about their tangential axes from the construction pose, rad.
    bbox_min_mm, bbox_max_mm : tuple of 3 floats
        Bounding box of the silicone, (x, y, z).
    """

    top_max_y_mm: float
    top_face_mean_y_mm: float
    tip_min_y_mm: float
    tip_edge_mean_y_mm: float
    fold_radius_mm: float
    clamp_radius_mm: tuple[float, float]
    clamp_height_mm: tuple[float, float]
    clamp_centre_mm: tuple[float, float]
    clamp_angle_rad: float
    bbox_min_mm: tuple[float, float, float]
    bbox_max_mm: tuple[float, float, float]


#: :func:`summarize_pose` of SOFA's ``tripodDeformed.vtu`` (see the module docstring for the
#: file), extracted by ``benchmarks/validate_working_pose.py``; in the package's frame, mm, rad.
SOFA_DEFORMED = PoseSummary(
    top_max_y_mm=20.3656,
    top_face_mean_y_mm=19.5385,
    tip_min_y_mm=-0.0779,
    tip_edge_mean_y_mm=0.0428,
    fold_radius_mm=54.8135,
    clamp_radius_mm=(49.3718, 54.8135),
    clamp_height_mm=(-0.0779, 9.7876),
    clamp_centre_mm=(48.7122, -5.1372),
    clamp_angle_rad=-1.522500,
    bbox_min_mm=(-40.3971, -0.0779, -54.9698),
    bbox_max_mm=(54.8134, 20.3656, 54.9698),
)


def _arm_of_nodes(reference, geometry: TripodGeometry) -> np.ndarray:
    """Index (0-2) of the arm each construction-pose node belongs to (nearest azimuth)."""
    dirs = np.array([geometry.radial(k) for k in range(3)])
    return np.argmax(reference @ dirs.T, axis=1)


def _kabsch(a, b):
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    U, _, Vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, cb - R @ ca


def fit_clamp_motions(reference, deformed,
                      geometry: TripodGeometry | None = None) -> list[ClampMotion]:
    """The rigid motion of each clamp (arms 1-3) between two poses of the same mesh.

    The clamp nodes are those inside the clamp boxes of ``geometry`` in ``reference``.

    Parameters
    ----------
    reference, deformed : array_like, shape (N, 3)
        Node positions in the construction pose and in the pose to measure, mm, package frame.
    geometry : TripodGeometry, optional
        The kit's dimensions (default ones).

    Returns
    -------
    list of ClampMotion
        One per arm.

    Raises
    ------
    ShapeError
        The arrays differ in shape, or a clamp box holds fewer than 3 nodes.
    """
    g = TripodGeometry() if geometry is None else geometry
    X = as_array(reference, "reference", "fit_clamp_motions", (None, 3))
    x = as_array(deformed, "deformed", "fit_clamp_motions", X.shape)
    out = []
    for k in range(3):
        inside = g.in_clamp(X, k)
        if inside.sum() < 3:
            raise ShapeError(f"The clamp box of arm {k + 1} holds {inside.sum()} nodes (< 3)")
        R, t = _kabsch(X[inside], x[inside])
        residual = float(np.linalg.norm(X[inside] @ R.T + t - x[inside], axis=1).max())
        angle = math.acos(max(-1.0, min(1.0, 0.5 * (np.trace(R) - 1.0))))
        w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
        tangential = g.tangential(k)
        if np.linalg.norm(w) > 1e-12:
            w = w / np.linalg.norm(w)
            if w @ tangential < 0.0:
                w, angle = -w, -angle
            axis_error = math.acos(max(-1.0, min(1.0, float(w @ tangential))))
        else:
            angle, axis_error = 0.0, 0.0
        out.append(ClampMotion(R, t, angle, axis_error, residual, R @ g.clamp_centre(k) + t))
    return out


def summarize_pose(reference, deformed, geometry: TripodGeometry | None = None) -> PoseSummary:
    """Measure a pose of the tripod's plate (see :class:`PoseSummary`).

    Parameters
    ----------
    reference : array_like, shape (N, 3)
        Node positions in the construction pose (flat plate, top face at ``geometry.top_y_mm``),
        mm, package frame.
    deformed : array_like, shape (N, 3)
        The same nodes in the pose to measure, mm.
    geometry : TripodGeometry, optional
        The kit's dimensions (default ones): clamp boxes, arm directions, top face height.

    Returns
    -------
    PoseSummary

    Raises
    ------
    ShapeError
        The arrays differ in shape, or the construction pose has no top-face or tip-edge nodes.
    """
    g = TripodGeometry() if geometry is None else geometry
    X = as_array(reference, "reference", "summarize_pose", (None, 3))
    x = as_array(deformed, "deformed", "summarize_pose", X.shape)
    r_ref = np.hypot(X[:, 0], X[:, 2])
    top = (np.abs(X[:, 1] - g.top_y_mm) < 1e-6) & (r_ref <= _TOP_FACE_RADIUS_MM)
    arm = _arm_of_nodes(X, g)
    along_ref = np.einsum("ij,ij->i", X, np.array([g.radial(k) for k in arm]))
    along = np.einsum("ij,ij->i", x, np.array([g.radial(k) for k in arm]))
    tip = along_ref >= along_ref.max() - _TIP_EDGE_MM
    if not top.any() or not tip.any():
        raise ShapeError("summarize_pose found no top-face or tip-edge nodes in the reference pose")
    motions = fit_clamp_motions(X, x, g)
    clamp_r, clamp_y, fold = [], [], []
    for k in range(3):
        inside = g.in_clamp(X, k)
        clamp_r.append((along[inside].min(), along[inside].max()))
        clamp_y.append((x[inside, 1].min(), x[inside, 1].max()))
        fold.append(along[arm == k].max())
    centres = [(float(m.centre @ g.radial(k)), float(m.centre[1])) for k, m in enumerate(motions)]
    mean2 = lambda rows: tuple(float(v) for v in np.mean(rows, axis=0))  # noqa: E731
    return PoseSummary(
        top_max_y_mm=float(x[:, 1].max()), top_face_mean_y_mm=float(x[top, 1].mean()),
        tip_min_y_mm=float(x[:, 1].min()), tip_edge_mean_y_mm=float(x[tip, 1].mean()),
        fold_radius_mm=float(np.mean(fold)), clamp_radius_mm=mean2(clamp_r),
        clamp_height_mm=mean2(clamp_y), clamp_centre_mm=mean2(centres),
        clamp_angle_rad=float(np.mean([m.angle_rad for m in motions])),
        bbox_min_mm=tuple(float(v) for v in x.min(axis=0)),
        bbox_max_mm=tuple(float(v) for v in x.max(axis=0)))


def clamp_motions_of(summary: PoseSummary,
                     geometry: TripodGeometry | None = None) -> list[ClampMotion]:
    """The three-fold symmetric clamp motions that put the clamps where ``summary`` has them.

    Each clamp turns by ``summary.clamp_angle_rad`` about its tangential axis and its box centre
    goes to ``summary.clamp_centre_mm`` (radius along the arm, height), e.g. SOFA's clamps from
    :data:`SOFA_DEFORMED`.

    Parameters
    ----------
    summary : PoseSummary
        The pose whose clamps to copy.
    geometry : TripodGeometry, optional
        The kit's dimensions (default ones).

    Returns
    -------
    list of ClampMotion
        One per arm (1-3).
    """
    g = TripodGeometry() if geometry is None else geometry
    out = []
    for k in range(3):
        R = rotation_about_axis(g.tangential(k), summary.clamp_angle_rad)
        centre = summary.clamp_centre_mm[0] * g.radial(k) + np.array([0.0, summary.clamp_centre_mm[1], 0.0])
        out.append(ClampMotion(R, centre - R @ g.clamp_centre(k), float(summary.clamp_angle_rad),
                               0.0, 0.0, centre))
    return out


def pose_with_clamp_motions(tripod, motions, increments: int = 20, model=None) -> np.ndarray:
    """Static equilibrium (under gravity) of ``tripod`` with its clamps moved by ``motions``.

    The clamps go from the construction pose to ``motions`` by static continuation, as in
    :func:`softtripod.fem.assembly.assemble`: at fraction s of the way, clamp k's nodes sit at
    ``c + s d + R(s angle)(X - c)``, with c the servo axis point of the construction pose,
    R(.) the rotation about the tangential axis and d the displacement that puts c where
    ``motions[k]`` puts it. The fitted rotation's small tilt off the tangential axis
    (``axis_error_rad``) is dropped.

    Parameters
    ----------
    tripod : Tripod
        The robot.
    motions : sequence of 3 ClampMotion
        Per arm (1-3), e.g. :func:`fit_clamp_motions` of another pose.
    increments : int
        Continuation steps (>= 1).
    model : FemModel, optional
        Default ``tripod.build_model()``.

    Returns
    -------
    ndarray, shape (N, 3)
        Node positions, mm.

    Raises
    ------
    SimulationDiverged
        Newton found no equilibrium on the way.
    """
    from .integrators import static_equilibrium
    if len(motions) != 3:
        raise ConfigError(f"The 'motions' parameter of pose_with_clamp_motions must have 3 "
                          f"entries; got {len(motions)}")
    if not isinstance(increments, (int, np.integer)) or increments < 1:
        raise ConfigError(f"The 'increments' parameter of pose_with_clamp_motions must be an "
                          f"integer >= 1; got {increments!r}")
    g = tripod.geometry
    model = tripod.build_model() if model is None else model
    refs = [tripod.rest_positions[nodes] for nodes in tripod.arm_nodes]
    centres = [g.servo_axis_point(k) for k in range(3)]
    shifts = [m.rotation @ c + m.translation - c for m, c in zip(motions, centres)]
    x = tripod.rest_positions.copy()
    for j in range(1, int(increments) + 1):
        s = j / increments
        fixed = np.concatenate([
            c + s * d + (X - c) @ rotation_about_axis(g.tangential(k), s * m.angle_rad).T
            for k, (X, c, d, m) in enumerate(zip(refs, centres, shifts, motions))])
        try:
            x = static_equilibrium(model, tripod.fixed_nodes, fixed, x0=x, tol_mm=1e-10)
        except SimulationDiverged as exc:
            raise SimulationDiverged(f"pose_with_clamp_motions failed at {s:.0%} of the way: "
                                     f"{exc}") from exc
    return x


def read_gidmsh(path) -> tuple[np.ndarray, np.ndarray]:
    """Nodes (N, 3) and tetrahedra (M, 4, zero-based) of a GiD mesh file (SOFA's ``.gidmsh``).

    Parameters
    ----------
    path : str or Path
        The file.

    Raises
    ------
    ShapeError
        The file has no ``Coordinates`` or ``Elements`` block.
    """
    lines = Path(path).read_text().splitlines()
    try:
        c0, c1 = lines.index("Coordinates"), lines.index("End Coordinates")
        e0, e1 = lines.index("Elements"), lines.index("End Elements")
    except ValueError as exc:
        raise ShapeError(f"{str(path)!r} is not a GiD tetrahedral mesh") from exc
    nodes = np.array([[float(v) for v in line.split()[1:4]] for line in lines[c0 + 1:c1]])
    tets = np.array([[int(v) for v in line.split()[1:5]] for line in lines[e0 + 1:e1]]) - 1
    return nodes, tets


def sofa_construction_pose(gid_nodes) -> np.ndarray:
    """SOFA's construction pose of a ``.gidmsh``'s nodes, in the package's frame, mm, (N, 3).

    SOFA's loader turns the file 90 deg about x and lifts it 30 mm, ``(x, y, z) -> (x, 30 - z,
    y)`` (the plate's top face at y = 30 mm); :data:`SOFA_TO_ROBOT` then turns it into ours.

    Parameters
    ----------
    gid_nodes : array_like, shape (N, 3)
        The file's node coordinates, mm.
    """
    p = as_array(gid_nodes, "gid_nodes", "sofa_construction_pose", (None, 3))
    sofa = np.column_stack([p[:, 0], 30.0 - p[:, 2], p[:, 1]])
    return sofa @ SOFA_TO_ROBOT.T


def sofa_deformed_from_files(vtu_path, gidmsh_path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SOFA's deformed tripod and its construction pose, in the package's frame.

    Parameters
    ----------
    vtu_path : str or Path
        ``tripodDeformed.vtu``.
    gidmsh_path : str or Path
        ``tripod_mid.gidmsh``, its mesh.

    Returns
    -------
    reference : ndarray, shape (N, 3)
        Construction pose, mm.
    deformed : ndarray, shape (N, 3)
        The file's pose, mm.
    tets : ndarray of int, shape (M, 4)
        Tetrahedra.

    Raises
    ------
    ShapeError
        The two files are not the same mesh.
    """
    import meshio
    grid = meshio.read(Path(vtu_path))
    nodes, tets = read_gidmsh(gidmsh_path)
    vtu_tets = grid.cells_dict.get("tetra")
    if (vtu_tets is None or grid.points.shape != nodes.shape
            or not np.array_equal(np.sort(vtu_tets, axis=1), np.sort(tets, axis=1))):
        raise ShapeError(f"{str(vtu_path)!r} and {str(gidmsh_path)!r} are not the same mesh")
    return sofa_construction_pose(nodes), np.asarray(grid.points, float) @ SOFA_TO_ROBOT.T, tets


def comparison_rows(ours: PoseSummary, sofa: PoseSummary = SOFA_DEFORMED) -> list[tuple[str, str, str]]:
    """The comparison as (quantity, ours, SOFA's) rows of text, mm (angles in rad and deg).

    Parameters
    ----------
    ours : PoseSummary
        The package's pose.
    sofa : PoseSummary
        The pose to compare with (SOFA's file by default).
    """
    def pair(v):
        return f"{v[0]:.1f} .. {v[1]:.1f}"

    def box(lo, hi):
        return " x ".join(f"{h - l:.1f}" for l, h in zip(lo, hi))

    rows = [("top, highest point y", "top_max_y_mm", "{:.1f}"),
            ("top face (r <= 15 mm), mean y", "top_face_mean_y_mm", "{:.1f}"),
            ("leg tips, lowest point y", "tip_min_y_mm", "{:.1f}"),
            ("leg tips, end edge mean y", "tip_edge_mean_y_mm", "{:.1f}"),
            ("fold, outermost radius", "fold_radius_mm", "{:.1f}")]
    out = [(name, fmt.format(getattr(ours, key)), fmt.format(getattr(sofa, key)))
           for name, key, fmt in rows]
    out += [("clamped silicone, radius", pair(ours.clamp_radius_mm), pair(sofa.clamp_radius_mm)),
            ("clamped silicone, height y", pair(ours.clamp_height_mm), pair(sofa.clamp_height_mm)),
            ("clamp centre (radius, y)", "({:.1f}, {:.1f})".format(*ours.clamp_centre_mm),
             "({:.1f}, {:.1f})".format(*sofa.clamp_centre_mm)),
            ("clamp angle, rad (deg)", f"{ours.clamp_angle_rad:.4f} ({math.degrees(ours.clamp_angle_rad):.2f})",
             f"{sofa.clamp_angle_rad:.4f} ({math.degrees(sofa.clamp_angle_rad):.2f})"),
            ("bounding box x, y, z", box(ours.bbox_min_mm, ours.bbox_max_mm),
             box(sofa.bbox_min_mm, sofa.bbox_max_mm))]
    return out
