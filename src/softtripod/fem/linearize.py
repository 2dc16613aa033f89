"""Linearisation of the FEM model about a configuration, restricted to the free DOFs.

This is the link of the paper's Section III-B: about a configuration x (typically the static
equilibrium under gravity), (1) becomes M dq'' + D dq' + K dq = H^T du + H_F F_d for the free
DOFs, which the tripod's Guyan condensation reduces to the top point P.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .._validation import as_array
from ..errors import ParameterTypeError, SimulationDiverged
from .integrators import free_dofs
from .model import FemModel

__all__ = ["linearize", "free_dofs"]


def linearize(model: FemModel, x, fixed_nodes) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
    """Mass, damping and tangent stiffness at ``x``, restricted to the free DOFs.

    Parameters
    ----------
    model : FemModel
        The body.
    x : array_like, shape (N, 3)
        Configuration to linearise about, mm.
    fixed_nodes : array_like of int
        Dirichlet nodes whose DOFs are removed.

    Returns
    -------
    M, D, K : scipy.sparse.csr_matrix, each (n, n) with n = 3 (N - len(fixed_nodes))
        Mass (kg), Rayleigh damping alpha M + beta K_w (mN s/mm, the model's damping matrix)
        and tangent stiffness (mN/mm), rows
        and columns in the order of :func:`free_dofs` (node-major x, y, z).

    Raises
    ------
    SimulationDiverged
        Some element of ``x`` is inverted.
    """
    if not isinstance(model, FemModel):
        raise ParameterTypeError(f"The 'model' parameter of linearize must be a FemModel; "
                                 f"got {type(model).__name__}")
    x = np.ascontiguousarray(as_array(x, "x", "linearize", (model.n_nodes, 3)))
    dofs = free_dofs(model.n_nodes, fixed_nodes)
    pat, k_data, inverted = model._combined_data(x, dofs, 0.0, 1.0)
    if inverted:
        raise SimulationDiverged(f"linearize: {inverted} inverted element(s) at x")
    _, kw_data, _ = model._combined_data(x, dofs, 0.0, 0.0, 1.0)
    m_data = model._mass_data(dofs).copy()
    d_data = model.rayleigh_mass * m_data + model.rayleigh_stiffness * kw_data
    return pat.matrix(m_data), pat.matrix(d_data), pat.matrix(k_data)
