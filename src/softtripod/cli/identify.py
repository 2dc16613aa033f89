"""``softtripod identify LOG.csv --out MODEL.toml``: least squares for [A_v, A_p, B] from a recorded run.

The log needs a time column, the measured P and the applied servo angles (see
:mod:`softtripod.identification.logs`). P' and P'' come from the chosen differentiator (HOMD by
default, as in the paper's Section VII-B-1). The model file holds ``[model]`` (readable by
``NominalModel.load`` and by scenario files' ``[model]``) and the ``[fit]`` report; the report is also
printed, with the paper's printed model (and any ``--compare`` model file, e.g. the FEM-condensed
one) scored on the same record for comparison.
"""

from __future__ import annotations

import argparse
import json

from .._io import atomic_write, check_output_file
from ..config import load_toml
from ..errors import ConfigError

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``identify`` on the ``subparsers`` of the top-level parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The top-level parser's subcommand registry.
    """
    from ..identification import DERIVATIVE_METHODS

    parser = subparsers.add_parser("identify", help="identify the nominal model (A_v, A_p, B) from a log",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("log", help="CSV log with t (s), P (mm) and applied u (rad or _deg) columns")
    parser.add_argument("--out", required=True, help="model TOML to write ([model] and [fit])")
    parser.add_argument("--method", choices=DERIVATIVE_METHODS, default=None,
                        help="differentiator for P' and P'' (default: the --differentiator file's "
                             "method, else homd as in the paper)")
    parser.add_argument("--differentiator", metavar="TOML",
                        help="TOML file whose [differentiator] table sets the differentiator: every "
                             "key is checked (method must agree with --method, order must be 2); "
                             "other tables are ignored, so a scenario file will do")
    parser.add_argument("--skip", type=float, default=0.5, metavar="S",
                        help="seconds discarded at the start while the differentiator converges (0.5)")
    parser.add_argument("--holdout", type=float, default=0.3, metavar="F",
                        help="fraction of samples at the end held out for the reported R^2 (0.3)")
    parser.add_argument("--compare", nargs="+", default=[], metavar="MODEL.toml",
                        help="other model files (e.g. a FEM-condensed model) to score on the same record")
    parser.add_argument("--json", metavar="PATH", help="also write the fit report as JSON")
    parser.set_defaults(func=run)
    return parser


def _differentiator(args: argparse.Namespace) -> tuple[str, dict | None]:
    """The method and the extra keys of the differentiator, from --method and --differentiator."""
    from ..identification import DERIVATIVE_METHODS

    method = args.method or "homd"
    if not args.differentiator:
        return method, None
    path = args.differentiator
    table = load_toml(path).get("differentiator")
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: missing table [differentiator]")
    table = dict(table)
    given = table.pop("method", None)
    if given is not None:
        if given not in DERIVATIVE_METHODS:
            raise ConfigError(f"{path}: 'differentiator.method' must be one of "
                              f"{', '.join(DERIVATIVE_METHODS)}; got {given!r}")
        if args.method is not None and args.method != given:
            raise ConfigError(f"--method {args.method} conflicts with differentiator.method = "
                              f"{given!r} in {path}; give the method once")
        method = given
    if "order" in table:
        order = table.pop("order")
        if isinstance(order, bool) or order != 2:
            raise ConfigError(f"{path}: 'differentiator.order' must be 2 (identification needs "
                              f"P''); got {order!r}")
    return method, table


def _config_error(exc: Exception, where: str) -> ConfigError:
    return exc if isinstance(exc, ConfigError) else ConfigError(f"{where}: {exc}")


def run(args: argparse.Namespace) -> int:
    """Identify, write the model and print the fit report; returns 0.

    Every input file is read and checked, and every output path checked, before anything is
    written; the model and the JSON report are then written atomically.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of :func:`add_parser`.
    """
    from ..identification import compare_models, estimate_derivatives, identify, read_log
    from ..model import NominalModel

    check_output_file(args.out)
    if args.json:
        check_output_file(args.json, "--json")
    method, table = _differentiator(args)
    others = [(path, NominalModel.load(path)) for path in args.compare]
    log = read_log(args.log)
    try:
        # first, alone: an error here is the differentiator's, and the message names its source
        D = estimate_derivatives(log.t, log.P, method, table)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{args.differentiator or f'--method {method}'}: {exc}") from exc
    try:
        result = identify(log.t, log.P, log.u, method=method, differentiator=table,
                          skip_s=args.skip, holdout_fraction=args.holdout)
    except (TypeError, ValueError) as exc:
        raise _config_error(exc, "identify") from exc
    keep = log.t >= log.t[0] + args.skip
    models = {"identified": result.model, "paper": NominalModel.paper()}
    for path, other in others:
        models[other.name if other.name not in models else str(path)] = other
    comparison = compare_models(models, "identified", D[keep], log.u[keep])
    report = json.dumps({"fit": result.to_dict(), "comparison": comparison}, indent=2) + "\n"
    result.save(args.out)
    if args.json:
        with atomic_write(args.json) as fh:
            fh.write(report)
    print(f"log: {log.source}")
    print(result.summary())
    for label, summary in comparison.items():
        r2 = ", ".join(f"{v:.3f}" for v in summary["r2_record"])
        print(f"{label:>10}: R^2 of P'' on the whole record (x, y, z) {r2}; "
              f"largest pole real part {summary['max_pole_real_1_s']:+.3g} 1/s; cond(B) "
              f"{summary['condition_B']:.3g}")
    print(f"model written to {args.out}" + (f", report to {args.json}" if args.json else ""))
    return 0
