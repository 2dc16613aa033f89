"""An output folder that is never half old, half new: outputs are written aside and moved in at the end.

A command that writes many files (``softtripod reproduce``: logs, models, figures, the report)
writes them into a hidden staging folder inside its output folder (same file system, so the
moves are renames); only when everything is written are they moved in, each replacing the entry
of the same name, and the outputs of an earlier run that this run did not write (the figures
and logs of experiments not run now, the logs of seeds no longer run) are removed, so that the
folder holds exactly one run's outputs and its report describes all of them. An interrupted or
failed run removes its staging folder and leaves the output folder as it was. While the moves
run (milliseconds), a ``.incomplete`` marker says that the folder is being replaced; a folder
that still has it was interrupted then.

Which entries are a run's is recorded in ``.outputs.json`` (names at the folder's top level);
files the user put in the folder are never touched.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
from pathlib import Path
from typing import Iterable, Iterator

__all__ = ["staged_output", "INCOMPLETE_MARKER", "OUTPUTS_RECORD"]

#: Present in the output folder while a run's outputs are being moved in.
INCOMPLETE_MARKER = ".incomplete"
#: The top-level names of the last run's outputs.
OUTPUTS_RECORD = ".outputs.json"
_STAGE_PREFIX = ".partial-"


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def _previous_outputs(final: Path, known: Iterable[str]) -> set[str]:
    names: set[str] = set()
    record = final / OUTPUTS_RECORD
    with contextlib.suppress(OSError, ValueError, TypeError):
        names.update(str(n) for n in json.loads(record.read_text(encoding="utf-8")))
    for pattern in known:        # a folder written before the record existed
        names.update(p.name for p in final.glob(pattern))
    return {n for n in names if n and "/" not in n and n not in (".", "..")}


def _commit(stage: Path, final: Path, known: Iterable[str]) -> None:
    new = sorted(p.name for p in stage.iterdir())
    old = _previous_outputs(final, known)
    marker = final / INCOMPLETE_MARKER
    marker.write_text("softtripod is moving a run's outputs into this folder\n", encoding="utf-8")
    for name in sorted(old - set(new)):
        _remove(final / name)
    for name in new:
        target = final / name
        if target.is_dir() and not target.is_symlink():
            _remove(target)
        os.replace(stage / name, target)
    tmp = final / f".{OUTPUTS_RECORD}.{os.getpid()}.tmp"
    tmp.write_text(json.dumps(new, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, final / OUTPUTS_RECORD)
    marker.unlink()


@contextlib.contextmanager
def staged_output(final: str | Path, known: Iterable[str] = ()) -> Iterator[Path]:
    """Yield a staging folder; on success its entries replace the run's outputs in ``final``.

    Parameters
    ----------
    final : str or Path
        The output folder (created if missing).
    known : iterable of str
        Glob patterns of the outputs (top level) a run of this command may have written, for a
        folder written before :data:`OUTPUTS_RECORD` existed.

    Yields
    ------
    Path
        The staging folder (inside ``final``): write every output there.
    """
    final = Path(final)
    created = not final.exists()
    final.mkdir(parents=True, exist_ok=True)
    for leftover in final.glob(f"{_STAGE_PREFIX}*"):     # of a run killed with SIGKILL
        _remove(leftover)
    stage = final / f"{_STAGE_PREFIX}{os.getpid()}-{secrets.token_hex(3)}"
    stage.mkdir()
    try:
        yield stage
        _commit(stage, final, known)
    finally:
        _remove(stage)
        if created:
            with contextlib.suppress(OSError):   # only if still empty: nothing was committed
                final.rmdir()
