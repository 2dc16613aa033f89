"""The nominal model (2) plus a configurable uncertainty d, integrated by fixed-step RK4.

State x = (P, P') in mm and mm/s. Between two calls of :meth:`NominalPlant.step` the arm angle
moves linearly from the previous to the new value (the :class:`~softtripod.simulation.plant.Plant`
convention) and the step is cut into equal RK4 sub-steps no longer than ``internal_dt``.

Perturbations (:mod:`softtripod.simulation.disturbances`) act through an effective mass m_eff of
the top point (default 0.02 kg, about the part of the kit's 0.032 kg silicone and top piece that
moves with P in the first mode). A leg deforms roughly linearly from the arm tip (position 0,
held by the servo) to the top (position 1), so a point at fraction s moves s times as far as P:
by virtual work a force F there acts on P as s F, and a mass m there adds s^2 m of inertia and
s m g of weight. With every term of the nominal model read as a force per m_eff::

    P'' = [m_eff a_model(P, P', u, t) + sum_push s F(t) + sum_mass s m g] / (m_eff + sum_mass s^2 m)

with a_model the right-hand side of :class:`~softtripod.simulation.uncertainty.UncertaintyConfig`
and g = (0, -9810, 0) mm/s^2; forces in mN (kg mm/s^2).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from .._validation import as_array, as_vector, check_positive
from ..errors import NotResetError, ParameterTypeError, SimulationDiverged
from ..model.frame import GRAVITY_MM_S2, MOTOR_AZIMUTHS_RAD
from ..model.nominal import NominalModel
from .disturbances import AddedMass, Push
from .mocap import DEFAULT_MARKER_OFFSETS_MM
from .plant import Plant
from .uncertainty import UncertaintyConfig

__all__ = ["NominalPlant", "synthetic_model", "DEFAULT_EFFECTIVE_MASS_KG"]

#: Effective mass of the top point used to turn forces into accelerations, kg.
DEFAULT_EFFECTIVE_MASS_KG = 0.02

# Layout of the scalar/vector bundle ``vec`` of the kernel.
_V_REST, _V_OFFSET, _V_SINE = slice(0, 3), slice(3, 6), slice(6, 9)
_V_K3, _V_OFFSET_T0, _V_SINE_W, _V_MEFF = 9, 10, 11, 12
_N_VEC = 13


def synthetic_model(natural_frequency_hz: float = 3.0, damping_ratio: float = 0.3,
                    lift_mm_per_rad: float = 5.0, radial_mm_per_rad: float = 8.0) -> NominalModel:
    """A plausible tripod-like nominal model: decoupled damped oscillator, geometric static gain.

    A_p = -w^2 I, A_v = -2 zeta w I and B = w^2 G in model (2), where column i of the static gain
    G (mm/rad) is (-radial cos phi_i, +lift, -radial sin phi_i). Angles follow
    :mod:`softtripod.model.angles` (u from the kit's rest pose, SOFA's sign): a positive angle of
    arm i turns its tip up, lifts the end of leg i, raises P by ``lift_mm_per_rad`` and pushes it
    away from motor i by ``radial_mm_per_rad`` (a tripod whose foot i rises leans away from it:
    arm 1 up moves P towards -x). It stands for the kit's fast, stable dynamics (the paper's
    identified model is slow and open-loop unstable, NOTES.md item 6).

    The model is linear about u = 0, the kit's rest pose (statically P - P_rest = -A_p^-1 B u =
    G u), which lies inside the servos' range (-30.14 to +84.28 deg,
    :class:`~softtripod.simulation.servo.ServoConfig`): scenarios start at rest, with more room
    upwards than downwards.

    Parameters
    ----------
    natural_frequency_hz : float
        Natural frequency, Hz (> 0).
    damping_ratio : float
        zeta (> 0).
    lift_mm_per_rad : float
        Upward static gain of each servo, mm/rad (> 0): P's height rises by this much per rad.
    radial_mm_per_rad : float
        Horizontal static gain of each servo, away from its motor, mm/rad (> 0).

    Returns
    -------
    NominalModel
        Named ``"synthetic"``.
    """
    owner = "synthetic_model"
    w = 2 * math.pi * check_positive(natural_frequency_hz, "natural_frequency_hz", owner)
    zeta = check_positive(damping_ratio, "damping_ratio", owner)
    lift = check_positive(lift_mm_per_rad, "lift_mm_per_rad", owner)
    radial = check_positive(radial_mm_per_rad, "radial_mm_per_rad", owner)
    phi = np.asarray(MOTOR_AZIMUTHS_RAD)
    G = np.vstack([-radial * np.cos(phi), np.full(3, lift), -radial * np.sin(phi)])
    return NominalModel(A_v=-2 * zeta * w * np.eye(3), A_p=-w ** 2 * np.eye(3), B=w ** 2 * G,
                        name="synthetic")


@numba.njit(cache=True)
def _perturbation_force(t, pushes, masses, force):
    """Forces of the active pushes and masses on P (mN) into ``force``; returns the added inertia (kg)."""
    force[0] = force[1] = force[2] = 0.0
    extra = 0.0
    for k in range(pushes.shape[0]):
        t0, t1, ramp, s = pushes[k, 0], pushes[k, 1], pushes[k, 2], pushes[k, 3]
        if t < t0 or t >= t1:
            continue
        scale = 1.0
        if ramp > 0.0:
            scale = min(1.0, (t - t0) / ramp, (t1 - t) / ramp)
        for i in range(3):
            force[i] += s * scale * pushes[k, 4 + i]
    for k in range(masses.shape[0]):
        if t >= masses[k, 0]:
            s, m = masses[k, 1], masses[k, 2]
            extra += s * s * m
            for i in range(3):
                force[i] += s * m * masses[k, 3 + i]
    return extra


@numba.njit(cache=True, inline="always")
def _rhs(t, x, u_start, u_end, frac, mats, vec, out):
    """x' = (P', P'') into ``out`` (6,) with u = u_start + frac (u_end - u_start), before the
    perturbations (forces per m_eff); no allocation, no call (so that it compiles tight)."""
    k3 = vec[_V_K3]
    offset_on = 1.0 if t >= vec[_V_OFFSET_T0] else 0.0
    sine = math.sin(vec[_V_SINE_W] * t) if vec[_V_SINE_W] != 0.0 else 0.0
    for i in range(3):
        a = 0.0
        for j in range(3):
            a += (mats[0, i, j] * x[3 + j] + mats[1, i, j] * (x[j] - vec[j])
                  + mats[2, i, j] * (u_start[j] + frac * (u_end[j] - u_start[j])))
        dp = x[i] - vec[i]
        out[i] = x[3 + i]
        out[3 + i] = a - k3 * dp * dp * dp + offset_on * vec[3 + i] + sine * vec[6 + i]


@numba.njit(cache=True)
def _apply_perturbations(t, pushes, masses, m_eff, out):
    """Turn out[3:6] (forces per m_eff) into P'' with the pushes and masses active at t."""
    fx = fy = fz = 0.0
    extra = 0.0
    for k in range(pushes.shape[0]):
        t0, t1, ramp, s = pushes[k, 0], pushes[k, 1], pushes[k, 2], pushes[k, 3]
        if t < t0 or t >= t1:
            continue
        scale = 1.0
        if ramp > 0.0:
            scale = min(1.0, (t - t0) / ramp, (t1 - t) / ramp)
        fx += s * scale * pushes[k, 4]
        fy += s * scale * pushes[k, 5]
        fz += s * scale * pushes[k, 6]
    for k in range(masses.shape[0]):
        if t >= masses[k, 0]:
            s, m = masses[k, 1], masses[k, 2]
            extra += s * s * m
            fx += s * m * masses[k, 3]
            fy += s * m * masses[k, 4]
            fz += s * m * masses[k, 5]
    inertia = m_eff + extra
    out[3] = (m_eff * out[3] + fx) / inertia
    out[4] = (m_eff * out[4] + fy) / inertia
    out[5] = (m_eff * out[5] + fz) / inertia


@numba.njit(cache=True)
def _rhs_full(t, x, u_start, u_end, frac, mats, vec, pushes, masses, out):
    """:func:`_rhs` followed by the perturbations active at t."""
    _rhs(t, x, u_start, u_end, frac, mats, vec, out)
    _apply_perturbations(t, pushes, masses, vec[_V_MEFF], out)


@numba.njit(cache=True)
def _acceleration(t, x, u, mats, vec, pushes, masses, out):
    """P'' (mm/s^2) into ``out`` (3,) from state x = (P, P') and arm angles u."""
    full = np.empty(6)
    _rhs_full(t, x, u, u, 0.0, mats, vec, pushes, masses, full)
    for i in range(3):
        out[i] = full[3 + i]


@numba.njit(cache=True, inline="always")
def _rhs_at(t, x, u0, u1, u2, mats, vec, out):
    """:func:`_rhs` with the arm angles already interpolated (the same operations, in the same
    order, with the state and the angles held in locals)."""
    k3 = vec[_V_K3]
    offset_on = 1.0 if t >= vec[_V_OFFSET_T0] else 0.0
    sine = math.sin(vec[_V_SINE_W] * t) if vec[_V_SINE_W] != 0.0 else 0.0
    p0, p1, p2 = x[0] - vec[0], x[1] - vec[1], x[2] - vec[2]
    v0, v1, v2 = x[3], x[4], x[5]
    for i in range(3):
        a = 0.0
        a += mats[0, i, 0] * v0 + mats[1, i, 0] * p0 + mats[2, i, 0] * u0
        a += mats[0, i, 1] * v1 + mats[1, i, 1] * p1 + mats[2, i, 1] * u1
        a += mats[0, i, 2] * v2 + mats[1, i, 2] * p2 + mats[2, i, 2] * u2
        dp = p0 if i == 0 else (p1 if i == 1 else p2)
        out[3 + i] = a - k3 * dp * dp * dp + offset_on * vec[3 + i] + sine * vec[6 + i]
    out[0], out[1], out[2] = v0, v1, v2


@numba.njit(cache=True)
def _rk4_plain(x, t, u_start, u_end, dt, n_sub, mats, vec, ws):
    """RK4 without perturbations (kept free of calls: about 4x faster than with them); the
    angles of each stage are interpolated once, not once per row of the right-hand side."""
    h = dt / n_sub
    k1, k2, k3, k4, xs = ws[0], ws[1], ws[2], ws[3], ws[4]
    d0, d1, d2 = u_end[0] - u_start[0], u_end[1] - u_start[1], u_end[2] - u_start[2]
    for n in range(n_sub):
        ts = t + n * h
        f0, fm, f1 = n / n_sub, (n + 0.5) / n_sub, (n + 1.0) / n_sub
        _rhs_at(ts, x, u_start[0] + f0 * d0, u_start[1] + f0 * d1, u_start[2] + f0 * d2,
                mats, vec, k1)
        for i in range(6):
            xs[i] = x[i] + 0.5 * h * k1[i]
        um0, um1, um2 = u_start[0] + fm * d0, u_start[1] + fm * d1, u_start[2] + fm * d2
        _rhs_at(ts + 0.5 * h, xs, um0, um1, um2, mats, vec, k2)
        for i in range(6):
            xs[i] = x[i] + 0.5 * h * k2[i]
        _rhs_at(ts + 0.5 * h, xs, um0, um1, um2, mats, vec, k3)
        for i in range(6):
            xs[i] = x[i] + h * k3[i]
        _rhs_at(ts + h, xs, u_start[0] + f1 * d0, u_start[1] + f1 * d1, u_start[2] + f1 * d2,
                mats, vec, k4)
        for i in range(6):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@numba.njit(cache=True)
def _rk4_perturbed(x, t, u_start, u_end, dt, n_sub, mats, vec, pushes, masses, ws):
    """RK4 with the pushes and added masses."""
    h = dt / n_sub
    k1, k2, k3, k4, xs = ws[0], ws[1], ws[2], ws[3], ws[4]
    for n in range(n_sub):
        ts = t + n * h
        f0, fm, f1 = n / n_sub, (n + 0.5) / n_sub, (n + 1.0) / n_sub
        _rhs_full(ts, x, u_start, u_end, f0, mats, vec, pushes, masses, k1)
        for i in range(6):
            xs[i] = x[i] + 0.5 * h * k1[i]
        _rhs_full(ts + 0.5 * h, xs, u_start, u_end, fm, mats, vec, pushes, masses, k2)
        for i in range(6):
            xs[i] = x[i] + 0.5 * h * k2[i]
        _rhs_full(ts + 0.5 * h, xs, u_start, u_end, fm, mats, vec, pushes, masses, k3)
        for i in range(6):
            xs[i] = x[i] + h * k3[i]
        _rhs_full(ts + h, xs, u_start, u_end, f1, mats, vec, pushes, masses, k4)
        for i in range(6):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@numba.njit(cache=True)
def _advance_ws(x, t, u_start, u_end, dt, n_sub, mats, vec, pushes, masses, ws):
    """Classical RK4 over [t, t + dt] in ``n_sub`` equal sub-steps, u linear in time; x in place.

    ``ws`` is a (5, 6) workspace (rows k1, k2, k3, k4, stage state).
    """
    if pushes.shape[0] + masses.shape[0] > 0:
        _rk4_perturbed(x, t, u_start, u_end, dt, n_sub, mats, vec, pushes, masses, ws)
    else:
        _rk4_plain(x, t, u_start, u_end, dt, n_sub, mats, vec, ws)


#: State record of the nominal plant: x = (P mm, P' mm/s), the arm angles u (rad) reached at
#: the end of the last step, and the plant's clock t (s), which switches the perturbations.
STATE = np.dtype([("x", np.float64, 6), ("u", np.float64, 3), ("t", np.float64)], align=True)


class PlantKernel(NamedTuple):
    """What a compiled loop steps with :func:`plant_step` and reads with :func:`plant_markers`:
    the plant's own records (stepping them is stepping the plant)."""

    mats: np.ndarray
    vec: np.ndarray
    pushes: np.ndarray
    masses: np.ndarray
    state: np.ndarray
    marker_offsets: np.ndarray
    internal_dt: float


@numba.njit(cache=True)
def plant_step(mats, vec, pushes, masses, st, u_end, dt, n_sub, ws, xu):
    """Advance the state record ``st`` by ``dt`` s, the arm angles going linearly from st.u to
    ``u_end`` (rad), in ``n_sub`` RK4 sub-steps. ``ws`` is a (5, 6) workspace of the stages,
    ``xu`` a (3, 6) one for the state and the angles. Returns False (state unchanged) when the
    new state is not finite."""
    s = st[0]
    # the integrator works on plain arrays apart from its stages: on the record's fields, or on
    # rows of the stages' array (which it cannot prove distinct), it ran up to 3 times slower
    x, u_from, u_to = xu[0], xu[1], xu[2]
    state_x, state_u = s.x, s.u
    for i in range(6):
        x[i] = state_x[i]
    for i in range(3):
        u_from[i] = state_u[i]
        u_to[i] = u_end[i]
    if pushes.shape[0] + masses.shape[0] > 0:
        _rk4_perturbed(x, s.t, u_from, u_to, dt, n_sub, mats, vec, pushes, masses, ws)
    else:   # the call-free integrator: about 4x faster
        _rk4_plain(x, s.t, u_from, u_to, dt, n_sub, mats, vec, ws)
    for i in range(6):
        if not math.isfinite(x[i]):
            return False
    for i in range(6):
        state_x[i] = x[i]
    for i in range(3):
        state_u[i] = u_to[i]
    s.t += dt
    return True


@numba.njit(cache=True)
def plant_markers(st, offsets, out):
    """True marker positions (mm, (3, 3)): P plus the fixed offsets (the top piece translates)."""
    s = st[0]
    for j in range(3):
        for i in range(3):
            out[j, i] = s.x[i] + offsets[j, i]


_NEWTON_CONVERGED, _NEWTON_SINGULAR, _NEWTON_FAILED = 0, 1, 2


@numba.njit(cache=True)
def _solve3(J, b, out):
    """out = J^-1 b for a 3 x 3 J, by Gaussian elimination with partial pivoting; False when a
    pivot is exactly zero (J singular). J and b are overwritten."""
    for k in range(3):
        p = k
        for i in range(k + 1, 3):
            if abs(J[i, k]) > abs(J[p, k]):
                p = i
        if J[p, k] == 0.0:
            return False
        if p != k:
            for j in range(3):
                J[k, j], J[p, j] = J[p, j], J[k, j]
            b[k], b[p] = b[p], b[k]
        for i in range(k + 1, 3):
            f = J[i, k] / J[k, k]
            for j in range(k, 3):
                J[i, j] -= f * J[k, j]
            b[i] -= f * b[k]
    for i in range(2, -1, -1):
        acc = b[i]
        for j in range(i + 1, 3):
            acc -= J[i, j] * out[j]
        out[i] = acc / J[i, i]
    return True


@numba.njit(cache=True)
def _newton_equilibrium(u0, mats, vec, pushes, masses, inertia_ratio, P):
    """Static equilibrium P (mm) under arm angles u0 (rad) at t = 0 into ``P``, by Newton's
    method from the rest position; returns a _NEWTON_* status.

    The Jacobian of P'' in P is (A_p - 3 k3 diag((P - rest)^2)) scaled by the inertia ratio
    m_eff / (m_eff + added inertia) of the masses present at t = 0.
    """
    x = np.zeros(6)
    acc = np.empty(3)
    J = np.empty((3, 3))
    rhs = np.empty(3)
    delta = np.empty(3)
    k3 = vec[_V_K3]
    for i in range(3):
        P[i] = vec[i]
    for _ in range(60):
        for i in range(3):
            x[i] = P[i]
        _acceleration(0.0, x, u0, mats, vec, pushes, masses, acc)
        for i in range(3):
            dp = P[i] - vec[i]
            for j in range(3):
                J[i, j] = mats[1, i, j] * inertia_ratio
            J[i, i] = (mats[1, i, i] - 3.0 * k3 * dp * dp) * inertia_ratio
            rhs[i] = -acc[i]
        if not _solve3(J, rhs, delta):
            return _NEWTON_SINGULAR
        step = 0.0
        size = 0.0
        for i in range(3):
            P[i] += delta[i]
            step += delta[i] * delta[i]
            size += P[i] * P[i]
        if not (math.isfinite(step) and math.isfinite(size)):
            return _NEWTON_FAILED
        if math.sqrt(step) <= 1e-10 * (1.0 + math.sqrt(size)):
            return _NEWTON_CONVERGED
    return _NEWTON_FAILED


def substeps(dt: float, internal_dt: float) -> int:
    """RK4 sub-steps of at most ``internal_dt`` s in a step of ``dt`` s."""
    return max(1, math.ceil(dt / internal_dt - 1e-9))


def diverged(t: float) -> SimulationDiverged:
    """The error of a non-finite plant state at ``t`` (s)."""
    return SimulationDiverged(f"NominalPlant: non-finite state at t = {t:.6g} s")


class NominalPlant(Plant):
    """The nominal model with uncertainty d and perturbations, as a :class:`Plant`.

    Parameters
    ----------
    model : NominalModel
        The nominal matrices A_v, A_p, B that the true plant departs from.
    uncertainty : UncertaintyConfig, optional
        Parameter mismatch, cubic stiffness, rest position and external accelerations
        (default: none, the plant is exactly the nominal model).
    disturbances : sequence of Push or AddedMass
        Perturbations switched by the plant's clock (Section VI).
    internal_dt : float
        Longest RK4 sub-step, s (> 0); default 0.5 ms.
    effective_mass_kg : float
        m_eff, kg (> 0), to turn forces of the perturbations into accelerations.
    marker_offsets_mm : array_like, shape (3, 3)
        Marker positions relative to P (the top piece translates with P), mm.
    """

    def __init__(self, model: NominalModel, uncertainty: UncertaintyConfig | None = None,
                 disturbances=(), internal_dt: float = 5e-4,
                 effective_mass_kg: float = DEFAULT_EFFECTIVE_MASS_KG,
                 marker_offsets_mm=DEFAULT_MARKER_OFFSETS_MM):
        super().__init__()
        self.model = model
        self.uncertainty = uncertainty
        self.disturbances = tuple(disturbances)
        self.internal_dt = internal_dt
        self.effective_mass_kg = effective_mass_kg
        self.marker_offsets_mm = marker_offsets_mm

    def _finalise(self) -> None:
        owner = "NominalPlant"
        if not isinstance(self.model, NominalModel):
            raise ParameterTypeError(f"The 'model' parameter of {owner} must be a NominalModel; "
                            f"got {type(self.model).__name__}")
        unc = UncertaintyConfig() if self.uncertainty is None else self.uncertainty
        if not isinstance(unc, UncertaintyConfig):
            raise ParameterTypeError(f"The 'uncertainty' parameter of {owner} must be an UncertaintyConfig; "
                            f"got {type(unc).__name__}")
        self._dt_max = check_positive(self.internal_dt, "internal_dt", owner)
        m_eff = check_positive(self.effective_mass_kg, "effective_mass_kg", owner)
        self._offsets = as_array(self.marker_offsets_mm, "marker_offsets_mm", owner, (3, 3))
        A_v, A_p, B = unc.true_matrices(self.model)
        self._mats = np.ascontiguousarray(np.stack([A_v, A_p, B]))
        vec = np.zeros(_N_VEC)
        vec[_V_REST] = unc.rest_position_mm
        vec[_V_OFFSET] = unc.offset_acceleration_mm_s2
        vec[_V_SINE] = unc.sine_acceleration_mm_s2
        vec[_V_K3] = unc.cubic_stiffness_per_s2_mm2
        vec[_V_OFFSET_T0] = unc.offset_start_s
        vec[_V_SINE_W] = 2 * math.pi * unc.sine_frequency_hz
        vec[_V_MEFF] = m_eff
        self._vec = vec
        pushes, masses = [], []
        for i, dist in enumerate(self.disturbances):
            if isinstance(dist, Push):
                pushes.append([dist.start_s, dist.end_s, dist.ramp_s, dist.position, *dist.force_mN])
            elif isinstance(dist, AddedMass):
                masses.append([dist.start_s, dist.position, dist.mass_kg, *GRAVITY_MM_S2])
            else:
                raise ParameterTypeError(f"The 'disturbances' parameter of {owner} must hold Push or AddedMass; "
                                f"item {i} is {type(dist).__name__}")
        self._pushes = np.array(pushes, float).reshape(-1, 7)
        self._masses = np.array(masses, float).reshape(-1, 6)
        self._unc = unc

    def kernel(self) -> PlantKernel:
        """The records of :func:`plant_step` (after :meth:`reset`), owned by this plant."""
        self._require_reset()
        return PlantKernel(self._mats, self._vec, self._pushes, self._masses, self._state,
                           self._offsets, self._dt_max)

    def _require_reset(self) -> None:
        if getattr(self, "_state", None) is None:
            raise NotResetError(f"{type(self).__name__}.step() called before reset()")

    @property
    def time(self) -> float:
        """Plant time, s (0 after :meth:`reset`)."""
        self._require_reset()
        return float(self._state[0]["t"])

    def equilibrium(self, u0=None) -> np.ndarray:
        """Static equilibrium P (mm) under arm angles ``u0`` (rad) at t = 0, by Newton's method.

        Raises ``SimulationDiverged`` when Newton does not converge (e.g. A_p singular).
        """
        self._finalise()
        u0 = np.zeros(3) if u0 is None else as_vector(u0, "u0", "NominalPlant.equilibrium", 3)
        P = np.empty(3)
        status = _newton_equilibrium(u0, self._mats, self._vec, self._pushes, self._masses,
                                     self._inertia_ratio(0.0), P)
        if status == _NEWTON_SINGULAR:
            raise SimulationDiverged("NominalPlant: no static equilibrium (singular stiffness)")
        if status != _NEWTON_CONVERGED:
            raise SimulationDiverged("NominalPlant: Newton's method found no static equilibrium")
        return P

    def _inertia_ratio(self, t: float) -> float:
        m_eff = self._vec[_V_MEFF]
        extra = sum(s * s * m for t0, s, m, *_ in self._masses if t >= t0)
        return m_eff / (m_eff + extra)

    def reset(self, u0=None) -> np.ndarray:
        """Start at rest at the static equilibrium under ``u0`` (rad, default zeros); t = 0. Returns P (mm)."""
        P = self.equilibrium(u0)
        state = np.zeros(1, STATE)
        state["x"][0, :3] = P
        state["u"] = np.zeros(3) if u0 is None else as_vector(u0, "u0", "NominalPlant.reset", 3)
        self._state = state
        self._x = state["x"][0]
        self._ws = np.empty((5, 6))
        self._xu = np.empty((3, 6))
        return P.copy()

    def step(self, u, dt: float) -> np.ndarray:
        """Advance by ``dt`` s (> 0) with arm angles reaching ``u`` (rad, (3,)); return true P (mm).

        Raises ``SimulationDiverged`` if the state becomes non-finite (nothing is lost: the state
        before the step is kept).
        """
        self._require_reset()
        u = np.ascontiguousarray(as_vector(u, "u", "NominalPlant.step", 3))
        dt = check_positive(dt, "dt", "NominalPlant.step")
        if not plant_step(self._mats, self._vec, self._pushes, self._masses, self._state, u, dt,
                          substeps(dt, self._dt_max), self._ws, self._xu):
            raise diverged(self.time + dt)
        return self._x[:3].copy()

    @property
    def position(self) -> np.ndarray:
        """True P now, mm, (3,)."""
        self._require_reset()
        return self._x[:3].copy()

    @property
    def velocity(self) -> np.ndarray:
        """True P' now, mm/s, (3,)."""
        self._require_reset()
        return self._x[3:].copy()

    def markers(self) -> np.ndarray:
        """True marker positions, mm, (3, 3): P plus the fixed offsets (the top piece translates).

        Their centroid is P when the offsets have zero mean (the default triangle).
        """
        self._require_reset()
        out = np.empty((3, 3))
        plant_markers(self._state, self._offsets, out)
        return out

    def acceleration(self, t: float, P, P_dot, u) -> np.ndarray:
        """True P'' (mm/s^2) at time t (s) for P (mm), P' (mm/s) and u (rad): the plant's right-hand side."""
        self._finalise()
        x = np.concatenate([as_vector(P, "P", "NominalPlant.acceleration", 3),
                            as_vector(P_dot, "P_dot", "NominalPlant.acceleration", 3)])
        out = np.empty(3)
        _acceleration(float(t), x, as_vector(u, "u", "NominalPlant.acceleration", 3),
                      self._mats, self._vec, self._pushes, self._masses, out)
        return out
