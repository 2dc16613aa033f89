"""The uncertainty d(t) of the paper's (3) that a :class:`~softtripod.simulation.nominal_plant.NominalPlant` adds.

The true plant is the nominal model (2) with mismatched parameters, a cubic stiffness, a shifted
rest position and time-varying external accelerations::

    P'' = s_v A_v P' + s_p A_p (P - P_rest) + B diag(s_u) u - k3 (P - P_rest)^3
          + a_offset 1[t >= t_offset] + a_sine sin(2 pi f t)                      (+ perturbations)

(cube elementwise), so that, against the controller's nominal model, d = P'' - A_v P' - A_p P - B u
collects every term above that the nominal model lacks. Units: mm, s, rad.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import ParameterError

__all__ = ["UncertaintyConfig"]


def _finite_vector(value, name: str, owner: str, size: int = 3) -> tuple[float, ...]:
    try:
        vec = tuple(float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"The '{name}' parameter of {owner} must be {size} numbers; got "
                             f"{value!r}") from exc
    if len(vec) != size or not all(math.isfinite(v) for v in vec):
        raise ParameterError(f"The '{name}' parameter of {owner} must be {size} finite numbers; "
                             f"got {value!r}")
    return vec


@dataclasses.dataclass(frozen=True)
class UncertaintyConfig:
    """How the true plant departs from the nominal model (every default means "no mismatch").

    Parameters
    ----------
    damping_scale : float
        s_v, multiplies A_v (>= 0).
    stiffness_scale : float
        s_p, multiplies A_p (>= 0).
    input_scale : tuple of 3 floats
        s_u, multiplies each column of B (> 0): a servo weaker or stronger than modelled. The
        compensation stays stable only while each scale lies in (0, 2) (the estimate of d holds
        (B_true - B) u of the previous sample, which the law cancels one sample late).
    cubic_stiffness_per_s2_mm2 : float
        k3 (>= 0), 1/(s^2 mm^2): a hardening spring, k3 (P - P_rest)^3 per axis.
    rest_position_mm : tuple of 3 floats
        P_rest: where the true plant rests at u = 0, mm (the nominal model's is the origin).
    offset_acceleration_mm_s2 : tuple of 3 floats
        a_offset: a permanent extra acceleration (a constant force over the effective mass), mm/s^2.
    offset_start_s : float
        When the permanent offset appears, s (>= 0).
    sine_acceleration_mm_s2 : tuple of 3 floats
        a_sine: amplitude of a sinusoidal acceleration, mm/s^2.
    sine_frequency_hz : float
        f, its frequency, Hz (>= 0).
    """

    damping_scale: float = 1.0
    stiffness_scale: float = 1.0
    input_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    cubic_stiffness_per_s2_mm2: float = 0.0
    rest_position_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offset_acceleration_mm_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    offset_start_s: float = 0.0
    sine_acceleration_mm_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sine_frequency_hz: float = 0.0

    def __post_init__(self):
        owner = "UncertaintyConfig"
        for name in ("damping_scale", "stiffness_scale", "cubic_stiffness_per_s2_mm2",
                     "offset_start_s", "sine_frequency_hz"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(f"The '{name}' parameter of {owner} must be >= 0; got "
                                     f"{value!r}")
            object.__setattr__(self, name, value)
        for name in ("input_scale", "rest_position_mm", "offset_acceleration_mm_s2",
                     "sine_acceleration_mm_s2"):
            object.__setattr__(self, name, _finite_vector(getattr(self, name), name, owner))
        if not all(s > 0 for s in self.input_scale):
            raise ParameterError(f"The 'input_scale' parameter of {owner} must be > 0; got "
                                 f"{self.input_scale!r}")

    def true_matrices(self, model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A_v, A_p, B) of the true plant from a NominalModel (1/s, 1/s^2, mm/(s^2 rad))."""
        return (self.damping_scale * np.asarray(model.A_v),
                self.stiffness_scale * np.asarray(model.A_p),
                np.asarray(model.B) * np.asarray(self.input_scale))
