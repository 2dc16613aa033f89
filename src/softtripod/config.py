"""Strict loading of dataclass configurations from TOML (or plain dicts), and writing them back.

Every configuration object of the package (scenario parts, hardware configs, model files) is a
dataclass. :func:`load_config` reads one from a TOML file (scenarios, the reproduction manifest,
robot files, the emulator's ``--config``); :func:`from_dict` builds one from a mapping and rejects
unknown keys, wrong types and missing required keys with a
:class:`~softtripod.errors.ConfigError` whose message names the full dotted key
(``controller.gains.settling_time_s``). Value checks (ranges, positivity) belong in the
dataclass's ``__post_init__``; raise :class:`~softtripod.errors.ParameterError` there and
:func:`from_dict` re-raises it as a ``ConfigError`` naming the table.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
import types
from pathlib import Path
from typing import Any, Callable, Literal, Union, get_args, get_origin, get_type_hints

from ._io import atomic_write, read_text
from .errors import ConfigError

__all__ = ["from_dict", "to_dict", "load_toml", "load_config", "dumps_toml", "save_toml"]


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(tp: Any, value: Any, path: str) -> Any:
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, path)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if len(errors) == 1 else
                          f"'{path}' does not match any of {_type_name(tp)}; got {value!r}")
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise ConfigError(f"'{path}' must be one of {', '.join(map(repr, allowed))}; got {value!r}")
        return value
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"'{path}' must be a table; got {value!r}")
        return from_dict(tp, value, path)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"'{path}' must be an array; got {value!r}")
        args = get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"'{path}' must have {len(args)} entries; got {len(value)}")
            items = [_convert(a, v, _join(path, i)) for i, (a, v) in enumerate(zip(args, value))]
        else:
            item_tp = args[0] if args else Any
            items = [_convert(item_tp, v, _join(path, i)) for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"'{path}' must be a table; got {value!r}")
        key_tp, val_tp = get_args(tp) or (str, Any)
        return {k: _convert(val_tp, v, _join(path, k)) for k, v in value.items()}
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"'{path}' must be a number; got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"'{path}' must be finite; got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"'{path}' must be an integer; got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"'{path}' must be true or false; got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"'{path}' must be a string; got {value!r}")
        return value
    if isinstance(tp, type) and isinstance(value, tp):
        return value
    raise ConfigError(f"'{path}' must be of type {_type_name(tp)}; got {value!r}")


@functools.lru_cache(maxsize=None)
def _type_hints(cls) -> dict:
    # resolving the annotations parses their strings each time: a study checks thousands of tables
    return get_type_hints(cls)


def from_dict(cls: type, data: dict, path: str = "") -> Any:
    """Build dataclass ``cls`` from ``data``, naming the dotted key of any error.

    Parameters
    ----------
    cls : dataclass type
    data : dict
        Typically a table parsed from TOML.
    path : str
        Dotted prefix used in error messages (the table's own key).

    Raises
    ------
    ConfigError
        Unknown key, missing required key, wrong type, or a value rejected by ``__post_init__``.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"'{path or cls.__name__}' must be a table; got {data!r}")
    hints = _type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"unknown key '{_join(path, unknown[0])}' (allowed in "
                          f"'{path or cls.__name__}': {', '.join(sorted(fields))})")
    kwargs = {}
    for name, field in fields.items():
        key = _join(path, name)
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], key)
        elif field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise ConfigError(f"missing required key '{key}'")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"invalid '{path or cls.__name__}': {exc}") from exc


def to_dict(obj: Any) -> Any:
    """The inverse of :func:`from_dict`: dataclasses to plain dicts, tuples to lists, None dropped.

    Parameters
    ----------
    obj : dataclass instance, list, tuple, dict, array or scalar
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {}
        for f in dataclasses.fields(obj):
            value = to_dict(getattr(obj, f.name))
            if value is not None:
                out[f.name] = value
        return out
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items() if v is not None}
    if hasattr(obj, "tolist"):
        return obj.tolist()
    return obj


def load_toml(path: str | Path) -> dict:
    """Parse a TOML file; any failure becomes a one-line ConfigError naming the file.

    Parameters
    ----------
    path : str or Path

    Raises
    ------
    ConfigError
        ``"PATH: cannot read: REASON"`` (missing, a directory, unreadable, binary, not UTF-8) or
        ``"PATH: invalid TOML: ..."``.
    """
    path = Path(path)
    text = read_text(path, ConfigError)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from exc


def load_config(path: str | Path, build: type | Callable[[dict], Any], table: str | None = None):
    """Read a TOML file and build its configuration; every error names the file.

    Parameters
    ----------
    path : str or Path
        The TOML file.
    build : dataclass type or callable(dict) -> object
        A dataclass (built with :func:`from_dict`) or a function of the parsed file (for
        configurations that need more than the dict, e.g. the file's directory).
    table : str, optional
        Build from this top-level table only (absent: an empty table), e.g. ``"servo"`` of a
        robot file.

    Raises
    ------
    ConfigError
        ``"PATH: REASON"``: missing or unreadable file, invalid TOML, or a bad key (named with its
        dotted path).
    """
    path = Path(path)
    data = load_toml(path)
    if table is not None:
        data = data.get(table, {})
    try:
        if isinstance(build, type) and dataclasses.is_dataclass(build):
            return from_dict(build, data, table or "")
        return build(data)
    except ConfigError as exc:
        text = str(exc)
        raise ConfigError(text if text.startswith(f"{path}:") else f"{path}: {text}") from exc


def _toml_value(value: Any, path: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ConfigError(f"'{path}' cannot be written to TOML: {value!r}")
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        return f'"{escaped}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v, _join(path, i)) for i, v in enumerate(value)) + "]"
    if isinstance(value, dict):  # an inline table, e.g. one of [reference] steps
        return "{ " + ", ".join(f"{k} = {_toml_value(v, _join(path, k))}"
                                for k, v in value.items() if v is not None) + " }"
    raise ConfigError(f"'{path}' cannot be written to TOML: {value!r}")


def dumps_toml(data: dict, _prefix: str = "") -> str:
    """Write a nested dict of scalars, arrays and tables as TOML text (enough for our files).

    Parameters
    ----------
    data : dict
        Nested tables of bools, ints, finite floats, strings and arrays of them (a table inside
        an array is written inline).
    """
    scalars, tables = [], []
    for key, value in data.items():
        if isinstance(value, dict):
            tables.append((key, value))
        elif value is not None:
            scalars.append(f"{key} = {_toml_value(to_dict(value), _join(_prefix, key))}")
    parts = ["\n".join(scalars)] if scalars else []
    for key, table in tables:
        name = _join(_prefix, key)
        body = dumps_toml(table, name)
        parts.append(f"[{name}]\n{body}" if body else f"[{name}]")
    return "\n\n".join(p for p in parts if p) + ("\n" if not _prefix else "")


def save_toml(data: dict, path: str | Path) -> None:
    """Write ``data`` (see :func:`dumps_toml`) to ``path`` atomically: a crash never leaves half a file.

    Raises
    ------
    OutputError
        The file cannot be written (the message names it); an existing file is left as it was.
    """
    text = dumps_toml(data)   # before opening anything: a value TOML cannot hold raises here
    with atomic_write(path) as fh:
        fh.write(text)
