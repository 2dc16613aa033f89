"""A NatNet server emulator: streams any simulated plant's markers as Motive would.

Two threads: one answers the command channel (NAT_CONNECT -> server info, NAT_REQUEST_MODELDEF ->
model definitions, NAT_KEEPALIVE, NAT_REQUEST_FRAMEOFDATA, NAT_DISCONNECT, and the "Bitstream"
request), one streams frames at ``rate_hz`` on an absolute schedule (no drift; late ticks are
skipped, not bunched). Unicast: frames go to every client that sent NAT_CONNECT or NAT_KEEPALIVE
in the last ``client_timeout_s`` s, at the address it sent from (as Motive does, which is why the
NatNet SDK samples read frames on their command socket in unicast) from the data port.
Multicast (Motive's default): frames go to ``(multicast_group, data_port)`` from an ephemeral
port, so that the data port stays free for the receivers on the same host (a third-party client
binds it, with or without SO_REUSEADDR).

Each frame carries the three markers as marker set ``marker_set`` (and Motive's "all" set), a rigid
body ``rigid_body_id`` at their centroid (orientation fitted to the markers' first pose, as Motive
defines a body when it is created), and the markers as labeled markers of that body. Positions are
converted from robot-frame mm to the capture frame and units (Motive's metres, y up) with the
configured :class:`CaptureTransform`.
"""

from __future__ import annotations

import dataclasses
import errno
import math
import select
import socket
import threading
import time
from typing import Callable

import numpy as np

from ..._validation import check_in_range, check_nonnegative, check_positive
from ...errors import ConfigError, PortInUseError, ProtocolError, ShapeError
from .modeldef import MarkerSetDescription, RigidBodyDescription, encode_model_definitions
from .protocol import (DEFAULT_COMMAND_PORT, DEFAULT_DATA_PORT, NAT_CONNECT, NAT_DISCONNECT,
                       NAT_FRAMEOFDATA, NAT_KEEPALIVE, NAT_MODELDEF, NAT_REQUEST,
                       NAT_REQUEST_FRAMEOFDATA, NAT_REQUEST_MODELDEF, NAT_RESPONSE,
                       NAT_SERVERINFO, NAT_UNRECOGNIZED_REQUEST, SUPPORTED_VERSIONS, FrameOfData,
                       LabeledMarker, MarkerSet, RigidBody, ServerInfo, decode_packet,
                       encode_frame, encode_packet, encode_server_info)
from .transform import CaptureTransform

__all__ = ["NatNetServerEmulator", "quaternion_from_matrix"]

#: Ticks per second of the emulated high-resolution clock (Windows' performance counter rate).
CLOCK_FREQUENCY_HZ = 10_000_000
#: Motive application version that ships each NatNet version.
_MOTIVE_VERSION = {(3, 0): (2, 1, 0, 0), (3, 1): (2, 2, 0, 0), (4, 0): (3, 0, 0, 0),
                   (4, 1): (3, 1, 0, 0)}
_MARKER_DIAMETER_M = 0.0095
#: Labeled-marker flags of a marker seen by the cameras and assigned to its asset.
_LABELED_PARAMS = 0x02 | 0x08
_DEFAULT_TRANSFORM = CaptureTransform()
#: Default cap on unicast subscribers (see ``max_clients``).
MAX_CLIENTS = 16


def _bind(sock: socket.socket, address: str, port: int, role: str) -> None:
    """Bind ``sock``; a taken port becomes a :class:`PortInUseError` naming it."""
    try:
        sock.bind((address, port))
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise PortInUseError(f"NatNet {role} port {address}:{port} is already in use",
                                 port=port, role=role) from exc
        raise


def _free_udp_port(address: str) -> int:
    """A UDP port free on ``address`` now (bound, then released): the multicast destination
    port chosen for ``data_port = 0``, which the emulator itself must not hold."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind((address, 0))
        return probe.getsockname()[1]


def quaternion_from_matrix(rotation) -> np.ndarray:
    """Unit quaternion (qx, qy, qz, qw) of a rotation matrix (Shepperd's method), qw >= 0.

    Parameters
    ----------
    rotation : array_like, shape (3, 3)
        Rotation matrix, dimensionless.
    """
    m = np.asarray(rotation, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s,
                      (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + m[i, i] - m[j, j] - m[k, k], 1e-300))
        q = np.empty(4)
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
        q[3] = (m[k, j] - m[j, k]) / s
    q /= np.linalg.norm(q)
    return -q if q[3] < 0.0 else q


def _fit_rotation(reference: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Rotation R with current ~ R reference (both centred, (k, 3)); Kabsch with det guard."""
    u, _, vt = np.linalg.svd(current.T @ reference)
    d = 1.0 if np.linalg.det(u @ vt) >= 0.0 else -1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


class NatNetServerEmulator:
    """A loopback NatNet server streaming the markers of a simulated robot.

    Parameters
    ----------
    marker_source : callable
        ``marker_source(t)`` returns the markers at emulator time ``t`` (s since :meth:`start`)
        in the robot frame, mm, shape (k, 3) (the plant's ``markers()``; k = 3 for the tripod).
        It is called from the streaming thread; an exception skips that frame (counted in
        ``source_errors``, the last kept in ``last_source_error``).
    rate_hz : float
        Frame rate, Hz (Motive's default 120).
    address : str
        IPv4 address both sockets bind to.
    command_port : int
        Command port (Motive: 1510); 0 picks a free port, readable after :meth:`start`.
    data_port : int
        Data port (Motive: 1511); 0 picks a free port. Unicast: the port frames are sent from
        (bound). Multicast: the port frames are sent to (never bound here: receivers on this
        host bind it).
    version : tuple of int
        NatNet version of the stream, one of :data:`protocol.SUPPORTED_VERSIONS`.
    multicast_group : str or None
        None for unicast; else the group frames are sent to.
    transform : CaptureTransform or None
        Capture -> robot transform of the emulated capture volume; frames carry
        ``transform.to_capture(markers)``. None: identity rotation, origin at the robot's, metres.
    marker_set : str
        Name of the marker set (and of the rigid body).
    rigid_body_id : int
        Streaming id of the rigid body (and model id of the labeled markers).
    latency_s : float
        Delay, s, between sampling the markers (mid-exposure) and sending the frame; must be
        below one frame period. Motive's cameras: about 0.0056 s at 120 Hz.
    client_timeout_s : float
        A unicast client silent for this long, s, is no longer sent frames.
    drop_probability : float
        Probability in [0, 1) that a frame is numbered but not sent (network loss, for testing
        dropped-frame detection).
    seed : int
        Seed of the drop draws.
    exposure_source : callable or None
        ``exposure_source()`` returns the monotonic time, s, that the markers last returned by
        ``marker_source`` show (a simulation integrating in bursts lags the wall clock by part
        of a step); frames carry it as their mid-exposure stamp, so that a client subtracting
        the frame's latency gets the time the markers show. None: the time they were sampled.
    max_clients : int
        Most unicast subscribers served at once. When a new address subscribes to a full table,
        the newest subscriber is evicted, so that established clients keep their frames under a
        flood of NAT_CONNECTs from throw-away ports (Motive has no such cap; the emulator needs
        one because it sends each frame to every subscriber from one thread).

    Attributes
    ----------
    frames_sent, frames_withheld, source_errors, send_errors : int
        Frame counters since :meth:`start` (``frames_withheld``: dropped on purpose).
    requests_received, requests_rejected : int
        Command-channel counters since :meth:`start`.
    clients_evicted : int
        Unicast subscribers dropped to admit a newer one (``max_clients``).
    """

    def __init__(self, marker_source: Callable[[float], np.ndarray], rate_hz: float = 120.0,
                 address: str = "127.0.0.1", command_port: int = DEFAULT_COMMAND_PORT,
                 data_port: int = DEFAULT_DATA_PORT, version=(4, 1),
                 multicast_group: str | None = None, transform: CaptureTransform | None = None,
                 marker_set: str = "tripod", rigid_body_id: int = 1, latency_s: float = 0.0,
                 client_timeout_s: float = 10.0, drop_probability: float = 0.0, seed: int = 0,
                 max_clients: int = MAX_CLIENTS,
                 exposure_source: Callable[[], float] | None = None):
        self.marker_source = marker_source
        self.exposure_source = exposure_source
        self.rate_hz = rate_hz
        self.address = address
        self.command_port = command_port
        self.data_port = data_port
        self.version = version
        self.multicast_group = multicast_group
        self.transform = transform
        self.marker_set = marker_set
        self.rigid_body_id = rigid_body_id
        self.latency_s = latency_s
        self.client_timeout_s = client_timeout_s
        self.drop_probability = drop_probability
        self.seed = seed
        self.max_clients = max_clients
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()
        self._paused = threading.Event()
        self._lock = threading.Lock()
        self._command_sock = self._data_sock = None
        self._clients: dict[tuple, float] = {}
        self._reset_state()

    def _reset_state(self) -> None:
        self.frames_sent = 0
        self.requests_received = 0
        self.requests_rejected = 0
        self.source_errors = 0
        self.send_errors = 0
        self.frames_withheld = 0
        self.clients_evicted = 0
        self.last_source_error: BaseException | None = None
        self.last_request_error: BaseException | None = None
        self.frame_number = 0
        self._reference = None
        self._last_packet: bytes | None = None
        self._n_markers = None

    # ------------------------------------------------------------------------- lifecycle
    def _validate(self) -> None:
        owner = "NatNetServerEmulator"
        if not callable(self.marker_source):
            raise ConfigError(f"The 'marker_source' parameter of {owner} must be callable; "
                              f"got {self.marker_source!r}")
        check_positive(self.rate_hz, "rate_hz", owner)
        latency = check_nonnegative(self.latency_s, "latency_s", owner)
        if latency >= 1.0 / self.rate_hz:
            raise ConfigError(f"The 'latency_s' parameter of {owner} must be below one frame "
                              f"period ({1.0 / self.rate_hz} s); got {self.latency_s!r}")
        check_positive(self.client_timeout_s, "client_timeout_s", owner)
        check_in_range(self.drop_probability, "drop_probability", owner, 0.0, 1.0)
        if not self.drop_probability < 1.0:
            raise ConfigError(f"The 'drop_probability' parameter of {owner} must be in [0, 1); "
                              f"got {self.drop_probability!r}")
        if isinstance(self.max_clients, bool) or not isinstance(self.max_clients, int) \
                or self.max_clients < 1:
            raise ConfigError(f"The 'max_clients' parameter of {owner} must be an integer >= 1; "
                              f"got {self.max_clients!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ConfigError(f"The 'seed' parameter of {owner} must be an integer; "
                              f"got {self.seed!r}")
        if tuple(self.version)[:2] not in SUPPORTED_VERSIONS or len(tuple(self.version)) > 4:
            raise ConfigError(f"The 'version' parameter of {owner} must be one of "
                              f"{SUPPORTED_VERSIONS}; got {self.version!r}")
        for key in ("command_port", "data_port"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 65535:
                raise ConfigError(f"The '{key}' parameter of {owner} must be an integer in "
                                  f"[0, 65535]; got {value!r}")
        for key in ("address", "multicast_group"):
            value = getattr(self, key)
            if value is None and key == "multicast_group":
                continue
            try:
                socket.inet_aton(value)
            except (OSError, TypeError) as exc:
                raise ConfigError(f"The '{key}' parameter of {owner} must be a dotted IPv4 "
                                  f"address; got {value!r}") from exc
        if self.transform is not None and not isinstance(self.transform, CaptureTransform):
            raise ConfigError(f"The 'transform' parameter of {owner} must be a CaptureTransform "
                              f"or None; got {self.transform!r}")
        if isinstance(self.rigid_body_id, bool) or not isinstance(self.rigid_body_id, int) \
                or not 0 <= self.rigid_body_id <= 0xFFFF:
            raise ConfigError(f"The 'rigid_body_id' parameter of {owner} must be an integer in "
                              f"[0, 65535]; got {self.rigid_body_id!r}")
        if not isinstance(self.marker_set, str) or not 0 < len(self.marker_set.encode()) < 256:
            raise ConfigError(f"The 'marker_set' parameter of {owner} must be a name of 1 to 255 "
                              f"bytes; got {self.marker_set!r}")

    def start(self) -> "NatNetServerEmulator":
        """Bind the sockets and start serving; the actual ports are then readable.

        Returns
        -------
        NatNetServerEmulator
            ``self``.

        Raises
        ------
        ConfigError
            Invalid parameters.
        PortInUseError
            The command or data port is taken (its ``role`` says which).
        OSError
            The address is not local.
        """
        if self._threads:
            raise ConfigError("NatNetServerEmulator.start() called twice; stop() it first")
        try:
            self._validate()
        except ConfigError:
            raise
        except ValueError as exc:  # the shared checks raise plain ValueError subclasses
            raise ConfigError(str(exc)) from exc
        self._reset_state()
        cmd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        try:
            _bind(cmd, self.address, self.command_port, "command")
            if self.multicast_group is None:
                # Unicast: frames leave from the data port, which clients check (as Motive's do).
                _bind(data, self.address, self.data_port, "data")
                data_port = data.getsockname()[1]
            else:
                # Multicast: the data port is where the receivers on this host listen (a
                # co-located client binds it, SO_REUSEADDR or not), so the sender must not hold
                # it: frames leave from an ephemeral port to (group, data_port).
                _bind(data, self.address, 0, "data")
                data_port = self.data_port or _free_udp_port(self.address)
                data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF,
                                socket.inet_aton(self.address))
                data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
                data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        except BaseException:
            cmd.close()
            data.close()
            raise
        self._command_sock, self._data_sock = cmd, data
        self.command_port = cmd.getsockname()[1]
        self.data_port = data_port
        self._stop.clear()
        self._paused.clear()
        self._t0 = time.monotonic()
        self._threads = [threading.Thread(target=self._serve_commands, name="natnet-commands",
                                          daemon=True),
                         threading.Thread(target=self._stream, name="natnet-frames",
                                          daemon=True)]
        for th in self._threads:
            th.start()
        return self

    def stop(self) -> None:
        """Stop both threads and close the sockets (ports are released); safe to call twice."""
        self._stop.set()
        for th in self._threads:
            th.join(timeout=5.0)
        self._threads = []
        for sock in (self._command_sock, self._data_sock):
            if sock is not None:
                sock.close()
        self._command_sock = self._data_sock = None
        with self._lock:
            self._clients.clear()

    def pause(self) -> None:
        """Stop sending frames (cameras lost); commands are still answered."""
        self._paused.set()

    def resume(self) -> None:
        """Send frames again; frame numbers continue where they stopped."""
        self._paused.clear()

    @property
    def running(self) -> bool:
        """Whether the server threads are running."""
        return bool(self._threads) and not self._stop.is_set()

    @property
    def paused(self) -> bool:
        """Whether streaming is paused."""
        return self._paused.is_set()

    @property
    def clients(self) -> list[tuple]:
        """Unicast clients currently sent frames, as (host, port)."""
        with self._lock:
            return list(self._clients)

    def __enter__(self) -> "NatNetServerEmulator":
        if not self._threads:
            self.start()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.stop()

    # ---------------------------------------------------------------------------- content
    @property
    def _stream_version(self) -> tuple[int, int]:
        return tuple(self.version)[:2]

    def server_info(self) -> ServerInfo:
        """What NAT_CONNECT is answered with."""
        return ServerInfo(application_name="Motive (softtripod emulator)",
                          application_version=_MOTIVE_VERSION[self._stream_version],
                          natnet_version=self._stream_version + (0, 0),
                          high_res_clock_frequency=CLOCK_FREQUENCY_HZ, data_port=self.data_port,
                          multicast=self.multicast_group is not None,
                          multicast_group=self.multicast_group or "0.0.0.0")

    def model_definitions(self) -> tuple:
        """The marker sets and rigid body streamed (marker offsets from the first frame)."""
        n = self._n_markers or 3
        names = tuple(f"Marker{i + 1}" for i in range(n))
        offsets = self._reference if self._reference is not None else np.zeros((n, 3))
        return (MarkerSetDescription(self.marker_set, names),
                MarkerSetDescription("all", tuple(f"{self.marker_set}_{m}" for m in names)),
                RigidBodyDescription(self.marker_set, self.rigid_body_id, -1, np.zeros(3),
                                     offsets, (0,) * n, names))

    def make_frame(self, markers_mm, t: float, number: int, mid_ticks: int = 0,
                   transmit_ticks: int = 0) -> FrameOfData:
        """The frame that streams robot-frame markers ``markers_mm`` ((k, 3), mm) at time ``t``.

        Parameters
        ----------
        markers_mm : array_like, shape (k, 3)
            Markers in the robot frame, mm.
        t : float
            Server time, s.
        number : int
            Frame number.
        mid_ticks, transmit_ticks : int
            Camera mid-exposure and transmit stamps, clock ticks.
        """
        markers = np.asarray(markers_mm, dtype=float)
        if markers.ndim != 2 or markers.shape[1] != 3 or len(markers) == 0:
            raise ShapeError(f"marker_source must return an array of shape (k, 3); got "
                             f"{markers.shape}")
        if not np.all(np.isfinite(markers)):
            raise ShapeError("marker_source returned NaN or inf")
        capture = (self.transform or _DEFAULT_TRANSFORM).to_capture(markers)
        centroid = capture.mean(axis=0)
        centred = capture - centroid
        if self._reference is None or len(self._reference) != len(capture):
            self._reference = centred.copy()
            self._n_markers = len(capture)
        rot = _fit_rotation(self._reference, centred)
        error = float(np.mean(np.linalg.norm(centred - self._reference @ rot.T, axis=1)))
        body = RigidBody(self.rigid_body_id, centroid, quaternion_from_matrix(rot), error, 1)
        labeled = tuple(LabeledMarker((self.rigid_body_id << 16) | (i + 1), capture[i],
                                      _MARKER_DIAMETER_M, _LABELED_PARAMS, 0.0)
                        for i in range(len(capture)))
        return FrameOfData(frame_number=number,
                           marker_sets=(MarkerSet(self.marker_set, capture),
                                        MarkerSet("all", capture)),
                           rigid_bodies=(body,), labeled_markers=labeled, timestamp_s=t,
                           stamp_camera_mid_exposure=mid_ticks,
                           stamp_data_received=mid_ticks, stamp_transmit=transmit_ticks)

    # ---------------------------------------------------------------------------- threads
    @staticmethod
    def _ticks() -> int:
        return time.monotonic_ns() // (1_000_000_000 // CLOCK_FREQUENCY_HZ)

    def _stream(self) -> None:
        period = 1.0 / self.rate_hz
        drops = np.random.default_rng(self.seed)
        k = 0
        while not self._stop.is_set():
            target = self._t0 + k * period
            now = time.monotonic()
            if target > now and self._stop.wait(target - now):
                break
            now = time.monotonic()
            k += 1
            if now - target > period:
                k = int((now - self._t0) / period) + 1  # late: skip ticks rather than bunch
            if self._paused.is_set():
                continue
            t = now - self._t0
            mid = self._ticks()
            try:
                markers = self.marker_source(t)
                if self.exposure_source is not None:
                    mid = min(mid, int(self.exposure_source() * CLOCK_FREQUENCY_HZ))
                frame = self.make_frame(markers, t, self.frame_number, mid)
            except Exception as exc:  # a broken source must not kill the server
                self.source_errors += 1
                self.last_source_error = exc
                continue
            if self.latency_s > 0.0 and self._stop.wait(self.latency_s):
                break
            if self.drop_probability > 0.0 and drops.random() < self.drop_probability:
                self.frames_withheld += 1
                self.frame_number += 1
                continue
            frame = _with_transmit(frame, self._ticks())
            payload = encode_frame(frame, self._stream_version)
            self._send_frame(encode_packet(NAT_FRAMEOFDATA, payload))
            self.frame_number += 1

    def _send_frame(self, packet: bytes) -> None:
        self._last_packet = packet
        if self.multicast_group is not None:
            targets = [(self.multicast_group, self.data_port)]
        else:
            now = time.monotonic()
            with self._lock:
                for addr in [a for a, seen in self._clients.items()
                             if now - seen > self.client_timeout_s]:
                    del self._clients[addr]
                targets = list(self._clients)
        for addr in targets:
            try:
                self._data_sock.sendto(packet, addr)
            except OSError:
                self.send_errors += 1
        self.frames_sent += 1

    def _serve_commands(self) -> None:
        sock = self._command_sock
        while not self._stop.is_set():
            ready, _, _ = select.select([sock], [], [], 0.05)
            if not ready:
                continue
            try:
                data, addr = sock.recvfrom(65536)
            except OSError:
                continue
            self.requests_received += 1
            try:
                reply = self._answer(data, addr)
            except ProtocolError:
                self.requests_rejected += 1
                continue
            except Exception as exc:  # a bug in one answer must not silence the server
                self.requests_rejected += 1
                self.last_request_error = exc
                continue
            if reply is not None:
                try:
                    sock.sendto(reply, addr)
                except OSError:
                    self.send_errors += 1
            if reply is not None and int.from_bytes(reply[:2], "little") == NAT_SERVERINFO:
                # Subscribe only once the server info is on its way: a client must never see a
                # frame before it knows the version to decode it with.
                self._register(addr)

    def _register(self, addr) -> None:
        if self.multicast_group is None:
            with self._lock:
                if addr not in self._clients and len(self._clients) >= self.max_clients:
                    # Evict the newest subscriber (dicts keep insertion order; a keep-alive only
                    # refreshes its entry's time): established clients are never displaced.
                    del self._clients[next(reversed(self._clients))]
                    self.clients_evicted += 1
                self._clients[addr] = time.monotonic()

    def _answer(self, data, addr) -> bytes | None:
        message_id, payload = decode_packet(data)
        if message_id == NAT_CONNECT:
            return encode_packet(NAT_SERVERINFO, encode_server_info(self.server_info()))
        if message_id == NAT_KEEPALIVE:
            self._register(addr)
            return None
        if message_id == NAT_REQUEST_MODELDEF:
            return encode_packet(NAT_MODELDEF, encode_model_definitions(
                self.model_definitions(), self._stream_version))
        if message_id == NAT_REQUEST_FRAMEOFDATA:
            return self._last_packet
        if message_id == NAT_DISCONNECT:
            with self._lock:
                self._clients.pop(addr, None)
            return None
        if message_id == NAT_REQUEST:
            command = bytes(payload).split(b"\0", 1)[0].decode("utf-8", errors="replace")
            if command.strip().lower() == "bitstream":
                text = "Bitstream,{}.{}".format(*self._stream_version)
                return encode_packet(NAT_RESPONSE, text.encode() + b"\0")
        self.requests_rejected += 1
        return encode_packet(NAT_UNRECOGNIZED_REQUEST)


def _with_transmit(frame: FrameOfData, transmit_ticks: int) -> FrameOfData:
    return dataclasses.replace(frame, stamp_transmit=transmit_ticks)
