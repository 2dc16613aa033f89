import numpy as np
import pytest

from softtripod.errors import NotResetError
from softtripod.identification import EXCITATIONS, ExcitationPlayer, ExcitationSignal, named_excitation


def test_paper_signal_in_degrees_matches_section_vii_b1():
    signal = EXCITATIONS["paper"]
    t = np.array([0.0, 2.0, 10.0])
    expected = 20 * np.column_stack([1.5 + np.sin(0.15 * t), 1 + np.sin(0.1 * t), 1.3 + np.sin(0.85 * t)])
    np.testing.assert_allclose(signal.degrees(t), expected)
    np.testing.assert_allclose(signal.evaluate(t), np.deg2rad(expected))
    assert signal.evaluate(1.0).shape == (3,)
    assert signal.duration_s == 10.0
    assert signal.range_deg == (0.0, 50.0)


def test_fast_variant_scales_frequencies_only():
    fast = named_excitation("paper-fast", duration_s=4.0)
    assert fast.omegas_rad_s == (1.5, 1.0, 8.5)
    assert fast.offsets == EXCITATIONS["paper"].offsets
    assert fast.duration_s == 4.0


def test_bad_signals_are_rejected():
    with pytest.raises(ValueError, match="'name' parameter of named_excitation"):
        named_excitation("chirp")
    with pytest.raises(ValueError, match="'duration_s' parameter of ExcitationSignal must be > 0"):
        ExcitationSignal(duration_s=0.0)
    with pytest.raises(ValueError, match="'offsets' parameter of ExcitationSignal"):
        ExcitationSignal(offsets=(1.0, 2.0))


def test_player_is_open_loop_and_needs_reset():
    player = ExcitationPlayer(EXCITATIONS["paper"])
    with pytest.raises(NotResetError):
        player.step(np.zeros(3), 0.0, np.zeros((3, 3)), np.zeros(3))
    player.reset(np.zeros(3), t0=1.0)
    u = player.step(np.full(3, 99.0), 3.0, np.zeros((3, 3)), np.zeros(3))
    np.testing.assert_allclose(u, EXCITATIONS["paper"].evaluate(2.0))


def test_multisine_kit_signal_sums_its_components_around_the_centre():
    signal = EXCITATIONS["kit"]
    t = np.array([0.0, 0.37, 4.2])
    omegas = np.asarray(signal.omegas_rad_s)
    expected = 5.0 + 4.0 * np.sin(t[:, None, None] * omegas).sum(axis=-1)
    np.testing.assert_allclose(signal.degrees(t), expected)
    lo, hi = signal.range_deg
    assert (lo, hi) == (-7.0, 17.0)
    dense = signal.degrees(np.linspace(0.0, 10.0, 5001))
    assert lo <= dense.min() and dense.max() <= hi


def test_phases_must_match_the_frequencies():
    with pytest.raises(ValueError, match="'phases_rad' parameter of ExcitationSignal"):
        ExcitationSignal(omegas_rad_s=((1.0, 2.0), (1.0, 2.0), (1.0, 2.0)), phases_rad=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="'omegas_rad_s' parameter of ExcitationSignal"):
        ExcitationSignal(omegas_rad_s=(1.0, 2.0))
