"""A NatNet client for the control loop: P of the tripod in the robot frame, one frame at a time.

No threads: :meth:`NatNetClient.read_frame` waits on the sockets itself (``select``), drains what
has arrived and returns the newest valid frame, so a loop paced by motion capture never acts on a
stale position. Unicast (the server sends frames to the socket that sent NAT_CONNECT, which keeps
itself registered with NAT_KEEPALIVE) and multicast (frames on the data port, group joined on the
local interface) are both supported, for NatNet 3.x and 4.x servers.

Every datagram goes through :meth:`NatNetClient.process_datagram`, which never raises on bad
input: packets from another host, frames from another port than the server's data port (unicast),
malformed, truncated, oversized or of unknown type are counted in ``packets_rejected``; frames
whose number jumps backwards or too far ahead, or whose P lies outside the workspace box or moved
faster than ``max_speed_mm_s``, are counted in ``frames_rejected``; every rejection is also
counted by reason in ``rejections``. Frames a little older than the newest one are counted in
``frames_stale`` and discarded; gaps in the frame numbers are counted in ``frames_dropped``;
frames in which the configured source is missing, untracked, non-finite or implausible are
counted in ``frames_untracked``.
"""

from __future__ import annotations

import dataclasses
import enum
import platform
import select
import socket
import struct
import sys
import time
from typing import Literal

import numpy as np

from ..._validation import check_nonnegative, check_positive
from ...errors import ConfigError, HardwareTimeout, NotResetError, ParameterError, ProtocolError
from .modeldef import MarkerSetDescription, RigidBodyDescription, decode_model_definitions
from .protocol import (DEFAULT_COMMAND_PORT, DEFAULT_DATA_PORT, MAX_PAYLOAD_BYTES, NAT_CONNECT,
                       NAT_DISCONNECT, NAT_FRAMEOFDATA, NAT_KEEPALIVE, NAT_MESSAGESTRING,
                       NAT_MODELDEF, NAT_REQUEST, NAT_REQUEST_MODELDEF, NAT_RESPONSE,
                       NAT_SERVERINFO,
                       NAT_UNRECOGNIZED_REQUEST, FrameOfData, ServerInfo, check_version,
                       decode_frame, decode_packet, decode_server_info, encode_connect,
                       encode_packet)
from .transform import CaptureTransform

__all__ = ["NatNetClientConfig", "MocapFrame", "NatNetClient", "ConnectionState",
           "MAX_FRAME_RATE_HZ", "RESYNC_FRAMES"]

#: A frame up to this many frames behind the newest is late (reordered or duplicated): discarded
#: as stale. Further behind it is rejected ("frame_jump").
_REORDER_WINDOW = 32
#: A frame may be ahead of the last accepted one by at most _REORDER_WINDOW frames plus this many
#: per second elapsed since it (the fastest OptiTrack cameras run at 1000 Hz); further ahead it is
#: rejected ("frame_jump"): one forged frame numbered 2^31 - 1 must not take the stream over.
MAX_FRAME_RATE_HZ = 1000.0
#: This many consecutive frames that follow each other but not the last accepted one are taken as
#: a restarted stream (Motive restarted): the client resynchronises on them (``resyncs``).
RESYNC_FRAMES = 10
#: Position noise allowed on top of the speed bound, mm (marker noise, rounding).
_SPEED_SLACK_MM = 1.0
#: Datagrams drained per wait, so that a flood cannot keep read_frame() from returning.
_MAX_DRAIN = 512
_RECEIVE_BUFFER_BYTES = 1 << 20
#: One byte more than the largest valid datagram, so that an oversized one is seen as such.
_RECEIVE_BYTES = MAX_PAYLOAD_BYTES + 4 + 1
#: Linux's SO_TIMESTAMPNS (= SCM_TIMESTAMPNS; 35 on every architecture but sparc/parisc/alpha,
#: where setting it fails and the client falls back to read times); Python does not export it.
_SO_TIMESTAMPNS = 35 if sys.platform.startswith("linux") and platform.machine() in (
    "x86_64", "i686", "i386", "aarch64", "armv7l", "armv6l", "riscv64", "ppc64le", "s390x") \
    else None
_TIMESPEC = struct.Struct("@qq")
_ANCILLARY_BYTES = 64
_CLIENT_VERSION = (4, 1, 0, 0)


def _has_placeholder(markers: np.ndarray) -> bool:
    """Whether a marker sits at exactly (0, 0, 0): how a missing marker may be reported. A real
    marker at the capture origin to float32 precision does not happen."""
    return bool(np.any(np.all(markers == 0.0, axis=1)))


def _check_ipv4(value, key: str) -> str:
    if not isinstance(value, str):
        raise ParameterError(f"The '{key}' parameter of NatNetClientConfig must be a dotted IPv4 "
                             f"address; got {value!r}")
    try:
        packed = socket.inet_aton(value)
    except OSError as exc:
        raise ParameterError(f"The '{key}' parameter of NatNetClientConfig must be a dotted IPv4 "
                             f"address; got {value!r}") from exc
    if socket.inet_ntoa(packed) != value:
        raise ParameterError(f"The '{key}' parameter of NatNetClientConfig must be a dotted IPv4 "
                             f"address (four decimal numbers); got {value!r}")
    return value


def _check_port(value, key: str, allow_zero: bool) -> int:
    low = 0 if allow_zero else 1
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= 65535:
        raise ParameterError(f"The '{key}' parameter of NatNetClientConfig must be an integer in "
                             f"[{low}, 65535]; got {value!r}")
    return value


@dataclasses.dataclass
class NatNetClientConfig:
    """Where the NatNet server is and what to read from its frames.

    Parameters
    ----------
    server_address : str
        The server's IPv4 address; datagrams from any other host are rejected.
    local_address : str
        The local interface's IPv4 address (sockets bind to it; multicast joins on it).
    command_port : int
        The server's command port (Motive: 1510).
    data_port : int
        The data port for multicast (Motive: 1511); 0 takes the one the server announces.
    multicast_group : str or None
        None for unicast; else the multicast group (Motive: "239.255.42.99").
    source : {"marker_set", "labeled_markers", "rigid_body"}
        Where P comes from: the centroid of the markers of marker set ``marker_set``, the
        centroid of the labeled markers of asset ``rigid_body_id``, or that rigid body's pivot.
    marker_set : str
        The marker set's name (Motive asset name).
    rigid_body_id : int
        The rigid body's streaming id (also the model id of its labeled markers).
    marker_count : int
        Markers expected in the marker set or among the labeled markers; a frame with fewer
        (occlusion) or more gives no P, since its centroid would not be P.
    transform : CaptureTransform
        Capture frame -> robot frame (capture units -> mm).
    timeout_s : float
        Longest wait, s, for the server's answer in :meth:`NatNetClient.connect`, and the default
        wait of :meth:`NatNetClient.read_frame`.
    keepalive_interval_s : float
        Unicast keep-alive period, s.
    max_abs_position_mm : float
        A P farther than this from the robot origin, mm, is treated as a corrupt frame
        (``frames_untracked``).
    workspace_min_mm, workspace_max_mm : three floats or None
        The box P must lie in, robot frame, mm (default x, z in [-100, 100], y in [-20, 120]: the
        kit's reach around its base, generously); a P outside is rejected ("outside_workspace").
        None (both) disables the check (calibration does: the transform is not known yet).
    max_speed_mm_s : float
        Fastest the robot's P can move, mm/s (the kit's: well under 1000); a frame whose P is
        farther than ``max_speed_mm_s * dt + 1 mm`` from the last accepted P is rejected
        ("too_fast"), dt being the larger of the receive-time and server-timestamp differences,
        s. 0 disables the check.
    """

    server_address: str = "127.0.0.1"
    local_address: str = "127.0.0.1"
    command_port: int = DEFAULT_COMMAND_PORT
    data_port: int = DEFAULT_DATA_PORT
    multicast_group: str | None = None
    source: Literal["marker_set", "labeled_markers", "rigid_body"] = "marker_set"
    marker_set: str = "tripod"
    rigid_body_id: int = 1
    marker_count: int = 3
    transform: CaptureTransform = dataclasses.field(default_factory=CaptureTransform)
    timeout_s: float = 1.0
    keepalive_interval_s: float = 1.0
    max_abs_position_mm: float = 10_000.0
    workspace_min_mm: tuple[float, float, float] | None = (-100.0, -20.0, -100.0)
    workspace_max_mm: tuple[float, float, float] | None = (100.0, 120.0, 100.0)
    max_speed_mm_s: float = 2000.0

    def __post_init__(self):
        owner = "NatNetClientConfig"
        _check_ipv4(self.server_address, "server_address")
        _check_ipv4(self.local_address, "local_address")
        _check_port(self.command_port, "command_port", allow_zero=False)
        _check_port(self.data_port, "data_port", allow_zero=True)
        if self.multicast_group is not None:
            _check_ipv4(self.multicast_group, "multicast_group")
            if not 224 <= int(self.multicast_group.split(".")[0]) <= 239:
                raise ParameterError(f"The 'multicast_group' parameter of {owner} must be in "
                                     f"224.0.0.0/4; got {self.multicast_group!r}")
        if self.source not in ("marker_set", "labeled_markers", "rigid_body"):
            raise ParameterError(f"The 'source' parameter of {owner} must be 'marker_set', "
                                 f"'labeled_markers' or 'rigid_body'; got {self.source!r}")
        if not isinstance(self.marker_set, str) or not self.marker_set:
            raise ParameterError(f"The 'marker_set' parameter of {owner} must be a non-empty "
                                 "string; "
                                 f"got {self.marker_set!r}")
        for key, low in (("rigid_body_id", 0), ("marker_count", 1)):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ParameterError(f"The '{key}' parameter of {owner} must be an integer >= "
                                     f"{low}; "
                                     f"got {value!r}")
        if not isinstance(self.transform, CaptureTransform):
            raise ParameterError(f"The 'transform' parameter of {owner} must be a "
                                 "CaptureTransform; "
                                 f"got {self.transform!r}")
        self.timeout_s = check_positive(self.timeout_s, "timeout_s", owner)
        self.keepalive_interval_s = check_positive(self.keepalive_interval_s,
                                                   "keepalive_interval_s", owner)
        self.max_abs_position_mm = check_positive(self.max_abs_position_mm,
                                                  "max_abs_position_mm", owner)
        self.max_speed_mm_s = check_nonnegative(self.max_speed_mm_s, "max_speed_mm_s", owner)
        box = (self.workspace_min_mm, self.workspace_max_mm)
        if (box[0] is None) != (box[1] is None):
            raise ParameterError("The 'workspace_min_mm' and 'workspace_max_mm' parameters of "
                                 f"{owner} "
                                 f"must both be set or both be None; got {box!r}")
        if box[0] is not None:
            low, high = (np.asarray(b, dtype=float) for b in box)
            if low.shape != (3,) or high.shape != (3,) or not np.all(np.isfinite([low, high])) \
                    or not np.all(low < high):
                raise ParameterError(f"The 'workspace_min_mm' and 'workspace_max_mm' parameters of "
                                     f"{owner} must be three finite mm each, min < max; got "
                                     f"{box!r}")


@dataclasses.dataclass(frozen=True)
class MocapFrame:
    """One motion-capture sample of the tripod, in the robot frame.

    Parameters
    ----------
    frame_number : int
        The server's frame counter.
    timestamp_s : float
        Server time of the frame, s (Motive: since it started streaming).
    receive_time_s : float
        ``time.monotonic()`` when the datagram was received, s.
    markers_mm : ndarray, shape (k, 3)
        Markers in the robot frame, mm (the source's markers; for a rigid-body source, the
        marker set's markers if the frame has them, else k = 0).
    P_mm : ndarray, shape (3,)
        The top point P in the robot frame, mm.
    latency_s : float or None
        Server-side latency from mid-exposure to transmission, s, when the server sends its
        high-resolution stamps and clock frequency; network delay is not included.
    P_capture : ndarray, shape (3,)
        P in the capture frame and units (Motive: m), for calibration.
    dropped_before : int
        Frames missing (by frame number) between the previous accepted frame and this one.
    """

    frame_number: int
    timestamp_s: float
    receive_time_s: float
    markers_mm: np.ndarray
    P_mm: np.ndarray
    latency_s: float | None
    P_capture: np.ndarray
    dropped_before: int = 0


class ConnectionState(enum.Enum):
    """The client's connection state."""

    CLOSED = "closed"
    CONNECTED = "connected"


class NatNetClient:
    """NatNet client: ``connect()``, then ``read_frame()`` once per control cycle, ``close()``.

    Parameters
    ----------
    config : NatNetClientConfig
        Server address, source of P and transform.

    Attributes
    ----------
    server_info : ServerInfo or None
        What the server announced in :meth:`connect`.
    version : tuple of int
        The NatNet version (major, minor) used to decode frames: the server info's, or for
        NatNet 4+ servers the one their answer to the "Bitstream" request names (Motive can be
        set to stream an older bitstream than it announces).
    model_definitions : tuple
        The server's model definitions, if it sent them during :meth:`connect` (else empty).
    frames_received, frames_dropped, frames_skipped, frames_stale, frames_untracked : int
        Valid frames accepted; frames missing by frame number; valid frames superseded by a newer
        one within one :meth:`read_frame`; late frames discarded; frames without a usable P.
    packets_rejected : int
        Datagrams discarded as foreign (another host, or for frames in unicast another port than
        the server's data port), malformed, oversized or of an unexpected type.
    frames_rejected : int
        Well-formed frames refused: frame number backwards or too far ahead, P outside the
        workspace or faster than ``max_speed_mm_s``.
    rejections : dict of str to int
        Every rejection by reason: "foreign_host", "foreign_port", "oversized", "malformed",
        "unexpected_id", "frame_jump", "outside_workspace", "too_fast".
    resyncs : int
        Restarts of the stream followed (:data:`RESYNC_FRAMES` consecutive frames).
    last_error : str or None
        Why the last datagram was rejected.

    Examples
    --------
    >>> with NatNetClient(NatNetClientConfig(command_port=port)) as client:  # doctest: +SKIP
    ...     frame = client.read_frame(0.1)
    """

    def __init__(self, config: NatNetClientConfig):
        self.config = config
        self.state = ConnectionState.CLOSED
        self.server_info: ServerInfo | None = None
        self.version: tuple[int, int] | None = None
        self.model_definitions: tuple = ()
        self._command_sock: socket.socket | None = None
        self._data_sock: socket.socket | None = None
        self._stamped: set = set()
        self._reset_counters()

    def _reset_counters(self) -> None:
        self.frames_received = 0
        self.frames_dropped = 0
        self.frames_skipped = 0
        self.frames_stale = 0
        self.frames_untracked = 0
        self.packets_rejected = 0
        self.frames_rejected = 0
        self.rejections: dict[str, int] = {}
        self.resyncs = 0
        self.last_error: str | None = None
        self._last_frame_number: int | None = None
        self._last_accept_s = 0.0        # receive time of the last accepted frame, s
        self._last_timestamp_s = 0.0     # its server timestamp, s
        self._last_P_mm: np.ndarray | None = None
        self._run_number: int | None = None  # consecutive frames off the accepted sequence
        self._run_length = 0
        self._next_keepalive = 0.0

    # ------------------------------------------------------------------------- lifecycle
    def connect(self) -> "NatNetClient":
        """Open the sockets, query the server's info, bitstream version and model definitions.

        Returns
        -------
        NatNetClient
            ``self``.

        Raises
        ------
        HardwareTimeout
            No server info within ``config.timeout_s`` s.
        ProtocolError
            The server speaks a NatNet version other than 3.x or 4.x.
        ConfigError
            The server streams by multicast and the config asks for unicast (or the reverse), or
            its model definitions lack the configured marker set or rigid body.
        OSError
            A socket cannot be opened (address not local, port in use).
        """
        if not isinstance(self.config, NatNetClientConfig):
            raise ConfigError(f"The 'config' parameter of NatNetClient must be a "
                              f"NatNetClientConfig; got {self.config!r}")
        self.close()
        self._reset_counters()
        cfg = self.config
        try:
            self._command_sock = self._open_socket((cfg.local_address, 0))
            info = self._query_server_info()
            self.version = check_version(info.natnet_version)
            self.server_info = info
            self._check_mode(info)
            if cfg.multicast_group is not None:
                port = cfg.data_port or info.data_port
                self._data_sock = self._open_socket(("", port))
                membership = socket.inet_aton(cfg.multicast_group) + socket.inet_aton(
                    cfg.local_address)
                self._data_sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                                           membership)
            if self.version[0] >= 4:
                self.version = self._query_bitstream() or self.version
            self.model_definitions = self._query_model_definitions()
        except BaseException:
            self.close()
            raise
        self.state = ConnectionState.CONNECTED
        self._check_source_defined()
        self._next_keepalive = time.monotonic() + cfg.keepalive_interval_s
        return self

    def close(self) -> None:
        """Tell a unicast server to stop sending, close the sockets; safe to call twice."""
        if self._command_sock is not None and self.state is ConnectionState.CONNECTED \
                and self.config.multicast_group is None:
            try:
                self._send(NAT_DISCONNECT)
            except OSError:
                pass
        for sock in (self._command_sock, self._data_sock):
            if sock is not None:
                sock.close()
        self._command_sock = self._data_sock = None
        self._stamped.clear()
        self.state = ConnectionState.CLOSED

    def __enter__(self) -> "NatNetClient":
        if self.state is not ConnectionState.CONNECTED:
            self.connect()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def __del__(self):
        for sock in (getattr(self, "_command_sock", None), getattr(self, "_data_sock", None)):
            if sock is not None:
                sock.close()

    # ----------------------------------------------------------------------- the loop side
    def read_frame(self, timeout_s: float | None = None) -> MocapFrame | None:
        """The newest valid frame that arrived, waiting at most ``timeout_s`` s for one.

        Parameters
        ----------
        timeout_s : float or None
            Longest wait, s (0: only what has already arrived); None uses ``config.timeout_s``.

        Returns
        -------
        MocapFrame or None
            None if no valid frame arrived in time (capture stopped, source untracked).

        Raises
        ------
        NotResetError
            Called before :meth:`connect` or after :meth:`close`.
        """
        if self.state is not ConnectionState.CONNECTED:
            raise NotResetError("NatNetClient.read_frame() called before connect()")
        wait = self.config.timeout_s if timeout_s is None else check_nonnegative(
            timeout_s, "timeout_s", "NatNetClient.read_frame")
        deadline = time.monotonic() + wait
        socks = [s for s in (self._command_sock, self._data_sock) if s is not None]
        while True:
            now = time.monotonic()
            if self.config.multicast_group is None and now >= self._next_keepalive:
                self._send_keepalive(now)
            newest = self._drain(socks)
            if newest is not None:
                return newest
            now = time.monotonic()
            if now >= deadline:
                return None
            limit = deadline - now
            if self.config.multicast_group is None:
                limit = min(limit, max(self._next_keepalive - now, 0.0))
            select.select(socks, [], [], limit)

    def _drain(self, socks) -> MocapFrame | None:
        newest = None
        for _ in range(_MAX_DRAIN):
            got = False
            for sock in socks:
                try:
                    data, addr, received = self._receive(sock)
                except (BlockingIOError, InterruptedError):
                    continue
                except OSError as exc:
                    # ICMP errors surface here on some platforms; they are not frames.
                    self.last_error = f"socket error: {exc}"
                    continue
                got = True
                frame = self.process_datagram(data, addr, received)
                if frame is not None:
                    if newest is not None:
                        self.frames_skipped += 1
                    newest = frame
            if not got:
                break
        return newest

    def process_datagram(self, data, address=None, receive_time_s: float | None = None
                         ) -> MocapFrame | None:
        """Handle one datagram as if received; return the frame it carries, if valid.

        Never raises on bad input; rejections are counted (see the class's attributes).

        Parameters
        ----------
        data : bytes-like
            The datagram.
        address : tuple (host, port) or None
            Its sender; None skips the sender check (replaying a recorded stream).
        receive_time_s : float or None
            Its ``time.monotonic()`` receive time, s; None means now.

        Returns
        -------
        MocapFrame or None
        """
        if self.version is None:
            raise NotResetError("NatNetClient.process_datagram() called before connect()")
        if address is not None and address[0] != self.config.server_address:
            return self._reject("foreign_host", f"datagram from {address[0]}, not the server")
        if len(data) > MAX_PAYLOAD_BYTES + 4:
            return self._reject("oversized", f"oversized datagram ({len(data)} bytes)")
        try:
            message_id, payload = decode_packet(data)
        except ProtocolError as exc:
            return self._reject("malformed", str(exc))
        if message_id != NAT_FRAMEOFDATA:
            if message_id in (NAT_MESSAGESTRING, NAT_RESPONSE, NAT_UNRECOGNIZED_REQUEST,
                              NAT_MODELDEF, NAT_SERVERINFO):
                return None  # server chatter, or late answers to connect()'s queries
            return self._reject("unexpected_id", f"unexpected message id {message_id}")
        source_port = self.data_source_port
        if address is not None and source_port is not None and address[1] != source_port:
            # The server sends frames from its data port: a frame from any other port of its
            # host is another program's.
            return self._reject("foreign_port", f"frame from {address[0]}:{address[1]}, not the "
                                f"server's data port {source_port}")
        try:
            frame = decode_frame(payload, self.version)
        except ProtocolError as exc:
            return self._reject("malformed", str(exc))
        received = time.monotonic() if receive_time_s is None else float(receive_time_s)
        dropped = self._sequence(frame.frame_number, received)
        if dropped is None:
            return None
        mocap = self._extract(frame, received, dropped)
        if mocap is None or not self._plausible(mocap):
            return None
        self._accept(mocap)
        return mocap

    @property
    def data_source_port(self) -> int | None:
        """The port frames must come from: unicast, the server's data port (as announced in its
        server info, else ``config.data_port``); None for multicast (any port of the server's
        host: Motive's multicast source port is not announced)."""
        if self.config.multicast_group is not None:
            return None
        info = self.server_info
        if info is not None and info.has_connection_info and info.data_port:
            return info.data_port
        return self.config.data_port or None

    def counters(self) -> dict:
        """The counters as a dict (for status lines and logs), with ``rejections`` by reason."""
        out = {k: getattr(self, k) for k in (
            "frames_received", "frames_dropped", "frames_skipped", "frames_stale",
            "frames_untracked", "packets_rejected", "frames_rejected", "resyncs")}
        out["rejections"] = dict(self.rejections)
        return out

    # --------------------------------------------------------------------------- internals
    def _reject(self, reason: str, why: str, frame: bool = False) -> None:
        if frame:
            self.frames_rejected += 1
        else:
            self.packets_rejected += 1
        self.rejections[reason] = self.rejections.get(reason, 0) + 1
        self.last_error = why
        return None

    def _sequence(self, number: int, received: float) -> int | None:
        """Frames dropped before ``number``, or None if the frame is stale or rejected.

        Nothing is committed here: a frame moves the sequence only once it is accepted.
        """
        last = self._last_frame_number
        if last is None:
            return 0
        gap = number - last
        ahead = _REORDER_WINDOW + MAX_FRAME_RATE_HZ * max(received - self._last_accept_s, 0.0)
        if 0 < gap <= ahead:
            self._run_number, self._run_length = None, 0
            return gap - 1
        if -_REORDER_WINDOW <= gap <= 0:
            self.frames_stale += 1
            return None
        # Off the sequence: a forged or replayed frame, or the first frames of a restarted stream.
        run = self._run_number
        self._run_length = self._run_length + 1 if run is not None and 0 < number - run \
            <= _REORDER_WINDOW else 1
        self._run_number = number
        if self._run_length >= RESYNC_FRAMES:
            self._run_number, self._run_length = None, 0
            self.resyncs += 1
            self._last_P_mm = None  # a new stream: its first P has nothing to be compared with
            return 0
        direction = "backwards" if gap < 0 else "ahead"
        return self._reject("frame_jump", f"frame number {number} jumps {direction} of {last}",
                            frame=True)

    def _plausible(self, frame: MocapFrame) -> bool:
        """Whether P lies in the workspace box and moved no faster than the robot can."""
        cfg = self.config
        P = frame.P_mm
        if cfg.workspace_min_mm is not None and not (
                np.all(P >= cfg.workspace_min_mm) and np.all(P <= cfg.workspace_max_mm)):
            self._reject("outside_workspace", f"frame {frame.frame_number}: P = "
                         f"{np.round(P, 1).tolist()} mm outside the workspace", frame=True)
            return False
        if cfg.max_speed_mm_s > 0 and self._last_P_mm is not None:
            dt = received_dt = frame.receive_time_s - self._last_accept_s
            stamp_dt = frame.timestamp_s - self._last_timestamp_s
            if 0.0 < stamp_dt < 60.0:  # a sane server clock; kernel stamps may bunch frames
                dt = max(received_dt, stamp_dt)
            moved = float(np.linalg.norm(P - self._last_P_mm))
            if moved > cfg.max_speed_mm_s * max(dt, 0.0) + _SPEED_SLACK_MM:
                self._reject("too_fast", f"frame {frame.frame_number}: P moved {moved:.1f} mm in "
                             f"{max(dt, 0.0) * 1e3:.1f} ms", frame=True)
                return False
        return True

    def _accept(self, frame: MocapFrame) -> None:
        self._last_frame_number = frame.frame_number
        self._last_accept_s = frame.receive_time_s
        self._last_timestamp_s = frame.timestamp_s
        self._last_P_mm = frame.P_mm
        self.frames_dropped += frame.dropped_before
        self.frames_received += 1

    def _extract(self, frame: FrameOfData, received: float, dropped: int) -> MocapFrame | None:
        cfg = self.config
        markers_capture = None
        if cfg.source == "marker_set":
            ms = frame.marker_set(cfg.marker_set)
            if ms is None or len(ms.positions) != cfg.marker_count \
                    or _has_placeholder(ms.positions):
                return self._untracked()
            markers_capture = ms.positions
            p_capture = markers_capture.mean(axis=0)
        elif cfg.source == "labeled_markers":
            own = sorted((m for m in frame.labeled_markers
                          if m.model_id == cfg.rigid_body_id and not m.occluded),
                         key=lambda m: m.marker_id)
            markers_capture = np.array([m.position for m in own]).reshape(-1, 3)
            if len(own) != cfg.marker_count or _has_placeholder(markers_capture):
                return self._untracked()
            p_capture = markers_capture.mean(axis=0)
        else:
            rb = frame.rigid_body(cfg.rigid_body_id)
            if rb is None or not rb.tracking_valid:
                return self._untracked()
            p_capture = rb.position
            ms = frame.marker_set(cfg.marker_set)
            markers_capture = ms.positions if ms is not None else np.zeros((0, 3))
        if not (np.all(np.isfinite(p_capture)) and np.all(np.isfinite(markers_capture))):
            return self._untracked()
        p_mm = cfg.transform.to_robot(p_capture)
        if not float(np.max(np.abs(p_mm))) <= cfg.max_abs_position_mm:
            return self._untracked()
        return MocapFrame(frame_number=frame.frame_number, timestamp_s=frame.timestamp_s,
                          receive_time_s=received,
                          markers_mm=cfg.transform.to_robot(markers_capture).reshape(-1, 3),
                          P_mm=p_mm, latency_s=self._latency(frame),
                          P_capture=np.array(p_capture, dtype=float), dropped_before=dropped)

    def _untracked(self) -> None:
        self.frames_untracked += 1
        return None

    def _latency(self, frame: FrameOfData) -> float | None:
        freq = self.server_info.high_res_clock_frequency if self.server_info else 0
        mid, sent = frame.stamp_camera_mid_exposure, frame.stamp_transmit
        if freq <= 0 or mid <= 0 or sent < mid:
            return None
        latency = (sent - mid) / freq
        return latency if latency < 10.0 else None

    def _receive(self, sock: socket.socket) -> tuple[bytes, tuple, float]:
        """One datagram, its sender and its arrival time on the monotonic clock, s.

        With kernel receive stamps the arrival time is when the datagram reached the socket, not
        when the loop got round to reading it: a late loop still knows how old its P is. (Linux
        switches stamping on lazily when the first stamping socket opens, and stamps at read time
        until then: the first datagrams may carry their read time.)
        """
        if sock not in self._stamped:
            data, addr = sock.recvfrom(_RECEIVE_BYTES)
            return data, addr, time.monotonic()
        data, ancillary, _, addr = sock.recvmsg(_RECEIVE_BYTES, _ANCILLARY_BYTES)
        now_mono, now_wall = time.monotonic(), time.time()
        for level, kind, payload in ancillary:
            if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS \
                    and len(payload) >= _TIMESPEC.size:
                seconds, nanoseconds = _TIMESPEC.unpack_from(payload)
                age = now_wall - (seconds + 1e-9 * nanoseconds)
                if 0.0 <= age < 60.0:  # a stepped wall clock gives a nonsense age: ignore it
                    return data, addr, now_mono - age
        return data, addr, now_mono

    def _open_socket(self, bind_to) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RECEIVE_BUFFER_BYTES)
            except OSError:
                pass  # a smaller buffer only costs frames under load
            sock.bind(bind_to)
            sock.setblocking(False)
            if _SO_TIMESTAMPNS is not None:
                try:
                    sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                    self._stamped.add(sock)
                except OSError:
                    pass  # no kernel stamps: arrival = read time
        except BaseException:
            sock.close()
            raise
        return sock

    def _send(self, message_id: int, payload: bytes = b"") -> None:
        self._command_sock.sendto(encode_packet(message_id, payload),
                                  (self.config.server_address, self.config.command_port))

    def _send_keepalive(self, now: float) -> None:
        try:
            self._send(NAT_KEEPALIVE)
        except OSError as exc:
            self.last_error = f"keep-alive failed: {exc}"
        self._next_keepalive = now + self.config.keepalive_interval_s

    def _await(self, message_id: int, deadline: float, resend) -> memoryview | None:
        """Wait for a packet ``message_id`` from the server on the command socket."""
        next_send = 0.0
        while True:
            now = time.monotonic()
            if now >= deadline:
                return None
            if now >= next_send:
                resend()
                next_send = now + 0.25  # UDP: ask again if the answer was lost
            ready, _, _ = select.select([self._command_sock], [], [],
                                        min(deadline, next_send) - now)
            if not ready:
                continue
            try:
                data, addr, _ = self._receive(self._command_sock)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                continue  # ICMP port unreachable: no server yet; keep asking until the deadline
            if addr[0] != self.config.server_address:
                self._reject("foreign_host", f"datagram from {addr[0]}, not the server")
                continue
            try:
                got_id, payload = decode_packet(data)
            except ProtocolError as exc:
                self._reject("malformed", str(exc))
                continue
            if got_id == message_id:
                return payload

    def _query_server_info(self) -> ServerInfo:
        cfg = self.config
        deadline = time.monotonic() + cfg.timeout_s
        while True:
            payload = self._await(NAT_SERVERINFO, deadline,
                                  lambda: self._send(NAT_CONNECT, encode_connect(_CLIENT_VERSION)))
            if payload is None:
                raise HardwareTimeout(
                    f"NatNetClient.connect(): no server info from {cfg.server_address}:"
                    f"{cfg.command_port} within {cfg.timeout_s} s (is the server streaming, "
                    "and are the address and command port right?)")
            try:
                return decode_server_info(payload)
            except ProtocolError as exc:
                self._reject("malformed", str(exc))

    def _query_bitstream(self) -> tuple[int, int] | None:
        """The version Motive 3+ actually streams ("Bitstream" request), which a user may have
        set below the one its server info announces; None if it does not say."""
        deadline = time.monotonic() + min(self.config.timeout_s, 0.3)
        payload = self._await(NAT_RESPONSE, deadline,
                              lambda: self._send(NAT_REQUEST, b"Bitstream\0"))
        if payload is None:
            return None
        text = bytes(payload).split(b"\0", 1)[0].decode("utf-8", errors="replace")
        name, _, value = text.partition(",")
        try:
            if name.strip().lower() == "bitstream":
                return check_version(tuple(int(v) for v in value.split(".")))
        except (ValueError, ProtocolError):
            pass
        return None

    def _query_model_definitions(self) -> tuple:
        deadline = time.monotonic() + min(self.config.timeout_s, 0.5)
        payload = self._await(NAT_MODELDEF, deadline, lambda: self._send(NAT_REQUEST_MODELDEF))
        if payload is None:
            return ()  # optional: some servers answer slowly; the frames tell the rest
        try:
            return decode_model_definitions(payload, self.version)
        except ProtocolError as exc:
            self.last_error = f"model definitions: {exc}"
            return ()

    def _check_mode(self, info: ServerInfo) -> None:
        """A unicast client of a multicast server (or the reverse) would wait forever: say so."""
        if not info.has_connection_info:
            return
        wants_multicast = self.config.multicast_group is not None
        if info.multicast and not wants_multicast:
            raise ConfigError(f"'multicast_group': the server streams by multicast to "
                              f"{info.multicast_group}:{info.data_port}; set multicast_group "
                              f"(or switch the server to unicast)")
        if wants_multicast and not info.multicast:
            raise ConfigError("'multicast_group': the server streams by unicast; remove "
                              "multicast_group (or switch the server to multicast)")

    def _check_source_defined(self) -> None:
        defs = self.model_definitions
        if not defs:
            return
        cfg = self.config
        if cfg.source == "marker_set":
            names = [d.name for d in defs if isinstance(d, MarkerSetDescription)]
            if cfg.marker_set not in names:
                self.close()
                raise ConfigError(f"'marker_set': the server streams no marker set "
                                  f"{cfg.marker_set!r}; it has {names}")
        else:
            ids = [d.id for d in defs if isinstance(d, RigidBodyDescription)]
            if cfg.rigid_body_id not in ids:
                self.close()
                raise ConfigError(f"'rigid_body_id': the server streams no rigid body "
                                  f"{cfg.rigid_body_id}; it has {ids}")
