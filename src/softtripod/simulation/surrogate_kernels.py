"""Compiled kernels of the element-free tripod (:mod:`softtripod.simulation.surrogate_plant`).

The static map P_s(u) is a tensor-product cubic B-spline (the knots and coefficients of
:class:`~softtripod.fem.workspace.StaticMap`'s interpolant, evaluated here by the Cox-de Boor
recursion: 4 basis functions per arm, 64 coefficients per component); the dynamics are the
exact first-order-hold discretisation of P'' = K (s - P) - D P' with s = P_s(u) + the static
displacement of the perturbations, x = (P, P') advanced as x+ = Phi x + G0 s0 + G1 (s1 - s0).

Units: mm, s, rad; forces mN.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

__all__ = []

#: State of the element-free plant: x = (P mm, P' mm/s), the arm angles u (rad) reached at the
#: end of the last step, s (mm) the quasi-static target then, ps (mm) P_s(u) then, dr (mm) the
#: perturbations' static displacement then and d (mm) its lagged value, and the clock t (s).
STATE = np.dtype([("x", np.float64, 6), ("u", np.float64, 3), ("s", np.float64, 3),
                  ("ps", np.float64, 3), ("d", np.float64, 3), ("dr", np.float64, 3),
                  ("t", np.float64)], align=True)


class SurrogateKernel(NamedTuple):
    """The records :func:`surrogate_step` reads (the discretisation is that of one step ``dt``)."""

    knots: np.ndarray       # (n + 4,) B-spline knots, rad (the same for the three arms)
    coef: np.ndarray        # (n, n, n, 3) B-spline coefficients, mm
    phi: np.ndarray         # (6, 6)
    g0: np.ndarray          # (6, 3)
    g1: np.ndarray          # (6, 3)
    lead: np.ndarray        # (3,) s: the target leads P_s(u) by lead * dP_s/dt
    force_lag: np.ndarray   # (3,): a, b0, b1 of the perturbations' first-order lag over one step
    compliance: np.ndarray  # (a, a, a, m, 3, 3) mm/mN of leg 1 over the poses' grid
    compliance_angles: np.ndarray  # (a,) rad, the grid of each arm
    correction: np.ndarray  # (3 legs, m, 3, 3) mm/mN: each leg's own mesh at rest
    rotations: np.ndarray   # (3, 3, 3): leg 1's frame to leg k's (about y)
    positions: np.ndarray   # (m,) fractions along a leg (increasing, > 0)
    pushes: np.ndarray      # (k, 7) start, end, ramp, position, force (mN); leg in column 7
    push_legs: np.ndarray   # (k,) int64 0..2
    masses: np.ndarray      # (l, 6) start, position, mass, g (mm/s^2)
    mass_legs: np.ndarray   # (l,) int64 0..2
    work: np.ndarray        # (6, 6) scratch
    basis: np.ndarray       # (5, 4) scratch of the B-spline evaluation


@numba.njit(cache=True)
def _span(knots, n_coef, x):
    """Index i of the knot span [t_i, t_i+1) holding x, clamped to the spline's 3..n_coef - 1."""
    lo, hi = 3, n_coef - 1
    if x >= knots[hi]:
        return hi
    if x <= knots[lo]:
        return lo
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if knots[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


@numba.njit(cache=True)
def _basis(knots, i, x, out, left, right):
    """The four cubic B-splines non-zero on span i at x into ``out`` (B_{i-3} .. B_i);
    ``left`` and ``right`` (4,) are scratch."""
    out[0] = 1.0
    for j in range(1, 4):
        left[j] = x - knots[i + 1 - j]
        right[j] = knots[i + j] - x
        saved = 0.0
        for r in range(j):
            temp = out[r] / (right[r + 1] + left[j - r])
            out[r] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        out[j] = saved


@numba.njit(cache=True)
def static_point(knots, coef, u, out):
    """P_s(u) (mm) into ``out`` (3,): the tensor cubic B-spline at arm angles u (rad)."""
    _static_point(knots, coef, u, out, np.empty((5, 4)))


@numba.njit(cache=True)
def _static_point(knots, coef, u, out, scratch):
    """:func:`static_point` with a (5, 4) scratch array."""
    n = coef.shape[0]
    b0, b1, b2, left, right = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4]
    i0 = _span(knots, n, u[0])
    i1 = _span(knots, n, u[1])
    i2 = _span(knots, n, u[2])
    _basis(knots, i0, u[0], b0, left, right)
    _basis(knots, i1, u[1], b1, left, right)
    _basis(knots, i2, u[2], b2, left, right)
    out[0] = out[1] = out[2] = 0.0
    for a in range(4):
        for b in range(4):
            wab = b0[a] * b1[b]
            for c in range(4):
                w = wab * b2[c]
                row = coef[i0 - 3 + a, i1 - 3 + b, i2 - 3 + c]
                out[0] += w * row[0]
                out[1] += w * row[1]
                out[2] += w * row[2]


@numba.njit(cache=True)
def _position_weights(positions, s):
    """(k, w): the compliance at fraction s is (1 - w) C[k] + w C[k + 1]; k = -1 means w C[0]
    (from 0 at the clamped arm tip, s = 0, to the first trained fraction)."""
    m = positions.shape[0]
    if s <= positions[0]:
        return -1, s / positions[0]
    k = 0
    while k < m - 2 and s > positions[k + 1]:
        k += 1
    w = (s - positions[k]) / (positions[k + 1] - positions[k])
    return k, min(w, 1.0)


@numba.njit(cache=True)
def _grid_weights(grid, x):
    """(i, w): x lies between grid[i] and grid[i + 1] at fraction w (clamped to the grid)."""
    n = grid.shape[0]
    if x <= grid[0]:
        return 0, 0.0
    if x >= grid[n - 1]:
        return n - 2, 1.0
    i = 0
    while x > grid[i + 1]:
        i += 1
    return i, (x - grid[i]) / (grid[i + 1] - grid[i])


@numba.njit(cache=True)
def _leg_compliance(model, leg, s, u, out):
    """Compliance (mm/mN, (3, 3)) of P to a force at fraction s of leg ``leg`` (0-2) at arm
    angles u (rad): leg 1's table at the permuted pose (the tripod's three-fold symmetry,
    u'_j = u_(j + leg) mod 3), trilinear in the angles and linear in s, turned into leg's frame,
    plus the leg's own correction at rest (its mesh is not exactly leg 1's)."""
    C, grid, corr = model.compliance, model.compliance_angles, model.correction
    k, ws = _position_weights(model.positions, s)
    i0, w0 = _grid_weights(grid, u[leg % 3])
    i1, w1 = _grid_weights(grid, u[(1 + leg) % 3])
    i2, w2 = _grid_weights(grid, u[(2 + leg) % 3])
    local = model.work[3:6, 0:3]
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for c0 in range(2):
                f0 = w0 if c0 else 1.0 - w0
                for c1 in range(2):
                    f1 = w1 if c1 else 1.0 - w1
                    for c2 in range(2):
                        f = f0 * f1 * (w2 if c2 else 1.0 - w2)
                        cell = C[i0 + c0, i1 + c1, i2 + c2]
                        if k < 0:
                            acc += f * ws * cell[0, a, b]
                        else:
                            acc += f * ((1.0 - ws) * cell[k, a, b] + ws * cell[k + 1, a, b])
            local[a, b] = acc
    R = model.rotations[leg]
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for p in range(3):
                for q in range(3):
                    acc += R[a, p] * local[p, q] * R[b, q]
            if k < 0:
                acc += ws * corr[leg, 0, a, b]
            else:
                acc += (1.0 - ws) * corr[leg, k, a, b] + ws * corr[leg, k + 1, a, b]
            out[a, b] = acc


@numba.njit(cache=True)
def target(model, u, t, out):
    """s (mm, (3,)) without its lead: P_s(u) plus the static displacement of the pushes and
    masses active at t."""
    _static_point(model.knots, model.coef, u, out, model.basis)
    _perturbations(model, u, t, out)


@numba.njit(cache=True)
def _perturbations(model, u, t, out):
    """Add the static displacement (mm) of the pushes and masses active at t, with the arms at
    u (rad), to ``out``."""
    pushes, masses = model.pushes, model.masses
    if pushes.shape[0] + masses.shape[0] == 0:
        return
    C = model.work[3:6, 3:6]
    for k in range(pushes.shape[0]):
        t0, t1, ramp = pushes[k, 0], pushes[k, 1], pushes[k, 2]
        if t < t0 or t >= t1:
            continue
        scale = 1.0
        if ramp > 0.0:
            scale = min(1.0, (t - t0) / ramp, (t1 - t) / ramp)
        _leg_compliance(model, model.push_legs[k], pushes[k, 3], u, C)
        for i in range(3):
            for j in range(3):
                out[i] += scale * C[i, j] * pushes[k, 4 + j]
    for k in range(masses.shape[0]):
        if t < masses[k, 0]:
            continue
        _leg_compliance(model, model.mass_legs[k], masses[k, 1], u, C)
        m = masses[k, 2]
        for i in range(3):
            for j in range(3):
                out[i] += C[i, j] * m * masses[k, 3 + j]


@numba.njit(cache=True)
def surrogate_step(model, st, u_end, dt):
    """Advance the state record ``st`` by one step (of the ``dt`` s the kernel's Phi, G0, G1 were
    made for) to arm angles ``u_end`` (rad). Returns False (state unchanged) if not finite."""
    s = st[0]
    w = model.work
    s1, ps1, new, r1, d1 = w[0, :3], w[1, :3], w[2], w[0, 3:6], w[1, 3:6]
    _static_point(model.knots, model.coef, u_end, ps1, model.basis)
    r1[0] = r1[1] = r1[2] = 0.0
    _perturbations(model, u_end, s.t + dt, r1)
    lead, lag = model.lead, model.force_lag
    d, r0 = s.d, s.dr
    for i in range(3):
        d1[i] = lag[0] * d[i] + lag[1] * r0[i] + lag[2] * (r1[i] - r0[i])
        s1[i] = ps1[i] + lead[i] * (ps1[i] - s.ps[i]) / dt + d1[i]
    x, s0 = s.x, s.s
    phi, g0, g1 = model.phi, model.g0, model.g1
    for i in range(6):
        acc = 0.0
        for j in range(6):
            acc += phi[i, j] * x[j]
        for j in range(3):
            acc += g0[i, j] * s0[j] + g1[i, j] * (s1[j] - s0[j])
        new[i] = acc
    for i in range(6):
        if not math.isfinite(new[i]):
            return False
    for i in range(6):
        x[i] = new[i]
    for i in range(3):
        s.u[i] = u_end[i]
        s0[i] = s1[i]
        s.ps[i] = ps1[i]
        d[i] = d1[i]
        r0[i] = r1[i]
    s.t += dt
    return True


@numba.njit(cache=True)
def surrogate_markers(st, offsets, out):
    """True marker positions (mm, (3, 3)): P plus the fixed offsets."""
    x = st[0].x
    for j in range(3):
        for i in range(3):
            out[j, i] = x[i] + offsets[j, i]


@numba.njit(cache=True)
def simulate(model, st, U, dt, out):
    """Open-loop run: step to each row of ``U`` ((n, 3) rad) in turn (steps of ``dt`` s, the
    kernel's), P after each into ``out`` ((n, 3) mm). Returns the number of steps done (< n if
    the state stopped being finite)."""
    x = st[0].x
    for k in range(U.shape[0]):
        if not surrogate_step(model, st, U[k], dt):
            return k
        for i in range(3):
            out[k, i] = x[i]
    return U.shape[0]


@numba.njit(cache=True)
def static_points(knots, coef, U, out):
    """P_s at each row of ``U`` ((n, 3) rad) into ``out`` ((n, 3) mm)."""
    scratch = np.empty((5, 4))
    for k in range(U.shape[0]):
        _static_point(knots, coef, U[k], out[k], scratch)
