"""The nominal linear model of the top point P, the paper's equations (2) and (3).

Convention (NOTES.md erratum 1, fixed once for the whole package)::

    P'' = A_v P' + A_p P + B u + d(t)

with P in mm, P' in mm/s, P'' in mm/s^2, u the three servo angles in rad (0 = the kit's rest pose,
positive with the arm tip up; see :mod:`softtripod.model.angles`), so A_v is in 1/s, A_p in 1/s^2 and B in mm/(s^2 rad). The paper's
printed matrices are named A_p1 (in front of P' in (2) and in the identification of Section
VII-B-1) and A_p2 (in front of P): here A_p1 -> ``A_v`` and A_p2 -> ``A_p``. The paper's u is in
degrees (NOTES.md item 6), so its printed B is multiplied by 180/pi on loading.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from .._validation import as_array, as_matrix
from ..config import load_toml, save_toml
from ..errors import ConfigError, SingularMatrixError

__all__ = ["NominalModel", "PAPER_A_P1", "PAPER_A_P2", "PAPER_B_PER_DEG"]

#: The paper's identified matrices, as printed in Section VII-B-1.
PAPER_A_P1 = ((-0.10, -0.11, -0.20), (0.35, -0.21, -0.20), (0.19, 0.29, -0.17))
PAPER_A_P2 = ((-0.13, 0.12, -0.67), (-0.33, 0.19, 0.15), (-0.37, -0.29, 0.59))
PAPER_B_PER_DEG = ((0.86, 0.34, 0.04), (-0.25, 0.73, -0.32), (-0.37, 0.82, 0.41))

#: Condition numbers of B above this are treated as singular.
MAX_CONDITION = 1e8


@dataclasses.dataclass(frozen=True)
class NominalModel:
    """P'' = A_v P' + A_p P + B u + d0 (paper (2), with A_p1 -> A_v and A_p2 -> A_p; affine).

    Parameters
    ----------
    A_v : array_like, shape (3, 3)
        Multiplies the velocity P' (1/s). The paper's A_p1.
    A_p : array_like, shape (3, 3)
        Multiplies the position P (1/s^2). The paper's A_p2.
    B : array_like, shape (3, 3)
        Input matrix, mm/(s^2 rad); must be invertible (the controller (10) uses B^-1).
    name : str
        Where the model comes from ("paper", "identified", "fem-condensed", ...).
    d0 : array_like, shape (3,), optional
        Constant term, mm/s^2 (default zero: the paper's linear (2)). P is measured from the base,
        not from the rest pose, so at rest (P' = 0, u = 0) P'' = 0 needs A_p P0 + d0 = 0: a model
        of the kit without d0 asks for a command that holds P0 = 0, and every law that uses the
        model (10, SMC, and (10) without d-hat above all) inherits that bias. The identification
        fits d0 beside the matrices and the FEM condensation computes it (-A_p P0 - B u0); the
        laws add it to the model's prediction, so d-hat of (9) is the uncertainty beyond it.

    Raises
    ------
    ShapeError, NonFiniteError
        Wrong shapes or non-finite entries.
    SingularMatrixError
        B is singular or its condition number exceeds 1e8.
    """

    A_v: np.ndarray
    A_p: np.ndarray
    B: np.ndarray
    name: str = "custom"
    d0: np.ndarray | None = None

    def __post_init__(self):
        owner = "NominalModel"
        for field in ("A_v", "A_p", "B"):
            arr = as_matrix(getattr(self, field), field, owner).copy()
            arr.setflags(write=False)
            object.__setattr__(self, field, arr)
        d0 = np.zeros(3) if self.d0 is None else as_array(self.d0, "d0", owner, (3,)).copy()
        d0.setflags(write=False)
        object.__setattr__(self, "d0", d0)
        cond = self.condition_number
        if not math.isfinite(cond) or cond > MAX_CONDITION:
            raise SingularMatrixError(
                f"The 'B' parameter of NominalModel must be invertible; got condition number {cond:.3g}")
        B_inv = np.linalg.inv(self.B)
        B_inv.setflags(write=False)
        object.__setattr__(self, "_B_inv", B_inv)

    @property
    def condition_number(self) -> float:
        """2-norm condition number of B (dimensionless)."""
        return float(np.linalg.cond(self.B))

    @property
    def B_inv(self) -> np.ndarray:
        """B^-1, rad s^2/mm."""
        return self._B_inv

    @classmethod
    def paper(cls) -> "NominalModel":
        """The matrices identified in the paper (Section VII-B-1), B converted from per-degree to per-rad.

        The paper's identified model is open-loop unstable and slow compared with a silicone tripod
        (NOTES.md item 6): it is a crude nominal model, which is the point of the method.
        """
        return cls(A_v=PAPER_A_P1, A_p=PAPER_A_P2,
                   B=np.asarray(PAPER_B_PER_DEG) * (180.0 / math.pi), name="paper")

    def acceleration(self, P, P_dot, u) -> np.ndarray:
        """Nominal P'' (mm/s^2) from P (mm), P' (mm/s) and u (rad); each (3,) or stacked (N, 3).

        Includes the constant d0."""
        P, P_dot, u = np.asarray(P, float), np.asarray(P_dot, float), np.asarray(u, float)
        return P_dot @ self.A_v.T + P @ self.A_p.T + u @ self.B.T + self.d0

    @property
    def is_affine(self) -> bool:
        """Whether the model has a nonzero constant term d0."""
        return bool(np.any(self.d0 != 0.0))

    def rest_command(self, P) -> np.ndarray:
        """The angles (rad) that hold P (mm) at rest in the model: B u = -(A_p P + d0)."""
        return -self.B_inv @ (self.A_p @ np.asarray(P, float) + self.d0)

    def with_offset(self, d0) -> "NominalModel":
        """The same matrices with the constant term ``d0`` (mm/s^2, (3,))."""
        return dataclasses.replace(self, d0=d0)

    def state_space(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, Bs) of x' = A x + Bs u with x = (P, P'): A is 6x6, Bs is 6x3."""
        A = np.zeros((6, 6))
        A[:3, 3:] = np.eye(3)
        A[3:, :3] = self.A_p
        A[3:, 3:] = self.A_v
        Bs = np.zeros((6, 3))
        Bs[3:] = self.B
        return A, Bs

    def poles(self) -> np.ndarray:
        """Open-loop eigenvalues of the nominal model (1/s)."""
        return np.linalg.eigvals(self.state_space()[0])

    def to_dict(self) -> dict:
        """A TOML-ready dict: ``{"model": {"name", "convention", "A_v", "A_p", "B"[, "d0"]}}``
        (``d0`` only when nonzero, so a linear model's file is unchanged)."""
        table = {
            "name": self.name,
            "convention": "P'' = A_v P' + A_p P + B u + d0 + d; P mm, u rad",
            "A_v": self.A_v.tolist(), "A_p": self.A_p.tolist(), "B": self.B.tolist(),
        }
        if self.is_affine:
            table["d0"] = self.d0.tolist()
        return {"model": table}

    @classmethod
    def from_dict(cls, data: dict, source: str = "model") -> "NominalModel":
        """Inverse of :meth:`to_dict`; errors name the missing or malformed key."""
        table = data.get("model")
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: missing table [model]")
        unknown = sorted(set(table) - {"name", "convention", "A_v", "A_p", "B", "d0"})
        if unknown:
            raise ConfigError(f"{source}: unknown key 'model.{unknown[0]}'")
        for key in ("A_v", "A_p", "B"):
            if key not in table:
                raise ConfigError(f"{source}: missing required key 'model.{key}'")
        try:
            return cls(A_v=table["A_v"], A_p=table["A_p"], B=table["B"],
                       name=str(table.get("name", "custom")), d0=table.get("d0"))
        except SingularMatrixError:
            raise
        except ValueError as exc:
            raise ConfigError(f"{source}: invalid 'model': {exc}") from exc

    def save(self, path: str | Path) -> None:
        """Write the model as TOML (atomically)."""
        save_toml(self.to_dict(), path)

    @classmethod
    def load(cls, path: str | Path) -> "NominalModel":
        """Read a model written by :meth:`save` (or by ``softtripod identify``)."""
        return cls.from_dict(load_toml(path), source=str(path))
