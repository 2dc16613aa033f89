"""The element-free tripod: static map, modal dynamics and leg compliance, as a :class:`Plant`
(``kind = "surrogate"``).

The full FEM tripod ([fem.md]) is overdamped in its first modes (about 45 Hz at a damping ratio
above 1 with the default Rayleigh damping), so P follows a quasi-static target closely:

.. math:: \\ddot P = K (s(t) - P) - D \\dot P, \\qquad
          s(t) = P_s(u(t)) + \\sum_{\\text{pushes}} C(\\ell, \\sigma) F(t)
                 + \\sum_{\\text{masses}} C(\\ell, \\sigma) m g,

with P_s(u) the FEM's static equilibria over the servo cube
(:func:`~softtripod.fem.workspace.cached_static_map`, a tensor cubic spline), K and D
symmetric under the tripod's three-fold symmetry (diag(k_h, k_v, k_h), diag(d_h, d_v, d_h), s^-2
and s^-1) fitted to full-FEM runs by output error, and C(leg, sigma) the static compliance of P to
a force at fraction sigma of a leg (mm/mN), from full-FEM runs under constant pushes. Each step
is the exact first-order-hold discretisation of the linear dynamics (s linear in time over the
step), so any step length is stable.

Physics it follows without retraining: ``young_kPa`` scales K and D (stiffness over the same
mass: frequencies go as sqrt(E)) and the compliance (as 1/E); ``damping`` scales D (the Rayleigh
stiffness term). It does not follow E in the static map (the legs' sag under gravity changes
with E): a modulus or a damping away from the trained one, angles outside the trained range, or
forces much larger than the trained ones raise :class:`SurrogateExtrapolationWarning`.

Units: mm, kg, s, rad; forces mN.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings
from pathlib import Path
from typing import Literal

import numpy as np

from .._validation import as_vector, check_positive
from ..errors import DataFileError, NotResetError, ParameterError, ParameterTypeError, SimulationDiverged
from ..model.frame import GRAVITY_MM_S2
from .disturbances import AddedMass, Push
from .mocap import DEFAULT_MARKER_OFFSETS_MM
from .plant import Plant
from .surrogate_kernels import STATE, SurrogateKernel, static_point, surrogate_markers, surrogate_step

__all__ = ["SurrogateModel", "SurrogatePlant", "SurrogatePlantConfig", "build_surrogate_plant",
           "SurrogateExtrapolationWarning", "SURROGATE_FORMAT"]

#: Version of the file format (part of the cache key).
SURROGATE_FORMAT = 1
#: How far outside the trained angles a step may go before a warning, rad (one servo degree:
#: the servos hold their lower limit 0.12 deg below it).
ANGLE_TOLERANCE_RAD = math.radians(1.0)
#: Pushes up to this many times the compliance runs' force are accepted without a warning (P is
#: linear in the force to about 1 % up to the 1.1 N pushes of the training runs).
FORCE_FACTOR = 3.0
#: Relative change of E or damping from the trained values accepted without a warning.
PHYSICS_TOLERANCE = 0.05


def leg_rotations() -> np.ndarray:
    """(3, 3, 3): the rotations about y taking leg 1's frame to leg k's (motor azimuths 0, 120,
    240 deg: the x axis goes to (cos phi_k, 0, sin phi_k))."""
    out = np.empty((3, 3, 3))
    for k in range(3):
        phi = 2.0 * math.pi * k / 3.0
        c, s = math.cos(phi), math.sin(phi)
        out[k] = [[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]]
    return out


_ROTATIONS = leg_rotations()


class SurrogateExtrapolationWarning(UserWarning):
    """The element-free model is used outside the data it was trained on."""


@dataclasses.dataclass(frozen=True)
class SurrogateModel:
    """What the element-free plant is made of (trained by
    :func:`~softtripod.simulation.surrogate_training.train_surrogate`).

    Parameters
    ----------
    knots : ndarray, shape (n + 4,)
        Knots of the static map's cubic B-spline, rad (the same for the three arms).
    coef : ndarray, shape (n, n, n, 3)
        Its coefficients, mm.
    range_rad : (float, float)
        Trained servo angles, rad.
    stiffness : ndarray, shape (3,)
        Diagonal of K, s^-2.
    damping : ndarray, shape (3,)
        Diagonal of D, s^-1.
    lead_s : ndarray, shape (3,)
        The target leads the static map by lead_s * dP_s/dt (s): the drag of the moving clamps
        on the legs through the damping.
    force_lag_s : float
        Time constant of the first-order lag of the perturbations' displacement, s.
    compliance : ndarray, shape (a, a, a, m, 3, 3)
        dP/dF of a force at each trained fraction of leg 1, at each pose of the grid
        ``compliance_angles``^3, mm/mN (the other legs by the three-fold symmetry).
    compliance_angles : ndarray, shape (a,)
        Each arm's angles of that grid, rad (trilinear between, clamped outside).
    correction : ndarray, shape (3, m, 3, 3)
        Each leg's compliance at rest minus leg 1's turned into its frame, mm/mN (the legs'
        meshes are not exact copies).
    positions : ndarray, shape (m,)
        The trained fractions along a leg (increasing, > 0).
    force_mN : float
        Magnitude of the trained pushes, mN.
    young_kPa, rayleigh_damping : float
        The FEM's modulus (kPa) and stiffness-proportional damping (s) of the training.
    mesh : str
        The FEM mesh of the training.
    """

    knots: np.ndarray
    coef: np.ndarray
    range_rad: tuple
    stiffness: np.ndarray
    damping: np.ndarray
    lead_s: np.ndarray
    force_lag_s: float
    compliance: np.ndarray
    compliance_angles: np.ndarray
    correction: np.ndarray
    positions: np.ndarray
    force_mN: float
    young_kPa: float
    rayleigh_damping: float
    mesh: str = "custom"

    def P_static(self, u) -> np.ndarray:
        """P_s(u) (mm, (3,)) at arm angles ``u`` (rad, (3,))."""
        out = np.empty(3)
        static_point(self.knots, self.coef, np.ascontiguousarray(as_vector(u, "u", "SurrogateModel.P_static", 3)), out)
        return out

    def save(self, path) -> None:
        """Write the model to ``path`` (.npz)."""
        np.savez(path, format=SURROGATE_FORMAT, knots=self.knots, coef=self.coef,
                 range_rad=np.asarray(self.range_rad), stiffness=self.stiffness,
                 damping=self.damping, lead_s=self.lead_s, force_lag_s=self.force_lag_s,
                 compliance=self.compliance,
                 compliance_angles=self.compliance_angles, correction=self.correction,
                 positions=self.positions,
                 force_mN=self.force_mN, young_kPa=self.young_kPa,
                 rayleigh_damping=self.rayleigh_damping, mesh=np.array(self.mesh))

    @classmethod
    def load(cls, path) -> "SurrogateModel":
        """Read a model written by :meth:`save`; ``DataFileError`` if it is not one."""
        try:
            with np.load(path) as d:
                if int(d["format"]) != SURROGATE_FORMAT:
                    raise DataFileError(f"{path}: element-free model format {int(d['format'])}, "
                                        f"expected {SURROGATE_FORMAT}")
                return cls(np.array(d["knots"]), np.array(d["coef"]), tuple(d["range_rad"]),
                           np.array(d["stiffness"]), np.array(d["damping"]),
                           np.array(d["lead_s"]), float(d["force_lag_s"]),
                           np.array(d["compliance"]),
                           np.array(d["compliance_angles"]), np.array(d["correction"]),
                           np.array(d["positions"]),
                           float(d["force_mN"]), float(d["young_kPa"]),
                           float(d["rayleigh_damping"]), str(d["mesh"]))
        except (OSError, KeyError, ValueError) as exc:
            raise DataFileError(f"{path}: not an element-free tripod model ({exc})") from exc


def _expm2(M: np.ndarray) -> np.ndarray:
    """e^M of a real 2 x 2 matrix in closed form: e^(tau) (cosh q I + sinh(q)/q (M - tau I)), tau
    = tr M / 2, q^2 = tau^2 - det M, written without overflow for large |q|."""
    tau = 0.5 * (M[0, 0] + M[1, 1])
    q2 = tau * tau - (M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0])
    N = M - tau * np.eye(2)
    if q2 > 1e-12:
        q = math.sqrt(q2)
        c = 0.5 * (math.exp(tau + q) + math.exp(tau - q))
        sq = 0.5 * (math.exp(tau + q) - math.exp(tau - q)) / q
    elif q2 < -1e-12:
        w = math.sqrt(-q2)
        c = math.exp(tau) * math.cos(w)
        sq = math.exp(tau) * math.sin(w) / w
    else:
        c = math.exp(tau) * (1.0 + 0.5 * q2)
        sq = math.exp(tau) * (1.0 + q2 / 6.0)
    return c * np.eye(2) + sq * N


@functools.lru_cache(maxsize=64)
def _discretise_cached(stiffness: tuple, damping: tuple, dt: float):
    phi, g0, g1 = np.zeros((6, 6)), np.zeros((6, 3)), np.zeros((6, 3))
    for i, (k, d) in enumerate(zip(stiffness, damping)):
        A = np.array([[0.0, 1.0], [-k, -d]])
        B = np.array([0.0, k])
        E = _expm2(A * dt)
        A_inv = np.array([[-d, -1.0], [k, 0.0]]) / k
        A_inv_B = np.array([-1.0, 0.0])               # A^-1 B, exactly
        G0 = A_inv @ ((E - np.eye(2)) @ B)
        G1 = -A_inv_B + A_inv @ (A_inv @ ((E - np.eye(2)) @ B)) / dt
        rows = [i, 3 + i]
        phi[np.ix_(rows, rows)] = E
        g0[rows, i] = G0
        g1[rows, i] = G1
    for a in (phi, g0, g1):
        a.flags.writeable = False
    return phi, g0, g1


def lag_coefficients(tau_s: float, dt: float) -> np.ndarray:
    """(a, b0, b1) of a first-order lag y' = (r - y) / tau with r linear over a step of ``dt``
    s: y+ = a y + b0 r0 + b1 (r1 - r0) (exact; tau = 0 gives y+ = r1)."""
    if tau_s <= 0.0:
        return np.array([0.0, 1.0, 1.0])
    a = math.exp(-dt / tau_s)
    return np.array([a, 1.0 - a, 1.0 - tau_s * (1.0 - a) / dt])


def discretise(stiffness, damping, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Phi (6, 6), G0 (6, 3), G1 (6, 3)) of x' = A x + B s with s linear over a step of ``dt`` s:
    x+ = Phi x + G0 s0 + G1 (s1 - s0) (exact), A = [[0, I], [-K, -D]], B = [[0], [K]], K and D
    diagonal (``stiffness`` s^-2, ``damping`` s^-1, (3,) each).

    Per axis: Phi = e^(A h), G0 = A^-1 (Phi - I) B, G1 = -A^-1 B + A^-2 (Phi - I) B / h (the
    integrals of e^(A sigma) B against 1 and against the ramp). Cached (read-only arrays).
    """
    phi, g0, g1 = _discretise_cached(tuple(float(v) for v in stiffness),
                                     tuple(float(v) for v in damping), float(dt))
    return phi.copy(), g0.copy(), g1.copy()


@dataclasses.dataclass(frozen=True)
class SurrogatePlantConfig:
    """The [plant] table of a scenario with ``kind = "surrogate"``.

    Parameters
    ----------
    mesh : "coarse" | "medium" | "fine"
        The FEM mesh the model is trained on (default coarse).
    young_kPa : float
        Silicone modulus, kPa (> 0); default 250, the training value. Others scale the dynamics
        and compliance and warn (the static map keeps the trained sag).
    damping : float
        Rayleigh stiffness damping, s (> 0); default 0.01, the training value; scales D.
    model : str, optional
        A model file (``SurrogateModel.save``); default: trained on first use and cached.
    """

    mesh: Literal["coarse", "medium", "fine"] = "coarse"
    young_kPa: float = 250.0
    damping: float = 0.01
    model: str | None = None

    def __post_init__(self):
        if self.mesh not in ("coarse", "medium", "fine"):
            raise ParameterError(f"The 'mesh' parameter of SurrogatePlantConfig must be 'coarse', "
                                 f"'medium' or 'fine'; got {self.mesh!r}")
        check_positive(self.young_kPa, "young_kPa", "SurrogatePlantConfig")
        check_positive(self.damping, "damping", "SurrogatePlantConfig")


class SurrogatePlant(Plant):
    """The element-free tripod as a :class:`Plant` (module docstring for the model).

    Parameters
    ----------
    config : SurrogatePlantConfig, optional
        Mesh of the training, modulus and damping.
    disturbances : sequence of Push or AddedMass
        Perturbations switched by the plant's clock.
    model : SurrogateModel, optional
        A trained model (default: ``config.model``'s file, else the cached one of the mesh).
    marker_offsets_mm : array_like, shape (3, 3)
        Marker positions relative to P, mm (the markers translate with P).
    """

    kind = "surrogate"

    def __init__(self, config: SurrogatePlantConfig | None = None, disturbances=(),
                 model: SurrogateModel | None = None, marker_offsets_mm=DEFAULT_MARKER_OFFSETS_MM):
        super().__init__()
        self.config = config
        self.disturbances = tuple(disturbances)
        self.model = model
        self.marker_offsets_mm = marker_offsets_mm

    def _finalise(self) -> None:
        owner = "SurrogatePlant"
        cfg = SurrogatePlantConfig() if self.config is None else self.config
        if not isinstance(cfg, SurrogatePlantConfig):
            raise ParameterTypeError(f"The 'config' parameter of {owner} must be a "
                                     f"SurrogatePlantConfig; got {type(cfg).__name__}")
        if self.model is None:
            from .surrogate_training import surrogate_model
            self.model = (SurrogateModel.load(cfg.model) if cfg.model is not None
                          else surrogate_model(cfg.mesh))
        m = self.model
        if not isinstance(m, SurrogateModel):
            raise ParameterTypeError(f"The 'model' parameter of {owner} must be a SurrogateModel; "
                                     f"got {type(m).__name__}")
        e_ratio = cfg.young_kPa / m.young_kPa
        d_ratio = cfg.damping / m.rayleigh_damping
        for name, ratio in (("young_kPa", e_ratio), ("damping", d_ratio)):
            if abs(ratio - 1.0) > PHYSICS_TOLERANCE:
                warnings.warn(f"SurrogatePlant: {name} = {getattr(cfg, name):g} is {ratio:.3g} times "
                              f"the trained value; the dynamics are rescaled, the static map is not",
                              SurrogateExtrapolationWarning, stacklevel=3)
        self._stiffness = m.stiffness * e_ratio
        self._damping = m.damping * e_ratio * d_ratio
        # the lead is a damping over a stiffness: it scales with the damping alone
        self._lead = np.ascontiguousarray(m.lead_s * d_ratio)
        self._force_lag = float(m.force_lag_s) * d_ratio
        self._compliance = np.ascontiguousarray(m.compliance / e_ratio)
        self._correction = np.ascontiguousarray(m.correction / e_ratio)
        pushes, push_legs, masses, mass_legs = [], [], [], []
        for i, dist in enumerate(self.disturbances):
            if isinstance(dist, Push):
                f = float(np.linalg.norm(dist.force_mN))
                if f > FORCE_FACTOR * m.force_mN:
                    warnings.warn(f"SurrogatePlant: a push of {f:.0f} mN, more than {FORCE_FACTOR:g} "
                                  f"times the trained {m.force_mN:.0f} mN (the compliance is linear)",
                                  SurrogateExtrapolationWarning, stacklevel=3)
                pushes.append([dist.start_s, dist.end_s, dist.ramp_s, dist.position, *dist.force_mN])
                push_legs.append(dist.leg - 1)
            elif isinstance(dist, AddedMass):
                masses.append([dist.start_s, dist.position, dist.mass_kg, *GRAVITY_MM_S2])
                mass_legs.append(dist.leg - 1)
            else:
                raise ParameterTypeError(f"The 'disturbances' parameter of {owner} must hold Push or "
                                         f"AddedMass; item {i} is {type(dist).__name__}")
        self._pushes = np.array(pushes, float).reshape(-1, 7)
        self._push_legs = np.array(push_legs, np.int64)
        self._masses = np.array(masses, float).reshape(-1, 6)
        self._mass_legs = np.array(mass_legs, np.int64)
        self._offsets = np.ascontiguousarray(np.asarray(self.marker_offsets_mm, float))
        if self._offsets.shape != (3, 3):
            raise ParameterError(f"The 'marker_offsets_mm' parameter of {owner} must have shape "
                                 f"(3, 3); got {self._offsets.shape}")
        lo, hi = m.range_rad
        self._lo, self._hi = lo - ANGLE_TOLERANCE_RAD, hi + ANGLE_TOLERANCE_RAD
        self._dt = None

    def kernel(self, dt: float) -> tuple[SurrogateKernel, np.ndarray]:
        """(kernel records for steps of ``dt`` s, state record) of :func:`surrogate_step`."""
        self._require_reset()
        if self._dt != dt:
            self._phi, self._g0, self._g1 = discretise(self._stiffness, self._damping, dt)
            self._dt = dt
        m = self.model
        k = SurrogateKernel(m.knots, m.coef, self._phi, self._g0, self._g1, self._lead,
                            lag_coefficients(self._force_lag, dt),
                            self._compliance, m.compliance_angles, self._correction, _ROTATIONS,
                            m.positions, self._pushes, self._push_legs, self._masses,
                            self._mass_legs, np.empty((6, 6)), np.empty((5, 4)))
        return k, self._state

    def _require_reset(self) -> None:
        if getattr(self, "_state", None) is None:
            raise NotResetError(f"{type(self).__name__}.step() called before reset()")

    @property
    def time(self) -> float:
        """Plant time, s (0 after :meth:`reset`)."""
        self._require_reset()
        return float(self._state[0]["t"])

    def _check_angles(self, u: np.ndarray, owner: str) -> None:
        if np.any(u < self._lo) or np.any(u > self._hi):
            warnings.warn(f"{owner}: arm angles {np.degrees(u).round(2).tolist()} deg leave the trained "
                          f"range {math.degrees(self.model.range_rad[0]):.2f} .. "
                          f"{math.degrees(self.model.range_rad[1]):.2f} deg (extrapolated)",
                          SurrogateExtrapolationWarning, stacklevel=3)

    def reset(self, u0=None) -> np.ndarray:
        """Start at rest at the static equilibrium under ``u0`` (rad, default zeros); t = 0. Returns P (mm)."""
        self._finalise()
        u0 = np.zeros(3) if u0 is None else as_vector(u0, "u0", "SurrogatePlant.reset", 3)
        self._check_angles(u0, "SurrogatePlant.reset")
        state = np.zeros(1, STATE)
        self._state = state
        self._phi = self._g0 = self._g1 = np.zeros((6, 6))   # the target needs no dynamics
        self._dt = None
        k = SurrogateKernel(self.model.knots, self.model.coef, self._phi, self._g0, self._g1,
                            self._lead, lag_coefficients(0.0, 1.0), self._compliance,
                            self.model.compliance_angles, self._correction, _ROTATIONS, self.model.positions, self._pushes,
                            self._push_legs, self._masses, self._mass_legs, np.empty((6, 6)),
                            np.empty((5, 4)))
        s = np.empty(3)
        from .surrogate_kernels import target
        target(k, np.ascontiguousarray(u0), 0.0, s)
        state["x"][0, :3] = s
        state["s"] = s
        state["ps"] = self.model.P_static(u0)
        state["d"] = state["dr"] = s - state["ps"][0]
        state["u"] = u0
        self._x = state["x"][0]
        self._kernels = {}
        return s.copy()

    def step(self, u, dt: float) -> np.ndarray:
        """Advance by ``dt`` s (> 0) to arm angles ``u`` (rad, (3,)); return true P (mm).

        Warns (:class:`SurrogateExtrapolationWarning`) outside the trained angles; raises
        ``SimulationDiverged`` on a non-finite state (the state before the step is kept).
        """
        self._require_reset()
        u = np.ascontiguousarray(as_vector(u, "u", "SurrogatePlant.step", 3))
        dt = check_positive(dt, "dt", "SurrogatePlant.step")
        self._check_angles(u, "SurrogatePlant.step")
        k = self._kernels.get(dt)
        if k is None:
            k = self._kernels[dt] = self.kernel(dt)[0]
        if not surrogate_step(k, self._state, u, dt):
            raise SimulationDiverged(f"SurrogatePlant: non-finite state at t = {self.time + dt:.6g} s")
        return self._x[:3].copy()

    @property
    def position(self) -> np.ndarray:
        """True P now, mm, (3,)."""
        self._require_reset()
        return self._x[:3].copy()

    @property
    def velocity(self) -> np.ndarray:
        """True P' now, mm/s, (3,)."""
        self._require_reset()
        return self._x[3:].copy()

    def markers(self) -> np.ndarray:
        """True marker positions, mm, (3, 3): P plus the fixed offsets (the top piece translates)."""
        self._require_reset()
        out = np.empty((3, 3))
        surrogate_markers(self._state, self._offsets, out)
        return out


def build_surrogate_plant(table: dict, disturbances=(), path: str = "plant",
                          base_dir: Path | None = None) -> SurrogatePlant:
    """Build the element-free plant from a scenario's [plant] table (strict; "kind" is ignored).

    Parameters
    ----------
    table : dict
        The parsed TOML table, keys of :class:`SurrogatePlantConfig` (plus "kind").
    disturbances : sequence of Push or AddedMass
        The scenario's perturbations.
    path : str
        Dotted name of the table, for error messages.
    base_dir : Path, optional
        Directory a relative ``model`` path is taken from (the scenario's).
    """
    from ..config import from_dict
    from ..errors import ConfigError

    if not isinstance(table, dict):
        raise ConfigError(f"'{path}' must be a table; got {table!r}")
    config = from_dict(SurrogatePlantConfig, {k: v for k, v in table.items() if k != "kind"}, path)
    if config.model is not None and base_dir is not None and not Path(config.model).is_absolute():
        config = dataclasses.replace(config, model=str(Path(base_dir) / config.model))
    return SurrogatePlant(config, tuple(disturbances))
