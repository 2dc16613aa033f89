"""Keyword construction of what scenario files describe as tables.

Files give a controller as a ``[controller]`` table; from Python the same settings are a config
dataclass (:class:`~softtripod.control.factory.ProposedConfig`, ``PIDConfig``, ``SMCConfig``,
``ADRCConfig``) and a :class:`~softtripod.estimation.config.DifferentiatorConfig`, built by the
same factory, so the defaults and the checks are those of the files::

    import softtripod as st

    model = st.synthetic_model(lift_mm_per_rad=15.0, radial_mm_per_rad=24.0)
    controller = st.make_controller(model, rate_hz=120.0,
                                    config=st.ProposedConfig(settling_time_s=0.3),
                                    differentiator=st.DifferentiatorConfig(method="hosm", L=1e6))
"""

from __future__ import annotations

import dataclasses

from .config import to_dict
from .errors import ConfigError, ParameterTypeError

__all__ = ["make_controller"]


def make_controller(model, rate_hz: float, config=None, *, compensate: bool = True,
                    differentiator=None):
    """A controller from its configuration object.

    Parameters
    ----------
    model : NominalModel
        The controller's nominal model (A_v 1/s, A_p 1/s^2, B mm/(s^2 rad)).
    rate_hz : float
        Control (measurement) rate, Hz: the differentiator's dt and the sampled gain check.
    config : ProposedConfig, PIDConfig, SMCConfig or ADRCConfig, optional
        The controller and its settings (default ``ProposedConfig()``: the law (10) with the
        estimate (9)); each field as in the ``[controller]`` table (s, rad, rad/s, 1/s^2, ...).
    compensate : bool
        ProposedConfig only: False drops the compensation d_hat from (10) (the kind
        "proposed_no_compensation" of the files).
    differentiator : DifferentiatorConfig, optional
        The differentiator of P' and P'' (ProposedConfig and SMCConfig only).

    Returns
    -------
    Controller
        CompensatingController, PIDController, SlidingModeController or ADRCController.

    Raises
    ------
    ConfigError
        A bad value, a differentiator given twice or to a controller without one, or gains
        unstable at this rate (as for a ``[controller]`` table).
    """
    from .control.factory import CONTROLLER_KINDS, ProposedConfig, build_controller
    from .estimation.config import DifferentiatorConfig

    config = ProposedConfig() if config is None else config
    kinds = {cls: kind for kind, cls in reversed(CONTROLLER_KINDS.items())}
    if type(config) not in kinds:
        names = ", ".join(sorted({cls.__name__ for cls in CONTROLLER_KINDS.values()}))
        raise ParameterTypeError(f"The 'config' parameter of make_controller must be one of "
                                 f"{names}; got {type(config).__name__}")
    kind = kinds[type(config)]   # ProposedConfig: "proposed", the first of its two kinds
    if not compensate:
        if kind != "proposed":
            raise ConfigError("The 'compensate' parameter of make_controller applies only to "
                              "ProposedConfig")
        kind = "proposed_no_compensation"
    table = {"kind": kind, **to_dict(config)}
    if differentiator is not None:
        if not isinstance(differentiator, DifferentiatorConfig):
            raise ParameterTypeError("The 'differentiator' parameter of make_controller must be a "
                                     f"DifferentiatorConfig; got {type(differentiator).__name__}")
        if "differentiator" in table:
            raise ConfigError("make_controller got a differentiator twice: in 'config' and as "
                              "'differentiator'")
        if not any(f.name == "differentiator" for f in dataclasses.fields(config)):
            raise ConfigError(f"{type(config).__name__} takes no differentiator")
        table["differentiator"] = to_dict(differentiator)
    return build_controller(table, model, rate_hz, path=type(config).__name__)
