"""softtripod: simulate, identify and control a silicone soft tripod robot by uncertainty compensation.

After G. Zheng, "Control of a Silicone soft tripod robot via uncertainty compensation". Units are
mm, s, kg and rad throughout (degrees only at servo interfaces); see ``docs/design.md``.

The flat namespace below re-exports the main names of every layer (``st.NominalModel``,
``st.synthetic_model``, ``st.LevantDifferentiator``, ``st.make_controller``,
``st.FemTripodPlant``, ``st.run_closed_loop``, ``st.reproduce``, ``st.sweep``, ...) and the
subpackages that hold the full APIs (``st.control``, ``st.estimation``, ``st.simulation``,
``st.fem``, ...). Both are imported on first use, so that ``import softtripod`` (and the command
line) stays fast.
"""

import importlib

from . import _numba_cache

# before any kernel is defined: compiled code is cached per package source (see _numba_cache)
_numba_cache.configure()

from . import errors  # noqa: E402
from .errors import *  # noqa: F401,F403,E402

__version__ = "0.1.0"

#: Subpackages and modules reachable as attributes (imported on first access).
_SUBPACKAGES = ("model", "estimation", "control", "identification", "fem", "simulation",
               "experiments", "hardware", "viz", "cli", "scenarios", "config", "api")

#: Public name -> module that defines it (imported on first access).
_LAZY = {
    **{name: f"softtripod.{name}" for name in _SUBPACKAGES},
    **{name: "softtripod.model" for name in (
        "NominalModel", "motor_positions", "zone_direction")},
    **{name: "softtripod.estimation" for name in (
        "HighGainDifferentiator", "HOMDDifferentiator", "LevantDifferentiator",
        "HomogeneousDifferentiator", "DifferentiatorConfig", "build_differentiator", "differentiate",
        "UncertaintyEstimator", "estimate_uncertainty", "ExtendedStateObserver")},
    **{name: "softtripod.control" for name in (
        "Controller", "CompensatingController", "PIDController", "SlidingModeController",
        "ADRCController", "build_controller", "check_gains", "gains_from_settling",
        "ProposedConfig", "PIDConfig", "SMCConfig", "ADRCConfig")},
    "make_controller": "softtripod.api",
    **{name: "softtripod.simulation" for name in (
        "Plant", "Push", "AddedMass", "NominalPlant", "ServoConfig", "ServoModel",
        "MotionCaptureConfig", "MotionCapture", "ConstantReference", "StepReference",
        "PaperTrajectory", "UncertaintyConfig", "run_closed_loop", "RunResult", "synthetic_model")},
    **{name: "softtripod.simulation.reference_config" for name in (
        "ReferenceConfig", "StepConfig")},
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

__all__ = list(errors.__all__) + sorted(name for name in _LAZY if name not in _SUBPACKAGES)


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'softtripod' has no attribute {name!r}")
    imported = importlib.import_module(module)
    value = imported if name in _SUBPACKAGES else getattr(imported, name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
