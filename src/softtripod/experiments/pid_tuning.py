"""A fair, reproducible tuning of the PID baseline: gains optimised for the same step on the same plant.

The paper compares controller (10) with "a simple PID controller" whose gains it does not give
(Section VII-B-2). Here the PID of :mod:`softtripod.control.pid` (per axis, decoupled by the nominal
B^-1, filtered derivative, anti-windup) gets gains that minimise the time-weighted absolute error

.. math:: J = \\int_{t_s}^{T} (t - t_s)\\, \\lVert P(t) - P_r(t) \\rVert \\, dt \\quad (\\text{ITAE, mm s}^2)

of the very run it is compared on (the step of Fig. 4, same plant, servo and motion capture),
by Nelder-Mead over (log Kp, log Ki, log Kd), the same gains on the three axes (the decoupler makes
the axes alike). The search starts from the pole-placement rule
:func:`~softtripod.control.pid.pid_gains_from_settling` and its evaluations are deterministic (the
scenario's seed fixes the sensor noise), so the tuning is reproducible. ITAE rather than the
settling time itself: the settling time is piecewise constant in the gains, which stalls a simplex.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from ..errors import ParameterError, SimulationDiverged, UnstableGainsError
from ..simulation.metrics import error_norm

__all__ = ["itae", "PIDTuning", "tune_pid", "UNSTABLE_COST"]

#: Cost given to gains that are rejected or whose run diverges (larger than any finite ITAE here).
UNSTABLE_COST = 1e9


def itae(t, err, start_s: float = 0.0) -> float:
    """Integral of (t - start_s) |err| over t >= start_s, trapezoid rule, mm s^2.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s.
    err : array_like, shape (N,) or (N, 3)
        Error, mm (a vector error is reduced to its norm).
    start_s : float
        When the step is applied, s.
    """
    t = np.asarray(t, dtype=float)
    e = error_norm(err, "itae")
    keep = t >= start_s
    t, e = t[keep], e[keep]
    if t.size < 2:
        return 0.0
    w = (t - start_s) * e
    return float(np.sum(0.5 * (w[1:] + w[:-1]) * np.diff(t)))


@dataclasses.dataclass(frozen=True)
class PIDTuning:
    """The outcome of :func:`tune_pid`.

    Parameters
    ----------
    gains : dict
        ``Kp`` (1/s^2), ``Ki`` (1/s^3), ``Kd`` (1/s): the best gains found (same on each axis).
    cost : float
        Their ITAE, mm s^2.
    initial_gains : dict
        The starting point (the pole-placement rule).
    initial_cost : float
        Its ITAE, mm s^2.
    evaluations : int
        Closed-loop runs used.
    history : list of (dict, float)
        Every evaluated (gains, cost), in order.
    """

    gains: dict
    cost: float
    initial_gains: dict
    initial_cost: float
    evaluations: int
    history: list

    def to_dict(self) -> dict:
        """JSON-ready summary (without the history)."""
        return {"gains": self.gains, "cost_mm_s2": self.cost, "initial_gains": self.initial_gains,
                "initial_cost_mm_s2": self.initial_cost, "evaluations": self.evaluations}


def tune_pid(cost: Callable[[dict], float], initial_gains: dict, max_evaluations: int = 40) -> PIDTuning:
    """Minimise ``cost(gains)`` over (log Kp, log Ki, log Kd) by Nelder-Mead from ``initial_gains``.

    Parameters
    ----------
    cost : callable(dict) -> float
        Runs the closed loop with ``{"Kp", "Ki", "Kd"}`` (floats) and returns its ITAE (mm s^2).
        :class:`~softtripod.errors.UnstableGainsError` (rejected gains),
        :class:`~softtripod.errors.SimulationDiverged` (diverged run) or a non-finite value counts as
        :data:`UNSTABLE_COST`; any other error propagates (a broken scenario is not a bad gain).
    initial_gains : dict
        ``Kp`` > 0 (1/s^2), ``Ki`` > 0 (1/s^3), ``Kd`` > 0 (1/s): the starting point.
    max_evaluations : int
        Budget of cost evaluations (>= 4).

    Returns
    -------
    PIDTuning
    """
    from scipy.optimize import minimize

    owner = "tune_pid"
    if not isinstance(max_evaluations, int) or max_evaluations < 4:
        raise ParameterError(f"The 'max_evaluations' parameter of {owner} must be an integer >= 4; "
                             f"got {max_evaluations!r}")
    try:
        start = np.array([float(np.mean(initial_gains[k])) for k in ("Kp", "Ki", "Kd")])
    except (KeyError, TypeError, ValueError) as exc:
        raise ParameterError(f"The 'initial_gains' parameter of {owner} must hold Kp, Ki and Kd > "
                             "0; "
                             f"got {initial_gains!r}") from exc
    if not (np.all(np.isfinite(start)) and np.all(start > 0)):
        raise ParameterError(f"The 'initial_gains' parameter of {owner} must hold Kp, Ki and Kd > "
                             "0; "
                             f"got {initial_gains!r}")
    x0 = np.log(start)
    history: list = []
    cache: dict = {}

    def gains_of(x) -> dict:
        return {k: float(v) for k, v in zip(("Kp", "Ki", "Kd"), np.exp(x))}

    def objective(x) -> float:
        key = tuple(np.round(x, 12))
        if key in cache:
            return cache[key]
        if len(history) >= max_evaluations:
            return UNSTABLE_COST
        gains = gains_of(x)
        try:
            value = float(cost(gains))
        except (UnstableGainsError, SimulationDiverged):
            value = UNSTABLE_COST
        if not math.isfinite(value):
            value = UNSTABLE_COST
        history.append((gains, value))
        cache[key] = value
        return value

    initial_cost = objective(x0)
    # A simplex that spans a factor of 2 in each gain: wide enough to leave a poor start quickly.
    simplex = np.vstack([x0, x0 + np.diag(np.full(3, math.log(2.0)))])
    minimize(objective, x0, method="Nelder-Mead",
             options={"initial_simplex": simplex, "maxfev": max_evaluations, "xatol": 0.02,
                      "fatol": 1e-4 * max(initial_cost, 1e-9)})
    best_gains, best_cost = min(history, key=lambda item: item[1])
    return PIDTuning(gains=best_gains, cost=best_cost, initial_gains=gains_of(x0),
                     initial_cost=initial_cost, evaluations=len(history), history=list(history))
