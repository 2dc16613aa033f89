"""The public names of the paper's reproduction (re-exported by :mod:`softtripod.experiments`).

Identification lives in :mod:`softtripod.identification`; this module gathers the reproduction's
plan (:mod:`.manifest`), pipeline (:mod:`.reproduce`), tuning of every controller (:mod:`.tuning`), claims
(:mod:`.claims`) and report (:mod:`.report`, :mod:`.paper_report`).
"""

from .claims import CLAIMS, Claim, ClaimResult, evaluate_claims, settling_ratio
from .manifest import CONTROLLERS, DEFAULT_MANIFEST, EXPERIMENTS, METRICS, Manifest, load_manifest
from .paper_report import write_paper_report
from .reproduce import Reproduction, experiment_metrics, reproduce
from .tuning import Tuning, itae, tune_controllers

__all__ = ["CLAIMS", "Claim", "ClaimResult", "evaluate_claims", "settling_ratio", "CONTROLLERS",
           "DEFAULT_MANIFEST", "EXPERIMENTS", "METRICS", "Manifest", "load_manifest",
           "write_paper_report", "Tuning", "itae", "tune_controllers", "Reproduction", "experiment_metrics",
           "reproduce"]
