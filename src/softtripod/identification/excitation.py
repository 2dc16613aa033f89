"""The identification input of the paper's Section VII-B-1, as a named signal and an open-loop player.

The paper applies, for 0 < t <= 10 s,

.. math:: u(t) = 20\\,[1.5 + \\sin 0.15 t,\\; 1 + \\sin 0.1 t,\\; 1.3 + \\sin 0.85 t]^T

to the three motors. Its units are not printed; NOTES.md item 6 reads them as servo degrees (0 to
50 degrees), which is what :class:`ExcitationSignal` does: the signal is defined in degrees (the
servo interface) and returned in rad from the kit's rest pose (:mod:`softtripod.model.angles`), the package's internal unit.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._validation import as_array, as_vector
from ..control.base import Controller
from ..errors import NotResetError, ParameterError, ParameterTypeError, ShapeError

__all__ = ["ExcitationSignal", "ExcitationPlayer", "EXCITATIONS", "named_excitation"]


@dataclasses.dataclass(frozen=True)
class ExcitationSignal:
    """u_i(t) = centre_i + scale_deg (offset_i + sum_j sin(omega_ij t + phase_ij)), degrees, returned in rad.

    Parameters
    ----------
    scale_deg : float
        Common amplitude factor, degrees (the paper's 20).
    offsets : tuple of 3 floats
        Dimensionless offsets (the paper's 1.5, 1, 1.3).
    omegas_rad_s : tuple of 3 floats, or tuple of 3 equal-length tuples
        Angular frequencies, rad/s (the paper's 0.15, 0.1, 0.85): one sine per motor, or several
        (row i lists motor i's frequencies; a multi-sine).
    phases_rad : tuple, optional
        Phases, rad, shaped like ``omegas_rad_s`` (default zeros, as the paper).
    centre_deg : tuple of 3 floats
        Angles added to every motor, degrees (0 for the paper's signal; used to centre an adapted
        signal on an operating pose of the simulated robot).
    duration_s : float
        Length of the experiment, s (the paper's 10).
    name : str
        A label for logs and reports.
    """

    scale_deg: float = 20.0
    offsets: tuple[float, float, float] = (1.5, 1.0, 1.3)
    omegas_rad_s: tuple = (0.15, 0.1, 0.85)
    phases_rad: tuple | None = None
    centre_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    duration_s: float = 10.0
    name: str = "paper"

    def __post_init__(self):
        owner = "ExcitationSignal"
        for field in ("offsets", "centre_deg"):
            as_vector(getattr(self, field), field, owner, 3)
        omegas = self._omegas()
        if self.phases_rad is not None:
            phases = as_array(self.phases_rad, "phases_rad", owner)
            if phases.size != omegas.size:
                raise ShapeError(f"The 'phases_rad' parameter of {owner} must have the shape of "
                                 f"'omegas_rad_s' {omegas.shape}; got {phases.shape}")
        if not (math.isfinite(self.scale_deg) and math.isfinite(self.duration_s)):
            raise ParameterError(f"The 'scale_deg' and 'duration_s' parameters of {owner} must be "
                                 "finite; "
                                 f"got {self.scale_deg!r}, {self.duration_s!r}")
        if self.duration_s <= 0:
            raise ParameterError(f"The 'duration_s' parameter of {owner} must be > 0; got "
                                 f"{self.duration_s!r}")

    def _omegas(self) -> np.ndarray:
        omegas = as_array(self.omegas_rad_s, "omegas_rad_s", "ExcitationSignal")
        if omegas.ndim not in (1, 2) or omegas.shape[0] != 3 or omegas.size < 3:
            raise ShapeError(f"The 'omegas_rad_s' parameter of ExcitationSignal must have shape (3,) or "
                             f"(3, m); got {omegas.shape}")
        return omegas.reshape(3, -1)

    def _phases(self) -> np.ndarray:
        omegas = self._omegas()
        if self.phases_rad is None:
            return np.zeros_like(omegas)
        return np.asarray(self.phases_rad, dtype=float).reshape(omegas.shape)

    def degrees(self, t) -> np.ndarray:
        """Servo angles in degrees at times ``t`` (s): shape (3,) for a scalar, (N, 3) for an array."""
        t = np.asarray(t, dtype=float)
        arg = t[..., None, None] * self._omegas() + self._phases()
        return np.asarray(self.centre_deg) + self.scale_deg * (np.asarray(self.offsets)
                                                                + np.sin(arg).sum(axis=-1))

    def evaluate(self, t) -> np.ndarray:
        """Servo angles in rad from the rest pose at times ``t`` (s): (3,) or (N, 3)."""
        return np.deg2rad(self.degrees(t))

    @property
    def range_deg(self) -> tuple[float, float]:
        """Bounds (degrees) that the signal cannot leave: centre + scale (offset -/+ number of sines)."""
        m = self._omegas().shape[1]
        base = np.asarray(self.centre_deg) + self.scale_deg * np.asarray(self.offsets)
        spread = abs(self.scale_deg) * m
        return float((base - spread).min()), float((base + spread).max())


#: Named excitation signals. "paper" is Section VII-B-1's input as printed, read in degrees about
#: the kit's rest pose (u from 10 to 52 degrees, inside the kit's range). "paper-fast" keeps its
#: amplitudes and offsets with the frequencies multiplied by 10. "kit" is the paper's construction
#: (offsets plus sines, 10 s) adapted to the kit's dynamics: centred at 5 degrees (the middle of the
#: angles the experiments visit) with three sines of 4 degrees per motor between 2 and 36 rad/s, so
#: that the fast dynamics are excited and the 27 unknowns of the least squares are determined (one
#: slow sine per motor gives only 6 equations per axis for 9 unknowns). See docs/experiments.md.
EXCITATIONS = {
    "paper": ExcitationSignal(),
    "paper-fast": ExcitationSignal(omegas_rad_s=(1.5, 1.0, 8.5), name="paper-fast"),
    "kit": ExcitationSignal(scale_deg=4.0, offsets=(0.0, 0.0, 0.0),
                            omegas_rad_s=((2.1, 9.7, 27.3), (3.3, 12.9, 31.1), (4.7, 16.1, 35.9)),
                            centre_deg=(5.0, 5.0, 5.0), name="kit"),
}


def named_excitation(name: str, duration_s: float | None = None) -> ExcitationSignal:
    """The excitation called ``name`` (a key of :data:`EXCITATIONS`), optionally with another duration.

    Parameters
    ----------
    name : str
        "paper", "paper-fast" or "kit".
    duration_s : float, optional
        Replace the signal's duration, s.
    """
    if name not in EXCITATIONS:
        raise ParameterError(f"The 'name' parameter of named_excitation must be one of "
                             f"{', '.join(sorted(EXCITATIONS))}; got {name!r}")
    signal = EXCITATIONS[name]
    if duration_s is not None:
        signal = dataclasses.replace(signal, duration_s=duration_s)
    return signal


class ExcitationPlayer(Controller):
    """An open-loop "controller" that plays an :class:`ExcitationSignal`, so the closed-loop runner
    (servo model, plant, motion capture) records an identification log exactly as the real robot would.

    Parameters
    ----------
    signal : ExcitationSignal
        The input to play; angles in rad from the rest pose.
    """

    def __init__(self, signal: ExcitationSignal = EXCITATIONS["paper"]):
        self.signal = signal
        self._t0 = None

    def reset(self, y0, t0: float = 0.0, u0=None) -> None:
        """Start the signal's clock at ``t0`` (s); the measurement ``y0`` (mm) is not used."""
        if not isinstance(self.signal, ExcitationSignal):
            raise ParameterTypeError("The 'signal' parameter of ExcitationPlayer must be an "
                                     "ExcitationSignal; "
                                     f"got {self.signal!r}")
        self._t0 = float(t0)

    def step(self, y, t: float, ref, u_applied) -> np.ndarray:
        """The signal's angles (rad) at time ``t`` (s) since reset; the measurement is ignored."""
        if self._t0 is None:
            raise NotResetError("ExcitationPlayer.step() called before reset()")
        return self.signal.evaluate(float(t) - self._t0)
