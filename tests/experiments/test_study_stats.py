import numpy as np

from softtripod.experiments.study.stats import bootstrap_mean, verdict


def test_bootstrap_interval_covers_the_mean_and_is_reproducible(rng):
    x = rng.normal(1.0, 2.0, size=400)
    iv = bootstrap_mean(x)
    assert iv.n == 400 and iv.mean == np.mean(x)
    # the percentile interval is about mean -+ 1.96 sigma / sqrt(n)
    half = 1.96 * np.std(x, ddof=1) / np.sqrt(400)
    assert abs((iv.high - iv.low) / 2 - half) < 0.1 * half and iv.low < iv.mean < iv.high
    assert bootstrap_mean(x) == iv
    assert bootstrap_mean([np.nan, 2.0, np.nan]).n == 1 and bootstrap_mean([]) is None


def test_verdicts():
    assert verdict(bootstrap_mean([1.0, 1.2, 0.9, 1.1]), "(10)", "PID") == "(10) better"
    assert verdict(bootstrap_mean([-1.0, -1.2, -0.9]), "(10)", "PID") == "PID better"
    assert verdict(bootstrap_mean([-1.0, 1.0, -0.5, 0.5]), "(10)", "PID") == "no clear difference"
    assert verdict(bootstrap_mean([1.0]), "(10)", "PID") == "too few paired runs"
