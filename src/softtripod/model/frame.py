"""The robot frame shared by every layer (paper Section III, Fig. 2).

Origin at the centre of the base, y up, the x-z plane on the base; motor 1 lies on the +x axis and
motors 2 and 3 follow at +120 and +240 degrees of azimuth, the azimuth phi measured from +x
towards +z: motor i sits at (R cos phi_i, h, R sin phi_i). Lengths in mm, angles in rad.

Servo angles u_i (rad) follow :mod:`softtripod.model.angles`, which is their only definition:
measured from the kit's rest pose (arm about horizontal, pointing outwards), positive when arm i's
tip turns up and P rises (SOFA's sign), within SOFA's real-robot limits -30.14..+84.28 deg; that
module also maps them to SOFA's ``angleIn`` and to the boards' servo degrees. The motor azimuths
below index the arms of every layer.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError

__all__ = ["MOTOR_AZIMUTHS_RAD", "SERVO_RADIUS_MM", "CONSTRUCTION_SERVO_RADIUS_MM",
           "SERVO_HEIGHT_MM", "GRAVITY_MM_S2", "motor_positions", "zone_direction"]

MOTOR_AZIMUTHS_RAD = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)
#: Radius of the servo axes of the assembled kit, mm (SOFA's construction radius, 60 mm, less the
#: 35 mm the servos move in; :mod:`softtripod.fem.geometry`).
SERVO_RADIUS_MM = 25.0
#: Radius of the servo axes in SOFA's construction pose, where the FEM mesh is drawn, mm.
CONSTRUCTION_SERVO_RADIUS_MM = 60.0
SERVO_HEIGHT_MM = -1.35
#: Gravity, mm/s^2, along -y.
GRAVITY_MM_S2 = np.array([0.0, -9810.0, 0.0])


def motor_positions(radius_mm: float = SERVO_RADIUS_MM,
                    height_mm: float = SERVO_HEIGHT_MM) -> np.ndarray:
    """Positions of the three servo axes, shape (3, 3), one row per motor, mm.

    Parameters
    ----------
    radius_mm : float
        Distance of each servo axis from the y axis, mm.
    height_mm : float
        Height of the servo axes, mm.
    """
    phi = np.asarray(MOTOR_AZIMUTHS_RAD)
    return np.column_stack([radius_mm * np.cos(phi), np.full(3, height_mm), radius_mm * np.sin(phi)])


def zone_direction(zone: int) -> np.ndarray:
    """Unit vector in the x-z plane pointing at motor ``zone`` (1, 2 or 3): the centre of that zone."""
    if zone not in (1, 2, 3):
        raise ParameterError("The 'zone' parameter of zone_direction must be 1, 2 or 3; got "
                             f"{zone!r}")
    phi = MOTOR_AZIMUTHS_RAD[zone - 1]
    return np.array([math.cos(phi), 0.0, math.sin(phi)])
