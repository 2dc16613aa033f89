"""The ``[reference]`` table of scenario files and robot files: one schema, one builder.

::

    [reference]
    kind = "step"                 # "hold", "constant", "step" or "paper"
    relative = true               # positions are offsets from P0
    steps = [{ time_s = 0.2, point_mm = [0.0, 10.0, 0.0] },
             { time_s = 1.5, point_mm = [0.0, 0.0, 0.0] }]

P0 is the initial position of P, mm: in a simulated run the plant's rest under ``run.u0_rad``, on
the robot the first measured P. :meth:`ReferenceConfig.build` turns the table into a
:class:`~softtripod.simulation.references.Reference` once P0 is known.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np

from ..errors import ParameterError
from .references import (PAPER_TRAJECTORY_OFFSET_MM, ConstantReference, PaperTrajectory,
                         Reference, StepReference)

__all__ = ["ReferenceConfig", "StepConfig", "REFERENCE_KINDS"]

Vec3 = tuple[float, float, float]

#: The kinds of reference and the keys each one reads (besides ``kind`` and ``relative``).
REFERENCE_KINDS = {
    "hold": (),
    "constant": ("point_mm",),
    "step": ("steps", "initial_mm", "smoothing_s"),
    "paper": ("offset_mm", "amplitude_mm", "frequency_rad_s", "phase_rad", "start_s"),
}
_DEFAULTS = {"smoothing_s": 0.0, "start_s": 0.0}


@dataclasses.dataclass(frozen=True)
class StepConfig:
    """One set-point of a step reference.

    Parameters
    ----------
    time_s : float
        When the set-point becomes active, s (>= 0).
    point_mm : tuple of 3 floats
        The set-point, mm.
    """

    time_s: float
    point_mm: Vec3


@dataclasses.dataclass(frozen=True)
class ReferenceConfig:
    """What P follows, as written in a ``[reference]`` table (see the module notes).

    Parameters
    ----------
    kind : {"hold", "constant", "step", "paper"}
        "hold": stay at P0. "constant": :class:`ConstantReference` at ``point_mm``. "step":
        :class:`StepReference` through ``steps``. "paper": the paper's 3-D sinusoid
        (Section VII-B-5, :class:`PaperTrajectory`).
    relative : bool
        Positions (``point_mm``, the steps' ``point_mm``, ``initial_mm``, ``offset_mm``) are
        offsets from P0.
    point_mm : tuple of 3 floats, optional
        constant: the set-point, mm.
    steps : list of StepConfig
        step: the set-points, ``[{ time_s = T, point_mm = [x, y, z] }, ...]`` (s, mm), times
        increasing.
    initial_mm : tuple of 3 floats, optional
        step: the set-point before the first step, mm (default: P0).
    smoothing_s : float
        step: minimum-jerk transition time, s (>= 0).
    offset_mm, amplitude_mm, frequency_rad_s, phase_rad : tuple of 3 floats, optional
        paper: the sinusoid's centre (mm), amplitudes (mm), frequencies (rad/s) and phases (rad);
        defaults: the paper's.
    start_s : float
        paper: time origin of the sinusoid, s.
    """

    kind: Literal["hold", "constant", "step", "paper"] = "hold"
    relative: bool = False
    point_mm: Vec3 | None = None
    steps: list[StepConfig] = dataclasses.field(default_factory=list)
    initial_mm: Vec3 | None = None
    smoothing_s: float = 0.0
    offset_mm: Vec3 | None = None
    amplitude_mm: Vec3 | None = None
    frequency_rad_s: Vec3 | None = None
    phase_rad: Vec3 | None = None
    start_s: float = 0.0

    def __post_init__(self):
        if self.kind not in REFERENCE_KINDS:
            raise ParameterError(f"'kind' must be one of {', '.join(map(repr, REFERENCE_KINDS))}; "
                                 f"got {self.kind!r}")
        for name in ("point_mm", "steps", "initial_mm", "smoothing_s", *REFERENCE_KINDS["paper"]):
            if name not in REFERENCE_KINDS[self.kind] and not self._unset(name):
                raise ParameterError(f"'{name}' does not apply to kind = {self.kind!r}")
        if self.kind == "constant" and self.point_mm is None:
            raise ParameterError("kind = \"constant\" needs 'point_mm'")
        if self.kind == "step" and not self.steps:
            raise ParameterError("kind = \"step\" needs at least one entry in 'steps'")
        self.build(np.zeros(3))  # checks times and smoothing now

    def _unset(self, name: str) -> bool:
        value = getattr(self, name)
        if name in _DEFAULTS:
            return value == _DEFAULTS[name]
        return value is None or (name == "steps" and len(value) == 0)

    def build(self, P0_mm) -> Reference:
        """The Reference, given the initial position.

        Parameters
        ----------
        P0_mm : array_like, shape (3,)
            The initial position P0, mm: held by "hold", the set-point before the first step
            when ``initial_mm`` is not given, and the origin of every position when ``relative``.
        """
        P0 = np.asarray(P0_mm, dtype=float)
        origin = P0 if self.relative else np.zeros(3)
        if self.kind == "hold":
            return ConstantReference(P0)
        if self.kind == "constant":
            return ConstantReference(np.asarray(self.point_mm) + origin)
        if self.kind == "step":
            initial = P0 if self.initial_mm is None else np.asarray(self.initial_mm) + origin
            return StepReference([(s.time_s, np.asarray(s.point_mm) + origin) for s in self.steps],
                                 initial_mm=initial, smoothing_s=self.smoothing_s)
        params = {k: getattr(self, k) for k in ("amplitude_mm", "frequency_rad_s", "phase_rad")
                  if getattr(self, k) is not None}
        offset = np.asarray(PAPER_TRAJECTORY_OFFSET_MM if self.offset_mm is None else self.offset_mm)
        return PaperTrajectory(offset_mm=offset + origin, start_s=self.start_s, **params)

    @property
    def uses_initial_position(self) -> bool:
        """Whether :meth:`build` reads P0 (else any P0 gives the same reference)."""
        return (self.relative or self.kind == "hold"
                or (self.kind == "step" and self.initial_mm is None))
