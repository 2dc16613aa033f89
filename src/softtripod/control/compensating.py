"""The paper's controller: uncertainty estimate (9) (corrected) and compensating law (10).

.. math::

    \\hat d = \\xi_3 - A_p \\xi_1 - A_v \\xi_2 - B u_{applied}            \\qquad (9)

    u = B^{-1} [-\\hat d - A_p \\xi_1 - A_v \\xi_2 - d_0 + \\ddot P_r + K_p e + K_d \\dot e]   \\qquad (10)

with e = P_r - xi1, e' = P_r' - xi2, the paper's A_p1 -> A_v, A_p2 -> A_p (NOTES.md erratum 1)
and B u restored in (9) (erratum 8). Substituting (9), (10) reads u = u_applied + B^-1 (P_r'' - xi3
+ Kp e + Kd e'): an incremental law that starts from the angle really applied, so saturation
cannot wind it up. With exact derivatives the error obeys e'' + Kd e' + Kp e = 0 (Theorem 1).
A lagging P'' estimate turns that increment into a fast integrator loop. The default
(``input_aware=True``, not in the paper, docs/control.md) differentiates only the part of P that
the input does not explain (y - q with q'' = B u), which removes the lag of xi3 behind B u and
keeps the differentiator's bound on P''' valid under a held command. The paper's own forms are
named variants: ``input_aware=False`` (the plain law, which needs ``d_filter_s``, a low-pass on
d_hat, to be stable with a real differentiator), ``compensate=False`` (drops d_hat: the paper's
Fig. 9 comparison; the error then settles near -Kp^-1 d) and ``literal_eq9=True`` (the printed
(9), to show the algebraic loop it creates).

The equations are compiled once: (9) in
:func:`softtripod.estimation.uncertainty.uncertainty_estimate`, (10) in
``softtripod.control.kernels.compensating_law``; this class owns their records and steps them.
"""

from __future__ import annotations

import numpy as np

from ..errors import NonFiniteError, NotResetError, ParameterError, ParameterTypeError, ShapeError
from ..estimation.uncertainty import uncertainty_estimate
from ..model.checks import require_nominal_model
from . import kernels as K
from ._common import (_F64, LimitedController, check_differentiator, check_xi,
                      homogeneous_records, mat33, replay_arrays, vec3)
from .gains import _per_axis, check_gains

__all__ = ["CompensatingController"]


class CompensatingController(LimitedController):
    """The uncertainty-compensating controller (10) with the estimator (9).

    Parameters
    ----------
    model : NominalModel
        Nominal matrices A_v (1/s), A_p (1/s^2), B (mm/(s^2 rad)).
    differentiator : object
        Order >= 2 differentiator (``reset(y0, t0)``, ``step(y, t)`` -> rows P, P', P'' in mm,
        mm/s, mm/s^2), e.g. from :func:`softtripod.estimation.build_differentiator`. A
        homogeneous-family one (high-gain, HOMD, Levant) is stepped by the same compiled kernel
        as the law; any other is stepped from Python.
    Kp : float or array_like, shape (3,)
        Diagonal position gain, 1/s^2 (see :func:`~softtripod.control.gains.gains_from_settling`).
    Kd : float or array_like, shape (3,)
        Diagonal velocity gain, 1/s.
    compensate : bool
        Subtract d_hat in (10) (True, the proposed controller) or not (False, Fig. 9's comparison).
    literal_eq9 : bool
        Use the paper's printed (9) without B u (NOTES.md erratum 8). For demonstrations only;
        it has no effect when ``compensate`` is False (d_hat is then logged in corrected form).
    input_aware : bool
        Feed the differentiator y - q instead of y, where q'' = B u_applied is integrated
        exactly (q, q' = 0 at reset), and add (q, q', q'') back to its estimates. The input's
        share of P'' is then known, not differentiated: the P'' jumps that a held command
        causes no longer break the differentiator's bound, and xi3 no longer lags B u, so the
        loop needs no d_hat filter. Not in the paper (docs/control.md); default True. False is
        the paper's form, which needs ``d_filter_s`` > 0 with a real differentiator.
    d_filter_s : float or array_like (3,)
        Time constant tau_d (s) of a first-order low-pass on d_hat before (10); 0 = none. With
        the paper's form (``input_aware=False``) and a real (lagging) differentiator the loop
        P'' -> xi3 -> u is an integrator with one-sample gain 1 and diverges unless tau_d is
        about 3 times the differentiator's lag or more (docs/control.md); the price is a
        tracking error of about tau_d |d'| / Kp.
    u_min, u_max : float or array_like (3,), optional
        Command range, rad (None: unlimited).
    rate_max : float or array_like (3,), optional
        Largest command rate, rad/s (None: unlimited).

    Notes
    -----
    The command is not rounded to whole servo degrees (NOTES.md item 9): the servo model or driver
    rounds. Gains are checked at :meth:`reset` with :func:`~softtripod.control.gains.check_gains`.
    """

    _owner = "CompensatingController"
    _diagnostics = {"P_hat": ("estimates", 0), "P_dot_hat": ("estimates", 1),
                    "P_ddot_hat": ("estimates", 2), "d_hat": ("d_hat", None),
                    "d_hat_filtered": ("d_hat_filtered", None), "u_raw": ("u_raw", None),
                    "e": ("e", None), "e_dot": ("e_dot", None)}

    def __init__(self, model, differentiator, Kp, Kd, compensate: bool = True,
                 literal_eq9: bool = False, d_filter_s=0.0, input_aware: bool = True,
                 u_min=None, u_max=None, rate_max=None):
        self.model = model
        self.differentiator = differentiator
        self.Kp = Kp
        self.Kd = Kd
        self.d_filter_s = d_filter_s
        self.input_aware = input_aware
        self.compensate = compensate
        self.literal_eq9 = literal_eq9
        self.u_min = u_min
        self.u_max = u_max
        self.rate_max = rate_max

    def _parameters(self) -> np.ndarray:
        owner = self._owner
        model = require_nominal_model(self.model, owner)
        for name in ("compensate", "literal_eq9", "input_aware"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterTypeError(f"The '{name}' parameter of {owner} must be a bool; "
                                         f"got {getattr(self, name)!r}")
        kp = _per_axis(self.Kp, "Kp", owner)
        kd = _per_axis(self.Kd, "Kd", owner)
        check_gains(kp, kd)
        check_differentiator(self.differentiator, 2, owner)
        tau = _per_axis(self.d_filter_s, "d_filter_s", owner)
        if np.any(tau < 0):
            raise ParameterError(f"The 'd_filter_s' parameter of {owner} must be >= 0; "
                                 f"got {tau.tolist()}")
        mode = (K.MODE_NO_COMPENSATION if not self.compensate else
                K.MODE_LITERAL if self.literal_eq9 else K.MODE_CORRECTED)
        return K.new_parameters(K.COMPENSATING_PARAMETERS, model, self._limits(), Kp=kp, Kd=kd,
                                tau_d=tau, mode=mode, input_aware=self.input_aware)

    def reset(self, y0, t0: float = 0.0, u0=None) -> None:
        """Validate, restart the differentiator at ``y0`` (mm) and ``t0`` (s); ``u0`` (rad) applied now."""
        prm = self._parameters()
        y0, u0, t0 = self._start(y0, t0, u0)
        state = K.new_state(K.COMPENSATING_STATE, t0, u0)
        state["estimates"][0, 0] = y0
        # At rest under u0 (P' = P'' = 0), (9) gives d = -A_p y0 - B u0 - d0: the filter starts there.
        rest = np.zeros((3, 3))
        rest[0] = y0
        model = self.model
        uncertainty_estimate(rest, u0, model.A_p, model.A_v, model.B, True,
                             state["d_hat_filtered"][0])
        state["d_hat_filtered"][0] -= model.d0
        self.differentiator.reset(y0, t0)
        self._homogeneous = homogeneous_records(self.differentiator) is not None
        self._y_free = np.zeros(3)
        self._bind(prm, state)

    def _differentiator_records(self):
        return homogeneous_records(self.differentiator)

    def has_kernel(self) -> bool:
        """Whether :meth:`kernel` gives records: True with a homogeneous-family differentiator."""
        from ..estimation.homogeneous import HomogeneousDifferentiator
        return isinstance(self.differentiator, HomogeneousDifferentiator)

    def step(self, y, t: float, ref, u_applied) -> np.ndarray:
        """One update of (9)-(10): ``y`` mm at ``t`` s, ``ref`` rows P_r, P_r', P_r'' (mm, mm/s,
        mm/s^2), ``u_applied`` rad -> command u, rad (3,)."""
        # The checks of _common are inlined here: this is the 5-us hot path.
        state = self._state
        if state is None or not t - self._time[0] > 0.0:
            self._dt(t)  # raises the right error
        t = float(t)
        owner = self._owner
        if not (type(y) is np.ndarray and y.shape == (3,) and y.dtype is _F64):
            y = vec3(y, "y", owner)
        if not (type(ref) is np.ndarray and ref.shape == (3, 3) and ref.dtype is _F64):
            ref = mat33(ref, "ref", owner)
        ua = u_applied
        if not (type(ua) is np.ndarray and ua.shape == (3,) and ua.dtype is _F64):
            ua = vec3(ua, "u_applied", owner)
        if self._homogeneous:
            dprm, dst = self.differentiator.kernel()
            status = K.compensating_step(self._prm, state, dprm, dst, y, t, ref, ua)
        else:
            status = K.compensating_input(self._prm, state, y, ref, ua, t, self._y_free)
            if status:
                self._check(status, t)  # nothing consumed yet
            xi = check_xi(self.differentiator.step(self._y_free, t), 3, owner)
            status = K.compensating_update(self._prm, state, xi, ua, ref, t)
        if status:
            self._check(status, t)
        return self._u.copy()

    def replay(self, Y, t, refs, U) -> np.ndarray:
        """Commands for a recorded sequence, open loop (after :meth:`reset`); equal to stepping.

        Uses the differentiator's vectorised ``run(Y, t)`` when it has one and a compiled loop for
        (9)-(10). Bad input (shapes, NaN, times) is rejected before anything changes; if the
        command overflows, the controller's state is unchanged but the differentiator has run.

        Parameters
        ----------
        Y : array_like, shape (N, 3)
            Measured P, mm.
        t : array_like, shape (N,)
            Capture times, s, increasing and after the last time seen.
        refs : array_like, shape (N, 3, 3)
            Reference rows P_r, P_r', P_r'' (mm, mm/s, mm/s^2).
        U : array_like, shape (N, 3)
            Angles applied at each capture time, rad.

        Returns
        -------
        ndarray, shape (N, 3)
            The commands, rad.
        """
        run = getattr(self.differentiator, "run", None)
        if run is None:
            return super().replay(Y, t, refs, U)
        if self._state is None:
            raise NotResetError(f"{self._owner}.replay() called before reset()")
        owner = self._owner
        Y, t, refs, U = replay_arrays(Y, t, refs, U, owner)
        n = Y.shape[0]
        if n == 0:
            return np.zeros((0, 3))
        t_prev = self.time
        if not (t[0] > t_prev and np.all(np.diff(t) > 0)):
            raise ParameterError(f"The 't' parameter of {owner}.replay must increase from the "
                                 f"last time {t_prev!r}")
        for name, arr in (("Y", Y), ("refs", refs), ("U", U)):
            if not np.all(np.isfinite(arr)):
                raise NonFiniteError(f"The '{name}' parameter of {owner}.replay must be finite")
        if self.input_aware:  # q depends on U and t only, so it is known before the law runs
            offs = np.empty((n, 3, 3))
            K.input_responses(self._state["q"][0].copy(), U, t, t_prev,
                              np.ascontiguousarray(self.model.B), offs)
            xis = run(Y - offs[:, 0], t)
        else:
            xis = run(Y, t)
        xis = np.ascontiguousarray(xis, dtype=float)
        if xis.shape[:1] != (n,) or xis.shape[1] < 3 or xis.shape[2] != 3:
            raise ShapeError(f"The differentiator of {owner} must return shape (N, order + 1, 3) "
                             f"from run(); got {xis.shape}")
        out = np.empty((n, 3))
        state = self._state.copy()
        index, status = K.compensating_replay(self._prm, state, xis, refs, U, t, out)
        if index >= 0:  # only a non-finite command can fail here (inputs were checked)
            self._check(status, float(t[index]))
        self._bind(self._prm, state)
        return out

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Last step's P_hat (mm), P_dot_hat (mm/s), P_ddot_hat (mm/s^2), d_hat and
        d_hat_filtered (mm/s^2), u_raw (rad, before limits), e (mm) and e_dot (mm/s)."""
        return super().diagnostics()
