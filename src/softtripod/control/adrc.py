"""Linear active disturbance rejection control (ADRC): an ESO cancels the lumped uncertainty.

The industrial way to estimate and cancel d: the extended-state observer
(:class:`~softtripod.estimation.eso.ExtendedStateObserver`, input gain b0 = the nominal B)
estimates P, P' and the total disturbance f = P'' - B u, and the law

.. math::  u = B^{-1}\\left[\\ddot P_r + K_p (P_r - z_1) + K_d (\\dot P_r - z_2) - z_3\\right]

leaves e'' + Kd e' + Kp e ~ 0 per axis, as (10) does, but without differentiating P twice.

Tuning rule (Gao's bandwidth parameterisation): both closed-loop poles at -omega_c
(Kp = omega_c^2, Kd = 2 omega_c, critically damped) with omega_c from the settling time
(:func:`~softtripod.control.gains.gains_from_settling` with damping 1: omega_c = 5.83 / t_s for a
2 % band), and the observer poles at -omega_o = -k omega_c with k = 5 by default (3 to 10 is
Gao's range; larger k tracks d faster and passes more noise).
"""

from __future__ import annotations

import numpy as np

from .._validation import check_positive
from ..model.checks import require_nominal_model
from . import kernels as K
from ._common import LimitedController
from .gains import _per_axis, check_gains, gains_from_settling

__all__ = ["ADRCController", "adrc_gains"]


def adrc_gains(settling_time_s, observer_ratio: float = 5.0, band: float = 0.02) -> dict:
    """Gao's bandwidth parameterisation from a settling time.

    Parameters
    ----------
    settling_time_s : float
        Closed-loop settling time (critically damped), s.
    observer_ratio : float
        omega_o / omega_c.
    band : float
        Relative settling band (0.02 = 2 %).

    Returns
    -------
    dict
        ``Kp`` (1/s^2, (3,)), ``Kd`` (1/s, (3,)), ``omega_c`` and ``observer_bandwidth_rad_s`` (rad/s).
    """
    check_positive(settling_time_s, "settling_time_s", "adrc_gains")
    ratio = check_positive(observer_ratio, "observer_ratio", "adrc_gains")
    kp, kd = gains_from_settling(settling_time_s, 1.0, band)
    wc = float(kd[0] / 2.0)
    return {"Kp": kp, "Kd": kd, "omega_c": wc, "observer_bandwidth_rad_s": ratio * wc}


class ADRCController(LimitedController):
    """Linear ADRC: ESO with b0 = B plus a PD law on the observer's states.

    Parameters
    ----------
    model : NominalModel
        Supplies B (mm/(s^2 rad)) as the ESO's input gain; A_v, A_p only for the logged d_hat.
    Kp : float or array_like (3,)
        Position gain, 1/s^2.
    Kd : float or array_like (3,)
        Velocity gain, 1/s.
    observer_bandwidth_rad_s : float
        ESO bandwidth omega_o, rad/s.
    u_min, u_max : float or array_like (3,), optional
        Command range, rad.
    rate_max : float or array_like (3,), optional
        Command rate limit, rad/s.

    Notes
    -----
    The observer is fed ``u_applied`` (the angle really applied, limits included), so saturation
    does not wind it up.
    """

    _owner = "ADRCController"

    def __init__(self, model, Kp, Kd, observer_bandwidth_rad_s: float, u_min=None, u_max=None,
                 rate_max=None):
        self.model = model
        self.Kp = Kp
        self.Kd = Kd
        self.observer_bandwidth_rad_s = observer_bandwidth_rad_s
        self.u_min = u_min
        self.u_max = u_max
        self.rate_max = rate_max

    _diagnostics = {"P_hat": ("z", 0), "P_dot_hat": ("z", 1), "f_hat": ("z", 2),
                    "d_hat": ("d_hat", None), "e": ("e", None), "u_raw": ("u_raw", None)}

    def _parameters(self) -> np.ndarray:
        owner = self._owner
        model = require_nominal_model(self.model, owner)
        kp = _per_axis(self.Kp, "Kp", owner)
        kd = _per_axis(self.Kd, "Kd", owner)
        check_gains(kp, kd)
        omega = check_positive(self.observer_bandwidth_rad_s, "observer_bandwidth_rad_s", owner)
        return K.new_parameters(K.ADRC_PARAMETERS, model, self._limits(), Kp=kp, Kd=kd,
                                omega_o=omega)

    def reset(self, y0, t0: float = 0.0, u0=None) -> None:
        """Validate and start the ESO at ``y0`` (mm), ``t0`` (s), applied angles ``u0`` (rad).

        The observer state starts at z = (y0, 0, -B u0), the robot at rest under u0
        (:class:`~softtripod.estimation.eso.ExtendedStateObserver`, whose kernel this controller
        steps on its own record).
        """
        prm = self._parameters()
        y0, u0, t0 = self._start(y0, t0, u0)
        state = K.new_state(K.ADRC_STATE, t0, u0)
        state["z"][0, 0] = y0
        state["z"][0, 2] = -self.model.B @ u0
        self._bind(prm, state)

    def step(self, y, t: float, ref, u_applied) -> np.ndarray:
        """One update: ``y`` mm at ``t`` s, ``ref`` rows (mm, mm/s, mm/s^2), ``u_applied`` rad -> u, rad (3,)."""
        y, t, ref, ua = self._step_inputs(y, t, ref, u_applied)
        self._check(K.adrc_step(self._prm, self._state, y, t, ref, ua), t)
        return self._u.copy()

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Last step's P_hat (mm), P_dot_hat (mm/s), f_hat (mm/s^2), d_hat = f_hat - A_p P_hat -
        A_v P_dot_hat (mm/s^2), e (mm), u_raw (rad)."""
        return super().diagnostics()
