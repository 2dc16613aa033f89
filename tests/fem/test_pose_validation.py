"""The working pose against SOFA's deformed tripod (softtripod.fem.validation).

SOFA's measures are stored in ``SOFA_DEFORMED``; the test that re-derives them from SOFA's files
runs when a copy of SofaDefrost/SoftRobots is found (``$SOFTROBOTS_REPO``, a clone or bare git
directory) and is skipped otherwise: CI has no network.
"""

import dataclasses
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from softtripod.fem.geometry import TripodGeometry
from softtripod.fem.tripod import Tripod
from softtripod.fem.validation import (SOFA_DEFORMED, SOFA_SERVO_OF_MOTOR, SOFA_TO_ROBOT,
                                       clamp_motions_of, comparison_rows, fit_clamp_motions,
                                       pose_with_clamp_motions, sofa_deformed_from_files,
                                       summarize_pose)
from softtripod.model.angles import SOFA_REST_RAD
from softtripod.model.frame import CONSTRUCTION_SERVO_RADIUS_MM, motor_positions

SOFA_DIR = "examples/tutorials/Tripod/details/data/mesh"


def _sofa_files(tmp_path):
    repo = os.environ.get("SOFTROBOTS_REPO", "")
    if not repo or not Path(repo).exists():
        pytest.skip("SOFA's tripod files are not available here (set SOFTROBOTS_REPO to a copy "
                    "of SofaDefrost/SoftRobots)")
    out = []
    for name in ("tripodDeformed.vtu", "tripod_mid.gidmsh"):
        proc = subprocess.run(["git", "-C", repo, "show", f"HEAD:{SOFA_DIR}/{name}"],
                              capture_output=True)
        if proc.returncode != 0:
            pytest.skip(f"{name} is not in {repo}: {proc.stderr.decode(errors='replace').strip()}")
        (tmp_path / name).write_bytes(proc.stdout)
        out.append(tmp_path / name)
    return out


def test_frame_map_puts_sofa_servos_on_the_motors():
    # SOFA's servo i: (60 sin(120 i + 180), -1.35, 60 cos(120 i + 180)), azimuths 270, 150, 30 deg
    sofa = np.array([[60 * math.sin(math.radians(120 * i + 180)), -1.35,
                      60 * math.cos(math.radians(120 * i + 180))] for i in range(3)])
    mapped = sofa @ SOFA_TO_ROBOT.T
    np.testing.assert_allclose(mapped[list(SOFA_SERVO_OF_MOTOR)],
                               motor_positions(CONSTRUCTION_SERVO_RADIUS_MM), atol=1e-12)
    assert np.linalg.det(SOFA_TO_ROBOT) == pytest.approx(1.0)  # a rotation, not a mirror
    # SOFA's servo x axis (its rotation axis: Euler y-rotation of 120 i deg) is our tangential axis
    g = TripodGeometry()
    for motor, i in enumerate(SOFA_SERVO_OF_MOTOR):
        a = math.radians(120 * i)
        x_axis = np.array([math.cos(a), 0.0, -math.sin(a)])
        np.testing.assert_allclose(SOFA_TO_ROBOT @ x_axis, g.tangential(motor), atol=1e-12)


def test_stored_sofa_measures_come_from_the_file(tmp_path):
    vtu, gid = _sofa_files(tmp_path)
    reference, deformed, tets = sofa_deformed_from_files(vtu, gid)
    assert reference.shape == deformed.shape == (781, 3) and tets.shape == (2684, 4)
    measured = summarize_pose(reference, deformed)
    for f in dataclasses.fields(measured):
        np.testing.assert_allclose(getattr(measured, f.name), getattr(SOFA_DEFORMED, f.name),
                                   atol=1e-4, rtol=0, err_msg=f.name)
    # SOFA's clamps are rigid and turn about the servo axes, all three alike (not the rest pose's
    # angle, see docs/fem.md)
    for m in fit_clamp_motions(reference, deformed):
        assert m.residual_mm < 1e-3 and m.axis_error_rad < 1e-5
        assert m.angle_rad == pytest.approx(-1.5225, abs=1e-4)
    # the construction pose of SOFA's mesh is ours: plate top at 30 mm, 5 mm thick
    assert reference[:, 1].min() == pytest.approx(25.0) and reference[:, 1].max() == pytest.approx(30.0)


@pytest.fixture(scope="module")
def coarse():
    return Tripod(level="coarse")


def test_rest_pose_measures(coarse):
    x = coarse.assembled_pose()
    s = summarize_pose(coarse.rest_positions, x, coarse.geometry)
    g = coarse.geometry
    # the clamps are exactly where the assembly puts them: servo axes at 25 mm, arm at SOFA's rest
    assert s.clamp_angle_rad == pytest.approx(SOFA_REST_RAD, abs=1e-9)
    up = np.cos(SOFA_REST_RAD), -np.sin(SOFA_REST_RAD)  # the arm's direction: (up, outwards)
    radius = g.servo_radius_mm - g.servo_inset_mm + g.arm_length_mm * up[1]
    height = g.servo_height_mm + g.arm_length_mm * up[0]
    assert s.clamp_centre_mm == pytest.approx((radius, height), abs=1e-9)
    # the legs fold down: the tips hang below the top face, the fold is outside the clamps' centre
    assert s.tip_min_y_mm < s.top_face_mean_y_mm - 15.0
    assert s.fold_radius_mm > s.clamp_centre_mm[0]
    # SOFA's file is not this pose: its clamps sit 5.6 mm lower and 1.2 mm further in
    assert s.clamp_centre_mm[1] - SOFA_DEFORMED.clamp_centre_mm[1] == pytest.approx(5.65, abs=0.02)
    assert s.clamp_centre_mm[0] - SOFA_DEFORMED.clamp_centre_mm[0] == pytest.approx(1.22, abs=0.02)
    assert len(comparison_rows(s)) == 10


@pytest.mark.slow
def test_sofa_clamp_placement_gives_sofa_shape():
    """With SOFA's clamp placement the medium mesh's free silicone is where SOFA's is (< 1 mm)."""
    tripod = Tripod(level="medium")
    x = pose_with_clamp_motions(tripod, clamp_motions_of(SOFA_DEFORMED))
    s = summarize_pose(tripod.rest_positions, x, tripod.geometry)
    assert s.clamp_centre_mm == pytest.approx(SOFA_DEFORMED.clamp_centre_mm, abs=1e-6)
    assert s.tip_min_y_mm == pytest.approx(SOFA_DEFORMED.tip_min_y_mm, abs=0.05)
    assert s.top_max_y_mm == pytest.approx(SOFA_DEFORMED.top_max_y_mm, abs=1.0)
    assert s.top_face_mean_y_mm == pytest.approx(SOFA_DEFORMED.top_face_mean_y_mm, abs=0.5)
    assert s.fold_radius_mm == pytest.approx(SOFA_DEFORMED.fold_radius_mm, abs=0.2)
