"""The factors of a robustness study and how each one changes a scenario table.

Every factor is a number (or, for ``model``, a name) written onto the keys of a scenario table
(:mod:`softtripod.experiments.scenario`). A factor the study does not vary keeps the scenario's
own value, which is still written in every row of the results (its "nominal" value), so that
every row carries every factor.

- ``young_scale`` (-): nominal plant: multiplies the truth's A_p, B and A_v (``uncertainty``
  ``stiffness_scale``, ``input_scale``, ``damping_scale``; see below); FEM plant: multiplies
  ``plant.young_kPa``;
- ``damping_scale`` (-): nominal: multiplies A_v (``uncertainty.damping_scale``); FEM: multiplies
  ``plant.damping`` (the Rayleigh stiffness coefficient);
- ``added_mass_kg`` (kg): a permanent ``[[disturbance]]`` type = "mass" from t = 0 on leg 1, half
  way along (none at 0), on both plants;
- ``servo_lag_s`` (s), ``servo_dead_band_rad`` (rad): ``servo.time_constant_s``,
  ``servo.dead_band_rad``;
- ``capture_rate_hz`` (Hz): ``sensor.rate_hz``; a given ``run.dt_s`` is rescaled to keep its grid
  steps per frame;
- ``latency_s`` (s), ``noise_mm`` (mm, standard deviation per marker coordinate),
  ``drop_probability`` (-): the ``[sensor]`` keys of the same names;
- ``model`` (a name of the study's ``[models]``; "scenario" = the scenario's own): the
  controller's ``[model]``; the nominal plant keeps the scenario's model as its truth
  (``plant.model``).

Young's modulus on the nominal plant: the FEM tripod is linear-elastic in E at small strain and
its servos impose displacements, so the condensed model (Section III-B) scales as a whole with E:
A_p = -M^-1 K and B = M^-1 K_u are proportional to E, and so is A_v = -M^-1 (beta K) under the
Rayleigh stiffness damping of the kit's FEM. ``young_scale = s`` therefore multiplies A_p, B and
A_v of the truth by s (on top of any ``[uncertainty]`` the scenario already has).
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any, Callable

from ...errors import ConfigError
from ...simulation.mocap import MotionCaptureConfig
from ...simulation.servo import ServoConfig

__all__ = ["Factor", "FACTORS", "MODEL_FACTOR", "apply_factors", "nominal_factors"]

#: The factor whose values are model names.
MODEL_FACTOR = "model"
#: The model name meaning "the scenario's own [model]".
SCENARIO_MODEL = "scenario"

_FEM_DEFAULTS = {"young_kPa": 250.0, "damping": 0.01}   # FemPlantConfig's


@dataclasses.dataclass(frozen=True)
class Factor:
    """One study factor.

    Parameters
    ----------
    name : str
        The key in the study's ``[factors]`` and the column of the results.
    unit : str
        Its unit ("-" for a ratio, "name" for a choice).
    description : str
        What it means (for the report and the docs).
    nominal : callable(table) -> value
        The scenario's own value.
    apply : callable(table, value, models) -> None
        Writes the value into a scenario table in place; ``models`` maps model names to sources.
    lower : float or None
        Smallest allowed value (None for the model name).
    upper : float or None
        Largest allowed value: the edge of what is physical for the kit (a 1e300 mm noise or a
        1e9 kg mass is a typo, not a study).
    """

    name: str
    unit: str
    description: str
    nominal: Callable[[dict], Any]
    apply: Callable[[dict, Any, dict], None]
    lower: float | None = 0.0
    upper: float | None = None


def _kind(table: dict) -> str:
    return table.get("plant", {}).get("kind", "nominal")


def _scale_uncertainty(table: dict, keys, s: float) -> None:
    unc = table.setdefault("uncertainty", {})
    for key in keys:
        if key == "input_scale":
            unc[key] = [float(v) * s for v in unc.get(key, (1.0, 1.0, 1.0))]
        else:
            unc[key] = float(unc.get(key, 1.0)) * s


def _scale_fem(table: dict, key: str, s: float) -> None:
    plant = table["plant"]
    plant[key] = float(plant.get(key, _FEM_DEFAULTS[key])) * s


def _plant_scaler(factor: str, nominal_keys, fem_key: str):
    def apply(table: dict, s, models) -> None:
        kind = _kind(table)
        if kind == "nominal":
            _scale_uncertainty(table, nominal_keys, float(s))
        elif kind == "fem":
            _scale_fem(table, fem_key, float(s))
        else:
            raise ConfigError(f"the factor '{factor}' applies to plant kinds 'nominal' and 'fem'; "
                              f"got {kind!r}")
    return apply


def _add_mass(table: dict, mass_kg, models) -> None:
    if float(mass_kg) > 0:
        table.setdefault("disturbance", []).append(
            {"type": "mass", "mass_kg": float(mass_kg), "leg": 1, "position": 0.5, "start_s": 0.0})


def _setter(section: str, key: str):
    def apply(table: dict, value, models) -> None:
        table.setdefault(section, {})[key] = float(value)
    return apply


def _getter(section: str, key: str, default):
    def nominal(table: dict):
        return float(table.get(section, {}).get(key, default))
    return nominal


def _set_rate(table: dict, rate_hz, models) -> None:
    sensor = table.setdefault("sensor", {})
    old = float(sensor.get("rate_hz", MotionCaptureConfig.rate_hz))
    sensor["rate_hz"] = float(rate_hz)
    run = table.setdefault("run", {})
    if run.get("dt_s") is not None:
        run["dt_s"] = float(run["dt_s"]) * old / float(rate_hz)


def _set_model(table: dict, name, models) -> None:
    if name == SCENARIO_MODEL:
        return
    if name not in models:
        raise ConfigError(f"the model {name!r} is not in the study's [models] "
                          f"({', '.join(sorted(models)) or 'empty'})")
    if _kind(table) == "nominal":
        plant = table.setdefault("plant", {"kind": "nominal"})
        plant.setdefault("model", copy.deepcopy(table.get("model", {"source": "paper"})))
    table["model"] = {"source": str(models[name])}


_SERVO = ServoConfig()
_SENSOR = MotionCaptureConfig()

#: Every factor a study may vary, by name.
FACTORS: dict[str, Factor] = {f.name: f for f in (
    Factor("young_scale", "-", "Young's modulus of the silicone, as a ratio to the nominal",
           lambda t: 1.0, _plant_scaler("young_scale",
                                        ("stiffness_scale", "input_scale", "damping_scale"),
                                        "young_kPa"), lower=0.0, upper=100.0),
    Factor("damping_scale", "-", "damping, as a ratio to the nominal",
           lambda t: 1.0, _plant_scaler("damping_scale", ("damping_scale",), "damping"),
           upper=1000.0),
    Factor("added_mass_kg", "kg", "mass glued on leg 1 from the start",
           lambda t: 0.0, _add_mass, upper=1.0),
    Factor("servo_lag_s", "s", "time constant of the servos' position loop",
           _getter("servo", "time_constant_s", _SERVO.time_constant_s),
           _setter("servo", "time_constant_s"), upper=1.0),
    Factor("servo_dead_band_rad", "rad", "dead band of the servos",
           _getter("servo", "dead_band_rad", _SERVO.dead_band_rad),
           _setter("servo", "dead_band_rad"), upper=0.5),
    Factor("capture_rate_hz", "Hz", "motion-capture frame rate",
           _getter("sensor", "rate_hz", _SENSOR.rate_hz), _set_rate, lower=1.0, upper=10_000.0),
    Factor("latency_s", "s", "motion-capture latency",
           _getter("sensor", "latency_s", _SENSOR.latency_s), _setter("sensor", "latency_s"),
           upper=1.0),
    Factor("noise_mm", "mm", "marker noise (standard deviation per coordinate)",
           _getter("sensor", "noise_mm", _SENSOR.noise_mm), _setter("sensor", "noise_mm"),
           upper=10.0),
    Factor("drop_probability", "-", "probability that a motion-capture frame is lost",
           _getter("sensor", "drop_probability", _SENSOR.drop_probability),
           _setter("sensor", "drop_probability"), upper=0.99),
    Factor(MODEL_FACTOR, "name", "the nominal model the controller uses",
           lambda t: SCENARIO_MODEL, _set_model, lower=None),
)}


def nominal_factors(table: dict) -> dict:
    """Every factor's value in an unchanged scenario table.

    Parameters
    ----------
    table : dict
        A scenario table (as parsed from TOML).
    """
    return {name: factor.nominal(table) for name, factor in FACTORS.items()}


def apply_factors(table: dict, values: dict, models: dict) -> dict:
    """A copy of the scenario table with the factor ``values`` written in.

    Parameters
    ----------
    table : dict
        A scenario table (as parsed from TOML).
    values : dict
        Factor name -> value (units of :data:`FACTORS`); factors not named keep the scenario's.
    models : dict
        Model name -> ``[model].source`` for the ``model`` factor.
    """
    out = copy.deepcopy(table)
    for name, value in values.items():
        if name not in FACTORS:
            raise ConfigError(f"unknown factor {name!r}; the factors are {', '.join(FACTORS)}")
        FACTORS[name].apply(out, value, models)
    return out
