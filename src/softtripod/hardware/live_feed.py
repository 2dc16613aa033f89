"""A lock-free feed of the robot loop's signals for the live view: one writer, any readers.

The control loop must never wait for a viewer. :class:`LiveFeed` is a fixed ring of rows
(a preallocated float array): :meth:`LiveFeed.publish` writes one row in place and then advances
the count of rows written; it takes no lock, allocates nothing and never blocks, so a slow or
absent reader costs the loop nothing and simply misses the rows that were overwritten meanwhile
(drop, don't wait). Readers (the live server's thread) call :meth:`LiveFeed.read` with the count
they reached; they copy what is new and then discard any row the writer may have overwritten
while they copied, so a reader never sees a torn row.

One row per control cycle, in the units of the columns' names (:data:`COLUMNS`): time t (s
from the first frame), P and P_r (mm), the servo angles u (degrees from the kit's rest pose, the
package's convention in degrees) and the whole board degrees sent (the bytes on the wire), the
uncertainty estimate d_hat (mm/s^2, NaN for controllers without one), the loop's period (ms,
NaN at the first cycle) and the controller's compute time (us).
"""

from __future__ import annotations

import numpy as np

__all__ = ["COLUMNS", "LiveFeed"]

#: Column names of a row, with units.
COLUMNS = ("t_s",
           "P_x_mm", "P_y_mm", "P_z_mm",
           "P_r_x_mm", "P_r_y_mm", "P_r_z_mm",
           "u_1_deg", "u_2_deg", "u_3_deg",
           "board_1_deg", "board_2_deg", "board_3_deg",
           "d_hat_x_mm_s2", "d_hat_y_mm_s2", "d_hat_z_mm_s2",
           "period_ms", "compute_us")
_T, _P, _PR, _U, _BOARD, _D, _PERIOD, _COMPUTE = 0, 1, 4, 7, 10, 13, 16, 17
_RAD_TO_DEG = 180.0 / np.pi


class LiveFeed:
    """A ring of the last ``capacity`` rows of :data:`COLUMNS`, written by one thread.

    Parameters
    ----------
    capacity : int
        Rows kept (default 4096: 34 s at 120 Hz; a reader polling at 25 Hz needs 5).

    Attributes
    ----------
    written : int
        Rows published since creation (readers pass the value they reached to :meth:`read`).
    """

    def __init__(self, capacity: int = 4096):
        if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity < 2:
            raise ValueError(f"The 'capacity' parameter of LiveFeed must be an integer >= 2; "
                             f"got {capacity!r}")
        self.capacity = capacity
        self.columns = COLUMNS
        self._rows = np.full((capacity, len(COLUMNS)), np.nan)
        self.written = 0

    def publish(self, t_s: float, P_mm, P_r_mm, u_rad, board_deg, d_hat, period_s: float,
                compute_s: float) -> None:
        """Write one row (never blocks, never raises on values: NaN is a valid "unknown").

        Parameters
        ----------
        t_s : float
            Time of the cycle, s.
        P_mm, P_r_mm : array_like, shape (3,) or None
            Measured and reference P, mm (None: unknown, NaN).
        u_rad : array_like, shape (3,) or None
            Servo angles sent, rad from the kit's rest pose (shown in degrees).
        board_deg : array_like, shape (3,) or None
            Whole board degrees written (the bytes of the command).
        d_hat : array_like, shape (3,) or None
            Uncertainty estimate (9), mm/s^2.
        period_s, compute_s : float
            Loop period and controller compute time of the cycle, s.
        """
        row = self._rows[self.written % self.capacity]
        row[_T] = t_s
        row[_P:_P + 3] = np.nan if P_mm is None else P_mm
        row[_PR:_PR + 3] = np.nan if P_r_mm is None else P_r_mm
        if u_rad is None:
            row[_U:_U + 3] = np.nan
        else:
            np.multiply(u_rad, _RAD_TO_DEG, out=row[_U:_U + 3])
        row[_BOARD:_BOARD + 3] = np.nan if board_deg is None else board_deg
        row[_D:_D + 3] = np.nan if d_hat is None else d_hat
        row[_PERIOD] = period_s * 1e3
        row[_COMPUTE] = compute_s * 1e6
        # Advance only once the row is complete: a reader never takes a row being written.
        self.written += 1

    def read(self, since: int, limit: int | None = None) -> tuple[int, np.ndarray]:
        """The rows published after the first ``since`` ones, oldest first.

        Parameters
        ----------
        since : int
            Rows the reader already has (0 at first; the returned count afterwards).
        limit : int or None
            At most this many of the newest rows (None: all that are still in the ring).

        Returns
        -------
        (int, ndarray of shape (k, len(COLUMNS)))
            The count to pass next time, and a copy of the new rows (rows overwritten before the
            reader came are skipped, not waited for).
        """
        end = self.written
        start = max(int(since), end - self.capacity + 1)
        if limit is not None:
            start = max(start, end - int(limit))
        if start >= end:
            return end, np.empty((0, len(COLUMNS)))
        index = np.arange(start, end) % self.capacity
        rows = self._rows[index]            # a copy (fancy indexing)
        # Rows the writer reached while we copied may be torn: keep those it cannot have touched.
        safe_start = self.written - self.capacity + 1
        if safe_start > start:
            rows = rows[safe_start - start:]
        return end, rows
