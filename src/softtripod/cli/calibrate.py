"""``softtripod calibrate LOG.csv --out twin.toml``: fit the kit's twin to a robot log.

Fits the physical parameters of the reduced FEM tripod (Young's modulus, damping, the servo lag,
and any other numeric plant or servo key given with ``--fit``) and the rigid transform from the
log's capture frame to the model frame to a robot log (best: one recorded with ``softtripod robot
CONFIG --excite``), with ``scipy.optimize.least_squares`` (:mod:`softtripod.identification.twin`).
Prints the fit (RMS of P predicted against measured, per axis; each parameter with its standard
deviation), refuses a log that cannot identify a parameter (exit code 1, saying which and why),
and writes the twin: ``[plant]``, ``[servo]`` and ``[capture]`` tables that scenarios take with
``[plant] from = "twin.toml"`` (and ``[servo] from``) and ``softtripod emulate --kit`` takes as a
kit, plus the ``[fit]`` report. ``--validate`` scores the twin on held-out logs.
"""

from __future__ import annotations

import argparse
import json

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``calibrate`` on the ``subparsers`` of the top-level parser."""
    from ..identification.twin import DEFAULT_FIT, DEFAULT_TWIN_DT_S

    parser = subparsers.add_parser("calibrate", help="fit a kit's twin (E, damping, servo lag, "
                                                     "frame) to a robot log",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("log", help="robot log CSV (softtripod robot --excite --log LOG.csv)")
    parser.add_argument("--out", required=True, metavar="TWIN.toml", help="twin file to write")
    parser.add_argument("--fit", default=None, metavar="KEYS",
                        help="physical keys to fit, comma-separated: any numeric key of the "
                             "reduced plant's or the servo's table; a log that cannot identify "
                             "one is refused (default: "
                             f"{','.join(DEFAULT_FIT)}, each kept at its start value, with the "
                             "reason, when the log cannot identify it)")
    parser.add_argument("--noise-mm", type=float, default=None, metavar="MM",
                        help="capture noise, mm (default: estimated from the log, at least "
                             "0.02 mm, OptiTrack's marker jitter)")
    parser.add_argument("--start", metavar="KIT.toml",
                        help="start values and fixed keys from a kit or twin file's [plant] and "
                             "[servo] (default: the package's defaults)")
    parser.add_argument("--window", nargs=2, type=float, metavar=("START", "END"),
                        help="fit only the rows with START <= t < END, s")
    parser.add_argument("--validate", nargs="+", default=[], metavar="LOG.csv",
                        help="held-out robot logs of the same kit: report the twin's RMS on them")
    parser.add_argument("--dt-s", type=float, default=DEFAULT_TWIN_DT_S,
                        help=f"largest internal step of the twin, s ({DEFAULT_TWIN_DT_S})")
    parser.add_argument("--max-simulations", type=int, default=60, metavar="N",
                        help="most simulations of the log (60)")
    parser.add_argument("--json", metavar="PATH", help="also write the report as JSON")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Check every input, fit, print the report, write the twin; 0 on success.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed ``softtripod calibrate`` command line (:func:`add_parser`).
    """
    from .._io import atomic_write, check_output_file
    from ..config import dumps_toml
    from ..errors import ConfigError
    from ..hardware.kit import load_kit
    from ..identification.twin import (DEFAULT_FIT, IdentifiabilityError, calibrate_twin,
                                       predict_log, read_twin_log, twin_tables)

    check_output_file(args.out)
    if args.json:
        check_output_file(args.json, "--json")
    if not 1e-4 <= args.dt_s <= 0.02:
        raise ConfigError(f"--dt-s must be within 1e-4 and 0.02 s; got {args.dt_s!r}")
    if args.max_simulations < 5:
        raise ConfigError(f"--max-simulations must be >= 5; got {args.max_simulations!r}")
    fit_keys = list(DEFAULT_FIT) if args.fit is None else \
        [k.strip() for k in args.fit.split(",") if k.strip()]
    optional = fit_keys if args.fit is None else []
    if args.noise_mm is not None and not args.noise_mm > 0:
        raise ConfigError(f"--noise-mm must be > 0; got {args.noise_mm!r}")
    if not fit_keys:
        raise ConfigError("--fit must name at least one parameter")
    start = load_kit(args.start) if args.start else None
    plant = {k: v for k, v in (start.plant if start else {}).items()
             if k not in ("kind", "basis", "internal_dt_s", "model")}
    servo = dict(start.servo) if start else {}
    if start:
        plant["_delay_s"] = start.delay_s
    log = read_twin_log(args.log)
    held_out = [read_twin_log(path) for path in args.validate]
    if args.window:
        lo, hi = args.window
        if not lo < hi:
            raise ConfigError(f"--window must be START < END; got {lo!r} {hi!r}")
        log = log.window(lo, hi)
        if log.t.size < 100:
            raise ConfigError(f"--window {lo:g} {hi:g} keeps {log.t.size} rows; at least 100")
    try:
        fit = calibrate_twin(log, fit_keys, plant, servo, dt_s=args.dt_s,
                             max_evaluations=args.max_simulations, optional=optional,
                             noise_mm=args.noise_mm,
                             progress=lambda text: print(f"calibrate: {text}", flush=True))
    except IdentifiabilityError as exc:
        print(f"softtripod calibrate: refused: {exc}", flush=True)
        return 1
    for line in fit.report_lines():
        print(line, flush=True)
    tables = twin_tables(fit)
    validation = []
    for path, other in zip(args.validate, held_out):
        P_sim, P_meas = predict_log(other, fit)
        rms = ((P_sim - P_meas) ** 2).mean(axis=0) ** 0.5
        validation.append({"log": path, "rms_mm": [float(v) for v in rms]})
        print(f"  held-out {path}: RMS (x, y, z) " + ", ".join(f"{v:.3f}" for v in rms) + " mm",
              flush=True)
    if validation:
        tables["fit"]["validation"] = validation
    header = ("# The twin of a kit, fitted by softtripod calibrate. Use it as a scenario's\n"
              "# [plant] from = \"THIS.toml\" (and [servo] from), or softtripod emulate --plant "
              "reduced --kit THIS.toml.\n")
    with atomic_write(args.out) as fh:
        fh.write(header + dumps_toml(tables))
    if args.json:
        with atomic_write(args.json) as fh:
            fh.write(json.dumps(tables, indent=2))
    print(f"calibrate: wrote {args.out}", flush=True)
    return 0
