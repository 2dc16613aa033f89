"""``softtripod simulate SCENARIO.toml --out DIR``: run one scenario in closed loop.

Writes ``DIR/log.csv`` (the run's record, units in the header), ``DIR/metrics.json`` (the metrics
and the run's facts) and ``DIR/*.png`` (P against the reference, errors, servo angles, d-hat),
each atomically. Before running, the run's time steps and memory are estimated from the scenario
and a run over the limits (:data:`~softtripod.simulation.runner.MAX_TIME_STEPS`,
:data:`~softtripod.simulation.runner.MAX_RUN_BYTES`) is refused unless ``--force`` is given.
"""

from __future__ import annotations

import json
from pathlib import Path

from .. import scenarios
from .._io import atomic_path, atomic_write, check_output_dir
from ..errors import ConfigError, ResourceLimitError

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> None:
    """Register the ``simulate`` subcommand.

    Parameters
    ----------
    subparsers : argparse subparsers action
        From :func:`softtripod.cli.main.build_parser`.
    """
    parser = subparsers.add_parser("simulate", help="run one scenario (TOML) in closed loop",
                                   description=__doc__.splitlines()[0])
    parser.add_argument("scenario", type=scenarios.resolve,
                        help="scenario TOML file, or a shipped one (examples/step_y.toml, ...)")
    parser.add_argument("--out", type=Path, required=True, help="output directory (created)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="override run.duration_s (s)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    parser.add_argument("--progress", action="store_true", help="show a progress bar (stderr)")
    parser.add_argument("--force", action="store_true",
                        help="run even when the estimate exceeds the limits (1e7 time steps, "
                             "2 GiB of memory; docs/simulation.md)")
    parser.set_defaults(func=run)


def _json_meta(meta: dict) -> dict:
    out = {}
    for key, value in meta.items():
        if isinstance(value, tuple):
            value = list(value)
        try:
            json.dumps(value, allow_nan=False)
        except (TypeError, ValueError):
            value = str(value)
        out[key] = value
    return out


def run(args) -> int:
    """Run the scenario named by ``args.scenario`` and write the outputs to ``args.out``.

    Parameters
    ----------
    args : argparse.Namespace
        ``scenario``, ``out``, ``duration``, ``no_plots``, ``progress``, ``force``.

    Returns
    -------
    int
        0 on success (errors raise ``SofttripodError`` subclasses).
    """
    import dataclasses

    import math

    from ..experiments.scenario import estimate_scenario, load_scenario, run_scenario, scenario_metrics

    check_output_dir(args.out)
    scenario = load_scenario(args.scenario)
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise ConfigError(f"--duration must be > 0 (s); got {args.duration!r}")
        scenario.run = dataclasses.replace(scenario.run, duration_s=float(args.duration))
    estimate = estimate_scenario(scenario)
    if not args.force:
        try:
            estimate.check(hint="; --force runs it anyway")
        except ResourceLimitError as exc:
            raise ResourceLimitError(f"{args.scenario}: {exc}") from exc
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out: cannot create {str(args.out)!r} ({exc})") from exc
    progress, bar = None, None
    if args.progress:
        from .._progress import progress_bar
        bar = progress_bar(total=scenario.run.duration_s, unit="s", desc=scenario.name,
                   bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s simulated [{elapsed}]")

        def progress(done_s: float, total_s: float) -> None:
            bar.update(done_s - bar.n)    # update, not refresh: throttled off a terminal
    try:
        result = run_scenario(scenario, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    with atomic_path(args.out / "log.csv") as tmp:
        result.to_csv(tmp)
    metrics = scenario_metrics(result)
    with atomic_write(args.out / "metrics.json") as fh:
        json.dump({"scenario": scenario.name, "metrics": metrics, "run": _json_meta(result.meta)},
                  fh, indent=2, allow_nan=False)
        fh.write("\n")
    if not args.no_plots:
        from ..viz.timeplots import save_all
        save_all(result, args.out, band_mm=scenario.metrics.band_mm)
    shown = ", ".join(f"{k}={v:.3g}" for k, v in metrics.items() if v is not None)
    print(f"{scenario.name}: {len(result)} controller updates; {shown}; wrote {args.out}")
    return 0
