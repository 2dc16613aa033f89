"""Gains of the error dynamics e'' + Kd e' + Kp e = 0 (the closed loop of the paper's (10)).

Two jobs: choose diagonal gains from a settling time and a damping ratio per axis, and check gains
against what Theorem 1's proof really needs (NOTES.md erratum 2): the error matrix

.. math::  A_e = \\begin{bmatrix} 0 & I \\\\ -K_p & -K_d \\end{bmatrix}

must be Hurwitz, with the Lyapunov function V = x^T X x, A_e^T X + X A_e = -Q (Q > 0). The paper's
printed criterion, A_e "< 0" (negative definite), can never hold: the symmetric part of A_e has a
zero upper-left block, so it is at best negative semidefinite (only when Kp = I) and indefinite
otherwise; :func:`paper_gain_criterion` returns the number that shows it.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
from scipy import linalg, optimize

from .._validation import as_array, check_in_range, check_positive
from ..errors import ShapeError, UnstableGainsError

__all__ = ["GainCheck", "gains_from_settling", "check_gains", "paper_gain_criterion",
           "error_matrix", "settling_time"]


def _per_axis(value, name: str, owner: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float) if not isinstance(value, (int, float)) else None
    if arr is None:
        arr = np.full(3, float(value))
    elif arr.ndim == 0:
        arr = np.full(3, float(arr))
    return as_array(arr, name, owner, (3,))


def _gain_matrix(value, name: str, owner: str) -> np.ndarray:
    """A gain given per axis (scalar or (3,)) becomes diag; a (3, 3) matrix is kept."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 2:
        return as_array(arr, name, owner, (3, 3))
    if arr.ndim > 2:
        raise ShapeError(f"The '{name}' parameter of {owner} must be a scalar, shape (3,) or "
                         f"(3, 3); got shape {arr.shape}")
    return np.diag(_per_axis(arr, name, owner))


def _step_error(x: float, zeta: float) -> float:
    """|1 - y(t)| of the unit step response of s^2 + 2 zeta s + 1 at time x (wn = 1)."""
    if zeta < 1.0:
        wd = math.sqrt(1.0 - zeta * zeta)
        return abs(math.exp(-zeta * x) * (math.cos(wd * x) + zeta / wd * math.sin(wd * x)))
    if zeta == 1.0:
        return abs((1.0 + x) * math.exp(-x))
    r = math.sqrt(zeta * zeta - 1.0)
    s1, s2 = -zeta + r, -zeta - r  # s1 slow, s2 fast
    return abs((s2 * math.exp(s1 * x) - s1 * math.exp(s2 * x)) / (s2 - s1))


@functools.lru_cache(maxsize=4096)
def _normalised_settling(zeta: float, band: float) -> float:
    """Exact band settling time of the normalised (wn = 1) second-order step response.

    Cached: a pure function of two numbers that costs ~45 ms, asked again for every controller
    built with the same damping (a study checks thousands of them before its first run)."""
    decay = zeta if zeta < 1.0 else zeta - math.sqrt(zeta * zeta - 1.0)
    # Grow the horizon until the error has been far inside the band for a while (the bound
    # C exp(-decay t) has a polynomial factor at zeta = 1, so no closed-form horizon is safe).
    t_max = (math.log(1.0 / band) + 2.0) / decay
    while max(_step_error(t_max * f, zeta) for f in np.linspace(0.5, 1.0, 64)) > 0.1 * band:
        t_max *= 2.0
    grid = np.linspace(0.0, t_max, 20001)
    err = np.array([_step_error(x, zeta) for x in grid])
    outside = np.nonzero(err > band)[0]
    last = int(outside[-1])
    if last + 1 >= grid.size:
        return float(grid[-1])
    return float(optimize.brentq(lambda x: _step_error(x, zeta) - band, grid[last], grid[last + 1]))


def settling_time(Kp, Kd, band: float = 0.02) -> np.ndarray:
    """Band settling time (s) of e'' + Kd e' + Kp e = 0 from a unit initial error, per axis.

    Parameters
    ----------
    Kp : float or array_like, shape (3,)
        Position gains, 1/s^2 (diagonal entries).
    Kd : float or array_like, shape (3,)
        Velocity gains, 1/s.
    band : float
        Relative band, e.g. 0.02 for 2 %.

    Returns
    -------
    ndarray, shape (3,)
        Time after which |e(t)| stays below ``band`` times the initial error, s.
    """
    owner = "settling_time"
    kp = _per_axis(Kp, "Kp", owner)
    kd = _per_axis(Kd, "Kd", owner)
    band = check_in_range(band, "band", owner, 0.0, 1.0, closed=False)
    if np.any(kp <= 0) or np.any(kd <= 0):
        raise UnstableGainsError(f"The 'Kp' and 'Kd' parameters of {owner} must be > 0; "
                                 f"got Kp={kp.tolist()}, Kd={kd.tolist()}")
    wn = np.sqrt(kp)
    zeta = kd / (2.0 * wn)
    return np.array([_normalised_settling(float(z), band) / float(w) for z, w in zip(zeta, wn)])


def gains_from_settling(settling_time_s, damping=1.0, band: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal gains Kp, Kd giving a chosen settling time and damping ratio on each axis.

    Each axis follows e'' + 2 zeta wn e' + wn^2 e = 0 (the closed loop of (10) in Theorem 1's
    proof); ``wn`` is chosen so that the exact step-response error stays within ``band`` after
    ``settling_time_s`` (not the 4/(zeta wn) rule of thumb, which is only an envelope estimate).

    Parameters
    ----------
    settling_time_s : float or array_like, shape (3,)
        Desired settling time per axis, s.
    damping : float or array_like, shape (3,)
        Damping ratio zeta > 0 per axis (1 = critically damped, no overshoot).
    band : float
        Settling band relative to the initial error, in (0, 1); 0.02 = 2 %.

    Returns
    -------
    Kp : ndarray, shape (3,)
        wn^2, 1/s^2.
    Kd : ndarray, shape (3,)
        2 zeta wn, 1/s.
    """
    owner = "gains_from_settling"
    ts = _per_axis(settling_time_s, "settling_time_s", owner)
    zeta = _per_axis(damping, "damping", owner)
    for i in range(3):
        check_positive(ts[i], "settling_time_s", owner)
        check_positive(zeta[i], "damping", owner)
    band = check_in_range(band, "band", owner, 0.0, 1.0, closed=False)
    wn = np.array([_normalised_settling(float(z), band) for z in zeta]) / ts
    return wn ** 2, 2.0 * zeta * wn


def error_matrix(Kp, Kd) -> np.ndarray:
    """A_e = [[0, I], [-Kp, -Kd]] (6x6, 1/s and 1/s^2 blocks) of the error state (e, e').

    Parameters
    ----------
    Kp, Kd : float, array_like (3,) or (3, 3)
        Gains in 1/s^2 and 1/s; a scalar or a vector means a diagonal matrix.
    """
    kp = _gain_matrix(Kp, "Kp", "error_matrix")
    kd = _gain_matrix(Kd, "Kd", "error_matrix")
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    A[3:, :3] = -kp
    A[3:, 3:] = -kd
    return A


@dataclasses.dataclass(frozen=True)
class GainCheck:
    """Result of :func:`check_gains`.

    Attributes
    ----------
    eigenvalues : ndarray, shape (6,)
        Eigenvalues of A_e, 1/s.
    lyapunov_X : ndarray, shape (6, 6)
        X > 0 solving A_e^T X + X A_e = -I (V = x^T X x proves exponential stability).
    decay_rate : float
        -max Re(eigenvalue), 1/s: the slowest error mode decays like exp(-decay_rate t).
    discrete_radius : float or None
        Spectral radius of the sampled error dynamics when ``dt`` was given (< 1 required).
    """

    eigenvalues: np.ndarray
    lyapunov_X: np.ndarray
    decay_rate: float
    discrete_radius: float | None


def _discrete_error_matrix(kp: np.ndarray, kd: np.ndarray, dt: float) -> np.ndarray:
    """Sampled error dynamics with P'' held over each interval (the incremental form of (10))."""
    n = 3
    Phi = np.block([[np.eye(n), dt * np.eye(n)], [np.zeros((n, n)), np.eye(n)]])
    Gam = np.vstack([0.5 * dt * dt * np.eye(n), dt * np.eye(n)])
    return Phi - Gam @ np.hstack([kp, kd])


def check_gains(Kp, Kd, dt: float | None = None) -> GainCheck:
    """Check that e'' + Kd e' + Kp e = 0 is exponentially stable (NOTES.md erratum 2).

    What Theorem 1's proof needs is that A_e = [[0, I], [-Kp, -Kd]] be Hurwitz, shown with a
    Lyapunov function V = x^T X x, A_e^T X + X A_e = -I, X > 0 (not the paper's printed criterion,
    see :func:`paper_gain_criterion`). With ``dt`` the sampled loop is also checked: the law holds
    its command over each interval, so the error obeys x_(k+1) = (Phi - Gamma [Kp Kd]) x_k, whose
    spectral radius must be below 1.

    Parameters
    ----------
    Kp : float, array_like (3,) or (3, 3)
        Position gain, 1/s^2 (a scalar or vector is a diagonal matrix).
    Kd : float, array_like (3,) or (3, 3)
        Velocity gain, 1/s.
    dt : float, optional
        Control interval, s.

    Returns
    -------
    GainCheck

    Raises
    ------
    UnstableGainsError
        A_e is not Hurwitz, or the sampled loop is not stable at ``dt``.
    ShapeError, NonFiniteError
        Malformed gains.
    """
    A = error_matrix(Kp, Kd)
    eig = np.linalg.eigvals(A)
    worst = float(np.max(eig.real))
    if not worst < 0.0:
        raise UnstableGainsError(
            "The gains of check_gains must make [[0, I], [-Kp, -Kd]] Hurwitz (all eigenvalues with "
            f"negative real part); got max real part {worst:.4g} (eigenvalues {np.round(eig, 4).tolist()})")
    X = linalg.solve_continuous_lyapunov(A.T, -np.eye(6))
    X = 0.5 * (X + X.T)
    radius = None
    if dt is not None:
        dt = check_positive(dt, "dt", "check_gains")
        Ad = _discrete_error_matrix(A[3:, :3] * -1.0, A[3:, 3:] * -1.0, dt)
        radius = float(np.max(np.abs(np.linalg.eigvals(Ad))))
        if not radius < 1.0:
            raise UnstableGainsError(
                f"The gains of check_gains are too high for the control interval dt={dt:g} s: the "
                f"sampled error dynamics have spectral radius {radius:.4g} (must be < 1)")
    return GainCheck(eigenvalues=eig, lyapunov_X=X, decay_rate=-worst, discrete_radius=radius)


def paper_gain_criterion(Kp, Kd) -> float:
    """Largest eigenvalue of the symmetric part of A_e (the paper's printed test needs it < 0).

    The paper (after (10)) asks for A_e "< 0", i.e. x^T A_e x < 0 for all x != 0, which is the
    same as its symmetric part (A_e + A_e^T)/2 = [[0, (I - Kp)/2], [(I - Kp)/2, -Kd]] being
    negative definite. Its zero upper-left block makes that impossible: the value returned is 0
    at best (Kp = I) and positive for any Kp != I.

    Parameters
    ----------
    Kp, Kd : float, array_like (3,) or (3, 3)
        Gains, 1/s^2 and 1/s.

    Returns
    -------
    float
        max eigenvalue of (A_e + A_e^T) / 2 (mixed units; only its sign matters).
    """
    A = error_matrix(Kp, Kd)
    return float(np.max(np.linalg.eigvalsh(0.5 * (A + A.T))))
