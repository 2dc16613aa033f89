"""The calibration excitation of ``robot --excite``: parts, bounds, slopes and its player."""

import dataclasses
import math

import numpy as np
import pytest

from softtripod.errors import ParameterError
from softtripod.identification.kit_excitation import TWIN_EXCITATION, SignalPlayer, TwinExcitation


def test_hold_steps_and_sines_in_order():
    sig = TWIN_EXCITATION
    assert sig.duration_s == pytest.approx(2 * 1.0 + 8 * 0.6 + 8.0)
    assert np.allclose(sig.degrees(0.5), 0.0)                       # hold at rest
    assert np.allclose(sig.degrees(1.3), [10.0, 0.0, 0.0])          # servo 1 steps alone
    assert np.allclose(sig.degrees(1.9), 0.0)
    assert np.allclose(sig.degrees(2.5), [0.0, 10.0, 0.0])
    assert np.allclose(sig.degrees(3.7), [0.0, 0.0, 10.0])
    assert np.allclose(sig.degrees(4.9), [10.0, 10.0, 10.0])        # all three
    assert np.allclose(sig.degrees(sig.duration_s - 0.5), 0.0)      # back at rest
    t = np.linspace(0.0, sig.duration_s, 20001)
    u = sig.degrees(t)
    low, high = sig.range_deg
    assert u.min() >= low - 1e-9 and u.max() <= high + 1e-9
    sines = (t > 1.0 + sig.steps_s + 0.6) & (t < 1.0 + sig.steps_s + sig.sines_s - 0.6)
    slope = np.abs(np.diff(np.radians(u), axis=0) / np.diff(t)[:, None])[sines[1:]]
    assert slope.max() <= sig.max_slope_rad_s + 1e-6 and sig.max_slope_rad_s < 9.5 / 2
    # the multi-sines reach every servo with its own frequencies: distinct spectra
    spectra = np.abs(np.fft.rfft(u[sines] - u[sines].mean(axis=0), axis=0))
    assert len({int(np.argmax(spectra[:, i])) for i in range(3)}) == 3


def test_limits_and_validation():
    TWIN_EXCITATION.check_within((-30.14, 84.28))
    with pytest.raises(ParameterError, match="outside the servo limits"):
        dataclasses.replace(TWIN_EXCITATION, centre_deg=80.0).check_within((-30.14, 84.28))
    with pytest.raises(ParameterError, match="frequencies_hz"):
        TwinExcitation(frequencies_hz=((1.0, 2.0), (1.0,), (0.0, 1.0)))
    with pytest.raises(ParameterError, match="hold_s"):
        TwinExcitation(hold_s=-1.0)


def test_player_follows_loop_time_through_resets():
    player = SignalPlayer()
    player.reset(np.zeros(3), 0.0)
    u1 = player.step(np.zeros(3), 1.3, None, np.zeros(3))
    player.reset(np.zeros(3), 1.2)          # the loop resets after a capture loss
    u2 = player.step(np.zeros(3), 1.3, None, np.zeros(3))
    assert np.allclose(u1, u2) and np.isclose(u1[0], math.radians(10.0))
    assert np.allclose(player.step(np.zeros(3), 1e3, None, np.zeros(3)), 0.0)
