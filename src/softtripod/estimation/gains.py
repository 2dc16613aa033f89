"""Gains of the homogeneous differentiator family (pure functions).

All three differentiators of the paper are one family (the paper's (4) and (7), our order n =
number of derivatives, n + 1 states z_0..z_n)::

    z_i' = z_(i+1) - k_i ceil(z_0 - y)^(gamma_i),   gamma_i = 1 - (i + 1)(1 - alpha),   z_(n+1) = 0

with ceil(a)^b = |a|^b sign(a). alpha = 1 is the high-gain differentiator (4)-(6),
alpha in (n/(n+1), 1) the HOMD (7), alpha = n/(n+1) Levant's robust exact differentiator (HOSM).
The functions here turn each family's parameters into the gains k_i.
"""

from __future__ import annotations

from math import comb

import numpy as np

from ..errors import ParameterError, UnstableGainsError

__all__ = ["LEVANT_LAMBDAS", "binomial_lambdas", "levant_lambdas", "exponents",
           "scaled_gains", "gain_polynomial_roots", "check_hurwitz"]

#: Levant's non-recursive gains lambda_0..lambda_n, from the |e|^(n/(n+1)) term down to the sign
#: term (NOTES.md, "Accuracy facts"); k_i = lambda_i L^((i+1)/(n+1)).
LEVANT_LAMBDAS: dict[int, tuple[float, ...]] = {
    1: (1.5, 1.1),
    2: (2.0, 2.12, 1.1),
    3: (3.0, 4.16, 3.06, 1.1),
    4: (5.0, 10.03, 9.30, 4.57, 1.1),
}


def binomial_lambdas(order: int) -> tuple[float, ...]:
    """Coefficients of (s + 1)^(order+1): all error poles at -1 (in units of 1/epsilon).

    Parameters
    ----------
    order : int
        Number of derivatives n (n + 1 gains).

    Returns
    -------
    tuple of float
        l_1..l_(n+1) of the paper's (6), so that s^(n+1) + l_1 s^n + ... + l_(n+1) = (s + 1)^(n+1).
    """
    return tuple(float(comb(order + 1, i + 1)) for i in range(order + 1))


def levant_lambdas(order: int) -> tuple[float, ...]:
    """Levant's tabulated gains for ``order`` 1..4 (see :data:`LEVANT_LAMBDAS`).

    Parameters
    ----------
    order : int
        Number of derivatives n.

    Returns
    -------
    tuple of float
        lambda_0..lambda_n.

    Raises
    ------
    ValueError
        No table entry for this order (pass ``lambdas`` explicitly instead).
    """
    try:
        return LEVANT_LAMBDAS[order]
    except KeyError:
        raise ParameterError(f"The 'lambdas' parameter of LevantDifferentiator must be given for "
                         f"order {order}; Levant's table covers orders 1 to 4") from None


def exponents(order: int, alpha: float) -> np.ndarray:
    """Exponents gamma_i = 1 - (i + 1)(1 - alpha), i = 0..n, of the paper's (7).

    Parameters
    ----------
    order : int
        Number of derivatives n.
    alpha : float
        Homogeneity parameter.

    Returns
    -------
    ndarray, shape (n + 1,)
        For alpha = n/(n+1): n/(n+1), ..., 1/(n+1), 0 (NOTES.md erratum 4).
    """
    i = np.arange(order + 1)
    gam = 1.0 - (i + 1) * (1.0 - alpha)
    # Levant's last exponent is exactly zero; round-off would otherwise leave 1e-17.
    gam[np.abs(gam) < 1e-12] = 0.0
    return gam


def scaled_gains(lambdas, alpha: float, rate: float, scale: float = 1.0) -> np.ndarray:
    """k_i = lambda_i rate^(i+1) scale^((i+1)(1-alpha)).

    This is the time and amplitude scaling that maps the normalised differentiator (gains lambda_i)
    onto one whose linearisation at |z_0 - y| = scale has its error poles at rate x (poles of the
    lambda polynomial).

    Parameters
    ----------
    lambdas : sequence of float
        Normalised gains lambda_0..lambda_n.
    alpha : float
        Homogeneity parameter of (7).
    rate : float
        Time scale, 1/s (1/epsilon for the high-gain differentiator (6)).
    scale : float
        Amplitude, in units of the signal, at which the nonlinear injection equals the linear one.

    Returns
    -------
    ndarray, shape (n + 1,)
        Gains k_i in units of signal^(1-gamma_i) / s^(i+1).
    """
    lam = np.asarray(lambdas, dtype=float)
    p = np.arange(1, lam.size + 1)
    return lam * rate ** p * scale ** (p * (1.0 - alpha))


def gain_polynomial_roots(gains) -> np.ndarray:
    """Roots of s^(n+1) + k_0 s^n + ... + k_n.

    Parameters
    ----------
    gains : sequence of float
        k_0..k_n.

    Returns
    -------
    ndarray of complex
        The error poles of the linear part (1/s for alpha = 1).
    """
    return np.roots(np.concatenate(([1.0], np.asarray(gains, dtype=float))))


def check_hurwitz(gains, owner: str) -> np.ndarray:
    """The roots of the gain polynomial, after checking that they lie in the open left half plane.

    Parameters
    ----------
    gains : sequence of float
        k_0..k_n (all > 0).
    owner : str
        Name used in the error message (the differentiator's class).

    Returns
    -------
    ndarray of complex
        The roots.

    Raises
    ------
    UnstableGainsError
        A gain is not positive or a root has a non-negative real part.
    """
    k = np.asarray(gains, dtype=float)
    if np.any(~np.isfinite(k)) or np.any(k <= 0):
        raise UnstableGainsError(f"The gains of {owner} must all be finite and > 0; "
                                 f"got {k.tolist()}")
    roots = gain_polynomial_roots(k)
    if np.max(roots.real) >= 0:
        raise UnstableGainsError(
            f"The gains of {owner} must make s^{k.size} + k_0 s^{k.size - 1} + ... + "
            f"k_{k.size - 1} "
            f"Hurwitz; got {k.tolist()} with roots {np.round(roots, 4).tolist()}")
    return roots
