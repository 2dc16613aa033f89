"""Tests of the parametric tripod geometry (softtripod.fem.geometry)."""

import math

import numpy as np
import pytest

from softtripod.fem.geometry import TripodGeometry, rotation_about_axis
from softtripod.model.frame import CONSTRUCTION_SERVO_RADIUS_MM, motor_positions


def test_defaults_are_the_kit_dimensions():
    g = TripodGeometry()
    assert g.thickness_mm == 5.0 and g.top_y_mm == 30.0 and g.hole_radius_mm == 5.0
    assert g.bottom_y_mm == 25.0
    np.testing.assert_allclose([g.servo_axis_point(k) for k in range(3)],
                               motor_positions(CONSTRUCTION_SERVO_RADIUS_MM),
                               atol=1e-12)
    # assembled: 35 mm further in, where the frame puts the kit's servos
    np.testing.assert_allclose([g.working_axis_point(k) for k in range(3)], motor_positions(),
                               atol=1e-12)
    # The clamp box starts 15 mm inside the servo radius, inside the 55 mm arm.
    assert g.clamp_inner_radius_mm == pytest.approx(45.0)


def test_markers_centroid_is_top_point_above_the_top_face():
    g = TripodGeometry()
    m = g.marker_reference()
    np.testing.assert_allclose(m.mean(axis=0), g.top_point, atol=1e-12)
    np.testing.assert_allclose(np.hypot(m[:, 0], m[:, 2]), 10.0)
    assert np.all(m[:, 1] == pytest.approx(35.0))


@pytest.mark.parametrize("arm", [0, 1, 2])
def test_rest_pose_moves_the_servo_in_and_turns_the_arm_outwards(arm):
    # SOFA's setupanimation: servo body 35 mm towards the centre, arm at angleIn = -1.4965 rad
    g = TripodGeometry()
    R, c, moved = g.arm_transform(arm, 0.0)
    assert np.hypot(*moved[[0, 2]]) == pytest.approx(25.0)
    tip = moved + R @ (g.clamp_centre(arm) - c)
    # the arm about horizontal (4.3 deg above), pointing outwards: tip at 25 + 24.93 mm radius
    assert tip @ g.radial(arm) == pytest.approx(25.0 + 25.0 * np.sin(1.4965))
    assert tip[1] == pytest.approx(-1.35 + 25.0 * np.cos(1.4965))
    # the leg's clamped end, horizontal and pointing inwards when built, now points up
    inner = g.leg_point(arm, 0.0) - np.array([0.0, 0.5 * g.thickness_mm, 0.0])
    direction = R @ (-g.radial(arm))
    assert direction[1] > 0.99
    assert (moved + R @ (inner - c))[1] > tip[1]
    # construction pose (assembly 0): nothing moves
    R0, c0, moved0 = g.arm_transform(arm, 0.0, assembly=0.0)
    np.testing.assert_allclose(R0, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(moved0, c0)
    # positive u lifts the arm tip towards the vertical (SOFA's sign, model.angles)
    Ru, _, _ = g.arm_transform(arm, 0.3)
    assert (moved + Ru @ (g.clamp_centre(arm) - c))[1] > tip[1] + 5.0
    # the rotation axis is tangential and horizontal
    assert abs(g.tangential(arm) @ g.radial(arm)) < 1e-12 and g.tangential(arm)[1] == 0.0


def test_rotation_is_orthonormal_and_matches_the_angle(rng):
    axis = rng.normal(size=3)
    R = rotation_about_axis(axis, 0.7)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert math.acos((np.trace(R) - 1.0) / 2.0) == pytest.approx(0.7)
    np.testing.assert_allclose(R @ axis, axis, atol=1e-12)


def test_clamp_mask_and_leg_points():
    g = TripodGeometry()
    pts = np.array([g.clamp_centre(1), g.clamp_centre(1) + 20.0 * g.radial(1), [0.0, 27.0, 0.0]])
    assert g.in_clamp(pts, 1).tolist() == [True, False, False]
    assert not g.in_clamp(pts, 0)[0]
    np.testing.assert_allclose(np.hypot(*g.leg_point(2, 1.0)[[0, 2]]), g.top_piece_radius_mm)
    np.testing.assert_allclose(g.leg_point(0, 0.5), [27.5, 30.0, 0.0])


@pytest.mark.parametrize("field, value, match", [
    ("thickness_mm", -1.0, "'thickness_mm' parameter of TripodGeometry must be > 0"),
    ("top_piece_radius_mm", 3.0, "'top_piece_radius_mm' parameter of TripodGeometry"),
    ("clamp_size_mm", (45.0, 15.0), "'clamp_size_mm' parameter of TripodGeometry must have 3"),
    ("arm_tip_radius_mm", 40.0, "clamp box of TripodGeometry must cut the arm tip"),
    ("arm_length_mm", float("nan"), "must be finite"),
    ("servo_inset_mm", 60.0, "'servo_inset_mm' parameter of TripodGeometry must be <"),
    ("rest_angle_rad", 4.0, "'rest_angle_rad' parameter of TripodGeometry must be finite"),
])
def test_bad_dimensions_are_rejected(field, value, match):
    with pytest.raises(ValueError, match=match):
        TripodGeometry(**{field: value})
