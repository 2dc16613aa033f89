"""``softtripod reproduce --out DIR``: run the paper's experiments and write the report.

Writes ``DIR/report.md`` and ``DIR/report.html`` (figures in ``DIR/figures``), ``DIR/metrics.json``
(experiment -> controller -> metric), each run's log in ``DIR/runs/<experiment>/<controller>.csv``,
the excitation log and the identified model. ``--quick`` runs the reduced version (coarse mesh,
shorter runs, fewer controller variants). The runs go to a local Dask cluster of ``--jobs``
workers (1: all in this process), or to an existing cluster with ``--scheduler ADDRESS``.
"""

from __future__ import annotations

import argparse

from ._options import add_engine_options, add_experiments_option, add_progress_option, check_workers

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``reproduce`` on the ``subparsers`` of the top-level parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The top-level parser's subcommand registry.
    """
    from ..experiments.manifest import DEFAULT_MANIFEST

    parser = subparsers.add_parser("reproduce", help="run the paper's experiments and write a report",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--quick", action="store_true",
                        help="reduced run: coarse mesh, shorter runs, fewer variants (a few minutes)")
    parser.add_argument("--manifest", default=str(DEFAULT_MANIFEST),
                        help="reproduction manifest (default: the shipped paper/reproduce.toml)")
    add_engine_options(parser, "--jobs", default_workers=2)
    add_experiments_option(parser, "--only", "run only these experiments")
    add_progress_option(parser)
    parser.add_argument("--plant", choices=("fem", "reduced"), default=None,
                        help="plant kind of every experiment (default: each scenario's)")
    parser.add_argument("--force", action="store_true",
                        help="run even when a scenario's estimate exceeds the limits (1e7 time "
                             "steps, 2 GiB of memory; docs/simulation.md)")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the reproduction; print where the report is and the claims' verdicts; returns 0.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of :func:`add_parser`.
    """
    from .._io import check_output_dir
    from ..experiments.claims import evaluate_claims
    from ..experiments.report import fmt
    from ..experiments.reproduce import reproduce

    check_workers(args, "--jobs")
    check_output_dir(args.out)
    rep = reproduce(args.out, quick=args.quick, manifest_path=args.manifest, jobs=args.workers,
                    show_progress=not args.no_progress, experiments=args.experiments,
                    force=args.force, plant_kind=args.plant, scheduler=args.scheduler)
    for result in evaluate_claims(rep.runs or rep.metrics):   # the report's rule (claims.py)
        iv = result.interval
        ci = f"[{fmt(iv['low'])}, {fmt(iv['high'])}]".replace("[-, -]", "[no CI]") if iv else ""
        sign = ">=" if result.claim.at_least else "<="
        print(f"{result.claim.key:>18}: median {fmt(iv.get('median') if iv else None):>8} {ci:<18} "
              f"(bound {sign} {fmt(result.claim.bound)}, {result.within}/{result.n} within) "
              f"{result.verdict}")
    print(f"report: {rep.out_dir / 'report.md'} ({rep.wall_s:.0f} s)")
    return 0
