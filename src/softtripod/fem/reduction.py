"""Reduced-order model of the FEM tripod: POD basis of the free nodes, ECSW hyper-reduction.

The full model (:class:`~softtripod.fem.tripod.Tripod`) is M x'' + D(x) x' + f_int(x) = f_g + f_ext
with the clamp nodes Dirichlet, at ``Tripod.fixed_positions(u)``. The reduced model keeps that
split:

- **Lifting (the servo input).** The clamp nodes are set exactly by the servo kinematics,
  x_c = c'_k + R(rest + u_k)(X - c_k): a nonlinear lifting that keeps the input exact whatever the
  rotation (the clamps turn by up to 114 deg across the range; a linear static-mode lifting
  u -> x_f would be exact only to first order about the rest pose, and its error grows as
  1 - cos u). Only the free nodes are reduced,

  .. math:: x_f = \\bar x_f + V q,

  with \\bar x the assembled rest pose and V (orthonormal columns) the POD basis of the free
  nodes' displacements from it. The clamps' motion reaches the free nodes through the elements
  that touch them, as in the full model.
- **POD.** V are the first r left singular vectors of the snapshot matrix
  [x_f(t_j) - \\bar x_f], r the smallest with 1 - sum_{i<=r} s_i^2 / sum s_i^2 <= eps (the
  energy criterion).
- **Galerkin projection.** V^T M V q'' + V^T D v + V^T f_int(x) = V^T (f_g + f_ext), integrated by
  the FEM plant's implicit Euler (same residual, projected; the same control grid).
- **ECSW** (energy-conserving sampling and weighting, Farhat et al. 2014): the projected
  internal force is replaced by a weighted sum over a few elements,
  V^T f_int ~ sum_{e in S} w_e V_e^T f_e, w_e >= 0, the weights from the non-negative least
  squares fit of the training snapshots' projected forces (sparse greedy NNLS, each subproblem
  by ``scipy.optimize.nnls``). Each sampled element keeps its own energy, so the reduced force
  is the gradient of sum_e w_e W_e(q) (a weighted strain energy: the reduced tangent is symmetric
  and the reduced system stays conservative without damping, and dissipative with it), which
  DEIM (an oblique interpolation of the force vector) does not keep. The damping
  beta K_w v uses the same elements and weights.

Units: mm, kg, s, rad; forces mN; energies uJ.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import numpy as np

from .._validation import as_vector, check_positive
from ..errors import ConfigError, DataFileError, SimulationDiverged
from . import reduced_kernels as rk
from .tripod import CONTINUATION_RAD, Tripod, continuation

__all__ = ["ReductionSettings", "ReducedTripodModel", "pod_basis", "enrich_basis", "ecsw_weights",
           "REDUCTION_FORMAT"]


def _require_standard(tripod) -> None:
    """The reduced kernels share the standard element loop: no nodal pressure, no contact."""
    if getattr(tripod, "formulation", "standard") != "standard" or getattr(tripod, "contact",
                                                                         False):
        raise ConfigError("The reduced model supports the standard formulation without contact "
                          "only (the full FEM plant has formulation = 'nodal-pressure' and "
                          "contact = true)")


#: Version of the reduced model's file format and training (part of the cache key).
REDUCTION_FORMAT = 2
#: Singular value below which a perturbation direction missing from the POD basis is dropped.
PERTURBATION_CUTOFF = 1e-3


@dataclasses.dataclass(frozen=True)
class ReductionSettings:
    """How the reduced model is trained.

    Parameters
    ----------
    energy_tolerance : float
        POD energy criterion eps: the discarded fraction of the snapshots' squared singular values.
    max_modes : int
        Upper bound on the basis size r.
    ecsw_tolerance : float
        Relative residual of the ECSW fit, |G w - b| / |b| over the training snapshots.
    ecsw_snapshots : int
        Snapshots (evenly spread over the training runs) used by the ECSW fit.
    snapshot_every : int
        Keep every n-th control step of the training runs as a POD snapshot.
    perturbation_modes : bool
        Append the training perturbations' own displacements (pushes, added masses) to the POD
        basis (:func:`enrich_basis`). Their energy is small beside the arms' motion, so the
        energy criterion alone drops most of them.
    """

    energy_tolerance: float = 1e-5
    max_modes: int = 40
    ecsw_tolerance: float = 1e-2
    ecsw_snapshots: int = 240
    snapshot_every: int = 2
    perturbation_modes: bool = True

    def __post_init__(self):
        owner = "ReductionSettings"
        if not 0.0 < self.energy_tolerance < 1.0:
            raise ConfigError(f"The 'energy_tolerance' parameter of {owner} must be in (0, 1); "
                              f"got {self.energy_tolerance!r}")
        if not 0.0 < self.ecsw_tolerance < 1.0:
            raise ConfigError(f"The 'ecsw_tolerance' parameter of {owner} must be in (0, 1); "
                              f"got {self.ecsw_tolerance!r}")
        if not isinstance(self.perturbation_modes, bool):
            raise ConfigError(f"The 'perturbation_modes' parameter of {owner} must be a boolean; "
                              f"got {self.perturbation_modes!r}")
        for name in ("max_modes", "ecsw_snapshots", "snapshot_every"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ConfigError(f"The '{name}' parameter of {owner} must be an integer >= 1; "
                                  f"got {value!r}")


def pod_basis(snapshots: np.ndarray, energy_tolerance: float, max_modes: int):
    """POD basis of displacement snapshots by the energy criterion.

    Parameters
    ----------
    snapshots : ndarray, shape (n_dofs, n_snapshots)
        Displacements from the rest pose, mm.
    energy_tolerance : float
        eps: keep the smallest r with 1 - sum_{i <= r} s_i^2 / sum_i s_i^2 <= eps.
    max_modes : int
        Largest r.

    Returns
    -------
    V : ndarray, shape (n_dofs, r)
        Orthonormal columns, dimensionless.
    singular_values : ndarray
        All singular values s_i, mm.
    """
    U, s, _ = np.linalg.svd(np.asarray(snapshots, float), full_matrices=False)
    energy = np.cumsum(s ** 2)
    left = 1.0 - energy / energy[-1]
    r = int(np.searchsorted(-left, -energy_tolerance) + 1)
    r = max(1, min(r, max_modes, s.size))
    return np.ascontiguousarray(U[:, :r]), s


def enrich_basis(V: np.ndarray, shapes: np.ndarray, cutoff: float = PERTURBATION_CUTOFF):
    """Orthonormal V_+ = [V, W]: the directions of ``shapes`` that V misses, appended.

    Each shape is scaled to unit norm and projected out of span(V); W holds the left singular
    vectors of these residuals with singular value at least ``cutoff`` (a direction below it
    carries less than that fraction of any one shape). V's columns are kept as they are.

    Parameters
    ----------
    V : ndarray, shape (n_dofs, r)
        Orthonormal basis.
    shapes : ndarray, shape (n_dofs, m)
        Displacements to represent, mm (zero columns are ignored).

    Returns
    -------
    ndarray, shape (n_dofs, r + k)
        Orthonormal columns, dimensionless.
    """
    shapes = np.asarray(shapes, float)
    norms = np.linalg.norm(shapes, axis=0)
    shapes = shapes[:, norms > 0.0] / norms[norms > 0.0]
    if shapes.shape[1] == 0:
        return V
    residual = shapes - V @ (V.T @ shapes)
    U, s, _ = np.linalg.svd(residual, full_matrices=False)
    W = U[:, s >= cutoff]
    W -= V @ (V.T @ W)  # once more against round-off, then orthonormal
    W, _ = np.linalg.qr(W)
    return np.ascontiguousarray(np.hstack([V, W]))


def ecsw_weights(G: np.ndarray, b: np.ndarray, tolerance: float, candidates=None,
                 batch_fraction: float = 0.1):
    """Sparse non-negative weights w with |G w - b| <= tolerance |b| (ECSW), greedy NNLS.

    Lawson and Hanson's active-set idea, stopped at the tolerance instead of the optimum: the
    elements whose columns correlate best with the residual join the set (a tenth of its size
    at a time, at least one), ``scipy.optimize.nnls`` solves the subproblem on the set, elements
    with zero weight leave it, until the relative residual is below the tolerance.

    Parameters
    ----------
    G : ndarray, shape (n_rows, n_elements)
        Column e: element e's contributions (projected forces of every training snapshot).
    b : ndarray, shape (n_rows,)
        The totals sum_e G[:, e] (w = 1 fits exactly).
    tolerance : float
        Relative residual to reach.
    candidates : array_like of int, optional
        Elements allowed in the set (default all).
    batch_fraction : float
        Elements added per outer iteration, as a fraction of the set's size (at least one).

    Returns
    -------
    indices : ndarray of int
        Sampled elements (sorted).
    weights : ndarray
        Their weights (> 0).
    residual : float
        The relative residual reached.
    """
    from scipy.optimize import nnls

    G = np.asarray(G, float)
    b = np.asarray(b, float)
    n = G.shape[1]
    allowed = np.zeros(n, dtype=bool)
    allowed[np.arange(n) if candidates is None else np.asarray(candidates, int)] = True
    norms = np.linalg.norm(G, axis=0)
    norms[norms == 0.0] = 1.0
    bnorm = float(np.linalg.norm(b))
    chosen = np.zeros(0, dtype=int)
    w = np.zeros(0)
    residual = b.copy()
    rel = 1.0
    for _ in range(4 * n):
        rel = float(np.linalg.norm(residual)) / bnorm
        if rel <= tolerance:
            break
        score = (G.T @ residual) / norms
        score[~allowed] = -np.inf
        score[chosen] = -np.inf
        k = max(1, int(batch_fraction * chosen.size))
        best = np.argsort(score)[::-1][:k]
        best = best[score[best] > 0.0]
        if best.size == 0:
            break
        chosen = np.concatenate([chosen, best])
        w, _ = nnls(G[:, chosen], b, maxiter=50 * max(chosen.size, 10))
        keep = w > 0.0
        chosen, w = chosen[keep], w[keep]
        residual = b - G[:, chosen] @ w
    order = np.argsort(chosen)
    return chosen[order], w[order], rel


class ReducedTripodModel:
    """A reduced-order tripod: POD basis of the free nodes, ECSW elements and weights.

    Build it with :meth:`train` (from full-FEM snapshots) or :meth:`load` it; the plant
    (:class:`softtripod.simulation.reduced_plant.ReducedTripodPlant`) integrates it.

    Attributes
    ----------
    tripod : Tripod
        The full model it reduces (mesh, clamp kinematics, markers, leg regions).
    V : ndarray, shape (n_free, 3, r)
        Basis rows of the free nodes (in ``tripod.free_mask`` order), orthonormal as (3 n_free, r).
    xbar : ndarray, shape (N, 3)
        Rest pose the displacements are taken from, mm.
    elements, weights : ndarray
        Sampled elements and their ECSW weights.
    q_rest : ndarray, shape (r,)
        Reduced coordinates of the reduced model's own rest equilibrium (u = 0), mm.
    info : dict
        Training figures (singular values, residuals, times, counts).
    """

    def __init__(self, tripod: Tripod, V: np.ndarray, xbar: np.ndarray, elements: np.ndarray,
                 weights: np.ndarray, q_rest: np.ndarray | None = None, info: dict | None = None):
        self.tripod = tripod
        self.V = np.ascontiguousarray(V, dtype=float)
        self.xbar = np.ascontiguousarray(xbar, dtype=float)
        self.elements = np.asarray(elements, dtype=np.int64)
        self.weights = np.asarray(weights, dtype=float)
        self.info = dict(info or {})
        self.free_nodes = np.flatnonzero(tripod.free_mask)
        self._free_index = np.full(tripod.n_nodes, -1, dtype=np.int64)
        self._free_index[self.free_nodes] = np.arange(self.free_nodes.size)
        _require_standard(tripod)
        self._model = tripod.build_model()
        self._setup_online()
        self.q_rest = (self.static_solve(np.zeros(3), np.zeros(self.r)) if q_rest is None
                       else np.asarray(q_rest, float))

    # --- sizes ---------------------------------------------------------------------------
    @property
    def r(self) -> int:
        """Basis size."""
        return self.V.shape[2]

    @property
    def n_sampled(self) -> int:
        """Number of sampled (ECSW) elements."""
        return self.elements.size

    @property
    def law_id(self) -> int:
        """0 co-rotational, 1 Neo-Hookean."""
        return int(self._model._law)

    # --- online data -----------------------------------------------------------------------
    def _setup_online(self) -> None:
        tripod, model = self.tripod, self._model
        tets = model._tets[self.elements]
        # The sampled elements' nodes first (all a residual needs), then the rest of the top piece.
        element_nodes = np.unique(tets)
        nodes = np.concatenate([element_nodes, np.setdiff1d(tripod.top_nodes, element_nodes)])
        self.local_nodes = nodes
        self.n_element_nodes = int(element_nodes.size)
        local = np.full(tripod.n_nodes, -1, dtype=np.int64)
        local[nodes] = np.arange(nodes.size)
        self.s_tets = np.ascontiguousarray(local[tets])
        self.s_grads = np.ascontiguousarray(model._grads[self.elements])
        self.s_vol = np.ascontiguousarray(model._vol[self.elements])
        self.s_mu = np.ascontiguousarray(model._mu[self.elements])
        self.s_lam = np.ascontiguousarray(model._lam[self.elements])
        kind = np.full(nodes.size, -1, dtype=np.int64)
        offset = np.zeros((nodes.size, 3))
        for k, arm in enumerate(tripod.arm_nodes):
            pos = np.flatnonzero(np.isin(nodes, arm))
            kind[pos] = k
            offset[pos] = tripod.mesh.nodes[nodes[pos]] - tripod._arm_centre[k]
        self.kind = kind
        self.offset = offset
        self.origin = np.array([tripod._arm_centre[k] + tripod._arm_inwards[k] for k in range(3)])
        self.K = np.array(tripod._arm_K)
        self.K2 = np.array(tripod._arm_K2)
        self.rest_angle = float(tripod.geometry.rest_angle_rad)
        Vloc = np.zeros((nodes.size, 3, self.r))
        free = kind < 0
        Vloc[free] = self.V[self._free_index[nodes[free]]]
        self.V_local = Vloc
        self.base_local = np.ascontiguousarray(self.xbar[nodes])
        self.top_local = np.ascontiguousarray(local[tripod.top_nodes])
        Vflat = self.V.reshape(-1, self.r)
        masses = model.nodal_masses()[self.free_nodes]
        self.Mr = (Vflat.T * np.repeat(masses, 3)) @ Vflat
        weight = (masses[:, None] * model.gravity_mm_s2[None, :]).reshape(-1)
        self.gravity_r = Vflat.T @ weight

    def local_positions(self, q, u) -> np.ndarray:
        """Positions (n_local, 3) of the local nodes (sampled elements' and top piece's), mm."""
        out = np.empty((self.local_nodes.size, 3))
        rk.local_positions(np.ascontiguousarray(q, float), np.ascontiguousarray(u, float),
                           self.local_nodes.size, self.kind, self.base_local, self.V_local,
                           self.offset, self.origin, self.K, self.K2, self.rest_angle, out)
        return out

    def full_positions(self, q, u) -> np.ndarray:
        """All node positions (N, 3), mm: xbar + V q on the free nodes, the clamps at u."""
        x = np.array(self.xbar)
        x[self.free_nodes] += self.V @ np.asarray(q, float)
        x[self.tripod.fixed_nodes] = self.tripod.fixed_positions(u)
        return x

    def project(self, x) -> np.ndarray:
        """Reduced coordinates q = V^T (x_f - xbar_f) of node positions x (N, 3), mm."""
        d = (np.asarray(x, float)[self.free_nodes] - self.xbar[self.free_nodes]).reshape(-1)
        return self.V.reshape(-1, self.r).T @ d

    def region_projection(self, nodes) -> np.ndarray:
        """V rows of free nodes ``nodes`` (global ids), shape (len(nodes), 3, r)."""
        idx = self._free_index[np.asarray(nodes)]
        if np.any(idx < 0):
            raise ConfigError("a perturbation region of the reduced tripod holds clamp nodes")
        return self.V[idx]

    # --- forces ----------------------------------------------------------------------------
    def forces(self, q, u) -> tuple[np.ndarray, float]:
        """Hyper-reduced internal force sum_e w_e V_e^T f_e (r,), mN, and its weighted energy, uJ."""
        x = self.local_positions(q, u)
        out = np.zeros(self.r)
        energy, inverted = rk.reduced_forces(self.law_id, x, x, 0.0, np.zeros((1, 3, 3)),
                                             self.s_tets, self.s_grads, self.s_vol, self.s_mu,
                                             self.s_lam, self.weights, self.kind, self.V_local,
                                             out, np.zeros((1, 3, 3)))
        if inverted:
            raise SimulationDiverged(f"ReducedTripodModel: {inverted} inverted sampled element(s)")
        return out, float(energy)

    def tangent(self, q, u) -> np.ndarray:
        """Hyper-reduced tangent stiffness sum_e w_e V_e^T K_e V_e, mN/mm, (r, r)."""
        x = self.local_positions(q, u)
        out = np.zeros((self.r, self.r))
        inverted = rk.reduced_tangent(self.law_id, x, np.zeros((1, 3, 3)), self.s_tets,
                                      self.s_grads, self.s_vol, self.s_mu, self.s_lam,
                                      self.weights, self.kind, self.V_local, 1.0, 0.0, out)
        if inverted:
            raise SimulationDiverged(f"ReducedTripodModel: {inverted} inverted sampled element(s)")
        return 0.5 * (out + out.T)

    def element_rotations(self, q, u) -> np.ndarray:
        """Polar rotations (n_sampled, 3, 3) of the sampled elements at (q, u)."""
        x = self.local_positions(q, u)
        rot = np.empty((self.n_sampled, 3, 3))
        rk.reduced_forces(self.law_id, x, x, 0.0, np.zeros((1, 3, 3)), self.s_tets, self.s_grads,
                          self.s_vol, self.s_mu, self.s_lam, self.weights, self.kind,
                          self.V_local, np.zeros(self.r), rot)
        return rot

    def static_solve(self, u, q0, load=None, tol_mm: float = 1e-7,
                     max_iterations: int = 50) -> np.ndarray:
        """Reduced static equilibrium f~(q, u) = load (default gravity) by Newton with line search.

        Parameters
        ----------
        u : array_like, shape (3,)
            Servo angles, rad.
        q0 : array_like, shape (r,)
            Starting point, mm.
        load : array_like, shape (r,), optional
            Reduced external load, mN (default V^T f_g).

        Raises
        ------
        SimulationDiverged
            No convergence.
        """
        u = np.asarray(u, float)
        q = np.array(q0, float)
        load = self.gravity_r if load is None else np.asarray(load, float)
        f, _ = self.forces(q, u)
        res = f - load
        for _ in range(max_iterations):
            K = self.tangent(q, u)
            try:
                dq = -np.linalg.solve(K, res)
            except np.linalg.LinAlgError as exc:
                raise SimulationDiverged(f"ReducedTripodModel: singular tangent ({exc})") from exc
            step = 1.0
            base = float(np.linalg.norm(res))
            while True:
                trial = q + step * dq
                try:
                    f, _ = self.forces(trial, u)
                    new = f - load
                    ok = float(np.linalg.norm(new)) < (1.0 - 1e-4 * step) * base or \
                        step * float(np.linalg.norm(dq)) <= tol_mm
                except SimulationDiverged:
                    ok = False
                if ok:
                    break
                step *= 0.5
                if step < 1.0 / 256.0:
                    raise SimulationDiverged("ReducedTripodModel: static line search failed")
            q, res = trial, new
            if step * float(np.linalg.norm(dq)) <= tol_mm:
                return q
        raise SimulationDiverged(f"ReducedTripodModel: static Newton did not converge in "
                                 f"{max_iterations} iterations")

    def static_pose(self, u, load=None, increment_rad: float = CONTINUATION_RAD) -> np.ndarray:
        """Reduced static equilibrium at servo angles u (rad), by continuation from the rest.

        As :meth:`Tripod.static_pose`: increments of at most ``increment_rad``, halved (up to 6
        times) where Newton fails. Returns q, mm, shape (r,).
        """
        u = as_vector(u, "u", "ReducedTripodModel.static_pose", size=3)
        increment = check_positive(increment_rad, "increment_rad", "ReducedTripodModel.static_pose")
        q = self.q_rest.copy()
        if load is not None:
            q = self.static_solve(np.zeros(3), q, load)
        return continuation(lambda v, start: self.static_solve(v, start, load), np.zeros(3), u, q,
                            increment)

    # --- training --------------------------------------------------------------------------
    @classmethod
    def train(cls, tripod: Tripod, positions: np.ndarray, angles: np.ndarray,
              settings: ReductionSettings | None = None, progress=None,
              perturbations: np.ndarray | None = None) -> "ReducedTripodModel":
        """POD (enriched with the perturbations' displacements) and ECSW from full-FEM snapshots.

        Parameters
        ----------
        tripod : Tripod
            The full model.
        positions : ndarray, shape (n_snapshots, N, 3)
            Node positions of the snapshots, mm (the clamps at ``tripod.fixed_positions(u)``).
        angles : ndarray, shape (n_snapshots, 3)
            Their servo angles, rad.
        settings : ReductionSettings, optional
            Tolerances.
        progress : callable(str), optional
            Told each stage's name.
        perturbations : ndarray, shape (m, N, 3), optional
            Displacements caused by the training perturbations alone (a loaded snapshot minus
            the unloaded one at the same servo angles), mm; with
            ``settings.perturbation_modes`` the directions the POD basis misses are appended
            (:func:`enrich_basis`).
        """
        import time

        settings = ReductionSettings() if settings is None else settings
        tell = progress or (lambda stage: None)
        xbar = tripod.assembled_pose()
        free = np.flatnonzero(tripod.free_mask)
        positions = np.asarray(positions, float)
        angles = np.asarray(angles, float)
        tic = time.perf_counter()
        tell("POD")
        D = (positions[:, free] - xbar[free]).reshape(positions.shape[0], -1).T
        V, s = pod_basis(D, settings.energy_tolerance, settings.max_modes)
        r_pod = V.shape[1]
        if settings.perturbation_modes and perturbations is not None and len(perturbations):
            shapes = np.asarray(perturbations, float)[:, free].reshape(len(perturbations), -1).T
            V = enrich_basis(V, shapes)
        r = V.shape[1]
        V3 = V.reshape(free.size, 3, r)
        t_pod = time.perf_counter() - tic
        tell("ECSW")
        tic = time.perf_counter()
        _require_standard(tripod)
        model = tripod.build_model()
        free_index = np.full(tripod.n_nodes, -1, dtype=np.int64)
        free_index[free] = np.arange(free.size)
        # The element loop's projected target: every node's basis rows (zero for the clamps).
        kind = np.where(free_index >= 0, -1, 0).astype(np.int64)
        V_nodes = np.zeros((tripod.n_nodes, 3, r))
        V_nodes[free] = V3
        pick = np.unique(np.linspace(0, positions.shape[0] - 1,
                                     min(settings.ecsw_snapshots, positions.shape[0])).astype(int))
        m = model.mesh.n_elements
        G = np.empty((pick.size * r, m))
        block = np.empty((m, r))
        skipped = 0
        row = 0
        for j in pick:
            q = V.T @ D[:, j]
            x = np.array(xbar)
            x[free] += (V @ q).reshape(-1, 3)
            x[tripod.fixed_nodes] = tripod.fixed_positions(angles[j])
            inverted = rk.element_projected_forces(model._law, x, model._tets, model._grads,
                                                   model._vol, model._mu, model._lam, kind,
                                                   V_nodes, block)
            if inverted:
                # The basis cannot represent this snapshot (too few modes): it is left out.
                skipped += 1
                continue
            total = block.sum(axis=0)
            scale = 1.0 / max(float(np.linalg.norm(total)), 1e-12)
            G[row * r:(row + 1) * r] = block.T * scale
            row += 1
        if row == 0:
            raise SimulationDiverged("ReducedTripodModel.train: every projected snapshot inverts "
                                     "elements; raise max_modes or lower energy_tolerance")
        G = G[:row * r]
        b = G.sum(axis=1)
        candidates = np.flatnonzero((free_index[model._tets] >= 0).any(axis=1))
        elements, weights, residual = ecsw_weights(G, b, settings.ecsw_tolerance, candidates)
        t_ecsw = time.perf_counter() - tic
        energy = np.cumsum(s ** 2) / np.sum(s ** 2)
        info = {"singular_values": s.tolist(), "captured_energy": float(energy[r_pod - 1]),
                "pod_modes": int(r_pod), "perturbation_modes": int(r - r_pod),
                "ecsw_residual": residual, "ecsw_rows": int(G.shape[0]),
                "n_snapshots": int(positions.shape[0]), "n_ecsw_snapshots": int(row),
                "n_ecsw_skipped": int(skipped),
                "n_candidates": int(candidates.size), "pod_s": t_pod, "ecsw_s": t_ecsw,
                "settings": dataclasses.asdict(settings)}
        tell("rest equilibrium")
        return cls(tripod, V3, xbar, elements, weights, info=info)

    # --- files -----------------------------------------------------------------------------
    def save(self, path) -> None:
        """Write the model to ``path`` (.npz; the tripod's parameters in its metadata)."""
        path = Path(path)
        meta = {"format": REDUCTION_FORMAT, "tripod": tripod_key(self.tripod), "info": self.info}
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
        np.savez(tmp, V=self.V, xbar=self.xbar, elements=self.elements, weights=self.weights,
                 q_rest=self.q_rest, meta=np.array(json.dumps(meta)))
        tmp.replace(path)

    @classmethod
    def load(cls, path, tripod: Tripod) -> "ReducedTripodModel":
        """Read a model written by :meth:`save` for ``tripod`` (checked against its parameters).

        Raises
        ------
        DataFileError
            Unreadable file, another format or another tripod.
        """
        try:
            with np.load(path) as data:
                meta = json.loads(str(data["meta"]))
                arrays = {k: np.array(data[k]) for k in ("V", "xbar", "elements", "weights",
                                                         "q_rest")}
        except (OSError, KeyError, ValueError) as exc:
            raise DataFileError(f"{path}: not a reduced tripod model ({exc})") from exc
        if meta.get("format") != REDUCTION_FORMAT:
            raise DataFileError(f"{path}: reduced model format {meta.get('format')!r}, "
                                f"expected {REDUCTION_FORMAT}")
        if meta.get("tripod") != tripod_key(tripod):
            raise DataFileError(f"{path}: the reduced model was built for another tripod "
                                f"(mesh, material or geometry)")
        if arrays["V"].shape[0] != int(tripod.free_mask.sum()):
            raise DataFileError(f"{path}: basis of {arrays['V'].shape[0]} nodes for a mesh with "
                                f"{int(tripod.free_mask.sum())} free nodes")
        return cls(tripod, arrays["V"], arrays["xbar"], arrays["elements"], arrays["weights"],
                   arrays["q_rest"], meta.get("info"))


def tripod_key(tripod: Tripod) -> str:
    """Hash of what a reduced model depends on: mesh, material, damping, geometry, format."""
    mesh = tripod.mesh
    digest = hashlib.sha256()
    for array in (mesh.nodes, mesh.tets, mesh.region):
        digest.update(np.ascontiguousarray(array).tobytes())
    payload = json.dumps({"mesh": digest.hexdigest(), "level": tripod.level,
                          "geometry": tripod.geometry.cache_key(),
                          "material": tripod.material_key(),
                          "damping": [tripod.rayleigh_mass, tripod.rayleigh_stiffness],
                          "format": REDUCTION_FORMAT}, sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:20]
