"""Byte-exact frames of the kit and MegaPi protocols, clamping, and decoders that survive garbage."""

import numpy as np
import pytest

from softtripod.errors import NonFiniteError, ProtocolError, ShapeError
from softtripod.hardware.protocols import (
    MEGAPI_ACK, REST_BOARD_DEG, KitProtocol, MegaPiProtocol, floor_deg)


def test_whole_degrees_are_the_floor_as_in_sofas_mapping():
    # SOFA's SerialPortController: int(floor(degrees(angle))) + 179
    assert floor_deg([0.5, 1.5, 2.99, -0.5, 93.999]).tolist() == [0, 1, 2, -1, 93]
    assert floor_deg([92.9999999999, 93.0]).tolist() == [93, 93]    # degree-radian round trip
    assert REST_BOARD_DEG == 93.0


class TestKit:
    def test_frame_is_start_byte_then_three_angles(self):
        assert KitProtocol().encode([90, 120, 150]) == bytes([255, 90, 120, 150])

    def test_angles_are_floored_and_clamped_to_the_sketch_range(self):
        assert KitProtocol().encode([59.4, 90.5, 200.0]) == bytes([0xFF, 60, 90, 180])
        assert KitProtocol().encode([-10, 180.49, 61.9]) == bytes([0xFF, 60, 180, 61])

    def test_custom_clamp(self):
        assert KitProtocol(min_deg=0, max_deg=170).encode([0, 175, 3]) == bytes([255, 0, 170, 3])

    @pytest.mark.parametrize("bad, error", [([1, 2], ShapeError), ([1, np.nan, 3], NonFiniteError)])
    def test_bad_angles_raise(self, bad, error):
        with pytest.raises(error, match="angles_deg"):
            KitProtocol().encode(bad)

    def test_bad_clamp_range(self):
        with pytest.raises(ValueError, match="min_deg"):
            KitProtocol(min_deg=100, max_deg=90)
        with pytest.raises(ValueError, match="max_deg <= 254"):
            KitProtocol(max_deg=255)

    def test_decoder_round_trip_split_anywhere(self, rng):
        proto = KitProtocol()
        angles = rng.integers(60, 181, size=(50, 3))
        stream = b"".join(proto.encode(a) for a in angles)
        dec = proto.decoder()
        out = []
        cuts = np.sort(rng.integers(0, len(stream), size=30))
        for a, b in zip([0, *cuts], [*cuts, len(stream)]):
            out.extend(dec.feed(stream[a:b]))
        assert np.array_equal(np.array(out), angles)
        assert dec.bytes_discarded == 0

    def test_decoder_resyncs_after_garbage_and_cut_frames(self):
        dec = KitProtocol().decoder()
        data = b"\x01\x02" + bytes([255, 90]) + bytes([255, 100, 110, 120]) + bytes([255, 10, 200, 90])
        out = dec.feed(data)
        assert [o.tolist() for o in out] == [[100, 110, 120], [60, 180, 90]]
        assert dec.bytes_discarded == 4


class TestMegaPi:
    def test_servo_run_frame_layout(self):
        frame = MegaPiProtocol.encode_servo(port=6, slot=2, angle_deg=90, idx=7)
        assert frame == bytes([0xFF, 0x55, 0x06, 0x07, 0x02, 0x0B, 0x06, 0x02, 0x5A])

    def test_three_frames_with_configured_slots_floored_and_clamped(self):
        proto = MegaPiProtocol(slots=((1, 1), (1, 2), (2, 1)))
        assert proto.encode([-3.0, 90.5, 181.0]).hex() == (
            "ff550601020b010100" "ff550602020b01025a" "ff550603020b0201b4")

    def test_default_slots(self):
        assert MegaPiProtocol().encode([10, 20, 30]) == (
            bytes.fromhex("ff550601020b06010a") + bytes.fromhex("ff550602020b060214")
            + bytes.fromhex("ff550603020b07011e"))

    @pytest.mark.parametrize("field, kwargs", [
        ("port", dict(port=0, slot=1, angle_deg=9)), ("slot", dict(port=1, slot=3, angle_deg=9)),
        ("angle_deg", dict(port=1, slot=1, angle_deg=181)),
        ("idx", dict(port=1, slot=1, angle_deg=9, idx=256)),
        ("angle_deg", dict(port=1, slot=1, angle_deg=9.5))])
    def test_encode_servo_rejects_out_of_range_fields(self, field, kwargs):
        with pytest.raises(ProtocolError, match=f"'{field}'"):
            MegaPiProtocol.encode_servo(**kwargs)

    @pytest.mark.parametrize("slots", [((1, 1), (1, 1), (2, 1)), ((1, 1), (1, 2)),
                                       ((17, 1), (1, 2), (2, 1)), ((1, 0), (1, 2), (2, 1))])
    def test_bad_slots(self, slots):
        with pytest.raises(ValueError, match="'slots' parameter of MegaPiProtocol"):
            MegaPiProtocol(slots=slots)

    def test_decoder_round_trip_and_partial_updates(self):
        proto = MegaPiProtocol()
        dec = proto.decoder(initial_deg=(90, 90, 90))
        out = dec.feed(proto.encode([10, 20, 30])[:20])
        assert [o.tolist() for o in out] == [[10, 90, 90], [10, 20, 90]]
        out = dec.feed(proto.encode([10, 20, 30])[20:])
        assert [o.tolist() for o in out] == [[10, 20, 30]]
        assert dec.last_idx == 3

    def test_decoder_ignores_other_devices_unknown_slots_and_garbage(self):
        proto = MegaPiProtocol()
        dec = proto.decoder()
        other_device = bytes.fromhex("ff550601020a06015a")        # device 0x0a, not a servo
        unknown_slot = bytes.fromhex("ff550601020b09015a")        # port 9 is not configured
        get_request = bytes.fromhex("ff5504010101")              # a "get" with 4-byte payload
        bad_length = bytes.fromhex("ff55ff")
        good = MegaPiProtocol.encode_servo(7, 1, 45)
        out = dec.feed(b"\x00\x55" + other_device + unknown_slot + get_request + bad_length + good)
        assert [o.tolist() for o in out] == [[93, 93, 45]]    # the others still at rest (93)
        assert dec.frames_ignored == 3
        assert dec.bytes_discarded >= 3

    def test_ack_constant(self):
        assert MEGAPI_ACK == b"\xff\x55\r\n"

    def test_decoder_survives_random_bytes(self, rng):
        proto = MegaPiProtocol()
        dec = proto.decoder()
        for _ in range(200):
            dec.feed(rng.integers(0, 256, size=int(rng.integers(1, 64))).astype(np.uint8).tobytes())
        dec.feed(b"\x00" * 60)  # flush any half frame that random bytes left open
        out = dec.feed(proto.encode([11, 22, 33]))
        assert out[-1].tolist() == [11, 22, 33]
        assert np.all((dec.angles_deg >= 0) & (dec.angles_deg <= 180))
