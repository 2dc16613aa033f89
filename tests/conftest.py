"""Shared fixtures and reporting: every random test draws from a seeded generator; end-to-end
tests take fixed ports that cannot be taken between check and use (:class:`FixedPorts`); the
summary counts docstring / API-listing checks (marker ``docs_check``) apart from behaviour tests."""

import collections
import fcntl
import os
import socket
import tempfile
from pathlib import Path

import numpy as np
import pytest


@pytest.fixture
def rng():
    """A seeded NumPy generator (seed 12345)."""
    return np.random.default_rng(12345)


# ------------------------------------------------------------------------------------ fixed ports
class FixedPorts:
    """Fixed loopback ports for end-to-end tests that no other process can be handed meanwhile.

    Binding port 0 and releasing it (then passing the number to a command) races: the kernel hands
    the same ephemeral ports to every other ``bind(0)`` and ``connect()`` on the machine. The ports
    here lie *below* the kernel's ephemeral range (``/proc/sys/net/ipv4/ip_local_port_range``), so
    the kernel never gives them out by itself, and each one is reserved across processes (parallel
    test sessions) by an exclusive ``flock`` on a file in the temporary folder, held until the test
    ends. A port is taken only if nothing listens on it (UDP and TCP) when it is reserved.
    """

    LOCK_DIR = Path(tempfile.gettempdir()) / "softtripod-test-ports"

    def __init__(self):
        self._held = []           # (port, fd)
        lo, hi = _ephemeral_range()
        self.range = (10000, lo) if lo > 11000 else (hi + 1, 65536)

    def udp(self, n: int) -> list[int]:
        """``n`` distinct ports, reserved for this test (free for UDP and TCP alike)."""
        self.LOCK_DIR.mkdir(exist_ok=True)
        start, stop = self.range
        span = stop - start
        offset = (os.getpid() * 7919 + len(self._held) * 104729) % span
        ports = []
        for k in range(span):
            if len(ports) == n:
                return ports
            port = start + (offset + k) % span
            if any(port == p for p, _ in self._held):
                continue
            fd = os.open(self.LOCK_DIR / f"{port}.lock", os.O_CREAT | os.O_RDWR, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue
            if not _bindable(port):
                fcntl.flock(fd, fcntl.LOCK_UN)
                os.close(fd)
                continue
            self._held.append((port, fd))
            ports.append(port)
        if len(ports) < n:
            raise RuntimeError(f"no {n} free ports in {self.range}")
        return ports

    def release(self) -> None:
        for _, fd in self._held:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
        self._held.clear()


def _ephemeral_range() -> tuple[int, int]:
    try:
        lo, hi = Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()
        return int(lo), int(hi)
    except (OSError, ValueError):
        return 32768, 60999        # Linux's default


def _bindable(port: int) -> bool:
    for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM):
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                return False
    return True


@pytest.fixture
def fixed_ports():
    """:class:`FixedPorts` for this test: ``fixed_ports.udp(2)`` -> [command_port, data_port]."""
    ports = FixedPorts()
    yield ports
    ports.release()


# ------------------------------------------------------------- docs checks reported apart
DOCS_CHECK = "docs_check"


def pytest_terminal_summary(terminalreporter):
    """One line that counts the docstring / ``__all__`` checks (marker ``docs_check``) apart
    from the behaviour tests, so that a green run says how much behaviour it tested."""
    counts = {True: collections.Counter(), False: collections.Counter()}
    for outcome in ("passed", "failed", "skipped", "error"):
        for report in terminalreporter.stats.get(outcome, []):
            if getattr(report, "when", "call") != "call" and outcome == "passed":
                continue
            docs = DOCS_CHECK in getattr(report, "keywords", {})
            counts[docs][outcome] += 1
    def text(c):
        return ", ".join(f"{c[k]} {k}" for k in ("passed", "failed", "skipped", "error") if c[k]) \
            or "none"
    terminalreporter.write_line(f"behaviour tests: {text(counts[False])}; "
                                f"docs checks (docstrings, __all__): {text(counts[True])}")
