"""Argument checks on models, shared by the estimation and control layers."""

from __future__ import annotations

from ..errors import ParameterTypeError
from .nominal import NominalModel

__all__ = ["require_nominal_model"]


def require_nominal_model(model, owner: str) -> NominalModel:
    """Return ``model`` if it is a :class:`~softtripod.model.nominal.NominalModel`.

    Parameters
    ----------
    model : object
        The value given as the 'model' parameter (A_v 1/s, A_p 1/s^2, B mm/(s^2 rad)).
    owner : str
        Name of the class or function, for the message.

    Raises
    ------
    ParameterTypeError
        ``model`` is not a NominalModel.
    """
    if not isinstance(model, NominalModel):
        raise ParameterTypeError(f"The 'model' parameter of {owner} must be a NominalModel; "
                                 f"got {type(model).__name__}")
    return model
