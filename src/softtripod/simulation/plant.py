"""The plant interface: servo arm angles in, true position of the top point P out.

Every simulated robot (the nominal model with uncertainty, the FEM tripod) implements
:class:`Plant`; the closed-loop runner composes it with a servo model before it and a motion-capture
model after it, so that the same controllers also drive the real robot through the hardware drivers.
"""

from __future__ import annotations

import abc

import numpy as np

from ..errors import NotResetError

__all__ = ["Plant"]


class Plant(abc.ABC):
    """Abstract plant: ``reset()`` then ``step(u, dt)`` repeatedly.

    Conventions: P in mm in the robot frame (:mod:`softtripod.model.frame`); u are the three servo
    arm angles in rad from the kit's rest pose (sign and range: :mod:`softtripod.model.angles`); time in s. ``u`` given to
    ``step`` is the arm angle reached at the end of the step; a plant may interpolate linearly from
    the previous one within the step. Plants hold their own disturbances (pushes, added masses),
    given at construction and switched by the plant's own clock.
    """

    #: Number of servo inputs.
    n_inputs: int = 3

    def __init__(self):
        self._time = None

    @property
    def time(self) -> float:
        """Plant time, s (0 after :meth:`reset`)."""
        self._require_reset()
        return self._time

    def _require_reset(self) -> None:
        if self._time is None:
            raise NotResetError(f"{type(self).__name__}.step() called before reset()")

    @abc.abstractmethod
    def reset(self, u0=None) -> np.ndarray:
        """Start at rest (static equilibrium) under arm angles ``u0`` (rad, default zeros); t = 0.

        Returns the true P (mm), shape (3,).
        """

    @abc.abstractmethod
    def step(self, u, dt: float) -> np.ndarray:
        """Advance by ``dt`` seconds with arm angles ``u`` (rad, shape (3,)); return true P (mm), (3,)."""

    def diagnostics(self) -> dict:
        """The plant's own logged signals now (name -> array), e.g. the FEM plants' servo torques
        ``tau`` (N.mm, (3,)); the closed-loop runner writes them as columns (``tau_1_Nmm``, ...).
        Empty for plants without such signals."""
        return {}

    @abc.abstractmethod
    def markers(self) -> np.ndarray:
        """True positions of the three markers on the top piece, shape (3, 3), mm; centroid = P."""

    @property
    @abc.abstractmethod
    def position(self) -> np.ndarray:
        """True P now, mm, shape (3,)."""
