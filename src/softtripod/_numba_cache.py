"""numba's on-disk cache, keyed by the package source it was compiled from.

numba checks a cached kernel only against the file that defines it: a kernel that calls (or
inlines) a function from another file keeps its stale machine code when only that other file
changes. Every softtripod kernel is therefore cached under a directory named after a digest of
*all* the package's ``.py`` files: an edited source, anywhere in the package, means a fresh
directory and a fresh compilation, and an unchanged source reuses the warm cache.

The directory is ``<base>/softtripod-src-<digest>``, where ``<base>`` is ``$NUMBA_CACHE_DIR`` when
the user set it, else ``$XDG_CACHE_HOME/softtripod/numba`` (``~/.cache/softtripod/numba``).
:func:`configure` runs when ``softtripod`` is imported, before any kernel is defined; it sets
``NUMBA_CACHE_DIR`` for this process (child processes inherit it and keep it, since it already
names the keyed directory). Directories of older sources are left in place; delete ``<base>`` to
reclaim the space.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
from pathlib import Path

__all__ = ["source_digest", "keyed_cache_dir", "configure"]

_PACKAGE_DIR = Path(__file__).resolve().parent
_KEYED_NAME = re.compile(r"softtripod-src-[0-9a-f]{16}$")


def source_digest(package_dir: Path = _PACKAGE_DIR) -> str:
    """SHA-256 (hex, first 16 digits) over the relative paths and bytes of every ``.py`` file
    under ``package_dir``, in sorted order."""
    h = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        h.update(path.relative_to(package_dir).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def _default_base() -> Path:
    xdg = os.environ.get("XDG_CACHE_HOME")
    root = Path(xdg) if xdg else Path.home() / ".cache"
    return root / "softtripod" / "numba"


def keyed_cache_dir(environ=os.environ, package_dir: Path = _PACKAGE_DIR) -> Path:
    """The cache directory for the package source in ``package_dir`` (see the module docstring).

    A ``NUMBA_CACHE_DIR`` that already names a keyed directory (inherited from a parent process)
    is taken as its parent ``<base>``, so keys never nest.
    """
    user = environ.get("NUMBA_CACHE_DIR", "")
    if user:
        base = Path(user)
        if _KEYED_NAME.match(base.name):
            base = base.parent
    else:
        base = _default_base()
    return base / f"softtripod-src-{source_digest(package_dir)}"


def configure() -> str:
    """Point numba's cache at :func:`keyed_cache_dir` for this process; returns the directory.

    Safe to call after numba was imported (its configuration is reloaded), but kernels already
    defined keep the directory they were defined with.
    """
    path = str(keyed_cache_dir())
    os.environ["NUMBA_CACHE_DIR"] = path
    config = sys.modules.get("numba.core.config")
    if config is not None:
        config.reload_config()
    return path
