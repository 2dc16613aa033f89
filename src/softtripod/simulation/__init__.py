"""Simulated plants, sensors and actuators, and the closed-loop runner."""

from .disturbances import AddedMass, Push
from .plant import Plant
from .servo import ServoConfig, ServoModel, servo_response
from .mocap import DEFAULT_MARKER_OFFSETS_MM, MocapSample, MotionCapture, MotionCaptureConfig
from .references import ConstantReference, PaperTrajectory, Reference, StepReference
from .uncertainty import UncertaintyConfig
from .nominal_plant import DEFAULT_EFFECTIVE_MASS_KG, NominalPlant, synthetic_model
from .record import RunResult
from .runner import LoopTiming, compiled_engine_supported, run_closed_loop
from . import metrics
from .metrics import (iae, max_error, overshoot, recovery_time, rms_error, saturated_fraction,
                      settling_time, steady_state_error)

__all__ = ["Plant", "Push", "AddedMass", "ServoConfig", "ServoModel", "servo_response",
           "MotionCaptureConfig", "MotionCapture", "MocapSample", "DEFAULT_MARKER_OFFSETS_MM",
           "Reference", "ConstantReference", "StepReference", "PaperTrajectory",
           "UncertaintyConfig", "NominalPlant", "synthetic_model", "DEFAULT_EFFECTIVE_MASS_KG",
           "RunResult", "run_closed_loop", "LoopTiming", "metrics", "settling_time", "overshoot",
           "iae", "rms_error", "max_error", "recovery_time", "steady_state_error",
           "saturated_fraction", "compiled_engine_supported"]
