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
from .servo_torque import SG90_STALL_TORQUE_NMM, TorqueServo, TorqueServoConfig

__all__ = ["FemPlantConfig", "FemTripodPlant", "build_fem_plant", "shared_tripod",
           "DEFAULT_INTERNAL_DT_S"]

#: Default internal FEM step, s: chosen by the study in docs/fem_convergence.md.
DEFAULT_INTERNAL_DT_S = 0.01
#: Newton's stopping tolerance of the FEM and reduced plants, mm.
DEFAULT_NEWTON_TOL_MM = 1e-4

#: Times an internal step may be halved when the integrator fails.
_MAX_HALVINGS = 6
#: Static stiffness of a clamp about its servo axis used by the stalled servo's rest search,
#: N.mm/rad (the coarse mesh's at rest: 140-160; the search only needs its order).
_YIELD_STIFFNESS = 150.0
#: Largest angle change per iteration of that search, rad (about 3 deg).
_REST_STEP_RAD = 0.05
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
    servo : str
        "ideal" (default: the clamps take the commanded angles whatever the load) or "sg90":
        the loaded servo of :mod:`softtripod.simulation.servo_torque` between the command and
        the clamp (stall torque, torque-speed line, dead band, gear compliance, 50 Hz pulse
        frame), driven by the clamps' elastic torque at the end of the previous internal step.
    servo_stall_torque_Nmm : float
        Stall torque of the "sg90" servo, N.mm (176.5 = 1.8 kgf.cm at 4.8 V).
    servo_gear_stiffness_Nmm_rad : float
        Gear-train stiffness of the "sg90" servo, N.mm/rad (2000; an assumption).
    damping_ratio : float, optional
        Modal damping ratio (0 < zeta < 1). When given, the Rayleigh pair (``mass_damping``,
        ``damping``) is replaced by the one that gives this ratio at the two modes
        ``damping_modes`` of the rest pose (:func:`softtripod.fem.modes.rayleigh_for_ratios`);
        silicone rubbers' loss factors of 0.1-0.3 put it at 0.05-0.15 (docs/fem.md). Default
        None: ``damping`` and ``mass_damping`` as given.
    damping_modes : tuple of 2 ints
        The rest pose's modes (1 = lowest) at which ``damping_ratio`` is met exactly ((1, 6):
        the first six, 50-85 Hz on the coarse mesh, then lie within 0.10-0.16 for 0.1).
    marker_height_mm : float
        Height of the markers above the top face, mm (>= 0; 5). SOFA's tutorial tracks a frame
        at the top face's centre (0 mm); docs/fem.md measures the sideways gain's change.
    marker_carrier : str
        "printed-ring" (default: the top piece's elements at ``top_piece_young_kPa``) or
        "silicone" (the kit's photo shows a bare silicone top: the top region takes the
        silicone's modulus, and the markers follow its best rigid fit).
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
    servo: Literal["ideal", "sg90"] = "ideal"
    servo_stall_torque_Nmm: float = SG90_STALL_TORQUE_NMM
    servo_gear_stiffness_Nmm_rad: float = 2000.0
    damping_ratio: float | None = None
    damping_modes: tuple[int, int] = (1, 6)
    marker_height_mm: float = 5.0
    marker_carrier: Literal["printed-ring", "silicone"] = "printed-ring"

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
        if self.damping_ratio is not None:
            z = self.damping_ratio
            if isinstance(z, bool) or not isinstance(z, (int, float)) or not 0.0 < z < 1.0:
                raise ParameterError(f"The 'damping_ratio' parameter of {owner} must be in (0, 1); "
                                     f"got {z!r}")
        modes = tuple(self.damping_modes)
        if (len(modes) != 2 or not all(isinstance(k, int) and not isinstance(k, bool)
                                       for k in modes) or not 1 <= modes[0] < modes[1] <= 30):
            raise ParameterError(f"The 'damping_modes' parameter of {owner} must be two "
                                 f"increasing mode numbers in 1..30; got {self.damping_modes!r}")
        object.__setattr__(self, "damping_modes", modes)
        if self.marker_carrier not in ("printed-ring", "silicone"):
            raise ParameterError(f"The 'marker_carrier' parameter of {owner} must be "
                                 f"'printed-ring' or 'silicone'; got {self.marker_carrier!r}")
        h = self.marker_height_mm
        if isinstance(h, bool) or not isinstance(h, (int, float)) or not 0.0 <= h < 100.0:
            raise ParameterError(f"The 'marker_height_mm' parameter of {owner} must be in "
                                 f"[0, 100) mm; got {h!r}")
        if self.servo not in ("ideal", "sg90"):
            raise ParameterError(f"The 'servo' parameter of {owner} must be 'ideal' or 'sg90'; "
                                 f"got {self.servo!r}")
        self.torque_servo_config()  # checks the servo's numbers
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

    def top_young_kPa(self) -> float:
        """Young's modulus of the top region's elements, kPa (the silicone's when bare)."""
        return self.young_kPa if self.marker_carrier == "silicone" else self.top_piece_young_kPa

    def rayleigh(self) -> tuple[float, float]:
        """(alpha 1/s, beta s) of the Rayleigh damping D = alpha M + beta K_w in use: from
        ``damping_ratio`` when given (fitted at ``damping_modes`` of the rest pose), else
        (``mass_damping``, ``damping``)."""
        if self.damping_ratio is None:
            return float(self.mass_damping), float(self.damping)
        return _fitted_rayleigh(self.mesh, float(self.young_kPa), float(self.poisson),
                                float(self.mass_kg), self.law, float(self.top_young_kPa()),
                                float(self.damping_ratio), self.damping_modes, self.formulation)

    def build_tripod(self) -> Tripod:
        """A new :class:`Tripod` of this mesh, material, damping and marker height."""
        alpha, beta = self.rayleigh()
        return Tripod(level=self.mesh, young_kPa=self.young_kPa, poisson=self.poisson,
                      mass_kg=self.mass_kg, law=self.law, top_piece_young_kPa=self.top_young_kPa(),
                      rayleigh_mass=alpha, rayleigh_stiffness=beta,
                      marker_height_mm=self.marker_height_mm, formulation=self.formulation,
                      contact=self.contact, contact_stiffness_mN_mm=self.contact_stiffness_mN_mm,
                      friction=self.friction)

    def torque_servo_config(self) -> TorqueServoConfig:
        """The loaded servo's parameters (used when ``servo = "sg90"``)."""
        return TorqueServoConfig(stall_torque_Nmm=self.servo_stall_torque_Nmm,
                                 gear_stiffness_Nmm_rad=self.servo_gear_stiffness_Nmm_rad)


@functools.lru_cache(maxsize=16)
def _fitted_rayleigh(mesh: str, young_kPa: float, poisson: float, mass_kg: float, law: str,
                     top_young_kPa: float, zeta: float, modes: tuple[int, int],
                     formulation: str = "standard") -> tuple[float, float]:
    """Rayleigh pair giving ``zeta`` at two modes of the rest pose (cached per material)."""
    from ..fem.modes import modes_about, rayleigh_for_ratios
    tripod = Tripod(level=mesh, young_kPa=young_kPa, poisson=poisson, mass_kg=mass_kg, law=law,
                    top_piece_young_kPa=top_young_kPa, formulation=formulation)
    found = modes_about(tripod.build_model(), tripod.fixed_nodes, tripod.assembled_pose(),
                        n_modes=modes[1])
    pick = [modes[0] - 1, modes[1] - 1]
    return rayleigh_for_ratios(zeta, found.omega[pick], found.kappa[pick])


@functools.lru_cache(maxsize=8)
def _cached_tripod(config: "FemPlantConfig") -> Tripod:
    return config.build_tripod()


def _tripod_key(config: "FemPlantConfig") -> "FemPlantConfig":
    """The config with only what the Tripod depends on (the integrator settings dropped)."""
    return FemPlantConfig(mesh=config.mesh, young_kPa=float(config.young_kPa),
                          poisson=float(config.poisson), mass_kg=float(config.mass_kg),
                          law=config.law, top_piece_young_kPa=float(config.top_young_kPa()),
                          mass_damping=float(config.mass_damping), damping=float(config.damping),
                          damping_ratio=config.damping_ratio, damping_modes=config.damping_modes,
                          marker_height_mm=float(config.marker_height_mm),
                          formulation=config.formulation, contact=bool(config.contact),
                          contact_stiffness_mN_mm=float(config.contact_stiffness_mN_mm),
                          friction=float(config.friction))


def shared_tripod(config: FemPlantConfig) -> Tripod:
    """The :class:`Tripod` of ``config``, built once per process and shared by every plant.

    A Tripod holds the mesh, the regions and the marker geometry, and is not changed by the
    plants that use it (each reset builds its own FEM model), so the runs of a study or a
    reproduction on one worker mesh and load the rest pose once per material, not once per run.

    Parameters
    ----------
    config : FemPlantConfig
        Mesh level, material, damping and markers (the integrator and servo settings do not
        enter the key).
    """
    return _cached_tripod(_tripod_key(config))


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

    #: Fixed-point iterations of the loaded servos' rest angle at reset.
    _SERVO_REST_ITERATIONS = 60

    @abc.abstractmethod
    def _elastic_clamp_torque(self) -> np.ndarray:
        """The clamp torques of the current positions alone (elastic and weight), N.mm, (3,).

        What drives the loaded servo: the damping and inertial reactions of the clamp nodes
        scale with 1 / h within an implicit step (a sudden turn of the clamp meets the
        neighbouring elements' damping at once), and fed back explicitly they make the servo
        loop unstable; their share of the torque is transient and is logged, not fed back.
        """

    @abc.abstractmethod
    def _static(self, u: np.ndarray) -> None:
        """Put the state at the static equilibrium with the clamps at angles u (rad)."""

    def _settle_servos(self, u0: np.ndarray) -> np.ndarray:
        """With ``servo = "sg90"``: the clamp angles where the loaded servos, commanded u0 (rad),
        hold the static pose (load torque = the servo's holding torque at theta); the state is
        left there and the servo model reset. Returns the clamp angles (rad); u0 for an ideal
        servo.

        A servo asked for more than its stall torque at u0 yields until the load falls to the
        stall torque; ``servo_stalled_at_reset`` is True if even that found no hold.
        """
        self.servo_stalled_at_reset = False
        if self.config.servo != "sg90":
            self._tservo = None
            return u0
        servo = TorqueServo(self.config.torque_servo_config())
        c = servo.config
        theta = u0.copy()
        # tau_load(theta) = tau_servo(theta) by a damped iteration whose slope bounds the true
        # one (the clamp's static stiffness plus the servo's stall / band): it never overshoots
        # the band's edge, where a Newton step would jump between the two slopes.
        slope = _YIELD_STIFFNESS + c.stall_torque_Nmm / c.effective_band_rad
        for _ in range(self._SERVO_REST_ITERATIONS):
            tau = self.clamp_torque_Nmm
            residual = tau - c.holding_torque_Nmm(u0, theta)
            if np.max(np.abs(residual)) < 0.01:
                break
            theta = theta - np.clip(residual / slope, -_REST_STEP_RAD, _REST_STEP_RAD)
            self._static(theta)
        tau = self.clamp_torque_Nmm
        self.servo_stalled_at_reset = bool(np.any(np.abs(tau) > c.stall_torque_Nmm * (1 + 1e-6)))
        servo.reset(theta, tau, target_rad=u0)
        self._tservo = servo
        self._tau = tau
        return theta

    def _start(self, u0: np.ndarray) -> None:
        """Clock and step bookkeeping of a reset at angles u0 (rad); sets P from ``_output``."""
        self._cmd = u0.copy()
        self._u = u0.copy()
        self._u_prev = u0.copy()
        self._time = 0.0
        self._dt = self.config.internal_dt_s
        u0 = self._settle_servos(u0)
        self._u = u0.copy()
        self._u_prev = u0.copy()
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
        u_start = self._cmd if self._tservo is not None else self._u
        u_from = u_start
        arm_start = self._u
        for j in range(1, n + 1):
            u_to = u_start + (u - u_start) * (j / n)
            self._advance(t0 + (j - 1) * h, h, u_from, u_to, 0)
            u_from = u_to
        tic = _time.perf_counter()
        self._u_prev = arm_start
        self._cmd = u.copy()
        if self._tservo is None:
            self._u = u.copy()
        self._time = t0 + dt
        self._dt = dt
        self._P = self._output()
        self.step_times_s["output"] += _time.perf_counter() - tic
        return self._P.copy()

    def _advance(self, t: float, h: float, u_from: np.ndarray, u_to: np.ndarray,
                 depth: int) -> None:
        """One internal step from t to t + h, halved (up to 6 times) where it fails.

        With a loaded servo, u_from and u_to are the commands; the servo turns them into the
        clamp angles under the torque of the previous step (restored if the step fails)."""
        servo = self._tservo
        if servo is not None:
            saved = (servo.angle.copy(), servo.target.copy(), servo.time, servo._next_pulse,
                     servo.torque.copy())
            arm_from = self._u
            arm_to = servo.advance(u_to, self._tau, h)
        else:
            arm_from, arm_to = u_from, u_to
        try:
            self._substep(t, h, arm_from, arm_to)
            if servo is not None:
                self._u = arm_to
                self._tau = self._elastic_clamp_torque()
        except SimulationDiverged:
            if servo is not None:
                servo.angle, servo.target, servo.time, servo._next_pulse, servo.torque = saved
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
        """The clamps' (arm) angles now, rad, shape (3,): the commanded ones for an ideal servo."""
        self._require_reset()
        return self._u.copy()

    def diagnostics(self) -> dict:
        """``tau``: the clamp torques (N.mm, (3,); ``tau_1_Nmm`` .. in a run's log); with a
        loaded servo also ``u_clamp``, the clamps' angles (rad; ``u_clamp_1_rad`` ..)."""
        out = {"tau": self.clamp_torque_Nmm}
        if self._tservo is not None:
            out["u_clamp"] = self._u.copy()
        return out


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
            self._tripod = self.config.build_tripod()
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
        self._u_static = u0.copy()
        self._v_fixed = np.zeros((tripod.fixed_nodes.size, 3))
        self._a_fixed = np.zeros_like(self._v_fixed)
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
        start = self._integ.x[self.tripod.fixed_nodes]
        try:
            self._integ.step(h, fixed, force)
        finally:
            times["integrator"] += _time.perf_counter() - tac
        # The clamps' velocity and acceleration by backward differences of their prescribed
        # positions (what implicit Euler uses; Newmark's trapezoidal relations make a prescribed
        # node's velocity and acceleration alternate from step to step).
        v_fixed = (fixed - start) / h
        self._a_fixed = (v_fixed - self._v_fixed) / h
        self._v_fixed = v_fixed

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

    @property
    def clamp_torque_Nmm(self) -> np.ndarray:
        """Torque each servo delivers to its clamp now, N.mm, shape (3,), positive along +u
        (:meth:`Tripod.clamp_torques`: the elastic, damping and inertial reactions of the clamp
        nodes, less their weight, about the servo axis)."""
        self._require_reset()
        integ = self._integ
        fixed = self.tripod.fixed_nodes
        v, a = integ.v.copy(), integ.a.copy()
        v[fixed], a[fixed] = self._v_fixed, self._a_fixed
        return self.tripod.clamp_torques(self._model, integ.x, v, a)

    def _elastic_clamp_torque(self) -> np.ndarray:
        return self.tripod.clamp_torques(self._model, self._integ.x)

    def _static(self, u: np.ndarray) -> None:
        x = self.tripod.continue_pose(self._model, self._u_static, self._integ.x, u)
        self._u_static = u.copy()
        self._integ.reset(x, np.zeros_like(x))

    def snapshot(self) -> np.ndarray:
        """Copy of the node positions now, mm, shape (N, 3) (for rendering)."""
        self._require_reset()
        return np.array(self._integ.x, copy=True)

    def velocities(self) -> np.ndarray:
        """Copy of the node velocities now, mm/s, shape (N, 3)."""
        self._require_reset()
        return np.array(self._integ.v, copy=True)
