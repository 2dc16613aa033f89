"""Compiled kernels of the reduced-order tripod (private): sampled elements projected on a basis.

The reduced model (:mod:`softtripod.fem.reduction`) keeps the clamp nodes exactly where the servos
put them and writes the free nodes as x_f = xbar_f + V q (V: POD basis, orthonormal columns; q:
reduced coordinates, mm). Online, only the nodes of the sampled elements (and the top piece's,
for the output) are reconstructed ("local nodes"), and only the sampled elements are evaluated:

.. math:: \\tilde f(q, u, \\dot q) = \\sum_{e \\in S} w_e V_e^T f_e(x_e(q, u), v_e),

with f_e the element's internal force plus its Rayleigh stiffness damping beta K_w v, V_e the basis
rows of the element's free nodes (the clamp nodes' rows are zero) and w_e >= 0 the ECSW weights.
Its tangent is the same weighted sum of V_e^T K_e V_e, K_e the element tangent of the law. Both
are the full mesh's element loops (:func:`softtripod.fem.kernels.assemble_forces` and
:func:`~softtripod.fem.kernels.assemble_tangents`) run on the sampled elements with their
weights and the projected target: the element maths exist once.

Local node kinds: -1 free (position xbar + V q), 0..2 clamp of that arm (position
o_k + R(rest + u_k) d, R = I + sin K_k + (1 - cos) K_k^2 about the arm's servo axis).

Units: mm, kg, s; forces mN.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import kernels

__all__: list[str] = []


@njit(cache=True)
def local_positions(q, u, count, kind, base, V, offset, origin, K, K2, rest, out):
    """Positions of the first ``count`` local nodes for reduced coordinates q and servo angles u.

    The element nodes come first (``ReducedTripodModel.n_element_nodes`` of them; what a
    residual needs), then the top piece's other nodes (needed only for the output).
    """
    r = q.size
    sines = np.empty(3)
    cosines = np.empty(3)
    for k in range(3):
        sines[k] = np.sin(rest + u[k])
        cosines[k] = 1.0 - np.cos(rest + u[k])
    for n in range(count):
        k = kind[n]
        if k < 0:
            for a in range(3):
                s = base[n, a]
                for j in range(r):
                    s += V[n, a, j] * q[j]
                out[n, a] = s
        else:
            s_, c_ = sines[k], cosines[k]
            for a in range(3):
                s = origin[k, a]
                for b in range(3):
                    rab = (1.0 if a == b else 0.0) + s_ * K[k, a, b] + c_ * K2[k, a, b]
                    s += rab * offset[n, b]
                out[n, a] = s


@njit(cache=True)
def local_velocities(h, x_new, x_old, count, out):
    """Velocities (x_new - x_old) / h of the first ``count`` local nodes (V dq / h on free ones)."""
    inv = 1.0 / h
    for n in range(count):
        for a in range(3):
            out[n, a] = (x_new[n, a] - x_old[n, a]) * inv


@njit(cache=True)
def reduced_forces(law, x, v, beta, rot, tets, grads, vol, mu, lam, weights, kind, V, out,
                   rot_out):
    """out (r,) += sum_e w_e V_e^T (f_int,e(x) + beta K_w,e v); returns (weighted energy, inverted).

    ``rot`` (n_s, 3, 3) are the element rotations for the damping (those at the start of the
    step); ``rot_out`` (n_s, 3, 3) receives the polar rotation of every sampled element at x
    (when it has n_s rows). ``tets`` index the local nodes. The element loop is the full mesh's
    (:func:`softtripod.fem.kernels.assemble_forces`).
    """
    return kernels.assemble_forces(law, x, v, beta, rot, tets, grads, vol, mu, lam, weights, kind,
                                   V, False, out.reshape((1, out.size)), rot_out)


@njit(cache=True)
def reduced_tangent(law, x, rot, tets, grads, vol, mu, lam, weights, kind, V, coef_k, coef_w,
                    out):
    """out (r, r) += sum_e w_e V_e^T (coef_k K_e(x) + coef_w K_w,e) V_e; returns the inverted count.

    K_e is the element tangent of the law at x, K_w,e = R K0 R^T the warped stiffness with the
    rotations ``rot`` (used only when coef_w != 0); the element loop is the full mesh's
    (:func:`softtripod.fem.kernels.assemble_tangents`).
    """
    return kernels.assemble_tangents(law, x, rot, tets, grads, vol, mu, lam, weights, 1.0, kind, V,
                                     coef_k, coef_w, np.empty((0, 12, 12), dtype=np.int64),
                                     np.empty(0), out)


@njit(cache=True)
def element_projected_forces(law, x, tets, grads, vol, mu, lam, kind, V, out):
    """out[e] = V_e^T f_int,e(x) for every element of a full mesh (ECSW training), (M, r).

    ``kind[node]`` is -1 for a free node, >= 0 for a clamp node; ``V`` (N, 3, r) holds every
    node's basis rows (zero for clamps). Returns the inverted count (those rows stay zero).
    """
    out[:, :] = 0.0
    _, inverted = kernels.assemble_forces(law, x, x, 0.0, np.empty((1, 3, 3)), tets, grads, vol,
                                          mu, lam, np.empty(0), kind, V, True, out,
                                          np.empty((1, 3, 3)))
    return inverted


@njit(cache=True)
def _matvec(A, x, out):
    n = A.shape[0]
    m = A.shape[1]
    for i in range(n):
        s = 0.0
        for j in range(m):
            s += A[i, j] * x[j]
        out[i] = s


@njit(cache=True)
def _residual(law, q, dq, qd, u_new, h, count, kind, base, V, offset, origin, K, K2, rest, tets,
              grads, vol, mu, lam, weights, Mr, load, alpha, beta, rot, no_rot, x_old, x_new,
              v_loc, work, fr, res):
    """res = M_r ((1 + h alpha) dq - h qd) + h^2 (f~(q + dq) - load); returns the inverted count."""
    r = q.size
    for j in range(r):
        work[j] = q[j] + dq[j]
    local_positions(work, u_new, count, kind, base, V, offset, origin, K, K2, rest, x_new)
    local_velocities(h, x_new, x_old, count, v_loc)
    for j in range(r):
        fr[j] = 0.0
    _, inverted = reduced_forces(law, x_new, v_loc, beta, rot, tets, grads, vol, mu, lam, weights,
                                 kind, V, fr, no_rot)
    for j in range(r):
        work[j] = (1.0 + h * alpha) * dq[j] - h * qd[j]
    _matvec(Mr, work, res)
    for j in range(r):
        res[j] += h * h * (fr[j] - load[j])
    return inverted


@njit(cache=True)
def _bfgs_inverse_update(H, s, y, Hy):
    """H <- (I - rho s y^T) H (I - rho y s^T) + rho s s^T, rho = 1 / y^T s (skipped if y^T s <= 0)."""
    r = s.size
    ys = 0.0
    for j in range(r):
        ys += y[j] * s[j]
    if not ys > 0.0:
        return
    _matvec(H, y, Hy)
    yHy = 0.0
    for j in range(r):
        yHy += y[j] * Hy[j]
    rho = 1.0 / ys
    c = rho * rho * yHy + rho
    for i in range(r):
        for j in range(r):
            H[i, j] += c * s[i] * s[j] - rho * (Hy[i] * s[j] + s[i] * Hy[j])


@njit(cache=True)
def implicit_euler_step(law, q, qd, qdd, u_old, u_new, h, count, kind, base, V, offset, origin, K,
                        K2, rest, tets, grads, vol, mu, lam, weights, Mr, load, alpha, beta, rot,
                        rot_out, jinv, jinfo, tol, max_iterations, refactor_cost, x_old, x_new,
                        v_loc):
    """One implicit Euler step of the reduced model; q, qd, qdd, jinv, jinfo, x_old updated.

    Solves the Galerkin projection of the FEM integrator's scaled residual,

        r(dq) = M_r (dq - h qd) + h^2 (f~(q + dq, u_new, dq / h) + alpha M_r dq / h - load) = 0,

    by quasi-Newton: ``jinv`` approximates the inverse of
    J = (1 + h alpha) M_r + h^2 K~(q) + h beta K~_w; it is built from the hyper-reduced tangent,
    then corrected after every iteration by the BFGS update of the inverse (O(r^2), symmetric),
    so that it follows the change of the tangent with the configuration (the rotating legs and
    top piece) across steps; it is rebuilt at the current iterate when the step changes, when an
    increment is not smaller than the previous one, or when the iterations left at the observed
    rate would cost more than ``refactor_cost`` force evaluations. ``jinfo`` = [h, theta]. Stop
    test on |delta|_2 (a bound of the largest nodal increment, V orthonormal) with Hairer and
    Wanner's estimate theta / (1 - theta) |delta| <= tol, as the FEM integrator.
    ``x_old`` must hold the local positions at the start of the step (q, u_old); on success it
    holds those at the end (all local nodes, the top piece's included, for the output) and
    ``rot_out`` the sampled elements' rotations there (the damping of the next step); on failure
    q, qd, qdd and ``x_old`` may be left part-way. ``count``: the element nodes (the first local
    nodes), all a residual needs.

    Returns (status, iterations, rebuilds): status 0 converged, 1 inverted element, 2 no
    convergence in ``max_iterations``.
    """
    r = q.size
    dq = np.empty(r)
    res = np.empty(r)
    res_new = np.empty(r)
    delta = np.empty(r)
    fr = np.empty(r)
    work = np.empty(r)
    y = np.empty(r)
    Hy = np.empty(r)
    no_rot = np.empty((1, 3, 3))
    rebuilds = 0
    if jinfo[0] != h:
        rebuilds += 1
        if _rebuild_jacobian(law, q, u_old, h, count, kind, base, V, offset, origin, K, K2, rest,
                             tets, grads, vol, mu, lam, weights, Mr, alpha, beta, rot, jinv,
                             x_new) != 0:
            return 1, 0, rebuilds
        jinfo[0] = h
    # The FEM integrator's predictor: dq = h qd + h^2 qdd.
    for j in range(r):
        dq[j] = h * qd[j] + h * h * qdd[j]
    if _residual(law, q, dq, qd, u_new, h, count, kind, base, V, offset, origin, K, K2, rest,
                 tets, grads, vol, mu, lam, weights, Mr, load, alpha, beta, rot, no_rot, x_old,
                 x_new, v_loc, work, fr, res):
        return 1, 0, rebuilds
    _matvec(jinv, res, delta)
    norm = 0.0
    for j in range(r):
        delta[j] = -delta[j]
        norm += delta[j] * delta[j]
    norm = np.sqrt(norm)
    theta = jinfo[1] ** 0.8 if jinfo[1] > 0.0 else -1.0
    iterations = 0
    fresh = False
    while True:
        if norm <= tol or (theta > 0.0 and theta < 0.9 and theta / (1.0 - theta) * norm <= tol):
            for j in range(r):
                dq[j] += delta[j]
            break
        if iterations >= max_iterations:
            return 2, iterations, rebuilds
        iterations += 1
        for j in range(r):
            dq[j] += delta[j]
        if _residual(law, q, dq, qd, u_new, h, count, kind, base, V, offset, origin, K, K2,
                     rest, tets, grads, vol, mu, lam, weights, Mr, load, alpha, beta, rot, no_rot,
                     x_old, x_new, v_loc, work, fr, res_new):
            return 1, iterations, rebuilds
        for j in range(r):
            y[j] = res_new[j] - res[j]
            res[j] = res_new[j]
        _bfgs_inverse_update(jinv, delta, y, Hy)
        _matvec(jinv, res, work)
        new_norm = 0.0
        for j in range(r):
            new_norm += work[j] * work[j]
        new_norm = np.sqrt(new_norm)
        rate = new_norm / norm
        slow = rate >= 0.9
        if not slow and rate > 0.0 and new_norm > tol:
            slow = np.log(tol / new_norm) / np.log(rate) > refactor_cost
        if slow and not fresh:
            rebuilds += 1
            for j in range(r):
                work[j] = q[j] + dq[j]
            if _rebuild_jacobian(law, work, u_new, h, count, kind, base, V, offset, origin, K,
                                 K2, rest, tets, grads, vol, mu, lam, weights, Mr, alpha, beta,
                                 rot, jinv, x_new) != 0:
                return 1, iterations, rebuilds
            _matvec(jinv, res, work)
            new_norm = 0.0
            for j in range(r):
                new_norm += work[j] * work[j]
            new_norm = np.sqrt(new_norm)
            fresh = True
            theta = -1.0
        else:
            theta = rate
            fresh = False
        for j in range(r):
            delta[j] = -work[j]
        norm = new_norm
    jinfo[1] = theta if theta > 0.0 else 0.0
    for j in range(r):
        q[j] += dq[j]
        qdd[j] = (dq[j] / h - qd[j]) / h
        qd[j] = dq[j] / h
    local_positions(q, u_new, kind.size, kind, base, V, offset, origin, K, K2, rest, x_old)
    if beta != 0.0:
        # The damping of the next step uses the rotations at its start (as the FEM integrator).
        kernels.element_rotations(x_old, tets, grads, rot_out)
    return 0, iterations, rebuilds


@njit(cache=True)
def _rebuild_jacobian(law, q, u, h, count, kind, base, V, offset, origin, K, K2, rest, tets, grads,
                      vol, mu, lam, weights, Mr, alpha, beta, rot, jinv, work):
    """jinv = ((1 + h alpha) M_r + h^2 K~(q, u) + h beta K~_w)^-1; returns the inverted count."""
    r = q.size
    local_positions(q, u, count, kind, base, V, offset, origin, K, K2, rest, work)
    J = np.zeros((r, r))
    inverted = reduced_tangent(law, work, rot, tets, grads, vol, mu, lam, weights, kind, V,
                               h * h, h * beta, J)
    if inverted:
        return inverted
    for i in range(r):
        for j in range(r):
            J[i, j] = 0.5 * (J[i, j] + J[j, i]) + (1.0 + h * alpha) * Mr[i, j]
    inv = np.linalg.inv(J)
    for i in range(r):
        for j in range(r):
            jinv[i, j] = inv[i, j]
    return 0
