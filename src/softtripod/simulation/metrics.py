"""Performance metrics of a run, as pure functions of sampled signals.

Errors are the distance (mm) between the true P and the reference position; a vector error of shape
(N, k) is reduced to its Euclidean norm per sample. Times in s. A metric that cannot be reached
(never settled) is ``math.inf``; :func:`to_json_value` turns non-finite values into JSON null.
"""

from __future__ import annotations

import math

import numpy as np

from .._validation import as_array, check_nonnegative, check_positive
from ..errors import ParameterError, ShapeError

__all__ = ["error_norm", "settling_time", "overshoot", "iae", "rms_error", "max_error",
           "recovery_time", "steady_state_error", "saturated_fraction", "to_json_value"]


def _signals(t, err, owner: str) -> tuple[np.ndarray, np.ndarray]:
    t = as_array(t, "t", owner, (None,))
    err = error_norm(err, owner)
    if err.shape != t.shape:
        raise ShapeError(f"The 'err' parameter of {owner} must have one sample per time; "
                         f"got {err.shape[0]} samples for {t.size} times")
    if t.size and np.any(np.diff(t) < 0):
        raise ParameterError(f"The 't' parameter of {owner} must be non-decreasing")
    return t, err


def error_norm(err, owner: str = "error_norm") -> np.ndarray:
    """Per-sample error magnitude, mm: ``err`` (N,) as |err|, (N, k) as its row norm.

    Parameters
    ----------
    err : array_like, shape (N,) or (N, k)
        Error samples, mm.
    owner : str
        Name used in error messages.
    """
    err = np.asarray(err, float)
    if err.ndim == 1:
        return np.abs(err)
    if err.ndim == 2:
        return np.sqrt(np.sum(err ** 2, axis=1))
    raise ShapeError(f"The 'err' parameter of {owner} must have shape (N,) or (N, k); got {err.shape}")


def _window(t, start_s, end_s):
    return (t >= start_s) & (t <= end_s)


def settling_time(t, err, band_mm: float, start_s: float = 0.0, interpolate: bool = True) -> float:
    """Time from ``start_s`` until the error enters ``band_mm`` for good, s.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s (non-decreasing).
    err : array_like, shape (N,) or (N, k)
        Error, mm.
    band_mm : float
        Half-width of the band, mm (> 0); the error is inside when its norm is <= band_mm.
    start_s : float
        Time of the step (or disturbance release) from which the settling time is counted, s.
    interpolate : bool
        Locate the last entry into the band by linear interpolation between samples (otherwise
        the first in-band sample's time).

    Returns
    -------
    float
        0 if the error never leaves the band after ``start_s``; ``inf`` if the last sample is
        outside the band (or there is no sample after ``start_s``).
    """
    owner = "settling_time"
    t, e = _signals(t, err, owner)
    band = check_positive(band_mm, "band_mm", owner)
    sel = t >= start_s
    t, e = t[sel], e[sel]
    if t.size == 0 or e[-1] > band:
        return math.inf
    outside = np.flatnonzero(e > band)
    if outside.size == 0:
        return 0.0
    i = outside[-1]
    t_in = t[i + 1]
    if interpolate and e[i] != e[i + 1]:
        frac = (e[i] - band) / (e[i] - e[i + 1])
        t_in = t[i] + frac * (t[i + 1] - t[i])
    return float(t_in - start_s)


def overshoot(P, target, initial) -> float:
    """Largest excursion beyond the target along the step direction, mm (>= 0).

    Parameters
    ----------
    P : array_like, shape (N, 3)
        True positions after the step, mm.
    target : array_like, shape (3,)
        The new set-point, mm.
    initial : array_like, shape (3,)
        The position (or set-point) before the step, mm; must differ from ``target``.
    """
    owner = "overshoot"
    P = as_array(P, "P", owner, (None, 3))
    target = as_array(target, "target", owner, (3,))
    direction = target - as_array(initial, "initial", owner, (3,))
    size = float(np.linalg.norm(direction))
    if size == 0.0:
        raise ParameterError(f"The 'initial' parameter of {owner} must differ from 'target'")
    if P.shape[0] == 0:
        return 0.0
    beyond = (P - target) @ (direction / size)
    return float(max(0.0, beyond.max()))


def iae(t, err, start_s: float = 0.0, end_s: float = math.inf) -> float:
    """Integral of the absolute error over [start_s, end_s] (trapezoid rule), mm s.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s.
    err : array_like, shape (N,) or (N, k)
        Error, mm.
    start_s, end_s : float
        Integration window, s.
    """
    t, e = _signals(t, err, "iae")
    sel = _window(t, start_s, end_s)
    t, e = t[sel], e[sel]
    if t.size < 2:
        return 0.0
    return float(np.sum(0.5 * (e[1:] + e[:-1]) * np.diff(t)))


def rms_error(t, err, start_s: float = 0.0, end_s: float = math.inf) -> float:
    """Root mean square of the error over the samples in [start_s, end_s], mm.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s.
    err : array_like, shape (N,) or (N, k)
        Error, mm.
    start_s, end_s : float
        Window, s (NaN if it holds no sample).
    """
    t, e = _signals(t, err, "rms_error")
    e = e[_window(t, start_s, end_s)]
    return float(np.sqrt(np.mean(e ** 2))) if e.size else math.nan


def max_error(t, err, start_s: float = 0.0, end_s: float = math.inf) -> float:
    """Peak error over [start_s, end_s], mm (the peak after a disturbance when start_s is its onset).

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s.
    err : array_like, shape (N,) or (N, k)
        Error, mm.
    start_s, end_s : float
        Window, s (NaN if it holds no sample).
    """
    t, e = _signals(t, err, "max_error")
    e = e[_window(t, start_s, end_s)]
    return float(e.max()) if e.size else math.nan


def recovery_time(t, err, release_time: float, band: float) -> float:
    """Time after a disturbance's release until the error stays within ``band``, s.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s.
    err : array_like, shape (N,) or (N, k)
        Error, mm.
    release_time : float
        When the disturbance ends, s.
    band : float
        Band half-width, mm (> 0).

    Returns
    -------
    float
        :func:`settling_time` counted from ``release_time``: 0 if the error stays in the band,
        ``inf`` if it has not returned by the end.
    """
    return settling_time(t, err, band, start_s=release_time)


def steady_state_error(t, err, window_s: float = 0.5) -> float:
    """Mean error over the last ``window_s`` seconds of the record, mm.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s.
    err : array_like, shape (N,) or (N, k)
        Error, mm.
    window_s : float
        Length of the final window, s (>= 0; 0 = the last sample only).
    """
    t, e = _signals(t, err, "steady_state_error")
    window_s = check_nonnegative(window_s, "window_s", "steady_state_error")
    if t.size == 0:
        return math.nan
    return float(np.mean(e[t >= t[-1] - window_s]))


def saturated_fraction(u, u_min, u_max, tol: float = 1e-9) -> float:
    """Fraction of samples in which at least one command is at or beyond a range limit.

    Parameters
    ----------
    u : array_like, shape (N, 3)
        Commands, rad (the controller's unrounded output).
    u_min, u_max : float or array_like, shape (3,)
        Range limits, rad.
    tol : float
        A command within ``tol`` rad of a limit counts as saturated.
    """
    u = as_array(u, "u", "saturated_fraction", (None, None))
    if u.shape[0] == 0:
        return math.nan
    hit = (u <= np.asarray(u_min, float) + tol) | (u >= np.asarray(u_max, float) - tol)
    return float(np.mean(np.any(hit, axis=1)))


def to_json_value(value):
    """A metric as a JSON-safe value: non-finite floats and None become None."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None
