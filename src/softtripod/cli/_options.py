"""Option blocks shared by several subcommands (one definition, the same flags and help)."""

from __future__ import annotations

import argparse

__all__ = ["add_progress_option", "add_experiments_option", "add_engine_options", "check_workers"]


def add_progress_option(parser: argparse.ArgumentParser) -> None:
    """``--no-progress``: no progress bar.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument("--no-progress", action="store_true", help="do not show the progress bar")


def add_experiments_option(parser: argparse.ArgumentParser, flag: str, help_text: str) -> None:
    """``flag EXPERIMENT ...``: a subset of the paper's experiments (dest ``experiments``).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    flag : str
        The option's name (``--only``, ``--experiments``).
    help_text : str
        Its help, before the list of experiments.
    """
    from ..experiments.manifest import EXPERIMENTS

    parser.add_argument(flag, nargs="+", choices=EXPERIMENTS, metavar="EXPERIMENT",
                        dest="experiments", help=f"{help_text}: {', '.join(EXPERIMENTS)}")


def add_engine_options(parser: argparse.ArgumentParser, workers_flag: str = "--workers",
                       default_workers: int | None = None) -> None:
    """``--scheduler ADDRESS`` and the local cluster's worker count (dest ``workers``).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    workers_flag : str
        The worker option's name (``--workers``; ``reproduce`` keeps ``--jobs``).
    default_workers : int, optional
        Its default (None: the machine's cores).
    """
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None, type=_scheduler_address,
                        help="run on an existing Dask cluster (e.g. tcp://host:8786) instead of a "
                             "local one")
    default = "the machine's cores" if default_workers is None else str(default_workers)
    parser.add_argument(workers_flag, type=int, default=default_workers, dest="workers",
                        metavar="N", help=f"worker processes of the local cluster (default {default})")


def _scheduler_address(text: str) -> str:
    """argparse type of ``--scheduler``: a malformed address is a usage error (exit 2)."""
    from ..errors import ParameterError
    from ..experiments.engine import check_scheduler_address

    try:
        return check_scheduler_address(text)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def check_workers(args: argparse.Namespace, flag: str = "--workers") -> None:
    """Refuse a worker count below 1 (ConfigError naming ``flag``).

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments with ``workers``.
    flag : str
        The option's name, for the message.
    """
    from ..errors import ConfigError

    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"{flag} must be >= 1; got {args.workers}")
