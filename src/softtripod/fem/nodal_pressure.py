"""Average nodal pressure (ANP) tetrahedra: the volumetric energy at the nodes (private kernels).

Linear tetrahedra have one volume ratio J = det F per element, and a nearly incompressible law
asks that ratio to stay near 1 in every element: with about as many elements as nodes, that
constraint leaves far too few displacement modes (volumetric locking). Bonet and Burton (1998,
"A simple average nodal pressure tetrahedral element for incompressible and nearly
incompressible dynamic explicit applications", Commun. Numer. Meth. Engng 14) move the
volumetric energy to the nodes: node a owns a quarter of each element around it, its volume
ratio is J_a = v_a / V_a with v_a = sum_{e ni a} v_e / 4 (current) and V_a the same at rest, and
the stored energy is

.. math:: W = sum_e V_e psi_dev(F_e) + sum_a V_a U(J_a), \\quad U(J) = lambda_a / 2 (ln J)^2,

with psi_dev the element law with lambda = 0 (the shear part: Neo-Hookean mu/2 (I1 - 3) - mu ln J,
or the co-rotational mu |S - I|^2) and lambda_a the volume-weighted mean of the elements' lambda
around node a. W is a true energy, so the forces and the tangent below are its exact derivatives
and the time integrators keep their properties. The nodal pressure p_a = U'(J_a) enters each
element as the mean pbar_e of its four nodes':

- force: f_i += pbar_e v_e h_i, h_i = F_e^{-T} grad N_i (v_e h_i = d v_e / d x_i);
- tangent: sum_a U''(J_a) / V_a b_a b_a^T (b_a = d v_a / d x, non-zero on the nodes of the
  elements around a: it couples nodes two edges apart, so the matrix pattern is wider) plus the
  element term pbar_e v_e (h_i h_j^T - h_j h_i^T) (the second derivative of the volume).

Units: mm, kPa, mN, uJ.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .kernels import _inv_transpose, csr_position

__all__: list[str] = []


@njit(cache=True, inline="always")
def _element_volume_gradients(x, tets, grads, vol0, e, F, Finv_t, h):
    """J_e and h_i = F^{-T} grad N_i (rows of h), from the positions x; returns J (<= 0 inverted)."""
    for a in range(3):
        for b in range(3):
            s = 0.0
            for i in range(4):
                s += x[tets[e, i], a] * grads[e, i, b]
            F[a, b] = s
    det = _inv_transpose(F, Finv_t)
    if not det > 0.0:
        return det
    for i in range(4):
        for a in range(3):
            h[i, a] = (Finv_t[a, 0] * grads[e, i, 0] + Finv_t[a, 1] * grads[e, i, 1]
                       + Finv_t[a, 2] * grads[e, i, 2])
    return det


@njit(cache=True)
def nodal_pressures(x, tets, grads, vol0, node_vol0, node_lam, jac, pressure, curvature):
    """Nodal volume ratios J_a (``jac``), pressures U'(J_a) (kPa) and U''(J_a) / V_a (kPa/mm^3).

    Returns (volumetric energy uJ, inverted count: elements with det F <= 0 or nodes with
    J_a <= 0).
    """
    F = np.empty((3, 3))
    Finv_t = np.empty((3, 3))
    h = np.empty((4, 3))
    jac[:] = 0.0
    inverted = 0
    for e in range(tets.shape[0]):
        det = _element_volume_gradients(x, tets, grads, vol0, e, F, Finv_t, h)
        if not det > 0.0:
            inverted += 1
            continue
        quarter = 0.25 * vol0[e] * det
        for i in range(4):
            jac[tets[e, i]] += quarter
    energy = 0.0
    for a in range(jac.size):
        j = jac[a] / node_vol0[a]
        jac[a] = j
        if not j > 0.0:
            inverted += 1
            pressure[a] = 0.0
            curvature[a] = 0.0
            continue
        ln_j = np.log(j)
        lam = node_lam[a]
        energy += node_vol0[a] * 0.5 * lam * ln_j * ln_j
        pressure[a] = lam * ln_j / j
        curvature[a] = lam * (1.0 - ln_j) / (j * j) / node_vol0[a]
    return energy, inverted


@njit(cache=True)
def volumetric_forces(x, tets, grads, vol0, pressure, out):
    """out (N, 3) += the nodal-pressure forces sum_e pbar_e v_e h_i, mN; returns the inverted count."""
    F = np.empty((3, 3))
    Finv_t = np.empty((3, 3))
    h = np.empty((4, 3))
    inverted = 0
    for e in range(tets.shape[0]):
        det = _element_volume_gradients(x, tets, grads, vol0, e, F, Finv_t, h)
        if not det > 0.0:
            inverted += 1
            continue
        pbar = 0.25 * (pressure[tets[e, 0]] + pressure[tets[e, 1]] + pressure[tets[e, 2]]
                       + pressure[tets[e, 3]])
        c = pbar * vol0[e] * det
        for i in range(4):
            n = tets[e, i]
            for a in range(3):
                out[n, a] += c * h[i, a]
    return inverted


@njit(cache=True)
def volumetric_tangent(x, tets, grads, vol0, pressure, curvature, geometric, slots,
                       node_elems_ptr, node_elems, patch_ptr, patch_pos,
                       pair_ptr, pair_slots, scale, data):
    """data (CSR) += scale (sum_a U''/V_a b_a b_a^T [+ the element pressure term]).

    ``geometric``: include the pressure term pbar v_e (h_i h_j^T - h_j h_i^T) (exact tangent;
    without it, and with U'' clipped at 0, the matrix is positive semi-definite). ``slots`` as in
    :func:`softtripod.fem.kernels.element_tangents`. Node a's patch (the nodes of its elements)
    has ``patch_ptr[a + 1] - patch_ptr[a]`` nodes; ``node_elems[node_elems_ptr[a]:...]`` are its
    elements, ``patch_pos[k, i]`` the patch position of
    vertex i of the k-th (node, element) pair; ``pair_slots[pair_ptr[a] + 9 (m p + q) + 3 r + c]``
    the CSR slot of (patch node p dof r, patch node q dof c) (-1 dropped), m the patch size.
    Returns the inverted count.
    """
    F = np.empty((3, 3))
    Finv_t = np.empty((3, 3))
    h = np.empty((4, 3))
    inverted = 0
    if geometric:
        for e in range(tets.shape[0]):
            det = _element_volume_gradients(x, tets, grads, vol0, e, F, Finv_t, h)
            if not det > 0.0:
                inverted += 1
                continue
            pbar = 0.25 * (pressure[tets[e, 0]] + pressure[tets[e, 1]] + pressure[tets[e, 2]]
                           + pressure[tets[e, 3]])
            c = scale * pbar * vol0[e] * det
            for i in range(4):
                for j in range(4):
                    for a in range(3):
                        for b in range(3):
                            slot = slots[e, 3 * i + a, 3 * j + b]
                            if slot >= 0:
                                data[slot] += c * (h[i, a] * h[j, b] - h[j, a] * h[i, b])
    max_patch = 0
    for a in range(patch_ptr.size - 1):
        max_patch = max(max_patch, patch_ptr[a + 1] - patch_ptr[a])
    b_vec = np.zeros((max_patch, 3))
    for a in range(patch_ptr.size - 1):
        m = patch_ptr[a + 1] - patch_ptr[a]
        ca = curvature[a]
        if not geometric and ca < 0.0:
            ca = 0.0
        if ca == 0.0:
            continue
        for p in range(m):
            b_vec[p, 0] = 0.0
            b_vec[p, 1] = 0.0
            b_vec[p, 2] = 0.0
        for k in range(node_elems_ptr[a], node_elems_ptr[a + 1]):
            e = node_elems[k]
            det = _element_volume_gradients(x, tets, grads, vol0, e, F, Finv_t, h)
            if not det > 0.0:
                continue
            q = 0.25 * vol0[e] * det
            for i in range(4):
                p = patch_pos[k, i]
                for r in range(3):
                    b_vec[p, r] += q * h[i, r]
        c = scale * ca
        base = pair_ptr[a]
        for p in range(m):
            for qn in range(m):
                off = base + 9 * (m * p + qn)
                for r in range(3):
                    br = c * b_vec[p, r]
                    for cc in range(3):
                        slot = pair_slots[off + 3 * r + cc]
                        if slot >= 0:
                            data[slot] += br * b_vec[qn, cc]
    return inverted


@njit(cache=True)
def pair_slot_table(patch_ptr, patch_nodes, pair_ptr, local, indptr, indices, out):
    """CSR slots of every (patch node, patch node, dof, dof) entry of every node's patch.

    ``local`` maps a global DOF to its row in the target matrix (-1 dropped).
    """
    for a in range(patch_ptr.size - 1):
        lo_p = patch_ptr[a]
        m = patch_ptr[a + 1] - lo_p
        base = pair_ptr[a]
        for p in range(m):
            np_ = patch_nodes[lo_p + p]
            for q in range(m):
                nq = patch_nodes[lo_p + q]
                for r in range(3):
                    row = local[3 * np_ + r]
                    for c in range(3):
                        col = local[3 * nq + c]
                        k = base + 9 * (m * p + q) + 3 * r + c
                        if row < 0 or col < 0:
                            out[k] = -1
                            continue
                        out[k] = csr_position(indptr, indices, row, col)
