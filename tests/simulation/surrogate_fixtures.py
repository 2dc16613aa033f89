"""A small element-free model from an analytic static map (no FEM), for fast tests."""

import numpy as np

from softtripod.fem.workspace import StaticMap, range_grid
from softtripod.simulation.surrogate_plant import SurrogateModel
from softtripod.simulation.surrogate_training import _static_spline


def analytic_model() -> SurrogateModel:
    """P_s(u) = (0, 33, 0) + smooth tripod-like gains; K, D, lead and compliance of the size the
    coarse FEM gives."""
    g = range_grid()
    U = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1)
    phi = np.array([0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0])
    radial = -13.0 * np.sin(U)
    P = np.empty(U.shape)
    P[..., 0] = (radial * np.cos(phi)).sum(-1)
    P[..., 1] = 33.0 + 7.0 * np.sin(U).sum(-1)
    P[..., 2] = (radial * np.sin(phi)).sum(-1)
    knots, coef = _static_spline(StaticMap(g, P, "analytic"))
    positions = np.array([0.2, 0.4, 0.6, 0.8, 1.0])
    C = np.zeros((3, 3, 3, 5, 3, 3))
    for p, s in enumerate(positions):
        C[:, :, :, p] = np.diag([7e-4, 1.1e-3, 7e-4]) * s   # axisymmetric: the same for each leg
    return SurrogateModel(knots, coef, (float(g[0]), float(g[-1])), np.full(3, 3.5e6),
                          np.full(3, 1.3e4), np.full(3, 4e-3), 0.01, C, np.radians([-20.0, 15.0, 50.0]),
                          np.zeros((3, 5, 3, 3)), positions, 500.0, 250.0, 0.01, "analytic")
