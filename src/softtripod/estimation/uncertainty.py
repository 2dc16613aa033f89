"""The uncertainty estimator, the paper's (9) with the input term restored (NOTES.md erratum 8).

From the model with uncertainty (3), P'' = A_v P' + A_p P + B u + d, so

.. math::  \\hat d = \\xi_3 - A_p \\xi_1 - A_v \\xi_2 - B u_{applied}

with xi1, xi2, xi3 the differentiator's estimates of P, P', P'' (mm, mm/s, mm/s^2) and u_applied
the servo angles (rad) applied when the measurement was taken. The paper's printed (9),
d_hat = xi3 - A_p xi1 - A_v xi2, drops B u; put into (10) it makes u contain -B^-1 xi3 ~ -u, an
algebraic loop: in discrete time u_k ~ -u_(k-1) + ..., which oscillates. The literal form is kept
(``include_input=False``) only so that tests can show it misbehaves.
"""

from __future__ import annotations

import numba
import numpy as np

from .._validation import as_array
from ..errors import NotResetError, ParameterError, ParameterTypeError, ShapeError
from ..model.checks import require_nominal_model
from ..model.nominal import NominalModel

__all__ = ["UncertaintyEstimator", "estimate_uncertainty", "uncertainty_estimate"]


@numba.njit(cache=True)
def uncertainty_estimate(xi, u, A_p, A_v, B, include_input, out):
    """The estimate (9): d_hat = xi3 - A_p xi1 - A_v xi2 [- B u] (mm/s^2) into ``out`` (3,).

    The one implementation of (9): the streaming estimator, the batch estimate and the
    compensating controller all call it. ``xi`` rows P (mm), P' (mm/s), P'' (mm/s^2); ``u`` rad;
    ``include_input`` False is the paper's printed form.
    """
    for i in range(3):
        acc = xi[2, i]
        for j in range(3):
            acc -= A_p[i, j] * xi[0, j] + A_v[i, j] * xi[1, j]
            if include_input:
                acc -= B[i, j] * u[j]
        out[i] = acc


@numba.njit(cache=True)
def _estimate_many(xis, U, A_p, A_v, B, include_input, out):
    for k in range(xis.shape[0]):
        uncertainty_estimate(xis[k], U[k], A_p, A_v, B, include_input, out[k])


def estimate_uncertainty(P, P_dot, P_ddot, u, model: NominalModel,
                         include_input: bool = True) -> np.ndarray:
    """Batch estimate of the lumped uncertainty d (corrected (9)) for stacked samples.

    Parameters
    ----------
    P, P_dot, P_ddot : array_like, shape (N, 3) or (3,)
        Estimates of P (mm), P' (mm/s) and P'' (mm/s^2), e.g. a differentiator's ``run`` output.
    u : array_like, shape (N, 3) or (3,)
        Servo angles applied at each sample's capture time, rad.
    model : NominalModel
        The nominal matrices A_v (1/s), A_p (1/s^2), B (mm/(s^2 rad)).
    include_input : bool
        True (default) subtracts B u (NOTES.md erratum 8); False is the paper's literal (9).

    Returns
    -------
    ndarray, same shape as ``P``
        d_hat, mm/s^2.
    """
    owner = "estimate_uncertainty"
    model = require_nominal_model(model, owner)
    if not isinstance(include_input, bool):
        raise ParameterTypeError(f"The 'include_input' parameter of {owner} must be a bool; "
                                 f"got {include_input!r}")
    P = as_array(P, "P", owner)
    if P.ndim not in (1, 2) or P.shape[-1] != 3:
        raise ShapeError(f"The 'P' parameter of {owner} must have shape (N, 3) or (3,); got {P.shape}")
    arrays = {}
    for name, value in (("P_dot", P_dot), ("P_ddot", P_ddot), ("u", u)):
        arrays[name] = as_array(value, name, owner, P.shape)
    shape = P.shape
    xis = np.ascontiguousarray(np.stack([P, arrays["P_dot"], arrays["P_ddot"]], axis=-2)
                               .reshape(-1, 3, 3))
    U = np.ascontiguousarray(arrays["u"].reshape(-1, 3))
    out = np.empty((xis.shape[0], 3))
    _estimate_many(xis, U, np.ascontiguousarray(model.A_p), np.ascontiguousarray(model.A_v),
                   np.ascontiguousarray(model.B), include_input, out)
    return out.reshape(shape)


class UncertaintyEstimator:
    """Streaming estimator of d: a differentiator on the measured P, then the corrected (9).

    Parameters
    ----------
    model : NominalModel
        Nominal matrices (A_v 1/s, A_p 1/s^2, B mm/(s^2 rad)).
    differentiator : object
        Any object with ``order >= 2``, ``reset(y0, t0)`` and ``step(y, t)`` returning rows
        P, P', P'' (mm, mm/s, mm/s^2), shape (order + 1, 3) (see :mod:`softtripod.estimation`).
    include_input : bool
        True (default): subtract B u_applied (NOTES.md erratum 8). False: the paper's literal (9).

    Notes
    -----
    ``step`` returns d_hat in mm/s^2; ``xi`` holds the last differentiator output.
    """

    def __init__(self, model: NominalModel, differentiator, include_input: bool = True):
        self.model = model
        self.differentiator = differentiator
        self.include_input = include_input
        self._ready = False

    def reset(self, y0, t0: float = 0.0) -> None:
        """Restart the differentiator at measurement ``y0`` (mm, (3,)) and time ``t0`` (s)."""
        owner = "UncertaintyEstimator"
        model = require_nominal_model(self.model, owner)
        order = getattr(self.differentiator, "order", None)
        if not isinstance(order, int) or order < 2:
            raise ParameterError(f"The 'differentiator' parameter of {owner} must estimate P'' "
                             f"(order >= 2); got order {order!r}")
        if not isinstance(self.include_input, bool):
            raise ParameterTypeError(f"The 'include_input' parameter of {owner} must be a bool; "
                                     f"got {self.include_input!r}")
        y0 = as_array(y0, "y0", owner, (3,))
        self.differentiator.reset(y0, float(t0))
        self._mats = (np.ascontiguousarray(model.A_p), np.ascontiguousarray(model.A_v),
                      np.ascontiguousarray(model.B))
        self._d = np.zeros(3)
        self.xi = np.zeros((3, 3))
        self.xi[0] = y0
        self._ready = True

    def step(self, y, t: float, u_applied) -> np.ndarray:
        """One update: measured P ``y`` (mm) at time ``t`` (s), angles ``u_applied`` (rad) -> d_hat (mm/s^2)."""
        if not self._ready:
            raise NotResetError("UncertaintyEstimator.step() called before reset()")
        owner = "UncertaintyEstimator.step"
        y = as_array(y, "y", owner, (3,))
        u = as_array(u_applied, "u_applied", owner, (3,))
        xi = np.ascontiguousarray(self.differentiator.step(y, t), dtype=float)
        self.xi = xi
        uncertainty_estimate(xi, u, self._mats[0], self._mats[1], self._mats[2], self.include_input, self._d)
        return self._d.copy()
