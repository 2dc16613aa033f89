"""NatNet client against the emulator on loopback: versions, unicast/multicast, sources, transform,
dropped/stale frames, timeouts and configuration errors."""

import socket
import time

import numpy as np
import pytest

from softtripod.config import from_dict
from softtripod.errors import ConfigError, HardwareTimeout, NotResetError
from softtripod.hardware.natnet.client import (RESYNC_FRAMES, ConnectionState, NatNetClient,
                                               NatNetClientConfig)
from softtripod.hardware.natnet.emulator import NatNetServerEmulator
from softtripod.hardware.natnet.protocol import (NAT_FRAMEOFDATA, SUPPORTED_VERSIONS,
                                                 DEFAULT_MULTICAST_GROUP, FrameOfData,
                                                 MarkerSet, encode_frame, encode_packet)
from softtripod.hardware.natnet.transform import CaptureTransform

pytestmark = pytest.mark.network

TRIANGLE_MM = np.array([[20.0, 0, 0], [-10.0, 0, 17.32], [-10.0, 0, -17.32]])


def _markers(t):
    return TRIANGLE_MM + [8.0 * np.sin(3.0 * t), 80.0, 4.0 * np.cos(3.0 * t)]


def _truth(t):
    return _markers(t).mean(axis=0)


def _multicast_works():
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("", 0))
            s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                         socket.inet_aton(DEFAULT_MULTICAST_GROUP) + socket.inet_aton("127.0.0.1"))
        return True
    except OSError:
        return False


def _config(emu, **kwargs):
    return NatNetClientConfig(command_port=emu.command_port, data_port=emu.data_port,
                              multicast_group=emu.multicast_group, timeout_s=1.0, **kwargs)


def _read(client, n):
    frames = []
    deadline = time.monotonic() + 5.0
    while len(frames) < n and time.monotonic() < deadline:
        frame = client.read_frame(0.2)
        if frame is not None:
            frames.append(frame)
    assert len(frames) == n
    return frames


@pytest.mark.parametrize("version", SUPPORTED_VERSIONS)
@pytest.mark.parametrize("source", ["marker_set", "labeled_markers", "rigid_body"])
def test_unicast_every_version_and_source(version, source):
    with NatNetServerEmulator(_markers, command_port=0, data_port=0, version=version) as emu:
        with NatNetClient(_config(emu, source=source)) as client:
            assert client.version == version
            frames = _read(client, 5)
    for f in frames:
        np.testing.assert_allclose(f.P_mm, _truth(f.timestamp_s), atol=2e-3)
        assert f.markers_mm.shape == (3, 3)
        np.testing.assert_allclose(f.P_capture, f.P_mm / 1000.0, atol=1e-9)
        assert f.latency_s is not None and 0 <= f.latency_s < 0.25  # encode time, loaded box
    numbers = [f.frame_number for f in frames]
    assert numbers == sorted(numbers) and len(set(numbers)) == 5
    assert client.state is ConnectionState.CLOSED


def test_latency_is_the_emulated_one():
    # The server's stamps (mid-exposure, transmit; 10 MHz ticks of this machine's monotonic
    # clock) give the latency in s: at least the emulated 5 ms, and never more than the time
    # from the markers' sampling to the frame's arrival (a latency read in ms as s is 1000x).
    emulated = 0.005
    with NatNetServerEmulator(_markers, command_port=0, data_port=0, latency_s=emulated) as emu:
        with NatNetClient(_config(emu)) as client:
            frames = _read(client, 5)
        t0 = emu._t0                      # server time 0 on the monotonic clock
    for f in frames:
        transit = f.receive_time_s - (t0 + f.timestamp_s)   # sampling to arrival, s
        assert f.latency_s is not None, "no latency from the server's stamps"
        assert emulated - 1e-6 <= f.latency_s <= transit + 1e-6, (f.latency_s, transit)
        assert f.latency_s < emulated + 0.1               # encoding and sending: well below


@pytest.mark.skipif(not _multicast_works(), reason="no multicast on the loopback interface")
@pytest.mark.parametrize("version", [(3, 0), (4, 1)])
def test_multicast(version):
    with NatNetServerEmulator(_markers, command_port=0, data_port=0, version=version,
                              multicast_group=DEFAULT_MULTICAST_GROUP) as emu:
        assert not emu.clients
        config = _config(emu)
        config.data_port = 0  # learnt from the server info
        with NatNetClient(config) as client:
            assert client.server_info.multicast and client.server_info.data_port == emu.data_port
            frames = _read(client, 5)
    for f in frames:
        np.testing.assert_allclose(f.P_mm, _truth(f.timestamp_s), atol=2e-3)


class _DowngradedMotive(NatNetServerEmulator):
    """Announces NatNet 4.1 in its server info but streams the bitstream it was set to (3.1)."""

    def server_info(self):
        import dataclasses
        return dataclasses.replace(super().server_info(), natnet_version=(4, 1, 0, 0))


def test_bitstream_request_overrides_announced_version():
    with _DowngradedMotive(_markers, command_port=0, data_port=0, version=(3, 1)) as emu:
        with NatNetClient(_config(emu)) as client:
            assert client.server_info.natnet_version[:2] == (4, 1)
            assert client.version == (3, 1)
            frame = _read(client, 2)[-1]
    np.testing.assert_allclose(frame.P_mm, _truth(frame.timestamp_s), atol=2e-3)


def test_transform_brings_frames_back_to_robot_frame():
    tf = CaptureTransform(rotation=((0, 0, 1), (0, 1, 0), (-1, 0, 0)),
                          translation=(250.0, -30.0, 12.0))
    with NatNetServerEmulator(_markers, command_port=0, data_port=0, transform=tf) as emu:
        # without the transform P is 250 mm off: outside the workspace box, which is switched off
        with NatNetClient(_config(emu, workspace_min_mm=None, workspace_max_mm=None)) as naive:
            raw = _read(naive, 1)[0]
        with NatNetClient(_config(emu, transform=tf)) as client:
            frame = _read(client, 1)[0]
    np.testing.assert_allclose(frame.P_mm, _truth(frame.timestamp_s), atol=2e-3)
    np.testing.assert_allclose(frame.markers_mm, _markers(frame.timestamp_s), atol=2e-3)
    assert np.linalg.norm(raw.P_mm - _truth(raw.timestamp_s)) > 100.0


def test_read_frame_returns_newest_and_none_when_capture_stops():
    with NatNetServerEmulator(_markers, command_port=0, data_port=0, rate_hz=240.0) as emu:
        with NatNetClient(_config(emu)) as client:
            _read(client, 1)
            time.sleep(0.1)  # ~24 frames queue up
            emu.pause()
            time.sleep(0.05)
            frame = client.read_frame(0.0)
            assert frame is not None and client.frames_skipped >= 10
            assert frame.frame_number == emu.frame_number - 1  # the last one sent
            t0 = time.monotonic()
            assert client.read_frame(0.15) is None
            assert 0.14 <= time.monotonic() - t0 < 0.5
            emu.resume()
            assert _read(client, 3)[0].dropped_before == 0
            assert client.frames_dropped == 0


def test_dropped_frames_detected_end_to_end():
    with NatNetServerEmulator(_markers, command_port=0, data_port=0, rate_hz=300.0,
                              drop_probability=0.2, seed=3) as emu:
        with NatNetClient(_config(emu)) as client:
            first = _read(client, 1)[0]
            received0, dropped0 = client.frames_received, client.frames_dropped
            last = _read(client, 100)[-1]
    # Every frame number after the first returned one was either accepted or counted as dropped.
    span = last.frame_number - first.frame_number
    assert span == (client.frames_received - received0) + (client.frames_dropped - dropped0)
    assert 0.1 < (client.frames_dropped - dropped0) / span < 0.3
    assert emu.frames_withheld >= client.frames_dropped
    assert client.frames_stale == 0 and client.resyncs == 0


def test_keepalive_keeps_unicast_subscription():
    with NatNetServerEmulator(_markers, command_port=0, data_port=0,
                              client_timeout_s=0.3) as emu:
        with NatNetClient(_config(emu, keepalive_interval_s=0.05)) as client:
            for _ in range(8):
                assert client.read_frame(0.5) is not None
                time.sleep(0.1)
        time.sleep(0.1)
        assert not emu.clients  # NAT_DISCONNECT on close


def _frame_packet(number, version=(4, 1), markers=None, name="tripod"):
    markers = TRIANGLE_MM / 1000.0 + [0, 0.08, 0] if markers is None else markers
    frame = FrameOfData(frame_number=number, marker_sets=(MarkerSet(name, markers),),
                        timestamp_s=number / 120.0)
    return encode_packet(NAT_FRAMEOFDATA, encode_frame(frame, version))


@pytest.fixture
def paused_server():
    with NatNetServerEmulator(_markers, command_port=0, data_port=0) as emu:
        emu.pause()
        with NatNetClient(_config(emu)) as client:
            yield emu, client


@pytest.fixture
def connected(paused_server):
    return paused_server[1]


def test_dropped_stale_and_resync_counting(connected):
    c = connected
    server = ("127.0.0.1", c.data_source_port)
    assert c.process_datagram(_frame_packet(100), server).dropped_before == 0
    assert c.process_datagram(_frame_packet(101), server) is not None
    gap = c.process_datagram(_frame_packet(105), server)
    assert gap.dropped_before == 3 and c.frames_dropped == 3
    assert c.process_datagram(_frame_packet(104), server) is None  # late
    assert c.process_datagram(_frame_packet(105), server) is None  # duplicate
    assert c.frames_stale == 2
    assert c.process_datagram(_frame_packet(3), server) is None  # backwards: refused
    assert c.rejections == {"frame_jump": 1} and c.resyncs == 0
    # a restarted server: RESYNC_FRAMES consecutive frames off the old sequence are followed
    got = [c.process_datagram(_frame_packet(n), server) for n in range(4, 3 + RESYNC_FRAMES)]
    assert all(f is None for f in got[:-1]) and got[-1].frame_number == 2 + RESYNC_FRAMES
    assert c.resyncs == 1 and c.frames_dropped == 3
    assert c.frames_received == 4
    np.testing.assert_allclose(gap.P_mm, [0, 80, 0], atol=1e-3)


def test_frame_numbers_far_ahead_or_backwards_are_refused(connected):
    c = connected
    server = ("127.0.0.1", c.data_source_port)
    assert c.process_datagram(_frame_packet(100), server) is not None
    # ahead by more than 32 + 1000 frames per second elapsed (here a few ms): refused
    assert c.process_datagram(_frame_packet(2**31 - 1), server) is None
    assert c.process_datagram(_frame_packet(100 + 33 + 100), server) is None
    assert c.process_datagram(_frame_packet(100 - 33), server) is None     # backwards
    assert c.rejections == {"frame_jump": 3} and c.frames_rejected == 3
    assert "jumps" in c.last_error
    frame = c.process_datagram(_frame_packet(101), server)                # the real stream goes on
    assert frame is not None and frame.dropped_before == 0 and c.frames_dropped == 0


def _moved_packet(number, P_mm):
    return _frame_packet(number, markers=(TRIANGLE_MM + P_mm) / 1000.0)


def test_p_outside_the_workspace_or_too_fast_is_refused(connected):
    c = connected
    server = ("127.0.0.1", c.data_source_port)
    assert c.process_datagram(_moved_packet(10, [0.0, 30.0, 0.0]), server) is not None
    # 20 mm in one 120 Hz frame (8.3 ms) is 2400 mm/s, above the 2000 mm/s bound
    assert c.process_datagram(_moved_packet(11, [0.0, 50.0, 0.0]), server) is None
    assert c.process_datagram(_moved_packet(12, [0.0, 5030.0, 0.0]), server) is None
    assert c.process_datagram(_moved_packet(13, [101.0, 30.0, 0.0]), server) is None
    assert c.process_datagram(_moved_packet(14, [0.0, -21.0, 0.0]), server) is None
    assert c.rejections == {"outside_workspace": 3, "too_fast": 1}
    assert c.frames_rejected == 4 and c.frames_received == 1
    # 15 mm in the 42 ms since frame 10 is 360 mm/s: accepted
    frame = c.process_datagram(_moved_packet(15, [0.0, 45.0, 0.0]), server)
    assert frame is not None and frame.dropped_before == 4
    np.testing.assert_allclose(frame.P_mm, [0.0, 45.0, 0.0], atol=1e-3)


def test_workspace_and_speed_bounds_come_from_the_mocap_table():
    cfg = from_dict(NatNetClientConfig, {"workspace_min_mm": [-50, 0, -50],
                                         "workspace_max_mm": [50, 60, 50],
                                         "max_speed_mm_s": 500.0}, "mocap")
    assert cfg.workspace_max_mm == (50, 60, 50) and cfg.max_speed_mm_s == 500.0
    with pytest.raises(ConfigError, match="mocap.*workspace"):
        from_dict(NatNetClientConfig, {"workspace_min_mm": [0, 0, 0],
                                       "workspace_max_mm": [0, 60, 50]}, "mocap")
    with pytest.raises(ConfigError, match="max_speed_mm_s"):
        from_dict(NatNetClientConfig, {"max_speed_mm_s": -1.0}, "mocap")


def test_a_forged_frame_from_another_port_of_the_server_host_is_refused():
    # One well-formed frame, numbered 2^31 - 1 with P = (0, 5030, 0) mm, sent to the client from
    # a port of the server's address that is not the server's data port.
    with NatNetServerEmulator(_markers, command_port=0, data_port=0) as emu:
        with NatNetClient(_config(emu)) as client:
            _read(client, 3)
            forged = _frame_packet(2**31 - 1, markers=(TRIANGLE_MM + [0, 5030, 0]) / 1000.0)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
                attacker.bind(("127.0.0.1", 0))
                attacker.sendto(forged, client._command_sock.getsockname())
            frames = _read(client, 30)
    assert client.rejections.get("foreign_port") == 1, client.counters()
    assert "not the server's data port" in client.last_error
    assert all(f.frame_number < 2**31 - 1 and f.P_mm[1] < 100.0 for f in frames)
    assert np.all(np.diff([f.frame_number for f in frames]) >= 1)


def test_rejects_foreign_malformed_and_untracked(connected):
    c = connected
    server = ("127.0.0.1", c.data_source_port)
    assert c.process_datagram(_frame_packet(1), ("127.0.0.2", 5)) is None
    assert "not the server" in c.last_error
    assert c.process_datagram(b"\x07\x00\xff\xff", server) is None
    assert c.process_datagram(bytes(70000), server) is None
    assert c.process_datagram(encode_packet(55, b"x"), server) is None
    assert c.packets_rejected == 4
    assert c.process_datagram(_frame_packet(2, name="other"), server) is None
    assert c.process_datagram(_frame_packet(3, markers=np.zeros((2, 3))), server) is None
    nan = np.full((3, 3), np.nan)
    assert c.process_datagram(_frame_packet(4, markers=nan), server) is None
    far = np.full((3, 3), 1e6)
    assert c.process_datagram(_frame_packet(5, markers=far), server) is None
    occluded = TRIANGLE_MM / 1000.0 + [0, 0.08, 0]
    occluded[1] = 0.0  # a missing marker reported at the origin
    assert c.process_datagram(_frame_packet(6, markers=occluded), server) is None
    assert c.frames_untracked == 5 and c.frames_received == 0
    assert c.process_datagram(_frame_packet(7), server) is not None


@pytest.mark.skipif(not __import__("sys").platform.startswith("linux"),
                    reason="kernel receive stamps are read on Linux only")
def test_receive_time_is_arrival_not_read_time(paused_server):
    emu, client = paused_server
    sender = emu._data_sock  # frames are accepted only from the server's data port
    # Linux turns receive stamping on lazily (a deferred static key) when the first stamped
    # socket opens; datagrams before that are stamped when read. Warm up first.
    sender.sendto(_frame_packet(1), client._command_sock.getsockname())
    time.sleep(0.2)
    assert client.read_frame(0.5) is not None
    before = time.monotonic()
    sender.sendto(_frame_packet(2), client._command_sock.getsockname())
    after = time.monotonic()  # loopback delivers within sendto()
    time.sleep(0.2)  # the loop is late
    frame = client.read_frame(0.5)
    assert frame is not None, client.counters()
    assert before - 0.02 <= frame.receive_time_s <= after + 0.02, (before, after, frame)
    assert time.monotonic() - frame.receive_time_s > 0.15


def test_untracked_rigid_body_gives_no_frame():
    with NatNetServerEmulator(_markers, command_port=0, data_port=0) as emu:
        emu.pause()
        with NatNetClient(_config(emu, source="rigid_body")) as client:
            from softtripod.hardware.natnet.protocol import RigidBody
            lost = FrameOfData(frame_number=1, rigid_bodies=(
                RigidBody(1, np.zeros(3), np.array([0, 0, 0, 1.0]), 0.0, 0),))
            packet = encode_packet(NAT_FRAMEOFDATA, encode_frame(lost, (4, 1)))
            assert client.process_datagram(packet, ("127.0.0.1", emu.data_port)) is None
            assert client.frames_untracked == 1


def test_connect_times_out_without_server():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        silent_port = s.getsockname()[1]  # bound but never answering
        client = NatNetClient(NatNetClientConfig(command_port=silent_port, timeout_s=0.3))
        t0 = time.monotonic()
        with pytest.raises(HardwareTimeout, match="no server info"):
            client.connect()
    assert time.monotonic() - t0 < 1.0
    assert client.state is ConnectionState.CLOSED


def test_missing_source_in_model_definitions():
    with NatNetServerEmulator(_markers, command_port=0, data_port=0) as emu:
        with pytest.raises(ConfigError,
                           match="no marker set 'robot'; it has \\['tripod', 'all'\\]"):
            NatNetClient(_config(emu, marker_set="robot")).connect()
        with pytest.raises(ConfigError, match="no rigid body 7; it has \\[1\\]"):
            NatNetClient(_config(emu, source="rigid_body", rigid_body_id=7)).connect()


def test_unicast_multicast_mismatch_is_explained():
    with NatNetServerEmulator(_markers, command_port=0, data_port=0,
                              multicast_group=DEFAULT_MULTICAST_GROUP) as emu:
        config = _config(emu)
        config.multicast_group = None
        with pytest.raises(ConfigError, match="streams by multicast to 239.255.42.99"):
            NatNetClient(config).connect()
    with NatNetServerEmulator(_markers, command_port=0, data_port=0) as emu:
        config = _config(emu)
        config.multicast_group = DEFAULT_MULTICAST_GROUP
        with pytest.raises(ConfigError, match="streams by unicast; remove multicast_group"):
            NatNetClient(config).connect()


def test_read_frame_timeout_validated(connected):
    for bad in (-1.0, float("nan"), float("inf"), "soon"):
        with pytest.raises(ValueError, match="'timeout_s' parameter of NatNetClient.read_frame"):
            connected.read_frame(bad)


def test_read_before_connect_and_after_close():
    client = NatNetClient(NatNetClientConfig())
    with pytest.raises(NotResetError, match="before connect"):
        client.read_frame(0.0)
    with pytest.raises(NotResetError, match="before connect"):
        client.process_datagram(b"")
    client.close()


def test_config_loads_strictly():
    cfg = from_dict(NatNetClientConfig, {
        "server_address": "127.0.0.1", "multicast_group": "239.255.42.99", "source": "rigid_body",
        "transform": {"translation": [0, 10, 0]}}, "mocap")
    assert cfg.transform.translation == (0.0, 10.0, 0.0) and cfg.multicast_group
    with pytest.raises(ConfigError, match="unknown key 'mocap.port'"):
        from_dict(NatNetClientConfig, {"port": 1}, "mocap")
    with pytest.raises(ConfigError, match="'mocap.source' must be one of"):
        from_dict(NatNetClientConfig, {"source": "centroid"}, "mocap")
    with pytest.raises(ConfigError, match="unknown key 'mocap.transform.rot'"):
        from_dict(NatNetClientConfig, {"transform": {"rot": 1}}, "mocap")


@pytest.mark.parametrize("kwargs, match", [
    (dict(server_address="motive.local"), "'server_address' parameter .* dotted IPv4"),
    (dict(local_address="1.2.3"), "'local_address' parameter .* dotted IPv4"),
    (dict(command_port=0), "'command_port' parameter .* \\[1, 65535\\]"),
    (dict(data_port=-1), "'data_port' parameter .* \\[0, 65535\\]"),
    (dict(multicast_group="10.0.0.1"), "'multicast_group' parameter .* 224.0.0.0/4"),
    (dict(marker_count=0), "'marker_count' parameter .* >= 1"),
    (dict(timeout_s=0.0), "'timeout_s' parameter of NatNetClientConfig must be > 0"),
    (dict(transform=np.eye(3)), "'transform' parameter .* CaptureTransform"),
])
def test_config_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        NatNetClientConfig(**kwargs)
