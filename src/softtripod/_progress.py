"""Progress bars of the command line (private): tqdm on stderr, quiet when stderr is a file.

On a terminal the bar redraws in place. Redirected to a file or a pipe, every redraw would be
kept: a long study wrote hundreds of kilobytes of carriage-return updates into its log. There the
bar writes one line every :data:`FILE_INTERVAL_S` seconds at most (and its last state).
"""

from __future__ import annotations

import sys

__all__ = ["progress_bar", "FILE_INTERVAL_S"]

#: Seconds between two updates of a bar whose stream is not a terminal.
FILE_INTERVAL_S = 30.0


def progress_bar(*, total=None, desc: str = "", unit: str = "it", disable: bool = False,
                 initial: float = 0, file=None, **options):
    """A ``tqdm`` bar on ``file`` (default stderr), throttled when it is not a terminal.

    Parameters
    ----------
    total : float, optional
        Units to do.
    desc, unit : str
        Label and unit.
    disable : bool
        No bar at all (``--no-progress``).
    initial : float
        Units already done.
    file : file object, optional
        The stream (default ``sys.stderr``).
    **options
        Other ``tqdm`` options (e.g. ``bar_format``).
    """
    from tqdm import tqdm

    stream = sys.stderr if file is None else file
    try:
        terminal = bool(stream.isatty())
    except (AttributeError, ValueError):
        terminal = False
    if terminal:
        options.setdefault("dynamic_ncols", True)
    else:
        options.update(mininterval=FILE_INTERVAL_S, maxinterval=FILE_INTERVAL_S, ncols=80,
                       ascii=True)
    return tqdm(total=total, desc=desc, unit=unit, disable=disable, initial=initial,
                file=stream, **options)
