"""Penalty contact with regularised Coulomb friction against rigid boxes (the kit's servo parts).

**Contact points.** Points of the body's surface, each a fixed combination of one to three
nodes (a node, an edge midpoint or a face centroid, weights w_i summing to 1); its force f goes
to the nodes as w_i f, so a rigid box edge that meets a face between its nodes is felt too.

**Obstacles.** Oriented boxes (origin o, axes A as columns, box lo..hi in that frame), moved by
the owner between time steps (:meth:`PenaltyContact.set_boxes`; the tripod's arms turn with the
servo angles). A point p is inside a box when its local coordinates l = A^T (p - o) are; its
penetration depth g is the distance to the nearest face and n that face's outward normal.

**Normal force** (penalty): f_n = k (g - g0/2) n for g > g0, the gradient of the energy
k (g^2 - g0 g + g0^2/3) / 2, with tangent k n n^T (g is linear in p inside the box); over the
first g0 (:data:`SMOOTHING_DEPTH_MM`) it grows as k g^2 / (2 g0) (energy k g^3 / (6 g0)), so the
stiffness rises continuously from 0 to k: with a jump there, Newton's iterates flip points in
and out of contact and its monotonicity test fails.

**Friction** (regularised Coulomb; Wriggers, Computational Contact Mechanics, 2006, ch. 5),
only inside a time step of an integrator (statics is frictionless): with s the slip of the point
relative to the box since the start of the step (in the box's frames at the start and at the
end, so a turning arm drags what touches it), s_t its part along the face and dt the step,
f_t = -mu |f_n| s_t / sqrt(|s_t|^2 + (eps dt)^2): Coulomb's mu |f_n| once the slip speed
exceeds eps (mm/s), viscous below it (a sticking point creeps at speeds << eps). The Newton
matrix takes its derivative in the slip, mu |f_n| / r (P_t - s_t s_t^T / r^2) with
r^2 = |s_t|^2 + (eps dt)^2 and P_t the projection on the face (symmetric, positive
semi-definite; the dependence on f_n, unsymmetric, is left out).

Units: mm, s, mN (stiffness mN/mm per point).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .._validation import check_nonnegative, check_positive
from ..errors import ShapeError
from .kernels import csr_position

__all__ = ["PenaltyContact", "TripodContact", "DEFAULT_SLIP_VELOCITY_MM_S"]

#: Regularisation speed of the friction law, mm/s: below it friction is viscous. The servo arms
#: move P at up to ~100 mm/s; 1 mm/s keeps Coulomb's law wherever the silicone really slides.
DEFAULT_SLIP_VELOCITY_MM_S = 1.0
#: Depth over which the penalty stiffness rises from 0 to k, mm.
SMOOTHING_DEPTH_MM = 0.02


@njit(cache=True, inline="always")
def _penalty(g, k):
    """(force, energy, stiffness) of the smoothed penalty at depth g > 0 (mm; mN, uJ, mN/mm)."""
    g0 = SMOOTHING_DEPTH_MM
    if g < g0:
        return 0.5 * k * g * g / g0, k * g * g * g / (6.0 * g0), k * g / g0
    return k * (g - 0.5 * g0), 0.5 * k * (g * g - g0 * g + g0 * g0 / 3.0), k


@njit(cache=True, inline="always")
def _penetration(p, o, A, lo, hi, b, local, n, spheres):
    """Depth (> 0 inside) of point p in box b; fills its local coordinates and world normal.

    ``spheres[b]`` = (centre, radius^2) of the box's bounding sphere, for a cheap rejection.
    """
    d0 = p[0] - spheres[b, 0]
    d1 = p[1] - spheres[b, 1]
    d2 = p[2] - spheres[b, 2]
    if d0 * d0 + d1 * d1 + d2 * d2 > spheres[b, 3]:
        return 0.0
    for a in range(3):
        local[a] = (A[b, 0, a] * (p[0] - o[b, 0]) + A[b, 1, a] * (p[1] - o[b, 1])
                    + A[b, 2, a] * (p[2] - o[b, 2]))
    best = -np.inf
    axis = 0
    sign = 1.0
    for a in range(3):
        c = 0.5 * (lo[b, a] + hi[b, a])
        half = 0.5 * (hi[b, a] - lo[b, a])
        d = local[a] - c
        q = abs(d) - half
        if q >= 0.0:
            return 0.0
        if q > best:
            best = q
            axis = a
            sign = 1.0 if d >= 0.0 else -1.0
    for a in range(3):
        n[a] = sign * A[b, a, axis]
    return -best


@njit(cache=True, inline="always")
def _tangential_slip(local, start_local, i, b, axes, n):
    """World slip of point i on box b since the step's start, its normal part removed, mm."""
    s0 = local[0] - start_local[i, b, 0]
    s1 = local[1] - start_local[i, b, 1]
    s2 = local[2] - start_local[i, b, 2]
    w0 = axes[b, 0, 0] * s0 + axes[b, 0, 1] * s1 + axes[b, 0, 2] * s2
    w1 = axes[b, 1, 0] * s0 + axes[b, 1, 1] * s1 + axes[b, 1, 2] * s2
    w2 = axes[b, 2, 0] * s0 + axes[b, 2, 1] * s1 + axes[b, 2, 2] * s2
    sn = w0 * n[0] + w1 * n[1] + w2 * n[2]
    return w0 - sn * n[0], w1 - sn * n[1], w2 - sn * n[2]


@njit(cache=True)
def contact_forces(x, pnodes, pweights, origins, axes, lo, hi, spheres, k, mu_f, friction,
                   start_local, slip_eps, out, reaction):
    """out (N, 3) += contact forces; reaction (3,) = their sum; returns (energy uJ, max depth mm).

    ``friction``: add the regularised Coulomb force with the slip from ``start_local`` (P, B, 3),
    the points' local coordinates at the start of the step (in the boxes' frames then).
    ``spheres`` (B, 4): each box's bounding sphere (centre, radius^2).
    """
    n_points = pnodes.shape[0]
    n_boxes = origins.shape[0]
    p = np.empty(3)
    local = np.empty(3)
    n = np.empty(3)
    f = np.empty(3)
    energy = 0.0
    deepest = 0.0
    reaction[:] = 0.0
    for i in range(n_points):
        for a in range(3):
            p[a] = (pweights[i, 0] * x[pnodes[i, 0], a] + pweights[i, 1] * x[pnodes[i, 1], a]
                    + pweights[i, 2] * x[pnodes[i, 2], a])
        for b in range(n_boxes):
            g = _penetration(p, origins, axes, lo, hi, b, local, n, spheres)
            if g <= 0.0:
                continue
            deepest = max(deepest, g)
            fn, psi, _ = _penalty(g, k)
            energy += psi
            for a in range(3):
                f[a] = fn * n[a]
            if friction:
                w0, w1, w2 = _tangential_slip(local, start_local, i, b, axes, n)
                scale = mu_f * fn / np.sqrt(w0 * w0 + w1 * w1 + w2 * w2 + slip_eps * slip_eps)
                f[0] -= scale * w0
                f[1] -= scale * w1
                f[2] -= scale * w2
            for a in range(3):
                reaction[a] += f[a]
            for j in range(3):
                w = pweights[i, j]
                if w == 0.0:
                    continue
                node = pnodes[i, j]
                for a in range(3):
                    # the internal-force convention: out holds what the body must resist
                    out[node, a] -= w * f[a]
    return energy, deepest


@njit(cache=True)
def contact_tangent(x, pnodes, pweights, origins, axes, lo, hi, spheres, k, mu_f, friction,
                    start_local, slip_eps, slots, scale, data):
    """data (CSR) += scale sum (w_i w_j) (k n n^T [+ friction's positive part]) per point."""
    n_points = pnodes.shape[0]
    n_boxes = origins.shape[0]
    p = np.empty(3)
    local = np.empty(3)
    n = np.empty(3)
    K = np.empty((3, 3))
    ws = np.zeros(3)
    inv_r2 = 0.0
    for i in range(n_points):
        for a in range(3):
            p[a] = (pweights[i, 0] * x[pnodes[i, 0], a] + pweights[i, 1] * x[pnodes[i, 1], a]
                    + pweights[i, 2] * x[pnodes[i, 2], a])
        for b in range(n_boxes):
            g = _penetration(p, origins, axes, lo, hi, b, local, n, spheres)
            if g <= 0.0:
                continue
            fn, _, kn = _penalty(g, k)
            ct = 0.0
            if friction:
                w0, w1, w2 = _tangential_slip(local, start_local, i, b, axes, n)
                r2 = w0 * w0 + w1 * w1 + w2 * w2 + slip_eps * slip_eps
                ct = mu_f * fn / np.sqrt(r2)
                ws[0] = w0
                ws[1] = w1
                ws[2] = w2
                inv_r2 = 1.0 / r2
            for a in range(3):
                for c in range(3):
                    # d f_t / d s = mu f_n / r (P_t - s_t s_t^T / r^2), r^2 = |s_t|^2 + eps^2:
                    # stiff across the slip, soft along it once sliding
                    K[a, c] = (kn - ct) * n[a] * n[c] + (ct if a == c else 0.0)
                    if ct != 0.0:
                        K[a, c] -= ct * ws[a] * ws[c] * inv_r2
            for j1 in range(3):
                wa = pweights[i, j1]
                if wa == 0.0:
                    continue
                for j2 in range(3):
                    wb = pweights[i, j2]
                    if wb == 0.0:
                        continue
                    c0 = scale * wa * wb
                    for a in range(3):
                        for c in range(3):
                            slot = slots[i, j1, j2, a, c]
                            if slot >= 0:
                                data[slot] += c0 * K[a, c]


@njit(cache=True)
def local_coordinates(x, pnodes, pweights, origins, axes, out):
    """out (P, B, 3): every point's coordinates in every box's frame, mm."""
    p = np.empty(3)
    for i in range(pnodes.shape[0]):
        for a in range(3):
            p[a] = (pweights[i, 0] * x[pnodes[i, 0], a] + pweights[i, 1] * x[pnodes[i, 1], a]
                    + pweights[i, 2] * x[pnodes[i, 2], a])
        for b in range(origins.shape[0]):
            for a in range(3):
                out[i, b, a] = (axes[b, 0, a] * (p[0] - origins[b, 0])
                                + axes[b, 1, a] * (p[1] - origins[b, 1])
                                + axes[b, 2, a] * (p[2] - origins[b, 2]))


@njit(cache=True)
def point_slot_table(pnodes, pweights, local, indptr, indices, out):
    """CSR slot of every (point, node j1, node j2, dof a, dof c) entry (-1 dropped or unused)."""
    for i in range(pnodes.shape[0]):
        for j1 in range(3):
            for j2 in range(3):
                for a in range(3):
                    for c in range(3):
                        out[i, j1, j2, a, c] = -1
                        if pweights[i, j1] == 0.0 or pweights[i, j2] == 0.0:
                            continue
                        row = local[3 * pnodes[i, j1] + a]
                        col = local[3 * pnodes[i, j2] + c]
                        if row < 0 or col < 0:
                            continue
                        out[i, j1, j2, a, c] = csr_position(indptr, indices, row, col)


class PenaltyContact:
    """Penalty contact of a body's surface points with rigid boxes, with regularised friction.

    Attach it to a model (``model.contact = ...``): :class:`~softtripod.fem.model.FemModel` adds
    its forces, energy and tangent, the integrators its friction inside each time step.

    Parameters
    ----------
    point_nodes : array_like of int, shape (P, 3)
        Nodes of each contact point (repeat a node where a point has fewer than 3).
    point_weights : array_like, shape (P, 3)
        Their weights (each row sums to 1; 0 for the unused entries).
    stiffness_mN_mm : float
        Penalty stiffness k per point, mN/mm.
    friction : float
        Coulomb coefficient mu (>= 0; 0: frictionless).
    slip_velocity_mm_s : float
        Regularisation speed eps of the friction law, mm/s.
    """

    def __init__(self, point_nodes, point_weights, stiffness_mN_mm: float, friction: float = 0.0,
                 slip_velocity_mm_s: float = DEFAULT_SLIP_VELOCITY_MM_S) -> None:
        owner = type(self).__name__
        nodes = np.ascontiguousarray(point_nodes, dtype=np.int64)
        weights = np.ascontiguousarray(point_weights, dtype=float)
        if nodes.ndim != 2 or nodes.shape[1] != 3 or weights.shape != nodes.shape:
            raise ShapeError(f"The 'point_nodes' and 'point_weights' parameters of {owner} must "
                             f"both have shape (P, 3); got {nodes.shape} and {weights.shape}")
        if not np.allclose(weights.sum(axis=1), 1.0):
            raise ShapeError(f"The 'point_weights' rows of {owner} must sum to 1")
        self.point_nodes = nodes
        self.point_weights = weights
        self.stiffness = check_positive(stiffness_mN_mm, "stiffness_mN_mm", owner)
        self.friction = check_nonnegative(friction, "friction", owner)
        self.slip_velocity = check_positive(slip_velocity_mm_s, "slip_velocity_mm_s", owner)
        self._boxes = None
        self._start_boxes = None
        self._start_local = np.zeros((0, 0, 3))
        self._slip_eps = 0.0
        self._in_step = False
        #: Sum of the contact forces on the body at the last force evaluation, mN, (3,).
        self.reaction = np.zeros(3)
        #: Deepest penetration at the last force evaluation, mm.
        self.max_depth_mm = 0.0

    def set_boxes(self, origins, axes, lo, hi, start_origins=None, start_axes=None) -> None:
        """The obstacles now (and, for friction, at the start of the coming step; default now).

        Parameters
        ----------
        origins : array_like, shape (B, 3)
            Box frames' origins, mm.
        axes : array_like, shape (B, 3, 3)
            Their axes as columns (proper rotations).
        lo, hi : array_like, shape (B, 3)
            The boxes in their frames, mm (lo < hi).
        start_origins, start_axes : array_like, optional
            The frames at the start of the step.
        """
        o = np.ascontiguousarray(origins, dtype=float)
        A = np.ascontiguousarray(axes, dtype=float)
        lo = np.ascontiguousarray(lo, dtype=float)
        hi = np.ascontiguousarray(hi, dtype=float)
        b = o.shape[0]
        if o.shape != (b, 3) or A.shape != (b, 3, 3) or lo.shape != (b, 3) or hi.shape != (b, 3):
            raise ShapeError("set_boxes: origins (B, 3), axes (B, 3, 3), lo and hi (B, 3)")
        if np.any(hi <= lo):
            raise ShapeError("set_boxes: every box needs lo < hi")
        self._boxes = (o, A, lo, hi)
        centre = o + np.einsum("bij,bj->bi", A, 0.5 * (lo + hi))
        radius2 = np.sum((0.5 * (hi - lo)) ** 2, axis=1) * (1.0 + 1e-9) + 1e-9
        self._spheres = np.ascontiguousarray(np.column_stack([centre, radius2]))
        if start_origins is None:
            self._start_boxes = (o, A)
        else:
            self._start_boxes = (np.ascontiguousarray(start_origins, dtype=float),
                                 np.ascontiguousarray(start_axes, dtype=float))

    def begin_step(self, x_start: np.ndarray, dt: float) -> None:
        """Record the points' positions in the boxes' start frames (the friction's reference)."""
        if self._boxes is None:
            raise ShapeError(f"{type(self).__name__}: set_boxes() was not called")
        o, A = self._start_boxes
        self._start_local = np.empty((self.point_nodes.shape[0], o.shape[0], 3))
        local_coordinates(np.ascontiguousarray(x_start), self.point_nodes, self.point_weights,
                          o, A, self._start_local)
        self._slip_eps = self.slip_velocity * float(dt)
        self._in_step = self.friction > 0.0

    def end_step(self) -> None:
        """Leave the time step: forces are frictionless again (static solves)."""
        self._in_step = False

    def add_forces(self, x: np.ndarray, out: np.ndarray, friction: bool = False) -> float:
        """out (N, 3) += the contact's share of the internal force; returns its energy, uJ."""
        o, A, lo, hi = self._boxes
        energy, self.max_depth_mm = contact_forces(
            x, self.point_nodes, self.point_weights, o, A, lo, hi, self._spheres, self.stiffness,
            self.friction, bool(friction and self._in_step), self._start_local, self._slip_eps,
            out, self.reaction)
        return energy

    def add_tangent(self, x: np.ndarray, pattern, scale: float, data: np.ndarray,
                    friction: bool = False) -> None:
        """data (CSR of ``pattern``) += scale x the contact's tangent."""
        if pattern.contact_slots is None:
            pattern.contact_slots = np.empty((self.point_nodes.shape[0], 3, 3, 3, 3),
                                             dtype=np.int64)
            point_slot_table(self.point_nodes, self.point_weights, pattern.local,
                             pattern.indptr.astype(np.int64), pattern.indices.astype(np.int64),
                             pattern.contact_slots)
        o, A, lo, hi = self._boxes
        contact_tangent(x, self.point_nodes, self.point_weights, o, A, lo, hi, self._spheres,
                        self.stiffness, self.friction, bool(friction and self._in_step),
                        self._start_local, self._slip_eps, pattern.contact_slots, float(scale),
                        data)

    def depths(self, x) -> np.ndarray:
        """Largest penetration (mm, >= 0) of every contact point into any box, shape (P,)."""
        o, A, lo, hi = self._boxes
        local = np.empty((self.point_nodes.shape[0], o.shape[0], 3))
        local_coordinates(np.ascontiguousarray(x, dtype=float), self.point_nodes,
                          self.point_weights, o, A, local)
        centre = 0.5 * (lo + hi)
        half = 0.5 * (hi - lo)
        q = np.abs(local - centre[None]) - half[None]
        depth = np.where((q < 0).all(axis=2), -q.max(axis=2), 0.0)
        return depth.max(axis=1)


def surface_points(faces: np.ndarray, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Contact points of a surface: its nodes, edge midpoints and face centroids.

    Parameters
    ----------
    faces : ndarray of int, shape (F, 3)
        The surface's triangles.
    nodes : ndarray of int
        The surface's nodes that take part.

    Returns
    -------
    (point_nodes (P, 3), point_weights (P, 3))
    """
    edges = np.unique(np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    pn = np.concatenate([np.repeat(np.asarray(nodes)[:, None], 3, axis=1),
                         np.column_stack([edges, edges[:, :1]]), faces]).astype(np.int64)
    pw = np.concatenate([np.tile([1.0, 0.0, 0.0], (len(nodes), 1)),
                         np.tile([0.5, 0.5, 0.0], (len(edges), 1)),
                         np.full((len(faces), 3), 1.0 / 3.0)])
    return pn, pw


class TripodContact(PenaltyContact):
    """The kit's contact: the silicone's free surface against the servo bodies, arms and base.

    The rigid parts are the boxes of :mod:`softtripod.fem.contact` (SOFA's STL files): per servo
    the body's four boxes (fixed), the arm's fork plates, horn and clamp jaws (turning with the
    servo angle), and the base plate's top face (a box below y = -17.53 mm). The contact points
    are those :class:`~softtripod.fem.contact.SiliconeSurface` samples (free boundary nodes, and
    the midpoints of the edges and centroids of the faces between them), so the penetration that
    :func:`~softtripod.fem.contact.clearance` reports is the one the penalty acts on.

    Parameters
    ----------
    tripod : Tripod
        The robot.
    stiffness_mN_mm : float
        Penalty stiffness per point, mN/mm.
    friction : float
        Coulomb coefficient.
    """

    def __init__(self, tripod, stiffness_mN_mm: float, friction: float) -> None:
        from .contact import SiliconeSurface
        surface = SiliconeSurface(tripod)
        pn, pw = surface_points(surface.faces, surface.nodes)
        super().__init__(pn, pw, stiffness_mN_mm, friction)
        self.tripod = tripod
        self._setup_boxes()
        self.set_angles(np.zeros(3))

    def _setup_boxes(self) -> None:
        """The boxes (fixed) and, per arm, the body frame and what turns the arm's frame."""
        from .contact import (BASE_TOP_Y_MM, CLAMP_JAWS_BOX_MM, SERVO_ARM_BOXES_MM,
                              SERVO_BODY_BOXES_MM, servo_frame)
        g = self.tripod.geometry
        body_boxes = list(SERVO_BODY_BOXES_MM.values())
        arm_boxes = list(SERVO_ARM_BOXES_MM.values()) + [CLAMP_JAWS_BOX_MM]
        lo, hi, origins, axes = [], [], [], []
        self._arm_rows, self._arm_K, self._arm_axes0 = [], [], []
        for k in range(3):
            body_o, body_a = servo_frame(g, k)
            for box in body_boxes:
                origins.append(body_o)
                axes.append(body_a)
                lo.append([b[0] for b in box])
                hi.append([b[1] for b in box])
            start = len(origins)
            for box in arm_boxes:
                origins.append(body_o)  # the arm turns about the body frame's origin, on its x
                axes.append(body_a)
                lo.append([b[0] for b in box])
                hi.append([b[1] for b in box])
            self._arm_rows.append(slice(start, len(origins)))
            a = g.tangential(k)
            self._arm_K.append(np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]],
                                         [-a[1], a[0], 0.0]]))
            self._arm_axes0.append(body_a)
        origins.append(np.zeros(3))
        axes.append(np.eye(3))
        lo.append([-1e4, BASE_TOP_Y_MM - 100.0, -1e4])
        hi.append([1e4, BASE_TOP_Y_MM, 1e4])
        self._origins = np.array(origins)
        self._axes0 = np.array(axes)
        self._lo = np.array(lo, float)
        self._hi = np.array(hi, float)
        self._rest = g.rest_angle_rad

    def _axes(self, u) -> np.ndarray:
        """Every box's axes at servo angles u (rad): the arms' turned about their servo axes."""
        axes = self._axes0.copy()
        for k in range(3):
            angle = self._rest + float(u[k])
            K = self._arm_K[k]
            R = np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)
            axes[self._arm_rows[k]] = R @ self._arm_axes0[k]
        return axes

    def set_angles(self, u, u_start=None) -> None:
        """Place the arms at servo angles ``u`` (rad; friction's start frames at ``u_start``)."""
        axes = self._axes(u)
        if u_start is None:
            self.set_boxes(self._origins, axes, self._lo, self._hi)
        else:
            self.set_boxes(self._origins, axes, self._lo, self._hi, self._origins,
                           self._axes(u_start))
