"""softtripod: simulate, identify and control a silicone soft tripod robot by uncertainty compensation.

After G. Zheng, "Control of a Silicone soft tripod robot via uncertainty compensation". Units are
mm, s, kg and rad throughout (degrees only at servo interfaces); see ``docs/design.md``.

The flat namespace below re-exports the main names of every layer (``st.NominalModel``,
``st.LevantDifferentiator``, ``st.CompensatingController``, ``st.FemTripodPlant``,
``st.run_closed_loop``, ``st.reproduce``, ``st.sweep``, ...). Layers are imported on first use, so that
``import softtripod`` (and the command line) stays fast; the subpackages hold the full APIs.
"""

import importlib

from . import errors
from .errors import *  # noqa: F401,F403

__version__ = "0.1.0"

#: Public name -> module that defines it (imported on first access).
_LAZY = {
    **{name: "softtripod.model" for name in (
        "NominalModel", "motor_positions", "zone_direction")},
    **{name: "softtripod.estimation" for name in (
        "HighGainDifferentiator", "HOMDDifferentiator", "LevantDifferentiator",
        "HomogeneousDifferentiator", "DifferentiatorConfig", "build_differentiator", "differentiate",
        "UncertaintyEstimator", "estimate_uncertainty", "ExtendedStateObserver")},
    **{name: "softtripod.control" for name in (
        "Controller", "CompensatingController", "PIDController", "SlidingModeController",
        "ADRCController", "build_controller", "check_gains", "gains_from_settling")},
    **{name: "softtripod.simulation" for name in (
        "Plant", "Push", "AddedMass", "NominalPlant", "ServoConfig", "ServoModel",
        "MotionCaptureConfig", "MotionCapture", "ConstantReference", "StepReference",
        "PaperTrajectory", "UncertaintyConfig", "run_closed_loop", "RunResult")},
    **{name: "softtripod.simulation.fem_plant" for name in (
        "FemTripodPlant", "FemPlantConfig")},
    "condense": "softtripod.fem.condensation",
    **{name: "softtripod.identification" for name in (
        "identify", "fit_nominal_model", "named_excitation")},
    **{name: "softtripod.experiments" for name in (
        "Scenario", "load_scenario", "run_scenario", "reproduce")},
    "Engine": "softtripod.experiments.engine",
    **{name: "softtripod.experiments.study" for name in ("load_study", "sweep")},
}

__all__ = list(errors.__all__) + sorted(_LAZY)


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'softtripod' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
