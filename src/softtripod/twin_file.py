"""``from = "twin.toml"`` in a scenario's ``[plant]`` or ``[servo]`` table: the table of a kit file.

A twin written by ``softtripod calibrate`` (or a synthetic kit file,
:mod:`softtripod.hardware.kit`) holds ``[plant]`` and ``[servo]`` tables. A scenario takes them
with::

    [plant]
    from = "twin.toml"        # relative to the scenario file
    [servo]
    from = "twin.toml"

Keys written beside ``from`` override the file's.
"""

from __future__ import annotations

from pathlib import Path

from .config import load_toml
from .errors import ConfigError

__all__ = ["resolve_kit_table"]


def resolve_kit_table(table, base_dir, path: str):
    """``table`` with ``from = FILE`` replaced by FILE's table of the same name (``path``).

    Parameters
    ----------
    table : dict or other
        The scenario's table; returned unchanged without a ``from`` key.
    base_dir : str or Path or None
        Directory a relative ``from`` starts from (the scenario's).
    path : str
        "plant" or "servo": which table of the file, and the dotted name for errors.

    Raises
    ------
    ConfigError
        ``from`` is not a string, names no file, or the file has no such table.
    """
    if not isinstance(table, dict) or "from" not in table:
        return table
    source = table["from"]
    if not isinstance(source, str) or not source:
        raise ConfigError(f"'{path}.from' must be the path of a twin or kit file; got {source!r}")
    file = Path(source)
    if not file.is_absolute() and base_dir is not None:
        file = Path(base_dir) / file
    if not file.is_file():
        raise ConfigError(f"'{path}.from': no twin or kit file {str(file)!r}")
    data = load_toml(file)
    part = data.get(path)
    if not isinstance(part, dict):
        raise ConfigError(f"'{path}.from': {file} has no [{path}] table")
    merged = dict(part)
    merged.update({k: v for k, v in table.items() if k != "from"})
    return merged
