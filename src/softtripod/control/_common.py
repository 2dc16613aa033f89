"""Shared plumbing of the controllers (private): servo limits, fast argument checks, timing."""

from __future__ import annotations

import abc
import math
from typing import Callable, NamedTuple

import numpy as np

from .._validation import as_array
from ..errors import (NonFiniteError, NotResetError, ParameterError, ParameterTypeError,
                      ShapeError, SimulationDiverged)
from . import kernels as K
from .base import Controller
from .gains import _per_axis

__all__ = ["ControllerKernel"]

_F64 = np.dtype(np.float64)


def resolve_limits(u_min, u_max, rate_max, owner: str) -> np.ndarray:
    """(3, 3) array: rows u_min (rad), u_max (rad), rate_max (rad/s); None means unlimited."""
    lim = np.empty((3, 3))
    lim[0] = -np.inf if u_min is None else _per_axis(u_min, "u_min", owner)
    lim[1] = np.inf if u_max is None else _per_axis(u_max, "u_max", owner)
    lim[2] = np.inf if rate_max is None else _per_axis(rate_max, "rate_max", owner)
    if np.any(lim[0] >= lim[1]):
        raise ParameterError(f"The 'u_min' parameter of {owner} must be below 'u_max' on every axis; "
                         f"got u_min={lim[0].tolist()}, u_max={lim[1].tolist()}")
    if np.any(lim[2] <= 0):
        raise ParameterError(f"The 'rate_max' parameter of {owner} must be > 0; got {lim[2].tolist()}")
    return lim


def vec3(value, name: str, owner: str) -> np.ndarray:
    """Fast path for float64 (3,) arrays (finiteness is checked in the kernels)."""
    if type(value) is np.ndarray and value.shape == (3,) and value.dtype is _F64:
        return value
    return np.ascontiguousarray(as_array(value, name, owner, (3,), finite=False))


def mat33(value, name: str, owner: str) -> np.ndarray:
    """Fast path for float64 (3, 3) arrays."""
    if type(value) is np.ndarray and value.shape == (3, 3) and value.dtype is _F64:
        return value
    return np.ascontiguousarray(as_array(value, name, owner, (3, 3), finite=False))


class ControllerKernel(NamedTuple):
    """The records a compiled loop steps with :func:`softtripod.control.kernels.controller_step`.

    The arrays are the controller's own (and its differentiator's): stepping them in place is
    stepping the controller. ``raise_for_status(status, t)`` raises the controller's error for a
    kernel status other than OK; ``diagnostics`` maps each name of :meth:`Controller.diagnostics`
    to (state field, row or None).
    """

    parameters: np.ndarray
    state: np.ndarray
    differentiator_parameters: np.ndarray
    differentiator_state: np.ndarray
    raise_for_status: Callable[[int, float], None]
    diagnostics: dict


class LimitedController(Controller):
    """Common reset/step bookkeeping: the records, time, limits, status codes.

    Subclasses set ``_owner``, ``_diagnostics`` (name -> (state field, row or None)) and build
    ``_prm`` and ``_state`` in :meth:`reset`.
    """

    _owner = "Controller"
    _diagnostics: dict = {}
    _prm = None
    _state = None
    _diagnostic_views = None   # (state, {name: view into it}) for diagnostic()

    def _limits(self) -> np.ndarray:
        return resolve_limits(self.u_min, self.u_max, self.rate_max, self._owner)

    def _start(self, y0, t0, u0) -> tuple[np.ndarray, np.ndarray, float]:
        owner = self._owner
        y0 = as_array(y0, "y0", owner, (3,)).copy()
        u0 = np.zeros(3) if u0 is None else as_array(u0, "u0", owner, (3,)).copy()
        t0 = float(t0)
        if not math.isfinite(t0):
            raise NonFiniteError(f"The 't0' parameter of {owner}.reset must be finite; got {t0!r}")
        return y0, u0, t0

    def _bind(self, prm: np.ndarray, state: np.ndarray) -> None:
        """Own the records, with a view of the state's time for the Python-side checks."""
        self._prm = prm
        self._state = state
        self._time = state["t"]
        self._u = state["u"][0]

    def validate(self) -> None:
        """Check every parameter now (they are otherwise checked at :meth:`reset`); the
        controller is left as it was (not reset).

        Raises
        ------
        SofttripodError
            A bad parameter (e.g. ``ParameterError``, ``UnstableGainsError``).
        """
        self._parameters()

    @abc.abstractmethod
    def _parameters(self) -> np.ndarray:
        """Checked parameter record (each controller builds its own)."""

    @property
    def time(self) -> float | None:
        """Time of the last update (or of the reset), s; None before :meth:`reset`."""
        return None if self._state is None else float(self._time[0])

    def _dt(self, t) -> float:
        if self._state is None:
            raise NotResetError(f"{self._owner}.step() called before reset()")
        t_prev = float(self._time[0])
        dt = float(t) - t_prev
        if not dt > 0.0:
            raise ParameterError(f"The 't' parameter of {self._owner}.step must increase; "
                                 f"got t={t!r} after t={t_prev!r}")
        return dt

    def _step_inputs(self, y, t, ref, u_applied) -> tuple:
        """The checked arguments of ``step``: (y (3,) mm, t s, ref (3, 3), u_applied (3,) rad)."""
        self._dt(t)
        owner = self._owner
        return (vec3(y, "y", owner), float(t), mat33(ref, "ref", owner),
                vec3(u_applied, "u_applied", owner))

    def replay(self, Y, t, refs, U) -> np.ndarray:
        """Commands for a recorded sequence, open loop (after :meth:`reset`); equal to stepping.

        Parameters
        ----------
        Y : array_like, shape (N, 3)
            Measured P, mm.
        t : array_like, shape (N,)
            Capture times, s, increasing and after the last time seen.
        refs : array_like, shape (N, 3, 3)
            Reference rows P_r, P_r', P_r'' (mm, mm/s, mm/s^2) at each time.
        U : array_like, shape (N, 3)
            Angles applied at each capture time, rad.

        Returns
        -------
        ndarray, shape (N, 3)
            The commands, rad.
        """
        Y, t, refs, U = replay_arrays(Y, t, refs, U, self._owner)
        out = np.empty((Y.shape[0], 3))
        for k in range(Y.shape[0]):
            out[k] = self.step(Y[k], t[k], refs[k], U[k])
        return out

    def raise_for_status(self, status: int, t: float) -> None:
        """Raise the error of a kernel status other than OK (the update at ``t``, s)."""
        if status == K.NONFINITE_INPUT:
            raise NonFiniteError(f"The inputs of {self._owner}.step (y, ref, u_applied or the "
                                 f"differentiator's estimate) must be finite; got NaN or inf at t={t!r}")
        if status == K.DIFFERENTIATOR_DIVERGED:
            raise SimulationDiverged(f"The differentiator of {self._owner} diverged at t={t!r}: its "
                                     f"explicit update overflowed; lower its gains or use scheme "
                                     f"'exact' or 'implicit'")
        if status == K.NONFINITE_COMMAND:
            raise SimulationDiverged(f"{self._owner}.step produced a non-finite command at t={t!r}")

    def _check(self, status: int, t) -> None:
        if status:
            self.raise_for_status(status, t)

    def kernel(self) -> ControllerKernel | None:
        """The records of a compiled loop (after :meth:`reset`), or None when a part of the
        controller has no compiled kernel (e.g. a differentiator written in Python)."""
        if self._state is None:
            raise NotResetError(f"{self._owner}.kernel() called before reset()")
        pair = self._differentiator_records()
        if pair is None:
            return None
        return ControllerKernel(self._prm, self._state, pair[0], pair[1], self.raise_for_status,
                                dict(self._diagnostics))

    def _differentiator_records(self):
        return K.NO_DIFFERENTIATOR

    def has_kernel(self) -> bool:
        """Whether :meth:`kernel` will give records (before or after :meth:`reset`): True unless a
        part (a differentiator) has no compiled kernel."""
        return True

    def diagnostics(self) -> dict[str, np.ndarray]:
        """The internal signals of the last step (see each controller's documentation)."""
        if self._state is None:
            return {}
        s = self._state[0]
        return {name: (s[field] if row is None else s[field][row]).copy()
                for name, (field, row) in self._diagnostics.items()}

    def diagnostic(self, name: str) -> np.ndarray | None:
        """One signal of :meth:`diagnostics` (a copy; None before reset or if there is none),
        without building the others: cheap enough for every cycle of the real-time loop."""
        state = self._state
        cache = self._diagnostic_views
        if cache is None or cache[0] is not state:   # reset binds new records: new views
            cache = self._diagnostic_views = (state, {})
        view = cache[1].get(name)
        if view is None:
            where = self._diagnostics.get(name)
            if state is None or where is None:
                return None
            field, row = where
            view = state[field][0] if row is None else state[field][0][row]
            cache[1][name] = view
        return view.copy()


def homogeneous_records(differentiator):
    """(parameters, state) of a homogeneous-family differentiator, None for any other."""
    from ..estimation.homogeneous import HomogeneousDifferentiator
    if isinstance(differentiator, HomogeneousDifferentiator):
        return differentiator.kernel()
    return None


def replay_arrays(Y, t, refs, U, owner: str):
    """Shape-checked C-contiguous float arrays for ``replay``."""
    Y = np.ascontiguousarray(as_array(Y, "Y", f"{owner}.replay", (None, 3), finite=False))
    n = Y.shape[0]
    t = np.ascontiguousarray(as_array(t, "t", f"{owner}.replay", (n,)))
    refs = np.ascontiguousarray(as_array(refs, "refs", f"{owner}.replay", (n, 3, 3), finite=False))
    U = np.ascontiguousarray(as_array(U, "U", f"{owner}.replay", (n, 3), finite=False))
    return Y, t, refs, U


def check_differentiator(differentiator, min_order: int, owner: str) -> None:
    """The differentiator must have ``order``, ``reset`` and ``step`` and estimate enough derivatives."""
    order = getattr(differentiator, "order", None)
    if not (callable(getattr(differentiator, "reset", None)) and callable(getattr(differentiator, "step", None))):
        raise ParameterTypeError(f"The 'differentiator' parameter of {owner} must have reset() and step(); "
                        f"got {type(differentiator).__name__}")
    if not isinstance(order, int) or order < min_order:
        raise ParameterError(f"The 'differentiator' parameter of {owner} must have order >= "
                             f"{min_order}; got order {order!r}")
    validate = getattr(differentiator, "validate", None)
    if callable(validate):
        validate()


def check_xi(xi, min_rows: int, owner: str) -> np.ndarray:
    """The differentiator's output as a C-contiguous float64 (rows, 3) array."""
    if not (type(xi) is np.ndarray and xi.dtype is _F64 and xi.flags.c_contiguous):
        xi = np.ascontiguousarray(xi, dtype=float)
    if xi.ndim != 2 or xi.shape[0] < min_rows or xi.shape[1] != 3:
        raise ShapeError(f"The differentiator of {owner} must return shape (order + 1, 3); "
                         f"got {xi.shape}")
    return xi
