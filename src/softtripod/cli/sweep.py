"""``softtripod sweep STUDY.toml --out DIR``: a robustness study on a Dask cluster.

Runs every scenario x controller x design point x seed of the study file on a local cluster
(``--workers N``, default the machine's cores) or an existing one (``--scheduler ADDRESS``) and
writes ``DIR/results.parquet`` (one row per run: every factor, every metric, the error of a
failed run), ``DIR/report.md`` and ``DIR/report.html`` (figures in ``DIR/figures``). Running the
same command again resumes: finished runs are skipped. ``--quick`` applies the study's [quick]
overrides (fewer points and seeds, shorter runs).

Everything is checked before the first run: the study, every run's scenario, controller and
files, the runs' and the whole study's time and memory (``--force`` lifts these limits), and
``--out`` (a directory of another study is refused unless ``--force``). Runs the engine lost (a
scheduler or all workers gone) are "not run", never failed: the exit status is 0 only when every
run of the study has a result, else 1, and the same command runs the missing ones.
"""

from __future__ import annotations

import argparse
import sys

from ._options import add_engine_options, add_progress_option, check_workers

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``sweep`` on the ``subparsers`` of the top-level parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The top-level parser's subcommand registry.
    """
    parser = subparsers.add_parser("sweep", help="run a robustness study (scenarios x controllers "
                                   "x factors x seeds) on a Dask cluster",
                                   description=__doc__.split("\n\n")[0])
    from .. import scenarios

    parser.add_argument("study", metavar="STUDY.toml", type=scenarios.resolve,
                        help="study file, or a shipped one (studies/robustness.toml, "
                             "studies/robustness_fem.toml)")
    parser.add_argument("--out", required=True, help="output directory (re-use it to resume)")
    parser.add_argument("--quick", action="store_true",
                        help="the study's [quick] variant: fewer points and seeds, shorter runs")
    parser.add_argument("--force", action="store_true",
                        help="run past the size and resource limits (1e5 runs, 1e7 time steps "
                             "or 2 GiB per run, 1e10 time steps in all, 4 local workers per "
                             "core) and into an --out holding another study")
    add_engine_options(parser)
    add_progress_option(parser)
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the study; print the counts and where the report is; returns 0 when every run has a
    result, 1 when the engine lost some (they run on the next resume).

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of :func:`add_parser`.
    """
    from .._io import check_output_dir
    from ..experiments.study import sweep

    check_workers(args)
    check_output_dir(args.out)
    result = sweep(args.study, args.out, scheduler=args.scheduler, workers=args.workers,
                   quick=args.quick, show_progress=not args.no_progress, force=args.force)
    table = result.table
    failed = int(table["error"].notna().sum())
    print(f"{len(table)} runs ({result.ran} now, {result.skipped} from before, {failed} failed) "
          f"in {result.wall_s:.0f} s")
    print(f"results: {result.out_dir / 'results.parquet'}")
    print(f"report: {result.out_dir / 'report.md'}")
    if not result.complete:
        print(f"softtripod sweep: error: {result.not_run} of {result.not_run + len(table)} runs "
              f"not run: {result.engine_failure or 'the engine lost them'}; run the same "
              f"command again to run them", file=sys.stderr)
        return 1
    return 0
