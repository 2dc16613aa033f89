"""Reading the (time, P, u) columns of a recorded run for identification.

A log is a CSV file with one header line. The reader accepts the run logs written by
``RunResult.to_csv`` (the simulated loop) and the hardware loop, and hand-made files, by looking for
these columns (names are case-insensitive):

- time: ``t`` or ``t_s`` or ``time`` (s);
- position: the measured P if present (``x_meas_mm`` ... as ``RunResult.to_csv`` writes, or
  ``P_meas_x`` ...), else ``P_x`` ... or ``x``, ``y``, ``z``; an ``_mm`` suffix is allowed (mm);
- input: the applied angle if present (``u1_applied_rad`` ..., ``u_applied_1``), else ``u_1`` /
  ``u1`` / ``u1_cmd``; a ``_rad`` suffix means rad, a ``_deg`` suffix degrees (converted to rad).

Rows whose P is not finite (a dropped motion-capture frame written as NaN or empty) are skipped.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from pathlib import Path

import numpy as np

from .._io import read_text
from ..errors import DataFileError

__all__ = ["IdentificationLog", "read_log", "write_log"]

_TIME = ("t", "t_s", "time", "time_s")
# Column templates in order of preference; {a} is the axis (x, y, z) or the servo number.
_P_TEMPLATES = ("{a}_meas", "p_meas_{a}", "y_meas_{a}", "p_{a}", "{a}")
_U_TEMPLATES = ("u{a}_applied", "u_applied_{a}", "u_{a}", "u{a}", "u{a}_cmd", "u_cmd_{a}")
_AXES = (("x", "y", "z"), ("1", "2", "3"), ("0", "1", "2"))


@dataclasses.dataclass(frozen=True)
class IdentificationLog:
    """A record for identification.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Capture times, s.
    P : ndarray, shape (N, 3)
        Measured positions, mm.
    u : ndarray, shape (N, 3)
        Applied servo angles at the capture times, rad.
    source : str
        Where it was read from, and which columns.
    """

    t: np.ndarray
    P: np.ndarray
    u: np.ndarray
    source: str = ""


def _find(header: list[str], templates, axes_sets, suffixes) -> tuple[list[int], str] | None:
    lower = [h.strip().lower() for h in header]
    for template in templates:
        for axes in axes_sets:
            for suffix in suffixes:
                names = [template.format(a=a) + suffix for a in axes]
                if all(n in lower for n in names):
                    return [lower.index(n) for n in names], suffix
    return None


def read_log(path: str | Path) -> IdentificationLog:
    """Read time (s), P (mm) and u (rad) from a CSV log (see the module docstring for the columns).

    Parameters
    ----------
    path : str or Path
        The CSV file.

    Raises
    ------
    DataFileError
        A file that cannot be read as UTF-8 text (missing, a directory, unreadable, binary),
        missing columns, non-numeric cells, too few rows or non-increasing time; the message
        names the file and the line.
    """
    path = Path(path)
    text = read_text(path, DataFileError)
    try:
        rows = list(csv.reader(line for line in io.StringIO(text, newline="")
                               if not line.startswith("#")))
    except csv.Error as exc:
        raise DataFileError(f"{path}: not a CSV file: {exc}") from exc
    if not rows:
        raise DataFileError(f"{path}: empty file (a header line is needed)")
    header = rows[0]
    lower = [h.strip().lower() for h in header]
    t_col = next((lower.index(n) for n in _TIME if n in lower), None)
    p_cols = _find(header, _P_TEMPLATES, _AXES[:1], ("_mm", ""))
    u_cols = _find(header, _U_TEMPLATES, _AXES, ("_rad", "_deg", ""))
    missing = [what for what, col in (("time (t)", t_col), ("position (P_x, P_y, P_z)", p_cols),
                                      ("input (u_1, u_2, u_3)", u_cols)) if col is None]
    if missing:
        raise DataFileError(f"{path}:1: no {' and no '.join(missing)} column in the header {header!r}")
    cols = [t_col, *p_cols[0], *u_cols[0]]
    data = []
    for line_no, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        try:
            values = [float(row[c]) if row[c].strip() else math.nan for c in cols]
        except (ValueError, IndexError) as exc:
            raise DataFileError(f"{path}:{line_no}: non-numeric or missing cell ({exc})") from exc
        if not math.isfinite(values[0]) or not all(math.isfinite(v) for v in values[4:7]):
            raise DataFileError(f"{path}:{line_no}: time and input must be finite numbers")
        if all(math.isfinite(v) for v in values[1:4]):
            data.append((line_no, values))
    if len(data) < 12:
        raise DataFileError(f"{path}: {len(data)} usable rows; at least 12 are needed")
    lines = np.array([ln for ln, _ in data])
    arr = np.array([v for _, v in data])
    bad = np.flatnonzero(np.diff(arr[:, 0]) <= 0)
    if bad.size:
        raise DataFileError(f"{path}:{lines[bad[0] + 1]}: time must increase strictly; got "
                            f"{float(arr[bad[0] + 1, 0])!r} after {float(arr[bad[0], 0])!r}")
    u = arr[:, 4:7]
    if u_cols[1] == "_deg":
        u = np.deg2rad(u)
    names = ", ".join(header[c] for c in cols)
    return IdentificationLog(t=arr[:, 0], P=arr[:, 1:4], u=u, source=f"{path} ({names})")


def write_log(path: str | Path, t, P, u) -> None:
    """Write a minimal identification log: columns ``t`` (s), ``P_x..P_z`` (mm), ``u_1..u_3`` (rad).

    Parameters
    ----------
    path : str or Path
        Destination CSV file.
    t, P, u : array_like
        Times (N,), s; positions (N, 3), mm; applied angles (N, 3), rad.
    """
    t = np.asarray(t, dtype=float)
    table = np.column_stack([t, np.asarray(P, float), np.asarray(u, float)])
    header = "t,P_x,P_y,P_z,u_1,u_2,u_3"
    np.savetxt(path, table, delimiter=",", header=header, comments="", fmt="%.9g")
