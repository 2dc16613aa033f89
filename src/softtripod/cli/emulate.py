"""``softtripod emulate``: a virtual robot (servo board + simulated plant + OptiTrack NatNet server).

The first line printed on stdout is one JSON object saying where to connect::

    {"serial": ENDPOINT, "natnet": {"address": ..., "command_port": ..., "data_port": ...}}

(ENDPOINT: a pty path or a ``socket://`` URL). The servo board speaks the kit's or the MegaPi's
protocol and feeds the commanded angles into the plant; the NatNet server streams the plant's three
markers as marker set ``tripod`` and rigid body 1 (metres, Motive's y-up frame). It runs until
SIGINT/SIGTERM (exit 0) or ``--duration``; a port in use is one line on stderr naming the port and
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

__all__ = ["add_parser", "run"]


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
    parser.add_argument("--multicast", metavar="GROUP", default=None,
                        help="stream frames to this multicast group (Motive: 239.255.42.99) "
                             "instead of unicast")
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
_PORT_FLAGS = {"command": "--command-port", "data": "--data-port", "serial": "--serial"}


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
        0 after SIGINT/SIGTERM or ``--duration``; 2 when a port is in use (one line on stderr
        naming the port and the flag that changes it).
    """
    from ..errors import PortInUseError
    from ..hardware.config import ServoDriverConfig
    from ..hardware.emulated_robot import EmulatedRobot, build_emulated_plant

    endpoint = _serial_endpoint(args.serial)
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

        servo_model = ServoModel(kit.servo_config(resolution_rad=0.0))
    emulated = EmulatedRobot(plant, servo=servo, serial_endpoint=endpoint,
                             servo_model=servo_model, wiring=wiring,
                             transform=kit.capture_transform() if args.kit else None,
                             natnet_address=args.address, command_port=args.command_port,
                             data_port=args.data_port, rate_hz=args.rate_hz, version=version,
                             latency_s=args.latency_s, dt_s=dt, multicast_group=args.multicast)
    try:
        emulated.start()
    except PortInUseError as exc:
        print(f"softtripod emulate: error: {exc}; choose another with {_PORT_FLAGS[exc.role]} "
              "(0 = any free port)", file=sys.stderr)
        return 2
    except OSError as exc:
        raise ConfigError(f"cannot open the emulator's endpoints on {args.address} ({exc}); "
                          "check --address") from exc
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        _serve(emulated, stop, args.duration)
    finally:
        emulated.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


def _serve(emulated, stop: threading.Event, duration_s: float | None) -> None:
    """Print the endpoints, then a status line every 5 s until ``stop`` or ``duration_s`` (s)."""
    print(json.dumps(emulated.endpoints()), flush=True)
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
