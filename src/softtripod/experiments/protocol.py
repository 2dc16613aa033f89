"""The reproduction's protocol, fixed before any run: what counts as settled, as saturated, as a
limit cycle, and how a claim is decided from the seeds.

Everything a verdict depends on is here, once; :mod:`softtripod.experiments.reproduce` (the
metrics), :mod:`softtripod.experiments.tuning` (the cost), :mod:`softtripod.experiments.claims`
(the verdicts), the report, the README and the CLI all read it (docs/experiments.md, "Protocol").

Statistics (pure functions, no state):

- a settling or recovery time that is not reached (and dwelt) within the record is
  right-censored: it is kept as ``inf``, never dropped. Every run of an experiment has the same
  record, so every censored time exceeds every observed one (type-I censoring at one time): the
  Kaplan-Meier estimate of the distribution then equals the empirical one with the censored runs
  at +inf, and its median is the sample median of the values with ``inf`` (:func:`median_interval`);
- the median's confidence interval is the distribution-free one from order statistics
  (:func:`median_interval`: binomial(n, 1/2) ranks), valid under that censoring and for any
  distribution; with fewer than 6 runs no 95 % interval exists and the interval is unbounded;
- success counts (settled within the bound) get exact binomial (Clopper-Pearson) intervals
  (:func:`clopper_pearson`);
- controllers compared on the same noise draws are compared pair by pair
  (:func:`paired_comparison`).

The decision rule (:func:`decide`), one for every claim: the claim "the typical run's metric is at
most the bound" **holds** when the upper confidence bound of the median is within the bound,
**fails** when the lower one is beyond it, and is **undecided** otherwise.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import ParameterError

__all__ = ["Protocol", "PROTOCOL", "median_interval", "clopper_pearson", "paired_comparison",
           "decide", "VERDICTS"]

#: The verdicts of :func:`decide` (and "not run" for a claim without data).
VERDICTS = ("holds", "fails", "undecided", "not run")


@dataclasses.dataclass(frozen=True)
class Protocol:
    """The settings every verdict depends on.

    Parameters
    ----------
    dwell_s : float
        Least time in the band after the entry for a run to count as settled (or recovered), s.
    chatter_cutoff_hz : float
        The command's power above this frequency is its chatter, Hz: about 3 times the closed
        loop's bandwidth of a 0.45 s settling time (1.5 Hz), well below the 60 Hz Nyquist
        frequency of the 120 Hz capture.
    limit_cycle_window_s : float
        Final window in which a sustained limit cycle is detected, s.
    limit_cycle_rate_share : float
        Share of rate-limited frames in that window that flags a limit cycle.
    limit_cycle_rms_rad : float
        Command RMS above the cutoff in that window that flags a limit cycle, rad (one degree:
        a settled loop dithers by a fraction of a degree, 0.1-0.5 degree on the FEM tripod).
    confidence : float
        Confidence level of every interval.
    record_factor : float
        A settling claim needs records of at least this many times its bound after the step.
    """

    dwell_s: float = 0.5
    chatter_cutoff_hz: float = 5.0
    limit_cycle_window_s: float = 0.5
    limit_cycle_rate_share: float = 0.5
    limit_cycle_rms_rad: float = math.radians(1.0)
    confidence: float = 0.95
    record_factor: float = 3.0


#: The protocol of the shipped reproduction.
PROTOCOL = Protocol()


def _finite_or_inf(values) -> np.ndarray:
    out = []
    for v in values:
        if v is None:
            out.append(math.inf)
        else:
            v = float(v)
            out.append(math.inf if math.isnan(v) else v)
    return np.asarray(out, dtype=float)


def median_interval(values, confidence: float = PROTOCOL.confidence) -> dict:
    """Median and its distribution-free confidence interval, censored values (None, inf) at +inf.

    The interval is [x_(l), x_(n+1-l)] of the sorted values with the largest l such that
    P(Binomial(n, 1/2) < l) <= (1 - confidence) / 2 (coverage at least ``confidence``). With too
    few values for that (n < 6 at 95 %) the bounds are -inf and +inf.

    Parameters
    ----------
    values : sequence of float or None
        One per run; None or inf: censored (not reached within the record).
    confidence : float
        In (0, 1).

    Returns
    -------
    dict
        ``median``, ``low``, ``high`` (floats, possibly inf), ``n``, ``censored`` (count) and
        ``coverage`` (the interval's exact coverage, or None when unbounded).
    """
    if not 0.0 < confidence < 1.0:
        raise ParameterError(f"The 'confidence' parameter of median_interval must be in (0, 1); "
                             f"got {confidence!r}")
    from scipy import stats

    x = np.sort(_finite_or_inf(values))
    n = x.size
    if n == 0:
        return {"median": None, "low": None, "high": None, "n": 0, "censored": 0, "coverage": None}
    median = float(np.median(x))   # inf when a middle value is censored
    alpha = (1.0 - confidence) / 2.0
    # largest l with P(B < l) = cdf(l - 1) <= alpha
    l = 0
    while l + 1 <= n and stats.binom.cdf(l, n, 0.5) <= alpha:
        l += 1
    if l == 0:
        low, high, coverage = -math.inf, math.inf, None
    else:
        low, high = float(x[l - 1]), float(x[n - l])
        coverage = float(1.0 - 2.0 * stats.binom.cdf(l - 1, n, 0.5))
    return {"median": median, "low": low, "high": high, "n": int(n),
            "censored": int(np.count_nonzero(~np.isfinite(x))), "coverage": coverage}


def clopper_pearson(successes: int, n: int, confidence: float = PROTOCOL.confidence) -> tuple:
    """Exact binomial (Clopper-Pearson) interval of a success probability.

    Parameters
    ----------
    successes, n : int
        Successes among n trials (0 <= successes <= n).
    confidence : float
        In (0, 1).

    Returns
    -------
    (float, float)
        Lower and upper bound (0 and 1 at the extremes; (0, 1) when n = 0).
    """
    from scipy import stats

    if not (0 <= successes <= n):
        raise ParameterError(f"clopper_pearson needs 0 <= successes <= n; got {successes}, {n}")
    if n == 0:
        return 0.0, 1.0
    alpha = 1.0 - confidence
    low = 0.0 if successes == 0 else float(stats.beta.ppf(alpha / 2, successes, n - successes + 1))
    high = 1.0 if successes == n else float(stats.beta.ppf(1 - alpha / 2, successes + 1, n - successes))
    return low, high


def paired_comparison(a, b, confidence: float = PROTOCOL.confidence) -> dict:
    """Runs of two controllers on the same noise draws, compared pair by pair (lower is better).

    Parameters
    ----------
    a, b : sequence of float or None
        One value per seed, same seeds in the same order; None or inf: censored (worse than any
        finite value; two censored values tie).
    confidence : float
        Confidence of the difference's interval.

    Returns
    -------
    dict
        ``n`` pairs, ``a_better``, ``b_better``, ``ties``, ``sign_p`` (two-sided exact sign test
        over the untied pairs), and ``difference`` (:func:`median_interval` of b - a over the pairs
        where both are finite, with ``pairs`` its count).
    """
    from scipy import stats

    x, y = _finite_or_inf(a), _finite_or_inf(b)
    if x.size != y.size:
        raise ParameterError(f"paired_comparison needs as many values of a as of b; got {x.size} and {y.size}")
    both_inf = ~np.isfinite(x) & ~np.isfinite(y)
    a_better = int(np.count_nonzero((x < y) & ~both_inf))
    b_better = int(np.count_nonzero((y < x) & ~both_inf))
    ties = int(x.size - a_better - b_better)
    untied = a_better + b_better
    p = float(stats.binomtest(a_better, untied, 0.5).pvalue) if untied else 1.0
    finite = np.isfinite(x) & np.isfinite(y)
    diff = median_interval(y[finite] - x[finite], confidence)
    diff["pairs"] = int(np.count_nonzero(finite))
    return {"n": int(x.size), "a_better": a_better, "b_better": b_better, "ties": ties,
            "sign_p": p, "difference": diff}


def decide(interval: dict, bound: float) -> str:
    """The decision rule: "holds", "fails" or "undecided" for "median <= bound".

    Parameters
    ----------
    interval : dict
        :func:`median_interval`'s result.
    bound : float
        The claim's upper bound, in the metric's unit.
    """
    if not interval or interval.get("n", 0) == 0:
        return "not run"
    if interval["high"] <= bound:
        return "holds"
    if interval["low"] > bound:
        return "fails"
    return "undecided"
