"""``softtripod sweep STUDY.toml --out DIR``: a robustness study on a Dask cluster.

Runs every scenario x controller x design point x seed of the study file on a local cluster
(``--workers N``, default the machine's cores) or an existing one (``--scheduler ADDRESS``) and
writes ``DIR/results.parquet`` (one row per run: every factor, every metric, the error of a
failed run), ``DIR/report.md`` and ``DIR/report.html`` (figures in ``DIR/figures``). Running the
same command again resumes: finished runs are skipped. ``--quick`` applies the study's [quick]
overrides (fewer points and seeds, shorter runs).
"""

from __future__ import annotations

import argparse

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
    add_engine_options(parser)
    add_progress_option(parser)
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the study; print the counts and where the report is; returns 0.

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
                   quick=args.quick, show_progress=not args.no_progress)
    table = result.table
    failed = int(table["error"].notna().sum())
    print(f"{len(table)} runs ({result.ran} now, {result.skipped} from before, {failed} failed) "
          f"in {result.wall_s:.0f} s")
    print(f"results: {result.out_dir / 'results.parquet'}")
    print(f"report: {result.out_dir / 'report.md'}")
    return 0
