"""The ``softtripod`` command line: one subcommand per module of :mod:`softtripod.cli`.

Each subcommand module defines ``add_parser(subparsers)`` (which registers its parser and sets
``func``) and is imported only when its command runs, so that ``softtripod --help`` is fast.

Errors raised on purpose (:class:`~softtripod.errors.SofttripodError`) become one line on stderr;
so do file-system errors that name a file, UnicodeDecodeError and MemoryError. Anything else is a bug and keeps its
traceback. SIGTERM is turned into :class:`Terminated` (a ``KeyboardInterrupt``) so that, as for
Ctrl-C, ``finally`` blocks run and temporary output files are removed.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading

from .._io import read_failure
from ..errors import SofttripodError

__all__ = ["main", "COMMANDS", "EXIT_CODES", "Terminated"]

#: Exit status -> meaning (also in ``softtripod --help``).
EXIT_CODES = {
    0: "success",
    1: "error reported by the command (bad input file or value, unwritable output, failed run)",
    2: "usage error (unknown option, missing argument; from argparse)",
    130: "interrupted by SIGINT (Ctrl-C)",
    143: "terminated by SIGTERM",
}


class Terminated(KeyboardInterrupt):
    """Raised in the main thread on SIGTERM, so that cleanup runs as for Ctrl-C."""


def _on_sigterm(signum, frame):
    # A second SIGTERM during the cleanup then kills at once, as the default would.
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    raise Terminated()

#: subcommand -> (module, one-line help)
COMMANDS = {
    "differentiate": ("softtripod.cli.differentiate", "estimate derivatives of signals in a CSV file"),
    "simulate": ("softtripod.cli.simulate", "run one scenario (TOML) in closed loop"),
    "identify": ("softtripod.cli.identify", "identify the nominal model (A_v, A_p, B) from a log"),
    "reproduce": ("softtripod.cli.reproduce", "run the paper's experiments and write a report"),
    "render": ("softtripod.cli.render", "draw the FEM tripod (PNG) or animate a run (GIF)"),
    "emulate": ("softtripod.cli.emulate", "run a virtual robot: servo board and motion capture"),
    "robot": ("softtripod.cli.robot", "run a controller on a real (or emulated) robot"),
    "doctor": ("softtripod.cli.doctor", "bring-up check: servo board, motion capture, servo wiring"),
    "calibrate": ("softtripod.cli.calibrate", "fit a kit's twin (E, damping, servo lag, frame) to a robot log"),
    "reduce": ("softtripod.cli.reduce", "build the reduced-order FEM tripod and its validation report"),
    "sweep": ("softtripod.cli.sweep", "run a robustness study (scenarios x controllers x factors x seeds)"),
    "tune": ("softtripod.cli.tune", "tune controllers on a step scenario (same optimiser, budget, cost)"),
    "learn": ("softtripod.cli.learn", "train an RL policy on the tripod env and score it"),
}


def build_parser(argv_command: str | None = None) -> argparse.ArgumentParser:
    """The top-level parser; only the named command's module is imported."""
    epilog = "exit status:\n" + "\n".join(f"  {code:<4} {text}" for code, text in EXIT_CODES.items())
    parser = argparse.ArgumentParser(prog="softtripod", description="Simulate, identify and control the soft tripod robot.",
                                     epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)
    from .. import __version__
    parser.add_argument("--version", action="version", version=f"softtripod {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        if name == argv_command:
            importlib.import_module(module).add_parser(sub)
        else:
            sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the process exit code (see :data:`EXIT_CODES`).

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name (default: ``sys.argv[1:]``).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    try:   # the command's module (numpy, scipy, ...) is imported here: Ctrl-C may come now
        parser = build_parser(command if command in COMMANDS else None)
    except KeyboardInterrupt:
        print(f"softtripod {command or ''}".rstrip() + ": interrupted", file=sys.stderr)
        return 130
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return _run(args)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _run(args: argparse.Namespace) -> int:
    prefix = f"softtripod {args.command}"
    try:
        return int(args.func(args) or 0)
    except SofttripodError as exc:
        print(f"{prefix}: error: {exc}", file=sys.stderr)
        return 1
    except Terminated:
        print(f"{prefix}: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"{prefix}: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print(f"{prefix}: error: out of memory", file=sys.stderr)
        return 1
    except UnicodeDecodeError as exc:
        # Every reader of the package names its file (softtripod._io.read_text); this is the net
        # for a text file read elsewhere.
        print(f"{prefix}: error: a file is not UTF-8 text ({exc})", file=sys.stderr)
        return 1
    except OSError as exc:
        # A file the command could not read or write, not converted where it was opened: still
        # one line. OSErrors naming no file (sockets, processes) may be bugs: traceback.
        if exc.filename is None:
            raise
        print(f"{prefix}: error: {exc.filename}: {read_failure(exc)}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
