"""The live view: a page on loopback that plots a :class:`~softtripod.hardware.live_feed.LiveFeed`.

``softtripod robot ... --live`` and ``softtripod emulate --live`` start a :class:`LiveServer`: one
HTTP/WebSocket port (the `websockets` library, the ``live`` extra) serving the page at ``/`` (its
plots are drawn on canvases by the page itself: no JavaScript library) and the feed's new rows at
``/stream``, pushed ``update_hz`` times a second (default 25) to every open page. The server runs
in its own threads and only reads the feed, which the control loop writes without a lock
(:mod:`softtripod.hardware.live_feed`): a slow page loses rows, the loop never waits.

It binds to a loopback address unless ``allow_remote`` is given: the page shows the robot's
state to whoever can reach the port, and it takes no password.
"""

from __future__ import annotations

import errno
import http
import importlib.resources
import ipaddress
import json
import socket
import threading
import time

import numpy as np

from ..errors import ConfigError, PortInUseError

__all__ = ["LiveServer", "DEFAULT_LIVE_PORT", "check_live_address"]

#: Default port of the live view (``--live-port``).
DEFAULT_LIVE_PORT = 8765
#: Most pages served at once (each costs a thread and a JSON encoding per update).
MAX_VIEWERS = 8
#: Rows sent to a page that (re)connects: the last 10 s at 120 Hz.
_BACKLOG_ROWS = 1200
#: Most rows per push: a new page's backlog goes in chunks, so that no push holds the
#: interpreter lock long enough to delay the control loop (about 1 ms at most on a loaded machine).
_ROWS_PER_PUSH = 60


def check_live_address(host: str, allow_remote: bool) -> str:
    """The address the live view may bind to.

    Parameters
    ----------
    host : str
        An IPv4 or IPv6 address, or ``localhost``.
    allow_remote : bool
        Accept a non-loopback address (the page is then visible on the network).

    Raises
    ------
    ConfigError
        ``host`` is not an address, or not a loopback one without ``allow_remote``.
    """
    name = "127.0.0.1" if host == "localhost" else host
    try:
        address = ipaddress.ip_address(name)
    except ValueError as exc:
        raise ConfigError(f"--live-host must be an IP address or 'localhost'; got {host!r}") from exc
    if not address.is_loopback and not allow_remote:
        raise ConfigError(f"--live-host {host} is not a loopback address: the live view would be "
                          "readable from the network, without a password; add "
                          "--live-allow-remote to serve it there anyway")
    return name


def _page() -> bytes:
    return importlib.resources.files("softtripod.viz").joinpath("live_page.html").read_bytes()


def _websockets():
    try:
        from websockets.sync.server import serve
    except ImportError as exc:
        raise ConfigError("--live needs the 'websockets' package: pip install "
                          "'softtripod[live]'") from exc
    return serve


class LiveServer:
    """Serve the live page and a feed's rows on one loopback port.

    Parameters
    ----------
    feed : LiveFeed
        What to plot (read only).
    host : str
        Address to bind (loopback unless ``allow_remote``).
    port : int
        TCP port (default :data:`DEFAULT_LIVE_PORT`; 0 = a free one, readable after start).
    title : str
        The page's heading.
    update_hz : float
        Pushes per second to each page, Hz (the page redraws at each).
    allow_remote : bool
        Accept a non-loopback ``host``.

    Attributes
    ----------
    viewers_served : int
        Pages that connected to the stream.
    updates_sent : int
        Updates pushed to all pages.
    """

    def __init__(self, feed, host: str = "127.0.0.1", port: int = DEFAULT_LIVE_PORT,
                 title: str = "softtripod live", update_hz: float = 25.0,
                 allow_remote: bool = False):
        self.feed = feed
        self.host = check_live_address(host, allow_remote)
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ConfigError(f"--live-port must be an integer in [0, 65535]; got {port!r}")
        if not 1.0 <= float(update_hz) <= 200.0:
            raise ConfigError(f"The 'update_hz' parameter of LiveServer must be in [1, 200] Hz; "
                              f"got {update_hz!r}")
        self.port = port
        self.title = title
        self.update_hz = float(update_hz)
        self.viewers_served = 0
        self.updates_sent = 0
        self._server = None
        self._thread = None
        self._stop = threading.Event()
        self._viewers = threading.BoundedSemaphore(MAX_VIEWERS)
        self._page = _page()

    @property
    def url(self) -> str:
        """The page's address."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def start(self) -> "LiveServer":
        """Bind the port and serve in a background thread; returns self.

        Raises
        ------
        ConfigError
            ``websockets`` is not installed.
        PortInUseError
            The port is taken (``role = "live"``).
        """
        serve = _websockets()
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # TIME_WAIT only
            sock.bind((self.host, self.port))
            sock.listen(16)
        except OSError as exc:
            sock.close()
            if exc.errno == errno.EADDRINUSE:
                raise PortInUseError(f"live view port {self.host}:{self.port} is already in use",
                                     port=self.port, role="live") from exc
            raise ConfigError(f"cannot serve the live view on {self.host}:{self.port}: "
                              f"{exc}") from exc
        self.port = sock.getsockname()[1]
        self._stop.clear()
        self._server = serve(self._handle, sock=sock, process_request=self._http,
                             compression=None, max_size=2 ** 16)
        self._thread = threading.Thread(target=self._server.serve_forever, name="live-view",
                                        daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Close the port and end every page's stream (idempotent)."""
        self._stop.set()
        if self._server is not None:
            self._server.shutdown()
            self._server = None
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    def __enter__(self) -> "LiveServer":
        return self.start()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.stop()

    # ------------------------------------------------------------------ requests
    def _http(self, connection, request):
        """Plain HTTP: the page at ``/``; ``/stream`` goes on to the WebSocket handler."""
        path = request.path.split("?", 1)[0]
        if path == "/stream":
            return None
        if path not in ("/", "/index.html"):
            return connection.respond(http.HTTPStatus.NOT_FOUND, "not found\n")
        response = connection.respond(http.HTTPStatus.OK, "")
        response.body = self._page
        del response.headers["Content-Type"]
        del response.headers["Content-Length"]
        response.headers["Content-Type"] = "text/html; charset=utf-8"
        response.headers["Content-Length"] = str(len(self._page))
        response.headers["Cache-Control"] = "no-store"
        return response

    def _handle(self, connection) -> None:
        """One page: the columns, then the feed's new rows every 1/update_hz s until it closes."""
        from websockets.exceptions import ConnectionClosed

        if not self._viewers.acquire(blocking=False):
            connection.close(1013, "too many viewers")
            return
        try:
            self.viewers_served += 1
            connection.send(json.dumps({"type": "hello", "title": self.title,
                                        "columns": list(self.feed.columns)}))
            since = max(0, self.feed.written - _BACKLOG_ROWS)
            period = 1.0 / self.update_hz
            next_update = time.monotonic()
            # An absolute schedule: a late push (a loaded machine) does not slow the next ones.
            while not self._stop.wait(max(0.0, next_update - time.monotonic())):
                next_update += period
                if next_update < time.monotonic() - period:
                    next_update = time.monotonic()  # far behind: do not burst to catch up
                # the backlog's rows wait their turn; beyond it, what was overwritten is dropped
                since, rows = self.feed.read(since, limit=_BACKLOG_ROWS, max_rows=_ROWS_PER_PUSH)
                connection.send(_rows_message(rows))
                self.updates_sent += 1
        except ConnectionClosed:
            pass
        finally:
            self._viewers.release()


def _rows_message(rows: np.ndarray) -> str:
    """``{"type": "rows", "rows": [[...], ...]}`` with NaN as null (JSON has no NaN)."""
    text = json.dumps(np.round(rows, 4).tolist())
    return '{"type": "rows", "rows": ' + text.replace("NaN", "null").replace(
        "-Infinity", "null").replace("Infinity", "null") + "}"
