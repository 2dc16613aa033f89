"""NatNet server emulator on loopback: commands, rate, pause, units and frame, robustness."""

import socket
import time

import numpy as np
import pytest

from softtripod.errors import ConfigError
from softtripod.hardware.natnet.emulator import NatNetServerEmulator, quaternion_from_matrix
from softtripod.hardware.natnet.modeldef import decode_model_definitions
from softtripod.hardware.natnet.protocol import (
    NAT_CONNECT, NAT_FRAMEOFDATA, NAT_KEEPALIVE, NAT_MODELDEF, NAT_REQUEST,
    NAT_REQUEST_FRAMEOFDATA, NAT_REQUEST_MODELDEF, NAT_RESPONSE, NAT_SERVERINFO,
    NAT_UNRECOGNIZED_REQUEST, decode_frame, decode_packet, decode_server_info, encode_connect,
    encode_packet)
from softtripod.hardware.natnet.transform import CaptureTransform

pytestmark = pytest.mark.network

TRIANGLE_MM = np.array([[20.0, 0, 0], [-10.0, 0, 17.32], [-10.0, 0, -17.32]])


def _markers(t):
    return TRIANGLE_MM + [5.0 * np.sin(2 * np.pi * t), 80.0, 0.0]


@pytest.fixture
def emulator():
    emu = NatNetServerEmulator(_markers, command_port=0, data_port=0).start()
    yield emu
    emu.stop()


@pytest.fixture
def probe():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(5.0)   # a bound on a reply under load, not a latency requirement
    yield sock
    sock.close()


def _ask(sock, emu, message_id, payload=b"", expect=None, tries=50):
    sock.sendto(encode_packet(message_id, payload), ("127.0.0.1", emu.command_port))
    for _ in range(tries):
        got_id, body = decode_packet(sock.recvfrom(70000)[0])
        if expect is None or got_id == expect:
            return got_id, bytes(body)
    raise AssertionError(f"no message {expect}")


def test_ports_are_ephemeral_and_released(emulator):
    assert emulator.command_port != 0 and emulator.data_port != 0
    assert emulator.running
    port = emulator.command_port
    emulator.stop()
    emulator.stop()  # idempotent
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))  # free again


def test_connect_answers_server_info_then_streams(emulator, probe):
    _, body = _ask(probe, emulator, NAT_CONNECT, encode_connect(), expect=NAT_SERVERINFO)
    info = decode_server_info(body)
    assert info.natnet_version == (4, 1, 0, 0) and info.data_port == emulator.data_port
    assert info.high_res_clock_frequency == 10_000_000 and not info.multicast
    got_id, frame_body = decode_packet(probe.recvfrom(70000)[0])
    assert got_id == NAT_FRAMEOFDATA
    frame = decode_frame(frame_body, (4, 1))
    assert frame.marker_set("tripod") is not None and frame.marker_set("all") is not None
    assert emulator.clients and emulator.clients[0][1] == probe.getsockname()[1]


def test_frames_are_motive_metres_y_up_and_consistent(emulator, probe):
    _ask(probe, emulator, NAT_CONNECT, b"Ping\0", expect=NAT_SERVERINFO)
    _, body = _ask(probe, emulator, NAT_KEEPALIVE, expect=NAT_FRAMEOFDATA)
    frame = decode_frame(body, (4, 1))
    markers = frame.marker_set("tripod").positions
    expected = _markers(frame.timestamp_s) / 1000.0
    np.testing.assert_allclose(markers, expected, atol=1e-6)  # float32 metres
    body_ = frame.rigid_body(1)
    np.testing.assert_allclose(body_.position, markers.mean(axis=0), atol=1e-7)
    np.testing.assert_allclose(body_.orientation, [0, 0, 0, 1], atol=1e-6)  # pure translation
    assert body_.tracking_valid
    labeled = frame.labeled_markers
    assert [(m.model_id, m.marker_id) for m in labeled] == [(1, 1), (1, 2), (1, 3)]
    assert frame.stamp_transmit >= frame.stamp_camera_mid_exposure > 0


def test_configured_capture_frame_is_applied(probe):
    rot = ((0, 0, 1), (0, 1, 0), (-1, 0, 0))
    tf = CaptureTransform(rotation=rot, translation=(100.0, 0.0, -50.0), scale=1000.0)
    with NatNetServerEmulator(_markers, command_port=0, data_port=0, transform=tf,
                              version=(3, 1)) as emu:
        _ask(probe, emu, NAT_CONNECT, encode_connect(), expect=NAT_SERVERINFO)
        _, body = _ask(probe, emu, NAT_KEEPALIVE, expect=NAT_FRAMEOFDATA)
    frame = decode_frame(body, (3, 1))
    capture = frame.marker_set("tripod").positions
    np.testing.assert_allclose(tf.to_robot(capture), _markers(frame.timestamp_s), atol=1e-3)


def test_model_definitions_bitstream_and_unknown_requests(emulator, probe):
    _, body = _ask(probe, emulator, NAT_REQUEST_MODELDEF, expect=NAT_MODELDEF)
    ms, all_set, rb = decode_model_definitions(body, (4, 1))
    assert ms.name == "tripod" and len(ms.marker_names) == 3 and all_set.name == "all"
    assert rb.id == 1 and rb.marker_offsets.shape == (3, 3)
    _, body = _ask(probe, emulator, NAT_REQUEST, b"Bitstream\0", expect=NAT_RESPONSE)
    assert body == b"Bitstream,4.1\0"
    got_id, _ = _ask(probe, emulator, 77, b"junk")
    assert got_id == NAT_UNRECOGNIZED_REQUEST
    rejected = emulator.requests_rejected
    probe.sendto(b"\x01", ("127.0.0.1", emulator.command_port))  # malformed: ignored, counted
    got_id, body = _ask(probe, emulator, NAT_REQUEST_FRAMEOFDATA)
    assert got_id == NAT_FRAMEOFDATA
    assert emulator.requests_rejected == rejected + 1


def test_rate_pause_and_resume(emulator):
    t0, n0 = time.monotonic(), emulator.frames_sent
    time.sleep(0.5)
    sent, elapsed = emulator.frames_sent - n0, time.monotonic() - t0
    # Absolute schedule: never more than the rate allows (late ticks are skipped, not bunched);
    # fewer only when the shared machine starves the thread.
    assert sent <= elapsed * 120 + 2
    assert sent >= 0.7 * elapsed * 120
    emulator.pause()
    time.sleep(0.05)
    paused_at = emulator.frames_sent
    time.sleep(0.2)
    assert emulator.paused and emulator.frames_sent == paused_at
    emulator.resume()
    time.sleep(0.2)
    assert emulator.frames_sent > paused_at + 10


def test_broken_source_counted_not_fatal(probe):
    calls = {"n": 0}

    def flaky(t):
        calls["n"] += 1
        if calls["n"] % 2:
            raise RuntimeError("plant exploded")
        return np.full((3, 3), np.nan) if calls["n"] % 4 == 0 else _markers(t)

    with NatNetServerEmulator(flaky, command_port=0, data_port=0, rate_hz=200.0) as emu:
        time.sleep(0.3)
        assert emu.source_errors > 10 and emu.frames_sent > 5
        assert isinstance(emu.last_source_error, Exception)
        assert emu.running


def test_silent_unicast_clients_expire(probe):
    with NatNetServerEmulator(_markers, command_port=0, data_port=0,
                              client_timeout_s=0.3) as emu:
        _ask(probe, emu, NAT_CONNECT, encode_connect(), expect=NAT_SERVERINFO)
        probe.recvfrom(70000)  # a frame: subscribed (right after the server info went out)
        assert emu.clients
        time.sleep(0.8)
        assert not emu.clients


@pytest.mark.parametrize("kwargs, match", [
    (dict(rate_hz=0.0), "'rate_hz' parameter of NatNetServerEmulator must be > 0"),
    (dict(version=(2, 9)), "'version' parameter of NatNetServerEmulator must be one of"),
    (dict(latency_s=0.02), "'latency_s' parameter .* below one frame period"),
    (dict(command_port=70000), "'command_port' parameter .* \\[0, 65535\\]"),
    (dict(address="localhost:1"), "'address' parameter .* dotted IPv4"),
    (dict(transform="identity"), "'transform' parameter .* CaptureTransform"),
    (dict(marker_set=""), "'marker_set' parameter"),
    (dict(drop_probability=1.0), "'drop_probability' parameter .* \\[0, 1\\)"),
    (dict(drop_probability=-0.1), "'drop_probability' parameter .* \\[0.0, 1.0\\]"),
    (dict(seed=1.5), "'seed' parameter"),
])
def test_invalid_parameters(kwargs, match):
    params = dict(command_port=0, data_port=0)
    params.update(kwargs)
    with pytest.raises(ConfigError, match=match):
        NatNetServerEmulator(_markers, **params).start()


def test_start_twice_refused(emulator):
    with pytest.raises(ConfigError, match="start\\(\\) called twice"):
        emulator.start()


def test_quaternion_from_matrix_matches_axis_angle(rng):
    for _ in range(50):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(-np.pi, np.pi)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        rot = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
        expected = np.r_[axis * np.sin(angle / 2), np.cos(angle / 2)]
        expected = -expected if expected[3] < 0 else expected
        np.testing.assert_allclose(quaternion_from_matrix(rot), expected, atol=1e-9)


@pytest.mark.timeout(60)
def test_a_connect_flood_does_not_starve_an_established_client():
    from softtripod.hardware.natnet.client import NatNetClient, NatNetClientConfig
    from softtripod.hardware.natnet.emulator import MAX_CLIENTS

    with NatNetServerEmulator(_markers, command_port=0, data_port=0) as emu:
        cfg = NatNetClientConfig(command_port=emu.command_port, timeout_s=1.0)
        with NatNetClient(cfg) as client:
            assert client.read_frame(1.0) is not None
            # 1000 NAT_CONNECTs, each from a throw-away port (closed at once: its frames bounce)
            connect = encode_packet(NAT_CONNECT, encode_connect())
            for i in range(1000):
                with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                    s.bind(("127.0.0.1", 0))
                    s.sendto(connect, ("127.0.0.1", emu.command_port))
                if i % 25 == 24:
                    time.sleep(0.01)  # let the server read them: the kernel drops a burst
            deadline, seen = time.monotonic() + 5.0, -1
            while emu.requests_received != seen and time.monotonic() < deadline:
                seen = emu.requests_received  # until the server has read what arrived
                time.sleep(0.1)
            t0, first = time.monotonic(), client.frames_received
            while time.monotonic() - t0 < 2.0:
                client.read_frame(0.1)
            rate = (client.frames_received - first) / (time.monotonic() - t0)
            subscribers = emu.clients
    assert rate > 100.0, rate  # 120 Hz stream; without the cap 12-22 frames/s reached it
    assert len(subscribers) == MAX_CLIENTS == 16
    # the established client kept its slot; each connect past the cap took the newest one
    assert emu.clients_evicted >= 900
