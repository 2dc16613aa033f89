"""The paper's claims of Section VII as numbers, decided from a reproduction's per-seed metrics.

Each :class:`Claim` names the experiment, controller and metric it reads, the bound, and where the
number comes from: only the step's settling time (about 0.4 s), the PID's (about 1 s) and their
ratio (about 2.5) are the paper's own numbers; every other bound (1 s, 0.5 mm, 1 mm, 1/3) is this
package's reading of a figure that gives none (``source = "ours"``).

:func:`evaluate_claims` applies the one decision rule of :mod:`softtripod.experiments.protocol`
to every claim: over the evaluation seeds, the median of the per-run value (a settling or recovery
time not reached within the record is censored, +inf) with its distribution-free 95 % interval;
"holds" when the interval is within the bound, "fails" when it is entirely beyond it, else
"undecided". The share of runs within the bound is given with its exact (Clopper-Pearson)
interval. The report, the README's table and ``softtripod reproduce``'s printout all use it.
"""

from __future__ import annotations

import dataclasses
import math

from ..errors import ConfigError
from .protocol import PROTOCOL, clopper_pearson, decide, median_interval

__all__ = ["Claim", "CLAIMS", "ClaimResult", "evaluate_claims", "settling_ratio"]


@dataclasses.dataclass(frozen=True)
class Claim:
    """A bound on the typical run's metric, or on the per-seed ratio of two controllers' metrics.

    Parameters
    ----------
    key : str
        Short identifier.
    statement : str
        What is claimed, in words.
    experiment, controller, metric : str
        Where to read the measured value (per seed).
    bound : float
        The bound (same unit as the metric; s or mm; a ratio with ``relative_to``).
    relative_to : str or None
        If given, the value of each seed is metric(controller) / metric(relative_to) on the same
        noise draw, and ``bound`` is a ratio.
    at_least : bool
        The claim is "value >= bound" (else "value <= bound").
    source : {"paper", "ours"}
        Whether the bound is the paper's own number or this package's reading of a figure.
    paper_value : str
        The paper's own number, if it gives one ("" otherwise).
    """

    key: str
    statement: str
    experiment: str
    controller: str
    metric: str
    bound: float
    relative_to: str | None = None
    at_least: bool = False
    source: str = "ours"
    paper_value: str = ""

    def __post_init__(self):
        if self.source not in ("paper", "ours"):
            raise ConfigError(f"Claim {self.key!r}: source must be 'paper' or 'ours'; got {self.source!r}")


CLAIMS = (
    Claim("step_settling", "Step on y: controller (10) settles within 0.5 mm of a 10 mm step "
          "(0.5 s dwell) in at most 0.5 s", "step_y", "proposed", "settling_time_s", 0.5,
          paper_value="about 0.4 s (Fig. 4)"),
    Claim("step_ratio", "Step on y: the PID settles more slowly than (10) (per-seed ratio of "
          "settling times PID / (10) at least 1)", "step_y", "pid", "settling_time_s", 1.0,
          relative_to="proposed", at_least=True, source="paper",
          paper_value="about 1.0 s against 0.4 s: ratio about 2.5 (Fig. 4)"),
    *(Claim(f"zone{k}_settling", f"Zone {k}: reachable targets reached within 0.5 mm (0.5 s dwell) "
            "in at most 1 s", f"zone{k}", "proposed", "settling_time_s", 1.0) for k in (1, 2, 3)),
    Claim("push_recovery", "Temporary push: back within 0.5 mm (0.5 s dwell) at most 1 s after release",
          "push", "proposed", "recovery_time_s", 1.0),
    Claim("mass_steady_state", "Permanent mass: steady-state error at most 0.5 mm",
          "mass", "proposed", "steady_state_error_mm", 0.5),
    Claim("tracking_rms", "Tracking with compensation: RMS error at most 1 mm",
          "tracking", "proposed", "rms_error_mm", 1.0),
    Claim("tracking_ratio", "Tracking: RMS error with compensation at most a third of the error without it",
          "tracking", "proposed", "rms_error_mm", 1.0 / 3.0, relative_to="proposed_no_compensation"),
)


@dataclasses.dataclass(frozen=True)
class ClaimResult:
    """A claim with its per-seed values, their median and interval, and the verdict.

    Parameters
    ----------
    claim : Claim
        The claim.
    values : list of float
        One per seed (inf: censored).
    interval : dict
        :func:`~softtripod.experiments.protocol.median_interval` of ``values`` (empty if not run).
    verdict : str
        "holds", "fails", "undecided" or "not run".
    within : int
        Seeds whose value is within the bound.
    within_interval : tuple of float
        Clopper-Pearson interval of the share of runs within the bound.
    """

    claim: Claim
    values: list
    interval: dict
    verdict: str
    within: int = 0
    within_interval: tuple = (0.0, 1.0)

    @property
    def measured(self) -> float | None:
        """The median over the seeds (None if not run or censored)."""
        m = self.interval.get("median") if self.interval else None
        return m if m is not None and math.isfinite(m) else None

    @property
    def holds(self) -> bool | None:
        """True ("holds"), False ("fails"), None (undecided or not run)."""
        return {"holds": True, "fails": False}.get(self.verdict)

    @property
    def n(self) -> int:
        """Seeds with a value."""
        return len(self.values)


def _per_seed(runs: dict, experiment: str, controller: str, metric: str) -> list | None:
    entry = runs.get(experiment, {}).get(controller)
    if entry is None:
        return None
    seeds = entry if isinstance(entry, list) else [entry]
    out = []
    for m in seeds:
        v = (m or {}).get(metric)
        out.append(math.inf if v is None or not math.isfinite(float(v)) else float(v))
    return out


def _ratio(a: float, b: float) -> float | None:
    if math.isinf(a) and math.isinf(b):
        return None        # both censored: no ratio
    if math.isinf(a):
        return math.inf
    if math.isinf(b):
        return 0.0
    return a / b if b > 0 else (math.inf if a > 0 else None)


def evaluate_claims(runs: dict, claims=CLAIMS, confidence: float = PROTOCOL.confidence) -> list[ClaimResult]:
    """Decide each claim from ``runs[experiment][controller]``: a list of per-seed metric dicts.

    Parameters
    ----------
    runs : dict
        ``metrics_seeds.json``'s ``runs`` (experiment -> controller -> list of metric dicts, the
        seeds in the same order for every controller). A single dict per controller (the means
        of ``metrics.json``) counts as one run, which can decide nothing.
    claims : sequence of Claim
        The claims (default: :data:`CLAIMS`).
    confidence : float
        Confidence of the intervals.

    Returns
    -------
    list of ClaimResult
        In the order of ``claims``. A metric that is None for a run that exists (never settled,
        or a failed run) is censored (+inf), which counts against a "<=" claim.
    """
    results = []
    for claim in claims:
        values = _per_seed(runs, claim.experiment, claim.controller, claim.metric)
        if values is not None and claim.relative_to is not None:
            other = _per_seed(runs, claim.experiment, claim.relative_to, claim.metric)
            if other is None or len(other) != len(values):
                values = None
            else:
                values = [r for r in (_ratio(a, b) for a, b in zip(values, other)) if r is not None]
        if not values:
            results.append(ClaimResult(claim, [], {}, "not run"))
            continue
        if claim.at_least:
            # "value >= bound" is "-value <= -bound" under the same rule
            flipped = median_interval([-v for v in values], confidence)
            interval = {**flipped, "median": -flipped["median"], "low": -flipped["high"],
                        "high": -flipped["low"]}
            verdict = decide(flipped, -claim.bound)
            within = sum(v >= claim.bound for v in values)
        else:
            interval = median_interval(values, confidence)
            verdict = decide(interval, claim.bound)
            within = sum(v <= claim.bound for v in values)
        results.append(ClaimResult(claim, values, interval, verdict, within,
                                   clopper_pearson(within, len(values), confidence)))
    return results


def settling_ratio(metrics: dict, experiment: str = "step_y", slow: str = "pid",
                   fast: str = "proposed") -> float | None:
    """Mean settling time of ``slow`` divided by that of ``fast`` (the paper's Fig. 4: about 2.5).

    Parameters
    ----------
    metrics : dict
        The metrics mapping of means (``metrics.json``).
    experiment, slow, fast : str
        Which experiment and which two controllers.
    """
    def value(ctrl):
        v = metrics.get(experiment, {}).get(ctrl, {}).get("settling_time_s")
        return None if v is None or not math.isfinite(v) else float(v)

    a, b = value(slow), value(fast)
    if a is None or not b:
        return None
    return a / b
