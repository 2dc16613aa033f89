"""``softtripod emulate``: a virtual robot (servo board + simulated plant + OptiTrack NatNet server).

The first line printed on stdout is one JSON object saying where to connect::

    {"serial": ENDPOINT, "natnet": {"address": ..., "command_port": ..., "data_port": ...,
                                    "multicast_group": "239.255.42.99"}}

(ENDPOINT: a pty path or a ``socket://`` URL; no ``multicast_group`` with ``--unicast``). Frames
are streamed by multicast as Motive's default is, from an ephemeral port, so that a client on the
same host (ours or a third party's) binds the data port itself; ``--unicast`` sends them to each
connected client instead. The servo board speaks the kit's or the MegaPi's
protocol and feeds the commanded angles into the plant; the NatNet server streams the plant's three
markers as marker set ``tripod`` and rigid body 1 (metres, Motive's y-up frame). It runs until
SIGINT (exit 130), SIGTERM (exit 143) or ``--duration`` (exit 0); a port in use is one line on stderr naming the port and
the flag that moves it, exit code 2. ``softtripod robot CONFIG.toml`` with the endpoint and
ports in its ``[servo]`` and ``[mocap]`` tables then runs end to end on one machine.
"""

from __future__ import annotations

import argparse
import json

from ..errors import ConfigError
import signal
import sys
import threading
import time

from .. import scenarios
from ._live import add_live_arguments, check_live_arguments, start_live_view

__all__ = ["add_parser", "run"]

#: Motive's default multicast group.
MOTIVE_MULTICAST_GROUP = "239.255.42.99"


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``emulate`` on the ``subparsers`` of the top-level parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The top-level parser's subcommand registry.
    """
    parser = subparsers.add_parser("emulate", help="run a virtual robot: servo board and motion capture",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("--plant", choices=("nominal", "fem", "reduced"), default="nominal",
                        help="simulated robot (default nominal: a damped 3 Hz tripod-like model)")
    parser.add_argument("--protocol", choices=("kit", "megapi"), default="kit",
                        help="servo-board protocol (default kit)")
    parser.add_argument("--serial", default="pty", metavar="pty|PORT",
                        help="servo link: 'pty' (default) or a TCP port on 127.0.0.1 (0 = free port)")
    parser.add_argument("--config", metavar="ROBOT.toml", type=scenarios.resolve,
                        help="take the servo mapping (offset_deg, sign, slots, protocol) from this "
                             "robot file's [servo] table")
    parser.add_argument("--address", default="127.0.0.1", help="NatNet address (default 127.0.0.1)")
    parser.add_argument("--command-port", type=int, default=1510,
                        help="NatNet command port (default 1510; 0 = free port)")
    parser.add_argument("--data-port", type=int, default=1511,
                        help="NatNet data port (default 1511; 0 = free port)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--multicast", metavar="GROUP", default=MOTIVE_MULTICAST_GROUP,
                      help="multicast group frames are streamed to, as Motive's default "
                           f"(default {MOTIVE_MULTICAST_GROUP}); the data port stays free for "
                           "clients on this host")
    mode.add_argument("--unicast", action="store_true",
                      help="stream frames by unicast to each client that connects, from the "
                           "data port, instead of multicast")
    parser.add_argument("--rate-hz", type=float, default=120.0, help="capture frame rate, Hz (120)")
    parser.add_argument("--latency-s", type=float, default=0.0,
                        help="capture latency the server simulates, s (0)")
    parser.add_argument("--natnet-version", default="4.1", help="NatNet version streamed (4.1)")
    parser.add_argument("--no-mismatch", action="store_true",
                        help="nominal plant exactly the synthetic model (default: mismatched)")
    parser.add_argument("--kit", metavar="KIT.toml",
                        help="a synthetic kit (or a twin from softtripod calibrate): its [plant] "
                             "keys, [servo] model, [capture] frame and [wiring] (see "
                             "docs/hardware.md); needs --plant fem or reduced for [plant]")
    parser.add_argument("--wiring", metavar="C1,C2,C3", default=None,
                        help="miswire the kit: board channel i drives arm |Ci|, reversed when "
                             "negative (e.g. 2,1,-3: servos 1 and 2 swapped, 3 reversed)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after S seconds (default: until SIGINT/SIGTERM)")
    add_live_arguments(parser, "the plant's true P, the servo angles it holds and the board "
                               "bytes it received")
    parser.set_defaults(func=run)
    return parser


def _serial_endpoint(text: str):
    from ..errors import ConfigError

    if text == "pty":
        return "pty"
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise ConfigError(f"--serial must be 'pty' or a TCP port 0..65535; got {text!r}")
    return port


#: The command-line flag that moves each endpoint an emulator binds (PortInUseError.role).
_PORT_FLAGS = {"command": "--command-port", "data": "--data-port", "serial": "--serial",
               "live": "--live-port"}


def _servo_table(path: str, protocol: str):
    """The ``[servo]`` table of the robot file ``path``; every error names the file."""
    import dataclasses

    from ..config import load_config
    from ..hardware.config import ServoDriverConfig

    servo = load_config(path, ServoDriverConfig, table="servo")
    return dataclasses.replace(servo, protocol=protocol)


def _kit(args):
    """The --kit file (an empty description without one); its [plant] needs a FEM plant."""
    from ..hardware.kit import KitDescription, load_kit

    if not args.kit:
        return KitDescription()
    kit = load_kit(args.kit)
    kind = kit.plant.get("kind")
    if kit.plant and args.plant == "nominal":
        raise ConfigError(f"--kit {args.kit} has a [plant] table: give --plant reduced or fem")
    if kind is not None and kind != args.plant:
        raise ConfigError(f"--kit {args.kit} is a plant.kind = {kind!r} kit; give --plant {kind}")
    return kit


def run(args: argparse.Namespace) -> int:
    """Start the virtual robot, print its endpoints as JSON, serve until stopped.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of :func:`add_parser`.

    Returns
    -------
    int
        0 after ``--duration``, 130 after SIGINT, 143 after SIGTERM (the servers stopped cleanly
        either way); 2 when a port is in use (one line on stderr
        naming the port and the flag that changes it).
    """
    from ..errors import PortInUseError
    from ..hardware.config import ServoDriverConfig
    from ..hardware.emulated_robot import EmulatedRobot, build_emulated_plant

    endpoint = _serial_endpoint(args.serial)
    check_live_arguments(args)
    try:
        version = tuple(int(v) for v in args.natnet_version.split("."))
    except ValueError as exc:
        raise ConfigError(f"--natnet-version must look like 4.1; got {args.natnet_version!r}") from exc
    servo = ServoDriverConfig(protocol=args.protocol)
    if args.config:
        servo = _servo_table(args.config, args.protocol)
    from ..hardware.kit import parse_wiring

    kit = _kit(args)
    wiring = parse_wiring(args.wiring) if args.wiring else kit.wiring
    plant, dt = build_emulated_plant(args.plant, mismatch=not args.no_mismatch,
                                     table=kit.plant)
    servo_model = None
    if kit.servo:
        from ..simulation.servo import ServoModel

        servo_model = ServoModel(kit.servo_config({"resolution_rad": 0.0}))
    emulated = EmulatedRobot(plant, servo=servo, serial_endpoint=endpoint,
                             servo_model=servo_model, wiring=wiring,
                             transform=kit.capture_transform() if args.kit else None,
                             natnet_address=args.address, command_port=args.command_port,
                             data_port=args.data_port, rate_hz=args.rate_hz, version=version,
                             latency_s=args.latency_s, dt_s=dt,
                             multicast_group=None if args.unicast else args.multicast,
                             exposure_stamps=bool(args.kit))
    try:
        emulated.start()
    except PortInUseError as exc:
        print(f"softtripod emulate: error: {exc}; choose another with {_PORT_FLAGS[exc.role]} "
              "(0 = any free port)", file=sys.stderr)
        return 2
    except OSError as exc:
        hint = "" if args.unicast else " (or stream by --unicast, if this host refuses multicast)"
        raise ConfigError(f"cannot open the emulator's endpoints on {args.address} ({exc}); "
                          f"check --address{hint}") from exc
    feed = server = sampler = None
    stop = threading.Event()
    if args.live:
        from ..hardware.live_feed import LiveFeed

        feed = LiveFeed()
        try:
            server = start_live_view(args, feed, "softtripod emulate")
        except PortInUseError as exc:
            emulated.stop()
            print(f"softtripod emulate: error: {exc}; choose another with --live-port "
                  "(0 = any free port)", file=sys.stderr)
            return 2
        except BaseException:
            emulated.stop()
            raise
        sampler = threading.Thread(target=_sample, args=(emulated, feed, stop, args.rate_hz),
                                   name="live-sampler", daemon=True)
        sampler.start()
    received = []

    def _on_signal(signum, _frame):
        received.append(signum)
        stop.set()

    previous = {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        _serve(emulated, stop, args.duration, live_url=server.url if server else None)
    finally:
        stop.set()
        if sampler is not None:
            sampler.join(timeout=2.0)
        if server is not None:
            server.stop()
        emulated.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if received:
        # The shell's convention, as every other command: 130 after Ctrl-C, 143 after SIGTERM.
        print("softtripod emulate: " + ("interrupted" if received[0] == signal.SIGINT
                                        else "terminated"), file=sys.stderr, flush=True)
        return 128 + int(received[0])
    return 0


def _sample(emulated, feed, stop: threading.Event, rate_hz: float) -> None:
    """Feed the live view the plant's true P, the angles its servos hold and the board degrees
    received, at the capture rate (Hz, at most 200) until ``stop``."""
    import numpy as np

    period = 1.0 / min(float(rate_hz), 200.0)
    start = last = time.monotonic()
    k = 0
    while not stop.wait(max(0.0, start + k * period - time.monotonic())):
        k += 1
        now = time.monotonic()
        board = emulated.board.last_deg
        feed.publish(now - start, emulated.robot.position, None, emulated.robot.applied_rad,
                     None if board is None else np.asarray(board, dtype=float), None,
                     now - last if k > 1 else float("nan"), float("nan"))
        last = now


def _serve(emulated, stop: threading.Event, duration_s: float | None,
           live_url: str | None = None) -> None:
    """Print the endpoints, then a status line every 5 s until ``stop`` or ``duration_s`` (s)."""
    endpoints = emulated.endpoints()
    if live_url is not None:
        endpoints["live"] = live_url
    print(json.dumps(endpoints), flush=True)
    start = time.monotonic()
    next_report = start + 5.0
    reported = False
    while not stop.wait(0.1):
        now = time.monotonic()
        if duration_s is not None and now - start >= duration_s:
            break
        if now >= next_report:
            next_report = now + 5.0
            P = emulated.robot.position
            print(f"emulate: {now - start:6.1f} s, P = ({P[0]:.2f}, {P[1]:.2f}, {P[2]:.2f}) mm, "
                  f"{emulated.board.frames_received} servo frames, "
                  f"{emulated.natnet.frames_sent} capture frames, "
                  f"{len(emulated.natnet.clients)} capture clients, "
                  f"lag {emulated.robot.lag_s:.2f} s", file=sys.stderr, flush=True)
        if emulated.robot.error is not None and not reported:
            reported = True
            print(f"emulate: the plant stopped: {emulated.robot.error}; its markers are "
                  "frozen", file=sys.stderr, flush=True)
