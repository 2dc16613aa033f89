"""Configuration of a differentiator (a TOML table), loaded strictly."""

from __future__ import annotations

import dataclasses
from typing import Literal

from ..config import from_dict
from ..errors import ConfigError, ParameterError
from .high_gain import HighGainDifferentiator
from .homd import HOMDDifferentiator
from .homogeneous import HomogeneousDifferentiator
from .levant import LevantDifferentiator

__all__ = ["DifferentiatorConfig", "build_differentiator", "METHODS", "DEFAULT_DIFFERENTIATOR"]

#: The differentiator of a controller table without one: high-gain (the paper's (4)-(6)), order 2,
#: epsilon 0.03 s, exact scheme. With the runner's default motion capture (120 Hz, 0.2 mm noise)
#: the default proposed controller settles a 5 mm step on the synthetic plant, where Levant's
#: differentiator, whose P'' passes more of that noise, leaves it unsettled
#: (tests/control/test_factory.py).
DEFAULT_DIFFERENTIATOR = {"method": "high-gain", "epsilon": 0.03}

#: Families and the parameters each one accepts (besides order and scheme).
METHODS = {
    "high-gain": ("epsilon", "lambdas"),
    "homd": ("alpha", "epsilon", "scale", "lambdas"),
    "hosm": ("L", "lambdas"),
}
_REQUIRED = {"high-gain": ("epsilon",), "homd": ("alpha", "epsilon"), "hosm": ("L",)}


@dataclasses.dataclass(frozen=True)
class DifferentiatorConfig:
    """A differentiator's parameters, as in a scenario's ``[differentiator]`` table.

    Parameters
    ----------
    method : {"high-gain", "homd", "hosm"}
        Family: the paper's (4)-(6), (7) with alpha < 1, or Levant's (7) with alpha = n/(n+1).
    order : int
        Number of derivatives n (the paper's three states xi1..xi3 are order 2).
    scheme : {"euler", "taylor", "exact", "implicit"}
        Discretisation (see ``docs/estimation.md``).
    L : float, optional
        hosm only: bound on |y^(n+1)|, units/s^(n+1) (mm/s^3 for order 2).
    alpha : float, optional
        homd only: homogeneity parameter in (n/(n+1), 1).
    epsilon : float, optional
        high-gain and homd: time constant, s.
    scale : float, optional
        homd only: amplitude (signal units, mm) where the injection equals the linear one; 1 if
        omitted.
    lambdas : tuple of float, optional
        Normalised gains (n + 1 of them); each family has a default.

    A parameter that the chosen method does not use is an error, so that a typo cannot pass
    silently.
    """

    method: Literal["high-gain", "homd", "hosm"]
    order: int = 2
    scheme: Literal["euler", "taylor", "exact", "implicit"] = "exact"
    L: float | None = None
    alpha: float | None = None
    epsilon: float | None = None
    scale: float | None = None
    lambdas: tuple[float, ...] | None = None

    def __post_init__(self):
        for name in ("L", "alpha", "epsilon", "scale", "lambdas"):
            if getattr(self, name) is not None and name not in METHODS[self.method]:
                raise ParameterError(f"'{name}' is not a parameter of method '{self.method}' "
                                 f"(it takes {', '.join(METHODS[self.method])})")
        for name in _REQUIRED[self.method]:
            if getattr(self, name) is None:
                raise ParameterError(f"method '{self.method}' needs '{name}'")
        # Building checks every value (ranges, Hurwitz gains) now rather than at first use.
        self.build(1.0)._compile()

    def build(self, dt: float) -> HomogeneousDifferentiator:
        """The differentiator described by this configuration.

        Parameters
        ----------
        dt : float
            Nominal sampling interval, s.

        Returns
        -------
        HighGainDifferentiator, HOMDDifferentiator or LevantDifferentiator
            A new object, to be ``reset()`` before use.
        """
        lam = None if self.lambdas is None else tuple(self.lambdas)
        common = dict(order=self.order, scheme=self.scheme, dt=dt)
        if self.method == "high-gain":
            return HighGainDifferentiator(epsilon=self.epsilon, lambdas=lam, **common)
        if self.method == "homd":
            return HOMDDifferentiator(alpha=self.alpha, epsilon=self.epsilon,
                                      scale=1.0 if self.scale is None else self.scale,
                                      lambdas=lam, **common)
        return LevantDifferentiator(L=self.L, lambdas=lam, **common)


def build_differentiator(table: dict, dt: float,
                         path: str = "differentiator") -> HomogeneousDifferentiator:
    """Parse a TOML table strictly and build the differentiator.

    Parameters
    ----------
    table : dict
        The table, e.g. ``{"method": "hosm", "order": 2, "scheme": "exact", "L": 500.0}``.
    dt : float
        Nominal sampling interval, s (> 0).
    path : str
        Dotted key of the table, for error messages.

    Raises
    ------
    ConfigError
        Unknown key, wrong type or bad value, naming the dotted key.
    """
    config = from_dict(DifferentiatorConfig, table, path)
    try:
        differentiator = config.build(dt)
        differentiator.validate()
    except ValueError as exc:
        raise ConfigError(f"invalid '{path}': {exc}") from exc
    return differentiator
