"""The crash-safe CSV log of the real-time loop: one row per cycle, flushed as it is written.

Each row is written with one ``write`` call and flushed (``os.fsync`` is not called: it would cost
milliseconds per row; a process crash loses nothing that was flushed, a power cut may lose the
kernel's buffer). An abrupt stop therefore loses at most the row being written.
Columns (units in the names): ``cycle, event, t_s, frame, P_{x,y,z}_mm, ref_{x,y,z}_mm,
u_cmd_{1,2,3}_rad`` (controller output), ``u_sent_{1,2,3}_rad`` (after the driver's limits and
floor to whole board degrees: the angle the servos hold), ``u_applied_{1,2,3}_rad`` (replica
estimate at the capture time), ``error_mm``,
``compute_us``, ``period_ms``. ``event`` is "control" for a control cycle, "loss" when motion
capture is lost and "resume" when it comes back (those rows hold NaN where nothing was computed).
Servo angles are the package's u (:mod:`softtripod.model.angles`): rad from the kit's rest pose,
positive with the arm tip up.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from ..errors import DataFileError

__all__ = ["LOG_COLUMNS", "RobotLog", "check_log_path", "read_robot_log"]

LOG_COLUMNS = (
    ["cycle", "event", "t_s", "frame"]
    + [f"P_{a}_mm" for a in "xyz"] + [f"ref_{a}_mm" for a in "xyz"]
    + [f"u_cmd_{i}_rad" for i in (1, 2, 3)] + [f"u_sent_{i}_rad" for i in (1, 2, 3)]
    + [f"u_applied_{i}_rad" for i in (1, 2, 3)]
    + ["error_mm", "compute_us", "period_ms"]
)
_NAN3 = (math.nan, math.nan, math.nan)


def check_log_path(path: str | Path) -> Path:
    """Check that a file can be written at ``path`` without creating or changing anything.

    The nearest existing ancestor must be a writable directory (missing directories will be
    created by :meth:`RobotLog.open`), and an existing ``path`` a writable regular file.

    Parameters
    ----------
    path : str or Path
        The output file.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    DataFileError
        The path lies under a file, names a directory, or is not writable.
    """
    path = Path(path)
    if path.exists():
        if not path.is_file():
            raise DataFileError(f"{path}: cannot write the file: not a regular file")
        try:
            with path.open("ab"):  # append mode: opening truncates nothing
                pass
        except OSError as exc:
            raise DataFileError(f"{path}: cannot write the file: {exc.strerror}") from exc
        return path
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise DataFileError(f"{path}: cannot create the file: {parent} is not a directory")
    try:
        # A nameless file, gone on close: permissions, read-only mounts and pseudo file systems
        # all answer as they would for the real file (os.access says yes to root everywhere).
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as exc:
        raise DataFileError(f"{path}: cannot create the file: {parent} is not writable "
                            f"({exc.strerror})") from exc
    return path


class RobotLog:
    """Append-only CSV log, one flushed line per call.

    Parameters
    ----------
    path : str or Path
        Output file (overwritten).
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._fh = None
        self.rows = 0

    def open(self) -> "RobotLog":
        """Create the file (and its missing directories) and write the header; returns self.

        Raises
        ------
        DataFileError
            The file cannot be created (a file in the way, no permission).
        """
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = self.path.open("w", encoding="ascii", newline="")
        except OSError as exc:
            raise DataFileError(f"{self.path}: cannot create the log: {exc}") from exc
        self._fh.write("# softtripod robot log; units in column names; event: control|loss|resume\n")
        self._fh.write(",".join(LOG_COLUMNS) + "\n")
        self._fh.flush()
        return self

    def write(self, cycle: int, event: str, t_s: float, frame: int, P=_NAN3, ref=_NAN3,
              u_cmd=_NAN3, u_sent=_NAN3, u_applied=_NAN3, error_mm: float = math.nan,
              compute_us: float = math.nan, period_ms: float = math.nan) -> None:
        """Write and flush one row.

        Parameters
        ----------
        cycle : int
            Control cycle number (0-based; event rows repeat the last one).
        event : str
            "control", "loss" or "resume".
        t_s : float
            Capture time of the frame, s from the loop's start.
        frame : int
            Motion-capture frame number (-1 if none).
        P, ref : array_like, shape (3,)
            Measured P and reference P_r, mm.
        u_cmd, u_sent, u_applied : array_like, shape (3,)
            Controller output, command written, applied estimate; rad.
        error_mm : float
            |P_r - P|, mm.
        compute_us : float
            Controller step time, microseconds.
        period_ms : float
            Time since the previous control cycle, ms.
        """
        values = [*P, *ref, *u_cmd, *u_sent, *u_applied]
        line = (f"{cycle},{event},{t_s:.6f},{frame}," + ",".join(f"{v:.6g}" for v in values)
                + f",{error_mm:.6g},{compute_us:.6g},{period_ms:.6g}\n")
        self._fh.write(line)
        self._fh.flush()
        self.rows += 1

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> "RobotLog":
        return self.open()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()


def read_robot_log(path: str | Path) -> dict[str, np.ndarray]:
    """Read a log written by :class:`RobotLog` into columns (``event`` as a str array).

    A last line cut by an abrupt stop is ignored.

    Parameters
    ----------
    path : str or Path
        The CSV file.

    Raises
    ------
    DataFileError
        Missing file or a wrong header (the message names the file and line).
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="ascii").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise DataFileError(f"{path}: cannot read: {exc}") from exc
    body = [ln for ln in lines if not ln.startswith("#")]
    if not body or body[0].split(",") != LOG_COLUMNS:
        raise DataFileError(f"{path}: line 2: not a softtripod robot log header")
    n = len(LOG_COLUMNS)
    rows = [ln.split(",") for ln in body[1:]]
    if rows and (len(rows[-1]) != n or not lines[-1:] or not path.read_bytes().endswith(b"\n")):
        rows = rows[:-1]
    for i, row in enumerate(rows):
        if len(row) != n:
            raise DataFileError(f"{path}: line {i + 3}: expected {n} fields; got {len(row)}")
    cols = list(zip(*rows)) if rows else [()] * n
    out = {}
    for name, values in zip(LOG_COLUMNS, cols):
        if name == "event":
            out[name] = np.array(values, dtype=str)
        elif name in ("cycle", "frame"):
            out[name] = np.array(values, dtype=int)
        else:
            out[name] = np.array(values, dtype=float)
    return out
