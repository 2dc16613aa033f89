"""``softtripod differentiate``: estimate derivatives of every column of a CSV file.

IN.csv: a header line, a first column ``t`` (s, increasing, possibly uneven), then one column per
channel. OUT.csv: ``t`` and, for each channel ``c``, ``c``, ``c_d1``, ..., ``c_dN``; the row at
time t holds the estimates at t from the samples up to and including t (no look-ahead).
"""

from __future__ import annotations

import argparse
import csv
import io
import math
from pathlib import Path

import numpy as np

from .._io import atomic_write, check_output_file, read_text
from ..errors import ConfigError, DataFileError
from ..estimation import SCHEMES, build_differentiator, differentiate

__all__ = ["add_parser", "run", "read_signal_csv", "write_derivatives_csv"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``differentiate`` subcommand.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The top-level parser's subcommand registry (from ``add_subparsers``).

    Returns
    -------
    argparse.ArgumentParser
        The new subcommand parser, with ``func=run``.
    """
    parser = subparsers.add_parser(
        "differentiate", help="estimate derivatives of signals in a CSV file",
        description="Estimate the derivatives of every column of IN.csv (header, first column t "
                    "in s) with the paper's differentiators (4)-(7).")
    parser.add_argument("input", metavar="IN.csv", type=Path, help="signals: t, then channels")
    parser.add_argument("--out", metavar="OUT.csv", type=Path, required=True,
                        help="estimates: t, then c, c_d1, ..., c_dN per channel")
    parser.add_argument("--method", choices=("high-gain", "homd", "hosm"), default="hosm",
                        help="differentiator family (default hosm: Levant's)")
    parser.add_argument("--scheme", choices=SCHEMES, default="exact",
                        help="discretisation (default exact)")
    parser.add_argument("--order", type=int, default=2, help="number of derivatives N (default 2)")
    parser.add_argument("--L", type=float, default=None,
                        help="hosm: bound on |y^(N+1)|, units/s^(N+1)")
    parser.add_argument("--alpha", type=float, default=None, help="homd: homogeneity in (N/(N+1), 1)")
    parser.add_argument("--epsilon", type=float, default=None,
                        help="high-gain and homd: time constant, s")
    parser.add_argument("--scale", type=float, default=None,
                        help="homd: amplitude (signal units) where the injection is linear's")
    parser.add_argument("--lambdas", type=float, nargs="+", default=None,
                        help="normalised gains (N+1 numbers); each family has defaults")
    parser.add_argument("--initial-derivatives", type=float, nargs="+", default=None,
                        metavar="D",
                        help="initial estimates of the derivatives at the first sample: N numbers "
                             "(d1..dN, for every channel) or N per channel (channel by channel); "
                             "zero by default")
    parser.set_defaults(func=run)
    return parser


def read_signal_csv(path: Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Read IN.csv strictly.

    Parameters
    ----------
    path : pathlib.Path
        CSV file: header ``t,<channels>``, then one row per sample (t in s, increasing).

    Returns
    -------
    (names, t, Y)
        Channel names, times (s, shape (N,)) and samples (shape (N, channels)).

    Raises
    ------
    DataFileError
        A file that cannot be read as UTF-8 text (missing, a directory, unreadable, binary),
        a missing header, ragged rows, non-numeric or NaN cells, fewer than 2 rows or
        non-increasing time; the message names the file and line.
    """
    text = read_text(path, DataFileError)
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise DataFileError(f"{path}: not a CSV file: {exc}") from exc
    numbered = [(i + 1, [c.strip() for c in row]) for i, row in enumerate(rows)
                if row and any(c.strip() for c in row)]
    if not numbered:
        raise DataFileError(f"{path}: empty file (expected a header line 't,<channels>')")
    line, header = numbered[0]
    if _is_number(header[0]):
        raise DataFileError(f"{path} line {line}: missing header (expected 't,<channels>', got "
                            f"numbers)")
    if header[0] != "t" or len(header) < 2:
        raise DataFileError(f"{path} line {line}: the header must start with 't' and name at least "
                            f"one channel; got {','.join(header)!r}")
    names = header[1:]
    if any(not n for n in names) or len(set(names)) != len(names):
        raise DataFileError(f"{path} line {line}: channel names must be non-empty and distinct; "
                            f"got {','.join(header)!r}")
    data = np.empty((len(numbered) - 1, len(header)))
    for k, (line, row) in enumerate(numbered[1:]):
        if len(row) != len(header):
            raise DataFileError(f"{path} line {line}: {len(row)} cells, expected {len(header)}")
        for j, cell in enumerate(row):
            try:
                value = float(cell)
            except ValueError:
                raise DataFileError(f"{path} line {line}: non-numeric cell {cell!r} in column "
                                    f"'{header[j]}'") from None
            if not math.isfinite(value):
                raise DataFileError(f"{path} line {line}: {cell!r} in column '{header[j]}' "
                                    f"(values must be finite)")
            data[k, j] = value
        if k and not data[k, 0] > data[k - 1, 0]:
            raise DataFileError(f"{path} line {line}: time {float(data[k, 0])!r} is not after the previous "
                                f"row's {float(data[k - 1, 0])!r} (t must increase)")
    if data.shape[0] == 0:
        raise DataFileError(f"{path}: no data rows after the header")
    if data.shape[0] < 2:
        # one sample has no time step: a differentiator needs at least two
        raise DataFileError(f"{path}: 1 data row; at least 2 rows (two sample times) are needed")
    return names, data[:, 0], data[:, 1:]


def write_derivatives_csv(path: Path, names: list[str], t: np.ndarray, estimates: np.ndarray) -> None:
    """Write OUT.csv: t, then for each channel c: c, c_d1, ..., c_dN (full double precision).

    Parameters
    ----------
    path : pathlib.Path
        Output file, replaced atomically.
    names : list of str
        Channel names.
    t : ndarray, shape (N,)
        Sample times, s.
    estimates : ndarray, shape (N, order + 1, channels)
        Row [k, i, c]: i-th derivative of channel c at t[k] (units/s^i).

    Raises
    ------
    OutputError
        The file cannot be written (an existing one is then left as it was).
    """
    order = estimates.shape[1] - 1
    header = ["t"]
    for name in names:
        header += [name] + [f"{name}_d{i}" for i in range(1, order + 1)]
    # (N, order+1, channels) -> (N, channels, order+1) so that each channel's columns are adjacent
    table = np.column_stack((t, estimates.transpose(0, 2, 1).reshape(t.size, -1)))
    with atomic_write(path, newline="") as fh:
        fh.write(",".join(header) + "\n")
        np.savetxt(fh, table, delimiter=",", fmt="%.17g")


def _initial_derivatives(values, order: int, names: list[str]):
    """The --initial-derivatives numbers as an (order, channels) array (None: zero)."""
    if values is None:
        return None
    values = np.asarray(values, dtype=float)
    channels = len(names)
    if values.size == order:
        return np.repeat(values[:, None], channels, axis=1)
    if values.size == order * channels:
        return values.reshape(channels, order).T
    raise ConfigError(f"--initial-derivatives needs {order} numbers (one per derivative) or "
                      f"{order * channels} ({order} per channel for {', '.join(names)}); "
                      f"got {values.size}")


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def run(args: argparse.Namespace) -> int:
    """Read IN.csv, differentiate every channel, write OUT.csv.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options of :func:`add_parser` (input, out, method, scheme, order, L, alpha,
        epsilon, scale, lambdas, initial_derivatives).

    Returns
    -------
    int
        0 on success (errors raise :class:`~softtripod.errors.SofttripodError` subclasses, which
        the main turns into a one-line message and exit code 1).
    """
    check_output_file(args.out)
    names, t, Y = read_signal_csv(args.input)
    table = {"method": args.method, "order": args.order, "scheme": args.scheme}
    for key in ("L", "alpha", "epsilon", "scale", "lambdas"):
        value = getattr(args, key)
        if value is not None:
            table[key] = list(value) if key == "lambdas" else value
    dt = float(np.median(np.diff(t)))
    differentiator = build_differentiator(table, dt, path="command-line options")
    estimates = differentiate(differentiator, Y, t,
                              _initial_derivatives(args.initial_derivatives, args.order, names))
    write_derivatives_csv(args.out, names, t, estimates)
    return 0
