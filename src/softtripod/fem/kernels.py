"""Compiled element kernels for linear tetrahedra (private).

Every kernel loops over elements, gathers the 4 node positions, forms the deformation gradient
F = sum_i x_i (grad N_i)^T (grad N_i the constant reference gradients of the shape functions), and
evaluates the first Piola-Kirchhoff stress P(F) of the law, its energy density, and its
directional derivative dP = (d P / d F) : dF. The nodal internal force of an element is
f_i = V P grad N_i (the gradient of the stored energy V psi), and its tangent is assembled from
dP for the 12 unit directions.

Laws (ids from :mod:`softtripod.fem.materials`): 0 co-rotational, 1 Neo-Hookean. For the
co-rotational law the rotation comes from the polar decomposition F = R S (Newton
iteration), and its derivative from (tr S I - S) w = axial(R^T dF - dF^T R), dR = R [w]x, which
makes the tangent the exact derivative of the force. The warped stiffness R K0 R^T (K0 the rest
stiffness, R the element rotation) is the always positive semi-definite approximation that SOFA
uses; here it serves for Rayleigh damping and as the Newton matrix of the time integrators.

The element maths (stress of the law, stiffness damping, nodal forces, tangent) is written once,
in the element loops :func:`assemble_forces` and :func:`assemble_tangents`; the full mesh's
kernels and the reduced model's (:mod:`softtripod.fem.reduced_kernels`: sampled elements, ECSW
weights, forces projected on the basis) are their targets. The law is dispatched inside each loop
rather than in a helper called per element: such a call costs about as much as the Neo-Hookean
stress itself.

Kernels return the number of inverted elements (det F <= 0), so callers can refuse the state.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__: list[str] = []

_POLAR_TOL_SQ = 1e-20
_POLAR_MAX_ITER = 60


@njit(cache=True, inline="always")
def _det3(a):
    return (a[0, 0] * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1])
            - a[0, 1] * (a[1, 0] * a[2, 2] - a[1, 2] * a[2, 0])
            + a[0, 2] * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]))


@njit(cache=True, inline="always")
def _inv_transpose(a, out):
    """out = a^{-T} via the cofactor matrix; returns det(a)."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    if det == 0.0:
        return 0.0
    inv = 1.0 / det
    out[0, 0] = c00 * inv
    out[0, 1] = c01 * inv
    out[0, 2] = c02 * inv
    out[1, 0] = (a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]) * inv
    out[1, 1] = (a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]) * inv
    out[1, 2] = (a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]) * inv
    out[2, 0] = (a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]) * inv
    out[2, 1] = (a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]) * inv
    out[2, 2] = (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]) * inv
    return det


@njit(cache=True, inline="always")
def _deformation_gradient(x, tets, grads, e, F):
    for a in range(3):
        for b in range(3):
            s = 0.0
            for i in range(4):
                s += x[tets[e, i], a] * grads[e, i, b]
            F[a, b] = s


@njit(cache=True, inline="always")
def _polar(F, R, tmp):
    """Rotation R of F = R S by Newton's iteration R <- (R + R^{-T}) / 2.

    The iteration maps every singular value s to (s + 1/s) / 2 and keeps the singular vectors, so
    it converges quadratically at a rate set by the stretch only (not by the rotation): 4 to 5
    iterations for the strains of soft robots. It stops once an update is below 1e-10, after which
    the quadratic convergence leaves an error at round-off level.
    """
    for a in range(3):
        for b in range(3):
            R[a, b] = F[a, b]
    for it in range(_POLAR_MAX_ITER):
        det = _inv_transpose(R, tmp)
        if det <= 0.0:
            return False
        change = 0.0
        for a in range(3):
            for b in range(3):
                new = 0.5 * (R[a, b] + tmp[a, b])
                d = new - R[a, b]
                change += d * d
                R[a, b] = new
        if change < _POLAR_TOL_SQ:
            break
    return True


@njit(cache=True, inline="always")
def _polar_with_inverse(F, Finv_t, R, tmp):
    """:func:`_polar` given F^{-T} (as the Neo-Hookean stress has it): its first inverse is free."""
    change = 0.0
    for a in range(3):
        for b in range(3):
            new = 0.5 * (F[a, b] + Finv_t[a, b])
            d = new - F[a, b]
            change += d * d
            R[a, b] = new
    if change < _POLAR_TOL_SQ:
        return True
    for it in range(1, _POLAR_MAX_ITER):
        det = _inv_transpose(R, tmp)
        if det <= 0.0:
            return False
        change = 0.0
        for a in range(3):
            for b in range(3):
                new = 0.5 * (R[a, b] + tmp[a, b])
                d = new - R[a, b]
                change += d * d
                R[a, b] = new
        if change < _POLAR_TOL_SQ:
            break
    return True


@njit(cache=True, inline="always")
def _corot_stress(F, R, S, P, mu, lam, tmp):
    """First Piola-Kirchhoff stress and energy density of the co-rotational law."""
    ok = _polar(F, R, tmp)
    if not ok:
        return np.nan
    for a in range(3):
        for b in range(3):
            s = 0.0
            for c in range(3):
                s += R[c, a] * F[c, b]
            S[a, b] = s
    for a in range(3):
        for b in range(a + 1, 3):
            m = 0.5 * (S[a, b] + S[b, a])
            S[a, b] = m
            S[b, a] = m
    tr = S[0, 0] + S[1, 1] + S[2, 2] - 3.0
    energy = 0.0
    for a in range(3):
        for b in range(3):
            d = S[a, b] - (1.0 if a == b else 0.0)
            energy += d * d
            P[a, b] = 2.0 * mu * (F[a, b] - R[a, b]) + lam * tr * R[a, b]
    return mu * energy + 0.5 * lam * tr * tr


@njit(cache=True, inline="always")
def _corot_dstress(R, S, dF, dP, mu, lam, A, M, w):
    """dP for the co-rotational law at the polar pair (R, S), in the direction dF."""
    for a in range(3):
        for b in range(3):
            s = 0.0
            for c in range(3):
                s += R[c, a] * dF[c, b]
            A[a, b] = s
    k0 = A[2, 1] - A[1, 2]
    k1 = A[0, 2] - A[2, 0]
    k2 = A[1, 0] - A[0, 1]
    trs = S[0, 0] + S[1, 1] + S[2, 2]
    for a in range(3):
        for b in range(3):
            M[a, b] = (trs if a == b else 0.0) - S[a, b]
    # Solve M w = k by Cramer's rule (M is SPD for non-inverted elements).
    det = _det3(M)
    inv = 1.0 / det
    w[0] = (k0 * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
            - M[0, 1] * (k1 * M[2, 2] - M[1, 2] * k2)
            + M[0, 2] * (k1 * M[2, 1] - M[1, 1] * k2)) * inv
    w[1] = (M[0, 0] * (k1 * M[2, 2] - M[1, 2] * k2)
            - k0 * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
            + M[0, 2] * (M[1, 0] * k2 - k1 * M[2, 0])) * inv
    w[2] = (M[0, 0] * (M[1, 1] * k2 - k1 * M[2, 1])
            - M[0, 1] * (M[1, 0] * k2 - k1 * M[2, 0])
            + k0 * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0])) * inv
    tra = A[0, 0] + A[1, 1] + A[2, 2]
    trs3 = trs - 3.0
    for a in range(3):
        # dR = R [w]x
        dr0 = R[a, 1] * w[2] - R[a, 2] * w[1]
        dr1 = R[a, 2] * w[0] - R[a, 0] * w[2]
        dr2 = R[a, 0] * w[1] - R[a, 1] * w[0]
        dP[a, 0] = 2.0 * mu * (dF[a, 0] - dr0) + lam * (tra * R[a, 0] + trs3 * dr0)
        dP[a, 1] = 2.0 * mu * (dF[a, 1] - dr1) + lam * (tra * R[a, 1] + trs3 * dr1)
        dP[a, 2] = 2.0 * mu * (dF[a, 2] - dr2) + lam * (tra * R[a, 2] + trs3 * dr2)


@njit(cache=True, inline="always")
def _nh_stress(F, Finv_t, P, mu, lam):
    """First Piola-Kirchhoff stress and energy density of the Neo-Hookean law (F^{-T} in Finv_t)."""
    J = _inv_transpose(F, Finv_t)
    if J <= 0.0:
        return np.nan
    ln_j = np.log(J)
    i1 = 0.0
    for a in range(3):
        for b in range(3):
            i1 += F[a, b] * F[a, b]
            P[a, b] = mu * (F[a, b] - Finv_t[a, b]) + lam * ln_j * Finv_t[a, b]
    return 0.5 * mu * (i1 - 3.0) - mu * ln_j + 0.5 * lam * ln_j * ln_j


@njit(cache=True, inline="always")
def _nh_dstress(F, Finv_t, dF, dP, mu, lam, A):
    """dP = mu dF + (mu - lam ln J) F^{-T} dF^T F^{-T} + lam tr(F^{-1} dF) F^{-T}."""
    ln_j = np.log(_det3(F))
    tr = 0.0
    for a in range(3):
        for b in range(3):
            tr += Finv_t[a, b] * dF[a, b]
    # A = dF^T F^{-T}
    for a in range(3):
        for b in range(3):
            s = 0.0
            for c in range(3):
                s += dF[c, a] * Finv_t[c, b]
            A[a, b] = s
    c1 = mu - lam * ln_j
    for a in range(3):
        for b in range(3):
            s = 0.0
            for c in range(3):
                s += Finv_t[a, c] * A[c, b]
            dP[a, b] = mu * dF[a, b] + c1 * s + lam * tr * Finv_t[a, b]


@njit(cache=True, inline="always")
def _warped_dstress(R, dF, dP, mu, lam, A):
    """dP = R sigma0(sym(R^T dF)): the linear (rest) stress of the rotated gradient, rotated back."""
    for a in range(3):
        for b in range(3):
            s = 0.0
            for c in range(3):
                s += R[c, a] * dF[c, b]
            A[a, b] = s
    tr = A[0, 0] + A[1, 1] + A[2, 2]
    for a in range(3):
        for b in range(a, 3):
            m = mu * (A[a, b] + A[b, a])
            A[a, b] = m
            A[b, a] = m
        A[a, a] += lam * tr
    for a in range(3):
        for b in range(3):
            s = 0.0
            for c in range(3):
                s += R[a, c] * A[c, b]
            dP[a, b] = s


@njit(cache=True)
def element_rotations(x, tets, grads, rot):
    """Polar rotation of every element's F at x into ``rot`` (M, 3, 3); returns the inverted count."""
    F = np.empty((3, 3))
    R = np.empty((3, 3))
    tmp = np.empty((3, 3))
    inverted = 0
    for e in range(tets.shape[0]):
        _deformation_gradient(x, tets, grads, e, F)
        if not (_det3(F) > 0.0) or not _polar(F, R, tmp):
            inverted += 1
            R[:, :] = 0.0
            for a in range(3):
                R[a, a] = 1.0
        for a in range(3):
            for b in range(3):
                rot[e, a, b] = R[a, b]
    return inverted


@njit(cache=True)
def assemble_forces(law, x, v, beta, rot, tets, grads, vol, mu, lam, weights, kind, V,
                    per_element, out, rot_out):
    """The element loop of every internal-force assembly: sum_e w_e (f_int,e(x) + beta K_w,e v).

    Two targets. Nodal forces (``kind`` empty): out (N, 3) += the element forces, mN. Projected
    (``kind`` (n, ) and ``V`` (n, 3, r) given): out[t] (r,) += V_e^T f_e over the element's free
    nodes (kind < 0; a node's basis rows are V[node]), with t = e when ``per_element`` (out (M, r),
    the ECSW training matrix) and t = 0 otherwise (out (1, r), the reduced force).

    ``weights`` (M,) scale each element (empty: 1, the full mesh); ``rot`` (M, 3, 3) are the
    element rotations of the damping (any shape when beta == 0); when ``rot_out`` has M rows, the
    polar rotation of every element at x is stored there. Returns (weighted stored energy in
    uJ = mN mm, number of inverted elements; those add nothing).
    """
    F = np.empty((3, 3))
    R = np.empty((3, 3))
    S = np.empty((3, 3))
    P = np.empty((3, 3))
    dF = np.empty((3, 3))
    dP = np.empty((3, 3))
    tmp = np.empty((3, 3))
    A = np.empty((3, 3))
    fe = np.empty((4, 3))
    energy = 0.0
    inverted = 0
    damp = beta != 0.0
    store = rot_out.shape[0] == tets.shape[0]
    weighted = weights.size > 0
    projected = kind.size > 0
    r = V.shape[2]
    for e in range(tets.shape[0]):
        _deformation_gradient(x, tets, grads, e, F)
        if law == 0:
            psi = _corot_stress(F, R, S, P, mu[e], lam[e], tmp)
        else:
            psi = _nh_stress(F, S, P, mu[e], lam[e])
        if not (_det3(F) > 0.0) or not np.isfinite(psi):
            inverted += 1
            continue
        we = weights[e] if weighted else 1.0
        energy += we * vol[e] * psi
        if store:
            if law != 0:
                _polar_with_inverse(F, S, R, tmp)
            for a in range(3):
                for b in range(3):
                    rot_out[e, a, b] = R[a, b]
        if damp:
            _deformation_gradient(v, tets, grads, e, dF)  # dF = grad v
            _warped_dstress(rot[e], dF, dP, mu[e], lam[e], A)
            for a in range(3):
                for b in range(3):
                    P[a, b] += beta * dP[a, b]
        # f_i = w V P grad N_i
        wv = we * vol[e]
        for i in range(4):
            g0 = grads[e, i, 0]
            g1 = grads[e, i, 1]
            g2 = grads[e, i, 2]
            for a in range(3):
                fe[i, a] = wv * (P[a, 0] * g0 + P[a, 1] * g1 + P[a, 2] * g2)
        if not projected:
            for i in range(4):
                n = tets[e, i]
                for a in range(3):
                    out[n, a] += fe[i, a]
            continue
        t = e if per_element else 0
        for i in range(4):
            n = tets[e, i]
            if kind[n] >= 0:
                continue
            for j in range(r):
                out[t, j] += V[n, 0, j] * fe[i, 0] + V[n, 1, j] * fe[i, 1] + V[n, 2, j] * fe[i, 2]
    return energy, inverted


@njit(cache=True)
def nh_tangent_tensor(F, Finv_t, mu, lam, coef, C):
    """C (9, 9) += coef dP/dF of the Neo-Hookean law, C[3a + b, 3c + d] = dP_ab / dF_cd.

    The tensor of :func:`_nh_dstress`: mu d_ac d_bd + (mu - lam ln J) F^-T_ad F^-T_cb
    + lam F^-T_ab F^-T_cd (``tests/fem/test_kernels.py`` checks that the two agree).
    """
    c1 = mu - lam * np.log(_det3(F))
    for a in range(3):
        for b in range(3):
            row = 3 * a + b
            for c in range(3):
                for d in range(3):
                    v = c1 * Finv_t[a, d] * Finv_t[c, b] + lam * Finv_t[a, b] * Finv_t[c, d]
                    if a == c and b == d:
                        v += mu
                    C[row, 3 * c + d] += coef * v


@njit(cache=True)
def warped_tangent_tensor(R, mu, lam, coef, C):
    """C (9, 9) += coef dP/dF of :func:`_warped_dstress` (R sigma0(sym(R^T dF))).

    mu ((R R^T)_ac d_bd + R_ad R_cb) + lam R_ab R_cd, with R R^T computed (not taken as I) so that
    it equals the directional form to round-off.
    """
    for a in range(3):
        for b in range(3):
            row = 3 * a + b
            for c in range(3):
                rrt = R[a, 0] * R[c, 0] + R[a, 1] * R[c, 1] + R[a, 2] * R[c, 2]
                for d in range(3):
                    v = mu * R[a, d] * R[c, b] + lam * R[a, b] * R[c, d]
                    if b == d:
                        v += mu * rrt
                    C[row, 3 * c + d] += coef * v


@njit(cache=True, inline="always")
def _tangent_direction(law, F, R, S, rot_e, dF, dP, dW, mu, lam, A, Mm, w, coef_k, coef_w):
    """dP = coef_k dP_law(F; dF) + coef_w R sigma0(sym(R^T dF)) (the warped part if coef_w != 0)."""
    if law == 0:
        _corot_dstress(R, S, dF, dP, mu, lam, A, Mm, w)
    else:
        _nh_dstress(F, S, dF, dP, mu, lam, A)
    if coef_w != 0.0:
        _warped_dstress(rot_e, dF, dW, mu, lam, A)
        for a in range(3):
            for b in range(3):
                dP[a, b] = coef_k * dP[a, b] + coef_w * dW[a, b]
    elif coef_k != 1.0:
        for a in range(3):
            for b in range(3):
                dP[a, b] = coef_k * dP[a, b]


@njit(cache=True)
def assemble_tangents(law, x, rot, tets, grads, vol, mu, lam, weights, scale, kind, V, coef_k,
                      coef_w, slots, data, out):
    """The element loop of every tangent assembly: sum_e w_e (coef_k K_e(x) + coef_w K_w,e).

    K_e is the element tangent of the law (12 x 12, the exact derivative of the element forces,
    from the directional derivatives dP of the stress), K_w,e = R K0 R^T the warped stiffness with
    the rotations ``rot`` (read only when coef_w != 0). Two targets. CSR (``kind`` empty):
    ``data[slots[e, r, c]]`` += the entries (slots -1 are left out). Projected (``kind``, ``V`` as
    in :func:`assemble_forces`): out (r, r) += V_e^T K V_e over the free nodes, computed as
    B^T C B with B (9, r) = dF/dq (the free nodes' basis rows times their shape gradients) and
    C (9, 9) = dP/dF (closed form for the Neo-Hookean and warped parts, nine directional
    derivatives for the co-rotational law): K_e = G^T C G with G = dF/dx_e, so the two are
    equal, and B^T C B costs 81 r + 9 r^2 products where V_e^T K_e V_e costs 144 r + 12 r^2.
    ``weights`` (M,) scale each element (empty: every element by ``scale``).
    Returns the inverted count.
    """
    F = np.empty((3, 3))
    R = np.empty((3, 3))
    S = np.empty((3, 3))
    P = np.empty((3, 3))
    dF = np.zeros((3, 3))
    dP = np.empty((3, 3))
    dW = np.empty((3, 3))
    tmp = np.empty((3, 3))
    A = np.empty((3, 3))
    Mm = np.empty((3, 3))
    w = np.empty(3)
    weighted = weights.size > 0
    projected = kind.size > 0
    r = out.shape[0]
    C = np.empty((9, 9))
    B = np.empty((9, r))
    CB = np.empty((9, r))
    no_rot = np.empty((3, 3))
    inverted = 0
    for e in range(tets.shape[0]):
        _deformation_gradient(x, tets, grads, e, F)
        if law == 0:
            psi = _corot_stress(F, R, S, P, mu[e], lam[e], tmp)
        else:
            psi = _nh_stress(F, S, P, mu[e], lam[e])
        if not (_det3(F) > 0.0) or not np.isfinite(psi):
            inverted += 1
            continue
        sv = (weights[e] if weighted else scale) * vol[e]
        rot_e = rot[e] if coef_w != 0.0 else no_rot
        if not projected:
            for j in range(4):
                for c in range(3):
                    col = 3 * j + c
                    # dF for a unit displacement of node j along axis c: row c holds grad N_j.
                    for b in range(3):
                        dF[c, b] = grads[e, j, b]
                    _tangent_direction(law, F, R, S, rot_e, dF, dP, dW, mu[e], lam[e], A, Mm, w,
                                       coef_k, coef_w)
                    for b in range(3):
                        dF[c, b] = 0.0
                    for i in range(4):
                        for a in range(3):
                            slot = slots[e, 3 * i + a, col]
                            if slot >= 0:
                                data[slot] += sv * (dP[a, 0] * grads[e, i, 0]
                                                    + dP[a, 1] * grads[e, i, 1]
                                                    + dP[a, 2] * grads[e, i, 2])
            continue
        if law == 0:
            for c in range(3):
                for d in range(3):
                    dF[c, d] = 1.0
                    _tangent_direction(law, F, R, S, rot_e, dF, dP, dW, mu[e], lam[e], A, Mm, w,
                                       coef_k, coef_w)
                    dF[c, d] = 0.0
                    for a in range(3):
                        for b in range(3):
                            C[3 * a + b, 3 * c + d] = dP[a, b]
        else:
            C[:, :] = 0.0
            nh_tangent_tensor(F, S, mu[e], lam[e], coef_k, C)
            if coef_w != 0.0:
                warped_tangent_tensor(rot_e, mu[e], lam[e], coef_w, C)
        for ab in range(9):
            for j in range(r):
                B[ab, j] = 0.0
        for i in range(4):
            n = tets[e, i]
            if kind[n] >= 0:
                continue
            for a in range(3):
                for b in range(3):
                    g = grads[e, i, b]
                    for j in range(r):
                        B[3 * a + b, j] += V[n, a, j] * g
        for ab in range(9):
            for j in range(r):
                s = 0.0
                for cd in range(9):
                    s += C[ab, cd] * B[cd, j]
                CB[ab, j] = sv * s
        # Reductions into a scalar: an update of out by rows would not vectorise (aliasing).
        for j1 in range(r):
            for j2 in range(r):
                s = 0.0
                for ab in range(9):
                    s += B[ab, j1] * CB[ab, j2]
                out[j1, j2] += s
    return inverted


@njit(cache=True)
def element_forces(law, x, v, beta, rot, tets, grads, vol, mu, lam, out, rot_out):
    """Accumulate internal forces (+ beta K_w v if beta != 0) into ``out`` (N, 3), mN.

    K_w = R K0 R^T is the warped (co-rotated rest) stiffness used for Rayleigh damping, with the
    element rotations ``rot`` (M, 3, 3) given by the caller (any shape when beta == 0). When
    ``rot_out`` has M rows, the polar rotation of every element at x is stored there.
    Returns (stored energy in uJ = mN mm, number of inverted elements).
    """
    return assemble_forces(law, x, v, beta, rot, tets, grads, vol, mu, lam, np.empty(0),
                           np.empty(0, dtype=np.int64), np.empty((0, 3, 0)), False, out, rot_out)


@njit(cache=True)
def node_rotations(rot_now, rot_ref, tets, vol, out):
    """Per-node rotation from a reference configuration to the current one, into out (N, 3, 3).

    Node i gets the polar factor of sum_e vol_e R_e R_e,ref^T over its elements (the volume-
    weighted mean relative rotation); nodes whose mean is degenerate get the identity.
    """
    out[:, :, :] = 0.0
    for e in range(tets.shape[0]):
        ve = vol[e]
        for a in range(3):
            for b in range(3):
                s = 0.0
                for c in range(3):
                    s += rot_now[e, a, c] * rot_ref[e, b, c]
                for i in range(4):
                    out[tets[e, i], a, b] += ve * s
    A = np.empty((3, 3))
    R = np.empty((3, 3))
    tmp = np.empty((3, 3))
    for n in range(out.shape[0]):
        for a in range(3):
            for b in range(3):
                A[a, b] = out[n, a, b]
        if _det3(A) > 0.0 and _polar(A, R, tmp):
            for a in range(3):
                for b in range(3):
                    out[n, a, b] = R[a, b]
        else:
            for a in range(3):
                for b in range(3):
                    out[n, a, b] = 1.0 if a == b else 0.0


@njit(cache=True)
def element_warped_tangents(x, tets, grads, vol, mu, lam, slots, scale, data):
    """Add ``scale`` times each warped stiffness R K0 R^T (12 x 12) into CSR ``data``.

    K0 is the element's linear-elastic rest stiffness and R the rotation of the polar decomposition
    of F; the result is symmetric positive semi-definite. ``slots`` as in :func:`element_tangents`.
    Returns the inverted count.
    """
    F = np.empty((3, 3))
    R = np.empty((3, 3))
    tmp = np.empty((3, 3))
    k0 = np.empty((3, 3))
    kr = np.empty((3, 3))
    inverted = 0
    for e in range(tets.shape[0]):
        _deformation_gradient(x, tets, grads, e, F)
        if not (_det3(F) > 0.0) or not _polar(F, R, tmp):
            inverted += 1
            continue
        sv = scale * vol[e]
        m = mu[e]
        lm = lam[e]
        for i in range(4):
            for j in range(4):
                gg = 0.0
                for b in range(3):
                    gg += grads[e, i, b] * grads[e, j, b]
                for a in range(3):
                    for c in range(3):
                        k0[a, c] = (m * grads[e, i, c] * grads[e, j, a]
                                    + lm * grads[e, i, a] * grads[e, j, c])
                    k0[a, a] += m * gg
                # kr = R k0 R^T
                for a in range(3):
                    for c in range(3):
                        s = 0.0
                        for b in range(3):
                            s += R[a, b] * (k0[b, 0] * R[c, 0] + k0[b, 1] * R[c, 1]
                                            + k0[b, 2] * R[c, 2])
                        kr[a, c] = s
                for a in range(3):
                    for c in range(3):
                        slot = slots[e, 3 * i + a, 3 * j + c]
                        if slot >= 0:
                            data[slot] += sv * kr[a, c]
    return inverted


@njit(cache=True)
def element_stiffness_action(law, x, v, tets, grads, vol, mu, lam, out):
    """Accumulate K(x) v into ``out`` (N, 3) without assembling K; returns the inverted count."""
    F = np.empty((3, 3))
    R = np.empty((3, 3))
    S = np.empty((3, 3))
    P = np.empty((3, 3))
    dF = np.empty((3, 3))
    dP = np.empty((3, 3))
    tmp = np.empty((3, 3))
    A = np.empty((3, 3))
    Mm = np.empty((3, 3))
    dW = np.empty((3, 3))
    w = np.empty(3)
    inverted = 0
    for e in range(tets.shape[0]):
        _deformation_gradient(x, tets, grads, e, F)
        if law == 0:
            psi = _corot_stress(F, R, S, P, mu[e], lam[e], tmp)
        else:
            psi = _nh_stress(F, S, P, mu[e], lam[e])
        if not (_det3(F) > 0.0) or not np.isfinite(psi):
            inverted += 1
            continue
        _deformation_gradient(v, tets, grads, e, dF)  # dF = grad v
        _tangent_direction(law, F, R, S, R, dF, dP, dW, mu[e], lam[e], A, Mm, w, 1.0, 0.0)
        ve = vol[e]
        for i in range(4):
            n = tets[e, i]
            for a in range(3):
                out[n, a] += ve * (dP[a, 0] * grads[e, i, 0] + dP[a, 1] * grads[e, i, 1]
                                   + dP[a, 2] * grads[e, i, 2])
    return inverted


@njit(cache=True)
def element_tangents(law, x, tets, grads, vol, mu, lam, slots, scale, data):
    """Add ``scale`` times each element tangent (12 x 12) into a CSR ``data`` array.

    ``slots[e, r, c]`` is the position in ``data`` of entry (dof r, dof c) of element e, or -1 for
    an entry that the target matrix leaves out (fixed DOFs). Returns the inverted count.
    """
    return assemble_tangents(law, x, np.empty((1, 3, 3)), tets, grads, vol, mu, lam, np.empty(0),
                             scale, np.empty(0, dtype=np.int64), np.empty((0, 3, 0)), 1.0, 0.0,
                             slots, data, np.empty((0, 0)))


@njit(cache=True)
def _sym_eig3(S, sigma, vec, A):
    """Eigen-decomposition of a symmetric 3 x 3 matrix by cyclic Jacobi rotations.

    Fills ``sigma`` (3,) and the columns of ``vec`` (3, 3); converges quadratically, a few sweeps
    (far cheaper than a LAPACK call for one small matrix).
    """
    for a in range(3):
        for b in range(3):
            A[a, b] = S[a, b]
            vec[a, b] = 1.0 if a == b else 0.0
    for sweep in range(30):
        off = A[0, 1] * A[0, 1] + A[0, 2] * A[0, 2] + A[1, 2] * A[1, 2]
        scale = A[0, 0] * A[0, 0] + A[1, 1] * A[1, 1] + A[2, 2] * A[2, 2]
        if off <= 1e-30 * scale or off == 0.0:
            break
        for p in range(2):
            for q in range(p + 1, 3):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * apq)
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                c = 1.0 / np.sqrt(t * t + 1.0)
                sn = t * c
                for k in range(3):
                    akp = A[k, p]
                    akq = A[k, q]
                    A[k, p] = c * akp - sn * akq
                    A[k, q] = sn * akp + c * akq
                for k in range(3):
                    apk = A[p, k]
                    aqk = A[q, k]
                    A[p, k] = c * apk - sn * aqk
                    A[q, k] = sn * apk + c * aqk
                for k in range(3):
                    vkp = vec[k, p]
                    vkq = vec[k, q]
                    vec[k, p] = c * vkp - sn * vkq
                    vec[k, q] = sn * vkp + c * vkq
    for a in range(3):
        sigma[a] = A[a, a]


@njit(cache=True)
def element_projected_tangents(x, tets, grads, vol, mu, lam, slots, scale, data):
    """Add ``scale`` times the co-rotational tangent with its negative twist modes removed.

    In the element frame the co-rotational second variation splits into a symmetric part
    2 mu |sym A|^2 + lambda tr(A)^2 >= 0 (A = R^T dF) and a twist part 4 a^T G a, with a the axial
    vector of skew A and G = mu I + c (tr S I - S)^{-1}, c = lambda (tr S - 3) - 2 mu. Under
    compression G can be indefinite; here its negative eigenvalues (along the eigenvectors of S)
    are set to zero, which gives the closest positive semi-definite tangent of this form. Used as
    the Newton matrix of both laws (exact for the co-rotational law wherever G >= 0).
    ``slots`` as in :func:`element_tangents`; returns the inverted count.
    """
    F = np.empty((3, 3))
    R = np.empty((3, 3))
    S = np.empty((3, 3))
    P = np.empty((3, 3))
    tmp = np.empty((3, 3))
    G = np.empty((3, 3))
    Q = np.empty((3, 3))
    vec = np.empty((3, 3))
    work = np.empty((3, 3))
    sigma = np.empty(3)
    inverted = 0
    for e in range(tets.shape[0]):
        _deformation_gradient(x, tets, grads, e, F)
        m = mu[e]
        lm = lam[e]
        psi = _corot_stress(F, R, S, P, m, lm, tmp)
        if not (_det3(F) > 0.0) or not np.isfinite(psi):
            inverted += 1
            continue
        _sym_eig3(S, sigma, vec, work)
        trs = sigma[0] + sigma[1] + sigma[2]
        c = lm * (trs - 3.0) - 2.0 * m
        for a in range(3):
            for b in range(3):
                G[a, b] = 0.0
        for k in range(3):
            g = m + c / (trs - sigma[k])
            if g > 0.0:
                for a in range(3):
                    for b in range(3):
                        G[a, b] += g * vec[a, k] * vec[b, k]
        sv = scale * vol[e]
        for j in range(4):
            for cc in range(3):
                # A = R^T dF for dF = e_cc (grad N_j)^T: row a of A is R[cc, a] grad N_j.
                tr = 0.0
                for a in range(3):
                    tr += R[cc, a] * grads[e, j, a]
                a0 = 0.5 * (R[cc, 2] * grads[e, j, 1] - R[cc, 1] * grads[e, j, 2])
                a1 = 0.5 * (R[cc, 0] * grads[e, j, 2] - R[cc, 2] * grads[e, j, 0])
                a2 = 0.5 * (R[cc, 1] * grads[e, j, 0] - R[cc, 0] * grads[e, j, 1])
                b0 = 2.0 * (G[0, 0] * a0 + G[0, 1] * a1 + G[0, 2] * a2)
                b1 = 2.0 * (G[1, 0] * a0 + G[1, 1] * a1 + G[1, 2] * a2)
                b2 = 2.0 * (G[2, 0] * a0 + G[2, 1] * a1 + G[2, 2] * a2)
                for a in range(3):
                    for b in range(3):
                        sym = 0.5 * (R[cc, a] * grads[e, j, b] + R[cc, b] * grads[e, j, a])
                        Q[a, b] = 2.0 * m * sym + (lm * tr if a == b else 0.0)
                Q[0, 1] -= b2
                Q[1, 0] += b2
                Q[0, 2] += b1
                Q[2, 0] -= b1
                Q[1, 2] -= b0
                Q[2, 1] += b0
                for a in range(3):
                    for b in range(3):
                        P[a, b] = R[a, 0] * Q[0, b] + R[a, 1] * Q[1, b] + R[a, 2] * Q[2, b]
                col = 3 * j + cc
                for i in range(4):
                    for a in range(3):
                        slot = slots[e, 3 * i + a, col]
                        if slot >= 0:
                            data[slot] += sv * (P[a, 0] * grads[e, i, 0] + P[a, 1] * grads[e, i, 1]
                                                + P[a, 2] * grads[e, i, 2])
    return inverted


@njit(cache=True)
def scatter_add(values, slots, data):
    """data[slots[k]] += values[k] for every slot >= 0 (element matrices into CSR storage)."""
    flat_v = values.ravel()
    flat_s = slots.ravel()
    for k in range(flat_s.size):
        s = flat_s[k]
        if s >= 0:
            data[s] += flat_v[k]


@njit(cache=True, inline="always")
def csr_position(indptr, indices, row, col):
    """Position of (row, col) in CSR storage whose columns are sorted within a row (bisection)."""
    lo = indptr[row]
    hi = indptr[row + 1]
    while lo < hi:
        mid = (lo + hi) // 2
        if indices[mid] < col:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def csr_slots(local_dofs, indptr, indices, slots):
    """Position in CSR storage of every element entry (dof r, dof c), -1 where a dof is dropped.

    ``local_dofs`` (M, 12) holds each element's DOFs in the target numbering (-1 = dropped);
    columns within a CSR row are sorted, so each entry is found by bisection.
    """
    for e in range(local_dofs.shape[0]):
        for r in range(12):
            row = local_dofs[e, r]
            for c in range(12):
                col = local_dofs[e, c]
                if row < 0 or col < 0:
                    slots[e, r, c] = -1
                    continue
                slots[e, r, c] = csr_position(indptr, indices, row, col)


@njit(cache=True)
def lumped_newton_rhs(dx, p, forces, v, load, masses, c_k, alpha, free_nodes, out):
    """-r of the integrators' scaled residual at the free nodes, lumped mass, into out (F, 3).

    r = m (dx - p) + c_k (f + alpha m v - load) per node (mm kg), with the operations in the
    order of the NumPy expression it replaces, so that the result is the same to the last bit.
    """
    for i in range(free_nodes.size):
        n = free_nodes[i]
        m = masses[n]
        for a in range(3):
            r = m * (dx[n, a] - p[n, a]) + c_k * ((forces[n, a] + alpha * (m * v[n, a]))
                                                  - load[n, a])
            out[i, a] = -r


@njit(cache=True)
def rotate_nodes(q, vec, transpose, out):
    """out_i = Q_i vec_i (or Q_i^T vec_i if ``transpose``) for node rotations q (F, 3, 3)."""
    for i in range(q.shape[0]):
        v0 = vec[i, 0]
        v1 = vec[i, 1]
        v2 = vec[i, 2]
        for a in range(3):
            if transpose:
                out[i, a] = q[i, 0, a] * v0 + q[i, 1, a] * v1 + q[i, 2, a] * v2
            else:
                out[i, a] = q[i, a, 0] * v0 + q[i, a, 1] * v1 + q[i, a, 2] * v2
