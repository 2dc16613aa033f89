"""Fuzz: 10 000 mutated, random, truncated, oversized and hostile packets never crash, hang or
corrupt the NatNet decoder and client, which keep serving valid frames afterwards."""

import socket
import struct
import time

import numpy as np
import pytest

from softtripod.errors import ProtocolError
from softtripod.hardware.natnet.client import MocapFrame, NatNetClient, NatNetClientConfig
from softtripod.hardware.natnet.emulator import NatNetServerEmulator
from softtripod.hardware.natnet.modeldef import decode_model_definitions, encode_model_definitions
from softtripod.hardware.natnet.protocol import (
    NAT_FRAMEOFDATA, NAT_MODELDEF, NAT_SERVERINFO, SUPPORTED_VERSIONS, AnalogData, Asset,
    FrameOfData, LabeledMarker, MarkerSet, RigidBody, ServerInfo, Skeleton, decode_frame,
    decode_packet, decode_server_info, encode_frame, encode_packet, encode_server_info)

N_PACKETS = 10_000
N_THROUGH_SOCKET = 2_000
HOSTILE_INTS = (0x7FFFFFFF, -1, -0x80000000, 0xFFFF, 0x10000, 1 << 24, 3, 0)
TRIANGLE_MM = np.array([[20.0, 0, 0], [-10.0, 0, 17.32], [-10.0, 0, -17.32]])


def _markers(t):
    return TRIANGLE_MM + [6.0 * np.sin(2.0 * t), 85.0, 0.0]


def _valid_packets(rng, version):
    """Realistic packets of the stream: tripod frames, frames using every section, model defs."""
    emu = NatNetServerEmulator(_markers, version=version)  # not started: a frame factory
    out = []
    for k in range(20):
        frame = emu.make_frame(_markers(k / 120), k / 120, 1000 + k, 10, 20)
        out.append(encode_packet(NAT_FRAMEOFDATA, encode_frame(frame, version)))
    rb = RigidBody(1, rng.normal(size=3), np.array([0, 0, 0, 1.0]), 0.0, 1)
    lm = LabeledMarker(0x10001, rng.normal(size=3), 0.01, 2, 0.0)
    rich = FrameOfData(frame_number=5, marker_sets=(MarkerSet("tripod", rng.normal(size=(3, 3))),),
                       unlabeled_markers=rng.normal(size=(2, 3)), rigid_bodies=(rb, rb),
                       skeletons=(Skeleton(3, (rb, rb)),),
                       assets=(Asset(2, (rb,), (lm,)),) if tuple(version) >= (4, 1) else (),
                       labeled_markers=(lm, lm, lm),
                       force_plates=(AnalogData(1, (np.ones(3),)),), devices=(AnalogData(2, ()),))
    out.append(encode_packet(NAT_FRAMEOFDATA, encode_frame(rich, version)))
    out.append(encode_packet(NAT_MODELDEF, encode_model_definitions(
        emu.model_definitions(), version)))
    out.append(encode_packet(NAT_SERVERINFO, encode_server_info(ServerInfo(
        natnet_version=(9, 9, 0, 0)))))  # a hostile server info must not change the version
    return out


def _mutate(rng, packet: bytes, pool) -> bytes:
    data = bytearray(packet)
    kind = rng.integers(10)
    if kind == 0 and data:                                   # bit flips
        for _ in range(rng.integers(1, 9)):
            i = rng.integers(len(data))
            data[i] ^= 1 << rng.integers(8)
    elif kind == 1 and data:                                 # random bytes overwritten
        for _ in range(rng.integers(1, 17)):
            data[rng.integers(len(data))] = rng.integers(256)
    elif kind == 2:                                          # truncated (header kept honest)
        cut = rng.integers(0, len(data) + 1)
        data = data[:cut]
        if len(data) >= 4 and rng.random() < 0.7:
            data[2:4] = struct.pack("<H", len(data) - 4)
    elif kind == 3:                                          # extended with junk
        data += rng.integers(0, 256, rng.integers(1, 300), dtype=np.uint8).tobytes()
        if rng.random() < 0.7:
            data[2:4] = struct.pack("<H", (len(data) - 4) & 0xFFFF)
    elif kind == 4 and len(data) >= 4:                       # lying size field
        data[2:4] = struct.pack("<H", rng.integers(0, 65536))
    elif kind == 5 and len(data) >= 2:                       # other message id
        data[0:2] = struct.pack("<H", rng.choice([0, 1, 3, 5, 7, 8, 9, 10, 100, 65535]))
    elif kind == 6 and len(data) >= 12:                      # hostile counts
        for _ in range(rng.integers(1, 4)):
            i = 4 + 4 * rng.integers(0, (len(data) - 8) // 4)
            data[i:i + 4] = struct.pack("<i", int(rng.choice(HOSTILE_INTS)))
    elif kind == 7 and len(data) >= 12:                      # NaN / inf / huge floats
        i = 4 + rng.integers(0, len(data) - 8)
        data[i:i + 4] = struct.pack("<f", rng.choice([np.nan, np.inf, -np.inf, 3e38, -1e30]))
    elif kind == 8:                                          # two packets spliced
        other = pool[rng.integers(len(pool))]
        data = data[:rng.integers(0, len(data) + 1)] + other[rng.integers(0, len(other) + 1):]
    else:                                                    # names without nul
        if len(data) > 24:
            i = rng.integers(12, len(data) - 8)
            data[i:] = b"A" * (len(data) - i)
    return bytes(data)


def _random_packet(rng) -> bytes:
    kind = rng.integers(4)
    if kind == 0:                                            # pure noise
        return rng.integers(0, 256, rng.integers(0, 1500), dtype=np.uint8).tobytes()
    payload = rng.integers(0, 256, rng.integers(0, 800), dtype=np.uint8).tobytes()
    if kind == 1:                                            # honest header, random payload
        return encode_packet(NAT_FRAMEOFDATA, payload)
    if kind == 2:                                            # hostile counts everywhere
        words = rng.choice(HOSTILE_INTS, size=rng.integers(1, 60))
        return encode_packet(NAT_FRAMEOFDATA, struct.pack(f"<{len(words)}i", *words.tolist()))
    return bytes(rng.integers(0, 256, 65600 + rng.integers(0, 2000), dtype=np.uint8))  # oversized


def _corpus(rng, version, n=N_PACKETS):
    pool = _valid_packets(rng, version)
    packets = []
    for i in range(n):
        if i % 4 == 3:
            packets.append(_random_packet(rng))
        else:
            packets.append(_mutate(rng, pool[rng.integers(len(pool))], pool))
    return packets


def test_corpus_has_every_kind(rng):
    packets = _corpus(rng, (4, 1), 2000)
    sizes = np.array([len(p) for p in packets])
    assert sizes.min() == 0 and sizes.max() > 65507
    assert len(set(packets)) > 1900


@pytest.mark.parametrize("version", SUPPORTED_VERSIONS)
def test_decoder_raises_only_protocol_error(rng, version):
    packets = _corpus(rng, version, N_PACKETS // 2)
    decoded = rejected = 0
    t0 = time.perf_counter()
    for packet in packets:
        try:
            message_id, payload = decode_packet(packet)
            if message_id == NAT_FRAMEOFDATA:
                decode_frame(payload, version)
            elif message_id == NAT_MODELDEF:
                decode_model_definitions(payload, version)
            elif message_id == NAT_SERVERINFO:
                decode_server_info(payload)
            decoded += 1
        except ProtocolError:
            rejected += 1
    elapsed = time.perf_counter() - t0
    assert decoded + rejected == len(packets)
    assert rejected > len(packets) // 4 and decoded > len(packets) // 20  # both paths exercised
    assert elapsed / len(packets) < 2e-3  # no packet makes the decoder loop or allocate wildly


def _assert_serving(client, n=10):
    good = []
    deadline = time.monotonic() + 3.0
    while len(good) < n and time.monotonic() < deadline:
        frame = client.read_frame(0.2)
        if frame is not None:
            good.append(frame)
    assert len(good) == n, f"only {len(good)} frames after the fuzz ({client.counters()})"
    for f in good:
        np.testing.assert_allclose(f.P_mm, _markers(f.timestamp_s).mean(axis=0), atol=2e-3)


@pytest.mark.parametrize("version", [(3, 1), (4, 1)])
def test_client_survives_direct_feed_and_keeps_serving(rng, version):
    with NatNetServerEmulator(_markers, command_port=0, data_port=0, version=version) as emu:
        config = NatNetClientConfig(command_port=emu.command_port, timeout_s=1.0)
        with NatNetClient(config) as client:
            _assert_serving(client, 3)
            server = (config.server_address, emu.data_port)
            t0 = time.perf_counter()
            for packet in _corpus(rng, version):
                frame = client.process_datagram(packet, server)
                if frame is not None:
                    assert isinstance(frame, MocapFrame)
                    assert np.all(np.isfinite(frame.P_mm))
                    assert np.max(np.abs(frame.P_mm)) <= config.max_abs_position_mm
            assert time.perf_counter() - t0 < 20.0
            assert client.version == version  # the hostile server info was ignored
            assert client.packets_rejected > N_PACKETS // 4
            _assert_serving(client)


@pytest.mark.slow
def test_client_survives_fuzz_through_loopback_socket(rng):
    version = (4, 1)
    with NatNetServerEmulator(_markers, command_port=0, data_port=0, version=version) as emu:
        config = NatNetClientConfig(command_port=emu.command_port, timeout_s=1.0)
        with NatNetClient(config) as client:
            _assert_serving(client, 3)
            target = client._command_sock.getsockname()
            # Sent from the server's own data socket: the one source the client listens to
            # (a forger on another port is rejected before decoding, see test_natnet_client).
            attacker = emu._data_sock
            sent = 0
            packets = [p for p in _corpus(rng, version, N_THROUGH_SOCKET * 2) if len(p) <= 65507]
            for i, packet in enumerate(packets[:N_THROUGH_SOCKET]):
                attacker.sendto(packet, target)
                sent += 1
                if i % 100 == 99:  # the loop keeps running while under fire
                    client.read_frame(0.0)
            assert sent == N_THROUGH_SOCKET
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline and client.read_frame(0.0) is not None:
                pass  # drain what is queued
            assert client.packets_rejected > N_THROUGH_SOCKET // 5
            _assert_serving(client)


def test_emulator_command_channel_survives_fuzz(rng):
    with NatNetServerEmulator(_markers, command_port=0, data_port=0) as emu:
        attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        attacker.bind(("127.0.0.1", 0))
        try:
            pool = [encode_packet(i, b"Ping\0") for i in (0, 1, 2, 4, 6, 9, 10)] + [
                encode_packet(2, b"Bitstream\0")]
            for _ in range(2000):
                packet = _mutate(rng, pool[rng.integers(len(pool))], pool) \
                    if rng.random() < 0.7 else _random_packet(rng)
                if len(packet) <= 65507:
                    attacker.sendto(packet, ("127.0.0.1", emu.command_port))
        finally:
            attacker.close()
        deadline, seen = time.monotonic() + 5.0, -1
        while emu.requests_received != seen and time.monotonic() < deadline:
            seen = emu.requests_received  # wait until the server has read what arrived
            time.sleep(0.1)
        assert emu.running and emu.last_request_error is None
        assert emu.requests_rejected > 100
        config = NatNetClientConfig(command_port=emu.command_port, timeout_s=1.0)
        with NatNetClient(config) as client:
            _assert_serving(client, 5)
