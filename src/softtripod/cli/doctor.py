"""``softtripod doctor [CONFIG.toml]``: bring a kit up: find the board, the capture and the wiring.

Finds the servo board by its USB identity (or uses ``--serial`` / ``[servo] endpoint``), asks the
NatNet server for its version and marker sets, reads a few frames, then moves each servo a few
degrees up and back and compares how P moves with the kit's model: swapped plugs, reversed
servos, dead servos and wrong gains or capture frames each get one line saying what to fix
(:mod:`softtripod.hardware.doctor`). Takes a few seconds; the servos end at the safe pose. Exit
code 0 when nothing needs fixing, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json

from .. import scenarios

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``doctor`` on the ``subparsers`` of the top-level parser."""
    parser = subparsers.add_parser("doctor", help="bring-up check: servo board, motion capture, "
                                                  "servo wiring",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("config", nargs="?", default="robot/kit.toml", type=scenarios.resolve,
                        help="robot TOML file (default the shipped robot/kit.toml)")
    parser.add_argument("--serial", metavar="ENDPOINT",
                        help="servo board endpoint (default [servo].endpoint, else found by USB id)")
    parser.add_argument("--natnet", metavar="JSON",
                        help="NatNet address and ports: the JSON line of softtripod emulate")
    parser.add_argument("--probe-deg", type=float, default=6.0,
                        help="how far each servo moves up from the rest pose, degrees (6)")
    parser.add_argument("--no-move", action="store_true", help="check board and capture only")
    parser.add_argument("--json", metavar="PATH", help="also write the report as JSON")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the checks, print one line per finding; 0 when all are ok.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``softtripod doctor`` command line (:func:`add_parser`).
    """
    from .._io import atomic_write, check_output_file
    from ..errors import ConfigError
    from ..hardware.config import load_robot_config
    from ..hardware.doctor import run_doctor
    from .robot import _with_overrides

    if not 0.5 <= args.probe_deg <= 20.0:
        raise ConfigError(f"--probe-deg must be within 0.5 and 20 degrees; got {args.probe_deg!r}")
    if args.json:
        check_output_file(args.json, "--json")
    args.calibrate = False
    config = _with_overrides(load_robot_config(args.config), args)
    report = run_doctor(config, probe_deg=args.probe_deg, move=not args.no_move)
    for finding in report.findings:
        print(finding.line(), flush=True)
    verdict = "nothing to fix" if report.ok else \
        f"{sum(not f.ok for f in report.findings)} thing(s) to fix"
    print(f"doctor: {verdict} ({report.duration_s:.1f} s)", flush=True)
    if args.json:
        with atomic_write(args.json) as fh:
            fh.write(json.dumps(report.to_dict(), indent=2))
    return 0 if report.ok else 1
