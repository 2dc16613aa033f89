"""The plants an environment can drive, their domain randomisation and their static maps.

``plant``: "nominal" (:func:`~softtripod.simulation.nominal_plant.synthetic_model`, a damped
3 Hz tripod-like model resting where the FEM tripod holds P, as the emulator's), "surrogate" (the
element-free tripod, :mod:`softtripod.simulation.surrogate_plant`), "reduced" (POD/ECSW,
:mod:`softtripod.simulation.reduced_plant`) or "fem" (:mod:`softtripod.simulation.fem_plant`).

Domain randomisation (:class:`Randomisation`) draws, at each reset, a modulus and a damping from
the plausible ranges of NOTES.md (E from half to twice SOFA's 250 kPa; Rayleigh stiffness damping
0.005-0.05 s), per-motor input gains, the servo's lag and the motion capture's latency and noise.
On the nominal plant the modulus scales the natural frequency as sqrt(E) and the damping ratio
as sqrt(E) times the damping (stiffness-proportional damping: zeta = beta omega / 2).

Units: mm, s, rad, kPa.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import ParameterError
from ..hardware.emulated_robot import EMULATED_REST_POSITION_MM
from ..simulation.nominal_plant import NominalPlant, synthetic_model
from ..simulation.uncertainty import UncertaintyConfig

__all__ = ["PLANT_KINDS", "Physics", "Randomisation", "build_plant", "static_map_of"]

PLANT_KINDS = ("nominal", "surrogate", "reduced", "fem")
_YOUNG_KPA, _DAMPING_S = 250.0, 0.01


@dataclasses.dataclass(frozen=True)
class Physics:
    """One draw of the physics (the defaults: the trained, nominal values).

    Parameters
    ----------
    young_scale : float
        E / 250 kPa.
    damping_s : float
        Rayleigh stiffness damping, s.
    input_scale : tuple of 3 floats
        Per-motor gain of the servo input (nominal plant only).
    servo_time_constant_s : float
        The servo's first-order lag, s.
    latency_s : float
        Motion-capture latency, s.
    noise_mm : float
        Marker noise (standard deviation per coordinate), mm.
    """

    young_scale: float = 1.0
    damping_s: float = _DAMPING_S
    input_scale: tuple = (1.0, 1.0, 1.0)
    servo_time_constant_s: float = 0.02
    latency_s: float = 0.005
    noise_mm: float = 0.2


@dataclasses.dataclass(frozen=True)
class Randomisation:
    """Ranges (low, high) drawn uniformly at each reset (log-uniform for the modulus and damping).

    Parameters
    ----------
    young_scale : (float, float)
        E / 250 kPa; default (0.5, 2).
    damping_s : (float, float)
        Rayleigh stiffness damping, s; default (0.005, 0.05).
    input_scale : (float, float)
        Per-motor input gain (nominal plant); default (0.85, 1.15).
    servo_time_constant_s : (float, float)
        Servo lag, s; default (0.01, 0.04).
    latency_s : (float, float)
        Capture latency, s; default (0.003, 0.008) (within the 8.3 ms frame period at 120 Hz).
    noise_mm : (float, float)
        Marker noise, mm; default (0.1, 0.4).
    """

    young_scale: tuple = (0.5, 2.0)
    damping_s: tuple = (0.005, 0.05)
    input_scale: tuple = (0.85, 1.15)
    servo_time_constant_s: tuple = (0.01, 0.04)
    latency_s: tuple = (0.003, 0.008)
    noise_mm: tuple = (0.1, 0.4)

    def draw(self, rng: np.random.Generator) -> Physics:
        """One :class:`Physics` from ``rng``."""
        def log_uniform(lo, hi):
            return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        return Physics(young_scale=log_uniform(*self.young_scale),
                       damping_s=log_uniform(*self.damping_s),
                       input_scale=tuple(float(v) for v in rng.uniform(*self.input_scale, 3)),
                       servo_time_constant_s=float(rng.uniform(*self.servo_time_constant_s)),
                       latency_s=float(rng.uniform(*self.latency_s)),
                       noise_mm=float(rng.uniform(*self.noise_mm)))


def build_plant(kind: str, mesh: str, physics: Physics, disturbances=(), surrogate=None):
    """The plant ``kind`` (:data:`PLANT_KINDS`) of FEM mesh ``mesh`` with ``physics`` and
    ``disturbances`` (``surrogate``: a loaded
    :class:`~softtripod.simulation.surrogate_plant.SurrogateModel` to reuse)."""
    young = _YOUNG_KPA * physics.young_scale
    if kind == "nominal":
        w_scale = math.sqrt(physics.young_scale)
        zeta = 0.3 * w_scale * physics.damping_s / _DAMPING_S
        model = synthetic_model(natural_frequency_hz=3.0 * w_scale, damping_ratio=zeta)
        unc = UncertaintyConfig(rest_position_mm=EMULATED_REST_POSITION_MM,
                                input_scale=physics.input_scale)
        return NominalPlant(model, unc, disturbances)
    if kind == "surrogate":
        from ..simulation.surrogate_plant import SurrogatePlant, SurrogatePlantConfig
        return SurrogatePlant(SurrogatePlantConfig(mesh, young, physics.damping_s), disturbances,
                              model=surrogate)
    if kind == "fem":
        from ..simulation.fem_plant import FemPlantConfig, FemTripodPlant
        return FemTripodPlant(FemPlantConfig(mesh=mesh, young_kPa=young, damping=physics.damping_s),
                              disturbances)
    if kind == "reduced":
        from ..simulation.reduced_plant import ReducedPlantConfig, ReducedTripodPlant
        return ReducedTripodPlant(ReducedPlantConfig(mesh=mesh, young_kPa=young,
                                                     damping=physics.damping_s), disturbances)
    raise ParameterError(f"The 'plant' parameter of the tripod env must be one of "
                         f"{', '.join(PLANT_KINDS)}; got {kind!r}")


def static_map_of(plant, kind: str, mesh: str):
    """A function U ((n, 3) rad) -> P_s ((n, 3) mm): the static equilibria of ``plant``, of plant
    kind ``kind`` and FEM mesh ``mesh`` (nominal: its
    static gain, exact for the linear model; the others: the FEM's static map of the mesh)."""
    if kind == "nominal":
        P0 = plant.equilibrium(np.zeros(3))
        J = np.column_stack([plant.equilibrium(np.eye(3)[i] * 0.1) - P0 for i in range(3)]) / 0.1

        def linear(U):
            return P0 + np.asarray(U, float) @ J.T
        return linear
    if kind == "surrogate":
        from ..simulation.surrogate_kernels import static_points
        model = plant.model

        def spline(U):
            U = np.ascontiguousarray(U, dtype=float).reshape(-1, 3)
            out = np.empty_like(U)
            static_points(model.knots, model.coef, U, out)
            return out
        return spline
    from ..fem.workspace import cached_static_map
    from ..simulation.fem_plant import FemPlantConfig, shared_tripod
    smap = cached_static_map(shared_tripod(FemPlantConfig(mesh=mesh)))
    return smap.P
