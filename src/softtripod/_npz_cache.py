"""Cache entries as ``.npz`` files that carry their content hash and heal when damaged (private).

:func:`save_npz` writes the arrays with a SHA-256 of their names, dtypes, shapes and bytes
(entry ``_sha256``), through a temporary file and a rename. :func:`load_npz` returns the arrays
only when the file reads back whole and the hash matches; a truncated file (``BadZipFile``), a
missing array or an altered one is logged on one line (logger ``softtripod.cache``, shown on
stderr by Python's last-resort handler when the application configures no logging), removed,
and reported as absent, so that the caller rebuilds it. An entry of an older version without a
hash is accepted once and rewritten with one.
"""

from __future__ import annotations

import hashlib
import logging
import os
import secrets
import zipfile
import zlib
from pathlib import Path

import numpy as np

__all__ = ["save_npz", "load_npz", "content_hash", "LOGGER"]

#: The logger of cache warnings.
LOGGER = logging.getLogger("softtripod.cache")
_HASH_KEY = "_sha256"


def content_hash(arrays: dict) -> str:
    """SHA-256 (hex) of ``arrays`` (name -> array): names, dtypes, shapes and bytes, by name."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        if name == _HASH_KEY:
            continue
        a = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        if a.dtype.kind in "OU":
            digest.update(repr(a.tolist()).encode())
        else:
            digest.update(a.tobytes())
    return digest.hexdigest()


def save_npz(path, **arrays) -> None:
    """Write ``arrays`` to ``path`` with their content hash, atomically.

    Parameters
    ----------
    path : str or Path
        The cache file (``.npz``).
    **arrays
        Name -> array.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    tmp = path.with_name(f"{path.stem}.{os.getpid()}-{secrets.token_hex(3)}.tmp.npz")
    try:
        np.savez(tmp, **arrays, **{_HASH_KEY: np.array(content_hash(arrays))})
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _discard(path: Path, what: str, reason: str) -> None:
    LOGGER.warning(f"softtripod: the cached {what} {path} is {reason}; rebuilding it")
    try:
        path.unlink()
    except OSError:
        pass


def load_npz(path, what: str, required=()) -> dict | None:
    """The arrays of a cache entry, or None when it is missing or was damaged (see module notes).

    Parameters
    ----------
    path : str or Path
        The cache file.
    what : str
        What it holds, for the warning ("mesh", "reduced model").
    required : iterable of str
        Arrays the entry must have.
    """
    path = Path(path)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: np.array(data[name]) for name in data.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as exc:
        _discard(path, what, f"unreadable ({type(exc).__name__}: {exc})")
        return None
    missing = [name for name in required if name not in arrays]
    if missing:
        _discard(path, what, f"incomplete (no {missing[0]!r})")
        return None
    stored = arrays.pop(_HASH_KEY, None)
    if stored is None:
        save_npz(path, **arrays)       # an older version's entry: adopt it with a hash
        return arrays
    if str(stored) != content_hash(arrays):
        _discard(path, what, "altered or damaged (its content hash does not match)")
        return None
    return arrays
