"""External perturbations of the paper's Section VI and Fig. 3, shared by every plant.

Forces are in mN (= kg mm s^-2, the unit of force in the mm-kg-s system), masses in kg, times in s.
A plant maps each perturbation onto its own model: the FEM tripod applies the force on the nodes
of a region of the named leg, the nominal plant turns it into an acceleration of P.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import ParameterError

__all__ = ["Push", "AddedMass"]


def _check_leg(leg: int, owner: str) -> None:
    if leg not in (1, 2, 3):
        raise ParameterError(f"The 'leg' parameter of {owner} must be 1, 2 or 3; got {leg!r}")


@dataclasses.dataclass(frozen=True)
class Push:
    """A temporary force on one leg (the pen of Fig. 3, centre), active for start_s <= t < start_s + duration_s.

    Parameters
    ----------
    start_s, duration_s : float
        Time window, s.
    force_mN : tuple of 3 floats
        Force vector in the robot frame, mN (1 N = 1000 mN).
    leg : int
        1, 2 or 3: the leg driven by that motor.
    position : float
        Where along the leg the force acts, as a fraction from the arm tip (0) to the top (1).
    ramp_s : float
        Rise and fall time of a linear ramp (a hand does not apply a step), s.
    """

    start_s: float
    duration_s: float
    force_mN: tuple[float, float, float]
    leg: int = 1
    position: float = 0.5
    ramp_s: float = 0.02

    def __post_init__(self):
        _check_leg(self.leg, "Push")
        if self.duration_s <= 0 or self.start_s < 0 or self.ramp_s < 0:
            raise ParameterError("Push needs start_s >= 0, duration_s > 0 and ramp_s >= 0")
        if not 0.0 <= self.position <= 1.0:
            raise ParameterError("The 'position' parameter of Push must be in [0, 1]; got "
                                 f"{self.position!r}")
        if len(self.force_mN) != 3 or not all(math.isfinite(f) for f in self.force_mN):
            raise ParameterError("The 'force_mN' parameter of Push must be 3 finite numbers; got "
                                 f"{self.force_mN!r}")

    def scale(self, t: float) -> float:
        """Fraction (0..1) of the force applied at time t (s): trapezoid with ramps of ramp_s."""
        t0, t1 = self.start_s, self.start_s + self.duration_s
        if t < t0 or t >= t1:
            return 0.0
        if self.ramp_s == 0:
            return 1.0
        return min(1.0, (t - t0) / self.ramp_s, (t1 - t) / self.ramp_s)

    def force(self, t: float) -> np.ndarray:
        """Force vector at time t, mN, shape (3,)."""
        return self.scale(t) * np.asarray(self.force_mN, float)

    @property
    def end_s(self) -> float:
        """Release time, s."""
        return self.start_s + self.duration_s


@dataclasses.dataclass(frozen=True)
class AddedMass:
    """A mass glued on one leg from ``start_s`` on (the permanent perturbation of Fig. 3, right).

    Parameters
    ----------
    mass_kg : float
        Added mass, kg (the kit's silicone part weighs 0.032 kg).
    leg : int
        1, 2 or 3.
    position : float
        Where along the leg, fraction from the arm tip (0) to the top (1).
    start_s : float
        When it is glued on, s (it stays).
    """

    mass_kg: float
    leg: int = 1
    position: float = 0.5
    start_s: float = 0.0

    def __post_init__(self):
        _check_leg(self.leg, "AddedMass")
        if not self.mass_kg > 0 or self.start_s < 0:
            raise ParameterError("AddedMass needs mass_kg > 0 and start_s >= 0; got "
                                 f"{self.mass_kg!r}, {self.start_s!r}")
        if not 0.0 <= self.position <= 1.0:
            raise ParameterError("The 'position' parameter of AddedMass must be in [0, 1]; got "
                                 f"{self.position!r}")

    def active(self, t: float) -> bool:
        """Whether the mass is on at time t (s)."""
        return t >= self.start_s
