"""Build a controller from a scenario table (``[controller]`` in a scenario TOML).

``table["kind"]`` selects the controller; the other keys are the fields of that kind's dataclass,
parsed strictly by :func:`softtripod.config.from_dict` (unknown key, wrong type or bad value ->
``ConfigError`` naming the dotted key). Gains default to each controller's documented tuning rule
from a settling time; explicit gains override the rule entry by entry. A nested
``differentiator`` table goes to :func:`softtripod.estimation.build_differentiator`.

Example::

    [controller]
    kind = "proposed"
    settling_time_s = 0.4
    damping = 1.0
    u_min = -0.3            # rad from the rest pose; default -0.526, the servos' range
    u_max = 1.2             # (U_MIN_RAD..U_MAX_RAD of softtripod.model.angles)
    rate_max = 9.0
    [controller.differentiator]
    ...
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ..config import from_dict
from ..errors import ConfigError, ParameterError, SofttripodError
from ..model.angles import U_MAX_RAD, U_MIN_RAD
from ..model.nominal import NominalModel
from .adrc import ADRCController, adrc_gains
from .base import Controller
from .compensating import CompensatingController
from .gains import check_gains, gains_from_settling
from .pid import PIDController, pid_gains_from_settling
from .smc import SlidingModeController, smc_gains

__all__ = ["ProposedConfig", "PIDConfig", "SMCConfig", "ADRCConfig", "build_controller",
           "CONTROLLER_KINDS"]

Axis = float | tuple[float, float, float]


def _positive(obj, names: tuple[str, ...], allow_zero: bool = False) -> None:
    for name in names:
        value = getattr(obj, name)
        if value is None:
            continue
        values = value if isinstance(value, tuple) else (value,)
        bad = [v for v in values if not (v >= 0 if allow_zero else v > 0) or not math.isfinite(v)]
        if bad:
            raise ParameterError(f"'{name}' must be {'>= 0' if allow_zero else '> 0'}; got {value!r}")


def _limits_check(obj) -> None:
    _positive(obj, ("rate_max",))
    if obj.u_min is not None and obj.u_max is not None:
        lo = np.broadcast_to(obj.u_min, 3)
        hi = np.broadcast_to(obj.u_max, 3)
        if np.any(lo >= hi):
            raise ParameterError(f"'u_min' must be below 'u_max'; got {obj.u_min!r} and {obj.u_max!r}")


@dataclasses.dataclass
class ProposedConfig:
    """Config of the compensating controller (kinds "proposed", "proposed_no_compensation").

    Parameters
    ----------
    settling_time_s, damping, band : float or 3 floats
        Gain rule :func:`gains_from_settling` (s, dimensionless, relative band).
    Kp, Kd : float or 3 floats, optional
        Explicit gains (1/s^2, 1/s), overriding the rule.
    literal_eq9 : bool
        The paper's printed (9) without B u (demonstration only).
    input_aware : bool
        Differentiate y - q with q'' = B u (see :class:`CompensatingController`, whose default it
        shares): True. With a real differentiator the paper's plain form diverges unless d_hat is
        filtered, and even then fails at 120 Hz or with 0.2 mm noise (docs/control.md). Set
        ``input_aware = false`` (and e.g. ``d_filter_s = 0.03``) for the paper's form.
    d_filter_s : float or 3 floats
        Low-pass time constant on d_hat, s (0 = none).
    u_min, u_max : float or 3 floats
        Command range, rad from the kit's rest pose (:mod:`softtripod.model.angles`); default
        ``U_MIN_RAD`` and ``U_MAX_RAD``, the servos' range (-30.14 to +84.28 deg).
    rate_max : float or 3 floats, optional
        Command rate limit, rad/s.
    differentiator : dict, optional
        Table for :func:`softtripod.estimation.build_differentiator` (order >= 2); default
        :data:`softtripod.estimation.config.DEFAULT_DIFFERENTIATOR`.
    """

    settling_time_s: Axis = 0.4
    damping: Axis = 1.0
    band: float = 0.02
    Kp: Axis | None = None
    Kd: Axis | None = None
    literal_eq9: bool = False
    input_aware: bool = True
    d_filter_s: Axis = 0.0
    u_min: Axis = U_MIN_RAD
    u_max: Axis = U_MAX_RAD
    rate_max: Axis | None = None
    differentiator: dict[str, Any] | None = None

    def __post_init__(self):
        _positive(self, ("settling_time_s", "damping", "band", "Kp", "Kd"))
        _positive(self, ("d_filter_s",), allow_zero=True)
        if not self.band < 1:
            raise ParameterError(f"'band' must be in (0, 1); got {self.band!r}")
        _limits_check(self)


@dataclasses.dataclass
class PIDConfig:
    """Config of the PID baseline (kind "pid"); see :func:`pid_gains_from_settling`.

    Parameters
    ----------
    settling_time_s, damping, alpha, band, filter_ratio, min_filter_s
        Rule :func:`pid_gains_from_settling` (s, dimensionless, relative, relative, N, s).
    Kp, Ki, Kd, tau_f, tracking_time_s : float or 3 floats, optional
        Explicit values (1/s^2, 1/s^3, 1/s, s, s), overriding the rule.
    u_min, u_max : float or 3 floats
        Command range, rad from the kit's rest pose (:mod:`softtripod.model.angles`); default
        ``U_MIN_RAD`` and ``U_MAX_RAD``, the servos' range (-30.14 to +84.28 deg).
    rate_max : float or 3 floats, optional
        Command rate limit, rad/s.
    """

    settling_time_s: Axis = 1.0
    damping: Axis = 1.0
    alpha: float = 1.0
    band: float = 0.02
    filter_ratio: float = 10.0
    min_filter_s: float = 0.0
    Kp: Axis | None = None
    Ki: Axis | None = None
    Kd: Axis | None = None
    tau_f: Axis | None = None
    tracking_time_s: Axis | None = None
    u_min: Axis = U_MIN_RAD
    u_max: Axis = U_MAX_RAD
    rate_max: Axis | None = None

    def __post_init__(self):
        _positive(self, ("settling_time_s", "damping", "alpha", "band", "filter_ratio", "Kp",
                         "tau_f", "tracking_time_s"))
        _positive(self, ("Ki", "Kd", "min_filter_s"), allow_zero=True)
        if not self.band < 1:
            raise ParameterError(f"'band' must be in (0, 1); got {self.band!r}")
        _limits_check(self)


@dataclasses.dataclass
class SMCConfig:
    """Config of the sliding-mode baseline (kind "smc"); see :func:`smc_gains`.

    Parameters
    ----------
    settling_time_s, disturbance_bound, error_tolerance_mm, margin, band
        Rule :func:`smc_gains` (s, mm/s^2, mm, relative, relative).
    lam, K, phi : float or 3 floats, optional
        Explicit values (1/s, mm/s^2, mm/s), overriding the rule.
    u_min, u_max : float or 3 floats
        Command range, rad from the kit's rest pose (:mod:`softtripod.model.angles`); default
        ``U_MIN_RAD`` and ``U_MAX_RAD``, the servos' range (-30.14 to +84.28 deg).
    rate_max : float or 3 floats, optional
        Command rate limit, rad/s.
    differentiator : dict, optional
        Table for :func:`softtripod.estimation.build_differentiator` (order >= 1); default
        :data:`softtripod.estimation.config.DEFAULT_DIFFERENTIATOR`.
    """

    settling_time_s: Axis = 0.4
    disturbance_bound: Axis = 500.0
    error_tolerance_mm: Axis = 0.2
    margin: float = 0.5
    band: float = 0.02
    lam: Axis | None = None
    K: Axis | None = None
    phi: Axis | None = None
    u_min: Axis = U_MIN_RAD
    u_max: Axis = U_MAX_RAD
    rate_max: Axis | None = None
    differentiator: dict[str, Any] | None = None

    def __post_init__(self):
        _positive(self, ("settling_time_s", "disturbance_bound", "error_tolerance_mm", "band",
                         "lam", "K"))
        _positive(self, ("margin", "phi"), allow_zero=True)
        if not self.band < 1:
            raise ParameterError(f"'band' must be in (0, 1); got {self.band!r}")
        _limits_check(self)


@dataclasses.dataclass
class ADRCConfig:
    """Config of the ADRC baseline (kind "adrc"); see :func:`adrc_gains`.

    Parameters
    ----------
    settling_time_s, observer_ratio, band : float
        Rule :func:`adrc_gains` (s, omega_o / omega_c, relative band).
    Kp, Kd : float or 3 floats, optional
        Explicit gains (1/s^2, 1/s), overriding the rule.
    observer_bandwidth_rad_s : float, optional
        Explicit ESO bandwidth, rad/s.
    u_min, u_max : float or 3 floats
        Command range, rad from the kit's rest pose (:mod:`softtripod.model.angles`); default
        ``U_MIN_RAD`` and ``U_MAX_RAD``, the servos' range (-30.14 to +84.28 deg).
    rate_max : float or 3 floats, optional
        Command rate limit, rad/s.
    """

    settling_time_s: float = 0.4
    observer_ratio: float = 5.0
    band: float = 0.02
    Kp: Axis | None = None
    Kd: Axis | None = None
    observer_bandwidth_rad_s: float | None = None
    u_min: Axis = U_MIN_RAD
    u_max: Axis = U_MAX_RAD
    rate_max: Axis | None = None

    def __post_init__(self):
        _positive(self, ("settling_time_s", "observer_ratio", "band", "Kp", "Kd",
                         "observer_bandwidth_rad_s"))
        if not self.band < 1:
            raise ParameterError(f"'band' must be in (0, 1); got {self.band!r}")
        _limits_check(self)


#: kind -> config dataclass
CONTROLLER_KINDS = {"proposed": ProposedConfig, "proposed_no_compensation": ProposedConfig,
                    "pid": PIDConfig, "smc": SMCConfig, "adrc": ADRCConfig}


def _pick(explicit, rule):
    return rule if explicit is None else explicit


def _differentiator(table, dt: float, path: str):
    from ..estimation.config import DEFAULT_DIFFERENTIATOR, build_differentiator
    return build_differentiator(DEFAULT_DIFFERENTIATOR if table is None else table, dt,
                                f"{path}.differentiator")


def _check_sampled(kp, kd, dt: float, path: str) -> None:
    try:
        check_gains(kp, kd, dt=dt)
    except SofttripodError as exc:
        raise ConfigError(f"invalid '{path}': {exc}") from exc


def build_controller(table: dict, model: NominalModel, rate_hz: float,
                     path: str = "controller") -> Controller:
    """A controller from its scenario table.

    Parameters
    ----------
    table : dict
        ``kind`` ("proposed", "proposed_no_compensation", "pid", "smc", "adrc") plus the fields of
        :class:`ProposedConfig`, :class:`PIDConfig`, :class:`SMCConfig` or :class:`ADRCConfig`.
    model : NominalModel
        Nominal matrices (A_v 1/s, A_p 1/s^2, B mm/(s^2 rad)).
    rate_hz : float
        Control (measurement) rate, Hz: the differentiator's dt and the sampled gain check.
    path : str
        Dotted key of the table, used in error messages.

    Returns
    -------
    Controller

    Raises
    ------
    ConfigError
        Unknown kind or key, wrong type, bad value, or gains unstable at this rate.
    """
    if not isinstance(table, dict):
        raise ConfigError(f"'{path}' must be a table; got {table!r}")
    if not isinstance(model, NominalModel):
        raise ConfigError(f"build_controller needs a NominalModel for '{path}'; got {type(model).__name__}")
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float)) or not (
            math.isfinite(rate_hz) and rate_hz > 0):
        raise ConfigError(f"The control rate for '{path}' must be a number > 0 (Hz); got {rate_hz!r}")
    kind = table.get("kind")
    if kind not in CONTROLLER_KINDS:
        allowed = ", ".join(map(repr, CONTROLLER_KINDS))
        raise ConfigError(f"'{path}.kind' must be one of {allowed}; got {kind!r}")
    cfg = from_dict(CONTROLLER_KINDS[kind], {k: v for k, v in table.items() if k != "kind"}, path)
    dt = 1.0 / float(rate_hz)
    limits = {"u_min": cfg.u_min, "u_max": cfg.u_max, "rate_max": cfg.rate_max}
    if kind in ("proposed", "proposed_no_compensation"):
        kp_rule, kd_rule = gains_from_settling(cfg.settling_time_s, cfg.damping, cfg.band)
        kp, kd = _pick(cfg.Kp, kp_rule), _pick(cfg.Kd, kd_rule)
        _check_sampled(kp, kd, dt, path)
        controller = CompensatingController(
            model, _differentiator(cfg.differentiator, dt, path), kp, kd,
            compensate=kind == "proposed", literal_eq9=cfg.literal_eq9,
            d_filter_s=cfg.d_filter_s, input_aware=cfg.input_aware, **limits)
    elif kind == "pid":
        rule = pid_gains_from_settling(cfg.settling_time_s, cfg.damping, cfg.alpha, cfg.band,
                                       cfg.filter_ratio, cfg.min_filter_s)
        kp, ki, kd = _pick(cfg.Kp, rule["Kp"]), _pick(cfg.Ki, rule["Ki"]), _pick(cfg.Kd, rule["Kd"])
        tau = _pick(cfg.tau_f, rule["tau_f"])
        tt = cfg.tracking_time_s if cfg.tracking_time_s is not None else (
            rule["tracking_time_s"] if cfg.Ki is None and cfg.Kd is None else None)
        controller = PIDController(model, kp, ki, kd, tau, tracking_time_s=tt, **limits)
    elif kind == "smc":
        rule = smc_gains(cfg.settling_time_s, cfg.disturbance_bound, cfg.error_tolerance_mm,
                         cfg.margin, cfg.band)
        controller = SlidingModeController(
            model, _differentiator(cfg.differentiator, dt, path), _pick(cfg.lam, rule["lam"]),
            _pick(cfg.K, rule["K"]), _pick(cfg.phi, rule["phi"]), **limits)
    else:
        rule = adrc_gains(cfg.settling_time_s, cfg.observer_ratio, cfg.band)
        kp, kd = _pick(cfg.Kp, rule["Kp"]), _pick(cfg.Kd, rule["Kd"])
        _check_sampled(kp, kd, dt, path)
        controller = ADRCController(model, kp, kd,
                                    _pick(cfg.observer_bandwidth_rad_s, rule["observer_bandwidth_rad_s"]),
                                    **limits)
    return _validated(controller, path)


def _validated(controller: Controller, path: str) -> Controller:
    """Run the controller's own checks now (they normally run at reset) so that errors name the table."""
    try:
        controller.validate()
    except (SofttripodError, ValueError, TypeError) as exc:
        raise ConfigError(f"invalid '{path}': {exc}") from exc
    return controller
