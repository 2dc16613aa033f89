"""The last line of ``softtripod reduce``: which validation row is the worst, and its floor."""

from softtripod.cli.reduce import worst_row_summary


def _report(closed, floor, replay, holdout):
    return {"holdout": [{"name": "swing", "rms_pct": holdout}],
            "experiments": [{"experiment": "step_y", "controller": "pid", "rms_pct": closed,
                             "sensitivity": {"rms_pct": floor}, "replay": {"rms_pct": replay}}]}


def test_a_closed_loop_worst_row_names_itself_and_the_sensitivity_floor():
    text = worst_row_summary(_report(31.41, 25.5, 1.2, 0.8))
    assert text.startswith("worst RMS error 31.41 % of a run's range: step_y/pid in closed loop")
    assert "the full model differs from itself by 25.50 % (the closed loop's sensitivity floor)" \
        in text
    assert "worst open-loop error 1.20 %: step_y/pid replayed open loop" in text


def test_an_open_loop_worst_row_has_no_floor_and_failed_rows_are_skipped():
    text = worst_row_summary(_report(float("nan"), float("nan"), 2.0, 3.5))
    assert text == "worst RMS error 3.50 % of a run's range: hold-out run swing, open loop"
    assert worst_row_summary({"holdout": [], "experiments": []}) == "no validation row finished"
