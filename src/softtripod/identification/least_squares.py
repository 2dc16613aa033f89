"""Least-squares identification of the nominal model (the paper's Section VII-B-1).

With P' and P'' estimated from the record, the nominal model (2) (convention of NOTES.md erratum 1)

.. math:: \\ddot P(t) = [A_v,\\; A_p,\\; B]\\, [\\dot P^T(t),\\; P^T(t),\\; u^T(t)]^T

is linear in the 27 unknowns; stacking the samples gives an ordinary least-squares problem, solved
here with column scaling (P' in mm/s, P in mm and u in rad differ by orders of magnitude). The
residual is the lumped uncertainty of (3) on the record, d = P'' - A_v P' - A_p P - B u.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._validation import as_array, check_in_range, check_nonnegative
from ..errors import ShapeError, SingularMatrixError
from ..model.nominal import NominalModel
from .derivatives import estimate_derivatives

__all__ = ["regressors", "fit_nominal_model", "r_squared", "residual_statistics", "IdentificationResult",
           "identify"]


def regressors(P_dot, P, u) -> np.ndarray:
    """The regressor matrix [P_dot, P, u] (N, 9), one row per sample.

    Parameters
    ----------
    P_dot, P, u : array_like, shape (N, 3)
        Velocity P' (mm/s), position P (mm) and servo angles u (rad).
    """
    P_dot, P, u = (np.asarray(a, dtype=float) for a in (P_dot, P, u))
    return np.hstack([P_dot, P, u])


def fit_nominal_model(P_ddot, P_dot, P, u, name: str = "identified",
                      offset: bool = False) -> tuple[NominalModel, dict]:
    """Least-squares [A_v, A_p, B] from samples of P'' (mm/s^2), P' (mm/s), P (mm) and u (rad).

    Parameters
    ----------
    P_ddot, P_dot, P, u : array_like, shape (N, 3)
        Samples; N must be at least 9 (27 unknowns, 3 per row).
    name : str
        The returned model's name.
    offset : bool
        Also fit a constant d0 (mm/s^2): P'' = A_v P' + A_p P + B u + d0. The constant part of d
        (the weight, the rest position away from the origin) then does not bias A_p and B; d0 is
        kept in the returned (affine) model, so every law that uses the model holds the rest pose
        without leaving it to the closed-loop estimate of d (at rest A_p P0 + d0 = 0).

    Returns
    -------
    model : NominalModel
        A_v (1/s), A_p (1/s^2), B (mm/(s^2 rad)) and, with ``offset``, d0 (mm/s^2).
    info : dict
        ``regressor_condition`` (condition number of the scaled regressor matrix, dimensionless),
        ``rank`` and ``offset_mm_s2`` (d0 as a list, or None).

    Raises
    ------
    ShapeError
        Inconsistent shapes or too few samples.
    SingularMatrixError
        The regressors are rank deficient (the input does not excite every direction) or the
        identified B is singular.
    """
    owner = "fit_nominal_model"
    Y = as_array(P_ddot, "P_ddot", owner, (None, 3))
    n = Y.shape[0]
    X = regressors(as_array(P_dot, "P_dot", owner, (n, 3)), as_array(P, "P", owner, (n, 3)),
                   as_array(u, "u", owner, (n, 3)))
    if n < 9:
        raise ShapeError(f"The 'P_ddot' parameter of {owner} must hold at least 9 samples; got {n}")
    if offset:
        X = np.hstack([X, np.ones((n, 1))])
    scale = np.sqrt(np.mean(X ** 2, axis=0))
    scale[scale == 0] = 1.0
    Xs = X / scale
    theta_s, _, rank, sv = np.linalg.lstsq(Xs, Y, rcond=None)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    if rank < X.shape[1]:
        raise SingularMatrixError(f"The regressors [P', P, u] of {owner} have rank {rank} < {X.shape[1]}: "
                                  "the input does not excite every direction")
    theta = theta_s / scale[:, None]
    model = NominalModel(A_v=theta[0:3].T, A_p=theta[3:6].T, B=theta[6:9].T, name=name,
                         d0=theta[9] if offset else None)
    return model, {"regressor_condition": cond, "rank": int(rank),
                   "offset_mm_s2": theta[9].tolist() if offset else None}


def r_squared(observed, predicted) -> np.ndarray:
    """Per-column coefficient of determination 1 - SS_res / SS_tot (dimensionless; 1 is perfect).

    Parameters
    ----------
    observed, predicted : array_like, shape (N, C)
        Samples and model predictions, in the same units; a constant column gives NaN.
    """
    observed = np.asarray(observed, dtype=float)
    predicted = np.asarray(predicted, dtype=float)
    ss_res = np.sum((observed - predicted) ** 2, axis=0)
    ss_tot = np.sum((observed - observed.mean(axis=0)) ** 2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ss_tot > 0, 1.0 - ss_res / np.where(ss_tot > 0, ss_tot, 1.0), np.nan)


def residual_statistics(d) -> dict:
    """Per-axis mean, standard deviation, RMS and largest magnitude of the residual d.

    Parameters
    ----------
    d : array_like, shape (N, 3)
        Residual P'' - A_v P' - A_p P - B u, mm/s^2.
    """
    d = np.asarray(d, dtype=float)
    return {"mean_mm_s2": d.mean(axis=0).tolist(), "std_mm_s2": d.std(axis=0).tolist(),
            "max_abs_mm_s2": np.abs(d).max(axis=0).tolist(),
            "rms_mm_s2": np.sqrt(np.mean(d ** 2, axis=0)).tolist()}


@dataclasses.dataclass(frozen=True)
class IdentificationResult:
    """The identified model and its fit report.

    Attributes
    ----------
    model : NominalModel
        The identified [A_v, A_p, B].
    r2_train, r2_test : list of 3 floats
        Per-axis R^2 of P'' (x, y, z) on the fitting and on the held-out samples (``r2_test`` is
        NaN when nothing is held out; it is then left out of :meth:`to_dict`).
    condition_B : float
        2-norm condition number of the identified B.
    regressor_condition : float
        Condition number of the column-scaled regressor matrix.
    residual : dict
        :func:`residual_statistics` of d over all used samples (mm/s^2).
    method : str
        The differentiator used.
    n_train, n_test : int
        Samples used for the fit and held out.
    skip_s, holdout_fraction : float
        The settings of :func:`identify`.
    offset_mm_s2 : list of 3 floats or None
        The fitted constant d0 (mm/s^2) when ``offset`` was used.
    """

    model: NominalModel
    r2_train: list
    r2_test: list
    condition_B: float
    regressor_condition: float
    residual: dict
    method: str
    n_train: int
    n_test: int
    skip_s: float
    holdout_fraction: float
    offset_mm_s2: list | None = None

    def to_dict(self) -> dict:
        """A TOML/JSON-ready fit report (the ``[fit]`` table written next to ``[model]``)."""
        r2_test = None if any(np.isnan(self.r2_test)) else list(self.r2_test)
        return {"method": self.method, "r2_train": list(self.r2_train), "r2_test": r2_test,
                "condition_B": self.condition_B, "regressor_condition": self.regressor_condition,
                "n_train": self.n_train, "n_test": self.n_test, "skip_s": self.skip_s,
                "holdout_fraction": self.holdout_fraction, "offset_mm_s2": self.offset_mm_s2,
                "max_pole_real_1_s": float(np.max(self.model.poles().real)),
                "residual": dict(self.residual)}

    def save(self, path) -> None:
        """Write ``[model]`` (readable by :meth:`NominalModel.load`) and the ``[fit]`` report as TOML."""
        from ..config import save_toml

        data = self.model.to_dict()
        data["fit"] = self.to_dict()
        save_toml(data, path)

    def summary(self) -> str:
        """A few human-readable lines: R^2 per axis, cond(B), residual RMS, poles."""
        axes = "xyz"
        r2 = ", ".join(f"{a} {v:.3f}" for a, v in zip(axes, self.r2_test))
        rms = ", ".join(f"{a} {v:.3g}" for a, v in zip(axes, self.residual["rms_mm_s2"]))
        poles = self.model.poles()
        return (f"method {self.method}; {self.n_train} samples fitted, {self.n_test} held out\n"
                f"held-out R^2 of P'': {r2}\n"
                f"cond(B) = {self.condition_B:.3g}; regressor condition = {self.regressor_condition:.3g}\n"
                f"residual d RMS (mm/s^2): {rms}\n"
                f"largest pole real part: {np.max(poles.real):+.3g} 1/s")


def identify(t, P, u, method: str = "homd", differentiator: dict | None = None, skip_s: float = 0.5,
             holdout_fraction: float = 0.3, name: str = "identified",
             offset: bool = True) -> IdentificationResult:
    """Identify [A_v, A_p, B] from a record (time, P, u) as in the paper's Section VII-B-1.

    Parameters
    ----------
    t : array_like, shape (N,)
        Capture times, s, strictly increasing.
    P : array_like, shape (N, 3)
        Measured top-point positions, mm.
    u : array_like, shape (N, 3)
        Servo angles applied at the capture times, rad from the kit's rest pose.
    method : str
        Differentiator for P' and P'' (see :func:`estimate_derivatives`); "homd" as in the paper.
    differentiator : dict, optional
        Extra differentiator settings (a TOML table's keys).
    skip_s : float
        Initial interval discarded while the differentiator converges, s.
    holdout_fraction : float
        Fraction of the remaining samples, at the end of the record, kept out of the fit and used for
        the reported R^2 (0 reports R^2 on the fitting data only; then ``r2_test`` is NaN).
    name : str
        Name of the returned model.
    offset : bool
        Fit a constant d0 beside [A_v, A_p, B] (see :func:`fit_nominal_model`); default True,
        because P is measured from the base, not from the rest position.

    Returns
    -------
    IdentificationResult
    """
    owner = "identify"
    t = as_array(t, "t", owner, (None,))
    P = as_array(P, "P", owner, (t.size, 3))
    u = as_array(u, "u", owner, (t.size, 3))
    check_nonnegative(skip_s, "skip_s", owner)
    check_in_range(holdout_fraction, "holdout_fraction", owner, 0.0, 0.9)
    D = estimate_derivatives(t, P, method, differentiator)
    use = t >= t[0] + skip_s
    if np.count_nonzero(use) < 12:
        raise ShapeError(f"The record given to {owner} keeps {np.count_nonzero(use)} samples after "
                         f"skip_s = {skip_s} s; at least 12 are needed")
    idx = np.flatnonzero(use)
    n_test = int(round(holdout_fraction * idx.size))
    train, test = idx[: idx.size - n_test], idx[idx.size - n_test:]
    P_hat, P_dot, P_ddot = D[:, 0], D[:, 1], D[:, 2]
    model, info = fit_nominal_model(P_ddot[train], P_dot[train], P_hat[train], u[train], name=name,
                                    offset=offset)
    predicted = model.acceleration(P_hat, P_dot, u)   # d0 included
    r2_train = r_squared(P_ddot[train], predicted[train])
    r2_test = r_squared(P_ddot[test], predicted[test]) if n_test > 1 else np.full(3, np.nan)
    d = P_ddot[idx] - predicted[idx]
    return IdentificationResult(
        model=model, r2_train=r2_train.tolist(), r2_test=r2_test.tolist(),
        condition_B=model.condition_number, regressor_condition=info["regressor_condition"],
        residual=residual_statistics(d), method=method, n_train=int(train.size), n_test=n_test,
        skip_s=float(skip_s), holdout_fraction=float(holdout_fraction),
        offset_mm_s2=info["offset_mm_s2"])
