"""Compiled step kernels of the controllers, one per controller, on its named records.

Each controller owns two records (numpy structured arrays of one element, read by numba through
their field names): its parameters (the nominal matrices, the gains and the command limits) and
its state (the last command, the signals of :meth:`diagnostics`, the time of the last update).
(``work`` is the kernels' scratch, meaningless between steps.)
One kernel per controller advances its state by one measurement; the class's ``step()``, its
``replay()`` and the compiled closed loop (:mod:`softtripod.simulation.compiled_loop`, through
:func:`controller_step`) all call that kernel.

Kernels return a status: :data:`OK`, :data:`NONFINITE_INPUT`, :data:`NONFINITE_COMMAND` or
:data:`DIFFERENTIATOR_DIVERGED`; on a status other than OK the command and the time are unchanged.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba.core import types
from numba.extending import overload
from numba.np.numpy_support import from_dtype

from ..errors import ParameterTypeError
from ..estimation import kernels as D
from ..estimation.eso import eso_update
from ..estimation.uncertainty import uncertainty_estimate

__all__ = ["controller_step", "compensating_step", "compensating_law", "smc_step", "pid_step",
           "adrc_step", "COMPENSATING_PARAMETERS", "COMPENSATING_STATE", "PID_PARAMETERS",
           "PID_STATE", "SMC_PARAMETERS", "SMC_STATE", "ADRC_PARAMETERS", "ADRC_STATE"]

OK, NONFINITE_INPUT, NONFINITE_COMMAND, DIFFERENTIATOR_DIVERGED = 0, 1, 2, 3

# Modes of the compensating law.
MODE_CORRECTED, MODE_NO_COMPENSATION, MODE_LITERAL = 0, 1, 2

_V3 = (np.float64, 3)
_M33 = (np.float64, (3, 3))
# The nominal model and the command limits, first in every parameter record.
# d0 (mm/s^2) is the affine model's constant term (NominalModel.d0): zero for a linear model.
_MODEL_AND_LIMITS = [("A_p", *_M33), ("A_v", *_M33), ("B", *_M33), ("B_inv", *_M33),
                     ("d0", *_V3), ("u_min", *_V3), ("u_max", *_V3), ("rate_max", *_V3)]

#: Parameters of :class:`~softtripod.control.compensating.CompensatingController`.
COMPENSATING_PARAMETERS = np.dtype(_MODEL_AND_LIMITS + [
    ("Kp", *_V3), ("Kd", *_V3), ("tau_d", *_V3), ("mode", np.int64), ("input_aware", np.bool_)],
    align=True)
#: Its state: command, the diagnostics, the known input response q (rows q, q', q''), time.
COMPENSATING_STATE = np.dtype([
    ("u", *_V3), ("estimates", *_M33), ("d_hat", *_V3), ("d_hat_filtered", *_V3),
    ("u_raw", *_V3), ("e", *_V3), ("e_dot", *_V3), ("q", *_M33), ("q_next", *_M33),
    ("work", *_M33), ("t", np.float64)], align=True)

#: Parameters of :class:`~softtripod.control.pid.PIDController`.
PID_PARAMETERS = np.dtype(_MODEL_AND_LIMITS + [
    ("Kp", *_V3), ("Ki", *_V3), ("Kd", *_V3), ("tau_f", *_V3), ("inv_tracking_time", *_V3)],
    align=True)
#: Its state: command, error, integrator (mm/s^2), last measurement, filtered P' (mm/s).
PID_STATE = np.dtype([
    ("u", *_V3), ("e", *_V3), ("integral", *_V3), ("P_hat", *_V3), ("P_dot_hat", *_V3),
    ("u_raw", *_V3), ("work", *_M33), ("t", np.float64)], align=True)

#: Parameters of :class:`~softtripod.control.smc.SlidingModeController`.
SMC_PARAMETERS = np.dtype(_MODEL_AND_LIMITS + [("lam", *_V3), ("K", *_V3), ("phi", *_V3)],
                          align=True)
#: Its state: command, estimates, surface s (mm/s), errors.
SMC_STATE = np.dtype([
    ("u", *_V3), ("P_hat", *_V3), ("P_dot_hat", *_V3), ("s", *_V3), ("e", *_V3),
    ("e_dot", *_V3), ("u_raw", *_V3), ("work", *_M33), ("t", np.float64)], align=True)

#: Parameters of :class:`~softtripod.control.adrc.ADRCController`.
ADRC_PARAMETERS = np.dtype(_MODEL_AND_LIMITS + [("Kp", *_V3), ("Kd", *_V3),
                                                ("omega_o", np.float64)], align=True)
#: Its state: command, the ESO state z (rows P_hat, P_dot_hat, f_hat), d_hat, error.
ADRC_STATE = np.dtype([
    ("u", *_V3), ("z", *_M33), ("d_hat", *_V3), ("e", *_V3), ("u_raw", *_V3),
    ("work", *_M33), ("t", np.float64)], align=True)


def new_parameters(dtype: np.dtype, model, lim: np.ndarray, **gains) -> np.ndarray:
    """A parameter record of ``dtype`` with the model's matrices, the limits ``lim`` (rows
    u_min, u_max, rate_max) and the named gains."""
    prm = np.zeros(1, dtype)
    prm["A_p"], prm["A_v"], prm["B"], prm["B_inv"] = model.A_p, model.A_v, model.B, model.B_inv
    prm["d0"] = model.d0
    prm["u_min"], prm["u_max"], prm["rate_max"] = lim
    for name, value in gains.items():
        prm[name] = value
    return prm


def new_state(dtype: np.dtype, t0: float, u0) -> np.ndarray:
    """A state record of ``dtype`` at time ``t0`` (s) holding the command ``u0`` (rad)."""
    state = np.zeros(1, dtype)
    state["t"] = t0
    state["u"] = u0
    return state


@numba.njit(cache=True, inline="always")
def _finite(a):
    # a.flat walks any layout in place; ravel() copied the non-contiguous slices (~150 ns a call)
    for v in a.flat:
        if not math.isfinite(v):
            return False
    return True


@numba.njit(cache=True, inline="always")
def inputs_finite(y, ref, ua):
    """True when the measurement, the reference and the applied angles are all finite."""
    return _finite(y) and _finite(ref) and _finite(ua)


@numba.njit(cache=True, inline="always")
def _mat_vec(M, v, out):
    for i in range(3):
        out[i] = M[i, 0] * v[0] + M[i, 1] * v[1] + M[i, 2] * v[2]


@numba.njit(cache=True, inline="always")
def _command(p, s, v, dt):
    """u_raw = B^-1 v, then the rate limit about the previous command and the range limit (range
    wins if they conflict) into s.u. False (s.u unchanged) when u_raw is not finite."""
    # fields bound once: numba rebuilds a field's array view at every access
    raw, u_now, rate, lo, hi = s.u_raw, s.u, p.rate_max, p.u_min, p.u_max
    _mat_vec(p.B_inv, v, raw)
    if not _finite(raw):
        return False
    for i in range(3):
        step = rate[i] * dt
        u = raw[i]
        if u > u_now[i] + step:
            u = u_now[i] + step
        elif u < u_now[i] - step:
            u = u_now[i] - step
        if u > hi[i]:
            u = hi[i]
        elif u < lo[i]:
            u = lo[i]
        u_now[i] = u
    return True


@numba.njit(cache=True, inline="always")
def advance_input_response(q, ua, B, dt, q_next):
    """q'' = B u integrated exactly over dt with u = ua held: q_next rows q, q', q'' (mm, mm/s,
    mm/s^2) from q. The one implementation of the input-aware mode's q."""
    for i in range(3):
        a = B[i, 0] * ua[0] + B[i, 1] * ua[1] + B[i, 2] * ua[2]
        q_next[0, i] = q[0, i] + dt * q[1, i] + 0.5 * dt * dt * a
        q_next[1, i] = q[1, i] + dt * a
        q_next[2, i] = a


@numba.njit(cache=True)
def input_responses(q, U, t, t_prev, B, out):
    """:func:`advance_input_response` over a record: out[k] = q after sample k."""
    for k in range(U.shape[0]):
        advance_input_response(q, U[k], B, t[k] - t_prev, out[k])
        q = out[k]
        t_prev = t[k]


@numba.njit(cache=True, inline="always")
def compensating_law(p, s, ref, dt):
    """The law (10) on the estimates P_hat, P_dot_hat (s.estimates) and s.d_hat of (9):

    u = B^-1 [-d_f - A_p P_hat - A_v P_dot_hat - d0 + P_r'' + Kp e + Kd e_dot]

    with d0 the affine model's constant term, d_f = s.d_hat through a backward-Euler low-pass of time constant tau_d (exact
    pass-through when tau_d = 0), dropped in the no-compensation mode; then the limits.
    The one implementation of (10). Returns False when the command is not finite.
    """
    comp = 0.0 if p.mode == MODE_NO_COMPENSATION else 1.0
    x, v, d_hat, d_f, err, err_dot = s.estimates, s.work[1], s.d_hat, s.d_hat_filtered, s.e, s.e_dot
    A_p, A_v, Kp, Kd, tau, d0 = p.A_p, p.A_v, p.Kp, p.Kd, p.tau_d, p.d0
    for i in range(3):
        c = dt / (tau[i] + dt)
        d_f[i] += c * (d_hat[i] - d_f[i])
        e = ref[0, i] - x[0, i]
        ed = ref[1, i] - x[1, i]
        err[i] = e
        err_dot[i] = ed
        model = d0[i]
        for j in range(3):
            model += A_p[i, j] * x[0, j] + A_v[i, j] * x[1, j]
        v[i] = -comp * d_f[i] - model + ref[2, i] + Kp[i] * e + Kd[i] * ed
    return _command(p, s, v, dt)


@numba.njit(cache=True, inline="always")
def _compensating_update(p, s, xi, ua, ref, t):
    """(9) and (10) from the differentiator's estimates ``xi`` (rows P, P', P''; of y - q in the
    input-aware mode, whose s.q_next is then added back) at time ``t`` (s)."""
    if not (_finite(xi[:3]) and _finite(ref) and _finite(ua)):
        return NONFINITE_INPUT
    dt = t - s.t
    x, q, q_next = s.estimates, s.q, s.q_next
    aware = p.input_aware
    for r in range(3):
        for i in range(3):
            x[r, i] = xi[r, i] + (q_next[r, i] if aware else 0.0)
    uncertainty_estimate(x, ua, p.A_p, p.A_v, p.B, p.mode != MODE_LITERAL, s.d_hat)
    for i in range(3):  # the uncertainty beyond the affine model's constant term
        s.d_hat[i] -= p.d0[i]
    if not compensating_law(p, s, ref, dt):
        return NONFINITE_COMMAND
    if aware:  # commit q only once the step has succeeded
        for r in range(3):
            for i in range(3):
                q[r, i] = q_next[r, i]
    s.t = t
    return OK


@numba.njit(cache=True, inline="always")
def _compensating_input(p, s, y, ua, t, y_free):
    """What the differentiator is fed at ``t``: y, or y - q in the input-aware mode (s.q_next set)."""
    if p.input_aware:
        q_next = s.q_next
        advance_input_response(s.q, ua, p.B, t - s.t, q_next)
        for i in range(3):
            y_free[i] = y[i] - q_next[0, i]
    else:
        for i in range(3):
            y_free[i] = y[i]


@numba.njit(cache=True)
def compensating_step(prm, st, dprm, dst, y, t, ref, ua):
    """One update of the compensating controller with its homogeneous differentiator (records
    ``dprm``, ``dst``): measurement ``y`` (mm) at ``t`` (s), ``ref`` rows (mm, mm/s, mm/s^2),
    applied angles ``ua`` (rad)."""
    p = prm[0]
    s = st[0]
    if not inputs_finite(y, ref, ua):  # before the differentiator consumes y
        return NONFINITE_INPUT
    y_free = s.work[0]
    _compensating_input(p, s, y, ua, t, y_free)
    status = D.advance(dprm, dst, y_free, t)
    if status == D.STATUS_NONFINITE_INPUT:
        return NONFINITE_INPUT
    if status != D.STATUS_OK:
        return DIFFERENTIATOR_DIVERGED
    return _compensating_update(p, s, dst[0].w, ua, ref, t)


@numba.njit(cache=True)
def compensating_input(prm, st, y, ref, ua, t, y_free):
    """For a differentiator stepped from Python: checks the inputs (a status) and writes what the
    differentiator is to be fed into ``y_free``."""
    if not inputs_finite(y, ref, ua):
        return NONFINITE_INPUT
    _compensating_input(prm[0], st[0], y, ua, t, y_free)
    return OK


@numba.njit(cache=True)
def compensating_update(prm, st, xi, ua, ref, t):
    """For a differentiator stepped from Python: (9) and (10) from its estimates ``xi``."""
    return _compensating_update(prm[0], st[0], xi, ua, ref, t)


@numba.njit(cache=True)
def compensating_replay(prm, st, xis, refs, U, t, out):
    """compensating_update over a record (the differentiator already run on y - q, its q
    recomputed here); returns (index, status) of the first failure or (-1, 0)."""
    p = prm[0]
    s = st[0]
    for k in range(xis.shape[0]):
        if p.input_aware:
            advance_input_response(s.q, U[k], p.B, t[k] - s.t, s.q_next)
        status = _compensating_update(p, s, xis[k], U[k], refs[k], t[k])
        if status:
            return k, status
        out[k] = s.u
    return -1, 0


@numba.njit(cache=True, inline="always")
def _smc_update(p, s, xi, ua, ref, t):
    """Sliding mode with a boundary layer on the estimates ``xi`` (rows P, P')."""
    if not (_finite(xi[:2]) and _finite(ref) and _finite(ua)):
        return NONFINITE_INPUT
    v = s.work[0]
    for i in range(3):
        s.P_hat[i] = xi[0, i]
        s.P_dot_hat[i] = xi[1, i]
        e = ref[0, i] - xi[0, i]
        ed = ref[1, i] - xi[1, i]
        sv = ed + p.lam[i] * e
        s.s[i] = sv
        s.e[i] = e
        s.e_dot[i] = ed
        if p.phi[i] > 0.0:
            sat = sv / p.phi[i]
            sat = 1.0 if sat > 1.0 else (-1.0 if sat < -1.0 else sat)
        else:
            sat = 1.0 if sv > 0.0 else (-1.0 if sv < 0.0 else 0.0)
        model = p.d0[i]
        for j in range(3):
            model += p.A_p[i, j] * xi[0, j] + p.A_v[i, j] * xi[1, j]
        v[i] = ref[2, i] + p.lam[i] * ed - model + p.K[i] * sat
    if not _command(p, s, v, t - s.t):
        return NONFINITE_COMMAND
    s.t = t
    return OK


@numba.njit(cache=True)
def smc_step(prm, st, dprm, dst, y, t, ref, ua):
    """One update of the sliding-mode controller with its homogeneous differentiator."""
    if not inputs_finite(y, ref, ua):
        return NONFINITE_INPUT
    status = D.advance(dprm, dst, y, t)
    if status == D.STATUS_NONFINITE_INPUT:
        return NONFINITE_INPUT
    if status != D.STATUS_OK:
        return DIFFERENTIATOR_DIVERGED
    return _smc_update(prm[0], st[0], dst[0].w, ua, ref, t)


@numba.njit(cache=True)
def smc_update(prm, st, xi, ua, ref, t):
    """For a differentiator stepped from Python: the law from its estimates ``xi``."""
    return _smc_update(prm[0], st[0], xi, ua, ref, t)


@numba.njit(cache=True)
def pid_step(prm, st, y, t, ref, ua):
    """Per-axis PID on the statically decoupled plant, u = B^-1 (Kp e + I + Kd (P_r' - y_f')).

    Derivative on the measurement (no set-point kick) through a first-order filter (backward
    Euler, stable for any dt); back-calculation anti-windup with tracking time T_t.
    ``ua`` is checked (as by every controller) but not used.
    """
    p = prm[0]
    s = st[0]
    if not inputs_finite(y, ref, ua):
        return NONFINITE_INPUT
    dt = t - s.t
    v = s.work[0]
    for i in range(3):
        tau = p.tau_f[i]
        s.P_dot_hat[i] = (tau * s.P_dot_hat[i] + (y[i] - s.P_hat[i])) / (tau + dt)
        s.P_hat[i] = y[i]
        e = ref[0, i] - y[i]
        s.e[i] = e
        v[i] = p.Kp[i] * e + s.integral[i] + p.Kd[i] * (ref[1, i] - s.P_dot_hat[i])
    if not _command(p, s, v, dt):
        return NONFINITE_COMMAND
    # Back-calculation: the integrator follows what the servos can really do.
    du = s.work[1]
    for i in range(3):
        du[i] = s.u[i] - s.u_raw[i]
    _mat_vec(p.B, du, v)
    for i in range(3):
        s.integral[i] += dt * (p.Ki[i] * s.e[i] + p.inv_tracking_time[i] * v[i])
    s.t = t
    return OK


@numba.njit(cache=True)
def adrc_step(prm, st, y, t, ref, ua):
    """ESO update, then u = B^-1 (P_r'' + Kp (P_r - z1) + Kd (P_r' - z2) - z3).

    d_hat = z3 - A_p z1 - A_v z2 is logged for comparison with (9).
    """
    p = prm[0]
    s = st[0]
    if not inputs_finite(y, ref, ua):
        return NONFINITE_INPUT
    dt = t - s.t
    eso_update(s.z, y, ua, p.B, p.omega_o, dt)
    z = s.z
    if not _finite(z):
        return NONFINITE_COMMAND
    v = s.work[0]
    for i in range(3):
        e = ref[0, i] - z[0, i]
        s.e[i] = e
        v[i] = ref[2, i] + p.Kp[i] * e + p.Kd[i] * (ref[1, i] - z[1, i]) - z[2, i]
    # z3 is the estimate of P'' - B u: (9) without the input term gives d_hat
    uncertainty_estimate(z, ua, p.A_p, p.A_v, p.B, False, s.d_hat)
    for i in range(3):
        s.d_hat[i] -= p.d0[i]
    if not _command(p, s, v, dt):
        return NONFINITE_COMMAND
    s.t = t
    return OK


#: Placeholder differentiator records for the controllers that have none (PID, ADRC).
NO_DIFFERENTIATOR = (D.pack_parameters(np.array([1.0]), 1.0, np.array([-1.0 + 0j]), "euler"),
                     D.new_state(1, 1))


def controller_step(cprm, cst, dprm, dst, y, t, ref, ua):
    """One update of any controller from its records (compiled only: see the overload).

    Parameters
    ----------
    cprm, cst : ndarray (1,) records
        The controller's parameters and state (``Controller.kernel()``).
    dprm, dst : ndarray (1,) records
        Its differentiator's parameters and state (:data:`NO_DIFFERENTIATOR` for PID and ADRC).
    y : ndarray (3,)
        Measured P, mm.
    t : float
        Capture time of ``y``, s.
    ref : ndarray (3, 3)
        Reference rows P_r, P_r', P_r'' (mm, mm/s, mm/s^2).
    ua : ndarray (3,)
        Angles applied at the capture, rad.

    Returns
    -------
    int
        :data:`OK` or the failure status (the command and time then unchanged).
    """
    raise ParameterTypeError("controller_step is compiled only: call it from a numba function, "
                             "or step the controller with its step()")


@overload(controller_step, jit_options={"cache": True})
def _controller_step(cprm, cst, dprm, dst, y, t, ref, ua):
    # resolved when a compiled loop is specialised for a controller's parameter record
    record = cprm.dtype if isinstance(cprm, types.Array) else None
    if record == from_dtype(COMPENSATING_PARAMETERS):
        return lambda cprm, cst, dprm, dst, y, t, ref, ua: compensating_step(
            cprm, cst, dprm, dst, y, t, ref, ua)
    if record == from_dtype(SMC_PARAMETERS):
        return lambda cprm, cst, dprm, dst, y, t, ref, ua: smc_step(
            cprm, cst, dprm, dst, y, t, ref, ua)
    if record == from_dtype(PID_PARAMETERS):
        return lambda cprm, cst, dprm, dst, y, t, ref, ua: pid_step(cprm, cst, y, t, ref, ua)
    if record == from_dtype(ADRC_PARAMETERS):
        return lambda cprm, cst, dprm, dst, y, t, ref, ua: adrc_step(cprm, cst, y, t, ref, ua)
    return None
