"""Constitutive laws for the tetrahedra: co-rotational linear elasticity and compressible Neo-Hookean.

Moduli are in kPa (= kg mm^-1 s^-2 in the package's mm-kg-s units). Both laws take either scalars
or arrays of length M (one value per element), so one mesh can hold silicone and a stiff part.

Energy densities (F the deformation gradient, F = R S its polar decomposition, J = det F, and the
Lame parameters mu = E / (2 (1 + nu)), lambda = E nu / ((1 + nu) (1 - 2 nu))):

- co-rotational: psi = mu |S - I|^2 + lambda/2 (tr S - 3)^2, i.e. linear elasticity applied to
  the displacement seen in the element's rotated frame (SOFA's "polar" co-rotational tetrahedra);
- Neo-Hookean: psi = mu/2 (tr F^T F - 3) - mu ln J + lambda/2 (ln J)^2.

Both reduce to linear elasticity with the same (mu, lambda) for small strains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import as_array
from ..errors import ParameterError

__all__ = ["Material", "Corotational", "NeoHookean", "lame_parameters"]

#: Law identifiers understood by the compiled kernels.
LAW_COROTATIONAL = 0
LAW_NEOHOOKEAN = 1


def lame_parameters(young_kPa, poisson):
    """Lame parameters (mu, lambda) in kPa from Young's modulus (kPa) and Poisson's ratio.

    Parameters
    ----------
    young_kPa : float or array_like
        Young's modulus E, kPa.
    poisson : float or array_like
        Poisson's ratio nu, in (-1, 0.5).

    Returns
    -------
    mu, lam : numpy.ndarray
        Shear modulus E / (2 (1 + nu)) and first Lame parameter E nu / ((1 + nu)(1 - 2 nu)), kPa.
    """
    e = np.asarray(young_kPa, dtype=float)
    nu = np.asarray(poisson, dtype=float)
    return e / (2.0 * (1.0 + nu)), e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))


@dataclass(frozen=True)
class Material:
    """Base of the isotropic laws: Young's modulus (kPa) and Poisson's ratio, scalars or per element.

    Parameters
    ----------
    young_kPa : float or array_like of shape (M,)
        Young's modulus, kPa (> 0). Default 250 kPa, the tripod's silicone.
    poisson : float or array_like of shape (M,)
        Poisson's ratio, in (-1, 0.5). Default 0.45.
    """

    young_kPa: float | np.ndarray = 250.0
    poisson: float | np.ndarray = 0.45

    law_id = -1

    def element_lame(self, n_elements: int) -> tuple[np.ndarray, np.ndarray]:
        """Per-element Lame parameters (mu, lambda), kPa, each of shape (n_elements,).

        Raises
        ------
        ShapeError
            An array parameter whose length is not ``n_elements``.
        ValueError
            A non-positive modulus or a Poisson ratio outside (-1, 0.5).
        """
        owner = type(self).__name__
        out = []
        for name in ("young_kPa", "poisson"):
            value = getattr(self, name)
            if np.ndim(value) == 0:
                arr = as_array(np.full(n_elements, value, dtype=float), name, owner)
            else:
                arr = as_array(value, name, owner, (n_elements,))
            out.append(arr)
        young, nu = out
        if np.any(young <= 0):
            raise ParameterError(f"The 'young_kPa' parameter of {owner} must be > 0; "
                                 f"got minimum {young.min()!r}")
        if np.any(nu <= -1.0) or np.any(nu >= 0.5):
            raise ParameterError(f"The 'poisson' parameter of {owner} must be in (-1, 0.5); "
                                 f"got range [{nu.min()!r}, {nu.max()!r}]")
        return lame_parameters(young, nu)


@dataclass(frozen=True)
class Corotational(Material):
    """Co-rotational linear elasticity (the default law, as SOFA's tetrahedral FEM).

    Energy density psi = mu |S - I|^2 + lambda/2 (tr S - 3)^2 with F = R S; the internal force is
    R K0 (R^T x - X) per element, with the rotation R from the polar decomposition of F.

    Parameters
    ----------
    young_kPa : float or array_like of shape (M,)
        Young's modulus, kPa. Default 250.
    poisson : float or array_like of shape (M,)
        Poisson's ratio in (-1, 0.5). Default 0.45.
    """

    law_id = LAW_COROTATIONAL


@dataclass(frozen=True)
class NeoHookean(Material):
    """Compressible Neo-Hookean hyperelasticity.

    Energy density psi = mu/2 (tr F^T F - 3) - mu ln J + lambda/2 (ln J)^2 (J = det F > 0).

    Parameters
    ----------
    young_kPa : float or array_like of shape (M,)
        Small-strain Young's modulus, kPa. Default 250.
    poisson : float or array_like of shape (M,)
        Small-strain Poisson's ratio in (-1, 0.5). Default 0.45.
    """

    law_id = LAW_NEOHOOKEAN
