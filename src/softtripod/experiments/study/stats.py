"""Confidence intervals of a study's comparisons (pure functions on arrays).

Controllers are compared on paired runs: the same scenario, design point and noise seed, one run
per controller. The interval of a mean over those pairs is the percentile bootstrap (resampling
the pairs with replacement, :data:`BOOTSTRAP_RESAMPLES` resamples, a fixed seed, so that a report
is reproducible).
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["BOOTSTRAP_RESAMPLES", "Interval", "bootstrap_mean", "verdict"]

#: Resamples of :func:`bootstrap_mean`.
BOOTSTRAP_RESAMPLES = 2000


@dataclasses.dataclass(frozen=True)
class Interval:
    """A mean and its confidence interval.

    Parameters
    ----------
    mean : float
        The sample mean.
    low, high : float or None
        The interval (None with fewer than 2 samples).
    n : int
        Number of samples.
    level : float
        Confidence level (0.95).
    """

    mean: float
    low: float | None
    high: float | None
    n: int
    level: float = 0.95


def bootstrap_mean(values, level: float = 0.95, seed: int = 0) -> Interval | None:
    """Percentile-bootstrap interval of the mean of ``values`` (None when empty).

    Parameters
    ----------
    values : array_like, shape (n,)
        Samples (finite).
    level : float
        Confidence level, in (0, 1).
    seed : int
        Seed of the resampling.
    """
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return None
    if x.size < 2:
        return Interval(float(x.mean()), None, None, int(x.size), level)
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(BOOTSTRAP_RESAMPLES, x.size))].mean(axis=1)
    alpha = (1.0 - level) / 2.0
    low, high = np.quantile(means, [alpha, 1.0 - alpha])
    return Interval(float(x.mean()), float(low), float(high), int(x.size), level)


def verdict(interval: Interval | None, better: str, worse: str) -> str:
    """A plain reading of an interval of "how much better ``better`` is" (> 0 = better).

    Parameters
    ----------
    interval : Interval or None
        The interval of the paired difference.
    better, worse : str
        The names to put in the sentence.
    """
    if interval is None or interval.low is None:
        return "too few paired runs"
    if interval.low > 0:
        return f"{better} better"
    if interval.high < 0:
        return f"{worse} better"
    return "no clear difference"
