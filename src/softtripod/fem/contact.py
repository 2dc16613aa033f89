"""Clearance of the FEM tripod's silicone from the servo bodies, the servo arms and the base.

Without contact (the default) the silicone may pass through the rigid parts around it. This
module measures how close it comes, so that the servo range can be limited to where it does not;
:mod:`softtripod.fem.penalty` turns the same boxes into contact forces (``contact = true``).

**The rigid parts** (read from SOFA's tripod tutorial, ``examples/tutorials/Tripod/details`` of
SofaDefrost/SoftRobots; boxes in each servo's own frame):

- Each servo's frame: origin on its rotation axis, x along the axis (the package's
  :meth:`~softtripod.fem.geometry.TripodGeometry.tangential`), y up, z towards the centre (minus
  :meth:`~softtripod.fem.geometry.TripodGeometry.radial`). The servo body sits at the working pose's
  axis point (moved 35 mm in, ``setupanimation``); the arm's frame is the body's turned about x by
  SOFA's angle ``rest_angle_rad + u`` (``s90servo.py``: the wheel turns about its local x; the arm
  mesh ``SG90_servoarm.stl`` is drawn in the wheel's frame, ``actuatedarm.py`` translating it by
  (0, -25, 0) inside a frame at (0, 25, 0)).
- :data:`SERVO_BODY_BOXES_MM`: ``data/mesh/SG90_servomotor.stl`` as four boxes: the case
  (x -20.7..12.1, y -21.9..5.7, z -9.5..9.0 mm), the mounting plate on top (x -18.2..14.8,
  y 5.7..12.3, z -10.5..10.5 mm: the highest part, its top 11.0 mm above the base origin in the
  working pose, its inner face 14.5 mm from the tripod's axis), the shaft and the pivot stub, and
  the cable and foot at the bottom. They hold all of the STL's surface to within 0.6 mm.
- :data:`SERVO_ARM_BOXES_MM`: ``SG90_servoarm.stl`` is a fork around the servo body: two side
  plates beside the body (x -24.2..-17.0 and 17.4..22.4 mm, from 9.1 mm below the axis to the
  clamp), the horn on the shaft (x 13.3..17.4 mm, +-15.9 mm along the arm) and, at the arm's end,
  the clamp jaws around the silicone (:data:`CLAMP_JAWS_BOX_MM`, x -34.2..32.3, 16.9..37.0 mm along
  the arm, z -7.2..15.0 mm; the clamped silicone of :meth:`TripodGeometry.in_clamp` lies inside
  it, at 26.35..31.35 mm along the arm and z 5..15 mm).
- :data:`BASE_TOP_Y_MM`: the top face of ``data/mesh/blueprint.stl`` (the base plate drawn under
  the robot, y -23.90..-17.53 mm, 190 mm across), taken as an infinite plane.

**The silicone's surface** (:class:`SiliconeSurface`): the mesh's boundary nodes that are not
clamped, plus the centroids and edge midpoints of the boundary triangles whose nodes are all free.
The clamped silicone is attached to the jaws and is left out, so the distance to the jaws is the
free surface's: it starts at about one element from their inner face (z = 15 mm) and is negative
only if the free leg folds back into the jaws.

Signed distances are positive outside a body, negative inside (penetration depth), mm.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._validation import as_array, as_vector
from ..errors import ParameterError, ShapeError
from ..model.angles import u_from_servo_deg

__all__ = ["SERVO_BODY_BOXES_MM", "SERVO_ARM_BOXES_MM", "CLAMP_JAWS_BOX_MM", "BASE_TOP_Y_MM",
           "box_signed_distance", "servo_frame", "SiliconeSurface", "Clearance", "clearance",
           "volume_ratios", "CONTACT_MARGIN_MM", "CONTACT_FREE_RANGE_RAD", "ContactFreeRange", "contact_free_range"]

#: The SG90 body (from SOFA's ``SG90_servomotor.stl``) in the servo's frame, as boxes
#: ((x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi)), mm.
SERVO_BODY_BOXES_MM = {
    "mounting plate": ((-18.22, 14.79), (5.69, 12.32), (-10.49, 10.52)),
    "case": ((-20.71, 12.13), (-21.94, 5.69), (-9.48, 9.02)),
    "shaft and pivot": ((-24.88, 15.08), (-4.0, 5.0), (-6.31, 6.31)),
    "cable and foot": ((-29.87, 7.85), (-21.94, -16.0), (-16.49, 9.02)),
}
#: The servo arm's fork and horn (from SOFA's ``SG90_servoarm.stl``) in the arm's frame, mm.
SERVO_ARM_BOXES_MM = {
    "fork plate -x": ((-24.2, -17.0), (-9.1, 37.0), (-9.1, 9.0)),
    "fork plate +x": ((17.4, 22.4), (-9.1, 37.0), (-9.1, 9.0)),
    "horn": ((13.34, 17.38), (-15.86, 15.87), (-3.54, 3.54)),
}
#: The clamp jaws at the arm's end (from ``SG90_servoarm.stl``) in the arm's frame, mm.
CLAMP_JAWS_BOX_MM = ((-34.2, 32.3), (16.9, 37.0), (-7.2, 15.0))
#: Height of the base plate's top face (``blueprint.stl``), mm.
BASE_TOP_Y_MM = -17.53


def box_signed_distance(points, box) -> np.ndarray:
    """Signed distance (mm, (n,)) of ``points`` ((n, 3), mm) to an axis-aligned box.

    Parameters
    ----------
    points : array_like, shape (n, 3)
        Points in the box's frame, mm.
    box : ((float, float), (float, float), (float, float))
        (low, high) along x, y and z, mm.

    Returns
    -------
    ndarray, shape (n,)
        Euclidean distance to the box outside it, minus the depth inside it.
    """
    p = as_array(points, "points", "box_signed_distance", (None, 3))
    b = np.asarray(box, float)
    if b.shape != (3, 2) or np.any(b[:, 1] <= b[:, 0]):
        raise ShapeError(f"The 'box' parameter of box_signed_distance must be 3 (low, high) pairs "
                         f"with low < high; got {box!r}")
    centre = 0.5 * (b[:, 0] + b[:, 1])
    half = 0.5 * (b[:, 1] - b[:, 0])
    q = np.abs(p - centre) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return outside + inside


def servo_frame(geometry, arm: int, angle_sofa_rad: float | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Origin (mm, (3,)) and axes ((3, 3), columns x, y, z) of servo ``arm``'s body or arm frame.

    Parameters
    ----------
    geometry : TripodGeometry
        The kit's dimensions (working pose).
    arm : int
        0, 1 or 2.
    angle_sofa_rad : float, optional
        None for the servo body's frame; SOFA's arm angle (``rest_angle_rad + u``, rad) for the
        arm's frame, turned about the servo's x axis.
    """
    from .geometry import rotation_about_axis
    if arm not in (0, 1, 2):
        raise ParameterError(f"The 'arm' parameter of servo_frame must be 0, 1 or 2; got {arm!r}")
    x = geometry.tangential(arm)
    axes = np.column_stack([x, [0.0, 1.0, 0.0], -geometry.radial(arm)])
    if angle_sofa_rad is not None:
        axes = rotation_about_axis(x, float(angle_sofa_rad)) @ axes
    return geometry.working_axis_point(arm), axes


class SiliconeSurface:
    """Sample points of the silicone's free surface (see the module's notes).

    Parameters
    ----------
    tripod : Tripod
        The FEM tripod.
    """

    def __init__(self, tripod):
        mesh = tripod.mesh.tet_mesh()
        faces = mesh.boundary_faces()
        clamped = ~tripod.free_mask
        free_faces = faces[~clamped[faces].any(axis=1)]
        self.nodes = np.setdiff1d(np.unique(faces), tripod.fixed_nodes)
        self.faces = free_faces
        edges = np.sort(free_faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        self.edges = np.unique(edges, axis=0)

    def points(self, x) -> np.ndarray:
        """The sample points (mm, (m, 3)) for node positions ``x`` ((N, 3), mm).

        Parameters
        ----------
        x : array_like, shape (N, 3)
            Node positions, mm.
        """
        x = np.asarray(x, float)
        return np.concatenate([x[self.nodes], x[self.faces].mean(axis=1),
                               x[self.edges].mean(axis=1)])


@dataclasses.dataclass(frozen=True)
class Clearance:
    """Smallest signed distances (mm) of the silicone's free surface to each kind of rigid part.

    Attributes
    ----------
    servo_body_mm : float
        To the three servo bodies.
    servo_arm_mm : float
        To the three arms' forks and horns.
    clamp_jaws_mm : float
        To the three clamps' jaws (of the order of one element at the attachment; < 0 if the free
        leg folds into them).
    base_mm : float
        Above the base plate's top face.
    servo_body_arm : int
        Which servo body (0-2) is the closest.
    servo_body_point_mm : ndarray, shape (3,)
        The silicone point closest to it, mm.
    """

    servo_body_mm: float
    servo_arm_mm: float
    clamp_jaws_mm: float
    base_mm: float
    servo_body_arm: int
    servo_body_point_mm: np.ndarray

    @property
    def minimum_mm(self) -> float:
        """The smallest of the body, arm and base clearances, mm (the jaws left out)."""
        return min(self.servo_body_mm, self.servo_arm_mm, self.base_mm)


def clearance(tripod, x, u, surface: SiliconeSurface | None = None) -> Clearance:
    """Clearances of the silicone (node positions ``x``) from the rigid parts at servo angles ``u``.

    Parameters
    ----------
    tripod : Tripod
        The FEM tripod (its geometry places the servos).
    x : array_like, shape (N, 3)
        Node positions, mm (e.g. :meth:`Tripod.static_pose`).
    u : array_like, shape (3,)
        The servo angles of that pose, rad from the rest pose.
    surface : SiliconeSurface, optional
        Precomputed sample points' definition (default built from ``tripod``).

    Returns
    -------
    Clearance
    """
    u = as_vector(u, "u", "clearance", size=3)
    surface = SiliconeSurface(tripod) if surface is None else surface
    pts = surface.points(as_array(x, "x", "clearance", (tripod.n_nodes, 3)))
    g = tripod.geometry
    body = np.inf
    body_arm, body_point = 0, pts[0]
    arm_d = np.inf
    jaws = np.inf
    for k in range(3):
        origin, axes = servo_frame(g, k)
        local = (pts - origin) @ axes
        d = np.min([box_signed_distance(local, box) for box in SERVO_BODY_BOXES_MM.values()],
                   axis=0)
        j = int(np.argmin(d))
        if d[j] < body:
            body, body_arm, body_point = float(d[j]), k, pts[j].copy()
        origin, axes = servo_frame(g, k, g.rest_angle_rad + float(u[k]))
        local = (pts - origin) @ axes
        for box in SERVO_ARM_BOXES_MM.values():
            arm_d = min(arm_d, float(box_signed_distance(local, box).min()))
        jaws = min(jaws, float(box_signed_distance(local, CLAMP_JAWS_BOX_MM).min()))
    base = float(pts[:, 1].min() - BASE_TOP_Y_MM)
    return Clearance(body, arm_d, jaws, base, body_arm, body_point)


def volume_ratios(tripod, x) -> np.ndarray:
    """Volume ratio V/V0 (= det F of the linear tetrahedra) of every element at positions ``x``.

    Parameters
    ----------
    tripod : Tripod
        The FEM tripod.
    x : array_like, shape (N, 3)
        Node positions, mm.

    Returns
    -------
    ndarray, shape (M,)
        <= 0 for an inverted element.
    """
    mesh = tripod.mesh.tet_mesh()
    return mesh.volumes(x) / mesh.volumes()


#: Clearance kept from the servo bodies, the arms and the base in the contact-free range, mm
#: (covers the boxes' 0.6 mm fit of the STL and the straight edges of linear elements).
CONTACT_MARGIN_MM = 1.0
#: The recommended contact-free servo range, rad from the rest pose, for the three arms alike
#: (docs/fem.md, "Contact"): servo degrees 76..175 (u -17.26..+81.74 deg), the range
#: :func:`contact_free_range` finds on the medium mesh (-17.42..+82.31 deg: the legs come down onto
#: the servos' mounting plates below, and fold into the jaws above), whose legs sag more than the
#: coarse mesh's (-29.67..+84.28 deg), rounded to the whole servo degrees inside it, with
#: :data:`CONTACT_MARGIN_MM`.
CONTACT_FREE_RANGE_RAD = tuple(float(v) for v in u_from_servo_deg([76, 175]))


@dataclasses.dataclass(frozen=True)
class ContactFreeRange:
    """A servo range (the same for the three arms) over which the silicone touches nothing.

    Attributes
    ----------
    lower_rad, upper_rad : float
        The range, rad from the rest pose.
    margin_mm : float
        Clearance kept from the servo bodies, arms and base, mm (the jaws: no penetration).
    lower_limited_by, upper_limited_by : str
        What binds at each end ("servo body", "servo arm", "base", "clamp jaws", or "range" when
        the full range is free).
    check : Clearance
        The smallest clearances over the 27 poses of the range's 3 x 3 x 3 grid (each field the
        minimum over the poses).
    min_volume_ratio : float
        Smallest V/V0 of any element over those poses.
    """

    lower_rad: float
    upper_rad: float
    margin_mm: float
    lower_limited_by: str
    upper_limited_by: str
    check: Clearance
    min_volume_ratio: float


def _worst(clearances) -> Clearance:
    cs = list(clearances)
    j = int(np.argmin([c.servo_body_mm for c in cs]))
    return Clearance(cs[j].servo_body_mm, min(c.servo_arm_mm for c in cs),
                     min(c.clamp_jaws_mm for c in cs), min(c.base_mm for c in cs),
                     cs[j].servo_body_arm, cs[j].servo_body_point_mm)


def _binding(c: Clearance, margin: float) -> str:
    values = {"servo body": c.servo_body_mm - margin, "servo arm": c.servo_arm_mm - margin,
              "base": c.base_mm - margin, "clamp jaws": c.clamp_jaws_mm}
    return min(values, key=values.get)


def contact_free_range(solver, margin_mm: float = CONTACT_MARGIN_MM, range_rad=None,
                       tol_rad: float = math.radians(0.5), n_others: int = 3) -> ContactFreeRange:
    """Narrow the servo range to where the silicone keeps clear of the rigid parts.

    The upper end is the highest angle b such that, with one arm at b and the other two anywhere
    on ``n_others`` angles from 0 to b, the free surface keeps ``margin_mm`` from the servo
    bodies, the arms and the base and does not enter the clamp jaws; the lower end then likewise
    the lowest a with one arm at a and the others from a to the upper end. Both by bisection (to
    ``tol_rad``) from the full range, assuming the clearance grows towards the rest pose; arm 1
    stands for the three (the kit is three-fold symmetric, but not mirror-symmetric: the other
    two arms take every ordered pair of angles). The result is then checked on the 27
    poses of its 3 x 3 x 3 grid (:attr:`ContactFreeRange.check`; the assumptions hold if its
    clearances keep the margin).

    Parameters
    ----------
    solver : softtripod.fem.workspace.StaticSolver
        Its tripod and model; every pose is solved from the rest pose along the straight line
        (:meth:`Tripod.static_pose`), the equilibrium the plant's ``reset`` reaches.
    margin_mm : float
        Clearance to keep, mm.
    range_rad : (float, float), optional
        The range to narrow, rad (default SOFA's real-robot limits, ``model.angles``).
    tol_rad : float
        Bisection tolerance, rad.
    n_others : int
        Angles of the other two arms tried at each candidate end (>= 2).

    Returns
    -------
    ContactFreeRange

    Raises
    ------
    SimulationDiverged
        A pose has no static equilibrium.
    """
    from ..model.angles import U_MAX_RAD, U_MIN_RAD
    tripod = solver.tripod
    surface = SiliconeSurface(tripod)
    lo, hi = (U_MIN_RAD, U_MAX_RAD) if range_rad is None else (float(v) for v in range_rad)
    if not lo < 0.0 < hi:
        raise ParameterError(f"The 'range_rad' parameter of contact_free_range must contain 0; "
                             f"got {range_rad!r}")

    def pose(u):
        # from the rest pose along the straight line (Tripod.static_pose), not from the nearest
        # solved pose: on the medium mesh some long walks end on another equilibrium
        return tripod.static_pose(u, solver.model)

    def worst(first: float, others) -> Clearance:
        # every ordered pair: the servo parts are not mirror-symmetric about the arm's plane
        cs = []
        for v in others:
            for w in others:
                u = np.array([first, v, w])
                cs.append(clearance(tripod, pose(u), u, surface))
        return _worst(cs)

    def ok(c: Clearance) -> bool:
        return c.minimum_mm >= margin_mm and c.clamp_jaws_mm >= 0.0

    def bisect(free_end: float, far_end: float, others_of) -> tuple[float, str]:
        c = worst(far_end, others_of(far_end))
        if ok(c):
            return far_end, "range"
        reason = _binding(c, margin_mm)
        good, bad = free_end, far_end
        while abs(bad - good) > tol_rad:
            mid = 0.5 * (good + bad)
            c = worst(mid, others_of(mid))
            if ok(c):
                good = mid
            else:
                bad, reason = mid, _binding(c, margin_mm)
        return good, reason

    upper, upper_reason = bisect(0.0, hi, lambda b: list(np.linspace(0.0, b, n_others)))
    lower, lower_reason = bisect(0.0, lo, lambda a: list(np.linspace(a, upper, n_others)))
    grid = (lower, 0.5 * (lower + upper), upper)
    cs, ratio = [], np.inf
    for a in grid:
        for b in grid:
            for c in grid:
                u = np.array([a, b, c])
                x = pose(u)
                cs.append(clearance(tripod, x, u, surface))
                ratio = min(ratio, float(volume_ratios(tripod, x).min()))
    return ContactFreeRange(lower, upper, float(margin_mm), lower_reason, upper_reason,
                            _worst(cs), ratio)
