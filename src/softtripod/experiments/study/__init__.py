"""Robustness studies: scenarios x controllers x plant and sensor factors x seeds on the engine.

:func:`load_study` reads a study file, :func:`plan_runs` expands it into runs, :func:`sweep` runs
them on :class:`~softtripod.experiments.engine.Engine` and writes the Parquet table and the report.
"""

from .factors import FACTORS, apply_factors, nominal_factors
from .plan import Study, StudyRun, load_study, plan_runs
from .store import ResultStore
from .sweep import SweepResult, sweep

__all__ = ["FACTORS", "apply_factors", "nominal_factors", "Study", "StudyRun", "load_study",
           "plan_runs", "ResultStore", "SweepResult", "sweep"]
