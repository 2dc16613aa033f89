"""The homogeneous differentiator family of the paper's (4)-(8), streaming and batch.

:class:`HomogeneousDifferentiator` is the one implementation; the high-gain, HOMD and Levant
differentiators are thin subclasses that turn their family parameters into (alpha, gains).
"""

from __future__ import annotations

import numpy as np

from .._validation import as_array, check_in_range, check_positive
from ..errors import (NonFiniteError, NotResetError, ParameterError, ShapeError,
                      SimulationDiverged)
from . import kernels
from .gains import check_hurwitz

__all__ = ["HomogeneousDifferentiator", "SCHEMES", "MAX_ORDER"]

#: Discretisation schemes, see ``docs/estimation.md``.
SCHEMES = ("euler", "taylor", "exact", "implicit")
#: Highest supported order (number of derivatives); beyond it tau^-i and the gains lose precision.
MAX_ORDER = 8


class HomogeneousDifferentiator:
    r"""Differentiator of order n in the homogeneous family (the paper's (4) and (7)).

    For each channel, with measurement y (any unit, written mm below) and z_{n+1} = 0,

    .. math::
        \dot z_i = z_{i+1} - k_i \lceil z_0 - y \rceil^{\gamma_i}, \qquad
        \gamma_i = 1 - (i + 1)(1 - \alpha), \quad i = 0, \dots, n,

    where :math:`\lceil a \rceil^b = |a|^b \operatorname{sign}(a)`. alpha = 1 is the high-gain
    differentiator (4), alpha in (n/(n+1), 1) the HOMD and alpha = n/(n+1) Levant's differentiator
    (7); z_i estimates y^(i). (The paper prints (4) and (7) with z_i - P in row i; the error
    equations (5), (8) and the Hurwitz condition on s^(n+1) + k_0 s^n + ... need z_0 - P in every
    row, which is what is implemented.)

    Parameters
    ----------
    order : int
        n, the number of derivatives estimated (1..8); the state has n + 1 rows.
    alpha : float
        Homogeneity parameter in [n/(n+1), 1].
    gains : sequence of float, length n + 1
        k_0..k_n, in mm^(1-gamma_i)/s^(i+1). They must make s^(n+1) + k_0 s^n + ... + k_n Hurwitz.
    scheme : {"euler", "taylor", "exact", "implicit"}
        Discretisation: the paper's explicit Euler; Euler with the chain of integrators propagated
        exactly (Livne and Levant's Taylor-corrected Euler); the eigenvalue-mapping discrete-time
        equivalent (Koch and Reichhartinger), bounded for any k_0 tau; or implicit (backward) Euler
        with the set-valued sign term, which uses the current sample and outputs the
        backward-difference combination w = M(tau) z of its state (exact on polynomials).
    dt : float
        Nominal sampling interval, s, used when :meth:`step` gets no time.

    Notes
    -----
    Row i of :meth:`step`'s result is the estimate of y^(i) at the sample's time t, computed from
    samples up to and including t. The explicit schemes (euler, taylor, exact) advance the state from
    the previous sample time to t with the previous sample held over the interval, so the
    estimate at t depends on samples before t only (an explicit update from the sample at t would
    be a prediction for the next time, whose interval is unknown with jittery timestamps). The
    implicit scheme uses the sample at t.
    """

    def __init__(self, *, order: int = 2, alpha: float = 1.0, gains=None, scheme: str = "exact",
                 dt: float = 0.01):
        self.order = order
        self.alpha = alpha
        self.gains = gains
        self.scheme = scheme
        self.dt = dt
        self._state = None

    # -- family hooks -----------------------------------------------------------------------
    def _family(self) -> tuple[float, np.ndarray]:
        """(alpha, gains) after checking the family parameters; subclasses override."""
        name = type(self).__name__
        alpha = check_in_range(self.alpha, "alpha", name, self.order / (self.order + 1), 1.0)
        if self.gains is None:
            raise ParameterError(f"The 'gains' parameter of {name} must be given (k_0..k_n, "
                             f"{self.order + 1} numbers); got None")
        gains = as_array(self.gains, "gains", name, (self.order + 1,))
        return alpha, gains

    # -- validation -------------------------------------------------------------------------
    def _compile(self) -> dict:
        """Check every parameter; the kernel's parameter bundle and the derived values.

        Nothing is stored here, so that a failed :meth:`reset` leaves the object as it was.
        """
        name = type(self).__name__
        if isinstance(self.order, bool) or not isinstance(self.order, (int, np.integer)) \
                or not 1 <= self.order <= MAX_ORDER:
            raise ParameterError(f"The 'order' parameter of {name} must be an integer in "
                             f"[1, {MAX_ORDER}]; got {self.order!r}")
        if self.scheme not in SCHEMES:
            raise ParameterError(f"The 'scheme' parameter of {name} must be one of "
                             f"{', '.join(map(repr, SCHEMES))}; got {self.scheme!r}")
        dt = check_positive(self.dt, "dt", name)
        alpha, gains = self._family()
        roots = check_hurwitz(gains, name)
        gains = np.array(gains, dtype=float)
        return {"_dt": dt, "alpha_": float(alpha), "gains_": gains,
                "_prm": kernels.pack_parameters(gains, float(alpha), roots, self.scheme),
                "_size": int(self.order) + 1}

    def validate(self) -> None:
        """Check every parameter now (they are otherwise checked at :meth:`reset`); nothing changes.

        Raises
        ------
        ParameterError, UnstableGainsError
            A bad parameter.
        """
        self._compile()

    # -- streaming --------------------------------------------------------------------------
    def reset(self, y0, t0: float = 0.0, derivatives=None) -> np.ndarray:
        """Start at the sample ``y0`` taken at ``t0``.

        Parameters
        ----------
        y0 : array_like, shape (channels,) or scalar
            First sample (signal units, e.g. mm); the number of channels is its length.
        t0 : float
            Its time, s.
        derivatives : array_like, shape (order, channels), optional
            Initial estimates of y', ..., y^(n) (units/s^i); zero by default.

        Returns
        -------
        ndarray, shape (order + 1, channels)
            The initial estimates (y0 and the derivatives).

        Raises
        ------
        ValueError, ShapeError, NonFiniteError, UnstableGainsError
            Bad parameters or inputs.
        """
        derived = self._compile()
        name = type(self).__name__
        y0 = np.atleast_1d(as_array(y0, "y0", name))
        if y0.ndim != 1 or y0.size < 1:
            raise ShapeError(f"The 'y0' parameter of {name} must be a scalar or a non-empty 1-D "
                             f"array; got shape {y0.shape}")
        t0 = float(check_in_range(t0, "t0", name, -np.inf, np.inf))
        channels = y0.size
        if derivatives is None:
            derivatives = np.zeros((self.order, channels))
        derivatives = as_array(derivatives, "derivatives", name, (self.order, channels))
        size = derived["_size"]
        state = kernels.new_state(size, channels)
        s = state[0]
        s["w"][0] = y0
        s["w"][1:] = derivatives
        if self.scheme == "implicit":
            # the outputs are M(tau) z: start from the state that shows (y0, derivatives) at dt
            s["z"] = np.linalg.solve(kernels.backward_difference_map(self.order, derived["_dt"]),
                                     s["w"])
        else:
            s["z"] = s["w"]
        s["prev"] = y0
        s["t"] = t0
        self.__dict__.update(derived)
        self._bind(state)
        self._shape = (channels,)
        return s["w"].copy()

    def _bind(self, state: np.ndarray) -> None:
        """Own ``state``, with views of its outputs and time for the Python-side reads."""
        self._state = state
        self._outputs = state["w"][0]
        self._times = state["t"]

    def kernel(self) -> tuple[np.ndarray, np.ndarray]:
        """(parameters, state): the records that :func:`softtripod.estimation.kernels.advance`
        steps, owned by this object (after :meth:`reset`; a compiled loop advances them in place)."""
        if self._state is None:
            raise NotResetError(f"{type(self).__name__}.kernel() called before reset()")
        return self._prm, self._state

    def _check_time(self, t) -> float:
        t_prev = float(self._times[0])
        if t is None:
            return t_prev + self._dt
        t = float(t)
        if not t > t_prev or t == np.inf:
            raise ParameterError(f"The 't' parameter of {type(self).__name__}.step must be finite "
                                 f"and greater than the previous time {t_prev!r}; got {t!r}")
        return t

    def step(self, y, t: float | None = None) -> np.ndarray:
        """Take the sample ``y`` at time ``t`` and return the estimates at ``t``.

        Parameters
        ----------
        y : array_like, shape (channels,)
            Sample, signal units (mm); a scalar when there is one channel.
        t : float, optional
            Its time, s, greater than the previous one; ``None`` means previous time + ``dt``.

        Returns
        -------
        ndarray, shape (order + 1, channels)
            Row i estimates y^(i) at ``t`` (units/s^i).

        Raises
        ------
        NotResetError
            Called before :meth:`reset`.
        NonFiniteError
            ``y`` holds NaN or inf; the state is unchanged (the frame can be skipped).
        ValueError
            ``t`` is not after the previous time.
        SimulationDiverged
            The update overflowed (gains too high for an explicit scheme); the state is unchanged.
        """
        if self._state is None:
            raise NotResetError(f"{type(self).__name__}.step() called before reset()")
        t = self._check_time(t)
        # contiguous float64 (a scalar becomes shape (1,)): one compiled specialisation only
        y = np.ascontiguousarray(y, dtype=np.float64)
        if y.shape != self._shape:
            raise ShapeError(f"The 'y' parameter of {type(self).__name__}.step must have shape "
                             f"{self._shape}; got {y.shape}")
        status = kernels.advance(self._prm, self._state, y, t)
        if status:
            self._raise(status, "y")
        return self._outputs.copy()

    def run(self, Y, t=None) -> np.ndarray:
        """Feed a whole record; the same numbers as calling :meth:`step` on each row.

        Parameters
        ----------
        Y : array_like, shape (N, channels)
            Samples, signal units (mm).
        t : array_like, shape (N,), optional
            Their times, s, increasing and after the last time seen; by default the last time
            + dt, 2 dt, ...

        Returns
        -------
        ndarray, shape (N, order + 1, channels)
            The estimates at each sample time.

        Raises
        ------
        NotResetError, ShapeError, NonFiniteError, ValueError, SimulationDiverged
            As :meth:`step`; on any error the state is left as it was before the call.
        """
        if self._state is None:
            raise NotResetError(f"{type(self).__name__}.run() called before reset()")
        t_prev = float(self._times[0])
        name = type(self).__name__
        Y = np.ascontiguousarray(as_array(Y, "Y", name, (None, self._shape[0]), finite=False))
        rows = Y.shape[0]
        if t is None:
            times = t_prev + self._dt * np.arange(1, rows + 1)
        else:
            times = np.ascontiguousarray(as_array(t, "t", name, (rows,)))
            steps = np.diff(np.concatenate(([t_prev], times)))
            if rows and not np.all(steps > 0):
                bad = int(np.argmin(steps > 0))
                raise ParameterError(f"The 't' parameter of {name}.run must be increasing and "
                                 f"after the previous time {t_prev!r}; sample {bad} is at "
                                 f"{float(times[bad])!r}")
        bad = ~np.isfinite(Y)
        if bad.any():
            row = int(np.argmax(bad.any(axis=1)))
            raise NonFiniteError(f"The 'Y' parameter of {name}.run must be finite; row {row} "
                                 f"holds NaN or inf")
        out = np.empty((rows, self._size, self._shape[0]))
        state = self._state.copy()
        index, status = kernels.advance_many(self._prm, state, Y, times, out)
        if index >= 0:
            self._raise(status, f"Y[{index}]")
        self._bind(state)
        return out

    def _raise(self, status: int, what: str) -> None:
        name = type(self).__name__
        if status == kernels.STATUS_NONFINITE_INPUT:
            raise NonFiniteError(f"The '{what}' parameter of {name} must be finite; got NaN or inf "
                                 f"(state unchanged)")
        raise SimulationDiverged(f"{name} diverged at '{what}' (scheme {self.scheme!r}, gains "
                                 f"{self.gains_.tolist()}): the explicit update overflowed; lower "
                                 f"the gains or use scheme='exact' or 'implicit' (state unchanged)")

    # -- inspection -------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Time of the last sample, s (0 before :meth:`reset`)."""
        return 0.0 if self._state is None else float(self._times[0])

    @property
    def estimates(self) -> np.ndarray:
        """Copy of the current estimates, shape (order + 1, channels) (units/s^i)."""
        if self._state is None:
            raise NotResetError(f"{type(self).__name__}.estimates read before reset()")
        return self._outputs.copy()

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(order={self.order!r}, scheme={self.scheme!r}, "
                f"dt={self.dt!r})")
