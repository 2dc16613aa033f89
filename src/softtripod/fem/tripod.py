"""The FEM tripod: mesh, materials, servo actuation, the rigid top piece and its markers.

This module says what the robot *is* (the paper's model (1)/(11): M q'' + D q' + K(q) = H u +
H_F F_d); :mod:`softtripod.simulation.fem_plant` says how it is solved in time.

- **Assembly and actuation.** The mesh is drawn flat, in SOFA's construction pose; the kit works
  in the assembled pose (:mod:`softtripod.fem.geometry`): servo bodies 35 mm further in, arms at
  SOFA's rest angle, reached once by the simulated assembly of :mod:`softtripod.fem.assembly` and
  cached. Servo i then turns its arm about its tangential axis by u_i (rad from that rest pose,
  SOFA's sign: positive lifts the arm tip and raises P, :mod:`softtripod.model.angles`); the
  silicone inside clamp box i follows the arm rigidly, so those nodes are Dirichlet nodes of the
  integrator with positions ``c'_i + R(rest + u_i) (X - c_i)`` (:meth:`Tripod.fixed_positions`).
  In (1) this prescribed motion is the term H^T(q) u.
- **Top piece.** The printed part around the hole is modelled as a stiff material on its elements
  (``top_piece_young_kPa``, 100 x the silicone by default) rather than as a kinematic constraint:
  the FEM core's integrators take only Dirichlet constraints, a stiff region needs nothing more,
  and it keeps the top piece's own mass and inertia in the dynamics. In a 15 deg step of servo 1
  from the rest pose (0 -> 15 deg in 30 ms, then held; 40 steps of 10 ms, coarse mesh) its nodes
  stay within 0.058 mm of a rigid motion (0.0066 mm at 1000 x, 0.44 mm at 10 x); the static P
  differs by 0.020 mm between 100 x and 1000 x (0.002 mm between 1000 x and 10 000 x), and P_x at
  the end of the ramp, in a 3.9 mm sideways swing, by 0.11 mm (0.13 mm between 1000 x and
  10 000 x). The real part (PLA, ~3 GPa) is stiffer still, but the stiffer the region the more
  often the integrator refactorises its Newton matrix (10, 12 and 21 times in those 40 steps at
  100, 1000 and 10 000 x).
- **Markers.** Three points fixed to the top piece (:meth:`TripodGeometry.marker_reference`);
  their current positions follow the best rigid fit (Kabsch) of the top piece's nodes, and their
  centroid is P.
- **Perturbations** (paper Section VI, Fig. 3): a :class:`~softtripod.simulation.disturbances.Push`
  spreads its force over the free nodes near a point of the leg; an
  :class:`~softtripod.simulation.disturbances.AddedMass` adds mass and weight to the same kind of
  region.

Units: mm, kg, s, rad; forces mN; moduli kPa.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .._validation import as_vector, check_in_range, check_nonnegative, check_positive
from ..errors import ConfigError, ParameterError, ShapeError
from .geometry import TripodGeometry
from .meshing import MESH_LEVELS, REGION_CLAMP, REGION_TOP_PIECE, TripodMesh, mesh_tripod

__all__ = ["Tripod", "kabsch", "continuation", "LAWS", "CONTINUATION_RAD"]

#: Constitutive laws accepted by :class:`Tripod`.
LAWS = ("corotational", "neo-hookean")

#: Largest angle increment (rad, about 5.7 deg) per static continuation step of
#: :meth:`Tripod.static_pose`, halved where Newton fails. In the working pose the legs are
#: stretched and the equilibrium is unique; the increments only keep Newton's start close.
CONTINUATION_RAD = 0.1


@njit(cache=True)
def _fit_markers(x, top_nodes, top_centred, marker_offsets, out):
    """Markers (3, 3) mm carried by the best rigid fit (Kabsch) of the top piece's nodes in x.

    Compiled: NumPy's per-call overhead on 3 x 3 arrays (SVD, determinant, means) cost ~0.1 ms
    per plant step, as much as a Newton iteration's force evaluation.
    """
    n = top_nodes.size
    cb = np.zeros(3)
    for k in range(n):
        for a in range(3):
            cb[a] += x[top_nodes[k], a]
    cb /= n
    H = np.zeros((3, 3))
    for k in range(n):
        for a in range(3):
            for b in range(3):
                H[a, b] += top_centred[k, a] * (x[top_nodes[k], b] - cb[b])
    U, _, Vt = np.linalg.svd(H)
    R = Vt.T @ U.T
    if np.linalg.det(R) < 0.0:  # a reflection: flip the least significant direction
        Vt[2] = -Vt[2]
        R = Vt.T @ U.T
    for m in range(marker_offsets.shape[0]):
        for a in range(3):
            out[m, a] = (marker_offsets[m, 0] * R[a, 0] + marker_offsets[m, 1] * R[a, 1]
                         + marker_offsets[m, 2] * R[a, 2] + cb[a])


def kabsch(reference, current) -> tuple[np.ndarray, np.ndarray]:
    """Best rigid motion (R, t) with ``current ~ reference @ R.T + t`` in the least-squares sense.

    Parameters
    ----------
    reference, current : array_like, shape (n, 3)
        The same points before and after the motion, mm (n >= 3, not collinear).

    Returns
    -------
    R : ndarray, shape (3, 3)
        Proper rotation (det = +1).
    t : ndarray, shape (3,)
        Translation, mm.
    """
    a = np.asarray(reference, float)
    b = np.asarray(current, float)
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    H = (a - ca).T @ (b - cb)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, cb - R @ ca


def continuation(solve, u_from, u_to, start, increment_rad: float):
    """Follow static equilibria from ``u_from`` to ``u_to`` (rad, (3,)) in angle increments.

    ``solve(u, start)`` returns the equilibrium at angles ``u`` from the guess ``start`` or raises
    :class:`~softtripod.errors.SimulationDiverged`. The angles move along the straight line in
    increments of at most ``increment_rad`` (rad), each solve starting from the previous result;
    an increment the solver cannot take is halved (up to 6 times) and grows back after each
    success. Returns the last result (``start`` itself when the two angles are equal).
    """
    from ..errors import SimulationDiverged
    span = float(np.max(np.abs(u_to - u_from)))
    if span == 0.0:
        return start
    full = min(1.0, increment_rad / span)
    ds, s, x = full, 0.0, start
    while s < 1.0:
        target = min(1.0, s + ds)
        try:
            x_new = solve(u_from + (u_to - u_from) * target, x)
        except SimulationDiverged:
            if ds < full / 2 ** 6 * (1.0 + 1e-9):
                raise
            ds *= 0.5
            continue
        x, s = x_new, target
        ds = min(full, 2.0 * ds)
    return x


class Tripod:
    """The FEM model of the tripod kit (paper (1)/(11)).

    Parameters
    ----------
    geometry : TripodGeometry, optional
        Dimensions, mm (the kit's by default).
    level : str
        Mesh level: "coarse" (~250 nodes), "medium" (~800) or "fine" (~1500).
    young_kPa : float
        Silicone Young's modulus, kPa (250, as SOFA's tripod).
    poisson : float
        Silicone Poisson's ratio (0.45).
    mass_kg : float
        Total mass of the plate, kg (0.032), spread uniformly by volume.
    law : str
        "neo-hookean" (default: static poses across the whole servo range) or "corotational"
        (SOFA's law: same small-strain moduli, but P_y 3.2 mm lower at rest on the coarse mesh,
        and no equilibrium at the range's ends, e.g. all arms at -30.14 deg or at 71.6 deg and
        beyond; docs/fem.md).
    top_piece_young_kPa : float
        Young's modulus of the printed top piece's elements, kPa (default 2.5e4 = 100 x silicone).
    rayleigh_mass : float
        Rayleigh damping coefficient on the mass matrix, 1/s.
    rayleigh_stiffness : float
        Rayleigh damping coefficient on the stiffness matrix, s (SOFA used 0.005-0.05).
    mesh : TripodMesh, optional
        A mesh to use instead of ``mesh_tripod(level, geometry)``.
    formulation : str
        "standard" (default: one volume ratio per element) or "nodal-pressure" (the volumetric
        energy at the nodes, for nu near 0.5 without locking; :mod:`softtripod.fem.nodal_pressure`).
    contact : bool
        Penalty contact with friction against the servo bodies, arms, jaws and base
        (:mod:`softtripod.fem.penalty`; default False: the silicone passes through them).
    contact_stiffness_mN_mm : float
        Penalty stiffness per contact point, mN/mm.
    friction : float
        Coulomb friction coefficient silicone / printed parts (>= 0).
    """

    def __init__(self, geometry: TripodGeometry | None = None, level: str = "coarse",
                 young_kPa: float = 250.0, poisson: float = 0.45, mass_kg: float = 0.032,
                 law: str = "neo-hookean", top_piece_young_kPa: float = 2.5e4,
                 rayleigh_mass: float = 0.0, rayleigh_stiffness: float = 0.01,
                 mesh: TripodMesh | None = None, formulation: str = "standard",
                 contact: bool = False, contact_stiffness_mN_mm: float = 2000.0,
                 friction: float = 0.5):
        from .model import FORMULATIONS
        owner = "Tripod"
        if formulation not in FORMULATIONS:
            raise ConfigError(f"The 'formulation' parameter of {owner} must be one of "
                              f"{', '.join(map(repr, FORMULATIONS))}; got {formulation!r}")
        self.formulation = formulation
        self.contact = bool(contact)
        self.contact_stiffness_mN_mm = check_positive(contact_stiffness_mN_mm,
                                                      "contact_stiffness_mN_mm", owner)
        self.friction = check_nonnegative(friction, "friction", owner)
        self.geometry = TripodGeometry() if geometry is None else geometry
        if level not in MESH_LEVELS:
            raise ConfigError(f"The 'level' parameter of {owner} must be one of "
                              f"{', '.join(map(repr, MESH_LEVELS))}; got {level!r}")
        if law not in LAWS:
            raise ConfigError(f"The 'law' parameter of {owner} must be one of "
                              f"{', '.join(map(repr, LAWS))}; got {law!r}")
        self.level = level
        self.young_kPa = check_positive(young_kPa, "young_kPa", owner)
        self.poisson = check_in_range(poisson, "poisson", owner, -1.0, 0.5, closed=False)
        self.mass_kg = check_positive(mass_kg, "mass_kg", owner)
        self.law = law
        self.top_piece_young_kPa = check_positive(top_piece_young_kPa, "top_piece_young_kPa", owner)
        self.rayleigh_mass = check_nonnegative(rayleigh_mass, "rayleigh_mass", owner)
        self.rayleigh_stiffness = check_nonnegative(rayleigh_stiffness, "rayleigh_stiffness", owner)
        self.mesh = mesh_tripod(level, self.geometry) if mesh is None else mesh
        self._setup_regions()

    # --- mesh regions -------------------------------------------------------------------------
    def _setup_regions(self) -> None:
        mesh, g = self.mesh, self.geometry
        self.arm_nodes = [mesh.region_nodes(REGION_CLAMP + k) for k in range(3)]
        for k, nodes in enumerate(self.arm_nodes):
            if nodes.size < 3:
                raise ShapeError(f"The mesh of Tripod has only {nodes.size} nodes in clamp {k + 1}")
        self.fixed_nodes = np.concatenate(self.arm_nodes)
        if np.unique(self.fixed_nodes).size != self.fixed_nodes.size:
            raise ShapeError("The clamp regions of the Tripod mesh overlap")
        self.top_nodes = mesh.region_nodes(REGION_TOP_PIECE)
        if self.top_nodes.size < 4:
            raise ShapeError(f"The mesh of Tripod has only {self.top_nodes.size} top-piece nodes")
        free = np.ones(mesh.n_nodes, dtype=bool)
        free[self.fixed_nodes] = False
        self.free_mask = free
        self._marker_ref = g.marker_reference()
        self._top_ref = mesh.nodes[self.top_nodes]
        self._top_centre = self._top_ref.mean(axis=0)
        self._top_centred = self._top_ref - self._top_centre
        self._marker_offsets = np.ascontiguousarray(self._marker_ref - self._top_centre)
        self._arm_ref = [mesh.nodes[n] for n in self.arm_nodes]
        # Per arm: a point c on the servo axis, the clamp's offsets X - c, and the cross-product
        # matrix K of the axis, so that R(u) = I + sin(u) K + (1 - cos(u)) K^2 costs a few flops.
        self._arm_centre = [g.servo_axis_point(k) for k in range(3)]
        self._arm_offset = [self._arm_ref[k] - self._arm_centre[k] for k in range(3)]
        self._arm_K = []
        for k in range(3):
            a = g.tangential(k)
            self._arm_K.append(np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]],
                                         [-a[1], a[0], 0.0]]))
        self._arm_K2 = [K @ K for K in self._arm_K]
        self._arm_inwards = [-g.servo_inset_mm * g.radial(k) for k in range(3)]
        self._regions: dict[tuple[int, float], np.ndarray] = {}

    @property
    def n_nodes(self) -> int:
        """Number of mesh nodes."""
        return self.mesh.n_nodes

    @property
    def rest_positions(self) -> np.ndarray:
        """Node positions of the construction pose (flat, stress-free: the mesh), mm, shape (N, 3)."""
        return self.mesh.nodes

    def material_key(self) -> dict:
        """The parameters the static poses depend on, as a plain dict (keys the pose cache)."""
        key = {"law": self.law, "young_kPa": self.young_kPa, "poisson": self.poisson,
               "mass_kg": self.mass_kg, "top_piece_young_kPa": self.top_piece_young_kPa}
        if self.formulation != "standard":  # the default's key (and cached poses) unchanged
            key["formulation"] = self.formulation
        return key

    def assembled_pose(self, use_cache: bool = True) -> np.ndarray:
        """Node positions (N, 3), mm, of the assembled kit at rest (u = 0), under gravity; cached.

        See :func:`softtripod.fem.assembly.assembled_pose`.
        """
        from .assembly import assembled_pose
        return assembled_pose(self, use_cache=use_cache)

    # --- FEM model ----------------------------------------------------------------------------
    def element_young_kPa(self) -> np.ndarray:
        """Young's modulus of each element, kPa, shape (M,): silicone, top piece stiff."""
        young = np.full(self.mesh.n_tets, self.young_kPa)
        young[self.mesh.region == REGION_TOP_PIECE] = self.top_piece_young_kPa
        return young

    @property
    def density_kg_mm3(self) -> float:
        """Uniform density giving ``mass_kg`` over the mesh volume, kg/mm^3."""
        return self.mass_kg / float(self.mesh.volumes().sum())

    def build_model(self, contact: bool | None = None):
        """A fresh :class:`softtripod.fem.model.FemModel` of the tripod (gravity -9810 mm/s^2 on y).

        Parameters
        ----------
        contact : bool, optional
            Attach the kit's contact (:class:`softtripod.fem.penalty.TripodContact`, at the rest
            angles); default the tripod's :attr:`contact`.
        """
        from .materials import Corotational, NeoHookean
        from .model import FemModel
        law = Corotational if self.law == "corotational" else NeoHookean
        material = law(young_kPa=self.element_young_kPa(), poisson=self.poisson)
        model = FemModel(self.mesh.tet_mesh(), material, self.density_kg_mm3,
                         rayleigh_mass=self.rayleigh_mass,
                         rayleigh_stiffness=self.rayleigh_stiffness,
                         formulation=self.formulation)
        if self.contact if contact is None else contact:
            from .penalty import TripodContact
            model.contact = TripodContact(self, self.contact_stiffness_mN_mm, self.friction)
        return model

    # --- actuation ----------------------------------------------------------------------------
    def _angles(self, u) -> np.ndarray:
        return as_vector(u, "u", "Tripod", size=3)

    def _rotation(self, k: int, angle: float) -> np.ndarray:
        return np.eye(3) + math.sin(angle) * self._arm_K[k] + (1.0 - math.cos(angle)) * self._arm_K2[k]

    def fixed_positions(self, u, assembly: float = 1.0) -> np.ndarray:
        """Positions of the clamped nodes at servo angles ``u`` (rad, (3,)), mm, shape (k, 3).

        Row order is that of :attr:`fixed_nodes` (arm 1's clamp, then arm 2's, then arm 3's).
        Each clamp node X moves to c' + R (X - c) (:meth:`TripodGeometry.arm_transform`).

        Parameters
        ----------
        u : array_like, shape (3,)
            Servo angles, rad from the rest pose (:mod:`softtripod.model.angles`).
        assembly : float
            1 (default) in the working pose; in [0, 1) the way there from the construction pose
            (0), as :func:`softtripod.fem.assembly.assemble` uses it.
        """
        u = self._angles(u)
        rest = assembly * self.geometry.rest_angle_rad
        return np.concatenate([self._arm_centre[k] + assembly * self._arm_inwards[k]
                               + self._arm_offset[k] @ self._rotation(k, rest + u[k]).T
                               for k in range(3)])

    def fixed_velocity_per_rad(self, u) -> np.ndarray:
        """d(fixed positions)/du_i at ``u`` (rad): shape (3, k, 3), mm/rad (zero off arm i's clamp)."""
        u = self._angles(u)
        out = np.zeros((3, self.fixed_nodes.size, 3))
        start = 0
        for k in range(3):
            R, c, _ = self.geometry.arm_transform(k, float(u[k]))
            n = self._arm_ref[k].shape[0]
            axis = self.geometry.tangential(k)
            out[k, start:start + n] = np.cross(axis, (self._arm_ref[k] - c) @ R.T)
            start += n
        return out

    def static_pose(self, u, model=None, increment_rad: float = CONTINUATION_RAD) -> np.ndarray:
        """Static equilibrium under gravity at servo angles ``u`` (rad), reached by continuation.

        From the assembled rest pose (:meth:`assembled_pose`, re-equilibrated with ``model`` when
        one is given, e.g. with added masses) the angles go to ``u`` in increments of at most
        ``increment_rad`` (halved, up to 6 times, where Newton fails), each equilibrium starting
        from the previous one.

        Parameters
        ----------
        u : array_like, shape (3,)
            Servo angles, rad from the rest pose.
        model : FemModel, optional
            The model to use (e.g. with added masses); default :meth:`build_model`.
        increment_rad : float
            Largest angle increment per step, rad.

        Returns
        -------
        ndarray, shape (N, 3)
            Node positions, mm.

        Raises
        ------
        SimulationDiverged
            Newton found no equilibrium at some increment, even halved 6 times.
        """
        from .integrators import static_equilibrium
        u = self._angles(u)
        increment = check_positive(increment_rad, "increment_rad", "Tripod.static_pose")
        x = self.assembled_pose()
        if model is None:
            model = self.build_model()
            if model.contact is not None:  # the assembly ran without contact
                model.contact.set_angles(np.zeros(3))
                x = static_equilibrium(model, self.fixed_nodes, self.fixed_positions(np.zeros(3)),
                                       x0=x)
        else:
            if model.contact is not None:
                model.contact.set_angles(np.zeros(3))
            x = static_equilibrium(model, self.fixed_nodes, self.fixed_positions(np.zeros(3)), x0=x)
        return self.continue_pose(model, np.zeros(3), x, u, increment)

    def continue_pose(self, model, u_from, x, u_to, increment_rad: float = CONTINUATION_RAD) -> np.ndarray:
        """Static equilibrium at ``u_to`` reached from the equilibrium ``x`` at ``u_from`` (rad).

        The angles move along the straight line in increments of at most ``increment_rad`` (rad),
        each equilibrium starting from the previous one; an increment Newton cannot take is halved
        (up to 6 times) and grows back after each success.

        Parameters
        ----------
        model : FemModel
            The model to solve with.
        u_from, u_to : array_like, shape (3,)
            Servo angles at the start and the end, rad from the rest pose.
        x : ndarray, shape (N, 3)
            Node positions at the start, mm.
        increment_rad : float
            Largest angle increment per step, rad.

        Raises
        ------
        SimulationDiverged
            Newton found no equilibrium at some increment, even halved 6 times.
        """
        from .integrators import static_equilibrium
        predict = model.formulation != "standard"

        def solve(u, start):
            if model.contact is not None:
                model.contact.set_angles(u)
            fixed = self.fixed_positions(u)
            if predict:
                start = self._linear_predictor(model, start, fixed)
            return static_equilibrium(model, self.fixed_nodes, fixed, x0=start)

        return continuation(solve, self._angles(u_from), self._angles(u_to), x, increment_rad)

    def _linear_predictor(self, model, x, fixed_positions) -> np.ndarray:
        """x with the clamps at ``fixed_positions`` and the free nodes moved by the linear response.

        dx_f = -K_ff^-1 K_fc dx_c with K the tangent at the equilibrium x. Newton from the bare
        jump of the clamps starts with the elements next to them strained by the whole increment;
        with a nearly incompressible law (lambda ~ 500 mu) that start cost 30 iterations with
        line searches per increment, the predicted one a few.
        """
        import scipy.sparse.linalg as spla

        from ..errors import SimulationDiverged
        from .integrators import free_dofs
        fixed = self.fixed_nodes
        free = free_dofs(self.n_nodes, fixed)
        dofs_c = (3 * fixed[:, None] + np.arange(3)).ravel()
        dxc = (fixed_positions - x[fixed]).reshape(-1)
        try:
            K = model.tangent_stiffness(x).tocsc()
            dxf = spla.splu(K[free][:, free]).solve(-(K[free][:, dofs_c] @ dxc))
        except (RuntimeError, SimulationDiverged):  # singular or inverted: no guess
            return x
        guess = x.copy()
        guess[fixed] = fixed_positions
        guess.reshape(-1)[free] += dxf
        if not np.isfinite(guess).all():
            return x
        return guess

    # --- output -------------------------------------------------------------------------------
    def markers(self, x) -> np.ndarray:
        """The three markers' positions for node positions ``x`` ((N, 3), mm), mm, shape (3, 3)."""
        out = np.empty((3, 3))
        _fit_markers(np.ascontiguousarray(x, dtype=float), self.top_nodes, self._top_centred,
                     self._marker_offsets, out)
        return out

    def top_point(self, x) -> np.ndarray:
        """P, the markers' centroid, for node positions ``x`` ((N, 3), mm), mm, shape (3,)."""
        return self.markers(x).mean(axis=0)

    def top_point_jacobian(self, x, step_mm: float = 1e-4) -> np.ndarray:
        """dP/dx restricted to the top-piece nodes, by central differences; shape (3, 3 n_top).

        Parameters
        ----------
        x : array_like, shape (N, 3)
            Node positions, mm.
        step_mm : float
            Finite-difference step, mm.
        """
        x = np.array(x, float)
        J = np.zeros((3, 3 * self.top_nodes.size))
        for j, node in enumerate(self.top_nodes):
            for d in range(3):
                x[node, d] += step_mm
                plus = self.top_point(x)
                x[node, d] -= 2.0 * step_mm
                minus = self.top_point(x)
                x[node, d] += step_mm
                J[:, 3 * j + d] = (plus - minus) / (2.0 * step_mm)
        return J

    # --- perturbations ------------------------------------------------------------------------
    def leg_region(self, leg: int, position: float, radius_mm: float = 6.0) -> np.ndarray:
        """Free nodes of leg ``leg`` (1-3) within ``radius_mm`` (in plan) of the point at ``position``.

        Parameters
        ----------
        leg : int
            1, 2 or 3 (the leg driven by that motor).
        position : float
            Fraction along the leg from the clamp (0) to the top piece (1).
        radius_mm : float
            Radius of the region in the x-z plane, mm (the plate's full thickness is included).

        Returns
        -------
        ndarray of int
            Node indices; at least the 4 nearest free nodes when the disc holds fewer.
        """
        if leg not in (1, 2, 3):
            raise ParameterError("The 'leg' parameter of Tripod.leg_region must be 1, 2 or 3; got "
                                 f"{leg!r}")
        check_in_range(position, "position", "Tripod.leg_region", 0.0, 1.0)
        check_positive(radius_mm, "radius_mm", "Tripod.leg_region")
        centre = self.geometry.leg_point(leg - 1, position)
        d = self.mesh.nodes[:, [0, 2]] - centre[[0, 2]]
        dist = np.hypot(d[:, 0], d[:, 1])
        dist[~self.free_mask] = np.inf
        nodes = np.flatnonzero(dist <= radius_mm)
        if nodes.size < 4:
            nodes = np.sort(np.argsort(dist)[:4])
        return nodes

    def push_force(self, pushes, t: float) -> np.ndarray | None:
        """Nodal forces (N, 3) in mN of the active pushes at time ``t`` (s), or None if none act.

        Parameters
        ----------
        pushes : sequence of Push
            The perturbations (each with its leg, position and force in mN).
        t : float
            Time, s.
        """
        f = None
        for push in pushes:
            scale = push.scale(t)
            if scale == 0.0:
                continue
            if f is None:
                f = np.zeros((self.n_nodes, 3))
            key = (push.leg, push.position)
            nodes = self._regions.get(key)
            if nodes is None:
                nodes = self._regions[key] = self.leg_region(push.leg, push.position)
            f[nodes] += scale * np.asarray(push.force_mN, float) / nodes.size
        return f
