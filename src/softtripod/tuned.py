"""Files of tuned controller parameters, and controller tables that load them.

A tuned-parameters file (written by ``softtripod tune`` or ``softtripod reproduce``,
:mod:`softtripod.experiments.tuning`) holds one ``[controllers.<name>]`` table per variant, each a
complete ``[controller]`` table of :func:`softtripod.control.factory.build_controller`, and a
``[tuning]`` table of metadata (budget, seeds, cost weights, best cost). A scenario's or a robot
config's ``[controller]`` table loads one of them with::

    [controller]
    from = "tuned.toml"     # relative to the file that names it
    use = "pid"             # which [controllers.<name>]; optional when the file holds one
    rate_max = 9.0          # any other key overrides the tuned table's

"""

from __future__ import annotations

from pathlib import Path

from .config import load_toml, save_toml
from .errors import ConfigError

__all__ = ["load_tuned", "save_tuned", "resolve_controller_table"]


def load_tuned(path) -> dict:
    """The ``[controllers]`` tables of a tuned-parameters file: name -> table.

    Parameters
    ----------
    path : str or Path
        The file.

    Raises
    ------
    ConfigError
        Missing or unreadable file, invalid TOML, or no ``[controllers]`` table of tables with a
        ``kind`` each.
    """
    data = load_toml(path)
    tables = data.get("controllers")
    if not isinstance(tables, dict) or not tables:
        raise ConfigError(f"{path}: a tuned-parameters file needs [controllers.<name>] tables")
    for name, table in tables.items():
        if not isinstance(table, dict) or "kind" not in table:
            raise ConfigError(f"{path}: [controllers.{name}] must be a table with a 'kind'")
    return tables


def save_tuned(data: dict, path) -> None:
    """Write a tuned-parameters file atomically (see the module notes).

    Parameters
    ----------
    data : dict
        ``{"tuning": {...}, "controllers": {name: table}}`` (the ``tuning`` metadata optional).
    path : str or Path
        The file to write.

    Raises
    ------
    ConfigError
        No controllers, or a value TOML cannot hold.
    OutputError
        The file cannot be written.
    """
    if not data.get("controllers"):
        raise ConfigError("A tuned-parameters file needs at least one controller table")
    save_toml(data, path)


def resolve_controller_table(table, base_dir, path: str = "controller"):
    """``table`` with ``from``/``use`` replaced by the named tuned table (other keys override it).

    Parameters
    ----------
    table : object
        A ``[controller]`` table; anything without a ``from`` key is returned as is.
    base_dir : str or Path or None
        Directory a relative ``from`` starts from (the naming file's).
    path : str
        Dotted key of the table, for error messages.

    Raises
    ------
    ConfigError
        ``from`` is not a string or names a missing file, ``use`` names no table of the file (the
        message lists them), or ``use`` is missing while the file holds several.
    """
    if not isinstance(table, dict) or "from" not in table:
        return table
    source = table["from"]
    if not isinstance(source, str) or not source:
        raise ConfigError(f"'{path}.from' must be the path of a tuned-parameters file; got {source!r}")
    file = Path(source)
    if not file.is_absolute() and base_dir is not None:
        file = Path(base_dir) / file
    if not file.is_file():
        raise ConfigError(f"'{path}.from': no tuned-parameters file {str(file)!r}")
    tables = load_tuned(file)
    name = table.get("use")
    if name is None:
        if len(tables) != 1:
            raise ConfigError(f"'{path}.use' must name one of {', '.join(tables)} (tables of {file})")
        name = next(iter(tables))
    if name not in tables:
        raise ConfigError(f"'{path}.use': {file} has no [controllers.{name}] (it has "
                          f"{', '.join(tables)})")
    merged = dict(tables[name])
    merged.update({k: v for k, v in table.items() if k not in ("from", "use")})
    return merged
