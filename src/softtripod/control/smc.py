"""The sliding-mode baseline that the paper's Section IV sets aside, with a boundary layer.

Surface and law, per axis (e = P_r - xi1, e' = P_r' - xi2):

.. math::

    s = \\dot e + \\Lambda e, \\qquad
    u = B^{-1}\\left[\\ddot P_r + \\Lambda \\dot e - A_p \\xi_1 - A_v \\xi_2 - d_0
        + K\\,\\mathrm{sat}(s / \\phi)\\right]

so that s' = -K sat(s / phi) - d: with K > |d| every s reaches the layer |s| <= phi in finite time
and, on the surface, e decays like exp(-Lambda t). The layer (phi > 0) replaces sign(s) to avoid
chattering (phi = 0 restores the discontinuous law); inside it the loop is linear and the error
stays below phi |d| / (K Lambda). The gain must over-bound d, which is the drawback the paper
names: an over-estimated bound means large gains.

Tuning rule (:func:`smc_gains`): Lambda = ln(1 / band) / t_s (e reaches the band in t_s on the
surface), K = (1 + margin) d_bound, phi = (1 + margin) Lambda e_tol (then |e| <= e_tol in the
layer for |d| <= d_bound).
"""

from __future__ import annotations

import math

import numpy as np

from .._validation import check_in_range, check_nonnegative, check_positive
from ..errors import ParameterError, UnstableGainsError
from ..model.checks import require_nominal_model
from . import kernels as K
from ._common import LimitedController, check_differentiator, check_xi, homogeneous_records
from .gains import _per_axis

__all__ = ["SlidingModeController", "smc_gains"]


def smc_gains(settling_time_s, disturbance_bound, error_tolerance_mm, margin: float = 0.5,
              band: float = 0.02) -> dict[str, np.ndarray]:
    """Surface slope, switching gain and boundary layer from the tuning rule in the module notes.

    Parameters
    ----------
    settling_time_s : float or array_like (3,)
        Time for e to reach the band once on the surface, s.
    disturbance_bound : float or array_like (3,)
        Bound on |d| per axis, mm/s^2.
    error_tolerance_mm : float or array_like (3,)
        Largest error accepted inside the boundary layer, mm.
    margin : float
        Relative margin of K over the bound (K = (1 + margin) d_bound).
    band : float
        Relative settling band (0.02 = 2 %).

    Returns
    -------
    dict
        ``lam`` (1/s), ``K`` (mm/s^2), ``phi`` (mm/s), each (3,).
    """
    owner = "smc_gains"
    ts = _per_axis(settling_time_s, "settling_time_s", owner)
    db = _per_axis(disturbance_bound, "disturbance_bound", owner)
    tol = _per_axis(error_tolerance_mm, "error_tolerance_mm", owner)
    for i in range(3):
        check_positive(ts[i], "settling_time_s", owner)
        check_positive(db[i], "disturbance_bound", owner)
        check_positive(tol[i], "error_tolerance_mm", owner)
    margin = check_nonnegative(margin, "margin", owner)
    band = check_in_range(band, "band", owner, 0.0, 1.0, closed=False)
    lam = math.log(1.0 / band) / ts
    return {"lam": lam, "K": (1.0 + margin) * db, "phi": (1.0 + margin) * lam * tol}


class SlidingModeController(LimitedController):
    """Sliding-mode controller with boundary layer on the nominal model.

    Parameters
    ----------
    model : NominalModel
        Nominal matrices A_v (1/s), A_p (1/s^2), B (mm/(s^2 rad)).
    differentiator : object
        Order >= 1 differentiator giving P and P' (mm, mm/s).
    lam : float or array_like (3,)
        Surface slope Lambda, 1/s (> 0).
    K : float or array_like (3,)
        Switching gain, mm/s^2 (> 0; must exceed |d|).
    phi : float or array_like (3,)
        Boundary layer half-width on s, mm/s (>= 0; 0 = sign function).
    u_min, u_max : float or array_like (3,), optional
        Command range, rad.
    rate_max : float or array_like (3,), optional
        Command rate limit, rad/s.
    """

    _owner = "SlidingModeController"

    def __init__(self, model, differentiator, lam, K, phi, u_min=None, u_max=None, rate_max=None):
        self.model = model
        self.differentiator = differentiator
        self.lam = lam
        self.K = K
        self.phi = phi
        self.u_min = u_min
        self.u_max = u_max
        self.rate_max = rate_max

    _diagnostics = {"P_hat": ("P_hat", None), "P_dot_hat": ("P_dot_hat", None), "s": ("s", None),
                    "e": ("e", None), "e_dot": ("e_dot", None), "u_raw": ("u_raw", None)}

    def _parameters(self) -> np.ndarray:
        owner = self._owner
        model = require_nominal_model(self.model, owner)
        lam = _per_axis(self.lam, "lam", owner)
        k = _per_axis(self.K, "K", owner)
        phi = _per_axis(self.phi, "phi", owner)
        if np.any(lam <= 0) or np.any(k <= 0):
            raise UnstableGainsError(f"The gains of {owner} must be lam > 0 and K > 0; "
                                     f"got lam={lam.tolist()}, K={k.tolist()}")
        if np.any(phi < 0):
            raise ParameterError(f"The 'phi' parameter of {owner} must be >= 0; got {phi.tolist()}")
        check_differentiator(self.differentiator, 1, owner)
        return K.new_parameters(K.SMC_PARAMETERS, model, self._limits(), lam=lam, K=k, phi=phi)

    def reset(self, y0, t0: float = 0.0, u0=None) -> None:
        """Validate and restart the differentiator at ``y0`` (mm), ``t0`` (s); ``u0`` (rad) applied now."""
        prm = self._parameters()
        y0, u0, t0 = self._start(y0, t0, u0)
        state = K.new_state(K.SMC_STATE, t0, u0)
        state["P_hat"] = y0
        self.differentiator.reset(y0, t0)
        self._homogeneous = homogeneous_records(self.differentiator) is not None
        self._bind(prm, state)

    def _differentiator_records(self):
        return homogeneous_records(self.differentiator)

    def has_kernel(self) -> bool:
        """Whether :meth:`kernel` gives records: True with a homogeneous-family differentiator."""
        from ..estimation.homogeneous import HomogeneousDifferentiator
        return isinstance(self.differentiator, HomogeneousDifferentiator)

    def step(self, y, t: float, ref, u_applied) -> np.ndarray:
        """One update: ``y`` mm at ``t`` s, ``ref`` rows (mm, mm/s, mm/s^2), ``u_applied`` rad -> u, rad (3,)."""
        y, t, ref, ua = self._step_inputs(y, t, ref, u_applied)
        owner = self._owner
        if self._homogeneous:
            dprm, dst = self.differentiator.kernel()
            status = K.smc_step(self._prm, self._state, dprm, dst, y, t, ref, ua)
        else:
            if not K.inputs_finite(y, ref, ua):  # before the differentiator consumes y
                self._check(K.NONFINITE_INPUT, t)
            xi = check_xi(self.differentiator.step(y, t), 2, owner)
            status = K.smc_update(self._prm, self._state, xi, ua, ref, t)
        self._check(status, t)
        return self._u.copy()

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Last step's P_hat (mm), P_dot_hat (mm/s), s (mm/s), e (mm), e_dot (mm/s), u_raw (rad)."""
        return super().diagnostics()
