"""The controller interface shared by the proposed controller and every baseline.

A controller is a streaming object: ``reset()`` once, then ``step()`` at each new measurement. The
same object runs unchanged in the simulated loop and on the real robot.
"""

from __future__ import annotations

import abc

import numpy as np

__all__ = ["Controller"]


class Controller(abc.ABC):
    """Abstract controller: measured P in, servo angle commands out.

    Units: P in mm, t in s, u in rad from the kit's rest pose (see :mod:`softtripod.model.angles`).
    """

    @abc.abstractmethod
    def reset(self, y0, t0: float = 0.0, u0=None) -> None:
        """Start from measurement ``y0`` (mm, (3,)) at time ``t0`` (s) with applied angles ``u0`` (rad)."""

    @abc.abstractmethod
    def step(self, y, t: float, ref, u_applied) -> np.ndarray:
        """One control update.

        Parameters
        ----------
        y : array_like, shape (3,)
            Measured P, mm, captured at time ``t``.
        t : float
            Capture time of ``y``, s (increasing; intervals may vary).
        ref : array_like, shape (3, 3)
            Reference rows P_r, P_r', P_r'' (mm, mm/s, mm/s^2) at time ``t``.
        u_applied : array_like, shape (3,)
            Servo angles actually applied when ``y`` was captured, rad (NOTES.md erratum 8: the
            uncertainty estimate must subtract B u at the measurement's time).

        Returns
        -------
        ndarray, shape (3,)
            Servo angle command, rad (unrounded; the servo model or driver rounds and clamps).
        """

    def diagnostics(self) -> dict[str, np.ndarray]:
        """Internal signals of the last step for logging (e.g. ``P_hat``, ``P_dot_hat``, ``d_hat``)."""
        return {}

    def diagnostic(self, name: str) -> np.ndarray | None:
        """One signal of :meth:`diagnostics` (a copy), or None if this controller has none."""
        return self.diagnostics().get(name)
