"""Metrics over noise seeds: the mean with a t interval, and the median with a distribution-free one.

The mean's interval is Student's t on the seeds' values, mean +- t_{0.975, n-1} s / sqrt(n) (s the
sample standard deviation; it assumes roughly normal values and can reach below zero for a
skewed, non-negative metric). The median's (:func:`~softtripod.experiments.protocol.median_interval`)
assumes nothing and is the one the claims are decided with. A settling or recovery time that is
None for some seed (the run did not settle with the dwell) is censored: +inf in the median, left
out of the mean; the summary keeps the count of seeds that have it, so "settled in 3 of 5 seeds"
stays visible.
"""

from __future__ import annotations

import math

import numpy as np

from .protocol import median_interval

__all__ = ["mean_interval", "summarise_seeds", "CENSORED_METRICS"]

#: Metrics whose None means "not reached within the record" (right-censored), not "not applicable".
CENSORED_METRICS = ("settling_time_s", "recovery_time_s")


def mean_interval(values, level: float = 0.95) -> dict:
    """Mean and confidence half-width of the finite values among ``values``.

    Parameters
    ----------
    values : sequence of float or None
        One value per seed (None: the metric does not apply or the run failed).
    level : float
        Confidence level in (0, 1).

    Returns
    -------
    dict
        ``mean``, ``half_width`` (None with fewer than 2 values), ``n`` (values present) and
        ``of`` (seeds).
    """
    from scipy import stats

    present = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    n = len(present)
    if n == 0:
        return {"mean": None, "half_width": None, "n": 0, "of": len(values)}
    mean = float(np.mean(present))
    if n < 2:
        return {"mean": mean, "half_width": None, "n": 1, "of": len(values)}
    sem = float(np.std(present, ddof=1)) / math.sqrt(n)
    half = float(stats.t.ppf(0.5 + level / 2.0, n - 1)) * sem
    return {"mean": mean, "half_width": half, "n": n, "of": len(values)}


def _json_safe(interval: dict) -> dict:
    # metrics_seeds.json is strict JSON: an infinite bound (censored, or no interval) is null
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in interval.items()}


def summarise_seeds(runs: dict) -> tuple[dict, dict]:
    """Per-seed metrics to (means, intervals).

    Parameters
    ----------
    runs : dict
        ``runs[experiment][controller]`` = list of metric dicts, one per seed.

    Returns
    -------
    (dict, dict)
        ``means[experiment][controller][metric]``: the mean when every seed has a value, else None;
        ``intervals[experiment][controller][metric]``: :func:`mean_interval` of the values, with
        ``median``: :func:`~softtripod.experiments.protocol.median_interval` (censored metrics
        with their None as +inf; None when no seed has the metric).
    """
    means: dict = {}
    intervals: dict = {}
    for exp, by_ctrl in runs.items():
        means[exp], intervals[exp] = {}, {}
        for ctrl, per_seed in by_ctrl.items():
            keys = list(per_seed[0]) if per_seed else []
            stats_ = {}
            for k in keys:
                values = [m.get(k) for m in per_seed]
                stats_[k] = mean_interval(values)
                if k not in CENSORED_METRICS or all(v is None for v in values):
                    # n/a (a recovery time without a disturbance, a settling time of a moving
                    # reference): no median; a time some seeds reach and others not is censored
                    values = [v for v in values if v is not None]
                stats_[k]["median"] = _json_safe(median_interval(values)) if values else None
            intervals[exp][ctrl] = stats_
            means[exp][ctrl] = {k: (s["mean"] if s["n"] == s["of"] else None) for k, s in stats_.items()}
    return means, intervals
