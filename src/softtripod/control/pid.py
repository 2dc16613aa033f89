"""A MIMO PID baseline (the paper's Fig. 4), decoupled by the nominal B, and its tuning rule.

Per axis, in task space (mm), with a static decoupler from the nominal model:

.. math::  u = B^{-1} \\left[K_p e + I + K_d (\\dot P_r - \\dot y_f)\\right],\\qquad
           \\dot I = K_i e + T_t^{-1} B (u_{sat} - u)

e = P_r - y; y_f is the measurement through a first-order filter of time constant tau_f (the
derivative acts on the measurement, so set-point steps do not kick); the integrator tracks the
limited command with time constant T_t (back-calculation anti-windup). The paper gives no PID
gains or structure: decoupling by B^-1 is what makes a per-axis tuning rule possible at all
(the paper's remark that MIMO PID lacks one, Section VII-B-2).

Tuning rule (:func:`pid_gains_from_settling`): with B^-1 the nominal plant is about a double
integrator per axis, P'' ~ v (the small A_v, A_p, d terms are left to the loop), and the closed
loop s^3 + Kd s^2 + Kp s + Ki gets its poles at (s^2 + 2 zeta w s + w^2)(s + alpha w):
Kd = (2 zeta + alpha) w, Kp = (1 + 2 zeta alpha) w^2, Ki = alpha w^3, with w chosen as for
:func:`~softtripod.control.gains.gains_from_settling`; tau_f = Kd / (N Kp) with N = 10 and
T_t = sqrt(Kd / Ki) = sqrt(Ti Td) (Astrom and Hagglund's rules).
"""

from __future__ import annotations

import numpy as np

from .._validation import check_in_range, check_nonnegative, check_positive
from ..errors import ParameterError, UnstableGainsError
from ..model.checks import require_nominal_model
from . import kernels as K
from ._common import LimitedController
from .gains import _normalised_settling, _per_axis

__all__ = ["PIDController", "pid_gains_from_settling"]


def pid_gains_from_settling(settling_time_s, damping=1.0, alpha=1.0, band: float = 0.02,
                            filter_ratio: float = 10.0, min_filter_s: float = 0.0) -> dict[str, np.ndarray]:
    """PID gains for the B^-1-decoupled nominal plant by pole placement (see the module notes).

    Parameters
    ----------
    settling_time_s : float or array_like, shape (3,)
        Settling time of the dominant complex pair, s.
    damping : float or array_like, shape (3,)
        Damping ratio zeta of the pair.
    alpha : float
        Integral pole at -alpha w, relative to w (1 puts all poles at -w when zeta = 1).
    band : float
        Settling band, relative (0.02 = 2 %).
    filter_ratio : float
        N in tau_f = Td / N (derivative filter).
    min_filter_s : float
        Floor on tau_f, s (>= 0): a derivative filter shorter than two or three sampling periods
        passes the measurement noise at the frame rate to the command (a PID tuned to a
        one-frame filter cycles at the servo's rate limit on the FEM tripod).

    Returns
    -------
    dict
        ``Kp`` (1/s^2), ``Ki`` (1/s^3), ``Kd`` (1/s), ``tau_f`` (s), ``tracking_time_s`` (s), each (3,).
    """
    owner = "pid_gains_from_settling"
    ts = _per_axis(settling_time_s, "settling_time_s", owner)
    zeta = _per_axis(damping, "damping", owner)
    for i in range(3):
        check_positive(ts[i], "settling_time_s", owner)
        check_positive(zeta[i], "damping", owner)
    alpha = check_positive(alpha, "alpha", owner)
    band = check_in_range(band, "band", owner, 0.0, 1.0, closed=False)
    n = check_positive(filter_ratio, "filter_ratio", owner)
    floor = check_nonnegative(min_filter_s, "min_filter_s", owner)
    w = np.array([_normalised_settling(float(z), band) for z in zeta]) / ts
    kd = (2 * zeta + alpha) * w
    kp = (1 + 2 * zeta * alpha) * w ** 2
    ki = alpha * w ** 3
    return {"Kp": kp, "Ki": ki, "Kd": kd, "tau_f": np.maximum(kd / (n * kp), floor),
            "tracking_time_s": np.sqrt(kd / ki)}


class PIDController(LimitedController):
    """Per-axis PID with derivative filter and anti-windup, decoupled by the nominal B^-1.

    Parameters
    ----------
    model : NominalModel
        Supplies B (mm/(s^2 rad)) for the static decoupler.
    Kp : float or array_like (3,)
        Proportional gain, 1/s^2 (acceleration per mm of error).
    Ki : float or array_like (3,)
        Integral gain, 1/s^3 (>= 0).
    Kd : float or array_like (3,)
        Derivative gain, 1/s (>= 0).
    tau_f : float or array_like (3,)
        Derivative filter time constant, s (> 0).
    tracking_time_s : float or array_like (3,), optional
        Anti-windup tracking time T_t, s; default sqrt(Kd / Ki) (or 1 / sqrt(Kp) without D).
    u_min, u_max : float or array_like (3,), optional
        Command range, rad.
    rate_max : float or array_like (3,), optional
        Command rate limit, rad/s.

    Notes
    -----
    ``reset`` starts the integrator at B u0 so that the first command equals ``u0`` when the
    error is zero (bumpless start). ``u_applied`` is not used: the integrator tracks the
    controller's own limited command.
    """

    _owner = "PIDController"

    def __init__(self, model, Kp, Ki, Kd, tau_f, tracking_time_s=None, u_min=None, u_max=None,
                 rate_max=None):
        self.model = model
        self.Kp = Kp
        self.Ki = Ki
        self.Kd = Kd
        self.tau_f = tau_f
        self.tracking_time_s = tracking_time_s
        self.u_min = u_min
        self.u_max = u_max
        self.rate_max = rate_max

    _diagnostics = {"e": ("e", None), "integral": ("integral", None), "P_hat": ("P_hat", None),
                    "P_dot_hat": ("P_dot_hat", None), "u_raw": ("u_raw", None)}

    def _parameters(self) -> np.ndarray:
        owner = self._owner
        model = require_nominal_model(self.model, owner)
        kp = _per_axis(self.Kp, "Kp", owner)
        ki = _per_axis(self.Ki, "Ki", owner)
        kd = _per_axis(self.Kd, "Kd", owner)
        tau = _per_axis(self.tau_f, "tau_f", owner)
        if np.any(kp <= 0) or np.any(ki < 0) or np.any(kd < 0):
            raise UnstableGainsError(f"The gains of {owner} must be Kp > 0, Ki >= 0, Kd >= 0; "
                                     f"got Kp={kp.tolist()}, Ki={ki.tolist()}, Kd={kd.tolist()}")
        # Routh-Hurwitz of s^3 + Kd s^2 + Kp s + Ki (the decoupled double integrator).
        if np.any(kd * kp <= ki):
            raise UnstableGainsError(f"The gains of {owner} must satisfy Kd Kp > Ki (Routh-Hurwitz of "
                                     f"s^3 + Kd s^2 + Kp s + Ki); got Kd Kp={(kd * kp).tolist()}, Ki={ki.tolist()}")
        if np.any(tau <= 0):
            raise ParameterError(f"The 'tau_f' parameter of {owner} must be > 0; got {tau.tolist()}")
        if self.tracking_time_s is None:
            tt = np.where(ki > 0, np.sqrt(np.divide(kd, ki, out=np.ones(3), where=ki > 0)),
                          1.0 / np.sqrt(kp))
            tt = np.where(tt > 0, tt, 1.0 / np.sqrt(kp))
        else:
            tt = _per_axis(self.tracking_time_s, "tracking_time_s", owner)
            if np.any(tt <= 0):
                raise ParameterError(f"The 'tracking_time_s' parameter of {owner} must be > 0; "
                                     f"got {tt.tolist()}")
        return K.new_parameters(K.PID_PARAMETERS, model, self._limits(), Kp=kp, Ki=ki, Kd=kd,
                                tau_f=tau, inv_tracking_time=1.0 / tt)

    def reset(self, y0, t0: float = 0.0, u0=None) -> None:
        """Validate and start at measurement ``y0`` (mm), time ``t0`` (s), applied angles ``u0`` (rad)."""
        prm = self._parameters()
        y0, u0, t0 = self._start(y0, t0, u0)
        state = K.new_state(K.PID_STATE, t0, u0)
        state["integral"] = self.model.B @ u0
        state["P_hat"] = y0
        self._bind(prm, state)

    def step(self, y, t: float, ref, u_applied) -> np.ndarray:
        """One PID update: ``y`` mm at ``t`` s, ``ref`` rows (mm, mm/s, mm/s^2) -> command, rad (3,).

        ``u_applied`` (rad) is accepted for the common interface and not used.
        """
        y, t, ref, ua = self._step_inputs(y, t, ref, u_applied)
        self._check(K.pid_step(self._prm, self._state, y, t, ref, ua), t)
        return self._u.copy()

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Last step's e (mm), integrator I (mm/s^2), measured P_hat (mm), filtered P_dot_hat
        (mm/s), u_raw (rad)."""
        return super().diagnostics()
