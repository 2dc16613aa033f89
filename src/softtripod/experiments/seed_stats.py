"""Metrics over noise seeds: the mean and a 95 % confidence interval of each metric.

The interval is Student's t on the seeds' values, mean +- t_{0.975, n-1} s / sqrt(n) (s the sample
standard deviation): the seeds are independent draws of the sensor noise, the only random part of
a run. A metric that is None for some seed (a run that did not settle, or failed) has no mean: the
summary keeps the count of seeds that have it, so "settled in 3 of 5 seeds" stays visible.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["mean_interval", "summarise_seeds"]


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
        ``intervals[experiment][controller][metric]``: :func:`mean_interval` of the values.
    """
    means: dict = {}
    intervals: dict = {}
    for exp, by_ctrl in runs.items():
        means[exp], intervals[exp] = {}, {}
        for ctrl, per_seed in by_ctrl.items():
            keys = list(per_seed[0]) if per_seed else []
            stats_ = {k: mean_interval([m.get(k) for m in per_seed]) for k in keys}
            intervals[exp][ctrl] = stats_
            means[exp][ctrl] = {k: (s["mean"] if s["n"] == s["of"] else None) for k, s in stats_.items()}
    return means, intervals
