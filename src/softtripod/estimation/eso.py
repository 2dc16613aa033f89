"""A linear extended-state observer (ESO) with Gao's bandwidth parameterisation.

Per axis, the plant is written P'' = f + b0 u with the known input gain b0 = B (the nominal model's
B, mm/(s^2 rad)) and the total disturbance f (everything else: A_v P' + A_p P + d) taken as an
extra state with f' ~ 0. The observer state z = (z1, z2, z3) estimates (P, P', f).

Discretisation: the "current" discrete ESO (Miklosovic, Radke and Gao 2006). Over an interval h
the model is integrated exactly with u held (z1 += h z2 + h^2/2 (z3 + b0 u), z2 += h (z3 + b0 u)),
then corrected by the innovation y - z1 with gains

.. math::  l_1 = 1 - \\beta^3,\\quad l_2 = \\tfrac{3}{2h}(1 - \\beta)^2 (1 + \\beta),\\quad
           l_3 = \\tfrac{1}{h^2} (1 - \\beta)^3,\\qquad \\beta = e^{-\\omega_o h}

which put the three eigenvalues of the discrete error dynamics at beta, the image of the
continuous triple pole -omega_o (Gao's choice). The gains are recomputed from each interval, so
irregular sampling is handled. Unlike the algebraic estimate (9), the observer uses the input, so
it needs no second derivative of the measurement: its noise sensitivity is set by omega_o alone.

References
----------
Z. Gao, "Scaling and bandwidth-parameterization based controller tuning", ACC 2003.
R. Miklosovic, A. Radke, Z. Gao, "Discrete implementation and generalization of the extended
state observer", ACC 2006.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._validation import as_array, check_positive
from ..errors import NonFiniteError, NotResetError, ParameterError, ShapeError

__all__ = ["ExtendedStateObserver", "eso_gains", "eso_update"]


@numba.njit(cache=True)
def eso_update(z, y, u, B, omega, h):
    """One predict-correct step of z (3, 3) in place over h (s) with y (mm), u (rad) held, B
    (mm/(s^2 rad)), omega (rad/s); returns False on non-finite input (z unchanged)."""
    for i in range(3):
        if not (math.isfinite(y[i]) and math.isfinite(u[i])):
            return False
    beta = math.exp(-omega * h)
    one_b = 1.0 - beta
    l1 = 1.0 - beta * beta * beta
    l2 = 1.5 * one_b * one_b * (1.0 + beta) / h
    l3 = one_b * one_b * one_b / (h * h)
    for i in range(3):
        acc = z[2, i] + B[i, 0] * u[0] + B[i, 1] * u[1] + B[i, 2] * u[2]
        z1 = z[0, i] + h * z[1, i] + 0.5 * h * h * acc
        z2 = z[1, i] + h * acc
        innov = y[i] - z1
        z[0, i] = z1 + l1 * innov
        z[1, i] = z2 + l2 * innov
        z[2, i] = z[2, i] + l3 * innov
    return True


@numba.njit(cache=True)
def _eso_run(Y, t, U, B, omega, out):
    for k in range(1, Y.shape[0]):
        out[k] = out[k - 1]
        if not eso_update(out[k], Y[k], U[k], B, omega, t[k] - t[k - 1]):
            return k
    return -1


def eso_gains(bandwidth_rad_s: float, dt: float) -> np.ndarray:
    """Correction gains (l1, l2, l3) of the current discrete ESO (dimensionless, 1/s, 1/s^2).

    Parameters
    ----------
    bandwidth_rad_s : float
        Observer bandwidth omega_o, rad/s.
    dt : float
        Sampling interval h, s.

    Returns
    -------
    ndarray, shape (3,)
    """
    w = check_positive(bandwidth_rad_s, "bandwidth_rad_s", "eso_gains")
    h = check_positive(dt, "dt", "eso_gains")
    beta = math.exp(-w * h)
    return np.array([1 - beta ** 3, 1.5 * (1 - beta) ** 2 * (1 + beta) / h, (1 - beta) ** 3 / h ** 2])


class ExtendedStateObserver:
    """Linear ESO estimating P (mm), P' (mm/s) and the total disturbance f (mm/s^2) per axis.

    Parameters
    ----------
    B : array_like, shape (3, 3)
        Input gain b0, mm/(s^2 rad) (the nominal model's B).
    bandwidth_rad_s : float
        Observer bandwidth omega_o, rad/s (Gao: 3 to 10 times the control bandwidth).

    Notes
    -----
    ``reset`` starts at z = (y0, 0, -B u0): the robot at rest under u0 (P'' = 0 = f + B u0).
    """

    def __init__(self, B, bandwidth_rad_s: float):
        self.B = B
        self.bandwidth_rad_s = bandwidth_rad_s
        self._t = None

    def _validate(self) -> None:
        owner = "ExtendedStateObserver"
        self._B = np.ascontiguousarray(as_array(self.B, "B", owner, (3, 3)))
        self._omega = check_positive(self.bandwidth_rad_s, "bandwidth_rad_s", owner)

    def reset(self, y0, t0: float = 0.0, u0=None) -> None:
        """Start at measurement ``y0`` (mm, (3,)), time ``t0`` (s), applied angles ``u0`` (rad)."""
        owner = "ExtendedStateObserver"
        self._validate()
        y0 = as_array(y0, "y0", owner, (3,))
        u0 = np.zeros(3) if u0 is None else as_array(u0, "u0", owner, (3,))
        self.z = np.zeros((3, 3))
        self.z[0] = y0
        self.z[2] = -self._B @ u0
        self._t = float(t0)

    def update(self, y, t: float, u_applied) -> np.ndarray:
        """Like :meth:`step` but returns the internal (3, 3) state without a copy (for controllers)."""
        if self._t is None:
            raise NotResetError("ExtendedStateObserver.step() called before reset()")
        h = float(t) - self._t
        if not h > 0.0:
            raise ParameterError(f"The 't' parameter of ExtendedStateObserver.step must increase; "
                             f"got t={t!r} after t={self._t!r}")
        if not eso_update(self.z, y, u_applied, self._B, self._omega, h):
            raise NonFiniteError("The 'y' and 'u_applied' parameters of ExtendedStateObserver.step "
                                 f"must be finite; got NaN or inf at t={t!r}")
        self._t = float(t)
        return self.z

    def step(self, y, t: float, u_applied) -> np.ndarray:
        """One update with measurement ``y`` (mm) at ``t`` (s) and the angles ``u_applied`` (rad)
        held over the last interval; returns rows P_hat (mm), P_dot_hat (mm/s), f_hat (mm/s^2)."""
        owner = "ExtendedStateObserver.step"
        y = np.ascontiguousarray(as_array(y, "y", owner, (3,), finite=False))
        u = np.ascontiguousarray(as_array(u_applied, "u_applied", owner, (3,), finite=False))
        return self.update(y, t, u).copy()

    def run(self, Y, t, U) -> np.ndarray:
        """Vectorised path: reset at sample 0, then step through samples 1..N-1.

        Parameters
        ----------
        Y : array_like, shape (N, 3)
            Measured P, mm.
        t : array_like, shape (N,)
            Strictly increasing times, s.
        U : array_like, shape (N, 3)
            Applied angles at each sample's time, rad.

        Returns
        -------
        ndarray, shape (N, 3, 3)
            Row k: P_hat, P_dot_hat, f_hat after sample k (equal to stepping).
        """
        owner = "ExtendedStateObserver.run"
        Y = np.ascontiguousarray(as_array(Y, "Y", owner, (None, 3)))
        n = Y.shape[0]
        t = np.ascontiguousarray(as_array(t, "t", owner, (n,)))
        U = np.ascontiguousarray(as_array(U, "U", owner, (n, 3)))
        if n == 0:
            raise ShapeError(f"The 'Y' parameter of {owner} must hold at least one sample; got 0")
        if np.any(np.diff(t) <= 0):
            raise ParameterError(f"The 't' parameter of {owner} must be strictly increasing")
        self.reset(Y[0], t[0], U[0])
        out = np.zeros((n, 3, 3))
        out[0] = self.z
        _eso_run(Y, t, U, self._B, self._omega, out)
        self.z = out[-1].copy()
        self._t = float(t[-1])
        return out
