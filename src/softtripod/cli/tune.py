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
    parser.add_argument("--budget", type=_count, default=8,
                        help=f"trials per controller (default 8, at most {MAX_BUDGET})")
    parser.add_argument("--seeds", type=int, nargs="+", default=[11, 12],
                        help="noise seeds of each trial's runs (default 11 12)")
    parser.add_argument("--sampler-seed", type=int, default=0, help="seed of the TPE sampler (default 0)")
    parser.add_argument("--batch", type=int, default=4,
                        help="trials asked per controller and round (default 4; part of what "
                             "makes a tuning reproducible)")
    parser.add_argument("--force", action="store_true",
                        help="run past the limits (--budget above the maximum, a run over 1e7 "
                             "time steps or 2 GiB, 1e10 time steps in all)")
    add_engine_options(parser, "--jobs", default_workers=2)
    add_progress_option(parser)
    parser.set_defaults(func=run)
    return parser


#: Most trials per controller without --force: TPE's time per trial grows with the trials it
#: has seen, and 1000 trials x 2 seeds is hours of runs on a 2-core machine.
MAX_BUDGET = 1000


def _count(text: str) -> int:
    """argparse type of --budget: an integer, also written as 1e3."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer; got {text!r}") from None
    if not value.is_integer():
        raise argparse.ArgumentTypeError(f"must be an integer; got {text!r}")
    return int(value)


def _check_limits(args, scenario: dict, base_dir, n_controllers: int) -> None:
    """Refuse a budget over MAX_BUDGET or a tuning over the run limits (unless --force)."""
    from ..errors import ResourceLimitError, SofttripodError
    from ..experiments.scenario import Scenario, estimate_scenario
    from ..experiments.study.checks import MAX_STUDY_TIME_STEPS, check_local_workers

    if args.force:
        return
    if args.scheduler is None:
        check_local_workers(args.workers, flag="--jobs")
    if args.budget > MAX_BUDGET:
        raise ResourceLimitError(f"--budget {args.budget}: at most {MAX_BUDGET} trials per "
                                 f"controller; --force runs it anyway")
    try:
        estimate = estimate_scenario(Scenario.from_dict(scenario, base_dir=base_dir))
        estimate.check(hint="; --force runs it anyway")
    except SofttripodError as exc:
        raise type(exc)(f"{args.scenario}: {exc}") from exc
    runs = (args.budget + 1) * len(args.seeds) * n_controllers
    if runs * estimate.time_steps > MAX_STUDY_TIME_STEPS:
        raise ResourceLimitError(f"--budget {args.budget}: {runs:,} runs of "
                                 f"{estimate.time_steps:.3g} time steps (limit "
                                 f"{MAX_STUDY_TIME_STEPS:.3g} in all); --force runs it anyway")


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

    from .._io import check_output_file

    check_workers(args, "--jobs")
    check_output_file(args.out)   # before the tuning, not after it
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
    _check_limits(args, scenario, scenario_path.resolve().parent, len(names))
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
