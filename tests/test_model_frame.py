"""The shared robot frame, perturbation descriptions and exception hierarchy."""

import math

import numpy as np
import pytest

import softtripod as st
from softtripod.model import frame


def test_motor_one_on_x_axis_and_motors_120_degrees_apart():
    pos = frame.motor_positions()
    assert np.allclose(pos[0], [25.0, -1.35, 0.0])     # the assembled kit
    horizontal = pos[:, [0, 2]]
    for i in range(3):
        a, b = horizontal[i], horizontal[(i + 1) % 3]
        angle = math.acos(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
        assert angle == pytest.approx(2 * math.pi / 3)
    # azimuth measured from +x towards +z
    assert pos[1, 2] > 0 and pos[2, 2] < 0


def test_zone_direction_points_at_its_motor():
    for zone in (1, 2, 3):
        d = frame.zone_direction(zone)
        m = frame.motor_positions()[zone - 1]
        assert np.linalg.norm(d) == pytest.approx(1.0)
        assert d @ np.array([m[0], 0, m[2]]) == pytest.approx(25.0)
    with pytest.raises(ValueError, match="zone"):
        frame.zone_direction(4)


def test_push_profile_is_a_trapezoid():
    push = st.Push(start_s=1.0, duration_s=0.5, force_mN=(0.0, -50.0, 0.0), ramp_s=0.1)
    assert push.scale(0.99) == 0.0
    assert push.scale(1.05) == pytest.approx(0.5)
    assert push.scale(1.2) == 1.0
    assert push.scale(1.45) == pytest.approx(0.5)
    assert push.scale(1.5) == 0.0
    assert np.allclose(push.force(1.2), [0, -50, 0])
    assert push.end_s == 1.5


@pytest.mark.parametrize("kwargs, match", [
    ({"leg": 4}, "leg"), ({"duration_s": 0.0}, "duration_s"), ({"position": 1.5}, "position"),
    ({"force_mN": (0.0, float("nan"), 0.0)}, "force_mN"),
])
def test_push_rejects_bad_values(kwargs, match):
    base = {"start_s": 0.0, "duration_s": 1.0, "force_mN": (0.0, 1.0, 0.0)}
    with pytest.raises(ValueError, match=match):
        st.Push(**{**base, **kwargs})


def test_added_mass():
    m = st.AddedMass(mass_kg=0.005, leg=2, start_s=1.0)
    assert not m.active(0.5) and m.active(1.0)
    with pytest.raises(ValueError, match="mass_kg"):
        st.AddedMass(mass_kg=0.0)


def test_errors_derive_from_builtins():
    assert issubclass(st.ConfigError, ValueError)
    assert issubclass(st.HardwareTimeout, TimeoutError)
    assert issubclass(st.NotResetError, RuntimeError)
    for name in st.errors.__all__:
        assert issubclass(getattr(st.errors, name), st.SofttripodError)
