"""The one servo-angle convention of the package, and its maps to SOFA's angle and the boards' degrees.

The package's servo angle u_i (rad) is measured from the **rest pose of the assembled kit**, the
pose SOFA's tripod tutorial calls "the initial position of the real robot" (``setupanimation`` in
``details/tripodcontroller.py``: each servo body 35 mm towards the centre, its arm turned to
``angleIn = -1.4965`` rad, about horizontal and pointing outwards). Its sign is SOFA's: u_i > 0
turns arm i's tip upwards (towards the arm's vertical, SOFA's ``angleIn = 0``), which lifts the
clamped leg end and raises the top point P; u_i < 0 turns it down, outwards.

======================  ==================  ===========  ============  =============
pose                    u (rad / deg)       SOFA angleIn  kit byte      MegaPi degrees
======================  ==================  ===========  ============  =============
lower limit (arm down)  -0.5260 / -30.14    -2.0225       63            63
rest (arm horizontal)   0 / 0               -1.4965       93            93
upper limit (arm up)    +1.4710 / +84.28    -0.0255       177           177
======================  ==================  ===========  ============  =============

The limits are SOFA's "limits on real robot" (``details/tripod.py``). Both boards take whole servo
degrees; the kit's are SOFA's ``floor(degrees(angleIn)) + 179`` (``SerialPortController``), and
the MegaPi drives the same SG90 servo with the same horn, so it takes the same servo degrees. A
whole servo degree b holds SOFA's angle ``b - 179`` degrees, the lower end of the commands that
map to it: commanding u = 0 holds u = -0.257 deg (byte 93 is SOFA's -86 deg).

Units: rad everywhere; degrees only in the ``*_deg`` functions, at the servo interface.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SOFA_REST_RAD", "SOFA_MIN_RAD", "SOFA_MAX_RAD", "U_MIN_RAD", "U_MAX_RAD",
           "SERVO_INSET_MM", "SERVO_DEGREE_OFFSET", "REST_SERVO_DEG",
           "sofa_from_u", "u_from_sofa", "servo_deg_from_u", "u_from_servo_deg", "quantize_u"]

#: SOFA's ``angleIn`` of the kit's rest pose, rad (arm about horizontal, pointing outwards).
SOFA_REST_RAD = -1.4965
#: SOFA's arm limits on the real robot, rad (``details/tripod.py``).
SOFA_MIN_RAD = -2.0225
SOFA_MAX_RAD = -0.0255
#: The package's range of u, rad: SOFA's limits about the rest pose (-30.14 and +84.28 deg).
U_MIN_RAD = SOFA_MIN_RAD - SOFA_REST_RAD
U_MAX_RAD = SOFA_MAX_RAD - SOFA_REST_RAD
#: How far each servo body sits towards the centre of its construction place, mm (60 -> 25 mm).
SERVO_INSET_MM = 35.0
#: Servo degrees = floor(SOFA's angle in degrees) + this (the kit's ``SerialPortController``).
SERVO_DEGREE_OFFSET = 179
#: Unrounded servo degrees of the rest pose (93.257: whole degree 93).
REST_SERVO_DEG = math.degrees(SOFA_REST_RAD) + SERVO_DEGREE_OFFSET

# Tolerance of the floor, degrees: u = radians(b - REST_SERVO_DEG) must map back to b although
# the degree-radian round trip loses a few ulps.
_FLOOR_EPS_DEG = 1e-9


def sofa_from_u(u):
    """SOFA's ``angleIn`` (rad) of package angles ``u`` (rad from the rest pose).

    Parameters
    ----------
    u : array_like
        Package angles, rad from the rest pose.
    """
    return np.asarray(u, float) + SOFA_REST_RAD


def u_from_sofa(angle_in):
    """Package angles u (rad from the rest pose) of SOFA's ``angleIn`` (rad).

    Parameters
    ----------
    angle_in : array_like
        SOFA's ``angleIn``, rad.
    """
    return np.asarray(angle_in, float) - SOFA_REST_RAD


def servo_deg_from_u(u) -> np.ndarray:
    """Whole servo degrees (both boards, before the board's clamp) of package angles ``u`` (rad).

    ``floor(degrees(SOFA angle)) + 179``: 93 at the rest pose, 63 and 177 at the limits.

    Parameters
    ----------
    u : array_like
        Package angles, rad from the rest pose.
    """
    return np.floor(np.degrees(np.asarray(u, float)) + REST_SERVO_DEG + _FLOOR_EPS_DEG)


def u_from_servo_deg(servo_deg) -> np.ndarray:
    """Package angle (rad) a servo holds at whole servo degrees ``servo_deg`` (SOFA's b - 179 deg).

    Parameters
    ----------
    servo_deg : array_like
        Whole servo degrees (both boards).
    """
    return np.radians(np.asarray(servo_deg, float) - REST_SERVO_DEG)


def quantize_u(u) -> np.ndarray:
    """The angle (rad) a servo holds when commanded ``u`` (rad): u on the boards' whole-degree grid.

    Parameters
    ----------
    u : array_like
        Commanded package angles, rad from the rest pose.
    """
    return u_from_servo_deg(servo_deg_from_u(u))
