"""Tests of the clearance of the silicone from the rigid parts (softtripod.fem.contact)."""

import numpy as np
import pytest

from softtripod.errors import ShapeError
from softtripod.fem import contact
from softtripod.fem.contact import (CLAMP_JAWS_BOX_MM, CONTACT_FREE_RANGE_RAD, CONTACT_MARGIN_MM,
                                    box_signed_distance, clearance, servo_frame, volume_ratios)
from softtripod.fem.geometry import TripodGeometry
from softtripod.fem.tripod import Tripod
from softtripod.model.angles import U_MAX_RAD, U_MIN_RAD

BOX = ((-1.0, 1.0), (-2.0, 2.0), (-3.0, 3.0))


def test_box_distance_inside_on_and_outside():
    points = np.array([[0.0, 0.0, 0.0],      # centre: depth = smallest half size
                       [0.5, 0.0, 0.0],      # inside, nearest face x = 1
                       [1.0, 0.3, -0.2],     # on a face
                       [4.0, 0.0, 0.0],      # in front of a face
                       [4.0, 6.0, 0.0],      # beside an edge
                       [2.0, 3.0, 5.0]])     # beyond a corner
    expected = [-1.0, -0.5, 0.0, 3.0, 5.0, np.sqrt(1.0 + 1.0 + 4.0)]
    np.testing.assert_allclose(box_signed_distance(points, BOX), expected, atol=1e-12)


def test_box_distance_rejects_bad_boxes_and_points():
    with pytest.raises(ShapeError, match="'box' parameter of box_signed_distance"):
        box_signed_distance(np.zeros((1, 3)), ((1.0, 0.0), (0.0, 1.0), (0.0, 1.0)))
    with pytest.raises(ShapeError, match="'points' parameter of box_signed_distance"):
        box_signed_distance(np.zeros((2, 2)), BOX)


@pytest.mark.parametrize("arm", [0, 1, 2])
def test_servo_frames(arm):
    g = TripodGeometry()
    origin, axes = servo_frame(g, arm)
    np.testing.assert_allclose(axes.T @ axes, np.eye(3), atol=1e-12)
    assert np.linalg.det(axes) == pytest.approx(1.0)
    # body: x along the servo axis, y up, z towards the centre; origin on the moved axis (25 mm)
    np.testing.assert_allclose(axes[:, 1], [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(axes[:, 2], -g.radial(arm), atol=1e-12)
    assert np.hypot(origin[0], origin[2]) == pytest.approx(25.0)
    # the arm at SOFA's angle 0 points up; at the rest angle (-85.7 deg) about horizontal, outwards
    _, up = servo_frame(g, arm, 0.0)
    np.testing.assert_allclose(up, axes, atol=1e-12)
    _, rest = servo_frame(g, arm, g.rest_angle_rad)
    assert rest[:, 1] @ g.radial(arm) > 0.99
    with pytest.raises(ValueError, match="'arm' parameter of servo_frame"):
        servo_frame(g, 3)


@pytest.fixture(scope="module")
def tripod(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("SOFTTRIPOD_CACHE", str(tmp_path_factory.getbasetemp() / "meshes"))
    try:
        yield Tripod(level="coarse")
    finally:
        mp.undo()


def test_clamped_silicone_lies_in_the_clamp_jaws(tripod):
    # the dimensions read from SOFA's arm mesh hold the clamped silicone at any arm angle
    for u in (0.0, U_MIN_RAD, U_MAX_RAD):
        x = tripod.fixed_positions(np.full(3, u))
        start = 0
        for k, nodes in enumerate(tripod.arm_nodes):
            origin, axes = servo_frame(tripod.geometry, k, tripod.geometry.rest_angle_rad + u)
            local = (x[start:start + nodes.size] - origin) @ axes
            start += nodes.size
            assert box_signed_distance(local, CLAMP_JAWS_BOX_MM).max() <= 1e-9


def test_clearance_at_rest_and_at_the_lower_limit(tripod):
    surface = contact.SiliconeSurface(tripod)
    x = tripod.assembled_pose()
    rest = clearance(tripod, x, np.zeros(3), surface)
    # at rest the legs stand well clear of everything; the free leg starts about one element
    # from the jaws' inner face
    assert rest.servo_body_mm > 5.0 and rest.servo_arm_mm > 5.0 and rest.base_mm > 20.0
    assert 0.0 < rest.clamp_jaws_mm < 8.0
    assert np.all(volume_ratios(tripod, x) > 0.5)
    # all three arms at SOFA's lower limit: the legs come down onto the servos' mounting plates
    u = np.full(3, U_MIN_RAD)
    low = clearance(tripod, tripod.static_pose(u), u, surface)
    assert low.servo_body_mm < CONTACT_MARGIN_MM


def test_the_contact_free_range_is_clear_at_its_corners(tripod):
    lo, hi = CONTACT_FREE_RANGE_RAD
    assert U_MIN_RAD < lo < 0.0 < hi <= U_MAX_RAD
    surface = contact.SiliconeSurface(tripod)
    for u in ([lo] * 3, [hi] * 3, [hi, lo, lo], [lo, hi, hi]):
        c = clearance(tripod, tripod.static_pose(u), u, surface)
        assert c.minimum_mm >= CONTACT_MARGIN_MM
        assert c.clamp_jaws_mm >= 0.0
