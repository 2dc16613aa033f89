"""The paper's link of Section III-B made numeric: condense the FEM tripod onto P (Guyan).

Linearise the FEM model (1) at the static equilibrium x0 under arm angles u0 and split the DOFs
into free (f) and clamped (c) ones; the clamped ones move with the arms, dx_c = G du (G from
:meth:`~softtripod.fem.tripod.Tripod.fixed_velocity_per_rad`). With P = C x linearised
(C = dP/dx_f, the markers' centroid on the top piece) the linear free dynamics are

.. math:: M_{ff} \\ddot{q} + D_{ff} \\dot{q} + K_{ff} q = -K_{fc} G\\, \\delta u

(the input forces H^T u of (1); the damping and inertia of the clamps' own motion are neglected).
Guyan (static) reduction onto P takes the free DOFs as static shapes of P,
q = T δP with T = K_ff^-1 C^T (C K_ff^-1 C^T)^-1 (so C T = I), and gives

.. math:: M_P \\ddot{\\delta P} + D_P \\dot{\\delta P} + K_P \\delta P = K_P S\\, \\delta u

with M_P = T^T M_ff T, D_P = T^T D_ff T, K_P = (C K_ff^-1 C^T)^-1 and the static gain
S = -C K_ff^-1 K_fc G (mm/rad). Hence the nominal model (2) in the package's convention
(NOTES.md erratum 1), P'' = A_v P' + A_p P + B u:

.. math:: A_v = -M_P^{-1} D_P,\\quad A_p = -M_P^{-1} K_P,\\quad B = M_P^{-1} K_P S.

It holds for the deviations (δP, δu) from the operating point; in absolute coordinates the
constant c = -(A_p P0 + B u0) is one more part of the lumped uncertainty d of (3).
:class:`Condensation` keeps it with the other by-products. Guyan reduction is exact for the statics
and its natural frequencies bound the FEM's lowest ones from above (Rayleigh-Ritz).

The default operating point is the kit's rest pose u0 = 0 (:data:`DEFAULT_OPERATING_POINT_RAD`,
:mod:`softtripod.model.angles`), inside the servo range: P_y is 33.10 mm there on the coarse mesh
(29.86 mm medium). There the static gains are dP_y/du_i = 7.32 mm/rad and dP_x/du_1 = -13.45
mm/rad (raising an arm pushes P away from it), the condensed natural frequencies 53.0, 65.8 and
65.8 Hz against 50.0, 54.8 and 54.8 Hz for the FEM's first modes, and with the default Rayleigh
damping (0.01 s) the poles -73.1 (twice), -302, -366 and -2336 (twice) 1/s (coarse; docs/fem.md
gives the medium mesh's).

Units: mm, kg, s, rad; A_v in 1/s, A_p in 1/s^2, B in mm/(s^2 rad).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse.linalg as spla

from .._validation import as_vector
from ..errors import ParameterTypeError, SimulationDiverged
from ..model.nominal import NominalModel
from .tripod import Tripod
__all__ = ["Condensation", "condense", "condense_details", "DEFAULT_OPERATING_POINT_RAD"]

#: Default operating servo angles of the condensation, rad: the kit's rest pose (u = 0).
DEFAULT_OPERATING_POINT_RAD = np.zeros(3)


@dataclasses.dataclass(frozen=True)
class Condensation:
    """The Guyan condensation of the FEM tripod at one operating point.

    Attributes
    ----------
    model : NominalModel
        (A_v, A_p, B), name "fem-condensed".
    u0 : ndarray, shape (3,)
        Operating arm angles, rad.
    P0 : ndarray, shape (3,)
        P at the operating point, mm.
    mass : ndarray, shape (3, 3)
        M_P, kg.
    damping : ndarray, shape (3, 3)
        D_P, mN s/mm (= kg/s).
    stiffness : ndarray, shape (3, 3)
        K_P, mN/mm (= kg/s^2).
    static_gain : ndarray, shape (3, 3)
        S = dP/du at equilibrium, mm/rad.
    offset : ndarray, shape (3,)
        c = -(A_p P0 + B u0), mm/s^2: the constant the absolute-coordinate model leaves to d.
    x0 : ndarray, shape (N, 3)
        Equilibrium node positions, mm.
    """

    model: NominalModel
    u0: np.ndarray
    P0: np.ndarray
    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    static_gain: np.ndarray
    offset: np.ndarray
    x0: np.ndarray

    def natural_frequencies_hz(self) -> np.ndarray:
        """Undamped natural frequencies of the condensed model, Hz, ascending, shape (3,)."""
        lam = np.linalg.eigvals(np.linalg.solve(self.mass, self.stiffness))
        return np.sort(np.sqrt(np.abs(lam.real))) / (2.0 * np.pi)


def _tripod_of(plant_or_tripod):
    if isinstance(plant_or_tripod, Tripod):
        return plant_or_tripod
    tripod = getattr(plant_or_tripod, "tripod", None)
    if isinstance(tripod, Tripod):
        return tripod
    raise ParameterTypeError("The 'plant_or_tripod' parameter of condense must be a Tripod or a "
                             f"FemTripodPlant; got {type(plant_or_tripod).__name__}")


def condense_details(plant_or_tripod, u0=None) -> Condensation:
    """Linearise at the equilibrium under ``u0`` and condense onto P, keeping every by-product.

    Parameters
    ----------
    plant_or_tripod : Tripod or FemTripodPlant
        The FEM tripod (a plant's own state is not touched: a fresh model is built).
    u0 : array_like, shape (3,), optional
        Operating arm angles, rad from the rest pose (default :data:`DEFAULT_OPERATING_POINT_RAD`,
        the rest pose u0 = 0).

    Returns
    -------
    Condensation

    Raises
    ------
    SimulationDiverged
        No static equilibrium at ``u0``.
    SingularMatrixError
        The condensed input matrix is singular (e.g. a clamp that does not move P).
    """
    from .integrators import free_dofs

    tripod = _tripod_of(plant_or_tripod)
    u0 = (DEFAULT_OPERATING_POINT_RAD.copy() if u0 is None
          else as_vector(u0, "u0", "condense", size=3))
    model = tripod.build_model()
    fixed = tripod.fixed_nodes
    x0 = tripod.static_pose(u0, model)
    n = model.n_dofs
    free = free_dofs(model.n_nodes, fixed)
    clamped = (3 * fixed[:, None] + np.arange(3)).ravel()

    K = model.tangent_stiffness(x0).tocsr()
    M = model.mass_matrix().tocsr()
    D = model.damping_matrix(x0).tocsr()
    K_ff = K[free][:, free].tocsc()
    K_fc = K[free][:, clamped]
    M_ff = M[free][:, free]
    D_ff = D[free][:, free]

    # C: dP/dx on the free DOFs (only the top piece's nodes enter P).
    position = np.full(n, -1, dtype=np.int64)
    position[free] = np.arange(free.size)
    top_dofs = (3 * tripod.top_nodes[:, None] + np.arange(3)).ravel()
    C = np.zeros((3, free.size))
    C[:, position[top_dofs]] = tripod.top_point_jacobian(x0)

    try:
        lu = spla.splu(K_ff)
    except RuntimeError as exc:
        raise SimulationDiverged(f"condense: the free stiffness is singular at u0 ({exc})") from exc
    Y = lu.solve(np.ascontiguousarray(C.T))                 # K_ff^-1 C^T, (n_f, 3)
    flexibility = C @ Y
    K_P = np.linalg.inv(0.5 * (flexibility + flexibility.T))
    T = Y @ K_P                                               # static shapes, C T = I
    G = tripod.fixed_velocity_per_rad(u0).reshape(3, -1).T    # (n_c, 3), mm/rad
    S = -C @ lu.solve(np.asarray(K_fc @ G))                   # static gain, mm/rad
    M_P = T.T @ (M_ff @ T)
    D_P = T.T @ (D_ff @ T)
    M_inv = np.linalg.inv(M_P)
    A_p = -M_inv @ K_P
    A_v = -M_inv @ D_P
    B = M_inv @ K_P @ S
    P0 = tripod.top_point(x0)
    offset = -(A_p @ P0 + B @ u0)
    nominal = NominalModel(A_v=A_v, A_p=A_p, B=B, name="fem-condensed", d0=offset)
    return Condensation(model=nominal, u0=u0, P0=P0, mass=M_P, damping=D_P, stiffness=K_P,
                        static_gain=S, offset=offset, x0=x0)


def condense(plant_or_tripod, u0=None) -> NominalModel:
    """Physics-derived nominal model (A_v, A_p, B) of P at arm angles ``u0`` (Guyan, Section III-B).

    Parameters
    ----------
    plant_or_tripod : Tripod or FemTripodPlant
        The FEM tripod.
    u0 : array_like, shape (3,), optional
        Operating arm angles, rad from the rest pose (default :data:`DEFAULT_OPERATING_POINT_RAD`,
        the rest pose u0 = 0).

    Returns
    -------
    NominalModel
        Named "fem-condensed"; valid for deviations from the operating point (see
        :func:`condense_details` for P0 and the constant left to d).
    """
    return condense_details(plant_or_tripod, u0).model
