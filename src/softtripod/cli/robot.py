"""``softtripod robot CONFIG.toml``: run a controller on the real (or emulated) robot.

The controller runs paced by motion-capture frames (or a timer), with a live status line on
stderr (rate, jitter, error), a crash-safe CSV log (one flushed row per cycle) and a clean stop on
SIGINT/SIGTERM or after ``--duration``: the servos end at the configured safe pose, and the summary says
whether that pose was actually written. Nothing is written (log or summary) before the servo port,
the motion capture and the output paths have been checked. Exit code 0 for a run stopped by
``--duration`` or a signal with the safe pose sent, 1 otherwise. The file's
tables are described in :mod:`softtripod.hardware.config`; ``--serial`` and the NatNet options
override its endpoints (handy with the JSON line of ``softtripod emulate``). ``--live`` serves a
page on loopback (``--live-port``, default 8765) that plots the run as it goes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from .. import scenarios
from ._live import add_live_arguments, check_live_arguments, start_live_view

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``robot`` on the ``subparsers`` of the top-level parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The top-level parser's subcommand registry.
    """
    parser = subparsers.add_parser("robot", help="run a controller on a real (or emulated) robot",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("config", type=scenarios.resolve,
                        help="robot TOML file ([servo], [mocap], [loop], [controller], ...), or a "
                             "shipped one (robot/kit.toml, robot/megapi.toml)")
    parser.add_argument("--serial", metavar="ENDPOINT", help="override [servo].endpoint")
    parser.add_argument("--natnet", metavar="JSON",
                        help="override [mocap] address and ports with the 'natnet' object printed "
                             "by softtripod emulate (or the whole JSON line)")
    parser.add_argument("--log", metavar="CSV", help="override [loop].log_path")
    parser.add_argument("--duration", type=float, metavar="S", help="override [loop].duration_s")
    parser.add_argument("--quiet", action="store_true", help="no status line")
    parser.add_argument("--summary", metavar="JSON", help="write the run's summary as JSON")
    parser.add_argument("--calibrate", action="store_true",
                        help="instead of running the controller, visit the [calibration] poses, fit "
                             "the capture -> robot transform and print it as [mocap.transform]")
    parser.add_argument("--excite", action="store_true",
                        help="instead of the controller, play the calibration excitation (hold, "
                             "steps, multi-sines about the rest pose; ~17 s) open loop and log it "
                             "for softtripod calibrate")
    parser.add_argument("--excite-scale", type=float, default=1.0, metavar="F",
                        help="scale the excitation's amplitudes (steps and sines; default 1)")
    add_live_arguments(parser, "P and P_r per axis, the servo angles (degrees and board bytes), "
                               "d-hat and the loop's period and compute time")
    parser.set_defaults(func=run)
    return parser


def _with_overrides(config, args):
    from ..errors import ConfigError

    changes = {}
    if args.serial:
        changes["servo"] = dataclasses.replace(config.servo, endpoint=args.serial)
    if args.natnet:
        try:
            info = json.loads(args.natnet)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"--natnet must be JSON; got {args.natnet!r}") from exc
        info = info.get("natnet", info) if isinstance(info, dict) else None
        if not isinstance(info, dict) or not {"address", "command_port", "data_port"} <= set(info):
            raise ConfigError("--natnet must hold 'address', 'command_port' and 'data_port'")
        mocap = dict(config.mocap)
        mocap.update(server_address=info["address"], local_address=info["address"],
                     command_port=info["command_port"], data_port=info["data_port"])
        # The object describes the server entirely: without a group it streams by unicast.
        mocap["multicast_group"] = info.get("multicast_group") or None
        changes["mocap"] = mocap
    return dataclasses.replace(config, **changes) if changes else config


def _json_safe(value):
    """NaN (no samples) becomes null, so that the summary is strict JSON."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, float) and value != value:
        return None
    return value


def run(args: argparse.Namespace) -> int:
    """Load the file, run the loop until it stops, print the summary.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of :func:`add_parser`.

    Returns
    -------
    int
        0 when the run stopped on ``--duration`` or a signal and the safe pose was sent; 1 when
        it stopped on a fault (capture loss, servo link, silent board) or the safe pose could not
        be written.
    """
    from ..errors import DataFileError
    from ..hardware.config import load_robot_config
    from ..hardware.robot_log import check_log_path
    from ..hardware.robot_loop import FAILED_STOPS, run_robot

    config = _with_overrides(load_robot_config(args.config), args)
    if args.summary:
        check_log_path(args.summary)
    check_live_arguments(args)
    if args.calibrate:
        from ..hardware.calibration import calibrate_robot, transform_toml

        print(transform_toml(calibrate_robot(config)), end="", flush=True)
        return 0
    player, duration = None, args.duration
    if args.excite:
        from ..cli._excite import excitation_player

        player, duration = excitation_player(config, args.excite_scale, args.duration)
    feed = server = None
    if args.live and not args.calibrate:
        from ..hardware.live_feed import LiveFeed

        from ..errors import ConfigError, PortInUseError

        feed = LiveFeed()
        try:
            server = start_live_view(args, feed, f"softtripod robot {args.config}")
        except PortInUseError as exc:
            raise ConfigError(f"{exc}; choose another with --live-port (0 = any free "
                              "port)") from exc
    try:
        summary = run_robot(config, status_stream=None if args.quiet else sys.stderr,
                            log_path=args.log, duration_s=duration, live_feed=feed,
                            controller=player)
    finally:
        if server is not None:
            server.stop()
    report = _json_safe(dataclasses.asdict(summary))
    print(json.dumps(report), flush=True)
    if args.summary:
        try:
            with open(args.summary, "w", encoding="utf-8") as fh:
                json.dump(report, fh, indent=2)
        except OSError as exc:
            raise DataFileError(f"{args.summary}: cannot write the summary: {exc}") from exc
    failed = summary.stop_reason in FAILED_STOPS or not summary.safe_pose_sent
    return 1 if failed else 0
