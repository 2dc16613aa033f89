"""The FEM model of an elastic body: mass, internal forces, tangent stiffness, damping and gravity.

It provides the terms of the paper's model (1)/(11),
M(q) q'' + D(q, q') q' + K(q) q = H^T u + H_F F_d, in the form

.. math:: M \\ddot x + D(x) \\dot x + f_{int}(x) = f_{ext} + f_g,

with x the (N, 3) node positions (mm), f_int the gradient of the stored elastic energy (mN),
K(x) = d f_int / d x its tangent, D(x) = alpha M + beta K_w(x) Rayleigh damping and f_g the weight
of the nodal masses. DOFs are ordered node-major (x0, y0, z0, x1, ...); matrices are scipy CSR.

Three stiffness matrices are available: the exact tangent K(x) (the derivative of f_int, which may be
indefinite under compression) and the warped stiffness K_w(x) = R K0 R^T, element by element (the
rest stiffness K0 co-rotated by the element's rotation R from the polar decomposition of F), which
is symmetric positive semi-definite, equals K(x) at rest and under rigid motions, and is what SOFA's
co-rotational tetrahedra use; and the projected stiffness K_p(x), the co-rotational tangent with
its negative modes removed, the integrators' Newton matrix. The Rayleigh damping is
D(x) = alpha M + beta K_w(x), so that damping
always dissipates energy.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._validation import as_array, as_vector, check_nonnegative, check_positive
from ..errors import ParameterError, ParameterTypeError, ShapeError, SimulationDiverged
from . import kernels, nodal_pressure
from .materials import Corotational, Material
from .mesh import TetMesh

__all__ = ["FemModel", "DEFAULT_DENSITY_KG_MM3", "FORMULATIONS"]

#: Element formulations: "standard" (one volume ratio per element) or "nodal-pressure" (the
#: volumetric energy at the nodes, :mod:`softtripod.fem.nodal_pressure`: no volumetric locking).
FORMULATIONS = ("standard", "nodal-pressure")

#: Density that gives the tripod's silicone part (about 22 400 mm^3) its 32 g, kg/mm^3.
DEFAULT_DENSITY_KG_MM3 = 0.032 / 22400.0


class _Pattern:
    """CSR sparsity of the tangent restricted to a set of DOFs, with each element entry's slot."""

    def __init__(self, tets: np.ndarray, dofs: np.ndarray, n_total: int,
                 extended: bool = False) -> None:
        local = np.full(n_total, -1, dtype=np.int64)
        local[dofs] = np.arange(dofs.size)
        elem = (3 * tets[:, :, None] + np.arange(3)).reshape(-1, 12)
        lrow = np.ascontiguousarray(local[elem])
        n = dofs.size
        if extended:
            # Nodes two edges apart are coupled (the nodal-pressure tangent): the node graph
            # squared, expanded to 3 x 3 blocks and restricted to the DOFs.
            n_nodes = n_total // 3
            pairs = np.repeat(tets, 4, axis=1), np.tile(tets, (1, 4))
            graph = sp.csr_matrix((np.ones(pairs[0].size), (pairs[0].ravel(), pairs[1].ravel())),
                                  shape=(n_nodes, n_nodes))
            graph = (graph @ graph).tocoo()
            rows = (3 * graph.row[:, None, None] + np.arange(3)[None, :, None]
                    + np.zeros(3, dtype=np.int64)[None, None, :]).ravel()
            cols = (3 * graph.col[:, None, None] + np.zeros(3, dtype=np.int64)[None, :, None]
                    + np.arange(3)[None, None, :]).ravel()
            rows, cols = local[rows], local[cols]
            keep = (rows >= 0) & (cols >= 0)
            shape = sp.csr_matrix((np.ones(int(keep.sum()), dtype=np.int8),
                                   (rows[keep], cols[keep])), shape=(n, n))
        else:
            rows = np.broadcast_to(lrow[:, :, None], (tets.shape[0], 12, 12))
            cols = np.broadcast_to(lrow[:, None, :], (tets.shape[0], 12, 12))
            valid = (rows >= 0) & (cols >= 0)
            # scipy's COO -> CSR conversion merges duplicates and sorts columns in compiled code.
            shape = sp.csr_matrix((np.ones(int(valid.sum()), dtype=np.int8),
                                   (rows[valid], cols[valid])), shape=(n, n))
        shape.sum_duplicates()
        shape.sort_indices()
        self.size = n
        self.indices = shape.indices.astype(np.int32)
        self.indptr = shape.indptr.astype(np.int32)
        self.slots = np.empty((tets.shape[0], 12, 12), dtype=np.int64)
        kernels.csr_slots(lrow, self.indptr.astype(np.int64), self.indices.astype(np.int64),
                          self.slots)
        diag = np.empty(n, dtype=np.int64)
        for_rows = np.repeat(np.arange(n), np.diff(self.indptr))
        hit = self.indices == for_rows
        diag[for_rows[hit]] = np.flatnonzero(hit)
        self.diagonal = diag
        self.local = local
        self.pair_slots = None  # the nodal-pressure patches' slots, filled on first use
        self.contact_slots = None  # the contact points' slots, filled on first use

    def matrix(self, data: np.ndarray) -> sp.csr_matrix:
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.size, self.size))


class FemModel:
    """A linear-tetrahedron FEM body (mm, kg, s; forces mN, moduli kPa).

    Parameters
    ----------
    mesh : TetMesh
        Reference (stress-free) mesh, mm.
    material : Material, optional
        :class:`~softtripod.fem.materials.Corotational` (default, E = 250 kPa, nu = 0.45) or
        :class:`~softtripod.fem.materials.NeoHookean`; per-element parameters allowed.
    density_kg_mm3 : float or array_like of shape (M,), optional
        Mass density, kg/mm^3. Default gives 32 g to the tripod's 22 400 mm^3 silicone part.
    rayleigh_mass : float, optional
        alpha in D = alpha M + beta K_w(x), 1/s. Default 0.
    rayleigh_stiffness : float, optional
        beta in D = alpha M + beta K_w(x), s. Default 0.01 (SOFA's tripod uses 0.005-0.05).
    gravity_mm_s2 : array_like of shape (3,), optional
        Gravity acceleration, mm/s^2. Default (0, -9810, 0) (y up).
    lumped_mass : bool, optional
        Row-sum lumped (diagonal) mass if True (default), else the consistent mass matrix.
    formulation : {"standard", "nodal-pressure"}, optional
        "standard" (default): the law's energy per element. "nodal-pressure": the lambda part of
        the law moves to the nodes as lambda_a/2 (ln J_a)^2 (average nodal pressure tetrahedra,
        :mod:`softtripod.fem.nodal_pressure`), for nearly incompressible materials (nu -> 0.5)
        without volumetric locking. The stiffness-proportional damping then acts on the shear
        part only (its K_w takes lambda = 0).

    Raises
    ------
    ShapeError, NonFiniteError, ValueError
        Wrong shapes, NaN, non-positive density, negative damping or a bad material.
    """

    def __init__(self, mesh: TetMesh, material: Material | None = None,
                 density_kg_mm3: float | np.ndarray = DEFAULT_DENSITY_KG_MM3,
                 rayleigh_mass: float = 0.0, rayleigh_stiffness: float = 0.01,
                 gravity_mm_s2=(0.0, -9810.0, 0.0), lumped_mass: bool = True,
                 formulation: str = "standard") -> None:
        owner = "FemModel"
        if formulation not in FORMULATIONS:
            raise ParameterError(f"The 'formulation' parameter of {owner} must be one of "
                                 f"{', '.join(map(repr, FORMULATIONS))}; got {formulation!r}")
        self.formulation = formulation
        #: Optional contact (an object with ``add_forces`` and ``add_tangent``, e.g.
        #: :class:`softtripod.fem.penalty.PenaltyContact`); None: no contact.
        self.contact = None
        if not isinstance(mesh, TetMesh):
            raise ParameterTypeError(f"The 'mesh' parameter of {owner} must be a TetMesh; "
                                     f"got {type(mesh).__name__}")
        material = Corotational() if material is None else material
        if not isinstance(material, Material):
            raise ParameterTypeError(f"The 'material' parameter of {owner} must be a Corotational "
                                     "or "
                                     f"NeoHookean; got {type(material).__name__}")
        self.mesh = mesh
        self.material = material
        m = mesh.n_elements
        if np.ndim(density_kg_mm3) == 0:
            check_positive(density_kg_mm3, "density_kg_mm3", owner)
        self.density_kg_mm3 = as_vector(density_kg_mm3, "density_kg_mm3", owner, m)
        if np.any(self.density_kg_mm3 <= 0):
            raise ParameterError(f"The 'density_kg_mm3' parameter of {owner} must be > 0; "
                                 f"got minimum {self.density_kg_mm3.min()!r}")
        self.rayleigh_mass = check_nonnegative(rayleigh_mass, "rayleigh_mass", owner)
        self.rayleigh_stiffness = check_nonnegative(rayleigh_stiffness, "rayleigh_stiffness", owner)
        self.gravity_mm_s2 = as_array(gravity_mm_s2, "gravity_mm_s2", owner, (3,))
        self.lumped_mass = bool(lumped_mass)

        self._law = int(material.law_id)
        self._mu, self._lam = material.element_lame(m)
        nodes, tets = mesh.nodes, mesh.tets
        dm = np.transpose(nodes[tets[:, 1:]] - nodes[tets[:, :1]], (0, 2, 1))
        self._vol = np.linalg.det(dm) / 6.0
        dm_inv = np.linalg.inv(dm)
        grads = np.empty((m, 4, 3))
        grads[:, 1:, :] = dm_inv
        grads[:, 0, :] = -dm_inv.sum(axis=1)
        self._grads = np.ascontiguousarray(grads)
        self._tets = tets
        self._n_elements = m
        self._no_rotations = np.zeros((1, 3, 3))
        elem_mass = self.density_kg_mm3 * self._vol
        self._element_mass = elem_mass
        self._lumped = np.bincount(tets.ravel(), weights=np.repeat(elem_mass / 4.0, 4),
                                   minlength=mesh.n_nodes)
        self._added = np.zeros(mesh.n_nodes)
        self._patterns: dict[bytes, _Pattern] = {}
        self._mass_cache: dict[bytes, np.ndarray] = {}
        self._nodal = formulation == "nodal-pressure"
        if self._nodal:
            self._setup_nodal_pressure()

    def _setup_nodal_pressure(self) -> None:
        """Node volumes, nodal lambda and the node-patch topology of the nodal-pressure terms."""
        tets, n = self._tets, self.mesh.n_nodes
        quarter = np.repeat(self._vol / 4.0, 4)
        self._node_vol0 = np.bincount(tets.ravel(), weights=quarter, minlength=n)
        self._node_lam = (np.bincount(tets.ravel(), weights=quarter * np.repeat(self._lam, 4),
                                      minlength=n) / self._node_vol0)
        self._lam_element = self._lam
        self._lam = np.zeros_like(self._lam)  # the element kernels keep the shear part only
        owner_nodes = tets.ravel()
        order = np.argsort(owner_nodes, kind="stable")
        self._ne_ptr = np.concatenate([[0], np.cumsum(np.bincount(owner_nodes, minlength=n))])
        self._ne_elems = np.ascontiguousarray(order // 4)
        patch_ptr = [0]
        patch_nodes = []
        patch_pos = np.empty((order.size, 4), dtype=np.int64)
        for a in range(n):
            elems = self._ne_elems[self._ne_ptr[a]:self._ne_ptr[a + 1]]
            nodes = np.unique(tets[elems])
            patch_nodes.append(nodes)
            patch_ptr.append(patch_ptr[-1] + nodes.size)
            patch_pos[self._ne_ptr[a]:self._ne_ptr[a + 1]] = np.searchsorted(nodes, tets[elems])
        self._patch_ptr = np.asarray(patch_ptr, dtype=np.int64)
        self._patch_nodes = np.concatenate(patch_nodes).astype(np.int64)
        self._patch_pos = patch_pos
        sizes = np.diff(self._patch_ptr)
        self._pair_ptr = np.concatenate([[0], np.cumsum(9 * sizes * sizes)]).astype(np.int64)
        self._jac = np.empty(n)
        self._pressure = np.empty(n)
        self._curvature = np.empty(n)

    def nodal_volume_ratios(self, x) -> np.ndarray:
        """Volume ratio J_a = v_a / V_a of every node's share of its elements at x (N,).

        v_a = sum over the elements around node a of a quarter of their volume (mm^3) at x, V_a
        the same at rest; the quantity the nodal-pressure formulation keeps near 1.
        """
        x = self._check_positions(x, owner="FemModel.nodal_volume_ratios")
        quarter = np.repeat(self.mesh.volumes(x) / 4.0, 4)
        rest = np.bincount(self._tets.ravel(), weights=np.repeat(self._vol / 4.0, 4),
                           minlength=self.n_nodes)
        return np.bincount(self._tets.ravel(), weights=quarter, minlength=self.n_nodes) / rest

    # ------------------------------------------------------------------ sizes and masses
    @property
    def n_nodes(self) -> int:
        """Number of nodes N."""
        return self.mesh.n_nodes

    @property
    def n_dofs(self) -> int:
        """Number of degrees of freedom, 3 N."""
        return 3 * self.mesh.n_nodes

    def nodal_masses(self) -> np.ndarray:
        """Lumped mass of each node (element shares plus added masses), kg, shape (N,)."""
        return self._lumped + self._added

    def total_mass(self) -> float:
        """Total mass of the body and its added masses, kg."""
        return float(self.nodal_masses().sum())

    def add_nodal_mass(self, node_ids, mass_kg: float) -> None:
        """Attach a point mass spread evenly over ``node_ids`` (it also adds its weight).

        Parameters
        ----------
        node_ids : array_like of int
            Nodes sharing the mass (each receives ``mass_kg / len(node_ids)``).
        mass_kg : float
            Mass to add, kg (>= 0).
        """
        ids = np.asarray(node_ids)
        if ids.ndim != 1 or ids.size == 0 or not np.issubdtype(ids.dtype, np.integer):
            raise ShapeError(f"The 'node_ids' parameter of FemModel.add_nodal_mass must be a "
                             f"non-empty 1-D integer array; got {node_ids!r}")
        if ids.min() < 0 or ids.max() >= self.n_nodes:
            raise ShapeError(f"The 'node_ids' parameter of FemModel.add_nodal_mass must lie in "
                             f"0..{self.n_nodes - 1}; got {ids.min()}..{ids.max()}")
        mass = check_nonnegative(mass_kg, "mass_kg", "FemModel.add_nodal_mass")
        np.add.at(self._added, ids, mass / ids.size)
        self._mass_cache.clear()

    def mass_matrix(self) -> sp.csr_matrix:
        """Mass matrix M, kg, scipy CSR of shape (3N, 3N) (diagonal when ``lumped_mass``)."""
        if self.lumped_mass:
            return sp.diags(self.mass_vector()).tocsr()
        return self._pattern(np.arange(self.n_dofs)).matrix(self._mass_data(np.arange(self.n_dofs)))

    def mass_vector(self) -> np.ndarray:
        """Diagonal of the lumped mass matrix repeated per DOF, kg, shape (3N,)."""
        return np.repeat(self.nodal_masses(), 3)

    def mass_times(self, a: np.ndarray) -> np.ndarray:
        """M a for a (N, 3) array (mass times acceleration gives mN); returns (N, 3)."""
        if self.lumped_mass:
            return self.nodal_masses()[:, None] * a
        return (self.mass_matrix() @ a.reshape(-1)).reshape(-1, 3)

    def gravity_force(self) -> np.ndarray:
        """Weight of every node's mass (lumped, consistent with either mass matrix), mN, (N, 3)."""
        return self.nodal_masses()[:, None] * self.gravity_mm_s2[None, :]

    # ------------------------------------------------------------------ elastic terms
    def _check_positions(self, x, name="x", owner="FemModel") -> np.ndarray:
        return np.ascontiguousarray(as_array(x, name, owner, (self.n_nodes, 3)))

    def _rotations(self, x: np.ndarray) -> tuple[np.ndarray, int]:
        """Element rotations (M, 3, 3) of the polar decomposition at x, and the inverted count."""
        rot = np.empty((self._n_elements, 3, 3))
        inverted = kernels.element_rotations(x, self._tets, self._grads, rot)
        return rot, inverted

    def _forces(self, x: np.ndarray, v: np.ndarray | None, beta: float, out: np.ndarray,
                rotations: np.ndarray | None = None,
                rotations_out: np.ndarray | None = None,
                friction: bool = False) -> tuple[float, int]:
        """out += f_int(x) + beta K_w v (K_w from ``rotations``, default those at x) + contact.

        ``rotations_out`` (M, 3, 3) receives the element rotations at x if given. With a
        :attr:`contact`, its penalty forces (and their energy) are added, and its friction when
        ``friction`` (the integrators, inside a time step). Returns (energy uJ, inverted count).
        No validation.
        """
        rot_out = self._no_rotations if rotations_out is None else rotations_out
        if v is None or beta == 0.0:
            energy, inverted = kernels.element_forces(self._law, x, x, 0.0, self._no_rotations,
                                                      self._tets, self._grads, self._vol,
                                                      self._mu, self._lam, out, rot_out)
        else:
            if rotations is None:
                rotations, inverted = self._rotations(x)
                if inverted:
                    return 0.0, inverted
            energy, inverted = kernels.element_forces(self._law, x, v, beta, rotations,
                                                      self._tets, self._grads, self._vol,
                                                      self._mu, self._lam, out, rot_out)
        if self._nodal and not inverted:
            extra, inverted = nodal_pressure.nodal_pressures(
                x, self._tets, self._grads, self._vol, self._node_vol0, self._node_lam,
                self._jac, self._pressure, self._curvature)
            if not inverted:
                inverted = nodal_pressure.volumetric_forces(x, self._tets, self._grads, self._vol,
                                                            self._pressure, out)
            energy += extra
        if self.contact is not None and not inverted:
            energy += self.contact.add_forces(x, out, friction)
        return energy, inverted

    def _node_rotations(self, rot_now: np.ndarray, rot_ref: np.ndarray) -> np.ndarray:
        """Per-node rotations (N, 3, 3) from element rotations at a reference to those now."""
        out = np.empty((self.n_nodes, 3, 3))
        kernels.node_rotations(rot_now, rot_ref, self._tets, self._vol, out)
        return out

    def damping_force(self, x, v, x_rotations=None) -> np.ndarray:
        """Rayleigh damping force D v = alpha M v + beta K_w v, mN, shape (N, 3).

        Parameters
        ----------
        x : array_like, shape (N, 3)
            Positions, mm, whose element rotations define K_w (unless ``x_rotations`` is given).
        v : array_like, shape (N, 3)
            Node velocities, mm/s.
        x_rotations : array_like, shape (N, 3), optional
            Positions (mm) at which to take the rotations instead (the integrators use the start
            of the step).
        """
        owner = "FemModel.damping_force"
        x = self._check_positions(x, owner=owner)
        v = self._check_positions(v, "v", owner=owner)
        xr = x if x_rotations is None else self._check_positions(x_rotations, "x_rotations", owner)
        rot, inverted = self._rotations(xr)
        self._refuse_inverted(inverted, owner)
        with_damping = np.zeros((self.n_nodes, 3))
        self._forces(x, v, self.rayleigh_stiffness, with_damping, rot)
        without = np.zeros((self.n_nodes, 3))
        self._forces(x, None, 0.0, without)
        return with_damping - without + self.rayleigh_mass * self.mass_times(v)

    def _refuse_inverted(self, inverted: int, where: str) -> None:
        if inverted:
            raise SimulationDiverged(f"{where}: {inverted} inverted element(s) (det F <= 0)")

    def internal_force(self, x) -> np.ndarray:
        """Elastic internal force f_int(x) = d(stored energy)/dx, mN, shape (N, 3).

        Parameters
        ----------
        x : array_like, shape (N, 3)
            Node positions, mm.

        Raises
        ------
        SimulationDiverged
            Some element is inverted (det F <= 0).
        """
        x = self._check_positions(x, owner="FemModel.internal_force")
        out = np.zeros((self.n_nodes, 3))
        _, inverted = self._forces(x, None, 0.0, out)
        self._refuse_inverted(inverted, "FemModel.internal_force")
        return out

    def strain_energy(self, x) -> float:
        """Stored elastic energy at positions x (mm), uJ (= mN mm)."""
        x = self._check_positions(x, owner="FemModel.strain_energy")
        energy, inverted = self._forces(x, None, 0.0, np.zeros((self.n_nodes, 3)))
        self._refuse_inverted(inverted, "FemModel.strain_energy")
        return float(energy)

    def stiffness_times(self, x, v) -> np.ndarray:
        """K(x) v without assembling K (mN for v in mm), shape (N, 3)."""
        x = self._check_positions(x, owner="FemModel.stiffness_times")
        v = self._check_positions(v, "v", owner="FemModel.stiffness_times")
        if self._nodal or self.contact is not None:
            return (self.tangent_stiffness(x) @ v.reshape(-1)).reshape(-1, 3)
        out = np.zeros((self.n_nodes, 3))
        inverted = kernels.element_stiffness_action(self._law, x, v, self._tets, self._grads,
                                                    self._vol, self._mu, self._lam, out)
        self._refuse_inverted(inverted, "FemModel.stiffness_times")
        return out

    def _pattern(self, dofs: np.ndarray) -> _Pattern:
        key = dofs.tobytes()
        pat = self._patterns.get(key)
        if pat is None:
            pat = _Pattern(self._tets, dofs, self.n_dofs, extended=self._nodal)
            self._patterns[key] = pat
        return pat

    def _mass_data(self, dofs: np.ndarray) -> np.ndarray:
        key = dofs.tobytes()
        data = self._mass_cache.get(key)
        if data is None:
            pat = self._pattern(dofs)
            data = np.zeros(pat.indices.size)
            if self.lumped_mass:
                data[pat.diagonal] = np.repeat(self._lumped, 3)[dofs]
            else:
                block = (np.ones((4, 4)) + np.eye(4)) / 20.0
                local = np.kron(block, np.eye(3))
                values = self._element_mass[:, None, None] * local[None, :, :]
                kernels.scatter_add(np.ascontiguousarray(values), pat.slots, data)
            data[pat.diagonal] += np.repeat(self._added, 3)[dofs]
            self._mass_cache[key] = data
        return data

    def _combined_data(self, x: np.ndarray, dofs: np.ndarray, mass_coef: float,
                       stiffness_coef: float, warped_coef: float = 0.0,
                       projected_coef: float = 0.0, volumetric_coef: float | None = None,
                       friction: bool = False) -> tuple[_Pattern, np.ndarray, int]:
        """CSR data of mass_coef M + stiffness_coef K + warped_coef K_w + projected_coef K_p.

        All stiffnesses at x, restricted to ``dofs``. With the nodal-pressure formulation or a
        contact, their tangents are added with ``volumetric_coef`` (default stiffness_coef +
        projected_coef; exact with the stiffness part, positive semi-definite otherwise; the
        contact's friction part when ``friction``). Returns (pattern, data, inverted count);
        no validation.
        """
        pat = self._pattern(dofs)
        data = mass_coef * self._mass_data(dofs) if mass_coef else np.zeros(pat.indices.size)
        inverted = 0
        if projected_coef:
            inverted = kernels.element_projected_tangents(x, self._tets, self._grads, self._vol,
                                                          self._mu, self._lam, pat.slots,
                                                          projected_coef, data)
        if warped_coef:
            inverted = kernels.element_warped_tangents(x, self._tets, self._grads, self._vol,
                                                       self._mu, self._lam, pat.slots,
                                                       warped_coef, data)
        if stiffness_coef:
            inverted = kernels.element_tangents(self._law, x, self._tets, self._grads, self._vol,
                                                self._mu, self._lam, pat.slots, stiffness_coef, data)
        if volumetric_coef is None:
            volumetric_coef = stiffness_coef + projected_coef
        if volumetric_coef and not inverted:
            if self._nodal:
                inverted = self._add_volumetric_tangent(x, pat, volumetric_coef, data,
                                                        exact=bool(stiffness_coef))
            if self.contact is not None and not inverted:
                self.contact.add_tangent(x, pat, volumetric_coef, data, friction)
        return pat, data, inverted

    def _add_volumetric_tangent(self, x, pat: _Pattern, scale: float, data: np.ndarray,
                                exact: bool) -> int:
        """data += scale x the nodal-pressure tangent (exact, or its PSD part); inverted count."""
        _, inverted = nodal_pressure.nodal_pressures(
            x, self._tets, self._grads, self._vol, self._node_vol0, self._node_lam, self._jac,
            self._pressure, self._curvature)
        if inverted:
            return inverted
        if pat.pair_slots is None:
            pat.pair_slots = np.empty(int(self._pair_ptr[-1]), dtype=np.int64)
            nodal_pressure.pair_slot_table(self._patch_ptr, self._patch_nodes, self._pair_ptr,
                                           pat.local, pat.indptr.astype(np.int64),
                                           pat.indices.astype(np.int64), pat.pair_slots)
        return nodal_pressure.volumetric_tangent(
            x, self._tets, self._grads, self._vol, self._pressure, self._curvature, exact,
            pat.slots, self._ne_ptr, self._ne_elems, self._patch_ptr, self._patch_pos,
            self._pair_ptr, pat.pair_slots, scale, data)

    def tangent_stiffness(self, x) -> sp.csr_matrix:
        """Tangent stiffness K(x) = d f_int / d x, mN/mm, scipy CSR (3N, 3N), symmetric.

        Parameters
        ----------
        x : array_like, shape (N, 3)
            Node positions, mm.
        """
        x = self._check_positions(x, owner="FemModel.tangent_stiffness")
        pat, data, inverted = self._combined_data(x, np.arange(self.n_dofs), 0.0, 1.0)
        self._refuse_inverted(inverted, "FemModel.tangent_stiffness")
        return pat.matrix(data)

    def warped_stiffness(self, x) -> sp.csr_matrix:
        """Warped stiffness K_w(x) = R K0 R^T per element, mN/mm, scipy CSR (3N, 3N), SPSD.

        Parameters
        ----------
        x : array_like, shape (N, 3)
            Node positions, mm (each element's rotation is the polar factor of its F there).
        """
        x = self._check_positions(x, owner="FemModel.warped_stiffness")
        pat, data, inverted = self._combined_data(x, np.arange(self.n_dofs), 0.0, 0.0, 1.0)
        self._refuse_inverted(inverted, "FemModel.warped_stiffness")
        return pat.matrix(data)

    def projected_stiffness(self, x) -> sp.csr_matrix:
        """Positive semi-definite stiffness K_p(x), mN/mm, scipy CSR (3N, 3N).

        The co-rotational tangent with its negative (compressive twist) modes removed element by
        element; equal to the co-rotational K(x) wherever those modes are not negative, and used
        as the integrators' default Newton matrix for both laws.

        Parameters
        ----------
        x : array_like, shape (N, 3)
            Node positions, mm.
        """
        x = self._check_positions(x, owner="FemModel.projected_stiffness")
        pat, data, inverted = self._combined_data(x, np.arange(self.n_dofs), 0.0, 0.0, 0.0, 1.0)
        self._refuse_inverted(inverted, "FemModel.projected_stiffness")
        return pat.matrix(data)

    def damping_matrix(self, x) -> sp.csr_matrix:
        """Rayleigh damping D(x) = alpha M + beta K_w(x), mN s/mm, scipy CSR (3N, 3N).

        Parameters
        ----------
        x : array_like, shape (N, 3)
            Node positions, mm (the stiffness part is the warped stiffness there).
        """
        x = self._check_positions(x, owner="FemModel.damping_matrix")
        pat, data, inverted = self._combined_data(x, np.arange(self.n_dofs), self.rayleigh_mass,
                                                  0.0, self.rayleigh_stiffness)
        self._refuse_inverted(inverted, "FemModel.damping_matrix")
        return pat.matrix(data)

    def kinetic_energy(self, v) -> float:
        """Kinetic energy v^T M v / 2 for node velocities v (N, 3) in mm/s, uJ."""
        v = self._check_positions(v, "v", owner="FemModel.kinetic_energy")
        return 0.5 * float(np.sum(v * self.mass_times(v)))
