"""Side-by-side comparison of nominal models (identified, FEM-condensed, the paper's printed one).

Three views that do not depend on one model's parametrisation: the open-loop poles, the static gain
from u to P (the steady state of (2): 0 = A_p P + B u, so P = -A_p^-1 B u), and how well each model
explains a measured record (R^2 of P'' given the measured P, P' and u, each model with its best
constant offset, the constant part of d).
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..model.nominal import NominalModel
from .least_squares import r_squared

__all__ = ["static_gain", "model_summary", "compare_models"]


def static_gain(model: NominalModel) -> np.ndarray | None:
    """Steady-state gain dP/du = -A_p^-1 B of the nominal model (2), mm/rad; None if A_p is singular.

    Parameters
    ----------
    model : NominalModel
        The model.
    """
    if np.linalg.cond(model.A_p) > 1e12:
        return None
    return -np.linalg.solve(model.A_p, model.B)


def model_summary(model: NominalModel, derivatives=None, u=None, offset: bool = True) -> dict:
    """Poles, cond(B), static gain and (optionally) the R^2 of P'' on a record.

    Parameters
    ----------
    model : NominalModel
        The model to describe.
    derivatives : ndarray, shape (N, 3, 3), optional
        P (mm), P' (mm/s), P'' (mm/s^2) of a record (as returned by ``estimate_derivatives``).
    u : ndarray, shape (N, 3), optional
        Applied angles of that record, rad.
    offset : bool
        Score each model with its best constant offset added (the constant part of d, as the
        identification's d0): a model of deviations from an operating point, such as the
        FEM-condensed one, is then not penalised for P being measured from the base.

    Returns
    -------
    dict
        ``name``, ``max_pole_real_1_s``, ``slowest_pole_abs_1_s``, ``fastest_pole_abs_1_s``,
        ``condition_B``, ``static_gain_mm_per_rad`` (3x3 list or None) and, with a record,
        ``r2_record`` (per-axis R^2 of P'').
    """
    poles = model.poles()
    gain = static_gain(model)
    out = {"name": model.name, "max_pole_real_1_s": float(np.max(poles.real)),
           "slowest_pole_abs_1_s": float(np.min(np.abs(poles))),
           "fastest_pole_abs_1_s": float(np.max(np.abs(poles))),
           "condition_B": model.condition_number,
           "static_gain_mm_per_rad": None if gain is None else gain.tolist()}
    if derivatives is not None and u is not None:
        D = np.asarray(derivatives, dtype=float)
        predicted = model.acceleration(D[:, 0], D[:, 1], np.asarray(u, dtype=float))
        if offset:
            predicted = predicted + np.mean(D[:, 2] - predicted, axis=0)
        out["r2_record"] = r_squared(D[:, 2], predicted).tolist()
    return out


def compare_models(models: dict[str, NominalModel], reference: str, derivatives=None, u=None,
                   offset: bool = True) -> dict:
    """Summaries of several models and their relative differences to one of them.

    Parameters
    ----------
    models : dict of str to NominalModel
        The models by label (e.g. "identified", "fem-condensed", "paper").
    reference : str
        The label the others are compared with.
    derivatives, u : optional
        A record as in :func:`model_summary`, to score every model on the same data.
    offset : bool
        As in :func:`model_summary`.

    Returns
    -------
    dict
        label -> summary, each with ``relative_difference`` (Frobenius norm of the difference of
        [A_v, A_p, B] divided by the reference's, per matrix) and ``static_gain_relative_difference``.
    """
    if reference not in models:
        raise ParameterError(f"The 'reference' parameter of compare_models must be one of "
                             f"{', '.join(models)}; got {reference!r}")
    ref = models[reference]
    ref_gain = static_gain(ref)
    out = {}
    for label, model in models.items():
        summary = model_summary(model, derivatives, u, offset)
        summary["relative_difference"] = {
            key: float(np.linalg.norm(getattr(model, key) - getattr(ref, key))
                       / max(np.linalg.norm(getattr(ref, key)), 1e-300))
            for key in ("A_v", "A_p", "B")}
        gain = static_gain(model)
        summary["static_gain_relative_difference"] = (
            None if gain is None or ref_gain is None
            else float(np.linalg.norm(gain - ref_gain) / max(np.linalg.norm(ref_gain), 1e-300)))
        out[label] = summary
    return out
