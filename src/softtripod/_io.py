"""File input and output shared by the command line (private).

Reading: :func:`read_text` turns every way a file can fail to be text (missing, a directory,
unreadable, binary, not UTF-8) into one short reason naming the file. Writing: outputs go to a
temporary file in the destination's directory and replace the destination with ``os.replace``
only when complete (:func:`atomic_path`, :func:`atomic_write`), so a failed or interrupted run
leaves an existing file byte for byte as it was and no half-written file; the temporary file is
removed on any exception, including ``KeyboardInterrupt`` (the CLI turns SIGTERM into one too).
:func:`check_output_file` and :func:`check_output_dir` say before any long work whether an output
path can be written.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path
from typing import IO, Iterator

from .errors import OutputError, ParameterError

__all__ = ["read_failure", "read_text", "atomic_path", "atomic_write", "check_output_file",
           "check_output_dir", "temporary_name"]


def read_failure(exc: BaseException) -> str:
    """A short, lower-case reason for an error raised while reading a file.

    Parameters
    ----------
    exc : OSError or UnicodeDecodeError
        The exception.
    """
    if isinstance(exc, UnicodeDecodeError):
        return (f"not a UTF-8 text file (byte 0x{exc.object[exc.start]:02x} at offset "
                f"{exc.start})")
    if isinstance(exc, FileNotFoundError):
        return "no such file"
    if isinstance(exc, IsADirectoryError):
        return "is a directory"
    if isinstance(exc, PermissionError):
        return "permission denied"
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror[:1].lower() + exc.strerror[1:]
    return str(exc)


def read_text(path: str | Path, error: type[Exception]) -> str:
    """The whole content of a UTF-8 text file (a leading byte-order mark is dropped).

    Parameters
    ----------
    path : str or Path
        The file.
    error : exception class
        Raised (from the original exception) with the message ``"PATH: cannot read: REASON"``,
        e.g. :class:`~softtripod.errors.ConfigError` for a TOML file.

    Raises
    ------
    error
        The file is missing, a directory, unreadable, binary (holds a NUL byte) or not UTF-8.
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise error(f"{path}: cannot read: {read_failure(exc)}") from exc
    # Text never holds NUL; catching it here gives "binary file" instead of a parser's puzzle.
    nul = data.find(b"\x00")
    if nul >= 0:
        raise error(f"{path}: cannot read: binary file, not text (NUL byte at offset {nul})")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: cannot read: {read_failure(exc)}") from exc


def temporary_name(path: Path) -> Path:
    """A fresh hidden name beside ``path`` with the same suffix (writers infer formats from it)."""
    return path.with_name(f".{path.stem}.{os.getpid()}-{secrets.token_hex(4)}.tmp{path.suffix}")


def _remove(tmp: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path`` atomically.

    For writers that take a file name (``savefig``, ``RunResult.to_csv``). On any exception,
    ``KeyboardInterrupt`` included, the temporary file is removed and ``path`` is untouched.

    Parameters
    ----------
    path : str or Path
        The destination.

    Raises
    ------
    OutputError
        An OSError while writing or replacing, with the destination and the reason.
    """
    path = Path(path)
    tmp = temporary_name(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        _remove(tmp)
        if isinstance(exc, OutputError):
            raise
        raise OutputError(f"{path}: cannot write: {read_failure(exc)}") from exc
    except BaseException:
        _remove(tmp)
        raise


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w", newline: str | None = None) -> Iterator[IO]:
    """Open a temporary file beside ``path`` for writing; it replaces ``path`` when the block ends.

    Parameters
    ----------
    path : str or Path
        The destination.
    mode : {"w", "wb"}
        Text (UTF-8) or binary.
    newline : str, optional
        As for :func:`open` (``""`` for the csv module).

    Raises
    ------
    OutputError
        As :func:`atomic_path`.
    """
    if mode not in ("w", "wb"):
        raise ParameterError("The 'mode' parameter of atomic_write must be 'w' or 'wb'; got "
                             f"{mode!r}")
    with atomic_path(path) as tmp:
        # "x": never write through a name that appeared meanwhile (e.g. a symlink planted there)
        kwargs = {} if mode == "wb" else {"encoding": "utf-8", "newline": newline}
        with open(tmp, mode.replace("w", "x"), **kwargs) as fh:
            yield fh


def _dir_problem(directory: Path, create: bool) -> str | None:
    """Why files cannot be created in ``directory`` (None: they can), without writing anything."""
    if directory.is_dir():
        if not os.access(directory, os.W_OK | os.X_OK):
            return f"directory {directory} is not writable"
        return None
    if directory.exists():
        return f"{directory} is not a directory"
    existing = next((a for a in directory.parents if a.exists()), None)
    if existing is not None and not existing.is_dir():
        return f"{existing} is not a directory"
    if not create:
        return f"directory {directory} does not exist"
    if existing is not None and not os.access(existing, os.W_OK | os.X_OK):
        return f"directory {existing} is not writable"
    return None


def check_output_file(path: str | Path, option: str = "--out", create_parent: bool = False) -> Path:
    """Check that ``path`` can be written (its directory exists and is writable; not a directory).

    Parameters
    ----------
    path : str or Path
        The output file.
    option : str
        The command-line option named in the message.
    create_parent : bool
        The writer creates missing directories: accept a parent that can be created.

    Returns
    -------
    Path

    Raises
    ------
    OutputError
        ``"OPTION PATH: REASON"``.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{option} {path}: is a directory")
    problem = _dir_problem(path.parent, create=create_parent)
    if problem:
        raise OutputError(f"{option} {path}: {problem}")
    return path


def check_output_dir(path: str | Path, option: str = "--out") -> Path:
    """Check that directory ``path`` exists and is writable, or can be created (nothing is created).

    Parameters
    ----------
    path : str or Path
        The output directory.
    option : str
        The command-line option named in the message.

    Returns
    -------
    Path

    Raises
    ------
    OutputError
        ``"OPTION PATH: REASON"``.
    """
    path = Path(path)
    problem = _dir_problem(path, create=True)
    if problem:
        raise OutputError(f"{option} {path}: {problem}")
    return path
