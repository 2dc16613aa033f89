"""numba's on-disk cache, keyed by the package source its kernels were compiled from.

numba checks a cached kernel only against the file that defines it: a kernel that calls (or
inlines) a function from another file, or reads a constant defined there, keeps its stale machine
code when only that other file changes. softtripod's kernels are therefore cached under a
directory named after a digest of every file their compiled code can depend on: each module that
imports numba and, transitively, every package module those import (:func:`kernel_sources`).
An edit of any of them means a fresh directory and a fresh compilation; an edit elsewhere (the
command line, the experiments, the hardware drivers) keeps the warm cache.

The directory is ``<base>/softtripod-src-<digest>``, where ``<base>`` is ``$NUMBA_CACHE_DIR`` when
the user set it, else ``$XDG_CACHE_HOME/softtripod/numba`` (``~/.cache/softtripod/numba``).
:func:`configure` runs when ``softtripod`` is imported, before any kernel is defined; it sets
``NUMBA_CACHE_DIR`` for this process (child processes inherit it and keep it, since it already
names a keyed directory). Directories of older sources are left in place; delete ``<base>`` to
reclaim the space.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
import tempfile
from pathlib import Path

__all__ = ["kernel_sources", "source_digest", "keyed_cache_dir", "configure"]

_PACKAGE_DIR = Path(__file__).resolve().parent
_KEYED_NAME = re.compile(r"softtripod-src-[0-9a-f]{16}$")
_USES_NUMBA = re.compile(r"^\s*(?:import numba|from numba\b)", re.M)
# "from .a.b import x, y", "from .. import (x, y)", "import softtripod.a",
# "from softtripod.a import x"
_IMPORT = re.compile(r"^\s*(?:from\s+(\.+|softtripod\b)([\w.]*)\s+import\s+(\([^)]*\)|[^\n#]+)"
                     r"|import\s+softtripod\b([\w.]*))", re.M)


def _imports(rel: tuple, text: str, modules: dict) -> set:
    """Package files imported by the module at ``rel`` (its path parts, no suffix) whose source is
    ``text``: the modules, and the submodules named in from-imports (``modules``: module parts ->
    file)."""
    package = rel[:-1]                     # of a/b.py: a; of a/__init__.py: a
    found = set()
    for m in _IMPORT.finditer(text):
        dots, rest, names, plain = m.groups()
        if plain is not None:
            parts = tuple(p for p in plain.split(".") if p)
        elif dots == "softtripod":
            parts = tuple(p for p in rest.split(".") if p)
        else:
            up = len(dots) - 1
            if up > len(package):
                continue
            parts = package[:len(package) - up] + tuple(p for p in rest.split(".") if p)
        candidates = [parts]
        for name in (names or "").strip("()").replace("\n", ",").split(","):
            name = name.split(" as ")[0].strip()
            if name.isidentifier():
                candidates.append(parts + (name,))
        found.update(modules[c] for c in candidates if c in modules)
    return found


def kernel_sources(package_dir: Path = _PACKAGE_DIR) -> list:
    """The files compiled code can depend on: modules importing numba and their package imports,
    transitively (a conservative superset: lazy imports inside functions count too)."""
    texts = {}
    for path in package_dir.rglob("*.py"):
        if "__pycache__" not in path.parts:
            texts[path] = path.read_text(encoding="utf-8")
    modules = {}
    for path in texts:
        parts = path.relative_to(package_dir).with_suffix("").parts
        modules[parts[:-1] if parts[-1] == "__init__" else parts] = path
    todo = [p for p, text in texts.items() if "numba" in text and _USES_NUMBA.search(text)]
    seen = set(todo)
    while todo:
        path = todo.pop()
        rel = path.relative_to(package_dir).with_suffix("").parts
        for dep in _imports(rel, texts[path], modules):
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return sorted(seen)


def source_digest(package_dir: Path = _PACKAGE_DIR) -> str:
    """SHA-256 (hex, first 16 digits) over the relative paths and bytes of
    :func:`kernel_sources`, in sorted order."""
    h = hashlib.sha256()
    for path in kernel_sources(package_dir):
        h.update(path.relative_to(package_dir).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def _default_base() -> Path:
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg:
        root = Path(xdg)
    else:
        try:
            root = Path.home() / ".cache"
        except RuntimeError:           # no home directory: numba then falls back by itself
            root = Path(tempfile.gettempdir())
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
