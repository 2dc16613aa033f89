"""A servo-board emulator that speaks the real protocols on a pseudo-terminal or a loopback socket.

The emulator owns the board side of the link: it decodes the bytes a driver writes exactly as the
kit's sketch or the MegaPi firmware would (clamping included), answers the MegaPi's "ok" reply,
and hands each decoded angle triple (board degrees) to a callback, which typically feeds a
simulated plant (:class:`softtripod.hardware.virtual_robot.VirtualRobot`).

Endpoints: ``"pty"`` opens a pseudo-terminal (the driver opens :attr:`ServoBoardEmulator.endpoint`,
a ``/dev/pts/N`` path); an integer opens a TCP listener on 127.0.0.1 (0 = an ephemeral port) and
the endpoint is the pyserial URL ``socket://127.0.0.1:PORT``.
"""

from __future__ import annotations

import errno
import os
import select
import socket
import threading
import tty
from typing import Callable

import numpy as np

from ..errors import NotResetError, ParameterError, ParameterTypeError, PortInUseError
from .protocols import MEGAPI_ACK, REST_BOARD_DEG, KitProtocol, MegaPiProtocol

__all__ = ["ServoBoardEmulator"]

_READ_CHUNK = 4096
_POLL_S = 0.02


class ServoBoardEmulator:
    """The board side of a servo link, in a background thread.

    Parameters
    ----------
    protocol : KitProtocol or MegaPiProtocol
        The protocol to decode (and, for the MegaPi, to answer).
    endpoint : "pty" or int
        "pty" for a pseudo-terminal, or a TCP port on 127.0.0.1 (0 = ephemeral).
    on_command : callable
        Called from the emulator's thread with each decoded angle triple, board degrees, (3,).
    initial_deg : array_like, shape (3,)
        Board angles before the first frame (MegaPi frames set one servo at a time); default
        :data:`~softtripod.hardware.protocols.REST_BOARD_DEG` (93), the kit's rest pose u = 0 under
        the default mapping (:class:`~softtripod.hardware.config.ServoDriverConfig`,
        :mod:`softtripod.model.angles`).

    Notes
    -----
    ``start()`` then use :attr:`endpoint`; ``stop()`` (idempotent) joins the thread and closes
    every descriptor. Counters: ``frames_received``, ``bytes_received``, ``last_deg``.
    """

    def __init__(self, protocol: KitProtocol | MegaPiProtocol, endpoint: str | int = "pty",
                 on_command: Callable[[np.ndarray], None] | None = None,
                 initial_deg=(REST_BOARD_DEG,) * 3):
        self.protocol = protocol
        self.endpoint_spec = endpoint
        self.on_command = on_command
        self.initial_deg = initial_deg
        self._thread = None
        self._stop = threading.Event()
        self._endpoint = None
        self.frames_received = 0
        self.bytes_received = 0
        self.last_deg = None
        self.callback_errors = 0

    @property
    def endpoint(self) -> str:
        """Where a driver connects: a pty path or ``socket://127.0.0.1:PORT`` (after start)."""
        if self._endpoint is None:
            raise NotResetError("ServoBoardEmulator.endpoint is known only after start()")
        return self._endpoint

    @property
    def running(self) -> bool:
        """True between :meth:`start` and :meth:`stop`."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> "ServoBoardEmulator":
        """Open the endpoint and start serving; returns self (a second call does nothing).

        Raises
        ------
        PortInUseError
            The TCP port is taken.
        """
        if self._thread is not None:
            return self
        spec = self.endpoint_spec
        if not isinstance(self.protocol, (KitProtocol, MegaPiProtocol)):
            raise ParameterTypeError("The 'protocol' parameter of ServoBoardEmulator must be a "
                                     "KitProtocol "
                                     f"or a MegaPiProtocol; got {self.protocol!r}")
        self._decoder = self.protocol.decoder(self.initial_deg)
        self._stop.clear()
        if spec == "pty":
            master, slave = os.openpty()
            tty.setraw(slave)
            os.set_blocking(master, False)
            self._fds = (master, slave)
            self._endpoint = os.ttyname(slave)
            target = self._serve_pty
        elif isinstance(spec, int) and not isinstance(spec, bool) and 0 <= spec <= 65535:
            server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                server.bind(("127.0.0.1", spec))
                server.listen(1)
            except OSError as exc:
                server.close()
                if exc.errno == errno.EADDRINUSE:
                    raise PortInUseError(f"servo TCP port 127.0.0.1:{spec} is already in use",
                                         port=spec, role="serial") from exc
                raise
            server.settimeout(_POLL_S)
            self._server = server
            self._endpoint = f"socket://127.0.0.1:{server.getsockname()[1]}"
            target = self._serve_socket
        else:
            raise ParameterError("The 'endpoint' parameter of ServoBoardEmulator must be 'pty' or "
                                 "a "
                                 f"TCP port 0..65535; got {spec!r}")
        self._thread = threading.Thread(target=target, name="servo-board-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and close the endpoint (idempotent)."""
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._thread = None
        if self.endpoint_spec == "pty":
            for fd in self._fds:
                try:
                    os.close(fd)
                except OSError:
                    pass
        else:
            self._server.close()

    def __enter__(self) -> "ServoBoardEmulator":
        return self.start()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.stop()

    # ----------------------------------------------------------------- serving
    def _handle(self, data: bytes) -> bytes:
        """Decode ``data``, run the callback per frame, return the board's replies."""
        self.bytes_received += len(data)
        triples = self._decoder.feed(data)
        for deg in triples:
            self.frames_received += 1
            self.last_deg = deg
            if self.on_command is not None:
                try:
                    self.on_command(deg.copy())
                except Exception:  # noqa: BLE001 - a faulty consumer must not kill the board
                    self.callback_errors += 1
        if isinstance(self.protocol, MegaPiProtocol):
            return MEGAPI_ACK * len(triples)
        return b""

    def _serve_pty(self) -> None:
        master = self._fds[0]
        while not self._stop.is_set():
            ready, _, _ = select.select([master], [], [], _POLL_S)
            if not ready:
                continue
            try:
                data = os.read(master, _READ_CHUNK)
            except BlockingIOError:
                continue
            except OSError:
                break
            reply = self._handle(data)
            if reply:
                try:
                    os.write(master, reply)
                except (BlockingIOError, OSError):
                    pass  # nobody reads the replies: a real board would drop them too

    def _serve_socket(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._server.accept()
            except (socket.timeout, TimeoutError):
                continue
            except OSError:
                break
            with conn:
                conn.settimeout(_POLL_S)
                while not self._stop.is_set():
                    try:
                        data = conn.recv(_READ_CHUNK)
                    except (socket.timeout, TimeoutError):
                        continue
                    except OSError:
                        break
                    if not data:
                        break
                    reply = self._handle(data)
                    if reply:
                        try:
                            conn.sendall(reply)
                        except OSError:
                            break
