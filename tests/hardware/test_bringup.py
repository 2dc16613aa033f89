"""Bring-up pieces: USB identities, the wiring diagnosis, kit files and miswiring."""

import dataclasses

import numpy as np
import pytest

from softtripod.errors import ConfigError
from softtripod.hardware.doctor import KIT_GAIN_MM_PER_RAD, diagnose_gain
from softtripod.hardware.kit import (load_kit, parse_wiring, rewire_board, rotation_matrix,
                                     rotation_vector_deg)
from softtripod.hardware.usb_ids import KNOWN_BOARDS, find_servo_ports, list_serial_ports


@dataclasses.dataclass
class _Port:
    device: str
    vid: int | None
    pid: int | None
    description: str = ""
    serial_number: str | None = None


def _ports():
    return [_Port("/dev/ttyS0", None, None, "n/a"),
            _Port("COM7", 0x1A86, 0x7523, "USB-SERIAL CH340"),
            _Port("/dev/cu.usbmodem14101", 0x2341, 0x0043, "Arduino Uno"),
            _Port("/dev/ttyUSB3", 0x0BDA, 0x1234, "some webcam")]


def test_known_boards_are_found_and_ranked_board_before_converter():
    found = find_servo_ports(_ports)
    assert [p.device for p in found] == ["/dev/cu.usbmodem14101", "COM7"]
    assert found[0].board.name == "Arduino Uno" and found[0].usb_id == "2341:0043"
    assert "MegaPi" in found[1].board.name
    listed = list_serial_ports(_ports)
    assert len(listed) == 4 and listed[0].usb_id == "no USB id" and listed[3].board is None


def test_identity_table_is_unique_and_sourced():
    ids = [(b.vid, b.pid) for b in KNOWN_BOARDS]
    assert len(ids) == len(set(ids))
    assert all(b.source and b.protocol in ("kit", "megapi", "either") for b in KNOWN_BOARDS)


def test_no_known_board_gives_nothing():
    assert find_servo_ports(lambda: [_Port("/dev/ttyS0", None, None)]) == []


def _measured(wiring, gain=1.0, rng=None):
    """What the doctor measures when board channel i drives arm |w_i| (reversed if < 0)."""
    G = KIT_GAIN_MM_PER_RAD * gain
    M = np.column_stack([np.sign(w) * G[:, abs(w) - 1] for w in wiring])
    if rng is not None:
        M = M + rng.normal(0.0, 0.3, M.shape)
    return M


def test_correct_wiring_is_ok(rng):
    wiring, lines = diagnose_gain(_measured((1, 2, 3), 1.6, rng))
    assert wiring == [1, 2, 3]
    assert len(lines) == 1 and lines[0][0] and "right way" in lines[0][1]


def test_two_swapped_and_one_reversed_are_each_named(rng):
    wiring, lines = diagnose_gain(_measured((2, 1, -3), 1.0, rng))
    assert wiring == [2, 1, -3]
    texts = [t for ok, t in lines if not ok]
    assert len(texts) == 2
    assert any("servos 1 and 2 are swapped" in t for t in texts)
    assert any("servo 3 turns its arm the wrong way" in t and "sign = [1, 1, -1]" in t
               for t in texts)


def test_cycle_dead_servo_and_wrong_gain():
    wiring, lines = diagnose_gain(_measured((2, 3, 1)))
    assert wiring == [2, 3, 1] and any("cycle" in t for _, t in lines)
    M = _measured((1, 2, 3))
    M[:, 1] = 0.01
    wiring, lines = diagnose_gain(M)
    assert wiring is None and "servo 2 does not move P" in lines[0][1]
    wiring, lines = diagnose_gain(_measured((1, 2, 3), 10.0))
    assert wiring == [1, 2, 3] and sum("times what the model says" in t for _, t in lines) == 3


def test_rotation_vector_round_trip():
    for v in ([0.0, 0.0, 0.0], [1.5, -2.0, 1.0], [0.0, 90.0, 0.0], [30.0, 10.0, -60.0]):
        R = rotation_matrix(v)
        assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
        assert np.allclose(rotation_vector_deg(R), v, atol=1e-9)


def test_wiring_parse_and_rewire():
    assert parse_wiring("2,1,-3") == (2, 1, -3)
    for bad in ("1,2", "1,1,3", "a,b,c", "1,2,4"):
        with pytest.raises(ConfigError, match="wiring"):
            parse_wiring(bad)
    offset = np.array([93.257] * 3)
    out = rewire_board([100.0, 90.0, 95.0], (2, 1, -3), offset)
    assert np.allclose(out, [90.0, 100.0, 2 * 93.257 - 95.0])
    assert np.allclose(rewire_board([100.0, 90.0, 95.0], (1, 2, 3), offset), [100, 90, 95])


def test_kit_file_is_read_strictly(tmp_path):
    good = tmp_path / "kit.toml"
    good.write_text('[plant]\nkind = "reduced"\nyoung_kPa = 280.0\n[servo]\ntime_constant_s = 0.03\n'
                    '[capture]\nrotation_deg = [1.0, 0.0, 0.0]\ntranslation_mm = [0.5, 0, 0]\n'
                    '[wiring]\nchannels = [2, 1, -3]\n')
    kit = load_kit(good)
    assert kit.plant["young_kPa"] == 280.0 and kit.wiring == (2, 1, -3)
    assert kit.servo_config().time_constant_s == 0.03
    T = kit.capture_transform()
    p_model = np.array([1.0, 33.0, -2.0])
    p_log = np.linalg.solve(rotation_matrix(kit.rotation_deg), p_model - kit.translation_mm)
    assert np.allclose(T.to_robot(p_log / 1000.0), p_model)
    for text, match in (('[servo]\ntime_constant = 1\n', "time_constant"),
                        ('[capture]\nrotation_deg = [1, 2]\n', "rotation_deg"),
                        ('[capture]\nscale = 2\n', "capture.scale"),
                        ('[other]\na = 1\n', "unknown table"),
                        ('[wiring]\nchannels = [1, 1, 2]\n', "wiring")):
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(ConfigError, match=match):
            load_kit(bad)


def test_scenario_takes_plant_and_servo_tables_from_a_twin(tmp_path):
    from softtripod import scenarios
    from softtripod.experiments.scenario import load_scenario
    from softtripod.simulation.reduced_plant import ReducedPlantConfig

    (tmp_path / "twin.toml").write_text(
        '[plant]\nkind = "reduced"\nbasis = "default"\nyoung_kPa = 270.0\ndamping = 0.012\n'
        '[servo]\ntime_constant_s = 0.031\n[capture]\nrotation_deg = [0, 0, 0]\n'
        'translation_mm = [0, 0, 0]\ndelay_s = 0.005\n[fit]\nrms_mm = [0.1, 0.1, 0.1]\n')
    text = scenarios.path("examples/step_y.toml").read_text()
    head, _, rest = text.partition("[plant]")
    rest = rest[rest.index("[sensor]"):]
    scenario = tmp_path / "on_twin.toml"
    scenario.write_text(head + '[plant]\nfrom = "twin.toml"\ndamping = 0.02\n\n'
                        '[servo]\nfrom = "twin.toml"\n\n' + rest)
    sc = load_scenario(scenario)
    assert sc.plant == {"kind": "reduced", "basis": "default", "young_kPa": 270.0,
                        "damping": 0.02}                       # the key beside 'from' wins
    assert sc.servo.time_constant_s == 0.031
    assert load_kit(tmp_path / "twin.toml").delay_s == 0.005
    with pytest.raises(ConfigError, match="basis"):
        ReducedPlantConfig(basis="mine")
    with pytest.raises(ConfigError, match="exclude each other"):
        ReducedPlantConfig(basis="default", model="x.npz")
    scenario.write_text(head + '[plant]\nfrom = "missing.toml"\n\n' + rest)
    with pytest.raises(ConfigError, match="plant.from"):
        load_scenario(scenario)
