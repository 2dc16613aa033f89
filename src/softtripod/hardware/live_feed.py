"""A lock-free feed of the robot loop's signals for the live view: one writer, any readers.

The control loop must never wait for a viewer. :class:`LiveFeed` is a fixed ring of slots:
:meth:`LiveFeed.publish` stores one tuple of the cycle's values (references to arrays the loop
has just made and will not modify) in the next slot and then advances the count of rows
written. It takes no lock, copies nothing and never blocks (about a microsecond), so a slow or
absent reader costs the loop nothing and simply misses the rows that were overwritten meanwhile
(drop, don't wait). Readers (the live server's thread) call :meth:`LiveFeed.read` with the count
they reached; they take what is new, discard any slot the writer may have reused while they read
(a slot holds one whole tuple, replaced in one step, so no row is ever torn), and convert the
rows to numbers and units there, off the control thread.

Rows, in the units of the columns' names (:data:`COLUMNS`): time t (s from the first frame), P
and P_r (mm), the servo angles u (degrees from the kit's rest pose, the package's convention in
degrees) and the whole board degrees sent (the bytes on the wire), the uncertainty estimate d_hat
(mm/s^2, NaN for controllers without one), the loop's period (ms, NaN at the first cycle) and the
controller's compute time (us).
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError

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
            raise ParameterError(f"The 'capacity' parameter of LiveFeed must be an integer >= 2; "
                             f"got {capacity!r}")
        self.capacity = capacity
        self.columns = COLUMNS
        self._slots: list = [None] * capacity
        self.written = 0

    def publish(self, t_s: float, P_mm, P_r_mm, u_rad, board_deg, d_hat, period_s: float,
                compute_s: float) -> None:
        """Store one row (never blocks, copies nothing; a None or NaN value is "unknown").

        The arrays are kept by reference until the ring comes round: pass arrays that are not
        modified afterwards (the loop's are made afresh every cycle).

        Parameters
        ----------
        t_s : float
            Time of the cycle, s.
        P_mm, P_r_mm : array_like, shape (3,) or None
            Measured and reference P, mm.
        u_rad : array_like, shape (3,) or None
            Servo angles sent, rad from the kit's rest pose (shown in degrees).
        board_deg : array_like, shape (3,) or None
            Whole board degrees written (the bytes of the command).
        d_hat : array_like, shape (3,) or None
            Uncertainty estimate (9), mm/s^2.
        period_s, compute_s : float
            Loop period and controller compute time of the cycle, s.
        """
        self._slots[self.written % self.capacity] = (t_s, P_mm, P_r_mm, u_rad, board_deg, d_hat,
                                                     period_s, compute_s)
        # Advance only once the slot holds the row: a reader never takes a slot being filled.
        self.written += 1

    def read(self, since: int, limit: int | None = None,
             max_rows: int | None = None) -> tuple[int, np.ndarray]:
        """The rows published after the first ``since`` ones, oldest first, as numbers.

        Parameters
        ----------
        since : int
            Rows the reader already has (0 at first; the returned count afterwards).
        limit : int or None
            At most this many of the newest rows (None: all that are still in the ring).
        max_rows : int or None
            At most this many rows, the oldest first (the rest at the next call): bounds the
            work of one call, e.g. a page's backlog sent in chunks.

        Returns
        -------
        (int, ndarray of shape (k, len(COLUMNS)))
            The count to pass next time, and the new rows in the columns' units (rows
            overwritten before the reader came are skipped, not waited for).
        """
        end = self.written
        start = max(int(since), end - self.capacity + 1)
        if limit is not None:
            start = max(start, end - int(limit))
        if max_rows is not None:
            end = min(end, start + int(max_rows))
        if start >= end:
            return end, np.empty((0, len(COLUMNS)))
        taken = [self._slots[k % self.capacity] for k in range(start, end)]
        # Slots the writer reached while we took them may hold newer rows: drop those.
        safe_start = self.written - self.capacity + 1
        if safe_start > start:
            taken = taken[safe_start - start:]
        rows = np.full((len(taken), len(COLUMNS)), np.nan)
        for row, (t, P, P_r, u, board, d, period, compute) in zip(rows, taken):
            row[_T] = t
            if P is not None:
                row[_P:_P + 3] = P
            if P_r is not None:
                row[_PR:_PR + 3] = P_r
            if u is not None:
                row[_U:_U + 3] = np.asarray(u, dtype=float) * _RAD_TO_DEG
            if board is not None:
                row[_BOARD:_BOARD + 3] = board
            if d is not None:
                row[_D:_D + 3] = d
            row[_PERIOD] = period * 1e3
            row[_COMPUTE] = compute * 1e6
        return end, rows
