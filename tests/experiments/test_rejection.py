"""The disturbance sweep: the open-loop peak scales with the push, a loop rejects part of it."""

import copy

import pytest

from softtripod.experiments.rejection import rejection_sweep

PUSH = {
    "name": "push",
    "model": {"source": "synthetic"},
    "plant": {"kind": "nominal", "internal_dt_s": 0.001},
    "sensor": {"rate_hz": 120.0, "latency_s": 1 / 240, "noise_mm": 0.0},
    "controller": {"kind": "proposed"},
    "reference": {"kind": "constant", "relative": True, "point_mm": [0.0, 0.0, 0.0]},
    "disturbance": [{"type": "push", "start_s": 0.2, "duration_s": 0.6, "force_mN": [0.0, -20.0, 0.0],
                     "leg": 1, "position": 0.8}],
    "run": {"duration_s": 1.2, "dt_s": 1 / 240, "seed": 3, "u0_rad": [0.2, 0.2, 0.2]},
}


def test_open_loop_peak_is_linear_in_the_push_and_the_loop_rejects_it():
    # measured: ADRC (0.3 s) peaks at 0.27 of the open-loop displacement, a slow PID at 0.60
    rows = rejection_sweep(copy.deepcopy(PUSH), None,
                           {"pid": {"kind": "pid", "settling_time_s": 0.8, "min_filter_s": 0.025},
                            "adrc": {"kind": "adrc", "settling_time_s": 0.3}}, scales=(0.5, 1.0))
    half, full = rows
    assert half["scale"] == 0.5 and full["scale"] == 1.0
    # the nominal plant is nearly linear at a few mm: half the force, half the displacement
    assert half["open_loop_peak_mm"] == pytest.approx(0.5 * full["open_loop_peak_mm"], rel=0.05)  # 3 %: cubic term
    assert full["open_loop_peak_mm"] > 2.0
    pid, adrc = full["controllers"]["pid"]["ratio"], full["controllers"]["adrc"]["ratio"]
    assert 0.4 < pid < 0.8 and 0.15 < adrc < 0.4
    assert pid == pytest.approx(full["controllers"]["pid"]["peak_mm"] / full["open_loop_peak_mm"])
    # under the push the loops hold P far closer than open loop
    assert full["open_loop_held_mm"] > 2.0
    assert full["controllers"]["adrc"]["held_ratio"] < 0.1          # measured 0.02
    assert 0.3 < full["controllers"]["pid"]["held_ratio"] < 0.8     # measured 0.54
