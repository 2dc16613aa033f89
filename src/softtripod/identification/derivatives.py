"""Derivatives of a recorded P(t) for identification: the paper's HOMD (causal) or an offline smoother.

The paper computes P' and P'' of the identification run with its HOMD differentiator (7) (Section
VII-B-1). The causal differentiators of :mod:`softtripod.estimation` run here exactly as they would on
the robot ("high-gain", "homd", "hosm"). Because identification is offline, a non-causal
Savitzky-Golay fit ("savgol": local polynomial least squares, centred window) is also offered as a
comparison: it has no lag, which matters when P'' is regressed on P' and P.
"""

from __future__ import annotations

import numpy as np

from .._validation import as_array, check_positive
from ..errors import ParameterError, ShapeError

__all__ = ["DERIVATIVE_METHODS", "DEFAULT_SETTINGS", "estimate_derivatives", "savgol_derivatives"]

#: Methods accepted by :func:`estimate_derivatives`.
DERIVATIVE_METHODS = ("homd", "high-gain", "hosm", "savgol")

#: Default settings per method (the paper prints none, NOTES.md item 7): time constants of 20 ms
#: and, for HOSM, a bound L = 3000 mm/s^3 on the third derivative of P (a 10 mm sine at 6.7 rad/s),
#: chosen for 120 Hz motion capture and the excitation's frequencies; the caller's keys override.
DEFAULT_SETTINGS = {
    "homd": {"alpha": 0.9, "epsilon": 0.02},
    "high-gain": {"epsilon": 0.02},
    "hosm": {"L": 3000.0},
    "savgol": {"window_s": 0.15, "polyorder": 3},
}


def _check_time(t: np.ndarray, owner: str) -> np.ndarray:
    t = as_array(t, "t", owner, (None,))
    if t.size < 3:
        raise ShapeError(f"The 't' parameter of {owner} must hold at least 3 samples; got {t.size}")
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise ParameterError(f"The 't' parameter of {owner} must be strictly increasing; "
                             f"got t[{k + 1}] = {float(t[k + 1])!r} after t[{k}] = {float(t[k])!r}")
    return t


def savgol_derivatives(t, P, window_s: float = 0.15, polyorder: int = 3) -> np.ndarray:
    """Non-causal Savitzky-Golay estimates of P, P', P'' (offline only).

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s, strictly increasing (uneven steps are resampled on a uniform grid and back by cubic splines).
    P : array_like, shape (N, C)
        Samples, mm (any number of channels C).
    window_s : float
        Width of the centred fitting window, s.
    polyorder : int
        Degree of the local polynomial (>= 2 so that P'' exists).

    Returns
    -------
    ndarray, shape (N, 3, C)
        Rows: value (mm), first derivative (mm/s), second derivative (mm/s^2) at each t.
    """
    from scipy.interpolate import CubicSpline
    from scipy.signal import savgol_filter

    owner = "savgol_derivatives"
    t = _check_time(t, owner)
    P = as_array(P, "P", owner, (t.size, None))
    check_positive(window_s, "window_s", owner)
    if not isinstance(polyorder, int) or polyorder < 2:
        raise ParameterError(f"The 'polyorder' parameter of {owner} must be an integer >= 2; got "
                             f"{polyorder!r}")
    dt = float(np.median(np.diff(t)))
    uniform = np.allclose(np.diff(t), dt, rtol=1e-6, atol=1e-9)
    grid = t if uniform else np.arange(t[0], t[-1] + 0.5 * dt, dt)
    # Cubic (not linear) resampling, so that uneven steps do not add kinks to the derivatives.
    Y = P if uniform else CubicSpline(t, P, axis=0)(grid)
    window = max(polyorder + 2, int(round(window_s / dt)) | 1)
    if window > grid.size:
        window = grid.size if grid.size % 2 else grid.size - 1
    if window <= polyorder:
        raise ParameterError(f"The record given to {owner} is too short for a window of degree "
                             f"{polyorder}; "
                             f"got {grid.size} samples")
    out = np.empty((grid.size, 3, Y.shape[1]))
    for order in range(3):
        out[:, order] = savgol_filter(Y, window, polyorder, deriv=order, delta=dt, axis=0, mode="interp")
    if uniform:
        return out
    return CubicSpline(grid, out, axis=0)(t)


def estimate_derivatives(t, P, method: str = "homd", differentiator: dict | None = None) -> np.ndarray:
    """P, P', P'' of a record by the chosen differentiator.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s, strictly increasing.
    P : array_like, shape (N, C)
        Measured positions, mm.
    method : str
        "homd" (the paper's choice, default), "high-gain", "hosm" (causal, from
        :mod:`softtripod.estimation`) or "savgol" (offline, non-causal).
    differentiator : dict, optional
        Extra keys of the differentiator's TOML table (``softtripod.estimation.DifferentiatorConfig``
        fields such as ``scheme``, ``L``, ``alpha``, ``epsilon``; for "savgol": ``window_s``,
        ``polyorder``), merged over :data:`DEFAULT_SETTINGS`. ``order``, when given, must be 2
        (P'' is needed) and ``method``, when given, must equal ``method``.

    Returns
    -------
    ndarray, shape (N, 3, C)
        Value (mm), first (mm/s) and second (mm/s^2) derivative estimates at each sample time.
    """
    owner = "estimate_derivatives"
    if method not in DERIVATIVE_METHODS:
        raise ParameterError(f"The 'method' parameter of {owner} must be one of "
                             f"{', '.join(DERIVATIVE_METHODS)}; got {method!r}")
    t = _check_time(t, owner)
    P = as_array(P, "P", owner, (t.size, None))
    table = {**DEFAULT_SETTINGS[method], **(differentiator or {})}
    # Keys that could only be ignored are refused: silently overriding them would hide a mistake.
    given_order = table.pop("order", 2)
    if isinstance(given_order, bool) or given_order != 2:
        raise ParameterError(f"The 'differentiator' parameter of {owner} must have order = 2 (P'' "
                             "is "
                             f"needed); got order = {given_order!r}")
    given_method = table.pop("method", method)
    if given_method != method:
        raise ParameterError(f"The 'differentiator' parameter of {owner} has method = "
                             f"{given_method!r}, which conflicts with method = {method!r}")
    if method == "savgol":
        unknown = sorted(set(table) - {"window_s", "polyorder"})
        if unknown:
            raise ParameterError(f"The 'differentiator' parameter of {owner} has unknown key "
                                 f"'{unknown[0]}' for method 'savgol' (allowed: polyorder, "
                                 "window_s)")
        return savgol_derivatives(t, P, **table)
    from ..estimation import build_differentiator

    table["method"] = method
    table["order"] = 2
    dt = float(np.median(np.diff(t)))
    diff = build_differentiator(table, dt, path="differentiator")
    # The differentiator starts from the first sample with zero derivatives (its reset state).
    out = np.empty((t.size, 3, P.shape[1]))
    out[0] = diff.reset(P[0], t0=float(t[0]))
    out[1:] = diff.run(P[1:], t[1:])
    return out
