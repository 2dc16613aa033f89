"""Parametric geometry of the soft tripod (the Inria tripod kit, NOTES.md section "The robot").

The silicone part is one flat three-armed plate of ``thickness_mm``, its top face at ``top_y_mm``
as moulded, with a central hole. Each arm is a rectangle of ``arm_width_mm`` from the centre to
``arm_tip_radius_mm``, joined by a hub disc. The central region (radius ``top_piece_radius_mm``) is
the 3-D printed top piece that carries the markers.

Two poses matter, as in SOFA's tripod tutorial:

- **Construction pose** (how the mesh is drawn and where it is stress-free): the plate flat, three
  servo axes at ``servo_radius_mm`` (60 mm), azimuths 0, 120 and 240 degrees (motor 1 on +x), each
  arm of ``arm_length_mm`` pointing up, the silicone inside the clamp box at the arm's end attached
  to it. No robot works in this pose: it is the starting point of the assembly.
- **Working pose** (the kit as assembled, ``setupanimation`` in SOFA's ``tripodcontroller.py``):
  each servo body moved ``servo_inset_mm`` (35 mm) towards the centre along its forward axis (axes
  at 25 mm) and its arm turned to SOFA's ``angleIn = rest_angle_rad`` (-1.4965 rad: about
  horizontal, pointing outwards), so that the clamped leg ends fold about 90 degrees down and the
  legs are stretched between the clamps and the hub. Servo angles u (rad) are measured from this
  rest pose with SOFA's sign (:mod:`softtripod.model.angles`): arm i's clamp is at SOFA angle
  ``rest_angle_rad + u_i``; u_i > 0 turns the arm tip up and raises P.

Frame and units: mm, y up, origin at the base centre, azimuth from +x towards +z.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._validation import check_nonnegative, check_positive
from ..errors import ParameterError
from ..model.angles import SERVO_INSET_MM, SOFA_REST_RAD
from ..model.frame import MOTOR_AZIMUTHS_RAD

__all__ = ["TripodGeometry", "rotation_about_axis"]


@dataclasses.dataclass(frozen=True)
class TripodGeometry:
    """Dimensions of the tripod kit, mm (defaults from NOTES.md, "The robot").

    Parameters
    ----------
    thickness_mm : float
        Plate thickness (5 mm).
    top_y_mm : float
        Height of the plate's top face in the construction (flat) pose (30 mm).
    hole_radius_mm : float
        Radius of the central hole (5 mm).
    hub_radius_mm : float
        Radius of the disc that joins the three arms at the centre (18 mm, which with the other
        defaults gives the kit's silicone volume, about 22 400 mm^3).
    arm_width_mm : float
        Width of each arm (30 mm).
    arm_tip_radius_mm : float
        Distance from the centre to the end of each arm (55 mm).
    servo_radius_mm, servo_height_mm : float
        Position of each servo axis in the construction pose: radius 60 mm, height -1.35 mm.
    arm_length_mm : float
        Servo arm length from its axis to the clamp centre (25 mm, pointing up in the
        construction pose).
    clamp_size_mm : tuple of 3 floats
        Clamp box (tangential, vertical, radial) = (45, 15, 30) mm, centred on the arm's end.
    top_piece_radius_mm : float
        Radius of the rigid printed top piece around the hole (10 mm).
    marker_radius_mm, marker_height_mm : float
        The three markers sit on a circle of this radius (10 mm), this far above the top face
        (5 mm), at azimuths 60, 180 and 300 degrees (between the legs).
    servo_inset_mm : float
        How far each servo body moves towards the centre from the construction pose to the
        working pose, mm (35, SOFA's ``setupanimation``).
    rest_angle_rad : float
        SOFA's arm angle ``angleIn`` of the working (rest) pose, rad (-1.4965); u = 0 there.
    """

    thickness_mm: float = 5.0
    top_y_mm: float = 30.0
    hole_radius_mm: float = 5.0
    hub_radius_mm: float = 18.0
    arm_width_mm: float = 30.0
    arm_tip_radius_mm: float = 55.0
    servo_radius_mm: float = 60.0
    servo_height_mm: float = -1.35
    arm_length_mm: float = 25.0
    clamp_size_mm: tuple[float, float, float] = (45.0, 15.0, 30.0)
    top_piece_radius_mm: float = 10.0
    marker_radius_mm: float = 10.0
    marker_height_mm: float = 5.0
    servo_inset_mm: float = SERVO_INSET_MM
    rest_angle_rad: float = SOFA_REST_RAD

    def __post_init__(self):
        owner = "TripodGeometry"
        for name in ("thickness_mm", "hole_radius_mm", "hub_radius_mm", "arm_width_mm",
                     "arm_tip_radius_mm", "servo_radius_mm", "arm_length_mm",
                     "top_piece_radius_mm", "marker_radius_mm"):
            check_positive(getattr(self, name), name, owner)
        check_nonnegative(self.marker_height_mm, "marker_height_mm", owner)
        check_nonnegative(self.servo_inset_mm, "servo_inset_mm", owner)
        if not self.servo_inset_mm < self.servo_radius_mm:
            raise ParameterError(f"The 'servo_inset_mm' parameter of {owner} must be < "
                                 "servo_radius_mm "
                                 f"({self.servo_radius_mm!r}); got {self.servo_inset_mm!r}")
        if not (math.isfinite(self.rest_angle_rad) and abs(self.rest_angle_rad) < math.pi):
            raise ParameterError(f"The 'rest_angle_rad' parameter of {owner} must be finite, in "
                                 f"(-pi, pi); got {self.rest_angle_rad!r}")
        if len(self.clamp_size_mm) != 3:
            raise ParameterError(f"The 'clamp_size_mm' parameter of {owner} must have 3 entries; "
                                 f"got {self.clamp_size_mm!r}")
        for i, s in enumerate(self.clamp_size_mm):
            check_positive(s, f"clamp_size_mm[{i}]", owner)
        if not self.hole_radius_mm < self.top_piece_radius_mm < self.hub_radius_mm:
            raise ParameterError(f"The 'top_piece_radius_mm' parameter of {owner} must lie between "
                                 "hole_radius_mm and hub_radius_mm; got "
                                 f"{self.top_piece_radius_mm!r}")
        if not self.hub_radius_mm < self.clamp_inner_radius_mm < self.arm_tip_radius_mm:
            raise ParameterError(f"The clamp box of {owner} must cut the arm tip (clamp inner "
                                 "radius "
                                 f"{self.clamp_inner_radius_mm:.3g} mm must lie between the hub "
                                 "radius "
                                 f"and arm_tip_radius_mm {self.arm_tip_radius_mm!r})")
        if self.arm_width_mm >= 2.0 * self.arm_tip_radius_mm:
            raise ParameterError(f"The 'arm_width_mm' parameter of {owner} must be < "
                                 f"2 arm_tip_radius_mm; got {self.arm_width_mm!r}")

    # --- derived quantities -------------------------------------------------------------------
    @property
    def bottom_y_mm(self) -> float:
        """Height of the plate's bottom face in the construction pose, mm."""
        return self.top_y_mm - self.thickness_mm

    @property
    def clamp_inner_radius_mm(self) -> float:
        """Radius at which the clamp box begins (servo radius - half its radial size), mm."""
        return self.servo_radius_mm - 0.5 * self.clamp_size_mm[2]

    @property
    def top_point(self) -> np.ndarray:
        """P in the construction pose before gravity sag: the markers' centroid, mm, shape (3,)."""
        return np.array([0.0, self.top_y_mm + self.marker_height_mm, 0.0])

    def radial(self, arm: int) -> np.ndarray:
        """Unit radial vector of arm ``arm`` (0, 1 or 2) in the x-z plane."""
        phi = MOTOR_AZIMUTHS_RAD[arm]
        return np.array([math.cos(phi), 0.0, math.sin(phi)])

    def tangential(self, arm: int) -> np.ndarray:
        """Unit vector of servo ``arm``'s rotation axis, radial x y (a tangent of the servo circle).

        SOFA's servo x axis: a positive angle (right-hand rule) swings an arm that points up
        towards the centre, so SOFA's negative rest angle points it outwards.
        """
        return np.cross(self.radial(arm), np.array([0.0, 1.0, 0.0]))

    def servo_axis_point(self, arm: int) -> np.ndarray:
        """A point on servo ``arm``'s rotation axis in the construction pose, mm, shape (3,)."""
        return self.servo_radius_mm * self.radial(arm) + np.array([0.0, self.servo_height_mm, 0.0])

    def working_axis_point(self, arm: int) -> np.ndarray:
        """The same point in the working pose (moved ``servo_inset_mm`` inwards), mm, shape (3,)."""
        return self.servo_axis_point(arm) - self.servo_inset_mm * self.radial(arm)

    def clamp_centre(self, arm: int) -> np.ndarray:
        """Centre of the clamp box of arm ``arm`` in the construction pose, mm."""
        return self.servo_axis_point(arm) + np.array([0.0, self.arm_length_mm, 0.0])

    def in_clamp(self, points, arm: int) -> np.ndarray:
        """Boolean mask of ``points`` ((n, 3), mm) inside the clamp box of arm ``arm`` (construction pose)."""
        d = np.asarray(points, float) - self.clamp_centre(arm)
        half = 0.5 * np.asarray(self.clamp_size_mm) * (1.0 + 1e-9)
        t = np.abs(d @ self.tangential(arm)) <= half[0]
        v = np.abs(d[:, 1]) <= half[1]
        r = np.abs(d @ self.radial(arm)) <= half[2]
        return t & v & r

    def marker_reference(self) -> np.ndarray:
        """The three markers in the construction pose, mm, shape (3, 3); centroid :attr:`top_point`."""
        phi = np.deg2rad([60.0, 180.0, 300.0])
        y = self.top_y_mm + self.marker_height_mm
        return np.column_stack([self.marker_radius_mm * np.cos(phi), np.full(3, y),
                                self.marker_radius_mm * np.sin(phi)])

    def leg_point(self, arm: int, position: float) -> np.ndarray:
        """Point on the top face of leg ``arm`` at ``position`` (0 = clamp edge, 1 = top piece edge), mm.

        This is how :class:`~softtripod.simulation.disturbances.Push` and ``AddedMass`` positions
        (fractions from the arm tip to the top) map onto the plate.
        """
        r0, r1 = self.clamp_inner_radius_mm, self.top_piece_radius_mm
        r = r0 + float(position) * (r1 - r0)
        return r * self.radial(arm) + np.array([0.0, self.top_y_mm, 0.0])

    def arm_transform(self, arm: int, angle_rad: float,
                      assembly: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rigid motion (R, c, c') of the clamp of arm ``arm`` at servo angle ``angle_rad`` (rad).

        A construction-pose point X of the clamp moves to ``c' + R (X - c)``: c is on the servo
        axis in the construction pose, c' the same point moved inwards by ``assembly *
        servo_inset_mm``, R the rotation of ``assembly * rest_angle_rad + angle_rad`` about
        :meth:`tangential`. ``assembly = 1`` is the working pose, where ``angle_rad`` is u
        (:mod:`softtripod.model.angles`); ``assembly`` in [0, 1) with ``angle_rad = 0`` is the
        way there from the construction pose (``assembly = 0``), both moves in proportion as in
        SOFA's ``setupanimation``.
        """
        c = self.servo_axis_point(arm)
        moved = c - assembly * self.servo_inset_mm * self.radial(arm)
        R = rotation_about_axis(self.tangential(arm), assembly * self.rest_angle_rad + angle_rad)
        return R, c, moved

    def cache_key(self) -> dict:
        """The parameters as a plain dict (used to key the mesh cache)."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}


def rotation_about_axis(axis, angle_rad: float) -> np.ndarray:
    """Rotation matrix (3, 3) of ``angle_rad`` (rad) about the unit vector ``axis`` (Rodrigues)."""
    k = np.asarray(axis, float)
    k = k / np.linalg.norm(k)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    s, c = math.sin(angle_rad), math.cos(angle_rad)
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)
