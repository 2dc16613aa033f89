"""The ``--live`` flags of ``robot`` and ``emulate``: a live view of the run in a browser.

:func:`add_live_arguments` registers ``--live``, ``--live-host``, ``--live-port`` and
``--live-allow-remote``; :func:`check_live_arguments` validates them before the command touches
anything; :func:`start_live_view` binds the port (a taken port fails at once, naming the flag) and
says on stderr where the page is.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["add_live_arguments", "check_live_arguments", "start_live_view"]


def add_live_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    """Register the live-view flags on ``parser``; ``what`` says what the page plots."""
    from ..viz.live_server import DEFAULT_LIVE_PORT

    group = parser.add_argument_group("live view (needs the 'live' extra: pip install "
                                      "'softtripod[live]')")
    group.add_argument("--live", action="store_true",
                       help=f"serve a page that plots {what}, updated 25 times a second, at "
                            f"http://127.0.0.1:{DEFAULT_LIVE_PORT}/ (see --live-port)")
    group.add_argument("--live-port", type=int, default=DEFAULT_LIVE_PORT, metavar="PORT",
                       help=f"TCP port of the live view (default {DEFAULT_LIVE_PORT}; 0 = a free "
                            "port, printed on stderr)")
    group.add_argument("--live-host", default="127.0.0.1", metavar="ADDR",
                       help="address the live view binds to (default 127.0.0.1; a non-loopback "
                            "address needs --live-allow-remote)")
    group.add_argument("--live-allow-remote", action="store_true",
                       help="allow a non-loopback --live-host: the page (no password) is then "
                            "readable from the network")


def check_live_arguments(args: argparse.Namespace) -> None:
    """Refuse bad live-view flags before anything starts.

    Raises
    ------
    ConfigError
        A non-loopback ``--live-host`` without ``--live-allow-remote``, a port out of range, or
        ``websockets`` missing.
    """
    if not args.live:
        return
    from ..errors import ConfigError
    from ..viz.live_server import _websockets, check_live_address

    check_live_address(args.live_host, args.live_allow_remote)
    if not 0 <= args.live_port <= 65535:
        raise ConfigError(f"--live-port must be in [0, 65535]; got {args.live_port}")
    _websockets()


def start_live_view(args: argparse.Namespace, feed, title: str):
    """Start the live view of ``feed`` if ``--live`` was given; returns the server or None.

    Raises
    ------
    PortInUseError
        The port is taken (``role = "live"``: the flag is ``--live-port``).
    ConfigError
        The port cannot be bound.
    """
    if not args.live:
        return None
    from ..viz.live_server import LiveServer

    server = LiveServer(feed, host=args.live_host, port=args.live_port, title=title,
                        allow_remote=args.live_allow_remote)
    server.start()
    print(f"live view: {server.url}", file=sys.stderr, flush=True)
    return server
