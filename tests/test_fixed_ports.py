"""The ``fixed_ports`` fixture (tests/conftest.py): ports below the kernel's ephemeral range,
reserved across allocators until released, never one something listens on."""

import socket

import pytest

pytestmark = pytest.mark.network


def test_ports_are_reserved_below_the_ephemeral_range_until_released(fixed_ports):
    ports = fixed_ports.udp(2)
    assert len(set(ports)) == 2
    low, high = fixed_ports.range
    assert all(low <= p < high for p in ports)
    other = type(fixed_ports)()                 # another session's allocator (another lock)
    try:
        theirs = other.udp(4)
        assert not set(theirs) & set(ports)
        fixed_ports.release()
        # the command the test starts can bind what it was given
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", ports[0]))
    finally:
        other.release()


def test_a_port_in_use_is_skipped(fixed_ports):
    first = fixed_ports.udp(1)[0]
    fixed_ports.release()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", first))
        again = type(fixed_ports)()
        try:
            assert first not in again.udp(3)
        finally:
            again.release()
