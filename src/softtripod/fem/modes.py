"""Small-vibration modes about a pose, and Rayleigh damping set by modal damping ratios.

About a static pose x the free nodes vibrate as M q'' + D q' + K(x) q = 0 (lumped M, K the
tangent stiffness, Dirichlet nodes held). The undamped modes solve K phi = omega^2 M phi. The
package's Rayleigh damping is D = alpha M + beta K_w(x) (:class:`~softtripod.fem.model.FemModel`:
K_w the warped rest stiffness, not the tangent, because that is what keeps D linear and
dissipative), so mode i, M-normalised, sees the damping ratio

.. math:: \\zeta_i = \\frac{\\alpha}{2 \\omega_i} + \\frac{\\beta \\kappa_i}{2 \\omega_i},
          \\qquad \\kappa_i = \\phi_i^T K_w \\phi_i

(kappa_i = omega_i^2 when K_w = K, the textbook form; in the stretched tripod the tangent
carries geometric stiffness that K_w lacks). :func:`rayleigh_for_ratios` solves these two
equations for alpha and beta at two chosen modes (Chopra, *Dynamics of Structures*, Sec. 11.4:
Rayleigh damping fitted to two modes' ratios); between the two modes the ratio dips slightly
below the target, above the second it grows.

Units: mm, kg, s; frequencies Hz, omega rad/s.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .._validation import check_positive
from ..errors import ParameterError
from .integrators import free_dofs

__all__ = ["Modes", "modes_about", "rayleigh_for_ratios", "modal_damping_ratios"]


@dataclasses.dataclass(frozen=True)
class Modes:
    """The lowest modes about a pose.

    Parameters
    ----------
    omega : ndarray, shape (n,)
        Undamped circular frequencies, rad/s, ascending.
    kappa : ndarray, shape (n,)
        phi^T K_w phi of each M-normalised mode, 1/s^2 (the damping's stiffness share).
    shapes : ndarray, shape (n_free_dofs, n)
        M-normalised mode shapes on the free DOFs (node-major x, y, z).
    free : ndarray of int
        The free DOFs, in the order of ``shapes``' rows.
    """

    omega: np.ndarray
    kappa: np.ndarray
    shapes: np.ndarray
    free: np.ndarray

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Undamped frequencies, Hz."""
        return self.omega / (2.0 * np.pi)


def modes_about(model, fixed_nodes, x, n_modes: int = 6) -> Modes:
    """The ``n_modes`` lowest modes of ``model`` about positions ``x`` (N, 3) mm, ``fixed_nodes`` held.

    Shift-invert Lanczos (scipy ``eigsh``, sigma = 0) on the tangent stiffness and the lumped
    mass of the free DOFs. Raises ``ParameterError`` for fewer than 1 or too many modes.
    """
    free = free_dofs(model.n_nodes, fixed_nodes)
    if not isinstance(n_modes, (int, np.integer)) or not 1 <= n_modes < free.size - 1:
        raise ParameterError(f"The 'n_modes' parameter of modes_about must be an integer in "
                             f"[1, {free.size - 2}]; got {n_modes!r}")
    K = model.tangent_stiffness(x)[free][:, free]
    Kw = model.warped_stiffness(x)[free][:, free]
    m = model.mass_vector()[free] if model.lumped_mass else None
    M = sp.diags(m) if m is not None else model.mass_matrix()[free][:, free]
    w2, vec = spla.eigsh(K.tocsc(), k=int(n_modes), M=M.tocsc(), sigma=0.0, which="LM")
    order = np.argsort(w2)
    w2, vec = w2[order], vec[:, order]
    kappa = np.einsum("ij,ij->j", vec, Kw @ vec)
    return Modes(omega=np.sqrt(np.abs(w2)), kappa=kappa, shapes=vec, free=free)


def rayleigh_for_ratios(zeta: float, omega, kappa=None) -> tuple[float, float]:
    """(alpha 1/s, beta s) of D = alpha M + beta K_w giving damping ratio ``zeta`` at two modes.

    Parameters
    ----------
    zeta : float
        Target damping ratio (> 0, < 1).
    omega : array_like, shape (2,)
        The two modes' circular frequencies, rad/s (distinct, > 0).
    kappa : array_like, shape (2,), optional
        Their phi^T K_w phi, 1/s^2 (default omega^2: K_w = K).

    Raises
    ------
    ParameterError
        A ratio outside (0, 1), equal frequencies, or a fit that needs a negative coefficient.
    """
    owner = "rayleigh_for_ratios"
    zeta = check_positive(zeta, "zeta", owner)
    if zeta >= 1.0:
        raise ParameterError(f"The 'zeta' parameter of {owner} must be < 1; got {zeta!r}")
    w = np.asarray(omega, float).reshape(-1)
    k = w ** 2 if kappa is None else np.asarray(kappa, float).reshape(-1)
    if w.size != 2 or k.size != 2 or not np.all(np.isfinite(w)) or np.any(w <= 0) \
            or abs(w[0] - w[1]) <= 1e-9 * w.max():
        raise ParameterError(f"The 'omega' parameter of {owner} must hold two distinct positive "
                             f"frequencies; got {np.asarray(omega).tolist()!r}")
    # zeta_i = alpha / (2 w_i) + beta k_i / (2 w_i)  ->  [1, k_i] [alpha, beta] = 2 zeta w_i
    A = np.column_stack([np.ones(2), k])
    alpha, beta = np.linalg.solve(A, 2.0 * zeta * w)
    if alpha < -1e-12 * abs(beta) * k.max() or beta < 0:
        raise ParameterError(f"{owner}: no non-negative Rayleigh pair gives zeta = {zeta:g} at "
                             f"{(w / 2 / np.pi).round(2).tolist()} Hz (alpha {alpha:.4g}, beta "
                             f"{beta:.4g}); choose modes further apart")
    return max(float(alpha), 0.0), float(beta)


def modal_damping_ratios(modes: Modes, alpha: float, beta: float) -> np.ndarray:
    """Damping ratio of each mode under D = alpha M + beta K_w: (alpha + beta kappa) / (2 omega).

    Parameters
    ----------
    modes : Modes
        The modes (their omega, rad/s, and kappa, 1/s^2).
    alpha, beta : float
        Rayleigh coefficients, 1/s and s.
    """
    return (alpha + beta * modes.kappa) / (2.0 * modes.omega)
