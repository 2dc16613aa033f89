"""Small argument checks shared by every layer (private).

Messages follow one form: "The 'x' parameter of Y must be ...; got ...".
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .errors import NonFiniteError, ParameterError, ShapeError

__all__ = ["as_array", "as_vector", "as_matrix", "check_positive", "check_nonnegative",
           "check_in_range"]


def as_array(value: Any, name: str, owner: str, shape: tuple[int | None, ...] | None = None,
             finite: bool = True, dtype=float) -> np.ndarray:
    """Convert ``value`` to an array, checking its shape (None = any size on that axis) and finiteness."""
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"The '{name}' parameter of {owner} must be numeric; got {value!r}") from exc
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == a for s, a in zip(shape, arr.shape))
        if not ok:
            want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
            raise ShapeError(
                f"The '{name}' parameter of {owner} must have shape {want}; got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"The '{name}' parameter of {owner} must be finite; got NaN or inf")
    return arr


def as_vector(value: Any, name: str, owner: str, size: int | None = None,
              finite: bool = True) -> np.ndarray:
    """A finite 1-D float array of the given size (a scalar is broadcast when size is given)."""
    arr = np.asarray(value, dtype=float) if np.ndim(value) else None
    if arr is None and size is not None:
        value = np.full(size, float(value))
    return as_array(value, name, owner, (size,), finite=finite)


def as_matrix(value: Any, name: str, owner: str, shape: tuple[int, int] = (3, 3)) -> np.ndarray:
    """A finite 2-D float array of the given shape."""
    return as_array(value, name, owner, shape)


def _real(value: Any, name: str, owner: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"The '{name}' parameter of {owner} must be a number; got "
                             f"{value!r}") from exc
    if not math.isfinite(x):
        raise NonFiniteError(f"The '{name}' parameter of {owner} must be finite; got {value!r}")
    return x


def check_positive(value: Any, name: str, owner: str) -> float:
    """A finite float > 0."""
    x = _real(value, name, owner)
    if x <= 0:
        raise ParameterError(f"The '{name}' parameter of {owner} must be > 0; got {value!r}")
    return x


def check_nonnegative(value: Any, name: str, owner: str) -> float:
    """A finite float >= 0."""
    x = _real(value, name, owner)
    if x < 0:
        raise ParameterError(f"The '{name}' parameter of {owner} must be >= 0; got {value!r}")
    return x


def check_in_range(value: Any, name: str, owner: str, low: float, high: float,
                   closed: bool = True) -> float:
    """A finite float in [low, high] (or (low, high) when ``closed`` is False)."""
    x = _real(value, name, owner)
    inside = low <= x <= high if closed else low < x < high
    if not inside:
        brackets = "[]" if closed else "()"
        raise ParameterError(f"The '{name}' parameter of {owner} must be in "
                             f"{brackets[0]}{low}, {high}{brackets[1]}; got {value!r}")
    return x
