import math

import pytest

from softtripod.experiments.claims import CLAIMS, Claim, evaluate_claims, settling_ratio
from softtripod.experiments.protocol import (clopper_pearson, decide, median_interval,
                                             paired_comparison)


def _seeds(metric, values):
    return [{metric: v} for v in values]


def _runs(n=10):
    return {
        "step_y": {"proposed": _seeds("settling_time_s", [0.30 + 0.01 * k for k in range(n)]),
                   "pid": _seeds("settling_time_s", [None] * (n - 2) + [1.0, 1.1])},
        "zone1": {"proposed": _seeds("settling_time_s", [0.8 + 0.05 * k for k in range(n)])},
        "zone2": {"proposed": _seeds("settling_time_s", [None] * n)},
        "push": {"proposed": _seeds("recovery_time_s", [0.0] * (n - 1) + [1.8])},
        "tracking": {"proposed": _seeds("rms_error_mm", [0.6] * n),
                     "proposed_no_compensation": _seeds("rms_error_mm", [3.0] * n)},
    }


def test_the_decision_rule_on_ten_seeds():
    results = {r.claim.key: r for r in evaluate_claims(_runs())}
    step = results["step_settling"]
    assert step.verdict == "holds" and step.interval["high"] == pytest.approx(0.38)
    assert step.within == 10 and step.within_interval[0] == pytest.approx(0.6915, abs=1e-4)
    # the PID is censored in 8 of 10 seeds: the ratio PID / (10) is +inf there, so "ratio >= 1" holds
    assert results["step_ratio"].verdict == "holds" and results["step_ratio"].claim.source == "paper"
    # zone 1: the interval [0.85, 1.2] straddles the bound
    assert results["zone1_settling"].verdict == "undecided"
    assert results["zone2_settling"].verdict == "fails" and results["zone2_settling"].measured is None
    assert results["zone3_settling"].verdict == "not run" and results["zone3_settling"].holds is None
    # one slow seed out of ten does not move the median: it holds, and the within-count shows it
    assert results["push_recovery"].verdict == "holds" and results["push_recovery"].within == 9
    assert results["tracking_ratio"].measured == pytest.approx(0.2)
    assert results["tracking_ratio"].verdict == "holds"
    assert len(results) == len(CLAIMS)
    assert [c.key for c in CLAIMS if c.source == "paper"] == ["step_ratio"]


def test_four_seeds_decide_nothing_and_means_count_as_one_run():
    results = {r.claim.key: r for r in evaluate_claims(_runs(4))}
    assert results["step_settling"].verdict == "undecided"      # no 95 % interval from 4 runs
    means = {"step_y": {"proposed": {"settling_time_s": 0.4}}}
    assert evaluate_claims(means)[0].verdict == "undecided"
    assert evaluate_claims(means)[0].measured == 0.4


def test_ratio_needs_both_runs():
    claim = Claim("r", "ratio", "e", "a", "m", 0.5, relative_to="b")
    assert evaluate_claims({"e": {"a": _seeds("m", [1.0] * 6)}}, [claim])[0].verdict == "not run"
    both = {"e": {"a": _seeds("m", [1.0] * 6), "b": _seeds("m", [2.0] * 6)}}
    assert evaluate_claims(both, [claim])[0].verdict == "holds"      # the bound is inclusive
    censored = {"e": {"a": _seeds("m", [math.inf] * 6), "b": _seeds("m", [math.inf] * 6)}}
    assert evaluate_claims(censored, [claim])[0].verdict == "not run"


def test_median_interval_ranks_and_censoring():
    assert median_interval(range(5))["high"] == math.inf            # n < 6: unbounded
    ten = median_interval(range(10))
    assert (ten["low"], ten["high"]) == (1.0, 8.0) and ten["coverage"] == pytest.approx(0.9785, abs=1e-4)
    c = median_interval([0.1] * 4 + [None] * 6)
    assert c["median"] == math.inf and c["censored"] == 6 and c["low"] == 0.1
    assert decide(c, 1.0) == "undecided" and decide(median_interval([None] * 10), 1.0) == "fails"


def test_clopper_pearson_and_paired_comparison():
    assert clopper_pearson(4, 4)[0] == pytest.approx(0.3976, abs=1e-4)   # 4/4 seeds: >= 0.40 only
    assert clopper_pearson(0, 10) == (0.0, pytest.approx(0.3085, abs=1e-4))
    cmp = paired_comparison([1.0, 2.0, 3.0, None], [2.0, None, 1.0, None])
    assert (cmp["a_better"], cmp["b_better"], cmp["ties"]) == (2, 1, 1)
    assert cmp["difference"]["pairs"] == 2


def test_settling_ratio_of_means():
    assert settling_ratio({"step_y": {"pid": {"settling_time_s": 1.0},
                                      "proposed": {"settling_time_s": 0.4}}}) == pytest.approx(2.5)
    assert settling_ratio({"step_y": {"pid": {"settling_time_s": None}}}) is None
