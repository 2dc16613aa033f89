"""``softtripod tune SCENARIO.toml --out tuned.toml``: tune controllers on a step scenario.

Every controller variant (a ``[controllers.<name>]`` table of ``--from``, default the reproduction
manifest's) is tuned with the same optimiser (Optuna TPE, seeded), the same budget of trials and
the same cost (ITAE + saturation + chatter, docs/experiments.md "Tuning") on the scenario's step,
each trial averaged over the ``--seeds`` noise seeds. The tuned tables are written as TOML that a
scenario or robot config loads with ``[controller] from = "tuned.toml"``, ``use = "<name>"``.
"""

from __future__ import annotations

import argparse

from ._options import add_engine_options, add_progress_option, check_workers

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``tune`` on the ``subparsers`` of the top-level parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The top-level parser's subcommand registry.
    """
    from .. import scenarios
    from ..experiments.manifest import DEFAULT_MANIFEST

    parser = subparsers.add_parser("tune", help="tune controllers on a step scenario (TOML)",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", type=scenarios.resolve,
                        help="the tuning scenario (a step reference), or a shipped one "
                             "(paper/step_y.toml)")
    parser.add_argument("--out", required=True, help="tuned-parameters TOML to write")
    parser.add_argument("--from", dest="source", default=str(DEFAULT_MANIFEST),
                        help="file with the [controllers.<name>] tables to start from "
                             "(default: the shipped paper/reproduce.toml)")
    parser.add_argument("--controllers", nargs="+", metavar="NAME",
                        help="tune only these variants (default: every table of --from)")
    parser.add_argument("--budget", type=int, default=8, help="trials per controller (default 8)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[11, 12],
                        help="noise seeds of each trial's runs (default 11 12)")
    parser.add_argument("--sampler-seed", type=int, default=0, help="seed of the TPE sampler (default 0)")
    parser.add_argument("--batch", type=int, default=4,
                        help="trials asked per controller and round (default 4; part of what "
                             "makes a tuning reproducible)")
    add_engine_options(parser, "--jobs", default_workers=2)
    add_progress_option(parser)
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Tune, write ``--out`` and print each controller's best and starting cost; returns 0.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of :func:`add_parser`.
    """
    import contextlib
    from pathlib import Path

    from .._progress import progress_bar
    from ..config import load_toml
    from ..errors import ConfigError
    from ..experiments.engine import engine_for
    from ..experiments.report import fmt
    from ..experiments.tuning import tune_controllers
    from ..tuned import save_tuned

    check_workers(args, "--jobs")
    scenario_path = Path(args.scenario)
    scenario = load_toml(scenario_path)
    scenario.setdefault("name", scenario_path.stem)
    tables = load_toml(args.source).get("controllers")
    if not isinstance(tables, dict) or not tables:
        raise ConfigError(f"{args.source}: no [controllers.<name>] tables to tune")
    names = args.controllers or list(tables)
    missing = [n for n in names if n not in tables]
    if missing:
        raise ConfigError(f"--controllers: {args.source} has no [controllers.{missing[0]}] "
                          f"(it has {', '.join(tables)})")
    bar = progress_bar(total=None, desc="tuning", unit="run", disable=args.no_progress)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.refresh()

    with contextlib.ExitStack() as stack:
        engine = engine_for(args.workers, args.scheduler)
        if engine is not None:
            engine = stack.enter_context(engine)

        def map_fn(fn, items):
            items = list(items)
            out = list(map(fn, items)) if engine is None else engine.map(fn, items)
            bar.update(len(out))
            return out

        try:
            tuning = tune_controllers(scenario, scenario_path.resolve().parent,
                                      {n: tables[n] for n in names}, args.budget, args.seeds,
                                      args.sampler_seed, args.batch, map_fn=map_fn,
                                      progress=progress)
        finally:
            bar.close()
    save_tuned(tuning.to_toml_dict(), args.out)
    for name, t in tuning.controllers.items():
        print(f"{name:>26}: cost {fmt(t.cost)} mm s^2 (start {fmt(t.initial_cost)}) "
              + ", ".join(f"{k} = {fmt(v)}" for k, v in t.params.items()))
    print(f"tuned parameters: {args.out}")
    return 0
