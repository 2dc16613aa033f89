"""The FEM tripod as a :class:`~softtripod.simulation.plant.Plant`: the default simulated robot.

Servo angles u (rad from the assembled kit's rest pose, SOFA's sign: positive lifts the arm tip and
raises P; :mod:`softtripod.model.angles`) drive the clamped nodes of
:class:`~softtripod.fem.tripod.Tripod` (Dirichlet nodes); the FEM core's implicit integrator
advances the paper's model (11), M q'' + D q' + K(q) = H^T u + H_F F_d, in internal steps of
``internal_dt_s``; the output is P, the centroid of the three markers on the rigid top piece.
Within one call ``step(u, dt)`` the arm angles move linearly from the previous command to ``u``.

Perturbations (paper Fig. 3): each active :class:`~softtripod.simulation.disturbances.Push` is a
force spread over a region of its leg; each :class:`~softtripod.simulation.disturbances.AddedMass`
adds its mass (and weight) to a region of its leg from ``start_s`` on.

Units: mm, kg, s, rad; forces mN; moduli kPa.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import math
import time as _time
from typing import Literal

import numpy as np

from .._validation import as_vector, check_positive
from ..config import from_dict
from ..errors import ConfigError, ParameterError, SimulationDiverged
from ..fem.tripod import Tripod
from .disturbances import AddedMass, Push
from .plant import Plant

__all__ = ["FemPlantConfig", "FemTripodPlant", "build_fem_plant", "shared_tripod",
           "DEFAULT_INTERNAL_DT_S"]

#: Default internal FEM step, s: chosen by the study in docs/fem_convergence.md.
DEFAULT_INTERNAL_DT_S = 0.01
#: Newton's stopping tolerance of the FEM and reduced plants, mm.
DEFAULT_NEWTON_TOL_MM = 1e-4

#: Times an internal step may be halved when the integrator fails.
_MAX_HALVINGS = 6
#: Successful internal steps after which a reduced step is tried at twice its size again.
_REGROW_AFTER = 20


@dataclasses.dataclass(frozen=True)
class FemPlantConfig:
    """The [plant] table of a scenario with ``kind = "fem"``.

    Parameters
    ----------
    mesh : str
        "coarse" (~250 nodes), "medium" (~800) or "fine" (~1500).
    young_kPa : float
        Silicone Young's modulus, kPa (250, as SOFA's tripod).
    poisson : float
        Poisson's ratio, in (-1, 0.5) (0.45).
    mass_kg : float
        Mass of the silicone part, kg (0.032).
    damping : float
        Rayleigh stiffness-proportional damping coefficient, s (0.01; SOFA used 0.005-0.05).
    mass_damping : float
        Rayleigh mass-proportional damping coefficient, 1/s (0).
    law : str
        "neo-hookean" (default) or "corotational" (SOFA's law), with the same small-strain
        moduli. The assembled kit stretches its legs far beyond small strains: at the rest pose
        the corotational law puts P 3.2 mm lower than the Neo-Hookean one (coarse; 1.6 mm on the
        medium mesh), and it finds no equilibrium at parts of the kit's range (all arms at the
        lower limit, or above about 72 deg), where the Neo-Hookean law's volumetric term keeps
        every element open.
    integrator : str
        "implicit-euler" (as SOFA; first order, numerically dissipative) or "newmark"
        (average acceleration: second order, energy-conserving when undamped).
    internal_dt_s : float
        Internal FEM step, s (0.01, as SOFA's; halving it changes a step of all arms at the
        working point by 1.1 %, a sideways one-arm step by 4.9 % = 0.08 mm; use 0.0025 for
        sideways transients, docs/fem_convergence.md). Steps that Newton cannot take are
        halved automatically.
    top_piece_young_kPa : float
        Young's modulus of the printed top piece's elements, kPa (2.5e4 = 100 x silicone: rigid
        to 0.06 mm in a 15 deg servo step, see :mod:`softtripod.fem.tripod`).
    newton_tol_mm : float
        Newton's stopping tolerance on the largest nodal increment, mm (1e-4).
    formulation : str
        "standard" (default: one volume ratio per element; with nu = 0.45 the folds lose about
        a fifth of their volume at rest) or "nodal-pressure" (average nodal pressure tetrahedra:
        the volumetric energy at the nodes, for nu up to 0.4999 without volumetric locking;
        full FEM only, the reduced plant keeps the standard elements; docs/fem.md).
    contact : bool
        Penalty contact with regularised Coulomb friction between the silicone and the servo
        bodies, arms, clamp jaws and base (default False: the silicone passes through them).
    contact_stiffness_mN_mm : float
        Penalty stiffness per contact point of the silicone's surface, mN/mm (2000).
    friction : float
        Coulomb friction coefficient against the rigid parts (0.5).
    """

    mesh: Literal["coarse", "medium", "fine"] = "coarse"
    young_kPa: float = 250.0
    poisson: float = 0.45
    mass_kg: float = 0.032
    damping: float = 0.01
    mass_damping: float = 0.0
    law: Literal["corotational", "neo-hookean"] = "neo-hookean"
    integrator: Literal["implicit-euler", "newmark"] = "implicit-euler"
    internal_dt_s: float = DEFAULT_INTERNAL_DT_S
    top_piece_young_kPa: float = 2.5e4
    newton_tol_mm: float = DEFAULT_NEWTON_TOL_MM
    formulation: Literal["standard", "nodal-pressure"] = "standard"
    contact: bool = False
    contact_stiffness_mN_mm: float = 2000.0
    friction: float = 0.5

    def __post_init__(self):
        owner = "FemPlantConfig"
        if self.formulation not in ("standard", "nodal-pressure"):
            raise ParameterError(f"The 'formulation' parameter of {owner} must be 'standard' or "
                                 f"'nodal-pressure'; got {self.formulation!r}")
        if not isinstance(self.contact, bool):
            raise ParameterError(f"The 'contact' parameter of {owner} must be true or false; "
                                 f"got {self.contact!r}")
        value = self.friction
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ParameterError(f"The 'friction' parameter of {owner} must be >= 0; "
                                 f"got {value!r}")
        for name in ("young_kPa", "mass_kg", "internal_dt_s", "top_piece_young_kPa",
                     "newton_tol_mm", "contact_stiffness_mN_mm"):
            check_positive(getattr(self, name), name, owner)
        for name in ("damping", "mass_damping"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ParameterError(f"The '{name}' parameter of {owner} must be >= 0; "
                                     f"got {value!r}")
        if not -1.0 < self.poisson < 0.5:
            raise ParameterError(f"The 'poisson' parameter of {owner} must be in (-1, 0.5); "
                                 f"got {self.poisson!r}")
        if self.internal_dt_s > 0.05:
            raise ParameterError(f"The 'internal_dt_s' parameter of {owner} must be <= 0.05 s; "
                                 f"got {self.internal_dt_s!r}")


@functools.lru_cache(maxsize=8)
def _cached_tripod(mesh: str, young_kPa: float, poisson: float, mass_kg: float, law: str,
                   top_piece_young_kPa: float, mass_damping: float, damping: float,
                   formulation: str = "standard", contact: bool = False,
                   contact_stiffness_mN_mm: float = 2000.0, friction: float = 0.5) -> Tripod:
    return Tripod(level=mesh, young_kPa=young_kPa, poisson=poisson, mass_kg=mass_kg, law=law,
                  top_piece_young_kPa=top_piece_young_kPa, rayleigh_mass=mass_damping,
                  rayleigh_stiffness=damping, formulation=formulation, contact=contact,
                  contact_stiffness_mN_mm=contact_stiffness_mN_mm, friction=friction)


def shared_tripod(config: FemPlantConfig) -> Tripod:
    """The :class:`Tripod` of ``config``, built once per process and shared by every plant.

    A Tripod holds the mesh, the regions and the marker geometry, and is not changed by the
    plants that use it (each reset builds its own FEM model), so the runs of a study or a
    reproduction on one worker mesh and load the rest pose once per material, not once per run.

    Parameters
    ----------
    config : FemPlantConfig
        Mesh level and material (the integrator settings do not enter the key).
    """
    return _cached_tripod(config.mesh, float(config.young_kPa), float(config.poisson),
                          float(config.mass_kg), config.law, float(config.top_piece_young_kPa),
                          float(config.mass_damping), float(config.damping),
                          config.formulation, bool(config.contact),
                          float(config.contact_stiffness_mN_mm), float(config.friction))


def build_fem_plant(table: dict, disturbances=(), path: str = "plant") -> "FemTripodPlant":
    """Build the FEM plant from a scenario's [plant] table (strict; the key "kind" is ignored).

    Parameters
    ----------
    table : dict
        The parsed TOML table, keys of :class:`FemPlantConfig` (plus "kind").
    disturbances : sequence of Push or AddedMass
        The scenario's perturbations.
    path : str
        Dotted name of the table, for error messages.

    Raises
    ------
    ConfigError
        Unknown key, wrong type or bad value, naming the dotted key.

    Notes
    -----
    The plant's tripod is :func:`shared_tripod` (one per material and mesh in a process).
    """
    if not isinstance(table, dict):
        raise ConfigError(f"'{path}' must be a table; got {table!r}")
    body = {k: v for k, v in table.items() if k != "kind"}
    config = from_dict(FemPlantConfig, body, path)
    return FemTripodPlant(config=config, disturbances=tuple(disturbances),
                          tripod=shared_tripod(config))


class _SubsteppingPlant(Plant):
    """What the FEM plant and the reduced plant share: internal steps, their halving, accessors.

    ``step(u, dt)`` splits dt into internal steps of at most ``config.internal_dt_s`` (the arm
    angles moving linearly from the previous command to ``u``) and calls the subclass's
    ``_substep(t, h, u_from, u_to)``, which advances the state from t to t + h or raises
    :class:`~softtripod.errors.SimulationDiverged` leaving the state at t. A failed internal
    step is halved (up to 6 times); after a failure the plant keeps the reduced step (a divisor
    of the configured one) for 20 steps, instead of failing first on every step of a fast sweep
    (each change of step costs a refactorisation). ``_output()`` returns P at the end of a call;
    subclasses call :meth:`_start` at the end of their reset.
    """

    def __init__(self):
        super().__init__()
        self.step_times_s: dict[str, float] = {}
        self.substep_halvings = 0

    def _start(self, u0: np.ndarray) -> None:
        """Clock and step bookkeeping of a reset at angles u0 (rad); sets P from ``_output``."""
        self._u = u0.copy()
        self._u_prev = u0.copy()
        self._time = 0.0
        self._dt = self.config.internal_dt_s
        self._last_h = None
        self._divisor = 1
        self._successes = 0
        self.substep_halvings = 0
        self._P = self._output()

    def _check_disturbances(self) -> None:
        for d in self.disturbances:
            if not isinstance(d, (Push, AddedMass)):
                raise ConfigError(f"The 'disturbances' parameter of {type(self).__name__} must "
                                  f"hold Push or AddedMass objects; got {type(d).__name__}")

    @abc.abstractmethod
    def _substep(self, t: float, h: float, u_from: np.ndarray, u_to: np.ndarray) -> None:
        """Advance from t to t + h s, the clamps at angles u_to (rad) at the end."""

    @abc.abstractmethod
    def _output(self) -> np.ndarray:
        """P (mm, shape (3,)) of the current state."""

    def step(self, u, dt: float) -> np.ndarray:
        """Advance by ``dt`` s (internal steps of at most ``internal_dt_s``) to arm angles ``u`` (rad).

        Parameters
        ----------
        u : array_like, shape (3,)
            Arm angles at the end of the step, rad; reached linearly from the previous command.
        dt : float
            Duration, s (> 0).

        Returns
        -------
        ndarray, shape (3,)
            True P at the end of the step, mm.

        Raises
        ------
        NotResetError
            Called before :meth:`reset`.
        SimulationDiverged
            The internal step failed even when halved 6 times (inverted elements, no Newton
            convergence); the plant must then be reset.
        """
        self._require_reset()
        owner = f"{type(self).__name__}.step"
        if not (isinstance(u, np.ndarray) and u.shape == (3,) and u.dtype == np.float64
                and np.isfinite(u).all()):
            u = as_vector(u, "u", owner, size=3)
        if not (isinstance(dt, float) and 0.0 < dt < math.inf):
            dt = check_positive(dt, "dt", owner)
        n = max(1, math.ceil(dt / self.config.internal_dt_s - 1e-9)) * self._divisor
        h = dt / n
        # Steps computed from logged or accumulated times differ by rounding only; the solvers
        # refactorise whenever the step changes, so such steps reuse the previous one exactly.
        if self._last_h is not None and abs(h - self._last_h) <= 1e-9 * h:
            h = self._last_h
        self._last_h = h
        t0 = self._time
        u_start = self._u
        u_from = u_start
        for j in range(1, n + 1):
            u_to = u_start + (u - u_start) * (j / n)
            self._advance(t0 + (j - 1) * h, h, u_from, u_to, 0)
            u_from = u_to
        tic = _time.perf_counter()
        self._u_prev = u_start
        self._u = u.copy()
        self._time = t0 + dt
        self._dt = dt
        self._P = self._output()
        self.step_times_s["output"] += _time.perf_counter() - tic
        return self._P.copy()

    def _advance(self, t: float, h: float, u_from: np.ndarray, u_to: np.ndarray,
                 depth: int) -> None:
        """One internal step from t to t + h, halved (up to 6 times) where it fails."""
        try:
            self._substep(t, h, u_from, u_to)
        except SimulationDiverged:
            if depth >= _MAX_HALVINGS:
                raise
            self.substep_halvings += 1
            if depth == 0:
                self._divisor = min(2 * self._divisor, 2 ** _MAX_HALVINGS)
                self._successes = 0
            u_mid = 0.5 * (u_from + u_to)
            self._advance(t, 0.5 * h, u_from, u_mid, depth + 1)
            self._advance(t + 0.5 * h, 0.5 * h, u_mid, u_to, depth + 1)
        else:
            self._successes += 1
            if self._divisor > 1 and self._successes >= _REGROW_AFTER:
                self._divisor //= 2
                self._successes = 0

    @property
    def mesh(self):
        """The tripod's :class:`~softtripod.fem.meshing.TripodMesh` (neutral-pose nodes, mm)."""
        return self.tripod.mesh

    @property
    def position(self) -> np.ndarray:
        """True P now, mm, shape (3,)."""
        self._require_reset()
        return self._P.copy()

    @property
    def angles(self) -> np.ndarray:
        """The arm angles now, rad, shape (3,)."""
        self._require_reset()
        return self._u.copy()


class FemTripodPlant(_SubsteppingPlant):
    """The FEM tripod plant: ``reset(u0)`` settles to static equilibrium, ``step(u, dt)`` advances.

    Parameters
    ----------
    config : FemPlantConfig, optional
        Mesh level, material, damping, law, integrator and internal step (defaults if omitted).
    disturbances : sequence of Push or AddedMass
        Perturbations, switched by the plant's clock.
    tripod : Tripod, optional
        A prebuilt tripod (its mesh and materials override those of ``config``).
    """

    def __init__(self, config: FemPlantConfig | None = None, disturbances=(),
                 tripod: Tripod | None = None):
        super().__init__()
        self.config = FemPlantConfig() if config is None else config
        self.disturbances = tuple(disturbances)
        self._tripod = tripod
        self._integ = None
        self._model = None

    # --- construction -------------------------------------------------------------------------
    def _check(self) -> None:
        if not isinstance(self.config, FemPlantConfig):
            raise ConfigError(f"The 'config' parameter of FemTripodPlant must be a FemPlantConfig; "
                              f"got {type(self.config).__name__}")
        self._check_disturbances()

    @property
    def tripod(self) -> Tripod:
        """The :class:`~softtripod.fem.tripod.Tripod` (mesh, actuation, markers), built on first use."""
        if self._tripod is None:
            self._check()
            c = self.config
            self._tripod = Tripod(level=c.mesh, young_kPa=c.young_kPa, poisson=c.poisson,
                                  mass_kg=c.mass_kg, law=c.law,
                                  top_piece_young_kPa=c.top_piece_young_kPa,
                                  rayleigh_mass=c.mass_damping, rayleigh_stiffness=c.damping,
                                  formulation=c.formulation, contact=c.contact,
                                  contact_stiffness_mN_mm=c.contact_stiffness_mN_mm,
                                  friction=c.friction)
        return self._tripod

    @property
    def model(self):
        """The current :class:`~softtripod.fem.model.FemModel` (rebuilt by each reset)."""
        self._require_reset()
        return self._model

    @property
    def integrator(self):
        """The FEM core integrator in use (its ``stats`` split the time per step)."""
        self._require_reset()
        return self._integ

    def _make_integrator(self, x, v):
        from ..fem import integrators
        cls = {"implicit-euler": integrators.ImplicitEuler,
               "newmark": integrators.Newmark}[self.config.integrator]
        integ = cls(self._model, self.tripod.fixed_nodes, newton_tol_mm=self.config.newton_tol_mm)
        integ.reset(x, v)
        return integ

    # --- Plant interface ----------------------------------------------------------------------
    def reset(self, u0=None) -> np.ndarray:
        """Settle at static equilibrium under gravity with servo angles ``u0`` (rad, default 0); t = 0.

        ``u0 = 0`` is the kit's rest pose (:meth:`Tripod.assembled_pose`, cached); other angles
        are reached from it by continuation (:meth:`Tripod.static_pose`).

        Returns
        -------
        ndarray, shape (3,)
            The true P, mm.

        Raises
        ------
        SimulationDiverged
            The static solve fails.
        """
        self._check()
        u0 = np.zeros(3) if u0 is None else as_vector(u0, "u0", "FemTripodPlant.reset", size=3)
        tripod = self.tripod
        model = tripod.build_model()
        added = [False] * len(self.disturbances)
        for i, d in enumerate(self.disturbances):
            if isinstance(d, AddedMass) and d.active(0.0):
                model.add_nodal_mass(tripod.leg_region(d.leg, d.position), d.mass_kg)
                added[i] = True
        x = tripod.static_pose(u0, model)
        # Only now, with the equilibrium found, is the previous state replaced (a failed reset
        # leaves the plant as it was).
        previous = self._model
        self._model = model
        try:
            self._integ = self._make_integrator(x, np.zeros_like(x))
        except Exception:
            self._model = previous
            raise
        self._added = added
        self._pushes = [d for d in self.disturbances if isinstance(d, Push)]
        self.step_times_s = {"integrator": 0.0, "actuation": 0.0, "output": 0.0}
        self._start(u0)
        return self._P.copy()

    def _substep(self, t: float, h: float, u_from: np.ndarray, u_to: np.ndarray) -> None:
        """One integrator step to t + h (a failed one leaves the integrator's state at t)."""
        times = self.step_times_s
        tic = _time.perf_counter()
        self._apply_masses(t + h)
        fixed = self.tripod.fixed_positions(u_to)
        force = self.tripod.push_force(self._pushes, t + h) if self._pushes else None
        if self._model.contact is not None:
            self._model.contact.set_angles(u_to, u_from)
        tac = _time.perf_counter()
        times["actuation"] += tac - tic
        try:
            self._integ.step(h, fixed, force)
        finally:
            times["integrator"] += _time.perf_counter() - tac

    def _output(self) -> np.ndarray:
        x = self._integ.x
        if not np.isfinite(x).all():
            raise SimulationDiverged("FemTripodPlant.step: non-finite node positions")
        return self.tripod.top_point(x)

    def _apply_masses(self, t: float) -> None:
        changed = False
        for i, d in enumerate(self.disturbances):
            if isinstance(d, AddedMass) and not self._added[i] and d.active(t):
                self._model.add_nodal_mass(self.tripod.leg_region(d.leg, d.position), d.mass_kg)
                self._added[i] = True
                changed = True
        if changed:
            # The integrator's factorisation holds the old mass matrix: restart it from the state.
            self._integ = self._make_integrator(self._integ.x.copy(), self._integ.v.copy())

    def markers(self) -> np.ndarray:
        """True positions of the three markers, shape (3, 3), mm; their centroid is P."""
        self._require_reset()
        return self.tripod.markers(self._integ.x)

    def snapshot(self) -> np.ndarray:
        """Copy of the node positions now, mm, shape (N, 3) (for rendering)."""
        self._require_reset()
        return np.array(self._integ.x, copy=True)

    def velocities(self) -> np.ndarray:
        """Copy of the node velocities now, mm/s, shape (N, 3)."""
        self._require_reset()
        return np.array(self._integ.v, copy=True)
